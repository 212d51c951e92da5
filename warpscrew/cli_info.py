"""The discoverable CLI: ``warpscrew --version``, ``warpscrew scenes``, ``warpscrew keys
[SCENE]`` and ``warpscrew compile [SCENE] [--device]``.

``keys`` derives every ``--set`` key from the scene itself: the dataclass fields of
:mod:`warpscrew.scene` (the names and types :meth:`Scene.with_overrides` accepts), the unit from
:func:`warpscrew.sweep.parameter_unit` (the sweep's axis labels use the same table) and the range
from the validation: each key is overridden with out-of-range values and the
:class:`~warpscrew.errors.SceneError` it raises says what is accepted. No list of keys is kept
here by hand.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.resources
import sys
import types
import typing
from collections.abc import Iterator
from typing import Any

#: probe values per field type: each is tried as an override and the validation's
#: "expected ..." text of the first refusal is the key's range
_FLOAT_PROBES = ("-1e300", "1e300", "-1", "0")
_EXTREME_PROBES = ("-1e300", "1e300", "-1000000000", "1000000000")
_INT_PROBES = ("-1000000000", "0", "1000000000")
_VEC_PROBES = ("nan,0,0", "0,0,0")
_TOKEN_PROBE = "?"


def version_text() -> str:
    """``warpscrew X.Y.Z (Warp A.B.C, Python ...)``: Warp's version from its package metadata,
    so that printing it does not import (initialise) Warp."""
    import importlib.metadata as md
    import platform

    from . import __version__

    try:
        warp_version = md.version("warp-lang")
    except md.PackageNotFoundError:  # pragma: no cover - a dependency
        warp_version = "not installed"
    return f"warpscrew {__version__} (Warp {warp_version}, Python {platform.python_version()})"


# --------------------------------------------------------------------------------------------
# scenes
# --------------------------------------------------------------------------------------------


def packaged_scenes() -> list[str]:
    """The names of the packaged scenes (``warpscrew.load_scene(name)``), sorted."""
    return sorted(
        x.name[: -len(".usda")]
        for x in importlib.resources.files("warpscrew.scenes").iterdir()
        if x.name.endswith(".usda")
    )


def _first_sentence(text: str, width: int = 110) -> str:
    text = " ".join(text.split())
    for stop in (". ", ": "):
        if stop in text:
            text = text[: text.index(stop) + 1].rstrip(":")
            break
    return text if len(text) <= width else text[: width - 3].rstrip() + "..."


def cmd_scenes(args: argparse.Namespace) -> int:
    from . import load_scene

    names = packaged_scenes()
    width = max(len(n) for n in names)
    for name in names:
        scene = load_scene(name)
        what = f"{scene.particle_count} particles, {scene.duration:g} s"
        if scene.screw is not None:
            what = f"{scene.screw.blade} screw, {scene.screw.rpm:g} rpm, " + what
        print(f"{name:{width}s}  {_first_sentence(scene.description)} ({what})")
    return 0


# --------------------------------------------------------------------------------------------
# keys
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class KeyInfo:
    """One ``--set`` key: its type (``float``, ``int``, ``bool``, ``token``, ``vec3``, ``str``;
    ``?`` when ``none`` is accepted too), unit, the scene's value and the accepted range."""

    key: str
    type: str
    unit: str
    value: Any
    range: str


def _type_name(hint: Any) -> tuple[str, Any, bool]:
    """(name, the bare type, optional) of a dataclass field's annotation."""
    optional = False
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        hint = args[0]
    if typing.get_origin(hint) is tuple:
        return "vec3", tuple, optional
    return getattr(hint, "__name__", str(hint)), hint, optional


def _entities(scene: Any) -> Iterator[tuple[str, Any]]:
    """(key prefix, dataclass instance) for everything an override can reach
    (the dotted keys of :meth:`Scene.with_overrides`)."""
    yield "", scene
    for head in ("time_step", "settings", "output"):
        yield head + ".", getattr(scene, head)
    if scene.screw is not None:
        yield "screw.", scene.screw
    for m in scene.materials:
        yield f"materials.{m.name}.", m
    for it in scene.interactions:
        yield f"interactions.{it.material_a}/{it.material_b}.", it
    for bd in scene.bondings:
        yield f"bonding.{bd.material_a}/{bd.material_b}.", bd
    for head in ("planes", "tubes", "shafts", "fills", "fibres"):
        for i, item in enumerate(getattr(scene, head)):
            yield f"{head}.{getattr(item, 'name', i)}.", item


def _probe_range(scene: Any, key: str, kind: str, choices_only: bool = False) -> str:
    """What the validation accepts for ``key``: the ``expected`` of the first refusal among
    out-of-range probes, else "any"."""
    from .errors import SceneError

    probes = {
        "float": _FLOAT_PROBES,
        "int": _INT_PROBES,
        "vec3": _VEC_PROBES,
        "bool": ("maybe",),
    }.get(kind, (_TOKEN_PROBE,))
    found: list[str] = []
    for probe in probes:
        try:
            scene.with_overrides({key: probe})
        except SceneError as err:
            text = err.expected or err.message
            # a refusal by another field (a cross-check) names that field
            if err.field not in (None, key.rsplit(".", 1)[-1]) and err.expected:
                if probe in _EXTREME_PROBES:
                    # the other field's bound at this absurd value (a 1e300 m fibre leaves
                    # "at most 1 start"), not a range of this key
                    continue
                text = f"{text} ({err.field})"
            if text not in found:
                found.append(text)
        except (ValueError, TypeError, OverflowError):  # pragma: no cover - the parser's own
            continue
    if not found:
        return "any finite number" if kind in ("float", "int") else "any"
    return "; ".join(found)


