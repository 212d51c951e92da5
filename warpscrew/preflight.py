"""Checks a scene must pass before a Simulation allocates anything (issue 10).

:func:`check` runs from ``Simulation.__init__`` after ``scene.validate()`` and before the Model
is built, so a hopeless scene fails in milliseconds with a :class:`~warpscrew.SceneError`
instead of after (or during) a long allocation:

* memory: the state of ``scene.particle_count`` particles must fit the device
  (``Simulation._check_memory``; evaluated before fills are generated);
* initial overlaps of explicit spheres: an overlap above ``OVERLAP_TOLERANCE`` (5 %) of the
  smaller radius is refused (a vectorised cell list, O(N)); :func:`check_model`, once the walls
  are built, also refuses pairs across the seams of a periodic screw section and spheres that
  start more than 5 % of their radius inside a plane, a tube or a shaft;
* fibre design (screws with a fibre blade), the paper's Section 2:

  - a fibre longer than the clearance bends against the tube with the Euler preload
    dN_1 = pi^3 E d^4 / (256 l^2) (Eq. 1) and carries the root bending stress
    sigma = mu_1 dN_1 l / (pi d^3 / 32) (Eq. 2, consistent form, warpscrew.analytic.fibre);
    Eq. 5 asks sigma <= [sigma]. A design above [sigma] is a *logged warning* by default and a
    SceneError in strict mode (``WARPSCREW_STRICT=1`` or ``preflight.STRICT = True``): the
    packaged flexible_screw design (l = 26 mm, d = 1 mm) has sigma = 45.6 MPa against the
    paper's 12 MPa, so refusing it by default would refuse the paper's own screw.
  - a fibre shorter than the clearance never touches the wall: legal (the no-load test case),
    logged as a warning.

* precision (:func:`check_precision`, after the Model): with float32 positions, a particle whose
  Hertz static overlap under its own weight, delta = (3 m g / (4 E* sqrt(r)))^(2/3), is below
  the float32 spacing ulp(X) of its largest coordinate X rests on quantisation noise of order
  m g (docs/tradeoff.md, "Precision"; tests/stability/test_far_from_origin.py): a logged
  warning that names ``settings.precision = "float64"``, never an error.

``[sigma]`` is ``ALLOWABLE_STRESS`` = 12 MPa, the paper's value for nylon 66, for every fibre
material (a Material has no strength field yet).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from typing import TYPE_CHECKING

import numpy as np

from . import budget
from .errors import SceneError

if TYPE_CHECKING:
    from .scene import Scene
    from .simulation import Simulation

log = logging.getLogger("warpscrew.preflight")

#: refused initial overlap, as a fraction of the smaller radius of the pair
OVERLAP_TOLERANCE = 0.05
#: allowable fibre bending stress [Pa] (the paper's Section 2.3, nylon 66)
ALLOWABLE_STRESS = 12e6
#: strict mode: design-rule violations (fibre stress) are errors, not warnings
STRICT: bool | None = None


def strict_mode() -> bool:
    if STRICT is not None:
        return bool(STRICT)
    return os.environ.get("WARPSCREW_STRICT", "").strip().lower() not in ("", "0", "false", "no")


def check(sim: Simulation) -> None:
    """All pre-allocation checks for ``sim.scene`` on ``sim.device`` (see module docstring)."""
    scene = sim.scene
    if scene.time_step.dt is not None:
        budget.check_time_step(scene.time_step.dt)
    sim._check_memory(scene.particle_count)
    budget.check_device_memory(scene, sim.device, _device_free(sim.device))
    check_overlaps(scene.spheres.position, scene.spheres.radius)
    check_fibres(scene)


def _device_free(device: str) -> float | None:
    """Free bytes of a CUDA device (Warp is up by now); None on the CPU (budget.py reads the
    host's)."""
    if not str(device).startswith("cuda"):
        return None
    import warp as wp

    dev = wp.get_device(device)
    return float(dev.free_memory) if hasattr(dev, "free_memory") else None


# --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class RunPlan:
    """What :func:`plan_run` found: the time step, the step count, the estimated wall time,
    the memory estimate and warnings (cadences longer than the run)."""

    dt: float
    why: str
    duration: float
    steps: float
    wall: float
    estimate: budget.Estimate
    device: str
    warnings: list[str]

    def describe(self) -> str:
        return budget.describe_plan(
            self.steps, self.wall, self.dt, self.duration, self.estimate, self.device
        )


def host_particles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(position (N, 3), radius (N,), material index (N,), velocity (N, 3)) of the explicit
    spheres and every fill, as ``model.expand_particles`` generates them, on the host (numpy,
    no Warp); an open feed adds its smallest and largest particle at the screw's ends, as
    ``FeedSpec.time_step_init`` does for the time-step policy."""
    from .coarse import coarse_fill
    from .fill import expand_fill, max_radius

    names = [m.name for m in scene.materials]
    pos = [scene.spheres.position.reshape(-1, 3)]
    vel = [scene.spheres.velocity.reshape(-1, 3)]
    rad = [scene.spheres.radius]
    mat = [np.array([names.index(m) for m in scene.spheres.material], dtype=np.int32)]
    geometry = None
    for k, fill in enumerate(scene.fills):
        fill = coarse_fill(fill, scene.settings.coarse_graining, k)
        if fill.region == "screw":
            if geometry is None:
                from .screw import ScrewGeometry

                geometry = ScrewGeometry(scene)
            region = geometry.fill_region(max_radius(fill))
            p, r = expand_fill(fill, k, scene, accept=geometry.fill_accept, region=region)
        else:
            p, r = expand_fill(fill, k, scene)
        pos.append(p)
        vel.append(np.zeros_like(p))
        rad.append(r)
        mat.append(np.full(len(r), names.index(fill.material), dtype=np.int32))
    d = scene.screw
    if d is not None and d.feed == "open" and d.feed_material:
        from .feed import feed_fill, min_radius

        f = feed_fill(d, scene.settings.coarse_graining)
        o = np.asarray(d.origin, dtype=np.float64)
        a = np.asarray(d.axis, dtype=np.float64)
        pos.append(np.stack([o, o + a * d.length]))
        vel.append(np.zeros((2, 3)))
        rad.append(np.array([min_radius(f), max_radius(f)]))
        mat.append(np.full(2, names.index(f.material), dtype=np.int32))
    return (
        np.concatenate(pos).reshape(-1, 3),
        np.concatenate(rad),
        np.concatenate(mat).astype(np.int32),
        np.concatenate(vel).reshape(-1, 3),
    )


def plan_run(
    scene: Scene,
    device: str = "cpu",
    duration: float | None = None,
    *,
    checkpoint_every: float | None = None,
    long_ok: bool | None = None,
) -> RunPlan:
    """Every check a run can make before Warp is initialised, in the order of their cost:
    the memory budget from the scene's parameters, the fills generated on the host (their
    lattices budgeted first), the initial overlaps of explicit spheres, the time step
    (``choose_time_step``, as the Simulation will choose it; below ``budget.DT_MIN``
    refused), the step count and estimated wall time (``budget.check_steps``). Raises a
    :class:`~warpscrew.WarpscrewError`; returns the :class:`RunPlan`."""
    from .timestep import choose_time_step

    duration = scene.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise SceneError("run", "duration", duration, "a finite number > 0 [s]")
    if scene.time_step.dt is not None:
        budget.check_time_step(scene.time_step.dt)
    budget.check_memory(scene, device, duration=duration, probes=False)
    check_overlaps(scene.spheres.position, scene.spheres.radius)
    if strict_mode():  # a refusal before Warp; the warning is the Simulation's (logged once)
        check_fibres(scene, strict=True)
    position, radius, material, velocity = host_particles(scene)
    report = choose_time_step(scene, radius, material, position, velocity)
    dt, why = report.dt, report.limit or "the time-step policy"
    no_particles = not len(radius)
    if no_particles and (
        scene.fibres or (scene.screw is not None and scene.screw.blade == "fibre")
    ):
        dt, why = scene.time_step.dt or 1e-5, "time_step.dt"  # Simulation._combined_dt
    if not (math.isfinite(dt) and dt >= budget.DT_MIN) and scene.time_step.dt is None:
        # the chosen dt is too small: name the particle that sets it (the smallest radius)
        k = int(np.argmin(radius))
        n_spheres = len(scene.spheres)
        entity = f"sphere {k}" if k < n_spheres else _fill_of(scene, k - n_spheres)
        raise SceneError(
            entity,
            "radius",
            float(radius[k]),
            f"particles whose time step is >= {budget.DT_MIN:g} s; this one gives dt = "
            f"{dt:.3g} s (set by {why})",
        )
    budget.check_time_step(dt, why)
    est = budget.estimate(scene, duration=duration, dt=dt)
    steps, wall = budget.plan_steps(dt, duration, device, est.particles, est.fibre_nodes)
    budget.check_steps(steps, wall, dt, duration, why=why, long_ok=long_ok)
    est = budget.check_memory(scene, device, duration=duration, dt=dt)  # with the probe series
    warnings = cadence_warnings(scene, dt, duration, checkpoint_every)
    return RunPlan(dt, why, duration, steps, wall, est, device, warnings)


def _fill_of(scene: Scene, k: int) -> str:
    """The fill that generated particle ``k`` of the fills (in order), as 'fill N'."""
    from .coarse import coarse_fill

    for i, fill in enumerate(scene.fills):
        n = coarse_fill(fill, scene.settings.coarse_graining, i).count
        if k < n:
            return f"fill {i}"
        k -= n
    return "screw: feed_radius" if scene.screw is not None else "particles"


def cadence_warnings(
    scene: Scene, dt: float, duration: float, checkpoint_every: float | None = None
) -> list[str]:
    """Cadences no shorter than the run: only the probe frames at t = 0 and at the end time
    would be taken (and no periodic checkpoint written)."""
    out = []
    o = scene.output
    if o.every_steps:
        if o.every_steps * dt > duration:
            out.append(
                f"output.every_steps = {o.every_steps} ({o.every_steps * dt:.4g} s) is longer "
                f"than the run ({duration:.4g} s): only the frames at t = 0 and the end"
            )
    elif o.every_time > duration:
        out.append(
            f"output.every_time = {o.every_time:.4g} s is longer than the run "
            f"({duration:.4g} s): only the frames at t = 0 and the end"
        )
    if checkpoint_every is not None and checkpoint_every > duration:
        out.append(
            f"--checkpoint-every = {checkpoint_every:.4g} s is longer than the run "
            f"({duration:.4g} s): no periodic checkpoint will be written"
        )
    return out


def check_model(sim: Simulation) -> None:
    """Checks that need the built walls and screw geometry (before the state is allocated):
    explicit spheres overlapping across a periodic seam or starting inside a wall."""
    scene = sim.scene
    period = _period_of(sim)
    if period is not None:
        check_overlaps(scene.spheres.position, scene.spheres.radius, period=period)
    check_wall_overlaps(sim, scene.spheres.position, scene.spheres.radius)
    check_precision(sim)


def static_overlap_to_ulp(sim: Simulation) -> tuple[float, int] | None:
    """(min over particles of delta / ulp(X), the particle) for float32 positions, delta the
    Hertz static overlap of the particle on its own material under its weight, X its largest
    absolute coordinate; None without gravity or particles."""
    md = sim.model
    g = float(np.linalg.norm(sim.scene.gravity))
    if md.particle_count == 0 or g == 0.0:
        return None
    mat = md.init.material
    e_star = md.pair_table.youngs[mat, mat]
    r = md.init.radius
    delta = (3.0 * md.particle_mass_host * g / (4.0 * e_star * np.sqrt(r))) ** (2.0 / 3.0)
    ulp = np.spacing(np.abs(md.init.position).max(axis=1).astype(np.float32)).astype(float)
    ratio = delta / ulp
    k = int(np.argmin(ratio))
    return float(ratio[k]), k


def check_precision(sim: Simulation) -> None:
    """Warn when float32 positions cannot hold a resting contact (see module docstring)."""
    if sim.scene.settings.precision != "float32":
        return
    found = static_overlap_to_ulp(sim)
    if found is None or found[0] >= 1.0:
        return
    ratio, k = found
    x = sim.model.init.position[k]
    log.warning(
        "settings: precision = 'float32'; particle %d at %s m has a static overlap %.3g times "
        "the float32 spacing of its coordinates (%.3g m): its resting contact force will be "
        "quantisation noise of order m g (docs/tradeoff.md, Precision); use "
        "settings.precision = 'float64' or put the scene's origin near the particles",
        k,
        np.round(x, 4).tolist(),
        ratio,
        float(np.spacing(np.float32(np.abs(x).max()))),
    )


def _period_of(sim: Simulation) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(origin, unit axis, length) of a periodic screw section, else None."""
    screw = getattr(sim, "screw", None)
    if screw is None or not screw.periodic:
        return None
    return (np.asarray(screw.origin, float), np.asarray(screw.axis, float), float(screw.length))


