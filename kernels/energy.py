"""The energy ledger's kernels (``settings.energy_ledger``; orchestration in warpscrew/energy.py).

Compiled in only where a scene asks for the ledger: the contact kernels take a ``ledger``
compile-time flag (kernels/particle_contact.py, particle_pairs.py, fibre_coupling.py) and,
when it is on, split each contact force into its parts and add them to :class:`EnergyLoads`;
the kernels here turn those parts into work with the velocities of the integrator.

Work of a force in velocity Verlet
----------------------------------
The step is v_(m-1/2) -> v_m = v_(m-1/2) + (dt/2) a_m -> v_(m+1/2) = v_m + (dt/2) a_m: the
forces F_m of level m act in two half kicks. Over one half kick from v to v' = v + (dt/2)
F/M, the kinetic energy changes by exactly (dt/2) F . (v + v')/2, and that is linear in F:
each part F_k of the force (the normal dashpot, the tangential force, gravity, ...) does the
work (dt/2) F_k . (v + v')/2 in it, and the parts' work sums to the change of kinetic energy
to rounding. Rotation likewise, with the torque's half kick w -> w + (dt/2) T/I and the
rolling resistance's shrink of |w| after it (kernels/integrate.py ``spin_half_kick``), whose
loss is the drop of I/2 |w|^2 it makes. :func:`particle_energy` runs just before the step's
second half kick, with v_(m-1/2), and forms both half kicks of level m exactly as the
integrator does: the second one (to v_m) ends the interval (m-1, m], the first one of the
next step (to v_(m+1/2)) begins (m, m+1] and is held as *pending* until then. The ledger at
level m is therefore exact against the kinetic energy at v_m.

A contact's internal work is the work of its force on both bodies (F . v_i - F . v_j, and
torques); a moving wall's part -F . v_wall is what the wall puts in, the drive's work. What is
left after the kinetic energy is the work of the elastic normal force, which the Hertz
potential U = 8/15 E* sqrt(R*) delta^(5/2) (= 2/5 F_el delta) should mirror: the ledger's
residual is the difference, the integration error of the conservative forces.
"""

import warp as wp
from warpscrew.kernels.contact_law import SQRT_5_6, ContactForce

# EnergyLoads.vector columns (n, VECTOR_COLUMNS) [N, N m]
LEDGER_NORMAL_DAMPING = wp.constant(0)  # the normal dashpot's force on the body
LEDGER_TANGENT_DAMPING = wp.constant(1)  # the tangential dashpot's force (stick only)
LEDGER_TANGENT_DAMPING_TORQUE = wp.constant(2)
LEDGER_TANGENT = wp.constant(3)  # the whole tangential force (spring + dashpot, capped)
LEDGER_TANGENT_TORQUE = wp.constant(4)
# the normal dashpot's torque: zero on a sphere (the normal passes through its centre), not on
# a fibre node, whose share of a segment contact acts at the contact surface
LEDGER_NORMAL_DAMPING_TORQUE = wp.constant(5)
VECTOR_COLUMNS = 6

# EnergyLoads.scalar columns (n, SCALAR_COLUMNS)
LEDGER_FRICTION = wp.constant(0)  # energy the Coulomb cap's slip dissipated this step [J]
LEDGER_HERTZ = wp.constant(1)  # Hertz potential of the contacts now [J]
LEDGER_DRIVE_POWER = wp.constant(2)  # F . v_wall of the screw (helicoid) [W]
LEDGER_WALL_POWER = wp.constant(3)  # F . v_wall of the rotating shafts [W]
LEDGER_WALL_NORMAL_DAMPING = wp.constant(4)  # the dashpot part of F . v_wall [W]
LEDGER_WALL_TANGENT_DAMPING = wp.constant(5)
LEDGER_WALL_TANGENT = wp.constant(6)
SCALAR_COLUMNS = 7

