"""Runs and sweeps as data: load_run / load_sweep as DataFrames with units and the summary,
the units and summary kept in trajectory.parquet's own metadata, read_trajectory_csv's table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from biobalance import load_params, load_robot, load_run, load_sweep, simulate, write_run
from biobalance.config.errors import InputError
from biobalance.io.table import column_unit
from biobalance.io.trajectory_csv import read_trajectory_csv

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One short run written both ways."""
    root = tmp_path_factory.mktemp("runs")
    p = load_params().with_updates({"simulation.duration_s": 0.2})
    robot = load_robot()
    traj = simulate(p, robot)
    write_run(root / "csv", traj, p, robot)
    write_run(root / "parquet", traj, p, robot, fmt="parquet")
    return root, traj


def test_load_run_is_the_log_with_units_and_summary(runs):
    root, traj = runs
    for fmt in ("csv", "parquet"):
        df = load_run(root / fmt)
        assert isinstance(df, pd.DataFrame)
        assert list(df.columns) == list(traj.columns) and len(df) == traj.log.shape[0]
        np.testing.assert_allclose(df.to_numpy(), traj.log, rtol=1e-9, atol=1e-300)
        summary = json.loads((root / fmt / "summary.json").read_text())
        assert df.attrs["summary"] == summary and df.attrs["summary"]["outcome"]
        units = df.attrs["units"]
        assert units["t"] == "s" and units["q_ankle"] == "rad" and units["qd_hip"] == "rad/s"
        assert units["tau_mean_knee"] == "N m" and units["force_active_hip_pos"] == "N"
        assert units["stretch_filt_ankle_neg"] == "m" and units["gain_ankle"] == "1"
    assert load_run(root / "parquet" / "trajectory.parquet").attrs["summary"] == summary
    # Parquet holds the logged values exactly
    assert np.array_equal(load_run(root / "parquet").to_numpy(), traj.log)


def test_trajectory_parquet_keeps_units_and_summary_in_its_schema(runs):
    import pyarrow.parquet as pq

    root, _ = runs
    path = root / "parquet" / "trajectory.parquet"
    schema = pq.read_schema(path)
    assert schema.field("qd_ankle").metadata == {b"unit": b"rad/s"}
    meta = schema.metadata
    assert json.loads(meta[b"biobalance.units"])["tau_ankle"] == "N m"
    summary = json.loads((root / "parquet" / "summary.json").read_text())
    assert json.loads(meta[b"biobalance.summary"]) == summary
    # The file alone: a copy without summary.json still says how the run ended.
    lone = root / "lone.parquet"
    lone.write_bytes(path.read_bytes())
    assert load_run(lone).attrs["summary"] == summary


def test_read_trajectory_csv_is_a_table_by_name(runs):
    root, traj = runs
    table = read_trajectory_csv(root / "csv")  # a folder or the file
    columns, data = table  # unpacks as before
    assert columns == list(traj.columns) and data.shape == traj.log.shape
    np.testing.assert_allclose(table["q_ankle"], traj["q"][:, 0], rtol=1e-9)
    assert table.units["qd_knee"] == "rad/s"
    assert table[0] is table.columns  # items by position as a tuple's
    with pytest.raises(KeyError, match="no column 'q_elbow'"):
        table["q_elbow"]
    df = table.to_pandas()
    assert df.attrs["units"]["t"] == "s" and list(df.columns) == columns


def test_units_of_the_other_tables():
    for name, unit in [
        ("foot_left_cop_x_m", "m"),
        ("foot_pitch_rad", "rad"),
        ("push_fx_N", "N"),
        ("floor_accel_m_s2", "m/s^2"),
        ("q_true_ankle", "rad"),
        ("pulse_r_knee_pos_1", "us"),
        ("grf_z_N", "N"),
        ("ankle_max_deg", "deg"),
        ("amplitude_rate_per_s", "1/s"),
        ("active_tension_time_Ns", "N s"),
        ("peak_abs_tau_ankle", "N m"),
        ("foot_left_contact", "1"),
        ("outcome", ""),
        ("stiffness_scale", ""),
    ]:
        assert column_unit(name) == unit, name


def test_load_sweep_reads_the_results_and_the_parts(tmp_path):
    from biobalance.experiments.sweep import load_spec, run_sweep

    spec = tmp_path / "spec.toml"
    spec.write_text(
        "[base]\nsimulation.duration_s = 0.5\n[grid]\nkp_ankle = [12.5, 185]\n"
        'kp_knee = [185]\n[map]\nx = "kp_ankle"\ny = "kp_knee"\n'
    )
    out = tmp_path / "out"
    run_sweep(load_spec(spec, load_params()), load_robot(), out, workers=1)
    df = load_sweep(out)
    assert len(df) == 2 and df.attrs["complete"]
    assert sorted(df["kp_ankle"]) == [12.5, 185]
    assert set(df["outcome"]) <= {
        "sway",
        "settled",
        "decaying",
        "growing",
        "fell",
        "diverged",
        "too_short",
    }
    assert df.attrs["units"]["ankle_max_deg"] == "deg" and df.attrs["sweep"] is not None
    assert len(load_sweep(out / "results.parquet")) == 2
    # An unfinished sweep: its part files
    (out / "results.parquet").unlink()
    partial = load_sweep(out)
    assert not partial.attrs["complete"] and len(partial) == 2


def test_load_run_and_load_sweep_say_what_is_missing(tmp_path):
    with pytest.raises(InputError, match="no such run folder"):
        load_run(tmp_path / "nothing")
    with pytest.raises(InputError, match=r"no trajectory\.parquet or trajectory\.csv"):
        load_run(tmp_path)
    with pytest.raises(InputError, match=r"no results\.parquet"):
        load_sweep(tmp_path)
