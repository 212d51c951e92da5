"""JKR cohesion (kernels/cohesion.py) against its closed forms (issue 34, item 2).

gamma is the work of adhesion w [J/m^2]. With the contact radius a (Johnson, Kendall & Roberts
1971; Johnson 1985, 5.5):
    delta(a) = a^2 / R - sqrt(2 pi gamma a / E*)
    F(a) = 4 E* a^3 / (3 R) - sqrt(8 pi gamma E* a^3)
    F_po = 3/2 pi gamma R (the least F, at a_po^3 = 9 pi gamma R^2 / (8 E*),
           delta_po = -a_po^2 / (3 R))
    delta_c = -3/4 (pi^2 gamma^2 R / E*^2)^(1/3) (the separation; F(delta_c) = -5/9 F_po)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from warpscrew.kernels.cohesion import JKR_HELD_SPRING, jkr_holds, jkr_normal, jkr_separation

import warpscrew as ws

YOUNGS = 1.0e7  # [Pa] a soft model starch
POISSON = 0.3
DENSITY = 1500.0  # [kg/m^3]
RADIUS = 1.0e-3  # [m]
GAMMA = 0.05  # [J/m^2]
E_STAR = YOUNGS / (2.0 * (1.0 - POISSON**2))  # two like bodies (a wall of the same material)


def jkr_delta(a, r, gamma=GAMMA, e=E_STAR):
    return a * a / r - np.sqrt(2.0 * math.pi * gamma * a / e)


def jkr_force(a, r, gamma=GAMMA, e=E_STAR):
    return 4.0 * e * a**3 / (3.0 * r) - np.sqrt(8.0 * math.pi * gamma * e * a**3)


def pull_off(r, gamma=GAMMA):
    return 1.5 * math.pi * gamma * r


def separation(r, gamma=GAMMA, e=E_STAR):
    return -0.75 * (math.pi**2 * gamma**2 * r / e**2) ** (1.0 / 3.0)


@wp.kernel
def jkr_probe(
    overlap: wp.array(dtype=float),
    held: wp.array(dtype=int),
    radius: float,
    youngs: float,
    gamma: float,
    force: wp.array(dtype=float),
    holds: wp.array(dtype=int),
    limit: wp.array(dtype=float),
):
    """The law's undamped normal force and contact test at each overlap (test only)."""
    k = wp.tid()
    spring = wp.vec3(0.0)
    if held[k] != 0:
        spring = wp.vec3(JKR_HELD_SPRING, 0.0, 0.0)
    fn, _a = jkr_normal(overlap[k], 0.0, radius, 1.0, youngs, 0.0, gamma)
    force[k] = fn
    holds[k] = int(jkr_holds(overlap[k], spring, radius, youngs, gamma))
    limit[k] = jkr_separation(radius, youngs, gamma)


def probe(overlaps, held, r=RADIUS, gamma=GAMMA):
    n = len(overlaps)
    d = wp.array(np.asarray(overlaps, np.float32), dtype=float, device="cpu")
    h = wp.array(np.asarray(held, np.int32), dtype=int, device="cpu")
    f = wp.zeros(n, dtype=float, device="cpu")
    s = wp.zeros(n, dtype=int, device="cpu")
    c = wp.zeros(n, dtype=float, device="cpu")
    wp.launch(jkr_probe, n, inputs=[d, h, r, E_STAR, gamma], outputs=[f, s, c], device="cpu")
    return f.numpy().astype(np.float64), s.numpy(), c.numpy()


def test_force_overlap_curve_is_the_jkr_closed_form():
    # the stable branch a >= a_c, a_c^3 = 9 pi gamma R^2 / (32 E*) (where d delta / da = 0),
    # up to a Hertz-dominated overlap; the kernel is given delta(a) and must return F(a)
    a_c = (9.0 * math.pi * GAMMA * RADIUS**2 / (32.0 * E_STAR)) ** (1.0 / 3.0)
    a = np.linspace(a_c * 1.02, 8.0 * a_c, 200)
    f, _held, _lim = probe(jkr_delta(a, RADIUS), np.ones(len(a)))
    ref = jkr_force(a, RADIUS)
    # float32 overlap and Newton: within 1e-3 of the pull-off force, the curve's scale
    assert np.max(np.abs(f - ref)) < 1e-3 * pull_off(RADIUS)


