"""Verlet neighbour list on Warp's hash grid, with per-contact history carried across rebuilds.

Layout (fixed capacity K per particle, no atomics in the force loop): the k-th neighbour of
particle i is ``neighbour_index[list_slot(i, k, slot_stride)]`` = ``[i * s0 + k * s1]``,
``neighbour_count[i]`` how many. *Particle-major* (``slot_stride = (K, 1)``: a particle's K
entries are adjacent, the CPU's cache-friendly order) or *slot-major* (``(1, N)``: the k-th
entries of consecutive particles are adjacent, so the threads of a GPU warp read one coalesced
line per k); ``settings.neighbour_layout``. The entries of one particle are visited in the
same order in both, so the results are bitwise the same.
A *full* list stores both i<j and j<i, so the force kernel gathers on i alone (no atomics,
deterministic on the GPU); a *half* list stores each pair once, in the list of its lower index
(Newton's third law: one evaluation per pair, the reaction scattered to j -- half the work, the
better layout for the single-threaded CPU backend, where the scatter is a plain add).
The tangential spring of the contact (i, k) sits in the same slot of ``neighbour_spring``.
When a particle has more candidates than K, ``overflow[0]`` receives the largest count seen and
the list is rebuilt with a larger K by the host -- contacts are never dropped silently;
``overflow[2]`` is set where a count passed 3/4 of K, so that the host can grow K at the next
build before any list overflows (Simulation.lagged_list_reads).

Precision (``settings.precision = "float64"``, kernels/precision.py): positions, the period and
the hash grid are float64 (Warp's ``HashGrid(dtype=wp.float64)``), so the distance test of a
candidate is a float64 difference; the grid still only returns candidates.
"""

import functools

import warp as wp
from warpscrew.kernels.precision import as_vec3, image_shift, position_vector


@wp.func
def list_slot(i: int, k: int, slot_stride: wp.vec2i) -> int:
    """Slot of entry k of particle i in a contact list: i * slot_stride[0] + k *
    slot_stride[1] ((K, 1) particle-major, (1, N) slot-major; see the module docstring)."""
    return i * slot_stride[0] + k * slot_stride[1]


@wp.func
def image_in_reach(
    x: wp.vec3, period: wp.vec3, period_origin: wp.vec3, reach: float, image: int
) -> bool:
    """Whether a point x of a periodic section (axial coordinate s = (x - o).a in [0, L),
    ``period`` = L a) can have partners within ``reach`` [m] in the image ``image`` (+1: the
    copies one period down, seen from near s = L; -1: one period up, seen from near s = 0)."""
    length = wp.length(period)
    s = wp.dot(x - period_origin, period) / length
    if image > 0:
        return s > length - reach
    return s < reach


@wp.func
def image_in_reach(
    x: wp.vec3d,
    period: wp.vec3d,
    period_origin: wp.vec3d,  # noqa: F811
    reach: float,
    image: int,
) -> bool:
    """As above for float64 positions: the section coordinate s in float64."""
    length = wp.length(period)
    s = wp.dot(x - period_origin, period) / length
    if image > 0:
        return s > length - wp.float64(reach)
    return s < wp.float64(reach)


def make_neighbour_build_kernel(periodic: bool, half: bool = False, precision: str = "float32"):
    """Neighbour-list build; ``periodic`` also searches the images at +-``period`` (the screw
    section repeats along its axis) and encodes the image in the stored index as
    ``3 j + (image + 1)``, image in {-1, 0, 1}; an image is searched only by particles
    within reach of the seam it crosses (``period_origin``: the section's s = 0 point).
    ``half``: keep a pair only in the list of its
    lower index (j > i; a particle's own image only for image > 0), so each pair is stored
    once; the mirror entry (j, i, -image) is the same pair. ``precision``: ``"float64"`` takes
    vec3d positions, period and origin and a float64 grid (kernels/precision.py)."""
    f64 = precision == "float64"
    position_vec = position_vector(precision)

    @wp.kernel(module="unique")
    def neighbour_build(
        # model
        particle_radius: wp.array(dtype=float),
        # state in
        grid: wp.uint64,
        particle_position: wp.array(dtype=position_vec),
        # parameters
        search_radius_extra: float,
        skin: float,
        capacity: int,
        slot_stride: wp.vec2i,
        period: position_vec,
        period_origin: position_vec,
        # outputs
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        overflow: wp.array(dtype=int),
        first: int,  # the first particle of this launch (CPU threads: warpscrew/parallel.py)
    ):
        """Candidates j != i with |x_i - x_j - image * period| < r_i + r_j + skin;
        ``search_radius_extra`` is r_max + skin (query radius r_i + r_max + skin)."""
        i = wp.tid() + first
        xi = particle_position[i]
        ri = particle_radius[i]
        count = int(0)
        reach = ri + search_radius_extra
        for image in range(wp.static(-1 if periodic else 0), wp.static(2 if periodic else 1)):
            if wp.static(periodic) and image != 0:
                # an image can be in reach only within ``reach`` of the seam it crosses
                # (particles are wrapped into 0 <= s < L): skip the query otherwise
                if not image_in_reach(xi, period, period_origin, reach, image):
                    continue
            shift = image_shift(image, period)
            if wp.static(f64):
                query = wp.hash_grid_query(grid, xi - shift, wp.float64(reach))
            else:
                query = wp.hash_grid_query(grid, xi - shift, reach)
            j = int(0)
            while wp.hash_grid_query_next(query, j):
                keep = j != i or image != 0
                if wp.static(half):
                    keep = j > i or (j == i and image > 0)
                if keep:
                    # (its own name: ``reach`` is the query radius of the next image too)
                    pair_reach = ri + particle_radius[j] + skin
                    d = as_vec3(xi - shift - particle_position[j])
                    if wp.dot(d, d) < pair_reach * pair_reach:
                        if count < capacity:
                            neighbour_index[list_slot(i, count, slot_stride)] = 3 * j + image + 1
                        count += 1
        neighbour_count[i] = wp.min(count, capacity)
        if 4 * count > 3 * capacity:  # nearly full: grow before it overflows (lagged reads)
            overflow[2] = 1
        if count > capacity:
            # overflow[1]: a particle that overflows (the one that raised the maximum, up to
            # the order of racing writes), so the error can name it
            if wp.atomic_max(overflow, 0, count) < count:
                overflow[1] = i

    return neighbour_build


