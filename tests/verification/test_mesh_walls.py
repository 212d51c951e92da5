"""Triangle-mesh walls (kernels/mesh_contact.py, warpscrew/mesh.py, warpscrew/mesh_io.py):
closed forms for the contact, the one-contact-per-patch rule, the moving mesh's axis moment,
and the refusals of bad meshes and files.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.builder import SceneBuilder
from warpscrew.mesh_io import read_mesh_file

E, NU, RHO, R = 1.0e7, 0.3, 2500.0, 0.01
SQUARE = ([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]])


def builder(gravity=(0.0, 0.0, -9.81), friction=0.3, precision="float32") -> SceneBuilder:
    b = SceneBuilder(gravity=gravity)
    b.add_material("g", youngs_modulus=E, poisson_ratio=NU, density=RHO)
    b.set_interaction("g", "g", restitution=0.5, friction=friction)
    b.settings = type(b.settings)(**{**b.settings.__dict__, "precision": precision})
    return b


def effective_youngs() -> float:
    """E* = 1 / (2 (1 - nu^2) / E) for two bodies of one material."""
    return E / (2.0 * (1.0 - NU * NU))


def hertz(delta: float) -> float:
    """F_n = 4/3 E* sqrt(R*) delta^(3/2), R* = R against a wall."""
    return 4.0 / 3.0 * effective_youngs() * math.sqrt(R) * delta**1.5


def round_off(span: float, delta: float) -> float:
    """Relative float32 round-off of F = 4/3 E* sqrt(R) delta^(3/2) when the gap is formed from
    coordinates of size ``span`` [m]: d delta ~ eps32 span, d F / F = 1.5 d delta / delta."""
    return 1.5 * float(np.finfo(np.float32).eps) * span / delta


def fan(k: int = 8) -> tuple[list, list]:
    """k triangles around a centre vertex at the origin (a flat vertex of valence k)."""
    rim = [[math.cos(2 * math.pi * j / k), math.sin(2 * math.pi * j / k), 0.0] for j in range(k)]
    return [[0.0, 0.0, 0.0], *rim], [[0, 1 + j, 1 + (j + 1) % k] for j in range(k)]


def cube(h: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented cube [-h, h]^3 of 12 triangles."""
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return v, np.array(tris)


def trajectory(scene: ws.Scene, steps: int) -> np.ndarray:
    sim = ws.Simulation(scene)
    out = []
    for _ in range(steps):
        sim.step(1)
        out.append(np.concatenate([sim.positions()[0], sim.velocities()[0]]))
    return np.array(out)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_sphere_on_a_flat_mesh_is_bitwise_the_plane(precision):
    # a face contact's overlap is the plane's own r - (x - a) . n (a: the triangle's first
    # vertex, on z = 0 like the plane's point; n = (0, 0, 1) exactly, the normalised cross
    # product of axis-aligned edges), with the same arm, relative velocity and law: a sphere
    # dropped obliquely (bounce, then sliding to rolling under friction) follows the plane's
    # trajectory bit for bit, in either precision (the issue asks bitwise in float64; float32
    # is bitwise too, as the same float32 operations run)
    runs = []
    for mesh in (False, True):
        b = builder(precision=precision)
        b.add_sphere(position=(0.001, 0.0023, 0.0102), radius=R, material="g",
                     velocity=(0.05, 0.0, -0.02))  # fmt: skip
        if mesh:
            b.add_mesh(*SQUARE, material="g")
        else:
            b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="g")
        runs.append(trajectory(b.build(), 300))
    assert np.array_equal(runs[0], runs[1])
    assert runs[0][:, 3].min() < runs[0][0, 3]  # friction acted (the test is not trivial)
    # and the centre crossed the diagonal x = y, the edge the two triangles share, with its
    # spring: the contact moved to the neighbour and carried the history (a reset spring
    # would break the bitwise match)
    assert runs[0][0, 0] < 0.0023 < runs[0][-1, 0]


def static_overlap() -> float:
    """m g = 4/3 E* sqrt(R) delta^(3/2)  =>  delta = (3 m g / (4 E* sqrt(R)))^(2/3)."""
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    return (3.0 * m * 9.81 / (4.0 * effective_youngs() * math.sqrt(R))) ** (2.0 / 3.0)