def test_pull_off_and_separation():
    # the least force over the stable branch is -F_po = -3/2 pi gamma R (load control),
    # at delta_po = -a_po^2 / (3 R); at delta_c the force is -5/9 F_po
    dc = separation(RADIUS)
    d = np.linspace(0.999 * dc, 0.0, 4001)
    f, held, lim = probe(d, np.ones(len(d)))
    assert abs(f.min() + pull_off(RADIUS)) < 1e-4 * pull_off(RADIUS)
    a_po = (9.0 * math.pi * GAMMA * RADIUS**2 / (8.0 * E_STAR)) ** (1.0 / 3.0)
    assert abs(d[np.argmin(f)] - (-(a_po**2) / (3.0 * RADIUS))) < 2e-3 * abs(dc)
    assert abs(lim[0] - dc) < 1e-5 * abs(dc)  # the kernel's delta_c, closed form
    f_c, _h, _l = probe([dc * (1.0 - 1e-4)], [1])
    assert abs(f_c[0] + 5.0 / 9.0 * pull_off(RADIUS)) < 2e-2 * pull_off(RADIUS)
    assert held.all()


def test_hysteresis_forms_at_touch_and_holds_to_the_separation():
    dc = separation(RADIUS)
    d = np.array([1e-9, -1e-9, 0.5 * dc, 1.01 * dc, 0.99 * dc])
    _f, unheld, _l = probe(d, np.zeros(len(d)))
    _f, held, _l = probe(d, np.ones(len(d)))
    assert unheld.tolist() == [1, 0, 0, 0, 0]  # a new contact needs the surfaces to touch
    assert held.tolist() == [1, 1, 1, 0, 1]  # a held one ends below delta_c


def test_zero_gamma_is_hertz():
    d = np.linspace(1e-7, 1e-5, 50)
    f, _h, _l = probe(d, np.ones(len(d)), gamma=0.0)
    ref = 4.0 / 3.0 * E_STAR * math.sqrt(RADIUS) * d**1.5  # Hertz
    assert np.max(np.abs(f / ref - 1.0)) < 1e-5


