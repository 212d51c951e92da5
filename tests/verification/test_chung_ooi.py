"""Chung & Ooi (2011) benchmark, tests 1-8 (Granular Matter 13:643-656, "Benchmark tests for
verifying discrete element modelling codes at particle impact level").

Inputs (the paper's Table 1 as the Yade scripts of Angelidakis, Chareyre & Caulk (2023) and the
Kratos DEMApplication ``Chung_Ooi_class.py`` carry them):

====  =================================  =================================================
test  geometry                           materials, radius, speeds, e, mu
====  =================================  =================================================
1     sphere-sphere, normal, elastic     glass (48 GPa, 0.20, 2800), limestone (20 GPa,
                                         0.25, 2500); R = 10 mm; +-10 m/s each
2     sphere-rigid wall, normal, elastic Al alloy (70 GPa, 0.30, 2699), Mg alloy (40 GPa,
                                         0.35, 1800); R = 0.1 m; 0.2 m/s
3     sphere-wall, normal, damped        Al oxide (380 GPa, 0.23, 4000), cast iron (100 GPa,
                                         0.25, 7000); R = 2.5 mm; 3.9 m/s; 0 < e <= 1
4     sphere-wall, oblique, |v| fixed    Al oxide, Al alloy (70 GPa, 0.33, 2700); R = 2.5 mm;
                                         |v| = 3.9 m/s at 5-85 deg; e = 0.98, mu = 0.092
5     sphere-wall, v_n fixed, v_t swept  steel (208 GPa, 0.30, 7850), polyethylene (1 GPa,
                                         0.40, 1400); R = 10 um; v_n = 5 m/s; e = 1, mu = 0.3
6     sphere-wall, v_n fixed, spin swept Al alloy (0.33), nylon (2.5 GPa, 0.40, 1000); R = 0.1
                                         m; v_n = 0.2 m/s; omega R = v_n tan(5-85 deg), i.e.
                                         omega = 0.175-22.9 rad/s; e = 0.5, mu = 0.4
7     two identical spheres, equal and   Al alloy, copper (120 GPa, 0.35, 8900); R = 0.1 m;
      opposite spins (no contact slip)   +-0.2 m/s; omega as test 6; e = 0.5, mu = 0.4
8     small sphere on a large heavy one  Al alloy, nylon; R = 0.1 m on R = 0.5 m (density x
                                         1000, at rest); spins as test 6; e = 0.5, mu = 0.4
====  =================================  =================================================

The sweeps run through tests/verification/impact_harness.py, which integrates each impact in one
Warp kernel with the engine's velocity Verlet, geometry and pair law (``hertz_mindlin``): a whole
sweep costs milliseconds, so every published input runs by default. The engine itself
(``ws.Simulation`` from ``ws.SceneBuilder``) runs representative cases by default and, under
``-m slow``, the rest of them and every published input of tests 4-8, equal to the harness.
dt = t_c / 400 (t_c the undamped Hertz duration): against t_c / 1600 the closed-form
quantities move by < 0.01 % and the normalised transition ones by < 1e-3 of their axes.

References: closed forms are computed here with the formula beside each assertion. Hertz
(Johnson 1985, section 11.2) for tests 1-3; rigid-body impulse theory with Coulomb sliding
throughout the contact (Chung & Ooi 2011, section 3; Kharaz et al. 2001) for tests 4-8 where
the incident slip is above 3.5 mu (1 + e) v_n (the rigid sphere then slides until it leaves).
In the stick-slip transition the reference is the paper's published curves as digitised in
KratosMultiphysics/Kratos (applications/DEMApplication/tests/DEM3D_chung_ooi_tests/paper_data*),
tabulated below; the paper's figures are read to about 1 % of their axis spans, which is the
band allowed (``within_curve``). docs/contact.md tabulates every number and where no-slip
Mindlin departs from the FEM and the paper's curves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from impact_harness import Solid, effective_moduli, hertz_duration, impact

import warpscrew as ws

GLASS = Solid(4.8e10, 0.20, 2800.0)
LIMESTONE = Solid(2.0e10, 0.25, 2500.0)
AL_ALLOY_2 = Solid(7.0e10, 0.30, 2699.0)  # test 2's Al alloy (nu = 0.30)
MG_ALLOY = Solid(4.0e10, 0.35, 1800.0)
AL_OXIDE = Solid(3.8e11, 0.23, 4000.0)
CAST_IRON = Solid(1.0e11, 0.25, 7000.0)
AL_ALLOY = Solid(7.0e10, 0.33, 2700.0)  # tests 4, 6-8
STEEL = Solid(2.08e11, 0.30, 7850.0)
POLYETHYLENE = Solid(1.0e9, 0.40, 1400.0)
NYLON = Solid(2.5e9, 0.40, 1000.0)
COPPER = Solid(1.2e11, 0.35, 8900.0)

ANGLES_DEG = tuple(range(5, 90, 5))  # the published sweeps: 5, 10, ..., 85 degrees
STEPS = 400  # dt = t_c / STEPS


def mass(solid: Solid, radius: float) -> float:
    return solid.density * 4.0 / 3.0 * math.pi * radius**3


def hertz(r_star: float, m_star: float, e_star: float, speed: float):
    """Undamped Hertz impact (Johnson 1985, 11.2): delta_max = (15 m* v^2 / (16 E* sqrt R*))^0.4,
    F_max = 4/3 E* sqrt(R*) delta_max^1.5, t_c = 2.9432 delta_max / v."""
    delta = (15.0 * m_star * speed**2 / (16.0 * e_star * math.sqrt(r_star))) ** 0.4
    return delta, 4.0 / 3.0 * e_star * math.sqrt(r_star) * delta**1.5, 2.9432 * delta / speed


def within_curve(x: float, y: float, curve: np.ndarray, x_span: float, y_span: float) -> bool:
    """y lies on the digitised curve read to 1 % of the figure's axis spans: within 0.01 y_span of
    the curve's range over the abscissa window x +- 0.01 x_span (linear interpolation)."""
    xs = np.linspace(x - 0.01 * x_span, x + 0.01 * x_span, 21)
    ys = np.interp(xs, curve[:, 0], curve[:, 1])
    return ys.min() - 0.01 * y_span <= y <= ys.max() + 0.01 * y_span


