"""Parallel bonds (kernels/bonds.py, warpscrew/bonds.py) against closed forms (issue 34, item 1).

A bond of radius r_b = lambda min(r_i, r_j) has A = pi r_b^2, I = pi r_b^4 / 4, J = pi r_b^4 / 2;
axial stiffness k_n A, shear k_s A, bending k_n I, twisting k_s J (Potyondy & Cundall 2004).
It breaks when sigma = -F_n / A + |M_b| r_b / I > sigma_c or tau = |F_s| / A + |M_t| r_b / J
> tau_c. Strengths are met to within one step's load increment: the breaking tests set dt so
that an increment is below 0.2 % of the strength.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import warpscrew as ws

RADIUS = 1.0e-3  # [m]
DENSITY = 1500.0  # [kg/m^3]
KN = 1.0e10  # normal stiffness per area [N/m^3]
KS = 5.0e9  # shear stiffness per area [N/m^3]
LAMBDA = 1.2  # bond radius ratio
R_B = LAMBDA * RADIUS
AREA = math.pi * R_B**2
INERTIA = 0.25 * math.pi * R_B**4
POLAR = 0.5 * math.pi * R_B**4
MASS = DENSITY * 4.0 / 3.0 * math.pi * RADIUS**3
M_STAR = 0.5 * MASS
STRONG = 1.0e12  # [Pa] a strength never reached


def bonded_pair(
    *,
    gap: float,
    velocity=(0.0, 0.0, 0.0),
    spin=(0.0, 0.0, 0.0),
    normal_strength: float = STRONG,
    shear_strength: float = STRONG,
    dt: float | None = None,
    precision: str = "float64",
) -> ws.Simulation:
    """Sphere 0 at the origin, sphere 1 above it at 2 R + gap, moving with -velocity/+velocity
    and spinning -spin/+spin; no gravity, no walls."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("s", youngs_modulus=1e8, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.5, friction=0.5)
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=KN, shear_stiffness_per_area=KS,
        normal_strength=normal_strength, shear_strength=shear_strength, radius_ratio=LAMBDA,
    )  # fmt: skip
    v, w = np.asarray(velocity), np.asarray(spin)
    b.add_sphere(
        position=(0, 0, 0), radius=RADIUS, material="s", velocity=tuple(-v),
        angular_velocity=tuple(-w),
    )  # fmt: skip
    b.add_sphere(
        position=(0, 0, 2 * RADIUS + gap), radius=RADIUS, material="s", velocity=tuple(v),
        angular_velocity=tuple(w),
    )  # fmt: skip
    if dt is not None:
        b.set_time_step(dt=dt)
    b.set_settings(precision=precision)
    return ws.Simulation(b.build(), device="cpu")


def test_bond_forms_within_the_contact_radius_and_sets_the_time_step():
    # contact radii lambda r touch: |d| <= lambda (r_i + r_j)
    assert bonded_pair(gap=0.39 * RADIUS).bond_count() == 1
    assert bonded_pair(gap=0.41 * RADIUS).bond_count() == 0
    sim = bonded_pair(gap=0.1 * RADIUS)
    # the automatic dt includes the bond: omega dt <= 0.3 for the axial mode at least
    assert sim.dt * math.sqrt(KN * AREA / M_STAR) <= 0.3


def test_two_bonded_spheres_not_touching_oscillate_at_the_bond_frequency():
    # omega^2 = k_n A / m* (surfaces 0.1 R apart: no Hertz contact)
    sim = bonded_pair(gap=0.1 * RADIUS, velocity=(0.0, 0.0, 1e-3))
    gaps, overlap_max = [], -1.0
    for _ in range(2000):
        sim.step(1)
        x = sim.positions()
        gaps.append(x[1, 2] - x[0, 2])
        overlap_max = max(overlap_max, 2 * RADIUS - gaps[-1])
    assert overlap_max < 0.0 and sim.contact_count() == 0
    g = np.asarray(gaps) - 2.1 * RADIUS  # the rest length is the formation distance
    t = sim.dt * np.arange(1, len(g) + 1)
    k = np.where(np.sign(g[:-1]) != np.sign(g[1:]))[0]
    crossings = t[k] - g[k] * (t[k + 1] - t[k]) / (g[k + 1] - g[k])  # linear interpolation
    period = 2.0 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    omega = math.sqrt(KN * AREA / M_STAR)
    assert abs(2.0 * math.pi / period / omega - 1.0) < 1e-2


