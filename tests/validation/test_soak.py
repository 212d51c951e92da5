"""Soak: a long run of the default scene stays finite, keeps every probe frame, checkpoints on
cadence and does not leak memory.

Parametrised by environment variables (the full 10^6 steps take hours on one CPU thread):
``WARPSCREW_SOAK_STEPS`` (default 1_000_000), ``WARPSCREW_SOAK_PARTICLES`` (default: the
scene's fill count), ``WARPSCREW_SOAK_SCENE`` (default ``flexible_screw``),
``WARPSCREW_SOAK_DEVICE`` (default ``cpu``), ``WARPSCREW_SOAK_REPORT`` (a JSON file for the
figures), ``WARPSCREW_SOAK_DIR`` (a folder that outlives the test: the checkpoint lives there,
written every ``WARPSCREW_SOAK_CHECKPOINT_STEPS`` steps, and a later run of the test resumes
from it, so a run longer than one sitting is made in segments; CPU resume is bitwise, so the
segments are one run. Each segment appends its figures to ``segments.jsonl`` there).
docs/reliability.md records the runs actually made.
"""

from __future__ import annotations

import json
import math
import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import warpscrew as ws


def _rss_bytes() -> int:
    """Resident set size now [bytes] (Linux /proc; 0 where unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return 0


def _frames_expected(sim, start: int, warm_end: int, end: int) -> int:
    """Frames of runs from step ``start`` to ``warm_end`` and on to ``end``: step 0 when
    start = 0, every_steps multiples (cadence in steps) or n_k = ceil(k T / dt - 1/2) (in
    time), and both run ends."""
    pr = sim.probes
    if pr.by_steps:
        cadence = set(
            range((start // pr.every_steps + 1) * pr.every_steps, end + 1, pr.every_steps)
        )
    else:
        k0 = math.floor((start + 0.5) * sim.dt / pr.every_time) + 1
        cadence = set()
        while (n := math.ceil(k0 * pr.every_time / sim.dt - 0.5)) <= end:
            cadence.add(n)
            k0 += 1
    ends = {end} | ({warm_end} if warm_end > start else set())
    return len(cadence | ends | ({0} if start == 0 else set()))


@pytest.mark.slow
def test_soak(tmp_path):
    steps = int(os.environ.get("WARPSCREW_SOAK_STEPS", "1000000"))
    scene = ws.load_scene(os.environ.get("WARPSCREW_SOAK_SCENE", "flexible_screw"))
    particles = os.environ.get("WARPSCREW_SOAK_PARTICLES")
    if particles:
        scene = scene.with_overrides({"fills.0.count": particles})
    device = os.environ.get("WARPSCREW_SOAK_DEVICE", "cpu")
    keep = os.environ.get("WARPSCREW_SOAK_DIR")
    folder = Path(keep) if keep else tmp_path
    folder.mkdir(parents=True, exist_ok=True)
    ckpt = folder / "soak.ckpt"
    every_ckpt = int(os.environ.get("WARPSCREW_SOAK_CHECKPOINT_STEPS", "0")) or max(1, steps // 5)
    if keep and ckpt.exists():  # a later segment of the same run
        sim = ws.Simulation.resume(str(ckpt), device=device, scene=scene)
    else:
        sim = ws.Simulation(scene, device=device)
    start_step = sim.step_count
    frames_start = len(sim.results.series.get("time", []))
    assert start_step < steps, f"{ckpt} is already at step {start_step} >= {steps}"
    # warm-up (kernel compilation, first allocations) before the memory baseline
    warm = (
        min(max(1, steps // 10), steps - start_step - 1)
        if start_step == 0
        else min(1000, steps - start_step - 1)
    )
    tracemalloc.start()
    if warm > 0:
        sim.run(duration=warm * sim.dt, checkpoint=str(ckpt), checkpoint_every=every_ckpt * sim.dt)
    heap0, rss0 = tracemalloc.get_traced_memory()[0], _rss_bytes()
    frames0 = len(sim.results.series.get("time", []))
    t0 = time.perf_counter()
    measured = steps - sim.step_count
    sim.run(duration=measured * sim.dt, checkpoint=str(ckpt), checkpoint_every=every_ckpt * sim.dt)
    wall = time.perf_counter() - t0
    heap1, heap_peak = tracemalloc.get_traced_memory()
    rss1 = _rss_bytes()
    tracemalloc.stop()

    assert sim.step_count == steps
    assert np.isfinite(sim.positions()).all() and np.isfinite(sim.velocities()).all()
    if sim.fibres is not None:
        assert np.isfinite(sim.fibre_nodes()).all()
    # none lost: the frames this segment added are t = 0 (a fresh run), the cadence's steps
    # in (start_step, steps] and the ends of its two runs (warpscrew/probes.py)
    frames = len(sim.results.series.get("time", []))
    assert frames - frames_start == _frames_expected(sim, start_step, start_step + warm, steps)
    # the Python heap may grow only by the probe series: frames x keys x (24 B float + 8 B
    # list slot), plus 4 MiB for allocator and interpreter noise; device arrays are fixed-size
    keys = len(sim.results.keys())
    allowed = (frames - frames0) * keys * 32 + 4 * 2**20
    assert heap1 - heap0 <= allowed, (heap1 - heap0, allowed)
    # resident memory likewise: the same allowance plus 64 MiB for Warp/page-cache noise
    if rss0:
        assert rss1 - rss0 <= allowed + 64 * 2**20, (rss1 - rss0, allowed)
    # the last periodic checkpoint is at the last multiple of the cadence and resumes
    back = ws.Simulation.resume(str(ckpt))
    assert back.step_count == (steps // every_ckpt) * every_ckpt
    report = {
        "scene": scene.name,
        "particles": sim.model.particle_count,
        "fibres": 0 if sim.fibres is None else sim.fibres.system.fibre_count,
        "device": sim.device,
        "dt": sim.dt,
        "steps": steps,
        "frames": frames,
        "segment_first_step": start_step,
        "wall_s_after_warmup": wall,
        "steps_after_warmup": measured,
        "ms_per_step": 1e3 * wall / max(measured, 1),
        "heap_growth_bytes": heap1 - heap0,
        "heap_peak_bytes": heap_peak,
        "heap_growth_allowed_bytes": allowed,
        "rss_growth_bytes": rss1 - rss0,
        "rss_end_bytes": rss1,
        "checkpoint_bytes": ckpt.stat().st_size,
        "simulated_s": sim.time,
        "projected_hours_for_1e6_steps": 1e6 * wall / max(measured, 1) / 3600,
    }
    print(json.dumps(report, indent=1))
    if keep:
        with open(folder / "segments.jsonl", "a") as f:
            f.write(json.dumps(report) + "\n")
    out = os.environ.get("WARPSCREW_SOAK_REPORT")
    if out:
        with open(out, "w") as f:
            json.dump(report, f, indent=1)
    assert math.isfinite(wall)