# ---------------------------------------------------------------------------------------------
# the paper's curves (digitised; Kratos paper_data, see the module docstring)
# ---------------------------------------------------------------------------------------------

# test 4, Fig. "tangential coefficient of restitution vs incident angle" (axes 0-90 deg, 0.4-1)
T4_ET_OXIDE = np.array([
    [5.168, 0.9481], [10.158, 0.6870], [14.990, 0.6244], [20.059, 0.6161], [25.050, 0.6343],
    [30.119, 0.6837], [35.030, 0.7372], [40.020, 0.7809], [50.000, 0.8451], [59.980, 0.8929],
    [69.960, 0.9316], [80.020, 0.9662], [85.010, 0.9827],
])  # fmt: skip
T4_ET_ALLOY = np.array([
    [5.089, 0.8987], [10.000, 0.6713], [15.069, 0.6129], [20.059, 0.6087], [24.970, 0.6334],
    [30.040, 0.6829], [35.030, 0.7364], [40.020, 0.7801], [49.921, 0.8443], [59.980, 0.8913],
    [70.040, 0.9325], [80.099, 0.9662], [84.931, 0.9827],
])  # fmt: skip
# Kharaz, Gorham & Salman (2001) experiment, alumina spheres (same figure), for the record
T4_ET_EXPERIMENT = np.array([
    [2.238, 0.7965], [4.218, 0.7463], [9.842, 0.6755], [20.218, 0.5988], [30.356, 0.6903],
    [39.545, 0.7743], [49.604, 0.8476], [71.069, 0.9366], [79.228, 0.9695], [85.168, 0.9794],
])  # fmt: skip
# test 4, post-collision angular velocity [rad/s], Al oxide (axes 0-90 deg, -750-0)
T4_SPIN_OXIDE = np.array([
    [4.951, -19.27], [10.079, -213.00], [14.970, -377.83], [19.941, -510.55], [24.911, -599.39],
    [29.961, -616.51], [34.931, -582.26], [39.980, -544.80], [50.000, -457.03], [60.020, -357.49],
    [69.961, -246.18], [80.059, -126.30], [85.030, -63.15],
])  # fmt: skip
# test 4, contact-patch rebound angle [deg], Al oxide (axes 0-90 deg, -30-90 deg)
T4_REBOUND_OXIDE = np.array([
    [4.901, 3.761], [9.959, -1.556], [14.935, -5.544], [19.988, -7.538], [24.958, -7.538],
    [29.922, -3.550], [34.962, 3.429], [39.920, 11.571], [49.834, 29.350], [59.987, 47.795],
    [69.742, 64.577], [79.822, 78.701], [84.783, 84.517],
])  # fmt: skip
# test 5, normalised post-collision spin r omega' / (mu v_n) vs v_t / (mu v_n) (axes 0-20, -6-0)
T5_SPIN_STEEL = np.array([
    [0.058, -0.106], [0.353, -0.430], [0.682, -0.820], [0.994, -1.250], [1.341, -1.664],
    [1.688, -2.094], [2.000, -2.524], [2.329, -2.978], [2.988, -3.904], [3.318, -4.293],
    [3.994, -4.837], [5.000, -5.007], [6.006, -5.006], [10.012, -5.004], [20.000, -4.991],
])  # fmt: skip
T5_SPIN_PE = np.array([
    [0.075, -0.097], [0.353, -0.438], [0.682, -0.901], [0.994, -1.331], [1.341, -1.761],
    [1.688, -2.216], [2.017, -2.670], [2.347, -3.116], [3.023, -4.050], [3.335, -4.456],
    [4.012, -4.934], [5.000, -4.966], [6.006, -4.958], [9.994, -4.963], [20.000, -4.942],
])  # fmt: skip
T5_SPIN_FEM = np.array([
    [0.006, 0.000], [0.318, -0.187], [0.595, -0.406], [0.890, -0.665], [1.185, -0.982],
    [1.532, -1.355], [1.896, -1.793], [2.277, -2.321], [2.763, -2.856], [3.301, -3.441],
    [3.890, -4.041], [4.688, -4.569], [5.659, -4.941], [7.029, -4.941], [9.040, -4.972],
    [12.335, -4.970], [18.803, -4.975],
])  # fmt: skip
# test 6, beta = -v'_ct / v_ct (contact point) vs chi = 3.5 mu (1 + e) v_n / v_ct
# (axes 0-25, -1-0.6)
T6_BETA_ALLOY = np.array([
    [0.176, -0.820], [0.352, -0.633], [0.551, -0.445], [0.771, -0.243], [0.969, -0.028],
    [1.189, 0.097], [1.454, 0.119], [1.740, 0.100], [2.093, 0.058], [2.489, 0.005],
    [2.996, -0.050], [3.634, -0.100], [4.515, -0.140], [5.749, -0.175], [7.819, -0.208],
    [11.894, -0.258], [24.009, -0.342],
])  # fmt: skip
T6_BETA_NYLON = np.array([
    [0.176, -0.824], [0.374, -0.638], [0.573, -0.443], [0.749, -0.243], [0.969, -0.026],
    [1.189, 0.093], [1.454, 0.119], [1.740, 0.117], [2.093, 0.095], [2.511, 0.056],
    [2.996, 0.007], [3.612, -0.056], [4.515, -0.120], [5.771, -0.159], [7.819, -0.118],
    [11.916, -0.113], [24.009, -0.116],
])  # fmt: skip