def stress_history(sim: ws.Simulation, steps: int):
    """Per step: (intact, F_n, |F_s|, M_t, |M_b|, axial extension) of bond 0."""
    bd = sim.bonds
    out = []
    for _ in range(steps):
        sim.step(1)
        x = sim.positions()
        out.append(
            (
                int(bd.intact.numpy()[0]),
                float(bd.normal_force.numpy()[0]),
                float(np.linalg.norm(bd.shear.numpy()[0])),
                float(bd.twist.numpy()[0]),
                float(np.linalg.norm(bd.bend.numpy()[0])),
                float(x[1, 2] - x[0, 2]),
            )
        )
        if not out[-1][0]:
            break
    return np.asarray(out)


def fine_dt() -> float:
    """dt for breaking tests: the largest load increment, the fastest mode's, omega dt
    below 2e-3 of the strength's load at the speeds used (about 1.5 x the breaking speed)."""
    return 1e-3 / math.sqrt(KN * AREA / M_STAR)


def test_axial_stiffness_and_tensile_breaking_force():
    sigma_c = 1.0e5
    f_break = sigma_c * AREA  # closed form: the bond breaks at F_n = -sigma_c A
    # enough kinetic energy to stretch it to F_break: m* v_rel^2 > F_break^2 / (k_n A)
    v = 0.75 * f_break / math.sqrt(KN * AREA * M_STAR)
    sim = bonded_pair(gap=0.0, velocity=(0.0, 0.0, v), normal_strength=sigma_c, dt=fine_dt())
    h = stress_history(sim, 20000)
    intact = h[h[:, 0] == 1]
    # F_n = -k_n A (|d| - |d|_0) while intact (no Hertz force: the spheres part)
    stretch = intact[:, 5] - 2.0 * RADIUS
    assert np.allclose(intact[:, 1], -KN * AREA * stretch, rtol=1e-4, atol=1e-6 * f_break)
    assert h[-1, 0] == 0 and sim.bond_count() == 0
    assert abs(-intact[-1, 1] / f_break - 1.0) < 1e-2  # the last intact step's force


def test_shear_breaking_force():
    tau_c = 1.0e5
    f_break = tau_c * AREA  # closed form: |F_s| = tau_c A (no twist: M_t = 0)
    # twice the axial test's speed: the shear force spins the spheres, which takes part of the
    # kinetic energy (at 0.75 x the pair reaches 0.8 tau_c A and swings back)
    v = 1.5 * f_break / math.sqrt(KS * AREA * M_STAR)
    sim = bonded_pair(gap=0.0, velocity=(v, 0.0, 0.0), shear_strength=tau_c, dt=fine_dt())
    h = stress_history(sim, 20000)
    intact = h[h[:, 0] == 1]
    assert h[-1, 0] == 0
    assert np.all(intact[:, 3] == 0.0)
    assert abs(intact[-1, 2] / f_break - 1.0) < 1e-2


def test_bending_breaking_moment():
    sigma_c = 1.0e5
    m_break = sigma_c * INERTIA / R_B  # closed form: |M_b| r_b / I = sigma_c
    # opposite spins about x: no contact-point slip, pure bending; energy: I_p* w_rel^2 >
    # M_break^2 / (k_n I), I_p* = 0.4 m R^2 / 2
    ip = 0.2 * MASS * RADIUS**2
    w = 0.75 * m_break / math.sqrt(KN * INERTIA * ip)
    sim = bonded_pair(gap=0.0, spin=(w, 0.0, 0.0), normal_strength=sigma_c, dt=fine_dt())
    h = stress_history(sim, 20000)
    intact = h[h[:, 0] == 1]
    assert h[-1, 0] == 0
    assert np.max(intact[:, 2]) < 1e-6 * sigma_c * AREA  # no shear
    assert abs(intact[-1, 4] / m_break - 1.0) < 1e-2


