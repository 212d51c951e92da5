"""Host checks every K steps (``Simulation(check_interval=K)``, the GPU's default K = 16): the
device flags are read in one copy every K steps instead of every step. The neighbour list is
rebuilt ahead of need, guards and overflows still stop the run, and a list that a particle
outran between checks is reported, never silently used."""

from __future__ import annotations

import numpy as np
import pytest
from test_pair_list import packed_box

import warpscrew as ws


def test_deferred_checks_keep_the_physics_of_every_step_checks() -> None:
    every = ws.Simulation(packed_box("half"), threads=1, check_interval=1)
    deferred = ws.Simulation(packed_box("half"), threads=1, check_interval=16)
    assert every.check_interval == 1 and deferred.check_interval == 16
    for _ in range(4):
        every.step(100)
        deferred.step(100)
        assert every.contact_count() == deferred.contact_count() > 0
    # no step ran on a list a particle had outrun, and the rebuilds came earlier, not later
    assert deferred.stale_list_steps == 0
    assert deferred.rebuild_count >= every.rebuild_count
    # a rebuild at another step only reorders the float32 force sums (as half vs full lists):
    # 400 steps of dense collisions stay within 1e-6 of the 1 mm radius
    assert np.abs(every.positions() - deferred.positions()).max() < 1e-9  # [m]


def test_a_list_outrun_between_checks_is_reported_and_the_interval_halved() -> None:
    """A sphere falls from rest at g = 1000 m/s^2 with dt = 1e-5 s and K = 1000. The first
    check, after step 1, sees a step of v dt = (g dt / 2) dt = 5e-8 m and predicts the list
    good for (skin/2) / (2 x 5e-8 m) = 1500 steps, capped at K: the next check comes at step
    1001, after a fall of g t^2 / 2 = 0.05 m (t = 1001 dt), far more than half the skin
    (0.3 x 1 mm / 2): constant speed was the wrong guess, and the check says so."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -1000.0))
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 1.0), radius=1e-3, material="m")
    b.set_time_step(dt=1e-5)
    sim = ws.Simulation(b.build(), check_interval=1000)
    sim.step(1000)
    assert sim.stale_list_steps == 0  # no check between steps 1 and 1001
    with pytest.warns(UserWarning, match="half the neighbour skin"):
        sim.step(1)
    assert sim.stale_list_steps == 1
    assert sim.check_interval == 500
    fall = 1.0 - float(sim.positions()[0, 2])
    assert fall == pytest.approx(0.5 * 1000.0 * (1001 * 1e-5) ** 2, rel=1e-3)


def test_a_guard_trips_at_the_next_check_and_says_so() -> None:
    """A sphere at rest under g = 2e6 m/s^2 with dt = 1e-5 s: its step v dt passes a quarter
    of its 1 mm radius once v > 25 m/s, i.e. in step 2 (v = g dt (n - 1/2) = 30 m/s). The
    checks come after steps 1 and then as the schedule allows; the guard is found at a check
    and the message says within how many steps it tripped."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -2.0e6))
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 0.0), radius=1e-3, material="m")
    b.set_time_step(dt=1e-5, force=True)
    sim = ws.Simulation(b.build(), check_interval=8)
    with pytest.raises(ws.StabilityError, match=r"host check of step \d+; it tripped within"):
        sim.step(20)
    assert 1 <= sim.step_count <= 8  # found at a check no later than K steps after it tripped


def test_check_interval_must_be_a_positive_whole_number() -> None:
    with pytest.raises(ws.SceneError, match="check_interval"):
        ws.Simulation(packed_box("half", n=8), check_interval=0)


# --------------------------------------------------------------------------------------------
# lagged checks (Simulation.lagged_checks, the CUDA default): the host reads each step's flag
# record two steps later; on the CPU the records are plain copies, so the logic runs here
# --------------------------------------------------------------------------------------------


def _lagged(scene, **kw) -> ws.Simulation:
    sim = ws.Simulation(scene, threads=1, check_interval=16, **kw)
    sim.lagged_checks = True
    return sim


