"""Spatial sorting of the particles: renumber them so that neighbours in space are neighbours in
memory (as LAMMPS/LIGGGHTS ``atom_modify sort``), then gather every per-particle array in the
new order (warpscrew/simulation.py ``_sort_particles``, ``settings.particle_sort``).

Why: the pair kernel gathers j's position and velocity for each list entry. With spheres
numbered at random those gathers hit random cache lines; numbered along the cells they mostly
hit lines that i's own neighbours (or the previous thread's) already brought in. On a 100k bed
on one CPU thread a randomly numbered bed ran at 0.58x (best block) to 0.73x (median) of the
lattice-numbered one, and sorting it gave back 1.42x / 1.44x (``python -m benchmarks.ab --n
100000 --variant order=shuffled,settings.particle_sort=off --variant
order=shuffled,settings.particle_sort=cells``).

The key of a sphere is its cell (edge ``cell`` [m], about one diameter) in one of two orders:

* ``"cells"``: ``(k_z * 1024 + k_y) * 1024 + k_x`` with ``k = floor(x / cell) mod 1024``:
  rows of cells along x, then y, then z -- the order of a lattice filled x fastest;
* ``"morton"``: the bits of k_x, k_y and k_z interleaved (Z-order), which keeps a block of
  consecutive indices compact along all three axes.

Both take 10 bits per axis (30-bit keys, one radix sort of int32). Cells wrap modulo 1024
(1024 diameters along an axis); a wrap only puts far cells next to each other in the order,
which costs locality, never correctness: any permutation is a valid numbering.
"""

import functools

import warp as wp
from warpscrew.kernels.neighbours import list_slot

SORT_KEY_BITS = 30


@wp.func
def cell_coordinate(x: float, cell: float) -> int:
    """floor(x / cell) mod 1024 (two's complement low bits: negative cells wrap too)."""
    return int(wp.floor(x / cell)) & 1023


@wp.func
def spread_bits(v: int) -> int:
    """The 10 low bits of v spread to every third bit (bit b -> bit 3b): Morton encoding."""
    v = v & 1023
    v = (v | (v << 16)) & 0x030000FF
    v = (v | (v << 8)) & 0x0300F00F
    v = (v | (v << 4)) & 0x030C30C3
    v = (v | (v << 2)) & 0x09249249
    return v


@functools.cache
def make_sort_key_kernel(position_vec, morton: bool):
    """The kernel that writes each sphere's sort key and its current index (the values the
    radix sort carries), for float32 (``wp.vec3``) or float64 (``wp.vec3d``) positions [m];
    ``cell`` [m] is the key's cell edge; ``sort_key`` and ``sort_index`` are (2N,) int, of
    which the kernel fills the first N (radix_sort_pairs needs the second half as scratch)."""

    @wp.kernel(module="unique")
    def particle_sort_key(
        # state in
        particle_position: wp.array(dtype=position_vec),
        # parameters
        cell: float,
        # outputs (2N long: the radix sort's scratch half)
        sort_key: wp.array(dtype=int),
        sort_index: wp.array(dtype=int),
    ):
        i = wp.tid()
        x = wp.vec3(particle_position[i])
        kx = cell_coordinate(x[0], cell)
        ky = cell_coordinate(x[1], cell)
        kz = cell_coordinate(x[2], cell)
        if wp.static(morton):
            sort_key[i] = spread_bits(kx) | (spread_bits(ky) << 1) | (spread_bits(kz) << 2)
        else:
            sort_key[i] = (kz * 1024 + ky) * 1024 + kx
        sort_index[i] = i

    return particle_sort_key


@wp.kernel
def invert_permutation(
    old_of_new: wp.array(dtype=int),
    # outputs
    new_of_old: wp.array(dtype=int),
):
    """new_of_old[old_of_new[i]] = i: where each sphere moved."""
    i = wp.tid()
    new_of_old[old_of_new[i]] = i


@functools.cache
def make_row_gather_kernel(dtype):
    """dst[i * stride + s] = src[old_of_new[i] * stride + s] for every particle row i and s <
    stride: a per-particle array of ``stride`` entries per particle (loads, wall springs,
    particle-fibre slots), in the new order. One kernel per element type."""

    @wp.kernel(module="unique")
    def gather_rows(
        src: wp.array(dtype=dtype),
        old_of_new: wp.array(dtype=int),
        stride: int,
        # outputs
        dst: wp.array(dtype=dtype),
    ):
        t = wp.tid()
        i = t // stride
        s = t - i * stride
        dst[t] = src[old_of_new[i] * stride + s]

    return gather_rows


@wp.kernel
def gather_contact_list(
    # state in: the list in the old numbering
    neighbour_index: wp.array(dtype=int),
    neighbour_count: wp.array(dtype=int),
    neighbour_spring: wp.array(dtype=wp.vec3),
    old_of_new: wp.array(dtype=int),
    new_of_old: wp.array(dtype=int),
    slot_stride: wp.vec2i,  # the list layout (kernels/neighbours.py list_slot)
    capacity: int,
    # outputs: the same contacts in the new numbering
    sorted_index: wp.array(dtype=int),
    sorted_count: wp.array(dtype=int),
    sorted_spring: wp.array(dtype=wp.vec3),
):
    """Row i of the new list is row old_of_new[i] of the old one, each entry's partner renamed
    (code 3 j + image -> 3 new_of_old[j] + image) with its tangential spring [m], so the
    history carried into the next build (kernels/neighbours.py ``neighbour_carry_history``)
    is kept. Shapes: index and spring (N K,) in the list's layout, count (N,), both
    permutations (N,); one thread per particle."""
    i = wp.tid()
    o = old_of_new[i]
    count = neighbour_count[o]
    sorted_count[i] = count
    for k in range(capacity):
        new_slot = list_slot(i, k, slot_stride)
        if k < count:
            old_slot = list_slot(o, k, slot_stride)
            code = neighbour_index[old_slot]
            j = code // 3
            sorted_index[new_slot] = 3 * new_of_old[j] + (code - 3 * j)
            sorted_spring[new_slot] = neighbour_spring[old_slot]
        else:
            sorted_index[new_slot] = 0
            sorted_spring[new_slot] = wp.vec3(0.0)
