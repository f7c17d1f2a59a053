"""The paper's descriptions of Figs. 10-13 as criteria, and :func:`judge` of a candidate's runs.

A candidate's four runs (the paper's initial ankle angles) must all sway about a positive
equilibrium, from about 0.25 to 1 deg, with taller bumps for +0.01 and -0.02 rad and a
distinct equilibrium per initial angle [paper 4, 5; SPEC 5]: :data:`CRITERIA`, with the
tolerances each is judged by.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from biobalance.experiments.paper import PAPER_ICS_RAD, PAPER_SWAY_DEG

__all__ = [
    "BAND_TOLERANCE_DEG",
    "CRITERIA",
    "DISTINCT_EQUILIBRIA_DEG",
    "TALLER_RATIO",
    "judge",
]


# Criteria from the paper's descriptions of Figs. 10-13 [paper 4, 5; SPEC 5]:
# "sway from about 0.25 to 1 deg": |min - 0.25| + |max - 1| at most this [deg] [estimate: half
# the band's width, "about"];
BAND_TOLERANCE_DEG = 0.375
# "taller, asymmetric bumps" for +0.01 and -0.02 rad: their mean peak-to-peak this many times
# the other pair's (the report's TALLER_CRITERION);
TALLER_RATIO = 1.2
# "a unique equilibrium point" per initial condition: every pair of mean ankle angles differs
# by at least this [deg] [estimate: ten times the 1e-3 deg the fixed-step runs agree to].
DISTINCT_EQUILIBRIA_DEG = 0.01
CRITERIA = (
    "all_sway",
    "positive_equilibrium",
    "band_0.25_1_deg",
    "taller_pair",
    "distinct_equilibria",
)


def judge(summaries: Sequence[dict[str, Any]], ics: Sequence[float] = PAPER_ICS_RAD) -> dict:
    """A candidate's four runs against the paper's descriptions of Figs. 10-13.

    Parameters
    ----------
    summaries : sequence of dict
        ``summarize`` of the runs from ``ics``.
    ics : sequence of float
        Their initial ankle angles [rad] (the paper's four).

    Returns
    -------
    dict
        One bool per :data:`CRITERIA`, ``n_met``, ``n_sway`` and ``n_standing`` (runs that
        sway, that stay up), and the numbers behind them: ``band_cost``
        [deg] (mean |min - 0.25| + |max - 1|), ``taller_ratio``, ``min_equilibrium_gap_deg``.
    """
    s = dict(zip(ics, summaries, strict=True))
    sway = all(x["outcome"] == "sway" for x in summaries)
    means = [x.get("ankle_mean_deg") for x in summaries]
    positive = sway and all(m is not None and m > 0 for m in means)
    lo, hi = PAPER_SWAY_DEG
    band = (
        float(
            np.mean(
                [abs(x["ankle_min_deg"] - lo) + abs(x["ankle_max_deg"] - hi) for x in summaries]
            )
        )
        if sway
        else math.inf
    )

    def ptp(ic: float) -> float:
        return s[ic]["ankle_max_deg"] - s[ic]["ankle_min_deg"] if sway else math.nan

    uniform = (ptp(-0.01) + ptp(0.02)) / 2
    ratio = (ptp(0.01) + ptp(-0.02)) / 2 / uniform if sway and uniform > 0 else math.nan
    gaps = [abs(a - b) for k, a in enumerate(means) for b in means[k + 1 :]] if sway else []
    gap = min(gaps) if gaps else math.nan
    out = {
        "all_sway": sway,
        "positive_equilibrium": positive,
        "band_0.25_1_deg": sway and band <= BAND_TOLERANCE_DEG,
        "taller_pair": bool(sway and ratio > TALLER_RATIO),
        "distinct_equilibria": bool(sway and gap >= DISTINCT_EQUILIBRIA_DEG),
        "band_cost": band,
        "taller_ratio": ratio,
        "min_equilibrium_gap_deg": gap,
    }
    out["n_met"] = sum(bool(out[c]) for c in CRITERIA)
    out["n_sway"] = sum(x["outcome"] == "sway" for x in summaries)
    out["n_standing"] = sum(x["outcome"] not in ("fell", "diverged") for x in summaries)
    return out
