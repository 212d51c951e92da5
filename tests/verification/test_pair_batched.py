"""The batched pair pass (settings.pair_pass = "batched", kernels/pair_batched.py: the CPU
default where it applies) is bitwise the gather pass of kernels/particle_pairs.py: its native
loop evaluates the same Hertz-Mindlin formulas in the same order without FMA contraction, and
its scatter adds the loads in the same order. So every comparison below is exact (but one:
two CPU threads split at other points), over runs
long enough to rebuild the list many times (the entry map follows each build), and one
closed-form Hertz impact pins the pass to the physics itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_contact_laws import DENSITY, RADIUS, impact, one_sphere_scene
from test_pair_list import packed_box
from test_threads import split

import warpscrew as ws
from warpscrew.contact import effective_youngs, hertz_max_overlap
from warpscrew.errors import SceneError
from warpscrew.parallel import cpu_gathers_pay


def pair_state(sim: ws.Simulation) -> list[np.ndarray]:
    st = sim.state
    return [
        sim.positions(),
        sim.velocities(),
        st.particle_angular_velocity.numpy(),
        st.neighbour_spring.numpy(),
        st.particle_force.numpy(),
        st.particle_torque.numpy(),
    ]


def assert_bitwise(a: ws.Simulation, b: ws.Simulation) -> None:
    assert a.contact_count() == b.contact_count() > 0
    for x, y in zip(pair_state(a), pair_state(b), strict=True):
        assert np.array_equal(x, y)


def two_material_box(**settings) -> ws.Scene:
    """Polydisperse spheres of two materials (other E, friction, rolling friction per pair)
    in a box: the pass gathers radius, mass and the pair table per entry."""
    rng = np.random.default_rng(3)
    n = 600
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81))
    b.add_material("soft", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.add_material("hard", youngs_modulus=4e7, poisson_ratio=0.25, density=1200.0)
    b.set_interaction("soft", "soft", restitution=0.5, friction=0.5, rolling_friction=0.05)
    b.set_interaction("hard", "hard", restitution=0.7, friction=0.3, rolling_friction=0.01)
    b.set_interaction("soft", "hard", restitution=0.6, friction=0.8, rolling_friction=0.1)
    k = int(np.ceil(n ** (1 / 3)))
    idx = np.arange(n)
    grid = np.stack([idx % k, (idx // k) % k, idx // (k * k)], 1) * 0.0027 + 0.002
    pos = grid + rng.uniform(-2e-4, 2e-4, size=grid.shape)
    radii = rng.uniform(7e-4, 1.1e-3, n)
    vel = rng.normal(0.0, 0.2, size=grid.shape)
    half = n // 2
    b.add_spheres(positions=pos[:half], radii=radii[:half], velocities=vel[:half], material="soft")
    b.add_spheres(positions=pos[half:], radii=radii[half:], velocities=vel[half:], material="hard")
    b.add_box(lo=(0, 0, 0), hi=(0.025, 0.025, 0.05), material="soft")
    b.set_settings(**settings)
    return b.build()


def test_auto_picks_the_batched_pass_on_the_cpu_half_list() -> None:
    # at the engine's default skin 0.3 on any host; at a large skin where this host's gathers
    # pay (not AMD family 23: parallel.batched_pairs_pay)
    assert ws.Simulation(packed_box("auto")).batched_pairs
    wide = ws.Simulation(packed_box("auto", neighbour_skin=0.8))
    assert wide.batched_pairs == cpu_gathers_pay()
    assert ws.Simulation(packed_box("auto", pair_pass="batched", neighbour_skin=0.8)).batched_pairs
    assert not ws.Simulation(packed_box("auto", pair_pass="gather")).batched_pairs
    assert not ws.Simulation(packed_box("full")).batched_pairs
    assert not ws.Simulation(packed_box("auto", precision="float64")).batched_pairs
    assert not ws.Simulation(packed_box("auto", tangential_model="coulomb")).batched_pairs


@pytest.mark.parametrize(
    ("vendor", "family", "pays"),
    [
        ("AuthenticAMD", "23", False),
        ("HygonGenuine", "24", False),
        ("AuthenticAMD", "25", True),
        ("GenuineIntel", "6", True),
    ],
)
def test_cpu_gathers_pay_reads_the_first_processor(tmp_path, vendor, family, pays) -> None:
    """AMD family 23 and Hygon 24 (Zen 1/2, microcoded gathers) run the gather pass; the
    others batch."""
    info = tmp_path / "cpuinfo"
    block = f"processor\t: {{}}\nvendor_id\t: {vendor}\ncpu family\t: {family}\nmodel\t\t: 1\n"
    info.write_text(block.format(0) + "\n" + block.format(1))
    assert cpu_gathers_pay.__wrapped__(str(info)) is pays
    assert cpu_gathers_pay.__wrapped__(str(tmp_path / "absent")) is True  # unreadable: batch


@pytest.mark.parametrize(
    "overrides,lacking",
    [
        ({"pair_list": "full"}, "a half list"),
        ({"precision": "float64"}, "float32"),
        ({"tangential_model": "coulomb"}, "mindlin"),
    ],
)
def test_batched_pass_where_it_does_not_apply_is_refused(overrides, lacking) -> None:
    with pytest.raises(SceneError, match=f"pair_pass.*{lacking}"):
        ws.Simulation(
            packed_box(overrides.pop("pair_list", "half"), pair_pass="batched", **overrides)
        )


@pytest.mark.parametrize("rolling", ["constant", "none"])
def test_batched_pass_is_bitwise_the_gather_pass_on_a_dense_packing(rolling: str) -> None:
    """343 spheres (two blocks of 256, the second one partial) collide and settle for 600
    steps: positions, velocities, spins, springs and loads equal to the last bit."""
    sims = {
        p: ws.Simulation(packed_box("half", n=343, pair_pass=p, rolling_model=rolling))
        for p in ("gather", "batched")
    }
    assert sims["batched"].batched_pairs and not sims["gather"].batched_pairs
    for _ in range(3):
        for sim in sims.values():
            sim.step(200)
        assert_bitwise(sims["gather"], sims["batched"])
    assert sims["batched"].rebuild_count == sims["gather"].rebuild_count > 5


def test_two_materials_and_sizes_are_bitwise() -> None:
    gather = ws.Simulation(two_material_box(pair_pass="gather"))
    batched = ws.Simulation(two_material_box(pair_pass="batched"))
    assert not batched.model.uniform_particles  # radius, mass and pair table gathered
    gather.step(500)
    batched.step(500)
    assert_bitwise(gather, batched)


def test_two_threads_split_the_blocks_like_the_gather_pass() -> None:
    """Blocks split over two CPU threads, the second range scattering into its own load
    arrays (Simulation._launch_pairs). The ranges end at a block boundary (sphere 256 here)
    where the gather pass splits the spheres evenly (171), so the scattered loads may be
    summed in another grouping: as for one thread against two (test_threads.py), 300 steps
    of dense collisions stay within 1e-6 of a radius."""
    gather = split(ws.Simulation(packed_box("half", n=343, pair_pass="gather")), 2)
    batched = split(ws.Simulation(packed_box("half", n=343, pair_pass="batched")), 2)
    batched.step(300)
    gather.step(300)
    assert len(batched._scatter) == 1 and batched.launcher.chunks(2, 1) == [(0, 1), (1, 1)]
    assert batched.contact_count() == gather.contact_count() > 0
    assert np.abs(batched.positions() - gather.positions()).max() < 1e-9  # [m]
    dv = np.abs(batched.velocities() - gather.velocities()).max()
    assert dv < 1e-4 * np.abs(gather.velocities()).max()


def test_periodic_screw_with_fibres_is_bitwise() -> None:
    """A screw section: pairs across the periodic seam (images), walls, fibres, the sort of
    the particles off (few particles) and on: the same torque and particles to the bit."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 600, "output.every_steps": 10, "settings.particle_sort": "cells"}
    )
    sims = [
        ws.Simulation(scene.with_overrides({"settings.pair_pass": p}))
        for p in ("gather", "batched")
    ]
    for sim in sims:
        sim.step(300)
    assert sims[1].batched_pairs and sims[1].sort_count > 0
    assert_bitwise(*sims)
    assert np.array_equal(sims[0].results["drive_torque"], sims[1].results["drive_torque"])


