"""Checkpoints: the whole state of a :class:`~warpscrew.simulation.Simulation` in one file.

A checkpoint is a numpy ``.npz`` archive (no pickles: ``np.load(allow_pickle=False)``) holding

* ``header``: a uint8 array of UTF-8 JSON with the format name and version, the warpscrew
  version, the scene as :meth:`Scene.to_dict` (exact: JSON floats round-trip float64), the
  scene's :meth:`Scene.content_hash`, the host counters (``time`` [s], ``step_count``,
  ``rebuild_count``, ``dt`` [s]), the contact-list capacity, the fibre-coupling scalars
  (``current`` buffer index, capacity, the float64 torque sums) and the probe state (frame
  counter, steps since the last frame, previous flow time, the results series as lists of
  float64);
* ``state/<name>``: every array of ``sim.state.arrays()`` (positions, velocities, spins,
  forces, the neighbour list with its tangential springs, wall springs, shaft torque sums, the
  device time, guards), each in its own dtype: with ``settings.precision = "float64"`` the
  positions and the positions at the last build are (N, 3) float64, the rest float32 as
  always (a restored array must have the dtype the rebuilt state has, else CheckpointError);
* ``fibre/<name>``: every Warp array of the :class:`~warpscrew.fibre.FibreSystem` (a superset of
  its ``state_arrays()``: the external loads held over the substeps are state too);
* ``coupling/<name>``: the particle-fibre slot and spring double buffers and the coupling's other
  arrays;
* ``probe/prev_axial``, ``results/speed_bin_edges``, ``results/speed_histogram`` when present;
* ``feed/<name>`` and the header's ``feed`` for an open feed (active count, the particles' model
  arrays, random generators, counters: warpscrew/feed.py).

Resuming builds the Model from the embedded scene (deterministic), then overwrites every state
array with the saved bits, so a CPU run continues bitwise identically. The neighbour list is
restored, not rebuilt: a rebuild would re-order the contacts and change float sums.

Files are written atomically: to ``PATH.tmp``, fsync, ``os.replace``, then the folder fsynced.
"""

from __future__ import annotations

import dataclasses
import json
import os
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import CheckpointError, SceneError
from .state import list_flat, list_rows

if TYPE_CHECKING:
    from .scene import Scene
    from .simulation import Simulation

