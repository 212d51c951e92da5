"""The tangential-rotational step limit (warpscrew.timestep.tangential_limit): the Mindlin
spring of a contact drives the slip s of the contact point, whose inverse mass includes the
sphere's rotation, s'' = -S_t s (1/m + a^2/I) (a = r - delta, I = 2/5 m r^2 for a sphere on a
plane), so

    omega_t^2 = S_t (1/m + a^2/I),  S_t = 8 G* sqrt(R delta),
    xi_t = c_t (1/m + a^2/I) / (2 omega_t),  c_t = 2 sqrt(5/6) zeta sqrt(S_t m),
    dt_tan = (2 / omega_t) (sqrt(1 + xi_t^2) - xi_t)      (Belytschko et al. 2000, Sect. 6.2).

This limit is what made the default screw (starch, e = 0.1) blow up at 0.2 T_R. Here a resting
sphere (static overlap) with a small tangential kick rings down below the limit and grows
above it: the closed form predicts the threshold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from stability_scenes import DENSITY, MASS, POISSON, RADIUS, sphere_on_plane, static_overlap

import warpscrew as ws
from warpscrew.contact import calibrated_damping_ratio, effective_shear
from warpscrew.timestep import tangential_limit

YOUNGS, RESTITUTION, FRICTION, G = 2e7, 0.1, 0.5, 9.81


def closed_form_limit(delta: float) -> float:
    mat = ws.Material("m", YOUNGS, POISSON, DENSITY)
    g_star = effective_shear(mat, mat)
    s_t = 8.0 * g_star * math.sqrt(RADIUS * delta)
    a = RADIUS - delta
    inverse_mass = 1.0 / MASS + a * a / (0.4 * MASS * RADIUS**2)
    omega = math.sqrt(s_t * inverse_mass)
    zeta = calibrated_damping_ratio(RESTITUTION)
    c_t = 2.0 * math.sqrt(5.0 / 6.0) * zeta * math.sqrt(s_t * MASS)
    xi = c_t * inverse_mass / (2.0 * omega)
    return 2.0 / omega * (math.sqrt(1.0 + xi * xi) - xi)


def test_limit_function_is_the_closed_form() -> None:
    delta = static_overlap(YOUNGS, MASS * G)
    mat = ws.Material("m", YOUNGS, POISSON, DENSITY)
    got = tangential_limit(
        effective_shear(mat, mat),
        RADIUS,
        MASS,
        delta,
        calibrated_damping_ratio(RESTITUTION),
        [(MASS, RADIUS)],
    )
    assert got == pytest.approx(closed_form_limit(delta), rel=1e-12)


def test_report_includes_the_limit_and_refuses_above_it() -> None:
    scene = sphere_on_plane(youngs=YOUNGS, restitution=RESTITUTION, friction=FRICTION)
    rep = ws.Simulation(scene).time_step_report
    assert rep.stable_bound <= closed_form_limit(
        # the report plans for the impact overlap at its planned speed (stiffer than resting)
        static_overlap(YOUNGS, MASS * G)
    )
    frictionless = sphere_on_plane(youngs=YOUNGS, restitution=RESTITUTION, friction=0.0)
    # without friction there is no tangential spring, so no such limit
    assert ws.Simulation(frictionless).time_step_report.stable_bound > rep.stable_bound


def tangential_ring(fraction: float) -> tuple[float, float]:
    """Kick a resting sphere sideways (0.1 mm/s, no spin) and step 400 steps at ``fraction``
    of the closed-form limit at its static overlap; max |F_t| over the first 3 and the last
    50 steps."""
    delta = static_overlap(YOUNGS, MASS * G)
    dt = fraction * closed_form_limit(delta)
    scene = sphere_on_plane(
        youngs=YOUNGS,
        restitution=RESTITUTION,
        friction=FRICTION,
        velocity=(1e-4, 0.0, 0.0),
        dt=dt,
        force=True,
    )
    sim = ws.Simulation(scene)
    f = []
    for _ in range(400):
        sim.step(1)
        f.append(abs(float(sim.state.particle_force.numpy()[0, 0])))
    f = np.asarray(f)
    return float(f[:3].max()), float(f[-50:].max())


def test_below_the_limit_the_slip_rings_down() -> None:
    first, last = tangential_ring(0.9)
    assert last < 1e-3 * first


def test_above_the_limit_the_slip_grows() -> None:
    first, last = tangential_ring(1.1)
    # unstable: it grows until Coulomb caps it (mu F_n = 0.5 m g)
    assert last > 10.0 * first
    assert last <= FRICTION * MASS * G * 1.05
