"""The public simulation API: scene -> model -> state -> step -> probes -> sinks."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from typing import Any

import numpy as np
import warp as wp

from .errors import CapacityError, SceneError, StabilityError
from .model import Model
from .parallel import MIN_CHUNK, PAIR_MIN_CHUNK, replay
from .probes import Probes, Results
from .recording import wall_dicts
from .scene import Scene
from .state import State, slot_stride
from .timestep import TimeStepReport, choose_time_step

MAX_CAPACITY = 256
# a particle may move at most this fraction of its radius in one step (tunnelling guard)
MAX_STEP_FRACTION = 0.25
# host checks (guards, rebuild, overflow) every K steps on CUDA: each read is a device sync
DEFAULT_GPU_CHECK_INTERVAL = 16
# lagged host checks (Simulation.lagged_checks): the factor on the largest one-step move for
# the steps the host looks behind, as _deferred_check's 2 for the steps between its checks
LAGGED_SPEED_FACTOR = 2.0


def grid_cell_factor(device: str) -> float:
    """Hash-grid cell edge in units of the largest query radius (see ``_build_kernels``)."""
    return 1.0 if wp.get_device(device).is_cuda else 2.0


def _init_warp(device: str = "cpu") -> None:
    """``wp.init()`` at log level WARNING, the native library's CUDA-driver line kept off a
    CPU run's stderr (warpscrew/cli_console.py ``init_warp``)."""
    from .cli_console import init_warp

    init_warp(device)


# run(): the most steps one step() call takes, so that a signal waits at most this long
RUN_BLOCK_STEPS = 32
# settings.particle_sort = "auto" sorts from this many particles (below, the particle arrays
# fit the caches whatever the order)
SORT_MIN_PARTICLES = 65536


