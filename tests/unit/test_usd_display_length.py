"""The display-only tube, shaft and fill region of a saved scene span the screw section the
run builds, the one its fibres are drawn along (a periodic screw rounds L to whole pitches)."""

from __future__ import annotations

import math

import pytest
from pxr import Usd, UsdGeom

import warpscrew as ws


@pytest.mark.parametrize("feed", ["periodic", "closed"])
def test_display_cylinders_span_the_built_section(tmp_path, feed):
    scene = ws.load_scene("flexible_screw").with_overrides({"screw.feed": feed})
    path = tmp_path / "s.usda"
    scene.save(str(path))
    stage = Usd.Stage.Open(str(path))
    # closed form: P = pi D tan(20 deg) = 0.0800412 m (D = 0.07 m); periodic: round(0.15 / P)
    # = 2 pitches = 0.1600825 m; closed: the design's 0.15 m
    pitch = math.pi * 0.07 * math.tan(math.radians(20.0))
    expected = 2 * pitch if feed == "periodic" else 0.15
    cache = UsdGeom.BBoxCache(Usd.TimeCode.Default(), [UsdGeom.Tokens.default_])
    for prim_path in ("/World/Screw/tube", "/World/Screw/shaft", "/World/Fills/fill0/region"):
        prim = stage.GetPrimAtPath(prim_path)
        assert UsdGeom.Cylinder(prim).GetHeightAttr().Get() == pytest.approx(expected, rel=1e-12)
        box = cache.ComputeWorldBound(prim).ComputeAlignedRange()
        # vertical screw from the origin: z from 0 to the section's length (the bound is of
        # the float32 extent: about 1e-8 m at 0.08 m)
        assert box.GetMin()[2] == pytest.approx(0.0, abs=1e-7)
        assert box.GetMax()[2] == pytest.approx(expected, abs=1e-7)
    fibres = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Screw/fibres"))
    z = [p[2] for p in fibres.GetPointsAttr().Get()]
    # the last root sits below the section's end, its fibre inside the tube's span
    assert max(z) <= expected + 1e-6
