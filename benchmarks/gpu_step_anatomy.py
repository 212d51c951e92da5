"""Where the default screw's GPU step goes *as run*: how many steps replay a graph and how many
run their launches one by one (rebuilds, checks), what each kind costs, and how much of a step
the host spends in Python (the GPU can only be as fast as the host feeds it).

1. ``as_run``: ``--steps`` steps after ``--warmup``, ms per step, and the steps that ran
   uncaptured (``Simulation._step_launches`` called outside a capture) and the list rebuilds.
2. ``synchronous``: ``--sync-steps`` steps, each followed by ``synchronize()`` and timed on the
   host: the median of the steps that replayed a graph and of those that rebuilt, so a rebuild
   step's extra cost is measured, not inferred.
3. ``host``: over the ``as_run`` steps, the host time outside ``wp.synchronize_event`` (where
   the lagged checks wait for the device): the Python cost of a step.

``--variant key=value`` overrides the scene (repeatable); ``--fast-fibres`` compiles the fibre
kernel's module with fast_math (the gpu_suite experiment); ``--whole-rebuild-steps`` runs
rebuild steps whole and uncaptured. Prints a table; ``--out`` gets JSON.

    python -m benchmarks.gpu_step_anatomy --device cuda:0 --out anatomy.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--sync-steps", type=int, default=400)
    p.add_argument("--variant", action="append", default=[], help="key=value scene override")
    p.add_argument("--fast-fibres", action="store_true")
    p.add_argument(
        "--whole-rebuild-steps",
        action="store_true",
        help="run rebuild steps whole and uncaptured, not as head and "
        "tail graphs around the rebuild (Simulation._rebuild_step_graphed)",
    )
    p.add_argument(
        "--attr",
        action="append",
        default=[],
        help="NAME=0|1: set a Simulation attribute after construction, dotted through "
        "its members (e.g. lagged_list_reads=0, fibres.split_candidate_build=1)",
    )
    p.add_argument("--out", default="gpu_step_anatomy.json")
    a = p.parse_args()
    import warp as wp

    import warpscrew as ws

    overrides: dict = {"output.every_steps": 100}
    for item in a.variant:
        key, value = item.split("=", 1)
        overrides[key] = json.loads(value) if value[:1] in "0123456789-[{tf" else value
    sim = ws.Simulation(ws.load_scene("flexible_screw").with_overrides(overrides), device=a.device)
    if a.fast_fibres:
        sim.fibres.system._block_kernel.module.options["fast_math"] = True
    if a.whole_rebuild_steps:
        sim._rebuild_step_graphed = lambda: False
    for item in a.attr:
        name, value = item.split("=", 1)
        *path, last = name.split(".")
        owner = sim
        for part in path:
            owner = getattr(owner, part)
        if not hasattr(owner, last):
            raise SystemExit(f"--attr {item}: {type(owner).__name__} has no attribute {last!r}")
        setattr(owner, last, bool(int(value)))
    device = wp.get_device(a.device)
    counts = {"uncaptured": 0}
    launches = sim._step_launches

    def counted() -> None:
        if not device.is_capturing:
            counts["uncaptured"] += 1
        launches()

    sim._step_launches = counted
    waited = [0.0]
    sync_event = wp.synchronize_event

    def timed_sync(event) -> None:
        t = time.perf_counter()
        sync_event(event)
        waited[0] += time.perf_counter() - t

    wp.synchronize_event = timed_sync
    sim.step(a.warmup)
    sim.synchronize()
    rows: dict = {"device_name": str(device.name), "overrides": overrides}
    r0, u0, w0 = sim.rebuild_count, counts["uncaptured"], waited[0]
    t0 = time.perf_counter()
    sim.step(a.steps)
    sim.synchronize()
    wall = time.perf_counter() - t0
    rows["as_run_ms_per_step"] = 1e3 * wall / a.steps
    rows["as_run_rebuilds"] = sim.rebuild_count - r0
    rows["as_run_uncaptured_steps"] = counts["uncaptured"] - u0
    rows["host_busy_ms_per_step"] = 1e3 * (wall - (waited[0] - w0)) / a.steps
    rows["dt_s"] = sim.dt
    rows["s_per_simulated_s"] = rows["as_run_ms_per_step"] * 1e-3 / sim.dt
    plain, rebuild, other = [], [], []
    for _ in range(a.sync_steps):
        r, u = sim.rebuild_count, counts["uncaptured"]
        t = time.perf_counter()
        sim.step(1)
        sim.synchronize()
        ms = 1e3 * (time.perf_counter() - t)
        if sim.rebuild_count > r:
            rebuild.append(ms)
        elif counts["uncaptured"] == u:
            plain.append(ms)
        else:
            other.append(ms)
    for name, xs in (("plain", plain), ("rebuild", rebuild), ("other_uncaptured", other)):
        rows[f"sync_{name}_steps"] = len(xs)
        rows[f"sync_{name}_median_ms"] = statistics.median(xs) if xs else None
    rows["mean_torque_N_m"] = float(sim.fibres.mean_root_torque())
    print(f"{'quantity':<32} {'value':>12}")
    for key, value in rows.items():
        if isinstance(value, float):
            print(f"{key:<32} {value:12.4f}")
        elif isinstance(value, int):
            print(f"{key:<32} {value:12d}")
    rows["fast_fibres"] = a.fast_fibres
    rows["whole_rebuild_steps"] = a.whole_rebuild_steps
    rows["attrs"] = a.attr
    print(
        f"device {rows['device_name']}; overrides {overrides}; fast_fibres {a.fast_fibres}; "
        f"whole_rebuild_steps {a.whole_rebuild_steps}; attrs {a.attr}"
    )
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