FORMAT = "warpscrew-checkpoint"
FORMAT_VERSION = 1


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT/SIGTERM after finishing its current step and checkpointing.

    Attributes: ``signum`` (the signal), ``checkpoint`` (the path written), ``time`` [s] and
    ``step_count`` at the checkpoint. ``str()`` is the one-line message for the user.
    A subclass of KeyboardInterrupt so ``except Exception`` does not swallow it.
    """

    def __init__(self, signum: int, checkpoint: str, time: float, step_count: int) -> None:
        import signal

        self.signum = int(signum)
        self.checkpoint = str(checkpoint)
        self.time = float(time)
        self.step_count = int(step_count)
        try:
            name = signal.Signals(self.signum).name
        except ValueError:
            name = f"signal {self.signum}"
        self.message = (
            f"interrupted by {name} at t = {self.time:.6g} s (step {self.step_count}); "
            f"checkpoint written to {self.checkpoint}; resume with: "
            f"warpscrew run --resume {self.checkpoint}"
        )
        super().__init__(self.message)

    @property
    def exit_status(self) -> int:
        """128 + signal number (130 for SIGINT, 143 for SIGTERM), the shell convention."""
        return 128 + self.signum


# --------------------------------------------------------------------------------------------
# atomic writes
# --------------------------------------------------------------------------------------------


def atomic_write(
    path: str | os.PathLike[str], write: typing.Callable[[typing.BinaryIO], None]
) -> None:
    """Call ``write(f)`` on ``PATH.tmp`` opened for binary writing, fsync, then rename over
    ``path`` and fsync the folder: a reader sees the old file or the new one, never half of
    one, whatever point the process is killed at (tests/unit/test_faults.py kills it in the
    middle of the data and between the fsync and the rename). A failed write (a full disk, the
    file-size limit, a read-only folder) removes ``PATH.tmp`` and leaves ``path`` as it was."""
    path = os.fspath(path)
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_folder(path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _fsync_folder(path: str) -> None:
    """Make a rename in ``path``'s folder durable (POSIX; where a folder cannot be opened or
    synced, as on Windows, the rename stands as the OS keeps it)."""
    try:
        fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_results_table(results: Any, path: str | os.PathLike[str]) -> None:
    """Write the probe series of a :class:`~warpscrew.probes.Results` atomically: ``.csv``
    (one column per series, full float64 precision via repr) or ``.json`` (summary + series)."""
    p = os.fspath(path)
    table = results.to_table()
    if p.endswith(".json"):
        blob = json.dumps(
            {"summary": results.summary(), "series": {k: v.tolist() for k, v in table.items()}},
            default=float,
            indent=1,
        ).encode()
        atomic_write(p, lambda f: f.write(blob))
        return
    keys = list(table)
    rows = [",".join(keys)]
    n = max((len(v) for v in table.values()), default=0)
    for i in range(n):
        rows.append(",".join(repr(float(table[k][i])) if i < len(table[k]) else "" for k in keys))
    blob = ("\n".join(rows) + "\n").encode()
    atomic_write(p, lambda f: f.write(blob))


# --------------------------------------------------------------------------------------------
# scene <-> dict
# --------------------------------------------------------------------------------------------


def scene_from_dict(data: dict[str, Any]) -> Scene:
    """Rebuild a :class:`Scene` from :meth:`Scene.to_dict` output (inverse up to tuple/list).

    JSON scalars are kept as they are (an int stays an int) so the content hash is unchanged.
    """
    from . import scene as scene_mod

    def build(tp: Any, value: Any) -> Any:
        origin = typing.get_origin(tp)
        args = typing.get_args(tp)
        if origin in (typing.Union, types.UnionType):
            if value is None:
                return None
            inner = [a for a in args if a is not type(None)]
            return build(inner[0], value)
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise TypeError(f"{tp.__name__}: expected a mapping, got {type(value).__name__}")
            hints = typing.get_type_hints(tp, vars(scene_mod))
            kwargs = {
                f.name: build(hints[f.name], value[f.name])
                for f in dataclasses.fields(tp)
                if f.name in value
            }
            if tp is scene_mod.Spheres:
                for k in ("position", "velocity", "angular_velocity"):
                    kwargs[k] = np.asarray(value[k], dtype=np.float64).reshape(-1, 3)
                kwargs["radius"] = np.asarray(value["radius"], dtype=np.float64).reshape(-1)
            if tp is scene_mod.MeshWall:  # triangle indices stay integers
                kwargs["vertices"] = np.asarray(value["vertices"], np.float64).reshape(-1, 3)
                kwargs["triangles"] = np.asarray(value["triangles"], np.int64).reshape(-1, 3)
            return tp(**kwargs)
        if origin is tuple:
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(build(args[0], v) for v in value)
            return tuple(build(a, v) for a, v in zip(args, value))
        if tp is np.ndarray:
            return np.asarray(value, dtype=np.float64)
        return value

    try:
        return build(scene_mod.Scene, data)
    except (TypeError, KeyError, ValueError) as err:
        raise CheckpointError(f"checkpoint: the embedded scene cannot be rebuilt ({err})") from None


# --------------------------------------------------------------------------------------------
# save / load
# --------------------------------------------------------------------------------------------


#: arrays rewritten before every use, which a checkpoint neither saves nor needs: the fibre
#: carrier's (angle, rate) for the next outer step, written before each advance or replay
#: (FibreSystem.set_carrier_motion). Older per-fibre files lack it and per-node files hold it:
#: both resume. The fibres' bounding spheres of the all-segments list build
#: (FibreCoupling.fibre_center, fibre_bound) and the split build's lane counts (_lane_count:
#: allocated where the split build is on, the CUDA default, so a CPU file resumed on CUDA lacks
#: them) are rewritten by every build before it reads them.
_TRANSIENT_ARRAYS = frozenset({"_carrier_motion", "fibre_center", "fibre_bound", "_lane_count"})


def _arrays(obj: Any) -> dict[str, Any]:
    import warp as wp

    return {
        k: v for k, v in vars(obj).items() if isinstance(v, wp.array) and k not in _TRANSIENT_ARRAYS
    }


def _version() -> str:
    from . import __version__

    return __version__


def save(sim: Simulation, path: str | os.PathLike[str]) -> None:
    """Write ``sim``'s full state to ``path`` atomically (see the module docstring)."""
    sim.synchronize()
    arrays: dict[str, np.ndarray] = {}
    for name, a in sim.state.arrays().items():
        arrays[f"state/{name}"] = a.numpy()
    for name in _LIST_ARRAYS:  # files hold the list particle-major, whatever the run's layout
        arrays[f"state/{name}"] = _list_layout(sim, arrays[f"state/{name}"], to_run=False)
    header: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "warpscrew_version": _version(),
        "scene_hash": sim.scene.content_hash(),
        "scene": sim.scene.to_dict(),
        "device": sim.device,
        "time": sim.time,
        "step_count": sim.step_count,
        # the run's end time [s] (a resume without a duration continues to it) and the
        # recording it wrote (a resumed recording continues its recording id)
        "run_target": getattr(sim, "run_target", None),
        "recording": getattr(sim, "recording", None),
        "rebuild_count": sim.rebuild_count,
        "dt": sim.dt,
        "capacity": sim.state.capacity,
        "particle_count": sim.model.particle_count,
        # the host-check schedule (Simulation._deferred_check): a resume with the same
        # check_interval continues it, so CPU resumes stay bitwise for K > 1 too
        "host_checks": {
            "check_interval": sim.check_interval,
            # False: the device's default (16 with lagged checks where steps replay graphs)
            "check_interval_given": sim._check_interval_given,
            "steps_to_check": sim._steps_to_check,
            "last_check_step": sim._last_check_step,
            "host_check_due": sim._host_check_due,
            "stale_list_steps": sim.stale_list_steps,
            "list_overflow_steps": sim.list_overflow_steps,
            # the lagged checks' plan (Simulation._plan_step): with it a resume decides its
            # rebuilds as the uninterrupted run does (the ring of records is in the arrays)
            "lagged": sim.lagged_checks,
            "build_step": sim._build_step,  # None: unknown (a rebuild comes first)
            "step_estimate": sim._step_estimate,
            "lag_speed_factor": sim._lag_speed_factor,
            "host_flag_step": list(sim._host_flag_step),
            # the statistics copied at the last build, not yet read (lagged_list_reads)
            "stats_at_build_pending": sim._stats_at_build_pending,
        },
    }
    if sim.lagged_checks:
        sim.synchronize()  # the ring's records of the last two steps are complete
        arrays["checks/stats_at_build"] = sim._stats_at_build.numpy().copy()
        for k, ring in enumerate(sim._host_flag_ring):
            arrays[f"checks/host_flag_ring_{k}"] = ring.numpy().copy()
    # the device's sticky flag and displacement statistics since the last check or build
    arrays["checks/rebuild_flag"] = sim.state.rebuild_flag.numpy()
    arrays["checks/neighbour_stats"] = sim._neighbour_stats.numpy()
    if sim.fibres is not None:
        cp, fs = sim.fibres, sim.fibres.system
        for name, a in _arrays(fs).items():
            arrays[f"fibre/{name}"] = a.numpy()
        for name, a in _arrays(cp).items():
            arrays[f"coupling/{name}"] = a.numpy()
        for k in range(2):
            arrays[f"coupling/slot_segment_{k}"] = cp.slot_segment[k].numpy()
            arrays[f"coupling/spring_{k}"] = cp.spring[k].numpy()
        for name, a in _arrays(cp.candidates).items():  # the particle-fibre Verlet list
            arrays[f"fibre_list/{name}"] = a.numpy()
        header["fibres"] = {
            "current": int(cp.current),
            "capacity": int(cp.capacity),
            "candidate_capacity": int(cp.candidates.capacity),
            "torque_sum": float(cp._torque_sum),
            "torque_steps": int(cp._torque_steps),
            "substeps_done": int(fs._substeps_done),
            "wall_radius": float(fs.wall_radius),
        }
    # the spatial sort (Simulation._sort_particles): the state arrays are in the sorted
    # order; the model is rebuilt from the scene in the original one and put in this order
    header["particle_sort"] = {
        "last_sort_step": -1 if sim._last_sort_step is None else int(sim._last_sort_step),
        "sort_count": int(sim.sort_count),
    }
    if sim._particle_id_host is not None:
        arrays["sort/particle_id"] = np.asarray(sim._particle_id_host)
    pr, res = sim.probes, sim.results
    header["probes"] = {
        "frame": int(pr.frame),
        "steps_since": int(pr._steps_since),
        "prev_time": float(pr._prev_time),
        "every_steps": int(pr.every_steps),
    }
    header["results"] = {"series": res.series, "wall_time": float(res.wall_time), "meta": res.meta}
    if pr._prev_axial is not None:
        arrays["probe/prev_axial"] = np.asarray(pr._prev_axial)
    if res.speed_bin_edges is not None:
        arrays["results/speed_bin_edges"] = np.asarray(res.speed_bin_edges)
    if res.speed_histogram is not None:
        arrays["results/speed_histogram"] = np.asarray(res.speed_histogram)
    if getattr(sim, "feed", None) is not None:  # open feed: active count, counters, rngs
        sim.feed.save_state(header, arrays)
    if getattr(sim, "bonds", None) is not None:  # the bond list and its state (bonds.py)
        for name, a in sim.bonds.state_arrays().items():
            arrays[f"bonds/{name}"] = a
    if getattr(sim, "meshes", None) is not None:  # mesh walls' history slots (mesh.py)
        for name, a in sim.meshes.state_arrays().items():
            arrays[f"meshes/{name}"] = a
    blob = json.dumps(header, default=_json_default).encode()
    arrays["header"] = np.frombuffer(blob, dtype=np.uint8)

    def write(f: typing.BinaryIO) -> None:
        np.savez(f, **arrays)

    try:
        atomic_write(path, write)
    except OSError as err:
        raise CheckpointError(
            f"checkpoint {os.fspath(path)}: cannot write ({err.strerror or err})"
        ) from None


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return repr(x)


