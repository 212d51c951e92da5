"""``screw.start_time``: the screw (fibre or rigid blade, shaft, fibre roots, drive torque probe)
is held at rest until t0, then ``ramp_time`` T applies from t0 (kernels/drive.py).

The closed form tested, with tau = t - t0 and omega the signed screw speed:

    phi(t) = 0                          t <= t0
             omega tau^2 / (2 T)        0 < tau < T
             omega (tau - T / 2)        tau >= T

CPU, a few seconds per test once the kernels are compiled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from warpscrew.kernels.drive import drive_angle as drive_angle_kernel
from warpscrew.kernels.drive import drive_speed as drive_speed_kernel
from warpscrew.kernels.helicoid import Helicoid, helicoid_angle, helicoid_speed
from warpscrew.kernels.particle_contact import Walls, shaft_speed

import warpscrew as ws
from warpscrew.rigid_blade import RigidBlade
from warpscrew.screw import ScrewGeometry, drive_angle, drive_speed
from warpscrew.sweep import parameter_unit

DT = 4e-6  # [s], fixed so that t0 and T are whole numbers of steps
T0 = 100 * DT  # start time [s]
RAMP = 100 * DT  # ramp time [s]
RADIUS = 0.002  # particle radius [m]


def phi_closed(omega: float, t0: float, ramp: float, t: float) -> float:
    """The closed form of the module docstring."""
    tau = t - t0
    if tau <= 0.0:
        return 0.0
    if ramp > 0.0 and tau < ramp:
        return omega * tau**2 / (2.0 * ramp)
    return omega * (tau - ramp / 2.0)


def omega_closed(omega: float, t0: float, ramp: float, t: float) -> float:
    """d phi / dt: 0 before t0, omega tau / T in the ramp, omega after."""
    tau = t - t0
    if tau < 0.0:
        return 0.0
    if ramp > 0.0 and tau < ramp:
        return omega * tau / ramp
    return omega


def screw_scene(blade: str = "fibre", *, rpm: float = 400.0, **screw) -> ws.Scene:
    """A one-pitch periodic screw with starch particles. Fibre blade (50 fibres of 2 segments):
    50 particles filled in the annulus (the bent fibres touch some at once). Rigid flight: 12
    spheres resting on it at r = 20 mm (1e-5 m overlap) and 12 more resting on those, so the
    particles touch the flight and each other from the first step."""

    def build(spheres: np.ndarray | None) -> ws.Scene:
        b = ws.SceneBuilder(name=f"start_time_{blade}")
        b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
        b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
        b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
        b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
        b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
        b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
        b.set_interaction("nylon66", "pvc", restitution=0.3, friction=0.4)
        b.set_interaction("nylon66", "nylon66", restitution=0.3, friction=0.4)
        b.add_screw(length=0.02, fibre_segments=2, blade=blade, rpm=rpm, **screw)
        if spheres is None:
            b.add_fill(count=50, radius=RADIUS, material="starch", region="screw", seed=3)
        else:
            b.add_spheres(positions=spheres, radii=RADIUS, material="starch")
        b.set_time_step(dt=DT)
        b.set_output(every_steps=10)
        return b.build()

    if blade == "fibre":
        return build(None)
    flight = RigidBlade.from_screw(ScrewGeometry(build(np.zeros((0, 3)))))
    theta = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
    r = np.full(12, 0.020)
    lower = flight.sheet_point(r, theta) + (
        flight.half_thickness + RADIUS - 1e-5
    ) * flight.sheet_normal(r, theta)
    upper = lower + (2.0 * RADIUS - 1e-5) * np.asarray(flight.axis)
    return build(np.concatenate([lower, upper]))


# --------------------------------------------------------------------------------------------
# the definition, host and device
# --------------------------------------------------------------------------------------------


@wp.kernel
def _drive_kernel(
    omega: float,
    t0: float,
    ramp: float,
    times: wp.array(dtype=float),
    angle: wp.array(dtype=float),
    speed: wp.array(dtype=float),
):
    i = wp.tid()
    angle[i] = drive_angle_kernel(omega, t0, ramp, times[i])
    speed[i] = drive_speed_kernel(omega, t0, ramp, times[i])


@pytest.mark.parametrize("ramp", [0.0, 0.02])
def test_drive_kinematics_host_and_device_follow_closed_form(ramp: float) -> None:
    omega, t0 = -2.0 * math.pi * 400.0 / 60.0, 0.01
    times = np.concatenate([[0.0, 0.005, t0], np.linspace(t0 + 1e-4, 0.08, 57)])
    want_phi = np.array([phi_closed(omega, t0, ramp, t) for t in times])
    want_w = np.array([omega_closed(omega, t0, ramp, t) for t in times])
    host_phi = np.array([drive_angle(omega, t0, ramp, t) for t in times])
    host_w = np.array([drive_speed(omega, t0, ramp, t) for t in times])
    # float64 host: the closed form to rounding
    np.testing.assert_allclose(host_phi, want_phi, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(host_w, want_w, rtol=1e-12, atol=1e-15)
    assert np.all(host_phi[times <= t0] == 0.0) and np.all(host_w[times < t0] == 0.0)
    wp.init()
    ts = wp.array(times.astype(np.float32), dtype=float, device="cpu")
    a = wp.zeros(len(times), dtype=float, device="cpu")
    w = wp.zeros(len(times), dtype=float, device="cpu")
    wp.launch(_drive_kernel, len(times), inputs=[omega, t0, ramp, ts], outputs=[a, w], device="cpu")
    # float32 device: phi <= 3 rad, so a few float32 ulps (1.2e-7 relative) of it and of t
    want32 = np.array([phi_closed(omega, t0, ramp, float(t)) for t in ts.numpy()])
    np.testing.assert_allclose(a.numpy(), want32, rtol=1e-5, atol=1e-6)
    assert np.all(a.numpy()[times <= t0] == 0.0) and np.all(w.numpy()[times < t0] == 0.0)


# --------------------------------------------------------------------------------------------
# the running screw
# --------------------------------------------------------------------------------------------


def _root_angle(sim, roots0: np.ndarray) -> float:
    """The measured rotation [rad] of the fibre roots about the screw axis since t = 0: the mean
    over roots of atan2((r0 x r) . a, r0 . r) with r, r0 the radial offsets of a root."""
    fs = sim.fibres.system
    npf = fs.nodes_per_fibre
    x = fs.node_position.numpy().astype(np.float64).reshape(-1, npf, 3)[:, 0]
    a, o = np.asarray(sim.screw.axis), np.asarray(sim.screw.origin)

    def radial(p):
        rel = p - o
        return rel - (rel @ a)[:, None] * a

    r0, r = radial(roots0), radial(x)
    return float(np.mean(np.arctan2(np.cross(r0, r) @ a, np.einsum("ij,ij->i", r0, r))))


def test_fibre_screw_held_until_start_time_then_ramped() -> None:
    sim = ws.Simulation(screw_scene("fibre", start_time=T0, ramp_time=RAMP))
    fs = sim.fibres.system
    npf = fs.nodes_per_fibre
    roots0 = fs.node_position.numpy().astype(np.float64).reshape(-1, npf, 3)[:, 0]
    omega = sim.screw.omega  # signed about +axis [rad/s]
    measured = []
    for _ in range(30):  # 300 steps: held, ramp, full speed (t = 3 t0)
        sim.step(10)
        root_speed = np.linalg.norm(fs.node_velocity.numpy().reshape(-1, npf, 3)[:, 0], axis=1)
        measured.append((sim.time, _root_angle(sim, roots0), float(root_speed.max())))
    res = sim.results
    held = res["time"] <= T0 + 1e-12
    assert held.sum() == 1 + 10 and (~held).sum() == 20  # t = 0, then every 10 steps
    # at rest until t0: the drive delivers no power and the probe's angle is zero
    assert np.all(res["power"][held] == 0.0) and np.all(res["shaft_angle"][held] == 0.0)
    assert np.all(res["power"][~held] != 0.0)
    for t, phi, speed in measured:
        # phi(t) = omega (t - t0)^2 / (2 T) in the ramp, omega (t - t0 - T/2) after
        want = phi_closed(omega, T0, RAMP, t)
        # float32 root positions at ~10 mm: 1e-6 rad; the mid-step carrier rate is exact for a
        # linear ramp except in the steps that straddle t0 and t0 + T (omega dt^2 / (8 T))
        assert phi == pytest.approx(want, abs=1e-6), t
        if t <= T0:
            assert speed == 0.0  # the roots do not move at all (cross(0 a, r) = 0)
    for t, phi in zip(res["time"], res["shaft_angle"], strict=True):
        assert phi == pytest.approx(phi_closed(omega, T0, RAMP, t), rel=1e-12, abs=1e-15)


@wp.kernel
def _rigid_kernel(
    h: Helicoid,
    walls: Walls,
    shaft: int,
    times: wp.array(dtype=float),
    angle: wp.array(dtype=float),
    blade_speed: wp.array(dtype=float),
    shaft_rate: wp.array(dtype=float),
):
    i = wp.tid()
    angle[i] = helicoid_angle(h, times[i])
    blade_speed[i] = helicoid_speed(h, times[i])
    shaft_rate[i] = shaft_speed(walls, shaft, times[i])


@pytest.mark.parametrize("ramp", [0.0, RAMP])
def test_rigid_screw_held_until_start_time_then_ramped(ramp: float) -> None:
    sim = ws.Simulation(screw_scene("rigid", start_time=T0, ramp_time=ramp))
    sim.step(300)
    res = sim.results
    omega = sim.screw.omega
    held = res["time"] <= T0 + 1e-12
    assert held.sum() == 1 + 10  # t = 0, then every 10 steps to t0
    assert np.all(res["power"][held] == 0.0) and np.all(res["shaft_angle"][held] == 0.0)
    # P = T |omega(t)| at every frame, and the particles on the flight load the drive once it
    # turns (they bounce on the flight)
    speed = np.abs([omega_closed(omega, T0, ramp, t) for t in res["time"]])
    np.testing.assert_allclose(res["power"], res["drive_torque"] * speed, rtol=1e-14, atol=0)
    assert np.any(res["power"][~held] > 0.0)
    # the flight and shaft the particle kernels see (the model's own device structs)
    walls = sim.model.walls
    times = res["time"]
    n = len(times)
    out = [wp.zeros(n, dtype=float, device=sim.device) for _ in range(3)]
    ts = wp.array(times.astype(np.float32), dtype=float, device=sim.device)
    wp.launch(
        _rigid_kernel,
        n,
        inputs=[walls.helicoid, walls, walls.shaft_count - 1, ts],
        outputs=out,
        device=sim.device,
    )
    angle, blade_speed, shaft_rate = (o.numpy() for o in out)
    # the device holds t and t0 in float32 (omega jumps at t0 without a ramp)
    t32, t0_32 = ts.numpy().astype(np.float64), float(np.float32(T0))
    # phi(t) = omega (t - t0)^2 / (2 T) in the ramp, omega (t - t0 - T/2) after; float32
    want = np.array([phi_closed(omega, t0_32, ramp, t) for t in t32])
    np.testing.assert_allclose(angle, want, rtol=1e-5, atol=1e-7)
    want_w = np.array([omega_closed(omega, t0_32, ramp, t) for t in t32])
    np.testing.assert_allclose(blade_speed, want_w, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(shaft_rate, blade_speed)  # one definition, same float32
    assert np.all(angle[held] == 0.0) and np.all(shaft_rate[times < T0] == 0.0)


def _state(sim) -> dict[str, np.ndarray]:
    out = {f"state/{k}": v.numpy().copy() for k, v in sim.state.arrays().items()}
    if sim.fibres is not None:
        for k, v in sim.fibres.system.state_arrays().items():
            out[f"fibre/{k}"] = v.numpy().copy()
    return out


@pytest.mark.parametrize(
    "blade, reference",
    [
        ("rigid", {"rpm": 0.0}),
        # fibres start bent trailing the sense of rotation (screw.py), so a fibre screw at
        # rpm = 0 is another brush: the reference turns the same way, at another speed and ramp
        ("fibre", {"rpm": 200.0, "start_time": T0, "ramp_time": 3.0 * RAMP}),
    ],
)
def test_settle_then_run_equals_screw_at_rest_at_start_time(blade: str, reference: dict) -> None:
    """Held until t0 the screw is the same map as a screw at rest: omega(t) = 0 and phi(t) = 0
    exactly (not merely small), so the particle and fibre states at t0 agree bitwise."""
    held = ws.Simulation(screw_scene(blade, rpm=400.0, start_time=T0, ramp_time=RAMP))
    still = ws.Simulation(screw_scene(blade, **reference))
    steps = round(T0 / DT)
    held.step(steps)
    still.step(steps)
    assert held.time == still.time
    a, b = _state(held), _state(still)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    # contacts and their history are part of that state: the particles on the flight; the bent
    # fibres' tips on the tube wall (their tangential springs)
    if blade == "rigid":
        assert held.contact_count() > 0
    else:
        assert np.any(a["fibre/node_wall_spring"] != 0.0)


def test_checkpoint_keeps_start_time_and_resumes_bitwise(tmp_path) -> None:
    scene = screw_scene("rigid", start_time=T0, ramp_time=RAMP)
    ref = ws.Simulation(scene)
    ref.step(200)
    part = ws.Simulation(scene)
    part.step(60)  # still held
    path = tmp_path / "held.ckpt"
    part.save_checkpoint(str(path))
    resumed = ws.Simulation.resume(str(path))
    assert resumed.scene.screw.start_time == T0
    resumed.step(140)  # through t0 and the ramp
    a, b = _state(ref), _state(resumed)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    np.testing.assert_array_equal(ref.results["shaft_angle"], resumed.results["shaft_angle"])


# --------------------------------------------------------------------------------------------
# where the scene accepts it
# --------------------------------------------------------------------------------------------


def test_start_time_in_overrides_usd_and_sweeps(tmp_path) -> None:
    scene = screw_scene("rigid").with_overrides({"screw.start_time": "0.25"})
    assert scene.screw.start_time == 0.25
    path = tmp_path / "held.usda"
    scene.save(str(path))
    assert "warpscrew:startTime = 0.25" in path.read_text()
    assert ws.load_scene(str(path)).screw.start_time == 0.25
    assert parameter_unit("screw.start_time") == "s"


@pytest.mark.parametrize("value", ["-0.1", "nan", "inf"])
def test_start_time_must_be_finite_and_not_negative(value: str) -> None:
    with pytest.raises(ws.SceneError, match="start_time"):
        screw_scene("rigid").with_overrides({"screw.start_time": value})
