"""The cost of ``settings.precision = "float64"``: float32 and float64 timed in alternation.

    python -m benchmarks.precision --scene bed --n 10000 --warmup 4000 --block 500 --rounds 12
    python -m benchmarks.precision --scene screw --warmup 200 --block 60 --rounds 12

Both simulations (the settling bed of ``benchmarks/peers/bed.py`` or the packaged default screw)
are built and warmed up in one process, then timed in blocks of ``--block`` steps, float32 and
float64 alternating (the order swaps every round), so a change of the shared machine's load
hits both alike. Reported per precision: the median wall and process-CPU time per step (the CPU
time of this process is less sensitive to other processes on the same cores; run with
``WARPSCREW_THREADS=1`` so that it is one core's time) and the median of the per-round ratios
float64 / float32. Physics check before a cost is reported: the bed's mean sphere height
(within 1 %, the criterion of ``benchmarks/settling_bed.py``) or the screw's drive torque at the
end (within 2 %, ``benchmarks/run.py``) must agree between the two precisions. Writes one record
per precision with ``benchmarks/common.py`` (``--no-write``: print only).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from benchmarks.common import write_result

BENCH = "precision"
PRECISIONS = ("float32", "float64")


def build(scene_name: str, n: int):
    """(scene, the quantity compared between precisions, its tolerance)."""
    import warpscrew as ws

    if scene_name == "bed":
        from benchmarks.peers import bed as bedmod
        from benchmarks.settling_bed import DEFAULT_TOLERANCE, build_scene

        def mean_z(sim) -> float:
            return float(bedmod.bed_stats(np.asarray(sim.positions()))["mean_z_m"])

        return build_scene(bedmod.make_bed(n)), mean_z, DEFAULT_TOLERANCE
    scene = ws.load_scene("flexible_screw").with_overrides({"output.every_steps": 10})

    def torque(sim) -> float:
        return float(sim.results["drive_torque"][-1])

    return scene, torque, 0.02


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", choices=("bed", "screw"), default="bed")
    ap.add_argument("--n", type=int, default=10000, help="bed size")
    ap.add_argument("--warmup", type=int, default=4000)
    ap.add_argument("--block", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    import warpscrew as ws

    scene, quantity, tolerance = build(args.scene, args.n)
    sims = {}
    for p in PRECISIONS:
        sims[p] = ws.Simulation(scene.with_overrides({"settings.precision": p}), args.device)
        sims[p].step(args.warmup)
        sims[p].synchronize()
    wall: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    cpu: dict[str, list[float]] = {p: [] for p in PRECISIONS}
    for r in range(args.rounds):
        for p in PRECISIONS if r % 2 == 0 else PRECISIONS[::-1]:
            t, c = time.perf_counter(), time.process_time()
            sims[p].step(args.block)
            sims[p].synchronize()
            wall[p].append(1e3 * (time.perf_counter() - t) / args.block)
            cpu[p].append(1e3 * (time.process_time() - c) / args.block)
    values = {p: quantity(s) for p, s in sims.items()}
    agree = abs(values["float64"] / values["float32"] - 1.0) <= tolerance
    print(
        f"{args.scene}: {sims['float32'].model.particle_count} particles, dt "
        f"{sims['float32'].dt:.4g} s, {args.rounds} rounds of {args.block} steps after "
        f"{args.warmup}, threads {sims['float32'].threads}"
    )
    for p in PRECISIONS:
        print(
            f"  {p}: wall {np.median(wall[p]):.2f} ms/step (min {min(wall[p]):.2f}), CPU "
            f"{np.median(cpu[p]):.2f} ms/step (min {min(cpu[p]):.2f}); check "
            f"{values[p]:.6g}"
        )
    ratio_wall = float(np.median(np.array(wall["float64"]) / np.array(wall["float32"])))
    ratio_cpu = float(np.median(np.array(cpu["float64"]) / np.array(cpu["float32"])))
    if not agree:
        print(
            f"  FAILED: the precisions differ by more than {tolerance:.0%} in the check "
            f"quantity; no cost reported"
        )
        return 1
    print(f"  float64 / float32 (median of rounds): wall {ratio_wall:.3f}, CPU {ratio_cpu:.3f}")
    if not args.no_write:
        for p, s in sims.items():
            n = s.model.particle_count
            write_result(
                BENCH,
                {
                    "code": "warpscrew",
                    "code_version": ws.__version__,
                    "device": args.device,
                    "variant": p,
                    "scene": args.scene,
                    "n_spheres": n,
                    "dt_s": float(s.dt),
                    "steps": args.block * args.rounds,
                    "threads": s.threads,
                    "loop_time_s": 1e-3 * sum(wall[p]) * args.block,
                    "sphere_steps_per_s": n / (1e-3 * float(np.median(wall[p]))),
                    "wall_ms_per_step": wall[p],
                    "cpu_ms_per_step": cpu[p],
                    "ratio_wall_f64_f32": ratio_wall,
                    "ratio_cpu_f64_f32": ratio_cpu,
                    "check_value": values[p],
                },
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
