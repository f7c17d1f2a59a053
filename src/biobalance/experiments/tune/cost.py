"""The muscle model's cost of a gain set: the penalty for ICs that do not sway, the effort
and the sway band of those that do (:mod:`biobalance.experiments.tune` gives the formula).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from biobalance.analysis.outcome import STANDING
from biobalance.experiments.paper import PAPER_SWAY_DEG

__all__ = ["PENALTY", "SWAY_TERM_CAP", "cost", "mean_active_tension", "reference_tension"]


PENALTY = 10.0
SWAY_TERM_CAP = PENALTY / 2  # so that swaying everywhere always beats any failure


def mean_active_tension(s: dict) -> float | None:
    """Mean active tension over the metric window.

    Parameters
    ----------
    s : dict
        A run's summary.

    Returns
    -------
    float or None
        ``active_tension_time_Ns`` / window length [N]; None without a window.
    """
    t = s.get("active_tension_time_Ns")
    span = (s.get("t_end_s") or 0.0) - (s.get("window_start_s") or 0.0)
    if t is None or span <= 0 or not math.isfinite(t):
        return None
    return t / span


def reference_tension(summaries: Sequence[dict]) -> float:
    """F_ref: the mean active tension of the paper's gains where the robot stayed up.

    Parameters
    ----------
    summaries : sequence of dict
        The paper's gains' summaries, one per IC.

    Returns
    -------
    float
        The mean of :func:`mean_active_tension` over the ICs that sway or settled [N]; 1 N
        if none did.
    """
    values = [mean_active_tension(s) for s in summaries if s.get("outcome") in STANDING]
    values = [v for v in values if v is not None and v > 0]
    return float(np.mean(values)) if values else 1.0


def cost(summaries: Sequence[dict], f_ref: float, duration: float) -> tuple[float, int]:
    """The cost of one gain set (:mod:`biobalance.experiments.tune` gives its definition).

    Parameters
    ----------
    summaries : sequence of dict
        Its summaries, one per IC.
    f_ref : float
        :func:`reference_tension` [N].
    duration : float
        ``simulation.duration_s`` [s].

    Returns
    -------
    cost : float
        The cost (dimensionless).
    n_sway : int
        The ICs that sway.
    """
    penalty = 0.0
    terms = []
    width = PAPER_SWAY_DEG[1] - PAPER_SWAY_DEG[0]
    for s in summaries:
        outcome = s.get("outcome")
        if outcome in ("settled", "decaying"):  # stands, but the sway does not last
            moved = (s.get("ankle_max_deg") or 0.0) - (s.get("ankle_min_deg") or 0.0)
            penalty += PENALTY * (2.0 - min(1.0, max(0.0, moved / width)))
            continue
        if outcome != "sway":  # a fall (or divergence): never cheaper than a run that stood
            frac = min(1.0, max(0.0, (s.get("t_end_s") or 0.0) / duration))
            penalty += PENALTY * (3.0 - frac)
            continue
        effort = (mean_active_tension(s) or 0.0) / f_ref
        band = abs(s["ankle_min_deg"] - PAPER_SWAY_DEG[0]) + abs(
            s["ankle_max_deg"] - PAPER_SWAY_DEG[1]
        )
        terms.append(min(effort + band, SWAY_TERM_CAP))
    n_sway = len(terms)
    return penalty + (float(np.mean(terms)) if terms else 0.0), n_sway
