"""Coarse graining of particle fills (``settings.coarse_graining`` = f >= 1).

Each :class:`~warpscrew.scene.ParticleFill` of N particles of radius r is replaced, at model
build time, by one of N' = max(1, round(N / f^3)) particles of radius r' = f' r with

    f' = (N / N')^(1/3)   (= f when N / f^3 is an integer),

so the fill's solid volume N' (4/3 pi r'^3) = N (4/3 pi r^3) and, with the material's density
unchanged, its mass is conserved exactly for mono-sized fills (in expectation for ``uniform`` /
``normal`` fills: every drawn radius is scaled by f', spread included). Explicit spheres
(``scene.spheres``) are placed by the user and are never coarse grained.

Contact scaling: the material parameters are *kept* -- same Young's modulus, Poisson ratio,
density, restitution, sliding and rolling friction. This is the coarse-graining rule of
Bierwisch, Kraft, Riedel & Moseler (2009), "Three-dimensional discrete element models for the
granular statics and dynamics of powders in cavity filling", J. Mech. Phys. Solids 57, 10-31
(with Hertzian contacts, unchanged E, e and mu conserve the energy density and the bulk
stress-strain behaviour as the particles grow), also used by Radl, Radeke, Khinast &
Sundaresan (2011), "Parcel-based approach for the simulation of gas-particle flows", Proc. 8th
Int. Conf. CFD in Oil & Gas, Trondheim (parcels of f^3 particles with unchanged material
properties). Hertz makes this consistent: F_n = 4/3 E* sqrt(R*) delta^(3/2) gives a contact
stress F_n / R*^2 that depends only on E* and the relative overlap delta / R*, so a bed of
larger spheres at the same packing carries the same stress at the same strain.

What is and is not preserved:

* preserved: bulk mass and density, the packing fraction of a settled bed (up to wall layers
  of thickness ~r'), the bulk (continuum) stress for a given strain, the restitution and
  friction of every contact (the calibrated damping ratio is size-independent), gravity-driven
  flow rates to the extent that they do not depend on the particle/geometry size ratio;
* not preserved: the number of particles and contacts (/ f^3), the collision frequency, the
  particle/wall and particle/fibre size ratios (the screw's clearance, the fibre gap d_j and the
  fibre diameter stay as designed while particles grow: a coarse bed jams or leaks where the
  real one does not), the wall layer thickness, fluctuations and granular temperature, the
  rolling-friction torque arm (mu_r F_n R grows with R: the torque per unit mass is unchanged
  only in the same sense as the stress), size segregation, and anything cohesive.
* cost: the time step scales with r (the Rayleigh time T_R is proportional to r, and so are the
  Hertz and damping limits of :mod:`warpscrew.timestep`), so a run needs ~1/f of the steps with
  ~1/f^3 of the particles.
"""

from __future__ import annotations

import dataclasses
import math

from .errors import SceneError
from .fill import max_radius
from .scene import ParticleFill


def coarse_count(count: int, factor: float) -> int:
    """N' = max(1, round(N / f^3)) particles (0 stays 0)."""
    if count <= 0:
        return 0
    return max(1, int(round(count / factor**3)))


def effective_factor(count: int, factor: float) -> float:
    """f' = (N / N')^(1/3): the radius scale that conserves the fill's solid volume exactly."""
    n_coarse = coarse_count(count, factor)
    if n_coarse == 0 or factor == 1.0:
        return 1.0
    return (count / n_coarse) ** (1.0 / 3.0)


def coarse_fill(fill: ParticleFill, factor: float, index: int = 0) -> ParticleFill:
    """The coarse-grained version of ``fill`` (``fill`` itself when ``factor`` == 1).

    radius, radius_spread -> f' x; count -> N'; region, box, distribution and seed unchanged.
    """
    if not math.isfinite(factor) or factor < 1.0:
        raise SceneError("settings", "coarse_graining", factor, "a number >= 1")
    if factor == 1.0 or fill.count == 0:
        return fill
    f = effective_factor(fill.count, factor)
    coarse = dataclasses.replace(
        fill,
        count=coarse_count(fill.count, factor),
        radius=fill.radius * f,
        radius_spread=fill.radius_spread * f,
    )
    if fill.region == "box":
        # the fill's lattice keeps 1.05 r_max from each face (warpscrew/fill.py)
        lo, hi = fill.box_lo, fill.box_hi
        need = 2.1 * max_radius(coarse)
        if any(h - lo_ < need for lo_, h in zip(lo, hi)):
            raise SceneError(
                f"fill {index}",
                "box_hi",
                hi,
                f"a box at least {need:g} m (2.1 coarse-grained radii, r' = {f:.4g} x "
                f"{fill.radius:g} m with settings.coarse_graining = {factor:g}) above box_lo "
                f"{lo} on every axis: lower settings.coarse_graining or enlarge the box",
            )
    return coarse


__all__ = ["coarse_count", "coarse_fill", "effective_factor"]