def test_twisting_breaking_moment():
    tau_c = 1.0e5
    m_break = tau_c * POLAR / R_B  # closed form: |M_t| r_b / J = tau_c
    ip = 0.2 * MASS * RADIUS**2
    w = 0.75 * m_break / math.sqrt(KS * POLAR * ip)
    sim = bonded_pair(gap=0.0, spin=(0.0, 0.0, w), shear_strength=tau_c, dt=fine_dt())
    h = stress_history(sim, 20000)
    intact = h[h[:, 0] == 1]
    assert h[-1, 0] == 0
    assert abs(abs(intact[-1, 3]) / m_break - 1.0) < 1e-2


def test_bonds_survive_a_checkpoint_round_trip(tmp_path):
    # a stretching bonded pair, saved mid-swing: resumed, it continues bitwise
    sigma_c = 1.0e5
    f_break = sigma_c * AREA
    v = 0.75 * f_break / math.sqrt(KN * AREA * M_STAR)
    sim = bonded_pair(gap=0.0, velocity=(0.0, 0.0, 0.3 * v), normal_strength=sigma_c)
    sim.step(50)
    path = str(tmp_path / "bonds.npz")
    sim.save_checkpoint(path)
    back = ws.Simulation.resume(path)
    assert back.bond_count() == sim.bond_count() == 1
    for name in ("normal_force", "shear", "twist", "bend", "intact", "pair"):
        assert np.array_equal(getattr(back.bonds, name).numpy(), getattr(sim.bonds, name).numpy())
    sim.step(200)
    back.step(200)
    assert np.array_equal(back.positions(), sim.positions())
    assert np.array_equal(back.bonds.normal_force.numpy(), sim.bonds.normal_force.numpy())


def test_bonds_form_at_the_formation_time():
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("s", youngs_modulus=1e8, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.5, friction=0.5)
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=KN, shear_stiffness_per_area=KS,
        normal_strength=STRONG, shear_strength=STRONG, formation_time=1e-4,
    )  # fmt: skip
    b.add_sphere(position=(0, 0, 0), radius=RADIUS, material="s")
    b.add_sphere(position=(0, 0, 2 * RADIUS), radius=RADIUS, material="s")
    sim = ws.Simulation(b.build(), device="cpu")
    assert sim.bond_count() == 0
    while sim.time < 1e-4 - 0.5 * sim.dt:
        sim.step(1)
    assert sim.bond_count() == 0
    sim.step(1)
    assert sim.bond_count() == 1


def test_bad_bonding_values_are_refused():
    b = ws.SceneBuilder()
    b.add_material("s", youngs_modulus=1e8, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.5, friction=0.5)
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=-1.0, shear_stiffness_per_area=KS,
        normal_strength=1.0, shear_strength=1.0,
    )  # fmt: skip
    with pytest.raises(ws.SceneError, match="normal_stiffness_per_area"):
        b.build()


def cantilever_deflection(loads, x, c, kb, ks):
    """Tip deflection of a chain of rigid spheres joined by springs in series (closed form):
    loads P_i [N] at the sphere centres x_i [m], joints (bonds) at the contact points c_k [m]
    from the clamp side, rotational stiffness kb = k_n I [N m], shear stiffness ks = k_s A
    [N/m]. Joint k carries V_k = sum_{i >= k} P_i and M_k = sum_{i >= k} P_i (x_i - c_k); its
    rotation M_k / kb turns everything beyond it about c_k and its slip V_k / ks moves it:
        w_tip = sum_k M_k (x_tip - c_k) / kb + sum_k V_k / ks."""
    loads, x, c = map(np.asarray, (loads, x, c))
    w = 0.0
    for k in range(len(c)):
        v_k = loads[k:].sum()
        m_k = (loads[k:] * (x[k:] - c[k])).sum()
        w += m_k * (x[-1] - c[k]) / kb + v_k / ks
    return w


