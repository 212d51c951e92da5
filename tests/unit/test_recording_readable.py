"""A recording a reviewer can read (issue 32), checked by reading the .rrd back: every probe
series named with its unit (SeriesLines), fibres at their radius, a colour legend with the
speed scale, and a default blueprint with the 3D view beside torque, power and mass flow."""

from __future__ import annotations

import numpy as np
from rerun.chunk import RrdReader

import warpscrew as ws
from warpscrew.recording import RerunRecorder, speed_colors


def _record(path):
    scene = ws.load_scene("flexible_screw")
    rec = RerunRecorder(str(path), scene)
    for k in range(3):
        rec.log_frame(
            time=0.01 * k,
            frame=k,
            positions=np.zeros((2, 3)),
            radii=np.full(2, 1e-3),
            velocities=np.zeros((2, 3)),
            fibre_nodes=np.zeros((2, 3, 3)),
            scalars={"drive_torque": 1.0 + k, "power": 2.0, "mass_flow": 0.1, "fill_level": 0.2},
        )
    rec.close()
    return scene


def _columns(path, entity, component, store=None):
    out = []
    reader = RrdReader(str(path))
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if chunk.entity_path == entity and component in batch.schema.names:
            out.extend(batch.column(component).to_pylist())
    return out


def test_series_named_with_units(tmp_path):
    path = tmp_path / "r.rrd"
    _record(path)
    names = {
        key: _columns(path, f"/probes/{key}", "SeriesLines:names")
        for key in ("drive_torque", "power", "mass_flow", "fill_level")
    }
    assert names == {
        "drive_torque": [["drive_torque [N m]"]],
        "power": [["power [W]"]],
        "mass_flow": [["mass_flow [kg/s]"]],
        "fill_level": [["fill_level"]],  # a ratio: no unit
    }


def test_fibres_have_their_radius(tmp_path):
    path = tmp_path / "r.rrd"
    scene = _record(path)
    radii = _columns(path, "/world/fibres", "LineStrips3D:radii")
    assert len(radii) == 3  # one per frame
    for r in radii:
        assert np.allclose(r, 0.5 * scene.screw.fibre_diameter)  # d_s / 2 = 0.5 mm


def test_colour_legend(tmp_path):
    path = tmp_path / "r.rrd"
    scene = _record(path)
    ((text,),) = _columns(path, "/legend", "TextDocument:text")
    vmax = scene.output.speed_max
    # the five stops of speed_colors with their speeds and RGB
    for frac, name in ((0.0, "blue"), (0.5, "green"), (1.0, "red")):
        (rgb,) = speed_colors(np.array([frac * vmax]), vmax).tolist()
        assert f"| {name} | `#{rgb[0]:02x}{rgb[1]:02x}{rgb[2]:02x}` | {frac * vmax:.3g} |" in text
    assert scene.content_hash()[:16] in text and ws.__version__ in text


def test_default_blueprint(tmp_path):
    path = tmp_path / "r.rrd"
    _record(path)
    reader = RrdReader(str(path))
    views: dict[str, str] = {}
    for store in reader.blueprints():
        found = {}
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:space_origin" in batch.schema.names:
                origin = batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
                kind = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
                found[origin] = kind
        # one blueprint per send (a new series re-sends it): the latest is the fullest
        if len(found) > len(views):
            views = found
    assert views["world"] == "3D" and views["legend"] == "TextDocument"
    for key in ("drive_torque", "power", "mass_flow", "fill_level"):
        assert views[f"probes/{key}"] == "TimeSeries"
