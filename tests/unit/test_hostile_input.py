"""Hostile and mistaken input: every outcome is a valid scene or one SceneError that names the
entity, the field, the value and what was expected -- never another exception or a hang.

Covers: unreadable / non-USD files, missing attributes, wrong types, NaN and infinite values,
zero and negative sizes, unknown materials, Poisson ratio outside (-1, 0.5), restitution
outside [0.005, 1], fibres above the paper's allowable stress (warning; error in strict mode),
fibres that cannot reach the wall (warning), initial overlaps, particle counts that cannot fit
the memory, composition arcs leaving the scene folder, and a hypothesis fuzz of the loader.
"""

from __future__ import annotations

import logging
import math
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import warpscrew as ws
from warpscrew import preflight
from warpscrew.usd_io import load_scene


def builder(poisson=0.3, restitution=0.5, **fill) -> ws.SceneBuilder:
    b = ws.SceneBuilder(name="hostile")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=poisson, density=1000.0)
    b.set_interaction("m", "m", restitution=restitution, friction=0.5, rolling_friction=0.01)
    b.add_box(lo=(0, 0, 0), hi=(0.01, 0.01, 0.03), material="m")
    return b


def two_spheres(gap_fraction: float) -> ws.Scene:
    """Two r = 1.5 mm spheres whose overlap is ``-gap_fraction`` r (negative: a gap)."""
    r = 0.0015
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.005), radius=r, material="m")
    b.add_sphere(position=(0.005, 0.005, 0.005 + 2 * r + gap_fraction * r), radius=r, material="m")
    return b.build()


def screw_builder(**screw) -> ws.SceneBuilder:
    b = ws.SceneBuilder(name="hostile_screw")
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    for a, c, e, mu in (
        ("starch", "starch", 0.1, 0.7),
        ("starch", "nylon66", 0.3, 0.5),
        ("starch", "pvc", 0.3, 0.5),
        ("nylon66", "pvc", 0.3, 0.4),
        ("nylon66", "nylon66", 0.3, 0.4),
    ):
        b.set_interaction(a, c, restitution=e, friction=mu)
    b.add_screw(**screw)
    return b


def _msg(excinfo) -> str:
    return str(excinfo.value)


# ---- values ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "nu, expected",
    [(0.5, "(-1, 0.5)"), (-1.0, "(-1, 0.5)"), (0.7, "(-1, 0.5)"), (float("nan"), "finite")],
)
def test_poisson_outside_open_interval(nu, expected):
    with pytest.raises(ws.SceneError) as ei:
        builder(poisson=nu).build()
    m = _msg(ei)
    assert "material 'm'" in m and "poisson_ratio" in m and expected in m


@pytest.mark.parametrize(
    "e, expected",
    [
        (0.0, "[0.005, 1]"),
        (-0.1, "[0.005, 1]"),
        (1e-300, "[0.005, 1]"),  # its restitution step would take minutes to find
        (1.2, "[0.005, 1]"),
        (float("inf"), "finite"),
    ],
)
def test_restitution_outside_half_open_interval(e, expected):
    with pytest.raises(ws.SceneError) as ei:
        builder(restitution=e).build()
    m = _msg(ei)
    assert "interaction 'm'/'m'" in m and "restitution" in m and expected in m


@pytest.mark.parametrize(
    "key, value, choices",
    [
        ("neighbour_layout", "column_major", "particle_major"),
        ("pair_list", "both", "half"),
        ("fibre_kernel", "per_lane", "per_warp"),
        ("fibre_candidate_search", "octree", "all_segments"),
    ],
)
def test_unknown_setting_choice_names_key_value_and_choices(key, value, choices):
    b = builder()
    b.set_settings(**{key: value})
    with pytest.raises(ws.SceneError) as ei:
        b.build()
    m = _msg(ei)
    assert "settings" in m and key in m and repr(value) in m and choices in m


def test_restitution_one_is_legal():
    assert builder(restitution=1.0).build().interactions[0].restitution == 1.0


@pytest.mark.parametrize("radius", [0.0, -0.001, float("nan")])
def test_zero_negative_nan_radius(radius):
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.005), radius=radius, material="m")
    with pytest.raises(ws.SceneError) as ei:
        b.build()
    assert "sphere 0" in _msg(ei) and "radius" in _msg(ei) and "> 0" in _msg(ei)


def test_infinite_velocity():
    b = builder()
    b.add_sphere(
        position=(0.005, 0.005, 0.005),
        radius=0.001,
        material="m",
        velocity=(0.0, float("inf"), 0.0),
    )
    with pytest.raises(ws.SceneError) as ei:
        b.build()
    assert "sphere 0" in _msg(ei) and "velocity" in _msg(ei) and "finite" in _msg(ei)