# ---------------------------------------------------------------------------------------------
# the engine: one sphere on a rigid plane, or two spheres, through ws.SceneBuilder
# ---------------------------------------------------------------------------------------------

RIGID = 1.0e6  # a "rigid" wall: its Young's modulus over the sphere's (E* and G* within 1e-6)


def engine_impact(
    solid: Solid,
    radius: float,
    velocity,
    spin=(0.0, 0.0, 0.0),
    *,
    restitution: float,
    friction: float,
    partner: tuple[Solid, float, float] | None = None,
    partner_velocity=(0.0, 0.0, 0.0),
    partner_spin=(0.0, 0.0, 0.0),
    precision: str = "float32",
):
    """Run one impact in ws.Simulation; return (velocities, angular velocities) after it.

    Without ``partner`` the sphere hits the plane z = 0 made of a material RIGID times stiffer;
    ``partner = (solid, radius, density)`` puts a second sphere below it (tests 1, 7, 8).
    ``precision`` is the engine's ``settings.precision`` (positions in float64 or float32)."""
    ma = mass(solid, radius)
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("a", youngs_modulus=solid.youngs, poisson_ratio=solid.poisson,
                   density=solid.density)  # fmt: skip
    b.set_interaction("a", "a", restitution=restitution, friction=friction)
    approach = -(velocity[2] - partner_velocity[2])
    if partner is None:
        b.add_material("wall", youngs_modulus=solid.youngs * RIGID, poisson_ratio=solid.poisson,
                       density=solid.density)  # fmt: skip
        b.set_interaction("a", "wall", restitution=restitution, friction=friction)
        b.add_sphere(position=(0, 0, radius * (1 + 1e-9)), radius=radius, material="a",
                     velocity=tuple(velocity), angular_velocity=tuple(spin))  # fmt: skip
        b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="wall")
        r_star, m_star = radius, ma
        e_star = effective_moduli(solid, None)[0]
    else:
        other, rb, rho_b = partner
        same = other == solid and rho_b == solid.density
        name_b = "a" if same else "b"
        if not same:
            b.add_material("b", youngs_modulus=other.youngs, poisson_ratio=other.poisson,
                           density=rho_b)  # fmt: skip
            b.set_interaction("a", "b", restitution=restitution, friction=friction)
            b.set_interaction("b", "b", restitution=restitution, friction=friction)
        b.add_sphere(position=(0, 0, (radius + rb) * (1 + 1e-9)), radius=radius, material="a",
                     velocity=tuple(velocity), angular_velocity=tuple(spin))  # fmt: skip
        b.add_sphere(position=(0, 0, 0), radius=rb, material=name_b,
                     velocity=tuple(partner_velocity),
                     angular_velocity=tuple(partner_spin))  # fmt: skip
        mb = rho_b * 4.0 / 3.0 * math.pi * rb**3
        r_star, m_star = radius * rb / (radius + rb), ma * mb / (ma + mb)
        e_star = effective_moduli(solid, other)[0]
    t_c = hertz_duration(r_star, m_star, e_star, approach)
    b.set_time_step(dt=t_c / STEPS, restitution_tolerance=None)
    b.set_settings(precision=precision)
    sim = ws.Simulation(b.build())
    sim.step(STEPS)
    while sim.contact_count():
        sim.step(STEPS // 8)
    return sim.velocities().astype(np.float64), sim.angular_velocities().astype(np.float64)


# ---------------------------------------------------------------------------------------------
# tests 1-3: Hertz
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solid", [GLASS, LIMESTONE], ids=["glass", "limestone"])
def test_1_elastic_normal_impact_of_two_spheres(solid: Solid) -> None:
    radius, speed = 0.010, 10.0
    r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -speed), solid_b=solid,
               radius_b=radius, velocity_b=(0, 0, speed), steps_per_contact=STEPS)  # fmt: skip
    m = mass(solid, radius)
    # two equal spheres: R* = R/2, m* = m/2, approach speed 2 v, E* = 1/(2 (1 - nu^2)/E)
    delta, force, t_c = hertz(radius / 2, m / 2, effective_moduli(solid, solid)[0], 2 * speed)
    assert r.overlap.max() == pytest.approx(delta, rel=0.002)
    assert r.normal_force.max() == pytest.approx(force, rel=0.002)
    assert r.steps * r.dt == pytest.approx(t_c, rel=0.005)  # duration to one step (t_c / 400)
    # elastic: each sphere leaves with its approach speed reversed
    assert r.velocity[0, 2] == pytest.approx(speed, rel=0.002)
    assert r.velocity[1, 2] == pytest.approx(-speed, rel=0.002)


