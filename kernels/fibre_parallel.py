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

``settings.fibre_kernel = "per_block"`` (:func:`block_kernel`) runs the same work for all inner
steps of an outer step in *one* launch: a CUDA block per fibre, one thread per node,
``__syncthreads()`` between the phases (:func:`block_barrier`). It also splits the fibre's
rotation: the rows of the tridiagonal system and the orientation drift (quaternion exponential
and normalisation) one thread per node, only the Thomas recurrences on lane 0. Even replayed
from a graph, the 45 per-node launches of an outer step cost a few microseconds each in launch
latency; the block kernel pays that once: the default screw on an H200 ran 0.402 against 0.806
ms/step, bitwise the same (benchmarks/README.md, session 7), so ``"auto"`` picks it on CUDA.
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
    node_orientation_drift,
    node_quat,
    node_translate,
    node_wall_contact,
    root_spin,
    root_torque_and_clamp,
    rotation_row,
    rotation_solve,
)

wp.set_module_options({"enable_backward": False})


@wp.struct
class BondLoads:
    """Per-bond loads (n_bonds,): force on node a [N] (node b gets -force), torques on a and
    b [N m]."""

    force: wp.array(dtype=wp.vec3)
    torque_a: wp.array(dtype=wp.vec3)
    torque_b: wp.array(dtype=wp.vec3)


@wp.func
def bond_phase(model: FibreModel, state: FibreState, bond_loads: BondLoads, bond: int):
    """bond_loads[bond] <- the elastic + damping loads of ``bond`` (``bond_load``)."""
    a = bond_node_a(model, bond)
    load = bond_load_of(model, state, bond, a, node_quat(state, a), node_quat(state, a + 1))
    bond_loads.force[bond] = load.force
    bond_loads.torque_a[bond] = load.torque_a
    bond_loads.torque_b[bond] = load.torque_b


@wp.kernel(module="unique")
def fibre_bond_kernel(model: FibreModel, state: FibreState, bond_loads: BondLoads):
    """bond_loads <- the elastic + damping loads of every bond (one thread per bond)."""
    bond_phase(model, state, bond_loads, wp.tid())


@functools.cache
def node_phase(with_wall: bool):
    """The node phase (one ``wp.func`` per value, cached): tube-wall contact compiled in or
    out."""

    @wp.func
    def fibre_node_phase(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        bond_loads: BondLoads,
        dt: float,
        i: int,
    ):
        """Node i's loads F = F_ext - F_left + F_right + m g (+ wall), tau likewise [N, N m],
        then v += dt F/m, x += dt v if it is free (dt [s])."""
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

    return fibre_node_phase


@functools.cache
def node_kernel(with_wall: bool):
    """The node kernel variant (one per value, cached): tube-wall contact compiled in or out."""
    phase = node_phase(with_wall)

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
        """:func:`node_phase` of every node (one thread per node; dt [s])."""
        phase(model, state, loads, carrier, wall, bond_loads, dt, wp.tid())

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


# --------------------------------------------------------------------------------------------
# per block: one CUDA block per fibre, all inner steps in one launch
# --------------------------------------------------------------------------------------------


@wp.func_native("#if defined(__CUDA_ARCH__)\n__syncthreads();\n#endif\n")
def block_barrier():
    """``__syncthreads()`` on CUDA: every thread of the block waits here, and the global
    memory writes made before it are visible to the whole block after it (CUDA C++ Programming
    Guide, "Synchronization functions"). A no-op on the CPU, where one thread runs all the
    lanes of a fibre phase by phase, so the order of the phases is the same."""
    ...


@functools.cache
def block_kernel(with_wall: bool):
    """The per-block kernel variant (one per value, cached): tube-wall contact compiled in
    or out."""
    phase = node_phase(with_wall)

    @wp.kernel(module="unique")
    def fibre_block_kernel(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        bond_loads: BondLoads,
        carrier_motion: wp.array(dtype=wp.vec2),
        dt: float,
        steps: int,
        threads_per_fibre: int,
        lanes_per_thread: int,
        fibre_root_torque: wp.array(dtype=wp.float64),
    ):
        """``steps`` inner steps of length dt [s] of the per-node kernels in one launch.

        Thread t serves fibre t / threads_per_fibre and its lanes (bond and node numbers
        within the fibre) l0 .. l0 + lanes_per_thread - 1, l0 = (t % threads_per_fibre)
        lanes_per_thread. On CUDA a block is one fibre (threads_per_fibre = block size >=
        nodes per fibre, one lane per thread) and :func:`block_barrier` separates the four
        phases of each inner step: bonds (:func:`bond_phase`); nodes (:func:`node_phase`) with
        their rows of the rotation system (``rotation_row``); lane 0's sequential Thomas solve
        (``rotation_solve``), drive torque and clamp (``root_torque_and_clamp``); the nodes'
        orientation drift (``node_orientation_drift``): the pieces of ``fibre_rotate``, the
        independent ones one thread per node. On the CPU one thread takes all lanes
        (threads_per_fibre = 1). Either way each phase reads only what the previous phases
        wrote, as in the three per-node launches, so the result is bitwise theirs
        (tests/verification/test_fibre_kernel.py). fibre_root_torque [N m] <- the sum over the
        steps of the drive torque; carrier_motion[0] = (angle [rad], rate [rad/s]) at the
        start of the outer step."""
        tid = wp.tid()
        fibre = tid / threads_per_fibre
        first_lane = (tid % threads_per_fibre) * lanes_per_thread
        npf = model.nodes_per_fibre
        segments = npf - 1
        motion = carrier_motion[0]
        total = wp.float64(0.0)
        start = model.fibre_clamped[fibre]
        root_omega = root_spin(model, carrier.axis, motion[1], fibre)
        for s in range(steps):
            for offset in range(lanes_per_thread):
                k = first_lane + offset
                if k < segments:
                    bond_phase(model, state, bond_loads, fibre * segments + k)
            block_barrier()
            for offset in range(lanes_per_thread):  # node loads, translation, rotation rows
                k = first_lane + offset
                if k < npf:
                    phase(model, state, loads, carrier, wall, bond_loads, dt, fibre * npf + k)
                    if k >= start:
                        rotation_row(model, state, loads, root_omega, dt, fibre, k)
            block_barrier()
            if first_lane == 0:  # the sequential Thomas solve, then the root
                rotation_solve(model, state, loads, fibre)
                if start == 1:
                    angle_end = motion[0] + motion[1] * dt * float(s + 1)
                    total = total + root_torque_and_clamp(
                        model, state, loads, carrier.origin, carrier.axis, motion[1], angle_end,
                        fibre,
                    )  # fmt: skip
            block_barrier()
            for offset in range(lanes_per_thread):
                k = first_lane + offset
                if k >= start and k < npf:
                    node_orientation_drift(state, dt, fibre * npf + k)
            block_barrier()
        if first_lane == 0:
            fibre_root_torque[fibre] = total

    return fibre_block_kernel


def block_threads(nodes_per_fibre: int, is_cuda: bool) -> tuple[int, int]:
    """(threads per fibre, lanes per thread) of :func:`block_kernel`: on CUDA a block of whole
    warps (32 threads) with at least one thread per node; on the CPU one thread per fibre."""
    if not is_cuda:
        return 1, int(nodes_per_fibre)
    return 32 * ((int(nodes_per_fibre) + 31) // 32), 1
