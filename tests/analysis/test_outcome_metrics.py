"""The outcome's building blocks on inputs whose answer is exact: the crossings and the period,
the amplitude trend on few samples and on uneven ones, the window edges of classify, the
effort integrals, the muscle strain's sign, the torque metrics and what an empty or
non-finite log gives."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from biobalance.analysis.outcome import (
    MIN_WINDOW_S,
    amplitude_trend,
    classify,
    effort,
    metric_window,
    muscle_strain,
    summarize,
    sway_period,
)
from biobalance.config.params import load_params, moment_arms
from biobalance.trajectory import COLUMNS, Trajectory

DT = 1e-3
BAND = 0.02  # [deg] simulation.settled_band_deg


def _square(n_periods: int, half: int = 50, amp: float = 4.0) -> np.ndarray:
    """A square wave starting low: ``half`` samples at -amp, then ``half`` at +amp."""
    return np.tile(np.r_[np.full(half, -amp), np.full(half, amp)], n_periods)


def _log(n: int) -> np.ndarray:
    log = np.zeros((n, len(COLUMNS)))
    log[:, 0] = np.arange(n) * DT
    return log


def _col(name: str) -> int:
    return COLUMNS.index(name)


# --- crossings and period ------------------------------------------------------------------


def test_a_square_wave_of_amplitude_four_has_its_period():
    """Amplitude 4: std 4, hysteresis exactly 1.0 (a wave no different from any other)."""
    x = _square(10)
    assert np.std(x) == 4.0
    assert sway_period(x, DT) == pytest.approx(0.1, rel=1e-12)


def test_three_upward_crossings_are_two_cycles_and_give_a_period():
    x = _square(3)  # up at samples 50, 150, 250
    assert sway_period(x, DT) == pytest.approx(0.1, rel=1e-12)
    assert sway_period(_square(2), DT) is None  # two crossings: one cycle, no period


def test_a_signal_that_does_not_move_has_no_crossings():
    t = np.arange(100) * DT
    assert sway_period(np.full(100, 0.3), DT) is None
    assert amplitude_trend(np.full(100, 0.3), t) == (None, 0)


# Signals whose hysteresis band is exactly +-1: 5 samples at +-8 and 16 at +-1 have mean 0
# and standard deviation 4 (672 / 42 = 16), so h = 0.25 x 4 = 1. Samples exactly at -h or +h
# are inside the band: they neither arm a crossing nor make one.
AT_MINUS_H = [-8, 8, -1, 8, -8, 8, -1, 8, -8, 8] + [1] * 16 + [-1] * 14 + [-8, -8]
AT_PLUS_H = [-8, 1, 8, -8, 8, -8, 8, -8, 8, -8, 8] + [1] * 15 + [-1] * 16


def test_a_sample_exactly_at_minus_h_does_not_arm_a_crossing():
    x = np.array(AT_MINUS_H, dtype=float)
    assert (x.mean(), x.std()) == (0.0, 4.0)
    # upward crossings at samples 1, 5 and 9 (the -1 at 2 and 6 arm nothing): 4 samples apart
    assert sway_period(x, DT) == pytest.approx(4 * DT, rel=1e-12)


def test_a_sample_exactly_at_plus_h_does_not_make_a_crossing():
    x = np.array(AT_PLUS_H, dtype=float)
    assert (x.mean(), x.std()) == (0.0, 4.0)
    # crossings at 2, 4, 6, 8, 10: the +1 at 1 is not above h
    assert sway_period(x, DT) == pytest.approx(2 * DT, rel=1e-12)


# --- the amplitude trend -------------------------------------------------------------------


def test_a_creep_has_zero_cycles_and_its_segment_trend():
    """An exponential creep: no crossing, so no cycle; the four segments' peak-to-peaks
    shrink as exp(-t / tau), so their log fit gives -1 / tau."""
    t = np.arange(8001) * DT
    rate, cycles = amplitude_trend(3.0 * np.exp(-t / 5.0), t)
    assert cycles == 0
    assert rate == pytest.approx(-0.2, rel=1e-3)


def test_segments_of_two_samples_are_enough():
    t = np.arange(8) * 0.5
    rate, cycles = amplitude_trend(np.exp(-t), t)  # segments (0, .5), (1, 1.5), ...
    assert cycles == 0
    assert rate == pytest.approx(-1.0, rel=1e-12)
    assert amplitude_trend(np.exp(-t[:7]), t[:7]) == (None, 0)  # a segment of one sample


def test_a_segment_that_does_not_move_gives_no_trend():
    t = np.arange(8) * 0.5
    x = np.r_[np.zeros(6), 1.0, 2.0]  # three flat segments, one that moves
    assert amplitude_trend(x, t) == (None, 0)


def test_the_trend_over_segments_whose_midpoints_span_exactly_one_second():
    """Uneven sample times; midpoints 0, 0.375, 0.6875, 1.0 s (a span of 1.0 is a span)."""
    t = np.array([-0.125, 0.125, 0.25, 0.5, 0.5625, 0.8125, 0.875, 1.125])
    x = np.array([3.75, 2.75, 2.75, 2.25, 2.0, 1.75, 1.0, 0.75])  # ptp 1, 0.5, 0.25, 0.25
    rate, cycles = amplitude_trend(x, t)
    mids = np.array([0.0, 0.375, 0.6875, 1.0])
    assert cycles == 0
    assert rate == pytest.approx(np.polyfit(mids, np.log([1.0, 0.5, 0.25, 0.25]), 1)[0])


def test_exactly_two_cycles_are_fitted_cycle_by_cycle_and_sway():
    """-cos starting at its trough: upward crossings near 0.13, 0.63 and 1.13 s, two full
    cycles of equal amplitude in a 1.2 s window: rate 0 and a sway."""
    t = np.arange(1201) * DT
    x = -np.cos(2 * np.pi * t / 0.5)
    rate, cycles = amplitude_trend(x, t)
    assert cycles == 2
    assert abs(rate) < 1e-9
    q = np.column_stack([x, np.zeros_like(t), np.zeros_like(t)])
    assert classify("completed", t, q, BAND, 2.4) == ("sway", rate)


def test_the_trend_is_computed_in_double_precision_whatever_the_input():
    t = np.arange(8001) * DT
    x = (0.5 + 2.0 * np.exp(-t / 4.0) * np.sin(2 * np.pi * t / 0.7)).astype(np.float32)
    assert amplitude_trend(x, t) == amplitude_trend(x.astype(float), t)
    creep = (3.0 * np.exp(-t / 5.0)).astype(np.float32)
    assert amplitude_trend(creep, t) == amplitude_trend(creep.astype(float), t)


def _uneven(n: int) -> np.ndarray:
    """Sample times that stretch: 1 ms apart at the start, 2 ms at the end."""
    k = np.arange(n, dtype=float)
    return 1e-3 * (k + 0.5 * k**2 / (n - 1))


def test_each_cycle_is_placed_at_the_midpoint_of_its_first_and_last_sample():
    """Unevenly sampled, so a cycle's midpoint is not its first sample shifted by a constant:
    lambda is the slope of ln(peak-to-peak) against (t[first] + t[last]) / 2."""
    t = _uneven(6001)
    x = np.exp(-t / 3.0) * np.sin(2 * np.pi * t / 0.7)
    rate, cycles = amplitude_trend(x, t)
    x0 = x - x.mean()
    h = 0.25 * x0.std()
    ups, armed = [], False
    for k, v in enumerate(x0):
        if v < -h:
            armed = True
        elif armed and v > h:
            ups.append(k)
            armed = False
    pairs = list(itertools.pairwise(ups))
    mid = [0.5 * (t[a] + t[b - 1]) for a, b in pairs]
    amp = [np.ptp(x[a:b]) for a, b in pairs]
    assert cycles == len(pairs) >= 5
    assert rate == pytest.approx(np.polyfit(mid, np.log(amp), 1)[0], rel=1e-12)


def test_each_segment_is_placed_at_the_midpoint_of_its_first_and_last_sample():
    t = _uneven(4003)  # segments of 1001 and 1000 samples
    x = 3.0 * np.exp(-t / 5.0)
    rate, cycles = amplitude_trend(x, t)
    parts = np.array_split(np.arange(t.size), 4)
    mid = [0.5 * (t[k[0]] + t[k[-1]]) for k in parts]
    amp = [np.ptp(x[k]) for k in parts]
    assert cycles == 0
    assert rate == pytest.approx(np.polyfit(mid, np.log(amp), 1)[0], rel=1e-12)


# --- classify's window edges ---------------------------------------------------------------


def _q(*ankle: float) -> np.ndarray:
    return np.column_stack([ankle, np.zeros(len(ankle)), np.zeros(len(ankle))])


def test_a_two_sample_window_of_one_second_is_judged():
    assert classify("completed", np.array([10.0, 11.0]), _q(0.3, 0.3), BAND, 11.0) == (
        "settled",
        None,
    )


def test_a_window_of_exactly_min_window_is_judged_and_shorter_is_not():
    t = np.array([10.0, 10.5, 10.0 + MIN_WINDOW_S])
    assert classify("completed", t, _q(1.0, 0.3, 0.3), BAND, 11.0)[0] == "settled"
    t = np.array([10.0, 10.5, 10.0 + MIN_WINDOW_S - 1e-9])
    assert classify("completed", t, _q(1.0, 0.3, 0.3), BAND, 11.0) == ("too_short", None)


def test_the_last_quarter_is_measured_from_the_window_start_to_its_end():
    """Window [10, 11] s: its last quarter is t >= 10.75 s, the sample at 10.5 s is not in it
    (a quarter taken from another sample would take it in)."""
    t = np.array([10.0, 10.5, 11.0])
    assert classify("completed", t, _q(0.3, 1.0, 0.3), BAND, 11.0)[0] == "settled"
    t = np.array([10.0, 10.2, 11.0])
    assert classify("completed", t, _q(0.3, 1.0, 0.3), BAND, 11.0)[0] == "settled"


def test_a_sample_exactly_at_the_last_quarters_start_is_in_it():
    """10.75 s is the last quarter's first instant: its 1 deg step from 0.3 makes the robot
    not settled, and three samples are too few for a trend."""
    t = np.array([10.0, 10.75, 11.0])
    assert classify("completed", t, _q(0.3, 1.0, 0.3), BAND, 11.0) == ("too_short", None)


def test_a_peak_to_peak_equal_to_the_band_is_not_settled():
    t = np.array([10.0, 10.5, 10.8, 11.0])
    assert classify("completed", t, _q(0.0, 0.0, 0.0, BAND), BAND, 11.0) == ("too_short", None)
    assert classify("completed", t, _q(0.0, 0.0, 0.0, 0.019), BAND, 11.0)[0] == "settled"


def test_a_non_finite_motion_is_diverged():
    t = np.arange(2001) * DT
    q = _q(*np.sin(t))
    q[1500, 1] = np.nan
    assert classify("completed", t, q, BAND, 2.0) == ("diverged", None)
    assert classify("completed", t[:10], q[:10], BAND, 2.0) == ("too_short", None)


def test_a_non_finite_log_is_summarized_as_diverged_with_none_for_its_numbers():
    log = _log(4001)
    log[:, _col("q_ankle")] = np.radians(0.3)
    log[3000:, _col("q_ankle")] = np.nan
    log[:, _col("tau_ankle")] = np.nan
    log[:, _col("force_active_ankle_pos")] = np.nan
    s = summarize(Trajectory(log, "completed", DT, 4.0), load_params())
    assert s["outcome"] == "diverged"
    assert s["ankle_max_deg"] is None and s["ankle_mean_deg"] is None
    assert s["peak_abs_tau_ankle"] is None and s["rms_tau_ankle"] is None
    assert s["active_tension_time_Ns"] is None and s["active_positive_work_J"] is None
    assert s["peak_abs_muscle_strain"] is None


def test_an_empty_log_is_diverged_at_time_zero():
    s = summarize(Trajectory(np.zeros((0, len(COLUMNS))), "diverged", DT, 0.0), load_params())
    assert s == {"outcome": "diverged", "t_end_s": 0.0}


# --- effort, strain and torque -------------------------------------------------------------


def test_effort_integrates_the_active_muscles_over_the_window_only():
    """Ankle muscle forces F = 10 N (ankle_pos) and 4 N (ankle_neg), the ankle turning at
    omega = 0.5 sin(t) rad/s: each muscle's shortening speed is (R omega), +-0.036 omega. The
    positive work is the integral of max(0, F v); the tension-time F x the window's length."""
    p = load_params()
    n = 4001
    log = _log(n)
    t = log[:, 0]
    omega = 0.5 * np.sin(2 * np.pi * t)
    log[:, _col("qd_ankle")] = omega
    log[:, _col("force_active_ankle_pos")] = 10.0
    log[:, _col("force_active_ankle_neg")] = 4.0
    traj = Trajectory(log, "completed", DT, 4.0)
    w = metric_window(traj, p)
    assert w.sum() == 2001
    e = effort(traj, p, w)
    R = moment_arms(p)
    r = R[4, 0]  # ankle_pos' moment arm [m]
    assert (r, R[5, 0]) == (0.036, -0.036)
    v = omega[w]
    work = (np.maximum(0.0, 10.0 * r * v).sum() + np.maximum(0.0, -4.0 * r * v).sum()) * DT
    assert e["active_positive_work_J"] == pytest.approx(work, rel=1e-12)
    two_cycles = 14.0 * r * 0.5 * 2 / np.pi  # [J] int max(0, sin) over a cycle: 1 / pi
    assert e["active_positive_work_J"] == pytest.approx(two_cycles, rel=1e-3)
    assert e["active_tension_time_Ns"] == pytest.approx(14.0 * 2001 * DT, rel=1e-12)
    s = summarize(traj, p)
    assert s["active_tension_time_Ns"] == e["active_tension_time_Ns"]
    assert s["active_positive_work_J"] == e["active_positive_work_J"]


