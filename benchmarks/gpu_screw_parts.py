"""Where the default screw's GPU step goes *in graph mode*: each part of the step captured in a
CUDA graph of its own and replayed ``--replays`` times, so the figures include what a step graph
pays per node (the activity timing of ``gpu_profile`` needs graphs off, and each of its small
kernels then showed 6-9 us, more than a graph node costs). Parts, in step order:

- ``kick_drift``: the particles' kick-drift kernel (with the rebuild test fused in);
- ``fibre_advance``: the fibres' inner steps (``settings.fibre_kernel``) and the torque sum;
- ``particle_forces``: walls and sphere pairs;
- ``coupling``: the particle-fibre candidate upkeep and contact (:meth:`FibreCoupling.couple`);
- ``step``: a whole step (``Simulation.step``, step graphs on), for the sum to be read against.

Two probes of the card's own floor: a graph of one 1-thread kernel (launch cost of a graph),
and of 20 chained 1-thread kernels (cost per graph node). Replaying a part changes the state (the
fibres keep turning), which does not matter to a timing. Prints a table; ``--out`` gets JSON.

    python -m benchmarks.gpu_screw_parts --device cuda:0 --out parts.json
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable


def _replay_ms(wp, device: str, body: Callable[[], None], replays: int) -> float:
    """Mean ms per replay of a graph holding ``body``'s launches (captured after one plain run,
    so every module is loaded)."""
    body()
    wp.synchronize_device(device)
    with wp.ScopedCapture(device=device, force_module_load=False) as capture:
        body()
    graph = capture.graph
    for _ in range(10):
        wp.capture_launch(graph)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(replays):
        wp.capture_launch(graph)
    wp.synchronize_device(device)
    return 1e3 * (time.perf_counter() - t0) / replays


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--replays", type=int, default=1000)
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        help="key=value scene override (e.g. settings.fibre_kernel=per_node)",
    )
    p.add_argument(
        "--conditional",
        action="store_true",
        help="the fibre-list build under a conditional graph node (FibreCoupling."
        "conditional_build_on_cuda; with settings.fibre_candidate_search=all_segments)",
    )
    p.add_argument(
        "--deferred", action="store_true", help="Simulation.lagged_checks off (deferred checks)"
    )
    p.add_argument("--out", default="gpu_screw_parts.json")
    a = p.parse_args()
    import warp as wp
    from warpscrew.kernels.integrate import advance_time

    import warpscrew as ws

    overrides = {"output.every_steps": 10**9}
    for item in a.variant:
        key, value = item.split("=", 1)
        overrides[key] = json.loads(value) if value[:1] in "0123456789-[{tf" else value
    scene = ws.load_scene("flexible_screw").with_overrides(overrides)
    sim = ws.Simulation(scene, device=a.device)
    sim.fibres.conditional_build_on_cuda = a.conditional
    if a.deferred:
        sim.lagged_checks = False
    sim.step(a.warmup)
    sim.synchronize()
    t0 = time.perf_counter()
    sim.step(a.steps)
    sim.synchronize()
    rows: dict = {"step_ms": 1e3 * (time.perf_counter() - t0) / a.steps}
    fib = sim.fibres
    st, md = sim.state, sim.model

    def kick_drift() -> None:
        sim._kick_pending = False
        inputs, outputs = sim._kick_drift_arguments()
        sim.launcher.launch(
            sim._k_kick_drift[False], md.particle_count, inputs=inputs, outputs=outputs
        )

    def fibre_advance() -> None:
        fib.set_carrier_motion(sim)
        fib.system.capturing = True
        try:
            fib.advance(sim)
        finally:
            fib.system.capturing = False

    def one_kernel() -> None:
        wp.launch(advance_time, 1, inputs=[st.time, 0.0], device=a.device)

    def chain() -> None:
        for _ in range(20):
            one_kernel()

    parts = {
        "kick_drift": kick_drift,
        "fibre_advance": fibre_advance,
        "particle_forces": sim._particle_forces,
        "coupling": lambda: fib.couple(sim),
        "graph_of_1_kernel": one_kernel,
        "graph_of_20_kernels": chain,
    }
    for name, body in parts.items():
        rows[f"{name}_ms"] = _replay_ms(wp, a.device, body, a.replays)
    rows["per_graph_node_ms"] = (rows["graph_of_20_kernels_ms"] - rows["graph_of_1_kernel_ms"]) / 19
    rows["device_name"] = str(wp.get_device(a.device).name)
    rows["overrides"] = overrides
    print(f"{'part':<24} {'ms':>8}")
    for key, value in rows.items():
        if key.endswith("_ms"):
            print(f"{key[:-3]:<24} {value:8.4f}")
    print(f"device {rows['device_name']}; overrides {overrides}")
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
