"""Particle-fibre contact: spheres against the capsule segments of the fibres.

Each particle walks its Verlet list of fibre segments (built from a hash grid of segment
midpoints with query radius r_p + L_seg/2 + r_f + skin, rebuilt only when a particle or a node
moved half the skin: :func:`fibre_candidate_kernels`, cheaper than a grid query per particle and
step), finds the closest point
c = x_a + t (x_b - x_a) of each candidate segment, and applies
Hertz-Mindlin with per-contact history against a capsule of the fibre's true radius r_f, so the
fibre surface is continuous (no gaps between nodes). Contact history lives in K_f slots per
particle keyed by the segment id, double-buffered: the springs of contacts that persist are
carried from ``spring_in`` to ``spring_out``; a contact that opens loses its spring.

The reaction -F is split between the segment's nodes with weights (1 - t, t), and each node
receives the moment of its share about itself, so force and moment are exactly conserved.
Segment forces use atomics (non-deterministic order on the GPU, deterministic on the CPU);
with several CPU threads each particle range scatters into its own node load arrays, added in
range order after (:func:`add_node_loads`). ``Simulation(deterministic=True)`` compiles the
CUDA two-pass kernel's node loads as Warp's ordered atomics
(:func:`make_particle_fibre_two_pass_kernels`), bitwise repeatable on one GPU.

Fibres stay float32 (their nodes carry a Kahan residual, warpscrew/fibre.py). With float64
particle positions (``precision = "float64"``, kernels/precision.py) the offset x - c of the
centre from the closest point is formed as (x - x_a) - t ab with x - x_a in float64; the segment
grid is float32, so the query point is the rounded centre (the grid only returns candidates).
"""

import warp as wp
from warpscrew.kernels.contact_law import hertz_coulomb, hertz_mindlin
from warpscrew.kernels.fibre import add_mean_root_torque
from warpscrew.kernels.neighbours import (
    displacement_exceeds,
    image_in_reach,
    write_host_flags,
)
from warpscrew.kernels.particle_contact import PairParams
from warpscrew.kernels.precision import (
    as_vec3,
    image_shift,
    position_vector,
    segment_offset,
    segment_parameter,
)

# Warp's run-to-run deterministic atomics (the ``deterministic`` kernel variants): float
# atomic adds become records sorted by (target, thread) and reduced in that order after the
# launch (warp.config.deterministic)
DETERMINISTIC = {"deterministic": wp.DeterministicMode.RUN_TO_RUN}


@wp.func
def segment_node_a(code: int, segments_per_fibre: int) -> int:
    """Node a of the segment s = code // 3 of a candidate code (3 s + image + 1); node b is
    a + 1. Segment s of fibre f = s // S joins nodes f (S + 1) + s mod S = s + f and the next
    (FibreSystem stores each fibre's nodes contiguously): arithmetic, not a load that the node
    loads would wait for (on the GPU the contact loop is a chain of dependent loads)."""
    s = code // 3
    return s + s // segments_per_fibre


@wp.func
def fibre_out_of_reach(
    x: wp.vec3, fibre_center: wp.array(dtype=wp.vec3), fibre_bound: wp.array(dtype=float),
    f: int, reach: float,
) -> bool:  # fmt: skip
    """Whether no segment midpoint of fibre f can be within ``reach`` [m] of x [m]: x is
    farther than reach + R_f from the centre c_f of its bounding sphere (:func:`fibre_bounds`),
    the sum scaled by 1 + 1e-5 because float32 rounding of this test scales with it."""
    d = x - fibre_center[f]
    bound = (reach + fibre_bound[f]) * 1.00001
    return wp.dot(d, d) > bound * bound


@wp.struct
class CandidateContact:
    """One particle-fibre candidate's contact (:func:`candidate_contact_func`): ``touching``
    1 or 0; ``segment`` s; ``node_a`` a (node b = a + 1); on the particle the force [N], the
    torque about its centre [N m], the rolling-friction budget term mu_r F_n arm [N m] and the
    new tangential spring [m]; on nodes a and b the forces ``force_a``, ``force_b`` [N] and
    torques ``torque_a``, ``torque_b`` [N m] about them."""

    touching: int
    segment: int
    node_a: int
    force: wp.vec3
    torque: wp.vec3
    rolling: float
    spring: wp.vec3
    force_a: wp.vec3
    force_b: wp.vec3
    torque_a: wp.vec3
    torque_b: wp.vec3


_CONTACT_FUNCS: dict = {}


