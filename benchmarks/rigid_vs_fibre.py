"""Rigid helicoid flight vs fibre blade on the same scene (issue 4).

    python -m benchmarks.rigid_vs_fibre [--scene flexible_screw] [--device cuda]
        [--duration 0.2] [--set KEY=VALUE ...] [--json OUT.json]

Runs the scene twice, ``screw.blade=rigid`` and ``screw.blade=fibre``, everything else equal,
and prints the means over the second half of each run (the drive torque includes the flight's
reaction moment for the rigid blade and the fibre root reactions for the fibre blade) and the
wall time per step (after a 20-step warm-up that compiles the kernels).
"""

from __future__ import annotations

import argparse
import json
import time

import warp as wp

import warpscrew as ws
from warpscrew.cli import parse_overrides


def run_one(scene: ws.Scene, device: str, duration: float) -> dict:
    sim = ws.Simulation(scene, device=device)
    sim.step(20)
    sim.synchronize()
    t0 = time.perf_counter()
    steps0 = sim.step_count
    sim.run(duration=duration)
    wp.synchronize_device(sim.device)
    wall = time.perf_counter() - t0
    s = sim.results.summary()
    return {
        "blade": scene.screw.blade,
        "device": sim.device,
        "particles": sim.model.particle_count,
        "fibres": 0 if sim.fibres is None else sim.fibres.system.fibre_count,
        "dt": sim.dt,
        "steps": sim.step_count - steps0,
        "wall_s": wall,
        "ms_per_step": 1e3 * wall / max(sim.step_count - steps0, 1),
        "torque_Nm": s.get("mean_torque"),
        "torque_std_Nm": s.get("torque_std"),
        "power_W": s.get("mean_power"),
        "mass_flow_kg_s": s.get("mass_flow"),
        "axial_speed_m_s": s.get("mean_axial_speed"),
        "simulated_s": sim.time,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scene", default="flexible_screw")
    p.add_argument("--device", default="cpu")
    p.add_argument("--duration", type=float, default=0.05)
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--json", default=None)
    a = p.parse_args()
    base = ws.load_scene(a.scene)
    overrides = parse_overrides(a.set)
    keys = [
        "blade",
        "particles",
        "fibres",
        "dt",
        "steps",
        "ms_per_step",
        "torque_Nm",
        "power_W",
        "mass_flow_kg_s",
        "axial_speed_m_s",
    ]
    print(" | ".join(keys), flush=True)
    rows = []
    for blade in ("rigid", "fibre"):
        scene = base.with_overrides({**overrides, "screw.blade": blade})
        r = run_one(scene, a.device, a.duration)
        rows.append(r)
        print(
            " | ".join(f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys),
            flush=True,
        )
        if a.json:
            with open(a.json, "w") as f:
                json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
