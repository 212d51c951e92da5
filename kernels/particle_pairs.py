"""Sphere-sphere contact on the neighbour list, full (gather) or half (Newton's third law).

For every stored pair (i, j, image) thread i evaluates the pair law with the normal n from j to
i, the arms a_i = r_i - delta/2, a_j = r_j - delta/2 and the relative velocity of the contact
points. On a *full* list (both i<j and j<i stored) thread i keeps only the action on i: no
atomics, deterministic on the GPU. On a *half* list (each pair once, in the list of its lower
index: warpscrew/kernels/neighbours.py, ``half=True``) it also scatters the reaction to j:

    F_j = -F_i,   T_i = (-a_i n) x F_i,   T_j = (a_j n) x F_j = (-a_j n) x F_i,
    rolling budget: mu_r F_n a_i on i and mu_r F_n a_j on j (EDEM type A, each its own arm).

The half list is half the pair work of the full list, at the price of scattered adds to j; on
the CPU backend (one thread, sequential) the adds are plain and the result is deterministic; on
the GPU they are atomics (order-dependent float sums), so the GPU keeps the full list by
default. ``precision = "float64"``: positions and period are vec3d and the separation x_i - x_j
- image L a and the overlap r_i + r_j - |d| are formed in float64, then rounded to float32 for
the (float32) pair law (kernels/precision.py). Runs after the wall kernel
(warpscrew/kernels/particle_contact.py), which *assigns* the force arrays; this one adds to
them; on the full list the two run fused (:func:`make_wall_pair_kernel`: one pass over the
spheres, bitwise the two launches). The pair loop itself is a ``wp.func``
(:func:`make_pair_loads`) shared by both kernels.
"""

import functools

import warp as wp
from warpscrew.kernels.cohesion import jkr_holds, jkr_law
from warpscrew.kernels.contact_law import hertz_coulomb, hertz_mindlin
from warpscrew.kernels.energy import (
    EnergyLoads,
    contact_terms,
    ledger_add_contact,
    ledger_add_reaction,
)
from warpscrew.kernels.neighbours import list_slot
from warpscrew.kernels.particle_contact import PairParams, Walls, make_particle_wall_loads
from warpscrew.kernels.precision import image_shift, position_vector, separation


