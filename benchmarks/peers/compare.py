"""Time LIGGGHTS (1 MPI process) and warpscrew alternately on the settling bed; print the ratio.

    python -m benchmarks.peers.compare --n 10000 --rounds 3 --device cpu

Alternating (L, W, L, W, ...) on the same machine cancels slow drifts of the host (thermal,
neighbours) that two runs at different times would fold into the ratio. Each round runs both
codes from the same initial bed with the same warm-up and timed step counts; warpscrew's mean
bed height is checked against the LIGGGHTS run of the same round (see
``benchmarks/settling_bed.py`` for the tolerance) before its speed counts. Reports the
per-round rates and the median ratio ``warpscrew / LIGGGHTS`` of sphere-steps/s. Both results
records are written per round.
"""

from __future__ import annotations

import argparse
import statistics
import sys

from benchmarks.common import RESULTS_DIR, write_result
from benchmarks.peers import bed as bedmod
from benchmarks.peers.run_liggghts import BENCH, run_one
from benchmarks.settling_bed import DEFAULT_TOLERANCE, check_physics, run_warpscrew


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--warmup", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--device", default="cpu", help="warpscrew device (cpu, cuda:0)")
    ap.add_argument("--procs", type=int, default=1, help="LIGGGHTS MPI processes")
    ap.add_argument("--threads", type=int, default=1, help="warpscrew CPU threads")
    ap.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    jitter = bedmod.JITTER
    ratios, failed = [], False
    print(
        f"{'round':>5s} {'LIGGGHTS s/s':>13s} {'warpscrew s/s':>14s} {'ratio W/L':>9s} "
        f"{'z L mm':>8s} {'z W mm':>8s} physics"
    )
    for k in range(args.rounds):
        lig = run_one(args.n, args.procs, args.warmup, args.steps, jitter, RESULTS_DIR / "work")
        wsr = run_warpscrew(args.n, args.warmup, args.steps, args.device, jitter, args.threads)
        ok, lines = check_physics(wsr, [lig], args.tolerance)
        wsr["physics_check"] = "pass" if ok else "fail"
        wsr["physics_tolerance"] = args.tolerance
        if not args.no_write:
            lig["round"] = wsr["round"] = k
            write_result(BENCH, lig)
            write_result(BENCH, wsr)
        ratio = wsr["sphere_steps_per_s"] / lig["sphere_steps_per_s"]
        if ok:
            ratios.append(ratio)
        else:
            failed = True
            print("\n".join(lines), file=sys.stderr)
        print(
            f"{k:5d} {lig['sphere_steps_per_s']:13.4e} {wsr['sphere_steps_per_s']:14.4e} "
            f"{ratio:9.3f} {lig['mean_z_m'] * 1e3:8.4f} {wsr['mean_z_m'] * 1e3:8.4f} "
            f"{'pass' if ok else 'FAIL'}",
            flush=True,
        )
    if ratios:
        print(
            f"median ratio warpscrew({args.device}, {args.threads} thread(s)) / "
            f"LIGGGHTS({args.procs} proc) over "
            f"{len(ratios)} passing rounds: {statistics.median(ratios):.3f}"
        )
    else:
        print("no round passed the physics check: no ratio reported", file=sys.stderr)
    return 1 if failed or not ratios else 0


if __name__ == "__main__":
    sys.exit(main())
