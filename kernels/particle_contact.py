"""Particle forces against the walls (planes, tube insides, rotating shafts, a rigid flight).

One kernel per physics variant: :func:`make_particle_force_kernel` specialises at compile time on
the tangential model, rolling friction and the wall types the scene has, so a scene pays only
for the physics it asks for (``wp.static`` removes the unused branches). It runs first in a
force pass and assigns the per-particle sums; the sphere-sphere pairs are added by
warpscrew/kernels/particle_pairs.py.

``precision = "float64"`` (kernels/precision.py): the particle position is a vec3d and each wall's
small geometric quantity -- the plane's overlap r - (x - p) . n, the radial offset from a tube
or shaft axis and its overlap, the helicoid's local offset -- is formed in float64 and rounded
once to float32; the wall data and the contact law stay float32. Lever arms about an axis drop
their axial component there (it adds nothing to a x r or to a moment about a), so no large
coordinate enters float32.
"""

import functools

import warp as wp
from warpscrew.kernels.cohesion import jkr_holds, jkr_law
from warpscrew.kernels.contact_law import hertz_coulomb, hertz_mindlin
from warpscrew.kernels.drive import drive_speed
from warpscrew.kernels.energy import (
    LEDGER_DRIVE_POWER,
    LEDGER_WALL_POWER,
    EnergyLoads,
    contact_terms,
    ledger_add_contact,
    ledger_add_wall_power,
)
from warpscrew.kernels.helicoid import (
    Helicoid,
    helicoid_closest_rel,
    helicoid_lever,
    helicoid_local,
    helicoid_moment_rel,
    helicoid_velocity_rel,
)
from warpscrew.kernels.precision import position_vector


@wp.struct
class PairParams:
    """Material-pair tables, flattened (M * M): E* [Pa], G* [Pa], damping ratio zeta [-],
    friction mu [-], rolling friction mu_r [-], JKR work of adhesion gamma [J/m^2] (read only by
    kernels built with ``cohesion``: kernels/cohesion.py)."""

    youngs: wp.array(dtype=float)
    shear: wp.array(dtype=float)
    damping: wp.array(dtype=float)
    friction: wp.array(dtype=float)
    rolling: wp.array(dtype=float)
    material_count: int
    cohesion: wp.array(dtype=float)


@wp.struct
class Walls:
    """Analytic walls. Planes: point, unit normal. Tubes (inside of a cylinder) and shafts
    (outside, rotating): origin, unit axis, radius, length. A shaft is at rest until
    ``shaft_start_time`` [s], then its speed ramps linearly from 0 to ``shaft_omega`` [rad/s]
    over ``shaft_ramp_time`` [s] (kernels/drive.py). ``helicoid``: the rigid flight of a
    screw (kernels/helicoid.py; used only by kernels built with ``helicoid=True``).
    History slots: planes, tubes, shafts, then one for the helicoid."""

    plane_point: wp.array(dtype=wp.vec3)
    plane_normal: wp.array(dtype=wp.vec3)
    plane_material: wp.array(dtype=int)
    plane_count: int
    tube_origin: wp.array(dtype=wp.vec3)
    tube_axis: wp.array(dtype=wp.vec3)
    tube_radius: wp.array(dtype=float)
    tube_length: wp.array(dtype=float)
    tube_material: wp.array(dtype=int)
    tube_count: int
    shaft_origin: wp.array(dtype=wp.vec3)
    shaft_axis: wp.array(dtype=wp.vec3)
    shaft_radius: wp.array(dtype=float)
    shaft_length: wp.array(dtype=float)
    shaft_material: wp.array(dtype=int)
    shaft_omega: wp.array(dtype=float)
    shaft_start_time: wp.array(dtype=float)
    shaft_ramp_time: wp.array(dtype=float)
    shaft_count: int
    slot_count: int
    helicoid: Helicoid