def test_unknown_material():
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.005), radius=0.001, material="unobtainium")
    with pytest.raises(ws.SceneError) as ei:
        b.build()
    assert "unobtainium" in _msg(ei) and "a defined material" in _msg(ei)


@pytest.mark.parametrize(
    "field, value", [("tube_diameter", -0.07), ("fibre_diameter", 0.0), ("length", float("nan"))]
)
def test_screw_sizes(field, value):
    with pytest.raises(ws.SceneError) as ei:
        screw_builder(**{field: value}).build()
    assert "screw" in _msg(ei) and field in _msg(ei)


# ---- overlaps ------------------------------------------------------------------------------
def test_overlap_beyond_tolerance_refused():
    with pytest.raises(ws.SceneError) as ei:
        ws.Simulation(two_spheres(-0.10))  # 10 % of r overlap > 5 %
    m = _msg(ei)
    assert "spheres 0 and 1" in m and "5%" in m and "10.0%" in m


def test_overlap_within_tolerance_accepted():
    sim = ws.Simulation(two_spheres(-0.04))  # 4 % < 5 %
    assert sim.model.particle_count == 2


def test_overlap_check_matches_brute_force():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 0.05, size=(1500, 3))
    r = rng.uniform(0.001, 0.003, size=1500)
    i, j, _ = preflight.overlapping_pairs(x, r)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    ov = r[:, None] + r[None] - d
    tol = preflight.OVERLAP_TOLERANCE * np.minimum(r[:, None], r[None])
    bi, bj = np.nonzero(np.triu(ov > tol, 1))
    assert len(bi) > 0  # the test has something to find
    assert set(zip(i.tolist(), j.tolist())) == set(zip(bi.tolist(), bj.tolist()))


def test_overlap_check_dense_and_hashed_cells_agree() -> None:
    """The preflight overlap search finds the same pairs on its dense cell grid as on hashed
    cells (a far sphere makes the grid too big for the dense path); brute force on a small
    set decides both."""
    from warpscrew.preflight import OVERLAP_TOLERANCE, overlapping_pairs

    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 0.01, (400, 3))
    r = rng.uniform(4e-4, 6e-4, 400)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    ov = r[:, None] + r[None] - d
    bad = np.triu(ov > OVERLAP_TOLERANCE * np.minimum(r[:, None], r[None]), 1)
    expected = set(zip(*np.nonzero(bad), strict=True))
    far = np.vstack([x, [[1e3, 0.0, 0.0]]])
    for xs, rs in ((x, r), (far, np.append(r, 5e-4))):
        i, j, _ = overlapping_pairs(xs, rs)
        assert set(zip(i.tolist(), j.tolist(), strict=True)) == expected
    assert len(expected) > 10  # the set is dense enough to test something


def test_sphere_inside_a_wall_refused():
    """A sphere whose centre is 1 mm above the floor of the box (r = 1.5 mm): it starts
    0.5 mm = 33 % of its radius into the plane z = 0 (> 5 %)."""
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.001), radius=0.0015, material="m")
    with pytest.raises(ws.SceneError) as ei:
        ws.Simulation(b.build())
    m = _msg(ei)
    assert "sphere 0" in m and "plane" in m and "33.3%" in m


def test_sphere_resting_on_a_wall_accepted():
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.0015 * 0.97), radius=0.0015, material="m")
    assert ws.Simulation(b.build()).model.particle_count == 1  # 3 % < 5 %


def test_overlap_across_a_periodic_seam_refused():
    """Two spheres of a periodic screw section on either side of the seam s = 0 = L: each
    alone is clear, but through the period their centres are 2.4 mm apart: they overlap by
    3 - 2.4 = 0.6 mm = 40 % of r = 1.5 mm."""
    b = screw_builder(length=0.16, blade="rigid")
    geo_len = ws.Simulation(b.build()).screw.length  # the section: whole pitches
    y = 0.02  # in the annulus between shaft (10 mm) and tube (35 mm)
    b.add_sphere(position=(0.0, y, 0.0012), radius=0.0015, material="starch")
    b.add_sphere(position=(0.0, y, geo_len - 0.0012), radius=0.0015, material="starch")
    with pytest.raises(ws.SceneError) as ei:
        ws.Simulation(b.build())
    m = _msg(ei)
    assert "spheres 0 and 1" in m and "40.0%" in m and "(1 such pair(s)" in m


# ---- memory ----------------------------------------------------------------------------------
def test_memory_refused_before_allocation(monkeypatch):
    """A 10^10-particle fill is refused from its count alone: Model is never built."""
    from warpscrew import simulation

    def no_model(*a, **k):
        raise AssertionError("Model was built before the memory check")

    monkeypatch.setattr(simulation, "Model", no_model)
    b = builder()
    b.add_fill(
        count=10**10, radius=0.0001, material="m", box_lo=(0, 0, 0), box_hi=(0.01, 0.01, 0.03)
    )
    with pytest.raises(ws.SceneError) as ei:
        ws.Simulation(b.build())
    m = _msg(ei)
    assert "particle count" in m and str(10**10) in m and "GiB" in m


