"""Untrusted scene files: bad files and values raise SceneError naming file, prim, attribute;
composition arcs leaving the scene's folder are refused."""

from __future__ import annotations

import pytest
from test_usd_roundtrip import MM_SCENE

import warpscrew as ws
from warpscrew.usd_io import load_scene


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def err_of(path, **kw) -> ws.SceneError:
    with pytest.raises(ws.SceneError) as ei:
        load_scene(path, **kw)
    return ei.value


def test_not_usd(tmp_path):
    p = write(tmp_path / "junk.usda", "this is not USD {{{")
    e = err_of(p)
    assert str(p) in str(e) and "readable USD file" in str(e)


def test_binary_garbage_and_missing_file_and_suffix(tmp_path):
    p = tmp_path / "junk.usdc"
    p.write_bytes(b"\x00\x01garbage" * 10)
    assert str(p) in str(err_of(p))
    assert "existing file" in str(err_of(tmp_path / "missing.usda"))
    assert "ending .usda" in str(err_of(write(tmp_path / "x.json", "{}")))
    assert "packaged scene" in str(err_of("no_such_scene"))


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        (
            "custom double warpscrew:youngsModulus = 20\n",
            "",
            ["</World/Materials/starch>", "warpscrew:youngsModulus", "authored 'double'"],
        ),
        (
            "custom double warpscrew:youngsModulus = 20",
            "custom float warpscrew:youngsModulus = 20",
            ["</World/Materials/starch>", "warpscrew:youngsModulus", "<float>", "'double'"],
        ),
        (
            "custom double warpscrew:youngsModulus = 20",
            'custom string warpscrew:youngsModulus = "2"',
            ["warpscrew:youngsModulus", "<string>"],
        ),
        (
            "custom double warpscrew:friction = 0.7",
            "custom double warpscrew:friction = nan",
            ["</World/Interactions/a>", "warpscrew:friction", "nan", "finite"],
        ),
        (
            "double radius = 35",
            "double radius = inf",
            ["</World/Tubes/tube>", "radius", "inf", "finite"],
        ),
        (
            "(-7, 0, 12.25)]",
            "(-7, nan, 12.25)]",
            ["</World/Spheres/s>", "warpscrew:positions[1]", "finite"],
        ),
        (
            "custom double warpscrew:restitution = 0.1",
            "custom double warpscrew:restitution = 1.5",
            ["restitution", "1.5", "[0.005, 1]"],
        ),
        (
            "custom double warpscrew:rollingFriction = 0.01",
            "custom double warpscrew:rolingFriction = 0",
            ["</World/Interactions/a>", "warpscrew:rolingFriction", "known attributes"],
        ),
        (
            "</World/Materials/starch>\n            custom point3d[]",
            "</World/Materials/nope>\n            custom point3d[]",
            ["</World/Spheres/s>", "material:binding:physics"],
        ),
        (
            "custom double[] warpscrew:radii = [1.5, 0.7]",
            "custom double[] warpscrew:radii = [1.5]",
            ["</World/Spheres/s>", "warpscrew:radii", "one per point"],
        ),
        (
            'custom token warpscrew:region = "screw"',
            'custom token warpscrew:region = "moon"',
            ["fill 0", "region", "moon"],
        ),
        ('upAxis = "Z"', 'upAxis = "Y"', ["upAxis", "'Y'"]),
        (
            "vector3f physics:angularVelocity = (0, 0, 2400)",
            "vector3f physics:angularVelocity = (0, 2400, 0)",
            ["</World/Shafts/shaft>", "physics:angularVelocity", "shaft axis"],
        ),
    ],
)
def test_bad_values_name_file_prim_attribute(tmp_path, old, new, words):
    assert old in MM_SCENE
    p = write(tmp_path / "bad.usda", MM_SCENE.replace(old, new, 1))
    msg = str(err_of(p))
    assert str(p) in msg
    for w in words:
        assert w in msg, (w, msg)


def test_exact_and_float_twins_must_agree(tmp_path):
    text = MM_SCENE.replace("float physics:density = 1.4e-9", "float physics:density = 2.8e-9")
    msg = str(err_of(write(tmp_path / "t.usda", text)))
    assert "</World/Materials/pvc>" in msg and "physics:density" in msg and "agreement" in msg