def test_bonded_cantilever_deflects_as_a_discrete_beam():
    # Two cantilevers of N bonded spheres (radius R, the tip sphere 4 x heavier) either side of
    # a heavy anchor sphere (radius 2 R) resting on a floor: by symmetry the anchor neither
    # turns nor moves sideways, so each beam is clamped at its first bond. Under gravity the
    # undamped beam swings about its static shape; the tip's mean deflection over whole periods
    # is the static one, compared with the springs-in-series closed form (within 2 %), and
    # that, for a tip load, with the equivalent continuous beam (below)
    n = 6
    rho_anchor, rho_tip = 1.0e3 * DENSITY, 4.0 * DENSITY
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -1.0))  # g set below, once the closed form is known
    mats = {"s": DENSITY, "tip": rho_tip, "anchor": rho_anchor}
    for name, rho in mats.items():
        b.add_material(name, youngs_modulus=1e8, poisson_ratio=0.3, density=rho)
    b.add_material("floor", youngs_modulus=1e9, poisson_ratio=0.3, density=DENSITY)
    names = [*mats, "floor"]
    for i, a in enumerate(names):
        for c_ in names[i:]:
            b.set_interaction(a, c_, restitution=0.5, friction=0.5)
    for a, c_ in (("s", "s"), ("s", "tip"), ("s", "anchor")):
        b.set_bonding(
            a, c_, normal_stiffness_per_area=KN, shear_stiffness_per_area=KS,
            normal_strength=STRONG, shear_strength=STRONG, radius_ratio=LAMBDA,
        )  # fmt: skip
    m, m_tip = MASS, 4.0 * MASS
    x = np.array([3.0 * RADIUS + 2.0 * RADIUS * k for k in range(n)])  # centres from the anchor
    c = np.array([2.0 * RADIUS + 2.0 * RADIUS * k for k in range(n)])  # joints
    per_g = np.array([m] * (n - 1) + [m_tip])
    kb, ks = KN * INERTIA, KS * AREA
    g = 0.02 * RADIUS / cantilever_deflection(per_g, x, c, kb, ks)  # tip deflection 0.02 R
    expected = cantilever_deflection(per_g * g, x, c, kb, ks)
    # the anchor seated at its Hertz overlap under the whole weight (no initial bounce)
    m_anchor = rho_anchor * 4.0 / 3.0 * math.pi * (2.0 * RADIUS) ** 3
    weight = g * (m_anchor + 2.0 * per_g.sum())
    e_star = 1.0 / ((1 - 0.09) / 1e8 + (1 - 0.09) / 1e9)
    seat = (weight / (4.0 / 3.0 * e_star * math.sqrt(2.0 * RADIUS))) ** (2.0 / 3.0)
    z = 2.0 * RADIUS - seat
    b.add_sphere(position=(0, 0, z), radius=2.0 * RADIUS, material="anchor")
    for side in (-1.0, 1.0):
        for k in range(n):
            b.add_sphere(
                position=(side * x[k], 0, z), radius=RADIUS, material="tip" if k == n - 1 else "s"
            )
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="floor")
    b.set_settings(precision="float64")
    sc = b.build().with_overrides({"gravity": (0.0, 0.0, -g)})
    sim = ws.Simulation(sc, device="cpu")
    assert sim.bond_count() == 2 * n
    omega = math.sqrt(3.0 * kb * 2.0 * RADIUS / (x[-1] - c[0]) ** 3 / (m_tip + 0.24 * n * m))
    steps = int(12 * 2.0 * math.pi / omega / sim.dt)
    tip = np.empty(steps)
    for s in range(steps):
        sim.step(1)
        p = sim.positions()
        tip[s] = p[0, 2] - 0.5 * (p[n, 2] + p[2 * n, 2])  # below the anchor's centre
    peaks = [s for s in range(1, steps - 1) if tip[s] >= tip[s - 1] and tip[s] > tip[s + 1]]
    mean = tip[peaks[0] : peaks[-1]].mean()  # whole periods of the first mode
    assert abs(mean / expected - 1.0) < 2e-2
    # the equivalent continuous beam of a tip load: each bond owns one spacing 2 R, so the
    # beam is L = 2 R N long (clamped half a spacing inside the anchor), E I = k_n I 2 R,
    # G A = k_s A 2 R: w = P L^3 / (3 E I) + P L / (G A) (Timoshenko), within 1 % at N = 6
    # (the chain's joints sit at the bond spacing's ends: -0.68 % at N = 6, -0.25 % at 10)
    length, ei, ga = 2.0 * RADIUS * n, kb * 2.0 * RADIUS, ks * 2.0 * RADIUS
    unit = cantilever_deflection([0.0] * (n - 1) + [1.0], x, c, kb, ks)
    assert abs(unit / (length**3 / (3.0 * ei) + length / ga) - 1.0) < 1e-2