@functools.cache
def make_pair_loads(
    tangential: str,
    rolling: bool,
    half: bool,
    precision: str = "float32",
    uniform: bool = False,
    ledger: bool = False,
    cohesion: bool = False,
):
    """The pair loads of one sphere as a ``wp.func`` (cached): ``particle_pair_loads(i, ...)
    -> (force [N], torque [N m], rolling budget [N m], contact count)`` of sphere i from its
    list entries, updating their springs in place and, on a half list, scattering the reactions
    to j with atomics.

    ``tangential``: ``"mindlin"`` with history or ``"coulomb"``; ``rolling``: EDEM type-A
    rolling budget on/off; ``half``: the list stores each pair once and the reaction is
    scattered to j; ``precision``: ``"float32"`` or ``"float64"`` particle positions;
    ``uniform``: every sphere has sphere i's radius, mass and material (a monodisperse
    one-material scene), so j's are not gathered (the same values: bitwise the general code on
    such a scene); ``ledger``: each contact's parts also go to ``energy`` (kernels/energy.py;
    the reaction to j on a half list, the scalars halved on a full list, where both spheres
    see the pair), which is never read without it (callers pass ``EnergyLoads()``);
    ``cohesion``: JKR (kernels/cohesion.py, ``pairs.cohesion``), a pair held below zero overlap
    down to delta_c (the list's skin must include |delta_c|), not with ``ledger``."""
    position_vec = position_vector(precision)
    pair_law = hertz_mindlin if tangential == "mindlin" else hertz_coulomb
    cohesive_law = jkr_law(tangential)
    terms_of = contact_terms(tangential)
    pair_weight = 1.0 if half else 0.5

    @wp.func(module="unique")
    def particle_pair_loads(
        i: int,
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,  # the list layout (kernels/neighbours.py list_slot)
        period: position_vec,
        dt: float,
        # outputs (springs updated in place; on a half list, j's loads added to)
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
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
        for k in range(neighbour_count[i]):
            slot = list_slot(i, k, slot_stride)
            code = neighbour_index[slot]
            j = code // 3
            if wp.static(uniform):
                rj = ri
            else:
                rj = particle_radius[j]
            overlap, dist, d = separation(
                xi - particle_position[j] - image_shift(code - 3 * j - 1, period), ri + rj
            )
            touching = overlap > 0.0
            if wp.static(cohesion):
                q = mat_i * pairs.material_count + particle_material[j]
                touching = jkr_holds(
                    overlap, neighbour_spring[slot], ri * rj / (ri + rj), pairs.youngs[q],
                    pairs.cohesion[q],
                )  # fmt: skip
            if touching and dist > 0.0:
                n = d / dist
                arm_i = ri - 0.5 * overlap
                arm_j = rj - 0.5 * overlap
                v_rel = (vi + wp.cross(wi, -arm_i * n)) - (
                    particle_velocity[j] + wp.cross(particle_angular_velocity[j], arm_j * n)
                )
                if wp.static(uniform):
                    p = mat_i * pairs.material_count + mat_i
                    mj = mi
                else:
                    p = mat_i * pairs.material_count + particle_material[j]
                    mj = particle_mass[j]
                spring_old = neighbour_spring[slot]
                if wp.static(cohesion):
                    cf = cohesive_law(
                        overlap, n, v_rel, spring_old, ri * rj / (ri + rj), mi * mj / (mi + mj),
                        pairs.youngs[p], pairs.shear[p], pairs.damping[p], pairs.friction[p], dt,
                        pairs.cohesion[p],
                    )  # fmt: skip
                else:
                    cf = pair_law(
                        overlap,
                        n,
                        v_rel,
                        spring_old,
                        ri * rj / (ri + rj),
                        mi * mj / (mi + mj),
                        pairs.youngs[p],
                        pairs.shear[p],
                        pairs.damping[p],
                        pairs.friction[p],
                        dt,
                    )
                neighbour_spring[slot] = cf.spring
                force += cf.force
                torque += wp.cross(-arm_i * n, cf.force)
                if wp.static(rolling):
                    rolling_budget += pairs.rolling[p] * cf.normal_force * arm_i
                contacts += 1
                if wp.static(half):  # the reaction on j: F_j = -F_i
                    wp.atomic_sub(particle_force, j, cf.force)
                    wp.atomic_add(particle_torque, j, wp.cross(-arm_j * n, cf.force))
                    if wp.static(rolling):
                        wp.atomic_add(
                            particle_rolling, j, pairs.rolling[p] * cf.normal_force * arm_j
                        )
                    wp.atomic_add(particle_contacts, j, 1)
                if wp.static(ledger):
                    terms = terms_of(
                        cf, spring_old, n, v_rel, overlap, ri * rj / (ri + rj), mi * mj / (mi + mj),
                        pairs.shear[p], pairs.youngs[p], pairs.damping[p], pairs.friction[p], dt,
                    )  # fmt: skip
                    ledger_add_contact(energy, i, terms, -arm_i * n, pair_weight)
                    if wp.static(half):
                        ledger_add_reaction(energy, j, terms, arm_j * n)
            else:
                neighbour_spring[slot] = wp.vec3(0.0)
        return force, torque, rolling_budget, contacts

    return particle_pair_loads


def make_pair_kernel(
    tangential: str,
    rolling: bool,
    half: bool,
    precision: str = "float32",
    cuda_max_registers: int | None = None,
    uniform: bool = False,
    ledger: bool = False,
    cohesion: bool = False,
):
    """The pair kernel for one physics variant (the arguments as :func:`make_pair_loads`): it
    adds the pair loads to the force arrays the wall kernel assigned. ``cuda_max_registers``
    caps the registers per thread of the CUDA build (``__maxnreg__``: more resident warps to
    hide the gathers' latency, at the price of spills; the same arithmetic, so bitwise;
    benchmarks/gpu_pair_tuning.py measures it); None leaves the choice to the compiler.
    ``ledger``: the energy ledger's variant (:func:`make_pair_ledger_kernel`)."""
    if ledger:
        return make_pair_ledger_kernel(tangential, rolling, half, precision, uniform)
    position_vec = position_vector(precision)
    pair_loads = make_pair_loads(tangential, rolling, half, precision, uniform, cohesion=cohesion)

    @wp.kernel(module="unique", cuda_max_registers=cuda_max_registers)
    def particle_pairs(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,  # the list layout (kernels/neighbours.py list_slot)
        period: position_vec,
        dt: float,
        # outputs (springs updated in place; forces added to)
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        first: int,  # the first particle of this launch (CPU threads: warpscrew/parallel.py)
    ):
        i = wp.tid() + first
        force, torque, rolling_budget, contacts = pair_loads(
            i,
            particle_radius,
            particle_mass,
            particle_material,
            pairs,
            particle_position,
            particle_velocity,
            particle_angular_velocity,
            neighbour_index,
            neighbour_count,
            slot_stride,
            period,
            dt,
            neighbour_spring,
            particle_force,
            particle_torque,
            particle_rolling,
            particle_contacts,
            EnergyLoads(),
        )
        if wp.static(half):  # other threads add to i too
            wp.atomic_add(particle_force, i, force)
            wp.atomic_add(particle_torque, i, torque)
            if wp.static(rolling):
                wp.atomic_add(particle_rolling, i, rolling_budget)
            wp.atomic_add(particle_contacts, i, contacts)
        else:  # gather: only thread i writes i
            particle_force[i] = particle_force[i] + force
            particle_torque[i] = particle_torque[i] + torque
            if wp.static(rolling):
                particle_rolling[i] = particle_rolling[i] + rolling_budget
            particle_contacts[i] = particle_contacts[i] + contacts

    return particle_pairs


def make_wall_pair_kernel(
    tangential: str,
    rolling: bool,
    planes: bool,
    tubes: bool,
    shafts: bool,
    helicoid: bool = False,
    precision: str = "float32",
    uniform: bool = False,
    cuda_max_registers: int | None = None,
    cohesion: bool = False,
):
    """The wall kernel and the full-list pair kernel fused: one thread per sphere assigns
    wall loads + pair loads, summed in the order of the two kernels (walls, then the pairs'
    own sum added), so bitwise the two launches, while the sphere's own data, the load arrays
    and a launch are read, written and paid once instead of twice. Full (gather) list only:
    on a half list other threads add to i. The arguments are the wall kernel's, then the pair
    kernel's list arrays and parameters (kernels/particle_contact.py, make_pair_kernel);
    ``cuda_max_registers`` as in :func:`make_pair_kernel`."""
    position_vec = position_vector(precision)
    wall_loads = make_particle_wall_loads(
        tangential, rolling, planes, tubes, shafts, helicoid, precision, cohesion=cohesion
    )
    pair_loads = make_pair_loads(tangential, rolling, False, precision, uniform, cohesion=cohesion)

    @wp.kernel(module="unique", cuda_max_registers=cuda_max_registers)
    def particle_walls_and_pairs(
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
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,
        period: position_vec,
        dt: float,
        # outputs (springs updated in place; loads assigned)
        wall_spring: wp.array(dtype=wp.vec3),
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        shaft_torque: wp.array(dtype=wp.float64),
        guard: wp.array(dtype=int),
        first: int,
    ):
        i = wp.tid() + first
        wall_force, wall_torque, wall_rolling, wall_contacts = wall_loads(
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
        force, torque, rolling_budget, contacts = pair_loads(
            i,
            particle_radius,
            particle_mass,
            particle_material,
            pairs,
            particle_position,
            particle_velocity,
            particle_angular_velocity,
            neighbour_index,
            neighbour_count,
            slot_stride,
            period,
            dt,
            neighbour_spring,
            particle_force,
            particle_torque,
            particle_rolling,
            particle_contacts,
            EnergyLoads(),
        )
        particle_force[i] = wall_force + force
        particle_torque[i] = wall_torque + torque
        if wp.static(rolling):
            particle_rolling[i] = wall_rolling + rolling_budget
        else:
            particle_rolling[i] = wall_rolling
        particle_contacts[i] = wall_contacts + contacts

    return particle_walls_and_pairs


@wp.kernel
def add_particle_loads(
    # state in: one range's scattered loads
    extra_force: wp.array(dtype=wp.vec3),
    extra_torque: wp.array(dtype=wp.vec3),
    extra_rolling: wp.array(dtype=float),
    extra_contacts: wp.array(dtype=int),
    # outputs (added to)
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    particle_rolling: wp.array(dtype=float),
    particle_contacts: wp.array(dtype=int),
    first: int,
):
    """particle_* += extra_* for every particle (the loads one CPU thread scattered on a half
    list, warpscrew/parallel.py) [N, N m, N m, count]."""
    i = wp.tid() + first
    particle_force[i] = particle_force[i] + extra_force[i]
    particle_torque[i] = particle_torque[i] + extra_torque[i]
    particle_rolling[i] = particle_rolling[i] + extra_rolling[i]
    particle_contacts[i] = particle_contacts[i] + extra_contacts[i]


@functools.cache
def make_pair_ledger_kernel(
    tangential: str,
    rolling: bool,
    half: bool,
    precision: str = "float32",
    uniform: bool = False,
):
    """The pair kernel of :func:`make_pair_kernel` with the energy ledger: the same loads, and
    each contact's parts added to ``energy`` (kernels/energy.py), its one extra argument
    before ``first``. Its scatter to j (half list) is an atomic: on the CPU one thread runs it
    (warpscrew/energy.py)."""
    position_vec = position_vector(precision)
    pair_loads = make_pair_loads(tangential, rolling, half, precision, uniform, True)

    @wp.kernel(module="unique")
    def particle_pairs_ledger(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,
        period: position_vec,
        dt: float,
        # outputs (springs updated in place; forces added to)
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        energy: EnergyLoads,
        first: int,
    ):
        i = wp.tid() + first
        force, torque, rolling_budget, contacts = pair_loads(
            i,
            particle_radius,
            particle_mass,
            particle_material,
            pairs,
            particle_position,
            particle_velocity,
            particle_angular_velocity,
            neighbour_index,
            neighbour_count,
            slot_stride,
            period,
            dt,
            neighbour_spring,
            particle_force,
            particle_torque,
            particle_rolling,
            particle_contacts,
            energy,
        )
        if wp.static(half):
            wp.atomic_add(particle_force, i, force)
            wp.atomic_add(particle_torque, i, torque)
            if wp.static(rolling):
                wp.atomic_add(particle_rolling, i, rolling_budget)
            wp.atomic_add(particle_contacts, i, contacts)
        else:
            particle_force[i] = particle_force[i] + force
            particle_torque[i] = particle_torque[i] + torque
            if wp.static(rolling):
                particle_rolling[i] = particle_rolling[i] + rolling_budget
            particle_contacts[i] = particle_contacts[i] + contacts

    return particle_pairs_ledger