def candidate_contact_func(tangential: str, rolling: bool, periodic: bool, precision: str):
    """The contact of one candidate code (3 s + image + 1) with its segment's nodes xa, xb
    [m] and radius rf [m] already loaded, as a ``wp.func`` for one variant (cached): segment
    parameter t, closest point c, overlap r_i + r_f - |x_i - c|; if positive, the spring of
    segment s carried from the previous step's slots, the relative velocity at the contact,
    the pair law (Hertz-Mindlin with history or Hertz-Coulomb) and the loads on the particle
    and on the two nodes (split (1 - t) : t, torques about each node from the contact
    surface)."""
    key = (tangential, bool(rolling), bool(periodic), precision)
    if key in _CONTACT_FUNCS:
        return _CONTACT_FUNCS[key]
    position_vec = position_vector(precision)
    pair_law = hertz_mindlin if tangential == "mindlin" else hertz_coulomb

    @wp.func
    def candidate_contact(
        code: int,
        xa: wp.vec3,
        xb: wp.vec3,
        rf: float,
        xi0: position_vec,
        vi: wp.vec3,
        wi: wp.vec3,
        ri: float,
        mi: float,
        p: int,
        i: int,
        segments_per_fibre: int,
        pairs: PairParams,
        node_mass: wp.array(dtype=float),
        node_velocity: wp.array(dtype=wp.vec3),
        node_angular_velocity: wp.array(dtype=wp.vec3),
        slot_segment_in: wp.array(dtype=int),
        spring_in: wp.array(dtype=wp.vec3),
        capacity: int,
        period: position_vec,
        dt: float,
    ) -> CandidateContact:
        s = code // 3
        image = code - 3 * s - 1
        xi = xi0
        if wp.static(periodic):
            xi = xi0 - image_shift(image, period)
        a = segment_node_a(code, segments_per_fibre)
        b = a + 1
        ab = xb - xa
        t = segment_parameter(xi, xa, ab)
        c = xa + t * ab
        d = segment_offset(xi, xa, ab, t)  # xi - c
        dist = wp.length(d)
        overlap = ri + rf - dist
        result = CandidateContact()
        result.touching = 0
        result.segment = s
        result.node_a = a
        if overlap > 0.0 and dist > 0.0:
            result.touching = 1
            n = d / dist
            # carry the spring of this segment from the previous step, if any
            spring = wp.vec3(0.0)
            for k in range(capacity):
                if slot_segment_in[i * capacity + k] == s:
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
            cf = pair_law(
                overlap,
                n,
                v_rel,
                spring,
                ri * rf / (ri + rf),
                mi * mf / (mi + mf),
                pairs.youngs[p],
                pairs.shear[p],
                pairs.damping[p],
                pairs.friction[p],
                dt,
            )
            result.force = cf.force
            result.spring = cf.spring
            result.torque = wp.cross(-arm * n, cf.force)
            if wp.static(rolling):
                result.rolling = pairs.rolling[p] * cf.normal_force * arm
            surface = c + (rf - 0.5 * overlap) * n
            fa = -(1.0 - t) * cf.force
            fb = -t * cf.force
            result.force_a = fa
            result.force_b = fb
            result.torque_a = wp.cross(surface - xa, fa)
            result.torque_b = wp.cross(surface - xb, fb)
        return result

    _CONTACT_FUNCS[key] = candidate_contact
    return candidate_contact


@wp.func
def add_contact_node_loads(
    contact: CandidateContact,
    node_external_force: wp.array(dtype=wp.vec3),
    node_external_torque: wp.array(dtype=wp.vec3),
):
    """The contact's loads added to its segment's two nodes (atomics: several particles
    touch a node)."""
    a = contact.node_a
    wp.atomic_add(node_external_force, a, contact.force_a)
    wp.atomic_add(node_external_force, a + 1, contact.force_b)
    wp.atomic_add(node_external_torque, a, contact.torque_a)
    wp.atomic_add(node_external_torque, a + 1, contact.torque_b)


@wp.func
def clear_contact_slots(i: int, first: int, capacity: int, slot_segment_out: wp.array(dtype=int)):
    """Particle i's contact slots ``first`` .. ``capacity`` - 1 marked empty (-1)."""
    for k in range(first, capacity):
        slot_segment_out[i * capacity + k] = -1


@wp.func
def add_particle_contact_sums(
    i: int,
    force: wp.vec3,
    torque: wp.vec3,
    rolling_budget: float,
    contacts: int,
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    particle_rolling: wp.array(dtype=float),
    particle_contacts: wp.array(dtype=int),
):
    """Particle i's fibre-contact sums added to its loads [N, N m, N m] and contact count."""
    particle_force[i] = particle_force[i] + force
    particle_torque[i] = particle_torque[i] + torque
    particle_rolling[i] = particle_rolling[i] + rolling_budget
    particle_contacts[i] = particle_contacts[i] + contacts


