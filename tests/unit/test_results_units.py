"""Results with units (issue 32): the probe series' units, Results.to_arrow/to_pandas, the
sweep's Parquet tables with a unit per column."""

from __future__ import annotations

import json

import numpy as np
import pytest

from warpscrew.probes import SERIES_UNITS, SUMMARY_UNITS, Results
from warpscrew.sweep import _write_parquet, column_unit


def _results() -> Results:
    r = Results(meta={"scene": "s", "dt": 1e-5})
    for k in range(3):
        r.append(
            {"time": 0.01 * k, "drive_torque": 0.5 + k, "mass_flow": 0.1 * k, "fill_level": 0.2}
        )
    return r


def test_every_summary_mean_has_its_series_unit():
    # a steady-part mean has the unit of its series (probes.SUMMARY_NAMES maps the names)
    from warpscrew.probes import SUMMARY_NAMES, SUMMARY_SERIES

    for key in SUMMARY_SERIES:
        name = SUMMARY_NAMES.get(key, f"mean_{key}")
        assert SUMMARY_UNITS[name] == SERIES_UNITS[key], key


def test_results_units_and_arrow():
    r = _results()
    assert r.units == {"time": "s", "drive_torque": "N m", "mass_flow": "kg/s", "fill_level": ""}
    table = r.to_arrow()
    assert table.column_names == ["time", "drive_torque", "mass_flow", "fill_level"]
    assert table.schema.field("drive_torque").metadata == {b"unit": b"N m"}
    assert table.schema.field("fill_level").metadata is None  # a ratio: no unit
    meta = table.schema.metadata
    assert json.loads(meta[b"warpscrew.units"])["mass_flow"] == "kg/s"
    assert json.loads(meta[b"warpscrew.meta"])["scene"] == "s"
    assert table.column("drive_torque").to_pylist() == [0.5, 1.5, 2.5]


def test_results_to_pandas():
    pytest.importorskip("pandas", reason="pandas not installed (warpscrew[pandas])")
    df = _results().to_pandas()
    assert list(df["drive_torque"]) == [0.5, 1.5, 2.5]
    assert df.attrs["units"]["drive_torque"] == "N m"


def test_sweep_column_units():
    assert column_unit("mean_torque") == "N m"
    assert column_unit("mean_torque_mean") == "N m" and column_unit("mass_flow_std") == "kg/s"
    assert column_unit("screw.rpm") == "rpm"
    assert column_unit("screw.tube_diameter") == "m"
    assert column_unit("materials.starch.poisson_ratio") == ""  # dimensionless
    assert column_unit("wall_time") == "s" and column_unit("status") == ""


def test_sweep_parquet_carries_units(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    rows = [
        {"status": "ok", "screw.rpm": 400.0, "mean_torque": 0.25, "wall_time": 1.5},
        {"status": "invalid", "screw.rpm": 600.0, "mean_torque": None, "wall_time": None},
    ]
    cols = ["status", "screw.rpm", "mean_torque", "wall_time"]
    path = tmp_path / "results.parquet"
    assert _write_parquet(str(path), rows, cols)
    table = pq.read_table(path)
    assert table.schema.field("mean_torque").metadata == {b"unit": b"N m"}
    assert table.schema.field("screw.rpm").metadata == {b"unit": b"rpm"}
    assert table.schema.field("status").metadata is None
    units = json.loads(table.schema.metadata[b"warpscrew.units"])
    assert units == {"status": "", "screw.rpm": "rpm", "mean_torque": "N m", "wall_time": "s"}
    got = table.column("mean_torque").to_pylist()
    assert got[0] == 0.25 and np.isnan(got[1])  # missing values are NaN, as before


def test_tradeoff_parquet_carries_units(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from warpscrew.tradeoff import TradeoffResult

    row = {
        "variant": "reference",
        "knob": "",
        "status": "ok",
        "dt": 1e-5,
        "wall_per_sim_s": 30.0,
        "mean_torque": 0.2,
        "mean_torque_error": 0.0,
        "mass_flow": 0.01,
    }
    res = TradeoffResult([row], [], {}, {}, 0.01, "s")
    res.pareto_plot = lambda path: None  # the table only
    paths = res.write(str(tmp_path))
    table = pq.read_table(next(p for p in paths if p.endswith(".parquet")))
    assert table.schema.field("mean_torque").metadata == {b"unit": b"N m"}
    assert table.schema.field("dt").metadata == {b"unit": b"s"}
    assert table.schema.field("mean_torque_error").metadata is None  # relative
    assert json.loads(table.schema.metadata[b"warpscrew.units"])["mass_flow"] == "kg/s"
