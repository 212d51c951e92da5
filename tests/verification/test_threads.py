"""Several CPU threads (warpscrew/parallel.py) compute the same physics as one.

Each thread takes a contiguous range of particles (or fibres); kernels that scatter (the half
neighbour list, particle-fibre reactions on fibre nodes) write into per-range arrays summed
after, so only the order of float32 sums differs from one thread. The tests force splits on
small scenes by lowering the launcher's range floor (``launcher.min_chunk``).
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
import warp as wp
from screw_pitch import screw_pitch
from test_pair_list import packed_box

import warpscrew as ws
from warpscrew.parallel import Launcher, resolve_threads


def split(sim: ws.Simulation, threads: int) -> ws.Simulation:
    """Give ``sim`` a launcher of ``threads`` threads that splits every launch."""
    sim.launcher = Launcher(sim.device, threads)
    sim.launcher.min_chunk = 1
    if sim.fibres is not None:
        sim.fibres.system.launcher = sim.launcher
    return sim


def test_chunks_cover_every_index_once() -> None:
    launcher = Launcher("cpu", 3)
    launcher.min_chunk = 1
    for dim in (1, 2, 3, 10, 1001):
        parts = launcher.chunks(dim)
        covered = [i for first, count in parts for i in range(first, first + count)]
        assert covered == list(range(dim))  # contiguous, disjoint, complete
        assert len(parts) == min(3, dim)


@pytest.mark.parametrize("pair_list", ["half", "full"])
def test_two_threads_match_one_on_a_dense_packing(pair_list: str) -> None:
    one = ws.Simulation(packed_box(pair_list), threads=1)
    two = split(ws.Simulation(packed_box(pair_list)), 2)
    assert two.launcher.ranges(one.model.particle_count) == 2
    for _ in range(4):
        one.step(100)
        two.step(100)
        assert one.contact_count() == two.contact_count() > 0
    # only the order of the float32 force sums differs (the half list's second range adds its
    # scattered loads after the first's): as for half vs full lists, 400 steps of dense
    # collisions stay within 1e-6 of a radius
    assert np.abs(one.positions() - two.positions()).max() < 1e-9  # [m]
    dv = np.abs(one.velocities() - two.velocities()).max()
    assert dv < 1e-4 * np.abs(one.velocities()).max()


def test_two_thread_runs_are_bitwise_repeatable() -> None:
    a = split(ws.Simulation(packed_box("half")), 2)
    b = split(ws.Simulation(packed_box("half")), 2)
    a.step(200)
    b.step(200)
    assert np.array_equal(a.positions(), b.positions())


def test_walls_beside_the_pair_ranges_are_bitwise_the_split_walls() -> None:
    """Below the wall kernel's split size the wall kernel runs on the calling thread while the
    other thread takes its pair range (Launcher.launch_each before_first). Both kernels gather
    or write per-range buffers, so this is bitwise the path that splits both."""
    both_split = split(ws.Simulation(packed_box("half")), 2)
    beside = ws.Simulation(packed_box("half"), threads=2)
    beside.pair_split_floor = 1  # pairs split, walls (32768) not
    n = beside.model.particle_count
    assert beside.launcher.ranges(n) == 1 and beside.launcher.ranges(n, 1) == 2
    calls = []
    each = beside.launcher.launch_each

    def spy(kernel, dim, args, min_chunk=32768, before_first=None, block_dim=None):
        calls.append(before_first is not None)
        return each(kernel, dim, args, min_chunk, before_first, block_dim)

    beside.launcher.launch_each = spy
    both_split.step(200)
    beside.step(200)
    assert any(calls) and len(beside._scatter) == 1  # the overlap ran, pairs in 2 ranges
    assert beside.contact_count() == both_split.contact_count() > 0
    assert np.array_equal(beside.positions(), both_split.positions())  # exact (docstring)
    assert np.array_equal(beside.velocities(), both_split.velocities())


def test_screw_with_fibres_on_two_threads() -> None:
    """Particle-fibre contact scatters reactions onto fibre nodes: per-range node arrays.
    Over 250 steps of a screw section filling with 1000 particles (fibre contacts from step
    ~100 on) the drive torque and the fibre nodes agree with one thread up to float32 sum
    order."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 10}
    )
    one = ws.Simulation(scene, threads=1)
    two = split(ws.Simulation(scene), 2)
    one.step(250)
    two.step(250)
    assert one.contact_count() == two.contact_count() > 0
    loads = [np.abs(s.fibres.system.node_external_force.numpy()).sum() for s in (one, two)]
    assert loads[0] > 0.0  # particles press on fibres: the scattered path is exercised
    assert loads[1] == pytest.approx(loads[0], rel=1e-5)
    t1 = np.asarray(one.results["drive_torque"])
    t2 = np.asarray(two.results["drive_torque"])
    assert np.abs(t1 - t2).max() < 1e-5 * np.abs(t1).max()
    assert np.abs(one.fibre_nodes() - two.fibre_nodes()).max() < 1e-9  # [m]
    assert np.abs(one.positions() - two.positions()).max() < 1e-9  # [m]


