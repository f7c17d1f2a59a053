"""The outcome's limits, each from both sides: the sustain limit (a decay or growth time just
short of and just past SUSTAIN_RUNS run lengths), the settled window (the last quarter of the
metric window, not more, not less), and the joint the trend is taken from (the one that moves
most: a knee- or hip-dominated sway is labelled by that joint, not by the still ankle).

Synthetic signals whose answer is known in closed form, as in test_outcome_labels.py."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.analysis.outcome import SUSTAIN_RUNS, classify, summarize
from biobalance.config.params import JOINTS, load_params
from biobalance.trajectory import COLUMNS, Trajectory

DT = 1e-3  # [s]
T_END = 20.0  # [s] the run; its metric window is the last half (transient_fraction 0.5)
PERIOD = 0.7  # [s] the default robot's sway period, near enough


def _t(duration_s: float = T_END) -> np.ndarray:
    return np.arange(round(duration_s / DT) + 1) * DT


def _summary(q_deg: np.ndarray, stop: str = "completed") -> dict:
    """summarize() of a run whose joint angles are ``q_deg`` (n, 3) [deg]."""
    n = q_deg.shape[0]
    log = np.zeros((n, len(COLUMNS)))
    log[:, 0] = np.arange(n) * DT
    for j, name in enumerate(JOINTS):
        log[:, COLUMNS.index(f"q_{name}")] = np.radians(q_deg[:, j])
    return summarize(Trajectory(log, stop, DT, (n - 1) * DT), load_params())


def _on(joint: int, x: np.ndarray, rest: float = 0.2) -> np.ndarray:
    """Joint ``joint`` moves as ``x``; the other two hold ``rest`` deg."""
    q = np.full((x.size, 3), rest)
    q[:, joint] = x
    return q


def _decay(t: np.ndarray, tau_s: float, amp: float = 1.0) -> np.ndarray:
    return 0.4 + amp * np.exp(-t / tau_s) * np.sin(2 * np.pi * t / PERIOD)


# --- the sustain limit: SUSTAIN_RUNS run lengths, from both sides --------------------------


@pytest.mark.parametrize(
    ("factor", "expected"),
    [(0.75, "decaying"), (0.9, "decaying"), (1.1, "sway"), (1.35, "sway")],
)
def test_a_decay_time_just_short_of_the_sustain_limit_decays_just_past_it_sways(factor, expected):
    """Decay time = factor x SUSTAIN_RUNS x t_end: below 1 it decays within the limit."""
    t = _t()
    tau = factor * SUSTAIN_RUNS * t[-1]
    s = _summary(_on(0, _decay(t, tau)))
    assert s["outcome"] == expected
    assert s["amplitude_rate_per_s"] == pytest.approx(-1.0 / tau, rel=0.03)


@pytest.mark.parametrize(
    ("factor", "expected"),
    [(0.75, "growing"), (0.9, "growing"), (1.1, "sway"), (1.35, "sway")],
)
def test_a_growth_time_just_short_of_the_sustain_limit_grows_just_past_it_sways(factor, expected):
    t = _t()
    tau = factor * SUSTAIN_RUNS * t[-1]
    x = 0.4 + 0.2 * np.exp(t / tau) * np.sin(2 * np.pi * t / PERIOD)
    s = _summary(_on(0, x))
    assert s["outcome"] == expected
    assert s["amplitude_rate_per_s"] == pytest.approx(1.0 / tau, rel=0.03)


def test_the_sustain_limit_scales_with_the_run_length():
    """The same fitted rate is sustained over a short run and decaying over a long one."""
    rate = -1.0 / 50.0  # [1/s]: decay time 50 s
    t = np.linspace(10.0, 20.0, 10001)
    q = _on(0, _decay(t, 50.0))
    # t_end 20 s: limit 1/40 s^-1 > 1/50: sustained. t_end 30 s: limit 1/60 < 1/50: decaying.
    out20, r20 = classify("completed", t, q, 0.02, 20.0)
    out30, r30 = classify("completed", t, q, 0.02, 30.0)
    assert (out20, out30) == ("sway", "decaying")
    assert r20 == r30 == pytest.approx(rate, rel=0.05)


# --- settled: the last quarter of the metric window ----------------------------------------


def _freezes_at(t: np.ndarray, t_freeze: float) -> np.ndarray:
    """A 1 deg sway that stops dead at ``t_freeze`` (then holds 0.4 deg to the end)."""
    x = 0.4 + np.sin(2 * np.pi * t / PERIOD)
    x[t >= t_freeze] = 0.4
    return x


def test_a_sway_that_freezes_just_inside_the_last_quarter_is_settled():
    """The window is [10, 20] s; its last quarter starts at 17.5 s. Frozen from 17.4 s:
    settled, though the sway went on in the third quarter (a last-half check says no)."""
    t = _t()
    assert _summary(_on(0, _freezes_at(t, 17.4)))["outcome"] == "settled"
    assert _summary(_on(2, _freezes_at(t, 16.0)))["outcome"] == "settled"


def test_a_sway_that_goes_on_into_the_last_quarter_is_not_settled():
    """Still moving at 17.7 s (inside the last quarter): not settled (a last-eighth check
    says settled)."""
    t = _t()
    s = _summary(_on(0, _freezes_at(t, 18.0)))
    assert s["outcome"] != "settled"
    s = _summary(_on(1, _freezes_at(t, 17.7)))
    assert s["outcome"] != "settled"


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_settled_needs_every_joint_inside_the_band(joint):
    """Two joints frozen, the third with 0.03 deg peak-to-peak (band 0.02): not settled;
    with 0.01 deg: settled."""
    t = _t()
    wiggle = 0.4 + 0.015 * np.sin(2 * np.pi * t / PERIOD)
    assert _summary(_on(joint, wiggle))["outcome"] != "settled"
    still = 0.4 + 0.005 * np.sin(2 * np.pi * t / PERIOD)
    assert _summary(_on(joint, still))["outcome"] == "settled"


def test_the_last_quarter_peak_to_peak_is_over_the_last_quarter_only():
    """ankle_peak_to_peak_last_quarter_deg: the ankle's peak-to-peak over t >= 17.5 s."""
    t = _t()
    x = np.where(t < 17.5, 0.4 + 2.0 * np.sin(2 * np.pi * t / PERIOD), 0.4)
    x[t >= 17.5] += 0.25 * (t[t >= 17.5] - 17.5)  # a ramp: 0.625 deg over the last 2.5 s
    s = _summary(_on(0, x))
    assert s["ankle_peak_to_peak_last_quarter_deg"] == pytest.approx(0.625, abs=1e-9)
    assert s["window_start_s"] == pytest.approx(10.0)
    assert s["t_end_s"] == pytest.approx(20.0)


