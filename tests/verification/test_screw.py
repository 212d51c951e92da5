"""The fibre screw on small screws (issue 4): no-load torque, diameter effect, torque balance,
and conveying within the ideal bound. CPU, tens of seconds in all."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.analytic.paper import paper_scene


def no_load(fibre_length: float, fibre_diameter: float = 0.001, steps: int = 600):
    """A 50 mm screw section, alpha = 30 deg, no particles, 400 rpm from the start."""
    scene = paper_scene(
        fibre_length=fibre_length, fibre_diameter=fibre_diameter, spiral_angle_deg=30.0, length=0.05
    )
    scene = scene.with_overrides({"time_step.dt": 1e-5, "output.every_steps": 50})
    sim = ws.Simulation(scene)
    sim.step(steps)
    return sim, sim.results["drive_torque"][len(sim.results["drive_torque"]) // 2 :]


def test_no_load_torque_zero_when_fibres_shorter_than_clearance() -> None:
    sim, torque = no_load(0.020)  # clearance (70 - 20) / 2 = 25 mm > 20 mm
    # nothing touches the fibres: the drive only holds them against inertia of a steady
    # rotation, whose moment about the axis is zero (centripetal loads are radial)
    assert np.max(np.abs(torque)) < 1e-5


def test_no_load_torque_positive_and_steady_when_fibres_longer() -> None:
    sim, torque = no_load(0.026)  # 1 mm interference
    assert np.all(torque > 0)
    assert np.std(torque) < 0.05 * np.mean(torque)
    # order of magnitude from the paper's Eq. 1: each fibre presses the wall with about
    # dN1 = pi^3 E d^4 / (256 l^2) and drags with mu dN1 at radius D/2, so
    # T ~ N mu dN1 D / 2 (the bent fibre's true load differs from Euler's by O(1))
    d, l, e_mod, mu, radius = 0.001, 0.026, 3.2e9, 0.3, 0.035
    dn1 = math.pi**3 * e_mod * d**4 / (256 * l**2)
    estimate = sim.fibres.system.fibre_count * mu * dn1 * radius
    assert 0.2 * estimate < np.mean(torque) < 5 * estimate


def test_torque_grows_with_fibre_diameter() -> None:
    _, thin = no_load(0.026, 0.001)
    _, thick = no_load(0.026, 0.0015)
    # per fibre the preload grows as d^4 (Eq. 1) while the count per metre of helix falls as
    # 1 / (d + gap): the total must still grow (the paper's conclusion 3)
    assert np.mean(thick) > 1.5 * np.mean(thin)


def test_drive_torque_balances_wall_moment() -> None:
    """Steady rotation, no particles: the drive torque equals minus the moment of the wall
    contact forces on the fibres about the axis (the fibres' angular momentum is constant)."""
    sim, torque = no_load(0.026, steps=400)
    fs = sim.fibres.system
    axis = np.asarray(sim.screw.axis)
    origin = np.asarray(sim.screw.origin)
    moments = []
    for _ in range(10):
        sim.step(10)
        x = fs.node_position.numpy().astype(np.float64) - origin
        f = fs.node_wall_force.numpy().astype(np.float64)
        radial = x - (x @ axis)[:, None] * axis
        contact = (
            radial
            / np.maximum(np.linalg.norm(radial, axis=1), 1e-12)[:, None]
            * sim.screw.tube_radius
        )
        moments.append(np.sum(np.cross(contact, f) @ axis))
    sense = 1.0 if sim.screw.omega >= 0 else -1.0
    drive = np.mean(sim.results["drive_torque"][-10:])
    wall = -sense * np.mean(moments)
    assert drive == pytest.approx(wall, rel=0.05)


def test_conveying_positive_and_below_ideal_bound() -> None:
    """A horizontal periodic section with 200 particles: material moves along +axis, slower
    than the blade's axial speed n P (plug flow, no slip), so the mass flow is below
    M n P / L."""
    base = paper_scene(spiral_angle_deg=30.0, length=0.05, inclination_deg=0.0)
    fill = ws.ParticleFill(count=200, radius=0.0015, material="starch", region="screw", seed=1)
    scene = dataclasses.replace(base, fills=(fill,)).validate()
    scene = scene.with_overrides({"output.every_steps": 100})
    sim = ws.Simulation(scene)
    sim.step(3000)
    r = sim.results
    late = slice(len(r["time"]) // 2, None)
    n_rev = scene.screw.rpm / 60.0
    blade_speed = n_rev * sim.screw.pitch
    axial = np.mean(r["mean_axial_velocity"][late])
    flow = np.mean(r["mass_flow"][late])
    total_mass = float(np.sum(sim.masses()))
    assert 0.0 < axial < blade_speed
    assert 0.0 < flow < total_mass * blade_speed / sim.screw.length