@wp.func
def shaft_speed(walls: Walls, s: int, time: float) -> float:
    """omega_s(t) [rad/s]: 0 until t0, then omega_s min(1, (t - t0) / T) (kernels/drive.py)."""
    return drive_speed(
        walls.shaft_omega[s], walls.shaft_start_time[s], walls.shaft_ramp_time[s], time
    )


@wp.func
def plane_overlap(x: wp.vec3, point: wp.vec3, normal: wp.vec3, radius: float) -> float:
    """Overlap r - (x - p) . n [m] of a sphere of centre x with a plane."""
    gap = wp.dot(x - point, normal)
    return radius - gap


@wp.func
def plane_overlap(
    x: wp.vec3d,
    point: wp.vec3,
    normal: wp.vec3,  # noqa: F811
    radius: float,
) -> float:
    """As above in float64 (Warp overload by argument type), rounded once."""
    gap = wp.dot(x - wp.vec3d(point), wp.vec3d(normal))
    return float(wp.float64(radius) - gap)


@wp.func
def tube_geometry(x: wp.vec3, origin: wp.vec3, axis: wp.vec3, tube_radius: float, radius: float):
    """(s, r, rho, overlap) of a sphere inside a tube: axial coordinate s = (x - o) . a [m],
    radial offset r = (x - o) - s a [m], rho = |r|, overlap = radius - (R - rho) [m]."""
    rel = x - origin
    s = wp.dot(rel, axis)
    radial = rel - s * axis
    rho = wp.length(radial)
    return s, radial, rho, radius - (tube_radius - rho)


@wp.func
def tube_geometry(
    x: wp.vec3d,
    origin: wp.vec3,
    axis: wp.vec3,  # noqa: F811
    tube_radius: float,
    radius: float,
):
    """As above, everything in float64 and each result rounded once."""
    rel = x - wp.vec3d(origin)
    a = wp.vec3d(axis)
    s = wp.dot(rel, a)
    radial = rel - s * a
    rho = wp.length(radial)
    overlap = wp.float64(radius) - (wp.float64(tube_radius) - rho)
    return float(s), wp.vec3(radial), float(rho), float(overlap)


@wp.func
def shaft_geometry(x: wp.vec3, origin: wp.vec3, axis: wp.vec3, shaft_radius: float, radius: float):
    """(s, r, rho, overlap) of a sphere outside a shaft, overlap = radius - (rho - R) [m]."""
    rel = x - origin
    s = wp.dot(rel, axis)
    radial = rel - s * axis
    rho = wp.length(radial)
    return s, radial, rho, radius - (rho - shaft_radius)


@wp.func
def shaft_geometry(
    x: wp.vec3d,
    origin: wp.vec3,
    axis: wp.vec3,  # noqa: F811
    shaft_radius: float,
    radius: float,
):
    """As above, everything in float64 and each result rounded once."""
    rel = x - wp.vec3d(origin)
    a = wp.vec3d(axis)
    s = wp.dot(rel, a)
    radial = rel - s * a
    rho = wp.length(radial)
    overlap = wp.float64(radius) - (rho - wp.float64(shaft_radius))
    return float(s), wp.vec3(radial), float(rho), float(overlap)


@wp.func
def axis_lever(x: wp.vec3, origin: wp.vec3, radial: wp.vec3, offset: wp.vec3) -> wp.vec3:
    """Lever p - o [m] of the contact point p = x - offset about the axis through o."""
    return (x - offset) - origin


@wp.func
def axis_lever(
    x: wp.vec3d,
    origin: wp.vec3,
    radial: wp.vec3,  # noqa: F811
    offset: wp.vec3,
) -> wp.vec3:
    """The lever without its axial part: r - offset (the same a x (p - o) and moment)."""
    return radial - offset


