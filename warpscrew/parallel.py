"""Several CPU threads for one kernel launch.

Warp's CPU backend runs a launch on one thread, but the native call releases the GIL (ctypes),
so launches of disjoint index ranges from several Python threads run on several cores at once
(measured: two launches of a compute-bound kernel, 0.89 s sequential, 0.50 s on two threads, 2
cores; outputs bitwise equal to one launch over the whole range). Handing a launch to another
thread costs about a millisecond on the 2-core VM, so only long launches gain (MIN_CHUNK).

A kernel that takes part declares its first index as its *last input* ``first: int`` and reads
``i = wp.tid() + first``; :meth:`Launcher.launch` appends it. Only kernels whose threads write
nothing but their own index (gather) may be split as they are; a kernel that scatters (atomics
on other indices) must scatter into per-thread buffers (the CPU backend's atomics are plain
read-modify-writes, not atomic across threads).

Results do not depend on the thread count for gather kernels; the chunk boundaries are fixed
by (dim, threads), so a run is bitwise repeatable for a given thread count.

What may run at once and what is serialized is written down in docs/concurrency.md. In short:
Warp's open CPU graph capture is one per process in Python (the capture that ``wp.launch``
records into) but per thread in its C++ runtime, so a launch from another thread while one
thread captures records into that capture from the wrong thread: a data race on the capture's
native state (SIGSEGV in ``wp_apic_register_cpu_kernel``). So a capture opens only while no
other thread launches (:func:`capture_section`, refused inside :func:`launching_beside`), and
threads launch beside each other only while no capture is open; module loads are serialized
(:data:`_module_lock`). This module uses Warp's public API only.
"""

from __future__ import annotations

import functools
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor, wait
from contextlib import contextmanager
from typing import Any

import warp as wp

from .errors import SceneError

# below this many indices per thread a split costs more than it saves. Measured on a 2-vCPU VM
# (benchmarks/threads.py, nothing else running): with plain wp.launch calls per range, 2
# threads ran the 10k settling bed at 0.74x and the 5k bed at 0.39x of one thread, the default
# screw (100 fibres, 10k particles) at 1.02x, but the 100k bed at 1.31x (loose) and 1.57x
# (settled, benchmarks/peers/compare.py): split only ranges of >= 32768 particles (fibres:
# >= 512). With each range replaying its own recorded launch, splitting every particle kernel
# of the 10k bed (MIN_CHUNK 4096) still ran it no faster than splitting the pair kernel alone
# (PAIR_MIN_CHUNK): 2.81e6/2.60e6 against 2.97e6/2.90e6 sphere-steps/s (peers.compare
# --threads 2), so the memory-bound kernels keep this floor
MIN_CHUNK = 32768
# the sphere-pair kernel is compute-bound (~200 ns per sphere on the dense bed), so it pays the
# handoff from this many spheres per range. On the 10k dense bed (benchmarks/threads.py,
# split launches replayed): splitting the pair kernel alone ran it 1.55x faster (2.25 ->
# 1.45 ms), while the memory-bound kicks gained nothing (0.36 -> 0.36 ms) and a 10k-element
# add lost (70 -> 170 us): the handoff costs ~50-100 us and the VM's two vCPUs share memory
# bandwidth. Used only where the second core is free (not beside the fibre overlap).
# With the batched pair pass (about twice as fast per sphere) and CPU step graphs on both
# threads (settled dense beds of benchmarks/peers/bed.py, 2 threads, ms/step, median of
# 3 x 300-500 steps, split at 4096 against never): 10k 1.386-1.446 vs
# 1.096-1.100 (the split loses 1.3x: its handoff, the scatter buffers' zeroing and their
# sum cost more than half the pair pass), 20k 2.25-2.31 vs 2.30-3.26 (even), 30k 3.58 vs
# 3.71, 100k 14.4 vs 19.6 (the split wins 1.36x). So ranges of >= 10240 spheres: the 10k bed
# runs on one thread from its graphs; from about 20 000 spheres the pairs split (20 225 with
# the batched pass, whose ranges are whole blocks of 256 spheres).
PAIR_MIN_CHUNK = 10240


