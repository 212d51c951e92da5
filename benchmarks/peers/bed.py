"""The dense settling bed, defined once for every code that runs it (LIGGGHTS and warpscrew).

Scene: monodisperse spheres, R = 1 mm, rho = 2500 kg/m^3, E = 5 MPa, nu = 0.3; sphere-sphere
and sphere-wall contacts alike: restitution 0.5, sliding friction 0.5, rolling friction 0.01
(constant directional torque, EDEM type A), Hertz-Mindlin with tangential history. The spheres
start at rest on a simple cubic lattice of spacing ``a = 2.2 mm`` (0.2 mm gap, no overlap) whose
x/y positions are jittered by a seeded uniform offset of at most ``0.08 mm`` so the columns
collapse into a random bed (two neighbours can approach by 0.16 mm at most: still no overlap).
The box [0, Lx] x [0, Ly] x [0, Lz] has a floor and four side walls, open top; gravity -z.

Lattice sites are ``(i + 1/2) a`` in each axis, so the first layer sits 0.1 mm above the floor
and the outer columns 0.1 mm from the side walls: ``Lx = nx a``, ``Ly = ny a``; the box top
(LIGGGHTS needs a finite box, no wall there) is ``Lz = (nz + 2) a``.

Presets: ``10000 -> 20 x 20 x 25`` (footprint 44 x 44 mm, 10 000 spheres),
``100000 -> 46 x 46 x 47`` (101.2 x 101.2 mm, 99 452 spheres). Any other N gets a cubic-ish
lattice of ``nx = ny = ceil(N^(1/3))`` and ``nz = ceil(N / nx^2)`` sites, filled to exactly N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RADIUS = 1.0e-3  # m
DENSITY = 2500.0  # kg/m^3
YOUNGS = 5.0e6  # Pa
POISSON = 0.3
RESTITUTION = 0.5
FRICTION = 0.5
ROLLING_FRICTION = 0.01
GRAVITY = 9.81  # m/s^2
SPACING = 2.2e-3  # m, lattice constant
JITTER = 0.08e-3  # m, max |x/y offset| (< half the 0.2 mm gap)
RAYLEIGH_FRACTION = 0.2
SKIN = 0.3e-3  # m, neighbour-list skin (LIGGGHTS `neighbor 0.0003 bin`)
SEED = 20240607

PRESETS = {10000: (20, 20, 25), 100000: (46, 46, 47)}


def rayleigh_time(
    radius: float = RADIUS,
    density: float = DENSITY,
    youngs: float = YOUNGS,
    poisson: float = POISSON,
) -> float:
    """Rayleigh time [s]: ``T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766)``, ``G = E/(2(1+nu))``.

    The Rayleigh-wave time across a sphere with the usual fit of the Rayleigh wave speed to
    ``nu``; the DEM time-step bound used by EDEM and by LIGGGHTS ``fix check/timestep/gran``.
    """
    shear = youngs / (2.0 * (1.0 + poisson))
    return math.pi * radius * math.sqrt(density / shear) / (0.1631 * poisson + 0.8766)


def time_step(fraction: float = RAYLEIGH_FRACTION) -> float:
    """The benchmark time step [s]: ``fraction x T_R`` (0.2 T_R = 2.448e-5 s for this bed)."""
    return fraction * rayleigh_time()


@dataclass(frozen=True)
class Bed:
    """Lattice dims, box [m] and initial positions (N, 3) [m] of the settling bed."""

    dims: tuple[int, int, int]
    box_hi: tuple[float, float, float]
    positions: np.ndarray

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])

    @property
    def mean_z0(self) -> float:
        return float(self.positions[:, 2].mean())


def lattice_dims(n: int) -> tuple[int, int, int]:
    """(nx, ny, nz) for ``n`` spheres (preset or cubic-ish; see the module docstring)."""
    if n in PRESETS:
        return PRESETS[n]
    if n < 1:
        raise ValueError(f"settling bed: n = {n}, expected >= 1")
    nx = math.ceil(n ** (1.0 / 3.0))
    return nx, nx, math.ceil(n / (nx * nx))


def make_bed(n: int, *, jitter: float = JITTER, seed: int = SEED) -> Bed:
    """The initial bed for ``n`` spheres (the preset lattices hold 10 000 and 99 452)."""
    nx, ny, nz = lattice_dims(n)
    a = SPACING
    if not 0.0 <= jitter < 0.5 * (a - 2.0 * RADIUS):
        raise ValueError(
            f"settling bed: jitter = {jitter} m, expected in [0, {(a - 2 * RADIUS) / 2})"
        )
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    pos = (np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1) + 0.5) * a  # z-major order
    count = nx * ny * nz if n in PRESETS else n
    pos = pos[:count]
    rng = np.random.default_rng(seed)
    pos[:, :2] += rng.uniform(-jitter, jitter, size=(count, 2))
    return Bed((nx, ny, nz), (nx * a, ny * a, (nz + 2) * a), pos)


def morton_key(cells: np.ndarray) -> np.ndarray:
    """Morton (Z-order) keys of integer cell coordinates (N, 3), 21 bits per axis: the bits of
    x, y and z interleaved, so spheres close in space get close keys (and indices, once sorted)."""
    key = np.zeros(cells.shape[0], dtype=np.uint64)
    c = cells.astype(np.uint64)
    for bit in range(21):
        for axis in range(3):
            key |= ((c[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return key


def reorder(bed: Bed, order: str, *, seed: int = SEED) -> Bed:
    """The same bed with its spheres renumbered: ``"lattice"`` (as built: x fastest, then y,
    then z), ``"morton"`` (Z-order of the lattice sites: neighbours in space are neighbours in
    memory along all three axes) or ``"shuffled"`` (a random permutation: the worst case, as a
    randomly filled scene). The positions are the same set, so the physics is the same bed up
    to the order of float sums."""
    if order == "lattice":
        return bed
    if order == "morton":
        perm = np.argsort(morton_key(np.floor(bed.positions / SPACING).astype(np.int64)))
    elif order == "shuffled":
        perm = np.random.default_rng(seed + 1).permutation(bed.n)
    else:
        raise ValueError(f"settling bed: order = {order!r}, expected lattice, morton or shuffled")
    return Bed(bed.dims, bed.box_hi, bed.positions[perm])


def pair_contacts(positions: np.ndarray, radius: float = RADIUS) -> int:
    """Sphere-sphere contacts (pairs with centre distance < 2R, each pair once), from positions.

    The same count for every code (LIGGGHTS' `contact/atom` sum / 2 is the same definition), so
    beds can be compared without trusting either code's own contact bookkeeping. Cell list of
    edge 2R: a touching pair lies in the same or an adjacent cell (13 half-shell offsets + self).
    """
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    cell = np.floor(pos / (2.0 * radius)).astype(np.int64) + 1  # >= 1: offsets stay >= 0
    span = int(cell.max()) + 2

    def key(c: np.ndarray) -> np.ndarray:
        return (c[:, 0] * span + c[:, 1]) * span + c[:, 2]

    order = np.argsort(key(cell), kind="stable")
    sorted_keys = key(cell)[order]
    offsets = [(0, 0, 0)] + [
        (a, b, c)
        for a in (-1, 0, 1)
        for b in (-1, 0, 1)
        for c in (-1, 0, 1)
        if (a, b, c) > (0, 0, 0)
    ]
    total = 0
    for off in offsets:
        nk = key(cell + np.asarray(off))
        lo = np.searchsorted(sorted_keys, nk, "left")
        hi = np.searchsorted(sorted_keys, nk, "right")
        lens = hi - lo
        if lens.sum() == 0:
            continue
        i = np.repeat(np.arange(n), lens)
        start = np.repeat(lo - (np.cumsum(lens) - lens), lens)
        j = order[start + np.arange(lens.sum())]
        if off == (0, 0, 0):
            keep = j > i
            i, j = i[keep], j[keep]
        d2 = np.sum((pos[i] - pos[j]) ** 2, axis=1)
        total += int(np.count_nonzero(d2 < (2.0 * radius) ** 2))
    return total


def bed_stats(positions: np.ndarray) -> dict[str, float]:
    """Mean, max and min sphere-centre height [m]; pair contacts and coordination from positions."""
    z = np.asarray(positions)[:, 2]
    pc = pair_contacts(positions)
    return {
        "mean_z_m": float(z.mean()),
        "max_z_m": float(z.max()),
        "min_z_m": float(z.min()),
        "pair_contacts_from_positions": pc,
        "coordination_from_positions": 2.0 * pc / len(z),
    }


if __name__ == "__main__":
    print(f"T_R = {rayleigh_time():.6e} s, dt = {RAYLEIGH_FRACTION} T_R = {time_step():.6e} s")
    for n_ in PRESETS:
        bed = make_bed(n_)
        print(
            f"N={n_}: lattice {bed.dims}, N actual {bed.n}, box {bed.box_hi}, "
            f"mean z0 {bed.mean_z0:.6e} m"
        )
