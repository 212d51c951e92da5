"""Host side of the rigid helicoid flight (``ScrewDesign.blade = "rigid"``).

:class:`RigidBlade` turns a :class:`~warpscrew.screw.ScrewGeometry` into the device struct of
``warpscrew.kernels.helicoid`` (equations there). The flight is made of the screw's
``shaft_material`` (a flight welded to its shaft); it spans r_shaft to
r_tube - rigid_clearance with thickness ``blade_thickness`` and a rounded tip of radius
thickness/2, and turns with the shaft (same omega, start time, ramp and angle as
``ScrewGeometry``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SceneError


@dataclass(frozen=True)
class RigidBlade:
    """The flight in SI units (see ``kernels/helicoid.py``: ``Helicoid``)."""

    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    e1: tuple[float, float, float]
    e2: tuple[float, float, float]
    lead: float  # b = h P / (2 pi) [m/rad]
    period: float  # P / starts [m]
    r_inner: float  # [m]
    r_outer: float  # mid-surface tip radius [m]
    half_thickness: float  # [m]
    length: float  # [m]
    closed: bool
    omega: float  # signed, about +axis [rad/s]
    ramp_time: float  # [s]
    material: str
    start_time: float = 0.0  # [s], at rest until then

    @staticmethod
    def from_screw(geometry) -> RigidBlade:
        d = geometry.design
        half = 0.5 * d.blade_thickness
        r_outer = geometry.tube_radius - d.rigid_clearance - half
        if r_outer <= geometry.shaft_radius:
            raise SceneError(
                "screw",
                "blade_thickness",
                d.blade_thickness,
                f"a flight whose rounded tip (radius thickness/2) fits between "
                f"the shaft and tube_diameter/2 - rigid_clearance "
                f"({geometry.tube_radius - d.rigid_clearance:g} m)",
            )
        return RigidBlade(
            origin=tuple(float(v) for v in geometry.origin),
            axis=tuple(float(v) for v in geometry.axis),
            e1=tuple(float(v) for v in geometry.e1),
            e2=tuple(float(v) for v in geometry.e2),
            lead=geometry.handed * geometry.pitch / (2.0 * math.pi),
            period=geometry.pitch / d.starts,
            r_inner=geometry.shaft_radius,
            r_outer=r_outer,
            half_thickness=half,
            length=geometry.length,
            closed=not geometry.periodic,
            omega=geometry.omega,
            ramp_time=d.ramp_time,
            material=d.shaft_material,
            start_time=d.start_time,
        )

    def check_particles(self, radius_max: float) -> None:
        """One history slot serves the nearest sheet: refuse particles that could touch two
        sheets at once. The normal gap between neighbouring sheet faces at radius r is
        period r / sqrt(b^2 + r^2) - 2 (t/2), smallest at the shaft."""
        r = self.r_inner
        gap = self.period * r / math.sqrt(self.lead**2 + r * r) - 2.0 * self.half_thickness
        if gap <= 2.0 * radius_max:
            raise SceneError(
                "screw",
                "pitch / starts",
                self.period,
                f"a pitch / starts whose gap between flight faces at the shaft "
                f"({gap:.4g} m) exceeds the largest particle diameter "
                f"({2.0 * radius_max:.4g} m)",
            )

    def to_struct(self, material_names: list[str]):
        from .kernels.helicoid import Helicoid

        h = Helicoid()
        h.origin = _vec(self.origin)
        h.axis = _vec(self.axis)
        h.e1 = _vec(self.e1)
        h.e2 = _vec(self.e2)
        h.lead = self.lead
        h.period = self.period
        h.r_inner = self.r_inner
        h.r_outer = self.r_outer
        h.half_thickness = self.half_thickness
        h.length = self.length
        h.closed = int(self.closed)
        h.omega = self.omega
        h.start_time = self.start_time
        h.ramp_time = self.ramp_time
        h.material = material_names.index(self.material)
        return h

    def sheet_point(
        self, r: np.ndarray, theta: np.ndarray, angle: float = 0.0, sheet: int = 0
    ) -> np.ndarray:
        """Points S(r, theta) (..., 3) [m] of sheet ``sheet`` of the mid-surface at screw angle
        ``angle`` [rad]: z = b (theta - angle) + sheet P / starts (host float64, for tests)."""
        r, theta = np.broadcast_arrays(np.asarray(r, float), np.asarray(theta, float))
        z = self.lead * (theta - angle) + sheet * self.period
        o, a, e1, e2 = (np.asarray(v) for v in (self.origin, self.axis, self.e1, self.e2))
        return (
            o
            + z[..., None] * a
            + r[..., None] * (np.cos(theta)[..., None] * e1 + np.sin(theta)[..., None] * e2)
        )

    def sheet_normal(self, r: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Unit normals (b sin th e1 - b cos th e2 + r a) / sqrt(b^2 + r^2) (..., 3)."""
        r, theta = np.broadcast_arrays(np.asarray(r, float), np.asarray(theta, float))
        a, e1, e2 = (np.asarray(v) for v in (self.axis, self.e1, self.e2))
        b = self.lead
        n = b * np.sin(theta)[..., None] * e1 - b * np.cos(theta)[..., None] * e2 + r[..., None] * a
        return n / np.sqrt(b * b + r * r)[..., None]


def _vec(v):
    import warp as wp

    return wp.vec3(float(v[0]), float(v[1]), float(v[2]))