@pytest.mark.parametrize("solid", [AL_ALLOY_2, MG_ALLOY], ids=["al-alloy", "mg-alloy"])
def test_2_elastic_normal_impact_on_a_rigid_wall(solid: Solid) -> None:
    radius, speed = 0.10, 0.2
    r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -speed), steps_per_contact=STEPS)
    # rigid wall: R* = R, m* = m, E* = E / (1 - nu^2)
    delta, force, t_c = hertz(radius, mass(solid, radius), solid.youngs / (1 - solid.poisson**2),
                              speed)  # fmt: skip
    assert r.overlap.max() == pytest.approx(delta, rel=0.002)
    assert r.normal_force.max() == pytest.approx(force, rel=0.002)
    assert r.steps * r.dt == pytest.approx(t_c, rel=0.005)
    assert r.velocity[0, 2] == pytest.approx(speed, rel=0.002)  # e = 1


@pytest.mark.parametrize("restitution", [0.05, 0.2, 0.4, 0.6, 0.8, 1.0])
@pytest.mark.parametrize("solid", [AL_OXIDE, CAST_IRON], ids=["al-oxide", "cast-iron"])
def test_3_restitution_of_a_normal_impact(solid: Solid, restitution: float) -> None:
    """The paper sweeps 0 <= e <= 1; warpscrew accepts 0 < e <= 1 (e = 0 has no finite damping
    in a force-clamped Hertz law), so the lowest case is e = 0.05."""
    radius, speed = 0.0025, 3.9
    r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -speed),
               restitution=restitution, steps_per_contact=STEPS)  # fmt: skip
    # e = v_out / v_in (the damping ratio is calibrated to it, warpscrew/contact.py)
    assert r.velocity[0, 2] / speed == pytest.approx(restitution, rel=0.01)
    if restitution == 1.0:
        delta, force, t_c = hertz(radius, mass(solid, radius),
                                  solid.youngs / (1 - solid.poisson**2), speed)  # fmt: skip
        assert r.overlap.max() == pytest.approx(delta, rel=0.002)
        assert r.normal_force.max() == pytest.approx(force, rel=0.002)
        assert r.steps * r.dt == pytest.approx(t_c, rel=0.005)


# ---------------------------------------------------------------------------------------------
# tests 4-8: rigid-body impulse theory in gross sliding; the paper's curves in the transition
# ---------------------------------------------------------------------------------------------


def wall_rebound(solid: Solid, radius: float, vt: float, vn: float, spin: float, e: float,
                 mu: float):  # fmt: skip
    """Sphere-wall impact in the x-z plane, spin about y. Returns (v_x', v_z', omega_y', s, s')
    with s = v_x - omega_y R the contact point's slip velocity before and after."""
    r = impact(solid_a=solid, radius_a=radius, velocity_a=(vt, 0, -vn),
               angular_velocity_a=(0, spin, 0), restitution=e, friction=mu,
               steps_per_contact=STEPS)  # fmt: skip
    vx, vz, wy = r.velocity[0, 0], r.velocity[0, 2], r.angular_velocity[0, 1]
    return vx, vz, wy, vt - spin * radius, vx - wy * radius, r


def spin_arm(r, radius: float) -> float:
    """1 - <delta>/R with <delta> the normal-impulse-weighted overlap (see arm_factor)."""
    return 1.0 - float(np.sum(r.normal_force * r.overlap) / np.sum(r.normal_force)) / radius


T4 = {"al-oxide": (AL_OXIDE, T4_ET_OXIDE), "al-alloy": (AL_ALLOY, T4_ET_ALLOY)}


