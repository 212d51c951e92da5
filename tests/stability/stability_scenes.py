"""Shared tiny scenes for the stability suite (1-50 particles or a few fibres)."""

from __future__ import annotations

import math

import numpy as np

import warpscrew as ws
from warpscrew.contact import effective_youngs

RADIUS = 0.0015  # the flexible_screw starch particle [m]
DENSITY = 1500.0  # starch [kg/m^3]
POISSON = 0.25
MASS = DENSITY * 4.0 / 3.0 * math.pi * RADIUS**3  # [kg]


def static_overlap(youngs: float, weight: float, radius: float = RADIUS) -> float:
    """Hertz overlap of a sphere resting on a plane of the same material under ``weight`` [N]:
    F = 4/3 E* sqrt(R) delta^(3/2)  =>  delta = (3 F / (4 E* sqrt(R)))^(2/3)."""
    mat = ws.Material("m", youngs, POISSON, DENSITY)
    return (3.0 * weight / (4.0 * effective_youngs(mat, mat) * math.sqrt(radius))) ** (2.0 / 3.0)


def sphere_on_plane(
    *,
    youngs: float = 2e7,
    restitution: float = 0.5,
    friction: float = 0.5,
    rolling: float = 0.0,
    gravity=(0.0, 0.0, -9.81),
    height: float | None = None,
    velocity=(0.0, 0.0, 0.0),
    plane_point=(0.0, 0.0, 0.0),
    plane_normal=(0.0, 0.0, 1.0),
    offset=(0.0, 0.0, 0.0),
    **time_step,
) -> ws.Scene:
    """One sphere above (or resting on, ``height=None``) a plane of the same material.

    ``offset`` [m] moves the sphere and the plane together (far-from-origin tests); the
    sphere sits on the plane's normal through ``plane_point``."""
    b = ws.SceneBuilder(gravity=gravity)
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction(
        "m", "m", restitution=restitution, friction=friction, rolling_friction=rolling
    )
    n = np.asarray(plane_normal, float)
    n /= np.linalg.norm(n)
    g = float(np.linalg.norm(gravity))
    weight = MASS * g * abs(float(np.dot(n, gravity))) / max(g, 1e-30)
    if height is None:
        h = RADIUS - (static_overlap(youngs, weight) if weight > 0 else 0.0)
    else:
        h = height
    p0 = np.asarray(plane_point, float) + np.asarray(offset, float)
    b.add_sphere(position=tuple(p0 + h * n), radius=RADIUS, material="m", velocity=tuple(velocity))
    b.add_plane(point=tuple(p0), normal=tuple(n), material="m")
    if time_step:
        b.set_time_step(**time_step)
    return b.build()
