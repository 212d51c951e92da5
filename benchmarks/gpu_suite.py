"""One-call GPU measurement: dense settling bed throughput vs N and the default screw scene.

    python -m benchmarks.gpu_suite --device cuda:0 --out results.json

Prints a table (sphere-steps/s; for the screw, wall seconds per simulated second) and writes
JSON. Timing: warm-up steps first (kernel compilation, first neighbour build), then
wp.synchronize around a block of steps.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np


def bytes_per_sphere_step(
    entries: float,
    touching: float,
    wall_slots: int,
    fused_walls: bool = False,
    fused_kicks: bool = False,
    fused_test: bool = False,
) -> float:
    """The bytes the step's kernels move per sphere, as we count them (float32 state):

    kick-drift 112 B (m, I, r, F, T, rolling budget read; x, v, w read and written), the
    displacement check 24 B (x, x at build), the wall kernel 80 + 24 per wall slot (r, m,
    material, x, v, w read; F, T, rolling, contact count written; one tangential spring read and
    written per wall), the pair kernel 48 B for the sphere itself plus, per list entry, 44 B
    (index 4, spring read and written 24, x_j 12, r_j 4) and, per touching entry, 32 B more (v_j,
    w_j, m_j, material_j), and the kick 84 B (m, I, F, T, rolling read; v, w read and written).
    The fusions remove passes: ``fused_walls`` (one wall + pair kernel) the pair kernel's 48 B
    for the sphere itself; ``fused_kicks`` (the kick done by the next kick-drift, which reads
    the same arrays) the kick's 84 B; ``fused_test`` (the rebuild test in the kick-drift, x
    already in registers) 12 of the check's 24 B.
    Caches make the real traffic lower (x_j is shared by ~12 spheres): this is the bound a
    kernel would move with no reuse, so bandwidth fractions computed from it are upper bounds.
    """
    total = 112 + 24 + (80 + 24 * wall_slots) + 48 + 44 * entries + 32 * touching + 84
    return total - 48 * fused_walls - 84 * fused_kicks - 12 * fused_test


def settling_bed(
    n: int,
    device: str,
    steps: int,
    warmup: int = 0,
    pair_list: str = "auto",
    graphs: str = "on",
    layout: str = "particle_major",
    skin: float | None = None,
    fuse: str = "on",
    registers: int = 0,
    block_dim: int = 0,
    order: str = "lattice",
    kicks: str = "on",
    sort: str = "auto",
) -> dict:
    """The peer benchmark's dense bed (benchmarks/peers/bed.py, same scene and dt as the
    LIGGGHTS deck): ``warmup`` untimed steps (settling), then ``steps`` timed ones; ``graphs``
    "on"/"off": steps between host checks replayed from CUDA graphs or launched one by one;
    ``layout``: the contact list's ``settings.neighbour_layout``; ``skin``: its
    ``settings.neighbour_skin`` [fraction of the radius] (None: the default); ``fuse``
    "on"/"off": the full list's wall and pair kernels fused or apart; ``registers``: a CUDA
    register cap for the fused kernel (0: none); ``block_dim``: CUDA threads per block of the
    pair / fused kernel (0: Warp's default, 256); ``order``: the spheres' numbering
    (benchmarks/peers/bed.py ``reorder``: lattice, morton or shuffled); ``kicks`` "on"/"off":
    the second half kick fused into the next kick-drift and the rebuild statistics into the
    kick-drift (Simulation.fuse_kicks, fuse_rebuild_test) or apart; ``sort``:
    ``settings.particle_sort`` (auto, off, cells, morton)."""
    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.peers import bed as bedmod

    bed = bedmod.reorder(bedmod.make_bed(n), order)
    scene = sb.build_scene(bed).with_overrides(
        {
            "settings.pair_list": pair_list,
            "output.every_steps": 10**9,
            "settings.cuda_graphs": graphs == "on",
            "settings.neighbour_layout": layout,
            "settings.particle_sort": sort,
        }
    )
    if skin is not None:
        scene = scene.with_overrides({"settings.neighbour_skin": skin})
    t_init = time.perf_counter()
    sim = ws.Simulation(scene, device=device)
    t_init = time.perf_counter() - t_init
    sim.fuse_wall_pairs = fuse == "on"
    if kicks == "off":
        sim.fuse_kicks = False
        sim.fuse_rebuild_test = False
    if registers and sim._k_wall_pairs is not None:
        sim._k_wall_pairs = sim.wall_pair_kernel(cuda_max_registers=registers)
    sim.pair_block_dim = block_dim or None
    sim.step(max(warmup, 50))
    sim.synchronize()
    t0 = time.perf_counter()
    sim.step(steps)
    sim.synchronize()
    wall = time.perf_counter() - t0
    z = sim.positions()[:, 2]
    counts = sim.state.neighbour_count.numpy()
    entries = float(counts.mean())
    touching = sim.contact_count() / max(bed.n, 1)
    nbytes = bytes_per_sphere_step(
        entries,
        touching,
        5,
        fused_walls=bool(sim.fuse_wall_pairs and sim._k_wall_pairs is not None),
        fused_kicks=sim.fuse_kicks,
        fused_test=sim.fuse_rebuild_test,
    )
    rate = bed.n * steps / wall
    return {
        "case": f"bed_{pair_list}_g{graphs}_{layout[:4]}_fuse{fuse}_r{registers}_b{block_dim}"
        f"_{order[:3]}_k{kicks}_s{sort[:3]}",
        "order": order,
        "fused_kicks": kicks == "on",
        "particle_sort": sim.particle_sort,
        "sorts": sim.sort_count,
        "block_dim": block_dim,
        "layout": layout,
        "fused": bool(sim.fuse_wall_pairs and sim._k_wall_pairs is not None),
        "registers": registers,
        "uniform": bool(sim.model.uniform_particles),
        "neighbour_skin": scene.settings.neighbour_skin,
        "n": bed.n,
        "steps": steps,
        "warmup": warmup,
        "dt": sim.dt,
        "init_s": t_init,
        "wall_s": wall,
        "sphere_steps_per_s": rate,
        "mean_z": float(z.mean()),
        "rebuilds": sim.rebuild_count,
        "stale_list_steps": sim.stale_list_steps,
        "list_entries_per_sphere": entries,
        "contacts_per_sphere": touching,
        "bytes_per_sphere_step": nbytes,
        "bytes_per_s": rate * nbytes,
        "half_list": bool(sim.half_list),
        "device": sim.device,
    }


# default-screw variants "fibre_kernel:graphs[:softening]": one thread per fibre with plain
# launches, the per-node fibre kernel without and with CUDA graphs, and the last two with 10x
# particle softening (below the noise in docs/tradeoff.md); "one_stream": the fibres not on
# their own CUDA stream; per_block: all inner steps of an outer step in one launch, a block
# per fibre
SCREW_VARIANTS = (
    "per_fibre:off,per_node:off,per_node:on:one_stream,per_node:on,per_node:on:10:one_stream,"
    "per_node:on:10,per_block:off:one_stream,per_block:on:one_stream,per_block:on,per_block:on:10"
)


def screw(
    device: str,
    steps: int,
    variant: str = "per_fibre:off",
    warmup: int = 300,
    layout: str = "particle_major",
) -> dict:
    """The default screw from rest: ``warmup`` untimed steps, then ``steps`` timed ones;
    ``variant`` "fibre_kernel:graphs[:extra...]", extras a softening factor, "one_stream"
    (fibres and particle forces in order on one CUDA stream, Simulation.overlap_streams off)
    or "fused" (the wall + pair kernel, Simulation.fuse_wall_pairs) or "apart_kicks" (the
    kick and the rebuild statistics in their own launches: Simulation.fuse_kicks and
    fuse_rebuild_test off) or "all_segments" (the particle-fibre list
    built without a hash grid: settings.fibre_candidate_search) or "conditional" (that build
    under a conditional graph node on CUDA: FibreCoupling.conditional_build_on_cuda) or
    "name=value" (settings.name = value, a number or a choice: e.g. fibre_step_safety=0.8)
    or "deferred" (Simulation.lagged_checks off: host checks every K steps, each a
    synchronisation) or "fast_fibres" (an experiment, not an engine option: the per-block or
    per-warp fibre kernel's module compiled with Warp's ``fast_math``, NVRTC
    ``--use_fast_math``: approximate division and square root, denormals flushed).
    Without "all_segments" the variant pins the grid search, so the engine's CUDA default
    (all_segments under a conditional node, settings fibre_candidate_search = auto) is the
    variant "...:all_segments:conditional";
    ``layout``: the contact list's ``settings.neighbour_layout``."""
    import warpscrew as ws

    parts = variant.split(":")
    one_stream = "one_stream" in parts[2:]
    fused = "fused" in parts[2:]
    apart_kicks = "apart_kicks" in parts[2:]
    all_segments = "all_segments" in parts[2:]
    conditional = "conditional" in parts[2:]
    deferred = "deferred" in parts[2:]
    fast_fibres = "fast_fibres" in parts[2:]
    flags = (
        "one_stream",
        "fused",
        "apart_kicks",
        "all_segments",
        "conditional",
        "deferred",
        "fast_fibres",
    )
    # "name=value" extras set settings.name (a number or a choice), e.g. fibre_step_safety=0.8
    settings = dict(x.split("=", 1) for x in parts[2:] if "=" in x)
    parts = parts[:2] + [x for x in parts[2:] if x not in flags and "=" not in x]
    over = {
        "output.every_steps": 100,
        "settings.fibre_kernel": parts[0],
        "settings.cuda_graphs": parts[1] == "on",
        "settings.neighbour_layout": layout,
        "settings.fibre_candidate_search": "all_segments" if all_segments else "grid",
    }
    if len(parts) > 2:
        over["settings.youngs_softening"] = float(parts[2])
    for key, value in settings.items():
        try:
            over[f"settings.{key}"] = float(value)
        except ValueError:  # a choice, e.g. fibre_treatment=substep
            over[f"settings.{key}"] = value
    scene = ws.load_scene("flexible_screw").with_overrides(over)
    sim = ws.Simulation(scene, device=device)
    sim.overlap_streams = not one_stream
    sim.fuse_wall_pairs = fused
    if apart_kicks:
        sim.fuse_kicks = False
        sim.fuse_rebuild_test = False
    sim.fibres.conditional_build_on_cuda = conditional
    if deferred:  # host checks every K steps, each a synchronisation
        sim.lagged_checks = False
    if fast_fibres:  # before the first launch compiles the fibre kernel's (unique) module
        kernel = getattr(sim.fibres.system, "_block_kernel", None)
        if kernel is None:
            raise SystemExit(f"{variant}: fast_fibres needs the per_block or per_warp kernel")
        kernel.module.options["fast_math"] = True
    sim.step(warmup)
    sim.synchronize()
    frames0 = len(sim.results.series.get("drive_torque", []))
    t0 = time.perf_counter()
    sim.step(steps)
    sim.synchronize()
    wall = time.perf_counter() - t0
    per_step = wall / steps
    torque = sim.results.series.get("drive_torque", [])[frames0:]
    return {
        "case": f"screw_{variant}_{layout[:4]}",
        "variant": variant,
        "layout": layout,
        "step_graphs": len(sim._step_graphs),
        "rebuilds": sim.rebuild_count,
        "stale_list_steps": sim.stale_list_steps,
        "mean_speed": float(np.linalg.norm(sim.velocities(), axis=1).mean()),
        "n": sim.model.particle_count,
        "steps": steps,
        "dt": sim.dt,
        "wall_s": wall,
        "sphere_steps_per_s": sim.model.particle_count / per_step,
        "wall_s_per_simulated_s": per_step / sim.dt,
        "fibre_substeps": sim.fibres.system.substep_count(sim.dt),
        "device": sim.device,
        "mean_torque": float(np.mean(torque)) if torque else None,
    }


def screw_stability(device: str, fraction: float, duration: float) -> dict:
    """Run the default screw scene at ``fraction`` of the Rayleigh time for ``duration`` [s]
    of simulated time; report whether a run-time guard stopped it, and when."""
    import warpscrew as ws

    scene = ws.load_scene("flexible_screw").with_overrides(
        {"time_step.rayleigh_fraction": fraction}
    )
    sim = ws.Simulation(scene, device=device)
    t0 = time.perf_counter()
    stopped, message = None, ""
    try:
        sim.run(duration=duration)
    except ws.StabilityError as err:
        stopped, message = sim.time, str(err)[:160]
    sim.synchronize()
    speeds = np.linalg.norm(sim.velocities(), axis=1)
    return {
        "case": f"screw_stab_{fraction:g}",
        "n": sim.model.particle_count,
        "steps": sim.step_count,
        "dt": sim.dt,
        "wall_s": time.perf_counter() - t0,
        "sphere_steps_per_s": sim.model.particle_count
        * sim.step_count
        / (time.perf_counter() - t0),
        "stopped_at_s": stopped,
        "message": message,
        "max_speed": float(speeds.max()),
        "device": sim.device,
    }


def copy_bandwidth(device: str, mbytes: int = 1024) -> dict:
    """Device-to-device copy bandwidth [B/s] (read + write counted) of a large array."""
    import warp as wp

    n = mbytes * 2**20 // 4
    a = wp.zeros(n, dtype=float, device=device)
    b = wp.zeros(n, dtype=float, device=device)
    wp.copy(b, a)
    wp.synchronize()
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        wp.copy(b, a)
    wp.synchronize()
    wall = time.perf_counter() - t0
    return {"case": "copy_bandwidth", "bytes_per_s": 2 * n * 4 * reps / wall, "mbytes": mbytes}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--sizes", default="1000,10000,100000,1000000")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--screw-steps", type=int, default=300)
    p.add_argument("--out", default="gpu_results.json")
    p.add_argument("--fractions", default="", help="e.g. 0.2,0.15,0.1: screw stability runs")
    p.add_argument("--stability-duration", type=float, default=0.15)
    p.add_argument("--bandwidth", action="store_true")
    p.add_argument("--warmup", type=int, default=2000, help="bed settling steps before timing")
    p.add_argument("--pair-lists", default="auto", help="e.g. full,half")
    p.add_argument("--graphs", default="on", help="bed: on,off (CUDA graphs of the steps)")
    p.add_argument("--screw-variants", default=SCREW_VARIANTS)
    p.add_argument(
        "--layouts",
        default="particle_major,slot_major",
        help="settings.neighbour_layout values, bed and screw (bitwise the same physics)",
    )
    p.add_argument("--skins", default="", help="bed: settings.neighbour_skin values")
    p.add_argument("--fuse", default="on", help="bed: on,off (wall + pair kernels fused)")
    p.add_argument("--registers", default="0", help="bed: CUDA register caps, 0 = none")
    p.add_argument("--block-dims", default="0", help="bed: pair kernel block sizes, 0 = 256")
    p.add_argument("--orders", default="lattice", help="bed: lattice,morton,shuffled numbering")
    p.add_argument("--kicks", default="on", help="bed: on,off (kicks and statistics fused)")
    p.add_argument("--sorts", default="auto", help="bed: settings.particle_sort values")
    a = p.parse_args()
    import warp as wp

    wp.init()
    skins = [float(x) for x in a.skins.split(",") if x] or [None]
    rows = []
    for n in [int(s) for s in a.sizes.split(",") if s]:
        for pl in a.pair_lists.split(","):
            for g in a.graphs.split(","):
                combos = [
                    (lay, sk, fu, int(rg), int(bd), od, kk, so)
                    for lay in a.layouts.split(",")
                    for sk in skins
                    for fu in a.fuse.split(",")
                    for rg in a.registers.split(",")
                    for bd in a.block_dims.split(",")
                    for od in a.orders.split(",")
                    for kk in a.kicks.split(",")
                    for so in a.sorts.split(",")
                ]
                for combo in combos:
                    rows.append(settling_bed(n, a.device, a.steps, a.warmup, pl, g, *combo))
                    print(rows[-1], flush=True)
    if a.screw_steps:
        first = None
        layouts = a.layouts.split(",")
        for v, lay in [(v, lay) for v in a.screw_variants.split(",") for lay in layouts]:
            rows.append(screw(a.device, a.screw_steps, v, layout=lay))
            r = rows[-1]
            # physics check before the speed is quoted: the same mean drive torque over the
            # same steps (2 %, benchmarks/run.py's tolerance) as the first variant at the
            # same stiffness; different atomics orders make the GPU runs differ in round-off
            if first is None:
                first = r
            softened = any(x.replace(".", "", 1).isdigit() for x in v.split(":")[2:])
            if not softened and first["mean_torque"]:
                rel = abs(r["mean_torque"] - first["mean_torque"]) / abs(first["mean_torque"])
                r["torque_rel_diff"] = rel
                r["physics_agrees"] = bool(rel < 0.02)
            print(r, flush=True)
    for f in [float(x) for x in a.fractions.split(",") if x]:
        rows.append(screw_stability(a.device, f, a.stability_duration))
        print(rows[-1], flush=True)
    if a.bandwidth:
        rows.append(copy_bandwidth(a.device))
        print(rows[-1], flush=True)
        for r in rows:
            if "bytes_per_s" in r:
                r["bandwidth_fraction"] = r["bytes_per_s"] / rows[-1]["bytes_per_s"]
    meta = {
        "machine": platform.node(),
        "device_name": str(wp.get_device(a.device).name),
        "warp": wp.__version__,
        "date": time.strftime("%Y-%m-%d"),
    }
    with open(a.out, "w") as f:
        json.dump({"meta": meta, "rows": rows}, f, indent=2)
    for r in rows:
        if "variant" in r:
            print(
                f"{r['case']:28s} {1e3 * r['wall_s'] / r['steps']:8.3f} ms/step "
                f"{r['wall_s_per_simulated_s']:7.1f} s/sim-s  torque "
                f"{r['mean_torque'] or float('nan'):.4f} N m "
                f"(rel diff {r.get('torque_rel_diff', float('nan')):.2e}, agrees "
                f"{r.get('physics_agrees')}), dt {r['dt']:.3e}, graphs {r['step_graphs']}"
            )
    print(
        f"\n{'case':40s} {'N':>9s} {'steps':>6s} {'sphere-steps/s':>15s} {'s/sim-s':>9s} "
        f"{'B/sphere-step':>13s} {'bw frac':>8s} {'mean z':>10s}"
    )
    for r in rows:
        if "n" not in r:
            continue
        print(
            f"{r['case']:40s} {r['n']:9d} {r['steps']:6d} {r['sphere_steps_per_s']:15.3e} "
            f"{r.get('wall_s_per_simulated_s', float('nan')):9.1f} "
            f"{r.get('bytes_per_sphere_step', float('nan')):13.0f} "
            f"{r.get('bandwidth_fraction', float('nan')):8.3f} "
            f"{r.get('mean_z', float('nan')):10.6f}"
        )
    print(meta)


if __name__ == "__main__":
    main()