@functools.cache
def make_particle_wall_loads(
    tangential: str,
    rolling: bool,
    planes: bool,
    tubes: bool,
    shafts: bool,
    helicoid: bool = False,
    precision: str = "float32",
    ledger: bool = False,
    cohesion: bool = False,
):
    """The sphere-wall loads of one sphere, as a ``wp.func`` for one physics variant (cached):
    ``particle_wall_loads(i, ...) -> (force [N], torque [N m], rolling budget [N m], contact
    count)`` of sphere i against every wall, updating its wall springs in place, adding the
    walls' moments to ``shaft_torque`` and raising ``guard`` for an escaped sphere. Used by the
    wall kernel (:func:`make_particle_force_kernel`) and by the fused wall + pair kernel of
    warpscrew/kernels/particle_pairs.py; the arguments are those of the wall kernel.
    ``ledger``: each contact's parts also go to ``energy`` (kernels/energy.py), a moving
    wall's power too; without it ``energy`` is never read (callers pass ``EnergyLoads()``).
    ``cohesion``: JKR (kernels/cohesion.py; ``pairs.cohesion``), a contact held below zero
    overlap down to delta_c; not with ``ledger`` (warpscrew/energy.py refuses it).
    """
    position_vec = position_vector(precision)
    pair_law = hertz_mindlin if tangential == "mindlin" else hertz_coulomb
    cohesive_law = jkr_law(tangential)
    terms_of = contact_terms(tangential)

    @wp.func(module="unique")
    def particle_wall_loads(
        i: int,
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        walls: Walls,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        time: wp.array(dtype=wp.float64),
        # parameters
        dt: float,
        # outputs (updated in place)
        wall_spring: wp.array(dtype=wp.vec3),
        shaft_torque: wp.array(dtype=wp.float64),
        guard: wp.array(dtype=int),
        energy: EnergyLoads,
    ):
        xi = particle_position[i]
        vi = particle_velocity[i]
        wi = particle_angular_velocity[i]
        ri = particle_radius[i]
        mi = particle_mass[i]
        mat_i = particle_material[i]
        force = wp.vec3(0.0)
        torque = wp.vec3(0.0)
        rolling_budget = float(0.0)
        contacts = int(0)
        t = float(time[0])  # float64 sum on the device, rounded once [s]

        # ---- walls (R* = R_i, m* = m_i: a wall is flat and immovable at contact scale) ---
        if wp.static(planes):
            for w in range(walls.plane_count):
                slot = i * walls.slot_count + w
                n = walls.plane_normal[w]
                overlap = plane_overlap(xi, walls.plane_point[w], n, ri)
                touching = overlap > 0.0
                if wp.static(cohesion):
                    q = mat_i * pairs.material_count + walls.plane_material[w]
                    touching = jkr_holds(
                        overlap, wall_spring[slot], ri, pairs.youngs[q], pairs.cohesion[q],
                    )  # fmt: skip
                if touching:
                    arm = ri - overlap
                    v_rel = vi + wp.cross(wi, -arm * n)
                    p = mat_i * pairs.material_count + walls.plane_material[w]
                    spring_old = wall_spring[slot]
                    if wp.static(cohesion):
                        cf = cohesive_law(
                            overlap, n, v_rel, spring_old, ri, mi, pairs.youngs[p],
                            pairs.shear[p], pairs.damping[p], pairs.friction[p], dt,
                            pairs.cohesion[p],
                        )  # fmt: skip
                    else:
                        cf = pair_law(
                            overlap,
                            n,
                            v_rel,
                            spring_old,
                            ri,
                            mi,
                            pairs.youngs[p],
                            pairs.shear[p],
                            pairs.damping[p],
                            pairs.friction[p],
                            dt,
                        )
                    wall_spring[slot] = cf.spring
                    force += cf.force
                    torque += wp.cross(-arm * n, cf.force)
                    if wp.static(ledger):
                        terms = terms_of(
                            cf, spring_old, n, v_rel, overlap, ri, mi, pairs.shear[p],
                            pairs.youngs[p], pairs.damping[p], pairs.friction[p], dt,
                        )  # fmt: skip
                        ledger_add_contact(energy, i, terms, -arm * n, 1.0)
                    if wp.static(rolling):
                        rolling_budget += pairs.rolling[p] * cf.normal_force * arm
                    contacts += 1
                else:
                    wall_spring[slot] = wp.vec3(0.0)

        if wp.static(tubes):
            for w in range(walls.tube_count):
                slot = i * walls.slot_count + walls.plane_count + w
                s, radial, rho, overlap = tube_geometry(
                    xi, walls.tube_origin[w], walls.tube_axis[w], walls.tube_radius[w], ri
                )
                inside = rho < walls.tube_radius[w]  # a centre beyond the wall has escaped
                within = s >= 0.0 and s <= walls.tube_length[w]
                touching = overlap > 0.0
                if wp.static(cohesion):
                    q = mat_i * pairs.material_count + walls.tube_material[w]
                    touching = jkr_holds(
                        overlap, wall_spring[slot], ri, pairs.youngs[q], pairs.cohesion[q],
                    )  # fmt: skip
                if touching and inside and within and rho > 0.0:
                    n = -radial / rho  # from the wall towards the axis
                    arm = ri - overlap
                    v_rel = vi + wp.cross(wi, -arm * n)
                    p = mat_i * pairs.material_count + walls.tube_material[w]
                    spring_old = wall_spring[slot]
                    if wp.static(cohesion):
                        cf = cohesive_law(
                            overlap, n, v_rel, spring_old, ri, mi, pairs.youngs[p],
                            pairs.shear[p], pairs.damping[p], pairs.friction[p], dt,
                            pairs.cohesion[p],
                        )  # fmt: skip
                    else:
                        cf = pair_law(
                            overlap,
                            n,
                            v_rel,
                            spring_old,
                            ri,
                            mi,
                            pairs.youngs[p],
                            pairs.shear[p],
                            pairs.damping[p],
                            pairs.friction[p],
                            dt,
                        )
                    wall_spring[slot] = cf.spring
                    force += cf.force
                    torque += wp.cross(-arm * n, cf.force)
                    if wp.static(ledger):
                        terms = terms_of(
                            cf, spring_old, n, v_rel, overlap, ri, mi, pairs.shear[p],
                            pairs.youngs[p], pairs.damping[p], pairs.friction[p], dt,
                        )  # fmt: skip
                        ledger_add_contact(energy, i, terms, -arm * n, 1.0)
                    if wp.static(rolling):
                        rolling_budget += pairs.rolling[p] * cf.normal_force * arm
                    contacts += 1
                else:
                    wall_spring[slot] = wp.vec3(0.0)
                    # wholly outside the wall within its length: the particle escaped
                    if not inside and within:
                        guard[0] = 3
                        guard[1] = i

        if wp.static(shafts):
            for w in range(walls.shaft_count):
                slot = i * walls.slot_count + walls.plane_count + walls.tube_count + w
                a = walls.shaft_axis[w]
                origin = walls.shaft_origin[w]
                s, radial, rho, overlap = shaft_geometry(xi, origin, a, walls.shaft_radius[w], ri)
                touching = overlap > 0.0
                if wp.static(cohesion):
                    q = mat_i * pairs.material_count + walls.shaft_material[w]
                    touching = jkr_holds(
                        overlap, wall_spring[slot], ri, pairs.youngs[q], pairs.cohesion[q],
                    )  # fmt: skip
                if touching and s >= 0.0 and s <= walls.shaft_length[w] and rho > 0.0:
                    n = radial / rho  # from the shaft surface outwards
                    arm = ri - overlap
                    lever = axis_lever(xi, origin, radial, arm * n)  # contact point - o
                    omega = shaft_speed(walls, w, t)
                    v_wall = wp.cross(omega * a, lever)
                    v_rel = vi + wp.cross(wi, -arm * n) - v_wall
                    p = mat_i * pairs.material_count + walls.shaft_material[w]
                    spring_old = wall_spring[slot]
                    if wp.static(cohesion):
                        cf = cohesive_law(
                            overlap, n, v_rel, spring_old, ri, mi, pairs.youngs[p],
                            pairs.shear[p], pairs.damping[p], pairs.friction[p], dt,
                            pairs.cohesion[p],
                        )  # fmt: skip
                    else:
                        cf = pair_law(
                            overlap,
                            n,
                            v_rel,
                            spring_old,
                            ri,
                            mi,
                            pairs.youngs[p],
                            pairs.shear[p],
                            pairs.damping[p],
                            pairs.friction[p],
                            dt,
                        )
                    wall_spring[slot] = cf.spring
                    force += cf.force
                    torque += wp.cross(-arm * n, cf.force)
                    if wp.static(ledger):
                        terms = terms_of(
                            cf, spring_old, n, v_rel, overlap, ri, mi, pairs.shear[p],
                            pairs.youngs[p], pairs.damping[p], pairs.friction[p], dt,
                        )  # fmt: skip
                        ledger_add_contact(energy, i, terms, -arm * n, 1.0)
                        ledger_add_wall_power(energy, i, terms, cf.force, v_wall, LEDGER_WALL_POWER)
                    if wp.static(rolling):
                        rolling_budget += pairs.rolling[p] * cf.normal_force * arm
                    contacts += 1
                    # moment about the shaft axis of the reaction -F at the contact point;
                    # accumulated per particle in float64 and summed in a fixed order later
                    moment = wp.dot(wp.cross(lever, -cf.force), a)
                    shaft_torque[i * walls.shaft_count + w] += wp.float64(moment)
                else:
                    wall_spring[slot] = wp.vec3(0.0)

        if wp.static(helicoid):
            hel = walls.helicoid
            slot = i * walls.slot_count + walls.plane_count + walls.tube_count + walls.shaft_count
            rel, shift = helicoid_local(hel, xi)  # xi - origin (- whole periods, float64)
            hp = helicoid_closest_rel(hel, rel, shift, t)
            overlap = ri + hel.half_thickness - hp.distance
            touching = overlap > 0.0
            if wp.static(cohesion):
                q = mat_i * pairs.material_count + hel.material
                touching = jkr_holds(
                    overlap, wall_spring[slot], ri, pairs.youngs[q], pairs.cohesion[q],
                )  # fmt: skip
            if touching and hp.inside != 0:
                n = hp.normal  # from the flight towards the centre
                arm = ri - overlap
                lever = helicoid_lever(hel, xi, rel, arm * n)  # contact point - origin
                v_rel = vi + wp.cross(wi, -arm * n) - helicoid_velocity_rel(hel, lever, t)
                p = mat_i * pairs.material_count + hel.material
                spring_old = wall_spring[slot]
                if wp.static(cohesion):
                    cf = cohesive_law(
                        overlap, n, v_rel, spring_old, ri, mi, pairs.youngs[p], pairs.shear[p],
                        pairs.damping[p], pairs.friction[p], dt, pairs.cohesion[p],
                    )  # fmt: skip
                else:
                    cf = pair_law(
                        overlap,
                        n,
                        v_rel,
                        spring_old,
                        ri,
                        mi,
                        pairs.youngs[p],
                        pairs.shear[p],
                        pairs.damping[p],
                        pairs.friction[p],
                        dt,
                    )
                wall_spring[slot] = cf.spring
                force += cf.force
                torque += wp.cross(-arm * n, cf.force)
                if wp.static(ledger):
                    terms = terms_of(
                        cf, spring_old, n, v_rel, overlap, ri, mi, pairs.shear[p],
                        pairs.youngs[p], pairs.damping[p], pairs.friction[p], dt,
                    )  # fmt: skip
                    ledger_add_contact(energy, i, terms, -arm * n, 1.0)
                    v_wall = helicoid_velocity_rel(hel, lever, t)
                    ledger_add_wall_power(energy, i, terms, cf.force, v_wall, LEDGER_DRIVE_POWER)
                if wp.static(rolling):
                    rolling_budget += pairs.rolling[p] * cf.normal_force * arm
                contacts += 1
                moment = helicoid_moment_rel(hel, lever, cf.force)
                shaft_torque[i * walls.shaft_count + walls.shaft_count - 1] += wp.float64(moment)
            else:
                wall_spring[slot] = wp.vec3(0.0)

        return force, torque, rolling_budget, contacts

    return particle_wall_loads