def test_lagged_checks_never_let_a_particle_outrun_the_list() -> None:
    # the invariant the rebuild rule exists for: before every force pass each particle is
    # within half the skin of where the list was built, |x - x_build| < skin/2
    every = ws.Simulation(packed_box("half"), threads=1, check_interval=1)
    lagged = _lagged(packed_box("half"))
    worst = 0.0
    for _ in range(400):
        lagged.step(1)
        st = lagged.state
        d = np.linalg.norm(st.particle_position.numpy() - st.position_at_build.numpy(), axis=1)
        worst = max(worst, float(d.max()) / (0.5 * lagged.skin))
    every.step(400)
    assert 0.1 < worst < 1.0  # the particles did move (the check is not vacuous)
    assert lagged.stale_list_steps == 0
    assert lagged.rebuild_count >= every.rebuild_count  # earlier, never later
    assert every.contact_count() == lagged.contact_count() > 0
    # a rebuild at another step only reorders float32 sums: within 1e-9 m, as deferred checks
    assert np.abs(every.positions() - lagged.positions()).max() < 1e-9  # [m]


def test_lagged_checks_find_an_outrun_list_two_steps_late() -> None:
    """A sphere falls from rest at g = 1000 m/s^2, dt = 1e-5 s, with the rule's speed margin
    all but removed (f = 1e-3), so the host keeps the list until a record shows it outrun.
    After the kick-drift of step k the fall is g dt^2 (k + 1)^2 / 2 (velocity Verlet from
    rest), past half the skin (0.3 x 1 mm / 2 = 1.5e-4 m) first at k = 54 ((k + 1)^2 > 3000);
    its record is read before step 56, which reports it and rebuilds with f doubled."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -1000.0))
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 1.0), radius=1e-3, material="m")
    b.set_time_step(dt=1e-5)
    sim = _lagged(b.build())
    sim._lag_speed_factor = 1e-3
    sim.step(1)  # switched on after set-up, the host does not know the list: step 0 rebuilds
    rebuilds = sim.rebuild_count
    sim.step(55)  # steps 1..55: the record of step 53 is the last one read, below the skin
    assert sim.stale_list_steps == 0 and sim.rebuild_count == rebuilds
    with pytest.warns(UserWarning, match="half the neighbour skin"):
        sim.step(1)  # step 56 reads the record of step 54
    assert sim.stale_list_steps == 1
    assert sim._lag_speed_factor == 2e-3
    assert sim.rebuild_count == rebuilds + 1
    fall = 1.0 - float(sim.positions()[0, 2])
    assert fall == pytest.approx(0.5 * 1000.0 * (57 * 1e-5) ** 2, rel=1e-3)


def test_lagged_checks_raise_a_guard_within_two_steps() -> None:
    """The sphere of the guard test (g = 2e6 m/s^2, dt = 1e-5 s) trips the step guard in
    step 2 (v dt > r/4 once v > 25 m/s); its record is read before step 4."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -2.0e6))
    b.add_material("m", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=(0.0, 0.0, 0.0), radius=1e-3, material="m")
    b.set_time_step(dt=1e-5, force=True)
    sim = _lagged(b.build())
    with pytest.raises(ws.StabilityError, match="host check of step"):
        sim.step(20)
    assert 2 <= sim.step_count <= 4


@pytest.mark.parametrize("checks", ["deferred", "lagged"])
def test_screw_with_checks_every_k_steps(checks: str) -> None:
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "output.every_steps": 10}
    )
    every = ws.Simulation(scene, threads=1)
    if checks == "lagged":
        other = _lagged(scene)
    else:
        other = ws.Simulation(scene, threads=1, check_interval=16)
    every.step(250)
    other.step(250)
    assert other.stale_list_steps == 0
    assert every.contact_count() == other.contact_count() > 0
    t1 = np.asarray(every.results["drive_torque"])
    t2 = np.asarray(other.results["drive_torque"])
    assert np.abs(t1 - t2).max() < 1e-5 * np.abs(t1).max()


def test_lagged_checks_are_refused_where_they_do_not_apply() -> None:
    with pytest.raises(ws.SceneError, match="lagged_checks"):
        ws.Simulation(packed_box("half", n=8), threads=1, check_interval=1).lagged_checks = True


def test_lagged_checks_resume_rebuilds_once_and_goes_on(tmp_path) -> None:
    # a restored list's displacement since its build is unknown to the host: the first
    # lagged step after a resume rebuilds, and the run then goes on without an outrun list
    scene = packed_box("half")
    first = _lagged(scene)
    first.step(150)
    path = str(tmp_path / "lagged.ckpt")
    first.save_checkpoint(path)
    second = ws.Simulation.resume(path, threads=1, check_interval=16)
    second.lagged_checks = True
    rebuilds = second.rebuild_count
    second.step(1)
    assert second.rebuild_count == rebuilds + 1
    second.step(250)
    first.step(251)
    assert second.stale_list_steps == first.stale_list_steps == 0
    assert second.contact_count() == first.contact_count() > 0
    # the extra rebuild only reorders float32 sums (as in the tests above): within 1e-9 m
    assert np.abs(first.positions() - second.positions()).max() < 1e-9  # [m]