# the ledger's float64 accumulators (warpscrew/energy.py TERMS names them)
TERM_GRAVITY = wp.constant(0)
TERM_DRIVE = wp.constant(1)
TERM_WALL = wp.constant(2)
TERM_NORMAL_DAMPING = wp.constant(3)
TERM_TANGENT_DAMPING = wp.constant(4)
TERM_FRICTION = wp.constant(5)
TERM_TANGENT_SPRING = wp.constant(6)
TERM_ROLLING = wp.constant(7)
TERM_HERTZ_WORK = wp.constant(8)  # work of the elastic normal forces (diagnostic)
TERM_ROUNDING = wp.constant(9)  # kinetic energy the float32 velocities' rounding made
TERM_COUNT = 10
# the state now: translational and rotational kinetic energy, Hertz potential, peak speed
NOW_KINETIC = wp.constant(0)
NOW_ROTATION = wp.constant(1)
NOW_HERTZ = wp.constant(2)
NOW_COUNT = 3


@wp.struct
class EnergyLoads:
    """Per-body parts of the contact loads of one step, written by the contact kernels built
    with ``ledger`` and cleared by the kernel that reads them: ``vector`` (n, 6) [N, N m] at
    the LEDGER_* vector columns, ``scalar`` (n, 7) [J, W] at the scalar columns. Left empty
    (and never touched) by kernels built without the ledger."""

    vector: wp.array2d(dtype=wp.vec3)
    scalar: wp.array2d(dtype=float)


@wp.struct
class ContactTerms:
    """One contact force split into its parts, on this body: the normal dashpot's force [N],
    the tangential dashpot's force [N] (zero while sliding), the whole tangential force [N],
    the energy the Coulomb cap's slip dissipated in this step [J] (>= 0) and the Hertz
    potential [J]."""

    normal_damping: wp.vec3
    tangent_damping: wp.vec3
    tangent: wp.vec3
    friction: float
    potential: float


@wp.func
def hertz_elastic(overlap: float, effective_radius: float, effective_youngs: float) -> float:
    """F_el = 4/3 E* sqrt(R*) delta^(3/2) [N], as kernels/contact_law.py ``hertz_normal``."""
    return (4.0 / 3.0) * effective_youngs * wp.sqrt(effective_radius * overlap) * overlap


@wp.func
def contact_terms_mindlin(
    cf: ContactForce,
    spring: wp.vec3,
    normal: wp.vec3,
    relative_velocity: wp.vec3,
    overlap: float,
    effective_radius: float,
    effective_mass: float,
    effective_shear: float,
    effective_youngs: float,
    damping_ratio: float,
    friction: float,
    dt: float,
) -> ContactTerms:
    """:class:`ContactTerms` of ``cf``, the result of kernels/contact_law.py
    ``hertz_mindlin`` for these arguments (``spring``: the history before the call).

    The trial spring is formed again as the law forms it (rotated into the tangent plane,
    rescaled, plus v_t dt). Sliding (S_t |xi| > mu F_n): no dashpot, and the slip the cap
    removes, xi_trial - xi_new, dissipates -F_t . (xi_trial - xi_new) = mu F_n (|xi_trial| -
    |xi_new|) >= 0 [J]. Sticking: the dashpot part is -c v_t, scaled as the law scales the
    total where it would pass mu F_n (the spring unchanged, no slip).
    """
    normal_speed = -wp.dot(relative_velocity, normal)
    elastic = hertz_elastic(overlap, effective_radius, effective_youngs)
    tangential_velocity = relative_velocity + normal_speed * normal
    length_old = wp.length(spring)
    xi = spring - wp.dot(spring, normal) * normal
    length_new = wp.length(xi)
    if length_new > 1.0e-30:
        xi = xi * (length_old / length_new)
    xi = xi + tangential_velocity * dt
    stiffness_tangential = 8.0 * effective_shear * wp.sqrt(effective_radius * overlap)
    damping = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(stiffness_tangential * effective_mass)
    tangent = cf.force - cf.normal_force * normal
    limit = friction * cf.normal_force
    t = ContactTerms()
    t.normal_damping = (cf.normal_force - elastic) * normal
    t.tangent = tangent
    t.tangent_damping = wp.vec3(0.0)
    t.friction = 0.0
    if stiffness_tangential * wp.length(xi) > limit:
        t.friction = -wp.dot(tangent, xi - cf.spring)
    else:
        dashpot = -damping * tangential_velocity
        total = wp.length(-stiffness_tangential * xi + dashpot)
        if total > limit:
            dashpot = dashpot * (limit / total)
        t.tangent_damping = dashpot
    t.potential = 0.4 * elastic * overlap
    return t


