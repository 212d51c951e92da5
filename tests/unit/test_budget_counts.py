"""The plan's fibre count (warpscrew/budget.py) is the count the screw builds
(ScrewGeometry.root_angles), so ``warpscrew run``'s plan line and its summary agree."""

from __future__ import annotations

import math

import pytest

import warpscrew as ws
from warpscrew import budget
from warpscrew.screw import ScrewGeometry


@pytest.mark.parametrize(
    "overrides",
    [
        {},  # periodic, 2 pitches
        {"screw.feed": "closed"},
        {"screw.feed": "closed", "screw.starts": 2},
        {"screw.length": 0.3},
    ],
)
def test_plan_counts_the_fibres_the_screw_builds(overrides):
    scene = ws.load_scene("flexible_screw").with_overrides(overrides)
    d = scene.screw
    pitch = d.helix_pitch
    # closed form: per_turn = floor(hypot(2 pi r_shaft, P) / (d_s + gap)) roots a turn;
    # a periodic screw spans round(L / P) whole pitches and leaves out the seam's root,
    # an open or closed one keeps the root at both ends: floor(per_turn L / P) + 1
    per_turn = math.floor(
        math.hypot(math.pi * d.shaft_diameter, pitch) / (d.fibre_diameter + d.fibre_gap)
    )
    if d.feed == "periodic":
        expected = d.starts * per_turn * max(1, round(d.length / pitch))
    else:
        expected = d.starts * (math.floor(per_turn * d.length / pitch) + 1)
    built = len(ScrewGeometry(scene).root_angles())
    planned, nodes, _, _ = budget.screw_fibre_count(scene)
    assert built == expected
    assert planned == expected
    assert nodes == expected * (d.fibre_segments + 1)


def test_default_screw_has_100_fibres():
    # 50 roots a turn (hypot(2 pi 0.01, 0.08004) = 0.1018 m / 2 mm spacing) x 2 pitches
    planned, _, _, _ = budget.screw_fibre_count(ws.load_scene("flexible_screw"))
    assert planned == 100
