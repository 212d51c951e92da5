"""The validated, device-free scene: plain data, SI units.

A :class:`Scene` is what a USD file or a :class:`~warpscrew.builder.SceneBuilder` describes and
what a :class:`~warpscrew.simulation.Simulation` consumes. It holds no Warp arrays and can be
compared, hashed, saved and overridden (``scene.with_overrides({"screw.rpm": 600})``).

Everything is SI (m, kg, s, N, Pa, rad/s) except where a field name says otherwise
(``rpm``, ``_deg``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import SceneError

Vec3 = tuple[float, float, float]

# --------------------------------------------------------------------------------------------
# validation helpers: each names the entity, the field, the value and what was expected
# --------------------------------------------------------------------------------------------


def _finite(entity: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise SceneError(entity, name, value, "a finite number")
    v = float(value)
    if not math.isfinite(v):
        raise SceneError(entity, name, value, "a finite number")
    return v


def _positive(entity: str, name: str, value: Any) -> float:
    v = _finite(entity, name, value)
    if v <= 0.0:
        raise SceneError(entity, name, value, "a number > 0")
    return v


def _non_negative(entity: str, name: str, value: Any) -> float:
    v = _finite(entity, name, value)
    if v < 0.0:
        raise SceneError(entity, name, value, "a number >= 0")
    return v


def _in_range(
    entity: str, name: str, value: Any, lo: float, hi: float, *, lo_open: bool, hi_open: bool
) -> float:
    v = _finite(entity, name, value)
    ok_lo = v > lo if lo_open else v >= lo
    ok_hi = v < hi if hi_open else v <= hi
    if not (ok_lo and ok_hi):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise SceneError(entity, name, value, f"a number in {lb}{lo:g}, {hi:g}{rb}")
    return v


def _vec3(entity: str, name: str, value: Any, *, unit: bool = False) -> Vec3:
    try:
        seq = [float(x) for x in value]
    except (TypeError, ValueError):
        raise SceneError(entity, name, value, "three finite numbers") from None
    if len(seq) != 3 or not all(math.isfinite(x) for x in seq):
        raise SceneError(entity, name, value, "three finite numbers")
    if unit:
        n = math.sqrt(sum(x * x for x in seq))
        if n < 1e-12:
            raise SceneError(entity, name, value, "a non-zero direction")
        seq = [x / n for x in seq]
    return (seq[0], seq[1], seq[2])


def _int_at_least(entity: str, name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SceneError(entity, name, value, f"an integer >= {lo}")
    if int(value) < lo:
        raise SceneError(entity, name, value, f"an integer >= {lo}")
    return int(value)


def _choice(entity: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise SceneError(entity, name, value, "one of " + ", ".join(repr(c) for c in choices))
    return str(value)


# --------------------------------------------------------------------------------------------
# entities
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    """A bulk material. ``youngs_modulus`` [Pa], ``poisson_ratio`` [-] in (-1, 0.5),
    ``density`` [kg/m^3]."""

    name: str
    youngs_modulus: float
    poisson_ratio: float
    density: float

    def validate(self) -> None:
        ent = f"material {self.name!r}"
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise SceneError("material", "name", self.name, "a non-empty name without '/'")
        _positive(ent, "youngs_modulus", self.youngs_modulus)
        _in_range(ent, "poisson_ratio", self.poisson_ratio, -1.0, 0.5, lo_open=True, hi_open=True)
        _positive(ent, "density", self.density)

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


#: the smallest coefficient of restitution accepted (the lowest row of timestep.py's table)
RESTITUTION_MIN = 0.005
#: the smallest time_step.restitution_tolerance accepted (1 %: the search costs < 1 s a pair)
RESTITUTION_TOLERANCE_MIN = 0.01


@dataclass(frozen=True)
class Interaction:
    """Contact properties of a material pair (symmetric).

    ``restitution`` e in [0.005, 1] (``RESTITUTION_MIN``); ``friction`` mu_s >= 0 (static =
    sliding, Coulomb);
    ``rolling_friction`` mu_r >= 0 (EDEM type A, dimensionless: torque = mu_r F_n R*);
    ``cohesion_energy`` gamma >= 0 [J/m^2], the JKR work of adhesion (pull-off force
    3/2 pi gamma R*; 0: no cohesion, the Hertz-Mindlin kernels; docs/cohesion.md).
    """

    material_a: str
    material_b: str
    restitution: float
    friction: float
    rolling_friction: float = 0.0
    cohesion_energy: float = 0.0

    @property
    def key(self) -> tuple[str, str]:
        return tuple(sorted((self.material_a, self.material_b)))  # type: ignore[return-value]

    def validate(self) -> None:
        ent = f"interaction {self.material_a!r}/{self.material_b!r}"
        # below RESTITUTION_MIN the time-step policy's restitution check (timestep.py) costs
        # minutes per pair (the measured table starts there): a plastic contact, refused
        _in_range(
            ent, "restitution", self.restitution, RESTITUTION_MIN, 1.0, lo_open=False, hi_open=False
        )
        _non_negative(ent, "friction", self.friction)
        _non_negative(ent, "rolling_friction", self.rolling_friction)
        _non_negative(ent, "cohesion_energy", self.cohesion_energy)


@dataclass(frozen=True)
class Bonding:
    """Parallel bonds (Potyondy & Cundall 2004; EDEM "Hertz-Mindlin with bonding") between
    spheres of a material pair, formed once at ``formation_time`` [s] where the spheres'
    contact radii max(1, radius_ratio) r touch (|d| <= max(1, radius_ratio)(r_i + r_j)).

    ``normal_stiffness_per_area`` k_n, ``shear_stiffness_per_area`` k_s [N/m^3];
    ``normal_strength`` sigma_c, ``shear_strength`` tau_c [Pa]; ``radius_ratio`` lambda > 0
    (bond radius r_b = lambda min(r_i, r_j)); warpscrew/bonds.py, docs/cohesion.md.
    """

    material_a: str
    material_b: str
    normal_stiffness_per_area: float
    shear_stiffness_per_area: float
    normal_strength: float
    shear_strength: float
    radius_ratio: float = 1.0
    formation_time: float = 0.0

    @property
    def key(self) -> tuple[str, str]:
        return tuple(sorted((self.material_a, self.material_b)))  # type: ignore[return-value]

    def validate(self) -> None:
        ent = f"bonding {self.material_a!r}/{self.material_b!r}"
        _positive(ent, "normal_stiffness_per_area", self.normal_stiffness_per_area)
        _positive(ent, "shear_stiffness_per_area", self.shear_stiffness_per_area)
        _positive(ent, "normal_strength", self.normal_strength)
        _positive(ent, "shear_strength", self.shear_strength)
        _positive(ent, "radius_ratio", self.radius_ratio)
        _non_negative(ent, "formation_time", self.formation_time)


@dataclass(frozen=True)
class Plane:
    """An infinite plane wall; particles live on the side ``normal`` points to."""

    point: Vec3
    normal: Vec3
    material: str
    name: str = "plane"

    def validate(self) -> None:
        ent = f"plane {self.name!r}"
        _vec3(ent, "point", self.point)
        _vec3(ent, "normal", self.normal, unit=True)


@dataclass(frozen=True)
class Tube:
    """The inside of a finite cylinder (open ends): axis from ``origin`` along ``axis``
    for ``length`` [m], inner ``radius`` [m]. Particles live inside."""

    origin: Vec3
    axis: Vec3
    radius: float
    length: float
    material: str
    name: str = "tube"

    def validate(self) -> None:
        ent = f"tube {self.name!r}"
        _vec3(ent, "origin", self.origin)
        _vec3(ent, "axis", self.axis, unit=True)
        _positive(ent, "radius", self.radius)
        _positive(ent, "length", self.length)


@dataclass(frozen=True)
class Shaft:
    """The outside of a finite cylinder rotating about its axis at ``angular_velocity``
    [rad/s] (right-hand rule about ``axis``); its surface drags particles tangentially."""

    origin: Vec3
    axis: Vec3
    radius: float
    length: float
    material: str
    angular_velocity: float = 0.0
    name: str = "shaft"

    def validate(self) -> None:
        ent = f"shaft {self.name!r}"
        _vec3(ent, "origin", self.origin)
        _vec3(ent, "axis", self.axis, unit=True)
        _positive(ent, "radius", self.radius)
        _positive(ent, "length", self.length)
        _finite(ent, "angular_velocity", self.angular_velocity)


@dataclass(frozen=True, eq=False)
class MeshWall:
    """A triangle-mesh wall: ``vertices`` (V, 3) [m] at ``start_time``, ``triangles`` (T, 3)
    vertex indices (either side is a contact side). Static unless moving: from ``start_time``
    [s] it turns at ``angular_velocity`` [rad/s] (right-hand rule) about ``axis`` through
    ``axis_point`` [m] and translates at ``velocity`` [m/s] (the axis moves with it).
    ``closed=True`` demands a closed, consistently oriented manifold (warpscrew/mesh_io.py).
    Contact: kernels/mesh_contact.py."""

    vertices: np.ndarray
    triangles: np.ndarray
    material: str
    name: str = "mesh"
    axis_point: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)
    angular_velocity: float = 0.0
    velocity: Vec3 = (0.0, 0.0, 0.0)
    start_time: float = 0.0
    closed: bool = False

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeshWall):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def moving(self) -> bool:
        return self.angular_velocity != 0.0 or any(v != 0.0 for v in self.velocity)

    def validate(self) -> None:
        ent = f"mesh {self.name!r}"
        from .mesh_io import validate_mesh

        validate_mesh(ent, self.vertices, self.triangles, closed=bool(self.closed))
        _vec3(ent, "axis_point", self.axis_point)
        _vec3(ent, "axis", self.axis, unit=True)
        _finite(ent, "angular_velocity", self.angular_velocity)
        _vec3(ent, "velocity", self.velocity)
        _non_negative(ent, "start_time", self.start_time)


@dataclass(frozen=True)
class Fibre:
    """A flexible cantilever (nylon fibre) clamped at ``root`` and pointing along ``direction``.

    ``length`` and ``diameter`` [m]; ``segments`` bonded elements; ``damping`` a fraction of
    critical damping of the bond modes; ``carrier`` the name of a shaft whose rotation the root
    follows (``None``: a fixed root).
    """

    root: Vec3
    direction: Vec3
    length: float
    diameter: float
    material: str
    segments: int = 8
    damping: float = 0.05
    clamped: bool = True
    carrier: str | None = None

    def validate(self, index: int = 0) -> None:
        ent = f"fibre {index}"
        _vec3(ent, "root", self.root)
        _vec3(ent, "direction", self.direction, unit=True)
        _positive(ent, "length", self.length)
        _positive(ent, "diameter", self.diameter)
        _int_at_least(ent, "segments", self.segments, 1)
        _in_range(ent, "damping", self.damping, 0.0, 1.0, lo_open=False, hi_open=False)


@dataclass(frozen=True)
class ScrewDesign:
    """A screw conveyor from the paper's design parameters (Sections 2-4).

    Geometry [m]: ``tube_diameter`` D (inner wall), ``shaft_diameter`` d_z, ``length`` along the
    axis. The helix: ``spiral_angle_deg`` alpha with pitch P = pi D tan(alpha) (Eq. 9) unless
    ``pitch`` [m] is given; ``starts`` and ``handedness``. Blade: ``blade="fibre"`` (nylon
    fibres of diameter ``fibre_diameter`` d_s and free length ``fibre_length`` l from the shaft
    surface, spaced along the root helix with gap ``fibre_gap`` d_j, so the discrete coefficient
    is lambda = d_j / (d_s + d_j), Eq. 8) or ``blade="rigid"`` (a helicoid flight of thickness
    ``blade_thickness`` reaching ``tube_diameter/2 - rigid_clearance``). Motion: ``rpm`` with an
    optional linear ``ramp_time`` [s] from rest; positive rpm conveys along +axis for either
    handedness. ``start_time`` [s] holds the screw (blade, shaft, fibre roots) at rest until
    then, and the ramp starts there: a settle-then-run protocol in one run that keeps every
    contact's history (kinematics in kernels/drive.py). Axis from ``origin``, tilted
    ``inclination_deg`` above the horizontal x axis (90 = vertical, conveying upwards).
    ``feed``: ``"periodic"`` (the section repeats along the axis, as Owen & Cleary model
    screws: particles leaving the top re-enter at the bottom) or ``"closed"`` (end plates at
    both ends) or ``"open"`` (an inlet plate at s = 0, particles inserted near it at
    ``feed_rate`` [kg/s] and/or up to ``feed_fill_level``, removed once past s = L; the
    ``feed_*`` keys are documented in :mod:`warpscrew.feed`).
    """

    tube_diameter: float = 0.070
    shaft_diameter: float = 0.020
    length: float = 0.150
    spiral_angle_deg: float = 20.0
    pitch: float | None = None
    starts: int = 1
    handedness: str = "right"
    blade: str = "fibre"
    fibre_diameter: float = 0.001
    fibre_length: float = 0.026
    fibre_gap: float = 0.001
    fibre_segments: int = 8
    fibre_damping: float = 0.05
    fibre_material: str = "nylon66"
    blade_thickness: float = 0.002
    rigid_clearance: float = 0.001
    tube_material: str = "pvc"
    shaft_material: str = "nylon66"
    rpm: float = 400.0
    ramp_time: float = 0.0
    start_time: float = 0.0
    inclination_deg: float = 90.0
    origin: Vec3 = (0.0, 0.0, 0.0)
    feed: str = "periodic"
    # open feed (feed="open"; read and validated by warpscrew/feed.py, which documents them)
    feed_rate: float = 0.0
    feed_fill_level: float = 0.0
    feed_capacity: int = 0
    feed_interval: float = 0.002
    feed_inlet_length: float | None = None
    feed_material: str | None = None
    feed_radius: float = 0.0
    feed_radius_distribution: str = "mono"
    feed_radius_spread: float = 0.0
    feed_seed: int = 0

    # derived quantities -------------------------------------------------------------------
    @property
    def helix_pitch(self) -> float:
        """P [m]: ``pitch`` if set, else pi D tan(alpha) (Eq. 9 solved for P)."""
        if self.pitch is not None:
            return float(self.pitch)
        return math.pi * self.tube_diameter * math.tan(math.radians(self.spiral_angle_deg))

    @property
    def discrete_coefficient(self) -> float:
        """lambda = d_j / (d_s + d_j) (Eq. 8, with the printed second d_i read as d_j)."""
        return self.fibre_gap / (self.fibre_diameter + self.fibre_gap)

    @property
    def angular_velocity(self) -> float:
        """omega = 2 pi n / 60 [rad/s] (Eq. 10)."""
        return 2.0 * math.pi * self.rpm / 60.0

    @property
    def clearance(self) -> float:
        """Radial clearance (D - d_z) / 2 between shaft surface and tube wall [m]."""
        return 0.5 * (self.tube_diameter - self.shaft_diameter)

    @property
    def fibre_interference(self) -> float:
        """How much longer a fibre is than the clearance [m] (> 0: it bends against the wall)."""
        return self.fibre_length - self.clearance

    @property
    def axis(self) -> Vec3:
        a = math.radians(self.inclination_deg)
        return (math.cos(a), 0.0, math.sin(a))

    def validate(self) -> None:
        ent = "screw"
        D = _positive(ent, "tube_diameter", self.tube_diameter)
        dz = _positive(ent, "shaft_diameter", self.shaft_diameter)
        if dz >= D:
            raise SceneError(ent, "shaft_diameter", dz, f"less than tube_diameter ({D:g} m)")
        _positive(ent, "length", self.length)
        _in_range(
            ent, "spiral_angle_deg", self.spiral_angle_deg, 0.0, 90.0, lo_open=True, hi_open=True
        )
        if self.pitch is not None:
            _positive(ent, "pitch", self.pitch)
        _int_at_least(ent, "starts", self.starts, 1)
        _choice(ent, "handedness", self.handedness, ("right", "left"))
        _choice(ent, "blade", self.blade, ("fibre", "rigid"))
        _positive(ent, "fibre_diameter", self.fibre_diameter)
        _positive(ent, "fibre_length", self.fibre_length)
        _non_negative(ent, "fibre_gap", self.fibre_gap)
        _int_at_least(ent, "fibre_segments", self.fibre_segments, 1)
        _in_range(ent, "fibre_damping", self.fibre_damping, 0.0, 1.0, lo_open=False, hi_open=False)
        _positive(ent, "blade_thickness", self.blade_thickness)
        _non_negative(ent, "rigid_clearance", self.rigid_clearance)
        if self.blade == "rigid" and self.rigid_clearance >= self.clearance:
            raise SceneError(
                ent,
                "rigid_clearance",
                self.rigid_clearance,
                f"less than the radial clearance {self.clearance:g} m",
            )
        _finite(ent, "rpm", self.rpm)
        _non_negative(ent, "ramp_time", self.ramp_time)
        _non_negative(ent, "start_time", self.start_time)
        _in_range(
            ent, "inclination_deg", self.inclination_deg, 0.0, 90.0, lo_open=False, hi_open=False
        )
        _vec3(ent, "origin", self.origin)
        _choice(ent, "feed", self.feed, ("periodic", "closed", "open"))
        # the flights of the starts lie pitch / starts apart along the axis: closer than one
        # blade (fibre diameter, flight thickness) they overlap (and a 1000-start screw of
        # 10^5 fibres takes minutes to generate before its fill is found not to fit)
        blade = self.fibre_diameter if self.blade == "fibre" else self.blade_thickness
        if self.helix_pitch / self.starts <= blade:
            raise SceneError(
                ent,
                "starts",
                self.starts,
                f"at most {max(1, math.ceil(self.helix_pitch / blade) - 1)} starts: the "
                f"flights of a {self.helix_pitch:.4g} m pitch more than one blade "
                f"({blade:g} m) apart along the axis",
            )


@dataclass(frozen=True)
class ParticleFill:
    """Particles generated at model build time, deterministically from ``seed``.

    ``region="box"``: inside the axis-aligned box [``box_lo``, ``box_hi``].
    ``region="screw"``: in the annulus between shaft and tube of the scene's screw, avoiding the
    blade. ``radius`` [m] is the mean; ``radius_distribution`` ``"mono"``, ``"uniform"``
    (radius +- ``radius_spread``) or ``"normal"`` (standard deviation ``radius_spread``,
    truncated at +-2 sigma). ``count`` particles are placed on a jittered lattice without overlap.
    """

    count: int
    radius: float
    material: str
    region: str = "box"
    box_lo: Vec3 = (0.0, 0.0, 0.0)
    box_hi: Vec3 = (0.0, 0.0, 0.0)
    radius_distribution: str = "mono"
    radius_spread: float = 0.0
    seed: int = 0

    def validate(self, index: int = 0) -> None:
        ent = f"fill {index}"
        _int_at_least(ent, "count", self.count, 0)
        r = _positive(ent, "radius", self.radius)
        _choice(ent, "region", self.region, ("box", "screw"))
        lo = _vec3(ent, "box_lo", self.box_lo)
        hi = _vec3(ent, "box_hi", self.box_hi)
        if self.region == "box" and any(h - l < 2.0 * r for l, h in zip(lo, hi)):
            raise SceneError(ent, "box_hi", hi, f"at least one diameter above box_lo {lo}")
        _choice(ent, "radius_distribution", self.radius_distribution, ("mono", "uniform", "normal"))
        spread = _non_negative(ent, "radius_spread", self.radius_spread)
        if self.radius_distribution != "mono" and spread * 2.0 >= r:
            raise SceneError(ent, "radius_spread", spread, f"less than radius/2 ({r / 2:g} m)")
        _int_at_least(ent, "seed", self.seed, 0)


@dataclass(frozen=True)
class TimeStep:
    """The time-step policy.

    ``dt=None`` picks ``rayleigh_fraction`` of the Rayleigh time of the smallest particle
    (and checks the Hertz collision time at ``max_impact_speed`` [m/s]; ``None`` estimates it
    from the scene). A user ``dt`` above the stable bound is refused unless ``force=True``.
    ``restitution_tolerance``: the chosen dt is also small enough that every damped pair's
    restitution is reproduced within this relative error (``None``: only the stable bound).
    """

    dt: float | None = None
    rayleigh_fraction: float = 0.2
    max_impact_speed: float | None = None
    force: bool = False
    # relative error allowed on each pair's restitution when dt is chosen (None: stability only;
    # warpscrew/timestep.py)
    restitution_tolerance: float | None = 0.05

    def validate(self) -> None:
        ent = "time_step"
        if self.dt is not None:
            _positive(ent, "dt", self.dt)
        _in_range(
            ent, "rayleigh_fraction", self.rayleigh_fraction, 0.0, 1.0, lo_open=True, hi_open=False
        )
        if self.max_impact_speed is not None:
            _positive(ent, "max_impact_speed", self.max_impact_speed)
        if not isinstance(self.force, bool):
            raise SceneError(ent, "force", self.force, "true or false")
        if self.restitution_tolerance is not None:
            # below RESTITUTION_TOLERANCE_MIN the policy's search for the restitution step
            # (timestep.py) takes seconds to hours: a 1e-300 tolerance never ended
            _in_range(
                ent,
                "restitution_tolerance",
                self.restitution_tolerance,
                RESTITUTION_TOLERANCE_MIN,
                1.0,
                lo_open=False,
                hi_open=False,
            )


# settings that choose how, not what, is computed (bitwise-equal results): not in the hash
EXECUTION_SETTINGS = ("fibre_kernel", "cuda_graphs", "neighbour_layout", "pair_pass")

# the largest settings.fibre_step_safety accepted: plucked fibres diverge at 0.94-1.02 of the
# damped explicit bound (docs/fibres.md, "Time step"), so 0.8 keeps a margin of >= 1.17
FIBRE_STEP_SAFETY_MAX = 0.8


@dataclass(frozen=True)
class Settings:
    """The speed/accuracy knobs (each measured by ``warpscrew tradeoff``).

    ``tangential_model``: ``"mindlin"`` (spring with per-contact history) or ``"coulomb"``
    (history-free regularised Coulomb, cheaper). ``rolling_model``: ``"constant"`` (EDEM type A)
    or ``"none"``. ``precision``: ``"float32"`` state (float64 reductions) or ``"float64"``
    particle positions, whose differences (pair separations, wall gaps, overlaps) the kernels
    take in float64 before the float32 contact law (kernels/precision.py; for stiff particles
    far from the origin, docs/tradeoff.md "Precision"); velocities, forces and springs stay
    float32, and fibres stay float32 in both (their nodes carry a Kahan residual).
    ``neighbour_skin`` [fraction of the largest radius] and ``rebuild_interval`` (0: rebuild when
    any particle moved half the skin). ``contacts_per_particle``: capacity of the contact list
    (overflow stops the run). ``pair_list``: ``"full"`` (each pair in both particles' lists,
    gathered without atomics: deterministic on the GPU), ``"half"`` (each pair once, reaction
    scattered: half the pair work, best on the one-threaded CPU backend) or ``"auto"`` (half on
    the CPU, full on CUDA). ``neighbour_layout``: ``"particle_major"`` (a particle's list
    entries adjacent), ``"slot_major"`` (the k-th entries of consecutive particles adjacent:
    coalesced GPU reads: 1.40x on the dense 1M bed on an H100) or ``"auto"`` (slot-major on
    CUDA, particle-major on the CPU);
    bitwise the same result. ``pair_pass``: how the sphere pairs of a half list are evaluated:
    ``"gather"`` (a thread per sphere walks its entries: kernels/particle_pairs.py, the GPU's
    and the reference), ``"batched"`` (blocks of spheres, their entries' contact law in one
    loop that clang vectorises, then a scalar scatter: kernels/pair_batched.py; the CPU
    backend, a half list, float32 positions and the mindlin model only; bitwise the gather
    pass on one thread) or ``"auto"`` (batched where it applies and pays: on AMD Zen 1/2,
    whose gathers are slow, only for a skin of at most 0.5, where most entries touch;
    warpscrew/parallel.py ``batched_pairs_pay``). ``youngs_softening``:
    particle E is divided by this. Fibres: ``fibre_treatment`` ``"substep"``, ``"axial_scaled"``,
    ``"quasi_static"`` or ``"rigid"``;
    ``fibre_substeps`` (0: chosen from the bond time step); ``fibre_step_safety``: the fibre
    inner step as a fraction of the explicit bound 2/omega_max (with damping) of the fibre
    bonds and contacts, in (0, 0.8] (plucked fibres diverge at 0.94-1.02; docs/fibres.md
    "Time step"): the default 0.5 is the verified one, larger values take fewer inner steps
    (a cost knob measured in docs/tradeoff.md); ``fibre_axial_stiffness_scale``;
    ``fibre_fibre_contact``; ``fibre_kernel``: ``"per_fibre"`` (one thread walks a fibre
    through all inner steps in one launch: the CPU's), ``"per_node"`` (three launches per inner
    step, one thread per bond / node / fibre, captured in a CUDA graph: the GPU's; bitwise the
    same result), ``"per_block"`` (the per-node phases of all inner steps in one launch, a
    CUDA block per fibre synchronised between phases; on the CPU one thread per fibre; bitwise
    the same again), ``"per_warp"`` (CUDA, or the CPU with Warp's experimental
    ``wp.config.enable_cpu_blocks`` for testing; at most 32 nodes per fibre: the per-block
    phases with a warp per fibre, its lanes trading bond loads and the tridiagonal solve's
    relay through shuffles instead of memory and barriers; bitwise per_block) or ``"auto"``
    (on CUDA where it applies, substep and axial_scaled without fibre-fibre contact:
    per_warp for fibres of at most 32 nodes, else per_block). ``fibre_list_skin``
    [fraction of the largest particle radius]: the skin of the particle-fibre Verlet list,
    rebuilt when a particle or a fibre node moved half of it (complete at any value: a cost
    knob; the fibre tips sweep about 16 um per step at 400 rpm, so the neighbour list's 0.3
    rebuilt it every 2 steps, 1.2 every ~16).
    ``fibre_candidate_search``: how that list is built: ``"grid"`` (a hash grid of the segment
    midpoints), ``"all_segments"`` (every particle tests every midpoint: no grid, particles x
    segments tests per build) or ``"auto"`` (on CUDA all_segments, built under a conditional
    graph node, while particles x segments <= 2^24; else the grid; warpscrew/coupling.py). The same
    candidates either way, listed in another order, so the contact sums differ by rounding.
    ``cuda_graphs``: capture repeated launch sequences in CUDA graphs, and on the CPU the
    steps in Warp CPU graphs where that is the default (warpscrew/parallel.py); off only to
    measure what they save.
    ``coarse_graining`` factor >= 1. ``particle_sort``: renumber the particles along the cells
    at a neighbour rebuild at least ``particle_sort_interval`` steps after the last sort (as
    LIGGGHTS' ``atom_modify sort``; kernels/particle_sort.py): ``"cells"`` (rows of cells, x
    fastest), ``"morton"`` (Z-order), ``"off"``, or ``"auto"`` (cells from 65 536 particles
    without an open feed, else off); outputs keep the particles' own numbering; it changes only
    the order of float sums.
    ``energy_ledger``: account for the run's energy (warpscrew/energy.py, docs/energy.md): the
    inputs, the stored energy, each dissipation and the residual as ``energy_*`` series [J];
    off by default, and compiled out when off. On, it runs the one-pass (gather) contact
    kernels, unfused kicks and, on the CPU, one thread.
    """

    tangential_model: str = "mindlin"
    rolling_model: str = "constant"
    precision: str = "float32"
    neighbour_skin: float = 0.3
    rebuild_interval: int = 0
    contacts_per_particle: int = 16
    pair_list: str = "auto"
    pair_pass: str = "auto"
    neighbour_layout: str = "auto"
    youngs_softening: float = 1.0
    fibre_treatment: str = "substep"
    fibre_substeps: int = 0
    fibre_step_safety: float = 0.5
    fibre_axial_stiffness_scale: float = 1.0
    fibre_fibre_contact: bool = False
    fibre_kernel: str = "auto"
    fibre_list_skin: float = 1.2
    fibre_candidate_search: str = "auto"
    cuda_graphs: bool = True
    coarse_graining: float = 1.0
    particle_sort: str = "auto"
    particle_sort_interval: int = 1000
    energy_ledger: bool = False

    def validate(self) -> None:
        ent = "settings"
        if not isinstance(self.energy_ledger, bool):
            raise SceneError(ent, "energy_ledger", self.energy_ledger, "true or false")
        _choice(ent, "tangential_model", self.tangential_model, ("mindlin", "coulomb"))
        _choice(ent, "rolling_model", self.rolling_model, ("constant", "none"))
        _choice(ent, "precision", self.precision, ("float32", "float64"))
        _in_range(
            ent, "neighbour_skin", self.neighbour_skin, 0.0, 2.0, lo_open=False, hi_open=False
        )
        _int_at_least(ent, "rebuild_interval", self.rebuild_interval, 0)
        _int_at_least(ent, "contacts_per_particle", self.contacts_per_particle, 1)
        _choice(ent, "pair_list", self.pair_list, ("auto", "full", "half"))
        _choice(ent, "pair_pass", self.pair_pass, ("auto", "gather", "batched"))
        _choice(
            ent,
            "neighbour_layout",
            self.neighbour_layout,
            ("auto", "particle_major", "slot_major"),
        )
        _in_range(
            ent, "youngs_softening", self.youngs_softening, 1.0, 1e6, lo_open=False, hi_open=False
        )
        _choice(
            ent,
            "fibre_treatment",
            self.fibre_treatment,
            ("substep", "axial_scaled", "quasi_static", "rigid"),
        )
        _int_at_least(ent, "fibre_substeps", self.fibre_substeps, 0)
        _in_range(
            ent,
            "fibre_step_safety",
            self.fibre_step_safety,
            0.0,
            FIBRE_STEP_SAFETY_MAX,
            lo_open=True,
            hi_open=False,
        )
        _in_range(
            ent,
            "fibre_axial_stiffness_scale",
            self.fibre_axial_stiffness_scale,
            0.0,
            1.0,
            lo_open=True,
            hi_open=False,
        )
        if not isinstance(self.fibre_fibre_contact, bool):
            raise SceneError(ent, "fibre_fibre_contact", self.fibre_fibre_contact, "true or false")
        _choice(
            ent,
            "fibre_kernel",
            self.fibre_kernel,
            ("auto", "per_fibre", "per_node", "per_block", "per_warp"),
        )
        _in_range(
            ent, "fibre_list_skin", self.fibre_list_skin, 0.0, 10.0, lo_open=False, hi_open=False
        )
        _choice(
            ent,
            "fibre_candidate_search",
            self.fibre_candidate_search,
            ("auto", "grid", "all_segments"),
        )
        if not isinstance(self.cuda_graphs, bool):
            raise SceneError(ent, "cuda_graphs", self.cuda_graphs, "true or false")
        _in_range(
            ent, "coarse_graining", self.coarse_graining, 1.0, 100.0, lo_open=False, hi_open=False
        )
        _choice(ent, "particle_sort", self.particle_sort, ("auto", "off", "cells", "morton"))
        _int_at_least(ent, "particle_sort_interval", self.particle_sort_interval, 1)


@dataclass(frozen=True)
class Output:
    """Probe and recording cadence: every ``every_time`` [s] of simulated time, or every
    ``every_steps`` steps when set (> 0). ``flow_plane`` is the axial position of the mass-flow
    plane as a fraction of the screw length; ``speed_bins`` the histogram bin edges count and
    ``speed_max`` [m/s] its upper edge."""

    every_time: float = 0.005
    every_steps: int = 0
    flow_plane: float = 0.5
    speed_bins: int = 30
    speed_max: float = 1.5

    def validate(self) -> None:
        ent = "output"
        _positive(ent, "every_time", self.every_time)
        _int_at_least(ent, "every_steps", self.every_steps, 0)
        _in_range(ent, "flow_plane", self.flow_plane, 0.0, 1.0, lo_open=False, hi_open=False)
        _int_at_least(ent, "speed_bins", self.speed_bins, 1)
        _positive(ent, "speed_max", self.speed_max)


@dataclass(frozen=True, eq=False)
class Spheres:
    """Explicit spheres as arrays: ``position`` (N, 3) [m], ``radius`` (N,) [m],
    ``velocity`` (N, 3) [m/s], ``angular_velocity`` (N, 3) [rad/s], ``material`` (N,) names."""

    position: np.ndarray
    radius: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    material: tuple[str, ...]

    @staticmethod
    def empty() -> Spheres:
        z3 = np.zeros((0, 3), dtype=np.float64)
        return Spheres(z3, np.zeros(0, dtype=np.float64), z3.copy(), z3.copy(), ())

    def __len__(self) -> int:
        return int(self.radius.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Spheres):
            return NotImplemented
        return (
            self.material == other.material
            and np.array_equal(self.position, other.position)
            and np.array_equal(self.radius, other.radius)
            and np.array_equal(self.velocity, other.velocity)
            and np.array_equal(self.angular_velocity, other.angular_velocity)
        )

    __hash__ = None  # type: ignore[assignment]

    def validate(self) -> None:
        n = len(self)
        for name, arr, shape in (
            ("position", self.position, (n, 3)),
            ("velocity", self.velocity, (n, 3)),
            ("angular_velocity", self.angular_velocity, (n, 3)),
        ):
            if arr.shape != shape:
                raise SceneError("spheres", name, arr.shape, f"an array of shape {shape}")
            bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
            if bad.size:
                i = int(bad[0])
                raise SceneError(f"sphere {i}", name, tuple(arr[i]), "three finite numbers")
        bad = np.flatnonzero(~(np.isfinite(self.radius) & (self.radius > 0)))
        if bad.size:
            i = int(bad[0])
            raise SceneError(f"sphere {i}", "radius", float(self.radius[i]), "a number > 0")
        if len(self.material) != n:
            raise SceneError("spheres", "material", len(self.material), f"{n} names")


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene. Build with :class:`SceneBuilder` or :func:`warpscrew.load_scene`."""

    name: str = "scene"
    gravity: Vec3 = (0.0, 0.0, -9.81)
    materials: tuple[Material, ...] = ()
    interactions: tuple[Interaction, ...] = ()
    bondings: tuple[Bonding, ...] = ()
    spheres: Spheres = field(default_factory=Spheres.empty)
    planes: tuple[Plane, ...] = ()
    tubes: tuple[Tube, ...] = ()
    shafts: tuple[Shaft, ...] = ()
    meshes: tuple[MeshWall, ...] = ()
    fibres: tuple[Fibre, ...] = ()
    fills: tuple[ParticleFill, ...] = ()
    screw: ScrewDesign | None = None
    time_step: TimeStep = field(default_factory=TimeStep)
    settings: Settings = field(default_factory=Settings)
    output: Output = field(default_factory=Output)
    duration: float = 0.1
    description: str = ""

    # ------------------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return all(
            getattr(self, f.name) == getattr(other, f.name) for f in dataclasses.fields(self)
        )

    __hash__ = None  # type: ignore[assignment]

    def material(self, name: str) -> Material:
        for m in self.materials:
            if m.name == name:
                return m
        raise SceneError(
            "scene", "material", name, "one of " + ", ".join(repr(m.name) for m in self.materials)
        )

    def material_index(self, name: str) -> int:
        return [m.name for m in self.materials].index(self.material(name).name)

    def interaction(self, a: str, b: str) -> Interaction:
        key = tuple(sorted((a, b)))
        for it in self.interactions:
            if it.key == key:
                return it
        raise SceneError(
            f"interaction {a!r}/{b!r}",
            None,
            None,
            message=f"no interaction defined between materials {a!r} and {b!r}",
        )

    def used_material_pairs(self) -> set[tuple[str, str]]:
        """Material pairs that can touch: particle-particle, particle-wall, particle-fibre,
        fibre-wall."""
        particle = set(self.spheres.material) | {f.material for f in self.fills}
        if self.screw is not None and self.screw.feed == "open" and self.screw.feed_material:
            particle.add(self.screw.feed_material)  # the open feed inserts this material
        walls = {p.material for p in self.planes} | {t.material for t in self.tubes}
        walls |= {s.material for s in self.shafts} | {m.material for m in self.meshes}
        fibres = {f.material for f in self.fibres}
        # fibres touch the tube wall (the analytic cylinder), not the shaft they are clamped in
        fibre_walls = {t.material for t in self.tubes[:1]}
        if self.screw is not None:
            walls |= {self.screw.tube_material, self.screw.shaft_material}
            fibre_walls = {self.screw.tube_material}
            if self.screw.blade == "fibre":
                fibres.add(self.screw.fibre_material)
        pairs = set()
        for a in particle:
            for b in particle | walls | fibres:
                pairs.add(tuple(sorted((a, b))))
        for a in fibres:
            for b in fibre_walls:
                pairs.add(tuple(sorted((a, b))))
        if self.settings.fibre_fibre_contact:
            for a in fibres:
                for b in fibres:
                    pairs.add(tuple(sorted((a, b))))
        return pairs  # type: ignore[return-value]

    def validate(self) -> Scene:
        """Check every value; raise :class:`SceneError` naming the first bad one."""
        if not isinstance(self.name, str) or not self.name:
            raise SceneError("scene", "name", self.name, "a non-empty string")
        _vec3("scene", "gravity", self.gravity)
        _positive("scene", "duration", self.duration)
        names = [m.name for m in self.materials]
        for m in self.materials:
            m.validate()
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise SceneError(f"material {dup!r}", "name", dup, "a unique material name")
        seen = set()
        for it in self.interactions:
            for mname in (it.material_a, it.material_b):
                if mname not in names:
                    raise SceneError(
                        f"interaction {it.material_a!r}/{it.material_b!r}",
                        "material",
                        mname,
                        "a defined material (" + ", ".join(names) + ")",
                    )
            it.validate()
            if it.key in seen:
                raise SceneError(
                    f"interaction {it.material_a!r}/{it.material_b!r}",
                    None,
                    None,
                    message="interaction defined twice",
                )
            seen.add(it.key)
        bonded = set()
        for bd in self.bondings:
            for mname in (bd.material_a, bd.material_b):
                if mname not in names:
                    raise SceneError(
                        f"bonding {bd.material_a!r}/{bd.material_b!r}",
                        "material",
                        mname,
                        "a defined material (" + ", ".join(names) + ")",
                    )
            bd.validate()
            if bd.key in bonded:
                raise SceneError(
                    f"bonding {bd.material_a!r}/{bd.material_b!r}",
                    None,
                    None,
                    message="bonding defined twice",
                )
            bonded.add(bd.key)
        self.spheres.validate()

        def known(entity: str, mname: str) -> None:
            if mname not in names:
                raise SceneError(
                    entity, "material", mname, "a defined material (" + ", ".join(names) + ")"
                )

        for i, mname in enumerate(self.spheres.material):
            if mname not in names:
                known(f"sphere {i}", mname)
                break
        for coll in (self.planes, self.tubes, self.shafts, self.meshes):
            for w in coll:
                w.validate()
                known(f"{type(w).__name__.lower()} {w.name!r}", w.material)
        wall_names = [w.name for w in (*self.planes, *self.tubes, *self.shafts, *self.meshes)]
        if len(set(wall_names)) != len(wall_names):
            dup = next(n for n in wall_names if wall_names.count(n) > 1)
            raise SceneError(f"wall {dup!r}", "name", dup, "a unique wall name")
        shaft_names = {s.name for s in self.shafts}
        for i, f in enumerate(self.fibres):
            f.validate(i)
            known(f"fibre {i}", f.material)
            if (
                f.carrier is not None
                and f.carrier not in shaft_names
                and not (self.screw is not None and f.carrier == "screw")
            ):
                raise SceneError(
                    f"fibre {i}", "carrier", f.carrier, "the name of a shaft in the scene, or none"
                )
        for i, fill in enumerate(self.fills):
            fill.validate(i)
            known(f"fill {i}", fill.material)
            if fill.region == "screw" and self.screw is None:
                raise SceneError(f"fill {i}", "region", "screw", "a scene with a screw")
        if self.screw is not None:
            self.screw.validate()
            for fld in ("tube_material", "shaft_material", "fibre_material"):
                known("screw", getattr(self.screw, fld))
            from .feed import validate_feed

            validate_feed(self)  # the feed_* keys (warpscrew/feed.py)
        self.time_step.validate()
        self.settings.validate()
        self.output.validate()
        for a, b in sorted(self.used_material_pairs()):
            self.interaction(a, b)
        return self

    # ------------------------------------------------------------------------------------
    @property
    def particle_count(self) -> int:
        return len(self.spheres) + sum(f.count for f in self.fills)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (arrays as nested lists), exact for float64."""

        def conv(x: Any) -> Any:
            if dataclasses.is_dataclass(x) and not isinstance(x, type):
                floats = _float_fields(type(x))
                return {
                    f.name: conv(
                        _as_float(getattr(x, f.name)) if f.name in floats else getattr(x, f.name)
                    )
                    for f in dataclasses.fields(x)
                }
            if isinstance(x, np.ndarray):
                return x.tolist()
            if isinstance(x, (list, tuple)):
                return [conv(v) for v in x]
            return x

        return conv(self)

    def content_hash(self) -> str:
        """SHA-256 of the scene's content (stable across save/load). The execution-only
        settings (``EXECUTION_SETTINGS``: which kernel variant, CUDA graphs), whose results are
        bitwise the same, are left out, so a checkpoint resumes under either."""
        content = self.to_dict()
        settings = dict(content.get("settings", {}))
        for key in EXECUTION_SETTINGS:
            settings.pop(key, None)
        content["settings"] = settings
        # fields that a scene without cohesion or bonds leaves at their defaults are left out,
        # so such a scene keeps the hash it had before they existed (sweep rows, checkpoints)
        if not content.get("bondings"):
            content.pop("bondings", None)
        if not content.get("meshes"):
            content.pop("meshes", None)
        for it in content.get("interactions", []):
            if isinstance(it, dict) and it.get("cohesion_energy") == 0.0:
                it.pop("cohesion_energy")
        blob = json.dumps(content, sort_keys=True, separators=(",", ":"), default=repr)
        return hashlib.sha256(blob.encode()).hexdigest()

    def with_overrides(self, overrides: dict[str, Any]) -> Scene:
        """A new scene with dotted-key overrides applied and validated.

        Keys: ``screw.rpm``, ``time_step.dt``, ``settings.precision``, ``output.every_time``,
        ``gravity``, ``duration``, ``materials.<name>.<field>``,
        ``interactions.<a>/<b>.<field>``, ``fills.<index>.<field>``, ``planes.<name>.<field>``
        (also ``tubes``, ``shafts``), ``fibres.<index>.<field>``. String values (from the CLI)
        are parsed to the field's type.
        """
        scene = self
        for key, value in overrides.items():
            scene = _apply_override(scene, key, value)
        return scene.validate()

    def save(self, path: str) -> None:
        """Write the scene as USD (``.usda``, ``.usd`` or ``.usdc``)."""
        from .usd_io import save_scene

        save_scene(self, path)


def _as_float(value: Any) -> Any:
    """An int given for a float field (a builder's ``radius=1``) as the float a file stores
    (``1.0``), element-wise for a vector; anything else unchanged."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, tuple):
        return tuple(_as_float(v) for v in value)
    return value


@functools.cache
def _float_fields(cls: type) -> frozenset[str]:
    """The fields of a scene dataclass typed float, float | None or Vec3: :meth:`Scene.to_dict`
    writes their ints as floats, so that ``content_hash`` is the same before and after a save
    and load (USD stores doubles)."""
    out = set()
    for name, hint in typing.get_type_hints(cls).items():
        args = typing.get_args(hint)
        if hint is float or (
            typing.get_origin(hint) in (typing.Union, types.UnionType) and float in args
        ):
            out.add(name)
        elif typing.get_origin(hint) is tuple and args and all(a is float for a in args):
            out.add(name)
    return frozenset(out)


# --------------------------------------------------------------------------------------------
# overrides
# --------------------------------------------------------------------------------------------


def _parse_value(entity: str, name: str, annotation: Any, value: Any) -> Any:
    """Coerce ``value`` (possibly a CLI string) to the field's annotated type."""
    hints = annotation
    origin = typing.get_origin(hints)
    args = typing.get_args(hints)
    optional = origin in (typing.Union, types.UnionType) and type(None) in args
    if optional:
        hints = next(a for a in args if a is not type(None))
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null", "")):
            return None
    if not isinstance(value, str):
        if hints is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if typing.get_origin(hints) is tuple and isinstance(value, (list, tuple)):
            return tuple(float(v) for v in value)
        return value
    text = value.strip()
    try:
        if hints is bool:
            low = text.lower()
            if low in ("true", "1", "yes", "on"):
                return True
            if low in ("false", "0", "no", "off"):
                return False
            raise ValueError
        if hints is int:
            return int(text)
        if hints is float:
            return float(text)
        if typing.get_origin(hints) is tuple:
            return tuple(float(v) for v in text.strip("()[] ").split(","))
    except ValueError:
        raise SceneError(
            entity, name, value, f"a value of type {getattr(hints, '__name__', hints)}"
        ) from None
    return text


def _replace_field(obj: Any, entity: str, name: str, value: Any) -> Any:
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if name not in fields:
        raise SceneError(entity, name, value, "one of the fields " + ", ".join(fields))
    parsed = _parse_value(entity, name, typing.get_type_hints(type(obj))[name], value)
    return dataclasses.replace(obj, **{name: parsed})


def _apply_override(scene: Scene, key: str, value: Any) -> Scene:
    parts = key.split(".")
    head = parts[0]
    if len(parts) == 1:
        if head in ("gravity", "duration", "name", "description"):
            return _replace_field(scene, "scene", head, value)
        raise SceneError("override", key, value, "a dotted key such as 'screw.rpm'")
    if head in ("time_step", "settings", "output") and len(parts) == 2:
        sub = getattr(scene, head)
        return dataclasses.replace(scene, **{head: _replace_field(sub, head, parts[1], value)})
    if head == "screw" and len(parts) == 2:
        if scene.screw is None:
            raise SceneError("override", key, value, "a scene with a screw")
        return dataclasses.replace(
            scene, screw=_replace_field(scene.screw, "screw", parts[1], value)
        )
    if head == "materials" and len(parts) == 3:
        mats = list(scene.materials)
        for i, m in enumerate(mats):
            if m.name == parts[1]:
                mats[i] = _replace_field(m, f"material {m.name!r}", parts[2], value)
                return dataclasses.replace(scene, materials=tuple(mats))
        names = ", ".join(m.name for m in mats)
        raise SceneError("override", key, parts[1], f"the name of a material in the scene: {names}")
    if head == "interactions" and len(parts) == 3:
        pair = tuple(sorted(parts[1].split("/")))
        its = list(scene.interactions)
        for i, it in enumerate(its):
            if it.key == pair:
                its[i] = _replace_field(it, f"interaction {parts[1]!r}", parts[2], value)
                return dataclasses.replace(scene, interactions=tuple(its))
        pairs = ", ".join(f"{it.material_a}/{it.material_b}" for it in its) or "none defined"
        raise SceneError("override", key, parts[1], f"a defined pair 'a/b' of materials: {pairs}")
    if head == "bonding" and len(parts) == 3:
        pair = tuple(sorted(parts[1].split("/")))
        bds = list(scene.bondings)
        for i, bd in enumerate(bds):
            if bd.key == pair:
                bds[i] = _replace_field(bd, f"bonding {parts[1]!r}", parts[2], value)
                return dataclasses.replace(scene, bondings=tuple(bds))
        pairs = ", ".join(f"{bd.material_a}/{bd.material_b}" for bd in bds) or "none bonded"
        raise SceneError("override", key, parts[1], f"a bonded pair 'a/b' of materials: {pairs}")
    if head in ("planes", "tubes", "shafts", "fills", "fibres") and len(parts) == 3:
        coll = list(getattr(scene, head))
        for i, item in enumerate(coll):
            if getattr(item, "name", None) == parts[1] or parts[1] == str(i):
                coll[i] = _replace_field(item, f"{head[:-1]} {parts[1]!r}", parts[2], value)
                return dataclasses.replace(scene, **{head: tuple(coll)})
        raise SceneError("override", key, parts[1], f"a name or index in {head}")
    raise SceneError(
        "override", key, value, "a key like screw.rpm, settings.precision, materials.NAME.FIELD"
    )
