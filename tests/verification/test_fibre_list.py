"""The particle-fibre Verlet list misses no contact: after many steps of a filling screw (the
list rebuilt only when a particle or a fibre node moved half the skin), the contacts the kernel
found equal a brute-force count over every particle, segment and periodic image."""

from __future__ import annotations

import numpy as np
import pytest

import warpscrew as ws


def brute_force_contacts(sim: ws.Simulation) -> int:
    """Particle-capsule overlaps |x_i - k L a - c| < r_i + r_f, c the closest point of the
    segment, k in {-1, 0, 1} (periodic section) [count]."""
    cp = sim.fibres
    fs = cp.system
    x = sim.positions()
    r = sim.radii()
    nodes = fs.node_position.numpy().astype(np.float64)
    a_idx = fs.segment_node_a.numpy()
    b_idx = fs.segment_node_b.numpy()
    rf = fs.node_radius.numpy().astype(np.float64)[a_idx]
    xa, xb = nodes[a_idx], nodes[b_idx]
    ab = xb - xa
    period = np.asarray(sim.screw.axis) * sim.screw.length
    count = 0
    for k in (-1, 0, 1):
        xi = x - k * period  # (N, 3)
        rel = xi[:, None, :] - xa[None, :, :]  # (N, S, 3)
        t = np.clip((rel * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0.0, 1.0)
        d = rel - t[..., None] * ab[None]
        dist = np.linalg.norm(d, axis=-1)
        count += int(((r[:, None] + rf[None, :] - dist) > 0.0).sum())
    return count


@pytest.mark.parametrize("skin", [0.3, 1.2])  # the sphere list's skin, the default
def test_verlet_list_finds_every_particle_fibre_contact(skin: float) -> None:
    """``settings.fibre_list_skin`` [of r_max]: the list stays complete at any skin."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "settings.fibre_list_skin": skin}
    )
    sim = ws.Simulation(scene, threads=1)
    found = []
    for _ in range(6):
        sim.step(60)
        cp = sim.fibres
        # the slots written by the last coupling hold one entry per touching segment
        slots = cp.slot_segment[cp.current].numpy()
        found.append((int((slots >= 0).sum()), brute_force_contacts(sim)))
    assert found[-1][0] > 0  # particles press on the fibres by now
    # the positions the contacts were found at are those of the last force pass (the end of
    # the step), the same ones the brute force reads: the counts agree exactly
    assert all(kernel == brute for kernel, brute in found), found


def _rebuilt_lists(sim: ws.Simulation, search: str) -> list[frozenset]:
    """Rebuild the particle-fibre candidate lists at the current state with ``search``; each
    particle's candidates (3 s + image + 1 codes) as a set."""
    from warpscrew.kernels.fibre_coupling import fibre_candidate_kernels

    cp = sim.fibres
    cl = cp.candidates
    periodic = sim.screw is not None and sim.screw.periodic
    cp.candidate_search = search
    cp._k_candidates = fibre_candidate_kernels(periodic, sim.scene.settings.precision, search)
    cl.rebuild.fill_(1)
    cp._build_candidates(sim)
    assert int(cl.rebuild.numpy()[0]) == 0  # the build clears its flag
    codes = cl.candidate.numpy().reshape(-1, cl.capacity)
    counts = cl.candidate_count.numpy()
    return [frozenset(codes[i, : counts[i]].tolist()) for i in range(sim.model.particle_count)]


def test_all_segments_search_lists_the_grid_candidates() -> None:
    """``settings.fibre_candidate_search``: testing every segment midpoint finds exactly the
    candidates of the hash-grid query (the same distance test; only the order in a list
    differs), periodic images included, at the same state."""
    from screw_pitch import screw_pitch

    sim = ws.Simulation(screw_pitch(count=300), threads=1)
    sim.step(800)  # the blade presses on the fill by now
    grid = _rebuilt_lists(sim, "grid")
    every = _rebuilt_lists(sim, "all_segments")
    assert sum(len(c) for c in grid) > 0
    assert any(code % 3 != 1 for c in grid for code in c)  # images across the seam (k != 0)
    assert every == grid


def test_all_segments_search_runs_the_same_screw() -> None:
    """A screw pitch run with either search: the same contacts; positions equal to float32
    rounding of the contact sums taken in another order, as test_particle_sort.py's runs."""
    from screw_pitch import screw_pitch

    runs = {}
    for search in ("grid", "all_segments"):
        sim = ws.Simulation(screw_pitch(count=150, fibre_candidate_search=search), threads=1)
        sim.step(1000)
        assert sim.fibres.candidate_search == search
        runs[search] = sim
    a, b = runs["grid"], runs["all_segments"]
    assert a.contact_count() == b.contact_count() > 0
    assert np.abs(a.positions() - b.positions()).max() < 1e-9  # [m]


@pytest.mark.parametrize("capacity", [32, 3])  # room for every candidate; an overflow
def test_split_all_segments_build_is_the_single_thread_build(capacity: int) -> None:
    """The split build (CANDIDATE_SPLIT_LANES threads per particle, each over a contiguous
    range of (image, fibre) with the fibres' bounding spheres, or of (image, segment) without,
    written from the sum of the lower lanes' counts on) and the one-thread walk that tests
    each fibre's bounding sphere first (the default) list the same candidates in the same
    order as the one-thread walk over every segment, keep the same first ``capacity`` on
    overflow and report the same largest count."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 2000, "settings.fibre_candidate_search": "all_segments"}
    )
    sim = ws.Simulation(scene, threads=1)
    sim.step(150)  # particles among the fibres, near the periodic seams too
    cp = sim.fibres
    cl = cp.candidates
    cl.resize(capacity)
    lists = []

    def every_segment(sim: ws.Simulation) -> None:
        cp.fibre_bounds_test = False
        cp._build_candidates(sim)
        cp.fibre_bounds_test = True

    def split_every_segment(sim: ws.Simulation) -> None:
        cp.fibre_bounds_test = False
        cp._build_candidates_split(sim)
        cp.fibre_bounds_test = True

    assert cp.fibre_bounds_test  # the default
    builds = (every_segment, cp._build_candidates, cp._build_candidates_split, split_every_segment)
    for build in builds:
        cl.rebuild.fill_(1)
        cl.overflow.zero_()
        cl.candidate.zero_()
        build(sim)
        lists.append(
            (cl.candidate.numpy().copy(), cl.candidate_count.numpy().copy(), cl.overflow.numpy()[0])
        )
    (single, single_count, single_over), *others = lists
    assert single_count.sum() > 500  # many particles have candidates
    for other, other_count, other_over in others:
        assert np.array_equal(other_count, single_count)
        assert np.array_equal(other, single)
        assert other_over == single_over
    assert (single_over > capacity) == (capacity == 3)  # the overflow case does overflow


def test_prefetching_contact_loop_is_the_plain_loop() -> None:
    """``FibreCoupling.contact_prefetch``: the contact kernel's software-pipelined candidate
    loop (the next candidates' codes and nodes loaded ahead) gives the plain loop's results
    bit for bit (the same values reach the same arithmetic in the same order), over a run
    with particles pressing on the fibres."""
    scene = ws.load_scene("flexible_screw").with_overrides({"fills.0.count": 1000})
    runs = []
    for prefetch in (False, True):
        sim = ws.Simulation(scene, threads=1)
        sim.fibres.contact_prefetch = prefetch
        sim.step(200)
        assert sim.fibres.contact_prefetch == prefetch
        runs.append((sim.positions(), sim.fibre_nodes(), sim.contact_count()))
    (x0, n0, c0), (x1, n1, c1) = runs
    assert c0 == c1
    assert int((sim.fibres.slot_segment[sim.fibres.current].numpy() >= 0).sum()) > 0
    assert np.array_equal(x0, x1)  # exact: bitwise
    assert np.array_equal(n0, n1)


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb"])
def test_two_pass_contact_is_the_one_pass_kernel(tangential: str) -> None:
    """``FibreCoupling.two_pass_contact`` (the CUDA default: a thread per candidate slot,
    then a thread per particle gathering its touching candidates in slot order) gives the
    one-pass kernel's run bit for bit on the CPU (one thread: the per-candidate threads add
    the node loads in the one-pass kernel's order), particle and fibre state, contact slots
    and the drive torque included."""
    scene = ws.load_scene("flexible_screw").with_overrides(
        {"fills.0.count": 1000, "settings.tangential_model": tangential}
    )
    runs = []
    for two_pass in (False, True):
        sim = ws.Simulation(scene, threads=1)
        sim.fibres.two_pass_contact = two_pass
        assert sim.fibres.two_pass_contact == two_pass
        sim.step(200)
        cp = sim.fibres
        runs.append(
            (
                sim.positions(),
                sim.velocities(),
                sim.fibre_nodes(),
                cp.slot_segment[cp.current].numpy(),
                cp.spring[cp.current].numpy(),
                cp.mean_root_torque(),
            )
        )
    assert int((runs[0][3] >= 0).sum()) > 0  # particles press on the fibres by now
    for one, two in zip(runs[0], runs[1], strict=True):
        assert np.array_equal(np.asarray(one), np.asarray(two))  # exact: bitwise
