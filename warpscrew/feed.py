"""Open conveyor feed (``screw.feed = "open"``): an inlet inserts particles near s = 0, an
outlet removes those past s = L, and every kilogram is counted.

Scene keys (fields of :class:`~warpscrew.scene.ScrewDesign`, SI; they must keep their defaults
unless ``feed = "open"``):

* ``feed_rate`` [kg/s] >= 0: the requested inlet mass flow. An event at time t_k inserts
  particles, in order, while the cumulative inserted mass M_in plus the next particle's mass
  stays <= feed_rate * t_k, so after every event ``feed_rate t_k - m_max < M_in <= feed_rate
  t_k`` (one particle of quantisation) while the inlet zone has room; a shortfall (a choked
  inlet) is caught up at later events.
* ``feed_fill_level`` [-] in [0, 1): when > 0, an event also stops inserting once the particle
  volume in the inlet zone reaches this fraction of the zone's annulus volume (with
  ``feed_rate = 0`` this is flood feeding). At least one of the two must be > 0.
* ``feed_capacity``: the preallocated particle capacity; initial + inserted - removed may never
  exceed it (an insertion that would is a :class:`~warpscrew.CapacityError`, particles are never
  dropped silently). 0: automatic, the initial count plus 0.64 of the annulus volume divided by
  the smallest inserted particle volume.
* ``feed_interval`` [s] > 0: simulated time between events (round(feed_interval / dt) steps,
  at least one).
* ``feed_inlet_length`` [m] in (0, L]: the inlet zone is s in [0, feed_inlet_length]
  (``None``: one pitch, at most L).
* ``feed_material``, ``feed_radius`` [m], ``feed_radius_distribution`` (``"mono"``,
  ``"uniform"``, ``"normal"``), ``feed_radius_spread`` [m], ``feed_seed``: the inserted
  particles, drawn as a :class:`~warpscrew.scene.ParticleFill` with those values draws them
  (:func:`warpscrew.fill.draw_radii`: uniform r +- spread; normal sigma = spread truncated at
  +-2 sigma). ``settings.coarse_graining`` f scales radius and spread by f (the budget is in kg,
  so the mass rate is kept with f^3 fewer particles).

Walls: the inlet plate at s = 0 stays, the outlet plate is left out (the tube end at s = L is
open). At every event each particle whose centre is past the tube end (s > L) is removed.

Engine design:

* Capacity and active count: every per-particle array (model radius, mass, inertia, material;
  state position, velocity, spin, force, torque, rolling, contact count, position at the last
  build, wall springs, shaft-torque sums; the particle-fibre slot buffers) is allocated once for
  ``feed_capacity`` particles, and the attributes the engine reads are views of the first N
  rows. ``model.particle_count`` is the active count N, so every launch dimension is N and the
  step loop is unchanged.
* Events are host-side, after every round(feed_interval / dt)-th step (before the probes
  sample). Removal is a stable compaction (survivors keep their order), insertion appends; the
  per-particle arrays are gathered through that permutation with numpy (one transfer of the
  particle state every few ms of simulated time, not every step).
* Contact history survives an event: the neighbour list is remapped through the permutation
  (each row moves with its particle, neighbour indices are renamed, contacts with removed
  particles are dropped), then a rebuild is forced, which carries each surviving tangential
  spring by neighbour identity as every rebuild does. Wall springs and particle-fibre slots move
  with their particle. No contact restarts its spring because of an event.
* Forces: the stored contact forces move with their particles; a new particle starts with zero
  contact force, which is exact because it is inserted clear of every particle, wall and fibre.
  Survivors keep, for the first half kick after an event, the force a removed neighbour exerted
  at the end of the step (half a step of a contact past the tube end that is leaving anyway).
* The shaft torque a removed particle summed since the last probe frame is added to a survivor's
  row (or carried to the next event), so the drive-torque probe still sees it.
* Insertion positions: the jittered simple-cubic lattice of :mod:`warpscrew.fill` (spacing
  2.1 r_max, jitter 0.04 r_max, lowest first against gravity) in the inlet zone. A point is
  accepted when :meth:`ScrewGeometry.fill_accept` accepts it in the blade's frame at time t
  (rotated by -angle(t) about the axis: inside the annulus by 1.05 r_max, clear of the end and of
  the rigid helicoid or the initial fibre arcs), when it is clear of the current fibre segments
  (fibres bend) by r_max + r_fibre + 0.05 r_max, and of every current particle j by
  r_max + r_j + 0.05 r_max. Inserted particles start at rest.
* Bookkeeping: inserted and removed mass are float64 sums of the exact float64 masses
  rho 4/3 pi r^3 of the particles moved; the system mass is the float64 sum of the active masses.
  Series added to ``sim.results``: ``feed_inserted_mass``, ``feed_removed_mass``,
  ``feed_system_mass`` [kg]; ``feed_inserted_count``, ``feed_removed_count``,
  ``particle_count`` [-]; ``inlet_mass_flow``, ``outlet_mass_flow`` [kg/s] (mass inserted /
  removed since the previous frame divided by the frame interval).
* Checkpoints carry the active count, the particles' model arrays, both random generators, the
  pending radius and the counters (:meth:`OpenFeed.save_state` / :meth:`OpenFeed.load_state`),
  so a resumed CPU run continues bitwise.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import CapacityError, CheckpointError, SceneError
from .fill import JITTER, LATTICE_SPACING, draw_radii, lattice_points, max_radius
from .scene import (
    ParticleFill,
    Scene,
    _choice,
    _in_range,
    _int_at_least,
    _non_negative,
    _positive,
)

if TYPE_CHECKING:
    from .model import Model, ParticleInit
    from .simulation import Simulation


def _state() -> Any:
    """warpscrew.state, imported when a feed runs: it imports Warp, and scene validation
    (validate_feed) must not, so that a refused scene costs no Warp start-up."""
    from . import state

    return state


#: solid fraction used for the automatic capacity (random close packing)
PACKING = 0.64
#: gap kept at insertion, as a fraction of the largest inserted radius (fill_accept's 1.05)
MARGIN = 0.05
#: state arrays that are not per particle (the neighbour list is remapped separately)
_NOT_PER_PARTICLE = {
    "neighbour_index",
    "neighbour_count",
    "neighbour_spring",
    "time",
    "guard",
    "overflow",
    "rebuild_flag",
}


def _feed_defaults() -> dict[str, Any]:
    from .scene import ScrewDesign

    return {
        f.name: f.default for f in dataclasses.fields(ScrewDesign) if f.name.startswith("feed_")
    }


def feed_fill(design: Any, coarse_graining: float = 1.0) -> ParticleFill:
    """The :class:`ParticleFill` whose distribution the inlet draws from (count unused).

    With ``settings.coarse_graining`` f > 1 radius and spread are scaled by f, as
    :mod:`warpscrew.coarse` scales fills; the inlet's budget is in kg, so the mass rate is kept
    (f^3 fewer particles)."""
    f = float(coarse_graining)
    return ParticleFill(
        count=0,
        radius=float(design.feed_radius) * f,
        material=str(design.feed_material),
        radius_distribution=design.feed_radius_distribution,
        radius_spread=float(design.feed_radius_spread) * f,
        seed=int(design.feed_seed),
    )


def min_radius(fill: ParticleFill) -> float:
    if fill.radius_distribution == "mono":
        return fill.radius
    if fill.radius_distribution == "uniform":
        return fill.radius - fill.radius_spread
    return fill.radius - 2 * fill.radius_spread


def inlet_length(design: Any, length: float, pitch: float) -> float:
    """The inlet zone's length [m]: ``feed_inlet_length`` or one pitch, at most L."""
    if design.feed_inlet_length is not None:
        return float(design.feed_inlet_length)
    return min(pitch, length)