# --------------------------------------------------------------------------------------------
def _cell_hash(c: np.ndarray) -> np.ndarray:
    """Hash of integer cell coordinates (wrapping int64 arithmetic). Collisions only add
    candidate pairs (distances are checked), they never hide one."""
    with np.errstate(over="ignore"):
        return (c[:, 0] * 73856093) ^ (c[:, 1] * 19349663) ^ (c[:, 2] * 83492791)


def overlapping_pairs(
    position: np.ndarray, radius: np.ndarray, tolerance: float = OVERLAP_TOLERANCE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i < j) whose overlap r_i + r_j - |x_i - x_j| exceeds ``tolerance`` min(r_i, r_j).

    Cell list of edge 2 r_max: every touching pair lies in the same or adjacent cells.
    Returns (i, j, overlap [m]). Periodic images are not checked. Memory is O(N +
    ``PAIR_CHUNK``) whatever the arrangement (candidates are taken in chunks), so 20,000
    coincident spheres cost 2e8 candidate tests but never an N^2 array.
    """
    i, j, o, _complete = overlapping_pairs_bounded(position, radius, tolerance, None)
    return i, j, o


#: candidate pairs tested at once (bounds the memory of the overlap search: ~100 B each)
PAIR_CHUNK = 1 << 20
#: check_overlaps stops after this many candidate tests once it has found an overlap (it
#: reports "at least K pairs"); without an overlap found it tests every candidate
PAIR_WORK_AFTER_FOUND = 1 << 21


def overlapping_pairs_bounded(
    position: np.ndarray,
    radius: np.ndarray,
    tolerance: float = OVERLAP_TOLERANCE,
    max_work: int | None = PAIR_WORK_AFTER_FOUND,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """:func:`overlapping_pairs` that may stop early: once an overlapping pair is found and
    more than ``max_work`` candidates were tested (None: never), it returns what it found and
    ``complete = False``."""
    x = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radius, dtype=np.float64).reshape(-1)
    n = len(r)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), True)
    if n < 2:
        return empty
    cell = 2.0 * float(r.max())
    # cell coordinates clipped to 2^40: a scene spread over more cells than that merges far
    # cells (more candidates, distances still checked) instead of overflowing int64
    c = np.floor(np.clip((x - x.min(axis=0)) / cell, 0.0, 2.0**40)).astype(np.int64) + 1
    dims = c.max(axis=0) + 2
    cells = float(np.prod(dims.astype(np.float64)))
    # a dense grid (cell -> first sphere, count) when it is small next to n: O(1) lookups;
    # else hashed cells and binary searches (20x slower at 2M spheres)
    dense = cells <= max(8 * n, 1 << 20)
    key = (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2] if dense else _cell_hash(c)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    if dense:
        per_cell = np.bincount(key, minlength=int(cells))
        cell_start = np.cumsum(per_cell) - per_cell
    out_i, out_j, out_o = [], [], []
    work = 0
    complete = True
    # half of the 26 neighbour offsets (+ the own cell): each pair of cells is visited once
    offsets = [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) >= (0, 0, 0)
    ]
    for off in offsets:
        if dense:
            nk = key + (off[0] * dims[1] + off[1]) * dims[2] + off[2]
            start, count = cell_start[nk], per_cell[nk]
        else:
            nk = _cell_hash(c + np.array(off, dtype=np.int64))
            start = np.searchsorted(sorted_key, nk, side="left")
            count = np.searchsorted(sorted_key, nk, side="right") - start
        csum = np.cumsum(count)
        if int(csum[-1]) == 0:
            continue
        lo = 0
        while lo < n:
            base = int(csum[lo - 1]) if lo else 0
            hi = max(int(np.searchsorted(csum, base + PAIR_CHUNK, side="right")), lo + 1)
            cnt = count[lo:hi]
            i = np.repeat(np.arange(lo, hi), cnt)
            offs = np.arange(len(i)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            j = order[np.repeat(start[lo:hi], cnt) + offs]
            work += len(i)
            lo = hi
            keep = i != j
            i, j = i[keep], j[keep]
            d = np.linalg.norm(x[i] - x[j], axis=1)
            ov = r[i] + r[j] - d
            bad = ov > tolerance * np.minimum(r[i], r[j])
            if bad.any():
                out_i.append(np.minimum(i[bad], j[bad]))
                out_j.append(np.maximum(i[bad], j[bad]))
                out_o.append(ov[bad])
            if max_work is not None and out_i and work > max_work:
                complete = False
                break
        if not complete:
            break
    if not out_i:
        return empty
    i, j, o = np.concatenate(out_i), np.concatenate(out_j), np.concatenate(out_o)
    # hash collisions may report a pair twice
    _, first = np.unique(i * n + j, return_index=True)
    return i[first], j[first], o[first], complete


def periodic_images(
    position: np.ndarray, radius: np.ndarray, period: tuple[np.ndarray, np.ndarray, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spheres plus their images one section length up and down the axis, for the spheres
    within 2 r_max of a seam (only those can touch across it): (positions, radii, index of the
    original sphere of each row)."""
    origin, axis, length = period
    x = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radius, dtype=np.float64).reshape(-1)
    s = (x - origin) @ axis
    s_wrapped = np.mod(s, length)
    x = x + np.outer(s_wrapped - s, axis)  # as the engine wraps them at its first rebuild
    reach = 2.0 * float(r.max()) if len(r) else 0.0
    low = np.flatnonzero(s_wrapped < reach)
    high = np.flatnonzero(s_wrapped > length - reach)
    xs = np.concatenate([x, x[low] + length * axis, x[high] - length * axis])
    rs = np.concatenate([r, r[low], r[high]])
    src = np.concatenate([np.arange(len(r)), low, high])
    return xs, rs, src


