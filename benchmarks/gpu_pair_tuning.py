"""The fused wall + pair kernel (the engine's on a full list) and the pair kernel alone on the
settled dense bed, against their CUDA build options: the
register cap per thread (``cuda_max_registers``: more resident warps to hide the latency of
the neighbour gathers, at the price of spills), the block size and, on a monodisperse
one-material bed, the ``uniform`` variant that does not gather j's radius, mass and material.
Every variant starts from the same saved springs and loads, must give bitwise its kernel's
default loads and springs (the same arithmetic), and is timed over ``--repeats`` launches
queued back to back (one synchronisation at the end).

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
    p.add_argument("--registers", default="0,64,96", help="0: no cap")
    p.add_argument("--blocks", default="128,256")
    p.add_argument("--uniform", default="0,1", help="the monodisperse one-material variant")
    p.add_argument("--pair-list", default="auto", help="settings.pair_list (fused: full)")
    p.add_argument("--kernels", default="fused,pair", help="fused (wall + pair) and/or pair")
    p.add_argument("--out", default="gpu_pair_tuning.json")
    a = p.parse_args()
    import warp as wp
    from warpscrew.kernels.particle_pairs import make_pair_kernel, make_wall_pair_kernel

    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    scene = sb.build_scene(bedmod.make_bed(a.n)).with_overrides(
        {"output.every_steps": 10**9, "settings.pair_list": a.pair_list}
    )
    sim = ws.Simulation(scene, device=a.device, check_interval=16)
    sim.step(a.warmup)
    sim.synchronize()
    s = scene.settings
    st = sim.state
    common, main_out = sim._pair_arguments(sim.dt)
    fused_in, fused_out = sim._wall_pair_arguments(sim.dt)
    state = [st.neighbour_spring, st.wall_spring, *main_out, st.shaft_torque, st.guard]
    saved = [wp.clone(x) for x in state]
    n = sim.model.particle_count

    def restore() -> None:
        for dst, src in zip(state, saved, strict=True):
            wp.copy(dst, src)

    radius, mass, material = (x.numpy() for x in common[:3])
    monodisperse = bool(
        (radius == radius[0]).all() and (mass == mass[0]).all() and (material == material[0]).all()
    )
    rolling = s.rolling_model != "none"

    def build(which: str, uniform: bool, regs: int):
        if which == "pair":  # the separate pair kernel (after the wall kernel)
            kernel = make_pair_kernel(
                s.tangential_model, rolling, sim.half_list, s.precision, regs or None, uniform
            )
            return kernel, [*common, *main_out, 0]
        kernel = sim.wall_pair_kernel(regs or None)  # the fused kernel the engine runs
        if uniform != sim.model.uniform_particles:
            kernel = make_wall_pair_kernel(
                *sim._wall_variant(), uniform=uniform, cuda_max_registers=regs or None
            )
        return kernel, [*fused_in, *fused_out, 0]

    kinds = [k for k in a.kernels.split(",") if k != "fused" or not sim.half_list]
    variants = [
        (k, int(u), int(r))
        for k in kinds
        for u in a.uniform.split(",")
        for r in a.registers.split(",")
        if monodisperse or not int(u)
    ]
    rows = []
    reference: dict = {}
    for which, uniform, regs in variants:
        kernel, args = build(which, bool(uniform), regs)
        for block in (int(b) for b in a.blocks.split(",")):
            restore()
            wp.launch(kernel, n, inputs=args, device=a.device, block_dim=block)
            result = [x.numpy() for x in state]
            reference.setdefault(which, result)
            bitwise = all(
                np.array_equal(x, y) for x, y in zip(result, reference[which], strict=True)
            )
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
                "kernel": which,
                "uniform": bool(uniform),
                "max_registers": regs or None,
                "block_dim": block,
                "kernel_ms": ms,
                "sphere_per_s": n / (ms * 1e-3),
                "bitwise_default": bitwise,
            }
            rows.append(row)
            print(
                f"{which:5s} uniform {uniform} registers {regs or 'free':>4}  block {block:4d}  "
                f"{ms:8.4f} ms  {row['sphere_per_s']:.3e} sphere/s  bitwise {bitwise}",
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
