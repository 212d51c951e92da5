"""Budgets before allocation: memory and time a scene asks for, checked before anything big
is allocated or stepped (issue 30).

Everything here is numpy and arithmetic on the scene's parameters: no Warp, so a refusal on
the command line costs the process start-up and the scene read, well under a second.

**Memory** (:func:`estimate`, :func:`check_memory`). From the scene alone, before fills are
generated or the screw is built: the particle count (explicit spheres, fills after coarse
graining, an open feed's capacity), the fibre count and nodes (explicit fibres and the screw's
fibre blade, counted as :meth:`ScrewGeometry.root_angles` places them), the fill lattices
(the candidate points :func:`warpscrew.fill.lattice_points` would generate), the contact and
neighbour lists (``settings.contacts_per_particle`` slots a particle, fibre slots and
candidates where there are fibres), the hash grids, the speed histogram and the probe series
of the whole run. Each part carries its bytes (``*_BYTES`` below: upper estimates of what the
engine allocates per item, host and device together) and the scene key that drives it. The
total is refused above the budget: ``--max-memory`` (``MAX_MEMORY``, ``WARPSCREW_MAX_MEMORY``)
and ``MEMORY_FRACTION`` of the free memory: on the CPU the host's available memory, capped by
the process's address-space limit (``RLIMIT_AS``) less what the process already maps; on CUDA
the device's free memory once Warp is up (:func:`check_device_memory`). The error names the
total, the largest part and its key, e.g. ``fill 0: box_hi = (2000.0, 2000.0, 2000.0);
expected a scene within the memory budget (this one asks for 1.78 EiB, 99% of it the fill
lattice ...)``.

**Time** (:func:`check_time_step`, :func:`check_steps`). A time step below ``DT_MIN`` = 1e-12 s
is refused (no DEM scene needs it: the Rayleigh time of a 1 um glass sphere is 1.7e-9 s).
Before stepping, a run of more than ``MAX_STEPS`` = 1e9 steps, or of an estimated wall time
above ``MAX_WALL_S`` = one day, needs ``--allow-long`` (``ALLOW_LONG``,
``WARPSCREW_ALLOW_LONG=1``); above ``HARD_MAX_STEPS`` = 1e13 steps, or ``HARD_MAX_WALL_S`` =
a year, it is refused even so (a 1e300 s duration). The wall time is ``step_seconds``: an
assumed cost per step (``STEP_COST``: a floor plus a cost per particle and per fibre node, from
the soak's measured 12.6 ms/step, docs/reliability.md, rounded up), or ``WARPSCREW_STEP_SECONDS``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from typing import TYPE_CHECKING, Any

from .errors import SceneError

if TYPE_CHECKING:
    from .scene import ParticleFill, Scene

#: the smallest time step accepted [s]
DT_MIN = 1e-12
#: more steps than this need --allow-long
MAX_STEPS = 1e9
#: a longer estimated wall time [s] needs --allow-long
MAX_WALL_S = 86400.0
#: refused even with --allow-long
HARD_MAX_STEPS = 1e13
HARD_MAX_WALL_S = 366 * 86400.0
#: the fraction of the free memory a scene may ask for
MEMORY_FRACTION = 0.8

#: set by ``warpscrew run --max-memory`` (bytes); None: the free memory only
MAX_MEMORY: int | None = None
#: set by ``warpscrew run --allow-long``
ALLOW_LONG: bool | None = None

# bytes per item, host and device together (upper estimates of the engine's arrays):
#: a particle: state (positions, velocities, spins, forces, torques, radius, mass, material,
#: inertia, guards: ~120 B), wall history slots (12 B each), the host copies of the fill
#: (float64 positions, radii, velocities, spins: ~100 B) and the sort buffers
PARTICLE_BYTES = 400
#: one contact-list slot: index (4 B), tangential spring (12 B), the rebuild's copy of both
CONTACT_SLOT_BYTES = 32
#: a fibre node: position, velocity, orientation, spin, forces, Kahan residuals, the
#: per-node substep buffers, the host initial nodes and tangents
FIBRE_NODE_BYTES = 400
#: a fibre: its Python description, properties and root data
FIBRE_BYTES = 1500
#: particle-fibre coupling per particle: 8 slots x (index, spring) twice, 32 candidates
COUPLING_PARTICLE_BYTES = 8 * 16 * 2 + 32 * 4 * 2
#: one lattice candidate point of a fill: the meshgrid, its stack, heights, lexsort order,
#: the sorted copy and the accept mask's temporaries (float64 x 3 several times)
LATTICE_POINT_BYTES = 200
#: one probe frame: ~16 float series stored as Python floats in lists (32 B each)
FRAME_BYTES = 16 * 32
#: hash grids (128^3 cells of 2 x int32 on CUDA, 64^3 on the CPU; two more for fibres)
GRID_BYTES = 3 * 128**3 * 8
#: (what any run needs besides, the interpreter, kernels and usd-core, is not counted)
#: assumed cost of one step [s]: floor + per particle + per fibre node (x ~4 substeps), per
#: device kind (CPU: one thread; the soak's 10,000 particles and 900 nodes at 12.6 ms/step)
STEP_COST = {"cpu": (2e-5, 1.2e-6, 1.0e-6), "cuda": (5e-5, 1e-8, 1e-8)}


def _fmt_bytes(n: float) -> str:
    if not math.isfinite(n):
        return "inf B"
    for unit, size in (("EiB", 2**60), ("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    if n >= 2**20:
        return f"{n / 2**20:.3g} MiB"
    if n >= 2**10:
        return f"{n / 2**10:.3g} KiB"
    return f"{n:.0f} B"


def _fmt_seconds(s: float) -> str:
    if not math.isfinite(s):
        return "forever"
    if s >= 2 * 365 * 86400:
        return f"{s / (365 * 86400):.3g} years"
    if s >= 2 * 86400:
        return f"{s / 86400:.3g} days"
    if s >= 2 * 3600:
        return f"{s / 3600:.3g} h"
    if s >= 120:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


_UNITS = {"": 1, "b": 1, "k": 10**3, "m": 10**6, "g": 10**9, "t": 10**12}
_UNITS.update({"ki": 2**10, "mi": 2**20, "gi": 2**30, "ti": 2**40})


def parse_bytes(option: str, text: str) -> int:
    """``"8GiB"``, ``"500M"``, ``"2e9"`` -> bytes; a SceneError naming ``option`` otherwise."""
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([kKmMgGtT]i?)?[bB]?\s*", str(text))
    value = None
    if m:
        try:
            value = float(m.group(1)) * _UNITS[(m.group(2) or "").lower()]
        except ValueError:
            value = None
    if value is None or not math.isfinite(value) or value < 1:
        raise SceneError(
            option, None, text, message=f"{option} = {text!r}; expected a size such as 8GiB or 500M"
        )
    return int(value)


def allow_long() -> bool:
    if ALLOW_LONG is not None:
        return bool(ALLOW_LONG)
    return os.environ.get("WARPSCREW_ALLOW_LONG", "").strip().lower() not in ("", "0", "false")


def memory_budget() -> int | None:
    """``MAX_MEMORY``, else ``WARPSCREW_MAX_MEMORY`` (a size), else None."""
    if MAX_MEMORY is not None:
        return int(MAX_MEMORY)
    env = os.environ.get("WARPSCREW_MAX_MEMORY", "").strip()
    return parse_bytes("WARPSCREW_MAX_MEMORY", env) if env else None


def host_free_bytes() -> int | None:
    """The host's available memory, capped by ``RLIMIT_AS`` less the process's mapped size."""
    free = None
    try:
        free = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        free = None
    try:
        import resource

        soft, _hard = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as fh:
                mapped = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            room = max(soft - mapped, 0)
            free = room if free is None else min(free, room)
    except (ImportError, OSError, ValueError):
        pass
    return free


# --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Part:
    """One line of an estimate: ``count`` items of ``what``, ``nbytes``, driven by
    ``entity: key = value``."""

    what: str
    count: float
    nbytes: float
    entity: str
    key: str
    value: Any
    fixed: bool = False  # a fixed overhead (no scene key drives it)


@dataclasses.dataclass
class Estimate:
    parts: list[Part]
    particles: float
    fibres: float
    fibre_nodes: float

    @property
    def total(self) -> float:
        return float(sum(p.nbytes for p in self.parts))

    def largest(self) -> Part:
        """The largest part a scene key drives (a fixed overhead only if nothing else)."""
        keyed = [p for p in self.parts if not p.fixed] or self.parts
        return max(keyed, key=lambda p: p.nbytes)

    def describe(self) -> str:
        return ", ".join(
            f"{p.what} {_fmt_bytes(p.nbytes)}" for p in sorted(self.parts, key=lambda p: -p.nbytes)
        )


def lattice_count(lo: Any, hi: Any, spacing: float) -> float:
    """How many points ``lattice_points(lo, hi, spacing)`` generates (a float: no overflow)."""
    n = 1.0
    for a, b in zip(lo, hi):
        span = float(b) - float(a)
        if not span >= 0.0:
            return 0.0
        # np.arange(lo, hi + 1e-12, spacing) has ceil((span + 1e-12) / spacing) points
        q = (span + 1e-12) / spacing if spacing > 0 else math.inf
        if not q < 1e18:  # also inf and nan (a subnormal spacing): more than any budget
            return math.inf
        n *= math.ceil(q)
    return n


def lattice_key(scene: Scene, fill: ParticleFill, k: int, span: float) -> tuple[str, str, Any]:
    """(entity, key, value) a fill's lattice count grows with the most, next to a lab-scale
    fill (a 0.1 m region of 1 mm spheres): its radius, or its region (``box_hi``, or the
    screw's ``length`` / ``tube_diameter``); ``span`` [m] the region's largest extent."""
    from .fill import max_radius

    rmax = max_radius(fill)
    if not (span / 0.1 >= 1e-3 / rmax):  # also a NaN ratio: name the radius
        return f"fill {k}", "radius", fill.radius
    if fill.region == "screw" and scene.screw is not None:
        d = scene.screw
        if d.length >= d.tube_diameter:
            return "screw", "length", d.length
        return "screw", "tube_diameter", d.tube_diameter
    return f"fill {k}", "box_hi", tuple(fill.box_hi)


def _fill_lattice(scene: Scene, fill: ParticleFill, k: int) -> tuple[float, str, str, Any]:
    """(lattice points, entity, key, value) of one (coarse-grained) fill."""
    from .fill import LATTICE_SPACING, max_radius

    rmax = max_radius(fill)
    spacing = LATTICE_SPACING * rmax
    if fill.region == "screw" and scene.screw is not None:
        d = scene.screw
        # the screw's fill region: its bounding box (ScrewGeometry.fill_region); a periodic
        # section is rounded to whole pitches, at most half a pitch longer
        length = d.length + (0.5 * d.helix_pitch if d.feed == "periodic" else 0.0)
        a = math.radians(d.inclination_deg)
        axis = (math.cos(a), 0.0, math.sin(a))
        ext = [0.5 * d.tube_diameter * math.sqrt(max(1.0 - x * x, 0.0)) for x in axis]
        span = [abs(x) * length + 2 * e for x, e in zip(axis, ext)]
        n = lattice_count([0.0] * 3, span, spacing)
        return (n, *lattice_key(scene, fill, k, max(span)))
    lo = [x + rmax * 1.05 for x in fill.box_lo]
    hi = [x - rmax * 1.05 for x in fill.box_hi]
    span = max(b - a for a, b in zip(fill.box_lo, fill.box_hi))
    return (lattice_count(lo, hi, spacing), *lattice_key(scene, fill, k, span))


def screw_fibre_count(scene: Scene) -> tuple[float, float, str, Any]:
    """(fibres, nodes, key, value) of the screw's fibre blade, counted as
    ScrewGeometry.root_angles places them; the key the count grows with the most."""
    from .scene import ScrewDesign

    d = scene.screw
    if d is None or d.blade != "fibre":
        return 0.0, 0.0, "", None
    pitch = d.helix_pitch
    length = pitch * max(1, round(d.length / pitch)) if d.feed == "periodic" else d.length
    spacing = d.fibre_diameter + d.fibre_gap
    per_turn_len = math.hypot(2.0 * math.pi * 0.5 * d.shaft_diameter, pitch)
    per_turn = max(1.0, math.floor(per_turn_len / spacing))
    # per start, as root_angles counts them: a periodic screw leaves out the root at the
    # seam (it is the first root of the next period), an open or closed one keeps both ends
    along = per_turn * length / pitch
    if math.isfinite(along) and along < 1e18:
        along = math.floor(along + 1e-9) if d.feed == "periodic" else math.floor(along) + 1.0
    count = d.starts * along
    nodes = count * (d.fibre_segments + 1)
    base = ScrewDesign()
    ratios = {
        "length": (d.length / base.length, d.length),
        "fibre_gap": (
            (base.fibre_diameter + base.fibre_gap) / spacing,
            d.fibre_gap,
        ),
        "fibre_diameter": ((base.fibre_diameter + base.fibre_gap) / spacing, d.fibre_diameter),
        "fibre_segments": (d.fibre_segments / base.fibre_segments, d.fibre_segments),
        "starts": (float(d.starts), d.starts),
        "spiral_angle_deg": (base.helix_pitch / pitch, d.spiral_angle_deg),
    }
    if d.pitch is not None:
        ratios["pitch"] = ratios.pop("spiral_angle_deg")
        ratios["pitch"] = (base.helix_pitch / pitch, d.pitch)
    key = max(ratios, key=lambda k: ratios[k][0])
    return count, nodes, key, ratios[key][1]


def estimate(
    scene: Scene, duration: float | None = None, dt: float | None = None, probes: bool = True
) -> Estimate:
    """Counts and bytes the scene asks for (see the module docstring); nothing allocated.
    ``duration`` and ``dt`` [s] size the probe series (default: the scene's duration and
    ``time_step.dt`` when set; without a dt the frame count uses ``output.every_time``;
    ``probes`` False leaves them out, until the step count is known)."""
    from .coarse import coarse_fill

    parts: list[Part] = []
    s = scene.settings
    # particles -------------------------------------------------------------------------
    counts: list[tuple[float, str, str, Any]] = []
    if len(scene.spheres):
        counts.append((float(len(scene.spheres)), "spheres", "points", len(scene.spheres)))
    lattice: list[tuple[float, str, str, Any]] = []
    for k, fill in enumerate(scene.fills):
        cf = coarse_fill(fill, s.coarse_graining, k)
        counts.append((float(cf.count), f"fill {k}", "count", fill.count))
        if cf.count > 0:
            lattice.append(_fill_lattice(scene, cf, k))
    d = scene.screw
    if d is not None and d.feed == "open":
        from .feed import PACKING, feed_fill, min_radius

        if d.feed_capacity:
            cap = float(d.feed_capacity)
        else:
            f = feed_fill(d, s.coarse_graining)
            rmin = min_radius(f)
            annulus = math.pi * 0.25 * (d.tube_diameter**2 - d.shaft_diameter**2) * d.length
            cap = math.ceil(PACKING * annulus / (4.0 / 3.0 * math.pi * rmin**3)) if rmin > 0 else 0
        counts.append((cap, "screw", "feed_capacity", d.feed_capacity))
    n = float(sum(c[0] for c in counts))
    if counts:
        top = max(counts, key=lambda c: c[0])
        parts.append(Part("particle state", n, n * PARTICLE_BYTES, *top[1:]))
        slots = n * s.contacts_per_particle
        # the contact list: its size is n x contacts_per_particle; name the key that is out
        # of scale (the default is 16), else the count
        if s.contacts_per_particle > 64:
            who = ("settings", "contacts_per_particle", s.contacts_per_particle)
        else:
            who = top[1:]
        parts.append(Part("contact list", slots, slots * CONTACT_SLOT_BYTES, *who))
    for pts, ent, key, value in lattice:
        parts.append(Part("fill lattice", pts, pts * LATTICE_POINT_BYTES, ent, key, value))
    # fibres ------------------------------------------------------------------------------
    fibres = float(len(scene.fibres))
    nodes = float(sum(f.segments + 1 for f in scene.fibres))
    if scene.fibres:
        k = max(range(len(scene.fibres)), key=lambda i: scene.fibres[i].segments)
        parts.append(
            Part(
                "fibres",
                fibres,
                fibres * FIBRE_BYTES + nodes * FIBRE_NODE_BYTES,
                f"fibre {k}",
                "segments",
                scene.fibres[k].segments,
            )
        )
    sc, sn, skey, sval = screw_fibre_count(scene)
    if sc:
        parts.append(
            Part("screw fibres", sc, sc * FIBRE_BYTES + sn * FIBRE_NODE_BYTES, "screw", skey, sval)
        )
    fibres += sc
    nodes += sn
    if fibres and n:
        parts.append(Part("particle-fibre lists", n, n * COUPLING_PARTICLE_BYTES, *max(counts)[1:]))
    # grids, probes ---------------------------------------------------------------------------
    parts.append(Part("hash grids", 1, GRID_BYTES, "run", "hash grids", GRID_BYTES, fixed=True))
    o = scene.output
    parts.append(
        Part(
            "speed histogram",
            o.speed_bins,
            64.0 * o.speed_bins,
            "output",
            "speed_bins",
            o.speed_bins,
        )
    )
    duration = scene.duration if duration is None else duration
    dt = scene.time_step.dt if dt is None else dt
    if o.every_steps and dt:
        frames = duration / dt / o.every_steps
        who = ("output", "every_steps", o.every_steps)
    else:
        frames = duration / o.every_time
        who = ("output", "every_time", o.every_time)
    if frames * FRAME_BYTES > 2**30:  # the series grow with the duration: name it when huge
        who = ("run", "duration", duration) if duration > 1e3 else who
    if probes:
        parts.append(Part("probe series", frames, frames * FRAME_BYTES, *who))
    return Estimate(parts, n, fibres, nodes)


def budget_bytes(device: str = "cpu") -> tuple[float | None, str]:
    """(the bytes a scene may ask for, where the figure comes from) on ``device`` before Warp
    is up: ``--max-memory`` and, on the CPU, ``MEMORY_FRACTION`` of the free host memory."""
    limits: list[tuple[float, str]] = []
    cap = memory_budget()
    if cap is not None:
        limits.append((float(cap), f"--max-memory {_fmt_bytes(cap)}"))
    if not str(device).startswith("cuda"):
        free = host_free_bytes()
        if free is not None:
            limits.append(
                (
                    MEMORY_FRACTION * free,
                    f"{MEMORY_FRACTION:.0%} of the free memory of cpu ({_fmt_bytes(free)})",
                )
            )
    if not limits:
        return None, ""
    return min(limits, key=lambda x: x[0])


def _refuse_memory(est: Estimate, limit: float, where: str) -> None:
    top = est.largest()
    total = est.total
    share = top.nbytes / total if 0 < total < math.inf else 1.0
    raise SceneError(
        top.entity,
        top.key,
        top.value,
        f"a scene within the memory budget: this one asks for {_fmt_bytes(total)} "
        f"({share:.0%} of it the {top.what}, {top.count:.3g} items), above the budget of "
        f"{_fmt_bytes(limit)} ({where})",
    )


def check_memory(scene: Scene, device: str = "cpu", **kw: Any) -> Estimate:
    """Refuse ``scene`` when its estimate exceeds :func:`budget_bytes` (a SceneError naming
    the total, the largest part and its key); returns the estimate."""
    est = estimate(scene, **kw)
    limit, where = budget_bytes(device)
    if limit is not None and est.total > limit:
        _refuse_memory(est, limit, where)
    return est


def check_device_memory(scene: Scene, device: str, free: float | None) -> None:
    """Once Warp is up: the estimate against ``MEMORY_FRACTION`` of the device's ``free``
    bytes (CUDA), as well as the pre-Warp budget."""
    est = check_memory(scene, device)
    if free is not None and est.total > MEMORY_FRACTION * free:
        _refuse_memory(
            est,
            MEMORY_FRACTION * free,
            f"{MEMORY_FRACTION:.0%} of the free memory of {device} ({_fmt_bytes(free)})",
        )


def check_lattice(entity: str, key: str, value: Any, points: float) -> None:
    """Before a fill's lattice is generated: its points against the budget."""
    limit, where = budget_bytes("cpu")
    need = points * LATTICE_POINT_BYTES
    if limit is not None and need > limit:
        raise SceneError(
            entity,
            key,
            value,
            f"a fill region within the memory budget: its lattice has {points:.3g} candidate "
            f"points ({_fmt_bytes(need)}), above the budget of {_fmt_bytes(limit)} ({where})",
        )


# --------------------------------------------------------------------------------------------
def step_seconds(device: str, particles: float, fibre_nodes: float) -> float:
    """Assumed wall time of one step [s] (``STEP_COST``, or ``WARPSCREW_STEP_SECONDS``)."""
    env = os.environ.get("WARPSCREW_STEP_SECONDS", "").strip()
    if env:
        try:
            v = float(env)
            if math.isfinite(v) and v > 0:
                return v
        except ValueError:
            pass
    kind = "cuda" if str(device).startswith("cuda") else "cpu"
    floor, per_particle, per_node = STEP_COST[kind]
    return floor + per_particle * particles + per_node * 4.0 * fibre_nodes


def check_time_step(dt: float, why: str = "time_step.dt") -> None:
    """Refuse a time step below ``DT_MIN`` (``why``: what chose it)."""
    if not (math.isfinite(dt) and dt >= DT_MIN):
        raise SceneError(
            "time_step",
            "dt",
            dt,
            f"a time step >= {DT_MIN:g} s (set by {why}; no DEM scene needs less: check the "
            "particle radii, the Young's moduli and time_step.dt)",
        )


def plan_steps(
    dt: float, duration: float, device: str, particles: float, fibre_nodes: float
) -> tuple[float, float]:
    """(steps, estimated wall seconds) of a run of ``duration`` at ``dt``."""
    steps = duration / dt
    return steps, steps * step_seconds(device, particles, fibre_nodes)


def check_steps(
    steps: float,
    wall: float,
    dt: float,
    duration: float,
    *,
    why: str = "time_step.dt",
    key: tuple[str, str] = ("run", "duration"),
    long_ok: bool | None = None,
) -> None:
    """Refuse a run above ``MAX_STEPS`` or ``MAX_WALL_S`` without --allow-long, and above the
    hard limits always (``why``: what set dt)."""
    long_ok = allow_long() if long_ok is None else long_ok
    what = (
        f"{steps:.4g} steps of dt = {dt:.4g} s (set by {why}), about {_fmt_seconds(wall)} of "
        "wall time at the assumed rate"
    )
    if steps > HARD_MAX_STEPS or wall > HARD_MAX_WALL_S:
        raise SceneError(
            key[0],
            key[1],
            duration,
            f"a run of at most {HARD_MAX_STEPS:g} steps and {_fmt_seconds(HARD_MAX_WALL_S)} "
            f"(this one: {what})",
        )
    if (steps > MAX_STEPS or wall > MAX_WALL_S) and not long_ok:
        raise SceneError(
            key[0],
            key[1],
            duration,
            f"a run of at most {MAX_STEPS:g} steps and {_fmt_seconds(MAX_WALL_S)} (this one: "
            f"{what}); pass --allow-long to run it",
        )


def check_run(scene: Scene, device: str, dt: float, duration: float) -> None:
    """``Simulation.run``'s check before stepping: the step count and estimated wall time
    (:func:`check_steps`) and the memory of the run's probe series (the rest of the scene is
    allocated by now)."""
    est = estimate(scene, duration=duration, dt=dt)
    probes = [p for p in est.parts if p.what == "probe series"]
    limit, where = budget_bytes(device)
    if limit is not None and probes and probes[0].nbytes > limit:
        _refuse_memory(Estimate(probes, est.particles, est.fibres, est.fibre_nodes), limit, where)
    steps, wall = plan_steps(dt, duration, device, est.particles, est.fibre_nodes)
    check_steps(steps, wall, dt, duration)


def describe_plan(
    steps: float, wall: float, dt: float, duration: float, est: Estimate, device: str
) -> str:
    """One line: what the run will do and cost."""
    fib = f", {est.fibres:.0f} fibres ({est.fibre_nodes:.0f} nodes)" if est.fibres else ""
    return (
        f"plan: {est.particles:.0f} particles{fib} on {device}; {steps:.0f} steps of "
        f"{dt:.4g} s for {duration:.4g} s; about {_fmt_seconds(wall)} wall (assumed rate); "
        f"memory about {_fmt_bytes(est.total)}"
    )
