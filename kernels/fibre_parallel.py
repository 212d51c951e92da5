"""Per-node fibre advance for the GPU (``settings.fibre_kernel = "per_node"``).

The per-fibre kernel of ``kernels/fibre.py`` gives one thread a whole fibre and all the inner
steps of an outer step: ideal on the CPU (one launch, no synchronisation), but on a GPU the
default screw has only 100 fibres, so 100 threads each walk 15 inner steps x 9 nodes in
sequence and the launch is bound by the latency of their dependent memory accesses (about 70 %
of a GPU step with that kernel). Here one inner step is three launches:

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
latency; the block kernel pays that once (half the per-node step on the default screw, bitwise
the same), so ``"auto"`` picks it on CUDA where a fibre does not fit the per-warp kernel.
"""

import functools

import warp as wp
from warpscrew.kernels.fibre import (
    Carrier,
    FibreLoads,
    FibreModel,
    FibreState,
    Wall,
    bond_load,
    bond_load_of,
    bond_node_a,
    carrier_pose_of,
    fibre_rotate,
    node_orientation_drift,
    node_quat,
    node_translate,
    node_wall_contact,
    orientation_drift_of,
    root_spin,
    root_torque_and_clamp,
    root_torque_of,
    rotation_row,
    rotation_row_of,
    rotation_solve,
    translate_of,
    true_orientation,
    wall_contact_of,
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


@wp.func
def node_loads_of(
    model: FibreModel,
    carrier: Carrier,
    i: int,
    external_force: wp.vec3,
    external_torque: wp.vec3,
    left_force: wp.vec3,
    left_torque_b: wp.vec3,
    right_force: wp.vec3,
    right_torque_a: wp.vec3,
):
    """Node i's loads before contact, F = F_ext - F_left + F_right + m g [N] and tau = tau_ext
    + tau_b(left) + tau_a(right) [N m], in the per-fibre kernel's order of additions; the left
    bond's loads are unused on a fibre's first node, the right bond's on its last."""
    npf = model.nodes_per_fibre
    k = i % npf
    force = external_force
    torque = external_torque
    if k > 0:  # node b of its left bond
        force = force - left_force
        torque = torque + left_torque_b
    if k < npf - 1:  # node a of its right bond
        force = force + right_force
        torque = torque + right_torque_a
    return force + model.node_mass[i] * carrier.gravity, torque


@functools.cache
def node_phase(with_wall: bool):
    """The node phase on the state arrays (one ``wp.func`` per value of ``with_wall``,
    cached: tube-wall contact compiled in or out): ``node_loads_of`` with its bonds' loads
    read from the bond arrays, ``node_wall_contact`` and ``node_translate``, the value
    functions the per-warp kernel runs on registers, in the same order."""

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
        its bonds' loads read from ``bond_loads``, then v += dt F/m, x += dt v if it is free
        (dt [s])."""
        npf = model.nodes_per_fibre
        fibre = i / npf
        k = i % npf
        segments = npf - 1
        left_force = wp.vec3(0.0)
        left_torque_b = wp.vec3(0.0)
        right_force = wp.vec3(0.0)
        right_torque_a = wp.vec3(0.0)
        if k > 0:
            left_force = bond_loads.force[fibre * segments + k - 1]
            left_torque_b = bond_loads.torque_b[fibre * segments + k - 1]
        if k < segments:
            right_force = bond_loads.force[fibre * segments + k]
            right_torque_a = bond_loads.torque_a[fibre * segments + k]
        force, torque = node_loads_of(
            model, carrier, i, loads.node_external_force[i], loads.node_external_torque[i],
            left_force, left_torque_b, right_force, right_torque_a,
        )  # fmt: skip
        loads.node_force[i] = force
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


# --------------------------------------------------------------------------------------------
# per warp: one CUDA warp per fibre, the lanes trade values through shuffles, not memory
# --------------------------------------------------------------------------------------------

WARP_LANES = 32  # a fibre per warp: at most 32 nodes (FibreSystem checks)

_LANE_SHUFFLE = """
#if defined(__CUDA_ARCH__)
return __shfl_sync(0xffffffffu, value, src_lane);
#else
// a cooperative CPU block (wp.config.enable_cpu_blocks): the lanes are fibers of one OS thread,
// taking turns at each WP_TILE_SYNC, so a static buffer serves as the warp's registers
static float lane_values[1024];
const int lane = wp::tile_thread_idx<WP_TILE_BLOCK_DIM>();
lane_values[lane] = value;
WP_TILE_SYNC();
const float out = lane_values[(lane & ~31) + (src_lane & 31)];
WP_TILE_SYNC();
return out;
#endif
"""


@wp.func_native(_LANE_SHUFFLE)
def lane_shuffle(value: float, src_lane: int) -> float:
    """``value`` as held by lane ``src_lane`` (mod 32) of this warp: CUDA ``__shfl_sync``, every
    lane of the warp taking part (call it outside divergent branches). On the CPU, with
    ``wp.config.enable_cpu_blocks`` (Warp's experimental cooperative blocks, lanes as fibers
    of one OS thread), the same through a buffer between two block barriers: how the tests
    check the per-warp kernel without a GPU."""
    ...


@wp.func
def lane_shuffle_vec3(value: wp.vec3, src_lane: int) -> wp.vec3:
    """:func:`lane_shuffle` of each component of ``value``."""
    return wp.vec3(
        lane_shuffle(value[0], src_lane),
        lane_shuffle(value[1], src_lane),
        lane_shuffle(value[2], src_lane),
    )


@wp.func
def lane_shuffle_quat(value: wp.quat, src_lane: int) -> wp.quat:
    """:func:`lane_shuffle` of each component of ``value``."""
    return wp.quat(
        lane_shuffle(value[0], src_lane),
        lane_shuffle(value[1], src_lane),
        lane_shuffle(value[2], src_lane),
        lane_shuffle(value[3], src_lane),
    )


@functools.cache
def warp_kernel(with_wall: bool):
    """The per-warp kernel variant (one per value, cached): tube-wall contact compiled in or
    out."""

    @wp.kernel(module="unique")
    def fibre_warp_kernel(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        carrier_motion: wp.array(dtype=wp.vec2),
        dt: float,
        steps: int,
        fibre_root_torque: wp.array(dtype=wp.float64),
    ):
        """``steps`` inner steps of length dt [s] of :func:`block_kernel`'s phases, a warp per
        fibre (launch fibres x 32 threads in blocks of 32: CUDA, or the CPU with cooperative
        blocks), lane k = node k and bond k, **with the fibre's state in registers**: each
        lane loads its node's state and loads once, runs all inner steps on values and stores
        them once at the end. The block kernel passes everything through global memory and
        ``__syncthreads()``; on a GPU with one warp per fibre (100 fibres, 132 SMs) every
        global round trip of its dependent phases is exposed latency. Here the lanes trade
        values through ``__shfl_sync`` only:

        - the right neighbour's position, true orientation, velocity and angular velocity
          (lane k + 1) to bond k's loads (:func:`bond_load`), each node's true orientation
          exp(residual) q formed once, by its own lane;
        - the left bond's loads F_(k-1), tau_b(k-1) from lane k - 1 to the node phase
          (``node_loads_of``, ``wall_contact_of``, ``translate_of``, ``rotation_row_of``);
        - the Thomas solve of the implicit rotational damping (``rotation_solve``) as a
          relay: in the forward sweep lane j takes (c_(j-1), d_(j-1)) from lane j - 1, forms
          den_j = diag_j - lower_j c_(j-1), c_j = upper_j / den_j, d_j = (rhs_j - lower_j
          d_(j-1)) / den_j; back substitution w_j = d_j - c_j w_(j+1) from lane j + 1. The same
          operations on the same values in the same order as lane 0's loops, one lane at a
          time. The matrix is the model's, the same in every inner step, so c_j and den_j
          are relayed once before the inner steps and each step relays only d;
        - w_1 from lane 1 to lane 0's drive torque (``root_torque_of``) and clamp pose
          (``carrier_pose_of``), beside the other lanes' orientation drift (disjoint nodes).

        The same functions on the same values in the same order as the block kernel: the
        result is bitwise its own (on the CPU: tests/verification/test_fibre_kernel.py; on
        CUDA: benchmarks/gpu_check.py ``fibres_alone``, ``small_screw``). Nothing is stored
        inside the loop, so the model's constant arrays stay in cache. fibre_root_torque
        [N m] <- the sum over the steps of the drive torque; carrier_motion[0] = (angle
        [rad], rate [rad/s]) at the start of the outer step."""
        tid = wp.tid()
        fibre = tid / WARP_LANES
        k = tid % WARP_LANES
        npf = model.nodes_per_fibre
        segments = npf - 1
        node = k < npf  # lanes past the fibre's last node read it, trade zeros, store nothing
        i = fibre * npf + wp.min(k, segments)
        bond = fibre * segments + wp.min(k, segments - 1)
        motion = carrier_motion[0]
        total = wp.float64(0.0)
        start = model.fibre_clamped[fibre]
        root_omega = root_spin(model, carrier.axis, motion[1], fibre)
        solved = k >= start and node  # lanes with a row in the rotation system
        lower = float(0.0)
        upper = float(0.0)
        if solved and k > start:  # the left bond, k - 1 (bond is clamped on the last lane)
            lower = -model.bond_damping_rotation[fibre * segments + k - 1]
        if solved and k < segments:
            upper = -model.bond_damping_rotation[bond]
        # the Thomas factors of the implicit rotational damping: the system's matrix is the
        # model's (diagonal I/dt + the bonds' damping, off-diagonals -damping), the same in
        # every inner step, so the relay forms den_j = diag_j - lower_j c_(j-1) and c_j =
        # upper_j / den_j once; each inner step relays only d (the same values as forming
        # them there, so the result stays bitwise the block kernel's)
        diag = float(0.0)
        if solved:  # (lanes past the fibre's nodes have no row)
            diag, unused_rhs = rotation_row_of(
                model, wp.vec3(0.0), dt, fibre, k, wp.vec3(0.0), wp.vec3(0.0)
            )
        c = float(0.0)  # forward sweep, lane j in round j
        denom = float(1.0)
        for j in range(start, npf):
            previous_c = lane_shuffle(c, j - 1)
            if k == j and solved:
                if j == start:
                    previous_c = 0.0
                denom = diag - lower * previous_c
                c = upper / denom
        # the node's state and loads, in registers over the inner steps
        position = state.node_position[i]
        position_residual = state.node_position_residual[i]
        orientation = state.node_orientation[i]
        rotation_residual = state.node_rotation_residual[i]
        velocity = state.node_velocity[i]
        angular_velocity = state.node_angular_velocity[i]
        spring = state.node_wall_spring[i]
        external_force = loads.node_external_force[i]
        external_torque = loads.node_external_torque[i]
        force = loads.node_force[i]
        torque = loads.node_torque[i]
        wall_force = loads.node_wall_force[i]
        for s in range(steps):
            q = true_orientation(rotation_residual, orientation)
            right_position = lane_shuffle_vec3(position, k + 1)
            right_q = lane_shuffle_quat(q, k + 1)
            right_velocity = lane_shuffle_vec3(velocity, k + 1)
            right_angular_velocity = lane_shuffle_vec3(angular_velocity, k + 1)
            bond_force = wp.vec3(0.0)
            bond_torque_a = wp.vec3(0.0)
            bond_torque_b = wp.vec3(0.0)
            if k < segments:
                load = bond_load(
                    position, q, velocity, angular_velocity,
                    right_position, right_q, right_velocity, right_angular_velocity,
                    model.bond_rest_length[bond], model.bond_stiffness_translation[bond],
                    model.bond_damping_translation[bond], model.bond_stiffness_rotation[bond],
                )  # fmt: skip
                bond_force = load.force
                bond_torque_a = load.torque_a
                bond_torque_b = load.torque_b
            left_force = lane_shuffle_vec3(bond_force, k - 1)
            left_torque_b = lane_shuffle_vec3(bond_torque_b, k - 1)
            rhs = wp.vec3(0.0)
            if node:
                force, torque = node_loads_of(
                    model, carrier, i, external_force, external_torque,
                    left_force, left_torque_b, bond_force, bond_torque_a,
                )  # fmt: skip
                if wp.static(with_wall):
                    spring, wall_force, force, torque = wall_contact_of(
                        model, wall, dt, i, position, velocity, angular_velocity, spring,
                        force, torque,
                    )  # fmt: skip
                if k >= start:
                    velocity, position, position_residual = translate_of(
                        model, dt, i, force, velocity, position, position_residual
                    )
                if solved:
                    unused_diag, rhs = rotation_row_of(
                        model, root_omega, dt, fibre, k, angular_velocity, torque
                    )
            d = wp.vec3(0.0)  # forward sweep (c and den formed above), lane j in round j
            for j in range(start, npf):
                previous_d = lane_shuffle_vec3(d, j - 1)
                if k == j:
                    if j == start:
                        previous_d = wp.vec3(0.0)
                    d = (rhs - lower * previous_d) / denom
            w = wp.vec3(0.0)  # back substitution, lane j in round npf - 1 - j + start
            for jj in range(start, npf):
                j = npf - 1 - jj + start
                w_next = lane_shuffle_vec3(w, j + 1)
                if k == j:
                    if j == npf - 1:
                        w_next = wp.vec3(0.0)
                    w = d - c * w_next  # c = 0 on the last node
            if solved:
                angular_velocity = w
            w_1 = lane_shuffle_vec3(w, 1)
            if k == 0 and start == 1:
                angle_end = motion[0] + motion[1] * dt * float(s + 1)
                total = total + root_torque_of(
                    model, carrier.origin, carrier.axis, motion[1], fibre, w_1, position,
                    force, torque,
                )  # fmt: skip
                position, orientation, velocity, angular_velocity = carrier_pose_of(
                    model, carrier.origin, carrier.axis, motion[1], angle_end, i
                )
                position_residual = wp.vec3(0.0)
                rotation_residual = wp.vec3(0.0)
            if solved:
                orientation, rotation_residual = orientation_drift_of(
                    dt, orientation, rotation_residual, angular_velocity
                )
        if node:
            state.node_position[i] = position
            state.node_position_residual[i] = position_residual
            state.node_orientation[i] = orientation
            state.node_rotation_residual[i] = rotation_residual
            state.node_velocity[i] = velocity
            state.node_angular_velocity[i] = angular_velocity
            state.node_wall_spring[i] = spring
            loads.node_force[i] = force
            loads.node_torque[i] = torque
            loads.node_wall_force[i] = wall_force
        if k == 0:
            fibre_root_torque[fibre] = total

    return fibre_warp_kernel