@functools.cache
def make_wall_near_kernel(planes: bool, tubes: bool, shafts: bool, precision: str = "float32"):
    """The near-wall flags of one wall variant (cached; static walls only: planes, tubes and
    the geometry of rotating shafts, not a helicoid, which moves).

    ``wall_near_flags``: wall_near[i] <- 1 where sphere i (radius r) is within ``reach`` [m]
    of a wall, r + reach > gap (the overlap of a sphere of radius r + reach > 0), or beyond a
    tube's wall (escaped: the wall kernel's guard must see it); else 0, and its wall springs
    (``slot_count`` per sphere) <- 0. With reach = the neighbour skin and the flags formed at a
    list build (or at the current positions of a loaded list), a sphere that is not near moves
    less than the skin before the next build (the rebuild rule, half the skin from the build
    positions), so it touches no wall until then: the wall kernel built with ``near_only``
    skips it, and its springs are zero as the full kernel would leave them (no overlap).
    """
    position_vec = position_vector(precision)

    @wp.kernel(module="unique")
    def wall_near_flags(
        # model
        particle_radius: wp.array(dtype=float),
        walls: Walls,
        # state in
        particle_position: wp.array(dtype=position_vec),
        # parameters
        reach: float,
        # outputs
        wall_spring: wp.array(dtype=wp.vec3),
        wall_near: wp.array(dtype=int),
    ):
        i = wp.tid()
        x = particle_position[i]
        r = particle_radius[i] + reach
        near = int(0)
        if wp.static(planes):
            for w in range(walls.plane_count):
                if plane_overlap(x, walls.plane_point[w], walls.plane_normal[w], r) > 0.0:
                    near = 1
        if wp.static(tubes):
            for w in range(walls.tube_count):
                _s, _radial, rho, overlap = tube_geometry(
                    x, walls.tube_origin[w], walls.tube_axis[w], walls.tube_radius[w], r
                )
                if overlap > 0.0 or rho >= walls.tube_radius[w]:
                    near = 1
        if wp.static(shafts):
            for w in range(walls.shaft_count):
                _s, _radial, _rho, overlap = shaft_geometry(
                    x, walls.shaft_origin[w], walls.shaft_axis[w], walls.shaft_radius[w], r
                )
                if overlap > 0.0:
                    near = 1
        if near == 0:
            for k in range(walls.slot_count):
                wall_spring[i * walls.slot_count + k] = wp.vec3(0.0)
        wall_near[i] = near

    return wall_near_flags


