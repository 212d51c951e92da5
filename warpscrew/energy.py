"""The energy ledger (``settings.energy_ledger``): where a run's energy comes from and goes.

Off by default, and then nothing of it is compiled or launched. On, the wall and pair kernels
are built in their ledger variants (kernels/particle_contact.py, particle_pairs.py), which
split every contact force into its parts, and kernels/energy.py turns the parts into work with
the integrator's own velocities; the fibres advance through kernels/energy_fibre.py
``fibre_advance_ledger``, the per-fibre advance with the work of each of its loads summed over
the inner steps, and ``particle_fibre_ledger_kernel`` evaluates the particle-fibre contacts of
each coupling again to split them (kernels/fibre_coupling.py is left as it is). The
ledger runs the simple paths: the one-pass (gather) pair kernel, not the CPU's batched pass;
walls and pairs in two launches, not fused; the second half kick of every step launched on
its own (no kick fusion); one CPU thread (its float64 sums are atomics).

Series, each [J] (docs/energy.md says how each is integrated in time), at every probe frame:

inputs
    ``energy_gravity_work``, ``energy_drive_work`` (the screw: its flight and the fibre roots,
    int T omega dt), ``energy_wall_work`` (rotating shafts, the screw's core among them),
    ``energy_feed_in``, ``energy_feed_out`` (kinetic energy of inserted and removed
    particles; open feeds only), ``energy_input`` (their sum, the outflow subtracted);
stored
    ``energy_kinetic`` and ``energy_rotational`` (particles), ``energy_fibre_kinetic``
    (free nodes, translation and rotation), ``energy_fibre_elastic`` (stretch, shear,
    bending and twist of the bonds), ``energy_hertz`` (the normal potential of every
    contact), ``energy_stored_change`` (their change since the start);
dissipated (the work of the other forces, positive when taken from the motion)
    ``energy_normal_damping``, ``energy_tangential_damping``, ``energy_friction`` (the
    Coulomb cap's slip), ``energy_tangential_spring`` (what the tangential springs hold and
    gave back: no potential, since their stiffness changes with the overlap),
    ``energy_rolling``, ``energy_fibre_damping`` (bond dashpots, translation and rotation),
    ``energy_dissipated`` (their sum);
``energy_residual``
    ``energy_input - energy_stored_change - energy_dissipated``: the integration error of
    the conservative forces (the Hertz and bond springs), and of the coupling between
    particles and fibres.

Also ``particle_speed_peak`` and ``fibre_node_speed_peak`` [m/s]: the largest speed over every
step since the previous frame (the frame maxima without the ledger are in warpscrew/probes.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import warp as wp

if TYPE_CHECKING:
    from .simulation import Simulation

INPUTS = ("energy_gravity_work", "energy_drive_work", "energy_wall_work")
STORED = (
    "energy_kinetic",
    "energy_rotational",
    "energy_fibre_kinetic",
    "energy_fibre_elastic",
    "energy_hertz",
)
DISSIPATED = (
    "energy_normal_damping",
    "energy_tangential_damping",
    "energy_friction",
    "energy_tangential_spring",
    "energy_rolling",
    "energy_fibre_damping",
)
FEED = ("energy_feed_in", "energy_feed_out")
TOTALS = ("energy_input", "energy_stored_change", "energy_dissipated", "energy_residual")
SPEEDS = ("particle_speed_peak", "fibre_node_speed_peak")
# every series the ledger adds to the results, with its unit
UNITS: dict[str, str] = {
    **{k: "J" for k in INPUTS + FEED + STORED + DISSIPATED + TOTALS},
    "energy_hertz_work": "J",
    "energy_rounding": "J",
    "energy_residual_fraction": "",
    **{k: "m/s" for k in SPEEDS},
}


class EnergyLedger:
    """The ledger of one :class:`~warpscrew.simulation.Simulation` (``sim.energy``).

    Built by :func:`attach_energy` before the simulation's first force evaluation;
    :meth:`start` takes level 0, :meth:`before_kick` every step (Simulation._end_step_kick),
    :meth:`values` the series at a probe frame."""

    def __init__(self, sim: Simulation) -> None:
        from .kernels import energy as ke

        self.sim = sim
        self.device = sim.device
        dev = sim.device
        self._ke = ke
        n = max(sim.model.particle_count, 1)
        self.loads = self._energy_loads(n)
        f64 = wp.float64
        self.ledger = wp.zeros(ke.TERM_COUNT, dtype=f64, device=dev)
        self.pending = wp.zeros(ke.TERM_COUNT, dtype=f64, device=dev)
        self.now = wp.zeros(ke.NOW_COUNT, dtype=f64, device=dev)
        self.speed_max = wp.zeros(1, dtype=float, device=dev)
        self.speed_peak = 0.0  # since the last frame [m/s]
        self.feed_in = 0.0
        self.feed_out = 0.0
        self.initial: dict[str, float] | None = None
        self._level = 0  # the step count of the last level taken
        self.fibre: FibreLedger | None = None
        if sim.fibres is not None:
            self.fibre = FibreLedger(sim)

    def _energy_loads(self, n: int):
        ke = self._ke
        loads = ke.EnergyLoads()
        loads.vector = wp.zeros((n, ke.VECTOR_COLUMNS), dtype=wp.vec3, device=self.device)
        loads.scalar = wp.zeros((n, ke.SCALAR_COLUMNS), dtype=float, device=self.device)
        return loads

    # ---- the contact kernels' extra argument ---------------------------------------------
    @property
    def outputs(self) -> list[Any]:
        """The ledger variants' extra outputs (the :class:`EnergyLoads` rows), placed before
        ``first``; resized when an open feed changed the particle count."""
        n = max(self.sim.model.particle_count, 1)
        if self.loads.vector.shape[0] < n:
            self.loads = self._energy_loads(n)
        return [self.loads]

    # ---- per step ---------------------------------------------------------------------------
    def _launch(self, full_step: int, count_second: int = 1) -> None:
        sim = self.sim
        st, md = sim.state, sim.model
        n = md.particle_count
        self.now.zero_()
        if not n:
            return
        wp.launch(
            self._ke.particle_energy,
            n,
            inputs=[
                md.particle_mass,
                md.particle_inertia,
                st.particle_velocity,
                st.particle_angular_velocity,
                st.particle_force,
                st.particle_torque,
                st.particle_rolling,
                wp.vec3(*sim.scene.gravity),
                sim.dt,
                full_step,
                count_second,
            ],
            outputs=[self.outputs[0], self.ledger, self.pending, self.now, self.speed_max],
            device=self.device,
        )

    def start(self) -> None:
        """Level 0, after the set-up force evaluation: the first half kick's work pending, the
        stored energy of the start. Also the start again of a loaded checkpoint's ledger, at its
        full step (a frame sampled before its first step)."""
        self.ledger.zero_()
        self.pending.zero_()
        self.feed_in = self.feed_out = 0.0
        if self.fibre is not None:
            self.fibre.fe.fibre_terms.zero_()
            self.fibre.couple_parts(self.loads, 0.0)
        self._launch(1)
        self.initial = self._stored()
        self._level = self.sim.step_count
        self.sim.results.meta["units"] = dict(UNITS)

    def before_kick(self) -> None:
        """The step's share, with the velocities before its second half kick."""
        self.pending.zero_()  # the last step's pending work is in the ledger now
        if self.fibre is not None:
            self.fibre.couple_parts(self.outputs[0], self.sim.dt)
        level = self.sim.step_count
        if level != self._level + 1:  # a loaded checkpoint: the ledger starts again here
            self.ledger.zero_()
            self.feed_in = self.feed_out = 0.0
            if self.fibre is not None:
                self.fibre.fe.fibre_terms.zero_()
            self._launch(0, count_second=0)
            self.initial = self._stored()
        else:
            self._launch(0)
        self._level = level

    # ---- open feeds ------------------------------------------------------------------------
    def kinetic_of(self, rows: np.ndarray) -> float:
        """Kinetic energy (translation and rotation) of the particles in ``rows`` [J]."""
        if not len(rows):
            return 0.0
        sim = self.sim
        m = sim.model.particle_mass_host[rows]
        r = sim.model.init.radius[rows]
        v = sim.state.particle_velocity.numpy()[rows].astype(np.float64)
        w = sim.state.particle_angular_velocity.numpy()[rows].astype(np.float64)
        return float(0.5 * np.sum(m * np.sum(v * v, 1) + 0.4 * m * r**2 * np.sum(w * w, 1)))

    def feed_transfer(self, inserted: float, removed: float) -> None:
        """Kinetic energy [J] an open feed's events put in and took out (warpscrew/feed.py)."""
        self.feed_in += float(inserted)
        self.feed_out += float(removed)

    # ---- reading -------------------------------------------------------------------------
    def _stored(self) -> dict[str, float]:
        ke = self._ke
        now = self.now.numpy()
        out = {
            "energy_kinetic": float(now[ke.NOW_KINETIC]),
            "energy_rotational": float(now[ke.NOW_ROTATION]),
            "energy_hertz": float(now[ke.NOW_HERTZ]),
            "energy_fibre_kinetic": 0.0,
            "energy_fibre_elastic": 0.0,
        }
        if self.fibre is not None:
            fibre = self.fibre.stored()
            out["energy_hertz"] += fibre.pop("energy_fibre_wall_hertz")
            out.update(fibre)
        return out

    def values(self) -> dict[str, float]:
        """The ledger at the current (full) step [J], and the peak speeds since the last call
        [m/s]."""
        ke = self._ke
        if self.sim.step_count != self._level:  # a loaded checkpoint, not yet stepped
            self.start()
        terms = self.ledger.numpy() - self.pending.numpy()
        fibre = self.fibre.terms() if self.fibre is not None else {}
        out: dict[str, float] = {
            "energy_gravity_work": float(terms[ke.TERM_GRAVITY]) + fibre.get("gravity", 0.0),
            "energy_drive_work": float(terms[ke.TERM_DRIVE]) + fibre.get("drive", 0.0),
            "energy_wall_work": float(terms[ke.TERM_WALL]),
            "energy_normal_damping": float(terms[ke.TERM_NORMAL_DAMPING])
            + fibre.get("normal_damping", 0.0),
            "energy_tangential_damping": float(terms[ke.TERM_TANGENT_DAMPING])
            + fibre.get("tangent_damping", 0.0),
            "energy_friction": float(terms[ke.TERM_FRICTION]) + fibre.get("friction", 0.0),
            "energy_tangential_spring": float(terms[ke.TERM_TANGENT_SPRING])
            + fibre.get("tangent_spring", 0.0),
            "energy_rolling": float(terms[ke.TERM_ROLLING]),
            "energy_fibre_damping": fibre.get("fibre_damping", 0.0),
            "energy_hertz_work": float(terms[ke.TERM_HERTZ_WORK]) + fibre.get("hertz_work", 0.0),
            "energy_rounding": float(terms[ke.TERM_ROUNDING]) + fibre.get("rounding", 0.0),
        }
        stored = self._stored()
        out.update(stored)
        if self.sim.feed is not None:
            out["energy_feed_in"] = self.feed_in
            out["energy_feed_out"] = self.feed_out
        initial = self.initial or stored
        out["energy_input"] = sum(out[k] for k in INPUTS) + self.feed_in - self.feed_out
        out["energy_stored_change"] = sum(stored[k] - initial[k] for k in STORED)
        out["energy_dissipated"] = sum(out[k] for k in DISSIPATED)
        out["energy_residual"] = (
            out["energy_input"] - out["energy_stored_change"] - out["energy_dissipated"]
        )
        peak = self.speed_max.numpy()
        out["particle_speed_peak"] = float(peak[0])
        self.speed_max.zero_()
        if self.fibre is not None:
            out["fibre_node_speed_peak"] = self.fibre.take_speed_peak()
        return out


