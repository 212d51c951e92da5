"""The rigid helicoid flight of a screw (``ScrewDesign.blade = "rigid"``) as Warp functions.

Geometry (differential geometry of the right helicoid, e.g. M. do Carmo, *Differential
Geometry of Curves and Surfaces*, 1976, the helicoid examples of Chapters 2 and 3). In the
screw frame (e1, e2, a) with polar coordinates (r, theta) about the axis a, sheet k of the
mid-surface is

    S(r, theta) = r (cos theta e1 + sin theta e2) + z(theta) a,
    z(theta) = b (theta - phi(t)) + k P / starts,    b = h P / (2 pi)  (h = +1 right, -1 left),

for r_inner <= r <= r_outer: a ruled surface (radial lines at fixed theta). Its tangents are
S_r = e_r and S_theta = r e_t + b a, so the unit normal is

    n(r, theta) = (b sin theta e1 - b cos theta e2 + r a) / sqrt(b^2 + r^2)
                = (r a - b e_t) / sqrt(b^2 + r^2),

and a point at axial offset w from the sheet at its own angle lies at normal distance
|w| r / sqrt(b^2 + r^2) to first order in w (the sheet is inclined at the helix angle
atan(|b| / r) to the cross-section); the principal curvatures are +-|b| / (b^2 + r^2).

The flight is the set of points within ``half_thickness`` t/2 of the mid-surface patch: its
faces are the two parallel surfaces at +-t/2 and its outer tip is a rounded edge of radius t/2
(the patch ends at r_outer = r_tube - rigid_clearance - t/2, so the flight reaches
r_tube - rigid_clearance). The inner edge at r_inner = r_shaft lies inside the shaft.

Closest point: the squared distance from x = (rho, theta_x, s) to S(r, theta_x + u) is
D = rho^2 + r^2 - 2 r rho cos u + w^2 with w = w0 - b u, w0 the axial offset from the nearest
sheet at theta_x. At fixed u, D is minimal at r = clamp(rho cos u, r_inner, r_outer) (the
ruling); at fixed r, Newton's method on g = 1/2 dD/du = r rho sin u - b w,
g' = r rho cos u + b^2, refines u. Alternating both converges in a few steps from u = 0 for
points within a fraction of the pitch of the sheet (all contacts). Everything is computed in the
local frame (e_r, e_t, a) at theta_x, so no large angle enters float32 arithmetic except the
rotation phase b phi(t).

Precision: the closest-point search works on the relative vector rel = x - o - k p a, the point
minus the origin shifted by a whole number k of sheet periods p = P / starts (the sheets repeat
along a with period p, so the shift changes no distance). :func:`helicoid_local` forms it: in
float32 with k = 0 (rel = x - o, as always), for float64 positions in float64 with
k = floor(((x - o) . a) / p), so rel stays within one period of the origin and the float32
search sees no large axial coordinate however long the screw (kernels/precision.py).

The screw turns by phi(t) about +a, held at rest until t0 = ``start_time``, then with
tau = t - t0: phi = omega tau^2 / (2 T) for tau < T, omega (tau - T/2) after (a linear ramp
from rest over T = ``ramp_time``; phi = omega tau without one): kernels/drive.py, the same as
``ScrewGeometry.angle_at``; the flight's surface velocity is omega(t) a x (x - origin).
"""

import warp as wp
from warpscrew.kernels.drive import drive_angle, drive_speed


@wp.struct
class Helicoid:
    """A rigid helicoid flight, SI units.

    origin, axis (unit), e1, e2: the screw frame [m, -]; lead b = h P / (2 pi) [m/rad];
    period P / starts [m] (axial spacing of the sheets); r_inner, r_outer: radial extent of the
    mid-surface [m]; half_thickness t/2 [m]; length [m] (closed: the flight exists for
    0 <= s <= length; periodic: unbounded, whole pitches); closed: 1 or 0;
    omega: signed speed about +axis [rad/s]; start_time [s] (at rest until then); ramp_time [s];
    material: index.
    """

    origin: wp.vec3
    axis: wp.vec3
    e1: wp.vec3
    e2: wp.vec3
    lead: float
    period: float
    r_inner: float
    r_outer: float
    half_thickness: float
    length: float
    closed: int
    omega: float
    start_time: float
    ramp_time: float
    material: int


@wp.struct
class HelicoidPoint:
    """Closest point of the mid-surface to a query point.

    point: the closest point [m]; normal: unit vector from it towards the query point;
    distance [m] (>= 0) from the mid-surface; radius r [m] of the closest point; inside: 1 if
    the closest point lies on the flight (closed screws: within the length), else 0.
    """

    point: wp.vec3
    normal: wp.vec3
    distance: float
    radius: float
    inside: int


@wp.func
def helicoid_angle(h: Helicoid, time: float) -> float:
    """Screw angle phi(t) [rad] (kernels/drive.py): 0 until t0, then omega tau^2 / (2 T) for
    tau = t - t0 < T, omega (tau - T/2) after."""
    return drive_angle(h.omega, h.start_time, h.ramp_time, time)


@wp.func
def helicoid_speed(h: Helicoid, time: float) -> float:
    """omega(t) = omega min(1, (t - t0) / T) after t0, 0 before [rad/s] (kernels/drive.py)."""
    return drive_speed(h.omega, h.start_time, h.ramp_time, time)


