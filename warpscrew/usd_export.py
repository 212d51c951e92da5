"""Export a run's trajectories to USD time samples (for Omniverse, Houdini, Blender, usdview).

:class:`UsdTrajectoryWriter` writes one ``.usdc`` (or ``.usda``) with

* ``/Trajectory/Particles`` -- ``UsdGeom.Points``: ``points`` [m] and ``widths`` (= 2 r) [m]
  time-sampled (the particle count may change between frames), plus ``velocities`` [m/s]
  when given;
* ``/Trajectory/Fibres`` -- ``UsdGeom.BasisCurves`` (linear, non-periodic), one curve per
  fibre: ``points`` time-sampled, ``curveVertexCounts`` and ``widths`` (the fibre diameter)
  sampled only when they change;
* ``/Trajectory/Walls/<name>`` -- the walls (``walls``, as
  :meth:`~warpscrew.Simulation.wall_geometry` gives them): planes as square ``Mesh`` quads,
  tubes as half-transparent open ``Mesh`` cylinders (``primvars:displayOpacity`` 0.25, so
  the particles inside stay visible), shafts as opaque ``Mesh`` cylinders whose ``xformOp``
  rotation about their axis is time-sampled from ``shaft_angle`` when frames give it, rigid
  flights (``helicoid``: ``vertices``/``triangles``) as meshes turning the same way;
* ``/Trajectory.warpscrew:simTime`` -- the exact simulated time [s] of each frame (float64,
  time-sampled), since time codes are frame numbers.

Time codes are frames: frame ``i`` (the i-th ``write_frame`` call, 0-based) is at time code
``first_frame + i`` (``first_frame`` = 0 for a run from t = 0, whose first frame is the
initial state; a resumed run's export continues the probe frame numbers), and
``timeCodesPerSecond = framesPerSecond = 1 / frame_period`` so that a player at the stage's
rate runs in simulated real time. ``frame_period`` [s] defaults to the scene's recording
cadence (``output.every_time``, or ``output.every_steps * time_step.dt`` when steps are the
cadence and ``dt`` is fixed), else it is inferred from the first two frames.
``metersPerUnit = 1`` and ``upAxis = Z`` (the scene's units and gravity convention).

The stage lives in memory and is written on :meth:`close` (USD layers are not appendable,
so unlike the Rerun stream, a run that dies before ``close`` leaves no USD file; use the
``.rrd`` for crash safety).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import SceneError

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["UsdTrajectoryWriter"]

ROOT_PATH = "/Trajectory"
PARTICLES_PATH = "/Trajectory/Particles"
FIBRES_PATH = "/Trajectory/Fibres"
WALLS_PATH = "/Trajectory/Walls"
#: display colours (linear RGB) and the tube's opacity
_WALL_COLORS = {
    "plane": (0.7, 0.7, 0.7),
    "tube": (0.55, 0.63, 0.71),
    "shaft": (0.82, 0.82, 0.78),
    "helicoid": (0.78, 0.71, 0.47),
}
TUBE_OPACITY = 0.25
SIM_TIME_ATTR = "warpscrew:simTime"


def _default_frame_period(scene: Scene) -> float | None:
    out = scene.output
    if out.every_steps > 0:
        dt = scene.time_step.dt
        return None if dt is None else out.every_steps * float(dt)
    return float(out.every_time)


def _fibre_diameter(scene: Scene) -> float:
    if scene.fibres:
        return float(scene.fibres[0].diameter)
    if scene.screw is not None:
        return float(scene.screw.fibre_diameter)
    return 1e-3


class UsdTrajectoryWriter:
    """Write particle and fibre trajectories as USD time samples.

    ``path``: ``.usdc`` (binary crate, recommended) or ``.usda``. ``scene`` supplies the
    default ``frame_period`` [s] and the fibre width [m] (``fibre_width`` overrides it).
    ``first_frame``: the time code of the first frame written (an integer >= 0).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        scene: Scene,
        *,
        frame_period: float | None = None,
        fibre_width: float | None = None,
        first_frame: int = 0,
        walls: list[dict] | None = None,
    ) -> None:
        from pxr import Sdf, Usd, UsdGeom

        if isinstance(first_frame, bool) or not isinstance(first_frame, (int, np.integer)):
            raise SceneError("usd export", "first_frame", first_frame, "an integer >= 0")
        if first_frame < 0:
            raise SceneError("usd export", "first_frame", first_frame, "an integer >= 0")
        self.first_frame = int(first_frame)

        self._Sdf, self._Usd, self._UsdGeom = Sdf, Usd, UsdGeom
        self.path = os.fspath(path)
        self.scene = scene
        period = _default_frame_period(scene) if frame_period is None else float(frame_period)
        if period is not None and not (math.isfinite(period) and period > 0):
            raise SceneError("usd export", "frame_period", frame_period, "a number > 0")
        self.frame_period = period
        self.fibre_width = float(_fibre_diameter(scene) if fibre_width is None else fibre_width)
        self.frames = 0
        self._closed = False
        self._first_time: float | None = None
        self._last_counts: tuple[int, int] | None = None

        # an anonymous in-memory layer, exported to `path` on close
        self._stage = Usd.Stage.CreateInMemory()
        stage = self._stage
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        root = UsdGeom.Xform.Define(stage, ROOT_PATH)
        stage.SetDefaultPrim(root.GetPrim())
        root.GetPrim().SetDocumentation(f"warpscrew trajectory of scene {scene.name!r}")
        self._time_attr = root.GetPrim().CreateAttribute(SIM_TIME_ATTR, Sdf.ValueTypeNames.Double)
        self._points = UsdGeom.Points.Define(stage, PARTICLES_PATH)
        self._curves: UsdGeom.BasisCurves | None = None
        self._turning: list[tuple[Any, np.ndarray]] = []  # (rotate op, axis) per turning wall
        for i, wall in enumerate(walls or ()):
            self._define_wall(i, wall)

    def _define_wall(self, index: int, wall: dict) -> None:
        """One wall prim under ``WALLS_PATH`` (see the module docstring)."""
        from pxr import Gf, Vt

        from .recording import _frame, cylinder_mesh

        UsdGeom = self._UsdGeom
        kind = wall.get("kind")
        from pxr import Tf

        name = Tf.MakeValidIdentifier(str(wall.get("name", f"{kind}_{index}")))
        if self._stage.GetPrimAtPath(f"{WALLS_PATH}/{name}"):
            name = f"{name}_{index}"  # two walls of one name: both shown
        mesh = UsdGeom.Mesh.Define(self._stage, f"{WALLS_PATH}/{name}")
        mesh.GetPrim().SetCustomDataByKey("warpscrew:kind", str(kind))
        origin = np.zeros(3)
        axis = None
        if kind == "plane":
            point = np.asarray(wall["point"], dtype=np.float64).reshape(3)
            normal = np.asarray(wall["normal"], dtype=np.float64).reshape(3)
            normal /= np.linalg.norm(normal)
            u, w = _frame(normal)
            half = 0.5 * float(wall.get("size", 0.2))
            verts = point + half * np.array([-u - w, u - w, u + w, -u + w])
            tris = np.array([[0, 1, 2], [0, 2, 3]])
        elif kind in ("tube", "shaft"):
            origin = np.asarray(wall["origin"], dtype=np.float64).reshape(3)
            axis = np.asarray(wall["axis"], dtype=np.float64).reshape(3)
            axis = axis / np.linalg.norm(axis)
            verts, tris = cylinder_mesh(float(wall["radius"]), float(wall["length"]), axis)
        elif kind == "helicoid":
            verts = np.asarray(wall["vertices"], dtype=np.float64).reshape(-1, 3)
            tris = np.asarray(wall.get("triangles", wall.get("indices")), dtype=np.int64)
            if wall.get("rotates") and "origin" in wall and "axis" in wall:
                origin = np.asarray(wall["origin"], dtype=np.float64).reshape(3)
                axis = np.asarray(wall["axis"], dtype=np.float64).reshape(3)
                axis = axis / np.linalg.norm(axis)
                verts = verts - origin  # in its own frame, turned about the axis
        else:
            mesh.GetPrim().SetActive(False)  # a kind this exporter does not draw
            return
        tris = np.asarray(tris, dtype=np.int32).reshape(-1, 3)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(verts, dtype=np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tris), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.reshape(-1)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        mesh.CreateDisplayColorAttr([Gf.Vec3f(*_WALL_COLORS.get(str(kind), (0.6, 0.6, 0.6)))])
        if kind == "tube":
            mesh.CreateDisplayOpacityAttr([TUBE_OPACITY])
        if kind in ("shaft", "tube") or axis is not None:
            mesh.AddTranslateOp().Set(Gf.Vec3d(*origin.tolist()))
        if kind == "shaft" or (kind == "helicoid" and axis is not None):
            rotate = mesh.AddTransformOp(opSuffix="spin")
            rotate.Set(Gf.Matrix4d(1.0))
            self._turning.append((rotate, axis))

    def _define_curves(self) -> None:
        UsdGeom = self._UsdGeom
        curves = UsdGeom.BasisCurves.Define(self._stage, FIBRES_PATH)
        curves.CreateTypeAttr(UsdGeom.Tokens.linear)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        self._curves = curves

    def write_frame(
        self,
        time: float,
        positions: np.ndarray,
        radii: np.ndarray,
        fibre_nodes: np.ndarray | None = None,
        velocities: np.ndarray | None = None,
        shaft_angle: float | None = None,
    ) -> None:
        """Add one frame at simulated ``time`` [s]: ``positions`` (N, 3) [m], ``radii`` (N,)
        [m], optional ``fibre_nodes`` (n_fibres, n_nodes, 3) [m], ``velocities`` (N, 3)
        [m/s] and ``shaft_angle`` [rad] (the shafts' and a rigid flight's turn about their
        axis, right-hand rule). Arrays are converted once to float32 ``Vt`` arrays (no
        per-particle loop)."""
        if self._closed:
            raise RuntimeError(f"UsdTrajectoryWriter({self.path!r}) is closed")
        from pxr import Vt

        code = float(self.first_frame + self.frames)
        pos = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1, 3)
        rad = np.ascontiguousarray(radii, dtype=np.float32).reshape(-1)
        if rad.shape[0] != pos.shape[0]:
            raise SceneError("usd export", "radii", rad.shape[0], f"{pos.shape[0]} values")
        self._points.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pos), code)
        self._points.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(2.0 * rad), code)
        if velocities is not None:
            vel = np.ascontiguousarray(velocities, dtype=np.float32).reshape(-1, 3)
            if vel.shape != pos.shape:
                raise SceneError("usd export", "velocities", vel.shape, f"shape {pos.shape}")
            self._points.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(vel), code)

        if fibre_nodes is not None:
            nodes = np.ascontiguousarray(fibre_nodes, dtype=np.float32)
            if nodes.ndim != 3 or nodes.shape[-1] != 3:
                raise SceneError(
                    "usd export", "fibre_nodes", nodes.shape, "shape (n_fibres, n_nodes, 3)"
                )
            if self._curves is None:
                self._define_curves()
            curves = self._curves
            counts = (nodes.shape[0], nodes.shape[1])
            if counts != self._last_counts:
                # topology changes are rare: sample it only when it changes
                vc = Vt.IntArray.FromNumpy(np.full(counts[0], counts[1], dtype=np.int32))
                curves.GetCurveVertexCountsAttr().Set(vc, code)
                curves.GetWidthsAttr().Set(Vt.FloatArray([self.fibre_width]), code)
                self._last_counts = counts
            curves.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(nodes.reshape(-1, 3)), code)

        if shaft_angle is not None and self._turning:
            from pxr import Gf

            degrees = math.degrees(float(shaft_angle))
            for op, axis in self._turning:
                turn = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(*axis.tolist()), degrees))
                op.Set(turn, code)
        self._time_attr.Set(float(time), code)
        if self._first_time is None:
            self._first_time = float(time)
        elif self.frame_period is None and self.frames == 1:
            # no cadence in the scene: the spacing of the first two frames
            self.frame_period = float(time) - self._first_time
        self.frames += 1

    def close(self) -> None:
        """Set the stage's time range and rate and write the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        stage = self._stage
        stage.SetStartTimeCode(float(self.first_frame))
        stage.SetEndTimeCode(float(self.first_frame + max(self.frames - 1, 0)))
        period = self.frame_period
        if period is not None and period > 0:
            stage.SetTimeCodesPerSecond(1.0 / period)
            stage.SetFramesPerSecond(1.0 / period)
        stage.GetRootLayer().Export(self.path)

    def __enter__(self) -> UsdTrajectoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