@pytest.mark.parametrize(
    ("geometry", "y0"),
    [("square", 0.004), ("fan", 0.0), ("fan", 0.002)],
    ids=["shared-edge", "along-edge-through-vertex", "past-vertex"],
)
def test_rolling_across_an_edge_and_a_vertex_has_no_force_spike(geometry, y0):
    # a sphere rolling (omega = v / (r - delta)) at its static overlap across the square's
    # diagonal edge, or along a fan's edge and through its centre vertex (valence 8): one
    # contact throughout (the neighbours' edge and vertex contacts are dropped), so the normal
    # force stays m g; a doubled contact would be a 100 % spike
    delta = static_overlap()
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    v = 0.2
    b = builder()
    b.add_sphere(position=(-0.015, y0, R - delta), radius=R, material="g",
                 velocity=(v, 0.0, 0.0), angular_velocity=(0.0, v / (R - delta), 0.0))  # fmt: skip
    b.add_mesh(*(SQUARE if geometry == "square" else fan()), material="g")
    sim = ws.Simulation(b.build())
    steps = int(0.03 / v / sim.dt)  # travel 3 r: the edge or vertex passes under the centre
    fz, contacts = [], []
    for _ in range(steps):
        sim.step(1)
        fz.append(float(sim.state.particle_force.numpy()[0][2]))
        contacts.append(int(sim.state.particle_contacts.numpy()[0]))
    assert sim.positions()[0][0] > 0.01  # it crossed
    assert set(contacts) == {1}
    peak = max(abs(f / (m * 9.81) - 1.0) for f in fz)
    assert peak < 0.01  # within 1 % of m g


def test_convex_edge_and_corner_give_one_hertz_contact():
    # a sphere pressed by delta onto a closed cube's top edge (centre on the diagonal
    # (0, 1, 1) / sqrt 2) or corner ((1, 1, 1) / sqrt 3): every triangle there reports the
    # same closest point; one contact, F = 4/3 E* sqrt(R) delta^(3/2) along the diagonal
    h, delta = 0.05, 2.0e-4
    for direction in ((0.0, 1.0, 1.0), (1.0, 1.0, 1.0)):
        u = np.array(direction) / np.linalg.norm(direction)
        corner = np.array([0.0, h, h]) if direction[0] == 0.0 else np.array([h, h, h])
        b = builder(gravity=(0.0, 0.0, 0.0))
        b.add_sphere(position=tuple(corner + (R - delta) * u), radius=R, material="g")
        b.add_mesh(*cube(h), material="g", closed=True)
        sim = ws.Simulation(b.build())  # the set-up force pass, springs not advanced
        f = sim.state.particle_force.numpy()[0].astype(float)
        assert int(sim.state.particle_contacts.numpy()[0]) == 1
        # to float32 round-off: the gap is formed from a vertex up to 0.15 m away
        tol = round_off(0.15, delta) * hertz(delta)
        np.testing.assert_allclose(f, hertz(delta) * u, rtol=0.0, atol=tol)


def test_a_concave_groove_keeps_both_contacts():
    # a 90 deg V-groove z = |y| (two planes at 45 deg, 4 triangles): a sphere at
    # z0 = sqrt(2) (R - delta) on the groove's axis overlaps each face by delta, and the two
    # face contacts are kept (neither point lies on the other face), so the force is
    # 2 F(delta) cos 45 deg along z with F = 4/3 E* sqrt(R) delta^(3/2); each gap is formed in
    # float32 from a vertex |x - a| <= 0.1 m away, so it carries ~ eps32 0.1 m of round-off,
    # 1.5 eps32 0.1 / delta of F: the y components cancel to that
    delta, h = 2.0e-4, 0.05
    v = (
        h * np.array([[-1, -1, 1], [1, -1, 1], [1, 0, 0], [-1, 0, 0], [1, 1, 1], [-1, 1, 1]])
    ).tolist()
    t = [[0, 1, 2], [0, 2, 3], [3, 2, 4], [3, 4, 5]]
    b = builder(gravity=(0.0, 0.0, 0.0))
    b.add_sphere(position=(0.0013, 0.0, math.sqrt(2.0) * (R - delta)), radius=R, material="g")
    b.add_mesh(v, t, material="g")
    sim = ws.Simulation(b.build())
    f = sim.state.particle_force.numpy()[0].astype(float)
    assert int(sim.state.particle_contacts.numpy()[0]) == 2
    expected = 2.0 * hertz(delta) * math.cos(math.pi / 4.0)
    tol = round_off(0.1, delta) * hertz(delta)
    np.testing.assert_allclose(f, [0.0, 0.0, expected], rtol=0.0, atol=tol)


