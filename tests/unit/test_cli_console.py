"""Runs that speak plainly (issue 32): one message channel, Warp's start-up kept quiet, the
design rule and the start-up as summary notes, compiles announced, one key per quantity with
units and provenance, and the start-up work that is cached (damping ratios, fills)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import numpy as np
import pytest

import warpscrew as ws
from warpscrew import cli_console, contact
from warpscrew.cli import main


def _run_cli(args, tmp_path, **env):
    return subprocess.run(
        [sys.executable, "-m", "warpscrew.cli", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **env},
    )


def test_short_screw_run_is_quiet_and_its_json_has_units_and_provenance(tmp_path):
    overrides = ["fills.0.count=60", "screw.rpm=300"]
    sets = [a for o in overrides for a in ("--set", o)]
    proc = _run_cli(["run", "--duration", "0.0004", "--json", "--quiet", *sets], tmp_path)
    assert proc.returncode == 0, proc.stderr
    # no Warp CUDA chatter on a CPU run, the design rule not on the console
    assert "CUDA driver" not in proc.stderr
    assert "would yield" not in proc.stderr
    data = json.loads(proc.stdout)
    # the paper's default design breaks Eq. 5 (45.6 MPa > 12 MPa): one note in the summary
    assert sum("design rule" in n for n in data["notes"]) == 1
    # the run is within the first revolution (60/300 rpm = 0.2 s): a start-up note
    assert any(n.startswith("start-up:") and "0.2 s" in n for n in data["notes"])
    # one key per quantity: the old duplicates are gone, the contract's names stay
    for gone in ("mean_drive_torque", "mean_mass_flow", "mean_mean_axial_velocity"):
        assert gone not in data
    assert {"mean_torque", "mass_flow", "mean_axial_speed"} <= set(data)
    assert data["units"]["mean_torque"] == "N m" and data["units"]["mass_flow"] == "kg/s"
    assert data["units"]["averaged_from"] == "s"
    assert set(data["units"]) <= set(data)
    # provenance: the overrides as given, the scene's hash with them, the versions
    assert data["overrides"] == {"fills.0.count": "60", "screw.rpm": "300"}
    scene = ws.load_scene("flexible_screw").with_overrides(dict(o.split("=") for o in overrides))
    assert data["scene_hash"] == scene.content_hash()
    assert data["versions"]["warpscrew"] == ws.__version__
    import importlib.metadata

    assert data["versions"]["warp"] == importlib.metadata.version("warp-lang")


def test_verbose_shows_the_design_rule_on_the_console(tmp_path):
    proc = _run_cli(
        ["-v", "run", "--duration", "0.0002", "--quiet", "--set", "fills.0.count=30"], tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert "would yield" in proc.stderr  # the long form, with -v only


def test_log_levels():
    parser_args = type("A", (), {"log_level": None, "verbose": 0, "log_quiet": False})
    assert cli_console.level_from_args(parser_args) == logging.INFO
    parser_args.verbose = 1
    assert cli_console.level_from_args(parser_args) == logging.DEBUG
    parser_args.verbose, parser_args.log_quiet = 0, True
    assert cli_console.level_from_args(parser_args) == logging.WARNING
    parser_args.log_level = "error"
    assert cli_console.level_from_args(parser_args) == logging.ERROR
    with pytest.raises(SystemExit):
        main(["--log-level", "loud", "scenes"])


def test_python_warnings_go_through_the_log(capsys):
    cli_console.configure_logging(logging.INFO)
    import warnings

    with cli_console.warnings_to_log():
        warnings.warn("a thing happened", stacklevel=1)
    err = capsys.readouterr().err
    assert err.strip() == "warpscrew: warning: a thing happened"


def test_compiles_are_announced(tmp_path, capsys):
    import warp as wp

    cli_console.configure_logging(logging.INFO)
    cli_console.init_warp("cpu")
    cli_console.announce_compiles()

    @wp.kernel
    def announce_probe(x: wp.array(dtype=float)):
        x[wp.tid()] = 2.0

    saved = wp.config.kernel_cache_dir
    wp.config.kernel_cache_dir = str(tmp_path)  # an empty cache: the module is compiled
    try:
        x = wp.zeros(4, dtype=float, device="cpu")
        wp.launch(announce_probe, dim=4, inputs=[x], device="cpu")
    finally:
        wp.config.kernel_cache_dir = saved
    assert x.numpy().tolist() == [2.0] * 4
    err = capsys.readouterr().err
    assert "compiling kernels for cpu (first run, cached afterwards)" in err
    assert "compiled module 1:" in err or "compiled module" in err


def test_damping_ratio_disk_cache_returns_the_same_float(tmp_path, monkeypatch):
    monkeypatch.setenv("WARPSCREW_CACHE_DIR", str(tmp_path))
    contact._damping_cache.cache_clear()
    contact.calibrated_damping_ratio.cache_clear()
    e = 0.4321
    computed = contact.calibrated_damping_ratio(e)
    assert computed == contact._bisect_damping_ratio(e)  # the bisection's own float
    files = list(tmp_path.glob("damping_ratio_*.json"))
    assert len(files) == 1
    contact._damping_cache.cache_clear()
    contact.calibrated_damping_ratio.cache_clear()
    assert contact.calibrated_damping_ratio(e) == computed  # read back bitwise
    # the calibrated zeta reproduces e (its definition), to the bisection's tolerance
    assert contact.hertz_damped_restitution(computed) == pytest.approx(e, abs=1e-6)
    contact._damping_cache.cache_clear()
    contact.calibrated_damping_ratio.cache_clear()


def test_fibre_clearance_prune_matches_the_brute_force():
    from warpscrew.fill import LATTICE_SPACING, lattice_points, max_radius
    from warpscrew.screw import ScrewGeometry

    scene = ws.load_scene("flexible_screw").with_overrides({"screw.inclination_deg": "30"})
    geometry = ScrewGeometry(scene)
    fill = scene.fills[0]
    rmax = max_radius(fill)
    lo, hi = geometry.fill_region(rmax)
    pts = lattice_points(lo, hi, LATTICE_SPACING * rmax, np.array([0.0, 0.0, 1.0]))[::7]
    mask = np.ones(len(pts), dtype=bool)
    clearance = rmax + 0.5 * scene.screw.fibre_diameter + 0.05 * rmax
    pruned = geometry._clear_of_fibres(pts, mask, clearance)
    # brute force: every point against every fibre segment (closest point on a segment)
    a = geometry.fibre_nodes0[:, :-1].reshape(-1, 3)
    b = geometry.fibre_nodes0[:, 1:].reshape(-1, 3)
    ab = b - a
    t = np.clip(np.einsum("pij,ij->pi", pts[:, None] - a[None], ab) / (ab * ab).sum(1), 0, 1)
    dist = np.linalg.norm(pts[:, None] - (a[None] + t[..., None] * ab[None]), axis=2).min(1)
    assert (pruned == (dist > clearance)).all()
    assert 0 < (~pruned).sum() < len(pts)  # both outcomes occur


def test_python_api_cpu_start_is_quiet(tmp_path):
    code = (
        "import warpscrew as ws; sim = ws.Simulation(ws.load_scene('drop')); "
        "sim.run(duration=0.001); print('ran')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "ran", proc.stderr
    assert "CUDA driver" not in proc.stderr  # Warp's native line, on a CPU run