def make_particle_force_kernel(
    tangential: str,
    rolling: bool,
    planes: bool,
    tubes: bool,
    shafts: bool,
    helicoid: bool = False,
    precision: str = "float32",
    near_only: bool = False,
    ledger: bool = False,
    cohesion: bool = False,
):
    """Build the force kernel for one physics variant.

    tangential: ``"mindlin"`` (history) or ``"coulomb"`` (history-free); rolling: EDEM type-A
    rolling resistance on/off; planes/tubes/shafts: whether the scene has such walls;
    helicoid: a rigid screw flight (its moment goes to the last shaft's torque, the screw's).
    Sphere-wall contact only: it *assigns* the per-particle force, torque, rolling budget and
    contact count; the sphere-sphere pairs are added afterwards by the kernel of
    warpscrew/kernels/particle_pairs.py (full or half neighbour list). ``precision``:
    ``"float32"`` or ``"float64"`` particle positions (see the module docstring).
    ``near_only``: spheres whose ``wall_near`` flag is 0 (:func:`make_wall_near_kernel`) get
    zero sums without a wall test, bitwise what the full test gives them (no overlap, springs
    already zero); without it ``wall_near`` is not read. ``ledger``: the energy ledger's
    variant (:func:`make_wall_ledger_kernel`). ``cohesion``: JKR contacts (kernels/cohesion.py;
    the near-wall reach must then include the separation |delta_c|), not with the ledger.
    """
    if ledger:
        return make_wall_ledger_kernel(
            tangential, rolling, planes, tubes, shafts, helicoid, precision, near_only
        )
    position_vec = position_vector(precision)
    wall_loads = make_particle_wall_loads(
        tangential, rolling, planes, tubes, shafts, helicoid, precision, cohesion=cohesion
    )

    @wp.kernel(module="unique")
    def particle_force(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        walls: Walls,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        time: wp.array(dtype=wp.float64),
        # parameters
        dt: float,
        # outputs (springs are updated in place)
        wall_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        shaft_torque: wp.array(dtype=wp.float64),
        guard: wp.array(dtype=int),
        wall_near: wp.array(dtype=int),
        first: int,  # the first particle of this launch (CPU threads: warpscrew/parallel.py)
    ):
        i = wp.tid() + first
        if wp.static(near_only):
            if wall_near[i] == 0:  # no wall within reach until the next list build
                particle_force[i] = wp.vec3(0.0)
                particle_torque[i] = wp.vec3(0.0)
                particle_rolling[i] = 0.0
                particle_contacts[i] = 0
                return
        force, torque, rolling_budget, contacts = wall_loads(
            i,
            particle_radius,
            particle_mass,
            particle_material,
            pairs,
            walls,
            particle_position,
            particle_velocity,
            particle_angular_velocity,
            time,
            dt,
            wall_spring,
            shaft_torque,
            guard,
            EnergyLoads(),
        )
        particle_force[i] = force
        particle_torque[i] = torque
        particle_rolling[i] = rolling_budget
        particle_contacts[i] = contacts

    return particle_force