class FibreLedger:
    """The fibres' part of the ledger: the advance runs kernels/energy_fibre.py
    ``fibre_advance_ledger`` (the per-fibre kernel, any device), and after each coupling
    :meth:`couple_parts` adds the particle-fibre contacts' parts to the particles' and the
    nodes' rows. Substep and axial_scaled treatments without fibre-fibre contact."""

    def __init__(self, sim: Simulation) -> None:
        from .errors import SceneError
        from .kernels import energy as ke
        from .kernels import energy_fibre as kef

        fs = sim.fibres.system
        if fs.treatment not in ("substep", "axial_scaled") or fs._contact is not None:
            raise SceneError(
                "settings",
                "energy_ledger",
                True,
                "fibres treated as 'substep' or 'axial_scaled' without fibre-fibre contact "
                f"(this scene: {fs.treatment!r}, fibre_fibre_contact "
                f"{fs._contact is not None}): the ledger's fibre advance is that one",
            )
        self.sim, self.fs, self._kef = sim, fs, kef
        dev = fs.device
        nodes = fs.fibre_count * fs.nodes_per_fibre
        fe = kef.FibreEnergy()

        def rows() -> Any:
            r = ke.EnergyLoads()
            r.vector = wp.zeros((nodes, ke.VECTOR_COLUMNS), dtype=wp.vec3, device=dev)
            r.scalar = wp.zeros((nodes, ke.SCALAR_COLUMNS), dtype=float, device=dev)
            return r

        fe.external = rows()
        fe.wall = rows()
        fe.damping = wp.zeros((nodes, 2), dtype=wp.vec3, device=dev)
        fe.start_velocity = wp.zeros(nodes, dtype=wp.vec3, device=dev)
        fe.start_spin = wp.zeros(nodes, dtype=wp.vec3, device=dev)
        fe.torque = wp.zeros(nodes, dtype=wp.vec3, device=dev)
        fe.fibre_terms = wp.zeros(
            (fs.fibre_count, kef.FIBRE_TERM_COUNT), dtype=wp.float64, device=dev
        )
        fe.speed_max = wp.zeros(fs.fibre_count, dtype=float, device=dev)
        self.fe = fe
        self._potential = wp.zeros(nodes, dtype=wp.float64, device=dev)
        # the per-fibre advance on every device, with the ledger's struct before ``first``
        fs.per_node = fs.per_block = fs.per_warp = False
        fs._kernel = kef.fibre_advance_ledger(fs.tube is not None)
        fs.ledger_args = [fe]
        s = sim.scene.settings
        periodic = sim.screw is not None and sim.screw.periodic
        self._k_couple = kef.particle_fibre_ledger_kernel(s.tangential_model, periodic, s.precision)
        npf = fs.nodes_per_fibre
        clamped = fs.fibre_clamped.numpy()
        self._free = (np.arange(npf)[None, :] >= clamped[:, None]).reshape(-1)

    def couple_parts(self, particle_rows: Any, history_dt: float) -> None:
        """The parts of the last coupling's contacts into ``particle_rows`` and the nodes'
        rows (cleared first: they hold one outer step's loads), with the coupling's inputs."""
        sim, fs = self.sim, self.fs
        cp = sim.fibres
        self.fe.external.vector.zero_()
        n = sim.model.particle_count
        if not n:
            return
        st, md, cl = sim.state, sim.model, cp.candidates
        src = 1 - cp.current  # couple() read these and wrote the other set
        wp.launch(
            self._k_couple,
            n,
            inputs=[
                md.particle_radius,
                md.particle_mass,
                md.particle_material,
                fs.node_mass,
                fs.node_radius,
                fs.segments,
                cp.fibre_material_index,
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
                cp.slot_segment[src],
                cp.spring[src],
                cp.capacity,
                sim.period,
                float(history_dt),
            ],
            outputs=[particle_rows, self.fe.external],
            device=fs.device,
        )

    def stored(self) -> dict[str, float]:
        """Kinetic energy of the free nodes, the bonds' strain energy and the tube contacts'
        Hertz potential (added to the particles' ``energy_hertz``) [J]."""
        fs = self.fs
        m = fs.node_mass.numpy().astype(np.float64)
        inertia = fs.node_inertia.numpy().astype(np.float64)
        v = fs.node_velocity.numpy().astype(np.float64)
        w = fs.node_angular_velocity.numpy().astype(np.float64)
        free = self._free
        kinetic = 0.5 * np.sum((m * np.sum(v * v, 1) + inertia * np.sum(w * w, 1))[free])
        wall = 0.0
        if fs.tube is not None:
            wp.launch(
                self._kef.fibre_wall_potential,
                len(free),
                inputs=[fs._model, fs._state, fs._wall, self._potential],
                device=fs.device,
            )
            wall = float(np.sum(self._potential.numpy()))
        return {
            "energy_fibre_kinetic": float(kinetic),
            "energy_fibre_elastic": fs.elastic_energy(),
            "energy_fibre_wall_hertz": wall,
        }

    def terms(self) -> dict[str, float]:
        """The fibre terms summed over the fibres [J] (float64, in index order)."""
        kef = self._kef
        t = self.fe.fibre_terms.numpy().sum(0)
        return {
            "gravity": float(t[kef.FIBRE_GRAVITY]),
            "drive": float(t[kef.FIBRE_DRIVE]),
            "normal_damping": float(t[kef.FIBRE_NORMAL_DAMPING]),
            "tangent_damping": float(t[kef.FIBRE_TANGENT_DAMPING]),
            "friction": float(t[kef.FIBRE_FRICTION]),
            "tangent_spring": float(t[kef.FIBRE_TANGENT_SPRING]),
            "fibre_damping": float(t[kef.FIBRE_DAMPING]),
            "hertz_work": float(t[kef.FIBRE_HERTZ_WORK]),
            "rounding": float(t[kef.FIBRE_ROUNDING]),
        }

    def take_speed_peak(self) -> float:
        """The largest free-node speed over every inner step since the last call [m/s]."""
        peak = float(self.fe.speed_max.numpy().max()) if self.fs.fibre_count else 0.0
        self.fe.speed_max.zero_()
        return peak


def attach_energy(sim: Simulation) -> EnergyLedger | None:
    """The ledger of ``sim`` where its scene asks for one (``settings.energy_ledger``), else
    None. On the CPU it runs the simulation on one thread."""
    if not sim.scene.settings.energy_ledger:
        return None
    if not wp.get_device(sim.device).is_cuda and sim.threads != 1:
        sim.set_threads(1)
    return EnergyLedger(sim)


def ledger_report(results: Any) -> dict[str, float]:
    """The last frame's ledger of a run's :class:`~warpscrew.probes.Results`, with the
    residual's size as a fraction of the total input (``energy_residual_fraction``)."""
    out = {k: float(results[k][-1]) for k in results.keys() if k in UNITS}
    total = out.get("energy_input", 0.0)
    out["energy_residual_fraction"] = (
        abs(out.get("energy_residual", 0.0)) / abs(total) if total else float("nan")
    )
    return out


__all__ = ["UNITS", "EnergyLedger", "attach_energy", "ledger_report"]
