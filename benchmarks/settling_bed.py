"""Dense settling bed in warpscrew: throughput, checked against the LIGGGHTS 3.8 run of the scene.

    python -m benchmarks.settling_bed --n 10000 --warmup 4000 --steps 6000 --device cpu

Same scene, lattice, jitter and time step as ``benchmarks/peers/settling_bed.in``
(``benchmarks/peers/bed.py`` defines it once). The run does ``warmup`` untimed steps (kernel
compilation and the fall/settling of the bed), then ``steps`` timed ones and reports
``sphere_steps_per_s = N steps / wall time`` (after ``sim.synchronize()``).

Physics check (done before a speed is reported): the mean sphere-centre height after the warm-up
and after the timed block must match the LIGGGHTS record of the same N, warm-up and step counts
(``python -m benchmarks.peers.run_liggghts``) within ``--tolerance`` (default 1 %, relative).
Why 1 %: once settled, the mean height of a bed of N spheres of volume V on a footprint A is
``z_mean = N V / (2 phi A) + O(R)``, so ``dz/z = -dphi/phi``: 1 % in z_mean is 1 % in packing
fraction, i.e. 0.006 at phi ~ 0.57 -- the size of the shift that a changed friction or rolling
law produces, while the round-off chaos between two runs of the same code (LIGGGHTS 1 vs 2 MPI
processes, also reported) is far smaller. A correct Hertz-Mindlin + constant-torque rolling
implementation in float32 should therefore land inside 1 %; a wrong damping, friction or rolling
law should not.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS_DIR, write_result
from benchmarks.peers import bed as bedmod
from benchmarks.peers.run_liggghts import DECK_VERSION

BENCH = "settling_bed"
DEFAULT_TOLERANCE = 0.01


def build_scene(bed: bedmod.Bed):
    """The warpscrew Scene of the bed (public SceneBuilder API)."""
    import warpscrew as ws

    b = ws.SceneBuilder(gravity=(0.0, 0.0, -bedmod.GRAVITY), name="settling_bed")
    b.add_material(
        "bead", youngs_modulus=bedmod.YOUNGS, poisson_ratio=bedmod.POISSON, density=bedmod.DENSITY
    )
    b.set_interaction(
        "bead",
        "bead",
        restitution=bedmod.RESTITUTION,
        friction=bedmod.FRICTION,
        rolling_friction=bedmod.ROLLING_FRICTION,
    )
    b.add_spheres(positions=bed.positions, radii=bedmod.RADIUS, material="bead")
    b.add_box(lo=(0.0, 0.0, 0.0), hi=bed.box_hi, material="bead")  # 5 planes, open top
    b.set_time_step(rayleigh_fraction=bedmod.RAYLEIGH_FRACTION)
    # the LIGGGHTS deck's `neighbor 0.0003 bin`: skin 0.3 R
    b.set_settings(neighbour_skin=bedmod.SKIN / bedmod.RADIUS)
    return b.build()


def run_warpscrew(
    n: int,
    warmup: int,
    steps: int,
    device: str,
    jitter: float = bedmod.JITTER,
    threads: int = 1,
) -> dict:
    """Warm up, time ``steps`` steps; the bed state after each phase goes into the record."""
    import warpscrew as ws

    try:
        simulation_cls = ws.Simulation
    except AttributeError:
        raise SystemExit(
            "warpscrew.Simulation does not exist yet: the warpscrew side of the "
            "settling-bed benchmark cannot run (LIGGGHTS side: "
            "python -m benchmarks.peers.run_liggghts)"
        ) from None
    bed = bedmod.make_bed(n, jitter=jitter)
    t_build = time.perf_counter()
    sim = simulation_cls(build_scene(bed), device=device, threads=threads)
    t_init = time.perf_counter() - t_build
    t0 = time.perf_counter()
    sim.step(warmup)
    sim.synchronize()
    t_warm = time.perf_counter() - t0
    z_warm = bedmod.bed_stats(np.asarray(sim.positions()))["mean_z_m"]
    c0, t0 = time.process_time(), time.perf_counter()
    sim.step(steps)
    sim.synchronize()
    loop = time.perf_counter() - t0
    # CPU kernels run on one thread: a share well below 1 means the host was busy elsewhere
    cpu_share = (time.process_time() - c0) / loop
    stats = bedmod.bed_stats(np.asarray(sim.positions()))
    extra = {}
    if hasattr(sim, "contact_count"):  # pairs once + wall contacts (LIGGGHTS' count: pairs only)
        extra["contacts_incl_walls_end"] = sim.contact_count()
    if hasattr(sim, "kinetic_energy"):
        extra["kinetic_energy_end_J"] = sim.kinetic_energy()
    return {
        "code": "warpscrew",
        "code_version": ws.__version__,
        "device": device,
        "processes": 1,
        "threads": int(sim.threads),
        "n_spheres": bed.n,
        "lattice": list(bed.dims),
        "box_m": list(bed.box_hi),
        "jitter_m": jitter,
        "dt_s": float(sim.dt),
        "dt_expected_s": bedmod.time_step(),
        "warmup_steps": warmup,
        "steps": steps,
        "loop_time_s": loop,
        "cpu_share": cpu_share,
        "warmup_loop_time_s": t_warm,
        "init_time_s": t_init,
        "sphere_steps_per_s": bed.n * steps / loop,
        "mean_z0_m": bed.mean_z0,
        "mean_z_warmup_end_m": z_warm,
        **stats,
        **extra,
    }


def liggghts_references(
    n_spheres: int, warmup: int, steps: int, jitter: float, results_dir: Path = RESULTS_DIR
) -> list[dict]:
    """LIGGGHTS records of the same bed and step counts, newest first."""
    recs = []
    for path in results_dir.glob(f"{BENCH}_liggghts_n{n_spheres}_p*.json"):
        rec = json.loads(path.read_text())
        if (
            rec.get("deck_version") == DECK_VERSION
            and rec.get("warmup_steps") == warmup
            and rec.get("steps") == steps
            and abs(rec.get("jitter_m", -1.0) - jitter) < 1e-12
        ):
            recs.append(rec)
    return sorted(recs, key=lambda r: r["date"], reverse=True)


def check_physics(ws_rec: dict, refs: list[dict], tolerance: float) -> tuple[bool, list[str]]:
    """Same dt (1e-6 relative: float32 parameter storage) and mean z within ``tolerance``."""
    lines: list[str] = []
    if not refs:
        return False, [
            f"no LIGGGHTS record for N={ws_rec['n_spheres']}, warm-up "
            f"{ws_rec['warmup_steps']}, steps {ws_rec['steps']}: run python -m "
            "benchmarks.peers.run_liggghts with the same --n/--warmup/--steps first"
        ]
    ok = True
    ref = next((r for r in refs if r.get("processes") == 1), refs[0])
    dt_rel = abs(ws_rec["dt_s"] / ref["dt_s"] - 1.0)
    lines.append(
        f"dt: warpscrew {ws_rec['dt_s']:.6e} s, LIGGGHTS {ref['dt_s']:.6e} s "
        f"(rel. diff {dt_rel:.1e}, limit 1e-6)"
    )
    ok &= dt_rel <= 1e-6
    for key, label in (("mean_z_warmup_end_m", "after warm-up"), ("mean_z_m", "after timed")):
        z_ws, z_lg = ws_rec[key], ref[key]
        rel = abs(z_ws - z_lg) / z_lg
        others = [r for r in refs if r is not ref]
        spread = max((abs(r[key] - z_lg) / z_lg for r in others), default=None)
        note = "" if spread is None else f"; spread of {len(others) + 1} LIGGGHTS runs {spread:.1e}"
        lines.append(
            f"mean z {label}: warpscrew {z_ws * 1e3:.4f} mm, LIGGGHTS {z_lg * 1e3:.4f} mm, "
            f"rel. diff {rel:.2e} (tolerance {tolerance:.0e}{note})"
        )
        ok &= rel <= tolerance
    key = "coordination_from_positions"
    if key in ws_rec and key in ref:  # information, not a pass criterion
        lines.append(
            f"coordination (pairs from positions, 2 x pairs / N): warpscrew "
            f"{ws_rec[key]:.3f}, LIGGGHTS {ref[key]:.3f}"
        )
    return ok, lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--warmup", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1, help="warpscrew CPU threads (default 1)")
    ap.add_argument("--jitter", type=float, default=bedmod.JITTER)
    ap.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE)
    ap.add_argument(
        "--no-check",
        action="store_true",
        help="report the speed without the LIGGGHTS physics check (development)",
    )
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument(
        "--reference-dir",
        type=Path,
        default=RESULTS_DIR,
        help="where the LIGGGHTS records are (copy them along to a GPU machine)",
    )
    args = ap.parse_args(argv)
    rec = run_warpscrew(args.n, args.warmup, args.steps, args.device, args.jitter, args.threads)
    if not args.no_check:
        refs = liggghts_references(
            rec["n_spheres"], args.warmup, args.steps, args.jitter, args.reference_dir
        )
        ok, lines = check_physics(rec, refs, args.tolerance)
        print("\n".join(lines))
        rec["physics_check"] = "pass" if ok else "fail"
        rec["physics_tolerance"] = args.tolerance
        if refs:
            rec["liggghts_reference"] = refs[0].get("results_file", "")
        if not ok:
            print("physics check FAILED: no speed reported", file=sys.stderr)
            return 1
    else:
        rec["physics_check"] = "skipped"
    print(
        f"{'code':9s} {'device':>8s} {'N':>7s} {'steps':>6s} {'loop s':>8s} "
        f"{'sphere-steps/s':>15s} {'mean z mm':>9s} {'cpu share':>9s}"
    )
    print(
        f"{'warpscrew':9s} {args.device:>8s} {rec['n_spheres']:7d} {rec['steps']:6d} "
        f"{rec['loop_time_s']:8.2f} {rec['sphere_steps_per_s']:15.4e} "
        f"{rec['mean_z_m'] * 1e3:9.4f} {rec['cpu_share']:9.2f}"
    )
    if not args.no_write:
        print(f"results: {write_result(BENCH, rec)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