def paddle(length: float = 0.1, half_height: float = 0.05) -> tuple[list, list]:
    """A flat paddle in the plane y = 0 from the z axis out to x = length."""
    v = [[0, 0, -half_height], [length, 0, -half_height], [length, 0, half_height],
         [0, 0, half_height]]  # fmt: skip
    return v, [[0, 1, 2], [0, 2, 3]]


def test_paddle_axis_moment_static_closed_form():
    # a sphere pressed by delta onto a paddle at rest, at rho from the axis: the force on the
    # sphere is +F_n y, its reaction on the paddle -F_n y at (rho, 0, 0), whose moment about z
    # is M = (rho x) x (-F_n y) . z = -rho F_n
    rho, delta = 0.05, 1.0e-4
    b = builder(gravity=(0.0, 0.0, 0.0))
    b.add_sphere(position=(rho, R - delta, 0.0), radius=R, material="g")
    b.add_mesh(*paddle(), material="g", axis=(0.0, 0.0, 1.0))
    sim = ws.Simulation(b.build())
    # to float32 round-off: the gap is formed from a vertex up to 0.1 m away
    assert sim.meshes.axis_moment(0) == pytest.approx(
        -rho * hertz(delta), rel=round_off(0.1, delta)
    )


def test_rotating_paddle_moment_is_the_spheres_angular_momentum():
    # a paddle turning at omega about z strikes a sphere at rest (no gravity, no other wall):
    # the reaction's moment on the paddle is minus the moment of the contact force on the
    # sphere about the axis, so its time integral (trapezoid over the velocity-Verlet steps)
    # equals -(L_end - L_0), L = m (x v_y - y v_x) + I omega_z (orbit plus spin)
    omega, rho = 2.0, 0.05
    b = builder(gravity=(0.0, 0.0, 0.0))
    b.add_sphere(position=(rho, R + 1.0e-5, 0.0), radius=R, material="g")
    b.add_mesh(*paddle(), material="g", axis=(0.0, 0.0, 1.0), angular_velocity=omega,
               name="paddle")  # fmt: skip
    b.output = dataclasses.replace(b.output, every_steps=1)  # a probe frame after each step
    sim = ws.Simulation(b.build())
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    inertia = 0.4 * m * R * R
    moments = [sim.meshes.axis_moment(0)]
    steps = int(0.01 / sim.dt)
    for _ in range(steps):
        sim.step(1)
        moments.append(sim.meshes.axis_moment(0))
    x, v, w = sim.positions()[0], sim.velocities()[0], sim.angular_velocities()[0]
    angular_momentum = m * (x[0] * v[1] - x[1] * v[0]) + inertia * w[2]
    impulse = sim.dt * (sum(moments) - 0.5 * (moments[0] + moments[-1]))
    assert v[1] > 0.5 * omega * rho  # it was struck (e = 0.5: v ~ (1 + e) omega rho)
    assert moments[-1] == 0.0  # and has left the paddle
    # exact in continuous time; velocity Verlet's positions and velocities at the step ends
    # leave an O(dt^2) remainder in m x x v, far below 1e-5 over a 20-step contact
    assert impulse == pytest.approx(-angular_momentum, rel=1e-5)
    # the probe: the drive's torque, -M averaged over each frame's passes (one here; the first
    # frame's also holds the set-up pass, M = 0 before contact): sum(T) dt = sum(-M) dt = L
    drive = sim.results.series["mesh_drive_torque_paddle"]
    assert len(drive) == steps + 1 and drive[0] == 0.0
    assert sim.dt * sum(drive) == pytest.approx(angular_momentum, rel=1e-5)


# ---- refusals -----------------------------------------------------------------------------


def test_degenerate_triangle_is_refused_by_index():
    b = builder()
    v = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]]
    with pytest.raises(ws.SceneError, match=r"triangle 1: area = 0\.0"):
        b.add_mesh(v, [[0, 1, 2], [0, 1, 3]], material="g")  # 0, 1, 3 are collinear


def test_non_finite_vertex_is_refused():
    b = builder()
    with pytest.raises(ws.SceneError, match="vertex 2: position"):
        b.add_mesh([[0, 0, 0], [1, 0, 0], [1, math.nan, 0]], [[0, 1, 2]], material="g")


