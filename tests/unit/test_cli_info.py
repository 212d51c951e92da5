"""The discoverable CLI (issue 32): --version, scenes, keys, help on every option."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import re
from pathlib import Path

import pytest

import warpscrew as ws
from warpscrew.cli import build_parser, main
from warpscrew.cli_info import packaged_scenes, scene_keys

ROOT = Path(__file__).resolve().parents[2]


def test_version_single_sourced(capsys):
    text = (ROOT / "pyproject.toml").read_text()
    pyproject = re.search(r'^version = "([^"]+)"', text, re.M).group(1)
    # pyproject.toml is the one place: the installed metadata and __version__ come from it
    assert importlib.metadata.version("warpscrew") == pyproject
    assert ws.__version__ == pyproject
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"warpscrew {pyproject} (Warp {importlib.metadata.version('warp-lang')}")


def test_scenes_one_line_each(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = packaged_scenes()
    assert {"drop", "flexible_screw", "settling_bed"} <= set(names)
    assert [line.split()[0] for line in lines] == names  # one line per scene, sorted
    for line in lines:
        assert len(line.split(None, 1)[1]) > 20  # a description follows the name


def _walk(parser: argparse.ArgumentParser, name: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _walk(sub, f"{name} {sub_name}")
        else:
            yield name, action


def test_every_option_has_help():
    missing = [
        f"{cmd} {a.option_strings or a.dest}"
        for cmd, a in _walk(build_parser(), "warpscrew")
        if not a.help
    ]
    assert missing == []


def test_keys_cover_every_field_and_round_trip():
    scene = ws.load_scene("flexible_screw")
    keys = {k.key: k for k in scene_keys(scene)}
    # every field of every entity an override reaches is listed (derived, not a copy)
    for f in dataclasses.fields(ws.ScrewDesign):
        assert f"screw.{f.name}" in keys
    for f in dataclasses.fields(ws.Settings):
        assert f"settings.{f.name}" in keys
    for m in scene.materials:
        for f in dataclasses.fields(ws.Material):
            assert f"materials.{m.name}.{f.name}" in keys
    # each key accepts its own listed value: the listing names real keys
    for k in keys.values():
        if k.type.startswith(("float", "int", "bool")) and k.value is not None:
            assert scene.with_overrides({k.key: str(k.value)}) == scene, k.key


def test_keys_types_units_ranges():
    keys = {k.key: k for k in scene_keys(ws.load_scene("flexible_screw"))}
    assert keys["screw.rpm"].type == "float" and keys["screw.rpm"].unit == "rpm"
    assert keys["screw.tube_diameter"].unit == "m"
    assert keys["screw.spiral_angle_deg"].unit == "deg"
    assert keys["screw.feed_rate"].unit == "kg/s"
    assert keys["materials.starch.density"].unit == "kg/m^3"
    assert keys["time_step.dt"].type == "float?"  # none picks dt from the Rayleigh time
    # the ranges are the validation's own words (scene.py: Material.validate, ScrewDesign)
    assert keys["materials.starch.poisson_ratio"].range == "a number in (-1, 0.5)"
    assert keys["screw.spiral_angle_deg"].range == "a number in (0, 90)"
    assert keys["screw.starts"].range.startswith("an integer >= 1")
    assert keys["settings.precision"].range == "one of 'float32', 'float64'"
    assert re.search(r"\[0\.005, 1\]", keys["interactions.starch/starch.restitution"].range)


def test_keys_command(capsys):
    assert main(["keys", "drop"]) == 0
    out = capsys.readouterr().out
    assert "materials.glass.youngs_modulus" in out and " Pa " in out


def test_compile_warms_the_cache(capsys):
    # the drop scene's kernels are built and one step taken; a second compile finds every
    # module in Warp's cache, so it announces no module compiled
    assert main(["compile", "drop"]) == 0
    assert main(["compile", "drop"]) == 0
    captured = capsys.readouterr()
    assert captured.out.count("compiled       drop on cpu") == 2
    second = captured.err.split("compiled       drop")[-1]
    assert "compiled module" not in second