def available_cores() -> int:
    """CPU cores this process may run on (affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def resolve_threads(device: str, threads: int | None) -> int:
    """The thread count for ``device``: 1 on CUDA; on the CPU ``threads``, else the
    environment's ``WARPSCREW_THREADS``, else every available core (capped at 8)."""
    if wp.get_device(device).is_cuda:
        return 1
    source = "threads"
    if threads is None:
        env = os.environ.get("WARPSCREW_THREADS")
        if env is None:
            return min(available_cores(), 8)
        source = "WARPSCREW_THREADS"
        try:
            threads = int(env)
        except ValueError:
            raise SceneError("environment", source, env, "a whole number >= 1") from None
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise SceneError("Simulation", source, threads, "a whole number >= 1")
    return threads


#: recorded launches a Launcher keeps (least recently used dropped first); each holds its
#: arrays, so the cap also bounds the memory kept alive by superseded arrays
REPLAY_RECORDS = 128


def _is_struct(value: Any) -> bool:
    return wp.types.is_struct(value)


class CaptureRefused(RuntimeError):
    """A graph capture asked for while other threads launch Warp work, or work on several
    threads asked for while a capture is open (docs/concurrency.md)."""


class _Gate:
    """The process-wide record of Warp work on several threads and of the open graph capture.

    Warp keeps the open CPU capture in one process-wide Python variable (every thread's
    ``wp.launch`` records into it) while its C++ runtime records only the capturing thread's
    launches; a second thread launching during a capture therefore mutates the capture's native
    state at the same time as the capturing thread (heap corruption, SIGSEGV). The gate makes
    the two exclusive: :func:`launching_beside` counts the sections in which threads launch
    beside each other, :func:`capture_section` the open capture (one thread, nestable). Neither
    waits for the other (a capture waiting for threads that wait for it would deadlock): the
    one that comes second is refused with :class:`CaptureRefused`."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.beside = 0  # sections with several threads launching, in flight
        self.owner: int | None = None  # the thread holding the open capture
        self.depth = 0  # nested capture sections of the owner


_gate = _Gate()
#: Warp's module load (codegen, compile, LLVM load) is not guarded against two threads loading
#: at once; a launcher loads every kernel under this lock before its first launch
_module_lock = threading.RLock()


@contextmanager
def launching_beside() -> Iterator[None]:
    """A section in which this thread and others launch Warp work at once; refused while a
    graph capture is open on any thread."""
    with _gate.lock:
        if _gate.owner is not None:
            raise CaptureRefused(
                "Warp work on several threads was asked for while a graph capture is open "
                "(docs/concurrency.md)"
            )
        _gate.beside += 1
    try:
        yield
    finally:
        with _gate.lock:
            _gate.beside -= 1


def may_capture() -> bool:
    """Whether a graph capture may open now on this thread: no other thread launches and no
    other thread captures."""
    return _gate.beside == 0 and _gate.owner in (None, threading.get_ident())


@contextmanager
def capture_section() -> Iterator[None]:
    """Hold the right to capture: refused (:class:`CaptureRefused`) while other threads launch
    (:func:`launching_beside`) or another thread captures; nestable on one thread."""
    me = threading.get_ident()
    with _gate.lock:
        if _gate.beside or _gate.owner not in (None, me):
            raise CaptureRefused(
                "a graph capture was asked for while other threads launch Warp work "
                "(docs/concurrency.md)"
            )
        _gate.owner = me
        _gate.depth += 1
    try:
        yield
    finally:
        with _gate.lock:
            _gate.depth -= 1
            if _gate.depth == 0:
                _gate.owner = None


class ScopedCapture:
    """``wp.ScopedCapture`` inside :func:`capture_section`: the graph (``graph`` after the
    context) of the launches made inside it on this thread, refused while other threads
    launch. Every capture warpscrew opens goes through this class or
    :class:`SegmentedCapture`."""

    def __init__(self, device: Any) -> None:
        self.device = device
        self.graph: Any = None
        self._section: Any = None
        self._scope: Any = None

    def __enter__(self) -> ScopedCapture:
        section = capture_section()
        section.__enter__()
        try:
            scope = wp.ScopedCapture(device=self.device, force_module_load=False)
            scope.__enter__()
        except BaseException:
            section.__exit__(None, None, None)
            raise
        self._section, self._scope = section, scope
        return self

    def __exit__(self, exc_type: Any, exc: Any, traceback: Any) -> Any:
        try:
            return self._scope.__exit__(exc_type, exc, traceback)
        finally:
            self.graph = self._scope.graph
            self._section.__exit__(None, None, None)


def _capturing_here(device: Any) -> bool:
    """Whether this thread captures (a split launch or a fork is then recorded in order on
    this thread). A capture on another thread is not this thread's: work on several threads
    is then refused (:func:`launching_beside`), never recorded into it."""
    owner = _gate.owner
    if owner is not None:
        return owner == threading.get_ident()
    return wp.get_device(device).is_capturing  # a capture opened outside warpscrew


def load_kernel(kernel: Any, device: Any) -> None:
    """Load ``kernel``'s module on ``device`` under :data:`_module_lock` (a module is loaded
    by one thread at a time; a loaded one returns at once)."""
    with _module_lock:
        wp.load_module(kernel.module, device=device)


class _Record:
    """A recorded launch and the arguments it was packed from."""

    __slots__ = ("args", "command", "structs")

    def __init__(self, args: list, command: Any) -> None:
        self.args = args
        self.command = command
        self.structs = [k for k, a in enumerate(args) if _is_struct(a)]


def _same_values(old: list, new: list) -> bool:
    """Whether a recorded launch's arguments still hold: the arrays are the same objects
    (the record's key), the other values equal and of the same type; struct arguments are
    re-packed on every replay instead, so they always match here."""
    for a, b in zip(old, new, strict=True):
        if a is b or _is_struct(b):
            continue
        if isinstance(b, wp.array) or type(a) is not type(b):
            return False
        try:
            if not bool(a == b):
                return False
        except (TypeError, ValueError):  # a value without a plain equality: pack it again
            return False
    return True


class Launcher:
    """Launches kernels on ``threads`` CPU threads over fixed, contiguous index ranges.

    ``threads == 1`` (and any CUDA device) is a plain ``wp.launch`` with ``first = 0``."""

    def __init__(self, device: str, threads: int = 1) -> None:
        self.device = device
        self.threads = int(threads)
        self._pool = ThreadPoolExecutor(self.threads - 1) if self.threads > 1 else None
        self._task: ThreadPoolExecutor | None = None  # Launcher.submit's thread
        # kernels whose module this launcher loaded (id -> kernel: held, so no id is reused)
        self._loaded: dict[int, Any] = {}
        # a floor on every range's size; tests lower it to force splits on small scenes
        self.min_chunk = MIN_CHUNK
        # replay recorded launches (see run); WARPSCREW_LAUNCH_REPLAY=0 turns it off
        self.replay = os.environ.get("WARPSCREW_LAUNCH_REPLAY", "1") != "0"
        self._records: OrderedDict[tuple, _Record] = OrderedDict()
        self._records_lock = threading.Lock()
        self.replayed = 0  # launches replayed (a statistic for tests and benchmarks)
        self.launched = 0  # launches through run(), replayed or not
        self._capture: SegmentedCapture | None = None  # the open segmented capture
        self._no_cut = 0  # depth of no_cuts() contexts (launch_each records splits in order)

    def chunks(self, dim: int, min_chunk: int = MIN_CHUNK) -> list[tuple[int, int]]:
        """The (first, count) ranges a launch of ``dim`` indices is split into (at least
        ``min_chunk`` indices per range)."""
        size = max(1, min(min_chunk, self.min_chunk))
        parts = min(self.threads, max(1, dim // size))
        bounds = [dim * k // parts for k in range(parts + 1)]
        return [(bounds[k], bounds[k + 1] - bounds[k]) for k in range(parts)]

    def launch(
        self,
        kernel: Any,
        dim: int,
        inputs: list,
        outputs: list | None = None,
        min_chunk: int = MIN_CHUNK,
        block_dim: int | None = None,
    ) -> None:
        """``kernel`` over indices 0..dim-1; ``first`` is appended as its last argument, after
        ``outputs``. Ranges of at least ``min_chunk`` indices (lower it for kernels with much
        work per index); ``block_dim``: CUDA threads per block (None: Warp's default)."""
        args = [*inputs, *(outputs or [])]
        self.launch_each(kernel, dim, lambda _chunk: args, min_chunk, block_dim=block_dim)

    def launch_each(
        self,
        kernel: Any,
        dim: int,
        args: Callable[[int], list],
        min_chunk: int = MIN_CHUNK,
        before_first: Callable[[], None] | None = None,
        block_dim: int | None = None,
    ) -> int:
        """Like :meth:`launch`, with the arguments of range k given by ``args(k)`` (kernels that
        scatter write into per-range buffers); returns the number of ranges used.
        ``before_first``: work the calling thread does after handing ranges k > 0 to the
        other threads and before it runs range 0 (it must not touch what those ranges read
        or write); without a split it simply runs first."""
        parts = self.chunks(dim, min_chunk) if self._pool is not None else [(0, dim)]
        if len(parts) == 1:
            if before_first is not None:
                before_first()
            self.run(kernel, dim, [*args(0), 0], block_dim)
            return 1
        self._load(kernel)  # compile once, before threads race to do it
        ranges = [(count, [*args(k), first]) for k, (first, count) in enumerate(parts)]
        if self._capture is not None and not self._no_cut:
            # a segmented capture (Launcher.capture): the split launch runs on the threads
            # between two graphs, on every replay; ``before_first`` then runs at each replay
            # too, so the arguments it forms are those of the replay
            self._capture.cut(lambda: self._launch_ranges(kernel, ranges, before_first))
        elif _capturing_here(self.device):
            # a plain graph, or a part of a segmented one that must not be cut (no_cuts),
            # records launches in the order they are made and replays them on one thread:
            # the ranges are recorded one after another from this thread (pool threads
            # launching at once would record out of order, or not at all)
            if before_first is not None:
                before_first()
            for k, (count, range_args) in enumerate(ranges):
                self.run(kernel, count, range_args, block_dim, k)
        else:
            self._launch_ranges(kernel, ranges, before_first)
        return len(parts)

    def _launch_ranges(
        self, kernel: Any, ranges: list[tuple[int, list]], before_first: Callable[[], None] | None
    ) -> None:
        """Range k > 0 of ``ranges`` ((count, arguments) each) on the pool, then
        ``before_first`` and range 0 on this thread; waits for all."""
        # each range replays its own recorded launch (``run`` with the range as part of the
        # key): packing a launch's arguments holds the GIL for ~50 us, which the ranges of
        # plain wp.launch calls paid one after the other
        with launching_beside():
            futures = [
                self._pool.submit(self.run, kernel, count, range_args, None, k)
                for k, (count, range_args) in enumerate(ranges)
                if k > 0
            ]
            try:
                if before_first is not None:
                    before_first()
                count, range_args = ranges[0]
                self.run(kernel, count, range_args)
            finally:
                # the section ends only when every range has (even where this thread failed)
                wait(futures)
            for f in futures:
                f.result()  # re-raises a launch error from a worker

    @contextmanager
    def no_cuts(self) -> Iterator[None]:
        """Inside, a segmented capture is not cut at split launches: their ranges are
        recorded in order into the open graph, on one thread. For launches inside a
        conditional graph node (``wp.capture_if``), whose body a cut would move out of the
        condition."""
        self._no_cut += 1
        try:
            yield
        finally:
            self._no_cut -= 1

    def capture(self) -> Any:
        """A context that captures the launches made inside it into a graph (its ``graph``
        after the context; replay with :func:`replay`). With several threads this is a
        :class:`SegmentedCapture`, which keeps split launches on the threads; otherwise
        ``wp.ScopedCapture``."""
        if self._pool is None:
            return ScopedCapture(self.device)
        return SegmentedCapture(self)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` on a worker thread (task parallelism: work on disjoint arrays
        beside the caller's launches); ``.result()`` waits and re-raises its error. Needs
        ``threads > 1``."""
        if self._pool is None:
            raise RuntimeError("Launcher.submit needs threads > 1")
        # its own thread, not the range pool: fn may split its launches over the pool and
        # wait for them, which a pool worker waiting on its own pool would deadlock
        if self._task is None:
            self._task = ThreadPoolExecutor(1)
        return self._task.submit(_beside_caller, fn, args)

    def fork(self, aside: Callable[[], None], main: Callable[[], None]) -> None:
        """``aside()`` on :meth:`submit`'s thread while this thread runs ``main()``; returns
        when both are done (re-raising an error of either). The two must touch disjoint
        arrays, so the result is bitwise ``aside(); main()``. Inside a segmented capture
        each is captured into its own graph, and the replay runs the two graphs on the two
        threads again (:meth:`SegmentedCapture.fork`); inside a plain capture they are
        recorded one after the other."""
        if self._capture is not None and not self._no_cut:
            self._capture.fork(aside, main)
            return
        if self._pool is None or _capturing_here(self.device):
            aside()
            main()
            return
        _fork(self, aside, main)

    def run(
        self, kernel: Any, dim: int, args: list, block_dim: int | None = None, part: int = 0
    ) -> None:
        """``wp.launch(kernel, dim, inputs=args)`` on this device, one range, no ``first``
        appended: replayed from a recorded ``wp.Launch`` when this kernel, dim and these same
        array objects were launched before with equal other values. A replay skips
        wp.launch's argument packing (CPU: 50 -> 13 us per launch, benchmarks/README.md);
        struct arguments are re-packed on every replay, since their fields may change. The
        kernel and its inputs are those of a plain launch, so the results are bitwise the
        same (tests/verification/test_launch_replay.py). ``block_dim``: threads per CUDA block
        (Warp's default when None); ``part``: the index range of a split launch (ranges of
        equal size launch with the same dim and arrays, so each keeps its own record)."""
        self.launched += 1
        owner = _gate.owner
        if owner is not None and owner != threading.get_ident():
            # Warp would record this launch into the other thread's capture (module docstring)
            raise CaptureRefused(
                f"{kernel.key} launched on one thread while another captures a graph "
                "(docs/concurrency.md)"
            )
        if id(kernel) not in self._loaded:
            self._load(kernel)
        if not self.replay or dim == 0:
            wp.launch(kernel, dim, inputs=args, device=self.device, block_dim=block_dim)
            return
        key = (kernel, dim, block_dim, part, *[id(a) for a in args if isinstance(a, wp.array)])
        # the main thread and Launcher.submit's thread launch at once (Simulation.
        # _overlap_fibres): the record table is shared, so its bookkeeping takes a lock;
        # each thread launches its own kernels (different keys), outside the lock
        with self._records_lock:
            rec = self._records.get(key)
            if rec is not None and _same_values(rec.args, args):
                for k in rec.structs:
                    rec.command.set_param_at_index(k, args[k])
                self._records.move_to_end(key)
                self.replayed += 1
            else:
                command = wp.launch(
                    kernel,
                    dim,
                    inputs=args,
                    device=self.device,
                    record_cmd=True,
                    block_dim=block_dim,
                )
                rec = self._records[key] = _Record(list(args), command)
                if len(self._records) > REPLAY_RECORDS:
                    self._records.popitem(last=False)
        rec.command.launch()

    def _load(self, kernel: Any) -> None:
        """Load ``kernel``'s module before its first launch from this launcher, one thread at
        a time (:func:`load_kernel`): a first launch on a worker thread would otherwise load
        (and perhaps compile) the module while other threads launch or load theirs."""
        load_kernel(kernel, self.device)
        self._loaded[id(kernel)] = kernel

    def ranges(self, dim: int, min_chunk: int = MIN_CHUNK) -> int:
        """How many ranges a launch of ``dim`` indices uses."""
        return len(self.chunks(dim, min_chunk)) if self._pool is not None else 1

    def close(self) -> None:
        for pool in (self._pool, self._task):
            if pool is not None:
                pool.shutdown(wait=True)
        self._pool = self._task = None


def _beside_caller(fn: Callable[..., Any], args: tuple) -> Any:
    """``fn(*args)`` on a worker thread, counted as launching beside the caller (no capture
    may open meanwhile: :func:`launching_beside`)."""
    with launching_beside():
        return fn(*args)


def _fork(launcher: Launcher, aside: Callable[[], None], main: Callable[[], None]) -> None:
    """``aside()`` on ``launcher``'s submit thread beside ``main()`` on this one, inside
    :func:`launching_beside`; returns when both are done."""
    with launching_beside():
        _run_beside(launcher.submit(aside), main)


def _run_beside(future: Future, main: Callable[[], None]) -> None:
    """``main()`` on this thread, then wait for ``future``, even when ``main`` fails: then
    its error is raised (chained to the other thread's, if that failed too)."""
    try:
        main()
    except BaseException as main_error:
        try:
            future.result()
        except BaseException as other:
            raise main_error from other
        raise
    future.result()


class SegmentedGraph:
    """A captured launch sequence whose launches split over CPU threads stay split: CPU graphs
    (a graph replays its launches on the calling thread) alternating with host parts that
    launch the split ranges on the threads (:class:`SegmentedCapture`). Between the cuts a
    step pays no per-launch Python; each cut costs one split launch's handoff (a few tens of
    us), as without graphs."""

    def __init__(self, parts: list[Any]) -> None:
        self.parts = parts  # wp.Graph or a callable, in launch order

    def launch(self) -> None:
        for part in self.parts:
            if isinstance(part, wp.Graph):
                wp.capture_launch(part)
            else:
                part()


class SegmentedCapture:
    """Captures the launches made inside it into a :class:`SegmentedGraph` (``graph``): a CPU
    graph up to each launch that :meth:`Launcher.launch_each` splits over threads, which
    instead becomes a host part, then a new graph. A host part keeps the launch's ranges and
    array arguments as a graph keeps its own (the graph keys of Simulation follow both);
    struct arguments are re-packed at each replay (Launcher.run) and a ``before_first``
    callable runs at each replay. Host parts run only on replay, so nothing runs during the
    capture, as with ``wp.ScopedCapture``. Not cut inside :meth:`Launcher.no_cuts`."""

    def __init__(self, launcher: Launcher) -> None:
        self.launcher = launcher
        self.graph: SegmentedGraph | None = None
        self._parts: list[Any] = []
        self._section: Any = None

    def __enter__(self) -> SegmentedCapture:
        if self.launcher._capture is not None:
            raise RuntimeError("a segmented capture is already open on this launcher")
        self._parts = []
        section = capture_section()  # no other thread launches while this one captures
        section.__enter__()
        try:
            self._begin()
        except BaseException:
            section.__exit__(None, None, None)
            raise
        self._section = section
        self.launcher._capture = self
        return self

    def _begin(self) -> None:
        wp.capture_begin(device=self.launcher.device, force_module_load=False)

    def _end(self) -> None:
        # every graph is kept, also one that recorded nothing (a cut at the start, or two
        # cuts in a row): Warp's public API does not tell, and replaying an empty CPU graph
        # costs one call
        self._parts.append(wp.capture_end(device=self.launcher.device))

    def cut(self, host_part: Callable[[], None]) -> None:
        """End the current graph, put ``host_part`` after it and open the next graph."""
        self._end()
        self._parts.append(host_part)
        self._begin()

    def fork(self, aside: Callable[[], None], main: Callable[[], None]) -> None:
        """End the current graph, capture ``aside`` and ``main`` into graphs of their own (on
        this thread, one after the other: their host code runs once, here) and put a host
        part after it that replays the two at once, ``aside``'s on the launcher's submit
        thread (:meth:`Launcher.fork`); then open the next graph. A CPU graph replays
        natively with the GIL released, so the two threads run at once without Python
        between their launches."""
        self._end()
        launcher = self.launcher
        graphs = []
        launcher._capture = None
        try:
            for body in (aside, main):
                with SegmentedCapture(launcher) as sub:
                    body()
                graphs.append(sub.graph)
        finally:
            launcher._capture = self
        graph_aside, graph_main = graphs
        self._parts.append(lambda: _fork(launcher, graph_aside.launch, graph_main.launch))
        self._begin()

    def __exit__(self, exc_type: Any, exc: Any, traceback: Any) -> None:
        self.launcher._capture = None
        try:
            self._end()
        except Exception:
            if exc_type is None:
                raise
            return
        finally:
            self._section.__exit__(None, None, None)
        if exc_type is None:
            self.graph = SegmentedGraph(self._parts)


def replay(graph: Any) -> None:
    """Launch a graph of :meth:`Launcher.capture`: a ``wp.Graph`` or a
    :class:`SegmentedGraph`."""
    if isinstance(graph, SegmentedGraph):
        graph.launch()
    else:
        wp.capture_launch(graph)


def graphs_supported(device: Any) -> bool:
    """Whether warpscrew may capture launch sequences in graphs on ``device``: CUDA always
    (with ``settings.cuda_graphs``); the CPU when WARPSCREW_CPU_GRAPHS=1, which the tests set
    to run the capture and replay logic on CI machines (Warp captures CPU launches too). For
    the CPU's default see :func:`cpu_step_graphs_default`."""
    return wp.get_device(device).is_cuda or os.environ.get("WARPSCREW_CPU_GRAPHS") == "1"


#: on a host whose gathers are slow (:func:`cpu_gathers_pay` False) the batched pair pass
#: still pays on lists whose skin is at most this fraction of the largest radius: most of
#: their entries touch, and the batched loop evaluates the law for every entry where the
#: gather pass stops at the overlap test. On a Zen 1 EPYC the 10k dense bed (skin 0.3)
#: ran 2.811e6 sphere-steps/s batched against 2.588e6 gather (6 rounds; two other A/Bs
#: even), the default screw (skin 0.8, 46 % of the entries touching) 1.289e6 against 1.556e6
BATCHED_SKIN_LIMIT = 0.5


def batched_pairs_pay(neighbour_skin: float) -> bool:
    """Whether ``settings.pair_pass = "auto"`` takes the batched pass (where it applies) on
    this host for a list of this skin [fraction of the largest radius]: where the host's
    gathers are fast, or the skin is small (:data:`BATCHED_SKIN_LIMIT`)."""
    return cpu_gathers_pay() or neighbour_skin <= BATCHED_SKIN_LIMIT


@functools.cache
def cpu_gathers_pay(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this host's vector gathers make the batched sphere-pair pass pay
    (``settings.pair_pass = "auto"``, kernels/pair_batched.py): no on AMD family 0x17 (Zen,
    Zen+, Zen 2) and Hygon family 0x18 (a Zen 1 core), whose AVX2 gathers are microcoded, yes
    elsewhere, including hosts this cannot read (no /proc/cpuinfo). The choice follows the
    host, so a checkpoint resumed on another CPU may take the other pass: bitwise the same
    on one thread and wherever the pairs are not split over threads.

    Measured (docs/performance.md): on an AMD EPYC of family 23 model 1 (Zen) the
    settled default screw (step 20 000 checkpoint, ``benchmarks.ab``, 5 rounds in alternation)
    ran 1.556e6 sphere-steps/s with the gather pass against 1.289e6 batched on one thread
    (1.653e6 against 1.432e6 on two), and the 10k dense bed 2.807e6 against 2.683e6 (medians);
    on an Intel Xeon the batched pass halved the bed's pair time (1.47 -> 0.78 ms). Zen 2 (the
    rest of family 23) is included from its published gather latencies, not measured here;
    Zen 3 and later (family 25+) keep the batched pass."""
    try:
        with open(cpuinfo) as f:
            text = f.read(1 << 16)
    except OSError:
        return True
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            break  # the first processor's block is enough
        key, _, value = line.partition(":")
        fields[key.strip()] = value.strip()
    vendor, family = fields.get("vendor_id"), fields.get("cpu family")
    # Hygon Dhyana (family 24) is a Zen 1 core
    return (vendor, family) not in (("AuthenticAMD", "23"), ("HygonGenuine", "24"))


def cpu_step_graphs_default(device: Any) -> bool:
    """Whether a CPU run replays its steps from graphs by default: yes unless
    WARPSCREW_CPU_GRAPHS=0, on any thread count (with several threads the launches split over
    them stay split, between graphs: :class:`SegmentedCapture`). Step graphs remove the
    Python cost of each launch: the 10k dense bed on one thread ran 1.17-1.30 ms/step against
    1.42-2.11 plain."""
    return not wp.get_device(device).is_cuda and os.environ.get("WARPSCREW_CPU_GRAPHS") != "0"
