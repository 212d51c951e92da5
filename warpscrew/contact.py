"""Host-side contact parameters: effective moduli, calibrated damping, characteristic times.

The device pair law is in :mod:`warpscrew.kernels.contact_law`. Here we turn a scene's materials
and interactions into per-pair tables and into the time scales the time-step policy needs.
"""

from __future__ import annotations

import functools
import math
import types
from dataclasses import dataclass

import numpy as np

from .scene import Material, Scene

# --------------------------------------------------------------------------------------------
# effective properties (Hertz / Mindlin)
# --------------------------------------------------------------------------------------------


def effective_youngs(
    a: Material, b: Material, softening_a: float = 1.0, softening_b: float = 1.0
) -> float:
    """E* [Pa]: 1/E* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b  (Hertz; EDEM theory guide)."""
    ea = a.youngs_modulus / softening_a
    eb = b.youngs_modulus / softening_b
    return 1.0 / ((1.0 - a.poisson_ratio**2) / ea + (1.0 - b.poisson_ratio**2) / eb)


def effective_shear(
    a: Material, b: Material, softening_a: float = 1.0, softening_b: float = 1.0
) -> float:
    """G* [Pa]: 1/G* = 2(2 - nu_a)(1 + nu_a)/E_a + 2(2 - nu_b)(1 + nu_b)/E_b  (Mindlin; EDEM)."""
    ea = a.youngs_modulus / softening_a
    eb = b.youngs_modulus / softening_b
    return 1.0 / (
        2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / ea
        + 2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / eb
    )


def edem_beta(restitution: float) -> float:
    """EDEM's damping factor beta = ln e / sqrt(ln^2 e + pi^2) (<= 0). Exact for a linear
    spring-dashpot only; kept for reference and for the ``edem`` convention."""
    if restitution >= 1.0:
        return 0.0
    le = math.log(restitution)
    return le / math.sqrt(le * le + math.pi * math.pi)


# --------------------------------------------------------------------------------------------
# restitution calibration
# --------------------------------------------------------------------------------------------


def hertz_damped_restitution(damping_ratio: float, *, steps: int = 4000) -> float:
    """Restitution of the Hertz-Mindlin normal law with damping ratio zeta (= -beta).

    In units where the impact speed is 1 and delta_s = (v0^2 m*/K)^(2/5), K = 4/3 E* sqrt(R*),
    the law m* d'' = -K d^(3/2) - 2 sqrt(5/6) zeta sqrt(S_n m*) d', S_n = 2 E* sqrt(R* d), becomes
        x'' = -x^(3/2) - sqrt(5) zeta x^(1/4) x',   x(0) = 0, x'(0) = 1,
    so e depends on zeta alone (not on speed, stiffness or mass). The force is clamped at zero
    (no attraction); the contact ends when x returns to 0 and e = -x'(end).
    Integrated with RK4 on a step that scales with the contact duration (error < 1e-6).
    """
    if damping_ratio <= 0.0:
        return 1.0
    c = math.sqrt(5.0) * damping_ratio

    def accel(x: float, v: float) -> float:
        if x <= 0.0:
            return 0.0
        f = x**1.5 + c * x**0.25 * v
        return -max(f, 0.0)

    # undamped duration in these units is 2 * 1.4716 * (5/4)^(2/5) ~ 3.219; damping prolongs it
    h = 3.3 / steps
    x, v, t = 0.0, 1.0, 0.0
    while True:
        k1x, k1v = v, accel(x, v)
        k2x, k2v = v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, accel(x + h * k3x, v + h * k3v)
        xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        t += h
        if xn <= 0.0 and t > h:
            # linear interpolation of the exit velocity at x = 0 (force is ~0 there)
            return -(v + (vn - v) * (x / (x - xn)))
        x, v = xn, vn
        if t > 1e4:
            return 0.0


@functools.lru_cache(maxsize=256)
def calibrated_damping_ratio(restitution: float) -> float:
    """The zeta for which :func:`hertz_damped_restitution` equals ``restitution`` (bisection).

    This makes the simulated coefficient of restitution equal the requested one for every
    speed and stiffness, which EDEM's linear-spring beta does not (it under-damps Hertz).
    The bisection integrates the impact about 35 times in Python (0.3-1 s per restitution),
    so its results are kept on disk as well (:func:`_damping_cache`, keyed by the code of the
    integration): a later process reads the same float back instead of integrating again.
    """
    if restitution >= 1.0:
        return 0.0
    cache = _damping_cache()
    key = repr(float(restitution))
    if key in cache.values:
        return cache.values[key]
    zeta = _bisect_damping_ratio(restitution)
    cache.store(key, zeta)
    return zeta


