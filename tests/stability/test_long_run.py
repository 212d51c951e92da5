"""A long run of an elastic bouncing sphere (e = 1, no friction) keeps its energy: velocity
Verlet is symplectic, so the energy error stays bounded instead of drifting.

E = 1/2 m v^2 + m g (z - R) is measured between contacts (no elastic energy stored); the drop
height is 2 mm above the plane, so a bounce lasts 2 sqrt(2 h / g) = 40 ms ~ 2900 steps of the
default dt (0.2 T_R = 1.4e-5 s for starch, E = 20 MPa) and 1e5 steps hold ~35 impacts.
"""

from __future__ import annotations

import numpy as np
import pytest
from stability_scenes import MASS, RADIUS, sphere_on_plane

import warpscrew as ws

G = 9.81
DROP = 0.002  # [m] above the touching height


def energy_drift(steps: int, chunk: int = 50) -> tuple[float, int]:
    """Largest |E - E0| / E0 over the run, sampled every ``chunk`` steps out of contact, and
    the number of impacts."""
    sim = ws.Simulation(sphere_on_plane(restitution=1.0, friction=0.0, height=RADIUS + DROP))
    e0 = MASS * G * DROP
    worst = 0.0
    impacts = 0
    touching = False
    for _ in range(steps // chunk):
        sim.step(chunk)
        now = bool(sim.contact_count())
        impacts += int(now and not touching)
        touching = now
        if not now:
            z = sim.positions()[0, 2]
            v = sim.velocities()[0]
            e = 0.5 * MASS * float(v @ v) + MASS * G * (z - RADIUS)
            worst = max(worst, abs(e - e0) / e0)
    assert np.isfinite(sim.positions()).all()
    return worst, impacts


# Stated bound. Each impact at the default dt (~18 steps per Hertz contact) changes the energy
# by ~1e-3 with a random sign (the contact starts between steps); velocity Verlet has no
# secular drift, so after N impacts the error is a random walk ~1e-3 sqrt(N). Measured
# (1e4, 3e4, 1e5 steps): 1.8e-3, 1.9e-3, 3.8e-3. Bound: 3e-3 sqrt(N_impacts) with N >= 1,
# i.e. 1e-2 for the ~35 impacts of 1e5 steps and 6e-2 for the ~350 of 1e6.


def test_energy_bounded_over_1e5_steps() -> None:
    worst, impacts = energy_drift(100_000)
    assert impacts >= 10  # sampled every 50 steps: short contacts between samples are missed
    assert worst < 1e-2


@pytest.mark.slow
def test_energy_bounded_over_1e6_steps() -> None:
    worst, impacts = energy_drift(1_000_000)
    assert impacts >= 100
    assert worst < 6e-2


def test_device_time_keeps_step_count_times_dt() -> None:
    """The device's time (ramps, the rigid helicoid's angle) after n steps is n dt. Closed
    form: t_n = n dt; a float64 sum of n = 20 000 equal terms is within n * 2^-52 t_n of it,
    i.e. 4.4e-12 relative. (The float32 sum it replaces ran 0.2 % ahead by 2 s: each add of
    dt to a t of the same binade rounds the same way.)"""
    sim = ws.Simulation(sphere_on_plane(restitution=0.5, friction=0.5, height=RADIUS + DROP))
    n = 20_000
    sim.step(n)
    device_time = float(sim.state.time.numpy()[0])
    assert sim.time == n * sim.dt
    assert abs(device_time - n * sim.dt) <= n * 2.0**-52 * n * sim.dt