def make_particle_fibre_kernel(
    tangential: str,
    rolling: bool,
    periodic: bool,
    precision: str = "float32",
    prefetch: bool = True,
):
    """The particle-fibre kernel for one variant: ``tangential`` ``"mindlin"`` or ``"coulomb"``,
    ``rolling`` on/off, ``periodic`` images, ``precision`` of the particle positions. A thread
    per particle walks its candidates in order (:func:`candidate_contact_func` each): the
    touching ones fill the particle's contact slots in that order, their loads are summed onto
    the particle and added to the nodes.

    ``prefetch``: the candidate loop is software-pipelined. On a GPU each candidate costs a
    chain of dependent loads (its code, then its segment's two nodes and radius) before any
    arithmetic, and the compiler will not hoist the next candidate's loads above this one's
    atomic adds (they might alias). So the code of candidate k + 2 and the nodes of k + 1 are
    loaded at the top of iteration k, and their latency hides behind its contact. The same
    values reach the same arithmetic in the same order: the results are bitwise those of the
    plain loop (tests/verification/test_fibre_list.py)."""
    position_vec = position_vector(precision)
    contact_of = candidate_contact_func(tangential, rolling, periodic, precision)

    @wp.kernel(module="unique")
    def particle_fibre_contact(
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
        slot_segment_out: wp.array(dtype=int),
        spring_out: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        node_external_force: wp.array(dtype=wp.vec3),
        node_external_torque: wp.array(dtype=wp.vec3),
        overflow: wp.array(dtype=int),
        first: int,  # the first particle of this launch (CPU threads: warpscrew/parallel.py)
    ):
        i = wp.tid() + first
        n_candidates = candidate_count[i]
        if n_candidates == 0:
            # most particles are far from every fibre (default screw, settled: 8 500
            # candidates over 10 000 particles): clear the slots and skip the rest, whose
            # sums would add zeros (about 10 % off the contact kernel on the CPU)
            clear_contact_slots(i, 0, capacity, slot_segment_out)
            return
        xi0 = particle_position[i]
        vi = particle_velocity[i]
        wi = particle_angular_velocity[i]
        ri = particle_radius[i]
        mi = particle_mass[i]
        p = particle_material[i] * pairs.material_count + fibre_material
        force = wp.vec3(0.0)
        torque = wp.vec3(0.0)
        rolling_budget = float(0.0)
        count = int(0)  # the contact slots filled (and the contacts counted)
        first_slot = i * candidate_capacity
        # the pipeline (prefetch): candidate k's code, nodes and radius, candidate k + 1's
        # code, nodes and radius; candidate k + 2's code
        next_code = int(1)
        next_xa = wp.vec3(0.0)
        next_xb = wp.vec3(0.0)
        next_rf = float(0.0)
        after_code = int(1)
        if wp.static(prefetch):  # (n_candidates > 0: the early exit above)
            next_code = candidate[first_slot]
            na = segment_node_a(next_code, segments_per_fibre)
            next_xa = node_position[na]
            next_xb = node_position[na + 1]
            next_rf = node_radius[na]
            if n_candidates > 1:
                after_code = candidate[first_slot + 1]
        for slot in range(n_candidates):
            code = int(0)
            xa = wp.vec3(0.0)
            xb = wp.vec3(0.0)
            rf = float(0.0)
            if wp.static(prefetch):
                code = next_code
                xa = next_xa
                xb = next_xb
                rf = next_rf
                if slot + 1 < n_candidates:  # issue candidate k + 1's loads now
                    next_code = after_code
                    na = segment_node_a(next_code, segments_per_fibre)
                    next_xa = node_position[na]
                    next_xb = node_position[na + 1]
                    next_rf = node_radius[na]
                if slot + 2 < n_candidates:
                    after_code = candidate[first_slot + slot + 2]
            else:
                code = candidate[first_slot + slot]
                na = segment_node_a(code, segments_per_fibre)
                xa = node_position[na]
                xb = node_position[na + 1]
                rf = node_radius[na]
            contact = contact_of(
                code, xa, xb, rf, xi0, vi, wi, ri, mi, p, i, segments_per_fibre, pairs,
                node_mass, node_velocity, node_angular_velocity, slot_segment_in, spring_in,
                capacity, period, dt,
            )  # fmt: skip
            if contact.touching != 0:
                if count >= capacity:
                    # overflow[1]: a particle that overflows (the one that raised the
                    # maximum, up to the order of racing writes), for the error message
                    if wp.atomic_max(overflow, 0, count + 1) < count + 1:
                        overflow[1] = i
                else:
                    slot_segment_out[i * capacity + count] = contact.segment
                    spring_out[i * capacity + count] = contact.spring
                    count += 1
                    force += contact.force
                    torque += contact.torque
                    if wp.static(rolling):
                        rolling_budget += contact.rolling
                    add_contact_node_loads(contact, node_external_force, node_external_torque)
        clear_contact_slots(i, count, capacity, slot_segment_out)
        add_particle_contact_sums(
            i, force, torque, rolling_budget, count,
            particle_force, particle_torque, particle_rolling, particle_contacts,
        )  # fmt: skip

    return particle_fibre_contact


@wp.struct
class ContactScratch:
    """Per candidate slot (particles x candidate capacity) the first pass's results for the
    second (:func:`make_particle_fibre_two_pass_kernels`): ``segment`` s of a touching
    candidate or -1, and its force [N], torque [N m], rolling term [N m] and spring [m] on the
    particle."""

    segment: wp.array(dtype=int)
    force: wp.array(dtype=wp.vec3)
    torque: wp.array(dtype=wp.vec3)
    rolling: wp.array(dtype=float)
    spring: wp.array(dtype=wp.vec3)


