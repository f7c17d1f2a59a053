"""``biobalance calibrate`` over the pty against ``emulate --jig`` (docs/sim-to-real.md,
"Calibrating over the pty first"), driven by studies/calibrate_over_pty.py as a user at
two terminals would: the calibration recovers the potentiometers the deviated robot really
has (``physical_hardware``: each one's zero moved by its sensor offset), not the ones the
hardware file believes."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import cli_process
import pytest
from emulator_process import CLI, MAESTRO

from biobalance.experiments.identify.deviation import physical_hardware, read_deviation
from biobalance.hardware.config import load_hardware

# Wall-clock loops over a pseudo-terminal: run alone, not beside other tests (make test).
pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[2]
TRUTH = ROOT / "examples" / "deviations" / "ankle-bias.toml"


def test_calibrate_over_the_pty_recovers_the_deviated_robots_pots(tmp_path):
    r = subprocess.run(
        [sys.executable, str(ROOT / "studies" / "calibrate_over_pty.py"), "--physical",
         str(TRUTH), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    hw = load_hardware(MAESTRO)
    truth = physical_hardware(hw, read_deviation(TRUTH))
    got = {
        p["joint"]: p for p in tomllib.loads((tmp_path / "pots.toml").read_text())["potentiometers"]
    }
    for pot in truth.potentiometers:
        g = got[pot.joint]
        # 200 readings with 0.1 deg rms noise on a 0.264 deg count, per angle: the mean is
        # good to ~0.03 count (the noise is 0.38 count, so the rounding's own bias is ~0.02)
        assert g["counts_at_zero"] == pytest.approx(pot.counts_at_zero, abs=0.15), pot.joint
        assert g["deg_per_count"] == pytest.approx(pot.deg_per_count, rel=5e-3)
        assert g["sign"] == pot.sign
    # The calibrated hardware file loads, and its pots are the calibration's.
    calibrated = load_hardware(tmp_path / "hardware.toml")
    assert [p.counts_at_zero for p in calibrated.potentiometers] == pytest.approx(
        [got[j]["counts_at_zero"] for j in ("ankle", "knee", "hip")], abs=1e-3
    )
    assert len(calibrated.servos) == len(hw.servos)


def test_the_jig_ignores_a_line_that_is_not_a_posture(tmp_path):
    r = cli_process.run(
        [*CLI, "emulate", "--hardware", str(MAESTRO), "--link", str(tmp_path / "robot.tty"),
         "--jig", "--duration", "1.5"],
        input="not a posture\n1,2\n0,200,0\n2,-3,4\n", capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("ignored") == 3 and "Traceback" not in r.stderr
    assert "jig: holding the robot at [2.0, -3.0, 4.0] deg" in r.stderr
    assert "final q = [2.0, -3.0, 4.0] deg" in r.stderr  # held there: the jig, not gravity
