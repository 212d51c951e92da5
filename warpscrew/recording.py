"""Stream a run to a Rerun ``.rrd`` file while it goes, and decide when to record.

Two pieces:

* :class:`Cadence` -- when a frame is due (every ``every_steps`` steps, or every
  ``every_time`` [s] of simulated time), used by the engine for probes and recordings alike.
* :class:`RerunRecorder` -- the sink: static wall geometry once, then per frame particles
  (true radii, coloured by speed), fibres, the shaft rotation and probe scalars.

``import rerun`` happens only inside :class:`RerunRecorder` so that this module (and
:class:`Cadence`, :func:`speed_colors`) import on machines without ``rerun-sdk``.

Entity paths and timelines are listed in ``docs/recording.md``.
"""

from __future__ import annotations

import atexit
import math
import os
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import SceneError, WarpscrewError

if TYPE_CHECKING:
    from .scene import Output, Scene

__all__ = [
    "Cadence",
    "RerunRecorder",
    "RecordingError",
    "speed_colors",
    "pack_rgba",
    "wall_dicts",
    "walls_from_scene",
    "read_entity",
    "read_series",
    "probe_series_names",
    "ENTITY_PARTICLES",
    "ENTITY_FIBRES",
    "ENTITY_WALLS",
    "ENTITY_PROBES",
]

ENTITY_WORLD = "world"
ENTITY_PARTICLES = "world/particles"
ENTITY_FIBRES = "world/fibres"
ENTITY_WALLS = "world/walls"
ENTITY_PROBES = "probes"
ENTITY_LEGEND = "legend"
#: the probe series plotted beside the 3D view in the default blueprint, in this order
MAIN_PLOTS = ("drive_torque", "power", "mass_flow")
TIMELINE_TIME = "sim_time"
TIMELINE_FRAME = "frame"

# --------------------------------------------------------------------------------------------
# cadence
# --------------------------------------------------------------------------------------------


class Cadence:
    """When a recording/probe frame is due.

    ``every_steps > 0``: at steps 0, k, 2k, ... (``every_time`` is then ignored, as in
    :class:`~warpscrew.scene.Output`). Otherwise every ``every_time`` [s] of simulated time:
    frame ``j`` (target time ``j * every_time``, computed by multiplication, never by
    accumulating) is emitted at the first step whose time is within half a step of it,

        due  <=>  t + h/2 >= j * every_time,     h = t - t_previous_call,

    i.e. at the step *nearest* to ``j * every_time``. The half-step tolerance absorbs the
    round-off of an accumulated ``t += dt`` (which may land at ``0.00499999...`` instead of
    ``0.005``), so a run of duration ``T`` with ``every_time`` a multiple of ``dt`` yields
    exactly ``round(T / every_time)`` frames after the initial one at step 0. If one step
    spans several targets, one frame is emitted and the skipped targets are dropped (no
    bursts). Calling ``due`` twice for the same step returns the same answer.
    """

    def __init__(self, every_time: float = 0.0, every_steps: int = 0) -> None:
        if isinstance(every_steps, bool) or not isinstance(every_steps, (int, np.integer)):
            raise SceneError("output", "every_steps", every_steps, "an integer >= 0")
        if every_steps < 0:
            raise SceneError("output", "every_steps", every_steps, "an integer >= 0")
        self.every_steps = int(every_steps)
        self.every_time = float(every_time)
        if self.every_steps == 0 and not (math.isfinite(self.every_time) and self.every_time > 0):
            raise SceneError(
                "output", "every_time", every_time, "a number > 0 (or every_steps > 0)"
            )
        self.reset()

    @classmethod
    def from_output(cls, output: Output) -> Cadence:
        """The cadence a scene's ``output`` block asks for."""
        return cls(output.every_time, output.every_steps)

    def reset(self) -> None:
        """Forget the history (start a new run)."""
        self._next = 0  # index j of the next time target
        self._prev_time: float | None = None
        self._last_step: int | None = None
        self._last_answer = False
        self.count = 0  # frames reported due so far

    def due(self, step: int, time: float) -> bool:
        """Is a frame due at ``step`` (0 = initial state) and simulated ``time`` [s]?"""
        if step == self._last_step:
            return self._last_answer
        if self.every_steps > 0:
            answer = step % self.every_steps == 0
        else:
            h = 0.0 if self._prev_time is None else max(time - self._prev_time, 0.0)
            reach = time + 0.5 * h
            answer = reach >= self._next * self.every_time
            if answer:
                # the next target strictly after the one(s) this step covered
                self._next = max(self._next + 1, math.floor(reach / self.every_time) + 1)
            self._prev_time = time
        self._last_step = step
        self._last_answer = answer
        self.count += int(answer)
        return answer


# --------------------------------------------------------------------------------------------
# colours
# --------------------------------------------------------------------------------------------


