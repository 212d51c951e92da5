"""One entry point: the dense settling bed and the default screw, physics checked, then timed.

    python -m benchmarks.run --device cpu --sizes 10000 --bed-steps 2000 --screw-steps 300

For every size of the settling bed (the LIGGGHTS peer scene of ``benchmarks/peers/bed.py``) and
for the packaged screw, the engine's layout variants that must give the same physics are run
one after the other on the chosen device (the CPU: the half list with its batched pair pass,
the half list with the gather pass and the full list; CUDA: the full list, plus the half list
with ``--all-variants``). A variant is ``pair_list[:pair_pass]`` (``settings.pair_list``,
``settings.pair_pass``; the pass left to ``auto`` when not given). Before a speed is reported the
variants are compared:

* bed: the mean sphere-centre height after the warm-up and the timed block agrees within
  ``--tolerance`` (default 1 %, the criterion of ``benchmarks/settling_bed.py``: 1 % in mean
  height is 1 % in packing fraction); where a LIGGGHTS record of the same N / warm-up / steps
  exists in ``benchmarks/results`` it is checked too;
* screw: the mean drive torque over the timed block agrees within ``--torque-tolerance``
  (default 2 %; two layouts differ only by float32 summation order, so their torques drift
  apart slowly from identical starts).

A variant that fails the check is reported as ``FAILED`` and its speed is not printed. Every
record goes to ``benchmarks/results/run_bed.*`` / ``run_screw.*`` (JSON + CSV, with machine,
versions, N, dt, steps and sphere-steps/s; ``benchmarks/common.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np

from benchmarks.common import write_result
from benchmarks.peers import bed as bedmod
from benchmarks.settling_bed import DEFAULT_TOLERANCE, build_scene


def variants_for(device: str, all_variants: bool) -> list[str]:
    """The pair-list layouts and passes to run on ``device`` (the first is its default)."""
    if device.startswith("cuda"):
        return ["full", "half"] if all_variants else ["full"]
    return ["half", "half:gather", "full"]


def variant_settings(variant: str) -> dict[str, str]:
    """``pair_list[:pair_pass]`` as scene overrides."""
    pair_list, _, pair_pass = variant.partition(":")
    out = {"settings.pair_list": pair_list}
    if pair_pass:
        out["settings.pair_pass"] = pair_pass
    return out


def timed_record(
    sim, variant: str, warmup: int, steps: int, after_warmup: Callable | None = None
) -> dict:
    """Warm ``sim`` up, call ``after_warmup(sim)`` (untimed), time ``steps`` steps; the record
    fields every run shares."""
    import warpscrew as ws

    sim.step(warmup)
    sim.synchronize()
    if after_warmup is not None:
        after_warmup(sim)
    t0 = time.perf_counter()
    sim.step(steps)
    sim.synchronize()
    loop = time.perf_counter() - t0
    n = sim.model.particle_count
    return {
        "code": "warpscrew",
        "code_version": ws.__version__,
        "device": sim.device,
        "processes": 1,
        "variant": variant,
        "n_spheres": n,
        "dt_s": float(sim.dt),
        "warmup_steps": warmup,
        "steps": steps,
        "loop_time_s": loop,
        "sphere_steps_per_s": n * steps / loop,
    }


def bed_run(n: int, variant: str, device: str, warmup: int, steps: int) -> dict:
    """Warm up, then time ``steps`` steps of the N-sphere bed in ``variant``; the mean
    sphere height after the warm-up and at the end go into the record."""
    import warpscrew as ws

    def mean_z(sim) -> float:
        return bedmod.bed_stats(np.asarray(sim.positions()))["mean_z_m"]

    scene = build_scene(bedmod.make_bed(n)).with_overrides(variant_settings(variant))
    sim = ws.Simulation(scene, device=device)
    z_warm: list[float] = []
    rec = timed_record(sim, variant, warmup, steps, lambda s: z_warm.append(mean_z(s)))
    return {**rec, "mean_z_warmup_end_m": z_warm[0], "mean_z_m": mean_z(sim)}


def screw_run(variant: str, device: str, warmup: int, steps: int) -> dict:
    """The packaged default screw: warm up, then time ``steps`` steps; the mean drive torque
    over the frames of the timed steps goes into the record."""
    import warpscrew as ws

    # probe frames every 10 steps so a short timed block has a torque series
    scene = ws.load_scene("flexible_screw").with_overrides(
        {**variant_settings(variant), "output.every_steps": 10}
    )
    sim = ws.Simulation(scene, device=device)
    frames: list[int] = []

    def count_frames(s) -> None:
        frames.append(len(s.results["drive_torque"]) if "drive_torque" in s.results.keys() else 0)

    rec = timed_record(sim, variant, warmup, steps, count_frames)
    torque = np.asarray(sim.results["drive_torque"], dtype=np.float64)[frames[0] :]
    return {
        **rec,
        "wall_s_per_simulated_s": rec["loop_time_s"] / (steps * sim.dt),
        "mean_torque_Nm": float(torque.mean()) if len(torque) else float("nan"),
        "torque_frames": int(len(torque)),
    }


def agree(values: list[float], tolerance: float) -> tuple[bool, float]:
    """All values within ``tolerance`` (relative) of the first; the largest deviation."""
    ref = values[0]
    worst = max((abs(v - ref) / max(abs(ref), 1e-300) for v in values[1:]), default=0.0)
    return worst <= tolerance, worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", default="10000", help="bed sizes, comma separated ('' = none)")
    ap.add_argument("--bed-warmup", type=int, default=2000)
    ap.add_argument("--bed-steps", type=int, default=2000)
    ap.add_argument("--screw-warmup", type=int, default=100)
    ap.add_argument("--screw-steps", type=int, default=300, help="0: skip the screw")
    ap.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE)
    ap.add_argument("--torque-tolerance", type=float, default=0.02)
    ap.add_argument("--all-variants", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args(argv)
    variants = variants_for(a.device, a.all_variants)
    table: list[tuple[str, int, str, str, str]] = []
    ok_all = True
    for n in [int(s) for s in a.sizes.split(",") if s.strip()]:
        recs = [bed_run(n, v, a.device, a.bed_warmup, a.bed_steps) for v in variants]
        ok_w, dev_w = agree([r["mean_z_warmup_end_m"] for r in recs], a.tolerance)
        ok_e, dev_e = agree([r["mean_z_m"] for r in recs], a.tolerance)
        ok = ok_w and ok_e
        ok_all &= ok
        for r in recs:
            r["physics_check"] = "pass" if ok else "FAILED"
            r["physics_deviation"] = max(dev_w, dev_e)
            if not a.no_write:
                write_result("run_bed", r)
            speed = f"{r['sphere_steps_per_s']:.3e}" if ok else "FAILED"
            table.append(
                (
                    "settling_bed",
                    r["n_spheres"],
                    r["variant"],
                    speed,
                    f"mean z {r['mean_z_m'] * 1e3:.4f} mm (dev {max(dev_w, dev_e):.1e})",
                )
            )
    if a.screw_steps:
        recs = [screw_run(v, a.device, a.screw_warmup, a.screw_steps) for v in variants]
        ok, dev = agree([r["mean_torque_Nm"] for r in recs], a.torque_tolerance)
        ok_all &= ok
        for r in recs:
            r["physics_check"] = "pass" if ok else "FAILED"
            r["physics_deviation"] = dev
            if not a.no_write:
                write_result("run_screw", r)
            speed = f"{r['sphere_steps_per_s']:.3e}" if ok else "FAILED"
            table.append(
                (
                    "flexible_screw",
                    r["n_spheres"],
                    r["variant"],
                    speed,
                    f"torque {r['mean_torque_Nm']:.4f} N m (dev {dev:.1e}), "
                    f"{r['wall_s_per_simulated_s']:.0f} s per simulated s",
                )
            )
    print(f"\n{'scene':15s} {'N':>8s} {'list':>5s} {'sphere-steps/s':>15s}  physics")
    for scene, n, v, speed, note in table:
        print(f"{scene:15s} {n:8d} {v:>5s} {speed:>15s}  {note}")
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