@functools.cache
def make_wall_ledger_kernel(
    tangential: str,
    rolling: bool,
    planes: bool,
    tubes: bool,
    shafts: bool,
    helicoid: bool = False,
    precision: str = "float32",
    near_only: bool = False,
):
    """The wall kernel of :func:`make_particle_force_kernel` with the energy ledger: the same
    loads, and each contact's parts added to ``energy`` (kernels/energy.py), its one extra
    argument before ``first`` (warpscrew/energy.py passes it)."""
    position_vec = position_vector(precision)
    wall_loads = make_particle_wall_loads(
        tangential, rolling, planes, tubes, shafts, helicoid, precision, True
    )

    @wp.kernel(module="unique")
    def particle_force_ledger(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        walls: Walls,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        time: wp.array(dtype=wp.float64),
        # parameters
        dt: float,
        # outputs (springs are updated in place)
        wall_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        shaft_torque: wp.array(dtype=wp.float64),
        guard: wp.array(dtype=int),
        wall_near: wp.array(dtype=int),
        energy: EnergyLoads,
        first: int,
    ):
        i = wp.tid() + first
        if wp.static(near_only):
            if wall_near[i] == 0:
                particle_force[i] = wp.vec3(0.0)
                particle_torque[i] = wp.vec3(0.0)
                particle_rolling[i] = 0.0
                particle_contacts[i] = 0
                return
        force, torque, rolling_budget, contacts = wall_loads(
            i,
            particle_radius,
            particle_mass,
            particle_material,
            pairs,
            walls,
            particle_position,
            particle_velocity,
            particle_angular_velocity,
            time,
            dt,
            wall_spring,
            shaft_torque,
            guard,
            energy,
        )
        particle_force[i] = force
        particle_torque[i] = torque
        particle_rolling[i] = rolling_budget
        particle_contacts[i] = contacts

    return particle_force_ledger
