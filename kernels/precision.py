"""Particle-position precision (``settings.precision``): helpers shared by the kernel variants.

With ``"float64"`` the particle centres (and their copy at the last neighbour build) are
``wp.vec3d``; everything else stays float32: velocities, spins, forces, springs, radii, walls
and fibre nodes. Why the position alone: a float32 coordinate X carries an absolute rounding of
ulp(X)/2 (6e-8 m at X = 1 m), and what the contact law needs is a *difference* of two such
coordinates (x_j - x_i, x - wall point) that can be smaller than ulp(X) -- the Hertz static
overlap delta = (3 m g / (4 E* sqrt(R)))^(2/3) of a stiff particle is 18 nm -- and a slow
particle's step dt v rounds away below ulp(X)/2 (docs/tradeoff.md, "Precision"). Velocities do
not grow with the distance from the origin: a float32 v has a *relative* error of 6e-8, so its
step dt v is exact to 6e-8 of itself, far below any contact length, and the position it is
added to is float64.

Every kernel that reads positions therefore forms the relative vector in float64 and rounds
the small difference to float32 for the (unchanged, float32) contact law; for spheres and the
analytic walls the overlap reach - |d| (a cancellation of two mm-sized numbers to nm) is also
taken in float64 before it is rounded (:func:`separation`). Fibre segments and the helicoid
flight keep float32 distances: fibres are float32 by design, and the helicoid's distance is
built from small local coordinates. The overloads below
make one kernel body serve both precisions: on float32 arguments they are the identity (or the
very expression the float32 kernels always used), so float32 scenes compute bit for bit what
they computed before the float64 variant existed; on float64 arguments they work in float64.
"""

import numpy as np
import warp as wp

PRECISIONS = ("float32", "float64")


def position_vector(precision: str):
    """The Warp vector type of particle positions: ``wp.vec3`` or ``wp.vec3d``."""
    return wp.vec3d if precision == "float64" else wp.vec3


def position_scalar(precision: str):
    """The Warp scalar type of positions (hash-grid dtype, query radius)."""
    return wp.float64 if precision == "float64" else wp.float32


def position_numpy(precision: str) -> type:
    """The numpy scalar type of position arrays: float32 or float64."""
    return np.float64 if precision == "float64" else np.float32


@wp.func
def as_vec3(v: wp.vec3) -> wp.vec3:
    """A float32 vector as it is."""
    return v


@wp.func
def as_vec3(v: wp.vec3d) -> wp.vec3:  # noqa: F811  (Warp overload by argument type)
    """A float64 difference rounded once to float32 (for the contact law)."""
    return wp.vec3(v)


@wp.func
def image_shift(image: int, period: wp.vec3) -> wp.vec3:
    """The periodic shift image * L a [m], float32."""
    return float(image) * period


@wp.func
def image_shift(image: int, period: wp.vec3d) -> wp.vec3d:  # noqa: F811
    """The periodic shift image * L a [m], float64."""
    return wp.float64(image) * period


@wp.func
def separation(d: wp.vec3, reach: float):
    """(overlap, distance, d) of a separation vector d [m] from a surface at ``reach`` [m]:
    overlap = reach - |d| (the sphere-sphere reach r_i + r_j)."""
    dist = wp.length(d)
    return reach - dist, dist, d


@wp.func
def separation(d: wp.vec3d, reach: float):  # noqa: F811
    """As above with |d| and reach - |d| in float64: the overlap of a stiff contact (18 nm
    against a reach of mm) keeps float32's *relative* precision instead of losing ulp(reach)
    = 1e-10 m to the cancellation, which is a force step of ~1 % (float32 at the origin has
    the same steps, but there a resting sphere also stops moving and sits on one)."""
    dist = wp.length(d)
    return float(wp.float64(reach) - dist), float(dist), wp.vec3(d)


@wp.func
def image_position(x: wp.vec3, image: int, period: wp.vec3) -> wp.vec3:
    """x - image L a [m] (float32)."""
    return x - float(image) * period


@wp.func
def image_position(x: wp.vec3d, image: int, period: wp.vec3d) -> wp.vec3d:  # noqa: F811
    """x - image L a [m] (float64)."""
    return x - wp.float64(image) * period


@wp.func
def image_position(x: wp.vec3d, image: int, period: wp.vec3) -> wp.vec3d:  # noqa: F811
    """x - image L a [m] for a float32 period (a caller that has no float64 one: image 0)."""
    return x - wp.vec3d(float(image) * period)


@wp.func
def segment_parameter(x: wp.vec3, xa: wp.vec3, ab: wp.vec3) -> float:
    """Closest point of the segment xa + t ab to x: t = clamp((x - xa).ab / |ab|^2, 0, 1)."""
    return wp.clamp(wp.dot(x - xa, ab) / wp.max(wp.dot(ab, ab), 1.0e-30), 0.0, 1.0)


@wp.func
def segment_parameter(x: wp.vec3d, xa: wp.vec3, ab: wp.vec3) -> float:  # noqa: F811
    """As above with x - xa formed in float64 (the fibre node xa is float32)."""
    rel = wp.vec3(x - wp.vec3d(xa))
    return wp.clamp(wp.dot(rel, ab) / wp.max(wp.dot(ab, ab), 1.0e-30), 0.0, 1.0)


@wp.func
def segment_offset(x: wp.vec3, xa: wp.vec3, ab: wp.vec3, t: float) -> wp.vec3:
    """x - c [m], c = xa + t ab the closest point of the segment."""
    return x - (xa + t * ab)


@wp.func
def segment_offset(x: wp.vec3d, xa: wp.vec3, ab: wp.vec3, t: float) -> wp.vec3:  # noqa: F811
    """x - c as (x - xa) - t ab: the large coordinates cancel in float64 first."""
    return wp.vec3(x - wp.vec3d(xa)) - t * ab
