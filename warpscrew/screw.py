"""Screw generator: the paper's design parameters -> tube, shaft, fibre blade, kinematics.

Conventions (documented in ScrewDesign):
* Axis ``a`` from ``design.origin`` tilted ``inclination_deg`` above +x in the x-z plane;
  (e1, e2, a) is a right-handed frame with e2 = +y.
* A right-handed helix at the root radius r_s is s = c phi (c = P / 2 pi, phi about +a);
  a left-handed one is s = -c phi. Rotating a right-handed screw by +theta about +a moves its
  surface towards -a at fixed phi, so the shaft turns at omega_signed = -h omega (h = +1 right,
  -1 left): positive rpm conveys along +a for either hand.
* Periodic feed: the section is a whole number of pitches long (closest to ``design.length``,
  at least one) so the blade itself is periodic; closed feed: end plates at s = 0 and s = L.
* Kinematics: at rest until ``design.start_time``, then a linear ramp over ``ramp_time`` to
  omega_signed (:func:`drive_speed`, :func:`drive_angle`; the kernels' twin is
  kernels/drive.py): every part that turns with the screw reads these.
* Fibres are clamped radially at the shaft surface, spaced d_s + d_j along the root helix
  (Eq. 8), and start pre-bent on a circular arc that trails the rotation and ends with the tip
  touching the wall when the fibre is longer than the clearance (the brush as inserted).
"""

from __future__ import annotations

import math

import numpy as np

from .scene import Fibre, Plane, Scene, ScrewDesign, Shaft, Tube


def drive_speed(omega: float, start_time: float, ramp_time: float, t: float) -> float:
    """omega(t) [rad/s] of a drive at rest until t0 = ``start_time`` [s], then ramped linearly
    from rest over T = ``ramp_time`` [s] to ``omega``: 0 for t < t0, omega min(1, (t - t0) / T)
    after (omega at once without a ramp). The host twin (float64) of kernels/drive.py."""
    tau = t - start_time
    if tau < 0.0:
        return 0.0
    if ramp_time > 0.0:
        return omega * min(tau / ramp_time, 1.0)
    return omega


def drive_angle(omega: float, start_time: float, ramp_time: float, t: float) -> float:
    """phi(t) [rad], the integral of :func:`drive_speed` from 0: with tau = max(t - t0, 0),
    omega tau^2 / (2 T) for tau < T, omega (tau - T / 2) after, omega tau without a ramp."""
    tau = max(t - start_time, 0.0)
    if ramp_time > 0.0:
        if tau < ramp_time:
            return omega * tau * tau / (2.0 * ramp_time)
        return omega * (tau - 0.5 * ramp_time)
    return omega * tau


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e2 = np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e2, axis)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    return e1, e2


def bent_arc(
    root_radius: float, length: float, wall_radius: float, nodes: int
) -> tuple[np.ndarray, np.ndarray]:
    """A fibre of ``length`` clamped radially at ``root_radius``, bent on a circular arc (in the
    plane normal to the axis, trailing towards -phi) so its tip lies at ``wall_radius``.

    Returns polar coordinates of the nodes: radius (nodes,), angle (nodes,) [rad] (<= 0), and
    the tangent angle psi along the arc via the second array's companion (see callers).
    Straight (psi = 0) when the fibre does not reach the wall.
    """
    s = np.linspace(0.0, length, nodes)
    if root_radius + length <= wall_radius:
        return root_radius + s, np.zeros(nodes)

    def tip_radius(kappa: float) -> float:
        psi = kappa * length
        x = root_radius + math.sin(psi) / kappa
        y = -(1.0 - math.cos(psi)) / kappa
        return math.hypot(x, y)

    # tip radius falls monotonically as the curvature grows from 0 to pi / (2 L)
    lo, hi = 1e-9, math.pi / (2.0 * length)
    if tip_radius(hi) > wall_radius:
        hi = math.pi / length
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if tip_radius(mid) > wall_radius:
            lo = mid
        else:
            hi = mid
    kappa = 0.5 * (lo + hi)
    psi = kappa * s
    x = root_radius + np.sin(psi) / kappa
    y = -(1.0 - np.cos(psi)) / kappa
    return np.hypot(x, y), np.arctan2(y, x)


