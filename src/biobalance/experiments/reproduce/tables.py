"""The variants' CSV file, ``variants.csv`` (and ``variants_like_for_like.csv``); the gain
search's rows go to ``gain_search.csv`` as they are (:func:`biobalance.report.format.csv_text`).
"""

from __future__ import annotations

from biobalance.experiments.reproduce.runs import MatchedRun, VariantRun
from biobalance.report.format import csv_text

__all__ = ["MATCHED_COLUMNS", "VARIANT_COLUMNS", "matched_csv", "variants_csv"]

VARIANT_COLUMNS = (
    "ic",
    "variant",
    "outcome",
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_deg",
    "sway_period_s",
    "peak_abs_tau_ankle",
    "rms_tau_ankle",
    "active_positive_work_J",
    "active_tension_time_Ns",
)


def variants_csv(runs: list[VariantRun]) -> str:
    """``variants.csv``: one row per run, :data:`VARIANT_COLUMNS` (SI units as named).

    Parameters
    ----------
    runs : list of VariantRun
        :func:`~.runs.run_variants`' runs.

    Returns
    -------
    str
        CSV text; ``ic`` as ``+0.01`` [rad], a missing metric empty.
    """
    return csv_text(
        [
            {
                "ic": f"{r.ic:+.2f}",
                "variant": r.variant,
                **{k: r.summary.get(k) for k in VARIANT_COLUMNS[2:]},
            }
            for r in runs
        ],
        VARIANT_COLUMNS,
    )


_MATCHED_METRICS = ("ankle_mean_deg", "active_tension_time_Ns", "active_positive_work_J")
MATCHED_COLUMNS = (
    "ic",
    "matched",
    "constant_kp_ankle",
    "constant_kp_knee",
    *(f"{who}_{k}" for k in ("outcome", *_MATCHED_METRICS) for who in ("scheduled", "constant")),
)


def matched_csv(runs: list[MatchedRun]) -> str:
    """``variants_matched.csv``: the matched-lean comparison, :data:`MATCHED_COLUMNS`.

    Parameters
    ----------
    runs : list of MatchedRun
        :func:`~.runs.matched_lean`'s result.

    Returns
    -------
    str
        CSV text; gains in the controller's units, angles [deg], tension-time [N s], work [J];
        a run without a standing constant-gain match has its constant columns empty.
    """
    rows = [
        {
            "ic": f"{r.ic:+.2f}",
            "matched": r.matched,
            "constant_kp_ankle": r.constant_kp[0] if r.constant_kp else None,
            "constant_kp_knee": r.constant_kp[1] if r.constant_kp else None,
            **{
                f"{who}_{k}": src.get(k)
                for who, src in (("scheduled", r.scheduled), ("constant", r.constant or {}))
                for k in ("outcome", *_MATCHED_METRICS)
            },
        }
        for r in runs
    ]
    return csv_text(rows, MATCHED_COLUMNS)