def test_bond_count_is_a_probe():
    # a pulled pair breaks: the series holds 1 at t = 0 and 0 at the end
    sigma_c = 1.0e5
    v = 0.75 * sigma_c * AREA / math.sqrt(KN * AREA * M_STAR)
    sim = bonded_pair(gap=0.0, velocity=(0.0, 0.0, v), normal_strength=sigma_c)
    sim.run(duration=2e-4)
    counts = sim.results.series["bond_count"]
    assert counts[0] == 1.0 and counts[-1] == 0.0 == sim.bond_count()


def test_cohesion_and_bonds_survive_usd_and_overrides(tmp_path):
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("s", youngs_modulus=1e8, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.5, friction=0.5, cohesion_energy=0.05)
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=KN, shear_stiffness_per_area=KS,
        normal_strength=1e6, shear_strength=2e6, radius_ratio=0.8, formation_time=0.01,
    )  # fmt: skip
    b.add_sphere(position=(0, 0, RADIUS), radius=RADIUS, material="s")
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="s")
    scene = b.build()
    for ext in ("usda", "usdc"):
        path = str(tmp_path / f"s.{ext}")
        scene.save(path)
        assert ws.load_scene(path) == scene
    over = scene.with_overrides(
        {"interactions.s/s.cohesion_energy": "0.1", "bonding.s/s.normal_strength": "5e5"}
    )
    assert over.interactions[0].cohesion_energy == 0.1
    assert over.bondings[0].normal_strength == 5e5
    with pytest.raises(ws.SceneError, match="bonding.s/s|normal_strength"):
        scene.with_overrides({"bonding.s/s.normal_strength": -1.0})


def agglomerate(*, kn: float, strength: float, speed: float) -> ws.Simulation:
    """A 3 x 3 x 3 bonded cube of touching spheres flying at ``speed`` into a wall (no
    gravity), the automatic dt."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("s", youngs_modulus=1e8, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.5, friction=0.5)
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=kn, shear_stiffness_per_area=0.5 * kn,
        normal_strength=strength, shear_strength=strength,
    )  # fmt: skip
    for i in range(3):
        for j in range(3):
            for k in range(3):
                p = (2 * RADIUS * i, 2 * RADIUS * j, 2 * RADIUS * (k + 1) + 0.1 * RADIUS)
                b.add_sphere(position=p, radius=RADIUS, material="s", velocity=(0, 0, -speed))
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="s")
    b.set_time_step(max_impact_speed=speed)
    return ws.Simulation(b.build(), device="cpu")


@pytest.mark.parametrize(
    ("kn", "strength", "speed"),
    [(1.0e14, STRONG, 1.0), (KN, 1.0e4, 5.0)],
    ids=["very_stiff_bonds", "agglomerate_breaks_at_5_m_s"],
)
def test_bonded_agglomerate_hitting_a_wall_stays_bounded(kn, strength, speed):
    # stability at the extremes: very stiff bonds at the automatic dt (which includes them), and
    # an agglomerate at 5 m/s (above the paper's 400 rpm tip speed, 1.5 m/s) that breaks. Bonds
    # are undamped and the contacts dissipate: the kinetic energy never exceeds the initial
    # m v^2 / 2 by more than the bonds' elastic energy can hold (here: 1 %), nothing escapes
    sim = agglomerate(kn=kn, strength=strength, speed=speed)
    formed = sim.bond_count()
    assert formed == 54  # 3 x 3 x 2 bonds along each of the three axes
    ke0 = sim.kinetic_energy()
    ke_max, touched = ke0, 0
    end = 3.0 * (0.1 * RADIUS) / speed + 2e-4  # through the gap, the impact and the rebound
    while sim.time < end:
        sim.step(100)
        ke_max = max(ke_max, sim.kinetic_energy())
        touched = max(touched, sim.contact_count())
        assert np.isfinite(sim.positions()).all()
    assert touched > 0  # it did hit the wall
    assert ke_max <= 1.01 * ke0
    assert sim.positions()[:, 2].min() > 0.0  # all above the wall
    if strength < STRONG:
        assert sim.bond_count() < formed  # the impact broke bonds


def test_a_fixed_dt_above_the_bonds_stability_bound_is_refused():
    # velocity Verlet is unstable past omega dt = 2 (omega^2 >= 2 k_n A / m for two spheres)
    dt = 2.5 / math.sqrt(KN * AREA / M_STAR)
    with pytest.raises(ws.SceneError, match="time_step"):
        bonded_pair(gap=0.0, dt=dt)
    sim = bonded_pair(gap=0.0)
    assert "parallel bonds" in sim.time_step_report.describe()


def cohesive_bonded_bed(threads: int) -> ws.Simulation:
    """4 x 4 x 4 touching starch spheres, cohesive and bonded (weak bonds), dropped on a plane."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("s", youngs_modulus=1e7, poisson_ratio=0.3, density=DENSITY)
    b.set_interaction("s", "s", restitution=0.3, friction=0.5, rolling_friction=0.01,
                      cohesion_energy=0.05)  # fmt: skip
    b.set_bonding(
        "s", "s", normal_stiffness_per_area=KN, shear_stiffness_per_area=KS,
        normal_strength=1e3, shear_strength=1e3,
    )  # fmt: skip
    for i in range(4):
        for j in range(4):
            for k in range(4):
                p = (2 * RADIUS * i, 2 * RADIUS * j, RADIUS * (2 * k + 1) + 1e-3)
                b.add_sphere(position=p, radius=RADIUS, material="s", velocity=(0, 0, -2.0))
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="s")
    return ws.Simulation(b.build(), device="cpu", threads=threads)