def check_overlaps(
    position: np.ndarray,
    radius: np.ndarray,
    tolerance: float = OVERLAP_TOLERANCE,
    period: tuple[np.ndarray, np.ndarray, float] | None = None,
) -> None:
    """Raise :class:`SceneError` naming the worst overlapping pair of spheres, if any.
    ``period`` (origin, unit axis, length): also pairs across the seams of a periodic
    section (a sphere near s = L against one near s = 0)."""
    if period is not None and len(radius) > 1:
        xs, rs, src = periodic_images(position, radius, period)
        i, j, ov, complete = overlapping_pairs_bounded(xs, rs, tolerance)
        i, j = src[i], src[j]
        keep = i != j
        i, j, ov = np.minimum(i, j)[keep], np.maximum(i, j)[keep], ov[keep]
        _, first = np.unique(i * len(radius) + j, return_index=True)  # a pair seen twice
        i, j, ov = i[first], j[first], ov[first]
    else:
        i, j, ov, complete = overlapping_pairs_bounded(position, radius, tolerance)
    if len(i) == 0:
        return
    k = int(np.argmax(ov / np.minimum(radius[i], radius[j])))
    a, b = int(i[k]), int(j[k])
    rmin = float(min(radius[a], radius[b]))
    raise SceneError(
        f"spheres {a} and {b}",
        "position",
        (tuple(float(v) for v in position[a]), tuple(float(v) for v in position[b])),
        f"initial overlaps of at most {tolerance:.0%} of the smaller radius; they overlap by "
        f"{float(ov[k]):.3g} m = {float(ov[k]) / rmin:.1%} of {rmin:.3g} m "
        f"({'' if complete else 'at least '}{len(i)} such pair(s); spread the spheres or "
        "use a fill)",
    )


