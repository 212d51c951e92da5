"""warpscrew.tradeoff: the study runs on a tiny screw scene and reports what it measured."""

from __future__ import annotations

import csv
import math
import os

import numpy as np
import pytest

import warpscrew as ws
from warpscrew.tradeoff import (
    QUANTITIES,
    REFERENCE,
    Variant,
    compare,
    engine_honours,
    run_tradeoff,
    tiny_screw_scene,
    wasserstein1,
)


def test_wasserstein1_closed_forms() -> None:
    edges = np.linspace(0.0, 1.0, 11)  # bin width 0.1 m/s
    a = np.zeros(10)
    b = np.zeros(10)
    a[0], b[3] = 5, 7  # all mass moved by 3 bins: W1 = 3 * 0.1
    assert wasserstein1(a, b, edges) == pytest.approx(0.3)
    # half the mass moved by 2 bins: W1 = 0.5 * 2 * 0.1
    c = np.zeros(10)
    c[0], c[2] = 1, 1
    assert wasserstein1(a, c, edges) == pytest.approx(0.1)
    assert wasserstein1(a, a, edges) == 0.0


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    scene = tiny_screw_scene(particles=30)
    variants = [
        Variant("rolling_none", "settings.rolling_model", {"settings.rolling_model": "none"}),
        Variant("coulomb", "settings.tangential_model", {"settings.tangential_model": "coulomb"}),
        Variant("float32", "settings.precision", {"settings.precision": "float32"}),
        Variant(
            "fibre_quasi_static",
            "settings.fibre_treatment",
            {"settings.fibre_treatment": "quasi_static"},
        ),
        Variant("softening_10", "settings.youngs_softening", {"settings.youngs_softening": 10.0}),
    ]
    res = run_tradeoff(scene, variants, duration=0.004, repeat=2)
    out = tmp_path_factory.mktemp("tradeoff")
    paths = res.write(str(out))
    return res, variants, paths


def test_table_has_reference_and_every_variant(study) -> None:
    res, variants, _ = study
    names = [r["variant"] for r in res.rows]
    assert names[0] == "reference" and "reference_seed+1" in names
    for v in variants:
        assert v.name in names
    text = res.format_table()
    for n in names:
        assert n in text


def test_speed_ups_positive_and_errors_finite_or_flagged(study) -> None:
    res, _, _ = study
    ran = [r for r in res.rows if r["status"] == "ok"]
    assert len(ran) >= 4  # reference x2, rolling_none, coulomb, softening at least
    for r in ran:
        assert math.isfinite(r["speed_up"]) and r["speed_up"] > 0
        for q in QUANTITIES:
            assert math.isfinite(r[q + "_error"]) or r[q + "_text"] == "n/a"
    for r in res.rows:
        if r["status"] != "ok":
            assert all(r[q + "_text"] == r["status"] for q in QUANTITIES)
            assert r["message"]
    # the reference against itself: every error is exactly 0
    ref = res.records[0]
    assert all(e == 0.0 for e in compare(ref, ref).values())
    assert res.rows[0]["speed_up"] == 1.0


def test_obvious_knobs_change_results(study) -> None:
    res, _, _ = study
    by = {r["variant"]: r for r in res.rows}
    # rolling resistance on/off changes the particles' motion: some error is non-zero
    assert max(by["rolling_none"][q + "_error"] for q in QUANTITIES) > 0
    # softening E by 10 lengthens dt exactly, by how much depends on the limit that sets it:
    # T_R ~ sqrt(rho / G) gives sqrt(10); the contact limits (restitution step, damping and
    # tangential limits) go as 1/omega with omega^2 = S_n / m*, S_n = 2 E* sqrt(R delta_max),
    # delta_max ~ E*^(-2/5), so omega ~ E*^(2/5) and dt ~ 10^(2/5)
    scene = tiny_screw_scene(particles=30).with_overrides(REFERENCE)
    limit = ws.Simulation(scene).time_step_report.limit
    soft_limit = ws.Simulation(
        scene.with_overrides({"settings.youngs_softening": 10.0})
    ).time_step_report.limit
    assert ("rayleigh" in limit) == ("rayleigh" in soft_limit)  # the same limit binds
    factor = math.sqrt(10.0) if "rayleigh" in limit else 10.0**0.4
    assert by["softening_10"]["dt"] == pytest.approx(by["reference"]["dt"] * factor, rel=1e-9)


def test_unimplemented_knobs_are_reported_not_faked(study) -> None:
    res, _, _ = study
    by = {r["variant"]: r for r in res.rows}
    # quasi_static fibres are implemented (warpscrew/fibre.py): they run and differ from the
    # sub-stepped reference; float64 positions are implemented (kernels/precision.py), so the
    # reference runs in float64 and the float32 variant runs against it (an engine that did
    # not honour a knob would report it "not implemented", never fake it)
    assert by["fibre_quasi_static"]["status"] == "ok"
    assert by["fibre_quasi_static"]["mean_torque_error"] > 0.0
    assert engine_honours("settings.precision", "float64")
    assert by["float32"]["status"] == "ok"


def test_outputs_written(study) -> None:
    res, _, paths = study
    csv_path = next(p for p in paths if p.endswith(".csv"))
    with open(csv_path) as fh:
        rows = list(csv.DictReader(fh))
    assert [r["variant"] for r in rows] == [r["variant"] for r in res.rows]
    for p in paths:
        assert os.path.getsize(p) > 0
    pytest.importorskip("matplotlib")
    assert any(p.endswith(".png") for p in paths)


def test_packaged_variant_is_the_packaged_scene() -> None:
    # the "scene_defaults" variant stands for the packaged screw's own settings: every key of
    # PACKAGED must hold the value the packaged scene has (else the study would quote the
    # accuracy of settings nobody runs)
    from warpscrew.tradeoff import PACKAGED

    scene = ws.load_scene("flexible_screw").to_dict()
    for key, value in PACKAGED.items():
        section, name = key.split(".")
        assert scene[section][name] == value, key


@pytest.mark.parametrize("where", ["a_file", "a_file/sub", "missing/sub"])
def test_cli_tradeoff_out_checked_before_any_work(tmp_path, capsys, where):
    """``tradeoff --out`` in a file's place or under a missing folder: one line, exit 2, and no
    scene read nor run (the check comes first)."""
    from warpscrew.cli import main

    (tmp_path / "a_file").write_text("x")
    rc = main(["tradeoff", "no_such_scene", "--out", str(tmp_path / where)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and err[0].startswith("warpscrew: error: --out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