def _check_claimed_size(p: str) -> None:
    """The arrays' uncompressed sizes, as the zip directory claims them, against the memory
    budget (warpscrew/budget.py), before any is read: a zip bomb is refused, not unpacked."""
    import zipfile

    from .budget import _fmt_bytes, budget_bytes

    try:
        with zipfile.ZipFile(p) as zf:
            claimed = sum(max(i.file_size, 0) for i in zf.infolist())
    except (zipfile.BadZipFile, OSError, ValueError):
        return  # np.load says what is wrong with it
    limit, where = budget_bytes("cpu")
    if limit is not None and claimed > limit:
        raise CheckpointError(
            f"checkpoint {p}: arrays = {_fmt_bytes(claimed)} uncompressed; expected a "
            f"checkpoint within the memory budget of {_fmt_bytes(limit)} ({where})"
        )


def read(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and arrays of a checkpoint; :class:`CheckpointError` if it is not one."""
    p = os.fspath(path)
    if not Path(p).is_file():
        raise CheckpointError(f"checkpoint {p}: no such file")
    _check_claimed_size(p)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as err:  # noqa: BLE001  (zipfile, OSError, ValueError, EOFError ...)
        raise CheckpointError(
            f"checkpoint {p}: not a warpscrew checkpoint ({type(err).__name__}: {err})"
        ) from None
    if "header" not in arrays:
        raise CheckpointError(f"checkpoint {p}: no header; not a warpscrew checkpoint")
    try:
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"checkpoint {p}: corrupt header ({err})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {p}: not a warpscrew checkpoint")
    if header.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {p}: format_version = {header.get('format_version')!r}; expected "
            f"{FORMAT_VERSION} (written by another warpscrew version)"
        )
    if header.get("warpscrew_version") != _version():
        raise CheckpointError(
            f"checkpoint {p}: warpscrew_version = {header.get('warpscrew_version')!r}; expected "
            f"{_version()!r} (resume with the version that wrote it: a different engine would "
            f"not continue the same run)"
        )
    return header, arrays


#: the contact-list arrays whose slot order depends on settings.neighbour_layout
_LIST_ARRAYS = ("neighbour_index", "neighbour_spring")


def _list_layout(sim: Simulation, data: np.ndarray, *, to_run: bool, path: str = "") -> np.ndarray:
    """A contact-list array between the file's particle-major order and the run's layout
    (state.list_rows); unchanged for a particle-major run. Uses the state's capacity (set from
    the header before the arrays on load)."""
    if not sim.slot_major:
        return data
    n, cap = sim.model.particle_count, sim.state.capacity
    if n == 0:
        return data
    if len(data) != n * cap:
        raise CheckpointError(
            f"checkpoint {path}: a contact-list array holds {len(data)} entries; expected "
            f"{n} particles x capacity {cap} (corrupt file?)"
        )
    rows = list_rows(data, n, cap, slot_major=not to_run)
    return list_flat(rows, slot_major=to_run)


def _entry(arrays: Any, key: str, p: str) -> np.ndarray:
    """arrays[key], or a CheckpointError naming the file and the missing array."""
    try:
        return arrays[key]
    except KeyError:
        raise CheckpointError(
            f"checkpoint {p}: no array {key!r} (written by another build of "
            f"warpscrew {_version()}, or corrupt)"
        ) from None


def _restore_array(target: Any, data: np.ndarray, where: str, p: str) -> None:
    if tuple(target.numpy().shape) != tuple(data.shape):
        raise CheckpointError(
            f"checkpoint {p}: {where} has shape {data.shape}; expected "
            f"{target.numpy().shape} (corrupt or another scene)"
        )
    target.assign(np.ascontiguousarray(data))


def load(
    path: str | os.PathLike[str],
    device: str | None = None,
    scene: Scene | None = None,
    check_interval: int | None = None,
    threads: int | None = None,
    deterministic: bool = False,
) -> Simulation:
    """Rebuild the simulation a checkpoint was written from (see :meth:`Simulation.resume`).
    ``check_interval`` None: the saved one when resumed on the saved device (the device's
    default again where the saved run used its default), else that device's default;
    ``threads``: CPU threads (None: the default)."""
    import warp as wp

    from .simulation import Simulation

    p = os.fspath(path)
    header, arrays = read(p)
    saved_hash = header.get("scene_hash")
    embedded = scene_from_dict(header["scene"])
    if embedded.content_hash() != saved_hash:
        raise CheckpointError(
            f"checkpoint {p}: the embedded scene does not match its hash (corrupt file, or "
            f"written by another build of warpscrew {_version()} whose scene has other fields)"
        )
    if scene is not None and scene.content_hash() != saved_hash:
        raise CheckpointError(
            f"checkpoint {p}: scene_hash = {saved_hash[:12]}...; expected the hash of the given "
            f"scene {scene.name!r} ({scene.content_hash()[:12]}...): the checkpoint is of "
            f"another scene (or the scene file was edited since)"
        )
    checks = header.get("host_checks")  # absent in checkpoints of earlier versions
    target = device or header.get("device", "cpu")
    same_device = target == header.get("device", "cpu")
    given = bool(checks.get("check_interval_given", True)) if checks else True
    if check_interval is None and checks and same_device and given:
        check_interval = int(checks["check_interval"])
    try:
        # a given scene has the same content (hash) and may differ only in the execution
        # settings (scene.EXECUTION_SETTINGS: kernel layouts, graphs), which then apply
        sim = Simulation(
            scene or embedded,
            device=target,
            threads=threads,
            check_interval=check_interval,
            deterministic=deterministic,
        )
    except SceneError as err:
        raise CheckpointError(f"checkpoint {p}: cannot rebuild the simulation: {err}") from None
    if sim.feed is not None:  # open feed: resize to the saved active count first (feed.py)
        sim.feed.load_state(header, arrays, p)
    if sim.dt != header["dt"] or sim.model.particle_count != header["particle_count"]:
        raise CheckpointError(
            f"checkpoint {p}: dt = {header['dt']!r} s; the rebuilt scene "
            f"gives {sim.dt!r} s (another engine version?)"
        )
    st = sim.state
    st.capacity = int(header["capacity"])
    current = st.arrays()
    for key, data in arrays.items():
        if not key.startswith("state/"):
            continue
        name = key[len("state/") :]
        old = current.get(name)
        if old is None:
            raise CheckpointError(f"checkpoint {p}: unknown state array {name!r}")
        if name == "overflow":
            # zeroed before every list build, and older files hold two of its three entries
            continue
        host = old.numpy()
        if name in _LIST_ARRAYS:
            data = _list_layout(sim, data, to_run=True, path=p)
        if data.dtype != host.dtype:  # assign() would convert silently (float64 <-> float32)
            raise CheckpointError(
                f"checkpoint {p}: state/{name} is {data.dtype}; the scene's "
                f"state holds {host.dtype} (settings.precision = "
                f"{sim.scene.settings.precision!r}; corrupt file?)"
            )
        if tuple(old.shape) == tuple(data.shape[:1]) and host.shape == data.shape:
            old.assign(np.ascontiguousarray(data))
        else:  # capacity-dependent arrays (the neighbour list) may have grown
            setattr(
                st, name, wp.array(np.ascontiguousarray(data), dtype=old.dtype, device=sim.device)
            )
    missing = set(current) - {k[len("state/") :] for k in arrays if k.startswith("state/")}
    if missing:
        raise CheckpointError(f"checkpoint {p}: state arrays missing: {sorted(missing)}")
    if sim.fibres is not None:
        cp, fs = sim.fibres, sim.fibres.system
        meta = header.get("fibres")
        if meta is None:
            raise CheckpointError(f"checkpoint {p}: no fibre state for a scene with fibres")
        for name, a in _arrays(fs).items():
            _restore_array(a, _entry(arrays, f"fibre/{name}", p), f"fibre/{name}", p)
        for name, a in _arrays(cp).items():
            _restore_array(a, _entry(arrays, f"coupling/{name}", p), f"coupling/{name}", p)
        if "candidate_capacity" not in meta:
            raise CheckpointError(
                f"checkpoint {p}: no particle-fibre candidate list (written "
                f"by an older build of warpscrew {_version()}; resume it "
                f"with that build)"
            )
        cp.candidates.resize(int(meta["candidate_capacity"]))
        for name, a in _arrays(cp.candidates).items():
            _restore_array(a, _entry(arrays, f"fibre_list/{name}", p), f"fibre_list/{name}", p)
        cp.capacity = int(meta["capacity"])
        for k in range(2):
            cp.slot_segment[k] = wp.array(
                arrays[f"coupling/slot_segment_{k}"], dtype=int, device=sim.device
            )
            cp.spring[k] = wp.array(
                arrays[f"coupling/spring_{k}"], dtype=wp.vec3, device=sim.device
            )
        cp.current = int(meta["current"])
        cp._torque_sum = float(meta["torque_sum"])
        cp._torque_steps = int(meta["torque_steps"])
        fs._substeps_done = int(meta["substeps_done"])
        if fs.tube is not None and float(meta["wall_radius"]) != fs.wall_radius:
            fs.set_wall_radius(float(meta["wall_radius"]))
    order = arrays.get("sort/particle_id")
    n = sim.model.particle_count
    if order is not None and not np.array_equal(np.sort(order), np.arange(n)):
        raise CheckpointError(
            f"checkpoint {p}: sort/particle_id is not a permutation of the {n} particles "
            f"(corrupt file)"
        )
    sim._set_particle_order(None if order is None else np.asarray(order, dtype=np.int32))
    if sim.bonds is not None:  # the bond list as saved (formed or not, broken bonds kept)
        names = [f"bond_{k}" for k in ("formed", "pair", "radius", "law", *sim.bonds.STATE)]
        sim.bonds.load_arrays(sim, {k: _entry(arrays, f"bonds/{k}", p) for k in names})
    if sim.meshes is not None:  # the mesh walls' history slots as saved
        names = list(sim.meshes.state_arrays())
        sim.meshes.load_arrays({k: _entry(arrays, f"meshes/{k}", p) for k in names})
    sort_meta = header.get("particle_sort")  # absent in checkpoints of earlier versions
    last = -1 if sort_meta is None else int(sort_meta["last_sort_step"])
    sim._last_sort_step = None if last < 0 else last
    sim.sort_count = 0 if sort_meta is None else int(sort_meta["sort_count"])
    sim.time = float(header["time"])
    sim.step_count = int(header["step_count"])
    target = header.get("run_target")  # absent in checkpoints of earlier versions
    sim.run_target = None if target is None else float(target)
    sim.resumed_recording = header.get("recording")
    sim.rebuild_count = int(header["rebuild_count"])
    if checks and int(checks["check_interval"]) == sim.check_interval:
        sim._steps_to_check = int(checks["steps_to_check"])
        sim._last_check_step = int(checks["last_check_step"])
        sim._host_check_due = bool(checks["host_check_due"])
        sim.stale_list_steps = int(checks["stale_list_steps"])
        sim.list_overflow_steps = int(checks.get("list_overflow_steps", 0))
    # lagged host checks: the saved plan and ring of records continue where the checks ran
    # lagged with this interval before; else the restored list's displacement is unknown to
    # the host, so the first step rebuilds it (Simulation._plan_step)
    sim._build_step = None
    for name, flags in (
        ("checks/rebuild_flag", sim.state.rebuild_flag),
        ("checks/neighbour_stats", sim._neighbour_stats),
    ):
        if name in arrays and arrays[name].shape == tuple(flags.shape):
            flags.assign(arrays[name])
    ring = [arrays.get(f"checks/host_flag_ring_{k}") for k in range(2)]
    if (
        checks
        and checks.get("lagged")
        and sim.lagged_checks
        and int(checks["check_interval"]) == sim.check_interval
        and checks.get("build_step") is not None
        and all(r is not None and r.shape == sim._host_flag_ring[0].shape for r in ring)
    ):
        sim._build_step = int(checks["build_step"])
        sim._step_estimate = float(checks["step_estimate"])
        sim._lag_speed_factor = float(checks["lag_speed_factor"])
        for k in range(2):
            sim._host_flag_ring[k].assign(ring[k])
        stats = arrays.get("checks/stats_at_build")
        sim._stats_at_build_pending = bool(checks.get("stats_at_build_pending")) and (
            stats is not None
        )
        if sim._stats_at_build_pending:
            sim._stats_at_build.assign(stats)
    sim._pair_entries_key = None  # the batched pair pass maps the loaded list again
    sim._update_wall_near()  # the wall kernel's near-wall flags for the loaded list
    sim._host_flag_step = [-1, -1]
    if sim._build_step is not None:  # the restored ring holds the last two steps' records
        sim._host_flag_step = [int(v) for v in checks["host_flag_step"]]
    pr, res = sim.probes, sim.results
    pm = header["probes"]
    pr.frame = int(pm["frame"])
    pr._steps_since = int(pm["steps_since"])
    pr._prev_time = float(pm["prev_time"])
    pr._prev_axial = arrays.get("probe/prev_axial")
    rm = header["results"]
    res.series = {k: [float(v) for v in vals] for k, vals in rm["series"].items()}
    res.wall_time = float(rm["wall_time"])
    res.meta.update(rm.get("meta", {}))
    res.meta["device"] = sim.device
    res.speed_bin_edges = arrays.get("results/speed_bin_edges")
    res.speed_histogram = arrays.get("results/speed_histogram")
    if getattr(sim, "energy", None) is not None:  # the ledger starts again at the loaded state
        sim.energy.start()
    sim.synchronize()
    return sim
