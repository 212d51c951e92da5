"""Correctness of the GPU-only paths on the GPU itself (the CPU tests cover their logic with
WARPSCREW_CPU_GRAPHS=1; this runs them on CUDA, where graphs are captured for real):

* fibres alone (no particles, so no atomics anywhere): the per-node kernel replayed from CUDA
  graphs against the per-fibre kernel, which must be bitwise equal (the same functions in the
  same order of additions, kernels/fibre_parallel.py);
* a dense packed box (full list: gathers, no atomics): steps replayed from graphs (and
  recorded launches, Launcher.run) against plain wp.launch calls, bitwise;
* the same box with the wall and pair kernels fused (Simulation.fuse_wall_pairs) against
  the two launches: bitwise;
* the same box with the slot-major contact list (settings.neighbour_layout) against the
  particle-major one, both replayed from graphs: bitwise (only the addresses differ);
* the same box with the kick fused into the next kick-drift and the rebuild statistics into
  the kick-drift (Simulation.fuse_kicks, fuse_rebuild_test) against separate launches;
* the per-warp fibre kernel (lanes trade values through shuffles) against the per-block one,
  alone (bitwise against the per-fibre kernel) and in the screw section (bitwise per_block);
* a small screw section (particle-fibre loads are scattered with atomics, so only close):
  per_fibre/plain against per_node/graphs, largest node and particle differences; and
  per_node/graphs with the fibres on their own CUDA stream (Simulation.overlap_streams)
  against one stream.

    python -m benchmarks.gpu_check --device cuda:0
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def fibres_alone(device: str) -> dict:
    import warpscrew as ws

    base = ws.load_scene("flexible_screw").with_overrides({"fills.0.count": 0})
    out = {}
    for kernel, graphs in (
        ("per_fibre", False),
        ("per_node", True),
        ("per_block", False),
        ("per_block", True),
        ("per_warp", False),
        ("per_warp", True),
    ):
        scene = base.with_overrides(
            {"settings.fibre_kernel": kernel, "settings.cuda_graphs": graphs}
        )
        sim = ws.Simulation(scene, device=device)
        sim.step(400)
        fs = sim.fibres.system
        out[(kernel, graphs)] = (
            fs.node_position.numpy(),
            fs.node_orientation.numpy(),
            fs.fibre_root_torque.numpy(),
            len(fs._graphs),
        )
    a = out[("per_fibre", False)]
    row = {"case": "fibres alone, per_fibre vs per_node+graphs, per_block and per_warp"}
    for key, b in out.items():
        if key == ("per_fibre", False):
            continue
        name = f"{key[0]}_{'graphs' if key[1] else 'plain'}"
        row[f"{name}_bitwise"] = all(
            np.array_equal(x, y) for x, y in zip(a[:3], b[:3], strict=True)
        )
        row[f"{name}_max_node_diff_m"] = float(np.abs(a[0] - b[0]).max())
        row[f"{name}_fibre_graphs"] = b[3]
    return row


def packed_bed(device: str) -> dict:
    sys.path.insert(0, "tests/verification")
    from test_pair_list import packed_box

    import warpscrew as ws

    runs = {}
    for graphs in (False, True):
        scene = packed_box("full").with_overrides({"settings.cuda_graphs": graphs})
        sim = ws.Simulation(scene, device=device, check_interval=16)
        sim.launcher.replay = graphs  # plain wp.launch calls against replays + graphs
        sim.step(400)
        runs[graphs] = (sim.positions(), sim.velocities(), len(sim._step_graphs))
    a, b = runs[False], runs[True]
    return {
        "case": "packed box, plain wp.launch vs launch replay + step graphs",
        "bitwise": bool(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])),
        "max_position_diff_m": float(np.abs(a[0] - b[0]).max()),
        "step_graphs": b[2],
    }


def list_layouts(device: str) -> dict:
    sys.path.insert(0, "tests/verification")
    from test_pair_list import packed_box

    import warpscrew as ws

    runs = {}
    for layout in ("particle_major", "slot_major"):
        scene = packed_box("full").with_overrides({"settings.neighbour_layout": layout})
        sim = ws.Simulation(scene, device=device, check_interval=16)
        sim.step(400)
        runs[layout] = (sim.positions(), sim.velocities(), sim.rebuild_count)
    a, b = runs["particle_major"], runs["slot_major"]
    return {
        "case": "packed box, particle-major vs slot-major list",
        "bitwise": bool(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])),
        "max_position_diff_m": float(np.abs(a[0] - b[0]).max()),
        "rebuilds": a[2],
    }


def fused_walls(device: str) -> dict:
    sys.path.insert(0, "tests/verification")
    from test_pair_list import packed_box

    import warpscrew as ws

    runs = {}
    for fused in (False, True):
        sim = ws.Simulation(packed_box("full"), device=device, check_interval=16)
        sim.fuse_wall_pairs = fused  # one fused wall + pair kernel, or the two
        sim.step(400)
        runs[fused] = (sim.positions(), sim.velocities())
    a, b = runs[False], runs[True]
    return {
        "case": "packed box, wall + pair kernels apart vs fused",
        "bitwise": bool(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])),
        "max_position_diff_m": float(np.abs(a[0] - b[0]).max()),
    }


def fused_kicks(device: str) -> dict:
    """The kick fused into the next kick-drift and the rebuild statistics fused into the
    kick-drift (Simulation.fuse_kicks, fuse_rebuild_test) against the separate
    launches, all replayed from step graphs: bitwise on the CPU; here the CUDA compiler
    could contract the two kicks differently, so this says whether it did."""
    sys.path.insert(0, "tests/verification")
    from test_pair_list import packed_box

    import warpscrew as ws

    runs = {}
    for fused in (False, True):
        sim = ws.Simulation(packed_box("full"), device=device, check_interval=16)
        sim.fuse_kicks = fused
        sim.fuse_rebuild_test = fused
        sim.step(400)
        runs[fused] = (sim.positions(), sim.velocities(), sim.rebuild_count)
    a, b = runs[False], runs[True]
    return {
        "case": "packed box, kicks and rebuild statistics apart vs fused (graphs)",
        "bitwise": bool(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])),
        "max_position_diff_m": float(np.abs(a[0] - b[0]).max()),
        "max_velocity_diff_m_s": float(np.abs(a[1] - b[1]).max()),
        "rebuilds": (a[2], b[2]),
    }


def small_screw(device: str) -> dict:
    import warpscrew as ws

    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    runs = {}
    # the bitwise comparisons run the one-pass contact kernel: the two-pass one (the CUDA
    # default) adds a particle's node loads from several threads, in an
    # order that changes run to run; it is compared apart, against itself and one pass
    for kernel, graphs, overlap, two_pass in (
        ("per_fibre", False, False, False),
        ("per_node", True, False, False),
        ("per_node", True, True, False),
        ("per_block", True, False, False),
        ("per_block", True, True, False),
        ("per_warp", True, True, False),
        ("per_warp", True, True, True),
        ("per_warp", True, True, "again"),
    ):
        scene = base.with_overrides(
            {
                "screw.length": pitch,
                "screw.fibre_segments": 4,
                "fills.0.count": 300,
                "output.every_steps": 50,
                "settings.fibre_kernel": kernel,
                "settings.cuda_graphs": graphs,
            }
        )
        sim = ws.Simulation(scene, device=device)
        sim.overlap_streams = overlap  # fibres on their own stream beside the particle forces
        sim.fibres.two_pass_contact = bool(two_pass)
        sim.step(1500)
        runs[(kernel, overlap) if not two_pass else ("two_pass", two_pass)] = (
            sim.positions(),
            sim.fibre_nodes(),
            np.asarray(sim.results.series["drive_torque"]),
            len(sim._step_graphs),
        )
    a, b, c = runs[("per_fibre", False)], runs[("per_node", False)], runs[("per_node", True)]
    w, c2 = runs[("per_warp", True)], runs[("per_block", True)]
    t1, t2 = runs[("two_pass", True)], runs[("two_pass", "again")]
    return {
        "case": "screw pitch, per_fibre/plain vs per_node/graphs (one stream, then two)",
        "max_particle_diff_m": float(np.abs(a[0] - b[0]).max()),
        "max_node_diff_m": float(np.abs(a[1] - b[1]).max()),
        "torque_rel_diff": float(np.abs(a[2] - b[2]).max() / np.abs(a[2]).max()),
        "step_graphs": b[3],
        "two_streams_bitwise_one": bool(np.array_equal(b[0], c[0]) and np.array_equal(b[1], c[1])),
        "two_streams_max_particle_diff_m": float(np.abs(b[0] - c[0]).max()),
        "two_streams_step_graphs": c[3],
        "per_block_bitwise_per_node": all(
            np.array_equal(x, y) for x, y in zip(b[:3], runs[("per_block", False)][:3], strict=True)
        ),
        "per_block_two_streams_bitwise_per_node": all(
            np.array_equal(x, y) for x, y in zip(c[:3], runs[("per_block", True)][:3], strict=True)
        ),
        "per_block_max_particle_diff_m": float(np.abs(b[0] - runs[("per_block", False)][0]).max()),
        # per_warp against per_block, both on two streams: bitwise by construction
        "per_warp_bitwise_per_block": all(
            np.array_equal(x, y) for x, y in zip(w[:3], c2[:3], strict=True)
        ),
        "per_warp_max_node_diff_m": float(np.abs(w[1] - c2[1]).max()),
        # the two-pass contact against one pass, and against itself (run to run): both are
        # the spread of atomic sums taken in another order
        "two_pass_max_particle_diff_m": float(np.abs(t1[0] - w[0]).max()),
        "two_pass_repeat_max_particle_diff_m": float(np.abs(t1[0] - t2[0]).max()),
        "two_pass_torque_rel_diff": float(np.abs(t1[2] - w[2]).max() / np.abs(w[2]).max()),
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--out", default="gpu_check.json")
    checks = (fused_kicks, fibres_alone, packed_bed, list_layouts, fused_walls, small_screw)
    p.add_argument("--cases", default="", help="comma-separated check names (default: all of them)")
    a = p.parse_args()
    chosen = [c for c in a.cases.split(",") if c]
    unknown = sorted(set(chosen) - {fn.__name__ for fn in checks})
    if unknown:
        p.error(f"--cases: unknown {unknown}; expected {[fn.__name__ for fn in checks]}")
    rows = []
    for fn in [fn for fn in checks if not chosen or fn.__name__ in chosen]:
        try:
            rows.append(fn(a.device))
        except Exception as err:  # noqa: BLE001 - report every check, keep going
            rows.append({"case": fn.__name__, "error": repr(err)[:400]})
        print(rows[-1], flush=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=2)
    print("\ncheck table")
    for r in rows:
        print("  " + "; ".join(f"{k}={v}" for k, v in r.items()))


if __name__ == "__main__":
    main()
