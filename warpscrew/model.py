"""Scene -> Model: the static, device-resident description of a simulation.

The Model holds what does not change during a run (radii, masses, materials, pair tables, walls,
the screw's generated geometry); the :class:`~warpscrew.state.State` holds what does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import warp as wp

from .coarse import coarse_fill
from .contact import PairTable
from .errors import SceneError
from .fill import expand_fill, max_radius
from .rigid_blade import RigidBlade
from .scene import Plane, Scene, Shaft, Tube


@dataclass
class ParticleInit:
    """Host arrays of the initial particles (N rows), all float64, SI."""

    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    radius: np.ndarray
    material: np.ndarray  # (N,) int material index


@dataclass
class WallSet:
    planes: list[Plane] = field(default_factory=list)
    tubes: list[Tube] = field(default_factory=list)
    shafts: list[Shaft] = field(default_factory=list)
    shaft_ramp: list[float] = field(default_factory=list)
    shaft_start: list[float] = field(default_factory=list)  # at rest until then [s]
    helicoid: RigidBlade | None = None  # a rigid screw flight (its history slot is the last)

    @property
    def slot_count(self) -> int:
        return len(self.planes) + len(self.tubes) + len(self.shafts) + (self.helicoid is not None)


def expand_particles(scene: Scene, screw_geometry=None) -> ParticleInit:
    """Explicit spheres followed by every fill, deterministically."""
    names = [m.name for m in scene.materials]
    pos = [scene.spheres.position]
    vel = [scene.spheres.velocity]
    ang = [scene.spheres.angular_velocity]
    rad = [scene.spheres.radius]
    mat = [np.array([names.index(m) for m in scene.spheres.material], dtype=np.int32)]
    for k, fill in enumerate(scene.fills):
        # settings.coarse_graining: N / f^3 particles of radius f r (warpscrew/coarse.py)
        fill = coarse_fill(fill, scene.settings.coarse_graining, k)
        if fill.region == "screw":
            if screw_geometry is None:
                raise SceneError(f"fill {k}", "region", "screw", "a scene with a screw")
            region = screw_geometry.fill_region(max_radius(fill))
            p, r = expand_fill(fill, k, scene, accept=screw_geometry.fill_accept, region=region)
        else:
            p, r = expand_fill(fill, k, scene)
        pos.append(p)
        rad.append(r)
        vel.append(np.zeros_like(p))
        ang.append(np.zeros_like(p))
        mat.append(np.full(len(r), names.index(fill.material), dtype=np.int32))
    return ParticleInit(
        position=np.concatenate(pos).reshape(-1, 3),
        velocity=np.concatenate(vel).reshape(-1, 3),
        angular_velocity=np.concatenate(ang).reshape(-1, 3),
        radius=np.concatenate(rad),
        material=np.concatenate(mat).astype(np.int32),
    )


class Model:
    """Device arrays built from a scene. Shapes: N particles, M materials.

    Attributes:
        particle_radius: (N,) float32 [m]; particle_mass: (N,) [kg];
        particle_inertia: (N,) [kg m^2] = 2/5 m r^2; particle_material: (N,) int32.
        pair_table: host :class:`PairTable`; pairs: device ``PairParams``; walls: device ``Walls``.
        precision: ``settings.precision``; position_vec: the Warp type of particle positions
        (``wp.vec3``, or ``wp.vec3d`` for float64), position_dtype: its numpy scalar type
        (kernels/precision.py says why only positions follow it).
    """

    def __init__(self, scene: Scene, device: str, *, screw_geometry=None) -> None:
        from .kernels.particle_contact import PairParams, Walls

        self.scene = scene
        self.device = device
        self.screw_geometry = screw_geometry
        self.init = expand_particles(scene, screw_geometry)
        from .kernels.precision import position_numpy, position_vector

        self.precision = scene.settings.precision
        self.position_vec = position_vector(self.precision)
        self.position_dtype = position_numpy(self.precision)
        n = len(self.init.radius)
        self.particle_count = n
        names = [m.name for m in scene.materials]
        density = np.array([m.density for m in scene.materials])
        r = self.init.radius
        mass = density[self.init.material] * (4.0 / 3.0) * math.pi * r**3 if n else np.zeros(0)
        self.particle_mass_host = mass
        self.particle_radius_max = float(r.max()) if n else 0.0
        self.particle_radius_min = float(r.min()) if n else 0.0

        particle_materials = {names[i] for i in np.unique(self.init.material)} if n else set()
        self.particle_materials = particle_materials
        from .feed import FeedSpec  # screw.feed = "open": particles inserted later (feed.py)

        self.feed = FeedSpec.for_model(self, scene, screw_geometry)
        # one radius and one material for every sphere, now and for the whole run (no open
        # feed to insert others): the pair kernel then takes sphere j's radius, mass and
        # material from sphere i's instead of gathering them (kernels/particle_pairs.py,
        # ``uniform``; the same values, so bitwise the general kernel)
        self.uniform_particles = bool(
            n
            and self.feed is None
            and (r == r[0]).all()
            and (self.init.material == self.init.material[0]).all()
        )
        self.pair_table = PairTable.from_scene(scene, particle_materials)

        with wp.ScopedDevice(device):
            self.particle_radius = wp.array(r.astype(np.float32), dtype=float)
            self.particle_mass = wp.array(mass.astype(np.float32), dtype=float)
            self.particle_inertia = wp.array((0.4 * mass * r**2).astype(np.float32), dtype=float)
            self.particle_material = wp.array(self.init.material, dtype=int)

            pairs = PairParams()
            m = len(scene.materials)
            pt = self.pair_table
            pairs.youngs = wp.array(pt.youngs.ravel().astype(np.float32), dtype=float)
            pairs.shear = wp.array(pt.shear.ravel().astype(np.float32), dtype=float)
            pairs.damping = wp.array(pt.damping.ravel().astype(np.float32), dtype=float)
            pairs.friction = wp.array(pt.friction.ravel().astype(np.float32), dtype=float)
            pairs.rolling = wp.array(pt.rolling.ravel().astype(np.float32), dtype=float)
            pairs.cohesion = wp.array(pt.cohesion.ravel().astype(np.float32), dtype=float)
            pairs.material_count = m
            self.pairs = pairs

            self.wall_set = self._collect_walls(scene, screw_geometry)
            if self.wall_set.helicoid is not None and n:
                self.wall_set.helicoid.check_particles(self.particle_radius_max)
            self.walls = self._device_walls(Walls, names)

    # ------------------------------------------------------------------------------------
    @staticmethod
    def _collect_walls(scene: Scene, screw_geometry) -> WallSet:
        ws = WallSet(
            planes=list(scene.planes),
            tubes=list(scene.tubes),
            shafts=list(scene.shafts),
            shaft_ramp=[0.0] * len(scene.shafts),
            shaft_start=[0.0] * len(scene.shafts),
        )
        if screw_geometry is not None:
            ws.planes.extend(screw_geometry.planes)
            tube, shaft = screw_geometry.tube, screw_geometry.shaft
            if screw_geometry.periodic:
                # particles are wrapped into the section only when the neighbour list is
                # rebuilt (simulation.py), so they may stray past a seam by half the skin:
                # the particles' tube and shaft extend one section length beyond both ends
                ext = screw_geometry.length
                a = np.asarray(screw_geometry.axis, dtype=np.float64)
                back = tuple((np.asarray(tube.origin) - ext * a).tolist())
                tube = replace(tube, origin=back, length=tube.length + 2 * ext)
                shaft = replace(shaft, origin=back, length=shaft.length + 2 * ext)
            ws.tubes.append(tube)
            ws.shafts.append(shaft)
            ws.shaft_ramp.append(screw_geometry.design.ramp_time)
            ws.shaft_start.append(screw_geometry.design.start_time)
            if screw_geometry.design.blade == "rigid":
                ws.helicoid = RigidBlade.from_screw(screw_geometry)
        return ws

    def _device_walls(self, Walls, names: list[str]):
        ws = self.wall_set

        def vecs(items, attr):
            a = np.array([getattr(x, attr) for x in items], dtype=np.float32).reshape(-1, 3)
            if attr in ("normal", "axis") and len(a):
                a /= np.linalg.norm(a, axis=1, keepdims=True)
            return wp.array(a if len(a) else np.zeros((1, 3), np.float32), dtype=wp.vec3)

        def scalars(values, dtype=np.float32, wdtype=float):
            a = np.array(values, dtype=dtype).reshape(-1)
            return wp.array(a if len(a) else np.zeros(1, dtype), dtype=wdtype)

        w = Walls()
        w.plane_point = vecs(ws.planes, "point")
        w.plane_normal = vecs(ws.planes, "normal")
        w.plane_material = scalars([names.index(p.material) for p in ws.planes], np.int32, int)
        w.plane_count = len(ws.planes)
        w.tube_origin = vecs(ws.tubes, "origin")
        w.tube_axis = vecs(ws.tubes, "axis")
        w.tube_radius = scalars([t.radius for t in ws.tubes])
        w.tube_length = scalars([t.length for t in ws.tubes])
        w.tube_material = scalars([names.index(t.material) for t in ws.tubes], np.int32, int)
        w.tube_count = len(ws.tubes)
        w.shaft_origin = vecs(ws.shafts, "origin")
        w.shaft_axis = vecs(ws.shafts, "axis")
        w.shaft_radius = scalars([s.radius for s in ws.shafts])
        w.shaft_length = scalars([s.length for s in ws.shafts])
        w.shaft_material = scalars([names.index(s.material) for s in ws.shafts], np.int32, int)
        w.shaft_omega = scalars([s.angular_velocity for s in ws.shafts])
        w.shaft_ramp_time = scalars(ws.shaft_ramp)
        w.shaft_start_time = scalars(ws.shaft_start)
        w.shaft_count = len(ws.shafts)
        w.slot_count = max(ws.slot_count, 1)
        if ws.helicoid is not None:
            w.helicoid = ws.helicoid.to_struct(names)
        return w
