"""The command line, run as a user runs it: a subprocess, exit codes, files written or not."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cli_process
import numpy as np
import pytest

from biobalance.trajectory import COLUMNS

CLI = [sys.executable, "-m", "biobalance.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return cli_process.run([*CLI, *args], capture_output=True, text=True, timeout=300)


def test_params_show_prints_the_default_file():
    r = run("params", "--show")
    assert r.returncode == 0
    assert "[controller]" in r.stdout and "kp = [185.0, 185.0, 0.0]" in r.stdout


def test_simulate_writes_csv_summary_and_plot(tmp_path):
    out = tmp_path / "run"
    r = run("simulate", "--ic-ankle", "-0.01", "--duration", "2", "--out", str(out), "--plot")
    assert r.returncode == 0, r.stderr
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS)
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape == (2001, len(COLUMNS))
    assert data[0, 1] == pytest.approx(-0.01)
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "outcome",
        "ankle_min_deg",
        "ankle_max_deg",
        "ankle_mean_deg",
        "sway_period_s",
        "peak_abs_tau_ankle",
        "rms_tau_ankle",
        "active_positive_work_J",
        "params",
    ):
        assert key in summary
    assert summary["robot"]["sha256"] and len(summary["robot"]["sha256"]) == 64
    assert summary["params"]["initial"]["q_rad"] == [-0.01, 0.0, 0.0]
    assert (out / "trajectory.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("variant", ["constant", "off"])
def test_controller_variants_and_no_passive(tmp_path, variant):
    out = tmp_path / variant
    r = run(
        "simulate", "--duration", "0.5", "--controller", variant, "--no-passive", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["params"]["controller"]["variant"] == variant
    assert summary["params"]["muscles"]["passive"] is False
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    gains = data[:, COLUMNS.index("gain_ankle")]
    assert np.all(gains == (1.0 if variant == "constant" else 0.0))
    assert not data[:, COLUMNS.index("force_passive_ankle_neg")].any()


def _bad(tmp_path: Path, name: str, text: str) -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    ("make_args", "needle"),
    [
        (
            lambda t: ["--params", str(_bad(t, "a.toml", "[controller]\nkp = [1.0]\n"))],
            "'controller.kp'",
        ),
        (lambda t: ["--params", str(_bad(t, "b.toml", "[nope]\nx = 1\n"))], "unknown key"),
        (lambda t: ["--params", str(_bad(t, "c.toml", "[controller\n"))], "not valid TOML"),
        (lambda t: ["--params", str(t / "missing.toml")], "cannot read parameter file"),
        (lambda t: ["--robot", str(t / "missing.xml")], "cannot read robot file"),
        (
            lambda t: [
                "--robot",
                str(
                    _bad(
                        t,
                        "r.xml",
                        "<mujoco><worldbody><body><joint name="
                        "'ankle' type='hinge' axis='0 1 0'/><geom size='.1'/>"
                        "</body></worldbody></mujoco>",
                    )
                ),
            ],
            "missing joint(s) knee, hip",
        ),
        (lambda t: ["--duration", "-1"], "--duration -1: "),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, make_args, needle):
    out = tmp_path / "out"
    r = run("simulate", "--out", str(out), *make_args(tmp_path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_unknown_option_exits_2(tmp_path):
    r = run("simulate", "--out", str(tmp_path / "o"), "--controller", "fuzzy")
    assert r.returncode == 2
    assert not (tmp_path / "o").exists()
