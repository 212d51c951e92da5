"""The energy ledger (settings.energy_ledger, warpscrew/energy.py; docs/energy.md).

Closed forms: the ledger's balance, input = stored change + dissipated (the residual is the
integration error, below 1 % of the input at a dt where every restitution is within 1 % of
its target: ``time_step.restitution_tolerance = 0.01``); a sphere sliding on a plane until it
rolls loses (1/7) m v0^2 to friction (from v0 to the rolling speed 5/7 v0, I = 2/5 m r^2),
every step's loss >= 0, and no tangential dashpot acts while it slides.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import warp as wp

import warpscrew as ws
from warpscrew.energy import DISSIPATED, INPUTS, STORED, ledger_report

wp.config.log_level = 0
RESTITUTION_WITHIN_1_PERCENT = {"time_step.restitution_tolerance": 0.01}


def run(scene, duration: float):
    sim = ws.Simulation(scene, device="cpu")
    return sim, sim.run(duration=duration)


def assert_balance(results, fraction: float = 0.01, scale: float | None = None, start: int = 0):
    """input - stored change - dissipated = residual, |residual| < fraction * input (or of
    ``scale`` [J], the energy at stake where the run has no input); ``start``: the frame the
    ledger starts at."""
    r = ledger_report(results)
    stored = sum(r[k] for k in STORED) - sum(results[k][start] for k in STORED)
    # the series add up: the residual is what input, stored change and losses leave
    feed = r.get("energy_feed_in", 0.0) - r.get("energy_feed_out", 0.0)  # open feeds only
    assert r["energy_input"] == pytest.approx(sum(r[k] for k in INPUTS) + feed)
    assert r["energy_stored_change"] == pytest.approx(stored)
    assert r["energy_dissipated"] == pytest.approx(sum(r[k] for k in DISSIPATED))
    balance = r["energy_input"] - r["energy_stored_change"] - r["energy_dissipated"]
    assert r["energy_residual"] == pytest.approx(balance)
    # the residual below 1 % of the total input (issue 29 item 2)
    total = r["energy_input"] if scale is None else scale
    assert abs(r["energy_residual"]) < fraction * total, r
    return r


def test_ledger_is_off_by_default_and_names_its_units():
    assert ws.Settings().energy_ledger is False
    scene = ws.load_scene("drop", overrides={"duration": 1e-4})
    _sim, res = run(scene, 1e-4)
    assert not [k for k in res.keys() if k.startswith("energy_")]
    assert "particle_speed_max" in res.keys()
    on = ws.load_scene("drop", overrides={"settings.energy_ledger": True, "duration": 1e-4})
    _sim, res = run(on, 1e-4)
    units = res.meta["units"]
    for key in (*INPUTS, *STORED, *DISSIPATED, "energy_residual"):
        assert key in res.keys() and units[key] == "J"
    assert units["particle_speed_peak"] == "m/s"


def test_ledger_setting_round_trips_through_usd(tmp_path):
    """settings.energy_ledger is written to USD (warpscrew:settings:energyLedger) only when
    on, and read back as it was written."""
    scene = ws.load_scene("drop")
    off, on = tmp_path / "off.usda", tmp_path / "on.usda"
    scene.save(str(off))
    scene.with_overrides({"settings.energy_ledger": True}).save(str(on))
    assert "energyLedger" not in off.read_text()
    assert ws.load_scene(str(off)).settings.energy_ledger is False
    assert ws.load_scene(str(on)).settings.energy_ledger is True
    with pytest.raises(ws.SceneError):
        scene.with_overrides({"settings.energy_ledger": "maybe"})


def closed_box():
    """60 spheres (e = 0.5, mu = 0.5) in the top third of the settling bed's box, closed by a
    lid: they fall 3-6 cm, hit the floor and settle."""
    bed = ws.load_scene("settling_bed")
    fill = dataclasses.replace(bed.fills[0], count=60, box_lo=(0.0, 0.0, 0.06))
    lid = ws.Plane(point=(0.0, 0.0, 0.09), normal=(0.0, 0.0, -1.0), material=fill.material,
                   name="box_zhi")  # fmt: skip
    return dataclasses.replace(bed, fills=(fill,), planes=(*bed.planes, lid)).with_overrides(
        {"settings.energy_ledger": True, **RESTITUTION_WITHIN_1_PERCENT}
    )


def test_closed_box_drop_balances():
    scene = closed_box()
    _sim, res = run(scene, 0.15)
    r = assert_balance(res)
    # the work of gravity is m g h of the fall: positive, and most of it dissipated
    assert r["energy_gravity_work"] > 0.0
    assert r["energy_normal_damping"] > 0.0 and r["energy_friction"] >= 0.0


def test_resumed_run_ledger_starts_at_the_resume(tmp_path):
    """A checkpoint mid-fall, resumed: the resumed run's ledger starts at its first step and
    balances over the rest of the fall and the impacts."""
    sim = ws.Simulation(closed_box(), device="cpu")
    sim.run(duration=0.06)
    path = str(tmp_path / "box.ckpt")
    sim.save_checkpoint(path)
    resumed = ws.Simulation.resume(path)
    res = resumed.run(duration=0.09)
    # the results go on from the checkpoint's frames (the last one at the resume, of the
    # first run's ledger); the ledger starts again at the resume: one frame later its input
    # is that frame's work alone
    start = int(np.flatnonzero(res["time"] >= 0.06 - 0.5 * resumed.dt)[0])
    assert 0.0 < res["energy_input"][start + 1] < res["energy_input"][start]
    r = assert_balance(res, start=start)
    # the work of gravity after the resume only: the rest of the fall, m g (h - 1/2 g t^2)
    assert 0.0 < r["energy_gravity_work"] < ledger_report(sim.results)["energy_input"] * 2


def test_settling_bed_balances():
    scene = ws.load_scene(
        "settling_bed",
        overrides={"settings.energy_ledger": True, "fills.0.count": 300,
                   **RESTITUTION_WITHIN_1_PERCENT},
    )  # fmt: skip
    _sim, res = run(scene, 0.1)
    assert_balance(res)


def test_sliding_sphere_friction_loss_and_sign_every_step():
    """A glass sphere (r = 10 mm, mu = 0.3) set on a plane sliding at v0 = 0.3 m/s: friction
    takes (1/7) m v0^2 until it rolls at 5/7 v0, t_s = 2 v0 / (7 mu g)."""
    drop = ws.load_scene("drop")
    r = float(drop.spheres.radius[0])
    v0, mu, g = 0.3, 0.3, 9.81
    spheres = dataclasses.replace(
        drop.spheres,
        position=np.array([[0.0, 0.0, r]]),
        velocity=np.array([[v0, 0.0, 0.0]]),
    )
    t_slide = 2.0 * v0 / (7.0 * mu * g)
    scene = dataclasses.replace(drop, spheres=spheres).with_overrides(
        {"settings.energy_ledger": True, "output.every_steps": 1}
    )
    sim, res = run(scene, 1.5 * t_slide)
    m = float(sim.masses()[0])
    friction = res["energy_friction"]
    # (1/7) m v0^2 lost to friction by the time it rolls (the normal bounce of the set-down
    # stores and damps m g delta_eq ~ 1e-6 of it); 1 %: friction ends at the first rolling step
    assert friction[-1] == pytest.approx(m * v0**2 / 7.0, rel=0.01)
    # the rolling speed 5/7 v0
    assert sim.velocities()[0, 0] == pytest.approx(5.0 / 7.0 * v0, rel=0.01)
    # every step: the slip's loss is >= 0 (the cap's removed spring is parallel to the
    # spring), and while it slides no tangential dashpot acts, so its loss does not move
    assert np.all(np.diff(friction) >= 0.0)
    sliding = res["time"] < 0.9 * t_slide
    assert np.all(np.diff(res["energy_tangential_damping"][sliding]) == 0.0)
    # no input here: the energy at stake is the initial 1/2 m v0^2
    assert_balance(res, scale=0.5 * m * v0**2)


def test_oblique_impact_in_gross_sliding_matches_impulse_theory():
    """A glass sphere (r = 10 mm, e = 0.9, mu = 0.3, no gravity) hits a plane at v_n = 1 m/s
    with v_t = 3 m/s and no spin: v_t / v_n > 7/2 mu (1 + e), so it slides throughout the
    impact (Chung & Ooi 2011, test 6 regime). With P the normal impulse, rigid-body impulse
    theory gives v_t' = v_t - mu P / m, w' = 5 mu P / (2 m r), and the slip speed falls
    linearly with the impulse, v_s(p) = v_t - 7/2 mu p / m, so friction dissipates
    int mu v_s dp = mu P v_t - 7/4 mu^2 P^2 / m."""
    drop = ws.load_scene("drop")
    r = float(drop.spheres.radius[0])
    v_t, v_n, mu = 3.0, 1.0, 0.3
    spheres = dataclasses.replace(
        drop.spheres,
        position=np.array([[0.0, 0.0, r + 1.0e-4]]),
        velocity=np.array([[v_t, 0.0, -v_n]]),
    )
    scene = dataclasses.replace(drop, spheres=spheres).with_overrides(
        {"settings.energy_ledger": True, "output.every_steps": 1, "gravity": (0.0, 0.0, 0.0)}
    )
    sim, res = run(scene, 1.0e-3)
    m = float(sim.masses()[0])
    v = sim.velocities()[0]
    impulse = m * (v[2] + v_n)  # P = m (v_n' + v_n), the simulated restitution's impulse
    assert v[0] == pytest.approx(v_t - mu * impulse / m, rel=1e-3)  # v_t' = v_t - mu P / m
    # w' = 5 mu P / (2 m r); the contact force acts at the arm r - delta, not r
    # (delta_max / r ~ 0.2 % at 1 m/s: Hertz), hence 0.5 %
    spin = sim.angular_velocities()[0, 1]
    assert spin == pytest.approx(5.0 * mu * impulse / (2.0 * m * r), rel=5e-3)
    friction = res["energy_friction"]
    # the tangential force's whole loss, D = mu P v_t - 7/4 mu^2 P^2 / m (0.5 %: the arm
    # r - delta again). It is the slip's loss (friction, 1.021 D here: the cap also frees what
    # the springs held) and what the springs gave back net (-0.019 D: their stiffness grows
    # with the overlap at a fixed length, Mindlin's S_t = 8 G* sqrt(R* delta))
    expected = mu * impulse * v_t - 1.75 * mu**2 * impulse**2 / m
    tangential = friction[-1] + res["energy_tangential_spring"][-1]
    assert tangential == pytest.approx(expected, rel=5e-3)
    # every step: the slip's loss >= 0, and no tangential dashpot (it slides throughout)
    assert np.all(np.diff(friction) >= 0.0)
    assert np.all(res["energy_tangential_damping"] == 0.0)
    assert_balance(res, scale=0.5 * m * (v_t**2 + v_n**2))


def open_feed_scene():
    """A rigid-flight screw (a helicoid: a moving wall) with an open feed: glass beads fed at
    0.02 kg/s at the inlet, removed past the outlet (tests/unit/test_feed.py's scene)."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81), name="ledger_feed")
    b.add_material("glass", youngs_modulus=1e7, poisson_ratio=0.3, density=2500.0)
    b.add_material("steel", youngs_modulus=2e8, poisson_ratio=0.3, density=7800.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    for m in ("glass", "steel", "pvc"):
        b.set_interaction("glass", m, restitution=0.5, friction=0.3, rolling_friction=0.01)
    b.add_screw(
        tube_diameter=0.03, shaft_diameter=0.01, length=0.04, pitch=0.03, blade="rigid",
        shaft_material="steel", fibre_material="steel", inclination_deg=0.0, rpm=600.0,
        feed="open", feed_rate=0.02, feed_material="glass", feed_radius=0.0015,
        feed_interval=0.002, feed_seed=5,
    )  # fmt: skip
    b.add_fill(count=30, radius=0.0015, material="glass", region="screw", seed=2)
    b.set_output(every_time=0.002)
    return b.build()


def test_open_feed_and_moving_flight_balance():
    """The drive's work through the rotating flight, and the kinetic energy the removed
    particles carry out (``energy_feed_out``), close the balance."""
    scene = open_feed_scene().with_overrides(
        {"settings.energy_ledger": True, **RESTITUTION_WITHIN_1_PERCENT}
    )
    _sim, res = run(scene, 0.06)
    r = assert_balance(res)
    assert r["energy_drive_work"] > 0.0 and r["energy_feed_out"] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("count, duration", [(1000, 0.01)])
def test_default_screw_cpu_balances(count, duration):
    """The packaged screw (100 fibres, preloaded against the tube) with fewer particles
    (``fills.0.count``), on the CPU: drive, fibre strain released, friction and damping."""
    scene = ws.load_scene(
        "flexible_screw",
        overrides={"settings.energy_ledger": True, "fills.0.count": count,
                   **RESTITUTION_WITHIN_1_PERCENT},
    )  # fmt: skip
    _sim, res = run(scene, duration)
    r = assert_balance(res)
    assert r["energy_drive_work"] > 0.0 and r["energy_fibre_damping"] > 0.0


def test_default_screw_short_cpu_run_balances():
    """The packaged screw with 300 particles for 2 ms on the CPU (the fast variant of the
    test above)."""
    scene = ws.load_scene(
        "flexible_screw",
        overrides={"settings.energy_ledger": True, "fills.0.count": 300,
                   **RESTITUTION_WITHIN_1_PERCENT},
    )  # fmt: skip
    sim, res = run(scene, 0.002)
    assert_balance(res)
    # the fibres' tube reaches a fibre length past both ends of the periodic section (a tip
    # bending past an end stays on the wall: docs/energy.md "Fibre-node speeds")
    tube, fibre_tube = sim.screw.tube, sim.fibres.system.tube
    reach = max(f.length for f in sim.fibres.fibre_specs)
    assert fibre_tube.length == pytest.approx(tube.length + 2.0 * reach)
    axial = np.dot(np.subtract(fibre_tube.origin, tube.origin), tube.axis)
    assert axial == pytest.approx(-reach)


def test_residual_at_the_scene_dt_is_reported():
    """At the drop scene's own dt (restitution within its 5 %) the residual is reported and
    small against the input: 0.2 % over the fall, the impact and the rebound (docs/energy.md),
    of which the float32 velocities' rounding ``energy_rounding`` and the Hertz spring's
    discrete work ``energy_hertz_work`` account for all but rounding."""
    scene = ws.load_scene("drop", overrides={"settings.energy_ledger": True})
    _sim, res = run(scene, 0.2)
    r = ledger_report(res)
    assert r["energy_residual_fraction"] < 0.01
    # residual = -(Hertz elastic work + its potential's change) - rounding
    explained = -(r["energy_hertz_work"] + r["energy_hertz"]) - r["energy_rounding"]
    assert r["energy_residual"] == pytest.approx(explained, rel=1e-3, abs=1e-9)
    assert math.isfinite(r["energy_residual_fraction"])
