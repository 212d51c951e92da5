"""Parameter sweeps: a grid of scene overrides, each point one run, gathered into one table.

``warpscrew sweep SCENE --grid screw.rpm=200,400,600 --grid screw.spiral_angle_deg=10,20,30``
and :func:`run_sweep` behind it (user guide: ``docs/sweeps.md``).

* Every point is ``scene.with_overrides(point)``; all points are validated before anything runs.
  A point that fails validation is recorded with ``status="invalid"`` and its error and is not
  run; a run that raises is recorded with ``status="failed"``; neither stops the others.
* Executors: ``"local"`` (default; ``concurrent.futures.ProcessPoolExecutor``, "spawn" context,
  one worker process pinned to each entry of ``devices``) or ``"ray"`` (optional extra
  ``warpscrew[ray]``; one Ray task per point asking for ``num_gpus=1`` on CUDA, ``num_cpus=1``
  otherwise, so one command fills a cluster). No scheduler of our own.
* Results (one row per run, see :data:`COLUMNS`) are rewritten atomically (tmp + ``os.replace``)
  after each completed run: ``results.json`` (the resume index, exact floats), ``results.csv``
  (csv module, always) and ``results.parquet`` (when pyarrow is importable); the mean and
  sample standard deviation over repeats go to ``summary.csv`` / ``summary.parquet`` and one
  figure per swept parameter to ``figures/`` (matplotlib, when importable).
* Resumable: a run is skipped when ``results.json`` holds an ``ok`` row with the same key
  (scene content hash, duration [s], repeat index, device kind). Failed runs are retried.
* ``repeat=K`` runs each point K times; repeat k > 0 adds k to the seed of every particle fill
  (``fills.N.seed``), so the spread over repeats is the run-to-run noise of the random packing.
  Repeat 0 is the point itself, unchanged.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import platform
import socket
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from .errors import SceneError, WarpscrewError
from .scene import Scene

#: Summary values taken from :meth:`warpscrew.probes.Results.summary` (SI: N m, W, kg/s, m/s,
#: J, -, s, -, s, -). Missing ones (a scene without a screw has no torque) are NaN.
PHYSICS_COLUMNS = (
    "mean_torque",
    "torque_std",
    "mean_power",
    "mass_flow",
    "mean_axial_speed",
    "mean_mean_speed",
    "mean_kinetic_energy",
    "mean_fill_level",
    "simulated_time",
    "frames",
    "dt",
    "particles",
)

#: The columns of the results table, in order; the swept keys (``screw.rpm``, ...) follow
#: ``overrides``. ``started_at``/``finished_at`` are Unix times [s]; ``wall_time`` [s] is the
#: stepping loop, ``task_time`` [s] the whole task (model build and kernel load included).
COLUMNS = (
    "point",
    "repeat",
    "status",
    "error",
    "overrides",
    "scene",
    "scene_hash",
    "duration",
    "device_kind",
    "device",
    "device_name",
    "host",
    "pid",
    "cuda_visible_devices",
    *PHYSICS_COLUMNS,
    "steps",
    "wall_time",
    "task_time",
    "started_at",
    "finished_at",
    "warpscrew_version",
    "warp_version",
    "numpy_version",
    "python_version",
)

#: The values averaged over repeats in ``summary.csv`` (``<name>_mean``, ``<name>_std``).
SUMMARY_VALUES = (
    "mean_torque",
    "torque_std",
    "mean_power",
    "mass_flow",
    "mean_axial_speed",
    "wall_time",
)

RESULTS_JSON = "results.json"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
SUMMARY_CSV = "summary.csv"
SUMMARY_PARQUET = "summary.parquet"

Runner = Callable[[Scene, str, float], dict[str, Any]]


# --------------------------------------------------------------------------------------------
# grid
# --------------------------------------------------------------------------------------------


def parse_grid(items: Iterable[str] | None) -> dict[str, list[str]]:
    """``["screw.rpm=200,400", ...]`` -> ``{"screw.rpm": ["200", "400"]}``.

    Values are split on ``,``, or on ``;`` when the text holds one (for vector fields:
    ``"gravity=0,0,-9.81;0,0,-3"``). The scene parses each value to its field's type.
    """
    grid: dict[str, list[str]] = {}
    for item in items or []:
        if "=" not in item:
            raise SceneError("--grid", item, item, "KEY=V1,V2,..., e.g. screw.rpm=200,400")
        key, text = (s.strip() for s in item.split("=", 1))
        if not key:
            raise SceneError("--grid", item, item, "KEY=V1,V2,... with a key")
        if key in grid:
            raise SceneError(
                "--grid", key, item, "each key once (list all its values in one --grid)"
            )
        values = [v.strip() for v in text.split(";" if ";" in text else ",")]
        if not text.strip() or any(v == "" for v in values):
            raise SceneError("--grid", key, text, "a non-empty, comma-separated list of values")
        grid[key] = values
    return grid


#: the most points a grid may expand to (each is a run)
MAX_POINTS = 100_000


def expand_grid(grid: dict[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The Cartesian product of ``grid`` in row-major order (the last key varies fastest)."""
    if not isinstance(grid, dict) or not grid:
        raise SceneError("sweep", "grid", grid, "a non-empty dict {key: [values]}")
    for key, values in grid.items():
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
            raise SceneError("sweep", f"grid[{key!r}]", values, "a non-empty list of values")
    keys = list(grid)
    size = math.prod(len(grid[k]) for k in keys)
    if size > MAX_POINTS:  # counted before the product is built
        raise SceneError("sweep", "grid", f"{size} points", f"at most {MAX_POINTS} points")
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def parse_devices(devices: str | Sequence[str] | None) -> list[str]:
    """``"cuda:0,cuda:1"`` or a list -> ``["cuda:0", "cuda:1"]``; ``None`` -> ``["cpu"]``;
    a bare ``"cuda"`` is ``"cuda:0"``. All devices must be of one kind (the kind is part of
    the resume key)."""
    if devices is None:
        out = ["cpu"]
    elif isinstance(devices, str):
        out = [d.strip() for d in devices.split(",") if d.strip()]
    else:
        out = [str(d).strip() for d in devices]
    out = ["cuda:0" if d == "cuda" else d for d in out]
    if not out or any(not d for d in out):
        raise SceneError("sweep", "devices", devices, "cpu or a list such as cuda:0,cuda:1")
    if len(set(out)) != len(out):
        raise SceneError("sweep", "devices", devices, "each device once")
    kinds = {device_kind(d) for d in out}
    if len(kinds) > 1:
        raise SceneError("sweep", "devices", devices, "devices of one kind (all cpu or all cuda)")
    return out