def test_open_and_non_manifold_meshes_are_refused_where_closed_is_required():
    b = builder()
    v, t = cube()
    b.add_mesh(v, t, material="g", closed=True)  # the closed cube passes
    with pytest.raises(ws.SceneError, match="the mesh is open"):
        b.add_mesh(v, t[:-1], material="g", closed=True)
    fin = np.vstack([v, [[0.0, 0.2, 0.0]]])  # a third triangle on the cube's edge (0, 1)
    with pytest.raises(ws.SceneError, match="non-manifold"):
        b.add_mesh(fin, np.vstack([t, [[0, 1, 8]]]), material="g", closed=True)
    b.add_mesh(*SQUARE, material="g")  # open is fine where closed is not asked for


def test_stl_ascii_binary_and_obj_read_the_same_mesh(tmp_path):
    v, t = cube()
    corners = v[t]
    ascii_path = tmp_path / "c.stl"
    lines = ["solid c"]
    for tri in corners:
        lines += ["facet normal 0 0 0", "outer loop"]
        lines += ["vertex " + " ".join(repr(float(c)) for c in corner) for corner in tri]
        lines += ["endloop", "endfacet"]
    ascii_path.write_text("\n".join([*lines, "endsolid c"]))
    binary_path = tmp_path / "b.stl"
    with open(binary_path, "wb") as fh:
        fh.write(b"solid but binary".ljust(80, b" ") + struct.pack("<I", len(t)))
        for tri in corners:
            fh.write(struct.pack("<12fH", 0, 0, 0, *tri.ravel().tolist(), 0))
    obj_path = tmp_path / "c.obj"
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    obj_path.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in v)
        + "".join("f " + " ".join(str(k + 1) for k in q) + "\n" for q in quads)
    )
    for path in (ascii_path, binary_path, obj_path):
        vv, tt = read_mesh_file(str(path))
        assert len(tt) == 12  # a cube: 6 quads, 2 triangles each
        area = 0.5 * np.linalg.norm(np.cross(vv[tt[:, 1]] - vv[tt[:, 0]],
                                             vv[tt[:, 2]] - vv[tt[:, 0]]), axis=1)  # fmt: skip
        assert area.sum() == pytest.approx(6 * 0.1**2, rel=1e-6)  # 6 faces of (2 h)^2
        b = builder()
        b.add_mesh(vv, tt, material="g", closed=True)  # welded: closed and manifold
    (tmp_path / "bad.stl").write_bytes(b"\x00\xff" * 100)
    with pytest.raises(ws.SceneError, match="binary STL of 84"):
        read_mesh_file(str(tmp_path / "bad.stl"))


def usd_scene(tmp_path, edit) -> str:
    """A saved scene with one mesh, its stage then edited by ``edit(stage, prim)``."""
    from pxr import Usd

    b = builder()
    b.add_sphere(position=(0.0, 0.0, 0.02), radius=R, material="g")
    b.add_mesh(*SQUARE, material="g", name="floor")
    path = str(tmp_path / "s.usda")
    b.build().save(path)
    stage = Usd.Stage.Open(path)
    edit(stage, stage.GetPrimAtPath("/World/Meshes/floor"))
    stage.GetRootLayer().Save()
    return path


def test_usd_mesh_needs_an_authored_meters_per_unit(tmp_path):
    def drop_units(stage, _prim):
        stage.GetRootLayer().pseudoRoot.ClearInfo("metersPerUnit")

    path = usd_scene(tmp_path, lambda s, p: None)
    assert ws.load_scene(path).meshes[0].name == "floor"
    with pytest.raises(ws.SceneError, match="metersPerUnit"):
        ws.load_scene(usd_scene(tmp_path, drop_units))


def test_usd_mesh_file_inside_the_folder_and_in_stage_units(tmp_path):
    from pxr import Sdf, UsdGeom

    v = np.array(SQUARE[0], dtype=float) * 1000.0  # millimetres
    (tmp_path / "floor.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in v) + "f 1 2 3\nf 1 3 4\n"
    )

    def use_file(rel):
        def edit(stage, prim):
            UsdGeom.SetStageMetersPerUnit(stage, 0.001)
            for name in ("points", "warpscrew:points", "faceVertexCounts", "faceVertexIndices"):
                prim.RemoveProperty(name)
            prim.CreateAttribute("warpscrew:meshFile", Sdf.ValueTypeNames.Asset).Set(rel)

        return edit

    # the sphere and gravity were saved in metres; only the mesh matters here
    path = usd_scene(tmp_path, use_file("floor.obj"))
    scene = ws.load_scene(path)
    np.testing.assert_array_equal(scene.meshes[0].vertices, np.array(SQUARE[0], dtype=float))
    with pytest.raises(ws.SceneError, match="inside the scene's folder"):
        ws.load_scene(usd_scene(tmp_path, use_file("../outside.obj")))


