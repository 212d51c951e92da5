"""Where a step goes on the GPU (the default screw, or ``--bed N``: the peer benchmark's dense
bed of N spheres after ``--warmup`` settling steps): step time at two host-check intervals, then a
per-kernel breakdown (each launch synchronised and timed, so the sum exceeds the free-running
step: it shows each kernel's latency, launch included; measured with CUDA graphs off, since a
graph replay bypasses wp.launch).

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
    p.add_argument("--layout", default="particle_major", help="settings.neighbour_layout")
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
    acc = collections.defaultdict(float)
    cnt = collections.Counter()
    launch = wp.launch

    def timed(kernel, *args, **kw):
        wp.synchronize_device(a.device)
        t = time.perf_counter()
        out = launch(kernel, *args, **kw)
        wp.synchronize_device(a.device)
        name = getattr(kernel, "key", str(kernel))
        acc[name] += time.perf_counter() - t
        cnt[name] += 1
        return out

    build = wp.HashGrid.build

    def timed_build(self, *args, **kw):
        wp.synchronize_device(a.device)
        t = time.perf_counter()
        build(self, *args, **kw)
        wp.synchronize_device(a.device)
        acc["HashGrid.build"] += time.perf_counter() - t
        cnt["HashGrid.build"] += 1

    wp.launch = timed
    wp.HashGrid.build = timed_build
    t0 = time.perf_counter()
    sim.step(a.steps)
    wall = time.perf_counter() - t0
    wp.launch = launch
    wp.HashGrid.build = build
    kernels = {
        k: {"ms_per_step": 1e3 * v / a.steps, "launches_per_step": cnt[k] / a.steps}
        for k, v in sorted(acc.items(), key=lambda kv: -kv[1])
    }
    rows["synchronised_step_ms"] = 1e3 * wall / a.steps
    rows["kernels"] = kernels
    rows["launches_per_step"] = sum(cnt.values()) / a.steps
    print(
        f"synchronised step {rows['synchronised_step_ms']:.3f} ms, "
        f"{rows['launches_per_step']:.1f} launches per step"
    )
    for k, v in kernels.items():
        print(f"{v['ms_per_step']:8.3f} ms/step {v['launches_per_step']:6.2f}/step {k}")
    rows["device_name"] = str(wp.get_device(a.device).name)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