def test_a_muscle_that_only_lengthens_does_no_positive_work():
    p = load_params()
    log = _log(2001)
    log[:, _col("qd_ankle")] = -1.0  # ankle_pos lengthens (v = 0.036 x -1 < 0)
    log[:, _col("force_active_ankle_pos")] = 10.0
    traj = Trajectory(log, "completed", DT, 2.0)
    e = effort(traj, p, metric_window(traj, p))
    assert e["active_positive_work_J"] == 0.0
    assert e["active_tension_time_Ns"] == pytest.approx(10.0 * 1001 * DT, rel=1e-12)


def test_muscle_strain_shortens_the_muscle_on_the_side_the_joint_turns_to():
    """dl = -R theta: an ankle at +2 deg shortens ankle_pos (arm +0.036) and stretches
    ankle_neg, each by 0.036 x 0.0349 m over its 0.30 m."""
    p = load_params()
    s = muscle_strain(np.radians([[2.0, 0.0, 0.0]]), p)[0]
    expected = 0.036 * math.radians(2.0) / 0.30
    np.testing.assert_allclose(s, [0, 0, 0, 0, -expected, expected], rtol=1e-12, atol=0)


def test_torque_metrics_are_the_ankles():
    """tau_ankle = 2 sin (peak 2, rms sqrt 2 over whole cycles), the knee's 5 N m ignored."""
    log = _log(4001)
    t = log[:, 0]
    log[:, _col("tau_ankle")] = 2.0 * np.sin(2 * np.pi * t)
    log[:, _col("tau_knee")] = 5.0
    s = summarize(Trajectory(log, "completed", DT, 4.0), load_params())
    assert s["peak_abs_tau_ankle"] == pytest.approx(2.0, rel=1e-6)
    assert s["rms_tau_ankle"] == pytest.approx(math.sqrt(2.0), rel=1e-3)