def device_kind(device: str) -> str:
    """``"cuda:3"`` -> ``"cuda"``, ``"cpu"`` -> ``"cpu"``."""
    return device.split(":", 1)[0]


def assign_devices(devices: Sequence[str], workers: int) -> list[str]:
    """The device each of ``workers`` worker processes is pinned to: round robin over
    ``devices``, so ``workers == len(devices)`` gives one scene per device at a time."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SceneError("sweep", "workers", workers, "an integer >= 1")
    return [devices[i % len(devices)] for i in range(workers)]


def repeat_overrides(scene: Scene, repeat: int) -> dict[str, int]:
    """The overrides of repeat ``repeat`` of a (validated) point scene: ``fills.N.seed`` +
    ``repeat`` for every particle fill (empty for repeat 0 or a scene without fills)."""
    if repeat == 0:
        return {}
    return {f"fills.{i}.seed": int(f.seed) + repeat for i, f in enumerate(scene.fills)}


# --------------------------------------------------------------------------------------------
# running one point (in a worker process or a Ray task)
# --------------------------------------------------------------------------------------------


def simulate_point(
    scene: Scene, device: str, duration: float, deterministic: bool = False
) -> dict[str, Any]:
    """Run ``scene`` on ``device`` for ``duration`` [s]; the summary values of the table.
    ``deterministic``: Simulation(deterministic=True), bitwise repeatable on one GPU."""
    import warp as wp

    from .simulation import Simulation

    sim = Simulation(scene, device=device, deterministic=deterministic)
    summary = sim.run(duration=duration).summary()
    out: dict[str, Any] = {k: summary.get(k, math.nan) for k in PHYSICS_COLUMNS}
    out.update(
        device=sim.device,
        device_name=str(wp.get_device(sim.device).name),
        steps=int(sim.step_count),
        wall_time=float(summary.get("wall_time", math.nan)),
        dt=float(sim.dt),
        particles=int(sim.model.particle_count),
    )
    return out


def _versions() -> dict[str, str]:
    import importlib.metadata

    import numpy

    from . import __version__

    try:
        warp_version = importlib.metadata.version("warp-lang")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - warp is a dependency
        warp_version = ""
    return {
        "warpscrew_version": __version__,
        "warp_version": warp_version,
        "numpy_version": numpy.__version__,
        "python_version": platform.python_version(),
    }


def _execute(task: dict[str, Any], device: str) -> dict[str, Any]:
    """Run one task on ``device``; never raises (a failure becomes a ``failed`` row)."""
    runner: Runner = task.get("runner") or simulate_point
    row: dict[str, Any] = {
        "device": device,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "cuda_visible_devices": os.environ.get("CUDA_VISIBLE_DEVICES", ""),
    }
    row.update(_versions())
    t0 = time.time()
    row["started_at"] = t0
    try:
        row.update(runner(task["scene"], device, task["duration"]))
        row["status"], row["error"] = "ok", ""
    except Exception as err:  # noqa: BLE001  (one point's failure must not stop the sweep)
        row["status"], row["error"] = "failed", _error_text(err)
    row["finished_at"] = time.time()
    row["task_time"] = row["finished_at"] - t0
    return row


def _error_text(err: BaseException) -> str:
    if isinstance(err, WarpscrewError):
        return str(err)
    return f"{type(err).__name__}: {err}"


_WORKER_DEVICE: str | None = None


def _init_worker(device_queue: Any) -> None:
    """Pin this worker process to one device for its lifetime (ProcessPoolExecutor
    initializer; the queue holds one device per worker slot)."""
    global _WORKER_DEVICE
    _WORKER_DEVICE = device_queue.get(timeout=60)


def _execute_local(task: dict[str, Any]) -> dict[str, Any]:
    return _execute(task, _WORKER_DEVICE or "cpu")


def _execute_ray(task: dict[str, Any]) -> dict[str, Any]:
    # With num_gpus=1 Ray sets CUDA_VISIBLE_DEVICES to the GPU it assigned: it is cuda:0 here.
    return _execute(task, "cuda:0" if task["device_kind"] == "cuda" else "cpu")


# --------------------------------------------------------------------------------------------
# the results store
# --------------------------------------------------------------------------------------------


def _row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    ident = row.get("scene_hash") or ("overrides:" + str(row.get("overrides")))
    return (
        ident,
        float(row.get("duration", math.nan)),
        int(row.get("repeat", 0)),
        str(row.get("device_kind", "")),
    )


def _atomic_write(path: str, write: Callable[[str], None]) -> None:
    tmp = f"{path}.tmp.{os.getpid()}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _columns(
    rows: Sequence[dict[str, Any]],
    first: Sequence[str] = COLUMNS,
    after: str = "overrides",
    extra: Sequence[str] = (),
) -> list[str]:
    """``first`` with ``extra`` inserted after ``after``, then any other key of ``rows``."""
    cols = list(first)
    at = cols.index(after) + 1 if after in cols else len(cols)
    cols[at:at] = [c for c in extra if c not in cols]
    for row in rows:
        cols += [k for k in row if k not in cols]
    return cols


def _write_csv(path: str, rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(cols), extrasaction="ignore")
            w.writeheader()
            for row in rows:
                w.writerow({c: ("" if row.get(c) is None else row.get(c)) for c in cols})

    _atomic_write(path, write)


def _arrow_column(values: list[Any]) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.bool_())
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.int64())
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.array([math.nan if v is None else float(v) for v in values], type=pa.float64())
    return pa.array(
        [None if v is None else (v if isinstance(v, str) else json.dumps(v)) for v in values],
        type=pa.string(),
    )


def _write_parquet(path: str, rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    arrays = [_arrow_column([row.get(c) for row in rows]) for c in cols]
    units = {c: column_unit(c) for c in cols}
    fields = [
        pa.field(c, a.type, metadata={"unit": units[c]} if units[c] else None)
        for c, a in zip(cols, arrays)
    ]
    # the units also as one JSON map in the schema (readers that drop field metadata keep it)
    schema = pa.schema(fields, metadata={"warpscrew.units": json.dumps(units)})
    table = pa.Table.from_arrays(arrays, schema=schema)
    _atomic_write(path, lambda tmp: pq.write_table(table, tmp))
    return True


#: the columns in seconds that are not summary keys (Unix times for started_at/finished_at)
_SECONDS_COLUMNS = ("duration", "wall_time", "task_time", "started_at", "finished_at")


def column_unit(column: str) -> str:
    """The unit of a results or summary column: a summary key's
    (:data:`warpscrew.probes.SUMMARY_UNITS`, also for its ``_mean`` and ``_std`` over
    repeats), a swept key's (:func:`parameter_unit`), ``s`` for the times; "" for names,
    counts and ratios."""
    from .probes import SUMMARY_UNITS

    for suffix in ("_mean", "_std"):
        if column.endswith(suffix) and column[: -len(suffix)] in (
            *SUMMARY_UNITS,
            *_SECONDS_COLUMNS,
        ):
            column = column[: -len(suffix)]
    if column in _SECONDS_COLUMNS:
        return "s"
    if column in SUMMARY_UNITS:
        return SUMMARY_UNITS[column]
    if "." in column:
        unit = parameter_unit(column)
        return "" if unit == "-" else unit
    return ""


class ResultStore:
    """The rows of one sweep folder, keyed by :func:`_row_key`; every :meth:`put` rewrites
    ``results.json``, ``results.csv`` and (with pyarrow) ``results.parquet`` atomically.
    Rows of earlier sweeps in the same folder are kept."""

    def __init__(self, out_dir: str, *, param_columns: Sequence[str] = ()) -> None:
        self.out_dir = out_dir
        self.param_columns = list(param_columns)
        os.makedirs(out_dir, exist_ok=True)
        self.rows: dict[tuple[Any, ...], dict[str, Any]] = {}
        path = os.path.join(out_dir, RESULTS_JSON)
        if os.path.exists(path):
            # loaded also without resuming: rows of other points are never dropped
            try:
                with open(path, encoding="utf-8") as fh:
                    old = json.load(fh)
            except (OSError, ValueError) as err:
                raise SceneError(
                    "sweep",
                    "out_dir",
                    out_dir,
                    message=f"sweep: {path} is unreadable ({err}); move it away or choose "
                    "another --out",
                ) from None
            for row in old:
                self.rows[_row_key(row)] = row

    def done(self, key: tuple[Any, ...]) -> dict[str, Any] | None:
        row = self.rows.get(key)
        return row if row is not None and row.get("status") == "ok" else None

    def put(self, row: dict[str, Any]) -> None:
        self.rows[_row_key(row)] = row
        self.write()

    def write(self) -> None:
        rows = list(self.rows.values())
        cols = _columns(rows, extra=self.param_columns)
        base = self.out_dir
        _atomic_write(os.path.join(base, RESULTS_JSON), lambda tmp: _dump_json(tmp, rows))
        _write_csv(os.path.join(base, RESULTS_CSV), rows, cols)
        _write_parquet(os.path.join(base, RESULTS_PARQUET), rows, cols)


def _dump_json(path: str, rows: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(rows, fh, indent=1, allow_nan=True)  # floats round-trip exactly (repr)


# --------------------------------------------------------------------------------------------
# summary over repeats and figures
# --------------------------------------------------------------------------------------------


def summarize(rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One row per grid point: the swept values, ``runs`` / ``ok`` counts and, for each of
    :data:`SUMMARY_VALUES`, the mean and the sample standard deviation (ddof = 1; NaN for
    one run) over the point's ``ok`` repeats."""
    points: dict[int, list[dict[str, Any]]] = {}
    for row in rows:
        points.setdefault(int(row["point"]), []).append(row)
    out = []
    for point in sorted(points):
        group = points[point]
        ok = [r for r in group if r.get("status") == "ok"]
        rec: dict[str, Any] = {
            "point": point,
            **{k: group[0].get(k) for k in keys},
            "runs": len(group),
            "ok": len(ok),
            "error": next((r["error"] for r in group if r.get("error")), ""),
        }
        for name in SUMMARY_VALUES:
            vals = [float(r[name]) for r in ok if _is_number(r.get(name))]
            mean = math.fsum(vals) / len(vals) if vals else math.nan
            std = (
                math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (len(vals) - 1))
                if len(vals) > 1
                else math.nan
            )
            rec[f"{name}_mean"], rec[f"{name}_std"] = mean, std
        out.append(rec)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