def test_usd_faces_are_triangulated_and_short_faces_refused(tmp_path):
    def quad(stage, prim):
        prim.GetAttribute("faceVertexCounts").Set([4])
        prim.GetAttribute("faceVertexIndices").Set([0, 1, 2, 3])

    scene = ws.load_scene(usd_scene(tmp_path, quad))
    np.testing.assert_array_equal(scene.meshes[0].triangles, [[0, 1, 2], [0, 2, 3]])

    def short(stage, prim):
        prim.GetAttribute("faceVertexCounts").Set([2, 4])

    with pytest.raises(ws.SceneError, match="face 0"):
        ws.load_scene(usd_scene(tmp_path, short))


def test_checkpoint_resume_of_a_mesh_scene_is_bitwise(tmp_path):
    # a turning paddle strikes a sphere on a floor mesh (contact over steps 6-25), with
    # friction: 40 steps straight equal 12 steps, a checkpoint mid-strike, a load and 28 more,
    # bit for bit (the history slots of both meshes and the moments travel)
    from warpscrew.checkpoint import load, save

    b = builder()
    b.add_sphere(position=(0.05, R + 1.0e-4, R - static_overlap()), radius=R, material="g")
    b.add_mesh(*SQUARE, material="g", name="floor")
    b.add_mesh(*paddle(), material="g", angular_velocity=2.0, name="paddle")
    scene = b.build()
    straight = ws.Simulation(scene)
    straight.step(40)
    first = ws.Simulation(scene)
    first.step(12)
    assert first.meshes.axis_moment("paddle") != 0.0  # saved mid-strike: the test is not idle
    save(first, tmp_path / "c.npz")
    resumed = load(tmp_path / "c.npz")
    resumed.step(28)
    assert straight.velocities()[0][1] > 0.0  # it was struck
    np.testing.assert_array_equal(straight.positions(), resumed.positions())
    np.testing.assert_array_equal(straight.velocities(), resumed.velocities())
    assert straight.meshes.axis_moment("paddle") == resumed.meshes.axis_moment("paddle")


def test_translating_floor_brings_a_sphere_to_two_sevenths_of_its_speed():
    # a floor moving at u (an inertial frame) under a sphere at rest: in the floor's frame the
    # sphere slides at -u without spin, and friction brings it to rolling; angular momentum
    # about the contact point, at a = r - delta below the centre, is conserved:
    # m u a = m v' a + I v' / a, so v' = u / (1 + I / (m a^2)) (5/7 u for a = r), and in the
    # lab v = u - v' (2/7 u for a = r)
    u, delta = 0.1, static_overlap()
    b = builder()
    b.add_sphere(position=(0.0, 0.0, R - delta), radius=R, material="g")
    b.add_mesh(*SQUARE, material="g", velocity=(u, 0.0, 0.0))
    sim = ws.Simulation(b.build())
    sim.step(int(0.05 / sim.dt))  # rolling after 2/7 u / (mu g) ~ 0.01 s
    v, w = sim.velocities()[0], sim.angular_velocities()[0]
    a = R - delta
    v_belt = u / (1.0 + 0.4 * (R / a) ** 2)  # I = 2/5 m r^2
    assert v[0] == pytest.approx(u - v_belt, rel=1e-4)
    assert v[0] - w[1] * a == pytest.approx(u, rel=1e-5)  # rolling: no slip on the floor


def test_a_sphere_starting_inside_a_mesh_is_refused():
    # 10 % of the radius into the floor is past the preflight's 5 % tolerance; 1 % passes
    for depth, refused in ((0.1, True), (0.01, False)):
        b = builder()
        b.add_sphere(position=(0.0, 0.0, R * (1.0 - depth)), radius=R, material="g")
        b.add_mesh(*SQUARE, material="g", name="floor")
        if refused:
            with pytest.raises(ws.SceneError, match=r"sphere 0.*10\.0% of its radius.*'floor'"):
                ws.Simulation(b.build())
        else:
            ws.Simulation(b.build())
