"""``Simulation(deterministic=True)``: bitwise repeatable runs.

On the GPU the only float atomics of a step are the particle-fibre node loads (and the
quasi-static contact stiffness); the deterministic mode compiles them as Warp's ordered
atomics (kernels/fibre_coupling.py, kernels/fibre.py). The expected answer of every test here
is exact identity: two runs of one scene on one device, or the ordered and the plain kernel on
the CPU (whose threads run in a fixed order), agree bit for bit, so the arrays compare with
``np.array_equal`` (zero difference), never with a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from screw_pitch import screw_pitch

import warpscrew as ws


def _cuda() -> bool:
    wp.init()
    return wp.get_cuda_device_count() > 0


def _state(sim: ws.Simulation) -> dict[str, np.ndarray]:
    """Everything a run leaves behind that a regression test would compare."""
    cp = sim.fibres
    return {
        "positions": sim.positions(),
        "velocities": sim.velocities(),
        "angular_velocities": sim.angular_velocities(),
        "fibre_nodes": sim.fibre_nodes(),
        "contact_slots": cp.slot_segment[cp.current].numpy(),
        "springs": cp.spring[cp.current].numpy(),
        "torque_series": np.asarray(sim.results["drive_torque"]),
    }


def _run(scene: ws.Scene, steps: int, **kwargs) -> tuple[ws.Simulation, dict[str, np.ndarray]]:
    sim = ws.Simulation(scene, **kwargs)
    sim.step(steps)
    return sim, _state(sim)


def _assert_bitwise(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    for key in a:
        # closed form: the same arithmetic in the same order, so |a - b| = 0 exactly
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.gpu
@pytest.mark.skipif(not _cuda(), reason="needs a CUDA device")
def test_two_gpu_runs_are_bitwise_equal() -> None:
    """Two deterministic runs of a small screw (1000 particles pressing on the fibres, 400
    steps, CUDA graphs and lagged checks as by default) on one GPU: positions, velocities,
    fibre nodes, contact springs and the drive-torque series are identical."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 20}
    )
    sim, first = _run(scene, 400, device="cuda:0", deterministic=True)
    assert "ordered" in sim.fibres._two_pass_kernels[0].key  # the ordered variant ran
    assert int((first["contact_slots"] >= 0).sum()) > 0  # particles touch the fibres
    assert len(first["torque_series"]) == 1 + 20  # t = 0, then 400 steps / 20 per frame
    _, second = _run(scene, 400, device="cuda:0", deterministic=True)
    _assert_bitwise(first, second)


def test_deterministic_changes_nothing_on_the_cpu() -> None:
    """The CPU is repeatable without the mode (its kernels run their threads in order), so
    ``deterministic=True`` is the default run, bit for bit, at one thread and at two."""
    scene = screw_pitch(count=300, every_steps=25)
    for threads in (1, 2):
        _, plain = _run(scene, 150, threads=threads)
        _, ordered = _run(scene, 150, threads=threads, deterministic=True)
        assert int((plain["contact_slots"] >= 0).sum()) > 0
        assert len(plain["torque_series"]) == 1 + 6  # t = 0, then 150 steps / 25 per frame
        _assert_bitwise(plain, ordered)


def test_ordered_contact_kernel_is_the_plain_kernel_on_the_cpu() -> None:
    """The ordered (Warp RUN_TO_RUN) variant of the two-pass contact kernel, forced on the
    CPU: it compiles (Warp accepts its atomics) and, its CPU build being the plain atomics
    in slot order, gives the one-pass run bit for bit (the two-pass kernel does:
    tests/verification/test_fibre_list.py)."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 20}
    )
    runs = []
    for ordered in (False, True):
        sim = ws.Simulation(scene, threads=1)
        sim.fibres._deterministic_cuda = ordered  # the CUDA choice, on the CPU
        sim.fibres.two_pass_contact = ordered
        assert ("ordered" in sim.fibres._two_pass_kernels[0].key) if ordered else True
        sim.step(200)
        runs.append(_state(sim))
    assert int((runs[0]["contact_slots"] >= 0).sum()) > 0
    assert len(runs[0]["torque_series"]) == 1 + 10  # t = 0, then 200 steps / 20 per frame
    _assert_bitwise(runs[0], runs[1])


def test_ordered_kernel_refuses_the_one_pass_contact() -> None:
    """With the CUDA deterministic choice the one-pass contact (unordered node loads) is
    refused with a SceneError naming the setting."""
    sim = ws.Simulation(screw_pitch(count=50), threads=1)
    sim.fibres._deterministic_cuda = True
    with pytest.raises(ws.SceneError, match="two_pass_contact"):
        sim.fibres.two_pass_contact = False