def test_memory_refused_with_mocked_free_memory(monkeypatch):
    import os

    real = os.sysconf

    def tiny(name):  # no free page: 2 particles (~1 KiB of state) cannot fit
        return 0 if name == "SC_AVPHYS_PAGES" else (4096 if name == "SC_PAGE_SIZE" else real(name))

    monkeypatch.setattr(os, "sysconf", tiny)
    with pytest.raises(ws.SceneError) as ei:
        ws.Simulation(two_spheres(0.5))
    assert "fits the free memory of cpu" in _msg(ei)


# ---- fibres -----------------------------------------------------------------------------------
def test_fibre_stress_warning_by_default(caplog):
    scene = screw_builder().build()  # the paper's default design: l = 26 mm > clearance 25 mm
    sigma = preflight.fibre_root_stress(scene)
    from warpscrew.analytic.fibre import bending_stress, euler_preload

    # Eq. 1 then Eq. 2 (consistent): sigma = mu dN1 l / (pi d^3/32), dN1 = pi^3 E d^4/(256 l^2)
    assert sigma == bending_stress(0.4, euler_preload(3.2e9, 1e-3, 0.026), 0.026, 1e-3)
    assert sigma > preflight.ALLOWABLE_STRESS
    with caplog.at_level(logging.WARNING, logger="warpscrew.preflight"):
        preflight.check_fibres(scene, strict=False)
    assert "fibre_length" in caplog.text and "12 MPa" in caplog.text


def test_fibre_stress_error_in_strict_mode(monkeypatch):
    scene = screw_builder().build()
    with pytest.raises(ws.SceneError) as ei:
        preflight.check_fibres(scene, strict=True)
    assert "screw" in _msg(ei) and "fibre_length" in _msg(ei) and "MPa" in _msg(ei)
    monkeypatch.setenv("WARPSCREW_STRICT", "1")
    with pytest.raises(ws.SceneError):
        preflight.check_fibres(scene)


def test_fibre_within_stress_passes_strict(caplog):
    # Eqs. 1-2 combine to sigma = mu pi^2 E d / (8 l): with l = 25.5 mm, d = 0.15 mm,
    # mu = 0.4, E = 3.2 GPa, sigma = 9.29 MPa < 12 MPa
    scene = screw_builder(fibre_length=0.0255, fibre_diameter=0.00015).build()
    sigma = preflight.fibre_root_stress(scene)
    assert sigma == pytest.approx(0.4 * np.pi**2 * 3.2e9 * 0.00015 / (8 * 0.0255), rel=1e-12)
    assert sigma <= preflight.ALLOWABLE_STRESS
    with caplog.at_level(logging.WARNING, logger="warpscrew.preflight"):
        preflight.check_fibres(scene, strict=True)
    assert caplog.text == ""


def test_fibre_not_reaching_wall_warns(caplog):
    scene = screw_builder(fibre_length=0.020).build()  # clearance (70 - 20)/2 = 25 mm
    with caplog.at_level(logging.WARNING, logger="warpscrew.preflight"):
        preflight.check_fibres(scene, strict=True)  # legal even in strict mode
    assert "never touch the tube wall" in caplog.text and "no-load" in caplog.text


# ---- files -----------------------------------------------------------------------------------
def saved(tmp_path: Path) -> Path:
    b = builder()
    b.add_sphere(position=(0.005, 0.005, 0.005), radius=0.0015, material="m")
    b.add_sphere(position=(0.005, 0.005, 0.009), radius=0.0015, material="m", velocity=(0, 0, -1))
    p = tmp_path / "ok.usda"
    b.build().save(str(p))
    return p


@pytest.mark.parametrize(
    "old, new, words",
    [
        (
            "custom double warpscrew:poissonRatio = 0.3",
            "custom double warpscrew:poissonRatio = 0.5",
            ["poisson_ratio", "(-1, 0.5)"],
        ),
        (
            "custom double warpscrew:restitution = 0.5",
            "custom double warpscrew:restitution = 0",
            ["restitution", "[0.005, 1]"],
        ),
        (
            "float physics:density = 1000\n            custom double warpscrew:density = 1000\n",
            "",
            ["</World/Materials/m>", "density"],
        ),
        (
            "custom double[] warpscrew:radii = [0.0015, 0.0015]",  # and remove the display twin
            "custom double[] warpscrew:radii = [0.0015, -0.0015]",
            ["sphere 1", "radius", "> 0"],
        ),
        (
            "custom double warpscrew:youngsModulus = 10000000",
            'custom string warpscrew:youngsModulus = "ten"',
            ["warpscrew:youngsModulus"],
        ),
        (
            "custom double warpscrew:duration = 0.1",
            "custom double warpscrew:duration = nan",
            ["duration", "nan"],
        ),
    ],
)
def test_bad_file_values_name_file_and_attribute(tmp_path, old, new, words):
    p = saved(tmp_path)
    text = p.read_text()
    assert old in text
    bad = tmp_path / "bad.usda"
    text = text.replace(old, new, 1)
    if "radii" in old:
        text = re.sub(r"\n *float\[\] widths = \[[^\]]*\]", "", text)
    bad.write_text(text)
    with pytest.raises(ws.SceneError) as ei:
        load_scene(bad)
    m = _msg(ei)
    assert str(bad) in m
    for w in words:
        assert w in m, (w, m)