@pytest.mark.parametrize("material", list(T4))
def test_4_oblique_impact_over_the_incidence_sweep(material: str) -> None:
    solid, et_curve = T4[material]
    radius, speed, e, mu = 0.0025, 3.9, 0.98, 0.092
    for angle in ANGLES_DEG:
        th = math.radians(angle)
        vt, vn = speed * math.sin(th), speed * math.cos(th)
        vx, vz, wy, s0, s1, r = wall_rebound(solid, radius, vt, vn, 0.0, e, mu)
        et = vx / vt
        rebound = math.degrees(math.atan2(s1, vz))
        # the normal rebound is the requested e at every angle
        assert vz / vn == pytest.approx(e, rel=0.002), angle
        if vt >= 3.5 * mu * (1 + e) * vn:  # a rigid sphere slides throughout: tan(th) >= 0.638
            # impulse theory: v_t' = v_t - mu (1 + e) v_n  ->  e_t = 1 - mu (1 + e) / tan(th)
            assert et == pytest.approx(1 - mu * (1 + e) / math.tan(th), rel=0.02), angle
            # omega' = 5 mu (1 + e) v_n / (2 R) (about +y: friction along -x at -R z)
            assert wy == pytest.approx(2.5 * mu * (1 + e) * vn / radius, rel=0.02), angle
            # contact point: s' = s - 3.5 mu (1 + e) v_n, rebound angle atan(s' / (e v_n))
            assert s0 - s1 == pytest.approx(3.5 * mu * (1 + e) * vn, rel=0.02), angle
            if angle >= 40:  # away from the sign change of s' near 32 deg
                ref = math.degrees(math.atan((s0 - 3.5 * mu * (1 + e) * vn) / (e * vn)))
                assert rebound == pytest.approx(ref, rel=0.02), angle
        # the whole sweep against the paper's curves (read to 1 % of the figure's axes)
        assert within_curve(angle, et, et_curve, 90.0, 0.6), (angle, et)
        if material == "al-oxide":
            assert within_curve(angle, -wy, T4_SPIN_OXIDE, 90.0, 750.0), (angle, -wy)
            assert within_curve(angle, rebound, T4_REBOUND_OXIDE, 90.0, 120.0), (angle, rebound)


T5 = {"steel": (STEEL, T5_SPIN_STEEL), "polyethylene": (POLYETHYLENE, T5_SPIN_PE)}


@pytest.mark.parametrize("material", list(T5))
def test_5_gross_sliding_at_constant_normal_speed(material: str) -> None:
    """Test 5 in its gross-sliding range (v_t / (mu v_n) >= 3.5 (1 + e) = 7)."""
    solid, _ = T5[material]
    radius, vn, e, mu = 1.0e-5, 5.0, 1.0, 0.3
    for angle in ANGLES_DEG:
        vt = vn * math.tan(math.radians(angle))
        if vt < 3.5 * mu * (1 + e) * vn:
            continue
        vx, vz, wy, s0, s1, r = wall_rebound(solid, radius, vt, vn, 0.0, e, mu)
        assert vz == pytest.approx(e * vn, rel=0.002)
        # v_t' = v_t - mu (1 + e) v_n
        assert vx == pytest.approx(vt - mu * (1 + e) * vn, rel=0.02), angle
        # s' = s - 3.5 mu (1 + e) v_n; recoil V'_st / (mu V'_cn) = (x - 3.5 (1 + e)) / e
        assert s0 - s1 == pytest.approx(3.5 * mu * (1 + e) * vn, rel=0.02), angle
        # r omega' / (mu v_n) = 2.5 (1 + e) for a lever arm R; the engine's arm is R - delta,
        # and polyethylene at 5 m/s deforms to delta_max / R = 2.7 %: the arm's mean over the
        # normal impulse (spin_arm) is part of the reference (without it: -2.2 %, docs)
        assert radius * wy / (mu * vn) == pytest.approx(2.5 * (1 + e) * spin_arm(r, radius),
                                                        rel=0.02), angle  # fmt: skip


@pytest.mark.xfail(strict=True, reason="no-slip Mindlin departs from the FEM below v_t / (mu v_n)"
                   " = 5.5: r omega' / (mu v_n) is 7 % of the FEM's at 0.29, 54 % at 1.2, 93 % at "
                   "3.3 (and the paper's DEM lies beyond the FEM); docs/contact.md")  # fmt: skip
@pytest.mark.parametrize("material", list(T5))
def test_5_transition_within_the_fem_and_the_papers_dem(material: str) -> None:
    """Below gross sliding the references are the FEM and the paper's DEM curve of the material
    (digitised); the band between them, read to 1 % of the axes, is the spread allowed."""
    solid, dem_curve = T5[material]
    radius, vn, e, mu = 1.0e-5, 5.0, 1.0, 0.3
    for angle in ANGLES_DEG:
        vt = vn * math.tan(math.radians(angle))
        x = vt / (mu * vn)
        if x > 5.0:
            continue
        _, _, wy, _, _, _ = wall_rebound(solid, radius, vt, vn, 0.0, e, mu)
        y = -radius * wy / (mu * vn)
        band = np.array([[x, np.interp(x, c[:, 0], c[:, 1])] for c in (T5_SPIN_FEM, dem_curve)])
        lo, hi = band[:, 1].min() - 0.06, band[:, 1].max() + 0.06  # 1 % of the 6-unit axis
        assert lo <= y <= hi, (material, x, y, lo, hi)


T6 = {"al-alloy": (AL_ALLOY, T6_BETA_ALLOY), "nylon": (NYLON, T6_BETA_NYLON)}


