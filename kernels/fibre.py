"""Flexible fibres as geometrically exact bonded rods (discrete Cosserat rods).

Model
-----
A fibre is a chain of nodes i with position x_i [m] and orientation quaternion q_i (body z along
the fibre). Node index = fibre * nodes_per_fibre + k; bond index = fibre * segments + k joins
nodes k and k + 1 of that fibre. For bond (a, b) with rest length L0 (rest relative rotation
identity: fibres are straight at rest):

* relative rotation  theta = log(conj(q_a) q_b)  (rotation vector, frame of a = frame of b);
  mid-rotation       q_m   = q_a exp(theta / 2);
* stretch/shear      eps   = R(q_m)^T (x_b - x_a) - L0 e_z     [m]
* force on a         F     = R(q_m) (K eps + C_t u),  K = diag(k_s, k_s, EA/L0), k_s = kappa G A/L0
  with the strain rate u = R(q_m)^T (v_b - v_a - w_m x d), w_m = (w_a + w_b)/2, d = x_b - x_a;
  force on b is -F; the couple of the shear force: torque 1/2 d x F on each node, so linear and
  angular momentum balance exactly: x_a x F - x_b x F + d x F = 0;
* bending/twist      M     = R(q_m) diag(EI, EI, GJ)/L0 theta;  torque +M on a, -M on b.

Large rotations are exact (the strains are objective: a rigid motion of the bond leaves eps, theta
and u unchanged). Rotational bond damping (isotropic coefficient c_r per bond, on w_b - w_a) is
applied implicitly by a per-fibre tridiagonal (Thomas) solve, so it does not limit the time step.

Conventions: arrays are flat over all fibres; the root node (k = 0) of a clamped fibre is
kinematic and follows the carrier (rotation by angle phi about an axis through an origin).
"""

import functools
from typing import Any

import warp as wp
from warpscrew.kernels.contact_law import hertz_mindlin
from warpscrew.kernels.particle_contact import PairParams
from warpscrew.kernels.precision import image_position, segment_offset, segment_parameter

# no adjoints needed; also keeps Warp quiet about loop-carried variables in the per-fibre loops
wp.set_module_options({"enable_backward": False})

# --------------------------------------------------------------------------------------------
# rotation helpers
# --------------------------------------------------------------------------------------------


@wp.func
def quat_log(q: wp.quat) -> wp.vec3:
    """Rotation vector [rad] of unit quaternion q (shortest rotation, angle in [0, pi])."""
    v = wp.vec3(q[0], q[1], q[2])
    w = q[3]
    if w < 0.0:
        v = -v
        w = -w
    s = wp.length(v)
    if s < 1.0e-7:
        return 2.0 * v  # angle ~ 2 s, to second order
    return v * (2.0 * wp.atan2(s, w) / s)


@wp.func
def quat_exp(rotation: wp.vec3) -> wp.quat:
    """Unit quaternion of rotation vector ``rotation`` [rad] (exact exponential map)."""
    angle = wp.length(rotation)
    if angle < 1.0e-12:
        return wp.normalize(wp.quat(0.5 * rotation[0], 0.5 * rotation[1], 0.5 * rotation[2], 1.0))
    return wp.quat_from_axis_angle(rotation / angle, angle)


@wp.struct
class BondLoad:
    """Loads of one bond: force on node a (node b gets -force) [N], torques on a and b [N m]."""

    force: wp.vec3
    torque_a: wp.vec3
    torque_b: wp.vec3


@wp.func
def bond_load(
    x_a: wp.vec3,
    q_a: wp.quat,
    v_a: wp.vec3,
    w_a: wp.vec3,
    x_b: wp.vec3,
    q_b: wp.quat,
    v_b: wp.vec3,
    w_b: wp.vec3,
    rest_length: float,
    stiffness_translation: wp.vec3,
    damping_translation: wp.vec3,
    stiffness_rotation: wp.vec3,
) -> BondLoad:
    """Elastic + translational damping loads of one bond (see module docstring).

    stiffness_translation (k_s, k_s, EA/L0) [N/m]; damping_translation [N s/m] per body axis;
    stiffness_rotation (EI, EI, GJ)/L0 [N m/rad].
    """
    theta = quat_log(wp.quat_inverse(q_a) * q_b)
    q_m = q_a * quat_exp(0.5 * theta)
    d = x_b - x_a
    eps = wp.quat_rotate_inv(q_m, d) - wp.vec3(0.0, 0.0, rest_length)
    w_m = 0.5 * (w_a + w_b)
    u = wp.quat_rotate_inv(q_m, v_b - v_a - wp.cross(w_m, d))
    f_body = wp.cw_mul(stiffness_translation, eps) + wp.cw_mul(damping_translation, u)
    force = wp.quat_rotate(q_m, f_body)
    moment = wp.quat_rotate(q_m, wp.cw_mul(stiffness_rotation, theta))
    couple = 0.5 * wp.cross(d, force)
    result = BondLoad()
    result.force = force
    result.torque_a = couple + moment
    result.torque_b = couple - moment
    return result


@wp.func
def bond_energy(
    x_a: wp.vec3,
    q_a: wp.quat,
    x_b: wp.vec3,
    q_b: wp.quat,
    rest_length: float,
    stiffness_translation: wp.vec3,
    stiffness_rotation: wp.vec3,
) -> float:
    """Strain energy of one bond [J]: 1/2 eps^T K eps + 1/2 theta^T C theta."""
    theta = quat_log(wp.quat_inverse(q_a) * q_b)
    q_m = q_a * quat_exp(0.5 * theta)
    eps = wp.quat_rotate_inv(q_m, x_b - x_a) - wp.vec3(0.0, 0.0, rest_length)
    return 0.5 * (
        wp.dot(eps, wp.cw_mul(stiffness_translation, eps))
        + wp.dot(theta, wp.cw_mul(stiffness_rotation, theta))
    )


@wp.func
def carrier_point(origin: wp.vec3, rotation: wp.quat, rest_point: wp.vec3) -> wp.vec3:
    """A rest point [m] moved with the carrier rotation about an axis through ``origin``."""
    return origin + wp.quat_rotate(rotation, rest_point - origin)


# --------------------------------------------------------------------------------------------
# per-node and per-fibre pieces (funcs), composed by the advance kernels below
# --------------------------------------------------------------------------------------------


@wp.struct
class FibreModel:
    """Constant model arrays. Node arrays (n_nodes,): node_mass [kg], node_inertia [kg m^2]
    (isotropic), node_radius [m]; bond arrays (n_bonds,): bond_rest_length [m],
    bond_stiffness_translation (k_s, k_s, EA/L0) [N/m], bond_damping_translation [N s/m],
    bond_stiffness_rotation (EI, EI, GJ)/L0 [N m/rad], bond_damping_rotation [N m s/rad];
    fibre arrays (n_fibres,): fibre_clamped, fibre_carried (0/1), the rest root pose."""

    nodes_per_fibre: int
    node_mass: wp.array(dtype=float)
    node_inertia: wp.array(dtype=float)
    node_radius: wp.array(dtype=float)
    node_rest_position: wp.array(dtype=wp.vec3)
    node_rest_orientation: wp.array(dtype=wp.quat)
    bond_rest_length: wp.array(dtype=float)
    bond_stiffness_translation: wp.array(dtype=wp.vec3)
    bond_damping_translation: wp.array(dtype=wp.vec3)
    bond_stiffness_rotation: wp.array(dtype=wp.vec3)
    bond_damping_rotation: wp.array(dtype=float)
    fibre_clamped: wp.array(dtype=int)
    fibre_carried: wp.array(dtype=int)


@wp.struct
class FibreState:
    """Node state (n_nodes,): position [m], orientation, velocity [m/s], angular velocity
    [rad/s] (world); node_wall_spring [m] the wall-contact tangential history.

    float32 with compensation: inner steps are ~1e-7 s, so v dt falls below half an ulp of x
    near equilibrium and a plain update stalls. node_position_residual is the Kahan
    compensation of the position sum; node_rotation_residual [rad] (world) accumulates w dt
    and is folded into node_orientation once it exceeds ROTATION_FOLD (true orientation =
    exp(residual) orientation)."""

    node_position: wp.array(dtype=wp.vec3)
    node_position_residual: wp.array(dtype=wp.vec3)
    node_orientation: wp.array(dtype=wp.quat)
    node_rotation_residual: wp.array(dtype=wp.vec3)
    node_velocity: wp.array(dtype=wp.vec3)
    node_angular_velocity: wp.array(dtype=wp.vec3)
    node_wall_spring: wp.array(dtype=wp.vec3)


