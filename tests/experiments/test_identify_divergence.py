"""identify scores a candidate whose replayed robot diverged as far off, never as a match.

The replay is replaced by a stand-in model (the fit sees only what replay returns), so the
cases are exact: a replay that diverges for every candidate must be refused as diverged; one
that diverges for some candidates must be fitted where it does not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.identify import fit
from biobalance.experiments.identify.deviation import PRIORS
from biobalance.experiments.identify.replay import RunLog
from biobalance.hardware.config import example_path, load_hardware

NAME = "spring_scale.stiff"


def _log() -> RunLog:
    """2 s at 1 kHz of a knee and hip that swing; the pulses are not looked at here."""
    t = np.arange(0.0, 2.0, 1e-3)
    q = np.column_stack(
        [np.zeros_like(t), 5.0 * np.sin(2 * np.pi * t), 3.0 * np.sin(2 * np.pi * 1.5 * t)]
    )
    return RunLog(Path("stand-in"), t, q, np.full((t.size, 2), 1500.0))


def _scale(dev) -> float:
    """The candidate's stiffness scale, in prior half-ranges from the nominal."""
    pr = PRIORS[NAME]
    return (dev.get(NAME) - pr.nominal) / pr.half_range


def _identify(monkeypatch, model) -> fit.Identification:
    def replay(log, hw, p, robot, dev, phase, feet="fixed", **_kw):
        return model(log, _scale(dev))

    monkeypatch.setattr(fit, "replay", replay)
    hw = load_hardware(example_path("maestro"))
    return fit.identify([_log()], hw, load_params(), load_robot(), (NAME,), max_nfev=10)


def test_a_replay_that_diverges_for_every_candidate_is_refused(monkeypatch):
    """The replayed robot matches the log for 20 samples, then its state is not finite: had
    the diverged samples scored nothing, it would look like a perfect fit."""

    def model(log, _x):
        q = log.q_deg.copy()
        q[20:] = np.nan
        return q

    with pytest.raises(InputError, match="the fit diverged"):
        _identify(monkeypatch, model)


def test_candidates_that_diverge_are_avoided_and_the_truth_is_found(monkeypatch):
    """The model's knee and hip amplitudes grow with the scale; candidates above x = 0.3
    diverge at once (only their first samples are finite, and those match). The truth is at
    x = -0.4: the fit must find it, not the diverged ones."""
    truth = -0.4

    def model(log, x):
        if x > 0.3:
            q = log.q_deg.copy()
            q[10:] = np.nan
            return q
        return log.q_deg * (1.0 + 0.5 * (x - truth))

    res = _identify(monkeypatch, model)
    (est,) = res.estimates
    pr = PRIORS[NAME]
    assert est.value == pytest.approx(pr.nominal + truth * pr.half_range, abs=1e-3 * pr.half_range)
    assert res.rms_deg < 1e-3
    assert np.all(np.isfinite(res.fitted_deg[0]))