def validate_feed(scene: Scene) -> None:
    """Check the ``feed_*`` keys of ``scene.screw`` (called by :meth:`Scene.validate`)."""
    d = scene.screw
    ent = "screw"
    if d.feed != "open":
        for name, default in _feed_defaults().items():
            value = getattr(d, name)
            if value != default:
                raise SceneError(
                    ent, name, value, f"the default {default!r} unless screw.feed = 'open'"
                )
        return
    rate = _non_negative(ent, "feed_rate", d.feed_rate)
    level = _in_range(
        ent, "feed_fill_level", d.feed_fill_level, 0.0, 1.0, lo_open=False, hi_open=True
    )
    if rate == 0.0 and level == 0.0:
        raise SceneError(
            ent,
            "feed_rate",
            d.feed_rate,
            "a number > 0 [kg/s] (or feed_fill_level > 0) for feed = 'open'",
        )
    _int_at_least(ent, "feed_capacity", d.feed_capacity, 0)
    _positive(ent, "feed_interval", d.feed_interval)
    names = [m.name for m in scene.materials]
    if d.feed_material not in names:
        raise SceneError(
            ent, "feed_material", d.feed_material, "a defined material (" + ", ".join(names) + ")"
        )
    r = _positive(ent, "feed_radius", d.feed_radius)
    dist = _choice(
        ent, "feed_radius_distribution", d.feed_radius_distribution, ("mono", "uniform", "normal")
    )
    spread = _non_negative(ent, "feed_radius_spread", d.feed_radius_spread)
    if dist != "mono" and spread * 2.0 >= r:
        raise SceneError(
            ent, "feed_radius_spread", spread, f"less than feed_radius/2 ({r / 2:g} m)"
        )
    _int_at_least(ent, "feed_seed", d.feed_seed, 0)
    scene.settings.validate()  # coarse_graining scales the feed's radii
    rmax = max_radius(feed_fill(d, scene.settings.coarse_graining))
    clearance = 0.5 * (d.tube_diameter - d.shaft_diameter)
    if 2.0 * (1.0 + MARGIN) * rmax >= clearance:
        raise SceneError(
            ent,
            "feed_radius",
            r,
            f"a largest radius ({rmax:g} m) below {clearance / (2 + 2 * MARGIN):g} m "
            f"so a particle fits the annulus clearance {clearance:g} m",
        )
    if d.feed_inlet_length is not None:
        _in_range(
            ent,
            "feed_inlet_length",
            d.feed_inlet_length,
            0.0,
            d.length,
            lo_open=True,
            hi_open=False,
        )
    zone = inlet_length(d, d.length, d.helix_pitch)
    if zone <= 2.0 * (1.0 + MARGIN) * rmax:
        raise SceneError(
            ent,
            "feed_inlet_length",
            zone,
            f"more than {2 * (1 + MARGIN) * rmax:g} m (one particle of the feed)",
        )


