"""USD that shows what it describes (issue 32): the packaged scenes' tube, shaft, fibres and
fill regions are visible prims, the files pass usd-core's validators, content_hash survives a
save and load of a scene built from int literals, and the --usd trajectory holds the walls and
the t = 0 frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Usd, UsdGeom

import warpscrew as ws
from warpscrew.builder import SceneBuilder
from warpscrew.cli_info import packaged_scenes


def _stage(name: str) -> Usd.Stage:
    import importlib.resources

    return Usd.Stage.Open(str(importlib.resources.files("warpscrew.scenes") / f"{name}.usda"))


@pytest.mark.parametrize("name", packaged_scenes())
def test_packaged_scene_has_only_visible_geometry(name):
    stage = _stage(name)
    gprims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)]
    assert gprims
    for prim in gprims:
        img = UsdGeom.Imageable(prim)
        assert img.ComputePurpose() == UsdGeom.Tokens.default_, prim.GetPath()
        assert img.ComputeVisibility() == UsdGeom.Tokens.inherited, prim.GetPath()


def test_flexible_screw_shows_tube_shaft_fibres_and_fill():
    stage = _stage("flexible_screw")
    scene = ws.load_scene("flexible_screw")
    d = scene.screw
    tube = UsdGeom.Cylinder(stage.GetPrimAtPath("/World/Screw/tube"))
    shaft = UsdGeom.Cylinder(stage.GetPrimAtPath("/World/Screw/shaft"))
    assert tube.GetRadiusAttr().Get() == pytest.approx(d.tube_diameter / 2)
    assert shaft.GetRadiusAttr().Get() == pytest.approx(d.shaft_diameter / 2)
    assert tube.GetDisplayOpacityAttr().Get()[0] < 1.0  # see-through: the inside shows
    fibres = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Screw/fibres"))
    counts = list(fibres.GetCurveVertexCountsAttr().Get())
    points = np.asarray(fibres.GetPointsAttr().Get())
    # one curve per generated fibre, segments + 1 nodes each
    from warpscrew.screw import ScrewGeometry

    nodes0 = ScrewGeometry(scene).fibre_nodes0
    assert counts == [d.fibre_segments + 1] * len(nodes0)
    assert np.allclose(points, nodes0.reshape(-1, 3), atol=1e-7)
    # every node within the tube (pre-bent against it) and along the screw
    rel = points - np.asarray(d.origin)
    axis = np.asarray(d.axis)
    s = rel @ axis
    rho = np.linalg.norm(rel - s[:, None] * axis, axis=1)
    assert rho.max() <= d.tube_diameter / 2 + 1e-6
    assert fibres.GetWidthsAttr().Get()[0] == pytest.approx(d.fibre_diameter)
    region = stage.GetPrimAtPath("/World/Fills/fill0/region")
    assert region.IsA(UsdGeom.Gprim)
    # the display prims change nothing: the file loads as the builder's scene
    assert ws.load_scene("flexible_screw") == scene


def test_box_fill_region_is_the_box():
    stage = _stage("settling_bed")
    scene = ws.load_scene("settling_bed")
    fill = scene.fills[0]
    cube = UsdGeom.Cube(stage.GetPrimAtPath("/World/Fills/fill0/region"))
    box = cube.ComputeWorldBound(
        Usd.TimeCode.Default(), UsdGeom.Tokens.default_
    ).ComputeAlignedRange()
    assert np.allclose(np.asarray(box.GetMin()), fill.box_lo, atol=1e-6)
    assert np.allclose(np.asarray(box.GetMax()), fill.box_hi, atol=1e-6)


def test_rigid_flight_is_shown(tmp_path):
    scene = ws.load_scene("flexible_screw").with_overrides({"screw.blade": "rigid"})
    path = tmp_path / "rigid.usda"
    scene.save(str(path))
    stage = Usd.Stage.Open(str(path))
    flight = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Screw/flight"))
    pts = np.asarray(flight.GetPointsAttr().Get())
    d = scene.screw
    rel = pts - np.asarray(d.origin)
    s = rel @ np.asarray(d.axis)
    rho = np.linalg.norm(rel - s[:, None] * np.asarray(d.axis), axis=1)
    # between the shaft and the tube, along the section the run builds (whole pitches)
    from warpscrew.screw import ScrewGeometry

    section = ScrewGeometry(scene).length
    assert rho.min() >= d.shaft_diameter / 2 - 1e-6 and rho.max() <= d.tube_diameter / 2
    assert s.min() >= -1e-6 and s.max() == pytest.approx(section, abs=1e-6)
    assert not stage.GetPrimAtPath("/World/Screw/fibres")
    assert ws.load_scene(str(path)) == scene


def test_packaged_scenes_pass_usd_validation():
    UsdValidation = pytest.importorskip("pxr.UsdValidation")
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    for name in packaged_scenes():
        errors = context.Validate(_stage(name))
        assert [(e.GetName(), e.GetMessage()) for e in errors] == [], name


def test_content_hash_survives_save_and_load_of_int_literals(tmp_path):
    b = SceneBuilder(gravity=(0, 0, -10), name="ints")
    b.add_material("m", youngs_modulus=10**7, poisson_ratio=0.3, density=2500)
    b.set_interaction("m", "m", restitution=1, friction=0)
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m")
    b.add_fill(count=10, radius=0.01, material="m", box_lo=(0, 0, 0), box_hi=(1, 1, 1))
    scene = b.build()
    floats = SceneBuilder(gravity=(0.0, 0.0, -10.0), name="ints")
    floats.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=2500.0)
    floats.set_interaction("m", "m", restitution=1.0, friction=0.0)
    floats.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="m")
    floats.add_fill(count=10, radius=0.01, material="m", box_lo=(0.0,) * 3, box_hi=(1.0,) * 3)
    # the same content whether the numbers were typed as ints or floats
    assert scene.content_hash() == floats.build().content_hash()
    for suffix in (".usda", ".usdc"):
        path = tmp_path / f"ints{suffix}"
        scene.save(str(path))
        assert ws.load_scene(str(path)).content_hash() == scene.content_hash()


def test_trajectory_holds_walls_and_t0(tmp_path):
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": "30", "output.every_time": "0.0001"}
    )
    sim = ws.Simulation(scene, device="cpu")
    path = tmp_path / "traj.usda"
    sim.run(duration=0.0003, usd_trajectory=str(path), progress=False)
    stage = Usd.Stage.Open(str(path))
    root = stage.GetPrimAtPath("/Trajectory")
    # the first frame is the initial state at t = 0 (time code 0)
    assert stage.GetStartTimeCode() == 0.0
    assert root.GetAttribute("warpscrew:simTime").Get(0.0) == 0.0
    walls = {p.GetName(): p for p in stage.GetPrimAtPath("/Trajectory/Walls").GetChildren()}
    kinds = {str(p.GetCustomDataByKey("warpscrew:kind")) for p in walls.values()}
    assert {"tube", "shaft"} <= kinds
    shaft = next(p for p in walls.values() if p.GetCustomDataByKey("warpscrew:kind") == "shaft")
    xf = UsdGeom.Xformable(shaft)
    last = stage.GetEndTimeCode()
    angle = sim.screw.angle_at(sim.time)
    # the shaft's spin at the last frame is the screw's angle then (a rotation about its axis)
    m = np.asarray(xf.ComputeLocalToWorldTransform(last)).T  # column vectors
    m0 = np.asarray(xf.ComputeLocalToWorldTransform(0.0)).T
    axis = np.asarray(sim.screw.axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    turned = m[:3, :3] @ u
    start = m0[:3, :3] @ u
    cos = float(np.clip(turned @ start, -1.0, 1.0))
    assert math.acos(cos) == pytest.approx(abs(angle) % (2 * math.pi), abs=1e-5)
    tube = next(p for p in walls.values() if p.GetCustomDataByKey("warpscrew:kind") == "tube")
    assert UsdGeom.Mesh(tube).GetDisplayOpacityAttr().Get()[0] < 1.0