@wp.struct
class FibreLoads:
    """Per-node loads: external (engine, held over the substeps) and working arrays."""

    node_external_force: wp.array(dtype=wp.vec3)
    node_external_torque: wp.array(dtype=wp.vec3)
    node_force: wp.array(dtype=wp.vec3)
    node_torque: wp.array(dtype=wp.vec3)
    node_wall_force: wp.array(dtype=wp.vec3)
    scratch_c: wp.array(dtype=float)
    scratch_d: wp.array(dtype=wp.vec3)


@wp.struct
class Carrier:
    """Rotation of the clamp carrier about ``axis`` (unit) through ``origin`` [m]: angle at the
    start of the outer step [rad] and rate [rad/s]; gravity [m/s^2] rides along."""

    origin: wp.vec3
    axis: wp.vec3
    angle: float
    omega: float
    gravity: wp.vec3


@wp.struct
class Wall:
    """Inside of a cylinder (origin, unit axis, radius, length [m]) and Hertz-Mindlin pair
    properties (E*, G* [Pa], damping ratio, friction)."""

    origin: wp.vec3
    axis: wp.vec3
    radius: float
    length: float
    effective_youngs: float
    effective_shear: float
    damping_ratio: float
    friction: float


@wp.struct
class SegmentLoads:
    """Fibre-fibre contact loads per segment (n_segments,), written by
    ``kernels/fibre_contact.py``: force [N] and torque [N m] on the segment's node a and node b.
    Empty arrays (never read) when the contact is compiled out."""

    force_a: wp.array(dtype=wp.vec3)
    force_b: wp.array(dtype=wp.vec3)
    torque_a: wp.array(dtype=wp.vec3)
    torque_b: wp.array(dtype=wp.vec3)


ROTATION_FOLD = wp.constant(1.0e-5)


@wp.func
def true_orientation(rotation_residual: wp.vec3, orientation: wp.quat) -> wp.quat:
    """True orientation exp(rotation residual [rad]) * stored orientation (FibreState)."""
    return quat_exp(rotation_residual) * orientation


@wp.func
def node_quat(state: FibreState, i: int) -> wp.quat:
    """True orientation of node i (:func:`true_orientation`)."""
    return true_orientation(state.node_rotation_residual[i], state.node_orientation[i])


@wp.func
def bond_node_a(model: FibreModel, bond: int) -> int:
    """Node index of end a of ``bond`` (fibre * segments + k joins nodes k, k + 1)."""
    segments = model.nodes_per_fibre - 1
    return (bond / segments) * model.nodes_per_fibre + bond % segments


@wp.func
def bond_load_of(
    model: FibreModel, state: FibreState, bond: int, a: int, q_a: wp.quat, q_b: wp.quat
) -> BondLoad:
    """:func:`bond_load` of ``bond`` between nodes a and a + 1, whose true orientations
    (:func:`node_quat`) the caller passes (the per-fibre walk computes each once)."""
    return bond_load(
        state.node_position[a],
        q_a,
        state.node_velocity[a],
        state.node_angular_velocity[a],
        state.node_position[a + 1],
        q_b,
        state.node_velocity[a + 1],
        state.node_angular_velocity[a + 1],
        model.bond_rest_length[bond],
        model.bond_stiffness_translation[bond],
        model.bond_damping_translation[bond],
        model.bond_stiffness_rotation[bond],
    )


@wp.func
def fibre_bond_loads(model: FibreModel, state: FibreState, loads: FibreLoads, fibre: int):
    """All nodes of fibre ``fibre``: external loads + the loads of their (up to two) bonds
    [N, N m] (gravity and contacts are added by the caller).

    One thread owns the whole fibre, so each bond is evaluated once, walking root to tip, and
    each node orientation exp(residual) q once (node_quat); node k gets its left bond's load
    before its right one's, F_k = F_ext - F_(k-1,k) + F_(k,k+1), the same order of additions as
    evaluating both bonds per node, so results are bitwise unchanged (fibre advance 4.3 -> see
    benchmarks/README.md)."""
    npf = model.nodes_per_fibre
    base = fibre * npf
    segments = npf - 1
    for k in range(npf):
        i = base + k
        loads.node_force[i] = loads.node_external_force[i]
        loads.node_torque[i] = loads.node_external_torque[i]
    q_a = node_quat(state, base)
    for k in range(segments):
        i = base + k
        b = fibre * segments + k
        q_b = node_quat(state, i + 1)
        load = bond_load_of(model, state, b, i, q_a, q_b)
        loads.node_force[i] = loads.node_force[i] + load.force
        loads.node_torque[i] = loads.node_torque[i] + load.torque_a
        loads.node_force[i + 1] = loads.node_force[i + 1] - load.force
        loads.node_torque[i + 1] = loads.node_torque[i + 1] + load.torque_b
        q_a = q_b


@wp.func
def wall_contact_of(
    model: FibreModel,
    wall: Wall,
    dt: float,
    i: int,
    position: wp.vec3,
    velocity: wp.vec3,
    angular_velocity: wp.vec3,
    spring: wp.vec3,
    force: wp.vec3,
    torque: wp.vec3,
):
    """Hertz-Mindlin contact of node sphere i (radius r) with the inside of the tube, on
    values: node i at ``position`` [m] with ``velocity`` [m/s], ``angular_velocity`` [rad/s],
    tangential history ``spring`` [m] and its loads so far ``force`` [N], ``torque`` [N m].
    Returns (spring, wall force, force, torque) after the contact: the history zeroed and the
    loads unchanged where the contact is open.

    For a straight capsule inside a cylinder the deepest points are its end spheres, so node
    spheres are exact. Overlap delta = |rho| + r - R (rho: radial offset from the axis);
    normal n = -rho/|rho| (wall -> node); R* = r R/(R - r) (sphere in a concave cylinder);
    m* = node mass; contact point x - r n.
    """
    r = model.node_radius[i]
    h = wp.dot(position - wall.origin, wall.axis)
    rho = position - wall.origin - h * wall.axis
    s = wp.length(rho)
    overlap = s + r - wall.radius
    spring_out = wp.vec3(0.0)
    wall_force = wp.vec3(0.0)
    force_out = force
    torque_out = torque
    if not (overlap <= 0.0 or h < 0.0 or h > wall.length or s < 1.0e-12):
        normal = -rho / s
        arm = -r * normal  # node centre -> contact point
        relative_velocity = velocity + wp.cross(angular_velocity, arm)
        effective_radius = r * wall.radius / (wall.radius - r)
        c = hertz_mindlin(
            overlap,
            normal,
            relative_velocity,
            spring,
            effective_radius,
            model.node_mass[i],
            wall.effective_youngs,
            wall.effective_shear,
            wall.damping_ratio,
            wall.friction,
            dt,
        )
        spring_out = c.spring
        wall_force = c.force
        force_out = force + c.force
        torque_out = torque + wp.cross(arm, c.force)
    return spring_out, wall_force, force_out, torque_out


@wp.func
def node_wall_contact(
    model: FibreModel, state: FibreState, loads: FibreLoads, wall: Wall, dt: float, i: int
):
    """:func:`wall_contact_of` node i: adds to its loads and updates its tangential history
    (zeroed when the contact opens)."""
    spring, wall_force, force, torque = wall_contact_of(
        model, wall, dt, i,
        state.node_position[i], state.node_velocity[i], state.node_angular_velocity[i],
        state.node_wall_spring[i], loads.node_force[i], loads.node_torque[i],
    )  # fmt: skip
    state.node_wall_spring[i] = spring
    loads.node_wall_force[i] = wall_force
    loads.node_force[i] = force
    loads.node_torque[i] = torque


@wp.func
def translate_of(
    model: FibreModel,
    dt: float,
    i: int,
    force: wp.vec3,
    velocity: wp.vec3,
    position: wp.vec3,
    position_residual: wp.vec3,
):
    """Kick-drift of node i's translation on values: v += dt F/m; x += dt v, the sum
    Kahan-compensated (FibreState); F [N], v [m/s], x [m]. Returns (v, x, residual)."""
    v = velocity + force * (dt / model.node_mass[i])
    y = v * dt - position_residual
    t = position + y
    return v, t, (t - position) - y