def make_particle_fibre_two_pass_kernels(
    tangential: str,
    rolling: bool,
    periodic: bool,
    precision: str = "float32",
    deterministic: bool = False,
):
    """The particle-fibre contact in two launches (CUDA default; FibreCoupling.two_pass_contact):

    1. :func:`particle_fibre_candidate_contact`, a thread per candidate slot (particles x
       candidate capacity; slots past a particle's count return at once): the candidate's
       contact (:func:`candidate_contact_func`), its node loads added, its particle loads
       into the scratch;
    2. :func:`particle_fibre_gather`, a thread per particle: its touching candidates in slot
       order fill its contact slots and are summed onto it, as the one-pass kernel does.

    The one-pass kernel gives a thread a particle's whole walk, a chain of dependent loads per
    candidate: on a GPU a warp waits for the particle with the most candidates (up to the
    list's capacity, 32 by default) in sequence. Here each candidate is a thread, and the
    second pass reads only the scratch.
    The same arithmetic on the same values, sums in the same order: on the CPU the results
    are bitwise the one-pass kernel's (node loads included: the threads run in slot order).
    One difference: a touching candidate past the contact capacity (an overflow, which stops
    the run with a CapacityError at the next host check) still adds its node loads.

    ``deterministic`` (Simulation(deterministic=True)): the first kernel is compiled with
    Warp's ``DeterministicMode.RUN_TO_RUN``, its only float atomics -- the node loads, four
    per touching candidate -- recorded as (node, thread, value) and, after the launch, sorted
    by node and thread and added in that order, so a node's sum no longer depends on which
    thread's atomic landed first: bitwise repeatable on one GPU. The CPU build is the plain
    kernel (its threads run in slot order already). A variant of its own (its own name and
    module), so the default build pays nothing."""
    position_vec = position_vector(precision)
    contact_of = candidate_contact_func(tangential, rolling, periodic, precision)
    ordered = (
        {"name": "particle_fibre_candidate_contact_ordered", "module_options": DETERMINISTIC}
        if deterministic
        else {}
    )

    @wp.kernel(module="unique", **ordered)
    def particle_fibre_candidate_contact(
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
        scratch: ContactScratch,
        node_external_force: wp.array(dtype=wp.vec3),
        node_external_torque: wp.array(dtype=wp.vec3),
    ):
        k = wp.tid()
        i = k // candidate_capacity
        if k - i * candidate_capacity >= candidate_count[i]:
            return
        code = candidate[k]
        a = segment_node_a(code, segments_per_fibre)
        p = particle_material[i] * pairs.material_count + fibre_material
        contact = contact_of(
            code, node_position[a], node_position[a + 1], node_radius[a],
            particle_position[i], particle_velocity[i], particle_angular_velocity[i],
            particle_radius[i], particle_mass[i], p, i, segments_per_fibre, pairs, node_mass,
            node_velocity, node_angular_velocity, slot_segment_in, spring_in, capacity,
            period, dt,
        )  # fmt: skip
        if contact.touching == 0:
            scratch.segment[k] = -1
            return
        scratch.segment[k] = contact.segment
        scratch.force[k] = contact.force
        scratch.torque[k] = contact.torque
        scratch.spring[k] = contact.spring
        if wp.static(rolling):
            scratch.rolling[k] = contact.rolling
        add_contact_node_loads(contact, node_external_force, node_external_torque)

    @wp.kernel(module="unique")
    def particle_fibre_gather(
        # state in
        candidate_count: wp.array(dtype=int),
        candidate_capacity: int,
        scratch: ContactScratch,
        # parameters
        capacity: int,
        # outputs
        slot_segment_out: wp.array(dtype=int),
        spring_out: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        overflow: wp.array(dtype=int),
    ):
        i = wp.tid()
        n_candidates = candidate_count[i]
        if n_candidates == 0:  # as the one-pass kernel: clear the slots, add no zeros
            clear_contact_slots(i, 0, capacity, slot_segment_out)
            return
        force = wp.vec3(0.0)
        torque = wp.vec3(0.0)
        rolling_budget = float(0.0)
        count = int(0)
        first_slot = i * candidate_capacity
        for slot in range(n_candidates):
            s = scratch.segment[first_slot + slot]
            if s >= 0:
                if count >= capacity:
                    # overflow[1]: a particle that overflows, as the one-pass kernel
                    if wp.atomic_max(overflow, 0, count + 1) < count + 1:
                        overflow[1] = i
                else:
                    slot_segment_out[i * capacity + count] = s
                    spring_out[i * capacity + count] = scratch.spring[first_slot + slot]
                    count += 1
                    force += scratch.force[first_slot + slot]
                    torque += scratch.torque[first_slot + slot]
                    if wp.static(rolling):
                        rolling_budget += scratch.rolling[first_slot + slot]
        clear_contact_slots(i, count, capacity, slot_segment_out)
        add_particle_contact_sums(
            i, force, torque, rolling_budget, count,
            particle_force, particle_torque, particle_rolling, particle_contacts,
        )  # fmt: skip

    return particle_fibre_candidate_contact, particle_fibre_gather