def speed_colors(speeds: np.ndarray, speed_max: float) -> np.ndarray:
    """Colours for particle speeds on the fixed blue-to-red scale of the paper's Figure 9.

    ``speeds`` (N,) [m/s] -> ``uint8`` (N, 3) RGB. The scale is fixed, ``[0, speed_max]``
    [m/s] (so colours mean the same speed in every frame and run), and piecewise linear
    through five stops (the EDEM-style rainbow; the paper only says blue = slow, red = fast):

        s/speed_max:  0      0.25    0.5     0.75     1
        colour:       blue   cyan    green   yellow   red

    with t = clip(s / speed_max, 0, 1):
        R = clip(4t - 2, 0, 1),  G = clip(min(4t, 4 - 4t), 0, 1),  B = clip(2 - 4t, 0, 1),
    each scaled by 255 and rounded half up. Speeds above ``speed_max`` saturate red, below 0 (not a
    speed) blue; non-finite speeds (a diverged particle) are grey (128, 128, 128).
    """
    if not (math.isfinite(speed_max) and speed_max > 0):
        raise SceneError("output", "speed_max", speed_max, "a number > 0")
    s = np.asarray(speeds, dtype=np.float64).reshape(-1)
    finite = np.isfinite(s)
    # 4t in float32 (exact at the stops); channel-major so every pass is contiguous
    t4 = np.clip(np.where(finite, s, 0.0) * (4.0 / speed_max), 0.0, 4.0).astype(np.float32)
    rgb = np.empty((3, s.shape[0]), dtype=np.float32)
    np.subtract(t4, 2.0, out=rgb[0])
    np.minimum(t4, 4.0 - t4, out=rgb[1])
    np.subtract(2.0, t4, out=rgb[2])
    np.clip(rgb, 0.0, 1.0, out=rgb)
    rgb *= 255.0
    rgb += 0.5  # round half up (the cast truncates)
    out = np.ascontiguousarray(rgb.astype(np.uint8).T)
    out[~finite] = 128
    return out


def pack_rgba(rgb: np.ndarray) -> np.ndarray:
    """``uint8`` (N, 3) RGB -> ``uint32`` (N,) packed 0xRRGGBBAA (opaque), Rerun's native
    colour layout (avoids the SDK's slower per-channel conversion)."""
    c = np.asarray(rgb, dtype=np.uint32)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | np.uint32(0xFF)


# --------------------------------------------------------------------------------------------
# wall geometry (plain numpy, no rerun)
# --------------------------------------------------------------------------------------------


