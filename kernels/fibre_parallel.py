"""Per-node fibre advance for the GPU (``settings.fibre_kernel = "per_node"``).

The per-fibre kernel of ``kernels/fibre.py`` gives one thread a whole fibre and all the inner
steps of an outer step: ideal on the CPU (one launch, no synchronisation), but on a GPU the
default screw has only 100 fibres, so 100 threads each walk 15 inner steps x 9 nodes in
sequence and the launch is bound by the latency of their dependent memory accesses (0.79 of
1.16 ms per step on an H100, benchmarks/README.md). Here one inner step is three launches:

1. :func:`fibre_bond_kernel`, one thread per bond: the bond loads (``bond_load``) into
   per-bond arrays (no atomics: each node gathers its two bonds next, deterministically);
2. :func:`fibre_node_kernel`, one thread per node: external + bond loads in the per-fibre
   kernel's order of additions, gravity, tube-wall contact, then the translation kick-drift;
3. :func:`fibre_rotation_kernel`, one thread per fibre: the implicit rotational damping is a
   tridiagonal solve along the fibre (Thomas, sequential by nature), the orientation drift,
   the drive torque and the clamp pose (``fibre_rotate``, the per-fibre kernel's own code).

The same functions in the same order: the result is bitwise that of the per-fibre kernel
(tests/verification/test_fibre_kernel.py). 3 x 15 launches per outer step would cost more in
launch overhead than they save, so on CUDA warpscrew/fibre.py captures them once in a CUDA
graph and replays it (``settings.cuda_graphs``); the carrier's angle and rate then come from a
device array (``carrier_motion``: (1,) vec2 [rad, rad/s] at the start of the outer step),
written before each replay, instead of kernel arguments frozen into the graph.
"""

import functools

import warp as wp
from warpscrew.kernels.fibre import (
    Carrier,
    FibreLoads,
    FibreModel,
    FibreState,
    Wall,
    bond_load_of,
    bond_node_a,
    fibre_rotate,
    node_quat,
    node_translate,
    node_wall_contact,
)

wp.set_module_options({"enable_backward": False})


@wp.struct
class BondLoads:
    """Per-bond loads (n_bonds,): force on node a [N] (node b gets -force), torques on a and
    b [N m]."""

    force: wp.array(dtype=wp.vec3)
    torque_a: wp.array(dtype=wp.vec3)
    torque_b: wp.array(dtype=wp.vec3)


@wp.kernel(module="unique")
def fibre_bond_kernel(model: FibreModel, state: FibreState, bond_loads: BondLoads):
    """bond_loads <- the elastic + damping loads of every bond (one thread per bond)."""
    bond = wp.tid()
    a = bond_node_a(model, bond)
    load = bond_load_of(model, state, bond, a, node_quat(state, a), node_quat(state, a + 1))
    bond_loads.force[bond] = load.force
    bond_loads.torque_a[bond] = load.torque_a
    bond_loads.torque_b[bond] = load.torque_b


@functools.cache
def node_kernel(with_wall: bool):
    """The node kernel variant (one per value, cached): tube-wall contact compiled in or out."""

    @wp.kernel(module="unique")
    def fibre_node_kernel(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        bond_loads: BondLoads,
        dt: float,
    ):
        """Node loads F = F_ext - F_left + F_right + m g (+ wall), tau likewise [N, N m], then
        v += dt F/m, x += dt v for the free nodes (one thread per node; dt [s])."""
        i = wp.tid()
        npf = model.nodes_per_fibre
        fibre = i / npf
        k = i % npf
        segments = npf - 1
        force = loads.node_external_force[i]
        torque = loads.node_external_torque[i]
        if k > 0:  # node b of its left bond
            force = force - bond_loads.force[fibre * segments + k - 1]
            torque = torque + bond_loads.torque_b[fibre * segments + k - 1]
        if k < segments:  # node a of its right bond
            force = force + bond_loads.force[fibre * segments + k]
            torque = torque + bond_loads.torque_a[fibre * segments + k]
        loads.node_force[i] = force + model.node_mass[i] * carrier.gravity
        loads.node_torque[i] = torque
        if wp.static(with_wall):
            node_wall_contact(model, state, loads, wall, dt, i)
        if k >= model.fibre_clamped[fibre]:
            node_translate(model, state, loads, dt, i)

    return fibre_node_kernel


@wp.kernel(module="unique")
def fibre_rotation_kernel(
    model: FibreModel,
    state: FibreState,
    loads: FibreLoads,
    carrier: Carrier,
    carrier_motion: wp.array(dtype=wp.vec2),
    dt: float,
    substep: int,
    fibre_root_torque: wp.array(dtype=wp.float64),
):
    """Rotation, clamp and drive torque of inner step ``substep`` (0-based) of the outer step
    whose carrier angle and rate are carrier_motion[0] [rad, rad/s]; fibre_root_torque
    [N m] <- its torque at substep 0, += at later ones (the per-fibre kernel's sum)."""
    fibre = wp.tid()
    motion = carrier_motion[0]
    angle_end = motion[0] + motion[1] * dt * float(substep + 1)
    torque = fibre_rotate(
        model, state, loads, carrier.origin, carrier.axis, motion[1], dt, angle_end, fibre
    )
    if substep == 0:
        fibre_root_torque[fibre] = wp.float64(0.0) + torque
    else:
        fibre_root_torque[fibre] = fibre_root_torque[fibre] + torque
