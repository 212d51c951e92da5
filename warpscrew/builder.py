"""Scripted scenes: :class:`SceneBuilder` has the same expressive power as the USD format."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import SceneError
from .scene import (
    Bonding,
    Fibre,
    Interaction,
    Material,
    MeshWall,
    Output,
    ParticleFill,
    Plane,
    Scene,
    ScrewDesign,
    Settings,
    Shaft,
    Spheres,
    TimeStep,
    Tube,
    Vec3,
)


class SceneBuilder:
    """Collects entities, then :meth:`build` validates them into a :class:`Scene`.

    Example::

        b = SceneBuilder(gravity=(0.0, 0.0, -9.81))
        b.add_material("glass", youngs_modulus=4.8e10, poisson_ratio=0.2, density=2800.0)
        b.set_interaction("glass", "glass", restitution=0.9, friction=0.3)
        b.add_sphere(position=(0, 0, 0.1), radius=0.01, material="glass")
        b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="glass")
        scene = b.build()
    """

    def __init__(self, gravity: Vec3 = (0.0, 0.0, -9.81), *, name: str = "scene") -> None:
        self.name = name
        self.gravity = tuple(float(g) for g in gravity)
        self.description = ""
        self.duration = 0.1
        self._materials: dict[str, Material] = {}
        self._interactions: dict[tuple[str, str], Interaction] = {}
        self._bondings: dict[tuple[str, str], Bonding] = {}
        # spheres added one by one wait in these lists; add_spheres and build move them into
        # _blocks of arrays (in order), so millions of spheres from arrays never loop in Python
        self._pos: list[Vec3] = []
        self._rad: list[float] = []
        self._vel: list[Vec3] = []
        self._ang: list[Vec3] = []
        self._mat: list[str] = []
        self._blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple]] = []
        self._block_count = 0  # spheres in _blocks
        self._planes: list[Plane] = []
        self._tubes: list[Tube] = []
        self._shafts: list[Shaft] = []
        self._meshes: list[MeshWall] = []
        self._fibres: list[Fibre] = []
        self._fills: list[ParticleFill] = []
        self._screw: ScrewDesign | None = None
        self.time_step = TimeStep()
        self.settings = Settings()
        self.output = Output()

    # materials --------------------------------------------------------------------------
    def add_material(
        self, name: str, *, youngs_modulus: float, poisson_ratio: float, density: float
    ) -> SceneBuilder:
        """A material: E [Pa], nu [-], rho [kg/m^3]."""
        self._materials[name] = Material(name, youngs_modulus, poisson_ratio, density)
        return self

    def set_interaction(
        self,
        material_a: str,
        material_b: str,
        *,
        restitution: float,
        friction: float,
        rolling_friction: float = 0.0,
        cohesion_energy: float = 0.0,
    ) -> SceneBuilder:
        """Contact properties of a material pair (symmetric); ``cohesion_energy`` [J/m^2] is
        the JKR work of adhesion (docs/cohesion.md)."""
        it = Interaction(
            material_a, material_b, restitution, friction, rolling_friction, cohesion_energy
        )
        self._interactions[it.key] = it
        return self

    def set_bonding(
        self,
        material_a: str,
        material_b: str,
        *,
        normal_stiffness_per_area: float,
        shear_stiffness_per_area: float,
        normal_strength: float,
        shear_strength: float,
        radius_ratio: float = 1.0,
        formation_time: float = 0.0,
    ) -> SceneBuilder:
        """Parallel bonds between spheres of a material pair (scene.Bonding: stiffnesses
        [N/m^3], strengths [Pa], bond radius ratio [-], formation time [s])."""
        bd = Bonding(
            material_a, material_b, normal_stiffness_per_area, shear_stiffness_per_area,
            normal_strength, shear_strength, radius_ratio, formation_time,
        )  # fmt: skip
        self._bondings[bd.key] = bd
        return self

    # particles --------------------------------------------------------------------------
    def add_sphere(
        self,
        *,
        position: Vec3,
        radius: float,
        material: str,
        velocity: Vec3 = (0.0, 0.0, 0.0),
        angular_velocity: Vec3 = (0.0, 0.0, 0.0),
    ) -> int:
        """One sphere; returns its index. Position [m], radius [m], velocity [m/s],
        angular velocity [rad/s]."""
        self._pos.append(tuple(position))
        self._rad.append(radius)
        self._vel.append(tuple(velocity))
        self._ang.append(tuple(angular_velocity))
        self._mat.append(material)
        return self._block_count + len(self._rad) - 1

    def _flush_spheres(self) -> None:
        """Move the one-by-one spheres into a block of arrays."""
        n = len(self._rad)
        if not n:
            return
        self._blocks.append(
            (
                np.asarray(self._pos, dtype=np.float64).reshape(n, 3),
                np.asarray(self._rad, dtype=np.float64).reshape(n),
                np.asarray(self._vel, dtype=np.float64).reshape(n, 3),
                np.asarray(self._ang, dtype=np.float64).reshape(n, 3),
                tuple(self._mat),
            )
        )
        self._block_count += n
        self._pos, self._rad, self._vel, self._ang, self._mat = [], [], [], [], []

    def add_spheres(
        self,
        *,
        positions: np.ndarray,
        radii: np.ndarray | float,
        material: str,
        velocities: np.ndarray | None = None,
        angular_velocities: np.ndarray | None = None,
    ) -> SceneBuilder:
        """Many spheres at once: positions (N, 3) [m], radii (N,) or a scalar [m], velocities
        (N, 3) [m/s] and angular velocities (N, 3) [rad/s] (zero when None)."""
        positions = np.array(positions, dtype=np.float64).reshape(-1, 3)
        n = positions.shape[0]
        radii = np.array(np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,)))

        def per_sphere(values: np.ndarray | None, key: str) -> np.ndarray:
            if values is None:
                return np.zeros((n, 3))
            a = np.array(values, dtype=np.float64)
            if a.shape != (n, 3):
                raise SceneError(
                    "spheres", key, f"shape {a.shape}", f"shape ({n}, 3), one row per sphere"
                )
            return a

        vel = per_sphere(velocities, "velocities")
        ang = per_sphere(angular_velocities, "angular_velocities")
        self._flush_spheres()
        self._blocks.append((positions, radii, vel, ang, (material,) * n))
        self._block_count += n
        return self

    def add_fill(self, **kwargs: Any) -> SceneBuilder:
        """Particles generated deterministically at model build (see :class:`ParticleFill`)."""
        self._fills.append(ParticleFill(**kwargs))
        return self

    # walls ------------------------------------------------------------------------------
    def add_plane(
        self, *, point: Vec3, normal: Vec3, material: str, name: str | None = None
    ) -> SceneBuilder:
        """An infinite plane; particles live on the side ``normal`` points to."""
        name = name or f"plane{len(self._planes)}"
        self._planes.append(Plane(tuple(point), tuple(normal), material, name))
        return self

    def add_box(self, *, lo: Vec3, hi: Vec3, material: str, top: bool = False) -> SceneBuilder:
        """Five (or six with ``top``) inward-facing planes bounding [lo, hi]."""
        for axis in range(3):
            for side, point in ((1.0, lo), (-1.0, hi)):
                if axis == 2 and side < 0 and not top:
                    continue
                n = [0.0, 0.0, 0.0]
                n[axis] = side
                p = [0.0, 0.0, 0.0]
                p[axis] = point[axis]
                self.add_plane(
                    point=tuple(p),
                    normal=tuple(n),
                    material=material,
                    name=f"box_{'xyz'[axis]}{'lo' if side > 0 else 'hi'}",
                )
        return self

    def add_tube(
        self,
        *,
        origin: Vec3,
        axis: Vec3,
        radius: float,
        length: float,
        material: str,
        name: str | None = None,
    ) -> SceneBuilder:
        """The inside of a finite cylinder (open ends)."""
        name = name or f"tube{len(self._tubes)}"
        self._tubes.append(Tube(tuple(origin), tuple(axis), radius, length, material, name))
        return self

    def add_shaft(
        self,
        *,
        origin: Vec3,
        axis: Vec3,
        radius: float,
        length: float,
        material: str,
        angular_velocity: float = 0.0,
        rpm: float | None = None,
        name: str | None = None,
    ) -> SceneBuilder:
        """The outside of a rotating cylinder; ``rpm`` overrides ``angular_velocity`` [rad/s]."""
        if rpm is not None:
            angular_velocity = 2.0 * math.pi * rpm / 60.0
        name = name or f"shaft{len(self._shafts)}"
        self._shafts.append(
            Shaft(tuple(origin), tuple(axis), radius, length, material, angular_velocity, name)
        )
        return self

    def add_mesh(
        self,
        vertices: Any,
        triangles: Any,
        *,
        material: str,
        name: str | None = None,
        axis_point: Vec3 = (0.0, 0.0, 0.0),
        axis: Vec3 = (0.0, 0.0, 1.0),
        angular_velocity: float = 0.0,
        rpm: float | None = None,
        velocity: Vec3 = (0.0, 0.0, 0.0),
        start_time: float = 0.0,
        closed: bool = False,
    ) -> SceneBuilder:
        """A triangle-mesh wall (:class:`~warpscrew.scene.MeshWall`): ``vertices`` (V, 3) [m],
        ``triangles`` (T, 3) indices; optional rotation about ``axis`` through ``axis_point``
        (``rpm`` overrides ``angular_velocity`` [rad/s]) and translation ``velocity`` [m/s]
        from ``start_time`` [s]; ``closed`` demands a closed manifold."""
        if rpm is not None:
            angular_velocity = 2.0 * math.pi * rpm / 60.0
        name = name or f"mesh{len(self._meshes)}"
        wall = MeshWall(
            np.array(vertices, dtype=np.float64),
            np.array(triangles, dtype=np.int64),
            material,
            name,
            tuple(float(x) for x in axis_point),  # type: ignore[arg-type]
            tuple(float(x) for x in axis),  # type: ignore[arg-type]
            float(angular_velocity),
            tuple(float(x) for x in velocity),  # type: ignore[arg-type]
            float(start_time),
            bool(closed),
        )
        wall.validate()  # on entry: the index of a bad triangle is named here
        self._meshes.append(wall)
        return self

    # fibres and screws ------------------------------------------------------------------
    def add_fibre(
        self,
        root: Vec3,
        direction: Vec3,
        length: float,
        diameter: float,
        material: str,
        *,
        segments: int = 8,
        damping: float = 0.05,
        clamped: bool = True,
        carrier: str | None = None,
    ) -> SceneBuilder:
        """A flexible fibre clamped at ``root`` [m] pointing along ``direction``."""
        self._fibres.append(
            Fibre(
                tuple(root),
                tuple(direction),
                length,
                diameter,
                material,
                segments,
                damping,
                clamped,
                carrier,
            )
        )
        return self

    def add_screw(self, **kwargs: Any) -> SceneBuilder:
        """A screw conveyor from the paper's design parameters (see :class:`ScrewDesign`).

        The tube, shaft and blade (fibres or a rigid helicoid) are generated at model build
        from the design, so overrides such as ``screw.spiral_angle_deg`` regenerate them.
        ``feed="open"`` with ``feed_rate`` [kg/s] (or ``feed_fill_level``), ``feed_material``,
        ``feed_radius`` [m] and the other ``feed_*`` keys adds an inlet and an outlet
        (:mod:`warpscrew.feed`).
        """
        if "origin" in kwargs:
            kwargs["origin"] = tuple(kwargs["origin"])
        self._screw = ScrewDesign(**kwargs)
        return self

    # policies ---------------------------------------------------------------------------
    def set_time_step(self, **kwargs: Any) -> SceneBuilder:
        self.time_step = TimeStep(**kwargs)
        return self

    def set_settings(self, **kwargs: Any) -> SceneBuilder:
        self.settings = Settings(**kwargs)
        return self

    def set_output(self, **kwargs: Any) -> SceneBuilder:
        self.output = Output(**kwargs)
        return self

    # ------------------------------------------------------------------------------------
    def build(self) -> Scene:
        """Validate and freeze. Raises :class:`~warpscrew.SceneError` on the first bad value."""
        self._flush_spheres()
        blocks = self._blocks
        spheres = (
            Spheres(
                position=np.concatenate([b[0] for b in blocks]),
                radius=np.concatenate([b[1] for b in blocks]),
                velocity=np.concatenate([b[2] for b in blocks]),
                angular_velocity=np.concatenate([b[3] for b in blocks]),
                material=tuple(m for b in blocks for m in b[4]),
            )
            if self._block_count
            else Spheres.empty()
        )
        scene = Scene(
            name=self.name,
            gravity=self.gravity,  # type: ignore[arg-type]
            materials=tuple(self._materials.values()),
            interactions=tuple(self._interactions.values()),
            bondings=tuple(self._bondings.values()),
            spheres=spheres,
            planes=tuple(self._planes),
            tubes=tuple(self._tubes),
            shafts=tuple(self._shafts),
            meshes=tuple(self._meshes),
            fibres=tuple(self._fibres),
            fills=tuple(self._fills),
            screw=self._screw,
            time_step=self.time_step,
            settings=self.settings,
            output=self.output,
            duration=self.duration,
            description=self.description,
        )
        return scene.validate()
