"""Deterministic particle generation for :class:`~warpscrew.scene.ParticleFill`.

Particles are placed on a jittered simple-cubic lattice (spacing 2.1 r_max, jitter 0.04 r_max,
so no two spheres overlap), filled from the bottom (lowest gravity potential) upwards, with
radii drawn from the fill's distribution with ``numpy.random.default_rng(seed)``.
A fill that cannot fit raises :class:`SceneError` -- particles are never silently dropped,
and a fill region whose lattice exceeds the memory budget is refused before the lattice is
generated (:func:`warpscrew.budget.check_lattice`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .errors import SceneError
from .scene import ParticleFill, Scene

LATTICE_SPACING = 2.1  # in units of the largest radius
JITTER = 0.04


def draw_radii(fill: ParticleFill, rng: np.random.Generator) -> np.ndarray:
    """Radii (count,) [m] from the fill's distribution."""
    n = fill.count
    if fill.radius_distribution == "mono":
        return np.full(n, fill.radius)
    if fill.radius_distribution == "uniform":
        return rng.uniform(fill.radius - fill.radius_spread, fill.radius + fill.radius_spread, n)
    r = rng.normal(fill.radius, fill.radius_spread, n)
    lo, hi = fill.radius - 2 * fill.radius_spread, fill.radius + 2 * fill.radius_spread
    return np.clip(r, lo, hi)  # truncated at +-2 sigma (documented in ParticleFill)


def max_radius(fill: ParticleFill) -> float:
    if fill.radius_distribution == "mono":
        return fill.radius
    if fill.radius_distribution == "uniform":
        return fill.radius + fill.radius_spread
    return fill.radius + 2 * fill.radius_spread


def lattice_points(lo: np.ndarray, hi: np.ndarray, spacing: float, up: np.ndarray) -> np.ndarray:
    """Lattice points inside [lo, hi] (margins included by the caller), ordered by height
    along ``up`` and then lexicographically (deterministic)."""
    axes = [np.arange(lo[k], hi[k] + 1e-12, spacing) for k in range(3)]
    if any(a.size == 0 for a in axes):
        return np.zeros((0, 3))
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    height = np.round(g @ up / spacing).astype(np.int64)
    order = np.lexsort((g[:, 0], g[:, 1], g[:, 2], height))
    return g[order]


def expand_fill(
    fill: ParticleFill,
    index: int,
    scene: Scene,
    accept: Callable[[np.ndarray, float], np.ndarray] | None = None,
    region: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (count, 3) and radii (count,) of one fill.

    ``accept(points, rmax) -> bool mask`` removes candidates (e.g. outside the screw annulus or
    on the blade); ``region`` overrides the box for ``region="screw"``.

    A run generates each fill twice (the Warp-free pre-run checks, then the model): the last
    few results are kept in this process, keyed by everything a fill depends on (the fill, the
    scene's gravity, screw, walls, fibres, materials and settings: the accept mask and region
    come from them), and returned as copies.
    """
    key = (
        fill,
        index,
        accept is not None,
        None if region is None else tuple(np.asarray(region, dtype=float).ravel().tolist()),
        scene.gravity,
        scene.screw,
        scene.materials,
        scene.interactions,
        scene.tubes,
        scene.shafts,
        scene.fibres,
        scene.settings,
    )
    try:
        hit = _FILL_CACHE.get(key)
    except TypeError:  # an unhashable value (a list where a tuple is expected): no cache
        hit, key = None, None
    if hit is not None:
        return hit[0].copy(), hit[1].copy()
    pts, radii = _expand_fill(fill, index, scene, accept, region)
    if key is not None:
        if len(_FILL_CACHE) >= 4:
            _FILL_CACHE.pop(next(iter(_FILL_CACHE)))
        _FILL_CACHE[key] = (pts.copy(), radii.copy())
    return pts, radii


_FILL_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _expand_fill(
    fill: ParticleFill,
    index: int,
    scene: Scene,
    accept: Callable[[np.ndarray, float], np.ndarray] | None,
    region: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`expand_fill`, uncached."""
    rng = np.random.default_rng(fill.seed)
    radii = draw_radii(fill, rng)
    rmax = max_radius(fill)
    spacing = LATTICE_SPACING * rmax
    if region is None:
        lo = np.asarray(fill.box_lo) + rmax * 1.05
        hi = np.asarray(fill.box_hi) - rmax * 1.05
    else:
        lo, hi = region
    g = np.asarray(scene.gravity, dtype=float)
    up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    # the lattice is budgeted before it is generated (a 2 km box of 1 mm spheres would ask
    # for exbibytes): warpscrew/budget.py
    from .budget import check_lattice, lattice_count, lattice_key

    span = float(np.max(np.asarray(hi, dtype=float) - np.asarray(lo, dtype=float)))
    check_lattice(*lattice_key(scene, fill, index, span), lattice_count(lo, hi, spacing))
    pts = lattice_points(lo, hi, spacing, up)
    if accept is not None and len(pts):
        pts = pts[accept(pts, rmax)]
    if len(pts) < fill.count:
        raise SceneError(
            f"fill {index}",
            "count",
            fill.count,
            f"at most {len(pts)} particles of radius {rmax:g} m in this region "
            f"(lattice spacing {spacing:g} m)",
        )
    pts = pts[: fill.count]
    jitter = rng.uniform(-JITTER * rmax, JITTER * rmax, pts.shape)
    return pts + jitter, radii


def pairwise_min_gap(positions: np.ndarray, radii: np.ndarray) -> float:
    """Smallest (distance - r_i - r_j) over all pairs (cell list, O(N)); negative = overlap."""
    n = len(radii)
    if n < 2:
        return math.inf
    cell = 2.0 * float(radii.max())
    keys = np.floor(positions / cell).astype(np.int64)
    order = np.lexsort(keys.T[::-1])
    from collections import defaultdict

    buckets: dict[tuple[int, int, int], list[int]] = defaultdict(list)
    for i in order:
        buckets[tuple(keys[i])].append(int(i))
    best = math.inf
    for key, members in buckets.items():
        cand = []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    cand.extend(buckets.get((key[0] + dx, key[1] + dy, key[2] + dz), ()))
        cand_arr = np.asarray(cand)
        for i in members:
            others = cand_arr[cand_arr > i]
            if others.size:
                d = np.linalg.norm(positions[others] - positions[i], axis=1)
                best = min(best, float((d - radii[others] - radii[i]).min()))
    return best
