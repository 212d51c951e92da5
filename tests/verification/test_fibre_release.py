"""A bent fibre let go (issue 29 item 3): its tip speed and kinetic energy against closed forms.

A nylon cantilever (E = 3.2 GPa, rho = 1130 kg/m^3, d = 1 mm, L = 26 mm, 8 segments: the
default screw's fibre) is bent to the Euler-Bernoulli static shape of a tip load,
w(s) = delta (3 L s^2 - s^3) / (2 L^3), and released at rest without damping. Closed forms:

* stored energy U = 1/2 k delta^2, k = 3 E I / L^3 (the work of the tip load P = k delta);
* the first mode carries the share c_1 of the tip deflection, c_1 = phi_1(L) <w, phi_1> /
  <phi_1, phi_1> with phi_1 = cosh(b s) - cos(b s) - sigma (sinh(b s) - sin(b s)), b L =
  1.8751, sigma = (cosh bL + cos bL) / (sinh bL + sin bL) (0.9707: the rest is in the higher
  modes), so its tip speed amplitude is c_1 omega_1 delta, omega_1 = 1.8751^2 sqrt(E I /
  (rho A L^4));
* the kinetic energy never exceeds the strain energy stored at the release.
"""

from __future__ import annotations

import math
import os

import numpy as np
import warp as wp

from warpscrew.fibre import FibreSystem, _quat_mul
from warpscrew.scene import Fibre, Material, Settings

wp.config.log_level = 0

NYLON = Material("nylon", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
E, RHO, D, L = NYLON.youngs_modulus, NYLON.density, 1.0e-3, 0.026
AREA = math.pi * D**2 / 4.0
EI = E * math.pi * D**4 / 64.0
BETA_L = 1.8751040687119611  # first root of cos(x) cosh(x) = -1
OMEGA_1 = BETA_L**2 * math.sqrt(EI / (RHO * AREA * L**4))  # first bending mode [rad/s]
DEVICE = os.environ.get("WARPSCREW_TEST_DEVICE", "cpu")


def first_mode_share() -> float:
    """c_1 = phi_1(L) <w, phi_1> / <phi_1, phi_1> of the tip-load shape (w(L) = 1), by
    quadrature of the closed-form mode shape."""
    s = np.linspace(0.0, L, 40001)
    b = BETA_L / L
    sigma = (math.cosh(BETA_L) + math.cos(BETA_L)) / (math.sinh(BETA_L) + math.sin(BETA_L))
    phi = np.cosh(b * s) - np.cos(b * s) - sigma * (np.sinh(b * s) - np.sin(b * s))
    w = (3 * L * s**2 - s**3) / (2 * L**3)
    return float(phi[-1] * np.trapezoid(w * phi, s) / np.trapezoid(phi * phi, s))


def bent_fibre(delta: float) -> FibreSystem:
    """The cantilever along +x, clamped at the origin, bent along z to the tip-load shape,
    node frames along its slope, at rest."""
    fs = FibreSystem.from_fibres(
        [
            Fibre(
                root=(0.0, 0.0, 0.0),
                direction=(1.0, 0.0, 0.0),
                length=L,
                diameter=D,
                material="nylon",
                segments=8,
                damping=0.0,
            )
        ],
        {"nylon": NYLON},
        device=DEVICE,
        settings=Settings(),
        gravity=(0.0, 0.0, 0.0),
    )
    s = np.linspace(0.0, L, fs.segments + 1)  # arc length of each node
    w = delta * (3 * L * s**2 - s**3) / (2 * L**3)
    slope = delta * (6 * L * s - 3 * s**2) / (2 * L**3)
    # x from the arc length, so that no bond is stretched (a stretch of (1/2) w'^2 would
    # store E A / k_bending ~ 1e5 times more energy per unit strain than the bending)
    ds = L / fs.segments
    x = np.concatenate([[0.0], np.cumsum(np.sqrt(ds**2 - np.diff(w) ** 2))])
    q0 = np.array([0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])  # e_z -> e_x
    quats = [
        _quat_mul(np.array([0.0, math.sin(a / 2), 0.0, math.cos(a / 2)]), q0)
        for a in -np.arctan(slope)
    ]
    fs.node_position.assign(np.stack([x, 0 * s, w], 1).astype(np.float32))
    fs.node_orientation.assign(np.array(quats, dtype=np.float32))
    return fs


def release(delta: float, step_fraction: float = 1.0, periods: int = 4, samples: int = 200):
    """(t [s], tip velocity v_z [m/s], kinetic energy [J], U at the release [J]) of the bent
    fibre let go, sampled ``samples`` times per closed-form period, its inner step at most
    ``step_fraction`` of the fibre's stable step."""
    fs = bent_fibre(delta)
    u0 = fs.elastic_energy()
    period = 2.0 * math.pi / OMEGA_1
    sub = max(1, math.ceil(period / samples / (step_fraction * fs.stable_dt())))
    h = period / samples / sub
    v, ke = [], []
    for _ in range(periods * samples):
        fs.advance(h, sub)
        v.append(float(fs.node_velocity.numpy()[-1, 2]))
        ke.append(fs.kinetic_energy())
    t = (np.arange(len(v)) + 1) * h * sub
    return t, np.array(v), np.array(ke), u0


def test_released_fibre_tip_speed_and_energy_match_closed_form():
    delta = 0.01 * L  # 1 % of L: the linear regime of the closed forms
    # a tenth of the stable step: symplectic Euler's energy oscillates by O(omega h) about a
    # conserved modified energy (KE_max / U_0 = 1.0027 at the full stable step, 0.995 here)
    t, v, ke, u0 = release(delta, step_fraction=0.1)
    k = 3.0 * EI / L**3
    # stored energy at the release: U = 1/2 k delta^2, k = 3 E I / L^3 (8 segments: the
    # discrete rod's tip-load compliance is within 3 %, tests/verification/test_fibre_beam.py)
    assert abs(u0 / (0.5 * k * delta**2) - 1.0) < 0.03
    # first-mode tip speed amplitude: the projection of v_tip(t) on sin/cos(omega_1 t) over
    # whole periods, against c_1 omega_1 delta (c_1 = 0.9707, omega_1 = 1.8751^2 sqrt(E I /
    # (rho A L^4)) = 2188 rad/s); 3 %: the discrete rod's first frequency error
    c1 = first_mode_share()
    amplitude = 2.0 * math.hypot(np.mean(v * np.sin(OMEGA_1 * t)), np.mean(v * np.cos(OMEGA_1 * t)))
    assert abs(amplitude / (c1 * OMEGA_1 * delta) - 1.0) < 0.03
    # the kinetic energy is bounded by the strain energy stored at the release (no damping,
    # no load: KE_max <= U_0, to the step's energy oscillation) and reaches nearly all of it,
    # the first mode's share c_1 of U at least
    assert ke.max() <= u0 * (1.0 + 1.0e-3)
    assert ke.max() >= c1 * u0 * (1.0 - 1.0e-2)
