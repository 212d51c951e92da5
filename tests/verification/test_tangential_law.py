"""Properties of the tangential law (kernels/contact_law.py::mindlin_tangential) at every step of
oblique, spinning and heavily damped impacts, sphere-wall and sphere-sphere (issue 28, item 1).

The law, step by step (xi the stored spring rotated into the tangent plane, plus v_t dt: the
"trial" spring; S_t = 8 G* sqrt(R* delta); L = mu F_n):

* stick (S_t |xi| <= L): the spring is kept, F_t = -S_t xi - c v_t, scaled to |F_t| = L if the
  dashpot lifts it past Coulomb;
* slide (S_t |xi| > L): xi is rescaled to S_t |xi| = L and F_t = -S_t xi = -L xi / |xi|.

What must hold (Coulomb; LIGGGHTS' tangential_model_history.h; Thornton et al. 2013):

1. |F_t| <= mu F_n at every step.
2. Sliding: the plastic slip of the step, dp = xi_trial - xi_new = (1 - L / (S_t |xi|)) xi, is
   parallel to xi, and F_t = -L xi_hat is antiparallel to it: friction has no component along
   the plastic slip, and the energy it dissipates, -F_t . dp = L |dp|, is never negative.
3. Sticking: the spring is exactly the trial spring (no slip is recorded).
4. While the contact slides (gross sliding: the impacts of Chung & Ooi test 6 with
   omega R >= 3.5 mu (1 + e) v_n), friction opposes the slip velocity at every step,
   F_t . v_t <= 0, so it only takes energy out. (In the stick branch an unloading spring may
   push along v_t: its stored energy coming back, not friction; not checked there.)

The first set runs through tests/verification/impact_harness.py (the law called directly, the
force, trial spring, returned spring and S_t read at every step). LAMMPS' gran/hertz/history
cap, run through the same harness, must fail property 4, and LIGGGHTS' uncapped stick dashpot
property 1: the checks can tell the laws apart.
The second set runs the engine (ws.Simulation from ws.SceneBuilder) and reads the contact force
after every step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from impact_harness import LAW_LAMMPS, LAW_LIGGGHTS, LAW_WARPSCREW, Solid, effective_moduli, impact

import warpscrew as ws

AL_ALLOY = Solid(7.0e10, 0.33, 2700.0)
NYLON = Solid(2.5e9, 0.40, 1000.0)
ROUNDING = 2e-6  # float32: |F_t| and mu F_n are each rounded to ~6e-8 relative, several times

# name: (solid, radius, velocity (vx, 0, -vn), spin about y, e, mu, partner)
CASES = {
    "oblique-30deg": (AL_ALLOY, 0.01, (0.2 * math.tan(math.radians(30)), 0, -0.2), 0.0, 0.9, 0.3,
                      False),
    "oblique-60deg-damped": (AL_ALLOY, 0.01, (0.2 * math.tan(math.radians(60)), 0, -0.2), 0.0,
                             0.1, 0.3, False),
    "grazing-85deg": (NYLON, 0.01, (0.2 * math.tan(math.radians(85)), 0, -0.2), 0.0, 0.5, 0.4,
                      False),
    "spin-sliding": (AL_ALLOY, 0.1, (0, 0, -0.2), 22.86, 0.5, 0.4, False),
    "spin-transition": (NYLON, 0.1, (0, 0, -0.2), 2.0, 0.5, 0.4, False),
    "spin-sliding-damped": (NYLON, 0.1, (0, 0, -0.2), 15.0, 0.05, 0.4, False),
    "topspin-against-slide": (AL_ALLOY, 0.01, (0.5, 0, -0.2), 80.0, 0.3, 0.3, False),
    "pair-oblique": (AL_ALLOY, 0.01, (0.3, 0, -0.2), 0.0, 0.5, 0.3, True),
    "pair-spin-damped": (NYLON, 0.1, (0, 0, -0.2), 12.0, 0.1, 0.4, True),
}  # fmt: skip
# contacts that slide from the first step to the last (rigid-body test: omega R or the slip
# exceeds 3.5 mu (1 + e) v_n by a margin)
GROSS_SLIDING = ("grazing-85deg", "spin-sliding", "spin-sliding-damped", "pair-spin-damped")


def run(name: str, law: int = LAW_WARPSCREW):
    solid, radius, v, spin, e, mu, pair = CASES[name]
    kw = {}
    if pair:  # an identical sphere coming up, spinning the same way (slip 2 omega R)
        kw = dict(solid_b=solid, radius_b=radius, velocity_b=(-v[0], 0, -v[2]),
                  angular_velocity_b=(0, spin, 0))  # fmt: skip
    r = impact(solid_a=solid, radius_a=radius, velocity_a=v, angular_velocity_a=(0, spin, 0),
               restitution=e, friction=mu, steps_per_contact=400, law=law, **kw)  # fmt: skip
    return r, mu


@pytest.mark.parametrize("name", list(CASES))
def test_coulomb_bound_every_step(name: str) -> None:
    r, mu = run(name)
    ft = np.linalg.norm(r.force, axis=1)
    limit = mu * r.normal_force
    # |F_t| <= mu F_n at every contact step (Coulomb)
    assert np.all(ft <= limit * (1 + ROUNDING) + 1e-30), np.max(ft / np.maximum(limit, 1e-30))


@pytest.mark.parametrize("name", list(CASES))
def test_sliding_steps_dissipate_along_the_plastic_slip(name: str) -> None:
    r, mu = run(name)
    limit = mu * r.normal_force
    trial_len = np.linalg.norm(r.trial, axis=1)
    spring_len = np.linalg.norm(r.spring, axis=1)
    sliding = r.stiffness * trial_len > limit * (1 + ROUNDING)
    sticking = r.stiffness * trial_len < limit * (1 - ROUNDING)
    assert sliding.any() and (sliding | sticking).sum() > 0.9 * r.steps
    # sticking: the spring is the trial spring, unchanged
    np.testing.assert_allclose(r.spring[sticking], r.trial[sticking], rtol=0, atol=1e-6 *
                               max(trial_len.max(), 1e-30))  # fmt: skip
    s = sliding
    slip = r.trial[s] - r.spring[s]  # plastic slip of the step [m]
    slip_len = np.linalg.norm(slip, axis=1)
    ft = r.force[s]
    ft_len = np.linalg.norm(ft, axis=1)
    # the returned spring sits on the Coulomb cap: S_t |xi| = mu F_n
    np.testing.assert_allclose(r.stiffness[s] * spring_len[s], limit[s], rtol=1e-5)
    # dp = (1 - L / (S_t |xi|)) xi: along the trial spring, of that length
    np.testing.assert_allclose(slip_len, trial_len[s] - limit[s] / r.stiffness[s],
                               rtol=1e-4, atol=1e-6 * trial_len.max())  # fmt: skip
    cos_slip = np.einsum("ij,ij->i", slip, r.trial[s]) / (slip_len * trial_len[s])
    assert np.all(cos_slip[slip_len > 1e-4 * trial_len[s]] > 1 - 1e-5)
    # F_t = -mu F_n xi_hat: antiparallel to the plastic slip (no component along it) ...
    # (a step where the damped normal force has fallen to zero caps the spring at zero and
    # has no friction force: nothing to check there)
    big = (slip_len > 1e-4 * trial_len[s]) & (ft_len > 0.0)
    cos_force = np.einsum("ij,ij->i", ft[big], slip[big]) / (ft_len[big] * slip_len[big])
    assert np.all(cos_force < -1 + 1e-5), cos_force.max()
    # ... so the energy friction dissipates in the step, -F_t . dp = mu F_n |dp|, is >= 0
    dissipated = -np.einsum("ij,ij->i", ft, slip)
    assert np.all(dissipated >= 0.0), dissipated.min()
    np.testing.assert_allclose(dissipated, limit[s] * slip_len, rtol=1e-4,
                               atol=1e-6 * float(np.max(limit[s] * slip_len)))  # fmt: skip


@pytest.mark.parametrize("name", GROSS_SLIDING)
def test_friction_opposes_the_slip_velocity_while_sliding(name: str) -> None:
    r, mu = run(name)
    ft = np.linalg.norm(r.force, axis=1)
    # gross sliding: |F_t| = mu F_n at every step (Coulomb, kinetic) ...
    np.testing.assert_allclose(ft, mu * r.normal_force, rtol=1e-5)
    # ... and the force is against the slip velocity: friction power F_t . v_t <= 0
    power = np.einsum("ij,ij->i", r.force, r.slip_velocity)
    assert np.all(power <= 0.0), (int(np.sum(power > 0)), r.steps)


@pytest.mark.parametrize("name", ["spin-sliding", "pair-spin-damped"])
def test_the_spring_plus_dashpot_cap_fails_the_same_check(name: str) -> None:
    """Negative control: LAMMPS' cap on spring plus dashpot, with the spring reset to
    -(F + c v_t) / S_t, stores a spring along the slip when c |v_t| > mu F_n: friction then
    pushes along the slip velocity for the first steps (issue 28: ~20 of ~175)."""
    r, _ = run(name, law=LAW_LAMMPS)
    power = np.einsum("ij,ij->i", r.force, r.slip_velocity)
    assert np.sum(power > 0.0) >= 5


def test_the_uncapped_stick_dashpot_fails_the_coulomb_bound() -> None:
    """Comparison: LIGGGHTS' stick branch leaves the dashpot uncapped; at the onset of a spinning
    impact c |v_t| exceeds mu F_n while S_t |xi| is still below it, so |F_t| > mu F_n."""
    r, mu = run("spin-sliding-damped", law=LAW_LIGGGHTS)
    ft = np.linalg.norm(r.force, axis=1)
    assert np.sum(ft > mu * r.normal_force * (1 + 1e-3)) >= 5


def test_gross_sliding_energy_budget() -> None:
    """Over a whole sliding impact the energy friction dissipates is mu sum(F_n |v_t| dt) >= 0,
    and the kinetic energy the tangential motion loses equals it (the normal motion alone
    loses (1 - e^2) m v_n^2 / 2): sum over the steps, no closed-form shortcut."""
    solid, radius, v, spin, e, mu, _ = CASES["spin-sliding"]
    r, _ = run("spin-sliding")
    m = solid.density * 4 / 3 * math.pi * radius**3
    inertia = 0.4 * m * radius**2
    ke = lambda vel, w: 0.5 * m * float(vel @ vel) + 0.5 * inertia * float(w @ w)  # noqa: E731
    before = ke(np.array(v, float), np.array([0, spin, 0.0]))
    after = ke(r.velocity[0], r.angular_velocity[0])
    normal_loss = 0.5 * m * (v[2] ** 2 - r.velocity[0, 2] ** 2)
    friction_work = -float(np.sum(np.einsum("ij,ij->i", r.force, r.slip_velocity))) * r.dt
    assert friction_work > 0.0
    # tangential kinetic energy lost = friction dissipation (to the Verlet error, < 1 %)
    assert before - after - normal_loss == pytest.approx(friction_work, rel=0.01)


# ---------------------------------------------------------------------------------------------
# the engine
# ---------------------------------------------------------------------------------------------


def engine_steps(solid: Solid, radius: float, v, spin: float, e: float, mu: float, pair: bool):
    """Step an impact in ws.Simulation one step at a time; yield (normal force, tangential force,
    slip velocity) of sphere 0's contact after each contact step (the wall is RIGID stiffer)."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("a", youngs_modulus=solid.youngs, poisson_ratio=solid.poisson,
                   density=solid.density)  # fmt: skip
    b.add_material("wall", youngs_modulus=solid.youngs * 1e6, poisson_ratio=solid.poisson,
                   density=solid.density)  # fmt: skip
    b.set_interaction("a", "a", restitution=e, friction=mu)
    b.set_interaction("a", "wall", restitution=e, friction=mu)
    m = solid.density * 4 / 3 * math.pi * radius**3
    if pair:
        b.add_sphere(position=(0, 0, 2 * radius * (1 + 1e-7)), radius=radius, material="a",
                     velocity=tuple(v), angular_velocity=(0, spin, 0))  # fmt: skip
        b.add_sphere(position=(0, 0, 0), radius=radius, material="a",
                     velocity=(-v[0], 0, -v[2]), angular_velocity=(0, spin, 0))  # fmt: skip
        r_star, m_star, e_star = radius / 2, m / 2, effective_moduli(solid, solid)[0]
        speed = -2 * v[2]
    else:
        b.add_sphere(position=(0, 0, radius * (1 + 1e-7)), radius=radius, material="a",
                     velocity=tuple(v), angular_velocity=(0, spin, 0))  # fmt: skip
        b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="wall")
        r_star, m_star, e_star = radius, m, effective_moduli(solid, None)[0]
        speed = -v[2]
    t_c = 2.9432 * (m_star**2 / (r_star * e_star**2 * speed)) ** 0.2
    b.set_time_step(dt=t_c / 200, restitution_tolerance=None)
    sim = ws.Simulation(b.build())
    rows = []
    started = False
    for _ in range(2000):
        sim.step(1)
        if sim.contact_count() == 0:
            if started:
                break
            continue
        started = True
        x = sim.positions()
        n = np.array([0.0, 0.0, 1.0]) if not pair else (x[0] - x[1]) / np.linalg.norm(x[0] - x[1])
        f = sim.state.particle_force.numpy()[0].astype(np.float64)
        fn = float(f @ n)
        ft = f - fn * n
        vel, w = sim.velocities(), sim.angular_velocities()
        slip = vel[0] + np.cross(w[0], -radius * n)
        if pair:
            slip = slip - (vel[1] + np.cross(w[1], radius * n))
        slip = slip - (slip @ n) * n
        rows.append((fn, ft, slip))
    assert started and rows
    return rows


ENGINE = {
    "wall-oblique-damped": (AL_ALLOY, 0.01, (0.2 * math.tan(math.radians(60)), 0, -0.2), 0.0, 0.1,
                            0.3, False),
    "wall-spin-sliding": (AL_ALLOY, 0.1, (0, 0, -0.2), 22.86, 0.5, 0.4, False),
    "pair-spin-damped": (NYLON, 0.1, (0, 0, -0.2), 12.0, 0.1, 0.4, True),
}  # fmt: skip


@pytest.mark.parametrize("name", list(ENGINE))
def test_engine_coulomb_bound_and_sliding_power(name: str) -> None:
    solid, radius, v, spin, e, mu, pair = ENGINE[name]
    rows = engine_steps(solid, radius, v, spin, e, mu, pair)
    for fn, ft, _slip in rows:
        # |F_t| <= mu F_n after every step (float32 force sums: 1e-5)
        assert np.linalg.norm(ft) <= mu * fn * (1 + 1e-5) + 1e-12 * abs(fn)
    if spin > 0:  # gross sliding: friction against the slip (the slip speed stays >> 0)
        powers = [float(ft @ s) for _, ft, s in rows]
        assert max(powers) <= 0.0, sum(p > 0 for p in powers)
