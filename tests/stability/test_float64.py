"""settings.precision = "float64": float64 particle positions, float32 contact laws.

What float64 must give (kernels/precision.py):

* near the origin the same physics as float32, to float32 rounding: a Hertz impact reaches the
  closed-form delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) (Johnson 1985, 11.2) in both,
  and the two maxima agree to 1e-4;
* far from the origin the same answers as near it, where float32 cannot: a stiff impact at
  z = 2 m has delta_max = 5.7 um against ulp(2 m) = 2.4e-7 m (in float32 the spheres do not
  even move there: a step v dt = 2e-8 m is below ulp / 2);
  resting contacts on a tube and a shaft far along their axis carry m g exactly (the float32
  resting and free-fall cases are in test_far_from_origin.py);
* a checkpoint and resume that continues bit for bit, with the positions stored as float64;
* the trade-off study sees the knob as honoured (warpscrew.tradeoff.engine_honours).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from stability_scenes import DENSITY, MASS, POISSON, RADIUS, static_overlap

import warpscrew as ws
from warpscrew import checkpoint as ck
from warpscrew.contact import effective_youngs, hertz_contact_time, hertz_max_overlap

G = 9.81
F64 = {"settings.precision": "float64"}


# ---- a Hertz impact of two spheres -----------------------------------------------------------
def pair_impact(precision: str, z0: float, youngs: float = 3.2e9, speed: float = 0.3):
    """Two spheres (r = 1.5 mm) meeting head-on along z at z0 [m], each at ``speed`` [m/s], no
    gravity, e = 1; returns (max overlap [m] from float64 centres, exit speed [m/s], delta_max
    and the step)."""
    mat = ws.Material("m", youngs, POISSON, DENSITY)
    # two equal spheres: R* = R/2, m* = m/2, approach speed v = 2 v0
    r_star, m_star, v = RADIUS / 2, MASS / 2, 2 * speed
    e_star = effective_youngs(mat, mat)
    delta_max = hertz_max_overlap(r_star, m_star, e_star, v)
    dt = hertz_contact_time(r_star, m_star, e_star, v) / 400
    b = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0))
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("m", "m", restitution=1.0, friction=0.0)
    gap = RADIUS * 1.0001
    b.add_sphere(position=(0, 0, z0 + gap), radius=RADIUS, material="m", velocity=(0, 0, -speed))
    b.add_sphere(position=(0, 0, z0 - gap), radius=RADIUS, material="m", velocity=(0, 0, speed))
    b.set_time_step(dt=dt, max_impact_speed=speed)
    sim = ws.Simulation(b.build().with_overrides({"settings.precision": precision}))
    best, started = 0.0, False
    for _ in range(20000):
        sim.step(1)
        x = sim.positions()
        overlap = 2 * RADIUS - (x[0, 2] - x[1, 2])
        if overlap > 0:
            started = True
            best = max(best, overlap)
        elif started:
            break
    return best, abs(float(sim.velocities()[0, 2])), delta_max


def test_hertz_impact_agrees_in_both_precisions_near_the_origin() -> None:
    o32, v32, delta_max = pair_impact("float32", 0.0)
    o64, v64, _ = pair_impact("float64", 0.0)
    # closed form (module docstring): delta_max = 5.7 um (measured: -8e-5 float32, -3e-6
    # float64, relative)
    assert o32 == pytest.approx(delta_max, rel=0.01)
    assert o64 == pytest.approx(delta_max, rel=0.01)
    # same law, same steps: only the rounding of the centres differs (float32 rounding of
    # z ~ 1.5 mm is 1e-10 m = 2e-5 delta_max)
    assert o64 == pytest.approx(o32, rel=1e-4)
    # e = 1 returns the impact speed. float32 takes the overlap 2 R - |d| as a difference of
    # two 3 mm numbers, quantised by ulp(3 mm) = 2.3e-10 m = 4e-5 delta_max (measured exit
    # speed 0.29996 m/s); float64 forms it before rounding (measured 0.2999999 m/s)
    assert v32 == pytest.approx(0.3, rel=1e-3)
    assert v64 == pytest.approx(0.3, rel=1e-5)


def test_hertz_impact_far_from_the_origin_is_the_origin_one_in_float64() -> None:
    near, v_near, delta_max = pair_impact("float64", 0.0)
    far, v_far, _ = pair_impact("float64", 2.0)
    # at z = 2 m float32 positions are quantised by ulp(2) = 2.4e-7 m = 4 % of delta_max
    # (and there the approach step v dt = 2e-8 m rounds away: float32 spheres never meet);
    # float64 differences keep the origin answer to float32 rounding of the overlap
    assert far == pytest.approx(delta_max, rel=0.01)
    assert far == pytest.approx(near, rel=1e-4)
    assert v_far == pytest.approx(0.3, rel=1e-5)  # e = 1


# ---- resting on curved walls far along their axis ---------------------------------------------
def resting_on(wall: str, s: float, steps: int = 2000) -> np.ndarray:
    """A stiff sphere (E = 3.2 GPa, static overlap 18 nm) at rest inside the bottom of a
    horizontal tube (R = 10 mm) or on top of a shaft (R = 5 mm) whose axis runs along
    (1, 1, 0)/sqrt 2 from the origin, at axial coordinate ``s`` [m]; float64 positions.
    Returns the vertical force on it over ``steps`` steps after 1000 [m g]."""
    youngs = 3.2e9
    delta = static_overlap(youngs, MASS * G)  # walls use R* = R_i, m* = m_i: as a plane
    a = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -G))
    b.add_material("m", youngs_modulus=youngs, poisson_ratio=POISSON, density=DENSITY)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    origin = tuple(a * (s - 0.05))
    if wall == "tube":
        b.add_tube(origin=origin, axis=tuple(a), radius=0.01, length=0.1, material="m")
        z = -(0.01 - RADIUS + delta)
    else:
        b.add_shaft(origin=origin, axis=tuple(a), radius=0.005, length=0.1, material="m")
        z = 0.005 + RADIUS - delta
    b.add_sphere(position=tuple(a * s + np.array([0.0, 0.0, z])), radius=RADIUS, material="m")
    sim = ws.Simulation(b.build().with_overrides(F64))
    sim.step(1000)
    f = []
    for _ in range(steps):
        sim.step(1)
        f.append(float(sim.state.particle_force.numpy()[0, 2]))
    return np.asarray(f) / (MASS * G)


@pytest.mark.parametrize("wall", ["tube", "shaft"])
def test_resting_force_on_a_curved_wall_far_along_its_axis(wall: str) -> None:
    # at s = 3.5 m the centre's coordinates are 2.5 m (float32 ulp 2.4e-7 m = 13 delta); the
    # contact force of a sphere at rest is its weight: F = m g
    f = resting_on(wall, 3.5)
    assert abs(np.mean(f) - 1.0) < 1e-5 and np.std(f) < 1e-5


# ---- checkpoint / resume ------------------------------------------------------------------------
def box_scene() -> ws.Scene:
    """27 spheres (r = 1.5 mm) 2.04 r apart in a closed 10 mm box 2 m from the origin, seeded
    random velocities of ~0.3 m/s: contacts (with history) and wall springs at the
    checkpoint."""
    r, lo = 0.0015, np.array([2.0, 0.0, 0.0])
    b = ws.SceneBuilder(name="f64_box")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5, rolling_friction=0.01)
    b.add_box(lo=tuple(lo), hi=tuple(lo + 0.0095), material="m", top=True)
    g = np.arange(3) * 2.04 * r + 1.02 * r
    pos = lo + np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(7)
    b.add_spheres(
        positions=pos, radii=r, material="m", velocities=rng.normal(0.0, 0.3, size=pos.shape)
    )
    b.set_output(every_steps=7)
    return b.build().with_overrides(F64)


def screw_scene(treatment: str, feed: str) -> ws.Scene:
    """A one-pitch fibre screw (fibres of 2 segments) with 50 starch particles, plus two
    spheres pressed onto the middle node of the first fibre and of the middle one (50 um
    overlap, moving down at 5 cm/s), so that particle-fibre contacts exist from the start."""
    base = _screw_scene(treatment, feed, ())
    nodes = ws.Simulation(base).fibre_nodes()
    a = np.array([0.0, 0.0, 1.0])  # the screw axis (vertical), fibres lie across it
    reach = 0.002 + 0.0005 - 5e-5  # r_p + r_f - overlap
    return _screw_scene(treatment, feed, [nodes[k, 1] + reach * a for k in (0, len(nodes) // 2)])


def _screw_scene(treatment: str, feed: str, spheres) -> ws.Scene:
    b = ws.SceneBuilder(name="f64_screw")
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
    b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("nylon66", "pvc", restitution=0.3, friction=0.4)
    b.set_interaction("nylon66", "nylon66", restitution=0.3, friction=0.4)
    b.add_screw(length=0.02, fibre_segments=2, feed=feed)
    b.add_fill(count=50, radius=0.002, material="starch", region="screw", seed=3)
    for x in spheres:
        b.add_sphere(position=tuple(x), radius=0.002, material="starch", velocity=(0, 0, -0.05))
    b.set_settings(fibre_treatment=treatment)
    b.set_output(every_steps=3)
    return b.build().with_overrides(F64)


def _state(sim) -> dict[str, np.ndarray]:
    out = {k: v.numpy().copy() for k, v in sim.state.arrays().items()}
    if sim.fibres is not None:
        for k, v in sim.fibres.system.state_arrays().items():
            out[f"fibre/{k}"] = v.numpy().copy()
    return out


@pytest.mark.parametrize(
    "make, n, m",
    [
        (box_scene, 150, 160),
        (lambda: screw_scene("substep", "periodic"), 7, 8),
        (lambda: screw_scene("quasi_static", "closed"), 1, 5),
    ],
    ids=["box_2m", "periodic_screw", "closed_screw_quasi_static"],
)
def test_float64_resume_is_bitwise(tmp_path, make, n, m) -> None:
    """F^(n+m)(x0) == F^m(restore(save(F^n(x0)))) bit for bit (CPU: a deterministic map)."""
    scene = make()
    ref = ws.Simulation(scene)
    ref.step(n)
    assert ref.contact_count() > 0  # contacts (history) are part of the state
    if ref.fibres is not None:  # particle-fibre ones (the float64 coupling kernel)
        assert (ref.fibres.slot_segment[ref.fibres.current].numpy() >= 0).any()
    ref.step(m)
    part = ws.Simulation(scene)
    part.step(n)
    path = tmp_path / "run.ckpt"
    part.save_checkpoint(str(path))
    _, arrays = ck.read(path)
    assert arrays["state/particle_position"].dtype == np.float64
    assert arrays["state/position_at_build"].dtype == np.float64
    assert arrays["state/particle_velocity"].dtype == np.float32  # velocities stay float32
    back = ws.Simulation.resume(str(path), scene=scene)
    back.step(m)
    a, b = _state(ref), _state(back)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k], equal_nan=True), k
    assert ref.time == back.time and ref.rebuild_count == back.rebuild_count
    for k in ref.results.series:
        assert np.array_equal(ref.results[k], back.results[k], equal_nan=True), k


def feed_scene() -> ws.Scene:
    """The open-feed screw of tests/unit/test_feed.py (D = 30 mm, rigid flight, 600 rpm, 30
    glass beads of r = 1.5 mm, 0.02 kg/s fed in events every 2 ms), float64 positions."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -G), name="f64_feed")
    b.add_material("glass", youngs_modulus=1e7, poisson_ratio=0.3, density=2500.0)
    b.add_material("steel", youngs_modulus=2e8, poisson_ratio=0.3, density=7800.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    for m in ("glass", "steel", "pvc"):
        b.set_interaction("glass", m, restitution=0.5, friction=0.3, rolling_friction=0.01)
    b.add_screw(
        tube_diameter=0.03,
        shaft_diameter=0.01,
        length=0.04,
        pitch=0.03,
        blade="rigid",
        shaft_material="steel",
        fibre_material="steel",
        inclination_deg=0.0,
        rpm=600.0,
        feed="open",
        feed_rate=0.02,
        feed_material="glass",
        feed_radius=0.0015,
        feed_interval=0.002,
        feed_seed=5,
    )
    b.add_fill(count=30, radius=0.0015, material="glass", region="screw", seed=2)
    b.set_output(every_time=0.002)
    return b.build().with_overrides(F64)


def test_open_feed_inserts_float64_centres_and_resumes_bitwise(tmp_path) -> None:
    """An insertion event appends the inlet's float64 centres unrounded (float32 would round
    them to 1e-10 m); a run through two events resumes bit for bit from a checkpoint."""
    sim = ws.Simulation(feed_scene())
    inserted = []
    insert = sim.feed._insert
    sim.feed._insert = lambda *a: inserted.append(insert(*a)) or inserted[-1]
    steps = sim.feed.event_steps
    sim.step(steps)  # the first event
    new_x = inserted[-1][0]
    assert len(new_x) > 0
    assert np.array_equal(sim.positions()[-len(new_x) :], new_x)
    ref = ws.Simulation(feed_scene())
    ref.step(2 * steps + 6)
    part = ws.Simulation(feed_scene())
    part.step(steps + 3)
    path = tmp_path / "feed.ckpt"
    part.save_checkpoint(str(path))
    back = ws.Simulation.resume(str(path))
    back.step(steps + 3)
    assert back.feed.events == ref.feed.events == 2
    a, b = _state(ref), _state(back)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k], equal_nan=True), k


def test_checkpoint_of_the_other_precision_is_refused(tmp_path) -> None:
    sim = ws.Simulation(box_scene())
    sim.step(3)
    path = tmp_path / "a.ckpt"
    sim.save_checkpoint(str(path))
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["state/particle_position"] = arrays["state/particle_position"].astype(np.float32)
    bad = tmp_path / "bad.ckpt"
    with open(bad, "wb") as f:  # (a path would get ".npz" appended)
        np.savez(f, **arrays)
    with pytest.raises(ws.CheckpointError, match="particle_position is float32"):
        ws.Simulation.resume(str(bad))


# ---- the state and the trade-off probe ----------------------------------------------------------
def test_float64_state_types_and_tradeoff_probe() -> None:
    import warp as wp

    from warpscrew.tradeoff import engine_honours

    sim = ws.Simulation(box_scene())
    assert sim.state.particle_position.dtype == wp.vec3d
    assert sim.state.position_at_build.dtype == wp.vec3d
    assert sim.state.particle_velocity.dtype == wp.vec3
    # the initial centres are the scene's float64 numbers, unrounded
    assert np.array_equal(sim.positions(), sim.scene.spheres.position)
    assert engine_honours("settings.precision", "float64") is True
