"""The slot-major contact list (``settings.neighbour_layout = "slot_major"``, entry k of
particle i at k N + i) against the particle-major one (at i K + k): kernels/neighbours.py.

Only the addresses change: every kernel visits a particle's entries in the same order, so the
reference is exact. Positions, velocities, spins, forces, contact counts and every stored
tangential spring (read through ``state.list_rows``) must be bitwise equal after many steps
with rebuilds, capacity growth (the history carried between lists of different strides),
periodic images, fibres, an open feed (rows re-indexed at every event) and a checkpoint
written in one layout and resumed in the other.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
from screw_pitch import screw_pitch
from test_pair_list import packed_box as pair_list_box

import warpscrew as ws
from warpscrew.state import list_flat, list_rows

DEVICE = os.environ.get("WARPSCREW_TEST_DEVICE", "cpu")
LAYOUTS = ("particle_major", "slot_major")


def packed_box(**settings) -> ws.Scene:
    """tests/verification/test_pair_list.py's colliding box with ``settings.<key>`` overrides."""
    return pair_list_box(settings.pop("pair_list")).with_overrides(
        {f"settings.{k}": v for k, v in settings.items()}
    )


def contact_rows(sim: ws.Simulation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(index (N, K), count (N,), spring (N, K, 3)) of the contact list, particle-major."""
    st = sim.state
    n, cap = sim.model.particle_count, st.capacity
    return (
        list_rows(st.neighbour_index.numpy(), n, cap, sim.slot_major),
        st.neighbour_count.numpy()[:n],
        list_rows(st.neighbour_spring.numpy(), n, cap, sim.slot_major),
    )


def assert_bitwise_same(a: ws.Simulation, b: ws.Simulation) -> None:
    st_a, st_b = a.state, b.state
    for name in (
        "particle_position",
        "particle_velocity",
        "particle_angular_velocity",
        "particle_force",
        "particle_torque",
        "particle_contacts",
        "wall_spring",
    ):
        assert np.array_equal(getattr(st_a, name).numpy(), getattr(st_b, name).numpy()), name
    assert st_a.capacity == st_b.capacity
    for x, y, what in zip(contact_rows(a), contact_rows(b), ("index", "count", "spring")):
        count = contact_rows(a)[1]
        if x.ndim >= 2:  # compare the used entries only (the rest is zero in both)
            used = np.arange(x.shape[1])[None, :] < count[:, None]
            assert np.array_equal(x[used], y[used]), what
        else:
            assert np.array_equal(x, y), what


def test_list_rows_round_trip() -> None:
    """list_flat inverts list_rows in both layouts; slot-major puts entry k of particle i at
    k N + i (N = 4 particles, K = 3 entries)."""
    rows = np.arange(12).reshape(4, 3)  # rows[i, k] = 3 i + k
    for slot_major in (False, True):
        flat = list_flat(rows, slot_major)
        assert np.array_equal(list_rows(flat, 4, 3, slot_major), rows)
    slot = list_flat(rows, True)
    assert slot[2 * 4 + 1] == rows[1, 2]  # k = 2, i = 1 -> k N + i = 9
    assert np.array_equal(list_flat(rows, False), np.arange(12))  # particle-major: i K + k


@pytest.mark.parametrize("pair_list", ["half", "full"])
def test_dense_box_bitwise_with_rebuilds_and_growth(pair_list: str) -> None:
    """300 colliding spheres, 400 steps; capacity 2 forces the list to grow at the first
    build, so history is carried between lists of different strides."""
    sims = {
        lay: ws.Simulation(
            packed_box(pair_list=pair_list, neighbour_layout=lay, contacts_per_particle=2),
            device=DEVICE,
        )
        for lay in LAYOUTS
    }
    assert sims["slot_major"].slot_major and not sims["particle_major"].slot_major
    for sim in sims.values():
        sim.step(400)
    a, b = sims["particle_major"], sims["slot_major"]
    assert a.rebuild_count > 2 and a.rebuild_count == b.rebuild_count
    assert a.state.capacity > 2  # grew
    assert a.contact_count() > 0
    springs = contact_rows(a)[2]
    assert np.abs(springs).max() > 0.0  # there is history to carry
    assert_bitwise_same(a, b)


def small_screw(layout: str) -> ws.Scene:
    return screw_pitch(neighbour_layout=layout)


def test_periodic_screw_bitwise() -> None:
    """Fibre screw section: pairs across the seam (images), fibres, walls; 300 steps."""
    a, b = (ws.Simulation(small_screw(lay), device=DEVICE) for lay in LAYOUTS)
    a.step(300)
    b.step(300)
    assert a.rebuild_count > 0
    assert_bitwise_same(a, b)
    assert np.array_equal(a.results["drive_torque"], b.results["drive_torque"])


def test_checkpoint_written_slot_major_resumes_particle_major(tmp_path) -> None:
    """The file holds the list particle-major: a slot-major run saved at step 150 and resumed
    with the particle-major layout continues bitwise like an uninterrupted particle-major
    run (and the other way round)."""
    ref = ws.Simulation(small_screw("particle_major"), device=DEVICE)
    ref.step(300)
    for saved, resumed in (LAYOUTS[::-1], LAYOUTS):
        part = ws.Simulation(small_screw(saved), device=DEVICE)
        part.step(150)
        path = tmp_path / f"{saved}.ckpt"
        part.save_checkpoint(str(path))
        back = ws.Simulation.resume(str(path), scene=small_screw(resumed), device=DEVICE)
        assert back.slot_major == (resumed == "slot_major")
        back.step(150)
        assert_bitwise_same(ref, back)


def test_open_feed_bitwise() -> None:
    """Open feed (tests/unit/test_feed.py's scene): every insertion/removal event re-indexes
    the list's rows (feed.py _remap_neighbours) in the run's layout."""
    spec = importlib.util.spec_from_file_location(
        "feed_scenes", Path(__file__).parents[1] / "unit" / "test_feed.py"
    )
    feed_tests = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(feed_tests)
    scene = feed_tests.feed_scene()
    a, b = (
        ws.Simulation(scene.with_overrides({"settings.neighbour_layout": lay}), device=DEVICE)
        for lay in LAYOUTS
    )
    steps = 8 * a.feed.event_steps + 3
    a.step(steps)
    b.step(steps)
    assert a.feed.inserted_count > 0
    assert a.model.particle_count == b.model.particle_count
    assert_bitwise_same(a, b)
