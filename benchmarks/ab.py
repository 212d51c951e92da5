"""A/B timing of engine variants on the peer benchmark's bed, in one process, alternating.

    python -m benchmarks.ab --n 10000 --warmup 3000 --block 400 --rounds 8 \\
        --variant fuse_kicks=true --variant fuse_kicks=false
    python -m benchmarks.ab --n 100000 --warmup 1500 --block 200 --rounds 6 \\
        --variant order=lattice,settings.particle_sort=off \\
        --variant order=shuffled,settings.particle_sort=off \\
        --variant order=shuffled,settings.particle_sort=cells
    python -m benchmarks.ab --checkpoint late.ckpt --warmup 50 --block 200 --rounds 4 \
        --variant settings.pair_pass=batched --variant settings.pair_pass=gather

Each ``--variant`` is a comma-separated list of ``key=value``: ``order`` (the spheres'
numbering, benchmarks/peers/bed.py ``reorder``), ``settings.*`` / ``output.*`` scene overrides,
or a public ``Simulation`` attribute (``fuse_kicks``, ``fuse_wall_pairs``, ...; values parsed as
true/false, int or float). Every variant is built and warmed up, then the variants take turns
running ``block`` steps, ``rounds`` times, so a slow spell of a shared host hits them all
alike. It prints the minimum and the median rate per variant, the mean bed height (the physics
check: the variants must agree) and writes ``benchmarks/results/ab_*.json and ab.csv``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def parse_variant(text: str) -> dict:
    """``"a=1,b=x"`` -> {"a": 1, "b": "x"}, with a clear error for a malformed item."""
    out = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--variant {text!r}: item {item!r} is not key=value")
        out[key.strip()] = _value(value.strip())
    return out


def build(n: int, variant: dict, threads: int, device: str, checkpoint: str | None = None):
    """The variant's simulation: the bed of ``n`` spheres, or the state saved in
    ``checkpoint`` (any scene, e.g. a settled screw) with the variant's ``settings.*``
    execution settings (``Simulation.resume(scene=...)`` takes how, not what, is computed)."""
    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    over = {k: v for k, v in variant.items() if k.startswith(("settings.", "output."))}
    if checkpoint is not None:
        if "order" in variant:
            raise SystemExit("--variant order=...: not with --checkpoint (the state is saved)")
        sim = ws.Simulation.resume(checkpoint, device=device, threads=threads)
        if over:
            scene = sim.scene.with_overrides(over)
            sim = ws.Simulation.resume(checkpoint, device, scene=scene, threads=threads)
    else:
        bed = bedmod.reorder(bedmod.make_bed(n), str(variant.get("order", "lattice")))
        over = {"output.every_steps": 10**9, **over}
        scene = sb.build_scene(bed).with_overrides(over)
        sim = ws.Simulation(scene, device=device, threads=threads)
    for key, value in variant.items():
        if key == "order" or key.startswith(("settings.", "output.")):
            continue
        if not hasattr(sim, key) or key.startswith("_"):
            raise SystemExit(f"--variant: Simulation has no public attribute {key!r}")
        setattr(sim, key, value)
    return sim


def main(argv: list[str] | None = None) -> int:
    from benchmarks.common import write_result

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=10000)
    p.add_argument("--warmup", type=int, default=3000)
    p.add_argument("--block", type=int, default=400)
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--variant", action="append", required=True)
    p.add_argument(
        "--checkpoint", default=None,
        help="resume every variant from this checkpoint instead of building the bed (--n unused)",
    )  # fmt: skip
    a = p.parse_args(argv)
    variants = [parse_variant(v) for v in a.variant]
    sims = []
    for v in variants:
        sim = build(a.n, v, a.threads, a.device, a.checkpoint)
        sim.step(a.warmup)
        sim.synchronize()
        sims.append(sim)
    times: list[list[float]] = [[] for _ in sims]
    for _ in range(a.rounds):
        for k, sim in enumerate(sims):
            t0 = time.perf_counter()
            sim.step(a.block)
            sim.synchronize()
            times[k].append(time.perf_counter() - t0)
    rows = []
    for text, sim, ts in zip(a.variant, sims, times, strict=True):
        n = sim.model.particle_count
        rows.append(
            {
                "code": "warpscrew",
                "variant": text,
                "n_spheres": n,
                "dt_s": sim.dt,
                "steps": a.block * a.rounds,
                "warmup": a.warmup,
                "threads": a.threads,
                "device": sim.device,
                "sphere_steps_per_s": n * a.block / min(ts),  # the best block
                "sphere_steps_per_s_min_time": n * a.block / min(ts),
                "sphere_steps_per_s_median_time": n * a.block / float(np.median(ts)),
                "mean_z": float(sim.positions()[:, 2].mean()),
                "sorts": sim.sort_count,
                "rebuilds": sim.rebuild_count,
            }
        )
    print(f"{'variant':60s} {'best':>11s} {'median':>11s} {'mean z [m]':>11s} sorts")
    for r in rows:
        print(
            f"{r['variant']:60s} {r['sphere_steps_per_s_min_time']:11.4e} "
            f"{r['sphere_steps_per_s_median_time']:11.4e} {r['mean_z']:11.6f} {r['sorts']}"
        )
    for r in rows:
        write_result("ab", r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
