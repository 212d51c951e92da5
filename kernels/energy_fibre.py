"""The energy ledger's fibre kernels (``settings.energy_ledger``; warpscrew/energy.py).

Kept apart from kernels/energy.py, which the contact kernels import, because these build on
kernels/fibre.py, which imports a contact kernel module itself.

* :func:`fibre_advance_ledger`: the per-fibre advance of kernels/fibre.py (``substep`` and
  ``axial_scaled`` treatments, no fibre-fibre contact) with the work of each load summed
  over the inner steps. The inner step is symplectic Euler, v' = v + h F/m, x' = x + h v',
  so the kinetic energy changes by exactly h F . (v + v')/2: each load's work is h F_k .
  (v + v')/2 (and h tau_k . (w + w')/2), which sums to the change to rounding. The implicit
  rotational damping's work is what is left of I/2 (|w'|^2 - |w|^2) after the explicit
  torques'. The clamped root is kinematic: the loads on it are what the drive balances, so
  the drive's work is T omega h per inner step, T the root torque of kernels/fibre.py, and
  each load's share on the root node is its work at the root's velocity.
* :func:`particle_fibre_ledger_kernel`: the particle-fibre contacts of the coupling
  (kernels/fibre_coupling.py ``candidate_contact_func``) evaluated again, after the coupling
  and with its inputs, to add their parts to the particles' and the nodes' ledger rows.
"""

import warp as wp
from warpscrew.kernels.contact_law import hertz_coulomb, hertz_mindlin
from warpscrew.kernels.energy import (
    LEDGER_FRICTION,
    LEDGER_HERTZ,
    LEDGER_NORMAL_DAMPING,
    LEDGER_NORMAL_DAMPING_TORQUE,
    LEDGER_TANGENT,
    LEDGER_TANGENT_DAMPING,
    LEDGER_TANGENT_DAMPING_TORQUE,
    LEDGER_TANGENT_TORQUE,
    ContactTerms,
    EnergyLoads,
    contact_terms,
    contact_terms_mindlin,
    ledger_add_contact,
)
from warpscrew.kernels.fibre import (
    Carrier,
    FibreLoads,
    FibreModel,
    FibreState,
    SegmentLoads,
    Wall,
    bond_load,
    fibre_bond_loads,
    fibre_integrate,
    node_quat,
    root_spin,
)
from warpscrew.kernels.fibre_coupling import segment_node_a
from warpscrew.kernels.particle_contact import PairParams
from warpscrew.kernels.precision import (
    image_shift,
    position_vector,
    segment_offset,
    segment_parameter,
)

# FibreEnergy.fibre_terms columns (n_fibres, FIBRE_TERM_COUNT), float64 [J]
FIBRE_GRAVITY = wp.constant(0)
FIBRE_DRIVE = wp.constant(1)
FIBRE_NORMAL_DAMPING = wp.constant(2)  # losses of contacts (particles on nodes, the tube)
FIBRE_TANGENT_DAMPING = wp.constant(3)
FIBRE_FRICTION = wp.constant(4)
FIBRE_TANGENT_SPRING = wp.constant(5)
FIBRE_DAMPING = wp.constant(6)  # the bond dashpots, translation and rotation
FIBRE_HERTZ_WORK = wp.constant(7)
FIBRE_ROUNDING = wp.constant(8)
FIBRE_TERM_COUNT = 9


@wp.struct
class FibreEnergy:
    """The fibre ledger's arrays. ``external`` (n_nodes rows): the parts of the particle
    contact loads held on each node over an outer step (written by
    :func:`particle_fibre_ledger_kernel`, cleared by it before); ``wall`` (n_nodes rows):
    the tube contact's parts of the inner step; ``damping`` (n_nodes, 2) the bond dashpots'
    force [N] and torque [N m] of the inner step; ``start_velocity``, ``start_spin``,
    ``torque``: the node's v, w and explicit torque at the inner step's start; ``fibre_terms``
    (n_fibres, FIBRE_TERM_COUNT) [J] float64 sums, each row its fibre's thread's alone;
    ``speed_max`` (n_fibres,) the largest node speed since it was cleared [m/s]."""

    external: EnergyLoads
    wall: EnergyLoads
    damping: wp.array2d(dtype=wp.vec3)
    start_velocity: wp.array(dtype=wp.vec3)
    start_spin: wp.array(dtype=wp.vec3)
    torque: wp.array(dtype=wp.vec3)
    fibre_terms: wp.array2d(dtype=wp.float64)
    speed_max: wp.array(dtype=float)