def test_thread_count_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ws.SceneError, match="threads"):
        resolve_threads("cpu", 0)
    monkeypatch.setenv("WARPSCREW_THREADS", "two")
    with pytest.raises(ws.SceneError, match="WARPSCREW_THREADS"):
        resolve_threads("cpu", None)
    monkeypatch.setenv("WARPSCREW_THREADS", "3")
    assert resolve_threads("cpu", None) == 3


def test_fibre_advance_beside_the_particle_forces_is_bitwise() -> None:
    """Two threads on a screw too small to split any launch: the only parallel work is the
    fibre part (the advance, then the coupling: couple_beside_pairs) on a second thread
    beside the wall and pair forces (Simulation._overlap_fibres; from step graphs where CPU
    graphs are on). They write disjoint arrays, so the run is bitwise the one-thread run."""
    scene = screw_pitch()
    one = ws.Simulation(scene, threads=1)
    two = ws.Simulation(scene, threads=2)
    assert two.launcher.ranges(two.model.particle_count) == 1  # no range split
    one.step(300)
    two.step(300)
    assert two._overlap_fibres() and not one._overlap_fibres()
    for name, a in one.state.arrays().items():
        assert np.array_equal(a.numpy(), getattr(two.state, name).numpy()), name
    assert np.array_equal(one.fibre_nodes(), two.fibre_nodes())
    assert np.array_equal(one.results["drive_torque"], two.results["drive_torque"])


def test_coupling_beside_the_pairs_is_bitwise_the_coupling_after_them() -> None:
    """Two threads, no range split: with couple_beside_pairs the particle-fibre coupling
    follows the fibre advance on the second thread while the main thread forms the wall and
    pair loads, its particle loads set aside and added after the join, once per particle as
    the contact kernel adds them (FibreCoupling.add_particle_loads). The run is bitwise the
    one with the coupling after the join: every state array, the fibre nodes, the torque."""
    # a screw section filling with 1000 particles: fibre contacts from step ~100 on
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 10}
    )
    after, beside = ws.Simulation(scene, threads=2), ws.Simulation(scene, threads=2)
    one = ws.Simulation(scene, threads=1)
    after.couple_beside_pairs = False
    assert beside.couple_beside_pairs  # the default
    assert beside.launcher.ranges(beside.model.particle_count) == 1  # no range split
    for sim in (after, beside, one):
        sim.step(250)
    assert beside._overlap_fibres()
    # the steps replayed from graphs, the two parts as graphs on the two threads
    # (parallel.SegmentedCapture.fork) where CPU graphs are on, as by default
    if one._step_graphs_on:
        assert beside._step_graphs_on and beside._step_graphs
    # the one-thread run, sequential, is the same run
    for name, a in one.state.arrays().items():
        assert np.array_equal(a.numpy(), getattr(beside.state, name).numpy()), name
    assert np.array_equal(one.results["drive_torque"], beside.results["drive_torque"])
    assert beside.fibres._particle_loads and not after.fibres._particle_loads
    # particles touch fibres (their reactions load the nodes): set-aside loads were added
    assert np.abs(beside.fibres.system.node_external_force.numpy()).sum() > 0.0
    # and consumed: add_particle_fibre_loads zeroes the buffers for the next step
    assert not any(np.any(a.numpy()) for a in beside.fibres._particle_loads)
    for name, a in after.state.arrays().items():
        assert np.array_equal(a.numpy(), getattr(beside.state, name).numpy()), name
    assert np.array_equal(after.fibre_nodes(), beside.fibre_nodes())
    assert np.array_equal(after.results["drive_torque"], beside.results["drive_torque"])


