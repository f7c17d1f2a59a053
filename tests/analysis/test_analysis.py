"""Outcome classification and metrics on synthetic trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biobalance.analysis.outcome import summarize, sway_period
from biobalance.config.params import load_params
from biobalance.trajectory import COLUMNS, Trajectory


def synthetic(
    q_ankle_rad: np.ndarray,
    stop: str = "completed",
    period: float = 1e-3,
    tau_ankle: np.ndarray | None = None,
) -> Trajectory:
    n = q_ankle_rad.size
    log = np.zeros((n, len(COLUMNS)))
    log[:, 0] = np.arange(n) * period
    log[:, COLUMNS.index("q_ankle")] = q_ankle_rad
    if tau_ankle is not None:
        log[:, COLUMNS.index("tau_ankle")] = tau_ankle
    return Trajectory(log, stop, period, (n - 1) * period)


def test_sine_sway_metrics():
    t = np.arange(20001) * 1e-3
    q = np.radians(0.6 + 0.35 * np.sin(2 * np.pi * t / 0.5))
    tau = 0.2 * np.sin(2 * np.pi * t / 0.5)
    s = summarize(synthetic(q, tau_ankle=tau), load_params())
    assert s["outcome"] == "sway"
    assert s["ankle_min_deg"] == pytest.approx(0.25, abs=1e-4)
    assert s["ankle_max_deg"] == pytest.approx(0.95, abs=1e-4)
    assert s["ankle_mean_deg"] == pytest.approx(0.6, abs=1e-4)  # 20 whole cycles
    assert s["sway_period_s"] == pytest.approx(0.5, rel=2e-3)
    assert s["peak_abs_tau_ankle"] == pytest.approx(0.2, rel=1e-4)
    assert s["rms_tau_ankle"] == pytest.approx(0.2 / math.sqrt(2), rel=1e-3)
    assert s["window_start_s"] == pytest.approx(10.0)


def test_period_ignores_chatter():
    t = np.arange(10001) * 1e-3
    x = np.sin(2 * np.pi * t / 0.5) + 0.05 * np.sin(2 * np.pi * 60 * t)
    assert sway_period(x, 1e-3) == pytest.approx(0.5, rel=2e-3)


def test_settled_when_motion_dies_out():
    t = np.arange(20001) * 1e-3
    q = np.radians(0.3 + 0.5 * np.exp(-t) * np.sin(2 * np.pi * t))
    s = summarize(synthetic(q), load_params())
    assert s["outcome"] == "settled"
    assert s["sway_period_s"] is None


def test_stop_reasons_map_to_outcomes():
    q = np.radians(np.linspace(0, 50, 500))
    assert summarize(synthetic(q, stop="fell"), load_params())["outcome"] == "fell"
    assert summarize(synthetic(q, stop="diverged"), load_params())["outcome"] == "diverged"