@wp.func
def bond_dashpot_loads(model: FibreModel, state: FibreState, fe: FibreEnergy, fibre: int):
    """The bond dashpots' share of :func:`fibre_bond_loads` into fe.damping: the same
    ``bond_load`` with the stiffnesses zeroed, F = R(q_m) C_t u on node a (-F on b) and the
    couple 1/2 d x F on both."""
    npf = model.nodes_per_fibre
    base = fibre * npf
    segments = npf - 1
    for k in range(npf):
        fe.damping[base + k, 0] = wp.vec3(0.0)
        fe.damping[base + k, 1] = wp.vec3(0.0)
    for k in range(segments):
        i = base + k
        b = fibre * segments + k
        load = bond_load(
            state.node_position[i],
            node_quat(state, i),
            state.node_velocity[i],
            state.node_angular_velocity[i],
            state.node_position[i + 1],
            node_quat(state, i + 1),
            state.node_velocity[i + 1],
            state.node_angular_velocity[i + 1],
            model.bond_rest_length[b],
            wp.vec3(0.0),
            model.bond_damping_translation[b],
            wp.vec3(0.0),
        )
        fe.damping[i, 0] = fe.damping[i, 0] + load.force
        fe.damping[i, 1] = fe.damping[i, 1] + load.torque_a
        fe.damping[i + 1, 0] = fe.damping[i + 1, 0] - load.force
        fe.damping[i + 1, 1] = fe.damping[i + 1, 1] + load.torque_b


@wp.func
def node_wall_contact_ledger(
    model: FibreModel, state: FibreState, loads: FibreLoads, wall: Wall, fe: FibreEnergy,
    dt: float, i: int,
):  # fmt: skip
    """kernels/fibre.py ``node_wall_contact`` (the same geometry and law, the same loads and
    history) with the contact's parts into fe.wall row i (cleared where open)."""
    for k in range(6):
        fe.wall.vector[i, k] = wp.vec3(0.0)
    fe.wall.scalar[i, LEDGER_FRICTION] = 0.0
    fe.wall.scalar[i, LEDGER_HERTZ] = 0.0
    r = model.node_radius[i]
    position = state.node_position[i]
    h = wp.dot(position - wall.origin, wall.axis)
    rho = position - wall.origin - h * wall.axis
    s = wp.length(rho)
    overlap = s + r - wall.radius
    spring = state.node_wall_spring[i]
    spring_out = wp.vec3(0.0)
    wall_force = wp.vec3(0.0)
    if not (overlap <= 0.0 or h < 0.0 or h > wall.length or s < 1.0e-12):
        normal = -rho / s
        arm = -r * normal
        relative_velocity = state.node_velocity[i] + wp.cross(state.node_angular_velocity[i], arm)
        effective_radius = r * wall.radius / (wall.radius - r)
        m = model.node_mass[i]
        c = hertz_mindlin(
            overlap, normal, relative_velocity, spring, effective_radius, m,
            wall.effective_youngs, wall.effective_shear, wall.damping_ratio, wall.friction, dt,
        )  # fmt: skip
        terms = contact_terms_mindlin(
            c, spring, normal, relative_velocity, overlap, effective_radius, m,
            wall.effective_shear, wall.effective_youngs, wall.damping_ratio, wall.friction, dt,
        )  # fmt: skip
        ledger_add_contact(fe.wall, i, terms, arm, 1.0)
        spring_out = c.spring
        wall_force = c.force
        loads.node_force[i] = loads.node_force[i] + c.force
        loads.node_torque[i] = loads.node_torque[i] + wp.cross(arm, c.force)
    state.node_wall_spring[i] = spring_out
    loads.node_wall_force[i] = wall_force


@wp.func
def parts_work(rows: EnergyLoads, i: int, velocity: wp.vec3, spin: wp.vec3, h: float) -> wp.vec3:
    """Work [J] over an inner step of length h of a node's contact parts in ``rows`` at the
    mid velocity and spin: (normal dashpot, tangential dashpot, whole tangential force)."""
    nd = wp.dot(rows.vector[i, LEDGER_NORMAL_DAMPING], velocity) + wp.dot(
        rows.vector[i, LEDGER_NORMAL_DAMPING_TORQUE], spin
    )
    td = wp.dot(rows.vector[i, LEDGER_TANGENT_DAMPING], velocity) + wp.dot(
        rows.vector[i, LEDGER_TANGENT_DAMPING_TORQUE], spin
    )
    t = wp.dot(rows.vector[i, LEDGER_TANGENT], velocity) + wp.dot(
        rows.vector[i, LEDGER_TANGENT_TORQUE], spin
    )
    return wp.vec3(nd, td, t) * h