@wp.func
def helicoid_local(h: Helicoid, x: wp.vec3):
    """(rel, shift): rel = x - origin [m], shift = 0 [m] (float32 positions)."""
    return x - h.origin, float(0.0)


@wp.func
def helicoid_local(h: Helicoid, x: wp.vec3d):  # noqa: F811  (Warp overload by argument type)
    """(rel, shift) for a float64 position: shift = k p [m], k = floor(((x - o) . a) / p), and
    rel = x - o - shift a, formed in float64 and rounded to float32 once."""
    rel = x - wp.vec3d(h.origin)
    a = wp.vec3d(h.axis)
    period = wp.float64(h.period)
    shift = period * wp.floor(wp.dot(rel, a) / period)
    return wp.vec3(rel - shift * a), float(shift)


@wp.func
def helicoid_closest_rel(h: Helicoid, rel: wp.vec3, shift: float, time: float) -> HelicoidPoint:
    """:func:`helicoid_closest` of the point o + shift a + rel (``rel``, ``shift`` from
    :func:`helicoid_local`); ``point`` is returned relative to o + shift a."""
    s = wp.dot(rel, h.axis)
    px = wp.dot(rel, h.e1)
    py = wp.dot(rel, h.e2)
    rho = wp.sqrt(px * px + py * py)
    theta = wp.atan2(py, px)
    b = h.lead
    # axial offset from the nearest sheet at the point's own angle, in (-period/2, period/2]
    w0 = s - b * theta + b * helicoid_angle(h, time)
    w0 = w0 - h.period * wp.floor(w0 / h.period + 0.5)
    u = float(0.0)
    r = wp.clamp(rho, h.r_inner, h.r_outer)
    for _k in range(4):
        g = r * rho * wp.sin(u) - b * (w0 - b * u)
        u = wp.clamp(u - g / (r * rho * wp.cos(u) + b * b), -1.0, 1.0)
        r = wp.clamp(rho * wp.cos(u), h.r_inner, h.r_outer)
    e_r = wp.vec3(1.0, 0.0, 0.0)
    if rho > 0.0:
        e_r = (px * h.e1 + py * h.e2) / rho
    e_t = wp.cross(h.axis, e_r)
    # query minus closest point in the local frame (e_r, e_t, a): no cancellation of large terms
    d = (rho - r * wp.cos(u)) * e_r - r * wp.sin(u) * e_t + (w0 - b * u) * h.axis
    dist = wp.length(d)
    out = HelicoidPoint()
    out.point = rel - d
    out.distance = dist
    out.radius = r
    if dist > 1.0e-12:
        out.normal = d / dist
    else:  # on the mid-surface: the sheet normal, on the side of the axial offset
        c_u = wp.cos(u)
        s_u = wp.sin(u)
        t_u = c_u * e_t - s_u * e_r  # e_t at theta + u
        n = (r * h.axis - b * t_u) / wp.sqrt(b * b + r * r)
        if w0 < 0.0:
            n = -n
        out.normal = n
    out.inside = 1
    if h.closed != 0:
        z = s + shift - (w0 - b * u)
        if z < 0.0 or z > h.length:
            out.inside = 0
    return out


@wp.func
def helicoid_closest(h: Helicoid, x: wp.vec3, time: float) -> HelicoidPoint:
    """Closest point on the mid-surface of the flight to ``x`` [m] at ``time`` [s] (see the
    module docstring for the equations). The flight surface is at distance - half_thickness."""
    out = helicoid_closest_rel(h, x - h.origin, 0.0, time)
    out.point = out.point + h.origin
    return out


@wp.func
def helicoid_lever(h: Helicoid, x: wp.vec3, rel: wp.vec3, offset: wp.vec3) -> wp.vec3:
    """Lever p - o [m] of the contact point p = x - offset (float32: as computed always)."""
    return (x - offset) - h.origin


@wp.func
def helicoid_lever(h: Helicoid, x: wp.vec3d, rel: wp.vec3, offset: wp.vec3) -> wp.vec3:  # noqa: F811
    """Lever of p = x - offset relative to o + shift a (``rel`` of :func:`helicoid_local`):
    the axial shift changes neither a x (p - o) nor the moment about a."""
    return rel - offset


@wp.func
def helicoid_moment_rel(h: Helicoid, lever: wp.vec3, force: wp.vec3) -> float:
    """Moment [N m] about the screw axis of the reaction -force [N] on the flight applied at
    the point o + lever [m]: (lever x (-F)) . a (a component of the lever along a adds none)."""
    return wp.dot(wp.cross(lever, -force), h.axis)


@wp.func
def helicoid_moment(h: Helicoid, contact_point: wp.vec3, force: wp.vec3) -> float:
    """Moment [N m] about the screw axis of the reaction -force [N] on the flight applied at
    ``contact_point`` [m]: ((p - o) x (-F)) . a."""
    return helicoid_moment_rel(h, contact_point - h.origin, force)


@wp.func
def helicoid_velocity_rel(h: Helicoid, lever: wp.vec3, time: float) -> wp.vec3:
    """Velocity [m/s] of the flight's material point at o + lever: omega(t) a x lever."""
    return wp.cross(helicoid_speed(h, time) * h.axis, lever)


@wp.func
def helicoid_velocity(h: Helicoid, point: wp.vec3, time: float) -> wp.vec3:
    """Velocity [m/s] of the flight's material point at ``point``: omega(t) a x (p - o)."""
    return helicoid_velocity_rel(h, point - h.origin, time)