def test_a_failed_step_discards_the_set_aside_fibre_loads() -> None:
    """A step that fails after the coupling set its particle loads aside (here the wall and
    pair part raises) must not leave them for the next step's contact kernel to add to."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 10}
    )
    sim = ws.Simulation(scene, threads=2, check_interval=1)  # plain steps
    sim.step(200)
    assert np.abs(sim.fibres.system.node_external_force.numpy()).sum() > 0.0  # in contact
    forces = sim._particle_forces

    def failing(*args, **kwargs):
        forces(*args, **kwargs)
        raise RuntimeError("wall and pair part failed")

    sim._particle_forces = failing
    with pytest.raises(RuntimeError, match="wall and pair part failed"):
        sim.step(1)
    assert sim.fibres._particle_loads
    assert not any(np.any(a.numpy()) for a in sim.fibres._particle_loads)


@wp.kernel
def _scale_add(src: wp.array(dtype=float), factor: float, dst: wp.array(dtype=float), first: int):
    i = wp.tid() + first
    dst[i] = dst[i] * factor + src[i]


def test_a_segmented_capture_replays_split_launches_in_order() -> None:
    # parallel.SegmentedCapture: a launch split over threads becomes a host part between two
    # graphs. Here the capture starts with a split launch, then one plain and one split launch; the
    # empty graphs before the first and after the last are kept (Warp's public API does not
    # tell an empty graph).
    # dst = (((dst * 2 + src) * 3 + src) * 5 + src) per replay, in that order; replaying
    # twice from dst = 1, src = i gives the closed form below.
    launcher = Launcher("cpu", 2)
    n = 2 * ws.parallel.MIN_CHUNK  # two ranges
    src = wp.array(np.arange(n, dtype=np.float32) % 97, device="cpu")
    dst = wp.ones(n, dtype=float, device="cpu")
    wp.load_module(_scale_add.module, device="cpu")
    with launcher.capture() as capture:
        launcher.launch(_scale_add, n, inputs=[src, 2.0], outputs=[dst])
        launcher.run(_scale_add, n, [src, 3.0, dst, 0])  # one range: into a graph
        launcher.launch(_scale_add, n, inputs=[src, 5.0], outputs=[dst])
    assert np.all(dst.numpy() == 1.0)  # nothing runs during a capture
    graph = capture.graph
    kinds = [isinstance(p, wp.Graph) for p in graph.parts]
    # (empty graph), split, graph (the plain launch), split, (empty graph)
    assert kinds == [True, False, True, False, True]
    i = np.arange(n, dtype=np.float64) % 97
    expected = np.ones(n)
    for _ in range(2):
        ws.parallel.replay(graph)
        expected = ((expected * 2 + i) * 3 + i) * 5 + i  # the three launches, in order
        assert np.array_equal(dst.numpy(), expected.astype(np.float32))
    launcher.close()


def test_no_graph_capture_opens_while_another_thread_launches(monkeypatch) -> None:
    """The SIGSEGV of the test suite (docs/concurrency.md): Warp keeps the open CPU capture
    in one process-wide Python variable but records natively per thread, so a capture opened
    on the fibre thread of Launcher.fork while the main thread launched the wall and pair
    kernels had the main thread record into it at the same time (a data race on the
    capture's native state). With CPU graphs on, fibres of the per-node kernel and two
    threads, the fibre system met its inner-step key again on a plain (first-met) step and
    captured it beside the particle forces. Every capture must open on the thread that
    steps the simulation, with no other thread launching."""
    from test_step_graphs import small_screw

    monkeypatch.setenv("WARPSCREW_CPU_GRAPHS", "1")
    opened: list[tuple[str, bool]] = []
    begin = wp.capture_begin

    def spy(*args, **kwargs):
        opened.append((threading.current_thread().name, ws.parallel._gate.beside > 0))
        return begin(*args, **kwargs)

    monkeypatch.setattr(wp, "capture_begin", spy)
    sim = ws.Simulation(small_screw(True, "per_node"), threads=2, check_interval=16)
    sim.launcher.min_chunk = 1
    assert sim.fibres.system.per_node and sim.fibres.system.use_graphs
    sim.step(600)
    assert sim._step_graphs and len(opened) > 10  # steps were captured and replayed
    main = threading.main_thread().name
    # the fibre thread captured nothing; no capture opened while threads launched beside
    assert all(name == main and not beside for name, beside in opened), opened


def test_capture_and_launches_beside_it_refuse_each_other() -> None:
    """What Warp would race on is refused with a clear error instead (parallel._Gate): a
    capture asked for on the fork's other thread while this one launches, and a launch from
    another thread while a capture is open."""
    launcher = Launcher("cpu", 2)
    n = 64
    src = wp.zeros(n, dtype=float, device="cpu")
    dst = wp.zeros(n, dtype=float, device="cpu")
    wp.load_module(_scale_add.module, device="cpu")
    refused: list[str] = []

    def aside() -> None:
        assert not ws.parallel.may_capture()
        try:
            with ws.parallel.ScopedCapture("cpu"):
                pass
        except ws.parallel.CaptureRefused as err:
            refused.append(str(err))

    launcher.fork(aside, lambda: launcher.run(_scale_add, n, [src, 1.0, dst, 0]))
    assert len(refused) == 1 and "docs/concurrency.md" in refused[0]
    assert ws.parallel.may_capture()  # the section closed with the fork

    inside, release = threading.Event(), threading.Event()

    def capture() -> None:
        with ws.parallel.ScopedCapture("cpu"):
            launcher.run(_scale_add, n, [src, 2.0, dst, 0])  # recorded, not run
            inside.set()
            release.wait(10)

    thread = threading.Thread(target=capture)
    thread.start()
    assert inside.wait(10)
    with pytest.raises(ws.parallel.CaptureRefused):
        launcher.run(_scale_add, n, [src, 3.0, dst, 0])
    with pytest.raises(ws.parallel.CaptureRefused):
        launcher.fork(lambda: None, lambda: None)
    release.set()
    thread.join()
    assert np.all(dst.numpy() == 0.0)  # nothing ran: the refused launches and the capture
    launcher.close()