def test_unreadable_file(tmp_path):
    p = saved(tmp_path)
    p.chmod(0)
    try:
        if p.open("rb").readable():  # running as root: permissions do not apply
            pytest.skip("root reads any file")
    except PermissionError:
        with pytest.raises(ws.SceneError) as ei:
            load_scene(p)
        assert str(p) in _msg(ei)
    finally:
        p.chmod(0o644)


def test_directory_and_binary_garbage(tmp_path):
    d = tmp_path / "dir.usda"
    d.mkdir()
    with pytest.raises(ws.SceneError):
        load_scene(d)
    g = tmp_path / "g.usd"
    g.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ws.SceneError) as ei:
        load_scene(g)
    assert str(g) in _msg(ei)


def test_sublayer_outside_folder_refused(tmp_path):
    outside = tmp_path / "outside.usda"
    outside.write_text("#usda 1.0\n")
    inner = tmp_path / "inner"
    inner.mkdir()
    p = saved(inner)
    text = p.read_text().replace("(\n", "(\n    subLayers = [@../outside.usda@]\n", 1)
    p.write_text(text)
    with pytest.raises(ws.SceneError) as ei:
        load_scene(p)
    assert "outside.usda" in _msg(ei)


# ---- fuzz --------------------------------------------------------------------------------------
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.])")
REPLACEMENTS = [
    "nan",
    "-nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "-0.001",
    "1e308",
    "1e-320",
    "99999999999999999999",
    '"x"',
    "(1, 2)",
    "[]",
    "true",
]
TYPES = ["double ", "float ", "int ", "string ", "token ", "bool ", "double3 ", "double[] "]


class _Timeout(Exception):
    pass


@pytest.fixture(scope="module")
def base_texts(tmp_path_factory) -> list[str]:
    tmp = tmp_path_factory.mktemp("base")
    texts = [saved(tmp).read_text()]
    sp = tmp / "screw.usda"
    b = screw_builder(length=0.02, fibre_segments=2)
    b.add_fill(count=20, radius=0.002, material="starch", region="screw")
    b.build().save(str(sp))
    texts.append(sp.read_text())
    return texts


mutation = st.one_of(
    st.tuples(st.just("number"), st.integers(0, 10**6), st.sampled_from(REPLACEMENTS)),
    st.tuples(st.just("delete_line"), st.integers(0, 10**6), st.just("")),
    st.tuples(st.just("retype"), st.integers(0, 10**6), st.sampled_from(TYPES)),
    st.tuples(st.just("truncate"), st.integers(0, 10**6), st.just("")),
    st.tuples(st.just("bytes"), st.integers(0, 10**6), st.sampled_from(["\0", "\xff", "{", ")"])),
)


def mutate(text: str, ops) -> str:
    for kind, k, arg in ops:
        if kind == "number":
            ms = list(NUMBER.finditer(text))
            if ms:
                m = ms[k % len(ms)]
                text = text[: m.start()] + arg + text[m.end() :]
        elif kind == "delete_line":
            lines = text.splitlines(keepends=True)
            if lines:
                del lines[k % len(lines)]
                text = "".join(lines)
        elif kind == "retype":
            ms = [m for t in TYPES for m in re.finditer(re.escape(t), text)]
            if ms:
                m = ms[k % len(ms)]
                text = text[: m.start()] + arg + text[m.end() :]
        elif kind == "truncate":
            text = text[: k % max(len(text), 1)]
        else:
            i = k % max(len(text), 1)
            text = text[:i] + arg + text[i:]
    return text