@wp.func
def node_translate(model: FibreModel, state: FibreState, loads: FibreLoads, dt: float, i: int):
    """:func:`translate_of` node i."""
    v, x, residual = translate_of(
        model, dt, i, loads.node_force[i], state.node_velocity[i], state.node_position[i],
        state.node_position_residual[i],
    )  # fmt: skip
    state.node_velocity[i] = v
    state.node_position_residual[i] = residual
    state.node_position[i] = x


@wp.func
def root_spin(
    model: FibreModel, carrier_axis: wp.vec3, carrier_omega: float, fibre: int
) -> wp.vec3:
    """Angular velocity of fibre ``fibre``'s kinematic root [rad/s]: the carrier's if carried."""
    if model.fibre_carried[fibre] != 0:
        return carrier_omega * carrier_axis
    return wp.vec3(0.0)


@wp.func
def rotation_row_of(
    model: FibreModel,
    root_omega: wp.vec3,
    dt: float,
    fibre: int,
    k: int,
    angular_velocity: wp.vec3,
    torque: wp.vec3,
):
    """Row k of the implicit rotational-damping system of ``fibre`` (see :func:`fibre_rotate`)
    on values: returns the diagonal (I/dt + c_left + c_right) [N m s] and the right-hand side
    (I/dt) w + tau (+ c_left w_root next to a kinematic root) [N m] of node i = fibre *
    nodes_per_fibre + k, given its angular velocity w [rad/s] and torque tau [N m]."""
    segments = model.nodes_per_fibre - 1
    i = fibre * model.nodes_per_fibre + k
    diag = model.node_inertia[i] / dt
    rhs = diag * angular_velocity + torque
    if k > 0:
        c_left = model.bond_damping_rotation[fibre * segments + k - 1]
        diag = diag + c_left
        if k == model.fibre_clamped[fibre]:
            rhs = rhs + c_left * root_omega  # kinematic neighbour
    if k < segments:
        diag = diag + model.bond_damping_rotation[fibre * segments + k]
    return diag, rhs


@wp.func
def rotation_row(
    model: FibreModel,
    state: FibreState,
    loads: FibreLoads,
    root_omega: wp.vec3,
    dt: float,
    fibre: int,
    k: int,
):
    """:func:`rotation_row_of` node i = fibre * nodes_per_fibre + k into loads.scratch_c[i]
    (diagonal) and loads.scratch_d[i] (right-hand side). Rows are independent: the per-block
    kernel forms them one thread per node."""
    i = fibre * model.nodes_per_fibre + k
    diag, rhs = rotation_row_of(
        model, root_omega, dt, fibre, k, state.node_angular_velocity[i], loads.node_torque[i]
    )
    loads.scratch_c[i] = diag
    loads.scratch_d[i] = rhs


@wp.func
def rotation_solve(model: FibreModel, state: FibreState, loads: FibreLoads, fibre: int):
    """Thomas solve of the rows :func:`rotation_row` left in scratch_c / scratch_d: the forward
    sweep overwrites them with c_k = upper_k / den_k and d_k = (rhs_k - lower_k d_(k-1)) /
    den_k, den_k = diag_k - lower_k c_(k-1); back substitution w_k = d_k - c_k w_(k+1) into
    node_angular_velocity [rad/s]. Sequential along the fibre (one thread)."""
    npf = model.nodes_per_fibre
    base = fibre * npf
    segments = npf - 1
    start = model.fibre_clamped[fibre]  # 1: node 0 is kinematic
    previous_c = float(0.0)  # forward sweep
    previous_d = wp.vec3(0.0)
    for k in range(start, npf):
        i = base + k
        lower = float(0.0)
        upper = float(0.0)
        if k > start:
            lower = -model.bond_damping_rotation[fibre * segments + k - 1]
        if k < segments:
            upper = -model.bond_damping_rotation[fibre * segments + k]
        denom = loads.scratch_c[i] - lower * previous_c
        previous_c = upper / denom
        previous_d = (loads.scratch_d[i] - lower * previous_d) / denom
        loads.scratch_c[i] = previous_c
        loads.scratch_d[i] = previous_d
    w_next = wp.vec3(0.0)  # back substitution
    for kk in range(start, npf):
        i = base + npf - 1 - kk + start
        w = loads.scratch_d[i] - loads.scratch_c[i] * w_next  # scratch_c = 0 on the last node
        state.node_angular_velocity[i] = w
        w_next = w


@wp.func
def orientation_drift_of(
    dt: float, orientation: wp.quat, rotation_residual: wp.vec3, angular_velocity: wp.vec3
):
    """q <- exp(w dt) q on values, through the rotation residual [rad] (folded into the stored
    orientation, normalised, once it exceeds ROTATION_FOLD). Returns (orientation, residual)."""
    r = rotation_residual + angular_velocity * dt
    q = orientation
    if wp.length(r) > ROTATION_FOLD:
        q = wp.normalize(quat_exp(r) * orientation)
        r = wp.vec3(0.0)
    return q, r


@wp.func
def node_orientation_drift(state: FibreState, dt: float, i: int):
    """:func:`orientation_drift_of` node i."""
    q, r = orientation_drift_of(
        dt, state.node_orientation[i], state.node_rotation_residual[i],
        state.node_angular_velocity[i],
    )  # fmt: skip
    state.node_orientation[i] = q
    state.node_rotation_residual[i] = r


@wp.func
def carrier_pose_of(
    model: FibreModel,
    carrier_origin: wp.vec3,
    carrier_axis: wp.vec3,
    carrier_omega: float,
    angle: float,
    i: int,
):
    """Node i at its rest pose carried to the carrier angle ``angle`` [rad] about
    ``carrier_axis`` through ``carrier_origin``, moving with the carrier's rate
    ``carrier_omega`` [rad/s]; at its rest pose, at rest, if its fibre is not carried. Returns
    (position [m], orientation, velocity [m/s], angular velocity [rad/s]); both residuals of
    such a pose are zero. The clamped root of every fibre and every node of a rigid fibre are
    set this way."""
    position = model.node_rest_position[i]
    orientation = model.node_rest_orientation[i]
    velocity = wp.vec3(0.0)
    omega = wp.vec3(0.0)
    if model.fibre_carried[i / model.nodes_per_fibre] != 0:
        rotation = wp.quat_from_axis_angle(carrier_axis, angle)
        position = carrier_point(carrier_origin, rotation, model.node_rest_position[i])
        omega = carrier_omega * carrier_axis
        orientation = wp.normalize(rotation * model.node_rest_orientation[i])
        velocity = wp.cross(omega, position - carrier_origin)
    return position, orientation, velocity, omega


@wp.func
def node_carrier_pose(
    model: FibreModel,
    state: FibreState,
    carrier_origin: wp.vec3,
    carrier_axis: wp.vec3,
    carrier_omega: float,
    angle: float,
    i: int,
):
    """:func:`carrier_pose_of` into node i's state (its residuals zeroed)."""
    position, orientation, velocity, omega = carrier_pose_of(
        model, carrier_origin, carrier_axis, carrier_omega, angle, i
    )
    state.node_position[i] = position
    state.node_position_residual[i] = wp.vec3(0.0)
    state.node_rotation_residual[i] = wp.vec3(0.0)
    state.node_orientation[i] = orientation
    state.node_velocity[i] = velocity
    state.node_angular_velocity[i] = omega


@wp.func
def root_torque_of(
    model: FibreModel,
    carrier_origin: wp.vec3,
    carrier_axis: wp.vec3,
    carrier_omega: float,
    fibre: int,
    w_1: wp.vec3,
    root_position: wp.vec3,
    root_force: wp.vec3,
    root_torque: wp.vec3,
) -> wp.float64:
    """Drive torque of clamped fibre ``fibre`` on values, T = -axis . ((x_0 - o) x F_0 + tau_0
    + c_root (w_1 - w_root)) [N m] (float64): x_0 [m], F_0 [N], tau_0 [N m] of the root node
    and node 1's solved angular velocity w_1 [rad/s]."""
    c_root = model.bond_damping_rotation[fibre * (model.nodes_per_fibre - 1)]
    w_rel = w_1 - root_spin(model, carrier_axis, carrier_omega, fibre)
    tau = root_torque + c_root * w_rel
    arm = root_position - carrier_origin
    return -wp.float64(wp.dot(carrier_axis, wp.cross(arm, root_force) + tau))