def _unit(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if not (math.isfinite(n) and n > 1e-12):
        raise SceneError(what, "axis", tuple(a), "a non-zero direction")
    return a / n


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (u, w) with (u, w, axis) right-handed and orthonormal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    return u, w


def cylinder_mesh(
    radius: float, length: float, axis: np.ndarray, segments: int = 48
) -> tuple[np.ndarray, np.ndarray]:
    """A closed-side, open-ended cylinder about ``axis`` through the local origin, from 0 to
    ``length`` along it: vertices (2S, 3) [m] (ring 0 at the base, ring 1 at the top) and
    triangles (2S, 3)."""
    u, w = _frame(axis)
    phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
    verts = np.concatenate([ring, ring + length * axis])
    i = np.arange(segments)
    j = (i + 1) % segments
    tris = np.concatenate(
        [np.stack([i, j, segments + j], 1), np.stack([i, segments + j, segments + i], 1)]
    )
    return verts, tris.astype(np.uint32)


def cylinder_wireframe(
    origin: np.ndarray,
    radius: float,
    length: float,
    axis: np.ndarray,
    rings: int = 5,
    generators: int = 12,
    segments: int = 48,
) -> list[np.ndarray]:
    """Line strips [m] outlining a cylinder: ``rings`` circles and ``generators`` axial
    lines (a wireframe keeps the particles inside visible)."""
    u, w = _frame(axis)
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    circle = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
    strips = [origin + s * axis + circle for s in np.linspace(0.0, length, rings)]
    for p in np.linspace(0.0, 2.0 * np.pi, generators, endpoint=False):
        foot = origin + radius * (math.cos(p) * u + math.sin(p) * w)
        strips.append(np.stack([foot, foot + length * axis]))
    return strips


def wall_dicts(planes, tubes, shafts, *, plane_size: float = 0.2) -> list[dict]:
    """Plain dicts for :meth:`RerunRecorder.log_geometry` from plane, tube and shaft records
    (anything with the scene's attribute names: ``name``, ``point``/``normal`` for planes,
    ``origin``/``axis``/``radius``/``length`` for tubes and shafts; lengths in m). Planes are
    drawn as squares of side ``plane_size`` [m]."""
    walls: list[dict] = [
        {"kind": "plane", "name": p.name, "point": p.point, "normal": p.normal, "size": plane_size}
        for p in planes
    ]
    for kind, cylinders in (("tube", tubes), ("shaft", shafts)):
        walls.extend(
            {
                "kind": kind,
                "name": c.name,
                "origin": c.origin,
                "axis": c.axis,
                "radius": c.radius,
                "length": c.length,
            }
            for c in cylinders
        )
    return walls


def walls_from_scene(scene: Scene, *, plane_size: float = 0.2) -> list[dict]:
    """The ``walls`` list for :meth:`RerunRecorder.log_geometry` from a scene's explicit
    planes, tubes and shafts (the screw's generated walls are the engine's to pass)."""
    return wall_dicts(scene.planes, scene.tubes, scene.shafts, plane_size=plane_size)


def series_unit(key: str) -> str:
    """The unit of a probe series (warpscrew.probes.SERIES_UNITS, the energy ledger's
    UNITS); "" for counts, ratios and unknown keys."""
    from .energy import UNITS
    from .probes import SERIES_UNITS

    return SERIES_UNITS.get(key) or UNITS.get(key, "")


# --------------------------------------------------------------------------------------------
# the recorder
# --------------------------------------------------------------------------------------------

_TUBE_COLOR = 0x8CA0B4FF  # steel blue-grey lines
_PLANE_COLOR = 0xB4B4B460  # see-through: a box of planes hid the bed it holds
_SHAFT_COLORS = (0xD2D2C8FF, 0x5A5A64FF)  # two tones so the rotation is visible
_HELICOID_COLOR = 0xC8B478FF
# violet: apart from the speed scale's blue-red and from the light walls, so the fibres
# show between the particles
_FIBRE_COLOR = 0x8E44ADFF


#: the screw's generated walls (ScrewGeometry's Tube and Shaft names)
_SCREW_WALLS = ("screw_tube", "screw_shaft")


class RecordingError(WarpscrewError):
    """A recording that cannot be written (full disk, file-size limit, read-only folder).
    Its message is one line: the file, the reason, and how many frames the file holds."""


#: the longest wait [s] for Rerun to hand a flushed frame to the relay (a stalled disk)
FLUSH_TIMEOUT = 120.0


class _FileRelay:
    """The bytes of Rerun's file sink, written to ``path`` by this process's own code.

    Rerun's file sink writes from a thread of its own; when a write fails (a full disk, the
    file-size limit) that thread stops and every later flush -- the recording's close, the
    interpreter's exit -- can wait for it forever (rerun-sdk 0.47). So the sink writes into a
    pipe (a FIFO, POSIX) and a thread here copies the pipe to the file: a failed write is
    kept as an error for the caller to raise, and the pipe is drained on (bytes discarded), so
    Rerun never blocks. The file's bytes are exactly those Rerun's sink would have written.
    :meth:`drain` returns once every byte Rerun has handed over is in the file."""

    def __init__(self, path: str) -> None:
        import tempfile
        import threading

        self.path = path
        self.error: OSError | None = None
        self._file = open(path, "wb", buffering=0)  # noqa: SIM115 - closed by close()
        try:
            self._dir = tempfile.mkdtemp(prefix="warpscrew-rrd-")
            self.fifo = os.path.join(self._dir, "sink.rrd")
            os.mkfifo(self.fifo)
            # the read end first (non-blocking open), so the sink's open does not wait
            self._fd = os.open(self.fifo, os.O_RDONLY | os.O_NONBLOCK)
        except BaseException:
            self._file.close()
            raise
        self._lock = threading.Condition()
        self._thread = threading.Thread(target=self._pump, name="warpscrew-rrd", daemon=True)
        self._thread.start()

    def sink_opened(self) -> None:
        """The sink holds the pipe's write end: its name is no longer needed."""
        try:
            os.unlink(self.fifo)
            os.rmdir(self._dir)
        except OSError:
            pass

    def _pump(self) -> None:
        import select

        while True:
            select.select([self._fd], [], [])
            with self._lock:
                try:
                    data = os.read(self._fd, 1 << 20)
                except BlockingIOError:
                    continue
                if not data:  # the sink closed its end (and no writer opened yet: later)
                    if self._closing:
                        self._lock.notify_all()
                        return
                    self._lock.wait(0.01)
                    continue
                if self.error is None:
                    try:
                        view = memoryview(data)
                        while view:  # a write can be short (the disk fills mid-way)
                            view = view[self._file.write(view) :]
                    except OSError as err:  # kept for drain(); the pipe is drained on
                        self.error = err
                self._lock.notify_all()

    _closing = False

    def _pending(self) -> int:
        import array
        import fcntl
        import termios

        buf = array.array("i", [0])
        fcntl.ioctl(self._fd, termios.FIONREAD, buf)
        return buf[0]

    def drain(self) -> None:
        """Wait until the pipe is empty: every byte handed over is written (or failed)."""
        with self._lock:
            while self._pending() > 0:
                self._lock.wait(1.0)

    def close(self) -> None:
        """After the sink closed its end: copy the rest, stop the thread, close the file."""
        with self._lock:
            self._closing = True
            self._lock.notify_all()
        self._thread.join(FLUSH_TIMEOUT)
        os.close(self._fd)
        try:
            self._file.close()
        except OSError as err:
            self.error = self.error or err


def _reason(err: BaseException) -> str:
    """The OS's words for a failed write (``No space left on device``), else the error's."""
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err).splitlines()[0] if str(err) else type(err).__name__


