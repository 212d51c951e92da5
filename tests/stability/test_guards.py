"""Run-time guards that stay on: non-finite state, a particle moving more than a quarter of its
radius in one step, contact-list overflow -- each stops the run with a message that says which
particle, where, when, and which knob to change -- and a particle escaping the tube."""

from __future__ import annotations

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.simulation import MAX_CAPACITY, MAX_STEP_FRACTION


def spheres_in_box(n: int = 8, radius: float = 0.001, spacing: float = 0.003) -> ws.Scene:
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_box(lo=(0, 0, 0), hi=(0.05, 0.05, 0.05), material="m")
    k = int(np.ceil(n ** (1 / 3)))
    for i in range(n):
        x, y, z = i % k, (i // k) % k, i // (k * k)
        b.add_sphere(
            position=(0.01 + x * spacing, 0.01 + y * spacing, 0.01 + z * spacing),
            radius=radius,
            material="m",
        )
    return b.build()


def test_non_finite_state_stops_the_run() -> None:
    sim = ws.Simulation(spheres_in_box(), check_interval=1)  # guards read every step
    sim.step(5)
    v = sim.state.particle_velocity.numpy()
    v[3] = (np.nan, 0.0, 0.0)
    sim.state.particle_velocity.assign(v)
    t_before = sim.time
    with pytest.raises(ws.StabilityError) as info:
        sim.run(duration=0.001)
    msg = str(info.value)
    assert "non-finite" in msg and "particle 3 at" in msg
    assert f"step {sim.step_count + 1}" in msg or "t = " in msg
    assert "time_step.dt" in msg and "rayleigh_fraction" in msg
    assert sim.time == pytest.approx(t_before, abs=sim.dt)  # stopped at once
    for key in sim.results.keys():
        assert np.isfinite(sim.results[key]).all()


def test_fast_particle_stops_the_run() -> None:
    """Guard: |v| dt > 0.25 r. At dt ~ 1e-5 s and r = 1 mm, 1000 m/s moves 1e-2 m = 10 r."""
    sim = ws.Simulation(spheres_in_box(), check_interval=1)  # guards read every step
    v = sim.state.particle_velocity.numpy()
    v[5] = (1000.0, 0.0, 0.0)
    sim.state.particle_velocity.assign(v)
    with pytest.raises(ws.StabilityError) as info:
        sim.step(1)
    msg = str(info.value)
    assert "particle 5 moved" in msg and f"> {MAX_STEP_FRACTION}" in msg
    assert "t = " in msg and "at [" in msg and "1e+03 m/s" in msg
    assert "time_step.rayleigh_fraction" in msg


def test_fast_but_below_the_limit_runs() -> None:
    """Just under the guard (0.2 r per step) the run goes on: the guard is not trigger-happy."""
    sim = ws.Simulation(spheres_in_box(), check_interval=1)  # guards read every step
    v = sim.state.particle_velocity.numpy()
    v[5] = (0.2 * 0.001 / sim.dt, 0.0, 0.0)
    sim.state.particle_velocity.assign(v)
    sim.step(1)
    assert np.isfinite(sim.positions()).all()


def big_among_small(shell: float) -> ws.Scene:
    """A 5 mm sphere among 0.5 mm spheres on a 1.1 mm lattice (no overlaps). Its neighbour
    reach is R + r + skin = 5 + 0.5 + 0.3 * 5 = 7 mm; the lattice cells in the shell between
    R + r + 0.1 mm and ``shell`` [m] are filled, ~ 4/3 pi (shell^3 - 5.6^3 mm^3) / 1.331 mm^3
    of them within reach."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 0.0), radius=0.005, material="m")
    axis = np.arange(-10, 11) * 0.0011
    g = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    d = np.linalg.norm(g, axis=1)
    g = g[(d > 0.0056) & (d < shell)]
    b.add_spheres(positions=g, radii=0.0005, material="m")
    return b.build()


def test_contact_list_overflow_is_refused_with_the_knob() -> None:
    # shell to 7.5 mm: ~ 4/3 pi (7^3 - 5.6^3) / 1.331 ~ 530 small spheres in reach (> 256)
    with pytest.raises(ws.CapacityError) as info:
        ws.Simulation(big_among_small(0.0075))
    msg = str(info.value)
    assert f"hard limit {MAX_CAPACITY}" in msg and "settings.neighbour_skin" in msg


def test_contact_list_grows_below_the_hard_limit() -> None:
    """Below the hard limit the list grows (never drops contacts): a shell to 6.3 mm puts
    ~ 4/3 pi (6.3^3 - 5.6^3) / 1.331 ~ 240 in reach of the big sphere, the default capacity is
    16 per particle."""
    sim = ws.Simulation(big_among_small(0.0063))
    need = int(sim.state.neighbour_count.numpy()[0])
    assert 16 < need <= sim.state.capacity <= MAX_CAPACITY


def test_contact_list_overflow_names_particle_and_time() -> None:
    with pytest.raises(ws.CapacityError) as info:
        ws.Simulation(big_among_small(0.0075))
    msg = str(info.value)
    assert "particle " in msg and "t = 0 s" in msg and "at [" in msg
    # the only sphere with > 256 neighbours is the big one, index 0 (added first)
    assert "particle 0 at [" in msg


def test_particle_escaping_the_tube_stops_the_run() -> None:
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_tube(origin=(0, 0, 0), axis=(0, 0, 1), radius=0.01, length=0.1, material="m")
    outside = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    outside.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    outside.set_interaction("m", "m", restitution=0.5, friction=0.5)
    outside.add_tube(origin=(0, 0, 0), axis=(0, 0, 1), radius=0.01, length=0.1, material="m")
    outside.add_sphere(position=(0.02, 0.0, 0.05), radius=0.001, material="m")
    # a scene that starts outside the wall is refused before the run (preflight) ...
    with pytest.raises(ws.SceneError, match="tube 0"):
        ws.Simulation(outside.build())
    # ... so the run-time guard is tested on a sphere put outside during the run (as a
    # tunnelling sphere would be), moving outwards: nothing will bring it back
    b.add_sphere(position=(0.005, 0.0, 0.05), radius=0.001, material="m", velocity=(1.0, 0, 0))
    sim = ws.Simulation(b.build())
    x = sim.state.particle_position.numpy()
    x[0] = (0.02, 0.0, 0.05)
    sim.state.particle_position.assign(x)
    with pytest.raises(ws.StabilityError, match="tube"):
        sim.run(duration=0.002)


def test_particle_fibre_overflow_names_particle_and_time() -> None:
    """A 6 mm sphere pressed into a brush of 12 parallel fibres (1 mm apart, 4 segments each):
    it touches ~12-24 segments, above the 8 contact slots per particle, so the run stops with
    a CapacityError naming the particle (the only one, index 0), where and when."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("m", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.set_interaction("m", "nylon", restitution=0.5, friction=0.5)
    b.set_interaction("nylon", "nylon", restitution=0.5, friction=0.3)
    for k in range(12):
        b.add_fibre(
            root=(0.0, (k - 5.5) * 0.001, 0.0),
            direction=(1.0, 0.0, 0.0),
            length=0.02,
            diameter=0.0005,
            material="nylon",
            segments=4,
        )
    b.add_sphere(position=(0.01, 0.0, 0.0055), radius=0.006, material="m")
    with pytest.raises(ws.CapacityError) as info:
        sim = ws.Simulation(b.build())
        sim.step(2)
    msg = str(info.value)
    assert "particle-fibre contact list overflow" in msg
    assert "particle 0 at [" in msg and "t = " in msg and "above the capacity 8" in msg