@settings(
    max_examples=int(os.environ.get("WARPSCREW_FUZZ_EXAMPLES", "100")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(which=st.integers(0, 1), ops=st.lists(mutation, min_size=1, max_size=3))
def test_fuzzed_files_give_scene_or_scene_error(tmp_path, base_texts, which, ops):
    text = mutate(base_texts[which], ops)
    p = tmp_path / "fuzz.usda"
    p.write_bytes(text.encode("utf-8", "surrogateescape"))

    def on_alarm(signum, frame):
        raise _Timeout(f"load_scene hung on mutations {ops}")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(20)  # per-example guard against a hang
    try:
        scene = load_scene(p)
    except ws.SceneError as err:
        msg = str(err)
        assert str(p) in msg, msg  # names the file
        assert "\n" not in msg.strip() or len(msg) < 2000
        return
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert isinstance(scene, ws.Scene)
    scene.validate()  # a scene that loads is valid


def test_mangled_array_attribute_is_a_scene_error(tmp_path, base_texts):
    """The fuzz example that found it (a byte before ``point3f[] points``): Sdf then returns an
    UnregisteredValue for the array, which must give a SceneError naming the file, the prim
    and the attribute, as the scalar readers already did, not a TypeError from numpy."""
    text = base_texts[0]
    at = text.index("point3f[] points")
    p = tmp_path / "mangled.usda"
    p.write_bytes((text[:at] + "\xff" + text[at:]).encode("utf-8", "surrogateescape"))
    with pytest.raises(ws.SceneError) as ei:
        load_scene(p)
    msg = str(ei.value)
    assert str(p) in msg and "</World/Spheres/block0>" in msg and "points" in msg, msg


# ---- limits instead of corruption ----------------------------------------------------------
def falling_bed() -> ws.Scene:
    b = builder()
    b.add_fill(
        count=12, radius=0.0015, material="m", box_lo=(0, 0, 0), box_hi=(0.01, 0.01, 0.03), seed=4
    )
    b.set_output(every_steps=10)
    return b.build()


def _inject_at(sim, step: int, particle: int, velocity) -> None:
    """Corrupt one particle's velocity when the run reaches ``step`` (stands in for a blow-up)."""
    real = sim.step

    def step_and_inject(n: int = 1) -> None:
        real(n)
        if sim.step_count == step:
            v = sim.state.particle_velocity.numpy()
            v[particle] = velocity
            sim.state.particle_velocity.assign(v)

    sim.step = step_and_inject


@pytest.mark.parametrize(
    "velocity, words",
    [
        ((float("nan"), 0.0, 0.0), ["non-finite state", "time_step.dt"]),
        ((0.0, 0.0, -1.0e3), ["moved", "tunnelling", "time_step.rayleigh_fraction"]),
    ],
    ids=["non_finite", "too_fast"],
)
def test_guard_names_particle_position_time_knob_and_keeps_results(tmp_path, velocity, words):
    sim = ws.Simulation(falling_bed(), check_interval=1)  # the guard read every step
    _inject_at(sim, 55, 7, velocity)
    rrd = tmp_path / "run.rrd"
    with pytest.raises(ws.StabilityError) as ei:
        sim.run(duration=200 * sim.dt, record=str(rrd))
    m = str(ei.value)
    for w in words:
        assert w in m, (w, m)
    assert "particle 7" in m and f"t = {sim.time:.6g} s" in m and "[" in m  # position list
    # the guard fires during the step after the injection, before it completes: the state is
    # that of step 55 and the frames at steps 0, 10, 20, ..., 50 are kept
    assert sim.step_count == 55
    assert len(sim.results["time"]) == 1 + 5
    assert rrd.stat().st_size > 0  # the recording up to the failure is on disk


def test_contact_list_grows_instead_of_dropping():
    """contacts_per_particle = 1 with a particle touching several: the list grows (no contact
    is dropped), so forces equal those of an ample capacity."""
    r = 0.0015
    scenes = []
    for cap in (1, 16):
        b = builder()
        b.add_sphere(position=(0.005, 0.005, 0.005), radius=r, material="m")
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, 0, 1)):
            b.add_sphere(
                position=tuple(0.005 + 2.02 * r * np.array(d)),
                radius=r,
                material="m",
                velocity=tuple(-0.2 * np.array(d)),
            )
        b.set_settings(contacts_per_particle=cap)
        scenes.append(b.build())
    small, big = ws.Simulation(scenes[0]), ws.Simulation(scenes[1])
    assert small.state.capacity >= 4  # grew from 1 to hold 4 neighbours
    small.step(40)
    big.step(40)
    assert np.array_equal(small.positions(), big.positions())