def fibre_advance_ledger(with_wall: bool):
    """The ledger's fibre advance (cached per variant): kernels/fibre.py ``fibre_advance``
    (the non-rigid variant without fibre-fibre contact, its arguments in its order) with
    ``fe`` (:class:`FibreEnergy`) before ``first``."""
    if with_wall not in _ADVANCE:
        _ADVANCE[with_wall] = _make_fibre_advance_ledger(with_wall)
    return _ADVANCE[with_wall]


_ADVANCE = {}


def _make_fibre_advance_ledger(with_wall: bool):
    @wp.kernel(module="unique", enable_backward=False)
    def fibre_advance_ledger_kernel(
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
        fe: FibreEnergy,
        first_fibre: int,
    ):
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
        start = model.fibre_clamped[fibre]
        root_omega = root_spin(model, carrier.axis, carrier.omega, fibre)
        total = wp.float64(0.0)
        if accumulate != 0:
            total = fibre_root_torque[fibre]
        gravity_work = float(0.0)
        drive_work = float(0.0)
        normal_damping = float(0.0)
        tangent_damping = float(0.0)
        friction = float(0.0)
        tangent_spring = float(0.0)
        bond_damping = float(0.0)
        hertz_work = float(0.0)
        rounding = float(0.0)
        speed = fe.speed_max[fibre]
        for s in range(steps):
            fibre_bond_loads(model, state, loads, fibre)
            bond_dashpot_loads(model, state, fe, fibre)
            for k in range(npf):
                i = base + k
                loads.node_force[i] = loads.node_force[i] + model.node_mass[i] * carrier.gravity
                if wp.static(with_wall):
                    node_wall_contact_ledger(model, state, loads, wall, fe, dt, i)
                fe.start_velocity[i] = state.node_velocity[i]
                fe.start_spin[i] = state.node_angular_velocity[i]
                fe.torque[i] = loads.node_torque[i]
            angle_end = carrier.angle + carrier.omega * dt * float(s + 1)
            torque = fibre_integrate(model, state, loads, carrier, dt, angle_end, fibre)
            total = total + torque
            drive_work += float(torque) * carrier.omega * dt
            for k in range(npf):
                i = base + k
                v0 = fe.start_velocity[i]
                w0 = fe.start_spin[i]
                mid = v0
                spin = w0
                if k >= start:  # a free node: the mid velocity of its kick
                    mid = 0.5 * (v0 + state.node_velocity[i])
                    spin = 0.5 * (w0 + state.node_angular_velocity[i])
                    speed = wp.max(speed, wp.length(state.node_velocity[i]))
                m = model.node_mass[i]
                force = loads.node_force[i]
                gravity_work += m * wp.dot(carrier.gravity, mid) * dt
                # the particles' contacts (held over the outer step) and the tube's
                ext = parts_work(fe.external, i, mid, spin, dt)
                ext_total = (
                    wp.dot(loads.node_external_force[i], mid)
                    + wp.dot(loads.node_external_torque[i], spin)
                ) * dt
                wall_parts = wp.vec3(0.0)
                wall_elastic = float(0.0)
                if wp.static(with_wall):
                    wall_parts = parts_work(fe.wall, i, mid, spin, dt)
                    # the tube's elastic force points through the node's centre: no torque
                    elastic_force = (
                        loads.node_wall_force[i]
                        - fe.wall.vector[i, LEDGER_NORMAL_DAMPING]
                        - fe.wall.vector[i, LEDGER_TANGENT]
                    )
                    wall_elastic = wp.dot(elastic_force, mid) * dt
                    friction += fe.wall.scalar[i, LEDGER_FRICTION]
                parts = ext + wall_parts
                normal_damping += -parts[0]
                tangent_damping += -parts[1]
                tangent_spring += -(parts[2] - parts[1])
                if wp.static(with_wall):  # the slip's loss is the tube spring's work too
                    tangent_spring -= fe.wall.scalar[i, LEDGER_FRICTION]
                hertz_work += (ext_total - ext[0] - ext[2]) + wall_elastic
                # the bond dashpots (on the root too: the drive balances that share)
                bond_damping += (
                    -(wp.dot(fe.damping[i, 0], mid) + wp.dot(fe.damping[i, 1], spin)) * dt
                )
                if k >= start:
                    v1 = state.node_velocity[i]
                    w1 = state.node_angular_velocity[i]
                    inertia = model.node_inertia[i]
                    turned = 0.5 * inertia * (wp.dot(w1, w1) - wp.dot(w0, w0))
                    explicit = wp.dot(fe.torque[i], spin) * dt
                    bond_damping += -(turned - explicit)  # the implicit rotational dampers
                    gained = 0.5 * m * (wp.dot(v1, v1) - wp.dot(v0, v0))
                    rounding += gained - wp.dot(force, mid) * dt
                elif k + 1 < npf:  # the root's side of its first rotational damper
                    c_root = model.bond_damping_rotation[fibre * (npf - 1)]
                    w_next = state.node_angular_velocity[i + 1]
                    bond_damping += -c_root * wp.dot(w_next - root_omega, root_omega) * dt
        fibre_root_torque[fibre] = total
        fe.speed_max[fibre] = speed
        row = fibre
        fe.fibre_terms[row, FIBRE_GRAVITY] += wp.float64(gravity_work)
        fe.fibre_terms[row, FIBRE_DRIVE] += wp.float64(drive_work)
        fe.fibre_terms[row, FIBRE_NORMAL_DAMPING] += wp.float64(normal_damping)
        fe.fibre_terms[row, FIBRE_TANGENT_DAMPING] += wp.float64(tangent_damping)
        fe.fibre_terms[row, FIBRE_FRICTION] += wp.float64(friction)
        fe.fibre_terms[row, FIBRE_TANGENT_SPRING] += wp.float64(tangent_spring)
        fe.fibre_terms[row, FIBRE_DAMPING] += wp.float64(bond_damping)
        fe.fibre_terms[row, FIBRE_HERTZ_WORK] += wp.float64(hertz_work)
        fe.fibre_terms[row, FIBRE_ROUNDING] += wp.float64(rounding)

    return fibre_advance_ledger_kernel


