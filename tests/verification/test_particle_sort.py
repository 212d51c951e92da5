"""Spatial sorting of the particles (``settings.particle_sort``, kernels/particle_sort.py).

A sort renumbers the particles in storage and moves every per-particle array with them; the
contact list keeps each contact's tangential spring under the partners' new numbers. It is a
relabelling, so the physics is the unsorted run's up to the order of float32 sums, and every
output (positions(), velocities(), probes, checkpoints) keeps the scene's own numbering.
"""

from __future__ import annotations

import numpy as np
import pytest
from screw_pitch import screw_pitch
from test_pair_list import packed_box
from warpscrew.kernels.particle_sort import SORT_KEY_BITS

import warpscrew as ws
from warpscrew.state import list_rows


def shuffled_box(pair_list: str = "half", sort: str = "off", interval: int = 1000) -> ws.Scene:
    """tests/verification/test_pair_list.py's packed box with its spheres numbered at random."""
    return packed_box(
        pair_list, shuffle=True, particle_sort=sort, particle_sort_interval=interval
    ).with_overrides({"output.every_steps": 50})


def cell_keys(x: np.ndarray, cell: float) -> np.ndarray:
    """The "cells" sort key of kernels/particle_sort.py in numpy: (k_z 1024 + k_y) 1024 + k_x,
    k = floor(x / cell) mod 1024."""
    k = np.floor(x / cell).astype(np.int64) & 1023
    return (k[:, 2] * 1024 + k[:, 1]) * 1024 + k[:, 0]


def contacts_by_id(sim: ws.Simulation) -> dict[tuple[int, int, int], tuple]:
    """{(id_i, id_j, image): spring} of the contact list, in the particles' own numbers."""
    st = sim.state
    n, cap = sim.model.particle_count, st.capacity
    idx = list_rows(st.neighbour_index.numpy(), n, cap, sim.slot_major)
    spr = list_rows(st.neighbour_spring.numpy(), n, cap, sim.slot_major)
    cnt = st.neighbour_count.numpy()[:n]
    out = {}
    for slot in range(n):
        for k in range(cnt[slot]):
            code = int(idx[slot, k])
            j = code // 3
            key = (sim.particle_index(slot), sim.particle_index(j), code - 3 * j)
            out[key] = tuple(spr[slot, k].tolist())
    return out


def test_a_sort_orders_storage_by_cell_and_keeps_the_scene_numbering() -> None:
    plain = ws.Simulation(shuffled_box(sort="off"), threads=1)
    cells = ws.Simulation(shuffled_box(sort="cells"), threads=1)
    assert plain.sort_count == 0 and plain.particle_id is None
    assert cells.sort_count == 1  # at the first neighbour build
    stored = cells.state.particle_position.numpy().astype(np.float64)
    keys = cell_keys(stored, 2.0 * cells.model.particle_radius_max)
    assert np.all(np.diff(keys) >= 0)  # storage follows the cells
    assert keys.max() < 2**SORT_KEY_BITS
    assert not np.all(np.diff(cell_keys(plain.positions(), 2.4e-3)) >= 0)  # it was shuffled
    # outputs in the scene's numbering: at step 0 the same arrays, bitwise
    assert np.array_equal(cells.positions(), plain.positions())
    assert np.array_equal(cells.velocities(), plain.velocities())
    ids = cells.particle_id.numpy()
    assert sorted(ids.tolist()) == list(range(cells.model.particle_count))
    # the model's arrays moved with the particles
    r = cells.model.particle_radius.numpy()
    assert np.array_equal(r, plain.model.particle_radius.numpy()[ids])
    for slot in (0, 17, 299):
        assert np.array_equal(stored[slot], plain.positions()[cells.particle_index(slot)])


def test_contacts_and_their_springs_survive_a_sort() -> None:
    sim = ws.Simulation(shuffled_box(sort="morton"), threads=1)
    sim.step(1500)
    before = contacts_by_id(sim)
    touching = sum(1 for s in before.values() if any(s))
    assert touching > 10  # sheared contacts with a spring to carry
    count = sim.sort_count
    sim._sort_particles()
    assert sim.sort_count == count + 1
    assert contacts_by_id(sim) == before  # the same contacts, springs bitwise