@wp.kernel
def node_moved_clear_loads(
    # state in
    node_position: wp.array(dtype=wp.vec3),
    node_at_build: wp.array(dtype=wp.vec3),
    # parameters
    threshold: float,
    # outputs
    exceeded: wp.array(dtype=int),
    node_external_force: wp.array(dtype=wp.vec3),
    node_external_torque: wp.array(dtype=wp.vec3),
):
    """Per fibre node: the fibre list's rebuild test (``displacement_exceeds``: exceeded[0]
    <- 1 where |x - x_build| > threshold [m]) and its external loads zeroed [N, N m] before
    the coupling adds this step's contacts: one launch (one graph node) instead of two memsets
    and a kernel."""
    i = wp.tid()
    displacement_exceeds(node_position[i] - node_at_build[i], threshold, exceeded)
    node_external_force[i] = wp.vec3(0.0)
    node_external_torque[i] = wp.vec3(0.0)


@wp.kernel
def fibre_bounds(
    # state in
    node_position: wp.array(dtype=wp.vec3),
    # parameters
    segments_per_fibre: int,
    # outputs
    midpoint: wp.array(dtype=wp.vec3),
    fibre_center: wp.array(dtype=wp.vec3),
    fibre_bound: wp.array(dtype=float),
):
    """One thread per fibre f (nodes f (S + 1) .. f (S + 1) + S, segments f S .. f S + S - 1,
    S = ``segments_per_fibre``): the segment midpoints m_s = (x_a + x_b) / 2 [m] (which the
    grid search files too), their mean c_f [m] and the bounding radius R_f = max_s |m_s
    - c_f| [m], padded by 1e-5 (R_f + |c_f|) so that float32 rounding of the distance tests
    cannot let the fibre test reject a segment the segment test would keep (1e-5 |c_f| is
    80-170 ulps of a coordinate; the tests scale reach + R_f by 1 + 1e-5 as well)."""
    f = wp.tid()
    first_node = f * (segments_per_fibre + 1)
    center = wp.vec3(0.0)
    for k in range(segments_per_fibre):
        m = 0.5 * (node_position[first_node + k] + node_position[first_node + k + 1])
        midpoint[f * segments_per_fibre + k] = m
        center = center + m
    center = center / float(segments_per_fibre)
    bound = float(0.0)
    for k in range(segments_per_fibre):
        bound = wp.max(bound, wp.length(midpoint[f * segments_per_fibre + k] - center))
    fibre_center[f] = center
    fibre_bound[f] = bound + 1.0e-5 * (bound + wp.length(center))


@wp.kernel
def add_node_loads(
    extra_force: wp.array(dtype=wp.vec3),
    extra_torque: wp.array(dtype=wp.vec3),
    node_force: wp.array(dtype=wp.vec3),
    node_torque: wp.array(dtype=wp.vec3),
):
    """node_* += extra_* [N, N m]: the fibre node loads one CPU thread's particles scattered."""
    k = wp.tid()
    node_force[k] = node_force[k] + extra_force[k]
    node_torque[k] = node_torque[k] + extra_torque[k]


@wp.kernel(enable_backward=False)
def add_particle_fibre_loads(
    # state in
    candidate_count: wp.array(dtype=int),
    # outputs (the buffers are zeroed as they are consumed)
    fibre_force: wp.array(dtype=wp.vec3),
    fibre_torque: wp.array(dtype=wp.vec3),
    fibre_rolling: wp.array(dtype=float),
    fibre_contacts: wp.array(dtype=int),
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    particle_rolling: wp.array(dtype=float),
    particle_contacts: wp.array(dtype=int),
):
    """particle_* += fibre_* [N, N m, N m, -], then fibre_* = 0, where the particle has fibre
    candidates: the fibre-contact sums that the contact kernel added to these zeroed buffers
    while another CPU thread formed the wall and pair loads (Simulation._step_tail). The
    contact kernel adds nothing to a particle without candidates (its entries stay zero), and
    the buffers hold 0 + sum = sum, so this is the same single addition per particle as the
    kernel's own (bitwise up to the sign of a zero). Zeroing here saves a memset pass over
    the buffers."""
    i = wp.tid()
    if candidate_count[i] > 0:
        add_particle_contact_sums(
            i,
            fibre_force[i],
            fibre_torque[i],
            fibre_rolling[i],
            fibre_contacts[i],
            particle_force,
            particle_torque,
            particle_rolling,
            particle_contacts,
        )
        fibre_force[i] = wp.vec3(0.0)
        fibre_torque[i] = wp.vec3(0.0)
        fibre_rolling[i] = 0.0
        fibre_contacts[i] = 0