def scene_keys(scene: Any) -> list[KeyInfo]:
    """Every ``--set`` key of ``scene`` with its type, unit, value and range."""
    from .sweep import parameter_unit

    out: list[KeyInfo] = []
    for prefix, obj in _entities(scene):
        hints = typing.get_type_hints(type(obj))
        for f in dataclasses.fields(obj):
            if prefix == "" and f.name not in ("gravity", "duration", "name", "description"):
                continue  # the entity collections, reached by their own prefixes
            key = prefix + f.name
            kind, bare, optional = _type_name(hints[f.name])
            if bare is str:
                kind = "token"
            value = getattr(obj, f.name)
            unit = parameter_unit(key) if kind in ("float", "int", "vec3") else ""
            if f.name in ("name", "description") or (kind == "token" and "material" in f.name):
                rng = "a name" if f.name != "description" else "text"
                if "material" in f.name:
                    rng = "a material of the scene: " + ", ".join(m.name for m in scene.materials)
            else:
                rng = _probe_range(scene, key, kind)
            if optional:
                rng += "; or none"
            out.append(KeyInfo(key, kind + ("?" if optional else ""), unit, value, rng))
    return out


def _value_text(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:g}" for v in value) + ")"
    if isinstance(value, float):
        return f"{value:g}"
    if value is None:
        return "none"
    return str(value)


def cmd_keys(args: argparse.Namespace) -> int:
    import json

    from . import load_scene
    from .cli import DEFAULT_SCENE

    scene = load_scene(args.scene or DEFAULT_SCENE)
    keys = scene_keys(scene)
    if args.json:
        print(json.dumps([dataclasses.asdict(k) for k in keys], indent=2, default=str))
        return 0
    print(f"--set keys of {scene.name} (KEY=VALUE; value: this scene's; unit '-': dimensionless)")
    head = ("key", "type", "unit", "value", "accepted")
    rows = [(k.key, k.type, k.unit, _value_text(k.value), k.range) for k in keys]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head[:4])]
    widths[3] = min(widths[3], 24)  # long values (a description) shortened
    for r in (head, *rows):
        cells = [c if len(c) <= w else c[: w - 3] + "..." for c, w in zip(r[:4], widths)]
        print("  ".join(c.ljust(w) for c, w in zip(cells, widths)) + "  " + r[4])
    return 0


# --------------------------------------------------------------------------------------------
# compile
# --------------------------------------------------------------------------------------------


def cmd_compile(args: argparse.Namespace) -> int:
    """Build the scene's simulation and take one step: every kernel variant the scene needs is
    compiled into Warp's kernel cache, so later runs start without compiling."""
    import time

    from . import load_scene
    from .cli import DEFAULT_SCENE, parse_overrides

    scene = load_scene(args.scene or DEFAULT_SCENE)
    overrides = parse_overrides(args.set)
    if overrides:
        scene = scene.with_overrides(overrides)
    start = time.perf_counter()
    from .cli import _start_warp
    from .simulation import Simulation

    _start_warp(args.device)  # quiet start-up, each compiled module announced

    sim = Simulation(scene, device=args.device, deterministic=args.deterministic)
    sim.run(duration=sim.dt, progress=False)
    print(
        f"compiled       {scene.name} on {sim.device}: kernels cached "
        f"({time.perf_counter() - start:.1f} s); later runs of this scene start without compiling",
        file=sys.stdout,
    )
    return 0


def add_info_parsers(sub: Any) -> None:
    """The ``scenes``, ``keys`` and ``compile`` subcommands."""
    p = sub.add_parser("scenes", help="list the packaged scenes, one line each")
    p.set_defaults(func=cmd_scenes)

    p = sub.add_parser(
        "keys",
        help="list every --set key of a scene with its type, unit, value and range",
        description="Every KEY a `--set KEY=VALUE` (run, sweep, tradeoff) accepts for this "
        "scene, with its type, unit, the scene's value and what the validation accepts.",
    )
    p.add_argument(
        "scene", nargs="?", default=None, help="packaged name or USD path (default: flexible_screw)"
    )
    p.add_argument("--json", action="store_true", help="print the keys as a JSON list")
    p.set_defaults(func=cmd_keys)

    p = sub.add_parser(
        "compile",
        help="compile a scene's kernels into Warp's cache ahead of the first run",
        description="Builds the scene's simulation and takes one step, so that every kernel "
        "variant it needs is compiled and cached (Warp's kernel cache, ~/.cache/warp); "
        "runs of the same scene and settings then start without compiling.",
    )
    p.add_argument(
        "scene", nargs="?", default=None, help="packaged name or USD path (default: flexible_screw)"
    )
    p.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N (default cpu)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scene value first (settings choose kernel variants), repeatable",
    )
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="compile the deterministic GPU variants (run --deterministic)",
    )
    p.set_defaults(func=cmd_compile)