class ScrewGeometry:
    """Everything generated from ``scene.screw`` (a :class:`ScrewDesign`)."""

    def __init__(self, scene: Scene) -> None:
        d: ScrewDesign = scene.screw  # type: ignore[assignment]
        self.design = d
        self.axis = tuple(float(x) for x in d.axis)
        a = np.asarray(self.axis)
        self.e1, self.e2 = _frame(a)
        self.origin = tuple(float(x) for x in d.origin)
        self.pitch = d.helix_pitch
        self.periodic = d.feed == "periodic"
        if self.periodic:
            self.length = self.pitch * max(1, round(d.length / self.pitch))
        else:
            self.length = d.length
        self.tube_radius = 0.5 * d.tube_diameter
        self.shaft_radius = 0.5 * d.shaft_diameter
        self.handed = 1.0 if d.handedness == "right" else -1.0
        self.omega = -self.handed * d.angular_velocity  # signed, about +axis
        self.tube = Tube(
            self.origin, self.axis, self.tube_radius, self.length, d.tube_material, "screw_tube"
        )
        self.shaft = Shaft(
            self.origin,
            self.axis,
            self.shaft_radius,
            self.length,
            d.shaft_material,
            self.omega,
            "screw_shaft",
        )
        self.planes: list[Plane] = []
        if not self.periodic:
            o = np.asarray(self.origin)
            self.planes = [
                Plane(tuple(o), tuple(a), d.tube_material, "screw_inlet_plate"),
                Plane(tuple(o + a * self.length), tuple(-a), d.tube_material, "screw_outlet_plate"),
            ]
        self.fibres: list[Fibre] = []
        self.fibre_nodes0 = np.zeros((0, 0, 3))
        self.fibre_tangents0 = np.zeros((0, 0, 3))
        if d.blade == "fibre":
            self._make_fibres(d)

    # ------------------------------------------------------------------------------------
    def root_angles(self) -> list[tuple[float, float]]:
        """(phi, s) of every fibre root along the helix of each start."""
        d = self.design
        c = self.pitch / (2.0 * math.pi)
        spacing = d.fibre_diameter + d.fibre_gap
        per_turn_len = math.hypot(2.0 * math.pi * self.shaft_radius, self.pitch)
        per_turn = max(1, int(math.floor(per_turn_len / spacing)))
        turns = self.length / self.pitch
        count = (
            int(math.floor(per_turn * turns + 1e-9))
            if self.periodic
            else int(math.floor(per_turn * turns)) + 1
        )
        out = []
        dphi = 2.0 * math.pi / per_turn
        for k in range(d.starts):
            phi0 = 2.0 * math.pi * k / d.starts
            for m in range(count):
                phi = m * dphi
                s = c * phi
                if not self.periodic and s > self.length:
                    break
                out.append((phi0 + self.handed * phi, s))
        return out

    def _make_fibres(self, d: ScrewDesign) -> None:
        nodes = d.fibre_segments + 1
        radius, ang = bent_arc(
            self.shaft_radius, d.fibre_length, self.tube_radius - 0.5 * d.fibre_diameter, nodes
        )
        # bent_arc trails towards -phi, i.e. against a rotation with omega_signed > 0
        if self.omega < 0:
            ang = -ang
        o = np.asarray(self.origin)
        a = np.asarray(self.axis)
        all_nodes = []
        all_tangents = []
        for phi, s in self.root_angles():
            theta = phi + ang
            pts = (
                o
                + s * a
                + radius[:, None]
                * (np.cos(theta)[:, None] * self.e1 + np.sin(theta)[:, None] * self.e2)
            )
            tang = np.gradient(pts, axis=0)
            tang /= np.linalg.norm(tang, axis=1, keepdims=True)
            root = pts[0]
            direction = pts[0] - (o + s * a)
            direction /= np.linalg.norm(direction)
            self.fibres.append(
                Fibre(
                    tuple(root),
                    tuple(direction),
                    d.fibre_length,
                    d.fibre_diameter,
                    d.fibre_material,
                    d.fibre_segments,
                    d.fibre_damping,
                    True,
                    "screw",
                )
            )
            all_nodes.append(pts)
            all_tangents.append(tang)
        self.fibre_nodes0 = np.asarray(all_nodes)
        self.fibre_tangents0 = np.asarray(all_tangents)

    # ---- kinematics ---------------------------------------------------------------------
    def omega_at(self, t: float) -> float:
        """Signed shaft speed about +axis [rad/s]: at rest until ``design.start_time``, then
        the linear ramp over ``design.ramp_time`` (:func:`drive_speed`)."""
        d = self.design
        return drive_speed(self.omega, d.start_time, d.ramp_time, t)

    def angle_at(self, t: float) -> float:
        """Shaft rotation angle [rad] at time t (integral of omega_at, :func:`drive_angle`)."""
        d = self.design
        return drive_angle(self.omega, d.start_time, d.ramp_time, t)

    # ---- filling ------------------------------------------------------------------------
    def fill_region(self, rmax: float) -> tuple[np.ndarray, np.ndarray]:
        o = np.asarray(self.origin)
        a = np.asarray(self.axis)
        ends = np.array([o, o + a * self.length])
        ext = self.tube_radius * np.sqrt(np.clip(1.0 - a**2, 0.0, 1.0))
        return ends.min(axis=0) - ext, ends.max(axis=0) + ext

    def fill_accept(self, pts: np.ndarray, rmax: float) -> np.ndarray:
        """Inside the annulus with a margin, clear of the ends and of the initial blade."""
        o = np.asarray(self.origin)
        a = np.asarray(self.axis)
        rel = pts - o
        s = rel @ a
        rho = np.linalg.norm(rel - s[:, None] * a, axis=1)
        margin = 1.05 * rmax
        ok = (rho > self.shaft_radius + margin) & (rho < self.tube_radius - margin)
        ok &= (s > margin) & (s < self.length - margin)
        d = self.design
        if d.blade == "fibre" and len(self.fibre_nodes0):
            ok &= self._clear_of_fibres(pts, ok, rmax + 0.5 * d.fibre_diameter + 0.05 * rmax)
        elif d.blade == "rigid":
            ok &= self.helicoid_distance(pts) > rmax + 0.5 * d.blade_thickness + 0.05 * rmax
        return ok

    def _clear_of_fibres(self, pts: np.ndarray, mask: np.ndarray, clearance: float) -> np.ndarray:
        """True where a point is farther than ``clearance`` from every fibre segment."""
        a = self.fibre_nodes0[:, :-1].reshape(-1, 3)
        b = self.fibre_nodes0[:, 1:].reshape(-1, 3)
        ab = b - a
        ab2 = np.einsum("ij,ij->i", ab, ab)
        out = np.ones(len(pts), dtype=bool)
        idx = np.flatnonzero(mask)
        seg_lo = np.minimum(a, b)
        seg_hi = np.maximum(a, b)
        # a segment whose bounding box lies farther than the clearance from a chunk's box is
        # farther than it from every point of the chunk (the lattice comes in layers, so a
        # chunk is a thin slab and meets few fibres); the margin keeps rounding out of it, and
        # the kept segments' distances are the same expressions: the same mask
        reach = clearance * (1.0 + 1e-6) + 1e-12
        for start in range(0, len(idx), 2048):
            sel = idx[start : start + 2048]
            chunk = pts[sel]
            near = np.all(
                (seg_lo <= chunk.max(axis=0) + reach) & (seg_hi >= chunk.min(axis=0) - reach),
                axis=1,
            )
            if not near.any():
                continue
            sa, sab, sab2 = a[near], ab[near], ab2[near]
            # points x segments at most 2^20 at once (each pair holds ~10 float64 temporaries):
            # a screw of many starts has tens of thousands of segments near one slab
            step = max(1, (1 << 20) // len(sa))
            for k in range(0, len(sel), step):
                p = chunk[k : k + step, None, :]
                t = np.clip(np.einsum("pij,ij->pi", p - sa[None], sab) / sab2[None], 0.0, 1.0)
                closest = sa[None] + t[..., None] * sab[None]
                dist = np.linalg.norm(p - closest, axis=2).min(axis=1)
                out[sel[k : k + step]] = dist > clearance
        return out

    def helicoid_distance(self, pts: np.ndarray) -> np.ndarray:
        """Approximate normal distance [m] from points to the rigid helicoid flight at t = 0:
        axial offset to the nearest turn divided by sqrt(1 + (c / rho)^2)."""
        o = np.asarray(self.origin)
        a = np.asarray(self.axis)
        rel = pts - o
        s = rel @ a
        radial = rel - s[:, None] * a
        rho = np.linalg.norm(radial, axis=1)
        phi = np.arctan2(radial @ self.e2, radial @ self.e1)
        c = self.pitch / (2.0 * math.pi)
        period = self.pitch / self.design.starts
        ds = np.mod(s - self.handed * c * phi + 0.5 * period, period) - 0.5 * period
        return np.abs(ds) / np.sqrt(1.0 + (c / np.maximum(rho, 1e-9)) ** 2)

    def extra_geometry(self) -> list[dict]:
        return []