@wp.func
def root_torque_and_clamp(
    model: FibreModel,
    state: FibreState,
    loads: FibreLoads,
    carrier_origin: wp.vec3,
    carrier_axis: wp.vec3,
    carrier_omega: float,
    angle_end: float,
    fibre: int,
) -> wp.float64:
    """Drive torque of clamped fibre ``fibre`` after its rotation solve, T = -axis . ((x_0 - o)
    x F_0 + tau_0 + c_root (w_1 - w_root)) [N m] (float64), then its root set to the clamp pose
    at ``angle_end`` [rad] (:func:`node_carrier_pose`); :func:`root_torque_of` on the
    stored values."""
    base = fibre * model.nodes_per_fibre
    torque = root_torque_of(
        model, carrier_origin, carrier_axis, carrier_omega, fibre,
        state.node_angular_velocity[base + 1], state.node_position[base],
        loads.node_force[base], loads.node_torque[base],
    )  # fmt: skip
    node_carrier_pose(model, state, carrier_origin, carrier_axis, carrier_omega, angle_end, base)
    return torque


@wp.func
def fibre_rotate(
    model: FibreModel,
    state: FibreState,
    loads: FibreLoads,
    carrier_origin: wp.vec3,
    carrier_axis: wp.vec3,
    carrier_omega: float,
    dt: float,
    angle_end: float,
    fibre: int,
) -> wp.float64:
    """The rotation half of :func:`fibre_integrate` for fibre ``fibre`` (its translations
    already advanced): implicit-damping Thomas solve (:func:`rotation_row`,
    :func:`rotation_solve`), orientation drift (:func:`node_orientation_drift`), drive torque
    and the clamp pose at ``angle_end`` [rad] (:func:`root_torque_and_clamp`); returns the
    drive torque [N m] (float64). The per-block kernel (kernels/fibre_parallel.py) runs the
    same pieces, the rows and the drift one thread per node."""
    npf = model.nodes_per_fibre
    base = fibre * npf
    start = model.fibre_clamped[fibre]  # 1: node 0 is kinematic
    root_omega = root_spin(model, carrier_axis, carrier_omega, fibre)
    for k in range(start, npf):
        rotation_row(model, state, loads, root_omega, dt, fibre, k)
    rotation_solve(model, state, loads, fibre)
    for k in range(start, npf):
        node_orientation_drift(state, dt, base + k)
    torque = wp.float64(0.0)
    if start == 1:
        torque = root_torque_and_clamp(
            model, state, loads, carrier_origin, carrier_axis, carrier_omega, angle_end, fibre
        )
    return torque


@wp.func
def fibre_integrate(
    model: FibreModel,
    state: FibreState,
    loads: FibreLoads,
    carrier: Carrier,
    dt: float,
    angle_end: float,
    fibre: int,
) -> wp.float64:
    """One symplectic (kick-drift, leapfrog) step of fibre ``fibre``; returns the drive torque.

    v += dt F/m; x += dt v. Rotation (isotropic node inertia I): the implicit rotational bond
    damping gives the tridiagonal system (I/dt) w_k + sum_b c_b (w_k - w_nb) = (I/dt) w_k^old +
    tau_k, solved by the Thomas algorithm; then q_k <- exp(w_k dt) q_k (exact map, normalised).
    The clamped root is set to the carrier pose at ``angle_end``; the drive torque about the
    carrier axis is T = -axis . ((x_0 - o) x F_0 + tau_0), with F_0, tau_0 all loads on the root
    node (including its implicit bond damping torque) [N m], float64. Split into
    :func:`node_translate` per node and :func:`fibre_rotate` so that the per-node GPU variant
    (kernels/fibre_parallel.py) runs the same code.
    """
    npf = model.nodes_per_fibre
    base = fibre * npf
    for k in range(model.fibre_clamped[fibre], npf):  # translation
        node_translate(model, state, loads, dt, base + k)
    return fibre_rotate(
        model, state, loads, carrier.origin, carrier.axis, carrier.omega, dt, angle_end, fibre
    )


@wp.func
def fibre_rigid_pose(model: FibreModel, state: FibreState, carrier: Carrier, angle: float, i: int):
    """Rigid fibres: node i follows the carrier at ``angle`` (stays at rest if not carried)."""
    node_carrier_pose(model, state, carrier.origin, carrier.axis, carrier.omega, angle, i)


# --------------------------------------------------------------------------------------------
# kernels: one thread per fibre advances all inner steps of an outer step (one launch)
# --------------------------------------------------------------------------------------------


@wp.func
def node_segment_loads(model: FibreModel, loads: FibreLoads, segment_loads: SegmentLoads, i: int):
    """Add the fibre-fibre contact loads of node i's (up to two) segments to its loads."""
    npf = model.nodes_per_fibre
    k = i % npf
    segments = npf - 1
    left = (i / npf) * segments + k - 1
    force = loads.node_force[i]
    torque = loads.node_torque[i]
    if k > 0:  # this node is b of segment `left`
        force = force + segment_loads.force_b[left]
        torque = torque + segment_loads.torque_b[left]
    if k < segments:  # and a of segment left + 1
        force = force + segment_loads.force_a[left + 1]
        torque = torque + segment_loads.torque_a[left + 1]
    loads.node_force[i] = force
    loads.node_torque[i] = torque


_ADVANCE_KERNELS = {}


def advance_kernel(with_wall: bool, rigid: bool, with_contact: bool = False):
    """The advance kernel variant (cached): wall contact, rigid treatment and fibre-fibre
    contact loads compiled in or out."""
    key = (bool(with_wall), bool(rigid), bool(with_contact))
    if key not in _ADVANCE_KERNELS:
        _ADVANCE_KERNELS[key] = _make_advance_kernel(*key)
    return _ADVANCE_KERNELS[key]


def _make_advance_kernel(with_wall: bool, rigid: bool, with_contact: bool):

    @wp.kernel(module="unique")
    def fibre_advance(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier_frame: Carrier,
        wall: Wall,
        segment_loads: SegmentLoads,
        carrier_motion: wp.array(dtype=wp.vec2),
        dt: float,
        steps: int,
        accumulate: int,
        fibre_root_torque: wp.array(dtype=wp.float64),
        first_fibre: int,
    ):
        """``steps`` inner steps of length dt [s] for one fibre; fibre_root_torque <- the sum
        over the steps of the drive torque [N m] (divide by steps for the mean), added to the
        value already there when ``accumulate`` != 0 (one launch per inner step with fibre-fibre
        contact, whose segment loads are held over the ``steps`` of one launch). Fibres are
        independent here, so CPU threads may take disjoint ranges (``first_fibre``: the first
        of this launch, warpscrew/parallel.py). The carrier's angle and rate at the start of
        the launch are carrier_motion[0] = (angle [rad], rate [rad/s]), a device array rather
        than fields of ``carrier_frame`` (whose angle and omega are ignored), so that a graph
        of the launch replays with each step's motion (Simulation._step_graphed)."""
        motion = carrier_motion[0]
        carrier = Carrier()
        carrier.origin = carrier_frame.origin
        carrier.axis = carrier_frame.axis
        carrier.angle = motion[0]
        carrier.omega = motion[1]
        carrier.gravity = carrier_frame.gravity
        fibre = wp.tid() + first_fibre
        npf = model.nodes_per_fibre
        base = fibre * npf
        total = wp.float64(0.0)
        if accumulate != 0:
            total = fibre_root_torque[fibre]
        for s in range(steps):
            angle = carrier.angle + carrier.omega * dt * float(s)
            if wp.static(not rigid):
                fibre_bond_loads(model, state, loads, fibre)
            for k in range(npf):
                i = base + k
                if wp.static(rigid):
                    fibre_rigid_pose(model, state, carrier, angle, i)
                    loads.node_force[i] = loads.node_external_force[i]
                    loads.node_torque[i] = loads.node_external_torque[i]
                if wp.static(with_contact):
                    node_segment_loads(model, loads, segment_loads, i)
                loads.node_force[i] = loads.node_force[i] + model.node_mass[i] * carrier.gravity
                if wp.static(with_wall):
                    node_wall_contact(model, state, loads, wall, dt, i)
            if wp.static(rigid):
                # the drive carries every load: T = -sum axis . ((x - o) x F + tau) (steady
                # rotation about a fixed axis: no inertial torque about it)
                for k in range(npf):
                    i = base + k
                    m = wp.cross(state.node_position[i] - carrier.origin, loads.node_force[i])
                    total = total - wp.float64(wp.dot(carrier.axis, m + loads.node_torque[i]))
            else:
                angle_end = carrier.angle + carrier.omega * dt * float(s + 1)
                total = total + fibre_integrate(model, state, loads, carrier, dt, angle_end, fibre)
        if wp.static(rigid):  # leave the nodes at the pose of the end of the last step
            for k in range(npf):
                angle_end = carrier.angle + carrier.omega * dt * float(steps)
                fibre_rigid_pose(model, state, carrier, angle_end, base + k)
        fibre_root_torque[fibre] = total

    return fibre_advance