@wp.kernel(enable_backward=False)
def pack_host_flags_and_torque(
    # state in (sticky device flags, kernels/neighbours.py pack_host_flags)
    guard: wp.array(dtype=int),
    exceeded: wp.array(dtype=int),
    stats: wp.array(dtype=float),
    fibre_overflow: wp.array(dtype=int),
    candidate_overflow: wp.array(dtype=int),
    list_overflow: wp.array(dtype=int),
    fibre_root_torque: wp.array(dtype=wp.float64),
    # parameters
    fibre_count: int,
    substeps: int,
    # outputs
    torque_sum: wp.array(dtype=wp.float64),
    record: wp.array(dtype=wp.float64),
):
    """The end of a CUDA step with fibres in one thread and one graph node instead of two
    (Simulation._step_tail): ``fibre_torque_accumulate`` (torque_sum[0] += sum of
    fibre_root_torque / substeps [N m]) and ``pack_host_flags`` (the lagged checks' float64
    record, shape (HOST_FLAG_COUNT,)), the same operations on the same values."""
    add_mean_root_torque(fibre_root_torque, fibre_count, substeps, torque_sum)
    write_host_flags(
        guard, exceeded, stats, fibre_overflow, candidate_overflow, list_overflow, record
    )


_CANDIDATE_KERNELS = {}

CANDIDATE_SEARCHES = ("grid", "all_segments")


def fibre_candidate_kernels(
    periodic: bool, precision: str = "float32", search: str = "grid", fibre_bounds: bool = True
):
    """The candidate build for one variant, cached; see :func:`_make_candidate_kernels`. The
    displacement tests that set its flag are the neighbour list's own
    (kernels/neighbours.py ``displacement_kernel``). ``fibre_bounds`` (all_segments only):
    test each fibre's bounding sphere before its segments (the same list, fewer tests)."""
    if search not in CANDIDATE_SEARCHES:
        raise ValueError(f"candidate search {search!r}: expected one of {CANDIDATE_SEARCHES}")
    key = (bool(periodic), precision, search, bool(fibre_bounds) and search == "all_segments")
    if key not in _CANDIDATE_KERNELS:
        _CANDIDATE_KERNELS[key] = _make_candidate_kernels(*key)
    return _CANDIDATE_KERNELS[key]


@wp.func
def offer_candidate(
    xi: wp.vec3,
    midpoint: wp.vec3,
    reach: float,
    code: int,
    slot0: int,
    capacity: int,
    count: int,
    candidate: wp.array(dtype=int),
) -> int:
    """Append ``code`` to the list starting at ``slot0`` when |xi - midpoint| <= reach [m];
    returns the new count (counted past ``capacity`` too, for the overflow report)."""
    d = xi - midpoint
    if wp.dot(d, d) <= reach * reach:
        if count < capacity:
            candidate[slot0 + count] = code
        return count + 1
    return count