def test_contact_list_hard_limit():
    """A sphere of radius 10 r ringed by 300 spheres of radius r (not overlapping: spacing on
    the Fibonacci sphere ~ 2.25 r > 2 r) has 300 > MAX_CAPACITY = 256 neighbours."""
    from warpscrew.simulation import MAX_CAPACITY

    r, big = 0.0005, 0.005
    n = 300
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = np.pi * (1 + 5**0.5) * k
    u = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    c = np.array([0.05, 0.05, 0.05])
    b = ws.SceneBuilder(gravity=(0, 0, 0), name="crowded")
    b.add_material("m", youngs_modulus=1e7, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("m", "m", restitution=0.5, friction=0.5)
    b.add_sphere(position=tuple(c), radius=big, material="m")
    b.add_spheres(positions=c + (big + r * 1.01) * u, radii=r, material="m")
    with pytest.raises(ws.CapacityError) as ei:
        ws.Simulation(b.build())
    m = str(ei.value)
    assert f"hard limit {MAX_CAPACITY}" in m and "settings.neighbour_skin" in m


# ---- issue 30: output paths, budgets, bounded time, strict numbers ---------------------------
def _cli_refusal(capsys, argv) -> str:
    """``warpscrew`` in-process: exit 2 and exactly one ``warpscrew: error:`` line."""
    from warpscrew.cli import main

    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("warpscrew: error: "), err
    return lines[0]


@pytest.mark.parametrize(
    "name, stem",
    [
        ("/some/other/dir/x", "some_other_dir_x"),
        ("../../etc/passwd", "etc_passwd"),
        ("..", "scene"),
        ("C:\\Users\\x", "C_Users_x"),
        ("a\x01b\nc", "a_b_c"),
        ("-rf", "rf"),
        ("ok_name-1.2", "ok_name-1.2"),
        ("x" * 300, "x" * 64),
    ],
)
def test_safe_stem_cannot_leave_the_folder(name, stem):
    from warpscrew.paths import derived_path, safe_stem

    assert safe_stem(name) == stem
    p = derived_path(name, ".ckpt", "/out")
    assert p == f"/out/{stem}.ckpt" and os.path.dirname(p) == "/out"


def test_default_checkpoint_is_in_the_working_folder_whatever_the_name():
    """A scene named /some/other/dir/x: the default checkpoint is some_other_dir_x.ckpt in
    the working folder (or in --output-dir), never /some/other/dir/x.ckpt."""
    import argparse

    from warpscrew.cli import default_checkpoint

    args = argparse.Namespace(checkpoint=None, resume=None, output_dir=None)
    assert default_checkpoint(args, "/some/other/dir/x") == "some_other_dir_x.ckpt"
    args.output_dir = "runs"
    assert default_checkpoint(args, "../../x") == os.path.join("runs", "x.ckpt")


@pytest.mark.parametrize(
    "args, words",
    [
        (["--duration", "nan"], ["--duration", "'nan'", "finite"]),
        (["--duration", "inf"], ["--duration", "'inf'"]),
        (["--duration", "-1"], ["--duration", "'-1'", "> 0"]),
        (["--duration", "0"], ["--duration", "'0'"]),
        (["--checkpoint-every", "nan"], ["--checkpoint-every"]),
        (["--threads", "0"], ["--threads", "'0'"]),
        (["--max-memory", "lots"], ["--max-memory", "'lots'"]),
        (["--record", "."], ["--record", "is a folder"]),
        (["--record", "missing/sub/out.rrd"], ["--record", "'missing/sub' does not exist"]),
        (["--usd", "out.txt"], ["--usd", ".usdc"]),
        (["--output-dir", "nowhere"], ["--output-dir", "does not exist"]),
    ],
)
def test_cli_numbers_and_paths_refused_before_any_work(capsys, tmp_path, monkeypatch, args, words):
    from warpscrew import usd_io

    monkeypatch.chdir(tmp_path)

    def no_load(*a, **k):
        raise AssertionError("the scene was read before the command line was checked")

    monkeypatch.setattr(usd_io, "load_scene", no_load)
    line = _cli_refusal(capsys, ["run", "drop", "--quiet", *args])
    for w in words:
        assert w in line, (w, line)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_fill_lattice_refused_before_it_is_generated(monkeypatch):
    """A 2 km box of 1 mm spheres: (2000 / 2.1e-3)^3 = 8.6e17 lattice points, refused from
    that count (budget.check_lattice) before numpy is asked for them."""
    from warpscrew import budget, fill
    from warpscrew.preflight import plan_run

    def no_lattice(*a, **k):
        raise AssertionError("the lattice was generated")

    monkeypatch.setattr(fill, "lattice_points", no_lattice)
    monkeypatch.setattr(budget, "MAX_MEMORY", 2**30)
    b = builder()
    b.add_fill(count=10, radius=0.001, material="m", box_lo=(0, 0, 0), box_hi=(2000.0,) * 3)
    with pytest.raises(ws.SceneError) as ei:
        plan_run(b.build())
    m = _msg(ei)
    assert "fill 0: box_hi = (2000.0, 2000.0, 2000.0)" in m and "fill lattice" in m
    # the count the budget used is lattice_count's: floor(span / spacing) + 1 per axis
    span = 2000 - 2 * 1.05e-3
    n = (math.floor(span / 2.1e-3) + 1) ** 3
    assert budget.lattice_count([1.05e-3] * 3, [2000 - 1.05e-3] * 3, 2.1e-3) == pytest.approx(
        n, rel=1e-12
    )


def test_km_screw_refused_naming_screw_length(monkeypatch):
    """--set screw.length=1000 on the packaged screw: its fill region's lattice (and fibres)
    exceed a 4 GiB budget; the error names screw: length = 1000."""
    from warpscrew import budget
    from warpscrew.preflight import plan_run

    monkeypatch.setattr(budget, "MAX_MEMORY", 4 * 2**30)
    scene = load_scene("flexible_screw").with_overrides({"screw.length": "1000"})
    with pytest.raises(ws.SceneError) as ei:
        plan_run(scene)
    assert "screw: length = 1000.0" in _msg(ei) and "memory budget" in _msg(ei)


def test_time_step_floor_and_step_limits(monkeypatch):
    """dt = 1e-300 is refused (DT_MIN = 1e-12 s); a 1e300 s run is refused even with
    --allow-long (1e300 / dt > HARD_MAX_STEPS); 1e3 s of the drop (dt 2.586e-6 s: 3.9e8
    steps at 2e-5 + 1.2e-6 s a step = 2.3 h, below a day) runs, 1e5 s (3.9e10 steps) needs
    --allow-long."""
    from warpscrew import budget
    from warpscrew.preflight import plan_run

    drop = load_scene("drop")
    with pytest.raises(ws.SceneError) as ei:
        plan_run(drop.with_overrides({"time_step.dt": "1e-300"}))
    assert "time_step: dt = 1e-300" in _msg(ei) and "1e-12" in _msg(ei)
    with pytest.raises(ws.SceneError) as ei:
        plan_run(drop, duration=1e300, long_ok=True)
    assert "run: duration = 1e+300" in _msg(ei)
    plan = plan_run(drop, duration=1e3, long_ok=False)
    assert plan.steps == pytest.approx(1e3 / plan.dt)
    # the assumed rate: floor + per particle (one particle, no fibres)
    floor, per_particle, _ = budget.STEP_COST["cpu"]
    assert plan.wall == pytest.approx(plan.steps * (floor + per_particle))
    with pytest.raises(ws.SceneError) as ei:
        plan_run(drop, duration=1e5, long_ok=False)
    assert "--allow-long" in _msg(ei)
    assert plan_run(drop, duration=1e5, long_ok=True).steps > budget.MAX_STEPS / 100


def test_cadence_longer_than_the_run_warns():
    from warpscrew.preflight import plan_run

    scene = load_scene("drop").with_overrides({"output.every_time": "10"})
    plan = plan_run(scene)
    assert any("output.every_time = 10 s is longer than the run" in w for w in plan.warnings)
    plan = plan_run(load_scene("drop"), checkpoint_every=5.0)
    assert any("--checkpoint-every" in w for w in plan.warnings)


def test_coincident_spheres_bounded_memory():
    """20,000 coincident spheres: 2e8 overlapping pairs. The check stops after
    PAIR_WORK_AFTER_FOUND candidate tests once it has found one, names the worst pair
    (an overlap of 2 r = 200 % of r) and says 'at least'; its peak memory stays far below the
    N^2 / 2 x 8 B = 1.6 GB an array of all pairs would take."""
    import tracemalloc

    n, r = 20000, 0.001
    x = np.full((n, 3), 0.005)
    rad = np.full(n, r)
    tracemalloc.start()
    try:
        with pytest.raises(ws.SceneError) as ei:
            preflight.check_overlaps(x, rad)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    m = _msg(ei)
    assert "200.0% of 0.001 m" in m and "(at least" in m
    assert peak < 400 * 2**20, peak


def _crate(tmp_path: Path) -> bytes:
    p = tmp_path / "drop.usdc"
    load_scene("drop").save(str(p))
    return p.read_bytes()


def test_crate_claims_beyond_the_file_refused(tmp_path):
    """A crate whose TOKENS section claims 2^30 tokens in ~2 KiB (usd-core alone spends
    minutes on it) and one whose TOC offset lies past its end: refused from the header."""
    import struct
    import time

    data = bytearray(_crate(tmp_path))
    (toc,) = struct.unpack_from("<q", data, 16)
    (count,) = struct.unpack_from("<Q", data, toc)
    for k in range(count):
        name, start, _size = struct.unpack_from("<16sqq", data, toc + 8 + 32 * k)
        if name.rstrip(b"\0") == b"TOKENS":
            struct.pack_into("<Q", data, start, 2**30)
    bomb = tmp_path / "bomb.usdc"
    bomb.write_bytes(bytes(data))
    t = time.perf_counter()
    with pytest.raises(ws.SceneError) as ei:
        load_scene(bomb)
    assert time.perf_counter() - t < 5.0
    assert "crate section TOKENS: numTokens = 1073741824" in _msg(ei) and str(bomb) in _msg(ei)
    data = bytearray(_crate(tmp_path))
    struct.pack_into("<q", data, 16, len(data) + 100)
    far = tmp_path / "far.usdc"
    far.write_bytes(bytes(data))
    with pytest.raises(ws.SceneError) as ei:
        load_scene(far)
    assert "tocOffset" in _msg(ei)
    assert load_scene(tmp_path / "drop.usdc").name == "drop"  # the untouched crate loads


@pytest.mark.parametrize(
    "old, new, words",
    [
        (
            "bool warpscrew:settings:cudaGraphs = 1",
            "bool warpscrew:settings:cudaGraphs = nan",
            ["cudaGraphs = 'nan'", "true or false"],
        ),
        (
            "bool warpscrew:settings:fibreFibreContact = 0",
            "bool warpscrew:settings:fibreFibreContact = 1e300",
            ["fibreFibreContact = '1e300'"],
        ),
        ("bool warpscrew:timeStep:force = 0", "bool warpscrew:timeStep:force = 2", ["force = '2'"]),
        (
            "int warpscrew:output:speedBins = 30",
            "int warpscrew:output:speedBins = 2.5",
            ["speedBins = '2.5'", "whole number"],
        ),
    ],
)
def test_lenient_usd_scalars_refused(tmp_path, old, new, words):
    """usd-core reads bool = nan, 1e300 or 2 as true and int = 2.5 as 2: refused from the text."""
    import importlib.resources

    text = importlib.resources.files("warpscrew.scenes").joinpath("drop.usda").read_text()
    assert old in text
    p = tmp_path / "lenient.usda"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ws.SceneError) as ei:
        load_scene(p)
    for w in words:
        assert w in _msg(ei), (w, _msg(ei))