_COUPLING = {}


def particle_fibre_ledger_kernel(tangential: str, periodic: bool, precision: str):
    """The coupling's contacts again, for the ledger (cached per variant): a thread per
    particle walks its candidates as kernels/fibre_coupling.py ``candidate_contact_func``
    does, with the coupling's inputs (the springs it read, ``slot_segment_in`` and
    ``spring_in``), and adds each touching contact's parts to the particle's row of
    ``particle_rows`` (its scalars too) and, split (1 - t) : t with the torques about each
    node from the contact surface, to the nodes' rows of ``node_rows``."""
    key = (tangential, bool(periodic), precision)
    if key not in _COUPLING:
        _COUPLING[key] = _make_particle_fibre_ledger(tangential, periodic, precision)
    return _COUPLING[key]


@wp.func
def add_node_parts(rows: EnergyLoads, a: int, share: float, lever: wp.vec3, terms: ContactTerms):
    """A node's share of a contact's parts (the reaction, -share of each force) and their
    moments about the node (``lever``: node -> contact surface [m])."""
    nd = -share * terms.normal_damping
    td = -share * terms.tangent_damping
    t = -share * terms.tangent
    wp.atomic_add(rows.vector, a, LEDGER_NORMAL_DAMPING, nd)
    wp.atomic_add(rows.vector, a, LEDGER_NORMAL_DAMPING_TORQUE, wp.cross(lever, nd))
    wp.atomic_add(rows.vector, a, LEDGER_TANGENT_DAMPING, td)
    wp.atomic_add(rows.vector, a, LEDGER_TANGENT_DAMPING_TORQUE, wp.cross(lever, td))
    wp.atomic_add(rows.vector, a, LEDGER_TANGENT, t)
    wp.atomic_add(rows.vector, a, LEDGER_TANGENT_TORQUE, wp.cross(lever, t))