@wp.kernel
def fibre_bond_energy(
    model: FibreModel,
    state: FibreState,
    bond_energy_out: wp.array(dtype=wp.float64),
):
    """Per bond strain energy [J] (float64 output; summed on the host in a fixed order)."""
    bond = wp.tid()
    a = bond_node_a(model, bond)
    e = bond_energy(
        state.node_position[a],
        node_quat(state, a),
        state.node_position[a + 1],
        node_quat(state, a + 1),
        model.bond_rest_length[bond],
        model.bond_stiffness_translation[bond],
        model.bond_stiffness_rotation[bond],
    )
    bond_energy_out[bond] = wp.float64(e)


# --------------------------------------------------------------------------------------------
# quasi-static treatment: every fibre in static equilibrium at the end of each outer step
# --------------------------------------------------------------------------------------------
#
# Unknowns: the bond strains z_k = (eps_k / L0, theta_k) (6 per bond, float64), the same strain
# measures as ``bond_load``. Forward kinematics from the clamped root pose (x_0, q_0):
#   q_m,k = q_k exp(theta_k / 2),  x_{k+1} = x_k + R(q_m,k) (L0 e_z + eps_k),  q_{k+1} = q_k
#   exp(theta_k),
# which inverts theta = log(conj(q_a) q_b) and eps = R(q_m)^T (x_b - x_a) - L0 e_z exactly.
# Statics (the cantilever is statically determinate): with f_j, tau_j all loads on free node j
# (particles, gravity, wall), the bond force on node a and the bond moment of ``bond_load`` are
#   F_k = F_{k+1} + f_{k+1},  M_k = M_{k+1} + 1/2 d_k x F_k + 1/2 d_{k+1} x F_{k+1} + tau_{k+1}
# (F_n = M_n = 0, d_k = x_{k+1} - x_k), from the force and moment balance of node k + 1 with
# the bond loads +F_k, 1/2 d_k x F_k + M_k on a and -F_k, 1/2 d_k x F_k - M_k on b. The
# constitutive law then asks eps_k = K^-1 R(q_m,k)^T F_k, theta_k = C^-1 R(q_m,k)^T M_k, so the
# residual is r(z) = z - S^-1 B(z) (S = diag(K, C) per bond, B the statics in the bond frame).
# Newton (chord) iterations z <- z - J^-1 r with J = dr/dz by forward differences (6 n residual
# evaluations) and LU with partial pivoting, refreshed when the contraction is poor, after
# ``refresh`` outer steps, or when the node state was written from outside (then z is rebuilt
# from the nodes). The stiff stretch/shear/twist terms sit in the identity part of J, so the
# conditioning is that of the geometric and contact terms, not of EA/EI.

ZERO_D = wp.constant(wp.float64(0.0))
HALF_D = wp.constant(wp.float64(0.5))
ONE_D = wp.constant(wp.float64(1.0))
HOLD_STEPS = wp.constant(16)  # outer steps without a Jacobian rebuild after a failed one
LAMBDA_S = wp.constant(wp.float64(1.0))  # wall force scale [N]: lambda = LAMBDA_S nu
STEP_LIMIT = wp.constant(wp.float64(0.25))  # largest Newton update of one strain [rad, eps/L0]


@wp.func
def quat_log_d(q: wp.quatd) -> wp.vec3d:
    """Rotation vector [rad] of unit quaternion q (float64, angle in [0, pi])."""
    v = wp.vec3d(q[0], q[1], q[2])
    w = q[3]
    if w < ZERO_D:
        v = -v
        w = -w
    s = wp.length(v)
    if s < wp.float64(1.0e-12):
        return wp.float64(2.0) * v
    return v * (wp.float64(2.0) * wp.atan2(s, w) / s)


@wp.func
def quat_exp_d(rotation: wp.vec3d) -> wp.quatd:
    """Unit quaternion of rotation vector ``rotation`` [rad] (float64)."""
    angle = wp.length(rotation)
    if angle < wp.float64(1.0e-15):
        return wp.normalize(
            wp.quatd(HALF_D * rotation[0], HALF_D * rotation[1], HALF_D * rotation[2], ONE_D)
        )
    s = wp.sin(HALF_D * angle) / angle
    return wp.quatd(s * rotation[0], s * rotation[1], s * rotation[2], wp.cos(HALF_D * angle))


@wp.struct
class QuasiStatic:
    """Quasi-static solver data. Bonds (n_bonds,): strains eps [m], theta [rad] (float64, the
    unknowns, kept as the warm start), mid-rotations (scratch). Nodes (n_nodes,): float64 poses
    and loads of the last residual evaluation (scratch), wall force [N], and the float32 pose
    this solver last wrote (to detect outside writes). Per fibre: residual, trial and step
    vectors (6 n), the LU-factored Jacobian (6 n x 6 n, row-major) with its pivots, the age of
    the factorisation in outer steps (-1: none), and diagnostics (residual max-norm,
    iterations of the last step, factorisations so far)."""

    bond_eps: wp.array(dtype=wp.vec3d)
    bond_theta: wp.array(dtype=wp.vec3d)
    bond_mid: wp.array(dtype=wp.quatd)
    node_stiffness: wp.array(dtype=wp.mat33)
    node_contact: wp.array(dtype=wp.float64)
    hold: wp.array(dtype=int)
    node_x: wp.array(dtype=wp.vec3d)
    node_q: wp.array(dtype=wp.quatd)
    node_f: wp.array(dtype=wp.vec3d)
    node_tau: wp.array(dtype=wp.vec3d)
    node_wall: wp.array(dtype=wp.vec3d)
    written_position: wp.array(dtype=wp.vec3)
    written_orientation: wp.array(dtype=wp.quat)
    residual: wp.array(dtype=wp.float64)
    trial: wp.array(dtype=wp.float64)
    step: wp.array(dtype=wp.float64)
    jacobian: wp.array(dtype=wp.float64)
    pivot: wp.array(dtype=int)
    age: wp.array(dtype=int)
    residual_norm: wp.array(dtype=wp.float64)
    iterations: wp.array(dtype=int)
    factorisations: wp.array(dtype=int)
    max_iterations: int
    refresh: int
    tolerance: wp.float64
    contraction: wp.float64
    perturbation: wp.float64
    friction_velocity: wp.float64


@wp.struct
class StaticResult:
    """Residual max-norm and squared 2-norm (the line-search merit) and the loads bond 0 puts
    on the root node (force [N], moment about the root node [N m], shear couple included)."""

    norm: wp.float64
    merit: wp.float64
    contacts: int
    root_force: wp.vec3d
    root_moment: wp.vec3d


