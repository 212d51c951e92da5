"""CUDA only: the default screw with rebuild steps replayed as whole graphs
(``Simulation.capture_rebuild_steps``, the CUDA default) against head and tail graphs around a
plain rebuild, from the same start: the largest particle and node position differences, the
rebuild counts and the ms per step of each (synchronised at the end). Prints a table; ``--out``
gets JSON.

    python -m benchmarks.gpu_rebuild_check --device cuda:0 --steps 3000 --out rebuild.json
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--out", default="gpu_rebuild_check.json")
    a = p.parse_args()
    import numpy as np

    import warpscrew as ws

    scene = ws.load_scene("flexible_screw").with_overrides({"output.every_steps": 100})
    rows: dict = {}
    finals = {}
    for capture in (False, True):
        sim = ws.Simulation(scene, device=a.device)
        sim.capture_rebuild_steps = capture
        sim.step(200)  # modules loaded, graphs captured
        sim.synchronize()
        r0, t0 = sim.rebuild_count, time.perf_counter()
        sim.step(a.steps)
        sim.synchronize()
        tag = "whole_graph" if capture else "head_tail"
        rows[f"{tag}_ms_per_step"] = 1e3 * (time.perf_counter() - t0) / a.steps
        rows[f"{tag}_rebuilds"] = sim.rebuild_count - r0
        rows[f"{tag}_captured"] = bool(sim.capture_rebuild_steps)
        finals[capture] = (sim.positions(), sim.fibres.system.nodes())
    rows["max_particle_diff_m"] = float(np.abs(finals[True][0] - finals[False][0]).max())
    rows["max_node_diff_m"] = float(np.abs(finals[True][1] - finals[False][1]).max())
    print(f"{'quantity':<28} {'value':>14}")
    for key, value in rows.items():
        print(f"{key:<28} {value!s:>14}")
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