@functools.cache
def make_carry_history_kernel(half: bool):
    """The kernel that carries the tangential springs into a new list (cached per variant):
    see :func:`neighbour_carry_history` below. ``half``: on a half list a pair lives in the
    list of its lower index, and after a spatial sort (kernels/particle_sort.py) that may be
    the other particle: a contact not found in i's old row is looked up in j's, where the
    spring is j's displacement relative to i, so i's is its negative (the tangential law is
    odd in the relative motion)."""

    @wp.kernel(module="unique")
    def neighbour_carry_history(
        # state in (the previous list)
        old_index: wp.array(dtype=int),
        old_count: wp.array(dtype=int),
        old_spring: wp.array(dtype=wp.vec3),
        old_stride: wp.vec2i,
        # the new list
        new_index: wp.array(dtype=int),
        new_count: wp.array(dtype=int),
        new_stride: wp.vec2i,
        # outputs
        new_spring: wp.array(dtype=wp.vec3),
    ):
        """Copy each surviving contact's tangential spring into its slot in the new list
        (O(K^2) per particle, K small); new contacts start with a zero spring. Entries match
        by partner j alone, not by periodic image: the section is longer than twice the reach
        (the simulation checks), so j appears at most once in i's list, and a partner wrapped
        across a seam at this rebuild keeps its spring. The two lists may differ in capacity
        (the new one grew) and so in ``slot_stride``."""
        i = wp.tid()
        n_old = old_count[i]
        for k in range(new_count[i]):
            slot = list_slot(i, k, new_stride)
            j = new_index[slot] // 3
            spring = wp.vec3(0.0)
            found = bool(False)
            for m in range(n_old):
                old_slot = list_slot(i, m, old_stride)
                if old_index[old_slot] // 3 == j:
                    spring = old_spring[old_slot]
                    found = True
            if wp.static(half):
                if not found and j != i:
                    for m in range(old_count[j]):
                        old_slot = list_slot(j, m, old_stride)
                        if old_index[old_slot] // 3 == i:
                            spring = -old_spring[old_slot]
            new_spring[slot] = spring

    return neighbour_carry_history


@wp.func
def displacement_exceeds(
    displacement: wp.vec3, threshold: float, exceeded: wp.array(dtype=int)
) -> float:
    """The rebuild test of one particle: ``exceeded[0] = 1`` when its ``displacement`` since
    the last build [m] is longer than ``threshold`` (half the skin) [m], for then a pair could
    have closed the skin gap unseen. Returns |displacement|^2 [m^2] (for the statistics)."""
    dd = wp.dot(displacement, displacement)
    if dd > threshold * threshold:
        exceeded[0] = 1
    return dd


@wp.func
def record_displacement_stats(dd: float, step: wp.vec3, stats: wp.array(dtype=float)):
    """stats[0] = max(stats[0], dd), stats[1] = max(stats[1], |step|^2) [m^2]: the sticky
    statistics of host checks every K > 1 steps (see :func:`_make_displacement_stats`)."""
    wp.atomic_max(stats, 0, dd)
    wp.atomic_max(stats, 1, wp.dot(step, step))


@wp.kernel
def displacement_since_build(
    particle_position: wp.array(dtype=wp.vec3),
    particle_position_at_build: wp.array(dtype=wp.vec3),
    threshold: float,
    exceeded: wp.array(dtype=int),
):
    """The rebuild test (:func:`displacement_exceeds`) of every particle."""
    i = wp.tid()
    displacement_exceeds(particle_position[i] - particle_position_at_build[i], threshold, exceeded)