def _make_candidate_kernels(periodic: bool, precision: str, search: str, fibre_bounds: bool):
    """A Verlet list of fibre segments per particle.

    Segment s (periodic image k) is a candidate of particle i when |x_i - k L a - m_s| <= r_i
    + L_seg/2 + r_f + skin, m_s its midpoint. A contact needs |x_i - c| < r_i + r_f with c on
    the segment, |c - m_s| <= L_seg/2, so the list stays complete while every particle and
    every fibre node has moved less than skin/2 since the build (then x_i - m_s changed by less
    than the skin). The build is *conditional on a device flag* set by the displacement tests,
    so no host decision (and no GPU synchronisation) is needed per step; an unflagged launch
    returns at once. A periodic wrap moves a particle by L a, far more than skin/2, and so
    triggers a rebuild by itself.

    ``search``: ``"grid"`` walks the hash grid of the midpoints (``grid``, built beforehand);
    ``"all_segments"`` tests every midpoint, in segment order, and needs no grid. The same test
    on the same values, so the same candidates; only their order in a list differs (grid order
    against segment order), hence the order of the contact sums. all_segments saves the grid's
    own launches (cell indices, a radix sort, two memsets, the cell offsets and a descriptor
    copy) on every step of a CUDA step graph, where the build cannot be skipped
    (warpscrew/coupling.py). It first tests each fibre's bounding sphere (``fibre_center``,
    ``fibre_bound``: :func:`fibre_bounds`) and only the segments of a fibre whose sphere is
    within reach: a midpoint m_s of fibre f has |m_s - c_f| <= R_f, so |x - m_s| >= |x - c_f| -
    R_f > reach for every segment of a fibre that fails, and the list is the full walk's, entry
    for entry (tests/verification/test_fibre_list.py). Particles x fibres tests plus 8 per
    fibre in reach, instead of particles x segments (default screw: 1.0e6 plus a few thousand
    instead of 8.0e6 per build); ``fibre_bounds`` False walks every segment.
    """
    position_vec = position_vector(precision)
    use_grid = search == "grid"

    @wp.kernel(module="unique", enable_backward=False)
    def fibre_candidates(
        # state in
        rebuild: wp.array(dtype=int),
        grid: wp.uint64,
        midpoint: wp.array(dtype=wp.vec3),
        fibre_center: wp.array(dtype=wp.vec3),
        fibre_bound: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_position: wp.array(dtype=position_vec),
        # parameters
        segments_per_fibre: int,
        reach_extra: float,
        period: position_vec,
        period_origin: position_vec,
        image_reach: float,
        capacity: int,
        # outputs
        candidate: wp.array(dtype=int),
        candidate_count: wp.array(dtype=int),
        position_at_build: wp.array(dtype=position_vec),
        overflow: wp.array(dtype=int),
        first: int,  # the first particle of this launch (CPU threads: warpscrew/parallel.py)
    ):
        i = wp.tid() + first
        if rebuild[0] == 0:
            return
        xi0 = particle_position[i]
        position_at_build[i] = xi0
        reach = particle_radius[i] + reach_extra
        count = int(0)
        for image in range(wp.static(-1 if periodic else 0), wp.static(2 if periodic else 1)):
            if wp.static(periodic) and image != 0:
                # fibres are not wrapped: their nodes stay within ``image_reach`` of the
                # section in s, so only particles that close to a seam look across it
                if not image_in_reach(xi0, period, period_origin, image_reach, image):
                    continue
            xi = as_vec3(xi0 - image_shift(image, period))
            if wp.static(use_grid):
                query = wp.hash_grid_query(grid, xi, reach)
                s = int(0)
                while wp.hash_grid_query_next(query, s):
                    count = offer_candidate(
                        xi, midpoint[s], reach, 3 * s + image + 1, i * capacity, capacity,
                        count, candidate,
                    )  # fmt: skip
            elif wp.static(not fibre_bounds):
                for s in range(midpoint.shape[0]):
                    count = offer_candidate(
                        xi, midpoint[s], reach, 3 * s + image + 1, i * capacity, capacity,
                        count, candidate,
                    )  # fmt: skip
            else:
                for f in range(fibre_center.shape[0]):
                    if fibre_out_of_reach(xi, fibre_center, fibre_bound, f, reach):
                        continue
                    for k in range(segments_per_fibre):
                        s = f * segments_per_fibre + k
                        count = offer_candidate(
                            xi, midpoint[s], reach, 3 * s + image + 1, i * capacity, capacity,
                            count, candidate,
                        )  # fmt: skip
        candidate_count[i] = wp.min(count, capacity)
        if count > capacity:
            wp.atomic_max(overflow, 0, count)

    return fibre_candidates


#: lanes per particle of the split all-segments build (:func:`split_candidate_kernels`)
CANDIDATE_SPLIT_LANES = 16


def split_candidate_kernels(periodic: bool, precision: str = "float32", fibre_bounds: bool = True):
    """The all-segments build split over ``lanes`` threads per particle, cached: (count, fill).

    The single-thread build walks every (image, segment) pair of a particle in turn, a chain
    of particles x 3 x segments dependent tests that on the GPU leaves most SMs idle (10 000
    particles are 40 blocks) and takes about 0.13 ms per build on the default screw.
    Here lane t of particle i walks the t-th of ``lanes`` contiguous ranges of the flat index
    k = (image + 1) S + s (S segments), in order: the ``count`` kernel counts its hits, the
    ``fill`` kernel writes them from slot sum_{u < t} count_u on. The concatenation in lane
    order is the single-thread order, so the list is the same, entry for entry, as are the
    count, the overflow report and the kept entries on overflow (the first ``capacity``).
    Both act only where ``rebuild`` is set (as the single-thread kernel). ``fibre_bounds``:
    the units of k are (image, fibre) pairs, k = (image + 1) F + f, and a lane tests a
    fibre's bounding sphere before its segments, as the single-thread build with
    ``fibre_bounds`` (the same list again)."""
    key = ("split", bool(periodic), precision, bool(fibre_bounds))
    if key not in _CANDIDATE_KERNELS:
        _CANDIDATE_KERNELS[key] = _make_split_candidate_kernels(
            bool(periodic), precision, bool(fibre_bounds)
        )
    return _CANDIDATE_KERNELS[key]


