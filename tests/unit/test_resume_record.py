"""Resume semantics (issue 32): a checkpoint keeps the run's end time and --resume continues
to it; a run asked to checkpoint writes its end state; --resume --record continues the same
Rerun recording (same recording id, frame and sim_time going on) in a second file."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.cli import main
from warpscrew.recording import read_entity


def _scene():
    # the default screw, few particles: fibres and a torque from the first step
    return ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": "40", "output.every_time": "0.0005"}
    )


def _recording_ids(path):
    from rerun.chunk import RrdReader

    return {s.recording_id for s in RrdReader(str(path)).recordings()}


def test_final_checkpoint_and_resume_to_the_target(tmp_path, capsys):
    scene_path = tmp_path / "screw.usda"
    _scene().save(str(scene_path))
    ckpt = tmp_path / "run.ckpt"
    sim = ws.Simulation(ws.load_scene(str(scene_path)), device="cpu")
    dt = sim.dt
    n_every, n_run = 100, 250  # periodic checkpoints at steps 100 and 200; the run ends at 250
    # an interrupted run stands in: no final checkpoint, the last one at step 200
    sim.run(
        duration=n_run * dt,
        checkpoint=str(ckpt),
        checkpoint_every=n_every * dt,
        final_checkpoint=False,
    )
    saved = ws.Simulation.resume(str(ckpt))
    assert saved.step_count == 200
    assert saved.run_target == pytest.approx(n_run * dt, rel=1e-12)  # the run's end time
    # --resume without --duration goes on to the interrupted run's end time, not 1 s
    argv = ["run", "--resume", str(ckpt), "--quiet", "--json", "--checkpoint-every", "1"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == n_run  # the step counter: 200 before, 50 resumed
    assert out["simulated_time"] == pytest.approx(n_run * dt, rel=1e-9)
    # asked to checkpoint (--checkpoint-every), the finished run wrote its end state
    assert ws.Simulation.resume(str(ckpt)).step_count == n_run


def test_resume_record_continues_the_recording(tmp_path, capsys):
    scene_path = tmp_path / "screw.usda"
    _scene().save(str(scene_path))
    ckpt, rrd = tmp_path / "run.ckpt", tmp_path / "run.rrd"
    first = ["run", str(scene_path), "--quiet", "--json", "--record", str(rrd)]
    assert main([*first, "--duration", "0.001", "--checkpoint", str(ckpt)]) == 0
    a = json.loads(capsys.readouterr().out)
    size = os.path.getsize(rrd)
    again = ["run", "--resume", str(ckpt), "--quiet", "--json", "--record", str(rrd)]
    assert main([*again, "--duration", "0.001"]) == 0
    b = json.loads(capsys.readouterr().out)
    part2 = tmp_path / "run.part2.rrd"
    assert os.path.getsize(rrd) == size  # the first part is kept, not overwritten
    assert os.path.exists(part2) and os.path.samefile(b["recording"], part2)
    # one recording in two files: the same id, so the viewer shows them as one
    assert _recording_ids(rrd) == _recording_ids(part2) and len(_recording_ids(rrd)) == 1
    f1, t1, _ = read_entity(rrd, "probes/drive_torque", "Scalars:scalars")
    f2, t2, _ = read_entity(part2, "probes/drive_torque", "Scalars:scalars")
    f1, t1 = f1[f1 >= 0], t1[f1 >= 0]
    f2, t2 = f2[f2 >= 0], t2[f2 >= 0]
    # the timelines go on: the second part starts after the first part's last frame and time
    assert f2.min() > f1.max() and t2.min() > t1.max()
    # sim_time is stored as a duration in whole nanoseconds (RerunRecorder.log_frame)
    assert t1.max() == pytest.approx(a["simulated_time"], abs=1e-9)
    assert t2.max() == pytest.approx(b["simulated_time"], abs=1e-9)
    # and the particles are logged at the same times as the probes (not from 0 again)
    fp, tp, _ = read_entity(part2, "world/particles", "Points3D:positions")
    assert np.all(tp[fp >= 0] > t1.max())
