"""A real run recorded to .rrd: the recorded torque series is the one in sim.results."""

from __future__ import annotations

import numpy as np

import warpscrew as ws
from warpscrew.analytic.paper import paper_scene
from warpscrew.recording import read_series


def test_recorded_torque_equals_results(tmp_path) -> None:
    scene = paper_scene(spiral_angle_deg=30.0, length=0.05).with_overrides(
        {"time_step.dt": 1e-5, "output.every_steps": 20}
    )
    sim = ws.Simulation(scene)
    path = tmp_path / "run.rrd"
    sim.run(duration=1e-3, record=str(path))
    frames, times, torque = read_series(path, "drive_torque")
    expected = sim.results["drive_torque"]
    # exact: the recorder logs the float64 values the probes appended
    assert len(expected) == 1 + 100 // 20  # t = 0, then every 20 of the 100 steps
    np.testing.assert_array_equal(torque, expected)
    np.testing.assert_allclose(times, sim.results["time"], atol=1e-9)  # ns timeline