_UNITS = {
    "rpm": "rpm",
    "youngs_modulus": "Pa",
    "density": "kg/m^3",
    "duration": "s",
    "dt": "s",
    "ramp_time": "s",
    "cohesion_energy": "J/m^2",
    "normal_stiffness_per_area": "N/m^3",
    "shear_stiffness_per_area": "N/m^3",
    "normal_strength": "Pa",
    "shear_strength": "Pa",
    "formation_time": "s",
    "start_time": "s",
    "every_time": "s",
    "angular_velocity": "rad/s",
    "max_impact_speed": "m/s",
    "speed_max": "m/s",
    "gravity": "m/s^2",
    "radius": "m",
    "length": "m",
    "pitch": "m",
    "fibre_gap": "m",
    "rigid_clearance": "m",
    "blade_thickness": "m",
    "radius_spread": "m",
    "feed_radius_spread": "m",
    "feed_rate": "kg/s",
    "feed_interval": "s",
    "origin": "m",
    "point": "m",
    "root": "m",
    "box_lo": "m",
    "box_hi": "m",
}


def parameter_unit(key: str) -> str:
    """The unit of a dotted key for an axis label: ``screw.rpm`` -> ``rpm``,
    ``screw.spiral_angle_deg`` -> ``deg``, lengths ``m``, ratios and counts ``-``."""
    name = key.rsplit(".", 1)[-1]
    if name.endswith("_deg"):
        return "deg"
    if name in _UNITS:
        return _UNITS[name]
    if name.endswith(("_diameter", "_length", "_radius")):
        return "m"
    return "-"


