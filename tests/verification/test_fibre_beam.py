"""Verification of the flexible-fibre bonded rod (warpscrew.fibre) against closed forms.

Nylon (E = 3.2 GPa, nu = 0.28, rho = 1130 kg/m^3), d = 1 mm, L = 26 mm unless stated. The
fibre lies along +x from the origin (clamped there), loads act along -z. Static cases relax with
damping = 1 (the first bending mode critically damped) until the tip stops moving.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest
import warp as wp

from warpscrew.errors import SceneError
from warpscrew.fibre import STABLE_DT_SAFETY, FibreSystem, FibreWallProps, _quat_mul
from warpscrew.scene import Fibre, Material, Settings, Tube

wp.config.log_level = 0

NYLON = Material("nylon", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
PVC = Material("pvc", youngs_modulus=3.0e9, poisson_ratio=0.38, density=1400.0)
E, RHO, D, L = NYLON.youngs_modulus, NYLON.density, 1.0e-3, 0.026
G = NYLON.shear_modulus
AREA = math.pi * D**2 / 4.0
I_AREA = math.pi * D**4 / 64.0
EI = E * I_AREA
DEVICE = os.environ.get("WARPSCREW_TEST_DEVICE", "cpu")


def make_system(segments=8, damping=1.0, gravity=(0.0, 0.0, 0.0), settings=None, **fibre_kw):
    kw = dict(
        root=(0.0, 0.0, 0.0),
        direction=(1.0, 0.0, 0.0),
        length=L,
        diameter=D,
        material="nylon",
        segments=segments,
        damping=damping,
    )
    kw.update(fibre_kw)
    return FibreSystem.from_fibres(
        [Fibre(**kw)],
        {"nylon": NYLON},
        device=DEVICE,
        settings=settings or Settings(),
        gravity=gravity,
    )


def set_tip_load(fs, force):
    ext = np.zeros((fs.fibre_count * fs.nodes_per_fibre, 3), dtype=np.float32)
    ext[fs.nodes_per_fibre - 1] = force
    fs.node_external_force.assign(ext)


def relax(fs, max_time=0.05, chunk_time=1.0e-3, tol=1.0e-5):
    """Advance at stable_dt until the tip moves less than tol (relative) over a chunk."""
    dt = fs.stable_dt()
    steps = max(1, int(chunk_time / dt))
    prev = fs.nodes()[0, -1].copy()
    for _ in range(int(max_time / chunk_time)):
        fs.advance(dt, steps)
        tip = fs.nodes()[0, -1].copy()
        if np.linalg.norm(tip - prev) <= tol * np.linalg.norm(tip - [L, 0, 0]):
            return tip
        prev = tip
    raise AssertionError("static case did not converge")


def pluck(fs, tip_deflection):
    """Initial shape: the Euler-Bernoulli tip-load shape w(s) = w_L (3 L s^2 - s^3)/(2 L^3)
    (mostly the first mode), node frames along its slope, at rest."""
    n = fs.segments
    s = np.linspace(0.0, L, n + 1)
    w = tip_deflection * (3 * L * s**2 - s**3) / (2 * L**3)
    slope = tip_deflection * (6 * L * s - 3 * s**2) / (2 * L**3)
    q0 = np.array([0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])  # e_z -> e_x
    quats = [
        _quat_mul(np.array([0.0, math.sin(a / 2), 0.0, math.cos(a / 2)]), q0)
        for a in -np.arctan(slope)
    ]
    fs.node_position.assign(np.stack([s, 0 * s, w], 1).astype(np.float32))
    fs.node_orientation.assign(np.array(quats, dtype=np.float32))


def free_vibration(segments, damping, periods=6, samples=40):
    """Tip deflection history (t, z) after a small pluck (w_L = 1e-4 m ~ 0.4 % L)."""
    fs = make_system(segments=segments, damping=damping)
    pluck(fs, 1.0e-4)
    period = 1.0 / F1
    sub = max(1, math.ceil(period / samples / fs.stable_dt()))
    h = period / samples / sub
    z = []
    for _ in range(periods * samples):
        fs.advance(h, sub)
        z.append(float(fs.nodes()[0, -1, 2]))
    t = (np.arange(len(z)) + 1) * h * sub
    return t, np.array(z)


# first bending frequency of the Euler-Bernoulli cantilever [Hz]
F1 = 1.8751**2 / (2 * math.pi * L**2) * math.sqrt(EI / (RHO * AREA))


@functools.cache
def simulated(case: str, segments: int) -> tuple[float, float]:
    """(simulated, closed form) of a verification case at a given segment count."""
    if case == "tip_load":
        p = 3 * EI * 0.01 * L / L**3  # tip deflection ~ 1 % of L: linear regime
        fs = make_system(segments)
        set_tip_load(fs, (0.0, 0.0, -p))
        tip = relax(fs)
        return -float(tip[2]), p * L**3 / (3 * EI)  # delta = P L^3 / (3 E I)
    if case == "own_weight":
        g = 500.0  # amplified gravity: delta ~ 0.6 % L, well above float32 resolution
        q = RHO * AREA * g
        fs = make_system(segments, gravity=(0.0, 0.0, -g))
        tip = relax(fs)
        return -float(tip[2]), q * L**4 / (8 * EI)  # delta = q L^4 / (8 E I)
    if case == "frequency":
        t, z = free_vibration(segments, damping=0.0)
        i = np.where(np.sign(z[:-1]) != np.sign(z[1:]))[0]
        tc = t[i] - z[i] * (t[i + 1] - t[i]) / (z[i + 1] - z[i])
        f = (len(tc) - 1) / (2.0 * (tc[-1] - tc[0]))
        return f, F1  # f1 = 1.8751^2/(2 pi L^2) sqrt(E I/(rho A))
    raise KeyError(case)


def rel_error(case, segments):
    sim, exact = simulated(case, segments)
    return sim / exact - 1.0


CASES = ("tip_load", "own_weight", "frequency")


@pytest.mark.parametrize("segments", [8, 16])
@pytest.mark.parametrize("case", CASES)
def test_closed_form_within_3_percent(case, segments):
    # tip_load: delta = P L^3/(3 E I); own_weight: delta = q L^4/(8 E I);
    # frequency: f1 = 1.8751^2/(2 pi L^2) sqrt(E I/(rho A))
    assert abs(rel_error(case, segments)) < 0.03


KAPPA = 0.9  # shear coefficient of the bonds (warpscrew.fibre.SHEAR_COEFFICIENT)


def timoshenko(case):
    """The Timoshenko-beam answers the discrete rod converges to (shear compliance added)."""
    if case == "tip_load":
        p = 3 * EI * 0.01 * L / L**3
        return p * L**3 / (3 * EI) + p * L / (KAPPA * G * AREA)  # + P L/(kappa G A)
    q = RHO * AREA * 500.0
    return q * L**4 / (8 * EI) + q * L**2 / (2 * KAPPA * G * AREA)  # + q L^2/(2 kappa G A)


@pytest.mark.parametrize("case", ["tip_load", "frequency"])
def test_error_falls_with_segments(case):
    # second order in L0 = L/n: each halving of L0 cuts the error by > 2x (observed 3.9x for
    # the tip load against the Timoshenko deflection, 3.4x then 2.5x for the frequency, which
    # approaches the rotary-inertia/shear floor of the real rod)
    if case == "tip_load":
        e4, e8, e16 = (abs(simulated(case, n)[0] / timoshenko(case) - 1) for n in (4, 8, 16))
    else:
        e4, e8, e16 = (abs(rel_error(case, n)) for n in (4, 8, 16))
    assert e8 < 0.5 * e4
    assert e16 < 0.5 * e8


@pytest.mark.parametrize("segments", [4, 8, 16])
def test_own_weight_is_nodally_exact(segments):
    # lumped node weights (half at the tip) with midpoint bond moments reproduce the Timoshenko
    # deflection q L^4/(8 E I) + q L^2/(2 kappa G A) at every resolution (to float32 noise)
    assert abs(simulated("own_weight", segments)[0] / timoshenko("own_weight") - 1) < 2e-4


def test_log_decrement_matches_damping_ratio():
    zeta = 0.05
    t, z = free_vibration(8, damping=zeta, periods=6, samples=40)
    peaks = [
        i for i in range(1, len(z) - 1) if abs(z[i]) >= abs(z[i - 1]) and abs(z[i]) >= abs(z[i + 1])
    ]
    amp = np.abs(z[peaks])
    delta = 2.0 * float(np.mean(np.log(amp[:-1] / amp[1:])))  # half-period peaks -> x2
    zeta_measured = delta / math.sqrt(4 * math.pi**2 + delta**2)
    # log decrement delta = 2 pi zeta / sqrt(1 - zeta^2)  <=>  zeta = delta/sqrt(4 pi^2 + delta^2)
    assert abs(zeta_measured / zeta - 1.0) < 0.03


def elastica_tip(alpha: float) -> tuple[float, float]:
    """Tip (x/L, -y/L) of the cantilever elastica under a dead tip load, alpha = P L^2/(E I).

    With the tangent angle phi(s) below the horizontal: phi'' = -alpha cos(phi) (s in units of
    L), phi(0) = 0, phi'(1) = 0 (no moment at the tip); x' = cos phi, y' = sin phi. Shooting on
    phi'(0) with RK4 and bisection (Bisshopp & Drucker 1945: alpha = 1 -> 0.3017, 0.9436).
    """

    def shoot(k0, n=400):
        y = np.array([0.0, k0, 0.0, 0.0])  # phi, phi', x, y

        def f(v):
            return np.array([v[1], -alpha * math.cos(v[0]), math.cos(v[0]), math.sin(v[0])])

        h = 1.0 / n
        for _ in range(n):
            a = f(y)
            b = f(y + 0.5 * h * a)
            c = f(y + 0.5 * h * b)
            d = f(y + h * c)
            y = y + h / 6.0 * (a + 2 * b + 2 * c + d)
        return y

    lo, hi = 0.0, alpha  # phi'(0) = M(0)/EI <= alpha
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if shoot(mid)[1] > 0.0:
            hi = mid
        else:
            lo = mid
    end = shoot(0.5 * (lo + hi))
    return float(end[2]), float(end[3])


def test_elastica_reference_values():
    # Bisshopp & Drucker (1945), P L^2/(E I) = 1: vertical 0.30172 L, horizontal 0.94360 L
    x, y = elastica_tip(1.0)
    assert abs(y - 0.30172) < 2e-4 and abs(x - 0.94360) < 2e-4


@pytest.mark.parametrize("alpha", [1.0, 3.0])
def test_large_deflection_matches_elastica(alpha):
    fs = make_system(8)
    p = alpha * EI / L**2
    set_tip_load(fs, (0.0, 0.0, -p))
    tip = relax(fs, max_time=0.1)
    x, y = elastica_tip(alpha)
    # tip deflections from the elastica (geometrically exact), within 3 % of L
    assert abs(-tip[2] / L - y) < 0.03 * y
    assert abs(tip[0] / L - x) < 0.03 * x


def test_momentum_balance_free_fibre():
    # an unclamped fibre with random velocities: internal bond loads (elastic and damping) are
    # equal and opposite with the right moment arm, so P = sum m v and
    # H = sum (x x m v + I w) are constant
    fs = make_system(8, damping=0.3, clamped=False)
    rng = np.random.default_rng(1)
    n = fs.nodes_per_fibre
    fs.node_velocity.assign(rng.normal(0, 0.05, (n, 3)).astype(np.float32))
    fs.node_angular_velocity.assign(rng.normal(0, 20.0, (n, 3)).astype(np.float32))
    m = fs.node_mass.numpy().astype(np.float64)
    inertia = fs.node_inertia.numpy().astype(np.float64)

    def momenta():
        x = fs.node_position.numpy().astype(np.float64)
        v = fs.node_velocity.numpy().astype(np.float64)
        w = fs.node_angular_velocity.numpy().astype(np.float64)
        return (m[:, None] * v).sum(0), (np.cross(x, m[:, None] * v) + inertia[:, None] * w).sum(0)

    p0, h0 = momenta()
    fs.advance(fs.stable_dt(), 3000)
    p1, h1 = momenta()
    assert np.linalg.norm(p1 - p0) < 1e-4 * np.linalg.norm(p0)
    assert np.linalg.norm(h1 - h0) < 1e-4 * np.linalg.norm(h0)
    # and the fibre really deformed and moved (the check is not vacuous)
    assert fs.elastic_energy() > 0.0


def test_stable_dt_bound_is_meaningful():
    # the bound is SAFETY * 2/omega_max (linear chain); at the bound a plucked fibre stays
    # bounded, at 1.3x the linear limit 2/omega_max the explicit scheme diverges
    from warpscrew.fibre import STABLE_DT_SAFETY

    for factor, stable in ((1.0, True), (1.3 / STABLE_DT_SAFETY, False)):
        fs = make_system(8, damping=0.0)
        pluck(fs, 1.0e-4)
        fs.advance(factor * fs.stable_dt(), 4000)
        x = fs.nodes()
        finite = bool(np.all(np.isfinite(x))) and float(np.abs(x[0, -1, 2])) < 2e-4
        assert finite == stable


def test_fibre_step_safety_scales_the_bound_and_is_capped():
    # stable_dt = s * 2/omega_max * (sqrt(1 + z^2) - z): linear in s = settings.fibre_step_safety
    base = make_system(8)
    fast = make_system(8, settings=Settings(fibre_step_safety=0.8))
    assert fast.stable_dt() == pytest.approx(base.stable_dt() * 0.8 / STABLE_DT_SAFETY, rel=1e-12)
    dt = 1.0e-5
    assert fast.substep_count(dt) == math.ceil(dt / fast.stable_dt())
    assert fast.substep_count(dt) < base.substep_count(dt)
    # past the cap (plucked fibres diverge at 0.94-1.02) a scene is refused, naming the key
    for bad in (0.0, 0.81, 1.0):
        with pytest.raises(SceneError, match="fibre_step_safety"):
            Settings(fibre_step_safety=bad).validate()


@pytest.mark.parametrize("zeta", [0.0, 0.3, 1.0])
def test_plucked_fibre_stays_bounded_at_the_largest_step_safety(zeta):
    # the extreme of the knob: at fibre_step_safety = FIBRE_STEP_SAFETY_MAX a plucked fibre's
    # tip stays within its initial deflection (free vibration, energy non-increasing: |w| <= w0)
    from warpscrew.scene import FIBRE_STEP_SAFETY_MAX

    fs = make_system(8, damping=zeta, settings=Settings(fibre_step_safety=FIBRE_STEP_SAFETY_MAX))
    pluck(fs, 1.0e-4)
    fs.advance(fs.stable_dt(), 4000)
    x = fs.nodes()
    assert np.all(np.isfinite(x))
    assert float(np.abs(x[0, -1, 2])) < 1.05e-4


def test_axial_scaled_raises_dt_and_adds_shear_compliance():
    scale = 0.01
    st = Settings(fibre_treatment="axial_scaled", fibre_axial_stiffness_scale=scale)
    fs = make_system(8, settings=st)
    assert fs.stable_dt() > 3.0 * make_system(8).stable_dt()
    p = 3 * EI * 0.01 * L / L**3
    set_tip_load(fs, (0.0, 0.0, -p))
    tip = relax(fs)
    kappa = 0.9
    # Timoshenko cantilever with the shear stiffness scaled by s:
    # delta = P L^3/(3 E I) + P L/(s kappa G A)
    exact = p * L**3 / (3 * EI) + p * L / (scale * kappa * G * AREA)
    assert abs(-tip[2] / exact - 1.0) < 0.03


# --------------------------------------------------------------------------------------------
# carrier, wall contact, root torque
# --------------------------------------------------------------------------------------------

SHAFT_R, TUBE_R, OMEGA, TILT_DEG, T_END = 0.010, 0.035, 40.0, 20.0, 0.010


def rotating_fibre_in_tube(friction=0.3, steps_per_sample=25, step_safety=None):
    """One fibre on a shaft (r_s = 10 mm) turning at 40 rad/s inside a tube R = 35 mm; the fibre
    leaves the shaft 20 deg behind the radial (trailing), its tip 1.1 mm beyond the wall. The
    wall is moved in from beyond the tip over 3 ms while the shaft turns, then the fibre runs
    7 ms more (steady from ~7 ms); returns the system and per-sample (t, drive torque, wall
    moment about the axis, wall normal force). ``step_safety``: settings.fibre_step_safety
    (None: the default). (A radial fibre first carries the wall as a
    column, held straight by tip friction up to ~8x the Euler load, and buckles backwards only
    over many ms.)"""
    tube = Tube(origin=(0, 0, -0.02), axis=(0, 0, 1), radius=TUBE_R, length=0.04, material="pvc")
    props = FibreWallProps.from_materials(NYLON, PVC, restitution=0.5, friction=friction)
    tilt = math.radians(TILT_DEG)
    fibre = Fibre(
        root=(SHAFT_R, 0.0, 0.0),
        direction=(math.cos(tilt), -math.sin(tilt), 0.0),
        length=L,
        diameter=D,
        material="nylon",
        segments=8,
        damping=0.3,
        carrier="shaft",
    )
    fs = FibreSystem.from_fibres(
        [fibre],
        {"nylon": NYLON},
        device=DEVICE,
        settings=Settings() if step_safety is None else Settings(fibre_step_safety=step_safety),
        tube=tube,
        tube_contact=props,
        gravity=(0, 0, -9.81),
    )
    dt = fs.stable_dt()
    outer = steps_per_sample * dt
    angle, t = 0.0, 0.0
    r_start = SHAFT_R + L + D
    samples = []
    while t < T_END:
        fs.set_wall_radius(max(TUBE_R, r_start - (r_start - TUBE_R) * t / 0.003))
        fs.substep(outer, angle, OMEGA)
        angle += OMEGA * outer
        t += outer
        x = fs.node_position.numpy().astype(np.float64)
        f = fs.node_wall_force.numpy().astype(np.float64)
        rho = x.copy()
        rho[:, 2] = 0.0
        radial = rho / np.linalg.norm(rho, axis=1)[:, None]
        contact = x + 0.5 * D * radial  # contact point on the wall side of the node sphere
        moment = float(np.cross(contact, f)[:, 2].sum())
        normal = float(-(f * radial).sum())
        samples.append((t, fs.root_torque(), moment, normal))
    return fs, np.array(samples)


@functools.cache
def _rotating_case():
    return rotating_fibre_in_tube()


def test_drive_torque_equals_wall_moment_in_steady_rotation():
    fs, s = _rotating_case()
    steady = s[s[:, 0] > T_END - 0.002]
    torque, moment, normal = steady[:, 1].mean(), steady[:, 2].mean(), steady[:, 3].mean()
    assert normal > 0.0 and torque > 0.0
    # steady: the two halves of the window agree within 1 %
    half = len(steady) // 2
    assert abs(steady[:half, 1].mean() / steady[half:, 1].mean() - 1.0) < 0.01
    # angular momentum about the axis is constant in steady rotation: T_drive + M_wall = 0
    assert abs(torque + moment) < 0.03 * abs(torque)
    # sliding tip: the normal force is radial, so M_wall = -mu F_n R (Coulomb at the tip)
    mu = 0.3
    assert abs(torque / (mu * normal * TUBE_R) - 1.0) < 0.05


def test_sliding_tip_torque_at_the_largest_step_safety():
    # the wall contact's Hertz stiffening at the knob's extreme: the steady drive torque is
    # still the sliding tip's Coulomb moment T = mu F_n R and equals the default step's
    from warpscrew.scene import FIBRE_STEP_SAFETY_MAX

    fs, s = rotating_fibre_in_tube(step_safety=FIBRE_STEP_SAFETY_MAX)
    steady = s[s[:, 0] > T_END - 0.002]
    torque, normal = steady[:, 1].mean(), steady[:, 3].mean()
    assert abs(torque / (0.3 * normal * TUBE_R) - 1.0) < 0.05
    _, s0 = _rotating_case()
    torque0 = s0[s0[:, 0] > T_END - 0.002, 1].mean()
    assert abs(torque / torque0 - 1.0) < 0.01


def test_wall_force_order_of_magnitude_of_beam_estimate():
    fs, s = _rotating_case()
    normal = s[s[:, 0] > T_END - 0.002, 3].mean()
    # the paper's Eq. (1), dN_1 = pi^3 E d^4/(256 l^2), is the Euler load pi^2 E I/(4 l^2) of
    # the clamped-free column: a fibre pressed against the wall carries a load of that order
    dn1 = math.pi**3 * E * D**4 / (256 * L**2)
    assert 0.1 < normal / dn1 < 10.0
    # the fibre is bent: its tip lies inside the wall (node centre at R - r, within 1 %)
    tip = fs.nodes()[0, -1]
    assert abs(math.hypot(tip[0], tip[1]) - (TUBE_R - 0.5 * D)) < 0.01 * D


def test_root_torque_bitwise_repeatable():
    a = rotating_fibre_in_tube(steps_per_sample=50)[1][-5:, 1]
    b = rotating_fibre_in_tube(steps_per_sample=50)[1][-5:, 1]
    assert np.array_equal(a, b)


def test_rigid_fibre_root_torque_is_load_moment():
    # rigid treatment: the fibre follows the carrier, and the drive carries the tangential tip
    # load F at radius r_s + L: T = F (r_s + L)
    st = Settings(fibre_treatment="rigid")
    fs = FibreSystem.from_fibres(
        [
            Fibre(
                root=(SHAFT_R, 0, 0),
                direction=(1, 0, 0),
                length=L,
                diameter=D,
                material="nylon",
                carrier="shaft",
            )
        ],
        {"nylon": NYLON},
        device=DEVICE,
        settings=st,
        gravity=(0, 0, 0),
    )
    f = 0.1
    set_tip_load(fs, (0.0, -f, 0.0))  # opposing rotation at angle 0 (tangent is +y)
    fs.substep(1e-4, 0.0, OMEGA)
    assert abs(fs.root_torque() / (f * (SHAFT_R + L)) - 1.0) < 1e-5
    # the nodes moved rigidly with the carrier: the tip stays at radius r_s + L
    tip = fs.nodes()[0, -1]
    assert abs(math.hypot(tip[0], tip[1]) - (SHAFT_R + L)) < 1e-7


def test_mixed_segment_counts_raise_scene_error():
    f8 = Fibre(root=(0, 0, 0), direction=(1, 0, 0), length=L, diameter=D, material="nylon")
    f4 = Fibre(
        root=(0, 0, 0), direction=(1, 0, 0), length=L, diameter=D, material="nylon", segments=4
    )
    with pytest.raises(SceneError, match="segments"):
        FibreSystem.from_fibres([f8, f4], {"nylon": NYLON}, device=DEVICE, settings=Settings())


# --------------------------------------------------------------------------------------------
# quasi-static treatment: static equilibrium at every outer step
# --------------------------------------------------------------------------------------------

QS = Settings(fibre_treatment="quasi_static")


def test_quasi_static_tip_load_in_one_step():
    # one outer step from the straight fibre: delta = P L^3/(3 E I) (Euler-Bernoulli), the same
    # discrete statics as the relaxed substep case (-0.32 % at n = 8), no bond time step
    fs = make_system(8, settings=QS)
    assert math.isinf(fs.stable_dt()) and fs.substep_count(1e-3) == 1
    p = 3 * EI * 0.01 * L / L**3
    set_tip_load(fs, (0.0, 0.0, -p))
    fs.substep(1e-5, 0.0, 0.0)
    exact = p * L**3 / (3 * EI)
    assert abs(-fs.nodes()[0, -1, 2] / exact - 1.0) < 0.03
    assert fs.static_residual()[0] < 1e-8
    # and it agrees with the dynamic relaxation of the substep treatment to 0.1 %
    assert abs(fs.nodes()[0, -1, 2] / simulated("tip_load", 8)[0] + 1.0) < 1e-3


@pytest.mark.parametrize("alpha", [1.0, 3.0])
def test_quasi_static_large_deflection_matches_elastica(alpha):
    fs = make_system(8, settings=QS)
    set_tip_load(fs, (0.0, 0.0, -alpha * EI / L**2))
    for _ in range(3):  # the first solve converges (24 iterations allowed); then it holds
        fs.substep(1e-5, 0.0, 0.0)
    tip = fs.nodes()[0, -1]
    x, y = elastica_tip(alpha)
    # tip deflections from the elastica (Bisshopp-Drucker), within 3 % of L
    assert abs(-tip[2] / L - y) < 0.03 * y
    assert abs(tip[0] / L - x) < 0.03 * x
    assert fs.static_residual()[0] < 1e-8


def test_quasi_static_fibre_prebent_against_wall():
    # a fibre clamped at (X, 0, 0) along +y inside a tube of radius R = 0.1 m (axis z): its
    # straight tip would be beyond the wall, so it bends against it. Frictionless tip contact:
    # the tip lies on the wall, |tip| = R - r, moved sideways by w = X - sqrt((R - r)^2 - L^2),
    # and the wall force across the fibre is the cantilever's P = 3 E I w / L^3 (beam-column
    # effect of the axial part ~0.3 %, Hertz overlap ~1e-3 of w)
    big_r, r = 0.1, 0.5 * D
    w = 0.01 * L
    x_root = math.sqrt((big_r - r) ** 2 - L**2) + w
    tube = Tube(origin=(0, 0, -0.02), axis=(0, 0, 1), radius=big_r, length=0.04, material="pvc")
    props = FibreWallProps.from_materials(NYLON, PVC, restitution=0.5, friction=0.0)
    fibre = Fibre(
        root=(x_root, 0.0, 0.0),
        direction=(0.0, 1.0, 0.0),
        length=L,
        diameter=D,
        material="nylon",
        segments=8,
    )
    fs = FibreSystem.from_fibres(
        [fibre],
        {"nylon": NYLON},
        device=DEVICE,
        settings=QS,
        tube=tube,
        tube_contact=props,
        gravity=(0, 0, 0),
    )
    for _ in range(3):
        fs.substep(1e-5, 0.0, 0.0)
    tip = fs.nodes()[0, -1]
    assert abs(math.hypot(tip[0], tip[1]) - (big_r - r)) < 0.01 * D
    assert abs((x_root - tip[0]) / w - 1.0) < 0.03
    wall = fs.node_wall_force.numpy().astype(np.float64)
    p_across = -wall[:, 0].sum()
    assert abs(p_across / (3 * EI * w / L**3) - 1.0) < 0.03
    assert fs.static_residual()[0] < 1e-8


def test_quasi_static_rotating_fibre_torque_balance():
    # the rotating-fibre case of the substep tests, solved quasi-statically every outer step:
    # statics makes T_drive + M_wall = 0 exact, and the sliding tip gives T = mu F_n R
    tube = Tube(origin=(0, 0, -0.02), axis=(0, 0, 1), radius=TUBE_R, length=0.04, material="pvc")
    props = FibreWallProps.from_materials(NYLON, PVC, restitution=0.5, friction=0.3)
    tilt = math.radians(TILT_DEG)
    fibre = Fibre(
        root=(SHAFT_R, 0.0, 0.0),
        direction=(math.cos(tilt), -math.sin(tilt), 0.0),
        length=L,
        diameter=D,
        material="nylon",
        segments=8,
        damping=0.3,
        carrier="shaft",
    )
    fs = FibreSystem.from_fibres(
        [fibre],
        {"nylon": NYLON},
        device=DEVICE,
        settings=QS,
        tube=tube,
        tube_contact=props,
        gravity=(0, 0, -9.81),
    )
    outer, angle = 2.0e-5, 0.0
    r_start = SHAFT_R + L + D
    samples = []
    for k in range(200):  # wall moved in over the first 100 steps (2 ms)
        fs.set_wall_radius(max(TUBE_R, r_start - (r_start - TUBE_R) * k / 100))
        fs.substep(outer, angle, OMEGA)
        angle += OMEGA * outer
        x = fs.node_position.numpy().astype(np.float64)
        f = fs.node_wall_force.numpy().astype(np.float64)
        rho = x.copy()
        rho[:, 2] = 0.0
        radial = rho / np.linalg.norm(rho, axis=1)[:, None]
        contact = x + 0.5 * D * radial
        samples.append(
            (fs.root_torque(), float(np.cross(contact, f)[:, 2].sum()), float(-(f * radial).sum()))
        )
    torque, moment, normal = np.array(samples[-20:]).mean(0)
    assert normal > 0.0 and torque > 0.0
    assert abs(torque + moment) < 0.01 * torque  # T_drive = -M_wall (static balance)
    assert abs(torque / (0.3 * normal * TUBE_R) - 1.0) < 0.05  # T = mu F_n R
    # the same steady state as the dynamic (substep) treatment, within 5 %
    _, s = _rotating_case()
    steady = s[s[:, 0] > T_END - 0.002]
    assert abs(normal / steady[:, 3].mean() - 1.0) < 0.05
    assert abs(torque / steady[:, 1].mean() - 1.0) < 0.05


def test_quasi_static_needs_clamped_fibres():
    with pytest.raises(SceneError, match="clamped"):
        make_system(8, settings=QS, clamped=False)


def test_time_step_accounts_for_bonds_in_every_treatment():
    from warpscrew.errors import StabilityError

    sub = make_system(8)
    scaled = make_system(
        8, settings=Settings(fibre_treatment="axial_scaled", fibre_axial_stiffness_scale=0.1)
    )
    rigid = make_system(8, settings=Settings(fibre_treatment="rigid"))
    qs = make_system(8, settings=QS)
    dt = 1.0e-5
    # substep: the full bond bound; axial_scaled: the scaled bonds' (larger) bound; rigid (no
    # tube): no bonds, one step; quasi_static: no dynamics, one equilibrium solve
    assert sub.substep_count(dt) == math.ceil(dt / sub.stable_dt())
    assert sub.stable_dt() < scaled.stable_dt() < math.inf
    assert scaled.substep_count(dt) == math.ceil(dt / scaled.stable_dt())
    assert rigid.substep_count(dt) == 1 and qs.substep_count(dt) == 1
    # a user count below the bond bound is refused, at or above it accepted
    need = sub.substep_count(dt)
    few = make_system(8, settings=Settings(fibre_substeps=max(1, need - 1)))
    with pytest.raises(StabilityError, match="fibre_substeps"):
        few.substep_count(dt)
    assert make_system(8, settings=Settings(fibre_substeps=need)).substep_count(dt) == need
