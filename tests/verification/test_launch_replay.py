"""Recorded launches replayed by the Launcher (warpscrew/parallel.py ``Launcher.run``) give
bitwise the results of plain ``wp.launch`` calls.

A replay reuses the packed arguments of an earlier launch of the same kernel, dim and array
objects when every other value is equal, and re-packs struct arguments every time (Warp packs
a struct as its live ctypes storage, so field changes of the same struct object, such as the
per-fibre advance's carrier angle, are seen either way; the re-pack covers a new struct
object). Scalars change between launches (the per-node fibre kernel's inner-step index, the
substep count) and the neighbour list's arrays alternate between rebuilds. A stale argument
would change the trajectory: these runs compare every state array after hundreds of steps. A
mutation check when this was written (treating every scalar as unchanged) failed two of them.
"""

from __future__ import annotations

import numpy as np
import pytest
from screw_pitch import screw_pitch
from test_pair_list import packed_box

import warpscrew as ws


def small_screw(kernel: str) -> ws.Scene:
    return screw_pitch(fibre_kernel=kernel)


def run(scene: ws.Scene, replay: bool, steps: int) -> ws.Simulation:
    # host checks every step: plain launches, each through the launcher (one thread would
    # replay step graphs by default where a step can be captured, bypassing it)
    sim = ws.Simulation(scene, threads=1, check_interval=1)
    sim.launcher.replay = replay
    sim.step(steps)
    return sim


@pytest.mark.parametrize("kernel", ["per_fibre", "per_node", "per_block"])
def test_screw_replayed_is_bitwise_plain(kernel: str) -> None:
    plain = run(small_screw(kernel), False, 300)
    replayed = run(small_screw(kernel), True, 300)
    assert plain.launcher.replayed == 0
    assert plain.launcher.launched == replayed.launcher.launched > 8 * 300  # the same launches
    # most launches were replays: recorded instead are the first of each kernel, dim and
    # arrays, those after a list rebuild, and those whose scalars changed (the per-node
    # kernels' carrier angle of each inner step)
    assert replayed.launcher.replayed > 0.5 * replayed.launcher.launched
    assert replayed.rebuild_count > 0  # the list arrays alternated
    for name, a in plain.state.arrays().items():
        assert np.array_equal(a.numpy(), getattr(replayed.state, name).numpy()), name
    assert np.array_equal(plain.fibre_nodes(), replayed.fibre_nodes())
    assert np.array_equal(plain.results["drive_torque"], replayed.results["drive_torque"])


def test_packed_box_replayed_is_bitwise_plain() -> None:
    plain = run(packed_box("half"), False, 400)
    replayed = run(packed_box("half"), True, 400)
    assert replayed.launcher.replayed > 3 * 400
    for name, a in plain.state.arrays().items():
        assert np.array_equal(a.numpy(), getattr(replayed.state, name).numpy()), name


def test_records_are_bounded() -> None:
    """Fresh arrays at every launch (a new record each time) keep at most REPLAY_RECORDS
    records, so superseded arrays are not kept alive without bound."""
    import warp as wp
    from warpscrew.kernels.integrate import advance_time

    from warpscrew.parallel import REPLAY_RECORDS, Launcher

    launcher = Launcher("cpu", 1)
    for _ in range(3 * REPLAY_RECORDS):
        t = wp.zeros(1, dtype=wp.float64, device="cpu")
        launcher.run(advance_time, 1, [t, wp.float64(0.5)])
        assert float(t.numpy()[0]) == 0.5  # each launch ran: 0 + 0.5
    assert len(launcher._records) == REPLAY_RECORDS
    assert launcher.replayed == 0