@pytest.mark.parametrize("material", list(T6))
def test_6_spinning_sphere_on_a_wall_over_the_spin_range(material: str) -> None:
    """Issue 28's case: the old law (LAMMPS' cap) missed v_t' by 17 % and the spin by 10 %."""
    solid, beta_curve = T6[material]
    radius, vn, e, mu = 0.1, 0.2, 0.5, 0.4
    for angle in ANGLES_DEG:
        spin = vn / radius * math.tan(math.radians(angle))  # 0.175 ... 22.9 rad/s
        vx, vz, wy, s0, s1, r = wall_rebound(solid, radius, 0.0, vn, spin, e, mu)
        assert vz == pytest.approx(e * vn, rel=0.002)
        chi = 3.5 * mu * (1 + e) * vn / abs(s0)
        if chi <= 1.0:  # gross sliding (omega R >= 3.5 mu (1 + e) v_n = 0.42 m/s)
            # rebound tangential velocity v_t' = mu (1 + e) v_n (friction along +x)
            assert vx == pytest.approx(mu * (1 + e) * vn, rel=0.02), angle
            # spin change 5 mu (1 + e) v_n / (2 R), against the spin
            assert spin - wy == pytest.approx(2.5 * mu * (1 + e) * vn / radius, rel=0.02), angle
            # contact point: |s| - |s'| = 3.5 mu (1 + e) v_n, i.e. beta = -s'/s = chi - 1
            assert s1 - s0 == pytest.approx(3.5 * mu * (1 + e) * vn, rel=0.02), angle
            assert within_curve(chi, -s1 / s0, beta_curve, 25.0, 1.6), (chi, -s1 / s0)


@pytest.mark.xfail(strict=True, reason="where the contact sticks (chi > 1.5) no-slip Mindlin's "
                   "beta departs from the paper's test-6 curves: -0.041 against -0.342 (Al alloy) "
                   "and -0.021 against -0.116 (nylon) at chi = 24; docs/contact.md")  # fmt: skip
@pytest.mark.parametrize("material", list(T6))
def test_6_stick_regime_matches_the_papers_curve(material: str) -> None:
    solid, beta_curve = T6[material]
    radius, vn, e, mu = 0.1, 0.2, 0.5, 0.4
    for angle in ANGLES_DEG:
        spin = vn / radius * math.tan(math.radians(angle))
        _, _, _, s0, s1, _ = wall_rebound(solid, radius, 0.0, vn, spin, e, mu)
        chi = 3.5 * mu * (1 + e) * vn / abs(s0)
        assert within_curve(chi, -s1 / s0, beta_curve, 25.0, 1.6), (material, chi, -s1 / s0)


@pytest.mark.parametrize("solid", [AL_ALLOY, COPPER], ids=["al-alloy", "copper"])
def test_7_two_spheres_with_equal_and_opposite_spins(solid: Solid) -> None:
    """Head-on impact, omega about y of +w and -w: the contact points move alike (w x (-R z) =
    -w x (+R z)), so no slip, no tangential impulse: v_t' = 0 and omega' = omega exactly."""
    radius, vn, e, mu = 0.1, 0.2, 0.5, 0.4
    for angle in ANGLES_DEG:
        spin = vn / radius * math.tan(math.radians(angle))
        r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -vn),
                   angular_velocity_a=(0, spin, 0), solid_b=solid, radius_b=radius,
                   velocity_b=(0, 0, vn), angular_velocity_b=(0, -spin, 0), restitution=e,
                   friction=mu, steps_per_contact=STEPS)  # fmt: skip
        assert r.velocity[0, 2] == pytest.approx(e * vn, rel=0.002)
        assert abs(r.velocity[0, 0]) <= 1e-6 * vn  # v_t' = 0
        assert r.angular_velocity[0, 1] == pytest.approx(spin, rel=1e-5)  # omega' = omega
        assert r.angular_velocity[1, 1] == pytest.approx(-spin, rel=1e-5)


@pytest.mark.parametrize("solid", [AL_ALLOY, COPPER], ids=["al-alloy", "copper"])
def test_7_sphere_sphere_gross_sliding_with_equal_spins(solid: Solid) -> None:
    """The sphere-sphere counterpart of test 6 (both spheres spin +w about y, so the contact slip
    is 2 w R). Rigid-body theory for two spheres (m* = m/2, 1/m + 1/m + R^2/I + R^2/I = 7/m):
    the slip falls by 3.5 mu (1 + e) v_rel and each centre leaves with mu (1 + e) v_rel m*/m."""
    radius, vn, e, mu = 0.1, 0.2, 0.5, 0.4
    v_rel = 2 * vn
    for angle in ANGLES_DEG:
        spin = vn / radius * math.tan(math.radians(angle))
        if 2 * spin * radius < 3.5 * mu * (1 + e) * v_rel:
            continue
        r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -vn),
                   angular_velocity_a=(0, spin, 0), solid_b=solid, radius_b=radius,
                   velocity_b=(0, 0, vn), angular_velocity_b=(0, spin, 0), restitution=e,
                   friction=mu, steps_per_contact=STEPS)  # fmt: skip
        # J_t = mu (1 + e) m* v_rel, m* = m / 2: v_a' = +J_t / m along x (slip is -x at a)
        assert r.velocity[0, 0] == pytest.approx(0.5 * mu * (1 + e) * v_rel, rel=0.02), angle
        assert r.velocity[1, 0] == pytest.approx(-0.5 * mu * (1 + e) * v_rel, rel=0.02), angle
        # each spin drops by J_t R / I = 2.5 J_t / (m R)
        dw = 2.5 * 0.5 * mu * (1 + e) * v_rel / radius
        assert spin - r.angular_velocity[0, 1] == pytest.approx(dw, rel=0.02), angle
        assert spin - r.angular_velocity[1, 1] == pytest.approx(dw, rel=0.02), angle


