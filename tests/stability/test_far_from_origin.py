"""float32 state far from the origin (a long conveyor): what the position rounding does.

Two measurable effects, both from the float32 spacing ulp(X) of a coordinate X along which
things happen (ulp = 2^-22 m at 2 m, 2^-24 m at 0.5 m):

* a slow particle freezes: velocity Verlet moves x by dt (v + g dt/2); an increment below
  ulp/2 rounds away, so a particle slower than ulp(X) / (2 dt) does not move at all;
* a resting contact cannot represent its overlap when the Hertz static overlap
  delta = (3 m g / (4 E* sqrt(R)))^(2/3) is not >> ulp(X): the force then jumps between
  quantisation levels F(k ulp), i.e. by multiples of (ulp / delta)^(3/2) m g.

Measured numbers (docs/tradeoff.md): starch (E = 20 MPa, delta = 0.52 um) keeps its resting
force to 1e-6 m g up to 2 m; a nylon-stiff particle (E = 3.2 GPa, delta = 18 nm) has
fluctuations of ~6 m g (peaks 50 m g) at 0.5 m from the origin, where delta / ulp = 0.3.

``settings.precision = "float64"`` (float64 positions, the differences taken in float64:
kernels/precision.py) removes both: the last two tests; tests/stability/test_float64.py has
the rest of the float64 checks.
"""

from __future__ import annotations

import numpy as np
import pytest
from stability_scenes import MASS, RADIUS, sphere_on_plane, static_overlap

import warpscrew as ws

G = 9.81


def free_fall(z0: float, steps: int, dt: float = 1e-5, overrides: dict | None = None) -> float:
    b = ws.SceneBuilder(gravity=(0, 0, -G))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, z0), radius=RADIUS, material="m")
    b.set_time_step(dt=dt)
    sim = ws.Simulation(b.build().with_overrides(overrides or {}))
    sim.step(steps)
    return z0 - float(sim.positions()[0, 2])


def test_slow_particle_freezes_far_from_origin() -> None:
    """From rest, step n moves (n + 1/2) g dt^2; with dt = 1e-5 s this is < ulp(2.5 m)/2 =
    1.19e-7 m for n < 121, so at z = 2.5 m the sphere does not move in 100 steps, while at
    z = 1 mm it falls g t^2 / 2 = 4.9 um (t = 1 ms)."""
    steps, dt = 100, 1e-5
    assert free_fall(2.5, steps, dt) == 0.0
    assert free_fall(1e-3, steps, dt) == pytest.approx(0.5 * G * (steps * dt) ** 2, rel=2e-3)


def resting_force(youngs: float, z: float, overrides: dict | None = None) -> np.ndarray:
    """Contact force on a sphere resting at its static overlap on a plane at height z [m],
    sampled over steps 1000-3000, in units of m g."""
    scene = sphere_on_plane(youngs=youngs, offset=(0.0, 0.0, z))
    sim = ws.Simulation(scene.with_overrides(overrides or {}))
    sim.step(1000)
    f = []
    for _ in range(2000):
        sim.step(1)
        f.append(float(sim.state.particle_force.numpy()[0, 2]))
    return np.asarray(f) / (MASS * G)


def test_soft_particle_keeps_its_resting_force_at_2m() -> None:
    # starch: delta / ulp(2 m) = 0.52 um / 0.24 um = 2.2; measured std ~1e-7, mean error 5e-7
    f = resting_force(2e7, 2.0)
    assert np.std(f) < 1e-5 and abs(np.mean(f) - 1.0) < 1e-5


def test_stiff_particle_resting_force_exact_at_origin() -> None:
    # E = 3.2 GPa at z ~ 1.5 mm: delta / ulp = 18 nm / 0.12 nm = 150
    f = resting_force(3.2e9, 0.0)
    assert np.std(f) < 1e-5 and abs(np.mean(f) - 1.0) < 1e-5


def test_stiff_particle_resting_force_is_noise_at_half_a_metre() -> None:
    """delta / ulp(0.5 m) = 18 nm / 60 nm = 0.3: one ulp of overlap already carries
    (1 / 0.3)^(3/2) = 6 m g, so the force is quantisation noise of order m g."""
    delta = static_overlap(3.2e9, MASS * G)
    ulp = float(np.spacing(np.float32(0.5)))
    assert delta / ulp < 1.0
    f = resting_force(3.2e9, 0.5)
    assert np.std(f) > 1.0  # measured 5.9 m g, peaks 51 m g
    assert np.isfinite(f).all()


def test_float64_fixes_the_stiff_particle_at_half_a_metre() -> None:
    """The resting force is the weight, F = m g, to the bounds of the float32 run at the origin
    (measured in float64 at 0.5 m: mean error 1e-7, std 1e-7 m g; float32 there: std 5.9 m g)."""
    f = resting_force(3.2e9, 0.5, {"settings.precision": "float64"})
    assert np.std(f) < 1e-5 and abs(np.mean(f) - 1.0) < 1e-5


def test_float64_slow_particle_falls_far_from_origin() -> None:
    """Velocity Verlet is exact for a constant force: from rest, z0 - z = g t^2 / 2 = 4.905 um
    after t = 100 dt = 1 ms, at z = 2.5 m as at 1 mm (float32 at 2.5 m: 0, the first test).
    What is left is float32 rounding of the velocity and of g (measured 5.4e-7 relative)."""
    steps, dt = 100, 1e-5
    fall = free_fall(2.5, steps, dt, {"settings.precision": "float64"})
    assert fall == pytest.approx(0.5 * G * (steps * dt) ** 2, rel=1e-5)


def test_preflight_warns_when_float32_cannot_hold_the_resting_contact(caplog) -> None:
    """The preflight's advisory: delta / ulp(X) < 1 in float32 (the stiff sphere at 0.5 m:
    18 nm / 60 nm = 0.3) logs a warning naming settings.precision; float64, or the soft sphere
    at 2 m (delta / ulp = 2.2), does not."""
    import logging

    from warpscrew.preflight import static_overlap_to_ulp

    def warned(youngs: float, z: float, overrides: dict) -> bool:
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="warpscrew.preflight"):
            sim = ws.Simulation(
                sphere_on_plane(youngs=youngs, offset=(0.0, 0.0, z)).with_overrides(overrides)
            )
        if overrides == {}:
            ratio, _ = static_overlap_to_ulp(sim)
            x = float(sim.positions()[0, 2])
            expected = static_overlap(youngs, MASS * G) / float(np.spacing(np.float32(x)))
            assert ratio == pytest.approx(expected, rel=1e-6)
        return "settings.precision = 'float64'" in caplog.text

    assert warned(3.2e9, 0.5, {})
    assert not warned(3.2e9, 0.5, {"settings.precision": "float64"})
    assert not warned(2e7, 2.0, {})