def wall_overlaps(
    sim: Simulation, position: np.ndarray, radius: np.ndarray
) -> list[tuple[float, int, str]]:
    """(overlap / r, sphere, wall) for every explicit sphere that starts overlapping a plane,
    the inside of a tube or a shaft by more than ``OVERLAP_TOLERANCE`` of its radius, or
    whose centre lies beyond the wall (outside a tube, inside a shaft, behind a plane)."""
    x = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radius, dtype=np.float64).reshape(-1)
    out: list[tuple[float, int, str]] = []
    if not len(r):
        return out
    ws = sim.model.wall_set
    for k, p in enumerate(ws.planes):
        n = np.asarray(p.normal, float)
        n = n / np.linalg.norm(n)
        ov = r - (x - np.asarray(p.point, float)) @ n
        out += [
            (float(ov[i] / r[i]), int(i), f"plane {k}")
            for i in np.flatnonzero(ov > OVERLAP_TOLERANCE * r)
        ]
    for kind, items, sign in (("tube", ws.tubes, 1.0), ("shaft", ws.shafts, -1.0)):
        for k, c in enumerate(items):
            a = np.asarray(c.axis, float)
            a = a / np.linalg.norm(a)
            rel = x - np.asarray(c.origin, float)
            sa = rel @ a
            rho = np.linalg.norm(rel - np.outer(sa, a), axis=1)
            within = (sa >= 0.0) & (sa <= c.length)
            # tube: overlap r - (R - rho); shaft: r - (rho - R)
            ov = r - sign * (c.radius - rho)
            bad = within & (ov > OVERLAP_TOLERANCE * r)
            out += [(float(ov[i] / r[i]), int(i), f"{kind} {k}") for i in np.flatnonzero(bad)]
    return out


