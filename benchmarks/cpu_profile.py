"""Where a step of the peer benchmark's dense bed goes on the CPU, kernel by kernel: the bed
of N spheres settles for ``--warmup`` steps, then ``--steps`` steps run free (the step time)
and ``--steps`` more with every launch timed on the host (on the CPU backend a launch returns
when its kernel is done, so the host time is the kernel time; replayed launches, which bypass
``wp.launch``, are timed through ``wp.Launch.launch``).

    python -m benchmarks.cpu_profile --n 10000 --threads 1
    python -m benchmarks.cpu_profile --scene screw --warmup 300 --steps 200   # the default screw
    python -m benchmarks.cpu_profile --checkpoint late.ckpt --warmup 50 --steps 500  # a saved state
"""

from __future__ import annotations

import argparse
import collections
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=10_000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--warmup", type=int, default=3000)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument(
        "--scene", choices=("bed", "screw"), default="bed",
        help="bed: the peer benchmark's dense bed of --n spheres; screw: the packaged default "
        "scene (flexible fibres, --n ignored)",
    )  # fmt: skip
    p.add_argument(
        "--no-graphs", action="store_true",
        help="settings.cuda_graphs = false: every launch through wp.launch, so each is timed "
        "(replayed CPU graphs are timed as one; the step then carries Python's launch cost)",
    )  # fmt: skip
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scene override (settings.pair_pass=gather, ...); with --checkpoint, execution "
        "settings only",
    )
    p.add_argument(
        "--checkpoint", default=None,
        help="resume this checkpoint (warpscrew run --checkpoint-every, Simulation."
        "save_checkpoint) instead of building --scene: profiles a settled state",
    )  # fmt: skip
    a = p.parse_args()
    import warp as wp

    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.common import write_result
    from benchmarks.peers import bed as bedmod

    over = {}
    for item in a.set:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE")
        over[key] = value
    if a.no_graphs:
        over["settings.cuda_graphs"] = False
    if a.checkpoint is not None:
        scene = None
    elif a.scene == "screw":
        from warpscrew.cli import DEFAULT_SCENE

        scene = ws.load_scene(DEFAULT_SCENE).with_overrides({"output.every_steps": 10**9})
    else:
        scene = sb.build_scene(bedmod.make_bed(a.n)).with_overrides({"output.every_steps": 10**9})
    if a.checkpoint is not None:
        sim = ws.Simulation.resume(a.checkpoint, device="cpu", threads=a.threads)
        if over:  # execution settings: resume replaces the saved ones with them
            scene = sim.scene.with_overrides(over)
            sim = ws.Simulation.resume(a.checkpoint, "cpu", scene=scene, threads=a.threads)
    else:
        sim = ws.Simulation(scene.with_overrides(over), device="cpu", threads=a.threads)
    sim.step(a.warmup)
    t0 = time.perf_counter()
    sim.step(a.steps)
    free = time.perf_counter() - t0
    acc: dict[str, float] = collections.defaultdict(float)
    launch, replay = wp.launch, wp.Launch.launch

    def timed_launch(kernel, *args, **kw):
        t = time.perf_counter()
        out = launch(kernel, *args, **kw)
        acc[kernel.key] += time.perf_counter() - t
        return out

    def timed_replay(self, *args, **kw):
        t = time.perf_counter()
        out = replay(self, *args, **kw)
        acc[self.kernel.key] += time.perf_counter() - t
        return out

    wp.launch, wp.Launch.launch = timed_launch, timed_replay
    try:
        t0 = time.perf_counter()
        sim.step(a.steps)
        timed = time.perf_counter() - t0
    finally:
        wp.launch, wp.Launch.launch = launch, replay
    kernels = {k: 1e3 * v / a.steps for k, v in sorted(acc.items(), key=lambda kv: -kv[1])}
    n = sim.model.particle_count
    print(
        f"{n} spheres, {a.threads} thread(s): step {1e3 * free / a.steps:.3f} ms "
        f"({n * a.steps / free:.3e} sphere-steps/s), {sim.contact_count() / n:.2f} contacts "
        f"and {sim.state.neighbour_count.numpy().mean():.2f} list entries per sphere"
    )
    print(f"timed step {1e3 * timed / a.steps:.3f} ms, kernels {sum(kernels.values()):.3f} ms")
    for k, v in kernels.items():
        print(f"{v:8.3f} ms/step  {k}")
    write_result(
        "cpu_profile",
        {
            "code": "warpscrew",
            "scene": a.scene,
            "device": "cpu",
            "threads": a.threads,
            "n_spheres": n,
            "dt_s": sim.dt,
            "steps": a.steps,
            "warmup": a.warmup,
            "sphere_steps_per_s": n * a.steps / free,
            "step_ms": 1e3 * free / a.steps,
            "kernel_ms_per_step": kernels,
            "contacts_per_sphere": sim.contact_count() / n,
        },
    )


if __name__ == "__main__":
    main()
