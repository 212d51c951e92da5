"""Coupling of the fibre blade (warpscrew.fibre.FibreSystem) to particles and to the drive.

Multi-rate scheme: once per particle step the particle-fibre contact forces are computed (and
applied to particles at once); the fibres then advance over the next particle step in
``substep_count`` inner steps with those forces held constant, clamped to the rotating shaft
and in contact with the tube wall. The drive torque of the fibres is the root reaction averaged
over the inner steps; it is accumulated on the host in float64 between probe frames.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from .errors import CapacityError, SceneError
from .fibre import FibreSystem, FibreWallProps, _quat_mul

if TYPE_CHECKING:
    from .simulation import Simulation

FIBRE_SLOTS = 8
MAX_FIBRE_SLOTS = 64
# fibre segments listed per particle (Verlet list); grows on overflow up to the maximum
FIBRE_CANDIDATES = 32
MAX_FIBRE_CANDIDATES = 512


#: the largest particles x segments tests of one grid-free build of the particle-fibre list that
#: fibre_candidate_search = "auto" takes on CUDA (the default screw: 10 000 x 800 = 8.0e6)
ALL_SEGMENTS_MAX_TESTS = 1 << 24


class FibreCandidates:
    """The particle-fibre Verlet list (kernels/fibre_coupling.py ``fibre_candidates``): per
    particle the segments (with periodic image) within r_i + L_seg/2 + r_f + skin of it at the
    last build, the positions at that build, and the device flag that triggers the next.
    Checkpoints save and restore it (warpscrew/checkpoint.py), so a resumed run continues
    bitwise."""

    def __init__(
        self, n: int, nodes: int, position_dtype, device: str, capacity: int = FIBRE_CANDIDATES
    ) -> None:
        self.n, self.nodes, self.position_dtype, self.device = n, nodes, position_dtype, device
        self.rebuild = wp.ones(1, dtype=int, device=device)  # build at the first coupling
        self.overflow = wp.zeros(1, dtype=int, device=device)
        self.build_count = wp.zeros(1, dtype=int, device=device)  # builds so far (statistic)
        self.position_at_build = wp.zeros(max(n, 1), dtype=position_dtype, device=device)
        self.node_at_build = wp.zeros(max(nodes, 1), dtype=wp.vec3, device=device)
        # the two-pass contact's scratch, one entry per candidate slot (with_scratch)
        self.with_scratch = False
        self.scratch = None
        self.resize(capacity)

    def ensure(self, n: int) -> None:
        """Follow the particle count (an open feed's events change it): fresh arrays for
        ``n`` particles, rebuilt at the next coupling."""
        if n != self.n:
            self.n = n
            self.position_at_build = wp.zeros(
                max(n, 1), dtype=self.position_dtype, device=self.device
            )
            self.resize(self.capacity)

    def resize(self, capacity: int) -> None:
        """Fresh lists of ``capacity`` entries per particle (the next coupling rebuilds)."""
        self.capacity = int(capacity)
        self.candidate = wp.zeros(max(self.n * self.capacity, 1), dtype=int, device=self.device)
        self.candidate_count = wp.zeros(max(self.n, 1), dtype=int, device=self.device)
        self.rebuild.fill_(1)
        self.allocate_scratch()

    def allocate_scratch(self) -> None:
        """The two-pass contact's scratch (kernels/fibre_coupling.py ``ContactScratch``), one
        entry per candidate slot, where ``with_scratch`` asks for it (44 bytes a slot:
        14 MB for 10 000 particles x the default 32 slots); else none. Allocated here,
        outside any graph capture, whenever the lists are."""
        from .kernels.fibre_coupling import ContactScratch

        if not self.with_scratch:
            self.scratch = None
            return
        size = max(self.n * self.capacity, 1)
        scratch = ContactScratch()
        scratch.segment = wp.zeros(size, dtype=int, device=self.device)
        scratch.force = wp.zeros(size, dtype=wp.vec3, device=self.device)
        scratch.torque = wp.zeros(size, dtype=wp.vec3, device=self.device)
        scratch.rolling = wp.zeros(size, dtype=float, device=self.device)
        scratch.spring = wp.zeros(size, dtype=wp.vec3, device=self.device)
        self.scratch = scratch


def _quat_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    s = math.sin(0.5 * angle)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle)])


def _pair_props(pt, a: int, b: int) -> FibreWallProps:
    """The contact properties of material pair (a, b) of the interaction table ``pt``."""
    return FibreWallProps(
        float(pt.youngs[a, b]),
        float(pt.shear[a, b]),
        float(pt.damping[a, b]),
        float(pt.friction[a, b]),
    )


class FibreCoupling:
    """Owns the FibreSystem of a simulation and its contact with particles."""

    def __init__(self, sim: Simulation) -> None:
        scene = sim.scene
        fibres = list(scene.fibres)
        screw = sim.screw
        if screw is not None:
            fibres = fibres + list(screw.fibres)
        self.fibre_specs = fibres  # every fibre of the scene, explicit ones first
        if not fibres:
            raise SceneError("scene", "fibres", 0, "at least one fibre")
        carriers = {f.carrier for f in fibres}
        if len(carriers) > 1:
            raise SceneError(
                "fibres",
                "carrier",
                sorted(map(str, carriers)),
                "a single carrier for all fibres of a scene",
            )
        carrier = carriers.pop()
        self.carrier = carrier
        origin, axis, self._omega_fn, self._angle_fn = (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), None, None
        if carrier == "screw":
            origin, axis = screw.origin, screw.axis
            self._omega_fn, self._angle_fn = screw.omega_at, screw.angle_at
        elif carrier is not None:
            shaft = next(s for s in scene.shafts if s.name == carrier)
            origin, axis = shaft.origin, shaft.axis
            w = shaft.angular_velocity
            self._omega_fn, self._angle_fn = (lambda t: w), (lambda t: w * t)
        tube = screw.tube if screw is not None else (scene.tubes[0] if scene.tubes else None)
        materials = {m.name: m for m in scene.materials}
        fibre_material = fibres[0].material
        self.fibre_material_index = scene.material_index(fibre_material)
        tube_props = None
        pt = sim.model.pair_table
        if tube is not None:
            a, b = self.fibre_material_index, scene.material_index(tube.material)
            if not pt.defined[a, b]:
                raise SceneError(
                    f"interaction {fibre_material!r}/{tube.material!r}",
                    None,
                    None,
                    message=f"no interaction defined between the fibre material "
                    f"{fibre_material!r} and the tube material {tube.material!r}",
                )
            tube_props = _pair_props(pt, a, b)
        fibre_tube = tube
        if tube is not None and screw is not None and screw.periodic:
            # a periodic section is one period of an endless tube: the fibres' tube reaches a
            # fibre length past both ends, so that a tip bending past an end stays in contact.
            # Ending it there let such a tip (the fibres rooted within a fibre length of an
            # end) leave the wall and come back deep inside it, its Hertz force then doing
            # work never stored: the fibre-node speeds of 20-40 m/s of a soak of the default
            # screw and an energy residual of 13 % of the input over 0.06 s (issue 29 item 3;
            # docs/energy.md)
            reach = max(float(f.length) for f in fibres)
            axis_unit = np.asarray(tube.axis, dtype=np.float64)
            axis_unit = axis_unit / np.linalg.norm(axis_unit)
            fibre_tube = dataclasses.replace(
                tube,
                origin=tuple(float(x) for x in np.asarray(tube.origin) - reach * axis_unit),
                length=float(tube.length) + 2.0 * reach,
            )
        fibre_props = None
        if scene.settings.fibre_fibre_contact:  # fibre-fibre pair from the interaction table
            a = self.fibre_material_index
            if not pt.defined[a, a]:
                raise SceneError(
                    f"interaction {fibre_material!r}/{fibre_material!r}",
                    None,
                    None,
                    message=f"no interaction defined between the fibre "
                    f"material {fibre_material!r} and itself "
                    f"(settings.fibre_fibre_contact is on)",
                )
            fibre_props = _pair_props(pt, a, a)
        self.system = FibreSystem.from_fibres(
            fibres,
            materials,
            device=sim.device,
            settings=scene.settings,
            carrier_origin=origin,
            carrier_axis=axis,
            tube=fibre_tube,
            tube_contact=tube_props,
            gravity=scene.gravity,
            fibre_contact=fibre_props,
        )
        if screw is not None and len(screw.fibre_nodes0):
            self._prebend(screw, len(scene.fibres))
        self.sim = sim
        # the drive torque of the fibres is summed on the device, read at probe cadence
        self._torque_device = wp.zeros(1, dtype=wp.float64, device=sim.device)
        self._node_scatter: list[list[wp.array]] = []  # per-thread node loads (couple)
        # the particles' fibre-contact loads while another CPU thread forms the wall and pair
        # loads (couple(aside=True), add_particle_loads): force, torque, rolling, contacts
        self._particle_loads: list[wp.array] = []
        self._torque_sum = 0.0
        self._torque_steps = 0
        self._build(sim)

    # ------------------------------------------------------------------------------------
    def _prebend(self, screw, first: int) -> None:
        """Start the screw's fibres on their bent arcs (tip at the wall), moving rigidly with
        the shaft's initial speed, instead of straight through the wall."""
        fs = self.system
        npf = fs.nodes_per_fibre
        pos = fs.node_position.numpy().reshape(-1, npf, 3)
        quat = fs.node_orientation.numpy().reshape(-1, npf, 4)
        vel = np.zeros_like(pos)
        ang = np.zeros_like(pos)
        a = np.asarray(screw.axis)
        o = np.asarray(screw.origin)
        omega = screw.omega_at(0.0)
        for k in range(screw.fibre_nodes0.shape[0]):
            f = first + k
            nodes = screw.fibre_nodes0[k]
            tang = screw.fibre_tangents0[k]
            d0 = tang[0]
            q0 = quat[f, 0].copy()
            for j in range(npf):
                angle = math.atan2(float(np.cross(d0, tang[j]) @ a), float(d0 @ tang[j]))
                quat[f, j] = _quat_mul(_quat_axis_angle(a, angle), q0)
            pos[f] = nodes
            vel[f] = np.cross(omega * a, nodes - o)
            ang[f] = omega * a
        fs.node_position.assign(pos.reshape(-1, 3).astype(np.float32))
        fs.node_orientation.assign(quat.reshape(-1, 4).astype(np.float32))
        fs.node_velocity.assign(vel.reshape(-1, 3).astype(np.float32))
        fs.node_angular_velocity.assign(ang.reshape(-1, 3).astype(np.float32))

    def _build(self, sim: Simulation) -> None:
        from .kernels.fibre_coupling import make_particle_fibre_kernel

        fs = self.system
        n = sim.model.particle_count
        self.segment_count = fs.fibre_count * fs.segments
        seg_len = max(f.length / f.segments for f in self.fibre_specs)
        self.fibre_radius = float(fs.node_radius.numpy().max())
        rmax = sim.model.particle_radius_max
        # a segment's midpoint is within L/2 of every point of it
        self.query_extra = 0.5 * seg_len + self.fibre_radius
        # fibre nodes are not wrapped into the periodic section; a node strays past a seam by
        # less than a fibre length, so a particle farther than that (plus its query radius)
        # from a seam has no partner across it
        longest = max(f.length for f in self.fibre_specs)
        # (+ half the skin: particles are wrapped only at neighbour rebuilds)
        self.image_reach = (
            rmax * (1.0 + 0.5 * sim.scene.settings.neighbour_skin) + self.query_extra + longest
        )
        # twice the query radius on the CPU: 8 cells per query instead of 27 over a sparse
        # set of segments (particle-fibre contact 17 -> 9.3 ms on the default screw)
        from .simulation import grid_cell_factor

        self.cell = max(grid_cell_factor(sim.device) * (rmax + self.query_extra), 1e-6)
        self.capacity = FIBRE_SLOTS
        dev = sim.device
        self.slot_segment = [
            wp.full(max(n * self.capacity, 1), -1, dtype=int, device=dev) for _ in range(2)
        ]
        self.spring = [
            wp.zeros(max(n * self.capacity, 1), dtype=wp.vec3, device=dev) for _ in range(2)
        ]
        self.current = 0
        self.midpoint = wp.zeros(self.segment_count, dtype=wp.vec3, device=dev)
        # each fibre's bounding sphere of its midpoints at the last build (all_segments)
        self.fibre_center = wp.zeros(fs.fibre_count, dtype=wp.vec3, device=dev)
        self.fibre_bound = wp.zeros(fs.fibre_count, dtype=float, device=dev)
        self.grid = wp.HashGrid(32, 32, 32, device=dev)
        self.overflow = wp.zeros(2, dtype=int, device=dev)  # (largest count, a particle)
        s = sim.scene.settings
        # the Verlet list of fibre segments has its own skin: the fibre tips sweep ~16 um per
        # step at 400 rpm, so the sphere list's skin (0.3 r) rebuilt it every 2 steps at ~2 ms
        # (CPU, default screw); 1.2 r every ~16 (settings.fibre_list_skin, docs/fibres.md)
        self.skin = s.fibre_list_skin * rmax
        self.candidates = FibreCandidates(
            n,
            fs.fibre_count * fs.nodes_per_fibre,
            wp.vec3d if s.precision == "float64" else wp.vec3,
            dev,
        )
        self._kernel = None
        periodic = sim.screw is not None and sim.screw.periodic
        # "auto": on CUDA the grid-free search where its particles x segments tests per build
        # stay few, under a conditional graph node (below): on the default screw (8.0e6
        # tests) faster than the grid's build, which no conditional node can hold, with the
        # same torque within 1.4e-4; the grid on the CPU, where a build of all pairs would
        # cost a full pass of 8e6 tests
        cuda = wp.get_device(dev).is_cuda
        if s.fibre_candidate_search == "auto":
            few = n * self.segment_count <= ALL_SEGMENTS_MAX_TESTS
            self.candidate_search = "all_segments" if cuda and few else "grid"
        else:
            self.candidate_search = s.fibre_candidate_search
        self._periodic = periodic
        self._settings = s
        self.fibre_bounds_test = True  # selects the candidate kernels, one lane and split
        # CUDA: build the list under a conditional graph node (wp.capture_if) on the device
        # flag, as the CPU does, so the steps between builds launch none of it. For the
        # all_segments build only: with the hash grid's sort and memsets inside, CUDA refuses
        # to instantiate such a step graph; the all_segments build has only kernels in its
        # body. benchmarks/gpu_suite.py "conditional" A/Bs it.
        self.conditional_build_on_cuda = self.candidate_search == "all_segments"
        self._split_candidate_build = False  # (split_candidate_build)
        self._lane_count: wp.array | None = None
        # CUDA: the all-segments build in lanes (the same list; faster on the default screw)
        self.split_candidate_build = cuda and self.candidate_search == "all_segments"
        # the rebuild flag is set by the neighbour list's own displacement tests
        from .kernels.neighbours import displacement_kernel

        self._k_particle_moved = displacement_kernel(s.precision)
        self._contact_prefetch = True  # (contact_prefetch)
        self._two_pass_kernels = None
        if n:
            self._kernel = make_particle_fibre_kernel(
                s.tangential_model, s.rolling_model != "none", periodic, precision=s.precision
            )
        # Simulation(deterministic=True): on CUDA the two-pass contact with ordered node-load
        # atomics (the one-pass kernel's are not ordered), so it stays on
        self._deterministic_cuda = cuda and bool(getattr(sim, "deterministic", False))
        # CUDA: the contact in two launches, a thread per candidate (two_pass_contact)
        self.two_pass_contact = cuda

    @property
    def two_pass_contact(self) -> bool:
        """The particle-fibre contact as two launches, a thread per candidate slot and then a
        thread per particle (kernels/fibre_coupling.py
        ``make_particle_fibre_two_pass_kernels``), instead of a thread walking a particle's
        candidates: the CUDA default. Bitwise the one-pass kernel on the CPU (tests/
        verification/test_fibre_list.py); on the CPU one pass is kept (its threads are few
        and long, and the scratch would only add memory traffic; the two passes would also
        run as one range, not split over CPU threads). Set it before the first step (the
        scratch is allocated with the lists)."""
        return self._two_pass_kernels is not None

    @two_pass_contact.setter
    def two_pass_contact(self, on: bool) -> None:
        from .kernels.fibre_coupling import make_particle_fibre_two_pass_kernels

        s = self._settings
        on = bool(on)
        if self._deterministic_cuda and not on:
            raise SceneError(
                "Simulation(deterministic=True)",
                "fibres.two_pass_contact",
                on,
                "True on CUDA (only the two-pass contact orders its node-load atomics)",
            )
        self._two_pass_kernels = (
            make_particle_fibre_two_pass_kernels(
                s.tangential_model,
                s.rolling_model != "none",
                self._periodic,
                s.precision,
                deterministic=self._deterministic_cuda,
            )
            if on
            else None
        )
        self.candidates.with_scratch = on
        self.candidates.allocate_scratch()

    @property
    def contact_prefetch(self) -> bool:
        """The contact kernel's candidate loop loads the next candidates' codes and nodes
        ahead (kernels/fibre_coupling.py ``make_particle_fibre_kernel``): bitwise the plain
        loop. On by default; off only to measure it (``--attr fibres.contact_prefetch=0``)."""
        return self._contact_prefetch

    @contact_prefetch.setter
    def contact_prefetch(self, on: bool) -> None:
        from .kernels.fibre_coupling import make_particle_fibre_kernel

        self._contact_prefetch = bool(on)
        if self._kernel is not None:
            s = self._settings
            self._kernel = make_particle_fibre_kernel(
                s.tangential_model, s.rolling_model != "none", self._periodic,
                precision=s.precision, prefetch=self._contact_prefetch,
            )  # fmt: skip

    @property
    def fibre_bounds_test(self) -> bool:
        """The all-segments build tests each fibre's bounding sphere before its segments
        (kernels/fibre_coupling.py ``fibre_bounds``): the same list, entry for entry, from
        about an eighth of the tests on the default screw. On by default; off only to measure
        it (benchmarks/gpu_step_anatomy.py ``--attr fibres.fibre_bounds_test=0``)."""
        return self._fibre_bounds_test

    @fibre_bounds_test.setter
    def fibre_bounds_test(self, on: bool) -> None:
        from .kernels.fibre_coupling import fibre_candidate_kernels, split_candidate_kernels

        self._fibre_bounds_test = bool(on)
        precision = self._settings.precision
        self._k_candidates = fibre_candidate_kernels(
            self._periodic, precision, self.candidate_search, self._fibre_bounds_test
        )
        self._k_split_candidates = split_candidate_kernels(
            self._periodic, precision, self._fibre_bounds_test
        )

    @property
    def split_candidate_build(self) -> bool:
        """The all-segments build split over CANDIDATE_SPLIT_LANES threads per particle
        (kernels/fibre_coupling.py split_candidate_kernels; the same list, entry for entry),
        each lane over a range of fibres, testing their bounding spheres first: the CUDA
        default (faster on the default screw as run; split over segments without the
        spheres it was not shown faster). Set it before the first step:
        its lane counts are allocated here, not at a build, which may be inside a
        conditional graph node's body (kernels only)."""
        return self._split_candidate_build

    @split_candidate_build.setter
    def split_candidate_build(self, on: bool) -> None:
        from .kernels.fibre_coupling import CANDIDATE_SPLIT_LANES

        self._split_candidate_build = bool(on)
        n = max(self.candidates.n, 1)
        if on and (
            self._lane_count is None or self._lane_count.shape[0] < n * CANDIDATE_SPLIT_LANES
        ):
            self._lane_count = wp.zeros(
                n * CANDIDATE_SPLIT_LANES, dtype=int, device=self.candidates.device
            )

    # ------------------------------------------------------------------------------------
    def couple(
        self,
        sim: Simulation,
        history_dt: float | None = None,
        particles_tested: bool = False,
        aside: bool = False,
    ) -> None:
        """Particle-fibre contact at the current positions: adds to the particle forces and
        sets the fibres' external node loads for the next fibre advance. ``history_dt`` [s]:
        how far the tangential springs advance (default sim.dt; 0 at set-up);
        ``particles_tested``: :meth:`test_particles` already ran for these positions.
        ``aside``: the particle loads go to zeroed buffers of this coupling instead, so that
        it touches no particle load array while another CPU thread forms the wall and pair
        loads; :meth:`add_particle_loads` adds them after (Simulation._step_tail)."""
        fs = self.system
        n = sim.model.particle_count
        if not n:
            fs.node_external_force.zero_()
            fs.node_external_torque.zero_()
            return
        st, md = sim.state, sim.model
        cl = self._update_candidates(sim, particles_tested)  # zeroes the node loads too
        src, dst = self.current, 1 - self.current
        # the contact kernels' model, state in and parameters, then their outputs: the contact
        # slots and the particle sums (the node loads follow per range: _contact_one_pass)
        inputs = [
            md.particle_radius,
            md.particle_mass,
            md.particle_material,
            fs.node_mass,
            fs.node_radius,
            fs.segments,
            self.fibre_material_index,
            md.pairs,
            cl.candidate,
            cl.candidate_count,
            cl.capacity,
            st.particle_position,
            st.particle_velocity,
            st.particle_angular_velocity,
            fs.node_position,
            fs.node_velocity,
            fs.node_angular_velocity,
            self.slot_segment[src],
            self.spring[src],
            self.capacity,
            sim.period,
            sim.dt if history_dt is None else history_dt,
        ]
        loads = [st.particle_force, st.particle_torque, st.particle_rolling, st.particle_contacts]
        if aside:  # zero where add_particle_loads consumed them (one pass instead of two)
            if not self._particle_loads or self._particle_loads[0].shape[0] != n:
                self._particle_loads = [wp.zeros_like(a) for a in loads]
            loads = self._particle_loads
        outputs = [self.slot_segment[dst], self.spring[dst], *loads]
        main = [fs.node_external_force, fs.node_external_torque]
        if self._two_pass_kernels is not None:
            self._contact_two_pass(sim, inputs, outputs, main)
        else:
            self._contact_one_pass(sim, [*inputs, *outputs], main)
        # the overflow flag is sticky: read (and cleared) when the simulation reads its other
        # flags, every step on the CPU, every check_interval steps on the GPU
        over, who = 0, 0
        if sim._host_check_due:
            over, who = (int(v) for v in self.overflow.numpy())
            self.overflow.zero_()
        if over:
            self.discard_particle_loads()  # a step that fails adds no set-aside loads
            x = st.particle_position.numpy()[who]
            who = sim.particle_index(who)
            raise CapacityError(
                f"particle-fibre contact list overflow at t = {sim.time:.6g} s (step "
                f"{sim.step_count}): particle {who} at {x.tolist()} touches at least {over} "
                f"fibre segments, above the capacity {self.capacity}; "
                f"this means fibres are packed tighter than a particle diameter -- coarsen "
                f"screw.fibre_segments or check the fibre gap"
            )
        if fs.treatment == "quasi_static":  # the massless fibres take these contacts implicitly
            periodic = sim.screw is not None and sim.screw.periodic
            fs.set_particle_contact_stiffness(
                md.particle_radius,
                md.particle_material,
                st.particle_position,
                self.fibre_material_index,
                md.pairs,
                self.slot_segment[dst],
                self.capacity,
                sim.period if periodic else None,
                deterministic=self._deterministic_cuda,
            )
        self.current = dst

    def discard_particle_loads(self) -> None:
        """Zero the set-aside particle loads of a ``couple(aside=True)`` whose step failed
        before :meth:`add_particle_loads` consumed them."""
        for a in self._particle_loads:
            a.zero_()

    def add_particle_loads(self, sim: Simulation) -> None:
        """Adds the particle loads of the last ``couple(aside=True)`` to the particle load
        arrays and zeroes them for the next (kernels/fibre_coupling.py
        ``add_particle_fibre_loads``)."""
        from .kernels.fibre_coupling import add_particle_fibre_loads

        st = sim.state
        sim.launcher.run(
            add_particle_fibre_loads,
            sim.model.particle_count,
            [
                self.candidates.candidate_count,
                *self._particle_loads,
                st.particle_force,
                st.particle_torque,
                st.particle_rolling,
                st.particle_contacts,
            ],
        )

    def _contact_two_pass(self, sim: Simulation, inputs: list, outputs: list, main: list) -> None:
        """The contact kernels of ``two_pass_contact``: a thread per candidate slot (its
        contact, its node loads ``main``, its particle loads into the scratch), then a thread
        per particle (its contact slots and load sums, ``outputs``); ``inputs`` as the
        one-pass kernel's (see :meth:`couple`)."""
        cl = self.candidates
        n = sim.model.particle_count
        per_candidate, gather = self._two_pass_kernels
        sim.launcher.run(per_candidate, n * cl.capacity, [*inputs, cl.scratch, *main])
        gather_inputs = [cl.candidate_count, cl.capacity, cl.scratch, self.capacity]
        sim.launcher.run(gather, n, [*gather_inputs, *outputs, self.overflow])

    def _contact_one_pass(self, sim: Simulation, common: list, main: list) -> None:
        """The one-pass contact kernel over the particles, ``common`` its arguments up to the
        node loads ``main`` (split over CPU threads, each range past the first scattering its
        node loads into its own arrays, added in range order)."""
        from .kernels.fibre_coupling import add_node_loads

        fs = self.system
        n = sim.model.particle_count
        ranges = sim.launcher.ranges(n)
        # with several CPU threads, range k > 0 scatters its node loads into its own arrays
        while len(self._node_scatter) < ranges - 1:
            self._node_scatter.append([wp.zeros_like(a) for a in main])
        for buffers in self._node_scatter[: ranges - 1]:
            for a in buffers:
                a.zero_()
        sim.launcher.launch_each(
            self._kernel,
            n,
            lambda k: common + (main if k == 0 else self._node_scatter[k - 1]) + [self.overflow],
        )
        for buffers in self._node_scatter[: ranges - 1]:  # in range order: deterministic
            wp.launch(
                add_node_loads,
                fs.node_external_force.shape[0],
                inputs=buffers,
                outputs=main,
                device=sim.device,
            )

    def test_particles(self, sim: Simulation) -> None:
        """The particles' half of the fibre list's rebuild test (a particle moved more than
        skin/2 since the build sets ``rebuild``): it reads particle positions only, so on
        CUDA it runs before the coupling waits for the fibre advance (Simulation._step_tail).
        """
        cl = self.candidates
        cl.ensure(sim.model.particle_count)
        sim.launcher.run(
            self._k_particle_moved,
            sim.model.particle_count,
            [sim.state.particle_position, cl.position_at_build, 0.5 * self.skin, cl.rebuild],
        )

    def _update_candidates(
        self, sim: Simulation, particles_tested: bool = False
    ) -> FibreCandidates:
        """Rebuild the Verlet list of fibre segments where the device says so: the flag is set
        when a particle or a fibre node moved more than skin/2 since the last build (or at
        the first coupling, or after a resize). On the CPU the build (:meth:`_build_candidates`:
        segment midpoints, their hash grid, the candidate kernel, the node snapshot) runs
        under ``wp.capture_if`` on that flag, read directly, so the steps between builds
        launch none of it. On CUDA it is launched every step (reading the flag would
        synchronise) and each of its kernels acts only where the flag is set: the same lists
        either way. A list overflow grows the capacity and rebuilds: read at once where host
        reads are free (check_interval 1, the CPU), else at the next host check. The nodes'
        test also zeroes their external loads, which the contact kernel then adds to."""
        from .kernels.fibre_coupling import node_moved_clear_loads

        fs, cl = self.system, self.candidates
        cl.ensure(sim.model.particle_count)
        nodes = fs.node_position.shape[0]
        half_skin = 0.5 * self.skin
        run = sim.launcher.run  # replays recorded launches (warpscrew/parallel.py)
        if not particles_tested:
            self.test_particles(sim)
        # the nodes' rebuild test, and their external loads zeroed for this coupling
        run(
            node_moved_clear_loads,
            nodes,
            [
                fs.node_position,
                cl.node_at_build,
                half_skin,
                cl.rebuild,
                fs.node_external_force,
                fs.node_external_torque,
            ],
        )
        device = wp.get_device(sim.device)
        while True:
            # CUDA: launched every step (reading the flag would synchronise). A conditional
            # graph node around the grid build captures, but CUDA refuses to instantiate that
            # step graph (cudaGraphInstantiate: invalid argument; the hash grid's sort and
            # memsets inside the body), so on CUDA the conditional is for the grid-free build
            # only (conditional_build_on_cuda)
            if device.is_cuda and not (
                self.conditional_build_on_cuda and self.candidate_search == "all_segments"
            ):
                self._build_candidates(sim)
            else:
                # a cut of a segmented capture (several CPU threads) would move the body's
                # split launches out of the condition: record them in order instead
                with sim.launcher.no_cuts():
                    wp.capture_if(cl.rebuild, on_true=self._build_candidates, sim=sim)
            if not (sim.check_interval == 1 or sim._host_check_due):
                break
            need = int(cl.overflow.numpy()[0])
            if need == 0:
                break
            if need > MAX_FIBRE_CANDIDATES:
                raise CapacityError(
                    f"particle-fibre candidate list overflow at t = {sim.time:.6g} s (step "
                    f"{sim.step_count}): a particle has {need} fibre segments within "
                    f"{self.query_extra + self.skin:.3g} m of its surface, above "
                    f"{MAX_FIBRE_CANDIDATES}; the fibres are packed far tighter than a "
                    f"particle diameter -- coarsen screw.fibre_segments or lower "
                    f"settings.neighbour_skin"
                )
            cl.overflow.zero_()
            cl.resize(min(MAX_FIBRE_CANDIDATES, max(need, 2 * cl.capacity)))
        return cl

    def _build_candidates(self, sim: Simulation) -> None:
        """Segment midpoints and the fibres' bounding spheres, the midpoints' hash grid (grid
        search) and the candidate lists (kernels/fibre_coupling.py
        ``fibre_candidates``), then the fibre nodes' positions at this build. The candidate
        and snapshot kernels act only where ``rebuild`` is set, which is cleared last; the
        midpoints are rewritten either way (nothing else reads them)."""
        from .kernels.fibre_coupling import clear_flag, fibre_bounds, fibre_node_snapshot

        fs, cl = self.system, self.candidates
        # the midpoints, and each fibre's bounding sphere, which the all-segments build tests
        # first (one thread per fibre, for every search: the grid files the midpoints)
        sim.launcher.run(
            fibre_bounds,
            fs.fibre_count,
            [fs.node_position, fs.segments, self.midpoint, self.fibre_center, self.fibre_bound],
        )
        if self.candidate_search == "grid":
            self.grid.build(self.midpoint, self.cell)
        if self.split_candidate_build and self.candidate_search == "all_segments":
            self._build_candidates_split(sim)
        else:
            self._build_candidates_single(sim)
        sim.launcher.run(
            fibre_node_snapshot,
            fs.node_position.shape[0],
            [cl.rebuild, fs.node_position, cl.node_at_build, cl.build_count],
        )
        # a kernel, not a memset: the body of a conditional graph node holds kernels only
        sim.launcher.run(clear_flag, 1, [cl.rebuild])

    def _build_candidates_split(self, sim: Simulation) -> None:
        """The all-segments candidate kernels, CANDIDATE_SPLIT_LANES threads per particle."""
        from .kernels.fibre_coupling import CANDIDATE_SPLIT_LANES as lanes

        cl, st, md = self.candidates, sim.state, sim.model
        n = md.particle_count
        if self._lane_count is None or self._lane_count.shape[0] < n * lanes:
            # outside a capture only: the setter allocates before any step (an open feed,
            # which grows n, runs its steps uncaptured)
            self._lane_count = wp.zeros(n * lanes, dtype=int, device=sim.device)
        counts, fill = self._k_split_candidates
        common = [
            cl.rebuild,
            self.midpoint,
            self.fibre_center,
            self.fibre_bound,
            md.particle_radius,
            st.particle_position,
        ]
        params = [
            self.query_extra + self.skin,
            sim.period,
            sim.period_origin,
            self.image_reach + self.skin,
            lanes,
        ]
        sim.launcher.run(counts, n * lanes, [*common, *params, self._lane_count, cl.candidate])
        sim.launcher.run(
            fill,
            n * lanes,
            [
                *common,
                self._lane_count,
                *params,
                cl.capacity,
                cl.candidate,
                cl.candidate_count,
                cl.position_at_build,
                cl.overflow,
            ],
        )

    def _build_candidates_single(self, sim: Simulation) -> None:
        """The candidate kernel, a thread per particle (the grid's, or all segments)."""
        cl, st, md = self.candidates, sim.state, sim.model
        sim.launcher.launch(
            self._k_candidates,
            md.particle_count,
            inputs=[
                cl.rebuild,
                self.grid.id,
                self.midpoint,
                self.fibre_center,
                self.fibre_bound,
                md.particle_radius,
                st.particle_position,
                self.system.segments,
                self.query_extra + self.skin,
                sim.period,
                sim.period_origin,
                self.image_reach + self.skin,
                cl.capacity,
            ],
            outputs=[cl.candidate, cl.candidate_count, cl.position_at_build, cl.overflow],
        )

    def _carrier_motion(self, sim: Simulation) -> tuple[float, float]:
        """Carrier angle at the start of the particle step [rad] and its rate at mid-step
        [rad/s]."""
        t0 = sim.step_count * sim.dt
        angle = self._angle_fn(t0) if self._angle_fn else 0.0
        omega = self._omega_fn(t0 + 0.5 * sim.dt) if self._omega_fn else 0.0
        return angle, omega

    def advance(self, sim: Simulation) -> None:
        """Advance the fibres over the particle step that just started at sim.time, and add
        the step's mean drive torque to the device sum (:meth:`advance_nodes`, then
        :meth:`accumulate_torque`)."""
        self.advance_nodes(sim)
        self.accumulate_torque()

    def advance_nodes(self, sim: Simulation) -> None:
        """The fibre advance alone: what the next coupling needs (the nodes), not the torque
        sum, so that on CUDA the coupling need not wait for the sum (Simulation._step_tail)."""
        angle, omega = self._carrier_motion(sim)
        self.system.substep(sim.dt, angle, omega)

    def accumulate_torque(self) -> None:
        """Add the last advance's mean root torque to the device sum the probes read [N m]."""
        self.system.accumulate_root_torque(self._torque_device)
        self._torque_steps += 1

    def torque_sum_arguments(self) -> list:
        """:meth:`accumulate_torque` for a kernel that does the sum itself
        (``pack_host_flags_and_torque``), after :meth:`advance_nodes` (which runs at least one
        substep): its arguments (fibre_root_torque, fibre_count, substeps, torque_sum), with
        the host's count advanced as accumulate_torque does."""
        fs = self.system
        self._torque_steps += 1
        return [fs.fibre_root_torque, fs.fibre_count, int(fs._substeps_done), self._torque_device]

    def set_carrier_motion(self, sim: Simulation) -> None:
        """Write this step's carrier motion to the device (per-node and per-fibre kernels),
        before a step graph is captured or replayed (a graph cannot take it as an
        argument)."""
        self.system.set_carrier_motion(*self._carrier_motion(sim))

    def after_captured_step(self) -> None:
        """The host bookkeeping of :meth:`advance` and :meth:`couple` for a replayed step."""
        self._torque_steps += 1
        self.current = 1 - self.current

    @property
    def candidate_builds(self) -> int:
        """How many times the particle-fibre Verlet list was built (a device counter)."""
        return int(self.candidates.build_count.numpy()[0])

    @property
    def _torque_sum(self) -> float:
        """Sum of the per-step mean fibre drive torques since the last probe [N m] (a copy
        from the device; checkpoints save and restore it)."""
        return float(self._torque_device.numpy()[0])

    @_torque_sum.setter
    def _torque_sum(self, value: float) -> None:
        self._torque_device.fill_(float(value))

    def mean_root_torque(self) -> float:
        """Mean fibre drive torque since the previous call [N m]."""
        if not self._torque_steps:
            return 0.0
        value = self._torque_sum / self._torque_steps
        self._torque_sum = 0.0
        self._torque_steps = 0
        return value


def build_fibres(sim: Simulation) -> FibreCoupling | None:
    scene = sim.scene
    has = bool(scene.fibres) or (sim.screw is not None and bool(sim.screw.fibres))
    return FibreCoupling(sim) if has else None
