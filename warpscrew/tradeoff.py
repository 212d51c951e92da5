"""Speed/accuracy trade-off study of the approximation knobs, and the stability map.

``run_tradeoff(scene)`` runs a *reference* (the most accurate setting of every knob the engine
implements) and one-knob-at-a-time *variants* (dicts of dotted-key overrides applied with
:meth:`Scene.with_overrides`) and reports for each:

* ``wall_per_sim_s`` [s of wall time per s simulated] and ``speed_up`` = reference / variant;
* the error of the quantities users design with (:meth:`Results.summary` over the steady half):
  mean drive torque [N m], its fluctuation (std) [N m], mass flow [kg/s], mean axial particle
  speed [m/s] -- each as |q - q_ref| / |q_ref| -- and the particle speed distribution as the
  Wasserstein-1 distance between the final speed histograms,
  W1 = sum_k |F_a(k) - F_b(k)| * bin_width [m/s] (F the cumulative fractions; Villani 2009,
  Remark 2.19: for distributions on the line W1 is the L1 distance of the CDFs), given relative
  to the reference's mean speed;
* the run-to-run noise of each error: the reference is repeated with other fill seeds
  (``fills.<i>.seed``); noise = the largest |q_seed - q_ref| over the repeats. An error at or
  below the noise is flagged ``< noise``: the knob's effect is not resolved by this run length.

A knob the engine does not implement is reported ``not implemented`` and never run as if it
were (detected by a refusal naming "not implemented", by a cheap probe of the built engine, or
because the variant's results are bitwise identical to the reference's).

``stability_map(scene)`` runs a small grid of rpm x particle stiffness x forced time-step
fractions of the stable bound and records stable / unstable per cell.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import CapacityError, SceneError, StabilityError, WarpscrewError
from .scene import Scene

QUANTITIES = ("mean_torque", "torque_std", "mass_flow", "mean_axial_speed", "speed_w1")
"""Summary quantities compared with the reference (speed_w1: histogram distance)."""

QUANTITY_UNITS = {
    "mean_torque": "N m",
    "torque_std": "N m",
    "mass_flow": "kg/s",
    "mean_axial_speed": "m/s",
    "speed_w1": "m/s",
}

#: the units of the table's other numeric columns (errors are relative: "")
_COLUMN_UNITS = {"dt": "s", "simulated_s": "s", "wall_s": "s", "wall_per_sim_s": "s/s"}


def column_unit(column: str) -> str:
    """The unit of a column of the trade-off table ("" for names, counts, ratios and the
    relative errors)."""
    return QUANTITY_UNITS.get(column) or _COLUMN_UNITS.get(column, "")


REFERENCE = {
    "time_step.rayleigh_fraction": 0.1,
    "time_step.restitution_tolerance": 0.05,
    "settings.youngs_softening": 1.0,
    "settings.fibre_treatment": "substep",
    "settings.fibre_axial_stiffness_scale": 1.0,
    "settings.fibre_step_safety": 0.5,
    "settings.tangential_model": "mindlin",
    "settings.rolling_model": "constant",
    "settings.rebuild_interval": 0,
    "settings.coarse_graining": 1.0,
}
"""The most accurate setting of every knob (float64 is added when the engine honours it; the
fibre segment count stays the scene's: finer fibres cost n^2 on the CPU and are not a knob the
study coarsens from)."""


PACKAGED = {
    "time_step.rayleigh_fraction": 0.2,
    "time_step.restitution_tolerance": 0.25,
    "settings.precision": "float32",
    "settings.fibre_step_safety": 0.8,
    "settings.fibre_treatment": "axial_scaled",
    "settings.fibre_axial_stiffness_scale": 0.3,
}
"""The settings of the packaged flexible_screw (scenes/make_scenes.py) that the reference
tightens (its neighbour skin, 0.8, the reference keeps: the list is complete at any skin)."""


@dataclass(frozen=True)
class Variant:
    """One knob moved away from the reference: ``overrides`` are dotted keys."""

    name: str
    knob: str
    overrides: dict[str, Any]


def default_variants(scene: Scene) -> list[Variant]:
    """One-knob-at-a-time variants of every knob in :class:`~warpscrew.scene.Settings` /
    :class:`~warpscrew.scene.TimeStep` (screw knobs only for a screw scene)."""
    v = [
        # dt: the policy takes min(fraction T_R, stable bound, restitution step), so each
        # variant says which of the three it moves (the reference keeps e within 5 %)
        Variant(
            "restitution_tol_0.25",
            "time_step.restitution_tolerance",
            {"time_step.restitution_tolerance": 0.25},
        ),
        Variant(
            "rayleigh_0.2",
            "time_step.rayleigh_fraction",
            {"time_step.rayleigh_fraction": 0.2, "time_step.restitution_tolerance": None},
        ),
        Variant(
            "dt_at_bound",
            "time_step.rayleigh_fraction",
            {"time_step.rayleigh_fraction": 1.0, "time_step.restitution_tolerance": None},
        ),
        Variant("softening_10", "settings.youngs_softening", {"settings.youngs_softening": 10.0}),
        Variant("softening_100", "settings.youngs_softening", {"settings.youngs_softening": 100.0}),
        Variant("coulomb", "settings.tangential_model", {"settings.tangential_model": "coulomb"}),
        Variant("rolling_none", "settings.rolling_model", {"settings.rolling_model": "none"}),
        Variant("float32", "settings.precision", {"settings.precision": "float32"}),
        Variant("skin_0.1", "settings.neighbour_skin", {"settings.neighbour_skin": 0.1}),
        Variant("skin_0.8", "settings.neighbour_skin", {"settings.neighbour_skin": 0.8}),
        Variant("rebuild_every_10", "settings.rebuild_interval", {"settings.rebuild_interval": 10}),
        Variant("coarse_grain_2", "settings.coarse_graining", {"settings.coarse_graining": 2.0}),
    ]
    has_fibres = bool(scene.fibres) or (scene.screw is not None and scene.screw.blade == "fibre")
    if has_fibres:
        v += [
            Variant(
                "axial_scaled_0.01",
                "settings.fibre_treatment",
                {
                    "settings.fibre_treatment": "axial_scaled",
                    "settings.fibre_axial_stiffness_scale": 0.01,
                },
            ),
            Variant(
                "axial_scaled_0.3",
                "settings.fibre_treatment",
                {
                    "settings.fibre_treatment": "axial_scaled",
                    "settings.fibre_axial_stiffness_scale": 0.3,
                },
            ),
            Variant(
                "fibre_quasi_static",
                "settings.fibre_treatment",
                {"settings.fibre_treatment": "quasi_static"},
            ),
            Variant(
                "fibre_rigid", "settings.fibre_treatment", {"settings.fibre_treatment": "rigid"}
            ),
            Variant(
                "fibre_step_safety_0.8",
                "settings.fibre_step_safety",
                {"settings.fibre_step_safety": 0.8},
            ),
            # not one knob each: the packaged scene's own settings (dt at its bound, float32,
            # the larger fibre step), and those plus softening (the "fast" settings the GPU
            # screw is also timed at, benchmarks/README.md)
            Variant("scene_defaults", "packaged settings", dict(PACKAGED)),
            Variant(
                "fast_combined",
                "packaged + youngs_softening 10",
                {**PACKAGED, "settings.youngs_softening": 10.0},
            ),
        ]
    if scene.screw is not None and scene.screw.blade == "fibre":
        seg = scene.screw.fibre_segments
        if seg > 2:
            v.append(
                Variant(
                    f"fibre_segments_{seg // 2}",
                    "screw.fibre_segments",
                    {"screw.fibre_segments": seg // 2},
                )
            )
    return v


# --------------------------------------------------------------------------------------------
# what the engine implements (cheap probes on a one-sphere scene)
# --------------------------------------------------------------------------------------------


def _probe_scene(overrides: dict[str, Any]) -> Scene:
    from .builder import SceneBuilder

    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), name="probe")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.3)
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m")
    b.add_fill(
        count=8,
        radius=0.001,
        material="m",
        box_lo=(0, 0, 0),
        box_hi=(0.0045, 0.0045, 0.0045),
        seed=0,
    )
    return b.build().with_overrides(overrides)


def engine_honours(key: str, value: Any) -> bool | None:
    """Whether the engine acts on ``key = value`` (True/False), or None when no probe exists.

    * ``settings.precision = float64``: the particle positions are float64 (kernels/precision.py).
    * ``settings.coarse_graining > 1``: the built model has fewer or larger particles than the
      8 of the probe's fill.
    """
    from .simulation import Simulation

    if key == "settings.precision" and value == "float64":
        sim = Simulation(_probe_scene({key: value}))
        import warp as wp

        return getattr(sim.state.particle_position.dtype, "_wp_scalar_type_", None) is wp.float64
    if key == "settings.coarse_graining" and float(value) > 1.0:
        sim = Simulation(_probe_scene({key: value}))
        return sim.model.particle_count != 8 or float(sim.model.init.radius.max()) != 0.001
    return None


# --------------------------------------------------------------------------------------------
# one run
# --------------------------------------------------------------------------------------------


@dataclass
class RunRecord:
    """Outcome of one run: ``status`` is ``ok``, ``not implemented``, ``refused`` (the scene or
    time step was refused at construction) or ``failed`` (a run-time guard stopped it)."""

    name: str
    knob: str
    overrides: dict[str, Any]
    status: str = "ok"
    message: str = ""
    dt: float = math.nan
    steps: int = 0
    simulated: float = 0.0
    wall: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)
    histogram: np.ndarray | None = None
    edges: np.ndarray | None = None
    series: dict[str, list[float]] = field(default_factory=dict)

    @property
    def wall_per_sim_s(self) -> float:
        return self.wall / self.simulated if self.simulated > 0 else math.nan


def run_one(
    scene: Scene,
    name: str,
    knob: str,
    overrides: dict[str, Any],
    duration: float,
    device: str = "cpu",
) -> RunRecord:
    """Run ``scene`` with ``overrides`` for ``duration`` [s]; errors become a status."""
    from .simulation import Simulation

    rec = RunRecord(name, knob, dict(overrides))
    try:
        sc = scene.with_overrides(overrides) if overrides else scene
        sim = Simulation(sc, device=device)
    except (SceneError, StabilityError, CapacityError) as err:
        text = str(err)
        rec.status = "not implemented" if "not implemented" in text else "refused"
        rec.message = text
        return rec
    rec.dt = sim.dt
    # one untimed step first, so the first launch of every kernel (Warp's module load or
    # compile) is not charged to the variant
    sim.step(1)
    t0_sim, steps0 = sim.time, sim.step_count
    wall0 = sim.results.wall_time
    try:
        sim.run(duration=duration)
    except WarpscrewError as err:
        rec.status = "failed"
        rec.message = str(err)
    rec.wall = sim.results.wall_time - wall0
    rec.simulated = sim.time - t0_sim
    rec.steps = sim.step_count - steps0
    rec.summary = sim.results.summary()
    rec.histogram = (
        None
        if sim.results.speed_histogram is None
        else np.asarray(sim.results.speed_histogram, dtype=np.float64)
    )
    rec.edges = sim.results.speed_bin_edges
    rec.series = {k: list(v) for k, v in sim.results.series.items()}
    return rec


# --------------------------------------------------------------------------------------------
# comparison
# --------------------------------------------------------------------------------------------


def wasserstein1(hist_a: np.ndarray, hist_b: np.ndarray, edges: np.ndarray) -> float:
    """W1 distance [m/s] between two histograms on the same ``edges`` (counts, any total):
    sum_k |F_a(k) - F_b(k)| * (edges[k+1] - edges[k]), F the cumulative fraction (mass at the
    bin centres; the overflow beyond the last edge is not in the histogram)."""
    a = np.asarray(hist_a, dtype=np.float64)
    b = np.asarray(hist_b, dtype=np.float64)
    if a.sum() <= 0 or b.sum() <= 0:
        return math.nan
    fa = np.cumsum(a / a.sum())
    fb = np.cumsum(b / b.sum())
    return float(np.sum(np.abs(fa - fb)[:-1] * np.diff(edges)[:-1]))


def _number(value: object) -> float:
    """A summary value as a float: a mean the run had too few frames for (None) is NaN."""
    return math.nan if value is None else float(value)


def _values(rec: RunRecord) -> dict[str, float]:
    return {q: _number(rec.summary.get(q)) for q in QUANTITIES if q != "speed_w1"}


def compare(rec: RunRecord, ref: RunRecord) -> dict[str, float]:
    """Relative errors of ``rec`` against ``ref`` (speed_w1 relative to the mean speed)."""
    out: dict[str, float] = {}
    a, b = _values(rec), _values(ref)
    for q in a:
        denom = abs(b[q])
        out[q] = abs(a[q] - b[q]) / denom if denom > 0 else (0.0 if a[q] == b[q] else math.inf)
    mean_speed = _number(ref.summary.get("mean_mean_speed"))
    if rec.histogram is not None and ref.histogram is not None and mean_speed > 0:
        out["speed_w1"] = wasserstein1(rec.histogram, ref.histogram, ref.edges) / mean_speed
    else:
        out["speed_w1"] = math.nan
    return out


def _identical(a: RunRecord, b: RunRecord) -> bool:
    return (
        bool(a.series)
        and a.series == b.series
        and a.dt == b.dt
        and (
            a.histogram is not None
            and b.histogram is not None
            and np.array_equal(a.histogram, b.histogram)
        )
    )


@dataclass
class TradeoffResult:
    """The study: ``rows`` (one dict per run, the table), ``records`` (raw runs), ``noise``
    (run-to-run noise of each relative error), ``timing_noise`` (relative std of the
    reference's wall time per simulated second over the repeats)."""

    rows: list[dict[str, Any]]
    records: list[RunRecord]
    noise: dict[str, float]
    timing_noise: float
    duration: float
    scene: str

    # ---- output -----------------------------------------------------------------------
    def format_table(self) -> str:
        head = (
            f"{'variant':<20} {'status':<16} {'dt [s]':>9} {'wall/sim':>9} {'speed-up':>8} "
            + " ".join(f"{q:>16}" for q in QUANTITIES)
        )
        lines = [
            f"trade-off study of {self.scene!r}, {self.duration:g} s simulated per run; "
            f"errors relative to the reference (speed_w1: W1 / mean speed)",
            head,
            "-" * len(head),
        ]
        for r in self.rows:
            cells = []
            for q in QUANTITIES:
                cells.append(f"{r.get(q + '_text', ''):>16}")
            su = r["speed_up"]
            lines.append(
                f"{r['variant']:<20} {r['status']:<16} {_fmt(r['dt'], '.2e'):>9} "
                f"{_fmt(r['wall_per_sim_s'], '.4g'):>9} {_fmt(su, '.3g'):>8} " + " ".join(cells)
            )
        lines.append(
            "noise (reference, other seeds): "
            + ", ".join(f"{q} {_fmt(self.noise.get(q, math.nan), '.2g')}" for q in QUANTITIES)
            + f"; wall-time noise {_fmt(self.timing_noise, '.2g')}"
        )
        return "\n".join(lines)

    def format_markdown(self) -> str:
        cols = ["variant", "knob", "status", "dt [s]", "wall s / sim s", "speed-up", *QUANTITIES]
        out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in self.rows:
            cells = [
                r["variant"],
                f"`{r['knob']}`",
                r["status"],
                _fmt(r["dt"], ".2e"),
                _fmt(r["wall_per_sim_s"], ".4g"),
                _fmt(r["speed_up"], ".3g"),
            ]
            cells += [r.get(q + "_text", "") for q in QUANTITIES]
            out.append("| " + " | ".join(cells) + " |")
        return "\n".join(out)

    def write(self, folder: str) -> list[str]:
        """CSV (and Parquet when pyarrow imports) of the table and a Pareto PNG (when
        matplotlib imports) into ``folder``; returns the paths written."""
        os.makedirs(folder, exist_ok=True)
        paths = []
        keys: list[str] = []
        for r in self.rows:
            for k in r:
                if k not in keys:
                    keys.append(k)
        csv_path = os.path.join(folder, "tradeoff.csv")
        with open(csv_path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            for r in self.rows:
                w.writerow({k: (json.dumps(v) if isinstance(v, dict) else v) for k, v in r.items()})
        paths.append(csv_path)
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            pa = None
        if pa is not None:
            cols = {
                k: [
                    (json.dumps(r.get(k)) if isinstance(r.get(k), dict) else r.get(k))
                    for r in self.rows
                ]
                for k in keys
            }
            pq_path = os.path.join(folder, "tradeoff.parquet")
            table = pa.table(cols)
            units = {k: column_unit(k) for k in keys}
            schema = pa.schema(
                [
                    f.with_metadata({"unit": units[f.name]}) if units[f.name] else f
                    for f in table.schema
                ],
                metadata={"warpscrew.units": json.dumps(units)},
            )
            pq.write_table(table.cast(schema), pq_path)
            paths.append(pq_path)
        png = self.pareto_plot(os.path.join(folder, "tradeoff_pareto.png"))
        if png:
            paths.append(png)
        return paths

    def pareto_plot(self, path: str) -> str | None:
        """Error vs speed-up, one marker per quantity, the noise as dashed lines."""
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            return None
        fig, ax = plt.subplots(figsize=(7.5, 5.0))
        markers = dict(zip(QUANTITIES, "osD^v"))
        for q in QUANTITIES:
            xs, ys, names = [], [], []
            for r in self.rows:
                if r["status"] != "ok" or r["variant"].startswith("reference"):
                    continue
                e = r.get(q + "_error", math.nan)
                if math.isfinite(r["speed_up"]) and math.isfinite(e):
                    xs.append(r["speed_up"])
                    ys.append(max(e, 1e-6))
                    names.append(r["variant"])
            line = ax.scatter(xs, ys, marker=markers[q], label=q, alpha=0.8)
            nz = self.noise.get(q, math.nan)
            if math.isfinite(nz) and nz > 0:
                ax.axhline(nz, ls="--", lw=0.8, color=line.get_facecolor()[0])
            if q == "mean_torque":
                for x, y, n in zip(xs, ys, names):
                    ax.annotate(n, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("speed-up over the reference (wall time per simulated second)")
        ax.set_ylabel("relative error (dashed: run-to-run noise)")
        ax.set_title(f"{self.scene}: {self.duration:g} s per run")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return path


def _fmt(x: Any, spec: str) -> str:
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    return format(xf, spec) if math.isfinite(xf) else "-"


def _seed_overrides(scene: Scene, k: int) -> dict[str, Any]:
    return {f"fills.{i}.seed": fill.seed + k for i, fill in enumerate(scene.fills)}


def run_tradeoff(
    scene: Scene,
    variants: list[Variant] | list[dict[str, Any]] | None = None,
    *,
    duration: float = 0.02,
    repeat: int = 3,
    device: str = "cpu",
    reference: dict[str, Any] | None = None,
    every_time: float | None = None,
    log: Any = None,
) -> TradeoffResult:
    """Run the reference ``repeat`` times (fill seeds +0, +1, ...) and every variant once.

    Args:
        scene: the scene to study (reduce it first, e.g. ``fills.0.count``).
        variants: :class:`Variant` objects or dicts of overrides (named ``variant_<i>``);
            ``None``: :func:`default_variants`.
        duration: simulated seconds per run [s].
        repeat: reference runs (>= 2 to measure noise; with 1 every error is unflagged).
        reference: overrides of the reference (default :data:`REFERENCE`, restricted to keys
            the scene has).
        every_time: probe cadence [s] (default: duration / 20, so the steady half has 10
            frames).
        log: a callable taking a line of progress text (e.g. ``print``), or None.
    """
    if not (duration > 0 and math.isfinite(duration)):
        raise SceneError("tradeoff", "duration", duration, "a finite number > 0 [s]")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SceneError("tradeoff", "repeat", repeat, "an integer >= 1")
    say = log or (lambda _line: None)
    base = {"output.every_time": every_time or duration / 20.0}
    ref_over = dict(REFERENCE if reference is None else reference)
    if scene.screw is None:
        ref_over.pop("screw.fibre_segments", None)
    honours_f64 = bool(engine_honours("settings.precision", "float64"))
    if honours_f64:
        ref_over["settings.precision"] = "float64"
    if variants is None:
        variants = default_variants(scene)
    vs = [
        v if isinstance(v, Variant) else Variant(f"variant_{i}", ",".join(v), dict(v))
        for i, v in enumerate(variants)
    ]
    base_scene = scene.with_overrides(base)

    refs: list[RunRecord] = []
    for k in range(repeat):
        over = {**ref_over, **_seed_overrides(scene, k)}
        name = "reference" if k == 0 else f"reference_seed+{k}"
        say(f"running {name}")
        rec = run_one(base_scene, name, "(all at the most accurate)", over, duration, device)
        refs.append(rec)
        if rec.status != "ok":
            raise StabilityError(
                f"the reference run {name} did not complete ({rec.status}): {rec.message}"
            )
    ref = refs[0]
    records = list(refs)
    noise = {q: 0.0 for q in QUANTITIES}
    for rec in refs[1:]:
        for q, e in compare(rec, ref).items():
            noise[q] = max(noise[q], e)
    if repeat < 2:
        noise = {q: math.nan for q in QUANTITIES}
    walls = np.array([r.wall_per_sim_s for r in refs])
    timing_noise = float(np.std(walls) / np.mean(walls)) if len(walls) > 1 else math.nan
    ref_wall = float(ref.wall_per_sim_s)

    for v in vs:
        over = {**ref_over, **v.overrides}
        probe = None
        for key, value in v.overrides.items():
            if key == "settings.precision":
                res = honours_f64
                value = "float64"
            else:
                res = engine_honours(key, value)
            if res is False:
                probe = (
                    f"the engine ignores {key} = {value!r} (probe: the built engine is unchanged)"
                )
        if probe:
            say(f"{v.name}: not implemented")
            rec = RunRecord(v.name, v.knob, over, status="not implemented", message=probe)
            records.append(rec)
            continue
        if all(ref_over.get(k) == val for k, val in v.overrides.items()):
            # the variant is the reference setting (e.g. float32 when float64 is not honoured)
            rec = RunRecord(
                v.name,
                v.knob,
                over,
                status="same as reference",
                message="the reference already uses this setting",
            )
            records.append(rec)
            continue
        say(f"running {v.name}")
        rec = run_one(base_scene, v.name, v.knob, over, duration, device)
        if rec.status == "ok" and _identical(rec, ref):
            rec.status = "not implemented"
            rec.message = "results bitwise identical to the reference: the knob has no effect"
        records.append(rec)

    rows = []
    for rec in records:
        row: dict[str, Any] = {
            "variant": rec.name,
            "knob": rec.knob,
            "status": rec.status,
            "overrides": {k: v for k, v in rec.overrides.items()},
            "dt": rec.dt,
            "steps": rec.steps,
            "simulated_s": rec.simulated,
            "wall_s": rec.wall,
            "wall_per_sim_s": rec.wall_per_sim_s,
            "speed_up": (ref_wall / rec.wall_per_sim_s if rec.status == "ok" else math.nan),
            # contention-free cost proxy: the step-count ratio (dt knobs)
            "steps_ratio": (
                ref.steps / rec.steps if rec.status == "ok" and rec.steps else math.nan
            ),
            "message": rec.message,
        }
        vals = _values(rec) if rec.summary else {}
        errs = compare(rec, ref) if rec.status == "ok" else {}
        for q in QUANTITIES:
            if q != "speed_w1":
                row[q] = vals.get(q, math.nan)
            e = errs.get(q, math.nan)
            row[q + "_error"] = e
            nz = noise[q]
            below = math.isfinite(e) and math.isfinite(nz) and e <= nz and rec is not ref
            row[q + "_below_noise"] = bool(below)
            if rec.status != "ok":
                text = rec.status
            elif not math.isfinite(e):
                text = "n/a"
            elif rec is ref:
                text = "0 (ref)"
            elif below:
                text = f"< noise ({e:.2g})"
            else:
                text = f"{e:.2g}"
            row[q + "_text"] = text
        rows.append(row)
    return TradeoffResult(rows, records, noise, timing_noise, duration, scene.name)


# --------------------------------------------------------------------------------------------
# stability map
# --------------------------------------------------------------------------------------------


def stability_map(
    scene: Scene,
    *,
    rpms: tuple[float, ...] = (200.0, 400.0, 800.0),
    youngs: tuple[float, ...] = (2e7, 2e8),
    fractions: tuple[float, ...] = (0.2, 0.4, 0.7, 1.0, 1.5, 2.5),
    duration: float = 0.01,
    material: str | None = None,
    device: str = "cpu",
    stop_at_first_failure: bool = True,
    log: Any = None,
) -> list[dict[str, Any]]:
    """For each rpm x particle Young's modulus, run ``duration`` [s] at dt = fraction x the
    policy's stable bound (``time_step.force = true`` above it) and record whether it stayed
    stable (finished with a finite state) or which guard stopped it.

    ``material``: the particle material whose E is varied (default: the first fill's).
    With ``stop_at_first_failure`` the fractions above the first unstable one are not run
    (recorded ``skipped``): instability is assumed monotone in dt.
    Returns rows with ``rpm``, ``youngs``, ``fraction``, ``dt``, ``bound``, ``status``
    (``stable`` | ``unstable`` | ``refused`` | ``skipped``), ``message``, ``wall_s``,
    ``max_speed`` [m/s] (over the final state).
    """
    from .simulation import Simulation

    say = log or (lambda _line: None)
    if material is None:
        if not scene.fills:
            raise SceneError("stability_map", "material", None, "a scene with a fill")
        material = scene.fills[0].material
    rows = []
    for rpm in rpms:
        for e in youngs:
            over: dict[str, Any] = {f"materials.{material}.youngs_modulus": e}
            if scene.screw is not None:
                over["screw.rpm"] = rpm
            sc = scene.with_overrides(over)
            probe = Simulation(sc.with_overrides({"time_step.dt": None}), device=device)
            bound = probe.time_step_report.stable_bound
            del probe
            failed = False
            for f in fractions:
                row = {
                    "rpm": rpm,
                    "youngs": e,
                    "fraction": f,
                    "dt": f * bound,
                    "bound": bound,
                    "status": "skipped",
                    "message": "",
                    "wall_s": 0.0,
                    "max_speed": math.nan,
                }
                if failed:
                    rows.append(row)
                    continue
                say(f"rpm {rpm:g}, E {e:.3g} Pa, {f:g} x bound")
                t0 = _time.perf_counter()
                try:
                    sim = Simulation(
                        sc.with_overrides({"time_step.dt": f * bound, "time_step.force": True}),
                        device=device,
                    )
                    sim.run(duration=duration)
                    v = sim.velocities()
                    finite = bool(np.isfinite(v).all() and np.isfinite(sim.positions()).all())
                    row["max_speed"] = float(np.linalg.norm(v, axis=1).max()) if len(v) else 0.0
                    row["status"] = "stable" if finite else "unstable"
                    if not finite:
                        row["message"] = "non-finite state without a guard"
                except StabilityError as err:
                    row["status"] = "unstable"
                    row["message"] = str(err)
                except (SceneError, CapacityError) as err:
                    row["status"] = "refused"
                    row["message"] = str(err)
                row["wall_s"] = _time.perf_counter() - t0
                failed = failed or (stop_at_first_failure and row["status"] != "stable")
                rows.append(row)
    return rows


def format_stability_map(rows: list[dict[str, Any]]) -> str:
    """Markdown table: one line per (rpm, E), one column per fraction; and the largest stable
    fraction."""
    fracs = sorted({r["fraction"] for r in rows})
    keys = []
    for r in rows:
        k = (r["rpm"], r["youngs"])
        if k not in keys:
            keys.append(k)
    head = ["rpm", "E [Pa]", "bound [s]"] + [f"{f:g} x bound" for f in fracs] + ["largest stable"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for rpm, e in keys:
        sel = {r["fraction"]: r for r in rows if (r["rpm"], r["youngs"]) == (rpm, e)}
        cells = [f"{rpm:g}", f"{e:.3g}", f"{next(iter(sel.values()))['bound']:.3e}"]
        stable = [f for f in fracs if f in sel and sel[f]["status"] == "stable"]
        for f in fracs:
            r = sel.get(f)
            if r is None:
                cells.append("")
                continue
            s = r["status"]
            if s == "unstable":
                s = (
                    "unstable ("
                    + (
                        "non-finite"
                        if "non-finite" in r["message"]
                        else "moved > r/4"
                        if "moved" in r["message"]
                        else "guard"
                    )
                    + ")"
                )
            cells.append(s)
        cells.append(f"{max(stable):g}" if stable else "none")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------
# CLI: warpscrew tradeoff
# --------------------------------------------------------------------------------------------


def add_tradeoff_parser(subparsers: Any) -> None:
    """``tradeoff [SCENE] [--duration S] [--out DIR] [--repeat K] [--set K=V] [--only NAMES]``."""
    p = subparsers.add_parser(
        "tradeoff",
        help="speed/accuracy trade-off of the approximation knobs",
        description="Runs a reference (every knob at its most accurate setting) and one-knob-at-"
        "a-time variants; prints wall time per simulated second, speed-up and the errors of "
        "torque, its std, mass flow, axial speed and the speed histogram (W1), flagging errors "
        "below the run-to-run noise; writes CSV, Parquet and a Pareto PNG to --out.",
    )
    p.add_argument(
        "scene", nargs="?", default=None, help="packaged name or USD path (default: flexible_screw)"
    )
    p.add_argument("--duration", type=float, default=0.02, help="simulated seconds per run")
    p.add_argument("--out", default="tradeoff_out", help="folder for CSV/Parquet/PNG")
    p.add_argument("--repeat", type=int, default=3, help="reference runs with other fill seeds")
    p.add_argument(
        "--device", default="cpu", help="cpu | cuda | cuda:N: where every run steps (default cpu)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override the scene before the study, e.g. fills.0.count=2000",
    )
    p.add_argument("--only", default=None, help="comma-separated variant names (default: all)")
    p.add_argument(
        "--stability-map",
        action="store_true",
        help="also run the stability map (rpm x E x dt fraction)",
    )
    p.add_argument("--markdown", action="store_true", help="also print Markdown tables")
    p.set_defaults(func=cmd_tradeoff)


def cmd_tradeoff(args: argparse.Namespace) -> int:
    import warpscrew as ws

    from .cli import DEFAULT_SCENE, parse_overrides
    from .paths import check_output_dir

    check_output_dir("--out", args.out, may_create=True)  # before any work
    scene = ws.load_scene(args.scene or DEFAULT_SCENE)
    overrides = parse_overrides(args.set)
    if overrides:
        scene = scene.with_overrides(overrides)
    variants = default_variants(scene)
    if args.only:
        wanted = {s.strip() for s in args.only.split(",") if s.strip()}
        unknown = wanted - {v.name for v in variants}
        if unknown:
            raise SceneError(
                "--only",
                None,
                sorted(unknown),
                "names among " + ", ".join(v.name for v in variants),
            )
        variants = [v for v in variants if v.name in wanted]
    t0 = _time.perf_counter()
    res = run_tradeoff(
        scene,
        variants,
        duration=args.duration,
        repeat=args.repeat,
        device=args.device,
        log=lambda s: print(s, flush=True),
    )
    print(res.format_table())
    if args.markdown:
        print(res.format_markdown())
    for path in res.write(args.out):
        print(f"wrote {path}")
    if args.stability_map:
        rows = stability_map(scene, device=args.device, log=lambda s: print(s, flush=True))
        text = format_stability_map(rows)
        print(text)
        with open(os.path.join(args.out, "stability_map.json"), "w") as fh:
            json.dump(rows, fh, indent=1)
    print(f"total wall time {_time.perf_counter() - t0:.1f} s")
    return 0


__all__ = [
    "QUANTITIES",
    "REFERENCE",
    "TradeoffResult",
    "Variant",
    "compare",
    "default_variants",
    "engine_honours",
    "format_stability_map",
    "run_tradeoff",
    "stability_map",
    "tiny_screw_scene",
    "wasserstein1",
]


def tiny_screw_scene(
    *,
    particles: int = 30,
    rpm: float = 400.0,
    fibre_segments: int = 4,
    fibre_gap: float = 0.004,
    seed: int = 1,
) -> Scene:
    """A screw scene small enough for tests (seconds on one CPU core): the flexible_screw
    materials (Tables 1-2 of the paper), a 30 mm tube with a 10 mm shaft, one periodic pitch,
    few 1 mm fibres (gap ``fibre_gap`` [m], 11 mm long: 1 mm interference) and ``particles``
    starch spheres of radius 1.5 mm."""
    from .builder import SceneBuilder

    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), name="tiny_screw")
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
    b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("nylon66", "pvc", restitution=0.5, friction=0.3)
    b.set_interaction("nylon66", "nylon66", restitution=0.5, friction=0.2)
    b.add_screw(
        tube_diameter=0.030,
        shaft_diameter=0.010,
        length=0.034,
        fibre_length=0.011,
        fibre_gap=fibre_gap,
        fibre_segments=fibre_segments,
        rpm=rpm,
    )
    if particles:
        b.add_fill(count=particles, radius=0.0015, material="starch", region="screw", seed=seed)
    b.duration = 0.01
    return b.build()