# --------------------------------------------------------------------------------------------
# the static part (built with the Model)
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class FeedSpec:
    """What the open feed fixes at model build: distribution, zone, capacity."""

    design: Any
    fill: ParticleFill
    material_index: int
    density: float
    r_min: float
    r_max: float
    length: float  # the screw section L [m]
    inlet_length: float  # [m]
    capacity: int

    @classmethod
    def for_model(cls, model: Model, scene: Scene, screw_geometry: Any) -> FeedSpec | None:
        """None unless ``scene.screw.feed == "open"``; otherwise also widens the model's
        particle materials and radius range to the feed's and drops the outlet plate."""
        if scene.screw is None or scene.screw.feed != "open" or screw_geometry is None:
            return None
        d = scene.screw
        fill = feed_fill(d, scene.settings.coarse_graining)
        mat = scene.material(fill.material)
        r_min, r_max = min_radius(fill), max_radius(fill)
        n0 = model.particle_count
        model.particle_materials.add(fill.material)  # the pair table is built from this set
        model.particle_radius_max = max(model.particle_radius_max, r_max)
        model.particle_radius_min = min(model.particle_radius_min, r_min) if n0 else r_min
        screw_geometry.planes = [p for p in screw_geometry.planes if p.name != "screw_outlet_plate"]
        L = screw_geometry.length
        annulus = math.pi * (screw_geometry.tube_radius**2 - screw_geometry.shaft_radius**2) * L
        capacity = int(d.feed_capacity)
        if capacity == 0:
            capacity = n0 + int(math.ceil(PACKING * annulus / (4.0 / 3.0 * math.pi * r_min**3)))
        elif capacity < n0:
            raise SceneError(
                "screw",
                "feed_capacity",
                capacity,
                f"at least the {n0} initial particles (or 0: automatic)",
            )
        return cls(
            d,
            fill,
            scene.material_index(fill.material),
            mat.density,
            r_min,
            r_max,
            L,
            inlet_length(d, L, screw_geometry.pitch),
            capacity,
        )

    def time_step_init(self, init: ParticleInit) -> ParticleInit:
        """``init`` plus the smallest and the largest inserted particle at the two ends of the
        screw, for the time-step policy (the feed's particles arrive after dt is chosen)."""
        o = np.asarray(self.design.origin, dtype=np.float64)
        a = np.asarray(self.design.axis, dtype=np.float64)
        pos = np.stack([o, o + a * self.length])
        return dataclasses.replace(
            init,
            position=np.concatenate([init.position, pos]),
            velocity=np.concatenate([init.velocity, np.zeros((2, 3))]),
            angular_velocity=np.concatenate([init.angular_velocity, np.zeros((2, 3))]),
            radius=np.concatenate([init.radius, [self.r_min, self.r_max]]),
            material=np.concatenate([init.material, [self.material_index] * 2]).astype(np.int32),
        )


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotate the rows of ``v`` by ``angle`` [rad] about the unit ``axis``."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis) * (1.0 - c)


_OFFSETS = np.array(
    [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)], dtype=np.int64
)


