"""``warpscrew keys``' accepted ranges are of the key itself: a cross-check that only an
absurd probe value trips (another field's bound at a 1e300 m fibre) is not the key's range."""

from __future__ import annotations

import warpscrew as ws
from warpscrew.cli_info import scene_keys


def test_extreme_probe_cross_checks_left_out():
    keys = {k.key: k for k in scene_keys(ws.load_scene("flexible_screw"))}
    # Scene validation: fibre_diameter > 0; the starts bound at d_s = 1e300 m ("at most 1
    # starts ... (1e+300 m)") described the probe, not the accepted values
    assert keys["screw.fibre_diameter"].range == "a number > 0"
    # the key's own cross-check with a real bound stays (shaft inside the 0.07 m tube)
    assert keys["screw.shaft_diameter"].range == ("a number > 0; less than tube_diameter (0.07 m)")
    bed = {k.key: k for k in scene_keys(ws.load_scene("settling_bed"))}
    assert bed["fills.0.radius"].range == "a number > 0"