def test_display_transform_must_agree(tmp_path):
    p = tmp_path / "s.usda"
    ws.load_scene("drop").save(str(p))
    text = p.read_text().replace(
        "double3 xformOp:translate = (0, 0, 0)", "double3 xformOp:translate = (0, 0, 1)"
    )
    msg = str(err_of(write(p, text)))
    assert "</World/Planes/floor>" in msg and "xformOp" in msg


def test_no_eval(tmp_path, monkeypatch):
    """A string that looks like code is only ever a string."""
    import builtins

    def boom(*a, **k):
        raise AssertionError("eval called")

    # the loader imports some modules lazily, and an import runs the module's code through
    # exec: load a valid scene first so that only the hostile string's load is watched
    load_scene(write(tmp_path / "warm.usda", MM_SCENE))
    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    text = MM_SCENE.replace(
        'warpscrew:name = "units"', "warpscrew:name = \"__import__('os').system('false')\""
    )
    s = load_scene(write(tmp_path / "c.usda", text))
    assert s.name == "__import__('os').system('false')"


# --------------------------------------------------------------------------------------------
# composition arcs
# --------------------------------------------------------------------------------------------

OUTSIDE = """#usda 1.0
def Xform "World"
{
    custom string warpscrew:description = "from outside"
}
"""


def _with_arc(arc: str) -> str:
    return (
        MM_SCENE.replace('upAxis = "Z"\n)', f'upAxis = "Z"\n{arc}\n)', 1)
        if "subLayers" in arc
        else MM_SCENE.replace('def Xform "World"\n{', f'def Xform "World" ({arc})\n{{', 1)
    )


@pytest.mark.parametrize(
    "arc",
    [
        "subLayers = [@../outside/o.usda@]",
        "prepend references = @../outside/o.usda@</World>",
        "prepend payload = @../outside/o.usda@</World>",
        "prepend references = @/etc/passwd@",
    ],
)
def test_arcs_outside_folder_refused(tmp_path, arc):
    write(tmp_path / "outside" / "o.usda", OUTSIDE)
    p = write(tmp_path / "scene" / "s.usda", _with_arc(arc))
    msg = str(err_of(p))
    assert "inside the scene's folder" in msg and "allow_external" in msg and str(p) in msg


def test_nested_arc_outside_folder_refused(tmp_path):
    """A sublayer inside the folder that references outside is checked too."""
    write(tmp_path / "outside" / "o.usda", OUTSIDE)
    write(
        tmp_path / "scene" / "inner.usda",
        '#usda 1.0\ndef Xform "World" (prepend references = @../outside/o.usda@</World>)\n{\n}\n',
    )
    p = write(tmp_path / "scene" / "s.usda", _with_arc("subLayers = [@./inner.usda@]"))
    assert "inside the scene's folder" in str(err_of(p))


def test_variant_reference_outside_folder_refused(tmp_path):
    write(tmp_path / "outside" / "o.usda", OUTSIDE)
    text = MM_SCENE.replace(
        'def Xform "World"\n{',
        'def Xform "World" (\n    variants = {string v = "a"}\n'
        '    prepend variantSets = "v"\n)\n{\n'
        '    variantSet "v" = {\n        "a" (prepend references = @../outside/o.usda@</World>) {\n'
        "        }\n    }",
        1,
    )
    p = write(tmp_path / "scene" / "s.usda", text)
    assert "inside the scene's folder" in str(err_of(p))


def test_arcs_allowed_with_flag_and_inside_folder(tmp_path):
    write(tmp_path / "outside" / "o.usda", OUTSIDE)
    p = write(tmp_path / "scene" / "s.usda", _with_arc("subLayers = [@../outside/o.usda@]"))
    # the sublayer is weaker; its description shows through where the root authors none
    assert load_scene(p, allow_external=True).description == "from outside"
    write(tmp_path / "scene" / "sub" / "o.usda", OUTSIDE)
    p2 = write(tmp_path / "scene" / "s2.usda", _with_arc("subLayers = [@./sub/o.usda@]"))
    assert load_scene(p2).description == "from outside"


def test_missing_reference_inside_folder_is_a_scene_error(tmp_path):
    p = write(tmp_path / "s.usda", _with_arc("prepend references = @./gone.usda@</World>"))
    e = err_of(p)
    assert str(p) in str(e)
