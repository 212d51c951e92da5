"""Where a step goes on the GPU (the default screw, or ``--bed N``: the peer benchmark's dense
bed of N spheres after ``--warmup`` settling steps): step time at two host-check intervals, then a
per-kernel breakdown from Warp's CUDA activity timing (``wp.timing_begin``: each kernel's time
on the device, nothing synchronised; with CUDA graphs off, since a graph replay would show as
one activity). ``--fibre-kernel`` picks settings.fibre_kernel for the screw.

    python -m benchmarks.gpu_profile --device cuda:0 --out profile.json
    python -m benchmarks.gpu_profile --device cuda:0 --bed 1000000 --warmup 8000 --out bed.json
"""

from __future__ import annotations

import argparse
import collections
import json
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--out", default="gpu_profile.json")
    p.add_argument("--bed", type=int, default=0, help="profile the dense bed of N spheres")
    p.add_argument("--layout", default="auto", help="settings.neighbour_layout")
    p.add_argument("--fibre-kernel", default="auto", help="settings.fibre_kernel (screw)")
    a = p.parse_args()
    import warp as wp

    import warpscrew as ws

    if a.bed:
        from benchmarks import settling_bed as sb
        from benchmarks.peers import bed as bedmod

        scene = sb.build_scene(bedmod.make_bed(a.bed)).with_overrides({"output.every_steps": 10**9})
    else:
        scene = ws.load_scene("flexible_screw").with_overrides({"output.every_steps": 100})
    scene = scene.with_overrides({"settings.neighbour_layout": a.layout})
    if not a.bed:
        scene = scene.with_overrides({"settings.fibre_kernel": a.fibre_kernel})
    rows = {}
    sims = {}
    for k in (16, 1):
        sim = ws.Simulation(scene, device=a.device, check_interval=k)
        sim.step(a.warmup)
        sim.synchronize()
        t0 = time.perf_counter()
        sim.step(a.steps)
        sim.synchronize()
        rows[f"step_ms_check_interval_{k}"] = 1e3 * (time.perf_counter() - t0) / a.steps
        sims[k] = sim
        print(f"check_interval {k}: {rows[f'step_ms_check_interval_{k}']:.3f} ms/step", flush=True)
    # the breakdown needs plain launches (a graph replay does not pass through wp.launch)
    sim = ws.Simulation(
        scene.with_overrides({"settings.cuda_graphs": False}), device=a.device, check_interval=16
    )
    sim.step(a.warmup)
    sim.synchronize()
    t0 = time.perf_counter()
    sim.step(a.steps)
    sim.synchronize()
    rows["step_ms_check_interval_16_no_graphs"] = 1e3 * (time.perf_counter() - t0) / a.steps
    print(f"no graphs: {rows['step_ms_check_interval_16_no_graphs']:.3f} ms/step", flush=True)
    # Warp's CUDA activity timing: each kernel's time on the device, from events around it, so
    # nothing is synchronised and replayed launches count (a graph replay would hide its
    # kernels, hence graphs off here)
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    t0 = time.perf_counter()
    sim.step(a.steps)
    sim.synchronize()
    wall = time.perf_counter() - t0
    results = wp.timing_end()
    acc = collections.defaultdict(float)
    cnt = collections.Counter()
    for r in results:
        acc[r.name] += r.elapsed  # [ms]
        cnt[r.name] += 1
    kernels = {
        k: {"ms_per_step": v / a.steps, "launches_per_step": cnt[k] / a.steps}
        for k, v in sorted(acc.items(), key=lambda kv: -kv[1])
    }
    rows["timed_step_ms"] = 1e3 * wall / a.steps
    rows["device_ms_per_step"] = sum(acc.values()) / a.steps
    rows["kernels"] = kernels
    rows["launches_per_step"] = sum(cnt.values()) / a.steps
    print(
        f"timed step {rows['timed_step_ms']:.3f} ms, device busy {rows['device_ms_per_step']:.3f} "
        f"ms, {rows['launches_per_step']:.1f} activities per step"
    )
    for k, v in kernels.items():
        print(f"{v['ms_per_step']:8.4f} ms/step {v['launches_per_step']:6.2f}/step {k}")
    rows["device_name"] = str(wp.get_device(a.device).name)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
