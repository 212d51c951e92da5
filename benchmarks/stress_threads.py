"""Stress of the CPU thread path: the graph and thread tests, repeated, and a crash count.

    python -m benchmarks.stress_threads                    # 20 repeats + the pattern runs
    python -m benchmarks.stress_threads --repeats 8 --pattern-iterations 0
    python -m benchmarks.stress_threads --only pattern --pattern-iterations 2000
    python -m benchmarks.stress_threads --only hammer

Not part of the default test run. It repeats tests/verification/test_step_graphs.py and
tests/verification/test_threads.py ``--repeats`` times in all (default 20), spread over
``WARPSCREW_THREADS`` 1, 2, 4 and 8 (the thread count of every Simulation those tests build
without naming one) and over fresh processes (one ``python -X faulthandler -m pytest`` each)
and one process (a child that runs ``pytest.main`` several times in a row, so that objects of
earlier repeats are collected while later ones run, as in the whole suite). A repeat that
ends on a signal (SIGSEGV: return code -11, or 139 through a shell) counts as a crash; one
with failing tests as a failure. A crash inside a one-process series ends that series: its
remaining repeats are counted as not run.

The focused runs (``--pattern-iterations`` per thread count, each in a fresh process) are two.
"hammer": the bare pattern, one thread capturing a graph (and dropping it) while the other
launches (``Launcher.fork``); under the gate the capture is refused, without it Warp crashes in
seconds. "pattern": the path that crashed the suite (docs/concurrency.md), the per-node fibre
advance of a small screw (60 inner steps) forked beside its particle forces (ten evaluations),
its inner-step graph dropped before every fork so that it asks to be captured beside the other
thread's launches each time.

Each child's output goes to ``benchmarks/results/stress_threads_<stamp>/``; the summary (counts,
return codes, the faulthandler stacks of any crash) to ``benchmarks/results/
stress_threads_<stamp>.json`` and the last lines of stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from benchmarks.common import RESULTS_DIR, machine_info, now_iso

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/verification/test_step_graphs.py", "tests/verification/test_threads.py"]
THREADS = (1, 2, 4, 8)

ONE_PROCESS = """
import sys, pytest
codes = []
for k in range({repeats}):
    codes.append(int(pytest.main(["-q", "-p", "no:cacheprovider", *{tests!r}])))
    print("STRESS_REPEAT", k, codes[-1], flush=True)
sys.exit(max(codes))
"""

PATTERN = """
import os, sys
os.environ["WARPSCREW_CPU_GRAPHS"] = "1"
sys.path.insert(0, "tests/verification")
import warpscrew as ws
from test_step_graphs import small_screw

sim = ws.Simulation(small_screw(True, "per_node"), threads={threads}, check_interval=16)
sim.launcher.min_chunk = 1
sim.step(200)  # every kernel loaded, particles in contact
fs = sim.fibres.system
h = next(iter(fs._graphs_seen))[0]
key = (h, 60)  # 60 inner steps (180 launches) in one capture: a long window
fs._graphs_seen.add(key)


def forces():
    for _ in range(10):  # the wall and pair launches, beside the whole capture
        sim._particle_forces()


for _ in range({iterations}):
    fs._graphs.clear()  # the next advance asks to capture its inner steps again
    if sim.launcher.threads > 1:
        sim.launcher.fork(lambda: fs._advance_per_node(*key), forces)
    else:
        fs._advance_per_node(*key)
        forces()
print("STRESS_PATTERN_DONE", {iterations}, flush=True)
"""


HAMMER = """
import warp as wp
import warpscrew.parallel as par

# the bare pattern under the gate: one thread captures (and drops the graph) while the other
# launches. Where warpscrew has no gate (before docs/concurrency.md), Warp's own capture
capture = getattr(par, "ScopedCapture", None) or (
    lambda device: wp.ScopedCapture(device=device, force_module_load=False)
)
refused_error = getattr(par, "CaptureRefused", ())


@wp.kernel
def axpy(x: wp.array(dtype=float), a: float, y: wp.array(dtype=float), first: int):
    i = wp.tid() + first
    y[i] = y[i] * a + x[i]


launcher = par.Launcher("cpu", {threads})
n = 64
xs = [wp.zeros(n, dtype=float, device="cpu") for _ in range(100)]
y, z = wp.zeros(n, dtype=float, device="cpu"), wp.zeros(n, dtype=float, device="cpu")
wp.load_module(axpy.module, device="cpu")
refused = 0


def aside():
    global refused
    try:
        with capture("cpu"):
            for x in xs[:50]:
                wp.launch(axpy, n, inputs=[x, 1.0, y, 0], device="cpu")
    except refused_error:
        refused += 1


def main():
    for x in xs:
        launcher.run(axpy, n, [x, 1.0, z, 0])


for _ in range({iterations}):
    if launcher.threads > 1:
        launcher.fork(aside, main)
    else:
        aside()
        main()