@wp.func
def contact_terms_coulomb(
    cf: ContactForce,
    spring: wp.vec3,
    normal: wp.vec3,
    relative_velocity: wp.vec3,
    overlap: float,
    effective_radius: float,
    effective_mass: float,
    effective_shear: float,
    effective_youngs: float,
    damping_ratio: float,
    friction: float,
    dt: float,
) -> ContactTerms:
    """:class:`ContactTerms` of kernels/contact_law.py ``hertz_coulomb``: the history-free
    tangential force opposes v_t, so all of it is friction, dissipating -F_t . v_t dt >= 0."""
    normal_speed = -wp.dot(relative_velocity, normal)
    elastic = hertz_elastic(overlap, effective_radius, effective_youngs)
    tangential_velocity = relative_velocity + normal_speed * normal
    t = ContactTerms()
    t.normal_damping = (cf.normal_force - elastic) * normal
    t.tangent = cf.force - cf.normal_force * normal
    t.tangent_damping = wp.vec3(0.0)
    t.friction = -wp.dot(t.tangent, tangential_velocity) * dt
    t.potential = 0.4 * elastic * overlap
    return t


def contact_terms(tangential: str):
    """The :class:`ContactTerms` func of a tangential model ("mindlin" or "coulomb")."""
    return contact_terms_mindlin if tangential == "mindlin" else contact_terms_coulomb


@wp.func
def ledger_add_contact(
    energy: EnergyLoads, i: int, terms: ContactTerms, arm: wp.vec3, weight: float
):
    """Add a contact's parts on body i (``arm``: centre -> contact point [m], for the
    torques) to its row; ``weight`` scales the contact's scalars (1/2 on a full list, where
    both bodies see the pair)."""
    wp.atomic_add(energy.vector, i, LEDGER_NORMAL_DAMPING, terms.normal_damping)
    wp.atomic_add(energy.vector, i, LEDGER_TANGENT_DAMPING, terms.tangent_damping)
    wp.atomic_add(
        energy.vector, i, LEDGER_TANGENT_DAMPING_TORQUE, wp.cross(arm, terms.tangent_damping)
    )
    wp.atomic_add(energy.vector, i, LEDGER_TANGENT, terms.tangent)
    wp.atomic_add(energy.vector, i, LEDGER_TANGENT_TORQUE, wp.cross(arm, terms.tangent))
    wp.atomic_add(energy.scalar, i, LEDGER_FRICTION, weight * terms.friction)
    wp.atomic_add(energy.scalar, i, LEDGER_HERTZ, weight * terms.potential)


@wp.func
def ledger_add_reaction(energy: EnergyLoads, j: int, terms: ContactTerms, arm: wp.vec3):
    """The reaction of a contact on body j (half list: the parts with their sign turned, the
    torques about j's centre, ``arm``: j's centre -> contact point [m]); the scalars stay with
    the body that added the action."""
    wp.atomic_sub(energy.vector, j, LEDGER_NORMAL_DAMPING, terms.normal_damping)
    wp.atomic_sub(energy.vector, j, LEDGER_TANGENT_DAMPING, terms.tangent_damping)
    wp.atomic_sub(
        energy.vector, j, LEDGER_TANGENT_DAMPING_TORQUE, wp.cross(arm, terms.tangent_damping)
    )
    wp.atomic_sub(energy.vector, j, LEDGER_TANGENT, terms.tangent)
    wp.atomic_sub(energy.vector, j, LEDGER_TANGENT_TORQUE, wp.cross(arm, terms.tangent))