# --------------------------------------------------------------------------------------------
# lagged list reads (Simulation.lagged_list_reads, the CUDA default): an in-step rebuild reads
# neither its overflow nor the displacement statistics at once (each read would synchronise)
# --------------------------------------------------------------------------------------------


def test_lagged_list_reads_leave_the_run_bitwise() -> None:
    # with room in the list the only difference is when the host reads the statistics at a
    # build: two steps later, from a copy; the rebuild rule gives the same steps, so the run
    # is bitwise the synchronous one
    runs = []
    for lagged_reads in (False, True):
        sim = _lagged(packed_box("half"))
        sim.lagged_list_reads = lagged_reads
        pending_seen = False
        for _ in range(400):
            rebuilds = sim.rebuild_count
            sim.step(1)
            if sim.rebuild_count > rebuilds and sim._stats_at_build_pending:
                pending_seen = True  # the build did not read its statistics
        assert pending_seen == lagged_reads
        runs.append(sim)
    sync, lagged = runs
    assert lagged.rebuild_count == sync.rebuild_count > 3
    assert lagged.list_overflow_steps == sync.list_overflow_steps == 0
    assert lagged.stale_list_steps == 0
    assert np.array_equal(lagged.positions(), sync.positions())


def test_a_lagged_list_overflow_is_reported_grown_and_rebuilt() -> None:
    """Spheres settling in a box, list capacity 1: the set-up build grows it at once (to 2);
    builds inside steps then find particles with more neighbours as the box packs. Without
    a synchronous read the overflow comes in the flag record two steps later: the steps in
    between ran without the pairs beyond the capacity, which is reported (warning, counted
    in list_overflow_steps: 2 per overflow) and the list is rebuilt, grown as a synchronous
    build grows it (max(need, 2 x capacity)). Afterwards every pair in reach is listed."""
    sync = _lagged(packed_box("half", contacts_per_particle=1))
    sync.lagged_list_reads = False
    sim = _lagged(packed_box("half", contacts_per_particle=1))
    sim.lagged_list_reads = True
    sim.grow_nearly_full_lists = False  # else the list grows before it overflows (below)
    assert sim.state.capacity == sync.state.capacity == 2  # the set-up build's growth
    with pytest.warns(UserWarning, match="pairs beyond the capacity were missed") as caught:
        sim.step(2000)
    sync.step(2000)
    overflows = [w for w in caught if "pairs beyond the capacity" in str(w.message)]
    assert sim.list_overflow_steps == 2 * len(overflows) > 0
    assert sim.state.capacity == sync.state.capacity == 8  # grown as the synchronous run
    counts = sim.state.neighbour_count.numpy()
    assert counts.max() <= sim.state.capacity
    assert int(sim.state.overflow.numpy()[0]) == 0  # the last build fitted
    # the missed pairs of those few steps moved the packing only slightly
    assert np.abs(sim.positions() - sync.positions()).max() < 1e-4  # [m], radii ~1 mm


def test_a_synchronous_build_leaves_room_for_lagged_builds() -> None:
    # with lagged list reads a set-up (synchronous) build sizes the list for twice the
    # largest count it finds, so the lagged in-step builds rarely overflow
    sim = _lagged(packed_box("half", contacts_per_particle=1))
    sim.step(300)  # the spheres settle: counts rise
    sim.lagged_list_reads = True
    sim._rebuild_neighbours()  # as at set-up or a resume
    peak = int(sim.state.neighbour_count.numpy().max())
    assert peak > 1
    assert sim.state.capacity >= 2 * peak


def test_a_nearly_full_list_is_grown_at_the_next_build() -> None:
    # with lagged list reads a build whose largest count passed 3/4 of the capacity has the
    # next build double it, so the settling box of the overflow test above never overflows
    # once its capacity had room at the start
    sim = _lagged(packed_box("half", contacts_per_particle=4))
    sim.lagged_list_reads = True
    assert sim.state.capacity == 4
    sim.step(2000)
    assert sim.list_overflow_steps == 0  # grown before any overflow
    # the counts passed 4 x 3/4 = 3, then 8 x 3/4 = 6: doubled twice
    assert sim.state.capacity == 16
    peak = int(sim.state.neighbour_count.numpy().max())
    assert 6 < peak <= 12