# --- the trend's joint: the one that moves most --------------------------------------------


@pytest.mark.parametrize("joint", [1, 2], ids=["knee", "hip"])
def test_a_knee_or_hip_dominated_decay_is_labelled_by_that_joint(joint):
    """The ankle holds still; the knee (or hip) decays with a 5 s time constant."""
    t = _t()
    s = _summary(_on(joint, _decay(t, 5.0, amp=2.0)))
    assert s["outcome"] == "decaying"
    assert s["amplitude_rate_per_s"] == pytest.approx(-0.2, rel=0.05)


@pytest.mark.parametrize("joint", [1, 2], ids=["knee", "hip"])
def test_a_knee_or_hip_dominated_sway_is_sway(joint):
    t = _t()
    s = _summary(_on(joint, 0.4 + 0.5 * np.sin(2 * np.pi * t / PERIOD)))
    assert s["outcome"] == "sway"
    assert abs(s["amplitude_rate_per_s"]) < 1e-3
    assert s["sway_period_s"] is None or s["sway_period_s"] == pytest.approx(PERIOD, rel=0.02)


def test_the_trend_is_the_largest_mover_when_all_three_move():
    """Ankle sustained at 0.2 deg, hip decaying from 3 deg: the hip's trend decides."""
    t = _t()
    q = np.column_stack(
        [
            0.4 + 0.1 * np.sin(2 * np.pi * t / PERIOD),
            0.4 + 0.05 * np.sin(2 * np.pi * t / 0.5),
            _decay(t, 5.0, amp=1.5),
        ]
    )
    s = _summary(q)
    assert s["outcome"] == "decaying"
    assert s["amplitude_rate_per_s"] == pytest.approx(-0.2, rel=0.05)
    # ...and the other way round: the ankle's sustained sway moves most.
    q[:, 0] = 0.4 + 4.0 * np.sin(2 * np.pi * t / PERIOD)
    assert _summary(q)["outcome"] == "sway"


def test_the_summary_reports_each_joints_range():
    t = _t()
    q = np.column_stack(
        [
            0.4 + 1.0 * np.sin(2 * np.pi * t / PERIOD),
            -2.0 + 0.5 * np.sin(2 * np.pi * t / PERIOD),
            3.0 + 0.25 * np.sin(2 * np.pi * t / PERIOD),
        ]
    )
    s = _summary(q)
    w = t >= 10.0
    assert s["ankle_min_deg"] == pytest.approx(q[w, 0].min())
    assert s["ankle_max_deg"] == pytest.approx(q[w, 0].max())
    assert s["ankle_mean_deg"] == pytest.approx(q[w, 0].mean())
    assert (s["knee_min_deg"], s["knee_max_deg"]) == pytest.approx((-2.5, -1.5), abs=1e-4)
    assert (s["hip_min_deg"], s["hip_max_deg"]) == pytest.approx((2.75, 3.25), abs=1e-4)
    assert s["sway_period_s"] == pytest.approx(PERIOD, rel=0.01)