@wp.kernel(module="unique")
def displacement_since_build_f64(
    particle_position: wp.array(dtype=wp.vec3d),
    particle_position_at_build: wp.array(dtype=wp.vec3d),
    threshold: float,
    exceeded: wp.array(dtype=int),
):
    """:func:`displacement_since_build` for float64 positions."""
    i = wp.tid()
    displacement_exceeds(
        wp.vec3(particle_position[i] - particle_position_at_build[i]), threshold, exceeded
    )


def displacement_kernel(precision: str):
    """The rebuild test for ``precision`` (``"float32"`` or ``"float64"``)."""
    return displacement_since_build_f64 if precision == "float64" else displacement_since_build


_DISPLACEMENT_STATS_KERNELS = {}


def displacement_stats_kernel(precision: str):
    """The rebuild test with statistics, for host checks every K > 1 steps (one variant per
    precision, cached). See :func:`_make_displacement_stats`."""
    if precision not in _DISPLACEMENT_STATS_KERNELS:
        _DISPLACEMENT_STATS_KERNELS[precision] = _make_displacement_stats(precision)
    return _DISPLACEMENT_STATS_KERNELS[precision]


def _make_displacement_stats(precision: str):
    position_vec = wp.vec3d if precision == "float64" else wp.vec3

    @wp.kernel(module="unique", enable_backward=False)
    def displacement_stats(
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_position_at_build: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        # parameters
        threshold: float,
        dt: float,
        # outputs (sticky until the host reads and clears them)
        exceeded: wp.array(dtype=int),
        stats: wp.array(dtype=float),
    ):
        """As :func:`displacement_since_build`, plus stats[0] = max |x - x_build|^2 [m^2] and
        stats[1] = max |v dt|^2 [m^2] over the particles and the steps since the host last
        cleared them: the host, reading only every K steps, rebuilds ahead when
        sqrt(stats[0]) + 2 K sqrt(stats[1]) could pass the threshold before its next look;
        ``exceeded`` then means a step ran on a list that may have missed a pair."""
        i = wp.tid()
        d = wp.vec3(particle_position[i] - particle_position_at_build[i])
        dd = displacement_exceeds(d, threshold, exceeded)
        record_displacement_stats(dd, particle_velocity[i] * dt, stats)

    return displacement_stats


# the layout of the packed host-check record (pack_host_flags): float64 slots
HOST_FLAG_GUARD_CODE = 0
HOST_FLAG_GUARD_PARTICLE = 1
HOST_FLAG_EXCEEDED = 2
HOST_FLAG_DISPLACEMENT_SQ = 3
HOST_FLAG_STEP_SQ = 4
HOST_FLAG_FIBRE_OVERFLOW = 5
HOST_FLAG_CANDIDATE_OVERFLOW = 6
HOST_FLAG_LIST_OVERFLOW = 7
HOST_FLAG_LIST_NEAR_FULL = 8
HOST_FLAG_COUNT = 9


@wp.func
def write_host_flags(
    guard: wp.array(dtype=int),
    exceeded: wp.array(dtype=int),
    stats: wp.array(dtype=float),
    fibre_overflow: wp.array(dtype=int),
    candidate_overflow: wp.array(dtype=int),
    list_overflow: wp.array(dtype=int),
    record: wp.array(dtype=wp.float64),
):
    """The record of :func:`pack_host_flags` (slots ``HOST_FLAG_*``)."""
    record[0] = wp.float64(guard[0])
    record[1] = wp.float64(guard[1])
    record[2] = wp.float64(exceeded[0])
    record[3] = wp.float64(stats[0])
    record[4] = wp.float64(stats[1])
    record[5] = wp.float64(fibre_overflow[0])
    record[6] = wp.float64(candidate_overflow[0])
    record[7] = wp.float64(list_overflow[0])
    record[8] = wp.float64(list_overflow[2])


@wp.kernel(enable_backward=False)
def pack_host_flags(
    # state in (sticky device flags)
    guard: wp.array(dtype=int),
    exceeded: wp.array(dtype=int),
    stats: wp.array(dtype=float),
    fibre_overflow: wp.array(dtype=int),
    candidate_overflow: wp.array(dtype=int),
    list_overflow: wp.array(dtype=int),
    # outputs
    record: wp.array(dtype=wp.float64),
):
    """One thread copies the flags a host check reads into one float64 record (shape
    ``(HOST_FLAG_COUNT,)``; slots ``HOST_FLAG_*``; integers exact below 2^53), so a step can
    send them to pinned host memory in a single copy that the host reads two steps later
    (Simulation.lagged_checks) instead of synchronising. ``stats`` as
    :func:`displacement_stats` writes them [m^2]; ``fibre_overflow`` the particle-fibre contact
    list's (count, particle), ``candidate_overflow`` its candidate list's need (one-element
    zero arrays without fibres); ``list_overflow`` the contact list's (need, particle,
    nearly full) of the last build (Simulation.lagged_list_reads)."""
    write_host_flags(
        guard, exceeded, stats, fibre_overflow, candidate_overflow, list_overflow, record
    )