def _make_particle_fibre_ledger(tangential: str, periodic: bool, precision: str):
    position_vec = position_vector(precision)
    pair_law = hertz_mindlin if tangential == "mindlin" else hertz_coulomb
    terms_of = contact_terms(tangential)

    @wp.kernel(module="unique", enable_backward=False)
    def particle_fibre_ledger(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        node_mass: wp.array(dtype=float),
        node_radius: wp.array(dtype=float),
        segments_per_fibre: int,
        fibre_material: int,
        pairs: PairParams,
        # state in
        candidate: wp.array(dtype=int),
        candidate_count: wp.array(dtype=int),
        candidate_capacity: int,
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        node_position: wp.array(dtype=wp.vec3),
        node_velocity: wp.array(dtype=wp.vec3),
        node_angular_velocity: wp.array(dtype=wp.vec3),
        slot_segment_in: wp.array(dtype=int),
        spring_in: wp.array(dtype=wp.vec3),
        # parameters
        capacity: int,
        period: position_vec,
        dt: float,
        # outputs
        particle_rows: EnergyLoads,
        node_rows: EnergyLoads,
    ):
        i = wp.tid()
        xi0 = particle_position[i]
        vi = particle_velocity[i]
        wi = particle_angular_velocity[i]
        ri = particle_radius[i]
        mi = particle_mass[i]
        p = particle_material[i] * pairs.material_count + fibre_material
        count = int(0)
        for slot in range(candidate_count[i]):
            code = candidate[i * candidate_capacity + slot]
            sg = code // 3
            image = code - 3 * sg - 1
            xi = xi0
            if wp.static(periodic):
                xi = xi0 - image_shift(image, period)
            a = segment_node_a(code, segments_per_fibre)
            b = a + 1
            xa = node_position[a]
            ab = node_position[b] - xa
            rf = node_radius[a]
            t = segment_parameter(xi, xa, ab)
            c = xa + t * ab
            d = segment_offset(xi, xa, ab, t)
            dist = wp.length(d)
            overlap = ri + rf - dist
            if overlap > 0.0 and dist > 0.0 and count < capacity:
                count += 1
                n = d / dist
                spring = wp.vec3(0.0)
                for k in range(capacity):
                    if slot_segment_in[i * capacity + k] == sg:
                        spring = spring_in[i * capacity + k]
                arm = ri - 0.5 * overlap
                wf = (1.0 - t) * node_angular_velocity[a] + t * node_angular_velocity[b]
                vf = (
                    (1.0 - t) * node_velocity[a]
                    + t * node_velocity[b]
                    + wp.cross(wf, (rf - 0.5 * overlap) * n)
                )
                v_rel = vi + wp.cross(wi, -arm * n) - vf
                mf = (1.0 - t) * node_mass[a] + t * node_mass[b]
                reff = ri * rf / (ri + rf)
                meff = mi * mf / (mi + mf)
                cf = pair_law(
                    overlap, n, v_rel, spring, reff, meff, pairs.youngs[p], pairs.shear[p],
                    pairs.damping[p], pairs.friction[p], dt,
                )  # fmt: skip
                terms = terms_of(
                    cf, spring, n, v_rel, overlap, reff, meff, pairs.shear[p], pairs.youngs[p],
                    pairs.damping[p], pairs.friction[p], dt,
                )  # fmt: skip
                ledger_add_contact(particle_rows, i, terms, -arm * n, 1.0)
                surface = c + (rf - 0.5 * overlap) * n
                add_node_parts(node_rows, a, 1.0 - t, surface - xa, terms)
                add_node_parts(node_rows, b, t, surface - node_position[b], terms)

    return particle_fibre_ledger


@wp.kernel(enable_backward=False)
def fibre_wall_potential(
    model: FibreModel, state: FibreState, wall: Wall, potential: wp.array(dtype=wp.float64)
):
    """Hertz potential [J] of node i's contact with the tube now, 8/15 E* sqrt(R*)
    delta^(5/2) with R* = r R / (R - r) (kernels/fibre.py ``wall_contact_of``)."""
    i = wp.tid()
    r = model.node_radius[i]
    position = state.node_position[i]
    h = wp.dot(position - wall.origin, wall.axis)
    rho = position - wall.origin - h * wall.axis
    s = wp.length(rho)
    overlap = s + r - wall.radius
    u = float(0.0)
    if not (overlap <= 0.0 or h < 0.0 or h > wall.length or s < 1.0e-12):
        effective_radius = r * wall.radius / (wall.radius - r)
        u = (8.0 / 15.0) * wall.effective_youngs * wp.sqrt(effective_radius) * wp.pow(overlap, 2.5)
    potential[i] = wp.float64(u)
