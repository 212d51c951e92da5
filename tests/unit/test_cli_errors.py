"""The command line: user errors print one line and exit 2; SIGINT/SIGTERM checkpoint and exit
128 + signal; a checkpoint resumes through ``warpscrew run --resume``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.cli import main

PY = sys.executable


def tiny_scene(tmp_path: Path, duration: float = 0.05) -> Path:
    """12 spheres falling in a box; 0.05 s ~ 3000 steps (a few seconds on one CPU thread)."""
    b = ws.SceneBuilder(name="tiny")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5, rolling_friction=0.01)
    b.add_box(lo=(0, 0, 0), hi=(0.01, 0.01, 0.03), material="m")
    b.add_fill(
        count=12, radius=0.0015, material="m", box_lo=(0, 0, 0), box_hi=(0.01, 0.01, 0.03), seed=2
    )
    b.set_output(every_steps=50)
    scene = b.build()
    scene = ws.Scene(
        **{**{f: getattr(scene, f) for f in scene.__dataclass_fields__}, "duration": duration}
    )
    path = tmp_path / "tiny.usda"
    scene.save(str(path))
    return path


def _one_line_error(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("warpscrew: error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_missing_file(capsys, tmp_path):
    line = _one_line_error(capsys, ["run", str(tmp_path / "nope.usda"), "--quiet"])
    assert "nope.usda" in line and "an existing file" in line


def test_not_usd(capsys, tmp_path):
    p = tmp_path / "junk.usda"
    p.write_text("this is not USD {{{")
    line = _one_line_error(capsys, ["run", str(p), "--quiet"])
    assert "junk.usda" in line


def test_bad_override(capsys):
    line = _one_line_error(capsys, ["run", "drop", "--quiet", "--set", "duration=-1"])
    assert "duration" in line and "-1" in line and "> 0" in line


def test_strict_refuses_the_overstressed_fibres(capsys, monkeypatch):
    """--strict: the packaged screw's fibres (sigma = 45.6 MPa > [sigma] = 12 MPa, Eq. 5) are
    refused with the design rule in one line, instead of a warning."""
    from warpscrew import preflight

    monkeypatch.setattr(preflight, "STRICT", None)  # restored after the test
    line = _one_line_error(
        capsys, ["run", "flexible_screw", "--quiet", "--strict", "--duration", "1e-4"]
    )
    assert "fibre_length" in line and "12 MPa" in line


def test_bad_override_syntax(capsys):
    line = _one_line_error(capsys, ["run", "drop", "--quiet", "--set", "screw.rpm"])
    assert "KEY=VALUE" in line


def test_unknown_packaged_scene(capsys):
    line = _one_line_error(capsys, ["run", "no_such_scene", "--quiet"])
    assert "no_such_scene" in line and "packaged scene" in line


def test_bad_checkpoint(capsys, tmp_path):
    p = tmp_path / "bad.ckpt"
    p.write_bytes(b"\0" * 100)
    line = _one_line_error(capsys, ["run", "--resume", str(p), "--quiet"])
    assert "bad.ckpt" in line and "checkpoint" in line


def test_set_with_resume_refused(capsys, tmp_path):
    p = tmp_path / "x.ckpt"
    line = _one_line_error(capsys, ["run", "--resume", str(p), "--set", "duration=1", "--quiet"])
    assert "--set" in line


def test_debug_shows_traceback(tmp_path):
    with pytest.raises(ws.SceneError):
        main(["--debug", "run", str(tmp_path / "nope.usda"), "--quiet"])


def test_subprocess_error_exit_2(tmp_path):
    p = tmp_path / "bad.usda"
    p.write_text("#usda 1.0\n(\n  metersPerUnit = -3\n)\n")
    out = subprocess.run(
        [PY, "-m", "warpscrew.cli", "run", str(p), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    assert out.stderr.strip().count("\n") == 0 and "bad.usda" in out.stderr


@pytest.mark.parametrize(
    "sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
def test_signal_checkpoints_and_resumes(tmp_path, sig, status):
    scene_path = tiny_scene(tmp_path, duration=5.0)  # far longer than we let it run
    ckpt = tmp_path / "run.ckpt"
    proc = subprocess.Popen(
        [
            PY,
            "-m",
            "warpscrew.cli",
            "run",
            str(scene_path),
            "--quiet",
            "--checkpoint",
            str(ckpt),
            "--checkpoint-every",
            "0.002",
            "--record",
            str(tmp_path / "run.rrd"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    try:
        deadline = time.monotonic() + 120
        while not ckpt.exists():  # the first periodic checkpoint: it is stepping
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the run never started stepping"
            time.sleep(0.05)
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    # Warp's own start-up notice ("Warp CUDA warning: ...") is not ours; ours is one line
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("Warp ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"warpscrew run --resume {ckpt}" in lines[0]
    assert signal.Signals(sig).name in lines[0]
    assert (tmp_path / "run.rrd").stat().st_size > 0  # the recording was flushed and closed
    sim = ws.Simulation.resume(str(ckpt))
    assert sim.step_count > 0
    # every frame up to the stop kept: t = 0, then every 50 steps
    assert len(sim.results["time"]) == 1 + sim.step_count // 50
    # resume through the CLI for a few more steps
    rc = main(["run", "--resume", str(ckpt), "--duration", str(20 * sim.dt), "--quiet", "--json"])
    assert rc == 0
    again = ws.Simulation.resume(str(ckpt))
    assert again.step_count == sim.step_count  # --resume without a stop does not overwrite


def test_resume_refuses_other_scene_via_cli(capsys, tmp_path):
    scene_path = tiny_scene(tmp_path)
    sim = ws.Simulation(ws.load_scene(str(scene_path)))
    sim.step(3)
    ckpt = tmp_path / "a.ckpt"
    sim.save_checkpoint(str(ckpt))
    line = _one_line_error(capsys, ["run", "drop", "--resume", str(ckpt), "--quiet"])
    assert "another scene" in line
    # and the matching scene continues to the scene's duration
    rc = main(["run", str(scene_path), "--resume", str(ckpt), "--quiet", "--json"])
    assert rc == 0
    assert np.isfinite(sim.positions()).all()
