"""Command line: ``warpscrew run | model | tradeoff | sweep | bench`` (``warpscrew --help``).

User errors (a bad scene, an unstable dt, a bad override) print one line and exit with status 2;
``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any

from .errors import WarpscrewError

DEFAULT_SCENE = "flexible_screw"


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["screw.rpm=600", ...]`` -> ``{"screw.rpm": "600"}`` (values parsed by the scene)."""
    out: dict[str, str] = {}
    for item in items or []:
        if "=" not in item:
            from .errors import SceneError

            raise SceneError("--set", item, item, "KEY=VALUE, e.g. screw.rpm=600")
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def _summary_value(value: Any) -> str:
    """A summary value as text, the same as its JSON (floats by repr: every digit)."""
    if value is None:
        return "null"
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (bool, int)):
        return json.dumps(value)
    return json.dumps(value, default=float)


def _format_summary(summary: dict[str, Any]) -> str:
    """The run summary as text: one line per key of the ``--json`` summary, with the same
    value and its unit (warpscrew.probes.SUMMARY_UNITS), then the notes, warnings and the
    comparison with the models (the ``comparison`` key) as a table."""
    from .energy import UNITS as ENERGY_UNITS
    from .probes import SUMMARY_UNITS

    lines = []
    for key, value in summary.items():
        if key in ("notes", "warnings", "comparison", "units"):
            continue  # units: each line carries its own
        unit = SUMMARY_UNITS.get(key, ENERGY_UNITS.get(key, ""))
        text = _summary_value(value)
        # a number carries its unit; null has none
        lines.append(f"{key:24s} {text} {unit if value is not None else ''}".rstrip())
    for key, label in (("notes", "note"), ("warnings", "warning")):
        items = summary.get(key, [])
        if key == "notes" and not items:
            lines.append(f"{'notes':24s} []")
        for item in items:
            lines.append(f"{label:24s} {item}")
    if summary.get("comparison") is not None:
        from .analytic import format_comparison

        lines += ["", format_comparison(summary["comparison"])]
    return "\n".join(lines)


def _add_comparison(summary: dict[str, Any], scene: Any) -> None:
    """Put the DEM beside the analytic model and ISO 7119 (``comparison``) when the run has
    the means it needs; otherwise a note says why not."""
    if scene.screw is None:
        return
    if summary.get("mean_torque") is None or summary.get("mean_power") is None:
        summary.setdefault("notes", []).append(
            "no comparison with the models: no mean torque and power (too few frames)"
        )
        return
    try:
        from .analytic import compare

        summary["comparison"] = compare(summary, scene)
    except (ImportError, AttributeError, WarpscrewError) as err:
        summary.setdefault("notes", []).append(f"no comparison with the models: {err}")


def _add_start_up_note(summary: dict[str, Any], scene: Any) -> None:
    """A note when the averaging window starts within the screw's first revolution at full
    speed (t < start_time + ramp_time + 60/|rpm|): the fill and the fibres are still
    settling into conveying, and the means are of a start-up, not of steady conveying."""
    d = scene.screw
    start = summary.get("averaged_from")
    if d is None or start is None or d.rpm == 0.0:
        return
    steady = d.start_time + d.ramp_time + 60.0 / abs(d.rpm)
    if start < steady:
        end = summary["averaged_to"]
        window = f"at t = {start:.4g} s" if end == start else f"over t = {start:.4g}-{end:.4g} s"
        summary.setdefault("notes", []).append(
            f"start-up: the means are {window}, within the first revolution at full speed "
            f"(until t = {steady:.4g} s at {d.rpm:g} rpm): the flow is still developing, so "
            f"the means and the comparison below are of a start-up; run several revolutions "
            f"for steady conveying"
        )