def _make_split_candidate_kernels(periodic: bool, precision: str, fibre_bounds: bool):
    position_vec = position_vector(precision)
    images = 3 if periodic else 1

    @wp.func
    def lane_hits(
        lane: int,
        lanes: int,
        xi0: position_vec,
        reach: float,
        midpoint: wp.array(dtype=wp.vec3),
        fibre_center: wp.array(dtype=wp.vec3),
        fibre_bound: wp.array(dtype=float),
        period: position_vec,
        period_origin: position_vec,
        image_reach: float,
        slot0: int,
        offset: int,
        capacity: int,
        write: int,
        candidate: wp.array(dtype=int),
    ) -> int:
        """Hits of this lane's range of k (written from slot ``offset`` on when ``write``):
        k counts segments, or (fibre_bounds) fibres of midpoint.shape[0] / fibres segments."""
        segments = midpoint.shape[0]
        units = segments
        per_unit = 1
        if wp.static(fibre_bounds):
            units = fibre_center.shape[0]
            per_unit = segments // units
        total = images * units
        per_lane = (total + lanes - 1) // lanes
        k0 = lane * per_lane
        k1 = wp.min(total, k0 + per_lane)
        count = int(0)
        k = k0
        while k < k1:
            image_index = k // units
            image = image_index - wp.static(1 if periodic else 0)
            u_end = wp.min(k1, (image_index + 1) * units)
            skip = False
            if wp.static(periodic):
                if image != 0:
                    skip = not image_in_reach(xi0, period, period_origin, image_reach, image)
            if not skip:
                xi = as_vec3(xi0 - image_shift(image, period))
                for kk in range(k, u_end):
                    unit = kk - image_index * units
                    if wp.static(fibre_bounds):
                        if fibre_out_of_reach(xi, fibre_center, fibre_bound, unit, reach):
                            continue
                    for sk in range(per_unit):
                        sg = unit * per_unit + sk
                        d = xi - midpoint[sg]
                        if wp.dot(d, d) <= reach * reach:
                            if write != 0 and offset + count < capacity:
                                candidate[slot0 + offset + count] = 3 * sg + image + 1
                            count += 1
            k = u_end
        return count

    @wp.kernel(module="unique", enable_backward=False)
    def fibre_candidate_counts(
        # state in
        rebuild: wp.array(dtype=int),
        midpoint: wp.array(dtype=wp.vec3),
        fibre_center: wp.array(dtype=wp.vec3),
        fibre_bound: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_position: wp.array(dtype=position_vec),
        # parameters
        reach_extra: float,
        period: position_vec,
        period_origin: position_vec,
        image_reach: float,
        lanes: int,
        # outputs
        lane_count: wp.array(dtype=int),
        candidate: wp.array(dtype=int),
    ):
        tid = wp.tid()
        if rebuild[0] == 0:
            return
        i = tid // lanes
        lane = tid - i * lanes
        reach = particle_radius[i] + reach_extra
        lane_count[tid] = lane_hits(
            lane, lanes, particle_position[i], reach, midpoint, fibre_center, fibre_bound,
            period, period_origin, image_reach, 0, 0, 0, 0, candidate,
        )  # fmt: skip

    @wp.kernel(module="unique", enable_backward=False)
    def fibre_candidate_fill(
        # state in
        rebuild: wp.array(dtype=int),
        midpoint: wp.array(dtype=wp.vec3),
        fibre_center: wp.array(dtype=wp.vec3),
        fibre_bound: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_position: wp.array(dtype=position_vec),
        lane_count: wp.array(dtype=int),
        # parameters
        reach_extra: float,
        period: position_vec,
        period_origin: position_vec,
        image_reach: float,
        lanes: int,
        capacity: int,
        # outputs
        candidate: wp.array(dtype=int),
        candidate_count: wp.array(dtype=int),
        position_at_build: wp.array(dtype=position_vec),
        overflow: wp.array(dtype=int),
    ):
        tid = wp.tid()
        if rebuild[0] == 0:
            return
        i = tid // lanes
        lane = tid - i * lanes
        offset = int(0)
        for u in range(lane):
            offset += lane_count[i * lanes + u]
        xi0 = particle_position[i]
        if offset < capacity and lane_count[tid] > 0:
            lane_hits(
                lane, lanes, xi0, particle_radius[i] + reach_extra, midpoint, fibre_center,
                fibre_bound, period, period_origin, image_reach, i * capacity, offset,
                capacity, 1, candidate,
            )  # fmt: skip
        if lane == lanes - 1:  # the last lane knows the total
            count = offset + lane_count[tid]
            candidate_count[i] = wp.min(count, capacity)
            position_at_build[i] = xi0
            if count > capacity:
                wp.atomic_max(overflow, 0, count)

    return fibre_candidate_counts, fibre_candidate_fill


@wp.kernel(enable_backward=False)
def fibre_node_snapshot(
    rebuild: wp.array(dtype=int),
    node_position: wp.array(dtype=wp.vec3),
    node_at_build: wp.array(dtype=wp.vec3),
    build_count: wp.array(dtype=int),
):
    """node_at_build <- node_position when the candidate list was just rebuilt; thread 0
    counts the builds (build_count[0], a statistic for benchmarks/fibre_list_skin.py)."""
    k = wp.tid()
    if rebuild[0] != 0:
        node_at_build[k] = node_position[k]
        if k == 0:
            build_count[0] = build_count[0] + 1


@wp.kernel(enable_backward=False)
def clear_flag(flag: wp.array(dtype=int)):
    """flag[0] <- 0 (one thread): the rebuild flag's reset inside a conditional graph node."""
    flag[0] = 0
