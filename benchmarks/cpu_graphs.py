"""CPU graph replay on a small scene: the reduced notebooks' periodic pitch (150 particles,
4 fibre segments), plain launches against steps and fibre inner steps replayed from Warp CPU
graphs (WARPSCREW_CPU_GRAPHS=1, per-node fibre kernel). Launch overhead dominates such
scenes, which is what graphs remove. Alternating repetitions; prints wall and process CPU
time per step (the minimum over repetitions) and writes benchmarks/results/cpu_graphs.*.

    python -m benchmarks.cpu_graphs --steps 1500 --repeat 3
"""

from __future__ import annotations

import argparse
import math
import os
import time


def run(kernel: str, graphs: bool, steps: int, particles: int) -> dict:
    import numpy as np

    import warpscrew as ws

    os.environ["WARPSCREW_CPU_GRAPHS"] = "1" if graphs else "0"
    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    scene = base.with_overrides(
        {
            "screw.length": pitch,
            "screw.fibre_segments": 4,
            "fills.0.count": particles,
            "output.every_steps": 50,
            "settings.fibre_kernel": kernel,
        }
    )
    sim = ws.Simulation(scene, device="cpu", check_interval=16)
    sim.step(100)  # compile and load every module first
    w0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "variant": f"{kernel}{'+graphs' if graphs else ''}",
        "particles": sim.model.particle_count,
        "steps": steps,
        "ms_per_step_wall": 1e3 * wall / steps,
        "ms_per_step_cpu": 1e3 * cpu / steps,
        "step_graphs": len(sim._step_graphs),
        "dt": sim.dt,
        "mean_torque": float(np.mean(sim.results.series["drive_torque"])),
    }


def main() -> None:
    from benchmarks.common import write_result

    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--particles", type=int, default=150)
    a = p.parse_args()
    variants = (("per_fibre", False), ("per_node", False), ("per_node", True))
    best: dict[str, dict] = {}
    for _ in range(a.repeat):
        for kernel, graphs in variants:
            r = run(kernel, graphs, a.steps, a.particles)
            b = best.setdefault(r["variant"], r)
            for k in ("ms_per_step_wall", "ms_per_step_cpu"):
                b[k] = min(b[k], r[k])
            print(r, flush=True)
    rows = list(best.values())
    ref = rows[0]
    for r in rows:
        r["speedup_wall"] = ref["ms_per_step_wall"] / r["ms_per_step_wall"]
        r["speedup_cpu"] = ref["ms_per_step_cpu"] / r["ms_per_step_cpu"]
    print(
        f"\n{'variant':18s} {'wall ms/step':>13s} {'cpu ms/step':>12s} {'x wall':>7s} {'x cpu':>6s}"
    )
    for r in rows:
        print(
            f"{r['variant']:18s} {r['ms_per_step_wall']:13.3f} {r['ms_per_step_cpu']:12.3f} "
            f"{r['speedup_wall']:7.2f} {r['speedup_cpu']:6.2f}  torque {r['mean_torque']:.5f}"
        )
    for r in rows:  # one record per variant (benchmarks/common.py's required keys)
        write_result(
            "cpu_graphs",
            {
                "code": f"warpscrew_{r['variant']}",
                "n_spheres": r["particles"],
                "dt_s": r["dt"],
                "steps": r["steps"],
                "sphere_steps_per_s": r["particles"] / (1e-3 * r["ms_per_step_wall"]),
                "device": "cpu",
                **r,
            },
        )


if __name__ == "__main__":
    main()
