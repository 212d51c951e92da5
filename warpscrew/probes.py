"""Probes (torque, power, flow, speeds, energy) sampled at the scene's cadence, and the sinks.

Series in :class:`Results` (one value per probe frame, SI):
``time`` [s]; ``kinetic_energy`` [J]; ``contact_count`` [-]; ``drive_torque`` [N m] (mean over
the interval since the previous frame of the torque the drive must apply about the screw axis:
shaft-particle contacts + fibre root reactions, reduced in float64 in a fixed order);
``power`` [W] = drive_torque * omega; ``mass_flow`` [kg/s] along the axis (periodic sections:
sum(m v.a) / L, the exact mean flux through any cross-section; otherwise = ``mass_flow_plane``);
``mass_flow_plane`` [kg/s] net crossings of the plane normal to the axis at
``output.flow_plane``; ``mean_axial_velocity`` [m/s]; ``mean_speed`` [m/s];
``fill_level`` [-] particle volume / annulus volume; ``shaft_angle`` [rad]. An open feed
(warpscrew/feed.py) adds ``feed_inserted_mass``, ``feed_removed_mass``, ``feed_system_mass``
[kg], ``feed_inserted_count``, ``feed_removed_count``, ``particle_count`` [-],
``inlet_mass_flow`` and ``outlet_mass_flow`` [kg/s]. ``particle_speed_max`` and, with fibres,
``fibre_node_speed_max`` [m/s]: the largest speed at the frame. The energy ledger
(``settings.energy_ledger``, warpscrew/energy.py) adds the ``energy_*`` series [J] and the
peak speeds over every step since the previous frame, ``particle_speed_peak`` and
``fibre_node_speed_peak`` [m/s]; a scene with ``bondings`` adds ``bond_count`` [-] (intact
parallel bonds, warpscrew/bonds.py); ``Results.meta["units"]`` gives the unit of each.

Cadence (:meth:`Probes.frame_due`, a function of the step number alone, so a resumed run keeps
it): a frame at t = 0 (the initial state, taken before the first step), then frame k at the
step nearest to k ``output.every_time`` (step n with (n - 1/2) dt < k T <= (n + 1/2) dt,
computed from k, never accumulated, so frame times drift by no more than dt/2), and one at the
last step of :meth:`~warpscrew.Simulation.run` (its end time) when that step is not already on
the cadence. ``output.every_steps`` > 0 (and an open feed, whose events fall every
round(feed_interval / dt) steps) takes frames every that many steps instead. The t = 0 frame
has no interval behind it: the interval means (``drive_torque``, ``power``,
``mass_flow_plane``, the feed's flows) and ``contact_count`` (no force pass yet) are 0 there.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .simulation import Simulation


#: the series whose steady-part means :meth:`Results.summary` reports as ``mean_<key>``
#: (the last two: open feed only)
SUMMARY_SERIES = (
    "drive_torque",
    "power",
    "mass_flow",
    "mean_axial_velocity",
    "mean_speed",
    "kinetic_energy",
    "contact_count",
    "fill_level",
    "inlet_mass_flow",
    "outlet_mass_flow",
)
#: the unit of every probe series (:class:`Results`; "" for counts and ratios); the energy
#: ledger's series are in warpscrew.energy.UNITS, which ``Results.units`` merges
SERIES_UNITS: dict[str, str] = {
    "time": "s",
    "kinetic_energy": "J",
    "contact_count": "",
    "drive_torque": "N m",
    "power": "W",
    "mass_flow": "kg/s",
    "mass_flow_plane": "kg/s",
    "mean_axial_velocity": "m/s",
    "mean_speed": "m/s",
    "fill_level": "",
    "shaft_angle": "rad",
    "feed_inserted_mass": "kg",
    "feed_removed_mass": "kg",
    "feed_system_mass": "kg",
    "feed_inserted_count": "",
    "feed_removed_count": "",
    "particle_count": "",
    "inlet_mass_flow": "kg/s",
    "outlet_mass_flow": "kg/s",
    "particle_speed_max": "m/s",
    "fibre_node_speed_max": "m/s",
    "particle_speed_peak": "m/s",
    "fibre_node_speed_peak": "m/s",
    "bond_count": "",
}

#: the summary key of a series' steady-part mean where it is not ``mean_<series>``: one key
#: per quantity (``mean_torque`` is the public contract's name for the drive torque)
SUMMARY_NAMES = {
    "drive_torque": "mean_torque",
    "mass_flow": "mass_flow",
    "mean_axial_velocity": "mean_axial_speed",
}
#: frames after the start-up a mean needs, and a standard deviation
MIN_FRAMES_MEAN = 1
MIN_FRAMES_STD = 2
#: the unit of every key :meth:`Results.summary` can return ("" for names, counts, ratios)
SUMMARY_UNITS: dict[str, str] = {
    "scene": "",
    "device": "",
    "particles": "",
    "fibres": "",
    "dt": "s",
    "time_step": "",
    "start_up": "s",
    "steps": "",
    "wall_time": "s",
    "mean_power": "W",
    "mean_mean_speed": "m/s",
    "mean_kinetic_energy": "J",
    "mean_contact_count": "",
    "mean_fill_level": "",
    "mean_inlet_mass_flow": "kg/s",
    "mean_outlet_mass_flow": "kg/s",
    "mean_torque": "N m",
    "torque_std": "N m",
    "mean_axial_speed": "m/s",
    "mass_flow": "kg/s",
    "simulated_time": "s",
    "averaged_from": "s",
    "averaged_to": "s",
    "frames": "",
    "frames_averaged": "",
    "status": "",
    "notes": "",
}


def _frames(count: int) -> str:
    return f"{count} frame" if count == 1 else f"{count} frames"


@dataclass
class Results:
    """Probe series and the histogram of particle speeds of the last frame."""

    series: dict[str, list[float]] = field(default_factory=dict)
    speed_bin_edges: np.ndarray | None = None
    speed_histogram: np.ndarray | None = None
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        return np.asarray(self.series[key], dtype=np.float64)

    def keys(self) -> list[str]:
        return list(self.series)

    @property
    def units(self) -> dict[str, str]:
        """The unit of each series held (:data:`SERIES_UNITS`, the energy ledger's, and
        ``meta["units"]``); "" for counts and ratios."""
        from .energy import UNITS as ENERGY_UNITS

        known = {**SERIES_UNITS, **ENERGY_UNITS, **self.meta.get("units", {})}
        return {k: known.get(k, "") for k in self.series}

    def to_arrow(self) -> Any:
        """The series as a ``pyarrow.Table`` (one float64 column per series, one row per
        frame), each field's unit in its metadata (``unit``) and all of them, with the run's
        metadata (scene, device, dt, ...), as JSON in the schema metadata
        (``warpscrew.units``, ``warpscrew.meta``). Needs pyarrow (``warpscrew[ray]`` or
        ``pip install pyarrow``)."""
        import json

        import pyarrow as pa

        units = self.units
        fields = [
            pa.field(k, pa.float64(), metadata={"unit": units[k]} if units[k] else None)
            for k in self.series
        ]
        schema = pa.schema(
            fields,
            metadata={
                "warpscrew.units": json.dumps(units),
                "warpscrew.meta": json.dumps(self.meta, default=str),
            },
        )
        return pa.Table.from_arrays([pa.array(self[k]) for k in self.series], schema=schema)

    def to_pandas(self) -> Any:
        """The series as a ``pandas.DataFrame`` (a column per series, a row per frame), the
        units in ``df.attrs["units"]`` and the run's metadata in ``df.attrs["meta"]``. Needs
        pandas (``pip install 'warpscrew[pandas]'``)."""
        import pandas as pd

        df = pd.DataFrame({k: self[k] for k in self.series})
        df.attrs["units"] = self.units
        df.attrs["meta"] = dict(self.meta)
        return df

    def append(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.series.setdefault(k, []).append(float(v))

    def summary(self, *, settle_fraction: float = 0.5) -> dict[str, Any]:
        """Means over the steady part: of the m frames at or after t_s = ``start_time +
        ramp_time`` (``meta["start_up"]``, the screw at full speed; 0 without a screw), the
        last m - int(m settle_fraction), less the t = 0 frame (no interval behind it). The
        torque's standard deviation there is its fluctuation. A mean needs
        ``MIN_FRAMES_MEAN`` such frames and the std ``MIN_FRAMES_STD``: with fewer it is None
        and ``notes`` says why (a short run is not a failure; ``status`` is then "too few
        frames"). Units of every key: :data:`SUMMARY_UNITS`."""
        out: dict[str, Any] = dict(self.meta)
        out["wall_time"] = self.wall_time
        t = self["time"] if self.series.get("time") else np.zeros(0)
        n = len(t)
        start_up = float(self.meta.get("start_up", 0.0))
        after = np.flatnonzero(t >= start_up)
        chosen = after[int(len(after) * settle_fraction) :]
        steady = np.zeros(n, dtype=bool)
        steady[chosen] = True
        steady &= t > 0.0
        count = int(steady.sum())
        notes: list[str] = []
        if count < MIN_FRAMES_MEAN:
            notes.append(
                f"too few frames after the start-up for the means: {_frames(count)}, "
                f"need {MIN_FRAMES_MEAN}"
            )
        for key in SUMMARY_SERIES:
            if key in self.series:
                vals = self[key][steady]
                name = SUMMARY_NAMES.get(key, f"mean_{key}")
                out[name] = float(np.mean(vals)) if count >= MIN_FRAMES_MEAN else None
        if "drive_torque" in self.series:
            if count >= MIN_FRAMES_STD:
                out["torque_std"] = float(np.std(self["drive_torque"][steady]))
            else:
                out["torque_std"] = None
                if count >= MIN_FRAMES_MEAN:
                    notes.append(
                        f"too few frames after the start-up for torque_std: {_frames(count)}, "
                        f"need {MIN_FRAMES_STD}"
                    )
        out["simulated_time"] = float(t[-1]) if n else 0.0
        # the averaging window: the first and last frame the means are over [s]
        out["averaged_from"] = float(t[steady][0]) if count else None
        out["averaged_to"] = float(t[steady][-1]) if count else None
        out["frames"] = n
        out["frames_averaged"] = count
        out["status"] = "ok" if not notes else "too few frames"
        out["notes"] = notes
        return out

    def to_table(self) -> dict[str, np.ndarray]:
        return {k: self[k] for k in self.series}


class Probes:
    """Samples the simulation at the cadence of the module docstring (``output.every_time``,
    or ``every_steps``) and feeds the results table and the sinks (Rerun recording, USD
    trajectory)."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        out = sim.scene.output
        self.every_time = float(out.every_time)
        # steps between frames where the cadence is in steps (every_steps, an open feed's
        # events); otherwise the nominal stride round(T / dt), for information
        self.every_steps = out.every_steps or max(1, int(round(out.every_time / sim.dt)))
        screw = sim.scene.screw
        self.by_steps = out.every_steps > 0 or (screw is not None and screw.feed == "open")
        self.end_step: int | None = None  # the last step of the current run() (a frame)
        self.results = Results()
        self.results.meta = {
            "device": sim.device,
            "dt": sim.dt,
            "particles": sim.model.particle_count,
            "fibres": 0 if sim.fibres is None else sim.fibres.system.fibre_count,
            "scene": sim.scene.name,
            "time_step": sim.time_step_report.describe(),
            # the screw turns at full speed from here on [s] (summary: the steady part)
            "start_up": 0.0 if screw is None else float(screw.start_time + screw.ramp_time),
            "steps": 0,
        }
        self.recorder = None
        self.usd_writer = None
        self.frame = 0
        self._steps_since = 0
        self._prev_axial: np.ndarray | None = None
        self._prev_time = 0.0
        screw = sim.screw
        self.axis = np.asarray(screw.axis) if screw is not None else None
        if screw is not None:
            self.origin = np.asarray(screw.origin)
            self.length = screw.length
            self.flow_plane = out.flow_plane * screw.length
            self.annulus_volume = (
                math.pi * (screw.tube_radius**2 - screw.shaft_radius**2) * screw.length
            )
        volumes = 4.0 / 3.0 * math.pi * sim.model.init.radius**3
        self.particle_volume = float(volumes.sum())
        self.speed_edges = np.linspace(0.0, out.speed_max, out.speed_bins + 1)

    # ------------------------------------------------------------------------------------
    def _cadence_index(self, step_count: int) -> int:
        """k of the last cadence time k T at or before the middle of step n's successor:
        floor((n + 1/2) dt / T); frame k falls on the first step where it reaches k."""
        return math.floor((step_count + 0.5) * self.sim.dt / self.every_time)

    def frame_due(self, step_count: int) -> bool:
        """Whether a frame is sampled after the step that ends at ``step_count`` (it reads
        the full-step state, so that step's kick must not be deferred: Simulation.step).
        A function of ``step_count`` alone (module docstring)."""
        if step_count == self.end_step or step_count == 0:
            return True
        if self.by_steps:
            return step_count % self.every_steps == 0
        return self._cadence_index(step_count) > self._cadence_index(step_count - 1)

    def initial_frame(self) -> None:
        """The t = 0 frame (the initial state), once, before the first step."""
        if self.sim.step_count == 0 and not self.results.series.get("time"):
            self.sample()

    def after_step(self) -> None:
        self._steps_since += 1
        if self.frame_due(self.sim.step_count):
            self.sample()

    def _drive_torque(self) -> float:
        """Mean drive torque since the last frame [N m]: minus the moment the particles exert
        on the shaft, plus the fibre root reactions (the drive holds the fibre roots)."""
        sim = self.sim
        torque = 0.0
        st = sim.state
        if sim.model.walls.shaft_count and self._steps_since:
            acc = st.shaft_torque.numpy()  # float64, summed by numpy in a fixed order
            shafts = sim.model.walls.shaft_count
            # the screw's own shaft is the last one (see Model._collect_walls)
            col = acc.reshape(-1, shafts)[:, -1] if sim.screw is not None else acc
            torque -= float(np.sum(col)) / self._steps_since
            st.shaft_torque.zero_()
        if sim.fibres is not None:
            torque += sim.fibres.mean_root_torque()
        return torque

    def sample(self) -> None:
        sim = self.sim
        v = sim.velocities() if sim.model.particle_count else np.zeros((0, 3))
        speed = np.linalg.norm(v, axis=1)
        values: dict[str, float] = {
            "time": sim.time,
            "kinetic_energy": sim.kinetic_energy() if len(v) else 0.0,
            "contact_count": float(sim.contact_count()) if len(v) else 0.0,
            "mean_speed": float(speed.mean()) if len(v) else 0.0,
            "particle_speed_max": float(speed.max()) if len(v) else 0.0,
        }
        if sim.fibres is not None:  # the fastest fibre node now [m/s]
            nodes_v = sim.fibres.system.node_velocity.numpy()
            values["fibre_node_speed_max"] = float(np.sqrt((nodes_v * nodes_v).sum(1).max()))
        if getattr(sim, "energy", None) is not None:  # settings.energy_ledger
            values.update(sim.energy.values())
        if getattr(sim, "bonds", None) is not None:  # intact parallel bonds
            values["bond_count"] = float(sim.bond_count())
        if getattr(sim, "meshes", None) is not None:  # turning mesh walls (warpscrew/mesh.py)
            values.update(sim.meshes.probe_values(self._steps_since))
        if sim.screw is not None:
            omega = sim.screw.omega_at(sim.time)
            # report the torque in the sense of rotation, so that a resisting load is positive
            # and P = T |omega| > 0 is the power the drive delivers
            sense = 1.0 if sim.screw.omega >= 0 else -1.0
            torque = sense * self._drive_torque()
            # (+ 0.0: a held screw's zeros print as 0.0, not -0.0; no other value changes)
            values["drive_torque"] = torque + 0.0
            values["power"] = torque * abs(omega) + 0.0
            values["shaft_angle"] = sim.screw.angle_at(sim.time) + 0.0
            x = sim.positions()
            axial = (x - self.origin) @ self.axis
            values["mean_axial_velocity"] = float((v @ self.axis).mean()) if len(v) else 0.0
            values["mass_flow_plane"] = self._mass_flow(axial)
            if sim.periodic:
                # in a periodic section the mean flux through any cross-section is exactly
                # sum(m_i v_i . a) / L: far less noisy than counting plane crossings
                m = sim.model.particle_mass_host
                values["mass_flow"] = float(np.sum(m * (v @ self.axis))) / self.length
            else:
                values["mass_flow"] = values["mass_flow_plane"]
            values["fill_level"] = self.particle_volume / self.annulus_volume
            if getattr(sim, "feed", None) is not None:  # open feed: mass in/out (feed.py)
                values.update(sim.feed.probe_values())
        self.results.append(values)
        hist, _ = np.histogram(speed, bins=self.speed_edges)
        self.results.speed_bin_edges = self.speed_edges
        self.results.speed_histogram = hist
        self._steps_since = 0
        self.results.meta["steps"] = sim.step_count
        self._log_sinks(values, v)
        self.frame += 1

    def _mass_flow(self, axial: np.ndarray) -> float:
        """Net mass per second crossing the plane s = s_p (and its periodic images)."""
        sim = self.sim
        t = sim.time
        if self._prev_axial is None or t <= self._prev_time:
            self._prev_axial, self._prev_time = axial, t
            return 0.0
        prev = self._prev_axial
        cur = axial
        if sim.periodic:
            # unwrap jumps across the periodic boundary (a particle moves << L per frame)
            cur = cur + np.round((prev - cur) / self.length) * self.length
            crossings = np.floor((cur - self.flow_plane) / self.length) - np.floor(
                (prev - self.flow_plane) / self.length
            )
        else:
            crossings = ((prev < self.flow_plane) & (cur >= self.flow_plane)).astype(float) - (
                (prev >= self.flow_plane) & (cur < self.flow_plane)
            ).astype(float)
        flow = float(np.sum(crossings * sim.model.particle_mass_host)) / (t - self._prev_time)
        self._prev_axial, self._prev_time = axial, t
        return flow

    # ---- sinks ----------------------------------------------------------------------------
    def attach_recorder(self, path: str) -> str:
        """Record the frames from now on to ``path``; returns the file written.

        A resumed run's recording continues the checkpointed one: the same Rerun recording
        id, its ``frame`` and ``sim_time`` timelines going on from the checkpoint. It goes to a
        second file (Rerun's files are not appendable): ``path`` itself, unless that is the
        file the checkpointed run recorded to, which is kept and the continuation written
        beside it as ``<stem>.part2.rrd`` (``part3``, ... on later resumes). Opened together
        (``rerun run.rrd run.part2.rrd``), the viewer shows them as one recording."""
        import uuid

        from .recording import RerunRecorder

        earlier = getattr(self.sim, "resumed_recording", None) or {}
        recording_id = earlier.get("recording_id") or str(uuid.uuid4())

        def base(p: str) -> str:  # run.rrd and run.part3.rrd are parts of one recording
            p = os.path.abspath(p)
            return re.sub(r"\.part\d+$", "", p[: -len(".rrd")] if p.endswith(".rrd") else p)

        if earlier.get("path") and base(path) == base(earlier["path"]):
            stem = re.sub(r"\.part\d+$", "", path[:-4] if path.endswith(".rrd") else path)
            k = 2
            while os.path.exists(f"{stem}.part{k}.rrd"):
                k += 1
            path = f"{stem}.part{k}.rrd"
        self.recorder = RerunRecorder(path, self.sim.scene, recording_id=recording_id)
        self.recorder.log_geometry(walls=self.sim.wall_geometry())
        self.sim.recording = {"path": os.path.abspath(path), "recording_id": recording_id}
        return path

    def attach_usd(self, path: str) -> None:
        """Export the frames from now on to ``path``; its time codes continue the frame
        numbers (a resumed run's trajectory starts at the checkpoint's frame)."""
        from .usd_export import UsdTrajectoryWriter

        self.usd_writer = UsdTrajectoryWriter(
            path, self.sim.scene, first_frame=self.frame, walls=self.sim.wall_geometry()
        )

    def _log_sinks(self, values: dict[str, float] | None, v: np.ndarray) -> None:
        sim = self.sim
        if self.recorder is None and self.usd_writer is None:
            return
        x = sim.positions()
        nodes = sim.fibre_nodes() if sim.fibres is not None else None
        if self.recorder is not None:
            scalars = {k: val for k, val in (values or {}).items() if k != "time"}
            self.recorder.log_frame(
                time=sim.time,
                frame=self.frame,
                positions=x,
                radii=sim.model.init.radius,
                velocities=v,
                fibre_nodes=nodes,
                shaft_angle=sim.screw.angle_at(sim.time) if sim.screw is not None else None,
                scalars=scalars,
            )
        if self.usd_writer is not None:
            self.usd_writer.write_frame(
                sim.time,
                x,
                sim.model.init.radius,
                fibre_nodes=nodes,
                shaft_angle=sim.screw.angle_at(sim.time) if sim.screw is not None else None,
            )

    def flush(self) -> None:
        if self.recorder is not None:
            self.recorder.flush()

    def close_sinks(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.usd_writer is not None:
            self.usd_writer.close()
            self.usd_writer = None

    def postfix(self) -> str:
        s = self.results.series
        parts = []
        if s.get("drive_torque"):
            parts.append(f"T={s['drive_torque'][-1]:.3g} N m")
        if s.get("kinetic_energy"):
            parts.append(f"KE={s['kinetic_energy'][-1]:.3g} J")
        return " ".join(parts)