def _add_provenance(
    summary: dict[str, Any], scene: Any, overrides: dict[str, Any], *, resumed: str | None
) -> None:
    """What the numbers are of: the --set overrides, the scene's content hash, the versions
    (warpscrew, Warp, numpy, Python), a resumed run's checkpoint, and the unit of every key
    (``units``; SI, "" for names, counts and ratios)."""
    import importlib.metadata as md
    import platform

    import numpy as np

    from . import __version__
    from .energy import UNITS as ENERGY_UNITS
    from .probes import SUMMARY_UNITS

    summary["overrides"] = {k: str(v) for k, v in overrides.items()}
    summary["scene_hash"] = scene.content_hash()
    if resumed:
        summary["resumed_from"] = resumed
    try:
        warp_version = md.version("warp-lang")
    except md.PackageNotFoundError:  # pragma: no cover - a dependency
        warp_version = None
    summary["versions"] = {
        "warpscrew": __version__,
        "warp": warp_version,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    units = {}
    for key in summary:
        unit = SUMMARY_UNITS.get(key, ENERGY_UNITS.get(key, ""))
        if unit:
            units[key] = unit
    summary["units"] = units


def _number(option: str, text: str | None, *, integer: bool = False, positive: bool = True) -> Any:
    """A command-line number: finite, > 0 (or >= 1 for integers); else a SceneError naming the
    option and the text (argparse's own type errors print usage over two lines)."""
    from .errors import SceneError

    if text is None:
        return None
    want = "a whole number >= 1" if integer else "a finite number > 0"
    try:
        value = int(text) if integer else float(text)
    except (TypeError, ValueError):
        raise SceneError(
            option, None, text, message=f"{option} = {text!r}; expected {want}"
        ) from None
    if integer:
        if value < 1:
            raise SceneError(option, None, text, message=f"{option} = {text!r}; expected {want}")
        return value
    if not math.isfinite(value) or (positive and value <= 0):
        raise SceneError(option, None, text, message=f"{option} = {text!r}; expected {want}")
    return value


def check_run_arguments(args: argparse.Namespace) -> None:
    """Every number and output path of ``warpscrew run``, before any work: numbers finite and
    > 0, output files writable and not folders, their folders existing (warpscrew/paths.py).
    Converts the numbers in place."""
    from . import budget
    from .paths import check_output_dir, check_output_file

    args.duration = _number("--duration", args.duration)
    args.checkpoint_every = _number("--checkpoint-every", args.checkpoint_every)
    args.threads = _number("--threads", args.threads, integer=True)
    if args.max_memory is not None:
        budget.MAX_MEMORY = budget.parse_bytes("--max-memory", args.max_memory)
    if args.allow_long:
        budget.ALLOW_LONG = True
    if args.output_dir is not None:
        check_output_dir("--output-dir", args.output_dir)
    if args.record is not None:
        check_output_file("--record", args.record, (".rrd",))
    if args.usd is not None:
        check_output_file("--usd", args.usd, (".usd", ".usdc", ".usda"))
    if args.checkpoint is not None:
        check_output_file("--checkpoint", args.checkpoint)
    if args.resume is not None and args.checkpoint is None and args.checkpoint_every is not None:
        check_output_file("--resume", args.resume)


def default_checkpoint(args: argparse.Namespace, scene_name: str) -> str:
    """``--checkpoint``, else the ``--resume`` path, else ``<safe stem>.ckpt`` in
    ``--output-dir`` or the working folder: never a place the scene chose."""
    from .paths import derived_path

    return args.checkpoint or args.resume or derived_path(scene_name, ".ckpt", args.output_dir)


def _start_warp(device: str) -> None:
    """Warp initialised without its start-up chatter, kernel compiles announced
    (warpscrew/cli_console.py)."""
    from .cli_console import announce_compiles, init_warp

    init_warp(device)
    announce_compiles()


def cmd_run(args: argparse.Namespace) -> int:
    check_run_arguments(args)
    if getattr(args, "strict", False):
        from . import preflight

        preflight.STRICT = True
    import warpscrew as ws

    from .errors import SceneError

    overrides = parse_overrides(args.set)
    plan = None
    if args.resume:
        if overrides and not args.scene:
            raise SceneError(
                "--set",
                None,
                sorted(overrides),
                expected=None,
                message="--set cannot change a resumed run (the checkpoint holds "
                "its scene); pass SCENE too to check the checkpoint against it",
            )
        # with an explicit SCENE the checkpoint must be of that scene (content hash)
        given = None
        if args.scene:
            given = ws.load_scene(args.scene)
            if overrides:
                given = given.with_overrides(overrides)
            from .budget import check_memory

            check_memory(given, args.device)
        if args.check:
            print(f"check: {args.resume}: a resume is checked by loading it; nothing stepped")
        _start_warp(args.device)
        sim = ws.Simulation.resume(
            args.resume,
            device=args.device,
            scene=given,
            threads=args.threads,
            deterministic=args.deterministic,
        )
        scene = sim.scene
        duration = args.duration
        if duration is None:  # on to the interrupted run's end time (else the scene's)
            target = sim.run_target if sim.run_target is not None else scene.duration
            duration = target - sim.time
        if duration > 0:
            from . import budget

            est = budget.estimate(scene, duration=duration, dt=sim.dt)
            steps, wall = budget.plan_steps(
                sim.dt, duration, sim.device, est.particles, est.fibre_nodes
            )
            budget.check_steps(steps, wall, sim.dt, duration)
        if args.check:
            return 0
    else:
        scene = ws.load_scene(args.scene or DEFAULT_SCENE)
        if args.energy:  # the energy ledger (warpscrew/energy.py)
            overrides = {**overrides, "settings.energy_ledger": True}
        if overrides:
            scene = scene.with_overrides(overrides)
        # every check that needs no Warp, before Warp is initialised (warpscrew/preflight.py)
        from .preflight import plan_run

        plan = plan_run(scene, args.device, args.duration, checkpoint_every=args.checkpoint_every)
        if args.check:
            print(f"check          {scene.name}: valid; {plan.describe()[len('plan: ') :]}")
            for line in plan.warnings:
                print(f"warning        {line}")
            return 0
        _start_warp(args.device)
        sim = ws.Simulation(
            scene, device=args.device, threads=args.threads, deterministic=args.deterministic
        )
        duration = args.duration
        # before stepping: the step count and the estimated wall time (stderr under --json)
        out = sys.stderr if args.json else sys.stdout
        print(f"plan           {plan.describe()[len('plan: ') :]}", file=out, flush=True)
        for line in plan.warnings:
            print(f"warning        {line}", file=out, flush=True)
    checkpoint = default_checkpoint(args, scene.name)
    from .checkpoint import RunInterrupted  # imports Warp: only once the run is on

    try:
        if duration is None or round(duration / sim.dt) > 0:
            results = sim.run(
                duration=duration,
                record=args.record,
                # -q (warnings and errors only) drops the bar too, as run --quiet does
                progress=not (args.quiet or getattr(args, "log_quiet", False)),
                usd_trajectory=args.usd,
                checkpoint=checkpoint,
                checkpoint_every=args.checkpoint_every,
                # asked to checkpoint: the file holds the end state when the run ends
                final_checkpoint=args.checkpoint is not None or args.checkpoint_every is not None,
            )
        else:
            results = sim.results
    except RunInterrupted as stop:
        print(f"warpscrew: {stop}", file=sys.stderr)
        return stop.exit_status
    summary = results.summary()
    if getattr(sim, "energy", None) is not None:  # --energy: the ledger at the end [J]
        from .energy import ledger_report

        summary.update(ledger_report(results))
    if plan is not None and plan.warnings:
        summary["warnings"] = list(plan.warnings)
    from .preflight import design_note

    note = design_note(scene)  # the paper's own default design breaks Eq. 5: a note, not noise
    if note is not None:
        summary.setdefault("notes", []).append(note)
    recorded = (getattr(sim, "recording", None) or {}).get("path") if args.record else None
    if recorded and os.path.abspath(args.record) != recorded:  # a resumed recording's part
        # written as the user wrote --record: relative to the working folder, or absolute
        recorded = recorded if os.path.isabs(args.record) else os.path.relpath(recorded)
    elif recorded:
        recorded = args.record  # the path as given (the resumed part is printed alike)
    for key, path in (("recording", recorded or args.record), ("usd", args.usd)):
        if path:
            summary[key] = path
    _add_start_up_note(summary, scene)
    _add_comparison(summary, scene)
    _add_provenance(summary, scene, overrides, resumed=args.resume)
    if args.json:
        print(json.dumps(summary, indent=2, default=float))
    else:
        print(_format_summary(summary))
    return 0


class _VersionAction(argparse.Action):
    """``--version``: the versions are looked up only when asked for."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> None:
        from .cli_info import version_text

        print(version_text())
        parser.exit()


#: the subcommands defined in this module (their parsers need no other module's import)
_OWN_COMMANDS = ("run", "scenes", "keys", "compile")


def _command_of(argv: list[str]) -> str | None:
    """The subcommand in ``argv`` (the first word that is not an option or --log-level's
    value), or None."""
    skip = False
    for word in argv:
        if skip:
            skip = False
        elif word == "--log-level":
            skip = True
        elif not word.startswith("-"):
            return word
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The command-line parser. With ``argv`` of one of this module's own subcommands
    (``run``, ``scenes``, ``keys``, ``compile``), the other subcommands' parsers are left out:
    building them imports their modules (the analytic model, the sweep, the trade-off study),
    a tenth of a second of a short run's start-up."""
    parser = argparse.ArgumentParser(
        prog="warpscrew",
        description="DEM of screw conveyors with flexible fibre blades, on NVIDIA Warp.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of user errors")
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="more messages (log level DEBUG; design-rule notes on the console too)",
    )
    parser.add_argument(
        "-q",
        dest="log_quiet",
        action="store_true",
        help="fewer messages: warnings and errors only (log level WARNING), no progress bar",
    )
    parser.add_argument(
        "--log-level",
        default=None,
        type=str.lower,
        choices=("debug", "info", "warning", "error"),
        help="the level of the messages on stderr (default info; -v debug, -q warning)",
    )
    parser.add_argument(
        "--version",
        action=_VersionAction,
        help="print warpscrew's, Warp's and Python's versions and exit",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scene (the packaged default when SCENE is omitted)")
    run.add_argument(
        "scene",
        nargs="?",
        help=f"packaged name or .usda/.usd/.usdc path (default: {DEFAULT_SCENE})",
    )
    run.add_argument("--device", default="cpu", help="cpu | cuda | cuda:N (default cpu)")
    run.add_argument("--duration", default=None, help="simulated seconds (finite, > 0)")
    run.add_argument(
        "--threads",
        default=None,
        metavar="N",
        help="CPU threads (default: WARPSCREW_THREADS or every core)",
    )
    run.add_argument(
        "--deterministic",
        action="store_true",
        help="bitwise repeatable GPU runs (ordered atomics, Simulation(deterministic=True); "
        "the CPU is repeatable without it)",
    )
    run.add_argument("--record", default=None, help="stream a Rerun recording to this .rrd")
    run.add_argument("--usd", default=None, help="also export trajectories to this .usdc")
    run.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scene value, e.g. --set screw.rpm=600 (repeatable)",
    )
    run.add_argument("--json", action="store_true", help="print the summary as JSON")
    run.add_argument(
        "--energy",
        action="store_true",
        help="account for the run's energy (settings.energy_ledger): the energy_* series "
        "and, in the summary, the ledger at the end and its residual (docs/energy.md)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--checkpoint",
        default=None,
        metavar="PATH",
        help="checkpoint file written on SIGINT/SIGTERM, by --checkpoint-every and, when "
        "either option is given, at the run's end (default: the --resume PATH, else "
        "SCENE_NAME.ckpt)",
    )
    run.add_argument(
        "--checkpoint-every",
        default=None,
        metavar="S",
        help="also write a checkpoint every S seconds of simulated time",
    )
    run.add_argument(
        "--resume",
        default=None,
        metavar="PATH",
        help="continue the run saved in this checkpoint, on to that run's end time "
        "unless --duration; with SCENE, refuse a checkpoint of another scene; with --record, "
        "the same recording continues (its own file: PATH.part2.rrd when PATH is the "
        "earlier part)",
    )
    run.add_argument(
        "--strict",
        action="store_true",
        help="refuse designs that break the paper's design rules (fibre root "
        "stress above [sigma], Eq. 5) instead of warning; same as "
        "WARPSCREW_STRICT=1",
    )
    run.add_argument(
        "--check",
        action="store_true",
        help="validate the scene, budget its memory and time and print the plan; "
        "no Warp, nothing stepped or written",
    )
    run.add_argument(
        "--max-memory",
        default=None,
        metavar="SIZE",
        help="refuse a scene whose estimated memory exceeds SIZE (e.g. 8GiB, 500M); "
        "default: 80%% of the free memory (WARPSCREW_MAX_MEMORY)",
    )
    run.add_argument(
        "--allow-long",
        action="store_true",
        help="run even above 1e9 steps or an estimated day of wall time (WARPSCREW_ALLOW_LONG=1)",
    )
    run.add_argument(
        "--output-dir",
        default=None,
        metavar="DIR",
        help="an existing folder for the derived outputs (the default checkpoint "
        "SCENE_NAME.ckpt); default: the working folder",
    )
    run.set_defaults(func=cmd_run)

    from .cli_info import add_info_parsers

    add_info_parsers(sub)  # scenes, keys, compile
    if argv is not None and _command_of(argv) in _OWN_COMMANDS:
        return parser
    try:
        from .analytic.cli import add_model_parser
    except ImportError:  # pragma: no cover - the analytic package ships with warpscrew
        add_model_parser = None
    if add_model_parser is not None:
        add_model_parser(sub)
    from .tradeoff import add_tradeoff_parser

    add_tradeoff_parser(sub)  # noqa: E702, I001
    from .sweep import add_sweep_parser

    add_sweep_parser(sub)  # noqa: E702, I001
    return parser


def main(argv: list[str] | None = None) -> int:
    import warnings

    from .cli_console import configure_logging, level_from_args, warnings_to_log

    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    configure_logging(level_from_args(args))
    if not args.debug:
        # numpy's floating-point warnings on hostile values (an overflow in a norm of 1e300s):
        # the validators test finiteness themselves and say what is wrong in one line
        warnings.filterwarnings(
            "ignore",
            message=r"(overflow|invalid value|divide by zero|underflow) encountered",
            category=RuntimeWarning,
        )
    try:
        with warnings_to_log():
            return int(args.func(args) or 0)
    except WarpscrewError as err:
        if args.debug:
            raise
        print(f"warpscrew: error: {err}", file=sys.stderr)
        return 2
    except MemoryError:
        if args.debug:
            raise
        # the budgets (warpscrew/budget.py) should have refused this scene before allocating
        print(
            "warpscrew: error: out of memory: an allocation the budget did not foresee "
            "(--debug shows where; please report it with the scene)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print("warpscrew: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