def check_wall_overlaps(sim: Simulation, position: np.ndarray, radius: np.ndarray) -> None:
    """Raise :class:`SceneError` naming the worst sphere that starts in a wall, if any."""
    bad = wall_overlaps(sim, position, radius)
    if not bad:
        return
    frac, i, wall = max(bad)
    raise SceneError(
        f"sphere {i}",
        "position",
        tuple(float(v) for v in position[i]),
        f"a sphere clear of the walls (at most {OVERLAP_TOLERANCE:.0%} of its radius in "
        f"contact); it starts {frac:.1%} of its radius {float(radius[i]):.3g} m into {wall} "
        f"({len(bad)} such sphere(s); move them or use a fill)",
    )


# --------------------------------------------------------------------------------------------
def fibre_root_stress(scene: Scene) -> float | None:
    """Root bending stress [Pa] of the screw's fibres bent against the tube (Eqs. 1, 2
    consistent), or None if the scene has no fibre screw or the fibres do not reach the wall."""
    from .analytic.fibre import bending_stress, euler_preload

    s = scene.screw
    if s is None or s.blade != "fibre" or s.fibre_interference <= 0.0:
        return None
    E = scene.material(s.fibre_material).youngs_modulus
    mu1 = scene.interaction(s.fibre_material, s.tube_material).friction
    dN1 = euler_preload(E, s.fibre_diameter, s.fibre_length)
    return float(bending_stress(mu1, dN1, s.fibre_length, s.fibre_diameter))