def _make_static_residual(with_wall: bool):
    """The residual function r(z) with the wall contact compiled in or out (unknowns per bond:
    6 strains, plus with the wall one contact unknown per free node)."""
    PER_BOND = 7 if with_wall else 6

    @wp.func
    def static_residual(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        qs: QuasiStatic,
        fibre: int,
        out: wp.array(dtype=wp.float64),
    ) -> StaticResult:
        """r(z) of fibre ``fibre`` into ``out[fibre * 6 n:]`` (see the section comment); poses,
        loads and wall forces of this evaluation into the scratch arrays.

        Wall (node spheres, as ``node_wall_contact``): Hertz F_n = 4/3 E* sqrt(R*) delta^(3/2) (no
        damping: no dynamics) and Coulomb friction mu F_n against the sliding direction, taken
        from the node velocity of the previous step (lagged, so the load is smooth in z),
        regularised: -mu F_n v_t / sqrt(|v_t|^2 + v_reg^2)."""
        npf = model.nodes_per_fibre
        base = fibre * npf
        segments = npf - 1
        b0 = fibre * segments
        x = qs.node_x[base]
        q = qs.node_q[base]
        for k in range(segments):  # forward kinematics
            half = quat_exp_d(HALF_D * qs.bond_theta[b0 + k])
            qm = q * half
            rest = wp.vec3d(ZERO_D, ZERO_D, wp.float64(model.bond_rest_length[b0 + k]))
            x = x + wp.quat_rotate(qm, rest + qs.bond_eps[b0 + k])
            q = wp.normalize(qm * half)  # exp(theta) = exp(theta/2)^2
            qs.bond_mid[b0 + k] = qm
            qs.node_x[base + k + 1] = x
            qs.node_q[base + k + 1] = q
        g = wp.vec3d(carrier.gravity)
        contacts = int(0)
        nz = wp.static(PER_BOND) * segments
        norm = ZERO_D
        merit = ZERO_D
        for k in range(1, npf):  # loads on the free nodes
            i = base + k
            # particle loads, linearised about the node position they were computed at:
            # F = F_0 - K (x - x_0) (K: particle contact stiffness lumped on the node), so the
            # massless fibre and the stiff particle contacts are coupled implicitly
            moved_by = qs.node_x[i] - wp.vec3d(state.node_position[i])
            k_node = wp.mat33d(qs.node_stiffness[i])
            f = (
                wp.vec3d(loads.node_external_force[i])
                + wp.float64(model.node_mass[i]) * g
                - k_node * moved_by
            )
            tau = wp.vec3d(loads.node_external_torque[i])
            fw = wp.vec3d(ZERO_D)
            if wp.static(with_wall):
                # complementarity form: the unknown nu_j >= 0 sets the normal force
                # lambda = LAMBDA_S nu^3, the Hertz overlap it needs is delta_H = delta_s nu^2
                # (delta_H = (3 lambda/(4 E* sqrt(R*)))^(2/3)), and the row
                # phi = nu + g - sqrt(nu^2 + g^2) (Fischer-Burmeister) with the gap
                # g = (delta_s nu |nu| - delta)/r vanishes iff nu >= 0, g >= 0, nu g = 0
                nu = qs.node_contact[i]
                phi = nu
                p = qs.node_x[i]
                axis = wp.vec3d(wall.axis)
                rel = p - wp.vec3d(wall.origin)
                h = wp.dot(rel, axis)
                rho = rel - h * axis
                s = wp.length(rho)
                r = wp.float64(model.node_radius[i])
                big_r = wp.float64(wall.radius)
                inside = h >= ZERO_D and h <= wp.float64(wall.length)
                overlap = s + r - big_r
                # far from the wall with no force: phi = nu exactly (g >> 0), skip the law
                near = overlap > -r or nu != ZERO_D
                if inside and near and s > wp.float64(1.0e-12):
                    n = -rho / s
                    r_star = r * big_r / (big_r - r)
                    delta_s = wp.pow(
                        wp.float64(3.0)
                        * LAMBDA_S
                        / (wp.float64(4.0) * wp.float64(wall.effective_youngs) * wp.sqrt(r_star)),
                        wp.float64(2.0 / 3.0),
                    )
                    root = wp.pow(wp.abs(nu), wp.float64(2.0 / 3.0))
                    if nu < ZERO_D:
                        root = -root
                    gap = (delta_s * root - overlap) / r
                    phi = nu + gap - wp.sqrt(nu * nu + gap * gap + wp.float64(1.0e-30))
                    fn = LAMBDA_S * wp.max(nu, ZERO_D)
                    # sliding velocity: the carrier's rigid motion at the node (zero when
                    # not carried: static friction is then indeterminate and left out)
                    v = wp.vec3d(ZERO_D)
                    if model.fibre_carried[fibre] != 0:
                        spin = wp.float64(carrier.omega) * wp.vec3d(carrier.axis)
                        v = wp.cross(spin, p - wp.vec3d(carrier.origin))
                    vt = v - wp.dot(v, n) * n
                    vreg = qs.friction_velocity
                    scale = wp.float64(wall.friction) * fn / wp.sqrt(wp.dot(vt, vt) + vreg * vreg)
                    fw = fn * n - scale * vt
                    tau = tau + wp.cross(-r * n, fw)
                    if fn > ZERO_D:
                        contacts += 1
                out[fibre * nz + 6 * segments + k - 1] = phi
                norm = wp.max(norm, wp.abs(phi))
                merit = merit + phi * phi
            qs.node_wall[i] = fw
            qs.node_f[i] = f + fw
            qs.node_tau[i] = tau
        force = wp.vec3d(ZERO_D)  # statics, tip to root
        moment = wp.vec3d(ZERO_D)
        d_next = wp.vec3d(ZERO_D)
        for kk in range(segments):
            k = segments - 1 - kk
            j = base + k + 1
            d = qs.node_x[j] - qs.node_x[j - 1]
            force_k = force + qs.node_f[j]
            moment = (
                moment
                + HALF_D * wp.cross(d, force_k)
                + HALF_D * wp.cross(d_next, force)
                + qs.node_tau[j]
            )
            force = force_k
            d_next = d
            qm = qs.bond_mid[b0 + k]
            kt = wp.vec3d(model.bond_stiffness_translation[b0 + k])
            kr = wp.vec3d(model.bond_stiffness_rotation[b0 + k])
            eps_target = wp.cw_div(wp.quat_rotate_inv(qm, force), kt)
            theta_target = wp.cw_div(wp.quat_rotate_inv(qm, moment), kr)
            l0 = wp.float64(model.bond_rest_length[b0 + k])
            re = (qs.bond_eps[b0 + k] - eps_target) / l0
            rt = qs.bond_theta[b0 + k] - theta_target
            o = fibre * nz + 6 * k
            for c in range(3):
                out[o + c] = re[c]
                out[o + 3 + c] = rt[c]
                norm = wp.max(norm, wp.max(wp.abs(re[c]), wp.abs(rt[c])))
                merit = merit + re[c] * re[c] + rt[c] * rt[c]
        result = StaticResult()
        result.norm = norm
        result.merit = merit
        result.contacts = contacts
        result.root_force = force
        result.root_moment = moment + HALF_D * wp.cross(d_next, force)
        return result

    return static_residual


@wp.func
def strain_add(qs: QuasiStatic, model: FibreModel, fibre: int, column: int, amount: wp.float64):
    """z[column] += amount for fibre ``fibre`` (scaled units: eps / L0, theta; columns from
    6 n on: the wall contact unknowns nu of nodes 1..n)."""
    segments = model.nodes_per_fibre - 1
    bond = fibre * segments + column / 6
    c = column % 6
    if column >= 6 * segments:
        node = fibre * model.nodes_per_fibre + column - 6 * segments + 1
        qs.node_contact[node] = qs.node_contact[node] + amount
    elif c < 3:
        e = qs.bond_eps[bond]
        e[c] = e[c] + amount * wp.float64(model.bond_rest_length[bond])
        qs.bond_eps[bond] = e
    else:
        t = qs.bond_theta[bond]
        t[c - 3] = t[c - 3] + amount
        qs.bond_theta[bond] = t


@wp.func
def lu_factor(a: wp.array(dtype=wp.float64), piv: wp.array(dtype=int), off: int, pof: int, n: int):
    """In-place LU with partial pivoting of the n x n row-major matrix at a[off:] (Doolittle,
    unit lower factor; row swaps in piv[pof:])."""
    for k in range(n):
        best = k
        big = wp.abs(a[off + k * n + k])
        for i in range(k + 1, n):
            v = wp.abs(a[off + i * n + k])
            if v > big:
                big = v
                best = i
        piv[pof + k] = best
        if best != k:
            for j in range(n):
                tmp = a[off + k * n + j]
                a[off + k * n + j] = a[off + best * n + j]
                a[off + best * n + j] = tmp
        pivot = a[off + k * n + k]
        if pivot != ZERO_D:
            for i in range(k + 1, n):
                m = a[off + i * n + k] / pivot
                a[off + i * n + k] = m
                if m != ZERO_D:
                    for j in range(k + 1, n):
                        a[off + i * n + j] = a[off + i * n + j] - m * a[off + k * n + j]