def sphere_on_plane(*, normal_z: float, z: float, gravity: float, restitution: float = 0.1):
    """A sphere on (normal_z = 1) or under (-1) a plane at z = 0; float64 positions: in float32
    a creep of v dt below half an ulp of z ~ R stalls the sphere where the dashpot still
    pulls (the engine then sits 0.5 % off the static overlap at 1.5e-5 m/s)."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, gravity))
    b.add_material("starch", youngs_modulus=YOUNGS, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction(
        "starch", "starch", restitution=restitution, friction=0.5, cohesion_energy=GAMMA
    )
    b.add_sphere(position=(0.0, 0.0, z), radius=RADIUS, material="starch")
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, normal_z), material="starch")
    return b.build().with_overrides({"settings.precision": "float64"})


def stable_root(force: float) -> float:
    """a on the stable (load-controlled) branch a >= a_po with F(a) = force (bisection)."""
    lo = (9.0 * math.pi * GAMMA * RADIUS**2 / (8.0 * E_STAR)) ** (1.0 / 3.0)
    hi = 100.0 * lo
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if jkr_force(mid, RADIUS) < force else (lo, mid)
    return 0.5 * (lo + hi)


def mass() -> float:
    return DENSITY * 4.0 / 3.0 * math.pi * RADIUS**3


def test_sphere_resting_on_a_plane_has_the_jkr_static_overlap():
    # equilibrium F(a) = m g, delta = delta(a): cohesion pulls it deeper than Hertz's
    # (m g / (4/3 E* sqrt(R)))^(2/3)
    g = 9.81
    a = stable_root(mass() * g)
    expected = jkr_delta(a, RADIUS)
    sim = ws.Simulation(sphere_on_plane(normal_z=1.0, z=RADIUS, gravity=-g), device="cpu")
    sim.run(duration=0.2)  # e = 0.1: settled to rounding
    overlap = RADIUS - float(sim.positions()[0, 2])
    hertz = (mass() * g / (4.0 / 3.0 * E_STAR * math.sqrt(RADIUS))) ** (2.0 / 3.0)
    assert overlap > 2.0 * hertz  # (2.5 x here: the cohesion is what holds it)
    assert abs(overlap / expected - 1.0) < 1e-3


@pytest.mark.parametrize("fraction", [0.95, 1.05])
def test_sphere_hangs_from_a_ceiling_while_its_weight_is_below_the_pull_off(fraction):
    # it hangs exactly while m g < F_po = 3/2 pi gamma R: gravity g = fraction F_po / m.
    # Started at rest at its equilibrium on the stable branch (F(a) = -m g), or, above the
    # pull-off where there is none, at the least force's a_po; the contact held (a sphere
    # brought into contact and loaded slowly is there)
    g = fraction * pull_off(RADIUS) / mass()
    if fraction < 1.0:
        a = stable_root(-mass() * g)
    else:
        a = (9.0 * math.pi * GAMMA * RADIUS**2 / (8.0 * E_STAR)) ** (1.0 / 3.0)
    delta = jkr_delta(a, RADIUS)
    # ceiling z = 0 facing down: overlap = R + z, so the centre sits at z = delta - R
    sim = ws.Simulation(sphere_on_plane(normal_z=-1.0, z=delta - RADIUS, gravity=-g), "cpu")
    sim.state.wall_spring.assign(
        np.array([[JKR_HELD_SPRING, 0.0, 0.0]], np.float32).repeat(
            sim.state.wall_spring.shape[0], 0
        )
    )
    sim._compute_forces(history_dt=0.0)  # the held contact's force at t = 0
    sim.run(duration=0.02)
    z = float(sim.positions()[0, 2])
    held = z > -RADIUS + separation(RADIUS)
    assert held == (fraction < 1.0)
    if held:  # and it rests at the equilibrium overlap
        assert abs((z + RADIUS) / delta - 1.0) < 1e-2


def sticking_speed() -> float:
    """The critical sticking speed of an elastic JKR impact, sphere on a wall (R* = R, m* = m):
    the loading path from touch (delta = 0, where F jumps to -8/9 F_po) to delta_max and back is
    reversible, the neck 0 > delta > delta_c is not (contact ends at delta_c), so
    m v_s^2 / 2 = W = integral from delta_c to 0 of -F d(delta), evaluated on the closed-form
    curve (delta(a), F(a)) from a_c (delta_c) to a_0 (delta = 0, a_0^3 = 2 pi gamma R^2 / E*).
    (Thornton & Ning 1998, Powder Technol. 99:154-162, quote v_s = 1.84 (F_po^5 / (E*^2 R*
    m*^3))^(1/6), which is 1.81 x this for the same loop; docs/cohesion.md.)"""
    a_c = (9.0 * math.pi * GAMMA * RADIUS**2 / (32.0 * E_STAR)) ** (1.0 / 3.0)
    a_0 = (2.0 * math.pi * GAMMA * RADIUS**2 / E_STAR) ** (1.0 / 3.0)
    a = np.linspace(a_c, a_0, 200001)
    work = -np.trapezoid(jkr_force(a, RADIUS), jkr_delta(a, RADIUS))
    return math.sqrt(2.0 * work / mass())


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_critical_sticking_velocity_of_an_elastic_impact(factor):
    # no dashpot (e = 1): only the JKR loop (formed at touch, released at delta_c) dissipates
    v = factor * sticking_speed()
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("starch", youngs_modulus=YOUNGS, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("starch", "starch", restitution=1.0, friction=0.0, cohesion_energy=GAMMA)
    b.add_sphere(
        position=(0.0, 0.0, RADIUS * 1.0001), radius=RADIUS, material="starch", velocity=(0, 0, -v)
    )
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="starch")
    b.set_settings(precision="float64")
    # the neck (0 > delta > delta_c) must be resolved: v dt = |delta_c| / 100
    b.set_time_step(dt=-separation(RADIUS) / (100.0 * v))
    sim = ws.Simulation(b.build(), device="cpu")
    sim.run(duration=2e-3)  # the impact lasts ~0.3 ms
    vz = float(sim.velocities()[0, 2])
    z = float(sim.positions()[0, 2])
    stuck = z - RADIUS < -separation(RADIUS)
    assert stuck == (factor < 1.0), (vz, z - RADIUS)
    if not stuck:
        assert vz > 0.0


def test_neighbour_list_keeps_pairs_within_the_separation():
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("starch", youngs_modulus=YOUNGS, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("starch", "starch", restitution=0.5, friction=0.5, cohesion_energy=GAMMA)
    b.add_sphere(position=(0.0, 0.0, 0.0), radius=RADIUS, material="starch")
    b.add_sphere(position=(0.0, 0.0, 2.0 * RADIUS), radius=RADIUS, material="starch")
    sim = ws.Simulation(b.build(), device="cpu")
    # R* = R / 2 for the pair, R for a wall: the reach takes the larger |delta_c|
    assert sim.list_reach == pytest.approx(sim.skin - separation(RADIUS), rel=1e-9)
    assert sim.cohesion and sim.bonds is None


def test_no_cohesion_builds_the_plain_kernels():
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("glass", youngs_modulus=1e8, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("glass", "glass", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 0.0011), radius=RADIUS, material="glass")
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="glass")
    sim = ws.Simulation(b.build(), device="cpu")
    assert not sim.cohesion and sim.bonds is None and sim.bond_count() == 0
    assert sim.list_reach == sim.skin


def test_cohesion_with_fibres_or_the_ledger_is_refused():
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("starch", youngs_modulus=YOUNGS, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("starch", "starch", restitution=0.5, friction=0.5, cohesion_energy=GAMMA)
    b.add_sphere(position=(0.0, 0.0, 0.0011), radius=RADIUS, material="starch")
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="starch")
    sc = b.build().with_overrides({"settings.energy_ledger": True})
    with pytest.raises(ws.SceneError, match="energy_ledger"):
        ws.Simulation(sc, device="cpu")
    with pytest.raises(ws.SceneError, match="cohesion_energy"):
        b.set_interaction("starch", "starch", restitution=0.5, friction=0.5, cohesion_energy=-1.0)
        b.build()


def test_very_high_surface_energy_impact_stays_bounded():
    # stability at the extreme: gamma = 200 x the tests' (10 J/m^2), a 1 m/s impact at the
    # automatic dt. The attraction can do at most F_po over the attractive branch
    # (delta_c < delta < delta_0, delta_0 = a_0^2 / (3 R) where F = 0, a_0^3 = 9 pi gamma R^2 /
    # (2 E*)), so KE <= KE_0 + F_po (delta_0 - delta_c); the sphere ends stuck
    gamma = 200.0 * GAMMA
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("starch", youngs_modulus=YOUNGS, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("starch", "starch", restitution=0.5, friction=0.5, cohesion_energy=gamma)
    b.add_sphere(
        position=(0.0, 0.0, RADIUS * 1.001), radius=RADIUS, material="starch", velocity=(0, 0, -1)
    )
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="starch")
    b.set_time_step(max_impact_speed=1.0)
    sim = ws.Simulation(b.build(), device="cpu")
    ke0 = sim.kinetic_energy()
    a_0 = (9.0 * math.pi * gamma * RADIUS**2 / (2.0 * E_STAR)) ** (1.0 / 3.0)
    bound = ke0 + pull_off(RADIUS, gamma) * (a_0**2 / (3.0 * RADIUS) - separation(RADIUS, gamma))
    ke_max = ke0
    for _ in range(100):
        sim.step(50)
        ke_max = max(ke_max, sim.kinetic_energy())
        assert np.isfinite(sim.positions()).all()
    assert ke_max <= bound
    assert RADIUS - float(sim.positions()[0, 2]) > separation(RADIUS, gamma)  # stuck


def test_a_surface_energy_beyond_jkr_is_refused():
    # |delta_c| = 3/4 (pi^2 gamma^2 R / E*^2)^(1/3) > R: gamma > (4/3)^(3/2) E* R / pi
    gamma = 1.1 * (4.0 / 3.0) ** 1.5 * E_STAR * RADIUS / math.pi
    sc = sphere_on_plane(normal_z=1.0, z=RADIUS, gravity=-9.81)
    sc = sc.with_overrides({"interactions.starch/starch.cohesion_energy": gamma})
    with pytest.raises(ws.SceneError, match="cohesion_energy"):
        ws.Simulation(sc, device="cpu")


def test_an_unresolved_neck_is_warned(caplog):
    # the automatic dt at 1 m/s crosses |delta_c| (0.55 um here) in far fewer than 10 steps
    sc = sphere_on_plane(normal_z=1.0, z=RADIUS, gravity=-9.81)
    with caplog.at_level("WARNING", logger="warpscrew.bonds"):
        ws.Simulation(sc.with_overrides({"time_step.max_impact_speed": 1.0}), device="cpu")
    assert "JKR neck" in caplog.text
    caplog.clear()
    fine = -separation(RADIUS / 2) / (20.0 * 1.0)  # 20 steps across the pair's neck
    with caplog.at_level("WARNING", logger="warpscrew.bonds"):
        ws.Simulation(
            sc.with_overrides({"time_step.max_impact_speed": 1.0, "time_step.dt": fine}), "cpu"
        )
    assert "JKR neck" not in caplog.text
