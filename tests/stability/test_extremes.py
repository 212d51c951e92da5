"""Extremes of the parameter ranges on tiny scenes: rpm 0-3000, particle E 1 MPa-3.2 GPa,
restitution 0.01 and 1, friction 0 and 2, rolling friction 0 and 0.5, the thinnest and longest
fibres of the paper's ranges, and initial overlaps. Each asserts a closed-form result or a
clear refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from stability_scenes import MASS, POISSON, RADIUS, sphere_on_plane, static_overlap

import warpscrew as ws
from warpscrew.contact import effective_youngs, rayleigh_time
from warpscrew.fibre import FibreSystem
from warpscrew.tradeoff import tiny_screw_scene

G = 9.81


# ---- rpm --------------------------------------------------------------------------------------
@pytest.mark.parametrize("rpm", [0.0, 400.0, 3000.0])
def test_screw_rpm_range(rpm: float) -> None:
    scene = tiny_screw_scene(particles=20, rpm=rpm).with_overrides({"output.every_time": 5e-4})
    sim = ws.Simulation(scene)
    # the dt policy plans for the blade tip: impact speed >= omega D / 2 (Eq. 10, D = 30 mm)
    assert sim.time_step_report.impact_speed >= 2 * math.pi * rpm / 60 * 0.015
    try:
        sim.run(duration=0.003)
    except ws.StabilityError as err:  # allowed only as the tunnelling guard's clear refusal
        assert "tunnelling" in str(err) and "time_step" in str(err)
        return
    assert np.isfinite(sim.positions()).all() and np.isfinite(sim.fibre_nodes()).all()
    s = sim.results.summary()
    assert math.isfinite(s["mean_torque"])
    # particles stay inside the tube (r + rho <= R + a few % of r for the Hertz overlap)
    x = sim.positions()
    rho = np.hypot(x[:, 0], x[:, 1])
    assert (rho + RADIUS <= 0.015 + 0.05 * RADIUS).all()


# ---- stiffness --------------------------------------------------------------------------------
@pytest.mark.parametrize("youngs", [1e6, 2e7, 3.2e9])
def test_stiffness_range_dt_adapts_and_rest_is_kept(youngs: float) -> None:
    sim = ws.Simulation(sphere_on_plane(youngs=youngs))
    mat = ws.Material("m", youngs, POISSON, 1500.0)
    # dt = 0.2 T_R, T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) (slow impacts: not Hertz bound)
    assert sim.dt == pytest.approx(0.2 * rayleigh_time(RADIUS, mat), rel=1e-12)
    sim.step(300)
    delta = static_overlap(youngs, MASS * G)
    z = sim.positions()[0, 2]
    assert np.isfinite(z)
    # it stays at the Hertz static overlap delta = (3 m g / (4 E* sqrt(R)))^(2/3)
    assert RADIUS - z == pytest.approx(delta, rel=0.05)


# ---- restitution ------------------------------------------------------------------------------
def drop_and_bounce(restitution: float, speed: float = 0.5, rayleigh_fraction: float = 0.2):
    """Zero gravity, sphere at v0 towards the plane: returns (v_out / v_in, sim)."""
    sim = ws.Simulation(
        sphere_on_plane(
            restitution=restitution,
            friction=0.0,
            gravity=(0, 0, 0),
            height=RADIUS * 1.001,
            velocity=(0, 0, -speed),
            rayleigh_fraction=rayleigh_fraction,
        )
    )
    started = False
    for _ in range(200000):
        sim.step(1)
        if sim.contact_count():
            started = True
        elif started:
            break
    return float(sim.velocities()[0, 2]) / speed, sim


def test_restitution_one_conserves_energy() -> None:
    ratio, sim = drop_and_bounce(1.0)
    # e = 1, no friction: v_out = v_in (measured error at the default 0.2 T_R: < 1e-4)
    assert ratio == pytest.approx(1.0, abs=1e-3)
    assert sim.angular_velocities()[0] == pytest.approx([0, 0, 0], abs=1e-9)


def test_restitution_001_matches_at_a_fine_step() -> None:
    """e = 0.01 needs the damping ratio zeta = 4.8 (overdamped); at 0.01 T_R (~360 steps per
    Hertz time) v_out / v_in = 0.01 (measured 0.0098)."""
    ratio, _ = drop_and_bounce(0.01, rayleigh_fraction=0.01)
    assert ratio == pytest.approx(0.01, abs=5e-4)


@pytest.mark.parametrize("restitution", [0.01, 0.1, 0.3])
def test_restitution_matches_at_the_default_step(restitution: float) -> None:
    """The default dt keeps every damped pair's restitution within the policy's tolerance
    (time_step.restitution_tolerance = 5 % relative; warpscrew/timestep.py). Before the policy
    knew the damping, 0.2 T_R gave 0.19 for e = 0.01 (0.999 of the damping limit) and 0.092
    for e = 0.1. Measured now: 0.00954, 0.0953, 0.2954."""
    ratio, sim = drop_and_bounce(restitution)
    assert sim.time_step_report.restitution_step == sim.dt
    assert ratio == pytest.approx(restitution, rel=0.05)  # e = 0.01: abs 5e-4 as before


# ---- friction ---------------------------------------------------------------------------------
@pytest.mark.parametrize("mu", [0.0, 2.0])
def test_friction_range_slide_to_roll(mu: float) -> None:
    """Slide-to-roll: with mu > 0 rolling starts at t* = 2 v0 / (7 mu g) at v = 5 v0 / 7;
    with mu = 0 the sphere slides on at v0 without spin."""
    v0 = 0.5
    sim = ws.Simulation(sphere_on_plane(friction=mu, velocity=(v0, 0, 0)))
    t_end = 0.02 if mu == 0 else 3 * 2 * v0 / (7 * mu * G)
    sim.run(duration=t_end)
    v, w = sim.velocities()[0, 0], sim.angular_velocities()[0, 1]
    if mu == 0:
        assert v == pytest.approx(v0, rel=1e-5) and abs(w) < 1e-6
    else:
        assert v == pytest.approx(5 * v0 / 7, rel=0.01)
        assert w * RADIUS == pytest.approx(v, rel=0.01)  # rolling without slip


# ---- rolling friction -------------------------------------------------------------------------
SLOPE = math.radians(20.0)


def on_slope(rolling: float) -> ws.Simulation:
    g = (G * math.sin(SLOPE), 0.0, -G * math.cos(SLOPE))  # the plane tilted by 20 deg
    return ws.Simulation(sphere_on_plane(friction=0.7, rolling=rolling, gravity=g))


def test_rolling_resistance_holds_the_sphere_on_a_slope() -> None:
    """EDEM type A: M_r = mu_r F_n R holds a sphere on a slope when tan(theta) <= mu_r
    (friction mu >= tan(theta) keeps it from sliding): tan 20 deg = 0.364 < 0.5."""
    sim = on_slope(0.5)
    sim.run(duration=0.02)
    x1 = sim.positions()[0].copy()
    sim.run(duration=0.1)
    creep = np.linalg.norm(sim.positions()[0] - x1)
    # no creep: < 1e-9 m in 0.1 s (the static tangential spring deflection is ~1e-7 m)
    assert creep < 1e-9
    assert np.linalg.norm(sim.velocities()[0]) < 1e-6


def test_no_rolling_resistance_rolls_down() -> None:
    """mu_r = 0: rolling without slip, a = 5/7 g sin(theta), x = a t^2 / 2."""
    sim = on_slope(0.0)
    t = 0.05
    sim.run(duration=t)
    a = 5.0 / 7.0 * G * math.sin(SLOPE)
    assert sim.positions()[0, 0] == pytest.approx(0.5 * a * sim.time**2, rel=0.01)


# ---- fibres at the ends of the paper's ranges -------------------------------------------------
NYLON = ws.Material("nylon66", 3.2e9, 0.28, 1130.0)


@pytest.mark.parametrize("diameter", [0.5e-3, 2.5e-3])
def test_thin_and_thick_long_fibre_builds_and_sags_boundedly(
    diameter: float, record_property
) -> None:
    """l = 39 mm cantilever under gravity, 8 segments, 5 % damping, from rest straight: the
    stable_dt is finite, and the dynamic tip sag stays below twice the static one,
    w = q L^4 / (8 E I) (a suddenly applied load overshoots at most 2x, undamped)."""
    length = 0.039
    fs = FibreSystem.from_fibres(
        [ws.Fibre((0, 0, 0), (1, 0, 0), length, diameter, "nylon66", segments=8, damping=0.05)],
        {"nylon66": NYLON},
        device="cpu",
        settings=ws.Settings(),
        gravity=(0, 0, -G),
    )
    dt = fs.stable_dt()
    record_property("stable_dt", dt)
    assert 0 < dt < 1e-3 and math.isfinite(dt)
    area, inertia = math.pi * diameter**2 / 4, math.pi * diameter**4 / 64
    w_static = NYLON.density * area * G * length**4 / (8 * NYLON.youngs_modulus * inertia)
    # a quarter period of the first mode, omega_1 = 1.8751^2 / L^2 sqrt(E I / (rho A))
    omega1 = (
        1.8751**2 / length**2 * math.sqrt(NYLON.youngs_modulus * inertia / (NYLON.density * area))
    )
    steps = int(math.ceil(2 * math.pi / omega1 / dt))  # one full period: passes the peak
    sag = []
    for _ in range(20):
        fs.advance(dt, max(1, steps // 20))
        sag.append(-fs.nodes()[0, -1, 2])
    assert np.isfinite(fs.nodes()).all()
    assert 0 < max(sag) <= 2.0 * w_static * 1.05


def test_thinnest_longest_fibres_in_a_screw() -> None:
    """d_s = 0.5 mm, l = 39 mm in a 100 mm tube (38 mm clearance: 1 mm interference)."""
    b = ws.SceneBuilder()
    base = tiny_screw_scene(particles=0)
    for m in base.materials:
        b.add_material(
            m.name,
            youngs_modulus=m.youngs_modulus,
            poisson_ratio=m.poisson_ratio,
            density=m.density,
        )
    for it in base.interactions:
        b.set_interaction(
            it.material_a,
            it.material_b,
            restitution=it.restitution,
            friction=it.friction,
            rolling_friction=it.rolling_friction,
        )
    b.add_screw(
        tube_diameter=0.100,
        shaft_diameter=0.024,
        length=0.11,
        fibre_diameter=0.5e-3,
        fibre_length=0.039,
        fibre_gap=0.012,
        fibre_segments=6,
    )
    b.add_fill(count=10, radius=0.0015, material="starch", region="screw", seed=1)
    b.set_output(every_time=5e-4)
    sim = ws.Simulation(b.build())
    dt_fibre = sim.fibres.system.stable_dt()
    assert 0 < dt_fibre < sim.dt
    sim.run(duration=0.002)
    assert np.isfinite(sim.fibre_nodes()).all() and np.isfinite(sim.positions()).all()
    assert math.isfinite(sim.results.summary()["mean_torque"])


# ---- initial overlaps -------------------------------------------------------------------------
def overlapping_pair(fraction: float, restitution: float = 1.0) -> ws.Scene:
    """Two spheres at rest whose overlap is ``fraction`` of the radius, no gravity/friction."""
    b = ws.SceneBuilder(gravity=(0, 0, 0))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=POISSON, density=1500.0)
    b.set_interaction("m", "m", restitution=restitution, friction=0.0)
    half = RADIUS * (1 - fraction / 2)
    b.add_sphere(position=(0, 0, half), radius=RADIUS, material="m")
    b.add_sphere(position=(0, 0, -half), radius=RADIUS, material="m")
    return b.build()


def separation_speed(fraction: float) -> float:
    """Hertz energy U = 8/15 E* sqrt(R*) delta^(5/2), R* = R/2, shared by two equal masses:
    each leaves at v = sqrt(U / m) (e = 1)."""
    mat = ws.Material("m", 2e7, POISSON, 1500.0)
    delta = fraction * RADIUS
    u = 8 / 15 * effective_youngs(mat, mat) * math.sqrt(RADIUS / 2) * delta**2.5
    return math.sqrt(u / MASS)


def push_apart(sim: ws.Simulation) -> float:
    for _ in range(20000):
        sim.step(1)
        if not sim.contact_count():
            break
    assert not sim.contact_count()
    v = sim.velocities()
    assert np.isfinite(v).all()
    return float(np.linalg.norm(v, axis=1).max())


def test_allowed_overlap_pushes_apart_at_the_hertz_speed() -> None:
    sim = ws.Simulation(overlapping_pair(0.05))
    assert push_apart(sim) == pytest.approx(separation_speed(0.05), rel=0.01)


def test_twenty_percent_overlap_is_refused_clearly() -> None:
    with pytest.raises(ws.SceneError, match=r"spheres 0 and 1.*initial overlaps of at most"):
        ws.Simulation(overlapping_pair(0.2))


def test_twenty_percent_overlap_pushes_apart_boundedly_when_let_through(monkeypatch) -> None:
    """With the preflight check bypassed the engine still resolves a 20 % overlap without
    blow-up: the speed is bounded by the stored Hertz energy (e = 1: equal to it; e = 0.3:
    below it)."""
    from warpscrew import preflight

    monkeypatch.setattr(preflight, "check_overlaps", lambda *a, **k: None)
    v_max = separation_speed(0.2)
    assert push_apart(ws.Simulation(overlapping_pair(0.2))) == pytest.approx(v_max, rel=0.01)
    assert 0 < push_apart(ws.Simulation(overlapping_pair(0.2, restitution=0.3))) < v_max