class Simulation:
    """A DEM run of one scene on one device.

    Args:
        scene: a validated :class:`~warpscrew.scene.Scene`.
        device: ``"cpu"`` or ``"cuda"`` / ``"cuda:N"``. The same kernels run on both; CPU runs are
            bitwise repeatable, and so are GPU runs of particles without fibres (the force loop
            gathers, no atomics).
        check_interval: steps between host reads of the device flags (guards, neighbour
            rebuild, contact overflow); default ``DEFAULT_GPU_CHECK_INTERVAL`` with lagged
            checks on CUDA, where each read synchronises, and on the CPU where its steps are
            replayed from graphs (parallel.cpu_step_graphs_default; a screw on several
            threads too, its fibre part and particle forces as two graphs replayed at once:
            parallel.SegmentedCapture.fork), else 1. With K > 1 the
            list is rebuilt ahead of need (see ``_deferred_check``), a guard or overflow is
            reported at the first check after it tripped (the message says so), and a list
            outrun between checks is counted in ``stale_list_steps`` and halves K. On CUDA
            with K > 1 the checks are *lagged* instead (``lagged_checks``): every step's flags
            reach the host two steps later without a synchronisation, and K no longer
            matters.
        threads: CPU threads for the kernels that are split over index ranges
            (warpscrew/parallel.py); default ``WARPSCREW_THREADS`` or every available core.
            CPU runs are bitwise repeatable for a given thread count. Ignored on CUDA.
        deterministic: order the float atomics of a CUDA step, so that two runs of the same
            scene on the same GPU can be compared bit for bit (positions, velocities, fibre
            nodes, torque). The only ones, the particle-fibre node loads, are compiled as
            Warp's ordered atomics
            (``DeterministicMode.RUN_TO_RUN``: kernels/fibre_coupling.py, the quasi-static
            contact stiffness in kernels/fibre.py), kernel variants of their own; everything
            else already gathers in a fixed order. A half pair list (``settings.pair_list =
            "half"``, atomics on j) is refused on CUDA. The CPU is repeatable without it,
            so there it changes nothing. What is shown on the GPU, and the cost:
            docs/performance.md "Deterministic GPU runs".

    Attributes: ``screw`` (the generated :class:`~warpscrew.screw.ScrewGeometry`, or None;
    ``screw.length`` [m] is the periodic section, whole pitches, by which particles re-enter;
    the tube and shaft walls extend past it), ``dt`` [s], ``time`` [s], ``step_count``, ``results``
    (:class:`~warpscrew.probes.Results`), ``time_step_report``.
    """

    def __init__(
        self,
        scene: Scene,
        device: str = "cpu",
        threads: int | None = None,
        check_interval: int | None = None,
        deterministic: bool = False,
    ) -> None:
        _init_warp(str(device))
        if not isinstance(scene, Scene):
            raise SceneError("Simulation", "scene", type(scene).__name__, "a warpscrew.Scene")
        scene.validate()
        if device == "cuda":
            device = "cuda:0"
        try:
            self.device = str(wp.get_device(device))
        except Exception:  # noqa: BLE001  (Warp raises several types for an unknown device)
            raise SceneError(
                "Simulation", "device", device, "'cpu' or an available CUDA device ('cuda:0')"
            ) from None
        self.set_threads(threads)
        self.deterministic = bool(deterministic)  # (read by the kernel choices below)
        self._check_interval_given = check_interval is not None
        self.check_interval = self._resolve_check_interval(check_interval)
        self.stale_list_steps = 0
        self._capacity_wanted = 0  # a lagged overflow's capacity for the next build
        self._steps_to_check = 1  # the first look at the device flags: after the first step
        self._last_check_step = 0
        self._host_check_due = True  # read device flags this step (always when K = 1)
        self.scene = scene
        self._preflight()  # before any allocation: memory, initial overlaps, fibre design
        screw_geometry = None
        if scene.screw is not None:
            from .screw import ScrewGeometry

            screw_geometry = ScrewGeometry(scene)
        self.model = Model(scene, self.device, screw_geometry=screw_geometry)
        self.screw = screw_geometry
        from .preflight import check_model

        check_model(self)  # seams of a periodic section, spheres inside walls
        n = self.model.particle_count
        self._check_memory(n)
        init = self.model.init
        if self.model.feed is not None:  # open feed: plan dt for the particles it will insert
            init = self.model.feed.time_step_init(init)
        self.time_step_report: TimeStepReport = choose_time_step(
            scene, init.radius, init.material, init.position, init.velocity
        )
        self.fibres = None
        if screw_geometry is not None or scene.fibres:
            from .coupling import build_fibres

            self.fibres = build_fibres(self)
            self.set_threads(self.threads)
        self.dt = self._combined_dt()
        self.state = State(self.model, scene.settings.contacts_per_particle)
        # JKR cohesion (a compile-time flag of the contact kernels) and parallel bonds (None
        # without bondings): warpscrew/bonds.py, refused where unsupported
        from .bonds import attach_bonds, cohesion_on

        self.bonds = attach_bonds(self)  # (first: it may lower dt, which cohesion_on reads)
        self.cohesion = cohesion_on(self)
        from .energy import attach_energy  # settings.energy_ledger; None: compiled out

        self.energy = attach_energy(self)
        from .mesh import attach_meshes  # triangle-mesh walls; None: compiled out

        self.meshes = attach_meshes(self)
        self.time = 0.0
        self.step_count = 0
        # the end time [s] of the current (or last) run(): a checkpoint keeps it, so that a
        # resume without a duration continues to it (warpscrew/checkpoint.py)
        self.run_target: float | None = None
        # the Rerun recording being written ({"path", "recording_id"}; a resumed run's
        # recording continues the same recording id: Probes.attach_recorder)
        self.recording: dict[str, str] | None = None
        self._build_kernels()
        self._scatter: list[list[wp.array]] = []  # per-thread pair loads (_launch_pairs)
        # the fewest spheres per thread's range of the pair pass (parallel.PAIR_MIN_CHUNK)
        self.pair_split_floor = PAIR_MIN_CHUNK
        # the batched pair pass's entry map and scratch (_ensure_pair_entries), rebuilt when
        # the list may have changed: a build, a sort, a checkpoint load (which clears the key)
        self._pair_entries_key: tuple | None = None
        self._pair_entries: list[wp.array] = []
        self._pair_entry_capacity = 0
        self._grid = None
        self.rebuild_count = 0
        self.probes = Probes(self)
        self.results: Results = self.probes.results
        from .feed import attach_feed  # open feed: capacity-sized arrays, inlet/outlet events

        self.feed = attach_feed(self)
        # spatial sort of the particles at rebuilds (settings.particle_sort, _sort_particles)
        self.particle_sort = self._resolve_particle_sort()
        self.sort_count = 0
        self._last_sort_step: int | None = None
        self.particle_id: wp.array | None = None  # original index of each slot; None: identity
        self._particle_id_host: np.ndarray | None = None
        # CUDA: overlap_streams advances the fibres on their own stream beside the particle
        # forces (_step_launches), bitwise the one-stream order (the two write disjoint
        # arrays; gpu_check). On by default: about 5 % off the default screw's step against
        # one stream; a no-op without fibres or on the CPU
        self.overlap_streams = True
        # two CPU threads (_overlap_fibres): the particle-fibre coupling runs after the fibre
        # advance on the advance's thread, beside the wall and pair forces, its particle loads
        # added after the join (FibreCoupling.couple(aside=True)); off: after the join, on
        # the main thread. Bitwise either way (tests/verification/test_threads.py)
        self.couple_beside_pairs = True
        self._fibre_stream_cache = None
        # CUDA graphs of whole steps (_step_graph_key)
        self._step_graphs: dict[tuple, Any] = {}
        self._step_graphs_seen: set[tuple] = set()
        from .parallel import cpu_step_graphs_default, graphs_supported

        graphable = (
            scene.settings.cuda_graphs
            and not scene.settings.rebuild_interval
            and self.feed is None
            and n > 0
            and (self.fibres is None or self.fibres.system.graphable)
            and not self._hash_grid_descriptors_alias()
            and not scene.meshes  # a moving mesh's refit is a host call (warpscrew/mesh.py)
        )
        # the CPU: steps replayed from CPU graphs with lagged host checks by default
        # (check_interval 16, as on CUDA), where a step can be captured at all. Where two CPU
        # threads advance the fibres beside the particle forces (_overlap_fibres) the two
        # parts are graphs of their own, replayed on the two threads (Launcher.fork), so the
        # overlap and the graphs both pay. Decided here, at this thread count.
        cpu_graphs = (
            graphable and not self._check_interval_given and cpu_step_graphs_default(self.device)
        )
        self._cpu_step_graphs = cpu_graphs
        if cpu_graphs:
            self.check_interval = DEFAULT_GPU_CHECK_INTERVAL
            # the CPU's rule for K > 1 (_build_kernels): the statistics kernel does the test
            self.fuse_rebuild_test = False
        self._step_graphs_on = bool(
            (graphs_supported(self.device) or cpu_graphs) and graphable and self.check_interval > 1
        )
        self._init_lagged_checks()
        if n:
            self._rebuild_neighbours()
            self._compute_forces(history_dt=0.0)
        if self.energy is not None:
            self.energy.start()

    def _hash_grid_descriptors_alias(self) -> bool:
        """CUDA, a fibre list built on a hash grid of the same dtype as the particles' grid:
        then no step may be captured. Warp 1.20.1 copies a grid's descriptor to the device
        from one static host struct per dtype (native/hashgrid.cpp
        ``hash_grid_update_device_impl``), so a captured build replays the descriptor of
        whichever grid of that dtype the host built last: the particle grid, built at every
        plain rebuild, would overwrite the fibre grid's at every replay. Such scenes (over
        2^24 particles x segments, or with ``fibre_candidate_search = "grid"``) run
        uncaptured. The CPU records a build and replays it per grid."""
        fib = self.fibres
        return bool(
            wp.get_device(self.device).is_cuda
            and fib is not None
            and fib.candidate_search == "grid"
            and self.scene.settings.precision != "float64"  # the particle grid is float32
        )

    # ------------------------------------------------------------------------------------
    @property
    def fuse_rebuild_test(self) -> bool:
        """Whether the kick-drift does the neighbour list's rebuild test (kernels/integrate.py
        kick_drift_kernel ``rebuild_test``) instead of its own launch: the flag alone with
        host checks every step, the flag and the statistics with checks every K > 1 steps.
        The default everywhere except the CPU with K > 1, whose split ranges would race on
        the statistics."""
        return self._rebuild_test != "none"

    @fuse_rebuild_test.setter
    def fuse_rebuild_test(self, on: bool) -> None:

        self._rebuild_test = ("stats" if self.check_interval > 1 else "flag") if on else "none"
        self._select_kick_drift_kernels()

    def _select_kick_drift_kernels(self) -> None:
        """The kick-drift variants (with and without the pending kick) for the rebuild test
        and ``batch_kick_drift``: the CPU's batched kernel with float32 positions and no
        statistics (kernels/integrate_batched.py), else the per-sphere one."""
        from .kernels.integrate import kick_drift_kernel

        prec = self.scene.settings.precision
        batched = (
            getattr(self, "_batch_kick_drift_on", True)
            and not wp.get_device(self.device).is_cuda
            and prec == "float32"
            and self._rebuild_test != "stats"
        )
        self._kick_drift_block = None
        if batched:
            from .kernels.integrate_batched import KICK_BLOCK, make_batched_kick_drift_kernel

            self._kick_drift_block = KICK_BLOCK
            self._k_kick_drift = {
                pending: make_batched_kick_drift_kernel(pending, self._rebuild_test == "flag")
                for pending in (False, True)
            }
        else:
            self._k_kick_drift = {
                pending: kick_drift_kernel(prec, pending, self._rebuild_test)
                for pending in (False, True)
            }

    @property
    def near_wall_skip(self) -> bool:
        """Whether the wall kernel skips the spheres that no wall can reach before the next
        list build (kernels/particle_contact.py ``make_wall_near_kernel``: flags formed at
        each build, within the neighbour skin), bitwise the full test. The default where the
        walls are static (no helicoid); set False for the full test of every sphere. The
        fused wall + pair kernel (``fuse_wall_pairs``, CUDA scenes without fibres) tests
        every sphere; the flags are kept for the wall kernel all the same."""
        return self._wall_near is not None

    @near_wall_skip.setter
    def near_wall_skip(self, on: bool) -> None:
        self._select_wall_kernel(bool(on))

    def _select_wall_kernel(self, near_skip: bool) -> None:
        """The wall kernel, with the near-wall skip where asked for and applicable (walls,
        none of them moving: no helicoid), its flags formed at once for the current list."""
        from .kernels.particle_contact import make_particle_force_kernel, make_wall_near_kernel

        variant = self._wall_variant()
        ws = self.model.wall_set
        walls = bool(ws.planes or ws.tubes or ws.shafts)
        near_skip = near_skip and walls and ws.helicoid is None and self.model.particle_count > 0
        self._k_force = make_particle_force_kernel(
            *variant, near_only=near_skip, ledger=self._ledger_on(), cohesion=self.cohesion
        )
        self._wall_near = None
        self._k_wall_near = None
        # without the skip the kernel gets a stand-in it never reads (allocated here, never
        # inside a capture)
        self._no_wall_near = None if near_skip else wp.zeros(1, dtype=int, device=self.device)
        if near_skip:
            self._k_wall_near = make_wall_near_kernel(*variant[2:5], variant[6])
            self._wall_near = wp.zeros(self.model.particle_count, dtype=int, device=self.device)
            if getattr(self, "rebuild_count", 0):  # a list exists: flag it now
                self._update_wall_near()
        if hasattr(self, "_step_graphs"):  # the graphs hold the previous wall kernel
            self._step_graphs.clear()
            self._step_graphs_seen.clear()  # a new kernel runs plainly once before a capture

    def _wall_near_flags(self) -> wp.array:
        """The wall kernel's ``wall_near`` argument: the flags, or a stand-in it never reads."""
        return self._no_wall_near if self._wall_near is None else self._wall_near

    def _update_wall_near(self) -> None:
        """The near-wall flags (and far spheres' wall springs zeroed) at the list's build
        positions, within the neighbour skin: at every list build, and for a loaded list."""
        if self._wall_near is None:
            return
        st, md = self.state, self.model
        n = md.particle_count
        if self._wall_near.shape[0] != n:  # an open feed changed the particle count
            self._wall_near = wp.zeros(max(n, 1), dtype=int, device=self.device)
        if not n:
            return
        # at the build positions: every sphere stays within half the skin of them until the
        # next build, so a loaded list or a mid-run switch gets the flags of its build
        wp.launch(
            self._k_wall_near,
            n,
            inputs=[md.particle_radius, md.walls, st.position_at_build, self.list_reach],
            outputs=[st.wall_spring, self._wall_near],
            device=self.device,
        )

    @property
    def batch_kick_drift(self) -> bool:
        """Whether the first half kick and drift run batched for the CPU's vector units
        (kernels/integrate_batched.py: blocks of spheres in one clang-vectorised loop, bitwise
        the per-sphere kernel; 0.244 -> 0.063 ms per step on the 10k bed, one thread).
        The default on the CPU with float32 positions and the rebuild test of host checks
        every step or none; set False for the per-sphere kernel."""
        return self._kick_drift_block is not None

    @batch_kick_drift.setter
    def batch_kick_drift(self, on: bool) -> None:
        self._batch_kick_drift_on = bool(on)
        self._select_kick_drift_kernels()

    def _resolve_particle_sort(self) -> str:
        """settings.particle_sort for this run: "cells", "morton" or "off"."""
        choice = self.scene.settings.particle_sort
        if choice == "auto":
            big = self.model.particle_count >= SORT_MIN_PARTICLES
            # bonds hold particle indices: no sort renumbers them (warpscrew/bonds.py)
            free = self.feed is None and not self.scene.bondings and not self.scene.meshes
            return "cells" if big and free else "off"
        if choice != "off" and self.feed is not None:
            raise SceneError(
                "settings",
                "particle_sort",
                choice,
                "'off' or 'auto' in a scene with an open feed (its insertion and removal "
                "events renumber the particles themselves)",
            )
        return choice

    def _resolve_check_interval(self, value: int | None) -> int:
        if value is None:  # host reads are free on the CPU, a synchronisation on the GPU
            return DEFAULT_GPU_CHECK_INTERVAL if wp.get_device(self.device).is_cuda else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise SceneError("Simulation", "check_interval", value, "a whole number >= 1")
        return value

    def _check_memory(self, n: int) -> None:
        k = self.scene.settings.contacts_per_particle
        slots = max(
            len(self.scene.planes)
            + len(self.scene.tubes)
            + len(self.scene.shafts)
            + (2 if self.scene.screw else 0),
            1,
        )
        need = n * (4 * 3 * 10 + k * (4 + 12) + slots * 12 + 16)
        dev = wp.get_device(self.device)
        avail = None
        if dev.is_cuda:
            avail = dev.free_memory if hasattr(dev, "free_memory") else None
        else:
            try:
                import os

                avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
            except (ValueError, OSError, AttributeError):
                avail = None
        if avail is not None and need > 0.8 * avail:
            raise SceneError(
                "scene",
                "particle count",
                n,
                f"a count whose state (~{need / 2**30:.2f} GiB) fits the free "
                f"memory of {self.device} ({avail / 2**30:.2f} GiB)",
            )

    def _combined_dt(self) -> float:
        dt = self.time_step_report.dt
        if not self.model.particle_count and self.fibres is not None and self.model.feed is None:
            dt = self.scene.time_step.dt or 1e-5
        return dt

    def _build_kernels(self) -> None:
        from .kernels.neighbours import make_neighbour_build_kernel
        from .kernels.particle_pairs import make_pair_kernel

        s = self.scene.settings
        self.periodic = self.screw is not None and self.screw.periodic
        cuda = wp.get_device(self.device).is_cuda
        self.half_list = s.pair_list == "half" or (s.pair_list == "auto" and not cuda)
        if self.deterministic and cuda and self.half_list:
            raise SceneError(
                "Simulation(deterministic=True)",
                "settings.pair_list",
                s.pair_list,
                "'full' or 'auto' on CUDA (a half list scatters each reaction to j with float "
                "atomics, in no fixed order)",
            )
        # the contact list's layout (kernels/neighbours.py): "auto" is slot-major on CUDA
        # (coalesced reads: 1.40x on the dense 1M bed) and particle-major on the CPU (a
        # particle's entries in one cache line)
        self.slot_major = s.neighbour_layout == "slot_major" or (
            s.neighbour_layout == "auto" and cuda
        )
        self._k_build = make_neighbour_build_kernel(
            self.periodic, half=self.half_list, precision=s.precision
        )
        self._select_wall_kernel(True)
        self._k_pairs = make_pair_kernel(
            s.tangential_model,
            s.rolling_model != "none",
            self.half_list,
            precision=s.precision,
            uniform=self.model.uniform_particles,
            ledger=self._ledger_on(),
            cohesion=self.cohesion,
        )
        # the energy ledger and JKR cohesion run the gather pass (kernels/particle_pairs.py)
        self.batched_pairs = (
            self._resolve_pair_pass(cuda) and not self._ledger_on() and not self.cohesion
        )
        if self.batched_pairs:
            from .kernels.pair_batched import make_batched_pair_kernel

            self._k_pairs_batched = make_batched_pair_kernel(s.rolling_model != "none")
        # full list: the wall and pair kernels fused into one pass over the spheres, bitwise
        # the two launches (tests/verification/test_pair_list.py; gpu_check on a GPU).
        # On by default on CUDA for scenes without fibres (dense bed, fused against apart:
        # 1.28x at 10k, 1.06x at 100k, 1.02-1.10x at 1M); on the default screw the fused
        # kernel was 6 % slower, so scenes with fibres keep the two launches
        self.fuse_wall_pairs = (
            wp.get_device(self.device).is_cuda and self.fibres is None and not self._ledger_on()
        )
        # CUDA threads per block of the pair and fused kernels (None: Warp's 256); a tuning
        # knob measured by gpu_suite --block-dims (128 did not pay)
        self.pair_block_dim: int | None = None
        self._k_wall_pairs = None if self.half_list else self.wall_pair_kernel()
        from .kernels.integrate import period_vectors_f64
        from .kernels.neighbours import displacement_kernel

        # settings.precision: float64 positions (kernels/precision.py); the variants of the
        # kick-drift: with the previous step's kick fused in (fuse_kicks, step()) and with the
        # rebuild test fused in (fuse_rebuild_test: the flag with host checks every step, the
        # statistics too on CUDA with K > 1; kernels/integrate.py kick_drift_kernel)
        self.fuse_rebuild_test = cuda or self.check_interval == 1
        self._k_displacement = displacement_kernel(s.precision)
        from .kernels.neighbours import displacement_stats_kernel

        self._k_displacement_stats = displacement_stats_kernel(s.precision)
        self._neighbour_stats = wp.zeros(2, dtype=float, device=self.device)
        # velocity Verlet's second half kick of a step is fused into the next step's
        # kick-drift when nothing reads the velocities in between (step(): not the last step
        # of a call, no probe frame due, no open feed); bitwise the separate launches on the
        # CPU (tests/verification/test_fused_steps.py). False: every step launches its kick
        self.fuse_kicks = not self._ledger_on()  # the ledger reads every step's forces
        self._kick_pending = False  # the last step's kick is still to do (fused into the next)
        self._defer_kick = False  # this step leaves its kick to the next one
        if self.periodic:
            a = np.asarray(self.screw.axis, dtype=np.float32)
            self.period = wp.vec3(*(a * self.screw.length))
            self.period_origin = wp.vec3(*self.screw.origin)
            reach = 2.0 * self.model.particle_radius_max + s.neighbour_skin * (
                self.model.particle_radius_max
            )
            if self.screw.length <= 2.0 * reach:
                raise SceneError(
                    "screw",
                    "length",
                    self.screw.length,
                    f"a periodic section longer than twice the neighbour reach "
                    f"(2 x {reach:.4g} m): a pair must not see two images of the same "
                    f"particle",
                )
        else:
            self.period = wp.vec3(0.0, 0.0, 0.0)
            self.period_origin = wp.vec3(0.0, 0.0, 0.0)
        if s.precision == "float64":  # the one float64 L a of the wrap, build and pair kernels
            self.period, self.period_origin = (
                period_vectors_f64(self.screw.origin, self.screw.axis, self.screw.length)
                if self.periodic
                else (wp.vec3d(0.0, 0.0, 0.0), wp.vec3d(0.0, 0.0, 0.0))
            )
        rmax = self.model.particle_radius_max
        self.skin = s.neighbour_skin * rmax
        # the list's (and near-wall flags') reach: the skin plus the largest JKR separation
        # |delta_c| (R* <= r_max), so a held pair stays listed while the rebuild rule keeps
        # its half-skin; the skin alone without cohesion
        cohesion_reach = self.model.pair_table.separation_reach(rmax) if self.cohesion else 0.0
        self.list_reach = self.skin + cohesion_reach
        # hash-grid cell = GRID_CELL_FACTOR x the largest query radius: on the CPU a query
        # then visits 2^3 cells instead of 3^3 (fewer, fuller cells: rebuild 33-36 -> 23-27 ms
        # on the 10k bed, benchmarks/README.md); the GPU keeps one query radius (unmeasured)
        self._cell = max(grid_cell_factor(self.device) * (2.0 * rmax + self.skin), 1e-9)

    # ------------------------------------------------------------------------------------
    def _init_lagged_checks(self) -> None:
        """State of the lagged host checks (``lagged_checks``, :meth:`_plan_step`): a two-slot
        ring of pinned host records, the step each holds and its completion event."""
        from .kernels.neighbours import HOST_FLAG_COUNT

        cuda = wp.get_device(self.device).is_cuda
        # CUDA writes the record into the pinned slot through its device view, or (where the
        # view does not reach the host, _mapped_views) packs it on the device and copies it;
        # the CPU writes the host slot
        self._host_flags = (
            wp.zeros(HOST_FLAG_COUNT, dtype=wp.float64, device=self.device) if cuda else None
        )
        self._host_flag_ring = [
            wp.zeros(HOST_FLAG_COUNT, dtype=wp.float64, device="cpu", pinned=cuda) for _ in range(2)
        ]
        self._host_flag_step = [-1, -1]  # the step whose record each slot holds
        # CUDA: device views of the pinned slots, so the record kernel writes the host memory
        # itself (mapped pinned memory, unified addressing) and a step graph holds no copy
        self._host_flag_views = self._mapped_views(self._host_flag_ring) if cuda else None
        # the record's kernel adds the fibre torque sum too (_step_tail); False only to
        # measure it (benchmarks/gpu_step_anatomy.py --attr fuse_torque_record=0)
        self.fuse_torque_record = True
        # one reusable event per slot (creating one per step would cost the host a driver call)
        self._host_flag_events: list[Any] = (
            [wp.Event(self.device) for _ in range(2)] if cuda else []
        )
        self._no_flags = wp.zeros(2, dtype=int, device=self.device)  # stand-ins, no fibres
        self._rebuild_planned = False
        self._build_step: int | None = None  # the step whose positions the list was built at
        self._step_estimate = 0.0  # largest one-step move |v| dt seen since that build [m]
        self._lag_speed_factor = LAGGED_SPEED_FACTOR
        # in-step rebuilds read nothing from the device at once (lagged_list_reads): the
        # displacement statistics at the build go to this host copy, read once the build's
        # step has its record (_plan_step); the list's overflow comes in the records
        self.lagged_list_reads = cuda
        self._capture_rebuild_steps = cuda  # (capture_rebuild_steps)
        self._stats_at_build = wp.zeros(2, dtype=float, device="cpu", pinned=cuda)
        self._stats_at_build_pending = False
        self.list_overflow_steps = 0  # steps that ran on a list that had overflowed
        # a build whose largest count passed 3/4 of the capacity has the next build double
        # it (lagged list reads); False only to test the overflow path
        self.grow_nearly_full_lists = True
        self._lagged_checks = False
        self.lagged_checks = self._lagged_checks_allowed() and (
            wp.get_device(self.device).is_cuda or self._cpu_step_graphs
        )

    @property
    def mapped_host_records(self) -> bool:
        """CUDA: the lagged checks' record kernel writes the pinned host slots through device
        views (no copy node per step). Set False to copy them instead (to measure it: the
        anatomy's ``--attr mapped_host_records=0``); set it before the first step."""
        return self._host_flag_views is not None

    @mapped_host_records.setter
    def mapped_host_records(self, on: bool) -> None:
        if self.step_count > 0:
            # the ring holds records the host has yet to read, and the test write would
            # overwrite them
            raise RuntimeError(
                f"mapped_host_records can be set only before the first step (step "
                f"{self.step_count})"
            )
        cuda = wp.get_device(self.device).is_cuda
        self._host_flag_views = self._mapped_views(self._host_flag_ring) if (on and cuda) else None

    def _mapped_views(self, host_arrays: list[wp.array]) -> list[wp.array] | None:
        """CUDA device views of pinned host arrays (cudaMallocHost memory is mapped, at the
        same address, under unified addressing), or None where a test write through a view
        does not reach the host (then the records are copied as before)."""
        from .kernels.integrate import write_probe

        if not wp.get_device(self.device).is_uva:
            # without unified addressing a host pointer is no device address: a write
            # through it would fault the context, which no fallback survives
            return None
        views = [
            wp.array(ptr=a.ptr, dtype=a.dtype, shape=a.shape, device=self.device)
            for a in host_arrays
        ]
        try:
            for k, v in enumerate(views):
                wp.launch(write_probe, 1, inputs=[v, wp.float64(k + 0.5)], device=self.device)
            wp.synchronize_device(self.device)
            ok = all(float(a.numpy()[0]) == k + 0.5 for k, a in enumerate(host_arrays))
        except Exception:  # noqa: BLE001 - any failure: keep the copies
            ok = False
        for a in host_arrays:
            a.zero_()
        if not ok:
            import warnings

            warnings.warn(
                "this CUDA device does not write pinned host memory through a device view; "
                "the lagged checks' records are copied to the host instead (one copy per step)",
                stacklevel=3,
            )
            return None
        return views

    def _lagged_checks_allowed(self) -> bool:
        s = self.scene.settings
        return (
            self.check_interval > 1
            and not s.rebuild_interval
            and self.feed is None
            and self.model.particle_count > 0
        )

    @property
    def lagged_checks(self) -> bool:
        """Host checks two steps behind the device (the CUDA default with check_interval > 1,
        without an open feed or a fixed rebuild interval). Every step packs its sticky flags
        (guard, outrun list, displacement statistics, fibre list overflows) into one record
        and copies it to pinned host memory; before step n the host reads the record of step
        n - 2, which is complete while step n - 1 still runs, so no step waits for the device
        and every step but a rebuild replays its graph. The list is rebuilt at step n when
        d + f s (n - c) >= skin/2, with d the largest displacement since the build and s the
        largest one-step move |v| dt seen since it, as of step c (f = 2: the margin for
        accelerations of _deferred_check). Off: checks every K steps (_deferred_check), each
        one a synchronisation. On the CPU (tests) the records are plain copies."""
        return self._lagged_checks

    @lagged_checks.setter
    def lagged_checks(self, on: bool) -> None:
        if on and not self._lagged_checks_allowed():
            raise SceneError(
                "Simulation",
                "lagged_checks",
                on,
                "False for this run: lagged host checks need check_interval > 1, particles, "
                "no open feed and no settings.rebuild_interval",
            )
        if on and not self._lagged_checks:  # the host has not followed this list: rebuild
            self._build_step = None
        self._lagged_checks = bool(on)
        self._host_flag_step = [-1, -1]

    def _pack_host_flags(self, torque: list | None = None) -> None:
        """The step's flag record into ring slot step_count % 2, captured in a step graph: on
        CUDA written by the kernel straight into the pinned slot through its device view
        (``_host_flag_views``), else packed on the device and copied (a kernel and a copy);
        the CPU writes the slot. ``torque``: the fibre torque sum's arguments
        (FibreCoupling.torque_sum_arguments), done by the same kernel."""
        from .kernels.fibre_coupling import pack_host_flags_and_torque
        from .kernels.neighbours import pack_host_flags

        st = self.state
        fib = self.fibres
        parity = self.step_count % 2
        slot = self._host_flag_ring[parity]
        views = self._host_flag_views
        if views is not None:
            record = views[parity]
        else:
            record = slot if self._host_flags is None else self._host_flags
        flags = [
            st.guard,
            st.rebuild_flag,
            self._neighbour_stats,
            self._no_flags if fib is None else fib.overflow,
            self._no_flags if fib is None else fib.candidates.overflow,
            st.overflow,
        ]
        if torque is None:
            self.launcher.run(pack_host_flags, 1, [*flags, record])
        else:
            root_torque, fibres, substeps, torque_sum = torque
            self.launcher.run(
                pack_host_flags_and_torque,
                1,
                [*flags, root_torque, fibres, substeps, torque_sum, record],
            )
        if views is None and self._host_flags is not None:
            wp.copy(slot, self._host_flags)

    def _record_host_flags(self) -> None:
        """After step n's launches (or its graph): slot n % 2 holds step n's record once the
        event recorded here has passed."""
        slot = (self.step_count - 1) % 2
        self._host_flag_step[slot] = self.step_count - 1
        if self._host_flag_events:
            wp.get_stream(self.device).record_event(self._host_flag_events[slot])

    def _read_host_flags(self, step: int) -> np.ndarray | None:
        """The record of ``step`` if the ring still holds it (waiting for its event), else
        None."""
        slot = step % 2
        if step < 0 or self._host_flag_step[slot] != step:
            return None
        if self._host_flag_events:  # recorded after that step (_record_host_flags)
            wp.synchronize_event(self._host_flag_events[slot])
        return self._host_flag_ring[slot].numpy().copy()

    def _plan_step(self) -> None:
        """Before step n (lagged_checks): read the record of step n - 2 and decide whether
        step n rebuilds its list, or must run uncaptured for the fibre coupling's synchronous
        overflow handling. A guard that tripped raises here, two steps late (the message says
        so). Without a record of the current list (the two steps after a build, where d = 0
        at the build) the rule runs from the build."""
        from .kernels import neighbours as kn

        n = self.step_count
        self._rebuild_planned = False
        self._host_check_due = False
        if self._build_step is None:  # resumed: the list's displacement is unknown
            self._rebuild_planned = True
            return
        c = n - 2
        record = self._read_host_flags(c)  # complete: step n - 1 is what the device runs
        if record is not None:
            self._last_check_step = c + 1
            code = int(record[kn.HOST_FLAG_GUARD_CODE])
            if code:
                self.synchronize()
                self._raise_guard(code, int(record[kn.HOST_FLAG_GUARD_PARTICLE]))
            if record[kn.HOST_FLAG_FIBRE_OVERFLOW] or record[kn.HOST_FLAG_CANDIDATE_OVERFLOW]:
                self._host_check_due = True  # the coupling reads and handles them this step
            list_overflow = bool(record[kn.HOST_FLAG_LIST_OVERFLOW]) and c >= self._build_step
            if list_overflow:  # plans the rebuild; an outrun in the same record is still read
                self._list_overflowed(int(record[kn.HOST_FLAG_LIST_OVERFLOW]), n, c)
            if (
                record[kn.HOST_FLAG_LIST_NEAR_FULL]
                and c >= self._build_step
                and self.lagged_list_reads
                and self.grow_nearly_full_lists
                and self.state.capacity < MAX_CAPACITY
            ):
                # a count passed 3/4 of the capacity: the next build doubles it, before a
                # list overflows (which lagged list reads would find only two steps late)
                self._capacity_wanted = max(
                    self._capacity_wanted, min(MAX_CAPACITY, 2 * self.state.capacity)
                )
            if record[kn.HOST_FLAG_EXCEEDED]:  # step c ran on a list a particle had outrun
                self.stale_list_steps += 1
                import warnings

                warnings.warn(
                    f"a particle moved more than half the neighbour skin before the list was "
                    f"rebuilt (found at step {n} in the record of step {c}, t = "
                    f"{self.time:.6g} s): a pair may have been missed from step {c} until "
                    f"the list was rebuilt; doubling the lagged checks' speed margin",
                    stacklevel=4,
                )
                self._lag_speed_factor = min(64.0, 2.0 * self._lag_speed_factor)
                if c >= self._build_step:
                    self._rebuild_planned = True
                    return
            if list_overflow:
                self._rebuild_planned = True
                return
        # the displacement statistics count only for the current list: a record from before
        # the last build is of the previous one, and right after a build d = 0 is known
        d = 0.0
        if self._stats_at_build_pending and record is not None and c >= self._build_step:
            # the build's step is complete, so is the copy of its statistics
            self._step_estimate = self._estimate_from_stats(self._stats_at_build.numpy())
            self._stats_at_build_pending = False
        if record is None or c < self._build_step:
            c = max(c, self._build_step)
        else:
            d = math.sqrt(max(0.0, float(record[kn.HOST_FLAG_DISPLACEMENT_SQ])))
            s = math.sqrt(max(0.0, float(record[kn.HOST_FLAG_STEP_SQ])))
            self._step_estimate = max(self._step_estimate, s)
        reach = d + self._lag_speed_factor * self._step_estimate * (n - c)
        self._rebuild_planned = reach >= 0.5 * self.skin

    def _after_lagged_rebuild(self, in_step: bool) -> None:
        """A rebuild under lagged checks: the sticky flag and statistics start again from the
        new list, the step estimate from the last cycle's (or, at set-up, the initial speeds).
        ``in_step``: rebuilt inside step n, at x^(n); else before the next step."""
        st = self.state
        if in_step and self.lagged_list_reads and self._build_step is not None:
            # no synchronisation: the statistics are copied (pinned memory on CUDA) and read
            # by _plan_step from the first record of the new list on, two steps later; until
            # then the last cycle's estimate stands (a step right after a build plans no
            # rebuild unless a particle moves a quarter skin per step)
            wp.copy(self._stats_at_build, self._neighbour_stats)
            self._stats_at_build_pending = True
        else:
            s = self._estimate_from_stats(self._neighbour_stats.numpy())
            if self._build_step is None:
                v = st.particle_velocity.numpy().astype(np.float64)
                s = max(s, float(np.sqrt((v * v).sum(1).max())) * self.dt)
            self._step_estimate = s
            self._stats_at_build_pending = False
        self._build_step = self.step_count if in_step else self.step_count - 1
        st.rebuild_flag.zero_()
        self._neighbour_stats.zero_()

    @staticmethod
    def _estimate_from_stats(stats: np.ndarray) -> float:
        """The largest one-step move [m] from the displacement statistics (squares)."""
        return math.sqrt(max(0.0, float(stats[1])))

    def _list_overflowed(self, need: int, n: int, c: int) -> None:
        """_plan_step found in the record of step ``c`` that the list built at step
        ``_build_step`` (lagged_list_reads) lacked room for ``need`` entries of a particle:
        the steps from the build to n - 1 ran without those pairs. Reported (warning,
        ``list_overflow_steps``), the capacity grown as a synchronous build grows it, and
        the list rebuilt at step n; beyond MAX_CAPACITY the CapacityError of a synchronous
        build."""
        import warnings

        st = self.state
        if need > MAX_CAPACITY:
            self.synchronize()
            self._raise_list_capacity(need, int(st.overflow.numpy()[1]))
        self.list_overflow_steps += n - self._build_step
        self._capacity_wanted = min(MAX_CAPACITY, max(need, 2 * st.capacity))
        warnings.warn(
            f"the contact list built at step {self._build_step} had room for {st.capacity} "
            f"entries per particle where one needed {need} (found at step {n} in the record "
            f"of step {c}, t = {self.time:.6g} s): its pairs beyond the capacity were missed "
            f"until now; the list is rebuilt with capacity {self._capacity_wanted}",
            stacklevel=4,
        )
        self._rebuild_planned = True

    def _raise_list_capacity(self, need: int, who: int) -> None:
        """The CapacityError of a list that needs more than MAX_CAPACITY entries."""
        md = self.model
        x = self.state.particle_position.numpy()[who]
        who = self.particle_index(who)
        self.probes.flush()
        raise CapacityError(
            f"particle contact list overflow at t = {self.time:.6g} s (step "
            f"{self.step_count}): particle {who} at {x.tolist()} (radius "
            f"{float(md.init.radius[who]):.3g} m) has more neighbours within the skin "
            f"than the hard limit {MAX_CAPACITY} (largest count {need}); the packing "
            f"is unphysical (initial overlaps?), the radii span too wide a range for "
            f"one list, or settings.neighbour_skin "
            f"({self.scene.settings.neighbour_skin}) is too large"
        )

    def _rebuild_neighbours(self, in_step: bool = False) -> None:
        """Rebuild the contact list at the current positions; ``in_step``: called inside a
        step, after its kick-drift (the lagged checks' reference step)."""
        from .kernels.neighbours import make_carry_history_kernel

        st, md = self.state, self.model
        n = md.particle_count
        if self._grid is None:
            dims = 128 if wp.get_device(self.device).is_cuda else 64
            from .kernels.precision import position_scalar

            self._grid = wp.HashGrid(
                dims,
                dims,
                dims,
                device=self.device,
                dtype=position_scalar(self.scene.settings.precision),
            )
        if self.periodic:
            # periodic images are applied only here, as LAMMPS does on reneighbouring steps:
            # between builds a particle may stray up to half the skin past a seam (the tube
            # and shaft walls extend beyond the section), and the stored image codes stay
            # valid; wrapping every step would force a rebuild at every seam crossing
            from .kernels.integrate import wrap_inputs, wrap_kernel

            prec = self.scene.settings.precision
            wp.launch(
                wrap_kernel(prec),
                n,
                inputs=wrap_inputs(
                    prec, self.screw.origin, self.screw.axis, self.screw.length, self.period
                ),
                outputs=[st.particle_position],
                device=self.device,
            )
        if self._sort_due():
            self._sort_particles()
        self._grid.build(st.particle_position, self._cell)
        old_index, old_count, old_spring, old_cap = (
            st.neighbour_index,
            st.neighbour_count,
            st.neighbour_spring,
            st.capacity,
        )
        cap = max(st.capacity, self._capacity_wanted)
        self._capacity_wanted = 0
        # under lagged_list_reads an in-step build reads no overflow here: the flag record
        # brings it two steps later (_plan_step, _list_overflowed)
        lagged = in_step and self._lagged_checks and self.lagged_list_reads
        while True:
            new_index, new_count, new_spring = self._list_buffers(n, cap)
            st.overflow.zero_()
            self.launcher.launch(
                self._k_build,
                n,
                inputs=[
                    md.particle_radius,
                    self._grid.id,
                    st.particle_position,
                    self.model.particle_radius_max + self.list_reach,
                    self.list_reach,
                    cap,
                    self._slot_stride(cap),
                    self.period,
                    self.period_origin,
                ],
                outputs=[new_index, new_count, st.overflow],
            )
            if lagged:
                break
            need, who = (int(v) for v in st.overflow.numpy()[:2])
            if (
                need == 0
                and self.lagged_list_reads
                and self._lagged_checks
                and n
                and cap < MAX_CAPACITY
            ):
                # a synchronous build (set-up, resume) before lagged in-step builds leaves
                # room for twice the largest count, so that an overflow they would find only
                # two steps late stays rare (the default screw on CUDA reached a count of 17
                # within 0.03 s where set-up had 16 entries)
                peak = int(new_count.numpy()[:n].max())
                if 2 * peak > cap:
                    need = min(2 * peak, MAX_CAPACITY)
            if need == 0:
                break
            if need > MAX_CAPACITY:
                self._raise_list_capacity(need, who)
            cap = min(MAX_CAPACITY, max(need, 2 * cap))  # grow, never drop contacts
        wp.launch(
            make_carry_history_kernel(self.half_list),
            n,
            inputs=[
                old_index,
                old_count,
                old_spring,
                self._slot_stride(old_cap),
                new_index,
                new_count,
                self._slot_stride(cap),
            ],
            outputs=[new_spring],
            device=self.device,
        )
        st.neighbour_index, st.neighbour_count, st.neighbour_spring = (
            new_index,
            new_count,
            new_spring,
        )
        st.capacity = cap
        # the previous list becomes the spare for the next build: two sets of list arrays
        # alternate, so captured step graphs (which hold array addresses) stay few and valid
        self._list_spare = (old_index, old_count, old_spring, old_cap, n)
        wp.copy(st.position_at_build, st.particle_position)
        self.rebuild_count += 1
        # what derives from the list, formed here, outside any graph: a step graph's tail
        # captured after this rebuild then holds no host logic (_rebuild_step_graphed)
        self._update_wall_near()
        if self.batched_pairs:
            self._ensure_pair_entries()
        if self._lagged_checks:
            self._after_lagged_rebuild(in_step)

    def _sort_due(self) -> bool:
        """Whether a rebuild now sorts the particles first (settings.particle_sort_interval
        steps after the last sort, or the first build)."""
        return self.particle_sort != "off" and (
            self._last_sort_step is None
            or self.step_count - self._last_sort_step >= self.scene.settings.particle_sort_interval
        )

    def _sort_particles(self) -> None:
        """Renumber the particles along the cells (kernels/particle_sort.py): a stable radix
        sort of their cell keys gives old_of_new, and every per-particle array
        (state.particle_rows), the contact list (partners renamed, springs kept) and the
        original index ``particle_id`` are gathered in the new order, in place (captured step
        graphs hold the arrays' addresses). The fibre list is rebuilt at the next coupling.
        Outputs (positions() ...) are put back in the original numbering."""
        from warp.utils import radix_sort_pairs

        from .kernels.particle_sort import (
            SORT_KEY_BITS,
            gather_contact_list,
            invert_permutation,
            make_sort_key_kernel,
        )
        from .state import particle_rows, row_array

        st, md, dev = self.state, self.model, self.device
        n = md.particle_count
        keys = wp.empty(2 * n, dtype=int, device=dev)
        old_of_new = wp.empty(2 * n, dtype=int, device=dev)
        wp.launch(
            make_sort_key_kernel(md.position_vec, self.particle_sort == "morton"),
            n,
            inputs=[st.particle_position, 2.0 * md.particle_radius_max],
            outputs=[keys, old_of_new],
            device=dev,
        )
        radix_sort_pairs(keys, old_of_new, n, end_bit=SORT_KEY_BITS)
        new_of_old = wp.empty(n, dtype=int, device=dev)
        wp.launch(invert_permutation, n, inputs=[old_of_new], outputs=[new_of_old], device=dev)
        if self.particle_id is None:
            self.particle_id = wp.array(np.arange(n, dtype=np.int32), device=dev)
        rows = [(row_array(o, k), stride) for _n, o, k, stride, _f in particle_rows(self)]
        for a, stride in rows + [(self.particle_id, 1)]:
            self._gather_rows_in_place(a, stride, old_of_new)
        cap = st.capacity
        lists = (st.neighbour_index, st.neighbour_count, st.neighbour_spring)
        moved_lists = [wp.empty_like(a) for a in lists]
        wp.launch(
            gather_contact_list,
            n,
            inputs=[*lists, old_of_new, new_of_old, self._slot_stride(cap), cap],
            outputs=moved_lists,
            device=dev,
        )
        for a, moved in zip(lists, moved_lists, strict=True):
            wp.copy(a, moved)
        if self.fibres is not None:
            self.fibres.candidates.rebuild.fill_(1)  # its rows are per particle
        self._particle_id_host = self.particle_id.numpy()
        self._last_sort_step = self.step_count
        self.sort_count += 1

    def _gather_rows_in_place(self, a: wp.array, stride: int, old_of_new: wp.array) -> None:
        """Rows of ``stride`` entries per particle of ``a`` put in the new order (row i <- row
        old_of_new[i]) through a scratch copy: ``a`` keeps its address (step graphs)."""
        from .kernels.particle_sort import make_row_gather_kernel

        m = self.model.particle_count * stride
        moved = wp.empty(m, dtype=a.dtype, device=self.device)
        wp.launch(
            make_row_gather_kernel(a.dtype),
            m,
            inputs=[a, old_of_new, stride],
            outputs=[moved],
            device=self.device,
        )
        wp.copy(a, moved, count=m)

    def _set_particle_order(self, order: np.ndarray | None) -> None:
        """Put the model's per-particle arrays in the order ``order`` (the original index of
        each slot; None: the original order), as a checkpoint's state arrays are: they were
        built from the scene and perhaps sorted at construction."""
        from .state import particle_rows

        n, dev = self.model.particle_count, self.device
        current = self._particle_id_host
        if current is None and order is None:
            return
        now = np.arange(n) if current is None else current
        target = np.arange(n, dtype=np.int32) if order is None else order
        where = np.empty(n, dtype=np.int64)
        where[now] = np.arange(n)  # slot of each original particle now
        old_of_new = wp.array(where[target].astype(np.int32), device=dev)
        for name, owner, key, stride, _fill in particle_rows(self):
            if name.startswith("model/"):  # the state comes from the checkpoint
                self._gather_rows_in_place(getattr(owner, key), stride, old_of_new)
        if order is None:
            self.particle_id, self._particle_id_host = None, None
        else:
            self.particle_id = wp.array(target, dtype=int, device=dev)
            self._particle_id_host = target.copy()

    def _id_order(self, rows: np.ndarray) -> np.ndarray:
        """Per-particle rows in the particles' original numbering (undo the spatial sort)."""
        ids = self._particle_id_host
        if ids is None:
            return rows
        out = np.empty_like(rows)
        out[ids] = rows
        return out

    def particle_index(self, slot: int) -> int:
        """The original index of the particle stored at ``slot`` (the same number unless the
        particles were sorted): what messages and outputs call the particle."""
        return int(slot if self._particle_id_host is None else self._particle_id_host[slot])

    def _slot_stride(self, capacity: int) -> wp.vec2i:
        """The slot stride of a contact list of the current particles with ``capacity``
        entries each, in this run's layout (state.slot_stride)."""
        return slot_stride(capacity, self.model.particle_count, self.slot_major)

    def _list_buffers(self, n: int, cap: int) -> tuple[wp.array, wp.array, wp.array]:
        """Zeroed (index, count, spring) arrays for a list of ``n`` particles x ``cap``
        entries: the spare set of the previous build when it fits, else fresh ones."""
        spare = getattr(self, "_list_spare", None)
        self._list_spare = None
        if spare is not None and spare[3] == cap and spare[4] == n:
            for a in spare[:3]:
                a.zero_()
            return spare[0], spare[1], spare[2]
        return (
            wp.zeros(n * cap, dtype=int, device=self.device),
            wp.zeros(n, dtype=int, device=self.device),
            wp.zeros(n * cap, dtype=wp.vec3, device=self.device),
        )

    def _ledger_on(self) -> bool:
        """Whether the energy ledger is on (``settings.energy_ledger``: warpscrew/energy.py):
        the contact kernels are built in their ledger variants."""
        return getattr(self, "energy", None) is not None

    def _ledger_outputs(self) -> list:
        """The ledger variants' extra outputs (before ``first``), none without the ledger."""
        return [] if self.energy is None else self.energy.outputs

    def _wall_variant(self) -> tuple:
        """The wall kernels' compile-time variant: (tangential model, rolling on, planes,
        tubes, shafts, helicoid, precision), as make_particle_force_kernel takes it."""
        s, ws = self.scene.settings, self.model.wall_set
        return (
            s.tangential_model,
            s.rolling_model != "none",
            bool(ws.planes),
            bool(ws.tubes),
            bool(ws.shafts),
            ws.helicoid is not None,
            s.precision,
        )

    def wall_pair_kernel(self, cuda_max_registers: int | None = None) -> Any:
        """The fused wall + pair kernel for this scene (full list; kernels/particle_pairs.py
        make_wall_pair_kernel), with an optional CUDA register cap (benchmarks tune it)."""
        from .kernels.particle_pairs import make_wall_pair_kernel

        return make_wall_pair_kernel(
            *self._wall_variant(),
            uniform=self.model.uniform_particles,
            cuda_max_registers=cuda_max_registers,
            cohesion=self.cohesion,
        )

    @property
    def _fibre_stream(self):
        """The fibres' CUDA stream while ``overlap_streams`` is on (created on first use), or
        None (CPU, no fibres, or the overlap off)."""
        if not (
            self.overlap_streams and self.fibres is not None and wp.get_device(self.device).is_cuda
        ):
            return None
        if self._fibre_stream_cache is None:
            self._fibre_stream_cache = wp.Stream(self.device)
            # recorded on it after each fibre advance: the coupling waits for this event
            self._fibre_nodes_event = wp.Event(self.device)
        return self._fibre_stream_cache

    def _overlap_fibres(self) -> bool:
        """Whether this step advances the fibres on a second CPU thread while the particle
        forces are computed (warpscrew/parallel.py): CPU with >= 2 threads, fibres and
        particles, every kernel compiled (not the first step). In a step graph the two
        parts are graphs of their own, replayed on the two threads (Launcher.fork)."""
        return (
            self.fibres is not None
            and self.launcher.threads > 1
            and self.model.particle_count > 0
            and self.step_count > 0
            and not wp.get_device(self.device).is_cuda
        )

    def _compute_forces(self, history_dt: float | None = None) -> None:
        """Contact forces at the current positions. ``history_dt`` [s] is the time over which
        tangential springs advance (default dt); the set-up evaluation at t = 0 passes 0 so the
        springs do not move before the particles have (LIGGGHTS' setup pass does the same)."""
        dt = self.dt if history_dt is None else history_dt
        if self.model.particle_count:
            self._particle_forces(dt)
        if self.fibres is not None:
            self.fibres.couple(self, history_dt=dt)

    def _particle_forces(self, history_dt: float | None = None) -> None:
        """Wall and sphere-pair forces (the particle arrays only; see _compute_forces), then
        the parallel bonds' and the mesh walls' loads added to them."""
        dt = self.dt if history_dt is None else history_dt
        n = self.model.particle_count
        if n and self.fuse_wall_pairs and self._k_wall_pairs is not None:
            inputs, outputs = self._wall_pair_arguments(dt)
            self.launcher.launch(
                self._k_wall_pairs, n, inputs=inputs, outputs=outputs, block_dim=self.pair_block_dim
            )
        else:
            self._wall_and_pair_forces(dt)
        if n and self.bonds is not None:  # the parallel bonds, added last (warpscrew/bonds.py)
            self.bonds.add_loads(self, dt)
        if n and self.meshes is not None:  # the mesh walls, after them (warpscrew/mesh.py)
            self.meshes.add_loads(self, dt)

    def _wall_and_pair_forces(self, dt: float) -> None:
        """The wall kernel, then the sphere pairs added to its sums (two launches)."""
        st, md = self.state, self.model
        n = md.particle_count

        def walls() -> None:
            self.launcher.launch(
                self._k_force,
                n,
                inputs=[
                    md.particle_radius,
                    md.particle_mass,
                    md.particle_material,
                    md.pairs,
                    md.walls,
                    st.particle_position,
                    st.particle_velocity,
                    st.particle_angular_velocity,
                    st.time,
                    dt,
                ],
                outputs=[
                    st.wall_spring,
                    st.particle_force,
                    st.particle_torque,
                    st.particle_rolling,
                    st.particle_contacts,
                    st.shaft_torque,
                    st.guard,
                    self._wall_near_flags(),
                    *self._ledger_outputs(),
                ],
            )

        if n:  # the sphere pairs, added to the walls' sums
            self._launch_pairs(dt, walls)
        else:
            walls()

    def _resolve_pair_pass(self, cuda: bool) -> bool:
        """Whether the sphere pairs run batched (``settings.pair_pass``,
        kernels/pair_batched.py): "auto" where it applies (the CPU backend, a half list,
        float32 positions, the mindlin tangential model) and pays (a host whose vector
        gathers are fast, or a small skin: parallel.batched_pairs_pay), "batched" where it
        applies or an error."""
        s = self.scene.settings
        needs = {
            "the CPU backend": not cuda,
            "a half list (settings.pair_list half or auto)": self.half_list,
            "settings.precision float32": s.precision == "float32",
            "settings.tangential_model mindlin": s.tangential_model == "mindlin",
        }
        if s.pair_pass == "batched" and not all(needs.values()):
            lacking = ", ".join(k for k, ok in needs.items() if not ok)
            raise SceneError(
                "settings",
                "pair_pass",
                s.pair_pass,
                f"'auto' or 'gather' for this run: the batched pass needs the CPU backend, a "
                f"half list, float32 positions and the mindlin model; it lacks {lacking}",
            )
        if s.pair_pass == "auto":
            from .parallel import batched_pairs_pay

            return all(needs.values()) and batched_pairs_pay(s.neighbour_skin)
        return s.pair_pass == "batched"

    def _ensure_pair_entries(self) -> None:
        """The batched pass's flat entry map of the current list (kernels/pair_batched.py
        ``pair_entries``): offsets (an exclusive scan of the counts), sphere and slot of every
        entry, and the batch scratch of BATCH_CHANNELS x capacity floats; kept while the list
        is (the same build, sort and arrays), grown by a quarter when the entries outgrow it."""
        from warp.utils import array_scan

        from .kernels.pair_batched import BATCH_CHANNELS, pair_entries

        st, n = self.state, self.model.particle_count
        key = (
            self.rebuild_count,
            self.sort_count,
            st.neighbour_count.ptr,
            st.neighbour_index.ptr,
            st.capacity,
            n,
        )
        if key == self._pair_entries_key:
            return
        if not self._pair_entries or self._pair_entries[0].shape[0] != n:
            self._pair_entries = [wp.zeros(n, dtype=int, device=self.device)]
            self._pair_entry_capacity = 0
        offset = self._pair_entries[0]
        array_scan(st.neighbour_count[:n], offset, inclusive=False)
        entries = int(offset.numpy()[-1] + st.neighbour_count.numpy()[n - 1])
        if len(self._pair_entries) < 4 or entries > self._pair_entry_capacity:
            cap = max(16, entries + entries // 4)
            self._pair_entries[1:] = [
                wp.zeros(cap, dtype=int, device=self.device),  # sphere of each entry
                wp.zeros(cap, dtype=int, device=self.device),  # its slot in the list
                wp.zeros(BATCH_CHANNELS * cap, dtype=float, device=self.device),  # the batch
            ]
            self._pair_entry_capacity = cap
        wp.launch(
            pair_entries,
            n,
            inputs=[st.neighbour_count, offset, self._slot_stride(st.capacity)],
            outputs=self._pair_entries[1:3],
            device=self.device,
        )
        self._pair_entries_key = key

    def _batched_pair_arguments(self, common: list) -> list:
        """The batched pair kernel's inputs from the gather kernel's ``common`` ones
        (:meth:`_pair_arguments`): the entry map after the list arrays, the block, the sphere
        count and the batch after the parameters (kernels/pair_batched.py)."""
        from .kernels.pair_batched import BATCH_BLOCK

        offset, entry_particle, entry_slot, batch = self._pair_entries
        return [
            *common[:9],  # radius, mass, material, pair table, x, v, w, list index and count
            offset,
            entry_particle,
            entry_slot,
            *common[9:12],  # slot stride, period, dt
            BATCH_BLOCK,
            self.model.particle_count,
            self._pair_entry_capacity,
            batch,
            common[12],  # the springs
        ]

    def _pair_arguments(self, dt: float) -> tuple[list, list]:
        """The pair kernel's inputs and its four load outputs (without ``first``)."""
        st, md = self.state, self.model
        common = [
            md.particle_radius,
            md.particle_mass,
            md.particle_material,
            md.pairs,
            st.particle_position,
            st.particle_velocity,
            st.particle_angular_velocity,
            st.neighbour_index,
            st.neighbour_count,
            self._slot_stride(st.capacity),
            self.period,
            dt,
            st.neighbour_spring,
        ]
        return common, [
            st.particle_force,
            st.particle_torque,
            st.particle_rolling,
            st.particle_contacts,
        ]

    def _wall_pair_arguments(self, dt: float) -> tuple[list, list]:
        """The fused wall + pair kernel's inputs and outputs (without ``first``)."""
        st, md = self.state, self.model
        common, loads = self._pair_arguments(dt)
        inputs = [
            *common[:4],  # radius, mass, material, pair table
            md.walls,
            *common[4:7],  # position, velocity, angular velocity
            st.time,
            *common[7:12],  # list index and count, slot stride, period, dt
        ]
        return inputs, [st.wall_spring, common[12], *loads, st.shaft_torque, st.guard]

    def _launch_pairs(self, dt: float, walls: Callable[[], None]) -> None:
        """``walls()`` (the wall kernel, which starts the load sums), then the pair kernel over
        the neighbour list. On a half list with several CPU threads, range k > 0 scatters into
        its own zeroed load arrays, added to the main ones after (kernels/particle_pairs.py:
        the CPU backend's atomics are not atomic across threads); those ranges touch neither
        the main load arrays nor the wall state, so they run while this thread runs the walls
        and then range 0, the same sums in the same order as walls before all pairs."""
        from .kernels.particle_pairs import add_particle_loads

        n = self.model.particle_count
        common, main = self._pair_arguments(dt)
        # the second core takes half the pairs unless it is advancing the fibres
        chunk = MIN_CHUNK if self._overlap_fibres() else self.pair_split_floor
        kernel, dim = self._k_pairs, n
        if self.batched_pairs:  # a thread per block of spheres (kernels/pair_batched.py)
            from .kernels.pair_batched import BATCH_BLOCK

            self._ensure_pair_entries()  # a no-op but after a checkpoint load
            common = self._batched_pair_arguments(common)
            kernel, dim = self._k_pairs_batched, -(-n // BATCH_BLOCK)
            chunk = max(1, chunk // BATCH_BLOCK)
        ranges = self.launcher.ranges(dim, chunk)
        if not self.half_list or ranges == 1:
            walls()
            self.launcher.launch(
                kernel,
                dim,
                inputs=common,
                outputs=main + self._ledger_outputs(),
                min_chunk=chunk,
                block_dim=self.pair_block_dim,
            )
            return
        if len(self._scatter) != ranges - 1 or self._scatter[0][0].shape[0] != n:
            self._scatter = [
                [
                    wp.zeros(n, dtype=wp.vec3, device=self.device),
                    wp.zeros(n, dtype=wp.vec3, device=self.device),
                    wp.zeros(n, dtype=float, device=self.device),
                    wp.zeros(n, dtype=int, device=self.device),
                ]
                for _ in range(ranges - 1)
            ]
        for buffers in self._scatter:
            for a in buffers:
                a.zero_()
        # a wall launch too small to split overlaps the other threads' pair ranges; a larger
        # one is split itself, before the pairs
        overlap = self.launcher.ranges(n) == 1
        if not overlap:
            walls()
        self.launcher.launch_each(
            kernel,
            dim,
            lambda k: common + (main if k == 0 else self._scatter[k - 1]),
            chunk,
            before_first=walls if overlap else None,
        )
        for buffers in self._scatter:  # in range order: deterministic for a thread count
            self.launcher.launch(add_particle_loads, n, inputs=buffers, outputs=main)

    def _step_graph_key(self) -> tuple | None:
        """The key of this step's graph (CUDA, or the CPU where its graphs are on:
        ``_step_graphs_on``), or None when the step must run its launches one by one: with
        deferred host checks only, not on a step that reads the device flags (a check, a
        rebuild), nor with an open feed, a fixed rebuild interval, fibre-fibre contact or
        quasi-static fibres (host logic between their launches). The key holds what a graph
        bakes in and may change: the kick-drift variant and the step's tail
        (:meth:`_tail_graph_key`)."""
        if not self._step_graphs_on:
            return None
        if self._lagged_checks:
            if self._rebuild_planned or self._host_check_due:
                return None
        elif self._steps_to_check <= 1:
            return None
        # the kick-drift variant (the kick itself: _end_step_kick)
        return ("step", self._kick_pending) + self._tail_graph_key()[1:]

    def _tail_graph_key(self) -> tuple:
        """What a graph of :meth:`_step_tail` bakes in and may change: the addresses of the
        reallocatable list arrays and of the batched pair pass's entry map, the ring slot of
        the lagged checks' record, the fibre coupling's spring buffer parity, its list arrays
        and the fibre structs' version."""
        st = self.state
        key: tuple = (
            "tail",
            st.neighbour_index.ptr,
            st.neighbour_count.ptr,
            st.neighbour_spring.ptr,
            # the ring slot the lagged checks' record goes to (_pack_host_flags), how it
            # gets there and whether its kernel adds the fibre torque sum
            self.step_count % 2 if self._lagged_checks else -1,
            self._host_flag_views is not None if self._lagged_checks else False,
            self.fuse_torque_record if self._lagged_checks else False,
            # the batched pair pass's entry map and scratch, reallocated when they outgrow
            # their capacity (_ensure_pair_entries)
            tuple(a.ptr for a in self._pair_entries) if self.batched_pairs else (),
            # and the strides a graph bakes in with them
            st.capacity,
            self._pair_entry_capacity,
            # several CPU threads: the pair ranges' scatter buffers (_launch_pairs) and what
            # sets the ranges a segmented graph's host parts keep
            tuple(buffers[0].ptr for buffers in self._scatter),
            self.pair_split_floor,
            self.launcher.min_chunk,
        )
        fib = self.fibres
        if fib is not None:
            cl = fib.candidates
            key += (
                fib.current,
                cl.candidate.ptr,
                cl.candidate_count.ptr,
                # the two-pass contact's scratch, reallocated with the lists, and the
                # candidate capacity its strides bake in
                0 if cl.scratch is None else cl.scratch.segment.ptr,
                cl.capacity,
                # the kernel variants the coupling's switches select (set before the first
                # step in benchmarks; a later change then captures afresh)
                fib.contact_prefetch,
                fib.fibre_bounds_test,
                fib.split_candidate_build,
                fib.two_pass_contact,
                cl.position_at_build.ptr,
                fib.spring[0].ptr,
                fib.spring[1].ptr,
                fib.system.graph_version,
                # two CPU threads: where the coupling runs and its set-aside particle loads
                self.couple_beside_pairs and self._overlap_fibres(),
                tuple(a.ptr for a in fib._particle_loads),
            )
        return key

    def _rebuild_step_graphed(self) -> bool:
        """A planned rebuild under lagged checks: on CUDA with lagged list reads one graph of
        the whole step, rebuild included (``capture_rebuild_steps``); else two graphs around
        the uncaptured rebuild, the head (kick-drift) and the tail (forces, fibres, coupling,
        the flag record), each captured the second time its key is met. The plain rebuild
        between them (hash grid, list build, the history carry) reads its overflow at once
        where list reads are synchronous (the CPU), so a list that outgrows its capacity is
        grown before any step uses it; with lagged list reads the record brings it two steps
        later (_list_overflowed). False where the step must run whole and uncaptured: graphs
        off, a host check due (the fibre coupling's overflow handling), a spatial sort due
        (it renumbers the particles), or a rebuild graph met for the first time."""
        if not (
            self._step_graphs_on
            and self._lagged_checks
            and self._rebuild_planned
            and not self._host_check_due
            and not self._sort_due()
        ):
            return False
        if self.capture_rebuild_steps:
            key = self._rebuild_graph_key()
            if key is not None:  # else the rebuild allocates: as below
                # the whole step in one graph; False (first meeting, a failed capture): the
                # caller runs it whole and uncaptured
                return self._graphed(key, self._step_launches, self._after_rebuild_replay)
        self._graph_part(("head", self._kick_pending), self._step_head, self._after_head_replay)
        self._rebuild_neighbours(in_step=True)
        self._graph_part(self._tail_graph_key(), self._step_tail, self._after_tail_replay)
        return True

    @property
    def capture_rebuild_steps(self) -> bool:
        """Whether a planned rebuild step replays one graph, the rebuild (hash grid, list
        build, history carry) included: CUDA with lagged list reads (the build then reads
        nothing from the device), not the batched pair pass (its entry map is sized on the
        host). The CPU, whose host reads cost no synchronisation, keeps its synchronous list
        reads and so the head and tail graphs around a plain rebuild. Set False to do the
        same on CUDA (gpu_step_anatomy --attr)."""
        return (
            self._capture_rebuild_steps
            and self.lagged_list_reads
            and not self.batched_pairs
            and wp.get_device(self.device).is_cuda
        )

    @capture_rebuild_steps.setter
    def capture_rebuild_steps(self, on: bool) -> None:
        self._capture_rebuild_steps = bool(on)

    def _rebuild_graph_key(self) -> tuple | None:
        """The key of a rebuild step's graph: the step's (the tail's, whose list is the
        current one) and the spare list set the build fills (two sets alternate, so two
        graphs per kick variant and ring slot); None when the build would allocate (no spare
        of this size yet, a capacity to grow, a count the grid was not built for)."""
        st = self.state
        spare = getattr(self, "_list_spare", None)
        n = self.model.particle_count
        if (
            spare is None
            or spare[3] != st.capacity
            or spare[4] != n
            or self._capacity_wanted
            or self._grid is None
            or self._build_step is None  # the rebuild then reads the velocities: plainly
        ):
            return None
        return ("rebuild", self._kick_pending, *self._tail_graph_key()[1:]) + (
            spare[0].ptr,
            spare[1].ptr,
            spare[2].ptr,
            n,
        )

    def _after_rebuild_replay(self) -> None:
        """The host side of a rebuild step replayed from its graph: the head's, the
        rebuild's (_rebuild_neighbours with a spare set of the current capacity: the sets
        swap; _after_lagged_rebuild under lagged list reads) and the tail's."""
        st = self.state
        self._after_head_replay()
        current = (st.neighbour_index, st.neighbour_count, st.neighbour_spring)
        spare = self._list_spare
        st.neighbour_index, st.neighbour_count, st.neighbour_spring = spare[:3]
        self._list_spare = (*current, st.capacity, self.model.particle_count)
        self.rebuild_count += 1
        self._stats_at_build_pending = True
        self._build_step = self.step_count
        self._after_tail_replay()

    def _after_head_replay(self) -> None:
        """The host side of :meth:`_step_head` under lagged checks."""
        self._kick_pending = False

    def _after_tail_replay(self) -> None:
        """The host side of :meth:`_step_tail` on a step without a check."""
        self._host_check_due = False
        if self.fibres is not None:
            self.fibres.after_captured_step()
        self.step_count += 1
        self.time = self.step_count * self.dt

    def _graph_part(self, key: tuple, body: Callable[[], Any], after_replay: Callable) -> None:
        """``body`` from its graph (:meth:`_graphed`), or run plainly."""
        if not self._graphed(key, body, after_replay):
            body()

    def _step_graphed(self, key: tuple) -> bool:
        """Run this step from its CUDA graph (:meth:`_graphed`)."""
        return self._graphed(key, self._step_launches, self._after_step_replay)

    def _after_step_replay(self) -> None:
        """The host side of :meth:`_step_launches` on a step without a check or rebuild."""
        self._steps_to_check -= 1
        self._kick_pending = False
        self._after_tail_replay()

    def _graphed(self, key: tuple, body: Callable[[], Any], after_replay: Callable) -> bool:
        """Run ``body``'s launches from the CUDA graph of ``key``; False when they must run
        uncaptured (the first time a key is met, so that every module is loaded before a
        capture, or after a failed capture). The host bookkeeping of ``body`` runs in Python
        during the capture and ``after_replay`` repeats it on every replay."""
        if not self._step_graphs_on:  # a capture failed earlier in this step
            return False
        fib = self.fibres
        graph = self._step_graphs.get(key)
        if graph is None:
            if key not in self._step_graphs_seen:
                self._step_graphs_seen.add(key)
                return False
            # steps: two list-array sets x two fibre spring parities x two kick-drift
            # variants x two ring slots of the lagged checks' record (16); rebuild steps as
            # many again as whole graphs (capture_rebuild_steps), else two heads and their
            # tails
            if len(self._step_graphs) >= 64:  # list arrays moved more often than expected
                self._step_graphs.clear()
            if fib is not None:
                fib.set_carrier_motion(self)
                fib.system.capturing = True
            # a failed capture recorded launches that never ran: put the host bookkeeping
            # back and run the step uncaptured
            saved = self._bookkeeping()
            try:
                # several CPU threads: split launches stay split, between graphs
                with self.launcher.capture() as capture:
                    body()  # its host bookkeeping runs here, once
            except Exception as err:  # noqa: BLE001 - any capture failure
                import warnings

                self._restore_bookkeeping(saved)
                if key[0] == "rebuild":  # only the rebuild steps lose their graphs
                    self._capture_rebuild_steps = False
                    what = "rebuild steps run as head and tail graphs around a plain rebuild"
                else:
                    self._step_graphs_on = False
                    what = "the run goes on with plain launches"
                warnings.warn(
                    f"graph capture of step {self.step_count} failed ({err}); {what} "
                    f"(settings.cuda_graphs = false silences this)",
                    stacklevel=4,
                )
                return False
            finally:
                if fib is not None:
                    fib.system.capturing = False
            self._step_graphs[key] = capture.graph
            replay(capture.graph)
            return True
        if fib is not None:
            fib.set_carrier_motion(self)
        replay(graph)
        after_replay()
        return True

    def _bookkeeping(self) -> tuple:
        """The host-side state one step changes (see _step_graphed)."""
        fib = self.fibres
        extra = () if fib is None else (fib.current, fib._torque_steps, fib.system._substeps_done)
        base = (self._steps_to_check, self._host_check_due, self.step_count, self.time)
        st = self.state
        # a rebuild step's graph (capture_rebuild_steps) also swaps the list sets
        lists = (
            st.neighbour_index,
            st.neighbour_count,
            st.neighbour_spring,
            st.capacity,
            getattr(self, "_list_spare", None),  # set by the first build
            self.rebuild_count,
            self._build_step,
            self._stats_at_build_pending,
        )
        return base + (self._kick_pending, lists) + extra

    def _restore_bookkeeping(self, saved: tuple) -> None:
        self._steps_to_check, self._host_check_due, self.step_count, self.time = saved[:4]
        self._kick_pending = saved[4]
        st = self.state
        (
            st.neighbour_index,
            st.neighbour_count,
            st.neighbour_spring,
            st.capacity,
            self._list_spare,
            self.rebuild_count,
            self._build_step,
            self._stats_at_build_pending,
        ) = saved[5]
        if self.fibres is not None:
            fib = self.fibres
            fib.current, fib._torque_steps, fib.system._substeps_done = saved[6:]

    def _step_once(self) -> None:
        if self._lagged_checks:
            self._plan_step()
        key = self._step_graph_key()
        if key is None or not self._step_graphed(key):
            if not self._rebuild_step_graphed():
                self._step_launches()
        if self._lagged_checks:
            self._record_host_flags()
        self._end_step_kick()

    def _end_step_kick(self) -> None:
        """The step's second half kick, or its deferral into the next kick-drift
        (``fuse_kicks``). Launched here, outside any step graph, so that a graph holds the
        same launches whether or not its kick is deferred: graphs differ only by the
        kick-drift variant."""
        from .kernels.integrate import particle_kick

        st, md = self.state, self.model
        n = md.particle_count
        # the kick-drift just run (launched or replayed) did any pending kick
        self._kick_pending = bool(n and self._defer_kick)
        if self.energy is not None:  # the step's share of the ledger, before the kick
            self.energy.before_kick()
        if n and not self._defer_kick:
            self.launcher.launch(
                particle_kick,
                n,
                inputs=[
                    md.particle_mass,
                    md.particle_inertia,
                    st.particle_force,
                    st.particle_torque,
                    st.particle_rolling,
                    wp.vec3(*self.scene.gravity),
                    self.dt,
                ],
                outputs=[st.particle_velocity, st.particle_angular_velocity],
            )

    def _kick_drift_arguments(self) -> tuple[list, list]:
        """The kick-drift kernel's inputs and outputs (without ``first``)."""
        st, md = self.state, self.model
        inputs = [
            md.particle_mass,
            md.particle_inertia,
            md.particle_radius,
            st.particle_force,
            st.particle_torque,
            st.particle_rolling,
            st.position_at_build,
            wp.vec3(*self.scene.gravity),
            self.dt,
            MAX_STEP_FRACTION,
            0.5 * self.skin,
        ]
        outputs = [
            st.particle_position,
            st.particle_velocity,
            st.particle_angular_velocity,
            st.guard,
            st.rebuild_flag,
            self._neighbour_stats,
        ]
        return inputs, outputs

    def _step_launches(self) -> None:
        """One step's launches, in order: the head (kick-drift, the rebuild decision), the
        list rebuild where due, the tail (forces, fibres, coupling, the flag record). On CUDA
        with the fibre stream the fibre advance is launched first, on its own stream
        (:meth:`_fork_fibre_advance`), so that it runs beside the head and any rebuild too."""
        forked = self._fork_fibre_advance()
        if self._step_head():
            self._rebuild_neighbours(in_step=True)
        self._step_tail(fibres_forked=forked)

    def _fibre_stream_due(self) -> bool:
        """Whether this step advances the fibres on the CUDA fibre stream: not at step 0,
        which loads every kernel module and stays on one stream."""
        return (
            self._fibre_stream is not None
            and bool(self.model.particle_count)
            and (self.step_count > 0)
        )

    def _fork_fibre_advance(self) -> bool:
        """CUDA, fibre stream due: launch the fibre advance on the fibre stream, then record
        ``_fibre_nodes_event``, which the coupling waits for: that joins the fork (the tail
        adds the root torque to its sum on the main stream, after the coupling).
        Entering the stream's scope makes it wait for the main stream's work so far (the
        previous step's coupling wrote the node loads this advance reads). The fibre advance
        touches fibre arrays only, the head, rebuild and particle forces particle arrays
        only: bitwise the one-stream order. Returns whether it launched; the tail joins."""
        if not self._fibre_stream_due():
            return False
        stream = self._fibre_stream
        with wp.ScopedStream(stream):
            self.fibres.advance_nodes(self)
            stream.record_event(self._fibre_nodes_event)
        return True

    def _step_head(self) -> bool:
        """The kick-drift (with the rebuild test fused or after it) and the host's rebuild
        decision; returns whether this step rebuilds the list. Under lagged checks it reads
        nothing from the device (the decision was planned: _plan_step), so a graph can hold
        it (_rebuild_step_graphed)."""
        st, md = self.state, self.model
        n = md.particle_count
        rebuild = False
        if n:
            # host checks every step: the flag is read after this step's test (a K > 1 run
            # clears it at its checks: _deferred_check)
            fused_test = self._rebuild_test != "none"
            if self.check_interval == 1 and fused_test:
                st.rebuild_flag.zero_()
            inputs, outputs = self._kick_drift_arguments()
            kernel = self._k_kick_drift[self._kick_pending]
            block = self._kick_drift_block
            if block is None:
                self.launcher.launch(kernel, n, inputs=inputs, outputs=outputs)
            else:  # a thread per block of spheres (kernels/integrate_batched.py)
                self.launcher.launch(
                    kernel,
                    -(-n // block),
                    inputs=[*inputs, block, n],
                    outputs=outputs,
                    min_chunk=max(1, MIN_CHUNK // block),
                )
            self._kick_pending = False
            if self._lagged_checks:
                if self._rebuild_test != "stats":
                    self._launch_displacement_stats()
                rebuild = self._rebuild_planned
            elif self.check_interval == 1:
                if not fused_test:
                    st.rebuild_flag.zero_()
                    self.launcher.run(
                        self._k_displacement,
                        n,
                        [
                            st.particle_position,
                            st.position_at_build,
                            0.5 * self.skin,
                            st.rebuild_flag,
                        ],
                    )
                flags = np.concatenate([st.rebuild_flag.numpy(), st.guard.numpy()])
                if flags[1]:
                    self._raise_guard(int(flags[1]), int(flags[2]))
                rebuild = bool(flags[0])
            else:
                rebuild = self._deferred_check()
            rebuild = rebuild or bool(
                self.scene.settings.rebuild_interval
                and self.step_count % self.scene.settings.rebuild_interval == 0
            )
        return rebuild

    def _step_tail(self, fibres_forked: bool = False) -> None:
        """The step after the kick-drift and any rebuild: time, forces and fibres (on two
        streams or CPU threads where that pays), the coupling, the flag record of lagged
        checks and the step counter. Reads nothing from the device unless a host check is
        due, so a graph can hold it. ``fibres_forked``: :meth:`_fork_fibre_advance` already
        launched the fibre advance (else, on CUDA, it is forked here: a rebuild step's tail
        graph, _rebuild_step_graphed, cannot join a fork made in its head graph)."""
        from .kernels.integrate import advance_time

        st, md = self.state, self.model
        n = md.particle_count
        fib = self.fibres
        # with lagged checks the record's kernel also adds the fibre torque sum (one launch
        # and one graph node instead of two): the advance is then the nodes' alone
        fused_torque = self._lagged_checks and fib is not None and self.fuse_torque_record
        self.launcher.run(advance_time, 1, [st.time, wp.float64(self.dt)])
        if self._overlap_fibres():
            # two CPU threads: the fibre advance (fibre arrays only) runs beside the
            # particles' wall and pair forces (particle arrays only); the coupling, which
            # reads both, waits for it. Disjoint writes: bitwise the sequential order.
            # With couple_beside_pairs the coupling follows the advance on its thread,
            # its particle loads set aside and added after the join (bitwise the same
            # single addition per particle: FibreCoupling.add_particle_loads)
            # In a step graph the two parts are graphs replayed on the two threads
            # (parallel.SegmentedCapture.fork).
            advance = fib.advance_nodes if fused_torque else fib.advance
            aside = self.couple_beside_pairs
            try:
                self.launcher.fork(
                    lambda: self._advance_fibres_aside(advance, aside), self._particle_forces
                )
            except BaseException:
                # a failed (or interrupted) step must not leave set-aside loads that the next
                # step's contact kernel would add to
                fib.discard_particle_loads()
                raise
            if aside:
                fib.add_particle_loads(self)
            else:
                fib.couple(self, history_dt=self.dt)
        elif fibres_forked or self._fibre_stream_due():
            # CUDA: the same split on two streams. The fibre sub-steps are a chain of small
            # latency-bound kernels on a few SMs, so the wall and pair kernels fill the rest
            # of the GPU meanwhile; inside a step graph's capture the fork and joins become
            # graph edges. The critical path is the fibre advance and the coupling: the
            # coupling's particle test runs before it waits for the nodes' event (which
            # joins the fork), the torque sum after the coupling.
            main = wp.get_stream(self.device)
            if not fibres_forked:
                self._fork_fibre_advance()
            self._particle_forces()
            fib.test_particles(self)
            main.wait_event(self._fibre_nodes_event)
            fib.couple(self, history_dt=self.dt, particles_tested=True)
            # the torque sum on the main stream, after the coupling: the build's conditional
            # node pauses the capture, which CUDA refuses while a forked stream has unjoined
            # work (error 904) and after which that stream is outside the capture (error 905)
            if not fused_torque:
                fib.accumulate_torque()
        else:
            if fib is not None:
                (fib.advance_nodes if fused_torque else fib.advance)(self)
            if n:
                self._compute_forces()
        torque = fib.torque_sum_arguments() if fused_torque else None
        if self._lagged_checks:
            self._pack_host_flags(torque)
        self.step_count += 1
        self.time = self.step_count * self.dt

    def _advance_fibres_aside(self, advance: Callable[[Simulation], None], couple: bool) -> None:
        """The second CPU thread's part of a step (_step_tail): the fibre advance and, with
        ``couple``, the particle-fibre coupling, which reads the particles' positions and
        velocities (not written during the forces) and sets its particle loads aside."""
        advance(self)
        if couple:
            self.fibres.couple(self, history_dt=self.dt, aside=True)

    def _deferred_check(self) -> bool:
        """Host checks at most every ``check_interval`` = K > 1 steps (the GPU's default): the
        displacement kernel keeps sticky statistics, read in one copy at a check, so the steps
        between need no device-to-host synchronisation. At a check, with d_max the largest
        displacement since the build and s_max the largest distance a particle moved in one
        step since the last check, the list stays valid for m = floor((skin/2 - d_max) /
        (2 s_max)) more steps (a factor 2 on the speed for the accelerations to come): rebuild
        now when m < 1, else look again after min(K, m) steps (the first look after a
        rebuild outside a check is the next step). A step that ran on a list a particle had
        already outrun (the sticky ``exceeded``) is counted in ``stale_list_steps``, warned
        about, and halves K. Returns whether to rebuild now."""
        st = self.state
        if self._rebuild_test != "stats":
            self._launch_displacement_stats()
        self._steps_to_check -= 1
        self._host_check_due = self._steps_to_check <= 0
        if not self._host_check_due:
            return False
        guard = st.guard.numpy()
        if guard[0]:
            self._raise_guard(int(guard[0]), int(guard[1]))
        self._last_check_step = self.step_count + 1
        exceeded = bool(st.rebuild_flag.numpy()[0])
        d2, s2 = (float(v) for v in self._neighbour_stats.numpy())
        st.rebuild_flag.zero_()
        self._neighbour_stats.zero_()
        if exceeded:
            self.stale_list_steps += 1
            import warnings

            warnings.warn(
                f"a particle moved more than half the neighbour skin between two host checks "
                f"(t = {self.time:.6g} s, step {self.step_count}, check_interval "
                f"{self.check_interval}): a pair may have been missed for up to "
                f"{self.check_interval} steps; halving check_interval",
                stacklevel=3,
            )
            self.check_interval = max(1, self.check_interval // 2)
        step = math.sqrt(s2)
        margin = 0.5 * self.skin - (0.0 if exceeded else math.sqrt(d2))
        rebuild = exceeded or margin <= 2.0 * step
        if rebuild:
            margin = 0.5 * self.skin  # a fresh list: d_max = 0
        steps = int(margin / (2.0 * step)) if step > 0.0 else self.check_interval
        self._steps_to_check = max(1, min(self.check_interval, steps))
        return rebuild

    def _launch_displacement_stats(self) -> None:
        """The rebuild test with statistics in its own launch (the kick-drift does it when
        fuse_rebuild_test is on)."""
        st = self.state
        wp.launch(
            self._k_displacement_stats,
            self.model.particle_count,
            inputs=[
                st.particle_position,
                st.position_at_build,
                st.particle_velocity,
                0.5 * self.skin,
                self.dt,
            ],
            outputs=[st.rebuild_flag, self._neighbour_stats],
            device=self.device,
        )

    def _raise_guard(self, code: int, particle: int) -> None:
        x = self.state.particle_position.numpy()[particle]
        v = self.state.particle_velocity.numpy()[particle]
        particle = self.particle_index(particle)
        self.probes.flush()
        when = f"t = {self.time:.6g} s (step {self.step_count})"
        if self.check_interval > 1:  # the flag is sticky: it tripped since the last check
            since = self.step_count + 1 - self._last_check_step
            when = (
                f"t = {self.time:.6g} s (found at the host check of step "
                f"{self.step_count}; it tripped within the last {since} steps)"
            )
        if code == 1:
            raise StabilityError(
                f"non-finite state at {when}: particle "
                f"{particle} at {x.tolist()} with velocity {v.tolist()}; the time step "
                f"({self.dt:.3e} s) is probably above the stable bound "
                f"({self.time_step_report.stable_bound:.3e} s): lower time_step.dt or "
                f"time_step.rayleigh_fraction"
            )
        r = float(self.model.init.radius[particle])
        if code == 3:
            raise StabilityError(
                f"particle {particle} escaped the tube at {when}: it is at {x.tolist()}, "
                f"wholly outside the tube wall, "
                f"moving at {np.linalg.norm(v):.3g} m/s; it tunnelled through the wall or "
                f"started outside: lower time_step.rayleigh_fraction, raise the wall's "
                f"stiffness, or move the particle inside"
            )
        raise StabilityError(
            f"particle {particle} moved {np.linalg.norm(v) * self.dt:.3g} m in one step "
            f"(> {MAX_STEP_FRACTION} of its radius {r:.3g} m) at {when}, at "
            f"{x.tolist()} with speed {np.linalg.norm(v):.3g} m/s: risk of tunnelling through "
            f"walls or fibres; lower time_step.rayleigh_fraction or time_step.dt"
        )

    # ------------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps of ``dt``, sampling probes at the scene's cadence. On return
        the state is at the full step (velocities too: a step whose kick was fused into the
        next kick-drift is never the last one of a call, see ``fuse_kicks``)."""
        n = int(n)
        if n > 0 and self.step_count == 0:
            self.probes.initial_frame()  # the t = 0 frame, before the first step
        for k in range(n):
            if self.bonds is not None:
                self.bonds.form_if_due(self)  # at formation_time (host; clears step graphs)
            self._defer_kick = (
                self.fuse_kicks
                and k < n - 1
                and self.feed is None
                and not self.probes.frame_due(self.step_count + 1)
            )
            self._step_once()
            if self.feed is not None:
                self.feed.after_step()  # open-feed insertion/removal events (feed.py)
            self.probes.after_step()

    def run(
        self,
        duration: float | None = None,
        *,
        record: str | None = None,
        progress: bool = False,
        usd_trajectory: str | None = None,
        checkpoint: str | None = None,
        checkpoint_every: float | None = None,
        final_checkpoint: bool | None = None,
    ) -> Results:
        """Run for ``duration`` [s] (default: the scene's), optionally recording to ``.rrd``.

        ``final_checkpoint``: also write the checkpoint when the run ends (default: when
        ``checkpoint_every`` is given), so the file holds the end state, not the last periodic
        one. Every checkpoint keeps this run's end time (``run_target``), which a resumed
        run continues to when given no duration (``warpscrew run --resume``).

        The recording streams while the run goes; an exception or Ctrl-C leaves a readable
        file with everything up to that point.

        With ``checkpoint`` (a path), SIGINT and SIGTERM finish the current step, write a
        checkpoint there (atomically), flush and close the sinks and raise
        :class:`~warpscrew.checkpoint.RunInterrupted` (a KeyboardInterrupt whose message says
        how to resume); ``checkpoint_every`` [s of simulated time] also writes one every so
        often (on step counts that are multiples of round(S / dt), so a resumed run keeps the
        cadence). The previous signal handlers are restored on return.
        """
        import signal
        import threading

        from .checkpoint import RunInterrupted

        duration = self.scene.duration if duration is None else float(duration)
        if not (duration > 0 and math.isfinite(duration)):
            raise SceneError("run", "duration", duration, "a finite number > 0 [s]")
        from .budget import check_run

        check_run(self.scene, self.device, self.dt, duration)  # steps, wall time, probe memory
        every = 0
        if checkpoint_every is not None:
            if checkpoint is None:
                raise SceneError(
                    "run",
                    "checkpoint_every",
                    checkpoint_every,
                    "a checkpoint path as well (checkpoint=PATH)",
                )
            ce = float(checkpoint_every)
            if not (ce > 0 and math.isfinite(ce)):
                raise SceneError(
                    "run",
                    "checkpoint_every",
                    checkpoint_every,
                    "a finite number > 0 [s of simulated time]",
                )
            every = max(1, int(round(ce / self.dt)))
        steps = int(round(duration / self.dt))
        self.probes.end_step = self.step_count + steps  # a frame at the end time
        self.run_target = self.time + steps * self.dt
        if record is not None:
            self.probes.attach_recorder(record)
        if usd_trajectory is not None:
            self.probes.attach_usd(usd_trajectory)
        caught: list[int] = []
        previous: dict[int, Any] = {}
        if checkpoint is not None and threading.current_thread() is threading.main_thread():

            def _on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
                caught.append(signum)  # checked between steps: never stop mid-step

            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, _on_signal)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=steps, unit="step", desc=self.scene.name, dynamic_ncols=True)
        t0 = _time.perf_counter()
        try:
            done = 0
            chunk = max(1, steps // 200)
            while done < steps and not caught:
                k = min(chunk, steps - done)
                left = k
                while left and not caught:
                    # steps in blocks of at most RUN_BLOCK_STEPS: within a block the kicks
                    # are fused into the next kick-drift (step()), and a signal or a due
                    # checkpoint is handled between blocks, ending at a full step
                    m = min(left, RUN_BLOCK_STEPS)
                    if every:
                        m = min(m, every - self.step_count % every)
                    self.step(m)
                    done += m
                    left -= m
                    if every and self.step_count % every == 0:
                        self.save_checkpoint(checkpoint)
                if bar is not None:
                    bar.update(k - left)
                    bar.set_postfix_str(self.probes.postfix(), refresh=False)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.synchronize()
            self.results.wall_time += _time.perf_counter() - t0
            if bar is not None:
                bar.close()
            self.probes.flush()
            if record is not None or usd_trajectory is not None:
                self.probes.close_sinks()
        if caught:
            self.save_checkpoint(checkpoint)
            raise RunInterrupted(caught[0], checkpoint, self.time, self.step_count)
        final = bool(every) if final_checkpoint is None else bool(final_checkpoint)
        if checkpoint is not None and final and not (every and self.step_count % every == 0):
            self.save_checkpoint(checkpoint)  # the end state (a periodic one may be older)
        elif final and checkpoint is None:
            raise SceneError("run", "final_checkpoint", True, "a checkpoint path as well")
        return self.results

    def set_threads(self, threads: int | None) -> None:
        """Use ``threads`` CPU threads from now on (None: ``WARPSCREW_THREADS`` or every
        available core; CUDA: always 1). Results are bitwise repeatable for a given count;
        another count changes the order of some float32 sums (warpscrew/parallel.py). Step
        graphs and the check interval stay as chosen at construction (a screw built on one
        thread keeps its graphs on two, now with the fibre part and the particle forces as
        two graphs replayed on the two threads); the graphs are captured again for the new
        count."""
        from .parallel import Launcher, resolve_threads

        old = getattr(self, "launcher", None)
        self.threads = resolve_threads(self.device, threads)
        if getattr(self, "energy", None) is not None:  # the ledger's sums run on one thread
            self.threads = 1
        if old is None or old.threads != self.threads:
            if old is not None:
                old.close()
            self.launcher = Launcher(self.device, self.threads)
            if hasattr(self, "_step_graphs"):
                # the graphs hold the old count's ranges (and its launcher's host parts)
                self._step_graphs.clear()
                self._step_graphs_seen.clear()
        if getattr(self, "fibres", None) is not None:
            self.fibres.system.launcher = self.launcher

    def synchronize(self) -> None:
        wp.synchronize_device(self.device)

    # ---- numpy accessors (copies, SI) ----------------------------------------------------
    def positions(self) -> np.ndarray:
        """Particle centres (N, 3) [m], in the scene's particle order."""
        return self._id_order(self.state.particle_position.numpy().astype(np.float64))

    def velocities(self) -> np.ndarray:
        """Particle velocities (N, 3) [m/s], in the scene's particle order."""
        return self._id_order(self.state.particle_velocity.numpy().astype(np.float64))

    def angular_velocities(self) -> np.ndarray:
        """Particle angular velocities (N, 3) [rad/s], in the scene's particle order."""
        return self._id_order(self.state.particle_angular_velocity.numpy().astype(np.float64))

    def radii(self) -> np.ndarray:
        """Particle radii (N,) [m]."""
        return self.model.init.radius.copy()

    def masses(self) -> np.ndarray:
        """Particle masses (N,) [kg]."""
        return self.model.particle_mass_host.copy()

    def fibre_nodes(self) -> np.ndarray:
        """Fibre node positions (n_fibres, n_nodes, 3) [m] (empty if the scene has none)."""
        if self.fibres is None:
            return np.zeros((0, 0, 3))
        return self.fibres.system.nodes()

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of the particles [J] (float64)."""
        m = self.model.particle_mass_host
        r = self.model.init.radius
        v = self.velocities()
        w = self.angular_velocities()
        return float(
            0.5 * np.sum(m * np.sum(v * v, axis=1))
            + 0.5 * np.sum(0.4 * m * r**2 * np.sum(w * w, axis=1))
        )

    def bond_count(self) -> int:
        """The number of intact parallel bonds (0 without bondings or before formation)."""
        return 0 if self.bonds is None else self.bonds.count()

    def contact_count(self) -> int:
        """Touching contacts summed over particles: a particle-particle pair counts twice
        (once on each sphere), walls and fibre segments once."""
        return int(self.state.particle_contacts.numpy().sum())

    def wall_geometry(self) -> list[dict[str, Any]]:
        """Walls as plain dicts for the recording sinks (see warpscrew.recording)."""
        ws = self.model.wall_set
        x = self.model.init.position
        size = float(np.ptp(x, axis=0).max() * 1.5) if len(x) > 1 else 0.2
        out = wall_dicts(ws.planes, ws.tubes, ws.shafts, plane_size=size)
        if self.screw is not None:
            out.extend(self.screw.extra_geometry())
        return out

    def info(self) -> dict[str, Any]:
        return {
            "scene": self.scene.name,
            "device": self.device,
            "particles": self.model.particle_count,
            "dt": self.dt,
            "time_step": self.time_step_report.describe(),
            "fibres": 0 if self.fibres is None else self.fibres.system.fibre_count,
        }

    # ---- checkpoints (warpscrew/checkpoint.py) --------------------------------------------
    def save_checkpoint(self, path: str) -> None:
        """Write the full state (particles, neighbour list and springs, fibres, coupling
        buffers, probes and results, the scene itself) to one file, atomically."""
        from .checkpoint import save

        save(self, path)

    @classmethod
    def resume(
        cls,
        path: str,
        device: str | None = None,
        *,
        scene: Scene | None = None,
        threads: int | None = None,
        check_interval: int | None = None,
        deterministic: bool = False,
    ) -> Simulation:
        """The simulation a checkpoint was written from, ready to continue (bitwise on CPU).

        ``device`` defaults to the one it was written on, ``check_interval`` to the saved one
        on that device (its host-check schedule continues) and to the device's default on
        another. With ``scene``, a checkpoint of another scene is refused, and the scene's
        execution settings (``fibre_kernel``, ``cuda_graphs``, ``neighbour_layout``,
        ``pair_pass``: how, not what, is computed) replace the saved ones. Raises
        :class:`~warpscrew.CheckpointError` for another warpscrew version, another scene or a
        corrupt file. ``deterministic`` as in the constructor (not saved: how, not what)."""
        from .checkpoint import load

        return load(
            path,
            device=device,
            scene=scene,
            check_interval=check_interval,
            threads=threads,
            deterministic=deterministic,
        )

    def _preflight(self) -> None:
        """Scene checks that need the device but no allocation (warpscrew/preflight.py)."""
        from .preflight import check

        check(self)