class _DiskCache:
    """A JSON map of repr(restitution) -> zeta in the cache folder (``WARPSCREW_CACHE_DIR``,
    else ``$XDG_CACHE_HOME/warpscrew``, else ``~/.cache/warpscrew``); the file name carries a
    hash of the integration's code, so a change to it starts a new file. Unreadable or
    unwritable caches are ignored (the value is then computed)."""

    def __init__(self) -> None:
        import hashlib
        import json
        import os

        def code_bytes(code: types.CodeType) -> bytes:  # nested code objects too (accel)
            out = code.co_code
            for c in code.co_consts:
                out += code_bytes(c) if isinstance(c, types.CodeType) else repr(c).encode()
            return out

        tag = hashlib.sha256(
            code_bytes(hertz_damped_restitution.__code__)
            + code_bytes(_bisect_damping_ratio.__code__)
        ).hexdigest()[:16]
        base = os.environ.get("WARPSCREW_CACHE_DIR") or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
            "warpscrew",
        )
        self.path = os.path.join(base, f"damping_ratio_{tag}.json")
        self.values: dict[str, float] = {}
        try:
            with open(self.path) as f:
                data = json.load(f)
            self.values = {
                str(k): float(v) for k, v in data.items() if isinstance(v, float) and v >= 0.0
            }
        except (OSError, ValueError, AttributeError):
            self.values = {}

    def store(self, key: str, value: float) -> None:
        import json
        import os
        import tempfile

        self.values[key] = value
        try:  # merge what other processes stored meanwhile
            with open(self.path) as f:
                stored = json.load(f)
            for k, v in stored.items():
                if isinstance(v, float) and v >= 0.0:
                    self.values.setdefault(str(k), v)
        except (OSError, ValueError, AttributeError):
            pass
        try:
            os.makedirs(os.path.dirname(self.path), exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=os.path.dirname(self.path), suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                json.dump(self.values, f)  # floats by repr: read back bitwise
            os.replace(tmp, self.path)  # atomic: concurrent processes see a whole file
        except OSError:
            pass


@functools.lru_cache(maxsize=1)
def _damping_cache() -> _DiskCache:
    return _DiskCache()


def _bisect_damping_ratio(restitution: float) -> float:
    """:func:`calibrated_damping_ratio`'s bisection, uncached."""
    if restitution >= 1.0:
        return 0.0
    lo, hi = 0.0, 0.5
    while hertz_damped_restitution(hi) > restitution:
        hi *= 2.0
        if hi > 1e3:
            return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if hertz_damped_restitution(mid) > restitution:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10:
            break
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------------------------
# characteristic times
# --------------------------------------------------------------------------------------------


def rayleigh_time(radius: float, material: Material, softening: float = 1.0) -> float:
    """T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766) [s] (Rayleigh wave crossing a particle;
    EDEM / Li et al. 2005)."""
    g = material.shear_modulus / softening
    return (
        math.pi
        * radius
        * math.sqrt(material.density / g)
        / (0.1631 * material.poisson_ratio + 0.8766)
    )


def hertz_contact_time(
    effective_radius: float, effective_mass: float, youngs: float, impact_speed: float
) -> float:
    """Duration of an undamped Hertz impact [s]:
    t_c = 2.9432 (m*^2 / (R* E*^2 v))^(1/5)  (Johnson, Contact Mechanics, 11.2:
    t_c = 2.94 delta_max / v with delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5))."""
    delta_max = (
        15.0 * effective_mass * impact_speed**2 / (16.0 * youngs * math.sqrt(effective_radius))
    ) ** 0.4
    return 2.9432 * delta_max / impact_speed


def hertz_max_overlap(
    effective_radius: float, effective_mass: float, youngs: float, impact_speed: float
) -> float:
    """delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) [m] (undamped Hertz impact)."""
    return (
        15.0 * effective_mass * impact_speed**2 / (16.0 * youngs * math.sqrt(effective_radius))
    ) ** 0.4


# --------------------------------------------------------------------------------------------
# per-pair tables for the device
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairTable:
    """Material-pair properties, (M, M) float arrays indexed by material index.

    youngs E* [Pa], shear G* [Pa], damping zeta [-], friction mu [-], rolling mu_r [-],
    restitution e [-] (the requested value; zeta reproduces it), cohesion gamma [J/m^2] (the
    JKR work of adhesion, kernels/cohesion.py).
    """

    youngs: np.ndarray
    shear: np.ndarray
    damping: np.ndarray
    friction: np.ndarray
    rolling: np.ndarray
    restitution: np.ndarray
    defined: np.ndarray
    cohesion: np.ndarray

    @staticmethod
    def from_scene(scene: Scene, particle_materials: set[str]) -> PairTable:
        mats = scene.materials
        m = len(mats)
        soft = scene.settings.youngs_softening
        shape = (m, m)
        youngs = np.zeros(shape)
        shear = np.zeros(shape)
        damping = np.zeros(shape)
        friction = np.zeros(shape)
        rolling = np.zeros(shape)
        restitution = np.ones(shape)
        defined = np.zeros(shape, dtype=bool)
        cohesion = np.zeros(shape)
        for a in range(m):
            for b in range(m):
                ma, mb = mats[a], mats[b]
                # Softening applies to particle materials only (walls and fibres keep theirs).
                sa = soft if ma.name in particle_materials else 1.0
                sb = soft if mb.name in particle_materials else 1.0
                youngs[a, b] = effective_youngs(ma, mb, sa, sb)
                shear[a, b] = effective_shear(ma, mb, sa, sb)
                key = tuple(sorted((ma.name, mb.name)))
                it = next((i for i in scene.interactions if i.key == key), None)
                if it is None:
                    continue
                defined[a, b] = True
                restitution[a, b] = it.restitution
                damping[a, b] = calibrated_damping_ratio(float(it.restitution))
                friction[a, b] = it.friction
                rolling[a, b] = it.rolling_friction
                cohesion[a, b] = it.cohesion_energy
        return PairTable(youngs, shear, damping, friction, rolling, restitution, defined, cohesion)

    def separation_reach(self, radius: float) -> float:
        """The largest JKR separation |delta_c| = 3/4 (pi^2 gamma^2 R / E*^2)^(1/3) [m] over the
        cohesive pairs for an effective radius ``radius`` [m] (0 without cohesion)."""
        g = self.cohesion[self.cohesion > 0.0]
        if not g.size:
            return 0.0
        e = self.youngs[self.cohesion > 0.0]
        return float((0.75 * np.cbrt((math.pi * g / e) ** 2 * radius)).max())
