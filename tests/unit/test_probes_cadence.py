"""Probe frames and run summaries that add up (warpscrew/probes.py, warpscrew/cli.py).

The cadence tested (the probes module docstring): a frame at t = 0, frame k >= 1 at the step
n_k nearest to k T (T = ``output.every_time``):

    n_k = ceil(k T / dt - 1/2)        (the n with (n - 1/2) dt < k T <= (n + 1/2) dt),

and a frame at the run's last step N = round(duration / dt) when N is not some n_k.
CPU, a few seconds per test once the kernels are compiled.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.cli import main
from warpscrew.rigid_blade import RigidBlade
from warpscrew.screw import ScrewGeometry

RADIUS = 0.002  # particle radius [m]


def box_scene(dt: float, every_time: float) -> ws.Scene:
    """Eight spheres (r = 2 mm) dropped in a closed 20 mm box, fixed ``dt``."""
    b = ws.SceneBuilder(name="cadence_box")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_box(lo=(0, 0, 0), hi=(0.02, 0.02, 0.02), material="m", top=True)
    g = np.array([0.005, 0.015])
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    b.add_spheres(positions=pos, radii=RADIUS, material="m")
    b.set_time_step(dt=dt)
    b.set_output(every_time=every_time)
    return b.build()


def screw_scene(*, rpm: float = 600.0, dt: float = 4e-6, every_time: float = 0.005, **screw):
    """A one-pitch periodic rigid screw with 12 spheres resting on its flight at r = 20 mm
    (1e-5 m overlap) and 12 more resting on those: the drive is loaded from the first step."""

    def build(spheres: np.ndarray) -> ws.Scene:
        b = ws.SceneBuilder(name="cadence_screw")
        b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
        b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
        b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
        b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
        b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
        b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
        b.set_interaction("nylon66", "pvc", restitution=0.3, friction=0.4)
        b.set_interaction("nylon66", "nylon66", restitution=0.3, friction=0.4)
        b.add_screw(length=0.02, blade="rigid", rpm=rpm, **screw)
        if len(spheres):
            b.add_spheres(positions=spheres, radii=RADIUS, material="starch")
        b.set_time_step(dt=dt)
        b.set_output(every_time=every_time)
        b.duration = 0.01
        return b.build()

    flight = RigidBlade.from_screw(ScrewGeometry(build(np.zeros((0, 3)))))
    theta = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
    r = np.full(12, 0.020)
    lower = flight.sheet_point(r, theta) + (
        flight.half_thickness + RADIUS - 1e-5
    ) * flight.sheet_normal(r, theta)
    upper = lower + (2.0 * RADIUS - 1e-5) * np.asarray(flight.axis)
    return build(np.concatenate([lower, upper]))


def expected_times(dt: float, every: float, duration: float, start_step: int = 0) -> np.ndarray:
    """Frame times of the module docstring for a run of ``duration`` from ``start_step``
    (one frame per step however many targets k T it is nearest to)."""
    end = start_step + round(duration / dt)
    steps = {0} if start_step == 0 else set()
    k = 1
    while (n := math.ceil(k * every / dt - 0.5)) <= end:  # n_k = ceil(k T / dt - 1/2)
        if n > start_step:
            steps.add(n)
        k += 1
    steps.add(end)  # the end time (a no-op when it is on the cadence)
    return np.array(sorted(steps), dtype=np.float64) * dt


# --------------------------------------------------------------------------------------------
# cadence
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "dt, every, duration",
    [
        (1e-5, 1e-3, 0.01),  # T a multiple of dt, the end on the cadence
        (1.3e-5, 1e-3, 0.0105),  # T / dt = 76.9, the end off the cadence
        (2.7e-5, 1e-5, 3e-4),  # T < dt: a frame every step
    ],
)
def test_frames_fall_on_the_cadence_from_zero_to_the_end(dt, every, duration) -> None:
    sim = ws.Simulation(box_scene(dt, every))
    sim.run(duration)
    t = sim.results["time"]
    want = expected_times(dt, every, duration)
    np.testing.assert_array_equal(t, want)  # times are n dt exactly (Simulation.time)
    assert t[0] == 0.0 and t[-1] == sim.time == round(duration / dt) * dt
    # every frame within half a step of its target k T (no drift however long the run)
    k = np.round(t[1:-1] / every)
    assert np.all(np.abs(t[1:-1] - k * every) <= 0.5 * dt * (1 + 1e-12))


def test_600_rpm_for_10_ms_has_frames_up_to_10_ms() -> None:
    """The reported case: T / dt = 478.6 rounded the stride up to 479 steps, so a run of
    round(0.01 / dt) = 957 steps had one frame, at 0.005 s."""
    dt = 0.005 / 478.6
    sim = ws.Simulation(screw_scene(rpm=600.0, dt=dt, every_time=0.005))
    sim.run(0.01)
    t = sim.results["time"]
    # frames at 0, n_1 = ceil(478.6 - 0.5) = 479 steps and the end, 957 steps
    np.testing.assert_array_equal(t, np.array([0, 479, 957], dtype=np.float64) * dt)
    assert abs(t[-1] - 0.01) <= 0.5 * dt


def test_feed_free_run_resumed_keeps_the_cadence_and_its_time(tmp_path) -> None:
    dt, every = 1.3e-5, 1e-3
    scene = box_scene(dt, every)
    first = ws.Simulation(scene)
    first.run(0.0042)
    frames_before = len(first.results["time"])
    path = tmp_path / "box.ckpt"
    first.save_checkpoint(str(path))
    resumed = ws.Simulation.resume(str(path))
    t_ckpt, n_ckpt = resumed.time, resumed.step_count
    usd = tmp_path / "rest.usda"
    resumed.run(0.003, usd_trajectory=str(usd))
    t = resumed.results["time"]
    # the frames before the checkpoint, then the cadence continued from its step (not from 0)
    np.testing.assert_array_equal(t[:frames_before], first.results["time"])
    np.testing.assert_array_equal(
        t[frames_before:], expected_times(dt, every, 0.003, start_step=n_ckpt)
    )
    assert t[frames_before] > t_ckpt
    from pxr import Usd

    stage = Usd.Stage.Open(str(usd))
    sim_time = stage.GetPrimAtPath("/Trajectory").GetAttribute("warpscrew:simTime")
    codes = sim_time.GetTimeSamples()
    # the export continues the frame numbers at the checkpoint's frame and time
    assert codes[0] == frames_before and stage.GetStartTimeCode() == frames_before
    np.testing.assert_array_equal([sim_time.Get(c) for c in codes], t[frames_before:])


# --------------------------------------------------------------------------------------------
# summaries
# --------------------------------------------------------------------------------------------


def test_one_step_run_has_a_summary_with_too_few_frames_noted() -> None:
    sim = ws.Simulation(screw_scene())
    sim.run(sim.dt)
    s = sim.results.summary()
    # frames at t = 0 and t = dt; the mean over the one frame after the start-up is its value
    assert s["frames"] == 2 and s["frames_averaged"] == 1
    assert s["mean_torque"] == sim.results["drive_torque"][1]
    assert s["torque_std"] is None and s["status"] == "too few frames"
    assert s["notes"] == ["too few frames after the start-up for torque_std: 1 frame, need 2"]


def test_run_shorter_than_the_start_up_reports_no_means() -> None:
    sim = ws.Simulation(screw_scene(start_time=0.01, ramp_time=0.005))
    sim.run(0.002)
    s = sim.results.summary()
    assert s["start_up"] == 0.015  # start_time + ramp_time [s]
    assert s["frames"] == 2 and s["frames_averaged"] == 0
    assert s["mean_torque"] is None and s["mean_power"] is None and s["torque_std"] is None
    assert s["notes"] == ["too few frames after the start-up for the means: 0 frames, need 1"]


def test_steady_part_starts_after_the_start_up() -> None:
    sim = ws.Simulation(screw_scene(start_time=0.002, ramp_time=0.001, every_time=5e-4))
    sim.run(0.006)
    s = sim.results.summary(settle_fraction=0.5)
    t, torque = sim.results["time"], sim.results["drive_torque"]
    after = np.flatnonzero(t >= 0.003)  # at full speed: t >= t0 + T
    steady = after[len(after) // 2 :]
    assert s["frames_averaged"] == len(steady) >= 2
    assert s["mean_torque"] == pytest.approx(np.mean(torque[steady]), rel=1e-15)
    assert s["status"] == "ok" and s["notes"] == []


# --------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------


def _text_summary(out: str) -> dict[str, str]:
    """key -> the text after it, up to the blank line before the comparison table."""
    lines = out.split("\n\n")[0].splitlines()
    pairs = [ln.split(None, 1) for ln in lines if ln.strip()]
    return {k: v for k, v in pairs if k not in ("plan", "note", "warning", "notes")}


def test_cli_short_run_exits_0_and_text_agrees_with_json(tmp_path, capsys) -> None:
    scene_path = tmp_path / "screw.usda"
    screw_scene().save(str(scene_path))
    argv = ["run", str(scene_path), "--duration", "0.002", "--quiet"]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["frames"] == 2 and data["simulated_time"] == pytest.approx(0.002, abs=2e-6)
    assert data["mean_torque"] is not None and data["torque_std"] is None
    assert main(argv) == 0
    out = capsys.readouterr().out
    text = _text_summary(out)
    from warpscrew.probes import SUMMARY_UNITS

    # units: each text line carries its key's unit instead
    shown = {k for k in data if k not in ("notes", "warnings", "comparison", "units")}
    assert set(text) == shown  # the same keys
    for key in shown:
        if key == "wall_time":
            continue  # the two runs' wall clocks
        value, unit = data[key], SUMMARY_UNITS.get(key, "")
        if isinstance(value, dict):  # overrides, versions: the same JSON
            assert json.loads(text[key]) == value, key
        elif value is None:
            assert text[key] == "null", key
        elif isinstance(value, str):
            assert text[key] == value, key
        else:
            number, _, shown_unit = text[key].partition(" ")
            assert float(number) == value, key  # every digit (repr)
            assert shown_unit == unit, key  # and its unit
    assert "note" in out and "torque_std: 1 frame, need 2" in out


def test_cli_resumed_run_continues_at_the_checkpoint_time(tmp_path, capsys) -> None:
    scene_path = tmp_path / "screw.usda"
    screw_scene().save(str(scene_path))
    ckpt = tmp_path / "run.ckpt"
    base = ["run", str(scene_path), "--quiet", "--json", "--checkpoint", str(ckpt)]
    assert main([*base, "--duration", "0.004", "--checkpoint-every", "0.004"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["run", "--resume", str(ckpt), "--duration", "0.003", "--quiet", "--json"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    dt = first["dt"]
    assert resumed["simulated_time"] == (round(0.004 / dt) + round(0.003 / dt)) * dt
    # T = 0.005 s: the first 0.004 s has frames at 0 and its end; the resumed 0.003 s adds
    # the one at T and its end at 0.007 s
    assert first["frames"] == 2 and resumed["frames"] == 4


# --------------------------------------------------------------------------------------------
# sinks
# --------------------------------------------------------------------------------------------


def test_usd_trajectory_and_recording_start_at_zero(tmp_path) -> None:
    pytest.importorskip("rerun")
    from pxr import Usd

    from warpscrew.recording import read_series

    sim = ws.Simulation(screw_scene(every_time=0.001))
    usd, rrd = tmp_path / "t.usda", tmp_path / "t.rrd"
    sim.run(0.0025, usd_trajectory=str(usd), record=str(rrd))
    t = sim.results["time"]
    stage = Usd.Stage.Open(str(usd))
    sim_time = stage.GetPrimAtPath("/Trajectory").GetAttribute("warpscrew:simTime")
    codes = sim_time.GetTimeSamples()
    assert codes == [float(i) for i in range(len(t))]  # one USD frame per probe frame
    np.testing.assert_array_equal([sim_time.Get(c) for c in codes], t)
    assert t[0] == 0.0
    frames, times, torque = read_series(rrd, "drive_torque")
    assert frames.tolist() == list(range(len(t)))
    np.testing.assert_allclose(times, t, rtol=0, atol=1e-9)  # the ns timeline
    np.testing.assert_array_equal(torque, sim.results["drive_torque"])
    with pytest.raises(ws.SceneError, match="drive_torque") as err:
        read_series(rrd, "torque")
    assert "'torque'" in str(err.value) and "kinetic_energy" in str(err.value)
