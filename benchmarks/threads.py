"""CPU threads (warpscrew/parallel.py): one thread against several, timed in alternation.

    python -m benchmarks.threads --scene bed --n 10000 --warmup 4000 --block 300 --rounds 6
    python -m benchmarks.threads --scene bed --n 30000 --pair-min-chunk 4096
    python -m benchmarks.threads --scene screw --warmup 3000 --block 100 --rounds 6
    python -m benchmarks.threads --scene screw --checkpoint screw.ckpt --warmup 50 --block 200

Two simulations of the same scene (the settling bed of ``benchmarks/peers/bed.py`` or the
packaged default screw) are built in one process with 1 and ``--threads`` threads, warmed up,
then timed in blocks of ``--block`` steps, alternating (the order swaps every round) so that a
change of the machine's load hits both alike. Reported per thread count: the median wall time
per step, the process CPU / wall ratio (about the thread count when the cores were free) and
the median of the per-round speed-ups. Physics check before a speed is reported: the bed's
mean sphere height (1 %) or the screw's mean drive torque over the timed blocks (2 %) must agree
between the two (the thread count changes only the order of float32 sums). Another process
on the same cores makes the speed-up meaningless: the CPU/wall column shows it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from benchmarks.common import write_result

BENCH = "threads"


def build(scene_name: str, n: int, threads: int, checkpoint: str | None = None):
    import warpscrew as ws

    if checkpoint:  # a saved steady state (e.g. warpscrew run --duration 1 --checkpoint F)
        return ws.Simulation.resume(checkpoint, device="cpu", threads=threads)
    if scene_name == "bed":
        from benchmarks.peers import bed as bedmod
        from benchmarks.settling_bed import build_scene

        return ws.Simulation(build_scene(bedmod.make_bed(n)), device="cpu", threads=threads)
    scene = ws.load_scene("flexible_screw").with_overrides({"output.every_steps": 50})
    if n:
        scene = scene.with_overrides({"fills.0.count": n})
    return ws.Simulation(scene, device="cpu", threads=threads)


def observable(scene_name: str, sim) -> float:
    """Bed: mean sphere height [m]; screw: mean drive torque of the recorded frames [N m]."""
    if scene_name == "bed":
        return float(sim.positions()[:, 2].mean())
    return float(np.mean(sim.results["drive_torque"][-20:]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", choices=("bed", "screw"), default="bed")
    ap.add_argument("--n", type=int, default=10000, help="spheres (screw: 0 = the scene's)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=4000)
    ap.add_argument("--block", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--checkpoint", default=None, help="resume both runs from this file")
    ap.add_argument(
        "--min-chunk", type=int, default=0, help="launcher.min_chunk (0: the engine's MIN_CHUNK)"
    )
    ap.add_argument(
        "--pair-min-chunk",
        type=int,
        default=0,
        help="Simulation.pair_split_floor of the several-thread run (0: the engine's "
        "PAIR_MIN_CHUNK): where splitting the sphere-pair pass starts to pay",
    )
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    counts = (1, a.threads)
    sims = {t: build(a.scene, a.n, t, a.checkpoint) for t in counts}
    if a.min_chunk:
        for sim in sims.values():
            sim.launcher.min_chunk = a.min_chunk
    if a.pair_min_chunk:
        sims[a.threads].pair_split_floor = a.pair_min_chunk
    for sim in sims.values():
        sim.step(a.warmup)
    wall = {t: [] for t in counts}
    share = {t: [] for t in counts}
    for r in range(a.rounds):
        for t in counts if r % 2 == 0 else counts[::-1]:
            c0, t0 = time.process_time(), time.perf_counter()
            sims[t].step(a.block)
            w = time.perf_counter() - t0
            wall[t].append(w / a.block)
            share[t].append((time.process_time() - c0) / w)
    values = {t: observable(a.scene, sims[t]) for t in counts}
    tol = 0.01 if a.scene == "bed" else 0.02
    ok = abs(values[a.threads] - values[1]) <= tol * abs(values[1])
    gains = [w1 / wt for w1, wt in zip(wall[1], wall[a.threads], strict=True)]
    print(f"{'threads':>7s} {'ms/step':>9s} {'cpu/wall':>8s} {'observable':>12s}")
    for t in counts:
        print(
            f"{t:7d} {1e3 * statistics.median(wall[t]):9.3f} "
            f"{statistics.median(share[t]):8.2f} {values[t]:12.6g}"
        )
    speedup = statistics.median(gains)
    print(
        f"physics check ({'bed height' if a.scene == 'bed' else 'torque'} within "
        f"{tol:.0%}): {'pass' if ok else 'FAIL'}; median speed-up {speedup:.3f}"
    )
    if not ok:
        return 1
    if not a.no_write:
        for t in counts:
            write_result(
                BENCH,
                {
                    "code": "warpscrew",
                    "device": "cpu",
                    "scene": a.scene,
                    "n_spheres": sims[t].model.particle_count,
                    "steps": a.block * a.rounds,
                    "threads": t,
                    "dt_s": sims[t].dt,
                    "warmup_steps": a.warmup,
                    "block_steps": a.block,
                    "rounds": a.rounds,
                    "min_chunk": sims[t].launcher.min_chunk,
                    "pair_split_floor": sims[t].pair_split_floor,
                    "ms_per_step_median": 1e3 * statistics.median(wall[t]),
                    "cpu_share_median": statistics.median(share[t]),
                    "observable": values[t],
                    "speedup_median": speedup if t != 1 else 1.0,
                    "sphere_steps_per_s": sims[t].model.particle_count / statistics.median(wall[t]),
                },
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
