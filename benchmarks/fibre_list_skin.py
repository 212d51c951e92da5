"""The particle-fibre Verlet list's skin (``settings.fibre_list_skin``): cost per step, timed
in alternation on the default screw.

    python -m benchmarks.fibre_list_skin --skins 0.3,1.2 --checkpoint screw.ckpt --block 200

The list is complete at any skin (tests/verification/test_fibre_list.py), so the skin moves
only the cost: a small skin rebuilds the list often (the fibre tips sweep ~16 um per step at
400 rpm), a large one lists more segments per particle for the contact kernel to test. One
simulation per skin is resumed from ``--checkpoint`` (a steady state, e.g. written by
``warpscrew run --duration 1 --checkpoint screw.ckpt``; without it the screw starts from rest
and warms up ``--warmup`` steps), then blocks of ``--block`` steps alternate between the
skins (the order swaps every round). Reported per skin: the median process CPU time per step
(robust to other jobs on the machine, unlike wall time), list builds per step, segments per
particle, and the mean drive torque over the timed blocks. Physics check before a speed is
quoted: the torques agree within 2 % (the skin changes only the order of float sums).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from benchmarks.common import write_result

BENCH = "fibre_list_skin"


def build(skin: float, checkpoint: str | None, warmup: int):
    import warpscrew as ws

    if checkpoint:
        # another skin is another scene hash, which a resume refuses: resume the saved run and
        # set the coupling's skin in place (what settings.fibre_list_skin sets), then rebuild
        sim = ws.Simulation.resume(checkpoint, device="cpu", threads=1)
        sim.fibres.skin = skin * sim.model.particle_radius_max
        sim.fibres.candidates.rebuild.fill_(1)
        return sim
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"settings.fibre_list_skin": skin, "output.every_steps": 50}
    )
    sim = ws.Simulation(scene, device="cpu", threads=1)
    sim.step(warmup)
    return sim


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--skins", default="0.3,1.2")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--warmup", type=int, default=3000)
    ap.add_argument("--block", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    skins = [float(s) for s in a.skins.split(",")]
    sims = {s: build(s, a.checkpoint, a.warmup) for s in skins}
    cpu: dict[float, list[float]] = {s: [] for s in skins}
    builds0 = {s: sim.fibres.candidate_builds for s, sim in sims.items()}
    frames0 = {s: len(sim.results["drive_torque"]) for s, sim in sims.items()}
    for rnd in range(a.rounds):
        for s in skins if rnd % 2 == 0 else skins[::-1]:
            c0 = time.process_time()
            sims[s].step(a.block)
            cpu[s].append((time.process_time() - c0) / a.block)
    steps = a.rounds * a.block
    rows = []
    for s, sim in sims.items():
        torque = np.asarray(sim.results["drive_torque"], dtype=np.float64)[frames0[s] :]
        cnt = sim.fibres.candidates.candidate_count.numpy()
        n = sim.model.particle_count
        rows.append(
            {
                "code": "warpscrew",
                "n_spheres": n,
                "dt_s": sim.dt,
                "sphere_steps_per_s": n / statistics.median(cpu[s]),  # per CPU second
                "fibre_list_skin": s,
                "skin_m": sim.fibres.skin,
                "cpu_ms_per_step": 1e3 * statistics.median(cpu[s]),
                "builds_per_step": (sim.fibres.candidate_builds - builds0[s]) / steps,
                "segments_per_particle": float(cnt.mean()),
                "mean_torque_Nm": float(torque.mean()) if len(torque) else float("nan"),
                "steps": steps,
                "from_checkpoint": a.checkpoint,
                "sim_time_s": sim.time,
            }
        )
    ref = rows[0]["mean_torque_Nm"]
    ok = all(abs(r["mean_torque_Nm"] - ref) <= 0.02 * abs(ref) for r in rows)
    print(f"{'skin':>6s} {'ms CPU/step':>12s} {'builds/step':>12s} {'segs/particle':>14s}  torque")
    for r in rows:
        r["physics_check"] = "pass" if ok else "FAILED"
        speed = f"{r['cpu_ms_per_step']:12.3f}" if ok else f"{'FAILED':>12s}"
        print(
            f"{r['fibre_list_skin']:6.2f} {speed} {r['builds_per_step']:12.3f} "
            f"{r['segments_per_particle']:14.2f}  {r['mean_torque_Nm']:.4f} N m"
        )
        if not a.no_write:
            write_result(BENCH, r)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
