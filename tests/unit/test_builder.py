"""SceneBuilder keeps the order of spheres added one by one and in arrays, and takes arrays of
millions of spheres without a Python loop per sphere."""

from __future__ import annotations

import numpy as np
import pytest

import warpscrew as ws


def _builder() -> ws.SceneBuilder:
    b = ws.SceneBuilder()
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.add_material("n", youngs_modulus=5e6, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.set_interaction("m", "n", restitution=0.5, friction=0.5)
    b.set_interaction("n", "n", restitution=0.5, friction=0.5)
    return b


def test_mixed_additions_keep_their_order() -> None:
    b = _builder()
    assert b.add_sphere(position=(0.0, 0.0, 0.0), radius=1e-3, material="m") == 0
    pos = np.array([[0.01, 0.0, 0.0], [0.02, 0.0, 0.0]])
    vel = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    b.add_spheres(positions=pos, radii=2e-3, material="n", velocities=vel)
    assert b.add_sphere(position=(0.03, 0.0, 0.0), radius=3e-3, material="m") == 3
    s = b.build().spheres
    np.testing.assert_array_equal(s.position[:, 0], [0.0, 0.01, 0.02, 0.03])
    np.testing.assert_array_equal(s.radius, [1e-3, 2e-3, 2e-3, 3e-3])
    np.testing.assert_array_equal(s.velocity[:, 0], [0.0, 1.0, 2.0, 0.0])
    assert s.material == ("m", "n", "n", "m")
    pos[0, 0] = 9.0  # the builder copied the caller's array
    assert b.build().spheres.position[1, 0] == 0.01


def test_velocities_of_the_wrong_shape_are_named() -> None:
    b = _builder()
    with pytest.raises(ws.SceneError, match="velocities"):
        b.add_spheres(positions=np.zeros((3, 3)), radii=1e-3, material="m", velocities=np.zeros(3))


def test_a_million_spheres_from_arrays() -> None:
    n = 1_000_000
    b = _builder()
    rng = np.random.default_rng(1)
    b.add_spheres(positions=rng.uniform(0.0, 1.0, (n, 3)), radii=1e-3, material="m")
    s = b.build().spheres
    assert s.position.shape == (n, 3) and s.radius.shape == (n,) and len(s.material) == n
