"""Velocity Verlet's second half kick fused into the next step's kick-drift
(``Simulation.fuse_kicks``, kernels/integrate.py ``kick_drift_kernel``), and the neighbour
list's rebuild test done by the kick-drift (``Simulation.fuse_rebuild_test``).

Step n ends with v_n = v_{n-1/2} + (dt/2) a_n and step n + 1 starts with v_{n+1/2} = v_n +
(dt/2) a_n: the same force arrays, nothing written in between. Done in one thread of one
kernel, it is the same float operations in the same order, so every array must be *bitwise*
equal to the path that launches the two kernels; and whenever a step() call returns, or a
probe frame or a checkpoint is taken, the state is at the full step.
"""

from __future__ import annotations

import numpy as np
from screw_pitch import screw_pitch
from test_pair_list import packed_box

import warpscrew as ws


def _arrays(sim: ws.Simulation) -> dict[str, np.ndarray]:
    out = {f"state/{k}": a.numpy() for k, a in sim.state.arrays().items()}
    if sim.fibres is not None:
        fs = sim.fibres.system
        out["fibre/nodes"] = sim.fibre_nodes()
        for k, a in vars(fs).items():
            if hasattr(a, "numpy") and hasattr(a, "ptr"):
                out[f"fibre/{k}"] = a.numpy()
    return out


def _assert_bitwise(a: ws.Simulation, b: ws.Simulation) -> None:
    x, y = _arrays(a), _arrays(b)
    assert x.keys() == y.keys()
    for k in x:
        assert np.array_equal(x[k], y[k]), k  # bitwise: same operations, same order


def _pair(scene: ws.Scene) -> tuple[ws.Simulation, ws.Simulation]:
    # plain launches with host checks every step (one CPU thread would replay step graphs
    # with lagged checks by default: tests/verification/test_step_graphs.py covers those)
    fused = ws.Simulation(scene, threads=1, check_interval=1)
    apart = ws.Simulation(scene, threads=1, check_interval=1)
    apart.fuse_kicks = False
    apart.fuse_rebuild_test = False  # the rebuild test in its own launch too
    assert fused.fuse_kicks and fused.fuse_rebuild_test  # the CPU defaults (K = 1)
    return fused, apart


def test_fused_kicks_are_bitwise_the_separate_kicks_on_a_dense_packing() -> None:
    fused, apart = _pair(packed_box("full").with_overrides({"output.every_steps": 10**6}))
    launches = []
    kick = fused._k_kick_drift[True]
    original = fused.launcher.launch

    def spy(kernel, *args, **kwargs):
        launches.append(kernel is kick)
        return original(kernel, *args, **kwargs)

    fused.launcher.launch = spy
    for _ in range(3):
        fused.step(100)
        apart.step(100)
        assert not fused._kick_pending  # a step() call ends at the full step
        _assert_bitwise(fused, apart)
    assert sum(launches) == 3 * 99  # every step but the last of each call fused its kick
    assert fused.contact_count() > 0
    assert fused.rebuild_count == apart.rebuild_count > 1  # the fused test flags the same


def test_probe_frames_see_the_full_step() -> None:
    """Frames every 7 steps inside one step(60) call: a step that ends on a frame keeps its
    kick, so the sampled kinetic energy and speeds are those of the unfused run."""
    fused, apart = _pair(packed_box("half").with_overrides({"output.every_steps": 7}))
    fused.step(60)
    for _ in range(60):
        apart.step(1)
    _assert_bitwise(fused, apart)
    for key in ("kinetic_energy", "mean_speed", "contact_count"):
        assert np.array_equal(fused.results[key], apart.results[key]), key


def test_screw_pitch_with_fibres_is_bitwise() -> None:
    fused, apart = _pair(screw_pitch(count=150, every_steps=25))
    fused.step(120)
    apart.step(120)
    _assert_bitwise(fused, apart)
    t1 = np.asarray(fused.results["drive_torque"])
    t2 = np.asarray(apart.results["drive_torque"])
    assert len(t1) == 1 + 120 // 25 and np.array_equal(t1, t2)  # t = 0, then every 25 steps


def test_run_with_checkpoints_takes_them_at_full_steps(tmp_path) -> None:
    """run() advances in blocks that end on each checkpoint step, so the file holds the
    full-step state: resuming it continues bitwise as the uninterrupted run."""
    scene = packed_box("half").with_overrides({"output.every_steps": 10**6})
    whole = ws.Simulation(scene, threads=1)
    dt = whole.dt
    whole.run(90 * dt)
    staged = ws.Simulation(scene, threads=1)
    path = tmp_path / "c.wsck"
    staged.run(50 * dt, checkpoint=str(path), checkpoint_every=25 * dt)
    resumed = ws.Simulation.resume(str(path))
    assert resumed.step_count == 50
    resumed.step(40)
    assert np.array_equal(resumed.positions(), whole.positions())
    assert np.array_equal(resumed.velocities(), whole.velocities())


def test_rebuild_statistics_in_the_kick_drift_are_bitwise_their_own_launch() -> None:
    """Host checks every 16 steps read the largest displacement since the build and the
    largest step; the kick-drift can gather them (the CUDA default) instead of a separate
    kernel. One CPU thread (no race on the statistics): the same rebuild schedule and state."""
    scene = packed_box("full").with_overrides({"output.every_steps": 10**6})
    fused = ws.Simulation(scene, threads=1, check_interval=16)
    apart = ws.Simulation(scene, threads=1, check_interval=16)
    assert not fused.fuse_rebuild_test  # the CPU default with K > 1: their own launch
    fused.fuse_rebuild_test = True
    assert fused._rebuild_test == "stats"
    for _ in range(3):
        fused.step(100)
        apart.step(100)
        _assert_bitwise(fused, apart)
    assert fused.rebuild_count == apart.rebuild_count > 1
    assert fused.stale_list_steps == apart.stale_list_steps == 0


def test_fused_kicks_replayed_from_step_graphs(monkeypatch) -> None:
    """Step graphs (captured on the CPU with WARPSCREW_CPU_GRAPHS=1) hold the kick-drift
    variant and leave the kick to the host: replayed, they must give the unfused plain run."""
    monkeypatch.setenv("WARPSCREW_CPU_GRAPHS", "1")
    scene = packed_box("full").with_overrides({"output.every_steps": 30})
    graphed = ws.Simulation(scene, check_interval=8)
    plain = ws.Simulation(scene.with_overrides({"settings.cuda_graphs": False}), check_interval=8)
    plain.fuse_kicks = False
    assert graphed._step_graphs_on and not plain._step_graphs_on
    for _ in range(3):
        graphed.step(100)
        plain.step(100)
    assert len(graphed._step_graphs) >= 2
    _assert_bitwise(graphed, plain)