def test_resumed_batched_run_is_bitwise_the_uninterrupted_one(tmp_path) -> None:
    """A checkpoint reloads the list in place: the entry map is made again from it."""
    path = tmp_path / "bed.ckpt"
    whole = ws.Simulation(packed_box("half", n=343, pair_pass="batched"))
    part = ws.Simulation(packed_box("half", n=343, pair_pass="batched"))
    whole.step(400)
    part.step(150)
    part.save_checkpoint(str(path))
    resumed = ws.Simulation.resume(str(path))
    assert resumed.batched_pairs
    resumed.step(250)
    assert_bitwise(whole, resumed)


def test_batched_pass_hertz_impact_closed_form() -> None:
    """Two spheres meet head on at 2 v0 through the batched pass (elastic, frictionless)."""
    speed, youngs = 0.5, 1e8
    mat = ws.Material("m", youngs, 0.3, DENSITY)
    e_star = effective_youngs(mat, mat)
    m = DENSITY * 4 / 3 * math.pi * RADIUS**3
    r_star, m_star, v = RADIUS / 2, m / 2, 2 * speed
    # Hertz (Johnson 1985, 11.2): delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5),
    # F_max = 4/3 E* sqrt(R*) delta_max^(3/2)
    delta_max = hertz_max_overlap(r_star, m_star, e_star, v)
    force_max = 4 / 3 * e_star * math.sqrt(r_star) * delta_max**1.5
    scene = one_sphere_scene(youngs=youngs, speed=speed, pair=True)
    sim = ws.Simulation(scene.with_overrides({"settings.pair_pass": "batched"}))
    assert sim.batched_pairs
    overlap, force, _duration, exit_speed = impact(sim, pair=True)
    assert overlap == pytest.approx(delta_max, rel=0.01)
    assert force == pytest.approx(force_max, rel=0.01)
    assert exit_speed == pytest.approx(speed, rel=0.01)  # e = 1: elastic