def _as_float(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def write_figures(
    summary: Sequence[dict[str, Any]], keys: Sequence[str], out_dir: str
) -> list[str]:
    """One PNG per swept parameter: mean drive torque [N m] and mass flow [kg/s] against it,
    one line per combination of the other swept values, error bars = the spread over
    repeats. Returns the paths ([] when matplotlib is not installed)."""
    try:
        from matplotlib.figure import Figure  # the OO API: no pyplot, no backend switch
    except ImportError:
        return []
    fig_dir = os.path.join(out_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    paths = []
    ok_rows = [r for r in summary if r["ok"]]
    for key in keys:
        others = [k for k in keys if k != key]
        series: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
        for r in ok_rows:
            series.setdefault(tuple(r[k] for k in others), []).append(r)
        numeric = all(_as_float(r[key]) is not None for r in ok_rows)
        cats = list(dict.fromkeys(str(r[key]) for r in ok_rows))
        fig = Figure(figsize=(6.0, 6.0), layout="constrained")
        ax_t, ax_q = fig.subplots(2, 1, sharex=True)
        for combo, rs in series.items():
            rs = sorted(rs, key=lambda r: _as_float(r[key]) if numeric else cats.index(str(r[key])))
            x = [_as_float(r[key]) if numeric else cats.index(str(r[key])) for r in rs]
            label = ", ".join(f"{k}={v}" for k, v in zip(others, combo)) or None
            for ax, name in ((ax_t, "mean_torque"), (ax_q, "mass_flow")):
                y = [r[f"{name}_mean"] for r in rs]
                e = [0.0 if math.isnan(r[f"{name}_std"]) else r[f"{name}_std"] for r in rs]
                ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=label)
        if not numeric:
            ax_q.set_xticks(range(len(cats)), cats)
        ax_t.set_ylabel("mean drive torque [N m]")
        ax_q.set_ylabel("mass flow [kg/s]")
        ax_q.set_xlabel(f"{key} [{parameter_unit(key)}]")
        ax_t.set_title(f"sweep over {key}")
        if others and series:
            ax_t.legend(fontsize="small")
        for ax in (ax_t, ax_q):
            ax.grid(True, alpha=0.3)
        from .paths import safe_stem

        path = os.path.join(fig_dir, safe_stem(key, "key") + ".png")
        _atomic_write(path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=120, format="png"))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------------