def check_fibres(scene: Scene, *, strict: bool | None = None) -> None:
    """Fibre design rules of Section 2 (see module docstring): log or raise."""
    s = scene.screw
    if s is None or s.blade != "fibre":
        return
    strict = strict_mode() if strict is None else strict
    if s.fibre_interference <= 0.0:
        log.warning(
            "screw: fibre_length = %.4g m is shorter than the clearance (D - d_z)/2 = %.4g m: "
            "the fibres never touch the tube wall (the no-load test case; no conveying by "
            "wall preload)",
            s.fibre_length,
            s.clearance,
        )
        return
    sigma = fibre_root_stress(scene)
    if sigma is None or sigma <= ALLOWABLE_STRESS:
        return
    from .analytic.fibre import euler_preload, stress_length_limit

    E = scene.material(s.fibre_material).youngs_modulus
    mu1 = scene.interaction(s.fibre_material, s.tube_material).friction
    limit = stress_length_limit(
        ALLOWABLE_STRESS, mu1, euler_preload(E, s.fibre_diameter, s.fibre_length), s.fibre_diameter
    )
    what = (
        f"fibres with a root bending stress <= [sigma] = {ALLOWABLE_STRESS / 1e6:g} MPa "
        f"(paper Eq. 5 with Eqs. 1-2); this design gives {sigma / 1e6:.3g} MPa "
        f"(l <= {limit * 1e3:.3g} mm at this preload)"
    )
    if strict:
        raise SceneError("screw", "fibre_length", s.fibre_length, what)
    log.warning(
        "screw: fibre_length = %.4g m; the paper's design rule asks for %s; "
        "the fibres would yield (set WARPSCREW_STRICT=1 to refuse such designs)",
        s.fibre_length,
        what,
        extra={"design_rule": True},  # the CLI puts design_note() in the summary instead
    )


def design_note(scene: Scene) -> str | None:
    """The fibre stress rule (Eq. 5) as one line for a run's summary, or None when the design
    keeps it (``check_fibres`` logs the long form)."""
    s = scene.screw
    sigma = fibre_root_stress(scene)
    if s is None or sigma is None or sigma <= ALLOWABLE_STRESS:
        return None
    return (
        f"design rule: fibre root stress {sigma / 1e6:.3g} MPa > [sigma] = "
        f"{ALLOWABLE_STRESS / 1e6:g} MPa (paper Eq. 5): real fibres of this length would "
        f"yield (--strict refuses)"
    )