@pytest.mark.parametrize("case", ["A", "B"])
@pytest.mark.parametrize("solid", [AL_ALLOY, NYLON], ids=["al-alloy", "nylon"])
def test_8_small_sphere_on_a_large_heavy_sphere(solid: Solid, case: str) -> None:
    """R = 0.1 m spinning onto R = 0.5 m of 1000 times the density, at rest. Case A: the large
    sphere 1000 times stiffer (the wall of test 6 with R* = R_a R_b / (R_a + R_b)); case B: the
    same material. Rigid-body theory (two spheres, any masses: m* (1/m_a + 1/m_b + R_a^2/I_a +
    R_b^2/I_b) = 3.5) in gross sliding: the slip falls by 3.5 mu (1 + e) v_n."""
    radius, big, vn, e, mu = 0.1, 0.5, 0.2, 0.5, 0.4
    other = solid if case == "B" else Solid(solid.youngs * 1e3, solid.poisson, solid.density)
    ma = mass(solid, radius)
    mb = 1000 * solid.density * 4.0 / 3.0 * math.pi * big**3
    m_star = ma * mb / (ma + mb)
    for angle in ANGLES_DEG:
        spin = vn / radius * math.tan(math.radians(angle))
        if spin * radius < 3.5 * mu * (1 + e) * vn:
            continue
        r = impact(solid_a=solid, radius_a=radius, velocity_a=(0, 0, -vn),
                   angular_velocity_a=(0, spin, 0), solid_b=other, radius_b=big,
                   density_b=1000 * solid.density, restitution=e, friction=mu,
                   steps_per_contact=STEPS)  # fmt: skip
        v_rel_n = r.velocity[0, 2] - r.velocity[1, 2]
        assert v_rel_n == pytest.approx(e * vn, rel=0.002)
        s0 = -spin * radius
        s1 = (r.velocity[0, 0] - r.angular_velocity[0, 1] * radius) - (
            r.velocity[1, 0] + r.angular_velocity[1, 1] * big
        )
        assert s1 - s0 == pytest.approx(3.5 * mu * (1 + e) * vn, rel=0.02), angle
        # J_t = mu (1 + e) m* v_n: v_a' = J_t / m_a, omega_a' = omega - 2.5 J_t / (m_a R)
        jt = mu * (1 + e) * m_star * vn
        assert r.velocity[0, 0] == pytest.approx(jt / ma, rel=0.02), angle
        assert spin - r.angular_velocity[0, 1] == pytest.approx(2.5 * jt / (ma * radius),
                                                                rel=0.02), angle  # fmt: skip


# ---------------------------------------------------------------------------------------------
# the engine (ws.Simulation) on the same inputs
# ---------------------------------------------------------------------------------------------

ENGINE_CASES = {
    # name: (solid, radius, velocity, spin, e, mu, partner, partner velocity, partner spin)
    "1-glass": (GLASS, 0.010, (0, 0, -10.0), (0, 0, 0), 1.0, 0.0, (GLASS, 0.010, 2800.0),
                (0, 0, 10.0), (0, 0, 0)),
    "2-al-alloy": (AL_ALLOY_2, 0.10, (0, 0, -0.2), (0, 0, 0), 1.0, 0.0, None, None, None),
    "3-cast-iron-e0.4": (CAST_IRON, 0.0025, (0, 0, -3.9), (0, 0, 0), 0.4, 0.0, None, None, None),
    "4-al-oxide-45deg": (AL_OXIDE, 0.0025, (3.9 * math.sin(math.pi / 4), 0, -3.9 * math.cos(
        math.pi / 4)), (0, 0, 0), 0.98, 0.092, None, None, None),
    "5-steel-80deg": (STEEL, 1e-5, (5.0 * math.tan(math.radians(80)), 0, -5.0), (0, 0, 0), 1.0,
                      0.3, None, None, None),
    "6-al-alloy-85deg": (AL_ALLOY, 0.1, (0, 0, -0.2), (0, 2 * math.tan(math.radians(85)), 0),
                         0.5, 0.4, None, None, None),
    "6-nylon-75deg": (NYLON, 0.1, (0, 0, -0.2), (0, 2 * math.tan(math.radians(75)), 0), 0.5, 0.4,
                      None, None, None),
    "7-copper-60deg": (COPPER, 0.1, (0, 0, -0.2), (0, 2 * math.tan(math.radians(60)), 0), 0.5,
                       0.4, (COPPER, 0.1, 8900.0), (0, 0, 0.2),
                       (0, -2 * math.tan(math.radians(60)), 0)),
    "8B-al-alloy-85deg": (AL_ALLOY, 0.1, (0, 0, -0.2), (0, 2 * math.tan(math.radians(85)), 0),
                          0.5, 0.4, (AL_ALLOY, 0.5, 2.7e6), (0, 0, 0), (0, 0, 0)),
}  # fmt: skip
DEFAULT_ENGINE = ("1-glass", "4-al-oxide-45deg", "6-al-alloy-85deg", "7-copper-60deg")


