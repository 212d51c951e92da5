"""What the Rerun viewer opens on (benchmarks/viewer_screenshot.py shows it): the camera of
the default blueprint on the screw and a periodic screw's tube drawn over its one period."""

from __future__ import annotations

import math

import numpy as np
from rerun.chunk import RrdReader

import warpscrew as ws
from warpscrew.recording import RerunRecorder


def _record(path):
    scene = ws.load_scene("flexible_screw")
    rec = RerunRecorder(str(path), scene)
    # the engine's periodic tube: one period past each end (origin -L, length 3 L)
    length = 2 * math.pi * 0.07 * math.tan(math.radians(20.0))
    rec.log_geometry(
        walls=[
            {
                "kind": "tube",
                "name": "screw_tube",
                "origin": (0.0, 0.0, -length),
                "axis": (0.0, 0.0, 1.0),
                "radius": 0.035,
                "length": 3 * length,
            }
        ]
    )
    rec.log_frame(
        time=0.0,
        frame=0,
        positions=np.zeros((1, 3)),
        radii=np.full(1, 1e-3),
        velocities=np.zeros((1, 3)),
        scalars={"drive_torque": 1.0, "power": 2.0, "mass_flow": 0.1},
    )
    rec.close()


def _eyes(path):
    reader = RrdReader(str(path))
    out = []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "EyeControls3D:position" in batch.schema.names:
                out.append(
                    {
                        k: np.array(batch.column(f"EyeControls3D:{k}").to_pylist()[0][0])
                        for k in ("position", "look_target", "eye_up")
                    }
                )
    return out


def test_camera_on_the_screw(tmp_path):
    path = tmp_path / "r.rrd"
    _record(path)
    eyes = _eyes(path)
    assert eyes  # every blueprint sent carries it
    # closed form: P = pi D tan(20 deg) = 0.0800412 m with D = 0.07 m; a periodic screw of
    # 0.15 m is round(0.15 / P) = 2 pitches, L = 0.1600825 m, vertical (axis +z); the eye
    # looks at the middle (0, 0, L/2) from 1.3 max(L, D) = 1.3 L away, 30 deg above the
    # horizontal (gravity -z: up +z)
    L = 2 * math.pi * 0.07 * math.tan(math.radians(20.0))
    for eye in eyes:
        np.testing.assert_allclose(eye["look_target"], [0.0, 0.0, 0.5 * L], atol=1e-12)
        np.testing.assert_allclose(eye["eye_up"], [0.0, 0.0, 1.0], atol=0)
        d = eye["position"] - eye["look_target"]
        np.testing.assert_allclose(np.linalg.norm(d), 1.3 * L, rtol=1e-6)
        np.testing.assert_allclose(
            d[2] / np.linalg.norm(d), math.sin(math.radians(30.0)), rtol=1e-6
        )


def test_periodic_tube_drawn_over_one_period(tmp_path):
    path = tmp_path / "r.rrd"
    _record(path)
    reader = RrdReader(str(path))
    z = []
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/world/walls/screw_tube" and "LineStrips3D:strips" in (
            batch.schema.names
        ):
            for strips in batch.column("LineStrips3D:strips").to_pylist():
                for strip in strips:
                    z.extend(p[2] for p in strip)
    # the period the particles live in: z from the screw's origin 0 to L = 2 P = 0.1600825 m
    # (float32 points), not the contact walls' -L .. 2L
    L = 2 * math.pi * 0.07 * math.tan(math.radians(20.0))
    assert z
    np.testing.assert_allclose([min(z), max(z)], [0.0, L], atol=1e-7)


def test_legend_names_only_what_the_scene_draws(tmp_path):
    bed = RerunRecorder(str(tmp_path / "bed.rrd"), ws.load_scene("settling_bed"))
    text = bed.legend()
    bed.close()
    # settling_bed: spheres in a box of planes, no screw, fibres, tubes or shafts
    assert "planes" in text
    for absent in ("fibre", "tube", "shaft", "periodic"):
        assert absent not in text
    screw = RerunRecorder(str(tmp_path / "screw.rrd"), ws.load_scene("flexible_screw"))
    text = screw.legend()
    screw.close()
    # the default screw's fibres: d_s = 1 mm, drawn at their 0.5 mm radius
    assert "fibres as violet lines of their radius (0.5 mm)" in text
    assert "periodic screw over one period" in text