# ---- the batched kick-drift (kernels/integrate_batched.py, Simulation.batch_kick_drift) ----


@pytest.mark.parametrize("fused_test", [True, False], ids=["rebuild-test-fused", "apart"])
def test_batched_kick_drift_is_bitwise_the_per_sphere_kernel(fused_test: bool) -> None:
    """Both kick variants (with the deferred second half kick of the fused kicks, and
    without: the last step of each step() call), with and without the fused rebuild test:
    positions, velocities and spins equal to the last bit after 600 steps."""
    sims = {}
    for batched in (False, True):
        sim = ws.Simulation(packed_box("half", n=343), check_interval=1)  # K = 1: plain steps
        sim.fuse_rebuild_test = fused_test
        sim.batch_kick_drift = batched
        assert sim.batch_kick_drift == batched and sim.fuse_kicks
        sims[batched] = sim
    for _ in range(3):
        for sim in sims.values():
            sim.step(200)
        assert_bitwise(sims[False], sims[True])
    assert sims[True].rebuild_count == sims[False].rebuild_count > 5


def test_batched_kick_drift_split_over_two_threads() -> None:
    """The kick-drift writes only its own spheres, so any split is bitwise."""
    a = split(ws.Simulation(packed_box("half", n=343)), 2)
    b = split(ws.Simulation(packed_box("half", n=343)), 2)
    a.batch_kick_drift = False
    a.step(300)
    b.step(300)
    assert b.batch_kick_drift
    assert_bitwise(a, b)


@pytest.mark.parametrize(
    "velocity,message",
    [((50.0, 0.0, 0.0), "moved .* in one step"), ((math.nan, 0.0, 0.0), "non-finite state")],
)
def test_batched_kick_drift_guards_name_the_same_particle(velocity, message) -> None:
    """A sphere given a tunnelling speed (50 m/s: 50 m/s x dt is more than the allowed
    fraction of its radius) or a NaN velocity trips the guard in the step it happens, naming
    the same particle as the per-sphere kernel."""
    errors = []
    for batched in (False, True):
        sim = ws.Simulation(packed_box("half", n=343), check_interval=1)  # K = 1: plain steps
        sim.batch_kick_drift = batched
        sim.step(5)
        v = sim.state.particle_velocity.numpy()
        v[300] = velocity
        sim.state.particle_velocity.assign(v)
        with pytest.raises(ws.StabilityError, match=message) as info:
            sim.step(1)
        errors.append(str(info.value))
    assert errors[0] == errors[1] and "particle 300 " in errors[1]


def test_checkpoint_of_the_gather_pass_resumes_batched(tmp_path) -> None:
    """settings.pair_pass is an execution setting (scene.EXECUTION_SETTINGS): a run saved
    with the gather pass resumes with the batched one and goes on bitwise."""
    path = tmp_path / "bed.ckpt"
    whole = ws.Simulation(packed_box("half", n=343, pair_pass="gather"))
    part = ws.Simulation(packed_box("half", n=343, pair_pass="gather"))
    whole.step(400)
    part.step(150)
    part.save_checkpoint(str(path))
    resumed = ws.Simulation.resume(str(path), scene=packed_box("half", n=343, pair_pass="batched"))
    assert resumed.batched_pairs and not part.batched_pairs
    resumed.step(250)
    assert_bitwise(whole, resumed)


def test_slot_major_list_is_bitwise() -> None:
    """The entry map follows the list layout (kernels/neighbours.py list_slot): a slot-major
    list on the CPU gives the same bits through either pass."""
    sims = [
        ws.Simulation(packed_box("half", n=343, pair_pass=p, neighbour_layout="slot_major"))
        for p in ("gather", "batched")
    ]
    assert all(sim.slot_major for sim in sims) and sims[1].batched_pairs
    for sim in sims:
        sim.step(400)
    assert_bitwise(*sims)
