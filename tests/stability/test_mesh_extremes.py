"""Mesh walls at their extremes (kernels/mesh_contact.py, warpscrew/mesh.py): a zero-thickness
paddle at 1000 rpm, a wall too fast for the step (refused), sliver triangles, and triangles much
smaller than the sphere.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import warpscrew as ws

sys.path.insert(0, str(Path(__file__).parents[1] / "verification"))
from test_mesh_walls import RHO, R, builder, paddle, static_overlap  # noqa: E402


def test_thin_paddle_at_1000_rpm_does_not_tunnel():
    # a zero-thickness paddle turning at 1000 rpm strikes a sphere at rest at rho = 0.05 m
    # (tip speed omega rho = 5.2 m/s; the wall moves 0.9 mm of the 10 mm radius per step): the
    # sphere is thrown ahead of the paddle, v_y > omega rho (e = 0.5: ~ (1 + e) omega rho), and
    # its centre stays on the paddle's leading side (y > 0) while they touch
    omega, rho = 1000.0 * 2.0 * math.pi / 60.0, 0.05
    b = builder(gravity=(0.0, 0.0, 0.0))
    b.add_sphere(position=(rho, R + 1.0e-5, 0.0), radius=R, material="g")
    b.add_mesh(*paddle(), material="g", axis=(0.0, 0.0, 1.0), angular_velocity=omega)
    sim = ws.Simulation(b.build())
    for _ in range(40):
        sim.step(1)
        x = sim.positions()[0]
        angle = omega * sim.time  # the paddle's angle; the sphere's side of it:
        side = -math.sin(angle) * x[0] + math.cos(angle) * x[1]
        assert side > 0.0
    assert sim.velocities()[0][1] > omega * rho


def test_a_mesh_too_fast_for_the_step_is_refused():
    # the fastest point of a paddle of length 0.1 m at omega: omega 0.1 dt > 0.25 r is refused
    b = builder(gravity=(0.0, 0.0, 0.0))
    b.add_sphere(position=(0.05, R + 1.0e-3, 0.0), radius=R, material="g")
    b.add_mesh(*paddle(), material="g", angular_velocity=5000.0)
    with pytest.raises(ws.SceneError, match="no sphere tunnels through it"):
        ws.Simulation(b.build())


def rolling_peak(vertices, triangles, y0: float = 0.0013) -> tuple[float, set[int]]:
    """The largest |F_z / (m g) - 1| and the contact counts of a sphere rolling 3 r at its static
    overlap over a flat mesh (see test_mesh_walls' rolling test)."""
    delta = static_overlap()
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    v = 0.2
    b = builder()
    b.add_sphere(position=(-0.015, y0, R - delta), radius=R, material="g",
                 velocity=(v, 0.0, 0.0), angular_velocity=(0.0, v / (R - delta), 0.0))  # fmt: skip
    b.add_mesh(vertices, triangles, material="g")
    sim = ws.Simulation(b.build())
    peak, contacts = 0.0, set()
    for _ in range(int(0.03 / v / sim.dt)):
        sim.step(1)
        peak = max(peak, abs(float(sim.state.particle_force.numpy()[0][2]) / (m * 9.81) - 1.0))
        contacts.add(int(sim.state.particle_contacts.numpy()[0]))
    return peak, contacts


def grid(nx: int, ny: int, half_x: float, half_y: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat grid of nx x ny rectangles (2 triangles each) over [-half_x, half_x] x
    [-half_y, half_y]."""
    xs = np.linspace(-half_x, half_x, nx + 1)
    ys = np.linspace(-half_y, half_y, ny + 1)
    v = np.array([[x, y, 0.0] for y in ys for x in xs])

    def k(i: int, j: int) -> int:
        return j * (nx + 1) + i

    t = [
        tri
        for j in range(ny)
        for i in range(nx)
        for tri in (
            (k(i, j), k(i + 1, j), k(i + 1, j + 1)),
            (k(i, j), k(i + 1, j + 1), k(i, j + 1)),
        )
    ]
    return v, np.array(t)


def test_slivers_and_triangles_much_smaller_than_the_sphere():
    # one contact and the static normal force m g within 1 % while rolling over (a) slivers:
    # 2 mm x 2 m strips cut on their diagonals (aspect ratio 1000), crossed across their long
    # edges; (b) a fine grid of 1 mm squares (r / 10): the box of the sphere holds ~800 of
    # their triangles, all but one dropped because their closest points lie on nearer ones
    slivers = grid(30, 1, 0.03, 1.0)
    fine = grid(60, 60, 0.03, 0.03)
    for vertices, triangles in (slivers, fine):
        peak, contacts = rolling_peak(vertices, triangles)
        assert contacts == {1}
        assert peak < 0.01  # within 1 % of m g
