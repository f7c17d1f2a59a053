"""Outcome labels from measurable criteria (analysis.outcome), on synthetic signals whose
answer is known in closed form: a sustained sine, exponentially decaying and growing sines,
a frozen robot, a creep, and runs too short to judge."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.analysis.outcome import (
    MIN_WINDOW_S,
    OUTCOMES,
    SUSTAIN_RUNS,
    amplitude_trend,
    summarize,
)
from biobalance.config.params import load_params
from biobalance.trajectory import COLUMNS, Trajectory

DT = 1e-3  # [s] the controller period


def _traj(q_ankle_deg: np.ndarray, stop: str = "completed") -> Trajectory:
    n = q_ankle_deg.size
    log = np.zeros((n, len(COLUMNS)))
    log[:, 0] = np.arange(n) * DT
    log[:, COLUMNS.index("q_ankle")] = np.radians(q_ankle_deg)
    return Trajectory(log, stop, DT, (n - 1) * DT)


def _t(duration_s: float = 20.0) -> np.ndarray:
    return np.arange(round(duration_s / DT) + 1) * DT


def _outcome(q_deg: np.ndarray, stop: str = "completed") -> dict:
    return summarize(_traj(q_deg, stop), load_params())


def test_sustained_sine_is_sway():
    t = _t()
    s = _outcome(0.6 + 0.35 * np.sin(2 * np.pi * t / 0.7))
    assert s["outcome"] == "sway"
    assert abs(s["amplitude_rate_per_s"]) < 1e-3


@pytest.mark.parametrize("tau_s", [4.0, 5.0, 15.0])
def test_decaying_sine_is_decaying_and_its_rate_is_the_envelope(tau_s):
    """exp(-t/tau) sin: the log-decrement fit recovers -1/tau (tau = 5 s among them)."""
    t = _t()
    s = _outcome(0.6 + 2.0 * np.exp(-t / tau_s) * np.sin(2 * np.pi * t / 0.7))
    assert s["outcome"] == "decaying"
    assert s["amplitude_rate_per_s"] == pytest.approx(-1.0 / tau_s, rel=0.05)
    assert s["sway_period_s"] is None


def test_a_decay_slower_than_the_sustain_limit_is_still_sway():
    """Decay time 4 run lengths: beyond SUSTAIN_RUNS (2), so sustained."""
    t = _t()
    tau = 2 * SUSTAIN_RUNS * t[-1]
    assert _outcome(0.5 + 0.3 * np.exp(-t / tau) * np.sin(2 * np.pi * t / 0.7))["outcome"] == (
        "sway"
    )


def test_growing_sine_is_growing():
    t = _t()
    s = _outcome(0.5 + 0.05 * np.exp(t / 8.0) * np.sin(2 * np.pi * t / 0.7))
    assert s["outcome"] == "growing"
    assert s["amplitude_rate_per_s"] == pytest.approx(1 / 8.0, rel=0.05)


def test_frozen_robot_is_settled():
    t = _t()
    s = _outcome(0.3 + 0.002 * np.sin(2 * np.pi * t / 0.7))  # 0.004 deg p-p < 0.02 deg band
    assert s["outcome"] == "settled"


def test_an_exponential_creep_toward_equilibrium_is_decaying_not_sway():
    t = _t()
    assert _outcome(0.5 + 3.0 * np.exp(-t / 5.0))["outcome"] == "decaying"


def test_a_steady_creep_without_oscillation_is_not_sway():
    """A ramp has no cycles: its four segments' peak-to-peaks are equal (no trend), so it is
    too short to tell whether it oscillates (module docstring), neither sway nor settled."""
    t = _t()
    s = _outcome(0.01 * t)
    assert s["outcome"] == "too_short"
    assert abs(s["amplitude_rate_per_s"]) < 1e-3 / t[-1]


@pytest.mark.parametrize("n", [1, 2, 100])
def test_a_run_too_short_to_judge_is_labelled_too_short(n):
    """A one-sample run was once labelled settled."""
    s = _outcome(np.full(n, 0.3))
    assert s["outcome"] == "too_short"


def test_the_shortest_judged_run():
    """A window of MIN_WINDOW_S (run 2 x that at transient_fraction 0.5) is judged."""
    t = _t(2 * MIN_WINDOW_S + 0.01)
    assert _outcome(np.full(t.size, 0.3))["outcome"] == "settled"
    t = _t(2 * MIN_WINDOW_S - 0.01)
    assert _outcome(np.full(t.size, 0.3))["outcome"] == "too_short"


def test_stops_win_over_the_motion():
    t = _t()
    q = 0.6 + 0.35 * np.sin(2 * np.pi * t / 0.7)
    assert _outcome(q, "fell")["outcome"] == "fell"
    assert _outcome(q, "diverged")["outcome"] == "diverged"


def test_every_label_is_listed():
    assert set(OUTCOMES) == {
        "diverged",
        "fell",
        "too_short",
        "settled",
        "decaying",
        "growing",
        "sway",
    }


def test_amplitude_trend_ignores_chatter():
    """Chatter riding on the sway (paper 5) adds no cycles: the trend stays the envelope's."""
    t = _t(10.0)
    x = np.exp(-t / 4.0) * np.sin(2 * np.pi * t / 0.7) + 0.02 * np.sin(2 * np.pi * 60 * t)
    rate, cycles = amplitude_trend(x, t)
    assert cycles == pytest.approx(10.0 / 0.7, abs=1.5)
    assert rate == pytest.approx(-0.25, rel=0.1)


def test_muscle_strain_is_length_change_over_effective_length():
    """dl = -R theta (SPEC 2); L from App. A: SO 0.30 m, moment arm 0.036 m [App. A]."""
    t = _t(4.0)
    q = np.full(t.size, 2.0)  # [deg] ankle only
    s = _outcome(q)
    expected = 0.036 * np.radians(2.0) / 0.30
    assert s["peak_abs_muscle_strain"] == pytest.approx(expected, rel=1e-12)


def test_a_decay_that_ends_below_the_band_is_settled():
    """Settled is checked first: a motion that has died out within the run froze."""
    t = _t()
    assert _outcome(0.6 + 2.0 * np.exp(-t / 2.0) * np.sin(2 * np.pi * t / 0.7))["outcome"] == (
        "settled"
    )
