"""The sphere-pair kernel alone on the settled dense bed, against its CUDA build options: the
register cap per thread (``cuda_max_registers``: more resident warps to hide the latency of
the neighbour gathers, at the price of spills), the block size and, on a monodisperse
one-material bed, the ``uniform`` variant that does not gather j's radius, mass and material.
Every variant starts from the same saved springs and loads, must give bitwise the default's
loads and springs (the same arithmetic), and is timed over ``--repeats`` launches queued back
to back (one synchronisation at the end).

    python -m benchmarks.gpu_pair_tuning --device cuda:0 --n 1000000 --warmup 8000
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--n", type=int, default=1_000_000)
    p.add_argument("--warmup", type=int, default=8000)
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--registers", default="0,40,64,96,128", help="0: no cap")
    p.add_argument("--blocks", default="128,256")
    p.add_argument("--uniform", default="0,1", help="the monodisperse one-material variant")
    p.add_argument("--out", default="gpu_pair_tuning.json")
    a = p.parse_args()
    import warp as wp
    from warpscrew.kernels.particle_pairs import make_pair_kernel

    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    scene = sb.build_scene(bedmod.make_bed(a.n)).with_overrides({"output.every_steps": 10**9})
    sim = ws.Simulation(scene, device=a.device, check_interval=16)
    sim.step(a.warmup)
    sim.synchronize()
    s = scene.settings
    common, main_out = sim._pair_arguments(sim.dt)
    spring = sim.state.neighbour_spring
    saved = [wp.clone(x) for x in (spring, *main_out)]
    n = sim.model.particle_count

    def restore() -> None:
        for dst, src in zip((spring, *main_out), saved, strict=True):
            wp.copy(dst, src)

    rows = []
    reference = None
    radius, mass, material = (x.numpy() for x in common[:3])
    monodisperse = bool(
        (radius == radius[0]).all() and (mass == mass[0]).all() and (material == material[0]).all()
    )
    variants = [
        (int(u), int(r))
        for u in a.uniform.split(",")
        for r in a.registers.split(",")
        if monodisperse or not int(u)
    ]
    for uniform, regs in variants:
        kernel = make_pair_kernel(
            s.tangential_model,
            s.rolling_model != "none",
            sim.half_list,
            precision=s.precision,
            cuda_max_registers=regs or None,
            uniform=bool(uniform),
        )
        for block in (int(b) for b in a.blocks.split(",")):
            args = [*common, *main_out, 0]
            restore()
            wp.launch(kernel, n, inputs=args, device=a.device, block_dim=block)
            result = [x.numpy() for x in (spring, *main_out)]
            if reference is None:
                reference = result
            bitwise = all(np.array_equal(x, y) for x, y in zip(result, reference, strict=True))
            restore()
            for _ in range(3):
                wp.launch(kernel, n, inputs=args, device=a.device, block_dim=block)
            wp.synchronize_device(a.device)
            t0 = time.perf_counter()  # the launches queue back to back; one sync at the end
            for _ in range(a.repeats):
                wp.launch(kernel, n, inputs=args, device=a.device, block_dim=block)
            wp.synchronize_device(a.device)
            ms = 1e3 * (time.perf_counter() - t0) / a.repeats
            row = {
                "uniform": bool(uniform),
                "max_registers": regs or None,
                "block_dim": block,
                "pair_kernel_ms": ms,
                "pair_sphere_steps_per_s": n / (ms * 1e-3),
                "bitwise_default": bitwise,
            }
            rows.append(row)
            print(
                f"uniform {uniform} registers {regs or 'free':>4}  block {block:4d}  {ms:8.4f} ms  "
                f"{row['pair_sphere_steps_per_s']:.3e} sphere/s  bitwise {bitwise}",
                flush=True,
            )
    restore()
    record = {
        "n": n,
        "warmup": a.warmup,
        "list_entries_per_sphere": float(sim.state.neighbour_count.numpy().mean()),
        "contacts_per_sphere": sim.contact_count() / n,
        "device_name": str(wp.get_device(a.device).name),
        "rows": rows,
    }
    with open(a.out, "w") as f:
        json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
