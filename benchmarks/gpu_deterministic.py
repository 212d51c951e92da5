"""Simulation(deterministic=True) on the GPU: repeatability and cost, in one call.

    python -m benchmarks.gpu_deterministic --device cuda:0 --out det.json

1. Repeatability: two identical runs of a scene stepped side by side in blocks of ``--block``
   steps, compared after every block (positions, velocities, angular velocities, fibre nodes,
   the drive-torque series): the first step at which they differ and the largest differences
   at the end, for the default mode and for ``deterministic=True``. Scenes: the default screw
   (``--repeat-duration`` simulated seconds), the same screw with quasi-static fibres
   (``--qs-steps``, 1000 particles) and the dense bed (``--bed-n`` spheres, no fibres: already
   repeatable, the control).
2. Cost: one simulation per mode, timed in alternating blocks (A B A B ..., ``--rounds``
   each of ``--time-steps`` steps after ``--warmup``), so both see the same device state and
   clocks; the median ms per step of each and their ratio. Default screw and dense bed.

Prints a table last; ``--out`` gets the details as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def _screw_scene(extra: dict | None = None):
    import warpscrew as ws

    over = {"output.every_steps": 100}
    over.update(extra or {})
    return ws.load_scene("flexible_screw").with_overrides(over)


def _bed_scene(n: int):
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    return sb.build_scene(bedmod.make_bed(n)).with_overrides({"output.every_steps": 100})


def _arrays(sim) -> dict[str, np.ndarray]:
    out = {
        "positions": sim.positions(),
        "velocities": sim.velocities(),
        "angular_velocities": sim.angular_velocities(),
    }
    if sim.fibres is not None:
        out["fibre_nodes"] = sim.fibre_nodes()
    if "drive_torque" in sim.results.series:
        out["torque_series"] = np.asarray(sim.results["drive_torque"])
    return out


def _simulation(scene, device: str, deterministic: bool, attrs: dict):
    import warpscrew as ws

    sim = ws.Simulation(scene, device=device, deterministic=deterministic)
    for path, value in attrs.items():  # e.g. overlap_streams=0, fibres.contact_prefetch=0
        *owners, attr = path.split(".")
        obj = sim
        for o in owners:
            obj = getattr(obj, o)
        setattr(obj, attr, type(getattr(obj, attr))(float(value)))
    return sim


def repeatability(
    name: str, scene, device: str, steps: int, block: int, deterministic: bool, attrs=None
):
    """Two runs side by side; the first differing step (positions or fibre nodes, compared
    every ``block`` steps) and the final max |a - b| per array. A run that stops (a guard)
    ends the comparison there; the row says where."""
    a = _simulation(scene, device, deterministic, attrs or {})
    b = _simulation(scene, device, deterministic, attrs or {})
    first_diff = None
    stopped = None
    done = 0
    while done < steps:
        k = min(block, steps - done)
        try:
            a.step(k)
            b.step(k)
        except Exception as err:  # noqa: BLE001  (a guard: report how far the two agreed)
            stopped = f"step {done + k} block: {type(err).__name__}: {str(err)[:160]}"
            break
        done += k
        if first_diff is None:
            same = np.array_equal(a.positions(), b.positions())
            if same and a.fibres is not None:
                same = np.array_equal(a.fibre_nodes(), b.fibre_nodes())
            if not same:
                first_diff = done
    fa, fb = _arrays(a), _arrays(b)
    diffs = {}
    for key in fa:
        if fa[key].shape != fb[key].shape:
            diffs[key] = float("inf")
        else:
            diffs[key] = float(np.max(np.abs(fa[key] - fb[key]))) if fa[key].size else 0.0
    bitwise = all(np.array_equal(fa[k], fb[k]) for k in fa)
    row = {
        "scene": name,
        "deterministic": deterministic,
        "steps": steps,
        "simulated_s": steps * a.dt,
        "attrs": attrs or {},
        "particles": a.model.particle_count,
        "bitwise": bitwise,
        "first_differing_step": first_diff,  # compared every `block` steps
        "compared_steps": done,
        "stopped": stopped,
        "max_abs_diff": diffs,
    }
    print(json.dumps(row), flush=True)
    return row


def cost(name: str, scene, device: str, warmup: int, steps: int, rounds: int):
    """Alternating timed blocks of the default and the deterministic simulation."""
    import warp as wp

    import warpscrew as ws

    sims = {m: ws.Simulation(scene, device=device, deterministic=m) for m in (False, True)}
    for sim in sims.values():
        sim.step(warmup)
        sim.synchronize()
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(rounds):
        for mode, sim in sims.items():
            sim.synchronize()
            t0 = time.perf_counter()
            sim.step(steps)
            sim.synchronize()
            times[mode].append((time.perf_counter() - t0) / steps * 1e3)
    wp.synchronize()
    plain = statistics.median(times[False])
    ordered = statistics.median(times[True])
    row = {
        "scene": name,
        "particles": sims[False].model.particle_count,
        "dt": sims[False].dt,
        "warmup": warmup,
        "steps_per_block": steps,
        "rounds": rounds,
        "ms_per_step_default": times[False],
        "ms_per_step_deterministic": times[True],
        "median_default_ms": plain,
        "median_deterministic_ms": ordered,
        "ratio": ordered / plain,
    }
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--repeat-duration", type=float, default=0.05, help="screw, simulated s")
    p.add_argument("--block", type=int, default=100, help="steps between comparisons")
    p.add_argument("--qs-steps", type=int, default=600, help="quasi-static screw steps (0: skip)")
    p.add_argument("--bed-n", type=int, default=100000, help="dense bed spheres (0: skip)")
    p.add_argument("--bed-repeat-steps", type=int, default=2000)
    p.add_argument("--warmup", type=int, default=2000)
    p.add_argument("--time-steps", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--repeat-steps", type=int, default=0, help="screw steps (0: the duration)")
    p.add_argument("--no-screw", action="store_true", help="the bed alone")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="screw scene override"
    )
    p.add_argument(
        "--attr",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="Simulation attribute for the screw's repeat runs (to bisect), e.g. overlap_streams=0",
    )
    p.add_argument("--out", default=None)
    a = p.parse_args()

    import warp as wp

    import warpscrew as ws  # noqa: F401  (initialises Warp quietly)

    wp.init()
    device_name = wp.get_device(a.device).name
    result: dict = {"device": a.device, "device_name": device_name, "warp": wp.__version__}
    rows, costs = [], []

    def attempt(out: list, name: str, det, fn, *args) -> None:
        """One case; an error is reported in its row and the others still run."""
        try:
            out.append(fn(name, *args))
        except Exception as err:  # noqa: BLE001  (report, go on to the rest)
            import traceback

            traceback.print_exc()
            out.append({"scene": name, "deterministic": det, "error": repr(err)})

    overrides = dict(x.split("=", 1) for x in a.set)
    attrs = dict(x.split("=", 1) for x in a.attr)
    screw = None if a.no_screw else _screw_scene(overrides)
    if screw is not None:
        screw_steps = a.repeat_steps
        if not screw_steps:
            screw_steps = int(round(a.repeat_duration / ws.Simulation(screw, device=a.device).dt))
        for det in (False, True):
            attempt(
                rows, "screw", det, repeatability, screw, a.device, screw_steps, a.block, det, attrs
            )
        attempt(costs, "screw", None, cost, screw, a.device, a.warmup, a.time_steps, a.rounds)
    if a.qs_steps and screw is not None:
        qs = _screw_scene({"fills.0.count": 1000, "settings.fibre_treatment": "quasi_static"})
        for det in (False, True):
            attempt(rows, "screw_qs", det, repeatability, qs, a.device, a.qs_steps, a.block, det)
    bed = _bed_scene(a.bed_n) if a.bed_n else None
    if bed is not None:
        for det in (False, True):
            attempt(rows, "bed", det, repeatability, bed, a.device, a.bed_repeat_steps, 500, det)
    if bed is not None:
        attempt(costs, "bed", None, cost, bed, a.device, a.warmup, a.time_steps, a.rounds)
    result["repeatability"] = rows
    result["cost"] = costs
    if a.out:
        with open(a.out, "w") as f:
            json.dump(result, f, indent=2, default=float)

    print(f"\n{device_name} ({a.device}), Warp {wp.__version__}")
    print(f"{'scene':10} {'mode':13} {'steps':>6} {'bitwise':>7} {'1st diff':>8}  max |dx| [m]  "
          f"max |dv| [m/s]  max |d node| [m]  max |dT| [N m]")  # fmt: skip
    for r in rows:
        if "error" in r:
            print(f"{r['scene']:10} {str(r['deterministic']):13} error: {r['error'][:80]}")
            continue
        d = r["max_abs_diff"]
        mode = "deterministic" if r["deterministic"] else "default"
        print(
            f"{r['scene']:10} {mode:13} {r['compared_steps']:6d} {str(r['bitwise']):>7} "
            f"{str(r['first_differing_step']):>8}  {d['positions']:.3e}     "
            f"{d['velocities']:.3e}       {d.get('fibre_nodes', 0.0):.3e}         "
            f"{d.get('torque_series', 0.0):.3e}"
            + (f"  stopped: {r['stopped']}" if r["stopped"] else "")
        )
    print(f"\n{'scene':10} {'particles':>9} {'default ms/step':>16} {'determ. ms/step':>16} "
          f"{'ratio':>6}   (medians of {a.rounds} alternating blocks "
          f"of {a.time_steps} steps)")  # fmt: skip
    for c in costs:
        if "error" in c:
            print(f"{c['scene']:10} error: {c['error'][:100]}")
            continue
        print(
            f"{c['scene']:10} {c['particles']:9d} {c['median_default_ms']:16.4f} "
            f"{c['median_deterministic_ms']:16.4f} {c['ratio']:6.3f}"
        )


if __name__ == "__main__":
    main()