@wp.func
def ledger_add_wall_power(
    energy: EnergyLoads,
    i: int,
    terms: ContactTerms,
    force: wp.vec3,
    wall_velocity: wp.vec3,
    column: int,
):
    """A moving wall's power on body i [W]: F . v_wall of the whole force into ``column``
    (LEDGER_DRIVE_POWER or LEDGER_WALL_POWER) and of each part into its wall column, so that
    the parts' internal work is their work on the body less this."""
    wp.atomic_add(energy.scalar, i, column, wp.dot(force, wall_velocity))
    wp.atomic_add(
        energy.scalar, i, LEDGER_WALL_NORMAL_DAMPING, wp.dot(terms.normal_damping, wall_velocity)
    )
    wp.atomic_add(
        energy.scalar,
        i,
        LEDGER_WALL_TANGENT_DAMPING,
        wp.dot(terms.tangent_damping, wall_velocity),
    )
    wp.atomic_add(energy.scalar, i, LEDGER_WALL_TANGENT, wp.dot(terms.tangent, wall_velocity))


@wp.func
def shrink_spin(w: wp.vec3, rolling: float, inertia: float, half_dt: float) -> wp.vec3:
    """The rolling resistance's shrink of kernels/integrate.py ``spin_half_kick`` (after its
    torque kick): |w| -> max(|w| - (dt/2) M_r / I, 0)."""
    magnitude = wp.length(w)
    loss = rolling * half_dt / inertia
    if magnitude > loss:
        return w * ((magnitude - loss) / magnitude)
    return wp.vec3(0.0)


@wp.func
def part_work(
    energy: EnergyLoads,
    i: int,
    column: int,
    torque_column: int,
    velocity: wp.vec3,
    spin: wp.vec3,
    half_dt: float,
) -> float:
    """(dt/2) (F_k . v + T_k . w) [J] of one part; torque_column < 0: a force only."""
    work = wp.dot(energy.vector[i, column], velocity)
    if torque_column >= 0:
        work += wp.dot(energy.vector[i, torque_column], spin)
    return work * half_dt


