"""JKR cohesion's switch and the parallel bonds' orchestration (docs/cohesion.md).

:func:`cohesion_on` decides the contact kernels' compile-time ``cohesion`` flag (some material
pair that can touch has ``cohesion_energy`` > 0) and refuses what is not supported.
:func:`attach_bonds` gives a :class:`BondSet` where the scene has ``bondings`` (else None,
and nothing of it is compiled or launched): bonds form on the host at ``formation_time``
(:meth:`BondSet.form_if_due`), their loads are added after the wall and pair forces
(:meth:`BondSet.add_loads`, kernels/bonds.py), and they persist in checkpoints
(:meth:`BondSet.state_arrays`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from .errors import SceneError

if TYPE_CHECKING:
    from .simulation import Simulation

log = logging.getLogger("warpscrew.bonds")

# the bonds' time-step bound: dt <= BOND_DT_FACTOR / omega_max (velocity Verlet is stable to
# omega dt = 2; at 0.3 the oscillation period is resolved by 21 steps and its frequency is
# low by (omega dt)^2 / 24 < 0.4 %)
BOND_DT_FACTOR = 0.3
# formation tolerance: contact radii within this fraction of r_i + r_j of touching
FORMATION_TOLERANCE = 1.0e-6


def _fibre_materials(scene) -> set[str]:
    names = {f.material for f in scene.fibres}
    if scene.screw is not None and scene.screw.blade == "fibre":
        names.add(scene.screw.fibre_material)
    return names


def cohesion_on(sim: Simulation) -> bool:
    """Whether the contact kernels are built with JKR cohesion; raises SceneError for a
    cohesive pair with a fibre material (the particle-fibre coupling has no JKR law yet) and
    for cohesion or bonds under ``settings.energy_ledger`` (the ledger has no JKR potential or
    bond energy yet)."""
    scene = sim.scene
    used = scene.used_material_pairs()
    cohesive = [it for it in scene.interactions if it.cohesion_energy > 0.0 and it.key in used]
    fibres = _fibre_materials(scene)
    for it in cohesive:
        if fibres & set(it.key):
            raise SceneError(
                f"interaction {it.material_a!r}/{it.material_b!r}",
                "cohesion_energy",
                it.cohesion_energy,
                "0 for a pair with a fibre material (JKR cohesion covers sphere-sphere and "
                "sphere-wall contact; the particle-fibre coupling has none yet)",
            )
    rmax = sim.model.particle_radius_max
    reach = sim.model.pair_table.separation_reach(rmax) if cohesive else 0.0
    if reach > rmax:  # a neck longer than a radius: outside JKR (and the list would explode)
        it = max(cohesive, key=lambda it: it.cohesion_energy)
        raise SceneError(
            f"interaction {it.material_a!r}/{it.material_b!r}",
            "cohesion_energy",
            it.cohesion_energy,
            f"a surface energy whose JKR separation |delta_c| = {reach:.3g} m stays below the "
            f"largest particle radius {rmax:.3g} m",
        )
    if cohesive:
        _warn_unresolved_neck(sim)
    if scene.settings.energy_ledger and (cohesive or scene.bondings):
        what = "cohesion_energy > 0" if cohesive else "bondings"
        raise SceneError(
            "settings",
            "energy_ledger",
            True,
            f"False in a scene with {what} (the ledger accounts neither the JKR potential nor "
            "the bonds' elastic energy and break loss yet)",
        )
    return bool(cohesive)


def _warn_unresolved_neck(sim: Simulation) -> None:
    """Warn where an impact at the time-step policy's speed crosses the smallest JKR neck
    |delta_c| (pairs, R* = r_min / 2) in fewer than 10 steps: the loop's energy (what makes
    slow impacts stick) is then not resolved (docs/cohesion.md)."""
    md = sim.model
    if not md.particle_count:
        return
    pt = md.pair_table
    g = pt.cohesion[pt.cohesion > 0.0]
    e = pt.youngs[pt.cohesion > 0.0]
    neck = float((0.75 * np.cbrt((math.pi * g / e) ** 2 * 0.5 * md.particle_radius_min)).min())
    speed = sim.time_step_report.impact_speed
    if speed * sim.dt * 10.0 > neck:
        log.warning(
            "time_step: dt = %.3g s crosses the smallest JKR neck |delta_c| = %.3g m in %.2g "
            "steps at the impact speed %.3g m/s; impacts then miss most of the JKR loop's "
            "energy and stick less than they should (a dt of %.3g s gives 10 steps; "
            "docs/cohesion.md)",
            sim.dt, neck, neck / (speed * sim.dt), speed, neck / (10.0 * speed),
        )  # fmt: skip


def attach_bonds(sim: Simulation) -> BondSet | None:
    """The scene's bonds (formed now if a bonding's formation_time is 0), or None."""
    scene = sim.scene
    if not scene.bondings:
        return None
    if sim.model.feed is not None:
        raise SceneError(
            "screw", "feed", "open", "'closed' in a scene with bondings (an open feed "
            "renumbers the particles, which the bond list holds)",
        )  # fmt: skip
    if scene.settings.particle_sort not in ("off", "auto"):
        raise SceneError(
            "settings", "particle_sort", scene.settings.particle_sort,
            "'off' or 'auto' in a scene with bondings (a sort renumbers the particles, which "
            "the bond list holds)",
        )  # fmt: skip
    return BondSet(sim)


class BondSet:
    """The bond list on the device: ``pair`` (B, vec2i), ``radius`` r_b [m] (B), ``law``
    (B, vec4: k_n, k_s [N/m^3], sigma_c, tau_c [Pa]); the state ``normal_force`` [N],
    ``shear`` [N] (vec3), ``twist`` [N m], ``bend`` [N m] (vec3), ``intact`` (0/1); the per-bond
    loads; each sphere's bonds as CSR (``start`` (n + 1), ``entry`` (2 B)). Empty until
    formation (``formed``)."""

    STATE = ("normal_force", "shear", "twist", "bend", "intact")

    def __init__(self, sim: Simulation) -> None:
        from .kernels.bonds import make_bond_update_kernel

        self.device = sim.device
        self._n = sim.model.particle_count
        self.formed = False
        self.formation_time = min(bd.formation_time for bd in sim.scene.bondings)
        self._k_update = make_bond_update_kernel(sim.scene.settings.precision)
        self.period = wp.vec3(0.0, 0.0, 0.0)
        if sim.screw is not None and sim.screw.periodic:
            a = np.asarray(sim.screw.axis, dtype=np.float64)
            self.period = wp.vec3(*(a * sim.screw.length).astype(np.float32))
        self._allocate(np.zeros((0, 2), np.int32), np.zeros(0), np.zeros((0, 4)))
        self.critical_dt = self._critical_dt(sim)
        if sim.scene.time_step.dt is None and self.critical_dt < sim.dt:
            # the automatic policy includes the bonds
            sim.dt = self.critical_dt
            sim.time_step_report = dataclasses.replace(
                sim.time_step_report,
                dt=sim.dt,
                limit="the parallel bonds (dt <= 0.3 / omega_max, warpscrew/bonds.py)",
            )
        elif sim.dt > 2.0 / BOND_DT_FACTOR * self.critical_dt:  # omega dt > 2: unstable
            raise SceneError(
                "time_step", "dt", sim.dt,
                f"at most {2.0 / BOND_DT_FACTOR * self.critical_dt:.3e} s, the stability bound "
                f"2 / omega_max of the bonds (leave dt unset to let the policy choose "
                f"{self.critical_dt:.3e} s)",
            )  # fmt: skip
        if self.formation_time <= 0.0:
            self.form(sim)

    # --- time step ----------------------------------------------------------------------
    def _critical_dt(self, sim: Simulation) -> float:
        """BOND_DT_FACTOR / omega_max [s] over the bonded material pairs at the smallest sphere,
        omega_max^2 = 2 (max(k_n, k_s) A + (k_s A r^2 + k_n I) / (0.4 r^2)) / m, a bound on
        the bond's axial, shear (with the lever r) and bending stiffness over mass and
        rotational inertia 0.4 m r^2 of two equal spheres (m* = m/2)."""
        md = sim.model
        if not md.particle_count:
            return math.inf
        r = md.particle_radius_min
        mass = float(np.min(md.particle_mass_host))
        worst = 0.0
        for bd in sim.scene.bondings:
            rb = bd.radius_ratio * r
            area = math.pi * rb * rb
            inertia = 0.25 * area * rb * rb
            k = max(bd.normal_stiffness_per_area, bd.shear_stiffness_per_area)
            rot = (bd.shear_stiffness_per_area * area * r * r + k * 2.0 * inertia) / (0.4 * r * r)
            worst = max(worst, 2.0 * (k * area + rot) / mass)
        return BOND_DT_FACTOR / math.sqrt(worst) if worst > 0.0 else math.inf

    # --- formation ----------------------------------------------------------------------
    def form_if_due(self, sim: Simulation) -> None:
        """Form the bonds at the first step that starts at or after formation_time."""
        if not self.formed and sim.time >= self.formation_time - 0.5 * sim.dt:
            self.form(sim)

    def form(self, sim: Simulation) -> None:
        """Bond every pair of a bonded material pair whose contact radii touch,
        |d| <= max(1, lambda)(r_i + r_j)(1 + FORMATION_TOLERANCE), on the host (positions
        as they are now; a periodic section's nearest image)."""
        md, scene = sim.model, sim.scene
        x = sim.state.particle_position.numpy().astype(np.float64)
        r = md.particle_radius.numpy().astype(np.float64)
        mat = md.particle_material.numpy()
        names = [m.name for m in scene.materials]
        period = np.array([self.period[0], self.period[1], self.period[2]], np.float64)
        pairs, laws, radii = [], [], []
        for bd in scene.bondings:
            ma, mb = names.index(bd.material_a), names.index(bd.material_b)
            scale = max(1.0, bd.radius_ratio) * (1.0 + FORMATION_TOLERANCE)
            ij = _close_pairs(x, r, scale, period)
            if not len(ij):
                continue
            mi, mj = mat[ij[:, 0]], mat[ij[:, 1]]
            keep = ((mi == ma) & (mj == mb)) | ((mi == mb) & (mj == ma))
            ij = ij[keep]
            pairs.append(ij)
            radii.append(bd.radius_ratio * np.minimum(r[ij[:, 0]], r[ij[:, 1]]))
            law = (bd.normal_stiffness_per_area, bd.shear_stiffness_per_area,
                   bd.normal_strength, bd.shear_strength)  # fmt: skip
            laws.append(np.tile(np.asarray(law, np.float64), (len(ij), 1)))
        if pairs:
            self._allocate(np.concatenate(pairs), np.concatenate(radii), np.concatenate(laws))
        self.formed = True
        if hasattr(sim, "_step_graphs"):  # the graphs hold the empty bond arrays
            sim._step_graphs.clear()
            sim._step_graphs_seen.clear()

    def _allocate(self, pair: np.ndarray, radius: np.ndarray, law: np.ndarray) -> None:
        b = len(pair)
        with wp.ScopedDevice(self.device):
            self.pair = wp.array(pair.astype(np.int32).reshape(-1, 2), dtype=wp.vec2i)
            self.radius = wp.array(radius.astype(np.float32), dtype=float)
            self.law = wp.array(law.astype(np.float32).reshape(-1, 4), dtype=wp.vec4)
            self.normal_force = wp.zeros(b, dtype=float)
            self.shear = wp.zeros(b, dtype=wp.vec3)
            self.twist = wp.zeros(b, dtype=float)
            self.bend = wp.zeros(b, dtype=wp.vec3)
            self.intact = wp.ones(b, dtype=int)
            self.force = wp.zeros(b, dtype=wp.vec3)
            self.torque_i = wp.zeros(b, dtype=wp.vec3)
            self.torque_j = wp.zeros(b, dtype=wp.vec3)
        self._csr(pair.reshape(-1, 2))

    def _csr(self, pair: np.ndarray) -> None:
        """Each sphere's bond entries (2 b: it is i; 2 b + 1: it is j), in bond order."""
        n = self._particle_count
        ends = pair.reshape(-1).astype(np.int64)
        entry = np.arange(len(ends), dtype=np.int64)
        order = np.argsort(ends, kind="stable")
        start = np.zeros(n + 1, np.int64)
        np.add.at(start, ends + 1, 1)
        with wp.ScopedDevice(self.device):
            self.start = wp.array(np.cumsum(start).astype(np.int32), dtype=int)
            self.entry = wp.array(entry[order].astype(np.int32), dtype=int)

    @property
    def _particle_count(self) -> int:
        return self._n

    # --- the step -----------------------------------------------------------------------
    def add_loads(self, sim: Simulation, dt: float) -> None:
        """The bonds' update and their loads added to the particles' (after walls, pairs)."""
        b = self.pair.shape[0] if self.formed else 0
        if not b:
            return
        st, md = sim.state, sim.model
        sim.launcher.launch(
            self._k_update,
            b,
            inputs=[
                md.particle_radius, self.pair, self.radius, self.law,
                st.particle_position, st.particle_velocity, st.particle_angular_velocity,
                self.period, dt,
            ],
            outputs=[
                self.normal_force, self.shear, self.twist, self.bend, self.intact,
                self.force, self.torque_i, self.torque_j,
            ],
        )  # fmt: skip
        from .kernels.bonds import bond_gather

        sim.launcher.launch(
            bond_gather,
            md.particle_count,
            inputs=[self.start, self.entry, self.force, self.torque_i, self.torque_j],
            outputs=[st.particle_force, st.particle_torque],
        )

    def count(self) -> int:
        """Intact bonds."""
        if not self.formed or not self.pair.shape[0]:
            return 0
        return int(self.intact.numpy().sum())

    # --- checkpoints --------------------------------------------------------------------
    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything a checkpoint needs to restore the bond list bitwise."""
        out = {
            "bond_formed": np.asarray([1 if self.formed else 0], np.int32),
            "bond_pair": self.pair.numpy(),
            "bond_radius": self.radius.numpy(),
            "bond_law": self.law.numpy(),
        }
        for name in self.STATE:
            out[f"bond_{name}"] = getattr(self, name).numpy()
        return out

    def load_arrays(self, sim: Simulation, arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_arrays` (reallocated: the step graphs are dropped)."""
        self._allocate(
            np.asarray(arrays["bond_pair"]), np.asarray(arrays["bond_radius"]),
            np.asarray(arrays["bond_law"]),
        )  # fmt: skip
        for name in self.STATE:
            getattr(self, name).assign(np.asarray(arrays[f"bond_{name}"]))
        self.formed = bool(int(np.asarray(arrays["bond_formed"])[0]))
        if hasattr(sim, "_step_graphs"):
            sim._step_graphs.clear()
            sim._step_graphs_seen.clear()


def _close_pairs(x: np.ndarray, r: np.ndarray, scale: float, period: np.ndarray) -> np.ndarray:
    """Pairs (i < j), (P, 2), with |x_i - x_j| <= scale (r_i + r_j) (nearest periodic image
    along ``period``), by a sweep along the axis of the largest extent."""
    n = len(x)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    reach = 2.0 * scale * float(r.max())
    pp = float(period @ period)
    out = []
    for shift in (0.0, 1.0, -1.0) if pp > 0.0 else (0.0,):
        y = x + shift * period  # j's images
        axis = int(np.argmax(np.ptp(np.vstack([x, y]), axis=0)))
        order = np.argsort(y[:, axis], kind="stable")
        ys = y[order, axis]
        lo = np.searchsorted(ys, x[:, axis] - reach, side="left")
        hi = np.searchsorted(ys, x[:, axis] + reach, side="right")
        counts = hi - lo
        ii = np.repeat(np.arange(n), counts)
        offsets = np.cumsum(counts) - counts  # each i's first candidate in ii
        jj = order[np.repeat(lo - offsets, counts) + np.arange(len(ii))]
        d = np.linalg.norm(x[ii] - y[jj], axis=1)
        ok = (ii != jj) & (d <= scale * (r[ii] + r[jj]))
        out.append(np.stack([ii[ok], jj[ok]], axis=1))
    ij = np.concatenate(out)
    ij = np.sort(ij, axis=1)
    return np.unique(ij, axis=0) if len(ij) else ij
