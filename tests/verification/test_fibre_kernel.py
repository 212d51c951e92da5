"""The per-node and per-block fibre kernels (kernels/fibre_parallel.py, ``settings.fibre_kernel``)
against the per-fibre kernel (kernels/fibre.py).

Both run the same device functions (``bond_load``, ``node_wall_contact``, ``node_translate``,
``fibre_rotate``) with the same order of floating-point additions, so the reference is exact:
every node position, orientation, velocity and the drive torque must be bitwise equal after
many inner steps, with a tube wall (the screw) and without (free and clamped fibres, turning
carrier, gravity, external loads). On CUDA the per-node launches are replayed from a CUDA
graph, checked the same way when WARPSCREW_TEST_DEVICE=cuda:0. The per-block kernel runs the
per-node phases of all inner steps in one launch; on the CPU one thread per fibre takes the
phases in turn, on CUDA a block per fibre with a barrier between phases (benchmarks/gpu_check.py
compares it there).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import warp as wp

import warpscrew as ws
from warpscrew.errors import SceneError
from warpscrew.fibre import FibreSystem
from warpscrew.scene import Fibre, Material, Settings

wp.config.log_level = 0

DEVICE = os.environ.get("WARPSCREW_TEST_DEVICE", "cpu")
KERNELS = ("per_fibre", "per_node", "per_block")
NYLON = Material("nylon", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)


def small_screw(kernel: str, **extra) -> ws.Simulation:
    """One periodic 20-degree pitch of the default screw, 4 fibre segments, 120 particles."""
    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    over = {
        "screw.length": pitch,
        "screw.fibre_segments": 4,
        "fills.0.count": 120,
        "output.every_steps": 50,
        "settings.fibre_kernel": kernel,
    }
    over.update(extra)
    return ws.Simulation(base.with_overrides(over), device=DEVICE)


def fibre_state(fs: FibreSystem) -> list[np.ndarray]:
    return [
        fs.node_position.numpy(),
        fs.node_orientation.numpy(),
        fs.node_velocity.numpy(),
        fs.node_angular_velocity.numpy(),
        fs.node_rotation_residual.numpy(),
        fs.node_wall_spring.numpy(),
        fs.fibre_root_torque.numpy(),
    ]


@pytest.mark.parametrize("treatment", ["substep", "axial_scaled"])
def test_per_node_screw_is_bitwise_the_per_fibre_screw(treatment):
    runs = {}
    for kernel in KERNELS:
        extra = {"settings.fibre_treatment": treatment}
        if treatment == "axial_scaled":
            extra["settings.fibre_axial_stiffness_scale"] = 0.01
        sim = small_screw(kernel, **extra)
        assert sim.fibres.system.per_node == (kernel != "per_fibre")
        assert sim.fibres.system.per_block == (kernel == "per_block")
        sim.step(250)
        runs[kernel] = (
            [sim.positions(), sim.velocities(), sim.angular_velocities()]
            + fibre_state(sim.fibres.system)
            + [np.asarray(sim.results.series["drive_torque"])]
        )
    for kernel in KERNELS[1:]:
        for a, b in zip(runs["per_fibre"], runs[kernel], strict=True):
            # exact: the same functions, the same order of additions (module docstring)
            assert np.array_equal(a, b), kernel
    # the run did something: the fibres are bent against the wall and carry a torque
    assert np.abs(runs["per_fibre"][-1]).max() > 0.0


def free_and_clamped(kernel: str) -> FibreSystem:
    """A clamped carried fibre and a free one, no tube, gravity on."""
    fibres = [
        Fibre(root=(0.01, 0, 0), direction=(1, 0, 0.2), length=0.026, diameter=1e-3,
              material="nylon", damping=0.3, carrier="shaft"),
        Fibre(root=(0, 0.02, 0.01), direction=(0, 0.3, 1), length=0.02, diameter=0.8e-3,
              material="nylon", damping=0.3, clamped=False),
    ]  # fmt: skip
    return FibreSystem.from_fibres(
        fibres,
        {"nylon": NYLON},
        device=DEVICE,
        settings=Settings(fibre_kernel=kernel),
        carrier_axis=(0, 0, 1),
        gravity=(0, 0, -9.81),
    )


def test_per_node_free_and_clamped_fibres_are_bitwise_the_per_fibre_ones():
    states = {}
    for kernel in KERNELS:
        fs = free_and_clamped(kernel)
        ext = np.zeros((fs.fibre_count * fs.nodes_per_fibre, 3), dtype=np.float32)
        ext[fs.nodes_per_fibre - 1] = (0.0, 0.05, -0.02)  # a tip load on the clamped fibre
        fs.node_external_force.assign(ext)
        dt = fs.stable_dt()
        omega = 400.0 * 2.0 * math.pi / 60.0
        for step in range(40):  # outer steps of 12 inner steps, the carrier turning
            fs.advance(dt, 12, carrier_angle=omega * 12 * dt * step, carrier_omega=omega)
        states[kernel] = fibre_state(fs) + [np.array([fs.root_torque()])]
    for kernel in KERNELS[1:]:
        for a, b in zip(states["per_fibre"], states[kernel], strict=True):
            assert np.array_equal(a, b), kernel  # exact (module docstring)
    # the free fibre fell: g t^2 / 2 over 40 x 12 inner steps, to first order (no contact)
    fs = free_and_clamped("per_fibre")
    t = 40 * 12 * fs.stable_dt()
    fall = (
        states["per_fibre"][0][fs.nodes_per_fibre :, 2]
        - fs.node_position.numpy()[fs.nodes_per_fibre :, 2]
    )
    assert np.allclose(fall, -0.5 * 9.81 * t**2, rtol=1e-3)  # free fall: z - z0 = -g t^2 / 2


def test_per_node_refuses_treatments_it_does_not_implement():
    fibre = Fibre(root=(0, 0, 0), direction=(1, 0, 0), length=0.026, diameter=1e-3,
                  material="nylon")  # fmt: skip
    for settings in (
        Settings(fibre_kernel="per_node", fibre_treatment="rigid"),
        Settings(fibre_kernel="per_node", fibre_treatment="quasi_static"),
        Settings(fibre_kernel="per_block", fibre_treatment="rigid"),
    ):
        with pytest.raises(SceneError, match="fibre_kernel"):
            FibreSystem.from_fibres([fibre], {"nylon": NYLON}, device=DEVICE, settings=settings)
    # auto falls back to the per-fibre kernel there
    fs = FibreSystem.from_fibres(
        [fibre], {"nylon": NYLON}, device=DEVICE, settings=Settings(fibre_treatment="rigid")
    )
    assert not fs.per_node


PER_WARP_CHECK = """
import sys
import numpy as np
import warp as wp
wp.config.enable_cpu_blocks = True  # before any launch: the lanes of a block run as fibers
import warpscrew as ws
from screw_pitch import screw_pitch