def _cell_hash(c: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        return (c[:, 0] * 73856093) ^ (c[:, 1] * 19349663) ^ (c[:, 2] * 83492791)


class SphereIndex:
    """A cell list of spheres (x (N, 3), r (N,)) for clearance queries; built once, queried
    many times. Cell edge ``point_radius + r_max + gap`` (hash collisions only add
    candidates; distances are checked)."""

    def __init__(self, x: np.ndarray, r: np.ndarray, point_radius: float, gap: float) -> None:
        self.x, self.r, self.point_radius, self.gap = x, r, float(point_radius), float(gap)
        self.cell = self.point_radius + (float(r.max()) if len(r) else 0.0) + self.gap
        self.base = x.min(axis=0) if len(x) else np.zeros(3)
        key = _cell_hash(np.floor((x - self.base) / self.cell).astype(np.int64))
        self.order = np.argsort(key, kind="stable")
        self.sorted_key = key[self.order]

    def clear(self, points: np.ndarray) -> np.ndarray:
        """True where a sphere of ``point_radius`` at ``points`` (M, 3) clears every sphere by
        ``gap``: |p - x_j| >= point_radius + r_j + gap."""
        ok = np.ones(len(points), dtype=bool)
        if len(self.x) == 0 or len(points) == 0:
            return ok
        cp = np.floor((points - self.base) / self.cell).astype(np.int64)
        # all 27 neighbour cells of every point in one vectorised pass
        nk = _cell_hash((cp[:, None, :] + _OFFSETS[None]).reshape(-1, 3))
        start = np.searchsorted(self.sorted_key, nk, side="left")
        count = np.searchsorted(self.sorted_key, nk, side="right") - start
        total = int(count.sum())
        if total == 0:
            return ok
        i = np.repeat(np.arange(len(nk)) // len(_OFFSETS), count)
        offs = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        j = self.order[np.repeat(start, count) + offs]
        d = np.linalg.norm(points[i] - self.x[j], axis=1)
        ok[i[d < self.point_radius + self.r[j] + self.gap]] = False
        return ok


def clear_of_spheres(
    points: np.ndarray, point_radius: float, x: np.ndarray, r: np.ndarray, gap: float
) -> np.ndarray:
    """True where a sphere of ``point_radius`` at ``points`` (M, 3) is farther than ``gap``
    from every sphere (x (N, 3), r (N,)): |p - x_j| >= point_radius + r_j + gap."""
    return SphereIndex(x, r, point_radius, gap).clear(points)


def clear_of_segments(
    points: np.ndarray, a: np.ndarray, b: np.ndarray, clearance: float
) -> np.ndarray:
    """True where a point is farther than ``clearance`` from every segment [a_k, b_k]."""
    ok = np.ones(len(points), dtype=bool)
    if len(a) == 0 or len(points) == 0:
        return ok
    ab = b - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30)
    # points x segments at most 2^20 at once (~10 float64 temporaries each): O(chunk) memory
    step = max(1, min(1024, (1 << 20) // len(a)))
    for start in range(0, len(points), step):
        p = points[start : start + step][:, None, :]
        t = np.clip(np.einsum("pij,ij->pi", p - a[None], ab) / ab2[None], 0.0, 1.0)
        dist = np.linalg.norm(p - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
        ok[start : start + step] = dist > clearance
    return ok


# --------------------------------------------------------------------------------------------
# the run-time part (attached to the Simulation)
# --------------------------------------------------------------------------------------------


def attach_feed(sim: Simulation) -> OpenFeed | None:
    """The :class:`OpenFeed` of ``sim`` (None unless its model has a :class:`FeedSpec`)."""
    spec = getattr(sim.model, "feed", None)
    return OpenFeed(sim) if spec is not None else None


def _set(owner: Any, key: Any, value: Any) -> None:
    if isinstance(owner, list):
        owner[key] = value
    else:
        setattr(owner, key, value)


class OpenFeed:
    """Inlet and outlet events of an open-feed screw (see the module docstring)."""

    def __init__(self, sim: Simulation) -> None:
        import warp as wp

        self.sim = sim
        spec: FeedSpec = sim.model.feed
        self.spec = spec
        d = spec.design
        sim._check_memory(spec.capacity)
        self.event_steps = max(1, int(round(d.feed_interval / sim.dt)))
        self.rng_radius = np.random.default_rng([int(d.feed_seed), 0])
        self.rng_jitter = np.random.default_rng([int(d.feed_seed), 1])
        self.pending: float | None = None
        self.initial_mass = float(np.sum(sim.model.particle_mass_host))
        self.inserted_mass = 0.0
        self.removed_mass = 0.0
        self.inserted_count = 0
        self.removed_count = 0
        self.events = 0
        self.torque_carry: np.ndarray | None = None
        self._frame = {"time": 0.0, "inserted": 0.0, "removed": 0.0}
        geo = sim.screw
        self.origin = np.asarray(geo.origin, dtype=np.float64)
        self.axis = np.asarray(geo.axis, dtype=np.float64)
        self.zone_volume = math.pi * (geo.tube_radius**2 - geo.shaft_radius**2) * spec.inlet_length
        self.candidates = self._lattice()
        if not len(self.candidates):
            raise SceneError(
                "screw",
                "feed_inlet_length",
                spec.inlet_length,
                f"an inlet zone that holds a particle of radius {spec.r_max:g} m",
            )
        known = {k for k, _o, _key, _s, _f in self._slots()} | _NOT_PER_PARTICLE
        unknown = sorted(set(sim.state.arrays()) - known)
        if unknown:  # a new per-particle state array must be carried through events too
            raise RuntimeError(
                f"warpscrew.feed: state arrays {unknown} are not handled by the "
                f"open feed's insertion/removal (add them to OpenFeed._slots)"
            )
        n = sim.model.particle_count
        self.buffers: dict[str, Any] = {}
        for name, owner, key, stride, fill in self._slots():
            cur = _state().row_array(owner, key)
            host = cur.numpy()[: n * stride]
            if fill:
                buf = wp.full(spec.capacity * stride, fill, dtype=cur.dtype, device=sim.device)
            else:
                buf = wp.zeros(spec.capacity * stride, dtype=cur.dtype, device=sim.device)
            view = buf[: n * stride]
            if n:
                view.assign(np.ascontiguousarray(host))
            self.buffers[name] = buf
            _set(owner, key, view)
        cp = sim.fibres
        if cp is not None and cp._kernel is None:  # built empty: give it the contact kernel
            from .kernels.fibre_coupling import make_particle_fibre_kernel

            s = sim.scene.settings
            cp._kernel = make_particle_fibre_kernel(
                s.tangential_model, s.rolling_model != "none", False, precision=s.precision
            )

    # ------------------------------------------------------------------------------------
    def _slots(self) -> list[tuple[str, Any, Any, int, int]]:
        """(name, owner, attribute or list index, rows per particle, fill value) of every
        per-particle array (warpscrew/state.py particle_rows)."""
        return _state().particle_rows(self.sim)

    def _lattice(self) -> np.ndarray:
        """Lattice points (world) of the inlet zone with room for a particle (before jitter)."""
        spec, geo = self.spec, self.sim.screw
        rmax = spec.r_max
        o, a = self.origin, self.axis
        ends = np.stack([o, o + a * spec.inlet_length])
        ext = geo.tube_radius * np.sqrt(np.clip(1.0 - a**2, 0.0, 1.0))
        g = np.asarray(self.sim.scene.gravity, dtype=float)
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        pts = lattice_points(
            ends.min(axis=0) - ext, ends.max(axis=0) + ext, LATTICE_SPACING * rmax, up
        )
        if not len(pts):
            return pts
        rel = pts - o
        s = rel @ a
        rho = np.linalg.norm(rel - np.outer(s, a), axis=1)
        m = (1.0 + MARGIN) * rmax
        tol = 2.0 * JITTER * rmax  # a jittered point may come back inside
        keep = (rho > geo.shaft_radius + m - tol) & (rho < geo.tube_radius - m + tol)
        keep &= (s > m - tol) & (s < spec.inlet_length - m + tol)
        return pts[keep]

    def _draw(self) -> float:
        return float(draw_radii(dataclasses.replace(self.spec.fill, count=1), self.rng_radius)[0])

    def _mass(self, r: float) -> float:
        """rho 4/3 pi r^3 [kg], in Model's order of operations."""
        return self.spec.density * (4.0 / 3.0) * math.pi * r**3

    # ------------------------------------------------------------------------------------
    def after_step(self) -> None:
        """Run an event if this step ends an interval (called by Simulation.step)."""
        if self.sim.step_count % self.event_steps == 0:
            self.event()

    def event(self) -> None:
        """Remove the particles past the tube end, insert the inlet's, rebuild the contacts."""
        sim = self.sim
        md = sim.model
        n = md.particle_count
        self.events += 1
        x = sim.positions() if n else np.zeros((0, 3))
        s = (x - self.origin) @ self.axis
        remove = s > self.spec.length
        keep = np.flatnonzero(~remove)
        new_x, new_r, new_m = self._insert(x[keep], md.init.radius[keep], s[keep])
        if not remove.any() and not len(new_r):
            return
        if len(keep) + len(new_r) > self.spec.capacity:
            raise CapacityError(
                f"open feed at t = {sim.time:.6g} s: {len(keep)} particles + {len(new_r)} "
                f"inserted exceed screw.feed_capacity = {self.spec.capacity}; the screw holds "
                f"more than it was given room for: raise screw.feed_capacity (0: automatic) or "
                f"lower screw.feed_rate"
            )
        ledger = getattr(sim, "energy", None)  # settings.energy_ledger: what the event moves
        out = ledger.kinetic_of(np.flatnonzero(remove)) if ledger is not None else 0.0
        self._apply(keep, np.flatnonzero(remove), new_x, new_r, new_m)
        if ledger is not None:
            n_now = md.particle_count
            ledger.feed_transfer(ledger.kinetic_of(np.arange(n_now - len(new_r), n_now)), out)

    def _insert(
        self, x: np.ndarray, r: np.ndarray, s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (k, 3), radii (k,) [m] and masses (k,) [kg] of the particles this event
        inserts (the masses are the ones the budget test added, bit for bit)."""
        sim, spec, d = self.sim, self.spec, self.spec.design
        rmax = spec.r_max
        # drawn at every event, used or not, so the stream does not depend on the state
        pts = self.candidates + self.rng_jitter.uniform(
            -JITTER * rmax, JITTER * rmax, self.candidates.shape
        )
        target = d.feed_rate * sim.time if d.feed_rate > 0 else math.inf
        vol_cap = math.inf
        if d.feed_fill_level > 0:
            in_zone = (s >= 0.0) & (s <= spec.inlet_length)
            vol_cap = d.feed_fill_level * self.zone_volume - float(
                np.sum(4.0 / 3.0 * math.pi * r[in_zone] ** 3)
            )
        empty = (np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        if target <= self.inserted_mass or vol_cap <= 0.0:
            return empty
        # at most this many particles fit the budgets: test the candidates in order, a chunk at a
        # time, until that many are accepted (a point's acceptance does not depend on the others,
        # so this is the full test's answer, at a fraction of its cost)
        v_min = 4.0 / 3.0 * math.pi * spec.r_min**3
        need = min(
            (target - self.inserted_mass) / self._mass(spec.r_min), vol_cap / v_min, len(pts)
        )
        need = int(min(math.ceil(need) + 1, len(pts)))
        near = self._obstacles(x, r, s)
        accepted, start, chunk = [], 0, max(64, 2 * need)
        while start < len(pts):
            part = pts[start : start + chunk]
            accepted.append(part[self._accept(part, near)])
            if sum(len(p) for p in accepted) >= need:
                break
            start, chunk = start + chunk, 2 * chunk
        pts = np.concatenate(accepted)
        mass, volume, radii, masses = self.inserted_mass, 0.0, [], []
        for _ in range(len(pts)):
            ri = self.pending if self.pending is not None else self._draw()
            mi = self._mass(ri)
            vi = 4.0 / 3.0 * math.pi * ri**3
            if mass + mi > target or volume + vi > vol_cap:
                self.pending = ri
                break
            self.pending = None
            radii.append(ri)
            masses.append(mi)
            mass += mi
            volume += vi
        if not radii:
            return empty
        return pts[: len(radii)], np.asarray(radii, dtype=np.float64), np.asarray(masses)

    def _obstacles(self, x: np.ndarray, r: np.ndarray, s: np.ndarray) -> dict[str, Any]:
        """What a candidate must clear this event: the fibre segments and the particles near
        the inlet zone (gathered once per event)."""
        sim, spec = self.sim, self.spec
        rmax = spec.r_max
        o, a = self.origin, self.axis
        out: dict[str, Any] = {"angle": sim.screw.angle_at(sim.time), "segments": None}
        if sim.fibres is not None:
            nodes = sim.fibre_nodes()
            na, nb = nodes[:, :-1].reshape(-1, 3), nodes[:, 1:].reshape(-1, 3)
            clearance = rmax + sim.fibres.fibre_radius + MARGIN * rmax
            near = np.minimum((na - o) @ a, (nb - o) @ a) < spec.inlet_length + clearance
            out["segments"] = (na[near], nb[near], clearance)
        near = s < spec.inlet_length + 2.0 * rmax + MARGIN * rmax
        out["spheres"] = SphereIndex(x[near], r[near], rmax, MARGIN * rmax)
        return out

    def _accept(self, pts: np.ndarray, near: dict[str, Any]) -> np.ndarray:
        geo, spec = self.sim.screw, self.spec
        rmax = spec.r_max
        o, a = self.origin, self.axis
        # the blade turned by angle(t): test the point turned back into the blade's t = 0 frame
        back = o + _rotate(pts - o, a, -near["angle"])
        ok = geo.fill_accept(back, rmax)
        ok &= (pts - o) @ a < spec.inlet_length - (1.0 + MARGIN) * rmax
        if near["segments"] is not None and ok.any():
            sel = np.flatnonzero(ok)
            ok[sel] = clear_of_segments(pts[sel], *near["segments"])
        if ok.any():
            sel = np.flatnonzero(ok)
            ok[sel] = near["spheres"].clear(pts[sel])
        return ok

    # ------------------------------------------------------------------------------------
    def _new_rows(
        self,
        name: str,
        k: int,
        stride: int,
        shape: tuple[int, ...],
        dtype: Any,
        new_x: np.ndarray,
        new_r: np.ndarray,
        new_m: np.ndarray,
    ) -> np.ndarray:
        if name == "model/particle_radius":
            return new_r.astype(np.float32).reshape(k, 1)
        if name == "model/particle_mass":
            return new_m.astype(np.float32).reshape(k, 1)
        if name == "model/particle_inertia":
            return (0.4 * new_m * new_r**2).astype(np.float32).reshape(k, 1)
        if name == "model/particle_material":
            return np.full((k, 1), self.spec.material_index, dtype=dtype)
        if name in ("particle_position", "position_at_build"):  # float32 or float64 (precision)
            return new_x.astype(dtype).reshape(k, 1, 3)
        if name.startswith("coupling/slot_segment"):
            return np.full((k, stride) + shape, -1, dtype=dtype)
        return np.zeros((k, stride) + shape, dtype=dtype)

    def _apply(
        self,
        keep: np.ndarray,
        removed: np.ndarray,
        new_x: np.ndarray,
        new_r: np.ndarray,
        new_m: np.ndarray,
    ) -> None:
        """Compact the survivors, append the new particles, remap the contacts, rebuild."""
        import warp as wp

        from .model import ParticleInit

        sim = self.sim
        md = sim.model
        n_old, n_keep, k = md.particle_count, len(keep), len(new_r)
        n_new = n_keep + k
        for m in md.particle_mass_host[removed]:
            self.removed_mass += float(m)
        for m in new_m:
            self.inserted_mass += float(m)
        self.removed_count += len(removed)
        self.inserted_count += k
        gathered: dict[str, np.ndarray] = {}
        for name, owner, key, stride, _fill in self._slots():
            host = _state().row_array(owner, key).numpy()[: n_old * stride]
            shape = host.shape[1:]
            rows = host.reshape((n_old, stride) + shape)
            new_rows = self._new_rows(name, k, stride, shape, host.dtype, new_x, new_r, new_m)
            rows_keep = rows[keep]
            if name == "shaft_torque":  # the removed particles' torque sums stay in the probe
                carry = rows[removed].sum(axis=0) if len(removed) else np.zeros(rows.shape[1:])
                if self.torque_carry is not None:
                    carry = carry + self.torque_carry
                self.torque_carry = None
                if n_keep:
                    rows_keep[0] += carry
                elif k:
                    new_rows[0] += carry
                else:
                    self.torque_carry = carry
            data = np.concatenate([rows_keep, new_rows]).reshape((n_new * stride,) + shape)
            gathered[name] = data
            view = self.buffers[name][: n_new * stride]
            if n_new:
                view.assign(np.ascontiguousarray(data))
            _set(owner, key, view)
        init = md.init
        md.init = ParticleInit(
            position=gathered["particle_position"].astype(np.float64).reshape(-1, 3),
            velocity=gathered["particle_velocity"].astype(np.float64).reshape(-1, 3),
            angular_velocity=gathered["particle_angular_velocity"]
            .astype(np.float64)
            .reshape(-1, 3),
            radius=np.concatenate([init.radius[keep], new_r]),
            material=np.concatenate(
                [init.material[keep], np.full(k, self.spec.material_index, np.int32)]
            ).astype(np.int32),
        )
        md.particle_mass_host = np.concatenate([md.particle_mass_host[keep], new_m])
        md.particle_count = n_new
        self._host_derived()
        pr = sim.probes
        if pr._prev_axial is not None:
            s_new = (new_x - self.origin) @ self.axis
            pr._prev_axial = np.concatenate([np.asarray(pr._prev_axial)[keep], s_new])
        self._remap_neighbours(keep, n_old, n_new, wp)
        if n_new:
            sim._rebuild_neighbours()

    def _remap_neighbours(self, keep: np.ndarray, n_old: int, n_new: int, wp: Any) -> None:
        """Move each particle's contact-list row with it and rename its neighbours; contacts
        with removed particles are dropped. The forced rebuild then carries the springs."""
        st, dev = self.sim.state, self.sim.device
        cap = st.capacity
        new_of_old = np.full(max(n_old, 1), -1, dtype=np.int64)
        new_of_old[keep] = np.arange(len(keep))
        slot_major = self.sim.slot_major
        list_rows = _state().list_rows
        idx = list_rows(st.neighbour_index.numpy(), n_old, cap, slot_major)[keep].astype(np.int64)
        cnt = st.neighbour_count.numpy()[:n_old][keep]
        spr = list_rows(st.neighbour_spring.numpy(), n_old, cap, slot_major)[keep]
        valid = np.arange(cap)[None, :] < cnt[:, None]
        j = np.where(valid, idx // 3, 0)
        jn = new_of_old[np.clip(j, 0, max(n_old - 1, 0))]
        valid &= jn >= 0
        enc = np.where(valid, 3 * jn + idx % 3, 0)
        order = np.argsort(~valid, axis=1, kind="stable")  # survivors first, in their order
        enc = np.take_along_axis(enc, order, axis=1)
        spr = np.take_along_axis(spr, order[..., None], axis=1)
        valid = np.take_along_axis(valid, order, axis=1)
        spr = np.where(valid[..., None], spr, 0.0)
        k = n_new - len(keep)
        enc = np.concatenate([enc, np.zeros((k, cap), np.int64)]).astype(np.int32)
        spr = np.concatenate([spr, np.zeros((k, cap, 3))]).astype(np.float32)
        cnt = np.concatenate([valid.sum(axis=1), np.zeros(k, np.int64)]).astype(np.int32)
        size = max(n_new * cap, 1)
        st.neighbour_index = wp.array(
            _state().list_flat(enc, slot_major) if n_new else np.zeros(size, np.int32),
            dtype=int,
            device=dev,
        )
        st.neighbour_count = wp.array(
            cnt if n_new else np.zeros(1, np.int32), dtype=int, device=dev
        )
        st.neighbour_spring = wp.array(
            _state().list_flat(spr, slot_major) if n_new else np.zeros((1, 3), np.float32),
            dtype=wp.vec3,
            device=dev,
        )

    def _host_derived(self) -> None:
        """Host quantities other modules derive from the particle set."""
        md = self.sim.model
        self.sim.probes.particle_volume = float(np.sum(4.0 / 3.0 * math.pi * md.init.radius**3))

    # ------------------------------------------------------------------------------------
    def probe_values(self) -> dict[str, float]:
        """The feed's probe series at the current frame (see the module docstring)."""
        sim = self.sim
        t = sim.time
        span = t - self._frame["time"]
        values = {
            "feed_inserted_mass": self.inserted_mass,
            "feed_removed_mass": self.removed_mass,
            "feed_system_mass": float(np.sum(sim.model.particle_mass_host)),
            "feed_inserted_count": float(self.inserted_count),
            "feed_removed_count": float(self.removed_count),
            "particle_count": float(sim.model.particle_count),
            "inlet_mass_flow": (self.inserted_mass - self._frame["inserted"]) / span
            if span > 0
            else 0.0,
            "outlet_mass_flow": (self.removed_mass - self._frame["removed"]) / span
            if span > 0
            else 0.0,
        }
        self._frame = {"time": t, "inserted": self.inserted_mass, "removed": self.removed_mass}
        return values

    # ---- checkpoints ----------------------------------------------------------------------
    def save_state(self, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Add the feed's state to a checkpoint being written (warpscrew/checkpoint.py)."""
        md = self.sim.model
        header["feed"] = {
            "particle_count": int(md.particle_count),
            "capacity": int(self.spec.capacity),
            "event_steps": int(self.event_steps),
            "events": int(self.events),
            "pending": self.pending,
            "initial_mass": self.initial_mass,
            "inserted_mass": self.inserted_mass,
            "removed_mass": self.removed_mass,
            "inserted_count": int(self.inserted_count),
            "removed_count": int(self.removed_count),
            "frame": dict(self._frame),
            "rng_radius": self.rng_radius.bit_generator.state,
            "rng_jitter": self.rng_jitter.bit_generator.state,
            "torque_carry": None if self.torque_carry is None else self.torque_carry.tolist(),
        }
        for k in ("position", "velocity", "angular_velocity", "radius", "material"):
            arrays[f"feed/init_{k}"] = np.asarray(getattr(md.init, k))
        arrays["feed/mass"] = np.asarray(md.particle_mass_host)
        for k in ("particle_radius", "particle_mass", "particle_inertia", "particle_material"):
            arrays[f"feed/{k}"] = getattr(md, k).numpy()

    def load_state(self, header: dict[str, Any], arrays: dict[str, np.ndarray], path: str) -> None:
        """Restore what :meth:`save_state` wrote, before the checkpoint restores the state
        arrays (which then fit the views of the saved active count)."""
        from .model import ParticleInit

        meta = header.get("feed")
        if meta is None:
            raise CheckpointError(f"checkpoint {path}: no feed state for an open-feed scene")
        md = self.sim.model
        n = int(meta["particle_count"])
        if n > self.spec.capacity or int(meta["capacity"]) != self.spec.capacity:
            raise CheckpointError(
                f"checkpoint {path}: feed capacity {meta['capacity']}; the "
                f"rebuilt scene gives {self.spec.capacity}"
            )
        for name, owner, key, stride, _fill in self._slots():
            _set(owner, key, self.buffers[name][: n * stride])
        for k in ("particle_radius", "particle_mass", "particle_inertia", "particle_material"):
            if n:
                getattr(md, k).assign(np.ascontiguousarray(arrays[f"feed/{k}"]))
        md.init = ParticleInit(
            **{
                k: np.asarray(arrays[f"feed/init_{k}"])
                for k in ("position", "velocity", "angular_velocity", "radius", "material")
            }
        )
        md.particle_mass_host = np.asarray(arrays["feed/mass"], dtype=np.float64)
        md.particle_count = n
        self._host_derived()
        self.event_steps = int(meta["event_steps"])
        self.events = int(meta["events"])
        self.pending = None if meta["pending"] is None else float(meta["pending"])
        self.initial_mass = float(meta["initial_mass"])
        self.inserted_mass = float(meta["inserted_mass"])
        self.removed_mass = float(meta["removed_mass"])
        self.inserted_count = int(meta["inserted_count"])
        self.removed_count = int(meta["removed_count"])
        self._frame = {k: float(v) for k, v in meta["frame"].items()}
        self.rng_radius.bit_generator.state = meta["rng_radius"]
        self.rng_jitter.bit_generator.state = meta["rng_jitter"]
        tc = meta["torque_carry"]
        self.torque_carry = None if tc is None else np.asarray(tc, dtype=np.float64)
