"""Coarse graining (settings.coarse_graining = f): N / f^3 particles of radius f r, same bulk
mass, same material parameters (warpscrew/coarse.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.coarse import coarse_count, coarse_fill, effective_factor
from warpscrew.model import Model
from warpscrew.tradeoff import engine_honours

DENSITY = 1500.0
RADIUS = 1e-3


def box_scene(
    count: int,
    factor: float,
    *,
    distribution: str = "mono",
    spread: float = 0.0,
    side: float = 0.02,
    seed: int = 0,
) -> ws.Scene:
    """A floor and four side walls (side x side [m]), one fill of ``count`` spheres."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("m", youngs_modulus=1e6, poisson_ratio=0.25, density=DENSITY)
    b.set_interaction("m", "m", restitution=0.3, friction=0.3)
    b.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material="m", name="floor")
    b.add_plane(point=(0, 0, 0), normal=(1, 0, 0), material="m", name="x0")
    b.add_plane(point=(side, 0, 0), normal=(-1, 0, 0), material="m", name="x1")
    b.add_plane(point=(0, 0, 0), normal=(0, 1, 0), material="m", name="y0")
    b.add_plane(point=(0, side, 0), normal=(0, -1, 0), material="m", name="y1")
    b.add_fill(
        count=count,
        radius=RADIUS,
        material="m",
        box_lo=(0, 0, 0),
        box_hi=(side, side, 0.2),
        radius_distribution=distribution,
        radius_spread=spread,
        seed=seed,
    )
    b.set_settings(coarse_graining=factor)
    return b.build()


@pytest.mark.parametrize("factor", [1.0, 1.7, 2.0, 3.0])
def test_mass_is_conserved_and_count_is_n_over_f_cubed(factor: float) -> None:
    n = 1000
    model = Model(box_scene(n, factor), "cpu")
    # N' = round(N / f^3): 1000, 204, 125, 37
    assert model.particle_count == max(1, round(n / factor**3))
    # closed form: total mass = N rho 4/3 pi r^3 (f' = (N / N')^(1/3) keeps the solid volume)
    total = n * DENSITY * 4.0 / 3.0 * math.pi * RADIUS**3
    assert float(model.particle_mass_host.sum()) == pytest.approx(total, rel=1e-12)
    # every particle is f' r with f' within 1.5 % of f (rounding of N / f^3)
    f_eff = effective_factor(n, factor)
    assert model.init.radius == pytest.approx(np.full(model.particle_count, f_eff * RADIUS))
    assert f_eff == pytest.approx(factor, rel=0.015)


def test_polydisperse_fill_scales_every_radius_and_the_spread() -> None:
    fill = box_scene(1000, 2.0, distribution="uniform", spread=0.2e-3).fills[0]
    coarse = coarse_fill(fill, 2.0)
    # f = 2: N / f^3 = 125 exactly, so f' = 2 and radius, spread double
    assert (coarse.count, coarse.radius, coarse.radius_spread) == (125, 2e-3, 0.4e-3)
    model = Model(box_scene(1000, 2.0, distribution="uniform", spread=0.2e-3), "cpu")
    r = model.init.radius
    assert r.min() >= 1.6e-3 and r.max() <= 2.4e-3
    # expected mass: N' f^3 E[r^3] = N E[r^3] with E[r^k] = (b^(k+1) - a^(k+1)) /
    # ((k + 1) (b - a)) on [a, b]; within 3 standard errors of the mean of 125 samples of r^3
    a, b = 0.8e-3, 1.2e-3

    def moment(k: int) -> float:
        return (b ** (k + 1) - a ** (k + 1)) / ((k + 1) * (b - a))

    expected = 1000 * DENSITY * 4.0 / 3.0 * math.pi * moment(3)
    rel_se = math.sqrt(moment(6) - moment(3) ** 2) / moment(3) / math.sqrt(125)
    assert float(model.particle_mass_host.sum()) == pytest.approx(expected, rel=3 * rel_se)


def test_count_rounding_and_identity() -> None:
    assert coarse_count(0, 2.0) == 0
    assert coarse_count(5, 3.0) == 1  # never below one particle
    assert coarse_count(1000, 1.0) == 1000
    fill = box_scene(10, 1.0).fills[0]
    assert coarse_fill(fill, 1.0) is fill


def test_box_too_small_for_the_coarse_particles_is_refused_clearly() -> None:
    with pytest.raises(ws.SceneError, match=r"fill 0.*coarse_graining"):
        Model(box_scene(1000, 20.0, side=0.02), "cpu")


def test_tradeoff_probe_sees_coarse_graining() -> None:
    assert engine_honours("settings.coarse_graining", 2.0) is True


def settled_height(factor: float, seed: int = 0) -> tuple[float, float]:
    """Bed height H = 2 mean(z) of the centres after 0.3 s of settling (a bed of uniform
    packing from z = 0 to H has its centroid at H / 2), and the largest final speed [m/s]."""
    sim = ws.Simulation(box_scene(1000, factor, seed=seed))
    sim.run(duration=0.3)
    z = sim.positions()[:, 2]
    return 2.0 * float(z.mean()), float(np.linalg.norm(sim.velocities(), axis=1).max())


def test_settled_bed_height_matches_the_unscaled_bed() -> None:
    """1000 spheres of 1 mm vs 125 of 2 mm (f = 2) in a 20 mm box (~7 s on one CPU core).

    Closed-form scale: the solid volume is the same, N 4/3 pi r^3 / A = 10.5 mm of solid, so at a
    random packing fraction phi in [0.5, 0.64] the unscaled bed is 16.4-20.9 mm high. Measured
    (2026-12-14, default dt = the e = 0.3 restitution step, 0.11 T_R): H(f=1) = 19.34 / 19.33 mm
    (fill seeds 0 / 1, phi = 0.54), H(f=2) = 20.95 / 21.35 mm (+8.3 % / +10.4 %, phi = 0.50 /
    0.49); before the dt policy change (0.2 T_R) +8.1 % / +10.4 %, and in a 40 mm box with 4000 /
    500 spheres +8.0 % / +6.8 %. The coarse bed is taller because its floor, wall and
    free-surface layers (~1 r' thick, looser than the bulk) are twice as thick; the bulk
    packing is the same. Tolerance: 12 %."""
    h1, v1 = settled_height(1.0)
    h2, v2 = settled_height(2.0)
    solid = 1000 * 4.0 / 3.0 * math.pi * RADIUS**3 / 0.02**2  # [m] solid height
    assert solid / 0.64 <= h1 <= solid / 0.5
    assert max(v1, v2) < 0.05  # settled: below 5 cm/s (measured 2.7 mm/s and 2.6 mm/s)
    assert h2 / h1 - 1.0 == pytest.approx(0.0, abs=0.12)
    assert h2 >= h1  # the thicker boundary layers make the coarse bed taller, not shorter