@wp.func
def lu_solve(
    a: wp.array(dtype=wp.float64),
    piv: wp.array(dtype=int),
    off: int,
    pof: int,
    n: int,
    b: wp.array(dtype=wp.float64),
    bof: int,
):
    """Solve (LU) x = b in place at b[bof:] with the factors of :func:`lu_factor`."""
    for k in range(n):
        p = piv[pof + k]
        if p != k:
            tmp = b[bof + k]
            b[bof + k] = b[bof + p]
            b[bof + p] = tmp
    for i in range(n):
        s = b[bof + i]
        for j in range(i):
            s = s - a[off + i * n + j] * b[bof + j]
        b[bof + i] = s
    for ii in range(n):
        i = n - 1 - ii
        s = b[bof + i]
        for j in range(i + 1, n):
            s = s - a[off + i * n + j] * b[bof + j]
        d = a[off + i * n + i]
        if d != ZERO_D:
            b[bof + i] = s / d
        else:
            b[bof + i] = ZERO_D


@wp.func
def strains_from_nodes(model: FibreModel, state: FibreState, qs: QuasiStatic, fibre: int):
    """z from the node state (theta = log(conj(q_a) q_b), eps = R(q_m)^T d - L0 e_z)."""
    npf = model.nodes_per_fibre
    segments = npf - 1
    for k in range(segments):
        a = fibre * npf + k
        qa = wp.quatd(node_quat(state, a))
        qb = wp.quatd(node_quat(state, a + 1))
        theta = quat_log_d(wp.quat_inverse(qa) * qb)
        qm = qa * quat_exp_d(HALF_D * theta)
        d = wp.vec3d(state.node_position[a + 1]) - wp.vec3d(state.node_position[a])
        rest = wp.vec3d(ZERO_D, ZERO_D, wp.float64(model.bond_rest_length[fibre * segments + k]))
        qs.bond_eps[fibre * segments + k] = wp.quat_rotate_inv(qm, d) - rest
        qs.bond_theta[fibre * segments + k] = theta


@wp.func
def contact_from_nodes(
    model: FibreModel, state: FibreState, wall: Wall, qs: QuasiStatic, fibre: int
):
    """Wall contact unknowns from the node state: nu = (lambda_H/LAMBDA_S)^(1/3), lambda_H the
    Hertz force of the current overlap (0 where the node is clear of the wall)."""
    npf = model.nodes_per_fibre
    for k in range(1, npf):
        i = fibre * npf + k
        p = wp.vec3d(state.node_position[i])
        axis = wp.vec3d(wall.axis)
        rel = p - wp.vec3d(wall.origin)
        h = wp.dot(rel, axis)
        s = wp.length(rel - h * axis)
        r = wp.float64(model.node_radius[i])
        big_r = wp.float64(wall.radius)
        overlap = s + r - big_r
        nu = ZERO_D
        if overlap > ZERO_D:
            r_star = r * big_r / (big_r - r)
            fn = wp.float64(4.0 / 3.0) * wp.float64(wall.effective_youngs) * wp.sqrt(r_star)
            nu = fn * overlap * wp.sqrt(overlap) / LAMBDA_S
        if overlap > -r:  # at (or near) the wall: start active, off the corner nu = g = 0
            nu = wp.max(nu, wp.float64(0.1))
        qs.node_contact[i] = wp.min(nu, ONE_D)  # a deep overlap of a set shape: start at 1 N


_STATIC_KERNELS = {}


def static_kernel(with_wall: bool):
    """The quasi-static kernel variant (cached): wall contact compiled in or out."""
    key = bool(with_wall)
    if key not in _STATIC_KERNELS:
        _STATIC_KERNELS[key] = _make_static_kernel(key)
    return _STATIC_KERNELS[key]


def _make_static_kernel(with_wall: bool):
    static_residual = _make_static_residual(with_wall)

    @wp.kernel(module="unique")
    def fibre_static(
        model: FibreModel,
        state: FibreState,
        loads: FibreLoads,
        carrier: Carrier,
        wall: Wall,
        qs: QuasiStatic,
        dt: float,
        fibre_root_torque: wp.array(dtype=wp.float64),
    ):
        """Fibre ``tid`` to static equilibrium under the held external loads with its root at
        the carrier pose of the end of the outer step (dt [s]); node velocities <- the pose
        change over dt; fibre_root_torque <- the drive torque T = -axis . ((x_0 - o) x F_0 +
        tau_0) [N m] with F_0, tau_0 all loads on the root node in equilibrium."""
        fibre = wp.tid()
        npf = model.nodes_per_fibre
        base = fibre * npf
        segments = npf - 1
        nz = wp.static(7 if with_wall else 6) * segments
        off = fibre * nz * nz
        vof = fibre * nz
        # outside writes (initial shape, pre-bending, a restored checkpoint): rebuild z
        moved = int(0)
        for k in range(npf):
            i = base + k
            if wp.length(state.node_position[i] - qs.written_position[i]) > 0.0:
                moved = 1
            dq = state.node_orientation[i] - qs.written_orientation[i]
            if wp.abs(dq[0]) + wp.abs(dq[1]) + wp.abs(dq[2]) + wp.abs(dq[3]) > 0.0:
                moved = 1
        age = qs.age[fibre]
        if moved != 0:
            strains_from_nodes(model, state, qs, fibre)
            if wp.static(with_wall):
                contact_from_nodes(model, state, wall, qs, fibre)
            age = -1
        # root pose at the end of the step
        angle_end = carrier.angle + carrier.omega * dt
        root_omega = wp.vec3(0.0)
        x0 = model.node_rest_position[base]
        q0 = model.node_rest_orientation[base]
        if model.fibre_carried[fibre] != 0:
            rotation = wp.quat_from_axis_angle(carrier.axis, angle_end)
            x0 = carrier_point(carrier.origin, rotation, x0)
            q0 = wp.normalize(rotation * q0)
            root_omega = carrier.omega * carrier.axis
        qs.node_x[base] = wp.vec3d(x0)
        qs.node_q[base] = wp.quatd(q0)
        result = static_residual(model, state, loads, carrier, wall, qs, fibre, qs.residual)
        norm = result.norm
        merit = result.merit
        fresh_needed = age < 0 or age >= qs.refresh
        stale = int(0)  # 1: the scratch poses are not those of the accepted z
        iterations = int(0)
        h = qs.perturbation
        budget = qs.max_iterations
        if moved != 0:
            budget = 8 * qs.max_iterations  # a new shape from outside: converge it fully now
        refreshes = int(0)  # Jacobian rebuilds this step: at most one (unless moved)
        hold = qs.hold[fibre]  # > 0: a rebuilt Jacobian gave no descent lately, wait
        if hold > 0 and moved == 0:
            refreshes = 1
            qs.hold[fibre] = hold - 1
        while norm > qs.tolerance and iterations < budget:
            fresh = int(0)
            if fresh_needed and (refreshes == 0 or moved != 0):
                refreshes += 1
                for col in range(nz):  # forward-difference Jacobian, column by column
                    strain_add(qs, model, fibre, col, h)
                    static_residual(model, state, loads, carrier, wall, qs, fibre, qs.trial)
                    strain_add(qs, model, fibre, col, -h)
                    for row in range(nz):
                        qs.jacobian[off + row * nz + col] = (
                            qs.trial[vof + row] - qs.residual[vof + row]
                        ) / h
                lu_factor(qs.jacobian, qs.pivot, off, vof, nz)
                qs.factorisations[fibre] = qs.factorisations[fibre] + 1
                age = 0
                fresh = 1
                fresh_needed = False
                stale = 1
            for row in range(nz):
                qs.step[vof + row] = -qs.residual[vof + row]
            lu_solve(qs.jacobian, qs.pivot, off, vof, nz, qs.step, vof)
            # step cap: at most STEP_LIMIT rad of bend/twist (or strain) per bond per iteration,
            # so a near-singular Jacobian (a column near its buckling load) cannot fling the
            # fibre to another branch
            biggest = ZERO_D
            for col in range(6 * segments):  # strains only: the contact unknowns are free
                biggest = wp.max(biggest, wp.abs(qs.step[vof + col]))
            alpha = ONE_D
            if biggest > STEP_LIMIT:
                alpha = STEP_LIMIT / biggest
            accepted = int(0)
            tries = int(1)
            if fresh != 0:
                tries = 8  # backtracking (halving) only with a fresh Jacobian
            for _attempt in range(tries):
                if accepted == 0:
                    for col in range(nz):
                        strain_add(qs, model, fibre, col, alpha * qs.step[vof + col])
                    trial = static_residual(model, state, loads, carrier, wall, qs, fibre, qs.trial)
                    if trial.merit < merit:
                        accepted = 1
                        if trial.merit > qs.contraction * merit:
                            fresh_needed = True  # slow contraction: refresh next time
                        merit = trial.merit
                        norm = trial.norm
                        result = trial
                        stale = 0
                        for row in range(nz):
                            qs.residual[vof + row] = qs.trial[vof + row]
                    else:
                        for col in range(nz):
                            strain_add(qs, model, fibre, col, -alpha * qs.step[vof + col])
                        stale = 1
                        alpha = HALF_D * alpha
            iterations += 1
            if accepted == 0:
                if fresh != 0:
                    qs.hold[fibre] = HOLD_STEPS  # stuck: no rebuild for a while (cost)
                if fresh != 0 or (refreshes > 0 and moved == 0):
                    break  # no descent (with a fresh Jacobian, or none allowed): keep the best
                fresh_needed = True
        if stale != 0:
            result = static_residual(model, state, loads, carrier, wall, qs, fibre, qs.residual)
            norm = result.norm
        if fresh_needed:
            age = qs.refresh  # still wanted: rebuild the Jacobian first thing next step
        qs.age[fibre] = age + 1
        qs.residual_norm[fibre] = norm
        qs.iterations[fibre] = iterations
        # write the equilibrium pose, the node velocities and the wall forces
        for k in range(npf):
            i = base + k
            x = wp.vec3(qs.node_x[i])
            q = wp.normalize(wp.quat(qs.node_q[i]))
            # node velocities: the carrier's rigid motion only. A massless fibre's shape change
            # over one step (x_new - x_old)/dt is not a material velocity: fed to the particle
            # contact damping it would push back on the fibre and run away
            state.node_velocity[i] = wp.cross(root_omega, x - carrier.origin)
            state.node_angular_velocity[i] = root_omega
            state.node_position[i] = x
            state.node_orientation[i] = q
            state.node_position_residual[i] = wp.vec3(0.0)
            state.node_rotation_residual[i] = wp.vec3(0.0)
            qs.written_position[i] = x
            qs.written_orientation[i] = q
            loads.node_wall_force[i] = wp.vec3(qs.node_wall[i])
        loads.node_wall_force[base] = wp.vec3(0.0)
        # drive torque from the root node's loads in equilibrium
        arm = qs.node_x[base] - wp.vec3d(carrier.origin)
        f_root = (
            result.root_force
            + wp.vec3d(loads.node_external_force[base])
            + wp.float64(model.node_mass[base]) * wp.vec3d(carrier.gravity)
        )
        tau_root = result.root_moment + wp.vec3d(loads.node_external_torque[base])
        axis = wp.vec3d(carrier.axis)
        fibre_root_torque[fibre] = -wp.dot(axis, wp.cross(arm, f_root) + tau_root)

    return fibre_static


