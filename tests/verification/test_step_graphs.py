"""Whole steps replayed from captured graphs (``Simulation._step_graphed``, cuda_graphs).

On CUDA, steps between host checks are captured once and replayed; the host bookkeeping of a
step (check countdown, step counter, the fibre coupling's spring-buffer parity, the fibre
torque counter) is repeated by hand on every replay. Warp captures CPU launches too, so with
WARPSCREW_CPU_GRAPHS=1 the same capture and replay logic runs here. A replayed graph runs the
very launches of the step it was captured from, so the reference is exact: positions,
velocities, fibre nodes and every probe series must be bitwise those of the uncaptured run
with the same check interval, through neighbour rebuilds (list arrays alternate between two
sets), a checkpoint and resume.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from test_pair_list import packed_box

import warpscrew as ws
from warpscrew.parallel import SegmentedGraph


@pytest.fixture
def cpu_graphs(monkeypatch):
    monkeypatch.setenv("WARPSCREW_CPU_GRAPHS", "1")


def small_screw(graphs: bool, kernel: str = "per_node") -> ws.Scene:
    """One periodic 20-degree pitch of the default screw, 4 segments, 150 particles."""
    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    return base.with_overrides(
        {
            "screw.length": pitch,
            "screw.fibre_segments": 4,
            "fills.0.count": 150,
            "output.every_steps": 40,
            "settings.fibre_kernel": kernel,
            "settings.cuda_graphs": graphs,
            # the engine's skin, not the packaged 0.8: many rebuilds, each a change of the
            # list arrays the graphs must follow
            "settings.neighbour_skin": 0.3,
        }
    )


def snapshot(sim: ws.Simulation) -> list[np.ndarray]:
    out = [sim.positions(), sim.velocities(), sim.angular_velocities()]
    if sim.fibres is not None:
        fs = sim.fibres.system
        out += [fs.node_position.numpy(), fs.node_orientation.numpy(), fs.node_velocity.numpy()]
    out += [np.asarray(sim.results.series[k]) for k in sorted(sim.results.series)]
    return out


def assert_bitwise(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)  # exact: the replay runs the captured launches


@pytest.mark.parametrize("kernel", ["per_node", "per_block", "per_fibre"])
def test_screw_steps_from_graphs_are_bitwise_the_plain_steps(cpu_graphs, kernel):
    plain = ws.Simulation(small_screw(False, kernel), check_interval=16)
    graphed = ws.Simulation(small_screw(True, kernel), check_interval=16)
    assert not plain._step_graphs_on and graphed._step_graphs_on
    plain.step(1500)
    graphed.step(1500)
    # graphs were replayed through rebuilds: two list-array sets x two spring parities x
    # the two kick-drift variants (the first step of a step() call or after a probe frame
    # has no pending kick, the others fuse the previous step's kick: Simulation.fuse_kicks)
    assert graphed.rebuild_count == plain.rebuild_count > 20
    assert 2 <= len(graphed._step_graphs) <= 8
    assert graphed.step_count == 1500 and graphed.time == plain.time
    assert_bitwise(snapshot(plain), snapshot(graphed))
    assert np.abs(plain.results.series["drive_torque"]).max() > 0.0  # fibres on the wall


@pytest.mark.parametrize("pair_list", ["full", "half"])
def test_bed_steps_from_graphs_are_bitwise_the_plain_steps(cpu_graphs, pair_list):
    # half: the CPU's batched pair pass, whose entry map is reallocated when the settling
    # box's entries outgrow it; the graphs must follow (the map's addresses are in the graph
    # key, else a replay reads freed arrays)
    # (named: "auto" takes the gather pass on hosts whose gathers are slow, cpu_gathers_pay)
    scene = packed_box(pair_list, **({"pair_pass": "batched"} if pair_list == "half" else {}))
    plain = ws.Simulation(scene.with_overrides({"settings.cuda_graphs": False}), check_interval=8)
    graphed = ws.Simulation(scene, check_interval=8)
    assert graphed._step_graphs_on and graphed.fibres is None
    assert graphed.batched_pairs == (pair_list == "half")
    plain.step(400)
    graphed.step(400)
    assert graphed._step_graphs and graphed.rebuild_count == plain.rebuild_count
    assert plain.contact_count() == graphed.contact_count() > 0
    assert_bitwise(snapshot(plain), snapshot(graphed))


def test_graphed_run_resumes_bitwise(cpu_graphs, tmp_path):
    whole = ws.Simulation(small_screw(True), check_interval=16)
    whole.step(600)
    first = ws.Simulation(small_screw(True), check_interval=16)
    first.step(300)
    path = str(tmp_path / "half.ckpt")
    first.save_checkpoint(path)
    second = ws.Simulation.resume(path, check_interval=16)
    assert second._step_graphs_on
    second.step(300)
    assert second.step_count == 600
    for x, y in zip(snapshot(whole)[:6], snapshot(second)[:6], strict=True):
        assert np.array_equal(x, y)  # exact: CPU resume is bitwise, and so are the replays


def test_graphs_stay_off_where_host_logic_runs_between_launches(cpu_graphs):
    # every-step checks, a fixed rebuild interval, fibre-fibre contact (a candidate test and
    # a launch per inner step), the quasi-static solve: no step graphs
    assert not ws.Simulation(small_screw(True), check_interval=1)._step_graphs_on
    fixed = small_screw(True).with_overrides({"settings.rebuild_interval": 10})
    assert not ws.Simulation(fixed, check_interval=16)._step_graphs_on
    per_fibre = small_screw(True, "per_fibre")
    assert ws.Simulation(per_fibre, check_interval=16)._step_graphs_on  # one launch: graphed
    contact = per_fibre.with_overrides({"settings.fibre_fibre_contact": True})
    assert not ws.Simulation(contact, check_interval=16)._step_graphs_on
    static = per_fibre.with_overrides({"settings.fibre_treatment": "quasi_static"})
    assert not ws.Simulation(static, check_interval=16)._step_graphs_on


def test_a_failed_capture_falls_back_to_plain_steps(cpu_graphs, monkeypatch):
    plain = ws.Simulation(small_screw(False), check_interval=16)
    graphed = ws.Simulation(small_screw(True), check_interval=16)

    class Refused:
        def __init__(self, **kwargs):
            pass

        def __enter__(self):
            raise RuntimeError("capture refused (test)")

        def __exit__(self, *exc):
            return False

    # the fibres' own graphs and the step graphs (Launcher.capture, on any thread count)
    monkeypatch.setattr(ws.simulation.wp, "ScopedCapture", Refused)
    monkeypatch.setattr(ws.parallel.Launcher, "capture", lambda self: Refused())
    plain.step(200)
    with pytest.warns(UserWarning, match="capture refused"):
        graphed.step(200)
    assert not graphed._step_graphs_on and not graphed._step_graphs
    assert_bitwise(snapshot(plain), snapshot(graphed))  # exact: the same plain launches


@pytest.mark.parametrize(
    "scene, threads", [("screw", 1), ("bed", 1), ("screw", 2), ("half", 2), ("bed", 2)]
)
def test_lagged_checks_from_graphs_are_bitwise_the_plain_steps(cpu_graphs, scene, threads):
    # the lagged host checks (the CUDA default, and the CPU's where its steps replay graphs):
    # each step's flag record is written inside its graph, and the host's rebuild decisions
    # read it two steps later; replayed, the records and so the decisions and the whole run
    # are bitwise the plain run's. On two threads every launch that may split does (the
    # segmented graphs of parallel.SegmentedCapture, head and tail graphs included).
    if scene == "screw":
        plain_scene, graphed_scene = small_screw(False), small_screw(True)
    else:
        box = packed_box("half" if scene == "half" else "full")
        plain_scene = box.with_overrides({"settings.cuda_graphs": False})
        graphed_scene = box
    plain = ws.Simulation(plain_scene, check_interval=16, threads=threads)
    graphed = ws.Simulation(graphed_scene, check_interval=16, threads=threads)
    plain.lagged_checks = graphed.lagged_checks = True
    if threads > 1:
        plain.launcher.min_chunk = graphed.launcher.min_chunk = 1
    # the screw's bed settles for ~600 steps before the blade stirs it into rebuilds
    for _ in range(5 if scene == "screw" else 3):
        plain.step(300 if scene == "screw" else 100)
        graphed.step(300 if scene == "screw" else 100)
    assert graphed._step_graphs  # steps were replayed from graphs
    assert plain.rebuild_count == graphed.rebuild_count > 1
    if scene == "screw":  # and rebuild steps from a head and a tail graph around the
        # uncaptured rebuild (Simulation._rebuild_step_graphed)
        assert plain.rebuild_count > 20
        parts = {key[0] for key in graphed._step_graphs}
        assert {"step", "head", "tail"} <= parts, parts
    assert plain.stale_list_steps == graphed.stale_list_steps == 0
    assert_bitwise(snapshot(plain), snapshot(graphed))


def test_cpu_runs_replay_step_graphs_by_default(monkeypatch):
    # where a step can be captured, a CPU run on any thread count replays it from a graph
    # with lagged host checks (parallel.cpu_step_graphs_default); an explicit check
    # interval, WARPSCREW_CPU_GRAPHS=0 or a step that cannot be captured keep plain launches
    monkeypatch.delenv("WARPSCREW_CPU_GRAPHS", raising=False)
    box = packed_box("half")
    graphed = ws.Simulation(box, threads=1)
    assert graphed._step_graphs_on and graphed.lagged_checks and graphed.check_interval == 16
    every = ws.Simulation(box, threads=1, check_interval=1)
    assert not every._step_graphs_on and not every.lagged_checks
    two = ws.Simulation(box, threads=2)
    assert two._step_graphs_on and two.lagged_checks and two.check_interval == 16
    # a screw: graphs on one thread; on two the fibres advance beside the particle forces,
    # and in a step graph the two parts are graphs replayed on the two threads
    # (parallel.SegmentedCapture.fork); with every-step checks, plainly
    screw = small_screw(True, "per_fibre")
    assert ws.Simulation(screw, threads=1)._step_graphs_on
    overlapped = ws.Simulation(screw, threads=2)
    plain = ws.Simulation(screw, threads=2, check_interval=1)
    assert overlapped._step_graphs_on and overlapped.check_interval == 16
    assert not plain._step_graphs_on
    submitted: dict[int, list] = {id(overlapped): [], id(plain): []}
    for sim in (overlapped, plain):
        submit, seen = sim.launcher.submit, submitted[id(sim)]

        def spy(fn, *args, _submit=submit, _seen=seen):
            _seen.append(fn)
            return _submit(fn, *args)

        sim.launcher.submit = spy
        sim.step(40)
    # steps 1-39 ran the overlap: plain ones submit the fibre part, replays its graph
    assert len(submitted[id(plain)]) == 39
    assert not any(
        isinstance(getattr(fn, "__self__", None), SegmentedGraph) for fn in submitted[id(plain)]
    )
    replays = [
        fn
        for fn in submitted[id(overlapped)]
        if isinstance(getattr(fn, "__self__", None), SegmentedGraph)
    ]
    assert overlapped._step_graphs and len(replays) > 20 and len(submitted[id(overlapped)]) == 39
    contact = small_screw(True, "per_fibre").with_overrides({"settings.fibre_fibre_contact": True})
    assert not ws.Simulation(contact, threads=1)._step_graphs_on
    monkeypatch.setenv("WARPSCREW_CPU_GRAPHS", "0")
    assert not ws.Simulation(box, threads=1)._step_graphs_on
    for _ in range(4):
        graphed.step(100)
        every.step(100)
        assert graphed.contact_count() == every.contact_count() > 0
    assert graphed._step_graphs and graphed.stale_list_steps == 0
    assert graphed.rebuild_count >= every.rebuild_count  # lagged checks rebuild early
    # rebuilds at other steps only reorder the float32 force sums (as in
    # test_host_checks.py): 400 steps of dense collisions stay within 1e-9 m
    assert np.abs(graphed.positions() - every.positions()).max() < 1e-9  # [m]
    # several threads from now on: the graphs of one thread's launches are dropped and the
    # steps captured again, split launches kept split (parallel.SegmentedCapture)
    graphed.set_threads(2)
    assert graphed._step_graphs_on and not graphed._step_graphs
    graphed.launcher.min_chunk = 1  # split every launch that may split
    graphed.step(50)
    assert graphed._step_graphs and graphed.stale_list_steps == 0
    assert any(
        isinstance(g, ws.parallel.SegmentedGraph) and len(g.parts) > 1
        for g in graphed._step_graphs.values()
    )


@pytest.mark.parametrize("scene", ["half", "full", "screw", "screw_per_fibre"])
def test_two_thread_graphs_are_bitwise_two_thread_plain_steps(cpu_graphs, scene):
    # with several threads a capture cuts its graph at each split launch, which runs on the
    # threads at every replay (parallel.SegmentedCapture). The replay is the same launches
    # over the same ranges as the plain two-thread run, so the reference is exact. The
    # range floor is lowered so that these small scenes split (as 100k spheres would).
    if scene.startswith("screw"):
        base = small_screw(True, "per_fibre" if scene.endswith("per_fibre") else "per_node")
    else:
        base = packed_box(scene)
    plain = ws.Simulation(
        base.with_overrides({"settings.cuda_graphs": False}), threads=2, check_interval=16
    )
    graphed = ws.Simulation(base, threads=2, check_interval=16)
    for sim in (plain, graphed):
        sim.launcher.min_chunk = 1
    assert graphed._step_graphs_on and not plain._step_graphs_on
    steps = 1500 if scene.startswith("screw") else 400
    plain.step(steps)
    graphed.step(steps)
    segmented = [
        g for g in graphed._step_graphs.values() if isinstance(g, ws.parallel.SegmentedGraph)
    ]
    # each graph is cut at its split launches: graphs and host parts both occur
    kinds = {isinstance(p, wp.Graph) for g in segmented for p in g.parts}
    assert kinds == {True, False}
    assert max(len(g.parts) for g in segmented) >= 3  # at least one cut inside a graph
    assert graphed.rebuild_count == plain.rebuild_count > 1
    assert plain.stale_list_steps == graphed.stale_list_steps == 0
    assert_bitwise(snapshot(plain), snapshot(graphed))


def test_one_cpu_thread_default_resumes_bitwise(monkeypatch, tmp_path):
    # the checkpoint keeps the default (not K = 16 as if given) and the lagged checks' plan
    # with its ring of records, so the resumed run rebuilds where the whole run does
    monkeypatch.delenv("WARPSCREW_CPU_GRAPHS", raising=False)
    box = packed_box("half")
    whole = ws.Simulation(box, threads=1)
    whole.step(600)
    first = ws.Simulation(box, threads=1)
    first.step(300)
    path = str(tmp_path / "box.ckpt")
    first.save_checkpoint(path)
    second = ws.Simulation.resume(path, threads=1)
    assert second._step_graphs_on and second.lagged_checks and second.check_interval == 16
    assert second._build_step is not None  # the plan continues: no forced rebuild
    second.step(300)
    assert second.rebuild_count == whole.rebuild_count
    for x, y in zip(snapshot(whole)[:3], snapshot(second)[:3], strict=True):
        assert np.array_equal(x, y)  # exact: the same plan, the same launches