def _column_values(values: Sequence[Any]) -> list[Any]:
    """A swept key's values as one column type: floats when all parse as numbers, else
    text."""
    floats = [_as_float(v) for v in values]
    if all(f is not None for f in floats):
        return floats
    return [str(v) for v in values]


def run_sweep(
    scene: Scene | str | os.PathLike[str],
    grid: dict[str, Sequence[Any]],
    *,
    duration: float | None = None,
    out_dir: str | os.PathLike[str] = "sweep",
    repeat: int = 1,
    executor: str = "local",
    address: str | None = None,
    devices: str | Sequence[str] | None = None,
    workers: int | None = None,
    resume: bool = True,
    figures: bool = True,
    runner: Runner | None = None,
    log: Callable[[str], None] | None = None,
    deterministic: bool = False,
) -> Any:
    """Run every point of ``grid`` (``{"screw.rpm": [200, 400], ...}``) ``repeat`` times.

    Args:
        scene: a :class:`Scene`, a packaged scene name or a USD path.
        grid: dotted override keys (see :meth:`Scene.with_overrides`) to lists of values;
            strings are parsed to the field's type.
        duration: simulated time per run [s] (default: each point scene's ``duration``).
        out_dir: the results folder (created; reused for resuming).
        repeat: runs per point; repeat k adds k to every ``fills.N.seed``.
        executor: ``"local"`` (process pool) or ``"ray"`` (needs ``warpscrew[ray]``).
        address: Ray address (``"auto"``, ``"ray://host:10001"``); ``None`` starts a local
            Ray unless one is initialised already.
        devices: ``"cpu"`` (default) or ``"cuda:0,cuda:1,..."`` / a list. Local: one worker
            per device, pinned to it. Ray: only the kind matters (GPU tasks ask for one GPU).
        workers: local worker processes (default: one per device; for cpu, one per core up
            to the number of runs); workers are pinned to ``devices`` round robin. Ray: the
            CPU count of a local Ray started here.
        resume: skip runs whose ``ok`` results are in ``out_dir`` (same key); ``False``
            reruns them (their rows are replaced, rows of other runs kept).
        figures: write ``figures/<key>.png`` (needs matplotlib).
        runner: ``runner(scene, device, duration) -> dict`` instead of :func:`simulate_point`
            (a module-level function, picklable; for tests and custom measurements).
        log: called with one line per event (the CLI passes ``print``).
        deterministic: every run with ``Simulation(deterministic=True)``, so a repeated
            point on one GPU gives bitwise the same row (the runner is called with
            ``deterministic=True``; a custom runner must accept it).

    Returns:
        A ``pandas.DataFrame`` of this sweep's runs (:data:`COLUMNS`, the swept keys and
        ``resumed``), with ``.attrs["summary"]`` the per-point table of :func:`summarize`;
        without pandas, a ``list`` of row dicts (``rows[0]["summary"]`` is not set: call
        :func:`summarize`).

    Raises:
        SceneError: a bad argument (grid, devices, workers, executor) or a base scene that is
            invalid. Invalid points do not raise.
    """
    say = log or (lambda _msg: None)
    if executor not in ("local", "ray"):
        raise SceneError("sweep", "executor", executor, "'local' or 'ray'")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SceneError("sweep", "repeat", repeat, "an integer >= 1")
    if duration is not None:
        if not _is_number(duration) or duration <= 0:
            raise SceneError("sweep", "duration", duration, "a finite number > 0 [s]")
        if "duration" in grid:
            raise SceneError(
                "sweep",
                "duration",
                duration,
                message="sweep: give the duration either in the grid or as "
                "duration=/--duration, not both",
            )
    device_list = parse_devices(devices)
    kind = device_kind(device_list[0])
    if deterministic:  # (a partial of a module-level function pickles for the workers)
        import functools

        runner = functools.partial(runner or simulate_point, deterministic=True)
    if not isinstance(scene, Scene):
        from .usd_io import load_scene

        scene = load_scene(scene)
    scene.validate()
    points = expand_grid(grid)
    keys = list(grid)
    out_dir = os.fspath(out_dir)
    columns = {k: _column_values([p[k] for p in points]) for k in keys}

    # 1. validate every point before anything runs
    tasks: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    for i, point in enumerate(points):
        params = {k: columns[k][i] for k in keys}
        try:
            point_scene = scene.with_overrides(point)
            # each point's memory budget before anything runs (warpscrew/budget.py)
            from .budget import check_memory, check_time_step

            check_memory(point_scene, kind, duration=duration)
            if point_scene.time_step.dt is not None:
                check_time_step(point_scene.time_step.dt)
            point_error = None
        except Exception as err:  # noqa: BLE001  (record any bad value, run the others)
            point_scene, point_error = None, _error_text(err)
        for k in range(repeat):
            overrides = dict(point)
            row: dict[str, Any] = {
                "point": i,
                "repeat": k,
                **params,
                "scene": scene.name,
                "device_kind": kind,
            }
            run_scene = point_scene
            if point_error is None:
                extra = repeat_overrides(point_scene, k)
                overrides.update(extra)
                try:
                    run_scene = point_scene.with_overrides(extra) if extra else point_scene
                except Exception as err:  # noqa: BLE001
                    run_scene, point_error = None, _error_text(err)
            row["overrides"] = json.dumps(overrides, sort_keys=True, default=str)
            if run_scene is None:
                row.update(
                    status="invalid",
                    error=point_error,
                    scene_hash="",
                    duration=float(duration if duration is not None else scene.duration),
                )
                rows.append(row)
                continue
            run_duration = float(duration if duration is not None else run_scene.duration)
            row.update(scene_hash=run_scene.content_hash(), duration=run_duration)
            rows.append(row)
            tasks.append(
                {
                    "row": row,
                    "scene": run_scene,
                    "duration": run_duration,
                    "device_kind": kind,
                    "runner": runner,
                }
            )

    store = ResultStore(out_dir, param_columns=keys)
    for row in rows:
        row["resumed"] = False
        if row.get("status") == "invalid":
            label = _label(row, keys)
            say(f"point {row['point']} repeat {row['repeat']} ({label}): invalid: {row['error']}")
            store.put(_stored(row))
    todo = []
    for task in tasks:
        old = store.done(_row_key(task["row"])) if resume else None
        if old is not None:
            # the stored result, under this sweep's point index and swept-value columns
            task["row"].update({k: v for k, v in old.items() if k != "point" and k not in keys})
            task["row"]["resumed"] = True
        else:
            todo.append(task)
    say(
        f"sweep of {scene.name}: {len(points)} points x {repeat} repeats = {len(rows)} runs; "
        f"{len(rows) - len(tasks)} invalid, {len(tasks) - len(todo)} done before, "
        f"{len(todo)} to run ({executor}, {','.join(device_list)})"
    )

    # 2. run
    counter = {"done": 0}

    def finished(task: dict[str, Any], result: dict[str, Any]) -> None:
        row = task["row"]
        row.update(result)
        store.put(_stored(row))
        counter["done"] += 1
        msg = (
            f"[{counter['done']}/{len(todo)}] point {row['point']} repeat {row['repeat']} "
            f"({_label(row, keys)}) on {row.get('device', '?')}: {row['status']}"
        )
        if row["status"] == "ok":
            msg += (
                f", torque {_fmt(row.get('mean_torque'))} N m, mass flow "
                f"{_fmt(row.get('mass_flow'))} kg/s, {row.get('task_time', 0.0):.3g} s"
            )
        else:
            msg += f": {row['error']}"
        say(msg)

    if todo:
        if executor == "local":
            _run_local(todo, device_list, workers, finished)
        else:
            _run_ray(todo, kind, address, workers, finished)
    if not os.path.exists(os.path.join(out_dir, RESULTS_JSON)):
        store.write()

    # 3. summary and figures
    summary = summarize(rows, keys)
    scols = _columns(summary, first=("point", *keys, "runs", "ok", "error"), after="error")
    _write_csv(os.path.join(out_dir, SUMMARY_CSV), summary, scols)
    _write_parquet(os.path.join(out_dir, SUMMARY_PARQUET), summary, scols)
    if figures:
        for path in write_figures(summary, keys, out_dir):
            say(f"figure {path}")
    return _table(rows, summary, keys)