def _engine_case(name: str) -> None:
    solid, radius, v, w, e, mu, partner, pv, pw = ENGINE_CASES[name]
    kw = {}
    if partner is not None:
        kw = dict(partner=partner, partner_velocity=pv, partner_spin=pw)
    if name.startswith("8"):
        # 50 um of overlap at 0.6 m from the origin: float32 positions (ulp 6e-8 m) would move
        # e by 0.2 %; the engine's float64 positions are the setting for such a scene
        kw["precision"] = "float64"
    vel, ang = engine_impact(solid, radius, v, w, restitution=e, friction=mu, **kw)
    # the same impact through the harness (same law, integrator and geometry; float32 both)
    hk = {}
    if partner is not None:
        hk = dict(solid_b=partner[0], radius_b=partner[1], density_b=partner[2], velocity_b=pv,
                  angular_velocity_b=pw)  # fmt: skip
    r = impact(solid_a=solid, radius_a=radius, velocity_a=v, angular_velocity_a=w,
               restitution=e, friction=mu, steps_per_contact=STEPS, **hk)  # fmt: skip
    scale_v = max(abs(x) for x in v)
    np.testing.assert_allclose(vel[0], r.velocity[0], rtol=0, atol=1e-3 * scale_v)
    scale_w = max(max(abs(x) for x in w), scale_v / radius)
    np.testing.assert_allclose(ang[0], r.angular_velocity[0], rtol=0, atol=1e-3 * scale_w)
    vn = -(v[2] - (pv[2] if pv is not None else 0.0))
    # and the closed forms: the normal rebound e (all cases) ...
    rel_z = vel[0, 2] - (vel[1, 2] if partner is not None else 0.0)
    assert rel_z == pytest.approx(e * vn, rel=0.002)
    if mu > 0 and name[0] in "4568":  # ... and gross sliding: slip falls by 3.5 mu (1 + e) v_n
        s0 = v[0] - w[1] * radius
        s1 = vel[0, 0] - ang[0, 1] * radius
        if partner is not None:
            s1 -= vel[1, 0] + ang[1, 1] * partner[1]
        assert abs(s0 - s1) == pytest.approx(3.5 * mu * (1 + e) * vn, rel=0.02)


@pytest.mark.parametrize("name", DEFAULT_ENGINE)
def test_engine_runs_the_benchmark(name: str) -> None:
    _engine_case(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in ENGINE_CASES if n not in DEFAULT_ENGINE])
def test_engine_runs_the_benchmark_slow(name: str) -> None:
    _engine_case(name)


def _sweep(test: int):
    """Every published input of tests 4-8 as (solid, radius, velocity, spin, e, mu, partner,
    partner velocity, partner spin)."""
    for angle in ANGLES_DEG:
        th = math.radians(angle)
        if test == 4:
            for solid in (AL_OXIDE, AL_ALLOY):
                v = (3.9 * math.sin(th), 0, -3.9 * math.cos(th))
                yield solid, 0.0025, v, (0, 0, 0), 0.98, 0.092, None, None, None
        elif test == 5:
            for solid in (STEEL, POLYETHYLENE):
                yield (solid, 1e-5, (5.0 * math.tan(th), 0, -5.0), (0, 0, 0), 1.0, 0.3, None,
                       None, None)  # fmt: skip
        else:
            w = 2.0 * math.tan(th)  # omega R = v_n tan(theta), R = 0.1 m, v_n = 0.2 m/s
            for solid in (AL_ALLOY, NYLON if test in (6, 8) else COPPER):
                if test == 6:
                    yield solid, 0.1, (0, 0, -0.2), (0, w, 0), 0.5, 0.4, None, None, None
                elif test == 7:
                    yield (solid, 0.1, (0, 0, -0.2), (0, w, 0), 0.5, 0.4,
                           (solid, 0.1, solid.density), (0, 0, 0.2), (0, -w, 0))  # fmt: skip
                else:
                    yield (solid, 0.1, (0, 0, -0.2), (0, w, 0), 0.5, 0.4,
                           (solid, 0.5, 1000 * solid.density), (0, 0, 0), (0, 0, 0))  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("test", [4, 5, 6, 7, 8])
def test_engine_equals_the_harness_over_the_sweeps(test: int) -> None:
    """The engine (ws.Simulation) over every published input of tests 4-8 leaves each impact
    with the harness's velocities within 1e-3 of the incident scale, so the harness's results
    above are the engine's."""
    for solid, radius, v, w, e, mu, partner, pv, pw in _sweep(test):
        kw, hk = {}, {}
        if partner is not None:
            kw = dict(partner=partner, partner_velocity=pv, partner_spin=pw,
                      precision="float64" if test == 8 else "float32")  # fmt: skip
            hk = dict(solid_b=partner[0], radius_b=partner[1], density_b=partner[2],
                      velocity_b=pv, angular_velocity_b=pw)  # fmt: skip
        vel, ang = engine_impact(solid, radius, v, w, restitution=e, friction=mu, **kw)
        r = impact(solid_a=solid, radius_a=radius, velocity_a=v, angular_velocity_a=w,
                   restitution=e, friction=mu, steps_per_contact=STEPS, **hk)  # fmt: skip
        scale_v = max(max(abs(x) for x in v), abs(w[1]) * radius)
        np.testing.assert_allclose(vel[0], r.velocity[0], rtol=0, atol=1e-3 * scale_v)
        np.testing.assert_allclose(ang[0] * radius, r.angular_velocity[0] * radius, rtol=0,
                                   atol=1e-3 * scale_v)  # fmt: skip