def run(scene, steps):
    sim = ws.Simulation(scene, device="cpu", threads=1)
    sim.step(steps)
    fs = sim.fibres.system
    assert fs.per_warp == (scene.settings.fibre_kernel == "per_warp")
    torque = np.asarray(sim.results.series.get("drive_torque", []))
    arrays = [sim.positions(), fs.node_position.numpy(), fs.node_orientation.numpy(),
              fs.node_velocity.numpy(), fs.node_angular_velocity.numpy(),
              fs.fibre_root_torque.numpy(), torque]
    return arrays, sim.contact_count()

alone = ws.load_scene("flexible_screw").with_overrides({"fills.0.count": 0})
for name, scene, steps in (("fibres alone", alone, 20), ("screw pitch", screw_pitch(150), 800)):
    (a, ca), (b, cb) = (run(scene.with_overrides({"settings.fibre_kernel": k}), steps)
                        for k in ("per_block", "per_warp"))
    same = all(np.array_equal(x, y) for x, y in zip(a, b))
    print(name, "contacts", ca, cb, "bitwise", same)
"""


def test_per_warp_is_bitwise_per_block_on_cooperative_cpu_blocks():
    """The per-warp kernel's lane relay (shuffles) is lane 0's Thomas solve and the block
    kernel's memory traffic, reordered, not changed: on Warp's cooperative CPU blocks (lanes as
    fibers, ``wp.config.enable_cpu_blocks``, set in a subprocess so that no other test runs
    under it) it gives bitwise the per-block kernel's nodes, orientations, velocities and drive
    torque, for the default screw's fibres alone (tube wall, clamped roots; 20 steps = 300
    inner steps) and in a screw pitch with particles pressing on the fibres (800 steps)."""
    import subprocess
    import sys

    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([here, os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run(
        [sys.executable, "-c", PER_WARP_CHECK],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = [ln for ln in done.stdout.splitlines() if " bitwise " in ln]
    assert len(lines) == 2, done.stdout
    assert all(ln.endswith("bitwise True") for ln in lines), lines
    pitch = lines[1].split()
    assert int(pitch[3]) == int(pitch[4]) > 0  # particles touch the fibres in both runs


def test_per_warp_is_refused_off_cuda_and_past_a_warp_of_nodes():
    """The per-warp kernel trades values between the 32 lanes of a CUDA warp: a CPU device, or
    a fibre of more than 32 nodes, is refused with the setting named (its arithmetic is checked
    on a GPU by benchmarks/gpu_check.py, bitwise against per_block)."""
    fibre = Fibre(root=(0, 0, 0), direction=(1, 0, 0), length=0.026, diameter=1e-3,
                  material="nylon")  # fmt: skip
    settings = Settings(fibre_kernel="per_warp")
    settings.validate()
    if not wp.get_device(DEVICE).is_cuda:
        with pytest.raises(SceneError, match="per_warp.*CUDA devices only"):
            FibreSystem.from_fibres([fibre], {"nylon": NYLON}, device=DEVICE, settings=settings)
        return
    long_fibre = Fibre(root=(0, 0, 0), direction=(1, 0, 0), length=0.026, diameter=1e-3,
                       material="nylon", segments=40)  # fmt: skip
    with pytest.raises(SceneError, match="at most 32 nodes per fibre"):
        FibreSystem.from_fibres([long_fibre], {"nylon": NYLON}, device=DEVICE, settings=settings)


def test_fibre_kernel_setting_is_validated_and_not_hashed():
    with pytest.raises(SceneError, match="fibre_kernel"):
        Settings(fibre_kernel="gpu").validate()
    with pytest.raises(SceneError, match="cuda_graphs"):
        Settings(cuda_graphs="yes").validate()
    base = ws.load_scene("flexible_screw")
    other = base.with_overrides(
        {"settings.fibre_kernel": "per_node", "settings.cuda_graphs": "false"}
    )
    assert other.settings.cuda_graphs is False
    # execution-only settings: a checkpoint resumes under either
    assert other.content_hash() == base.content_hash()
    assert other.with_overrides({"screw.rpm": 300}).content_hash() != base.content_hash()