def _stored(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k != "resumed"}


def _label(row: dict[str, Any], keys: Sequence[str]) -> str:
    return ", ".join(f"{k}={row.get(k)}" for k in keys)


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, (int, float)) else str(v)


def _table(rows: list[dict[str, Any]], summary: list[dict[str, Any]], keys: Sequence[str]) -> Any:
    cols = _columns(rows, extra=keys)
    try:
        import pandas as pd
    except ImportError:
        # same columns in every row as the DataFrame would have (None where not set)
        return [{c: r.get(c) for c in cols} for r in rows]
    df = pd.DataFrame([{c: r.get(c) for c in cols} for r in rows], columns=cols)
    df.attrs["summary"] = pd.DataFrame(summary)
    return df


def _run_local(
    todo: list[dict[str, Any]],
    devices: list[str],
    workers: int | None,
    finished: Callable[[dict[str, Any], dict[str, Any]], None],
) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    if workers is None:
        workers = len(devices)
        if device_kind(devices[0]) == "cpu" and len(devices) == 1:
            workers = max(1, min(os.cpu_count() or 1, len(todo)))
    slots = assign_devices(devices, workers)
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    for d in slots:
        queue.put(d)
    payloads = [{k: v for k, v in t.items() if k != "row"} for t in todo]
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(queue,)
    )
    try:
        futures = {pool.submit(_execute_local, p): t for p, t in zip(payloads, todo)}
        for fut in as_completed(futures):
            try:
                result = fut.result()
            except BrokenProcessPool as err:
                result = {
                    "status": "failed",
                    "error": "a worker process died (crash or out "
                    f"of memory); re-run the sweep to retry: {err}",
                }
            except Exception as err:  # noqa: BLE001  (e.g. a scene that does not pickle)
                result = {"status": "failed", "error": _error_text(err)}
            finished(futures[fut], result)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(
    todo: list[dict[str, Any]],
    kind: str,
    address: str | None,
    workers: int | None,
    finished: Callable[[dict[str, Any], dict[str, Any]], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise SceneError(
            "sweep",
            "executor",
            "ray",
            message="sweep: the Ray executor needs "
            "the optional extra: pip install 'warpscrew[ray]'",
        ) from None
    started_here = False
    pending: dict[Any, dict[str, Any]] = {}
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            kwargs["num_cpus"] = int(workers)
        ray.init(address=address, **kwargs)
        started_here = True
    try:
        resources = {"num_gpus": 1} if kind == "cuda" else {"num_cpus": 1}
        remote = ray.remote(**resources)(_execute_ray)
        for t in todo:
            payload = {k: v for k, v in t.items() if k != "row"}
            pending[remote.remote(payload)] = t
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                task = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as err:  # noqa: BLE001  (a crashed task or a lost node)
                    result = {"status": "failed", "error": _error_text(err)}
                finished(task, result)
    except KeyboardInterrupt:
        for ref in list(pending):
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


def add_sweep_parser(sub: Any) -> None:
    """Register ``warpscrew sweep`` on the CLI's subparsers."""
    p = sub.add_parser(
        "sweep",
        help="run a grid of scene overrides (Parquet/CSV table + figures)",
        description="Run every combination of the --grid values as one scene each; write "
        "results.csv/.parquet, summary.csv and one figure per swept key to --out. "
        "Re-running resumes (done runs are skipped). Exit status 1 when a point "
        "is invalid or failed.",
    )
    p.add_argument("scene", help="packaged name or .usda/.usd/.usdc path")
    p.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="swept override, e.g. --grid screw.rpm=200,400,600 (repeatable; "
        "separate vector values with ';')",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="fixed override of the base scene, e.g. --set fills.0.count=500",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated seconds per run (default: the scene's)",
    )
    p.add_argument("--out", default="sweep", help="results folder (default ./sweep)")
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="runs per point; repeat k adds k to every fills.N.seed",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: a process pool on this host (default); ray: a Ray cluster "
        "(--address; pip install 'warpscrew[ray]')",
    )
    p.add_argument("--address", default=None, help="Ray address: auto | ray://host:10001")
    p.add_argument(
        "--devices",
        default="cpu",
        help="cpu | cuda:0,cuda:1,... (local: one worker pinned per device)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: one per device; cpu: one per core)",
    )
    p.add_argument("--no-resume", action="store_true", help="rerun runs already in --out")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--deterministic",
        action="store_true",
        help="bitwise repeatable GPU runs (Simulation(deterministic=True))",
    )
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: Any) -> int:
    from .cli import parse_overrides
    from .paths import check_output_dir
    from .usd_io import load_scene

    check_output_dir("--out", args.out, may_create=True)  # before any work
    grid = parse_grid(args.grid)
    scene = load_scene(args.scene)
    fixed = parse_overrides(args.set)
    if fixed:
        scene = scene.with_overrides(fixed)
    table = run_sweep(
        scene,
        grid,
        duration=args.duration,
        out_dir=args.out,
        repeat=args.repeat,
        executor=args.executor,
        address=args.address,
        devices=args.devices,
        workers=args.workers,
        resume=not args.no_resume,
        figures=not args.no_figures,
        log=lambda m: print(m, flush=True),
        deterministic=args.deterministic,
    )
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    summary = summarize(rows, list(grid))
    print(_format_summary(summary, list(grid)))
    print(f"results        {os.path.join(args.out, RESULTS_CSV)}")
    bad = sum(1 for r in rows if r["status"] != "ok")
    if bad:
        print(
            f"warpscrew: {bad} of {len(rows)} runs invalid or failed (see the error column)",
            file=sys.stderr,
        )
    return 1 if bad else 0


def _format_summary(summary: Sequence[dict[str, Any]], keys: Sequence[str]) -> str:
    head = [*keys, "ok/runs", "torque [N m]", "+-", "mass flow [kg/s]", "+-", "power [W]"]
    lines = []
    for r in summary:
        lines.append(
            [
                *(str(r[k]) for k in keys),
                f"{r['ok']}/{r['runs']}",
                _fmt(r["mean_torque_mean"]),
                _fmt(r["mean_torque_std"]),
                _fmt(r["mass_flow_mean"]),
                _fmt(r["mass_flow_std"]),
                _fmt(r["mean_power_mean"]),
            ]
        )
    widths = [
        max(len(h), *(len(x[i]) for x in lines)) if lines else len(h) for i, h in enumerate(head)
    ]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
    out += ["  ".join(c.ljust(w) for c, w in zip(x, widths)) for x in lines]
    return "\n".join(out)