print("STRESS_HAMMER_DONE", {iterations}, "refused", refused, flush=True)
"""


def _run(cmd: list[str], env: dict, log: Path, timeout: float) -> tuple[int | None, float]:
    start = time.perf_counter()
    with open(log, "w") as out:
        try:
            rc = subprocess.run(
                cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, timeout=timeout
            ).returncode
        except subprocess.TimeoutExpired:
            rc = None
    return rc, time.perf_counter() - start


def _crashed(rc: int | None) -> bool:
    """A run ended by a signal (negative code from subprocess, 128 + N through a shell)."""
    return rc is not None and (rc < 0 or rc in (128 + signal.SIGSEGV, 128 + signal.SIGABRT))


def _stack(log: Path) -> str:
    """The faulthandler report of a crashed run (its first 40 lines)."""
    text = log.read_text(errors="replace")
    at = text.find("Fatal Python error")
    return "\n".join(text[at:].splitlines()[:40]) if at >= 0 else ""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="test-file repeats in all")
    parser.add_argument("--pattern-iterations", type=int, default=300)
    parser.add_argument("--only", choices=["tests", "pattern", "hammer"], default=None)
    parser.add_argument("--timeout", type=float, default=900.0, help="per child [s]")
    args = parser.parse_args(argv)

    stamp = now_iso().replace(":", "").replace("-", "").replace("+0000", "Z")
    out_dir = RESULTS_DIR / f"stress_threads_{stamp}"
    out_dir.mkdir(parents=True, exist_ok=True)
    python = sys.executable
    runs: list[dict] = []

    def record(kind: str, threads: int, repeats: int, rc: int | None, wall: float, log: Path):
        entry = {
            "kind": kind,
            "threads": threads,
            "repeats": repeats,
            "rc": rc,
            "crashed": _crashed(rc),
            "timed_out": rc is None,
            "wall_s": round(wall, 1),
            "log": str(log.relative_to(ROOT)),
        }
        if entry["crashed"]:
            entry["stack"] = _stack(log)
        runs.append(entry)
        print(json.dumps({k: v for k, v in entry.items() if k != "stack"}), flush=True)

    if args.only in (None, "tests") and args.repeats > 0:
        # per thread count: fresh processes for about 3/5 of its repeats, one process for the rest
        per = [args.repeats // len(THREADS) + (k < args.repeats % len(THREADS)) for k in range(4)]
        for threads, n in zip(THREADS, per, strict=True):
            env = {**os.environ, "WARPSCREW_THREADS": str(threads), "PYTHONUNBUFFERED": "1"}
            env.pop("WARPSCREW_CPU_GRAPHS", None)
            in_one = n // 2 if n > 1 else 0
            for k in range(n - in_one):
                log = out_dir / f"fresh_t{threads}_{k}.log"
                cmd = [python, "-X", "faulthandler", "-m", "pytest", "-q", "-p", "no:cacheprovider"]
                rc, wall = _run([*cmd, *TESTS], env, log, args.timeout)
                record("fresh", threads, 1, rc, wall, log)
            if in_one:
                log = out_dir / f"one_process_t{threads}.log"
                code = ONE_PROCESS.format(repeats=in_one, tests=TESTS)
                rc, wall = _run([python, "-X", "faulthandler", "-c", code], env, log, args.timeout)
                done = log.read_text(errors="replace").count("STRESS_REPEAT")
                record("one_process", threads, in_one, rc, wall, log)
                runs[-1]["repeats_finished"] = done

    if args.only != "tests" and args.pattern_iterations > 0:
        for name, source in (("pattern", PATTERN), ("hammer", HAMMER)):
            if args.only not in (None, name):
                continue
            for threads in THREADS:
                env = {**os.environ, "PYTHONUNBUFFERED": "1"}
                log = out_dir / f"{name}_t{threads}.log"
                # a file, not ``-c``: Warp reads a kernel's source from its file
                script = out_dir / f"{name}_t{threads}.py"
                script.write_text(
                    textwrap.dedent(
                        source.format(threads=threads, iterations=args.pattern_iterations)
                    )
                )
                cmd = [python, "-X", "faulthandler", str(script)]
                rc, wall = _run(cmd, env, log, args.timeout)
                record(name, threads, args.pattern_iterations, rc, wall, log)

    tests = [r for r in runs if r["kind"] in ("fresh", "one_process")]
    focused = [r for r in runs if r["kind"] in ("pattern", "hammer")]
    summary = {
        "date": now_iso(),
        "bench": "stress_threads",
        **machine_info(),
        "command": " ".join(getattr(sys, "orig_argv", [python, *sys.argv])),
        "test_repeats": sum(r["repeats"] for r in tests),
        "test_crashes": sum(r["crashed"] for r in tests),
        "test_failures": sum((not r["crashed"]) and r["rc"] not in (0, None) for r in tests),
        "test_timeouts": sum(r["timed_out"] for r in tests),
        "pattern_runs": len(focused),
        "pattern_crashes": sum(r["crashed"] for r in focused),
        "pattern_failures": sum((not r["crashed"]) and r["rc"] not in (0, None) for r in focused),
        "runs": runs,
    }
    path = RESULTS_DIR / f"stress_threads_{stamp}.json"
    path.write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"test repeats {summary['test_repeats']}: {summary['test_crashes']} crashed, "
        f"{summary['test_failures']} failed, {summary['test_timeouts']} timed out; "
        f"pattern runs {summary['pattern_runs']}: {summary['pattern_crashes']} crashed, "
        f"{summary['pattern_failures']} failed ({path.relative_to(ROOT)})"
    )
    return 1 if summary["test_crashes"] or summary["pattern_crashes"] else 0


if __name__ == "__main__":
    sys.exit(main())
