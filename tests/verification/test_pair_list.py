"""The half neighbour list (each pair once, reaction scattered; settings.pair_list = "half")
computes the same physics as the full (gather) list: Newton's third law makes the two layouts
equal up to the order of float32 sums."""

from __future__ import annotations

import numpy as np

import warpscrew as ws


def packed_box(
    pair_list: str, n: int = 300, gravity=(0.0, 0.0, -9.81), shuffle: bool = False, **settings
) -> ws.Scene:
    """Random spheres (r = 0.8-1.2 mm) dropped into a box, friction and rolling on;
    ``shuffle``: numbered at random instead of along the lattice they start on; ``settings``:
    more ``settings.*`` values."""
    rng = np.random.default_rng(7)
    side = 0.02
    b = ws.SceneBuilder(gravity=gravity)
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5, rolling_friction=0.05)
    k = int(np.ceil(n ** (1 / 3)))
    idx = np.arange(n)
    grid = np.stack([idx % k, (idx // k) % k, idx // (k * k)], 1) * 0.0026 + 0.002
    pos = grid + rng.uniform(-2e-4, 2e-4, size=grid.shape)
    vel = rng.normal(0.0, 0.2, size=grid.shape)
    radii = rng.uniform(8e-4, 1.2e-3, n)
    if shuffle:
        perm = np.random.default_rng(11).permutation(n)
        pos, radii, vel = pos[perm], radii[perm], vel[perm]
    b.add_spheres(positions=pos, radii=radii, velocities=vel, material="m")
    b.add_box(lo=(0, 0, 0), hi=(side, side, 0.05), material="m")
    b.set_settings(pair_list=pair_list, **settings)
    return b.build()


def test_half_and_full_lists_agree() -> None:
    sims = {pl: ws.Simulation(packed_box(pl)) for pl in ("full", "half")}
    assert sims["half"].half_list and not sims["full"].half_list
    for sim in sims.values():
        sim.step(400)
    full, half = sims["full"], sims["half"]
    # same contacts, and the half list stores each pair once: half the entries
    assert half.contact_count() == full.contact_count() > 0
    entries_full = int(full.state.neighbour_count.numpy().sum())
    entries_half = int(half.state.neighbour_count.numpy().sum())
    assert 2 * entries_half == entries_full
    # trajectories equal up to float32 rounding of the force sums: 400 steps of dense
    # collisions amplify ~1e-7 relative differences, so compare to 1e-6 of a radius
    dx = np.abs(half.positions() - full.positions()).max()
    assert dx < 1e-9  # [m]: 1e-6 of the 1 mm radius
    dv = np.abs(half.velocities() - full.velocities()).max()
    assert dv < 1e-4 * np.abs(full.velocities()).max()


def test_half_list_pair_forces_cancel() -> None:
    """No gravity, no walls touched yet: the total contact force on all spheres is zero
    (Newton's third law: F_j = -F_i exactly for every pair), up to float32 sums."""
    sim = ws.Simulation(packed_box("half", gravity=(0.0, 0.0, 0.0)))
    sim.step(1)
    x = sim.positions()
    r = sim.radii()
    clear = (x - r[:, None] > 0).all() and (x[:, :2] + r[:, None] < 0.02).all()
    assert clear  # the random packing starts inside the box, so only pairs act
    f = sim.state.particle_force.numpy().astype(np.float64)
    assert np.abs(f).max() > 0.0  # there are contacts
    assert np.abs(f.sum(axis=0)).max() < 1e-5 * np.abs(f).sum(axis=0).max()


def test_periodic_screw_pairs_across_the_seam() -> None:
    """Periodic screw section: pairs across the seam (image +-1) count once per pair in the
    half list too, so the contact count equals the full list's."""
    scene = ws.load_scene("flexible_screw").with_overrides({"fills.0.count": 400})
    sim = ws.Simulation(scene.with_overrides({"settings.pair_list": "half"}))
    ref = ws.Simulation(scene.with_overrides({"settings.pair_list": "full"}))
    assert sim.half_list and not ref.half_list
    sim.step(30)
    ref.step(30)
    assert sim.contact_count() == ref.contact_count()
    assert np.abs(sim.positions() - ref.positions()).max() < 1e-8


def test_uniform_spheres_skip_gathers_bitwise() -> None:
    """A one-radius, one-material scene gets the pair kernel that takes sphere j's radius, mass
    and material from sphere i (Model.uniform_particles): bitwise the general kernel, on the
    full and the half list; a scene with two radii keeps the general one."""
    from warpscrew.kernels.particle_pairs import make_pair_kernel

    rng = np.random.default_rng(3)
    n, k = 300, 7
    idx = np.arange(n)
    grid = np.stack([idx % k, (idx // k) % k, idx // (k * k)], 1) * 0.0023 + 0.002
    pos = grid + rng.uniform(-1e-4, 1e-4, size=grid.shape)
    vel = rng.normal(0.0, 0.2, size=grid.shape)
    for pair_list in ("full", "half"):
        b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
        b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
        b.set_interaction("m", "m", restitution=0.5, friction=0.5, rolling_friction=0.05)
        b.add_spheres(positions=pos, radii=np.full(n, 1e-3), velocities=vel, material="m")
        b.add_box(lo=(0, 0, 0), hi=(0.02, 0.02, 0.05), material="m")
        b.set_settings(pair_list=pair_list)
        scene = b.build()
        runs = []
        for uniform in (True, False):
            sim = ws.Simulation(scene)
            assert sim.model.uniform_particles
            s = scene.settings
            sim._k_pairs = make_pair_kernel(
                s.tangential_model, True, sim.half_list, s.precision, uniform=uniform
            )
            sim.step(300)
            runs.append((sim.positions(), sim.velocities(), sim.contact_count()))
        assert runs[0][2] > 0  # the spheres touch
        # the same values reach the same arithmetic: bitwise
        assert np.array_equal(runs[0][0], runs[1][0])
        assert np.array_equal(runs[0][1], runs[1][1])
    assert not ws.Simulation(packed_box("full")).model.uniform_particles  # r = 0.8-1.2 mm


def test_fused_wall_and_pair_kernel_is_bitwise_the_two() -> None:
    """On a full list the wall and pair kernels run fused (one pass over the spheres,
    Simulation.fuse_wall_pairs); it sums walls then pairs as the two kernels do, so the result
    is bitwise theirs: box planes, and a screw pitch (tube, shaft, fibres, periodic seam)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from screw_pitch import screw_pitch

    for scene, steps in ((packed_box("full"), 400), (screw_pitch(300, pair_list="full"), 400)):
        runs = []
        for fused in (True, False):
            sim = ws.Simulation(scene)
            assert sim._k_wall_pairs is not None  # a full list
            sim.fuse_wall_pairs = fused
            sim.step(steps)
            runs.append(
                (
                    sim.positions(),
                    sim.velocities(),
                    sim.state.shaft_torque.numpy(),
                    int(sim.state.particle_contacts.numpy().sum()),  # walls + pairs
                )
            )
        assert runs[0][3] > 0  # contacts act
        for a, b in zip(runs[0][:3], runs[1][:3], strict=True):
            assert np.array_equal(a, b)  # the same sums in the same order: bitwise