def test_refusal_does_not_import_warp(tmp_path):
    """A refused scene costs no Warp start-up: after `warpscrew run` refuses dt = 1e-300 on the
    packaged screw (loading, validation, budgets), `warp` is not in sys.modules."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom warpscrew.cli import main\n"
        "rc = main(['run', 'flexible_screw', '--quiet', '--set', 'time_step.dt=1e-300'])\n"
        "print(rc, 'warp' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert out.stdout.split() == ["2", "False"], (out.stdout, out.stderr)
    assert out.stderr.count("warpscrew: error:") == 1 and "time_step: dt = 1e-300" in out.stderr


def test_scene_named_as_a_path_checkpoints_in_the_working_folder(tmp_path):
    """A real run (stepping) of a scene named ../escape/x with --checkpoint-every: the
    checkpoint is escape_x.ckpt in the working folder; nothing appears beside it."""
    import subprocess
    import sys

    b = builder()
    b.add_fill(count=4, radius=0.0015, material="m", box_lo=(0, 0, 0), box_hi=(0.01, 0.01, 0.03))
    scene = b.build()
    scene = ws.Scene(
        **{**{f: getattr(scene, f) for f in scene.__dataclass_fields__}, "name": "../escape/x"}
    )
    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    path = tmp_path / "named.usda"
    scene.save(str(path))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "warpscrew.cli",
            "run",
            str(path),
            "--quiet",
            "--duration",
            "0.002",
            "--checkpoint-every",
            "0.001",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=work,
    )
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in work.iterdir()) == ["escape_x.ckpt"]
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["deep"]
    assert not (tmp_path / "escape").exists()
    assert "plan " in out.stdout and "steps of" in out.stdout  # stated before stepping


def test_screw_starts_past_the_pitch_refused():
    """P = pi D tan(20 deg) = 0.08004 m, fibre d = 1 mm: the flights of N starts lie P / N
    apart, so N <= ceil(P / d) - 1 = 80; 81 starts (0.988 mm apart) are refused."""
    p = math.pi * 0.070 * math.tan(math.radians(20.0))
    limit = math.ceil(p / 0.001) - 1
    assert limit == 80
    screw_builder(starts=limit).build()
    with pytest.raises(ws.SceneError) as ei:
        screw_builder(starts=limit + 1).build()
    assert "screw: starts = 81" in _msg(ei) and "at most 80 starts" in _msg(ei)


@pytest.mark.parametrize("tol", [1e-300, 0.001, 0.0])
def test_restitution_tolerance_floor(tol):
    """time_step.restitution_tolerance below 1 % is refused: the restitution step search of
    e = 0.005 took 27 s at 1e-3 and never ended at 1e-300 (found by the fuzz harness)."""
    b = builder()
    b.set_time_step(restitution_tolerance=tol)
    with pytest.raises(ws.SceneError) as ei:
        b.build()
    assert "time_step: restitution_tolerance" in _msg(ei) and "[0.01, 1]" in _msg(ei)
    b.set_time_step(restitution_tolerance=0.01)
    assert b.build().time_step.restitution_tolerance == 0.01
