"""The compliant profile in the twin: balanced by the controller, with a sustained sway in the
paper's band (C1) where its Kalman estimate of the pots is on, and outside it in the paper's
form (the filtered difference), on the same noise draw (docs/compliant-robot.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import PAPER_SWAY_DEG
from biobalance.experiments.trials import Trial, robot_output, run_trials
from biobalance.hardware.config import load_hardware
from biobalance.sim.twin import ServoOptions

PROFILE = Path(__file__).resolve().parents[2] / "examples" / "hardware" / "maestro-compliant.toml"


def _runs(hw, *, off=False):
    # the twin with contact feet, every imperfection (stall included), the Maestro's pots and
    # 0.1 deg rms noise [estimate, the twin studies'], 20 s from the paper's +0.02 rad [SPEC 5]
    u = {
        "initial.q_rad": [0.02, 0.0, 0.0],
        "simulation.duration_s": 20.0,
        "plant.feet": "contact",
        "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
        **hw.control.gain_updates(),
    }
    if off:
        u["controller.variant"] = "off"
    trial = Trial(u, hw, ServoOptions(stall=True), sensing=True)
    return run_trials(load_params(), load_robot(), [trial], robot_output(), threads=1)[0]


@pytest.fixture(scope="module")
def profile():
    return load_hardware(PROFILE)


def test_the_compliant_profile_sways_in_the_papers_band_balanced_by_the_controller(profile):
    assert profile.control.velocity_estimate == "kalman"
    s = _runs(profile)
    amplitude = 0.5 * s["ankle_peak_to_peak_last_quarter_deg"]
    assert s["stands"] and s["outcome"] == "sway", s["outcome"]  # sustained, feet down
    assert PAPER_SWAY_DEG[0] <= amplitude <= PAPER_SWAY_DEG[1], amplitude
    assert 0.3 < s["sway_period_s"] < 2.0  # a body sway, not the servos' chatter
    off = _runs(profile, off=True)
    assert off["fell"]  # the same draw with the controller off: the springs do not hold it


def test_in_the_papers_form_the_same_robot_sways_beyond_the_band(profile):
    pure = profile.model_copy(
        update={"control": profile.control.model_copy(update={"velocity_estimate": "difference"})}
    )
    s = _runs(pure)
    assert s["stands"]
    assert 0.5 * s["ankle_peak_to_peak_last_quarter_deg"] > PAPER_SWAY_DEG[1]
