"""Checkpoint / resume: a CPU run resumed from a checkpoint continues bitwise identically.

The closed-form statement tested: for a deterministic map F (one CPU step), F^(N+M)(x0) ==
F^M(restore(save(F^N(x0)))) exactly, for every state array and every probe series.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import warpscrew as ws
from warpscrew import checkpoint as ck


def box_scene(count: int = 48) -> ws.Scene:
    """``count`` spheres (r = 1.5 mm) on a lattice 2.04 r apart in a closed 12.5 mm
    box (12.5 mm: the lattice's last row ends at 7.14 r + r = 12.21 mm), with seeded random
    velocities of ~0.3 m/s: they collide within a few steps, so
    contact springs (history) and wall springs are non-zero at the checkpoint."""
    r = 0.0015
    b = ws.SceneBuilder(name="ck_box")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5, rolling_friction=0.01)
    b.add_box(lo=(0, 0, 0), hi=(0.0125, 0.0125, 0.0125), material="m", top=True)
    g = np.arange(4) * 2.04 * r + 1.02 * r
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)[:count]
    rng = np.random.default_rng(7)
    b.add_spheres(
        positions=pos, radii=r, material="m", velocities=rng.normal(0.0, 0.3, size=pos.shape)
    )
    b.set_output(every_steps=7)
    return b.build()


def screw_scene() -> ws.Scene:
    """A one-pitch periodic fibre screw (50 fibres of 2 segments) with 50 starch particles."""
    b = ws.SceneBuilder(name="ck_screw")
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
    b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("nylon66", "pvc", restitution=0.3, friction=0.4)
    b.set_interaction("nylon66", "nylon66", restitution=0.3, friction=0.4)
    b.add_screw(length=0.02, fibre_segments=2)
    b.add_fill(count=50, radius=0.002, material="starch", region="screw", seed=3)
    b.set_output(every_steps=3)
    return b.build()


def _snapshot(sim) -> dict[str, np.ndarray]:
    out = {f"state/{k}": v.numpy().copy() for k, v in sim.state.arrays().items()}
    if sim.fibres is not None:
        for k, v in sim.fibres.system.state_arrays().items():
            out[f"fibre/{k}"] = v.numpy().copy()
        cur = sim.fibres.current
        out["coupling/slot"] = sim.fibres.slot_segment[cur].numpy().copy()
        out["coupling/spring"] = sim.fibres.spring[cur].numpy().copy()
    return out


def _assert_same(a, b) -> None:
    sa, sb = _snapshot(a), _snapshot(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        # bitwise: the resumed run is the same deterministic map applied to the same bits
        assert np.array_equal(sa[k], sb[k], equal_nan=True), k
    assert a.time == b.time and a.step_count == b.step_count
    assert a.rebuild_count == b.rebuild_count
    assert a.state.capacity == b.state.capacity
    assert a.results.series.keys() == b.results.series.keys()
    for k in a.results.series:
        assert np.array_equal(a.results[k], b.results[k], equal_nan=True), k
    assert a.probes.frame == b.probes.frame


@pytest.mark.parametrize(
    "make, n, m",
    [(box_scene, 150, 160), (screw_scene, 7, 8)],
    ids=["particles_walls", "screw_fibres"],
)
def test_resume_is_bitwise(tmp_path, make, n, m):
    scene = make()
    ref = ws.Simulation(scene)
    ref.step(n + m)
    if scene.fibres or scene.screw is None:
        assert ref.contact_count() > 0  # contacts (and their history) are part of the state
    part = ws.Simulation(scene)
    part.step(n)
    path = tmp_path / "run.ckpt"
    part.save_checkpoint(str(path))
    assert not (tmp_path / "run.ckpt.tmp").exists()  # atomic: the temp file was renamed
    if scene.fibres or scene.screw is not None:
        # the carrier motion is rewritten before every advance: not saved, so older per-fibre
        # files, which lack it, resume too
        with np.load(path, allow_pickle=False) as z:
            assert not any(k.endswith("_carrier_motion") for k in z.files)
    resumed = ws.Simulation.resume(str(path), scene=scene)
    assert resumed.step_count == n
    resumed.step(m)
    _assert_same(ref, resumed)


def test_neighbour_list_restored_not_rebuilt(tmp_path):
    """The restored list equals the saved one even where a fresh rebuild would differ: the
    springs (history) would be lost by a rebuild, so compare them too."""
    sim = ws.Simulation(box_scene())
    sim.step(100)
    springs = sim.state.neighbour_spring.numpy()
    assert np.any(springs != 0)  # there is history to lose
    path = tmp_path / "a.ckpt"
    sim.save_checkpoint(str(path))
    back = ws.Simulation.resume(str(path))
    for name in (
        "neighbour_index",
        "neighbour_count",
        "neighbour_spring",
        "wall_spring",
        "position_at_build",
    ):
        assert np.array_equal(
            getattr(back.state, name).numpy(), getattr(sim.state, name).numpy()
        ), name


def test_run_checkpoint_every_and_resume(tmp_path):
    scene = box_scene()
    ref = ws.Simulation(scene)
    dt = ref.dt
    ref.run(duration=200 * dt)
    sim = ws.Simulation(scene)
    path = tmp_path / "every.ckpt"
    # the periodic cadence alone (by default the run's end state is written last: step 120)
    sim.run(
        duration=120 * dt, checkpoint=str(path), checkpoint_every=50 * dt, final_checkpoint=False
    )
    header, _ = ck.read(path)
    assert header["step_count"] == 100  # last multiple of 50 steps within 120 steps
    back = ws.Simulation.resume(str(path))
    back.run(duration=100 * dt)
    _assert_same(ref, back)


def test_other_scene_refused(tmp_path):
    sim = ws.Simulation(box_scene())
    path = tmp_path / "a.ckpt"
    sim.save_checkpoint(str(path))
    with pytest.raises(ws.CheckpointError, match="another scene"):
        ws.Simulation.resume(str(path), scene=box_scene(count=41))


def _rewrite_header(path, **changes) -> None:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays["header"].tobytes().decode())
    header.update(changes)
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("warpscrew_version", "0.0.0-other", "warpscrew_version"),
        ("format_version", 999, "format_version"),
        ("scene_hash", "0" * 64, "hash"),
    ],
)
def test_other_version_or_corrupt_header_refused(tmp_path, key, value, words):
    sim = ws.Simulation(box_scene())
    path = tmp_path / "a.ckpt"
    sim.save_checkpoint(str(path))
    _rewrite_header(path, **{key: value})
    with pytest.raises(ws.CheckpointError, match=words):
        ws.Simulation.resume(str(path))


def test_not_a_checkpoint(tmp_path):
    p = tmp_path / "junk.ckpt"
    p.write_bytes(b"not a zip at all")
    with pytest.raises(ws.CheckpointError, match="not a warpscrew checkpoint"):
        ws.Simulation.resume(str(p))
    with pytest.raises(ws.CheckpointError, match="no such file"):
        ws.Simulation.resume(str(tmp_path / "missing.ckpt"))
    z = tmp_path / "other.npz"
    np.savez(z, a=np.zeros(3))
    with pytest.raises(ws.CheckpointError, match="no header"):
        ws.Simulation.resume(str(z))
    # a truncated checkpoint (e.g. a copy cut short) is refused, not half-loaded
    sim = ws.Simulation(box_scene())
    good = tmp_path / "good.ckpt"
    sim.save_checkpoint(str(good))
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ws.CheckpointError):
        ws.Simulation.resume(str(cut))
    assert zipfile.is_zipfile(good)


def test_scene_dict_round_trip_keeps_hash():
    for scene in (box_scene(), screw_scene()):
        back = ck.scene_from_dict(json.loads(json.dumps(scene.to_dict())))
        assert back == scene
        assert back.content_hash() == scene.content_hash()


def test_results_table_atomic(tmp_path):
    sim = ws.Simulation(box_scene())
    sim.step(30)
    p = tmp_path / "r.csv"
    ck.write_results_table(sim.results, p)
    rows = p.read_text().splitlines()
    assert rows[0].split(",")[0] == "time"
    assert len(rows) == 1 + len(sim.results["time"])  # header + one row per frame
    assert float(rows[-1].split(",")[0]) == sim.results["time"][-1]  # repr: exact
    assert not (tmp_path / "r.csv.tmp").exists()


def test_split_fibre_build_state_is_not_saved(tmp_path):
    """The split fibre-list build (the CUDA default) keeps lane counts that
    every build rewrites before reading them, and the fibres' bounding spheres likewise: a
    checkpoint saves none of them, so a CPU file resumes on CUDA and an older CUDA file
    resumes today. Written here with the split build switched on, it resumes bitwise."""
    scene = screw_scene().with_overrides({"settings.fibre_candidate_search": "all_segments"})
    ref = ws.Simulation(scene)
    ref.fibres.split_candidate_build = True
    ref.step(15)
    part = ws.Simulation(scene)
    part.fibres.split_candidate_build = True
    part.step(7)
    path = tmp_path / "split.ckpt"
    part.save_checkpoint(str(path))
    with np.load(path, allow_pickle=False) as z:
        for name in ("_lane_count", "fibre_center", "fibre_bound"):
            assert not any(k.endswith(name) for k in z.files), name
    resumed = ws.Simulation.resume(str(path), scene=scene)
    assert not resumed.fibres.split_candidate_build  # the CPU's default: one thread each
    resumed.step(8)
    _assert_same(ref, resumed)


def test_mapped_host_records_refused_after_the_first_step():
    """``Simulation.mapped_host_records`` re-tests the pinned ring with a write, so it may be
    set only before any record is pending: afterwards it raises, naming the step."""
    sim = ws.Simulation(box_scene())
    sim.mapped_host_records = False  # before the first step: accepted
    sim.step(1)
    with pytest.raises(RuntimeError, match="before the first step"):
        sim.mapped_host_records = True
