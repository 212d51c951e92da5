"""The wall kernel's near-wall skip (``Simulation.near_wall_skip``, kernels/particle_contact.py
``make_wall_near_kernel``): at each list build every sphere within the neighbour skin of a
static wall is flagged, and the wall kernel gives the others zero sums without a test. The rebuild
rule keeps every sphere within half the skin of its build position, so an unflagged sphere
cannot touch a wall before the next build and the full test would give it exactly zero: the
runs must be bitwise those with the skip off, through rebuilds, sorts, threads and a checkpoint
resume.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_pair_list import packed_box
from test_step_graphs import small_screw

import warpscrew as ws


def snapshot(sim: ws.Simulation) -> list[np.ndarray]:
    st = sim.state
    out = [sim.positions(), sim.velocities(), sim.angular_velocities(), st.wall_spring.numpy()]
    out += [np.asarray(sim.results.series[k]) for k in sorted(sim.results.series)]
    if sim.fibres is not None:
        out.append(sim.fibres.system.node_position.numpy())
    return out


def run_pair(scene: ws.Scene, steps: int, **kwargs) -> tuple[ws.Simulation, ws.Simulation]:
    full = ws.Simulation(scene, **kwargs)
    full.near_wall_skip = False
    skip = ws.Simulation(scene, **kwargs)
    assert skip.near_wall_skip and not full.near_wall_skip
    full.step(steps)
    skip.step(steps)
    return full, skip


@pytest.mark.parametrize("threads", [1, 2])
def test_box_with_the_skip_is_bitwise_the_full_wall_test(threads):
    full, skip = run_pair(packed_box("half"), 1500, threads=threads)
    assert full.rebuild_count == skip.rebuild_count > 3
    near = skip._wall_near.numpy()
    # the skip skips: a settled box of 300 spheres has spheres away from all six walls
    assert 0 < near.sum() < near.size
    wall_contacts = int((np.abs(full.state.wall_spring.numpy()).sum(1) > 0).sum())
    assert wall_contacts > 0  # the springs of spheres resting on the walls are compared
    for a, b in zip(snapshot(full), snapshot(skip), strict=True):
        assert np.array_equal(a, b)  # exact: the skipped spheres' full test gives zero


def test_screw_with_the_skip_is_bitwise_the_full_wall_test():
    # tube and shaft walls, the fibres, the periodic seams (images at rebuilds)
    full, skip = run_pair(small_screw(False, "per_block"), 1200)
    assert full.rebuild_count == skip.rebuild_count > 3
    near = skip._wall_near.numpy()
    assert 0 < near.sum() < near.size
    for a, b in zip(snapshot(full), snapshot(skip), strict=True):
        assert np.array_equal(a, b)


def test_a_resumed_run_flags_its_loaded_list(tmp_path):
    whole = ws.Simulation(packed_box("half"))
    whole.step(900)
    first = ws.Simulation(packed_box("half"))
    first.step(450)
    path = str(tmp_path / "box.ckpt")
    first.save_checkpoint(path)
    second = ws.Simulation.resume(path)
    assert second.near_wall_skip
    second.step(450)
    for a, b in zip(snapshot(whole)[:4], snapshot(second)[:4], strict=True):
        assert np.array_equal(a, b)  # exact: the flags at the loaded positions are valid


def test_the_skip_stays_off_for_a_moving_flight():
    # a helicoid moves: a sphere far from it at a build may be swept into it before the next
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"screw.blade": "rigid", "fills.0.count": 50}
    )
    sim = ws.Simulation(scene)
    assert sim.model.wall_set.helicoid is not None
    assert not sim.near_wall_skip