@pytest.mark.parametrize("pair_list", ["half", "full"])
@pytest.mark.parametrize("sort", ["cells", "morton"])
def test_sorted_runs_follow_the_unsorted_physics(pair_list: str, sort: str) -> None:
    plain = ws.Simulation(shuffled_box(pair_list, "off"), threads=1)
    srt = ws.Simulation(shuffled_box(pair_list, sort, interval=40), threads=1)
    for _ in range(4):
        plain.step(100)
        srt.step(100)
        assert plain.contact_count() == srt.contact_count() > 0
    assert srt.sort_count > 2  # sorted again at later rebuilds
    # only the order of float32 sums differs (as half vs full lists, test_pair_list.py):
    # 400 steps of dense collisions stay within 1e-6 of the 1 mm radius
    assert np.abs(plain.positions() - srt.positions()).max() < 1e-9  # [m]
    dv = np.abs(plain.velocities() - srt.velocities()).max()
    assert dv < 1e-4 * np.abs(plain.velocities()).max()
    for key in ("kinetic_energy", "contact_count"):
        a, b = np.asarray(plain.results[key]), np.asarray(srt.results[key])
        assert np.allclose(a, b, rtol=1e-4, atol=0.0), key


def test_float64_positions_sort_too() -> None:
    """settings.precision = float64: the keys and the gathers take vec3d positions."""
    over = {"settings.precision": "float64"}
    plain = ws.Simulation(shuffled_box("half", "off").with_overrides(over), threads=1)
    srt = ws.Simulation(shuffled_box("half", "morton", 40).with_overrides(over), threads=1)
    plain.step(200)
    srt.step(200)
    assert srt.sort_count > 1
    assert srt.state.particle_position.numpy().dtype == np.float64
    assert np.abs(plain.positions() - srt.positions()).max() < 1e-9  # [m], as above


def test_a_sorted_run_resumes_bitwise(tmp_path) -> None:
    scene = shuffled_box("half", "cells", interval=40)
    whole = ws.Simulation(scene, threads=1)
    whole.step(230)
    first = ws.Simulation(scene, threads=1)
    first.step(130)
    path = tmp_path / "sorted.wsck"
    first.save_checkpoint(str(path))
    resumed = ws.Simulation.resume(str(path), threads=1)  # bitwise for the same count
    assert resumed.sort_count == first.sort_count > 1
    resumed.step(100)
    assert resumed.sort_count == whole.sort_count
    assert np.array_equal(resumed.positions(), whole.positions())
    assert np.array_equal(resumed.velocities(), whole.velocities())
    assert np.array_equal(
        resumed.model.particle_radius.numpy(), whole.model.particle_radius.numpy()
    )


def test_screw_pitch_with_fibres_sorted() -> None:
    """Particle-fibre contact rows move with the particles; the fibre list is rebuilt."""
    plain = ws.Simulation(screw_pitch(count=150, every_steps=25), threads=1)
    srt = ws.Simulation(
        screw_pitch(count=150, every_steps=25, particle_sort="cells", particle_sort_interval=30),
        threads=1,
    )
    plain.step(1000)  # the fill settles, then the blade moves it: rebuilds from step ~700
    srt.step(1000)
    assert srt.sort_count > 2
    assert plain.contact_count() == srt.contact_count() > 0
    assert np.abs(plain.positions() - srt.positions()).max() < 1e-9  # [m], as above
    t1 = np.asarray(plain.results["drive_torque"])
    t2 = np.asarray(srt.results["drive_torque"])
    # as test_host_checks.py's screw: float32 sums in another order
    assert np.abs(t1 - t2).max() < 1e-5 * np.abs(t1).max()


def open_feed_scene(sort: str) -> ws.Scene:
    """The default screw with an open feed (an inlet and an outlet)."""
    feed = {"feed": "open", "feed_rate": 0.05, "feed_material": "starch", "feed_radius": 0.0015}
    over = {f"screw.{k}": v for k, v in feed.items()}
    return ws.load_scene("flexible_screw").with_overrides(
        {**over, "fills.0.count": 0, "settings.particle_sort": sort}
    )


def test_auto_sorts_only_large_scenes_and_a_feed_refuses_a_sort(monkeypatch) -> None:
    import warpscrew.simulation as simulation

    assert ws.Simulation(shuffled_box(sort="auto"), threads=1).particle_sort == "off"
    monkeypatch.setattr(simulation, "SORT_MIN_PARTICLES", 300)  # the box holds 300 spheres
    big = ws.Simulation(shuffled_box(sort="auto"), threads=1)
    assert big.particle_sort == "cells" and big.sort_count == 1
    assert ws.Simulation(open_feed_scene("auto")).particle_sort == "off"
    with pytest.raises(ws.SceneError, match="particle_sort"):
        ws.Simulation(open_feed_scene("cells"))