def test_cohesion_and_bonds_are_bitwise_over_cpu_threads():
    one, two = cohesive_bonded_bed(1), cohesive_bonded_bed(2)
    assert one.bond_count() == 144  # 4 x 4 x 3 along each axis
    one.step(1000)
    two.step(1000)
    assert one.bond_count() < 144  # the landing broke some
    assert np.array_equal(one.positions(), two.positions())
    assert np.array_equal(one.angular_velocities(), two.angular_velocities())
    assert np.array_equal(one.bonds.intact.numpy(), two.bonds.intact.numpy())


def test_energy_balance_over_a_tensile_break():
    # the bond is conservative until it breaks, and its break loses its elastic energy:
    # KE_after = KE_0 - F_b^2 / (2 k_n A), F_b the last intact force (no Hertz contact: the
    # spheres only part; no rotation: a head-on pull)
    sigma_c = 1.0e5
    f_break = sigma_c * AREA
    v = 0.75 * f_break / math.sqrt(KN * AREA * M_STAR)
    sim = bonded_pair(gap=0.0, velocity=(0.0, 0.0, v), normal_strength=sigma_c, dt=fine_dt())
    ke0 = sim.kinetic_energy()
    h = stress_history(sim, 20000)
    f_b = -h[h[:, 0] == 1][-1, 1]
    sim.step(10)
    expected = ke0 - f_b**2 / (2.0 * KN * AREA)
    assert abs(sim.kinetic_energy() / expected - 1.0) < 1e-3


def test_formation_finds_pairs_across_a_periodic_seam():
    # nearest image along the period: spheres at s = 1 mm and s = L - 0.9 mm are 1.9 mm apart
    from warpscrew.bonds import _close_pairs

    length = 0.16
    x = np.array([[1e-3, 0, 0], [length - 0.9e-3, 0, 0], [0.05, 0, 0], [0.0515, 0, 0]])
    pairs = _close_pairs(x, np.full(4, RADIUS), 1.0, np.array([length, 0.0, 0.0]))
    assert pairs.tolist() == [[0, 1], [2, 3]]
    assert _close_pairs(x, np.full(4, RADIUS), 1.0, np.zeros(3)).tolist() == [[2, 3]]