def _closer(recorder: RerunRecorder) -> Any:
    """A per-recorder exit hook (``atexit.unregister`` removes by equality, so each
    recorder needs its own function), holding only a weak reference."""
    ref = weakref.ref(recorder)

    def close_at_exit() -> None:
        rec = ref()
        if rec is not None:
            rec.close()

    return close_at_exit


class RerunRecorder:
    """Streams a run to a ``.rrd`` file while it goes (no viewer needed).

    It owns its own ``rr.RecordingStream`` (never the global one) saved to ``path``, and
    sends a default blueprint: a 3D view of ``world`` beside one time-series plot per probe
    series (re-sent when a new series first appears). Every :meth:`log_frame` ends with a
    blocking flush (about 1 ms), so a run that dies -- an exception, Ctrl-C, even
    ``os._exit`` -- leaves a readable file holding every frame logged before. ``close`` (also
    run at interpreter exit and by ``with``) writes the file's footer.

    ``speed_max`` [m/s]: top of the fixed colour scale (default ``scene.output.speed_max``).
    ``probes``: names of the probe series known up front (for the blueprint); others are
    added when first logged. ``flush_every``: flush every k-th frame (1: every frame, the
    crash-safe default).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        scene: Scene,
        *,
        application_id: str = "warpscrew",
        speed_max: float | None = None,
        probes: Sequence[str] = (),
        recording_id: str | None = None,
        flush_every: int = 1,
    ) -> None:
        try:
            import rerun as rr  # lazy: the GPU machine has no rerun
        except ImportError as exc:
            raise ImportError(
                "RerunRecorder needs rerun-sdk (pip install rerun-sdk); "
                "Cadence and speed_colors work without it"
            ) from exc

        self._rr = rr
        self.path = os.fspath(path)
        self.scene = scene
        self.speed_max = float(scene.output.speed_max if speed_max is None else speed_max)
        if not (math.isfinite(self.speed_max) and self.speed_max > 0):
            raise SceneError("recorder", "speed_max", speed_max, "a number > 0")
        if isinstance(flush_every, bool) or not isinstance(flush_every, int) or flush_every < 1:
            raise SceneError("recorder", "flush_every", flush_every, "an integer >= 1")
        self.flush_every = flush_every
        # fibres drawn at their true radius [m] (the screw's or the first explicit fibre's)
        if scene.fibres:
            self.fibre_radius = 0.5 * float(scene.fibres[0].diameter)
        elif scene.screw is not None:
            self.fibre_radius = 0.5 * float(scene.screw.fibre_diameter)
        else:
            self.fibre_radius = 5e-4
        self.frames = 0
        self._closed = False
        self._probe_keys: list[str] = []
        self._rotating: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # path -> origin, axis
        self._failed: str | None = None  # the reason, once a write failed
        self._flushed = 0  # frames known to be in the file
        self._closed = True  # until the sink is open (close() then has nothing to do)
        self._rec = rr.RecordingStream(
            application_id, recording_id=recording_id, make_default=False, make_thread_default=False
        )
        for key in probes:
            self._add_probe_key(key)
        # the sink writes through a relay where the OS has pipes (_FileRelay: a failed write
        # is this process's error to report, never a stalled Rerun thread)
        self._relay: _FileRelay | None = None
        try:
            if hasattr(os, "mkfifo"):
                self._relay = _FileRelay(self.path)
            target = self._relay.fifo if self._relay is not None else self.path
            self._rec.save(target, default_blueprint=self._blueprint())
        except (OSError, RuntimeError) as err:  # a missing or read-only folder, ...
            if self._relay is not None:
                self._relay.close()
            raise RecordingError(f"recording {self.path}: cannot write ({_reason(err)})") from None
        if self._relay is not None:
            self._relay.sink_opened()
        self._closed = False
        self._atexit = _closer(self)
        atexit.register(self._atexit)
        self._rec.send_recording_name(scene.name)
        self._rec.log(ENTITY_WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        legend = rr.TextDocument(self.legend(), media_type="text/markdown")
        self._rec.log(ENTITY_LEGEND, legend, static=True)
        self._flush()  # the file's header: a full disk is found here, before any step

    def legend(self) -> str:
        """The legend (markdown, ``legend``): what the particle colours mean (the fixed
        speed scale of :func:`speed_colors`), what is drawn, and what the recording is of (the
        scene, its content hash, the warpscrew and Warp versions)."""
        import importlib.metadata as md

        from . import __version__

        stops = np.array([0.0, 0.25, 0.5, 0.75, 1.0]) * self.speed_max
        rgb = speed_colors(stops, self.speed_max)
        names = ("blue", "cyan", "green", "yellow", "red")
        rows = "\n".join(
            f"| {name} | `#{r:02x}{g:02x}{b:02x}` | {v:.3g} |"
            for name, (r, g, b), v in zip(names, rgb.tolist(), stops)
        )
        try:
            warp_version = md.version("warp-lang")
        except md.PackageNotFoundError:  # pragma: no cover - a dependency
            warp_version = "?"
        return (
            "### Particle colour: speed |v| [m/s]\n\n"
            f"A fixed scale from 0 to `output.speed_max` = {self.speed_max:g} m/s, linear between "
            "the stops; faster saturates red, a non-finite speed is grey.\n\n"
            "| colour | RGB | speed [m/s] |\n|---|---|---|\n"
            f"{rows}\n\n"
            f"{self._drawn()}\n\n"
            f"Scene `{self.scene.name}`, content hash `{self.scene.content_hash()[:16]}`; "
            f"warpscrew {__version__}, Warp {warp_version}."
        )

    def _drawn(self) -> str:
        """The legend's sentence on what is drawn: only what this scene has."""
        sc = self.scene
        screw = sc.screw
        parts = ["Particles at their true radius"]
        if sc.fibres or (screw is not None and screw.blade == "fibre"):
            parts.append(f"fibres as violet lines of their radius ({self.fibre_radius * 1e3:g} mm)")
        if screw is not None or sc.tubes:
            parts.append("tubes as wireframes")
        if screw is not None or sc.shafts:
            parts.append("shafts in two tones so their turning shows")
        if sc.planes:
            parts.append("planes as see-through squares around the scene (they are infinite)")
        if screw is not None and screw.feed == "periodic":
            parts.append("the periodic screw over one period")
        return "; ".join(parts) + "."

    # -- blueprint ------------------------------------------------------------------------
    def _add_probe_key(self, key: str) -> str:
        path = f"{ENTITY_PROBES}/{self._rr.escape_entity_path_part(str(key))}"
        self._probe_keys.append(str(key))
        # every series named with its unit (probes.SERIES_UNITS, the energy ledger's UNITS)
        unit = series_unit(str(key))
        series = self._rr.SeriesLines(names=f"{key} [{unit}]" if unit else str(key))
        self._rec.log(path, series, static=True)
        return path

    def _screw_cell(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(origin, unit axis, length [m]) of the screw as drawn: a periodic screw's one
        period (round(L / P) whole pitches, as ScrewGeometry builds it), else its length."""
        d = self.scene.screw
        if d is None:
            return None
        pitch = d.helix_pitch
        length = pitch * max(1, round(d.length / pitch)) if d.feed == "periodic" else d.length
        return np.asarray(d.origin, dtype=np.float64), np.asarray(d.axis), float(length)

    def _eye(self) -> Any:
        """The 3D view's first camera: on the screw's middle, from its side and a little
        above, far enough for its whole length (the viewer's own framing takes the walls'
        bounds, and a periodic screw's contact walls reach a period past each end)."""
        import rerun.blueprint as rrb

        cell = self._screw_cell()
        if cell is None:
            return None
        origin, axis, length = cell
        g = np.asarray(self.scene.gravity, dtype=np.float64)
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        side = np.cross(axis, up)
        if np.linalg.norm(side) < 1e-6:  # a vertical screw: any side
            side = _frame(axis)[0]
        side = side / np.linalg.norm(side)
        centre = origin + 0.5 * length * axis
        # 30 deg above the horizontal, 20 deg round from the side
        look = side * math.cos(math.radians(20.0)) + np.cross(up, side) * math.sin(
            math.radians(20.0)
        )
        direction = look * math.cos(math.radians(30.0)) + up * math.sin(math.radians(30.0))
        reach = max(length, float(self.scene.screw.tube_diameter))  # type: ignore[union-attr]
        return rrb.EyeControls3D(
            position=(centre + 1.3 * reach * direction).tolist(),
            look_target=centre.tolist(),
            eye_up=up.tolist(),
        )

    def _blueprint(self) -> Any:
        import rerun.blueprint as rrb

        view3d = rrb.Spatial3DView(
            origin=ENTITY_WORLD,
            name="screw" if self.scene.screw is not None else self.scene.name,
            eye_controls=self._eye(),
        )
        legend = rrb.TextDocumentView(origin=ENTITY_LEGEND, name="legend")
        # the views get the window: the blueprint tree and the selection start folded (a
        # click opens them), the time panel stays for scrubbing
        panels = (rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"))
        if not self._probe_keys:
            return rrb.Blueprint(rrb.Horizontal(view3d, legend, column_shares=[4, 1]), *panels)

        def plot(key: str) -> Any:
            unit = series_unit(key)
            return rrb.TimeSeriesView(
                origin=f"{ENTITY_PROBES}/{self._rr.escape_entity_path_part(key)}",
                name=f"{key} [{unit}]" if unit else key,
            )

        # the drive's torque and power and the mass flow beside the 3D view; every other
        # series one tab below them; the legend a column of its own (under the plots it was
        # cut to its title)
        main = [k for k in MAIN_PLOTS if k in self._probe_keys]
        rest = [k for k in self._probe_keys if k not in MAIN_PLOTS]
        column = [plot(k) for k in main]
        if rest:
            column.append(rrb.Tabs(*(plot(k) for k in rest), name="other series"))
        side = rrb.Vertical(*column)
        return rrb.Blueprint(rrb.Horizontal(view3d, side, legend, column_shares=[3, 2, 1]), *panels)

    # -- static geometry ------------------------------------------------------------------
    def log_geometry(self, *, walls: list[dict]) -> None:
        """Log static wall geometry once under ``world/walls/<name>``.

        Each dict has ``kind`` and ``name`` and: plane ``point``, ``normal``, ``size`` [m]
        (a square of that side); tube/shaft ``origin``, ``axis``, ``radius``, ``length`` [m];
        helicoid ``vertices`` (V, 3) [m] and ``triangles`` (T, 3) int (``indices`` also
        accepted). Tubes become line wireframes (particles stay visible), planes and
        helicoids meshes, shafts two-tone meshes. A shaft (or a helicoid with
        ``"rotates": True`` and ``origin``/``axis``) is stored in its own frame and gets a
        ``Transform3D`` per frame from ``log_frame(shaft_angle=...)``.
        """
        rr = self._rr
        cell = self._screw_cell()
        periodic = self.scene.screw is not None and self.scene.screw.feed == "periodic"
        for i, wall in enumerate(walls):
            kind = wall.get("kind")
            name = str(wall.get("name", f"{kind}_{i}"))
            if periodic and cell is not None and name in _SCREW_WALLS and kind in ("tube", "shaft"):
                # a periodic screw's tube and shaft reach a period past each end (the
                # contacts of the images); drawn over the one period the particles live in
                wall = {**wall, "origin": tuple(cell[0]), "length": cell[2]}
            path = f"{ENTITY_WALLS}/{rr.escape_entity_path_part(name)}"
            ent = f"wall {name!r}"
            if kind == "plane":
                point = np.asarray(wall["point"], dtype=np.float64).reshape(3)
                normal = _unit(wall["normal"], ent)
                half = 0.5 * float(wall.get("size", 0.2))
                u, w = _frame(normal)
                corners = point + half * np.array([-u - w, u - w, u + w, -u + w])
                self._rec.log(
                    path,
                    rr.Mesh3D(
                        vertex_positions=corners.astype(np.float32),
                        triangle_indices=np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
                        vertex_normals=np.tile(normal, (4, 1)).astype(np.float32),
                        albedo_factor=_PLANE_COLOR,
                    ),
                    static=True,
                )
            elif kind == "tube":
                origin = np.asarray(wall["origin"], dtype=np.float64).reshape(3)
                axis = _unit(wall["axis"], ent)
                strips = cylinder_wireframe(
                    origin, float(wall["radius"]), float(wall["length"]), axis
                )
                self._rec.log(
                    path,
                    rr.LineStrips3D(
                        [s.astype(np.float32) for s in strips],
                        colors=_TUBE_COLOR,
                        radii=rr.Radius.ui_points(1.0),
                    ),
                    static=True,
                )
            elif kind == "shaft":
                origin = np.asarray(wall["origin"], dtype=np.float64).reshape(3)
                axis = _unit(wall["axis"], ent)
                verts, tris = cylinder_mesh(float(wall["radius"]), float(wall["length"]), axis)
                seg = verts.shape[0] // 2
                half = (np.arange(seg) < seg // 2).astype(np.int64)
                colors = np.where(np.concatenate([half, half]) == 1, *_SHAFT_COLORS)
                self._rec.log(
                    path,
                    rr.Mesh3D(
                        vertex_positions=verts.astype(np.float32),
                        triangle_indices=tris,
                        vertex_colors=colors.astype(np.uint32),
                    ),
                    static=True,
                )
                self._rotating[path] = (origin, axis)
                self._log_rotation(path, 0.0, initial=True)
            elif kind == "helicoid":
                verts = np.asarray(wall["vertices"], dtype=np.float64).reshape(-1, 3)
                tris = np.asarray(
                    wall.get("triangles", wall.get("indices")), dtype=np.uint32
                ).reshape(-1, 3)
                if tris.size and int(tris.max()) >= verts.shape[0]:
                    raise SceneError(
                        ent, "triangles", int(tris.max()), f"vertex indices < {verts.shape[0]}"
                    )
                if wall.get("rotates", False):
                    origin = np.asarray(wall["origin"], dtype=np.float64).reshape(3)
                    self._rotating[path] = (origin, _unit(wall["axis"], ent))
                    verts = verts - origin
                    self._log_rotation(path, 0.0, initial=True)
                self._rec.log(
                    path,
                    rr.Mesh3D(
                        vertex_positions=verts.astype(np.float32),
                        triangle_indices=tris,
                        albedo_factor=_HELICOID_COLOR,
                    ),
                    static=True,
                )
            else:
                raise SceneError(ent, "kind", kind, "one of 'plane', 'tube', 'shaft', 'helicoid'")
        self._flush()

    def _log_rotation(self, path: str, angle: float, *, initial: bool = False) -> None:
        # Temporal, never static: static data would shadow the per-frame rotations.
        # Before the first frame the geometry sits on frame 0 / sim_time 0 (the initial state).
        # Only then: within log_frame the frame's own time is set (a resumed recording's
        # first frame is not frame 0, and its probes must not land at sim_time 0)
        if initial and self.frames == 0:
            self._rec.set_time(TIMELINE_TIME, duration=0.0)
            self._rec.set_time(TIMELINE_FRAME, sequence=0)
        rr = self._rr
        origin, axis = self._rotating[path]
        self._rec.log(
            path,
            rr.Transform3D(
                translation=origin.astype(np.float32),
                rotation=rr.RotationAxisAngle(axis=axis.astype(np.float32), radians=float(angle)),
            ),
        )

    # -- per frame ------------------------------------------------------------------------
    def log_frame(
        self,
        *,
        time: float,
        frame: int,
        positions: np.ndarray,
        radii: np.ndarray,
        velocities: np.ndarray,
        fibre_nodes: np.ndarray | None = None,
        shaft_angle: float | None = None,
        scalars: dict[str, float] | None = None,
    ) -> None:
        """Log one frame at simulated ``time`` [s] (timeline ``sim_time``, stored as a
        duration with 1 ns resolution) and ``frame`` (timeline ``frame``).

        ``positions`` (N, 3) [m], ``radii`` (N,) [m], ``velocities`` (N, 3) [m/s] (colour =
        :func:`speed_colors` of |v|); ``fibre_nodes`` (n_fibres, n_nodes, 3) [m], one line
        strip per fibre; ``shaft_angle`` [rad] about each shaft's axis (right-hand rule);
        ``scalars`` one ``Scalars`` (float64) per key under ``probes/<key>``.
        """
        if self._closed:
            raise RuntimeError(f"RerunRecorder({self.path!r}) is closed")
        rr = self._rr
        rec = self._rec
        rec.set_time(TIMELINE_TIME, duration=float(time))
        rec.set_time(TIMELINE_FRAME, sequence=int(frame))

        pos = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
        rad = np.asarray(radii, dtype=np.float32).reshape(-1)
        vel = np.asarray(velocities, dtype=np.float64).reshape(-1, 3)
        n = pos.shape[0]
        if rad.shape[0] != n or vel.shape[0] != n:
            raise SceneError(
                "recorder",
                "radii/velocities",
                (rad.shape[0], vel.shape[0]),
                f"{n} values, one per particle position",
            )
        speed = np.sqrt(np.einsum("ij,ij->i", vel, vel))
        colors = pack_rgba(speed_colors(speed, self.speed_max))
        rec.log(ENTITY_PARTICLES, rr.Points3D(pos, radii=rad, colors=colors))

        if fibre_nodes is not None:
            nodes = np.asarray(fibre_nodes, dtype=np.float32)
            if nodes.ndim != 3 or nodes.shape[-1] != 3:
                raise SceneError(
                    "recorder",
                    "fibre_nodes",
                    nodes.shape,
                    "an array of shape (n_fibres, n_nodes, 3)",
                )
            rec.log(
                ENTITY_FIBRES,
                rr.LineStrips3D(nodes, colors=_FIBRE_COLOR, radii=self.fibre_radius),
            )

        if shaft_angle is not None:
            for path in self._rotating:
                self._log_rotation(path, float(shaft_angle))

        if scalars:
            new = False
            for key, value in scalars.items():
                key = str(key)
                if key not in self._probe_keys:
                    self._add_probe_key(key)
                    new = True
                path = f"{ENTITY_PROBES}/{rr.escape_entity_path_part(key)}"
                rec.log(path, rr.Scalars(np.float64(value)))
            if new:
                # made active too: as a default only, the viewer kept the first blueprint
                # (3D view and legend, sent before any series) and showed no plot
                rec.send_blueprint(self._blueprint(), make_active=True, make_default=True)

        self.frames += 1
        if self.frames % self.flush_every == 0:
            self._flush()

    def _flush(self) -> None:
        """Everything logged so far into the file; :class:`RecordingError` (one line) when the
        file cannot take it. The frames flushed before stay in the file, readable (its last,
        partly written message is ignored by Rerun's readers)."""
        if self._failed is not None:
            raise RecordingError(self._failed)
        frames = self.frames
        try:
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT)
            if self._relay is not None:
                self._relay.drain()
                if self._relay.error is not None:
                    raise self._relay.error
        except (OSError, RuntimeError) as err:
            self._failed = (
                f"recording {self.path}: cannot write ({_reason(err)}); it holds the "
                f"{self._flushed} frames flushed before"
            )
            raise RecordingError(self._failed) from None
        self._flushed = frames

    def flush(self) -> None:
        """Block until everything logged so far is written to the file (nothing once a write
        failed: the error was raised then)."""
        if not self._closed and self._failed is None:
            self._flush()

    def close(self) -> None:
        """Flush and finish the file (writes its footer). Idempotent; after a failed write
        it only lets the sink go (the error was raised at the failure)."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self._atexit)
        try:
            if self._failed is None:
                self._flush()
        finally:
            self._rec.disconnect()  # the footer, into the relay (or the file)
            if self._relay is not None:
                self._relay.close()
                if self._relay.error is not None and self._failed is None:
                    reason = _reason(self._relay.error)
                    self._failed = f"recording {self.path}: cannot write ({reason})"
                    raise RecordingError(self._failed)

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"RerunRecorder({self.path!r}, frames={self.frames}, {state})"


# --------------------------------------------------------------------------------------------
# reading back (rerun's own reader)
# --------------------------------------------------------------------------------------------


def read_entity(
    path: str | os.PathLike, entity: str, component: str
) -> tuple[np.ndarray, np.ndarray, list[Any]]:
    """Read one component of one entity back from a ``.rrd`` with ``rerun.chunk.RrdReader``
    (works on files without a footer, i.e. from a run that died).

    Returns ``(frames (F,) int64, sim_time (F,) float64 [s], values)`` sorted by frame,
    where ``values[i]`` is the component's cell at that row as Python lists (e.g.
    ``component="Points3D:positions"`` gives a list of N [x, y, z]). Static rows have
    frame -1 and time NaN.
    """
    import warnings

    from rerun.chunk import RrdReader

    want = "/" + entity.strip("/")
    frames: list[int] = []
    times: list[float] = []
    values: list[Any] = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no footer.*")  # a crashed run's file
        reader = RrdReader(os.fspath(path))
    for chunk in reader.stream():
        if chunk.entity_path != want:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if component not in names:
            continue
        n = batch.num_rows
        if TIMELINE_FRAME in names:
            frames.extend(batch.column(TIMELINE_FRAME).to_numpy(zero_copy_only=False).tolist())
        else:
            frames.extend([-1] * n)
        if TIMELINE_TIME in names:
            ns = batch.column(TIMELINE_TIME).cast("int64").to_numpy(zero_copy_only=False)
            times.extend((ns * 1e-9).tolist())
        else:
            times.extend([math.nan] * n)
        values.extend(batch.column(component).to_pylist())
    order = np.argsort(np.asarray(frames, dtype=np.int64), kind="stable")
    return (
        np.asarray(frames, dtype=np.int64)[order],
        np.asarray(times)[order],
        [values[i] for i in order],
    )


def probe_series_names(path: str | os.PathLike) -> list[str]:
    """The probe series (``probes/<key>`` entities with scalars) a ``.rrd`` holds, sorted."""
    import warnings

    from rerun.chunk import RrdReader

    prefix = f"/{ENTITY_PROBES}/"
    names: set[str] = set()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no footer.*")  # a crashed run's file
        reader = RrdReader(os.fspath(path))
    for chunk in reader.stream():
        entity = chunk.entity_path
        if entity.startswith(prefix) and "Scalars:scalars" in chunk.to_record_batch().schema.names:
            names.add(entity[len(prefix) :])
    return sorted(names)


def read_series(path: str | os.PathLike, key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A probe series ``probes/<key>`` from a ``.rrd``: ``(frames, sim_time [s], values)``,
    values float64 exactly as logged. Raises :class:`~warpscrew.SceneError` (a ValueError)
    naming the series the file holds when it has none called ``key``."""
    import rerun as rr

    entity = f"{ENTITY_PROBES}/{rr.escape_entity_path_part(key)}"
    frames, times, cells = read_entity(path, entity, "Scalars:scalars")
    if not len(frames):
        names = probe_series_names(path)
        raise SceneError(
            "recording",
            "series",
            key,
            f"one of the probe series it holds: {', '.join(names) if names else '(none)'}",
            source=os.fspath(path),
        )
    return frames, times, np.asarray([c[0] for c in cells], dtype=np.float64)