@wp.kernel(module="unique", enable_backward=False)
def particle_contact_stiffness(
    particle_radius: wp.array(dtype=float),
    particle_material: wp.array(dtype=int),
    node_radius: wp.array(dtype=float),
    segment_node_a: wp.array(dtype=int),
    segment_node_b: wp.array(dtype=int),
    fibre_material: int,
    pairs: PairParams,
    particle_position: wp.array(dtype=Any),
    node_position: wp.array(dtype=wp.vec3),
    slot_segment: wp.array(dtype=int),
    capacity: int,
    images: int,
    period: Any,
    node_stiffness: wp.array(dtype=wp.mat33),
):
    """Quasi-static fibres: stiffness of every particle-fibre contact lumped on the segment's
    nodes, K_a += (1 - t) K_c, K_b += t K_c [N/m], K_c = k_n n n^T + k_t (I - n n^T) with the
    Hertz-Mindlin k_n = 2 E* sqrt(R* delta), k_t = 8 G* sqrt(R* delta), for the contacts the
    coupling kernel listed in ``slot_segment`` (n_particles * capacity). The tangential part
    is the sticking stiffness (friction held as a dead load would push the massless fibre
    without resistance); row-sum lumping of the rank-one w w^T (w = (1 - t, t)) is never
    softer than the contact, so the implicit coupling stays stable. ``images`` = 1 checks the
    periodic images -period, 0, +period (as the coupling kernel). ``particle_position`` and
    ``period`` are vec3 or, for ``settings.precision = "float64"``, vec3d (one overload each,
    below; a vec3 period with vec3d positions is the non-periodic call): the offset of the
    centre from the segment is then formed in float64 (kernels/precision.py); the fibre nodes
    stay float32."""
    i = wp.tid()
    ri = particle_radius[i]
    p = particle_material[i] * pairs.material_count + fibre_material
    for k in range(capacity):
        s = slot_segment[i * capacity + k]
        if s >= 0:
            a = segment_node_a[s]
            b = segment_node_b[s]
            xa = node_position[a]
            ab = node_position[b] - xa
            rf = node_radius[a]
            for image in range(-images, images + 1):
                xi = image_position(particle_position[i], image, period)
                t = segment_parameter(xi, xa, ab)
                d = segment_offset(xi, xa, ab, t)
                dist = wp.length(d)
                overlap = ri + rf - dist
                if overlap > 0.0 and dist > 0.0:
                    n = d / dist
                    root = wp.sqrt(ri * rf / (ri + rf) * overlap)
                    k_n = 2.0 * pairs.youngs[p] * root
                    k_t = 8.0 * pairs.shear[p] * root
                    nn = wp.outer(n, n) * (k_n - k_t) + wp.identity(n=3, dtype=float) * k_t
                    wp.atomic_add(node_stiffness, a, (1.0 - t) * nn)
                    wp.atomic_add(node_stiffness, b, t * nn)


for _position, _period in ((wp.vec3, wp.vec3), (wp.vec3d, wp.vec3d), (wp.vec3d, wp.vec3)):
    wp.overload(
        particle_contact_stiffness,
        {"particle_position": wp.array(dtype=_position), "period": _period},
    )


@functools.cache
def particle_contact_stiffness_ordered(capacity: int, images: int):
    """:func:`particle_contact_stiffness` with Warp's run-to-run deterministic atomics
    (Simulation(deterministic=True) on CUDA): each K_a, K_b added is recorded as (node,
    thread, value) and the records are added in (node, thread) order after the launch, so a
    node's sum does not depend on which particle's atomic landed first. A thread adds at most
    2 (2 images + 1) capacity of them (two nodes per contact, per image checked), the record
    bound Warp cannot infer from the data-dependent loop: one variant per ``capacity`` and
    ``images`` (cached)."""
    kernel = wp.kernel(
        particle_contact_stiffness.func,
        name="particle_contact_stiffness_ordered",
        module="unique",
        enable_backward=False,
        module_options={
            "deterministic": wp.DeterministicMode.RUN_TO_RUN,
            "deterministic_max_records": 2 * (2 * images + 1) * capacity,
        },
    )
    for position, period in ((wp.vec3, wp.vec3), (wp.vec3d, wp.vec3d), (wp.vec3d, wp.vec3)):
        wp.overload(kernel, {"particle_position": wp.array(dtype=position), "period": period})
    return kernel


@wp.func
def add_mean_root_torque(
    fibre_root_torque: wp.array(dtype=wp.float64),
    fibre_count: int,
    substeps: int,
    torque_sum: wp.array(dtype=wp.float64),
):
    """torque_sum[0] += (sum of fibre_root_torque over the fibres, in index order) / substeps
    [N m] (one thread, fixed order, float64)."""
    total = wp.float64(0.0)
    for f in range(fibre_count):
        total = total + fibre_root_torque[f]
    torque_sum[0] = torque_sum[0] + total / wp.float64(substeps)


@wp.kernel(module="unique", enable_backward=False)
def fibre_torque_accumulate(
    fibre_root_torque: wp.array(dtype=wp.float64),
    fibre_count: int,
    substeps: int,
    torque_sum: wp.array(dtype=wp.float64),
):
    """torque_sum[0] += (sum of fibre_root_torque over the fibres, in index order) / substeps
    [N m]: the mean drive torque of the last outer step, added on the device so that no
    device-to-host copy is needed per step. One thread, fixed order, float64: bitwise equal to
    the host loop it replaces."""
    add_mean_root_torque(fibre_root_torque, fibre_count, substeps, torque_sum)
