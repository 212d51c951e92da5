"""A --set key naming a material or pair the scene lacks is refused with the names it has."""

from __future__ import annotations

import pytest

import warpscrew as ws


def test_unknown_material_and_pair_list_the_scene_names():
    scene = ws.load_scene("flexible_screw")
    with pytest.raises(ws.SceneError) as err:
        scene.with_overrides({"materials.glass.density": "3"})
    # flexible_screw's Table 1 materials
    assert err.value.expected.endswith(": starch, nylon66, pvc")
    with pytest.raises(ws.SceneError) as err:
        scene.with_overrides({"interactions.glass/starch.friction": "0.3"})
    # the five interactions as `warpscrew keys` names them
    assert err.value.expected.endswith(
        ": starch/starch, starch/nylon66, starch/pvc, nylon66/pvc, nylon66/nylon66"
    )
    with pytest.raises(ws.SceneError) as err:
        scene.with_overrides({"bonding.starch/starch.normal_strength": "1"})
    assert err.value.expected.endswith(": none bonded")