@wp.kernel
def particle_energy(
    # model
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    # state in: velocities before the step's second half kick, the loads of this step
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_angular_velocity: wp.array(dtype=wp.vec3),
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    particle_rolling: wp.array(dtype=float),
    # parameters
    gravity: wp.vec3,
    dt: float,
    full_step: int,
    count_second: int,
    # outputs
    energy: EnergyLoads,
    ledger: wp.array(dtype=wp.float64),
    pending: wp.array(dtype=wp.float64),
    now: wp.array(dtype=wp.float64),
    speed_max: wp.array(dtype=float),
):
    """One particle's share of the ledger at level m (see the module docstring); launched just
    before the second half kick with v_(m-1/2) (``full_step`` = 0), or once at the start with
    the full-step v_0 (``full_step`` = 1: no second half kick, nothing before level 0);
    ``count_second`` = 0 leaves the second half kick's work out (the ledger starts at v_m).

    ledger (TERM_COUNT,) += the work of both half kicks [J]; pending (TERM_COUNT,) += that of
    the first half kick of the next step (so ledger - pending is the ledger at v_m); now
    (NOW_COUNT,) += the kinetic energy at v_m and the Hertz potential; speed_max[0] <- max
    |v_m| [m/s]. The row of ``energy`` is cleared for the next step's contacts. Sums are
    float64 atomics: run it on one CPU thread (warpscrew/energy.py)."""
    i = wp.tid()
    h = 0.5 * dt
    m = particle_mass[i]
    inertia = particle_inertia[i]
    force = particle_force[i]
    torque = particle_torque[i]
    rolling = particle_rolling[i]
    kick = h * (force / m + gravity)
    spin_kick = torque * (h / inertia)
    v_a = particle_velocity[i]
    w_a = particle_angular_velocity[i]
    v_m = v_a
    w_m = w_a
    if full_step == 0:
        v_m = v_a + kick
        w_m = shrink_spin(w_a + spin_kick, rolling, inertia, h)
    v_b = v_m + kick
    pre_b = w_m + spin_kick
    w_b = shrink_spin(pre_b, rolling, inertia, h)
    # the mid velocities of the two half kicks (second of level m, first of the next step)
    mid_a = 0.5 * (v_a + v_m)
    spin_a = 0.5 * (w_a + w_a + spin_kick)
    mid_b = 0.5 * (v_m + v_b)
    spin_b = 0.5 * (w_m + pre_b)
    second = float(count_second * (1 - full_step))
    for half in range(2):
        mid = mid_b
        spin = spin_b
        weight = 1.0
        if half == 0:
            mid = mid_a
            spin = spin_a
            weight = second
        if weight > 0.0:
            contact = (wp.dot(force, mid) + wp.dot(torque, spin)) * h
            normal_damping = part_work(energy, i, LEDGER_NORMAL_DAMPING, -1, mid, spin, h)
            tangent_damping = part_work(
                energy, i, LEDGER_TANGENT_DAMPING, LEDGER_TANGENT_DAMPING_TORQUE, mid, spin, h
            )
            tangent = part_work(energy, i, LEDGER_TANGENT, LEDGER_TANGENT_TORQUE, mid, spin, h)
            # the wall powers and the slip's loss of this step, half to each half kick
            drive = energy.scalar[i, LEDGER_DRIVE_POWER] * h
            wall = energy.scalar[i, LEDGER_WALL_POWER] * h
            wall_nd = energy.scalar[i, LEDGER_WALL_NORMAL_DAMPING] * h
            wall_td = energy.scalar[i, LEDGER_WALL_TANGENT_DAMPING] * h
            wall_t = energy.scalar[i, LEDGER_WALL_TANGENT] * h
            slip = 0.5 * energy.scalar[i, LEDGER_FRICTION]
            # internal work of each part: on the body, less what the moving wall put in
            normal_damping_loss = -(normal_damping - wall_nd)
            tangent_damping_loss = -(tangent_damping - wall_td)
            elastic = (contact - normal_damping - tangent) - (drive + wall - wall_nd - wall_t)
            spring = -(tangent - wall_t) - tangent_damping_loss - slip
            roll = float(0.0)
            if half == 0:
                pre_a = w_a + spin_kick
                roll = 0.5 * inertia * (wp.dot(pre_a, pre_a) - wp.dot(w_m, w_m))
            else:
                roll = 0.5 * inertia * (wp.dot(pre_b, pre_b) - wp.dot(w_b, w_b))
            # the float32 state holds v + (dt/2) a rounded: with dt a small next to ulp(v)
            # the kinetic energy it gains differs from the work of the forces (a free fall of
            # 0.09 m at dt = 2.6e-6 s: 1e-3 of it), a part of the residual named here
            v_from = v_a
            v_to = v_m
            w_from = w_a
            pre = w_a + spin_kick
            if half == 1:
                v_from = v_m
                v_to = v_b
                w_from = w_m
                pre = pre_b
            gained = 0.5 * m * (wp.dot(v_to, v_to) - wp.dot(v_from, v_from)) + 0.5 * inertia * (
                wp.dot(pre, pre) - wp.dot(w_from, w_from)
            )
            rounding = gained - (contact + m * wp.dot(gravity, mid) * h)
            values = wp.vector(
                m * wp.dot(gravity, mid) * h,
                drive,
                wall,
                normal_damping_loss,
                tangent_damping_loss,
                slip,
                spring,
                roll,
                elastic,
                rounding,
                length=10,
                dtype=float,
            )
            for k in range(TERM_COUNT):
                wp.atomic_add(ledger, k, wp.float64(values[k]))
                if half == 1:
                    wp.atomic_add(pending, k, wp.float64(values[k]))
    wp.atomic_add(now, NOW_KINETIC, wp.float64(0.5 * m * wp.dot(v_m, v_m)))
    wp.atomic_add(now, NOW_ROTATION, wp.float64(0.5 * inertia * wp.dot(w_m, w_m)))
    wp.atomic_add(now, NOW_HERTZ, wp.float64(energy.scalar[i, LEDGER_HERTZ]))
    wp.atomic_max(speed_max, 0, wp.length(v_m))
    for k in range(VECTOR_COLUMNS):
        energy.vector[i, k] = wp.vec3(0.0)
    for k in range(SCALAR_COLUMNS):
        energy.scalar[i, k] = 0.0
