"""How far two runs of the small screw of ``gpu_check.small_screw`` drift apart from a 1-ulp
difference: the yardstick for GPU paths that sum the same loads in another order (atomics),
which cannot be compared bit for bit.

    python -m benchmarks.divergence --steps 1500            # the CPU, one thread

Run A steps the screw pitch (300 particles, 4 fibre segments) ``--steps`` steps. Run B is the
same, except that after its first step one coordinate of one fibre node is moved by one ulp
(``numpy.nextafter``), about the rounding a reordered float32 sum of node loads leaves. Prints
and records the largest particle distance between the runs and the largest difference of
their drive-torque series relative to its largest value: 4.9e-3 m and 3.8e-3 after 1500 steps
on the CPU, the size of the two-pass contact's difference from the one-pass kernel on a GPU
(2.5e-3 m, 3.1e-3): granular contact networks amplify any rounding difference, so such paths
are compared statistically.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-write", action="store_true")
    a = p.parse_args(argv)
    import warpscrew as ws
    from benchmarks.common import write_result

    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    scene = base.with_overrides(
        {
            "screw.length": pitch,
            "screw.fibre_segments": 4,
            "fills.0.count": 300,
            "output.every_steps": 50,
        }
    )
    runs = []
    for nudge in (False, True):
        sim = ws.Simulation(scene, device=a.device, threads=1)
        sim.step(1)
        if nudge:
            fs = sim.fibres.system
            x = fs.node_position.numpy()
            x[5, 0] = np.nextafter(x[5, 0], np.float32(1.0))
            fs.node_position.assign(x)
        sim.step(a.steps - 1)
        runs.append((sim.positions(), np.asarray(sim.results.series["drive_torque"])))
    (xa, ta), (xb, tb) = runs
    particle = float(np.abs(xa - xb).max())
    torque = float(np.abs(ta - tb).max() / np.abs(ta).max())
    print(f"{a.steps} steps, one node coordinate 1 ulp apart after step 1:")
    print(f"  largest particle distance {particle:.3e} m, drive torque relative {torque:.3e}")
    if not a.no_write:
        write_result(
            "divergence",
            {"code": "warpscrew", "device": a.device, "n_spheres": int(xa.shape[0]),
             "dt_s": sim.dt, "steps": a.steps, "sphere_steps_per_s": None,
             "max_particle_diff_m": particle, "torque_rel_diff": torque},
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
