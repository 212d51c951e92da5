"""Time steps from 0.01 of the stable bound to beyond it: refused above the bound unless forced;
forced, the blow-up is stopped by the run-time guard with a clear message, never written out
as NaN (the results end at the last good frame)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from stability_scenes import DENSITY, MASS, POISSON, RADIUS, sphere_on_plane

import warpscrew as ws
from warpscrew.contact import calibrated_damping_ratio, effective_youngs

pytestmark = pytest.mark.filterwarnings("ignore")


def bound_of(**kw) -> float:
    return ws.Simulation(sphere_on_plane(**kw)).time_step_report.stable_bound


@pytest.mark.parametrize("fraction", [0.01, 0.1, 0.5, 1.0])
def test_at_or_below_bound_runs_and_rests(fraction: float) -> None:
    bound = bound_of()
    sim = ws.Simulation(sphere_on_plane(dt=fraction * bound))
    sim.run(duration=200 * bound)
    x = sim.positions()
    assert np.isfinite(x).all() and np.isfinite(sim.velocities()).all()
    # resting sphere: it stays within one static overlap of where it started (< 1 um here)
    assert abs(x[0, 2] - sim.model.init.position[0, 2]) < 1e-6


@pytest.mark.parametrize("fraction", [1.01, 2.0, 50.0])
def test_above_bound_refused_unless_forced(fraction: float) -> None:
    bound = bound_of()
    with pytest.raises(ws.StabilityError, match=r"above the stable bound.*time_step.force"):
        ws.Simulation(sphere_on_plane(dt=fraction * bound))
    sim = ws.Simulation(sphere_on_plane(dt=fraction * bound, force=True))
    assert sim.dt == fraction * bound and sim.time_step_report.forced


def test_forced_blow_up_is_stopped_with_a_clear_message() -> None:
    """A bouncing sphere at 30x the bound: the explicit Hertz contact gains energy each impact
    until the guard stops the run. The message names the particle, the time, where, and the
    knob; the recorded series hold only finite values (the last good frame)."""
    bound = bound_of(height=0.01, restitution=1.0)
    sim = ws.Simulation(sphere_on_plane(height=0.01, restitution=1.0, dt=30 * bound, force=True))
    with pytest.raises(ws.StabilityError) as info:
        sim.run(duration=1.0)
    msg = str(info.value)
    assert "particle 0" in msg and "t = " in msg and "at [" in msg
    assert "time_step" in msg
    assert sim.time < 1.0
    for key in sim.results.keys():
        assert np.isfinite(sim.results[key]).all(), key
    # a sphere whose stepping exploded never reports a NaN frame; positions are finite or the
    # guard fired on the step that produced the first non-finite value
    assert "non-finite" in msg or np.isfinite(sim.positions()).all()


# ---- contact damping in the bound (warpscrew/timestep.py) -------------------------------------
def strongly_damped(**kw) -> ws.Scene:
    """e = 0.01 (zeta = 4.81), a sphere at 0.5 m/s towards the plane, no gravity or friction."""
    return sphere_on_plane(
        restitution=0.01,
        friction=0.0,
        gravity=(0, 0, 0),
        height=RADIUS * 1.001,
        velocity=(0, 0, -0.5),
        **kw,
    )


def test_damping_limit_is_belytschkos_closed_form() -> None:
    """dt_damp = (2 / omega)(sqrt(1 + xi^2) - xi) (central difference with a lagged-velocity
    dashpot; Belytschko, Liu & Moran 2000, Sect. 6.2), omega^2 = S_n / m at the undamped Hertz
    maximum overlap delta = (15 m v^2 / (16 E* sqrt(R)))^(2/5), S_n = 2 E* sqrt(R delta),
    xi = sqrt(5/6) zeta (the law's dashpot 2 sqrt(5/6) zeta sqrt(S_n m) = 2 xi m omega)."""
    rep = ws.Simulation(strongly_damped()).time_step_report
    mat = ws.Material("m", 2e7, POISSON, DENSITY)
    e_star = effective_youngs(mat, mat)
    delta = (15 * MASS * 0.5**2 / (16 * e_star * math.sqrt(RADIUS))) ** 0.4
    omega = math.sqrt(2 * e_star * math.sqrt(RADIUS * delta) / MASS)
    xi = math.sqrt(5 / 6) * calibrated_damping_ratio(0.01)
    expected = 2 / omega * (math.sqrt(1 + xi * xi) - xi)
    assert rep.damping_limit == pytest.approx(expected, rel=1e-9)
    # here it is the binding limit (below T_R and t_c / 5), and a dt above it is refused
    assert rep.stable_bound == rep.damping_limit < min(rep.rayleigh_time, rep.hertz_time / 5)
    with pytest.raises(ws.StabilityError, match=r"damping limit.*time_step.force"):
        ws.Simulation(strongly_damped(dt=1.01 * rep.damping_limit))


def test_above_the_damping_limit_the_dashpot_adds_energy() -> None:
    """Forced to 1.5 dt_damp the explicit dashpot over-corrects (amplification > 1): the sphere
    leaves faster than e v_in by far (measured 1.04 v_in vs 0.01 v_in asked; 0.18 at 0.99)."""
    bound = ws.Simulation(strongly_damped()).time_step_report.damping_limit
    sim = ws.Simulation(strongly_damped(dt=1.5 * bound, force=True))
    started = False
    for _ in range(1000):
        sim.step(1)
        if sim.contact_count():
            started = True
        elif started:
            break
    assert sim.velocities()[0, 2] / 0.5 > 50 * 0.01


def test_restitution_table_is_what_the_scheme_gives() -> None:
    """The tabulated step for e = 0.3 is reproduced by the generator (ascending scan, 2 %
    steps), its worst error over 32 contact phases is within 5 %, and the next step is not."""
    from warpscrew.timestep import (
        RESTITUTION_STEP_TABLE,
        measure_restitution_step,
        restitution_error,
    )

    step = dict(RESTITUTION_STEP_TABLE)[0.3]
    assert measure_restitution_step(0.3) == pytest.approx(step, rel=1e-3)
    assert restitution_error(0.3, step) <= 0.05 < restitution_error(0.3, step * 1.02)


def test_restitution_tolerance_off_keeps_the_rayleigh_fraction() -> None:
    """restitution_tolerance = None: only the stable bound limits dt (0.2 T_R < dt_damp at
    e = 0.3, 0.5 m/s); the default 5 % picks the restitution step (measured 0.18 T_R)."""
    on = ws.Simulation(
        strongly_damped().with_overrides({"interactions.m/m.restitution": 0.3})
    ).time_step_report
    off = ws.Simulation(
        strongly_damped().with_overrides(
            {"interactions.m/m.restitution": 0.3, "time_step.restitution_tolerance": None}
        )
    ).time_step_report
    assert off.dt == pytest.approx(0.2 * off.rayleigh_time, rel=1e-12)
    assert on.dt == on.restitution_step < off.dt


def test_other_tolerances_are_checked_not_extrapolated() -> None:
    """At 25 % the 5 % table scaled 5x overshoots (e = 0.1: 28 % worst-phase error, measured),
    so the step is lowered until the scheme meets the tolerance."""
    from warpscrew.timestep import RESTITUTION_STEP_TABLE, restitution_error, restitution_omega_dt

    linear = 5 * dict(RESTITUTION_STEP_TABLE)[0.1]
    assert restitution_error(0.1, linear) > 0.25
    step = restitution_omega_dt(0.1, 0.25)
    assert restitution_error(0.1, step) <= 0.25 and step > 0.8 * linear
