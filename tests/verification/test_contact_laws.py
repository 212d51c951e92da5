"""Verification of the particle engine against closed forms (issue 2, point 6).

Conventions under test: the normal force is clamped at zero (no attraction), so a contact ends
when the overlap returns to zero; the restitution is v_out / v_in at separation, and the damping
ratio is calibrated so that this equals the requested e (warpscrew.contact).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.contact import effective_youngs, hertz_contact_time, hertz_max_overlap

RADIUS = 0.001
DENSITY = 2500.0


def one_sphere_scene(
    *,
    youngs: float,
    speed: float,
    restitution: float = 1.0,
    friction: float = 0.0,
    rolling: float = 0.0,
    gravity=(0.0, 0.0, 0.0),
    velocity=None,
    pair: bool = False,
    dt: float | None = None,
    rayleigh_fraction: float = 0.05,
) -> ws.Scene:
    b = ws.SceneBuilder(gravity=gravity)
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction(
        "m", "m", restitution=restitution, friction=friction, rolling_friction=rolling
    )
    v = velocity if velocity is not None else (0.0, 0.0, -speed)
    if pair:
        b.add_sphere(
            position=(0, 0, RADIUS * 1.0001), radius=RADIUS, material="m", velocity=(0, 0, -speed)
        )
        b.add_sphere(
            position=(0, 0, -RADIUS * 1.0001), radius=RADIUS, material="m", velocity=(0, 0, speed)
        )
    else:
        b.add_sphere(position=(0, 0, RADIUS * 1.0001), radius=RADIUS, material="m", velocity=v)
        b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m")
    b.set_time_step(dt=dt, rayleigh_fraction=rayleigh_fraction, max_impact_speed=max(speed, 1e-3))
    return b.build()


def impact(sim: ws.Simulation, pair: bool):
    """Step through one impact; return (max overlap, max force, duration, exit speed)."""
    max_overlap = 0.0
    max_force = 0.0
    steps_in_contact = 0
    started = False
    for _ in range(200000):
        sim.step(1)
        x = sim.positions()
        overlap = (2 * RADIUS - (x[0, 2] - x[1, 2])) if pair else RADIUS - x[0, 2]
        if overlap > 0:
            started = True
            steps_in_contact += 1
            max_overlap = max(max_overlap, overlap)
            max_force = max(max_force, float(np.abs(sim.state.particle_force.numpy()[0, 2])))
        elif started:
            break
    return max_overlap, max_force, steps_in_contact * sim.dt, abs(sim.velocities()[0, 2])


@pytest.mark.parametrize("pair", [False, True], ids=["sphere-plane", "sphere-sphere"])
@pytest.mark.parametrize("youngs,speed", [(5e6, 0.2), (5e6, 1.0), (1e8, 0.5), (3.2e9, 0.3)])
def test_hertz_impact(pair: bool, youngs: float, speed: float) -> None:
    mat = ws.Material("m", youngs, 0.3, DENSITY)
    e_star = effective_youngs(mat, mat)
    m = DENSITY * 4 / 3 * math.pi * RADIUS**3
    # sphere-plane: R* = R, m* = m, v = v0; two spheres: R* = R/2, m* = m/2, v = 2 v0
    r_star, m_star, v = (RADIUS / 2, m / 2, 2 * speed) if pair else (RADIUS, m, speed)
    # Hertz (Johnson 1985, 11.2): delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5),
    # F_max = 4/3 E* sqrt(R*) delta_max^(3/2), t_c = 2.9432 delta_max / v
    delta_max = hertz_max_overlap(r_star, m_star, e_star, v)
    force_max = 4 / 3 * e_star * math.sqrt(r_star) * delta_max**1.5
    t_c = hertz_contact_time(r_star, m_star, e_star, v)
    dt = t_c / 400
    sim = ws.Simulation(one_sphere_scene(youngs=youngs, speed=speed, pair=pair, dt=dt))
    overlap, force, duration, exit_speed = impact(sim, pair)
    assert overlap == pytest.approx(delta_max, rel=0.01)
    assert force == pytest.approx(force_max, rel=0.01)
    assert duration == pytest.approx(t_c, rel=0.01)
    assert exit_speed == pytest.approx(speed, rel=0.01)  # e = 1: elastic


@pytest.mark.parametrize("restitution", [0.1, 0.3, 0.5, 0.7, 0.9, 1.0])
def test_restitution_recovered(restitution: float) -> None:
    """e = v_out / v_in at separation equals the requested e (calibrated damping), for two
    speeds and stiffnesses (the Hertz-damped law's e is speed independent)."""
    for youngs, speed in ((5e6, 0.5), (1e8, 2.0)):
        mat = ws.Material("m", youngs, 0.3, DENSITY)
        m = DENSITY * 4 / 3 * math.pi * RADIUS**3
        t_c = hertz_contact_time(RADIUS, m, effective_youngs(mat, mat), speed)
        sim = ws.Simulation(
            one_sphere_scene(youngs=youngs, speed=speed, restitution=restitution, dt=t_c / 800)
        )
        *_, exit_speed = impact(sim, False)
        assert exit_speed / speed == pytest.approx(restitution, rel=0.01)


def test_sliding_to_rolling() -> None:
    """A sphere launched without spin slides, then rolls: Coulomb friction mu m g decelerates
    it while spinning it up, rolling starts at t* = 2 v0 / (7 mu g) with v = 5 v0 / 7."""
    mu, g, v0 = 0.3, 9.81, 0.5
    # rest the sphere at its static overlap: delta = (3 m g / (4 E* sqrt(R)))^(2/3)
    youngs = 5e7
    mat = ws.Material("m", youngs, 0.3, DENSITY)
    m = DENSITY * 4 / 3 * math.pi * RADIUS**3
    delta = (3 * m * g / (4 * effective_youngs(mat, mat) * math.sqrt(RADIUS))) ** (2 / 3)
    b = ws.SceneBuilder(gravity=(0, 0, -g))
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("m", "m", restitution=0.5, friction=mu)
    b.add_sphere(position=(0, 0, RADIUS - delta), radius=RADIUS, material="m", velocity=(v0, 0, 0))
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m")
    b.set_time_step(rayleigh_fraction=0.2)
    sim = ws.Simulation(b.build())
    t_star = 2 * v0 / (7 * mu * g)
    slip = []
    times = []
    while sim.time < 1.5 * t_star:
        sim.step(20)
        v = sim.velocities()[0, 0]
        w = sim.angular_velocities()[0, 1]
        slip.append(v - w * RADIUS)
        times.append(sim.time)
    slip = np.array(slip)
    times = np.array(times)
    rolling_from = times[np.argmax(np.abs(slip) < 1e-3 * v0)]
    assert rolling_from == pytest.approx(t_star, rel=0.01)
    assert sim.velocities()[0, 0] == pytest.approx(5 * v0 / 7, rel=0.01)


def test_energy_conserved_over_1000_elastic_collisions() -> None:
    """e = 1, no friction, no gravity: spheres in a closed box; the total kinetic energy after
    >= 1000 collisions equals the initial one to 1e-4 (relative), measured between contacts."""
    rng = np.random.default_rng(3)
    b = ws.SceneBuilder(gravity=(0, 0, 0))
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("m", "m", restitution=1.0, friction=0.0)
    side = 0.012
    b.add_box(lo=(0, 0, 0), hi=(side, side, side), material="m", top=True)
    grid = np.stack(np.meshgrid(*[np.linspace(0.002, side - 0.002, 3)] * 3), -1).reshape(-1, 3)
    for p in grid:
        b.add_sphere(
            position=tuple(p), radius=RADIUS, material="m", velocity=tuple(rng.normal(0, 0.5, 3))
        )
    # the Verlet energy error of a Hertz impact (onset between steps, float32 state) is a
    # random walk of ~1e-5 per 1000 collisions at 0.02 T_R and ~2e-4 at 0.1 T_R (measured)
    b.set_time_step(rayleigh_fraction=0.02, max_impact_speed=2.0)
    sim = ws.Simulation(b.build())
    e0 = sim.kinetic_energy()
    collisions = 0
    in_contact = np.zeros(0)
    while collisions < 1000:
        sim.step(5)
        c = sim.state.particle_contacts.numpy()
        now = c > 0
        if in_contact.size:
            collisions += int(np.sum(now & ~in_contact))
        in_contact = now
    while sim.contact_count():
        sim.step(1)
    assert sim.kinetic_energy() == pytest.approx(e0, rel=1e-4)


def test_tangential_oscillation_traces_the_mindlin_line() -> None:
    """Tangential history where it matters: a sphere resting on a plane under gravity is given a
    small tangential velocity v0 (no spin). The Mindlin spring at its contact point then carries
    an elastic oscillation with no sliding (|F_t| < mu F_n):

    with s the tangential displacement of the contact point, s' = v_x - a w_y (a = R - delta),
      m v_x' = F_t,  I w_y' = -a F_t,  F_t = -k_t s,  k_t = 8 G* sqrt(R delta)   (Mindlin; EDEM)
    so s'' = -omega_t^2 s with omega_t^2 = k_t (1/m + a^2/I), I = 2/5 m R^2, and
      s(t) = (v0 / omega_t) sin(omega_t t),  F_t(t) = -k_t s(t).
    The run checks F_t = -k_t s along the whole history (the force-displacement line), the
    period 2 pi / omega_t, and no loss of amplitude over 10 cycles (elastic, no slip)."""
    g, mu, youngs, v0 = 9.81, 0.5, 5e6, 1.0e-3
    mat = ws.Material("m", youngs, 0.3, DENSITY)
    m = DENSITY * 4 / 3 * math.pi * RADIUS**3
    e_star = effective_youngs(mat, mat)
    g_star = 1.0 / (4.0 * (2.0 - 0.3) * (1.0 + 0.3) / youngs)  # 1/G* = 2 * 2(2-nu)(1+nu)/E
    # static overlap: m g = 4/3 E* sqrt(R) delta^(3/2)
    delta = (3 * m * g / (4 * e_star * math.sqrt(RADIUS))) ** (2 / 3)
    k_t = 8.0 * g_star * math.sqrt(RADIUS * delta)
    arm = RADIUS - delta
    inertia = 0.4 * m * RADIUS**2
    omega_t = math.sqrt(k_t * (1.0 / m + arm**2 / inertia))
    f_max = k_t * v0 / omega_t
    assert f_max < 0.5 * mu * m * g  # the chosen v0 keeps the contact well inside Coulomb

    b = ws.SceneBuilder(gravity=(0, 0, -g))
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("m", "m", restitution=1.0, friction=mu)
    b.add_sphere(position=(0, 0, RADIUS - delta), radius=RADIUS, material="m", velocity=(v0, 0, 0))
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m")
    b.set_time_step(rayleigh_fraction=0.05)
    sim = ws.Simulation(b.build())
    period = 2 * math.pi / omega_t
    steps = int(math.ceil(10 * period / sim.dt))
    x0 = float(sim.positions()[0, 0])
    times, force, x, w = [], [], [], []
    for _ in range(steps):
        sim.step(1)
        times.append(sim.time)
        force.append(float(sim.state.particle_force.numpy()[0, 0]))
        x.append(float(sim.positions()[0, 0]) - x0)
        w.append(float(sim.angular_velocities()[0, 1]))
    times, force, x, w = map(np.asarray, (times, force, x, w))
    # rotation angle by the trapezoid rule (w starts at 0); s = x - a theta
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * sim.dt)])
    theta += 0.5 * w[0] * sim.dt
    s = x - arm * theta
    # the force-displacement line: F_t = -k_t s, slope within 1 %, residual < 1 % of F_max
    slope = -float(np.dot(force, s) / np.dot(s, s))
    assert slope == pytest.approx(k_t, rel=0.01)
    assert np.max(np.abs(force + k_t * s)) < 0.01 * f_max
    # no sliding: |F_t| < mu F_n throughout; amplitude F_max kept over 10 cycles (elastic)
    assert np.max(np.abs(force)) < mu * m * g
    first, last = force[times < period], force[times > 9 * period]
    assert np.max(np.abs(first)) == pytest.approx(f_max, rel=0.01)
    assert np.max(np.abs(last)) == pytest.approx(f_max, rel=0.01)
    # period from the zero crossings of F_t (half a period apart)
    crossings = times[1:][np.signbit(force[1:]) != np.signbit(force[:-1])]
    measured = 2 * float(np.mean(np.diff(crossings)))
    assert measured == pytest.approx(period, rel=0.01)
