"""Which unknowns make the robot fail: a twin sweep's ``stands`` column against its axes.

Three views of the same table (``results.parquet``):

- per axis, the failure rate in each quartile of its draws (each level of a grid or choice
  axis), with the Wilson interval (:func:`binned_rates`);
- a logistic regression of failure on every axis at once, each standardised to zero mean and
  unit standard deviation, so that a coefficient is the change in log-odds of failing per
  standard deviation of that unknown; fitted by maximum likelihood (``scipy.optimize``,
  BFGS) with a weak ridge (:data:`RIDGE`) that keeps the fit finite where the classes
  separate; standard errors from the inverse of the penalised Fisher information
  X^T W X + ridge (:func:`logistic_fit`);
- ``stands.png``: every trial over the two unknowns with the largest |z| of the fit (where
  the fit is not possible: the largest standardised difference between the failed and the
  standing trials' means, |mean_fail - mean_stand| / sd), marked by how it failed
  (:func:`plot_stands`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.experiments.sweep.stats import wilson_interval
from biobalance.report.figures import pyplot, save_png

__all__ = ["MIN_FAILURES", "RIDGE", "binned_rates", "logistic_fit", "plot_stands", "telling_axes"]

RIDGE = 1e-2  # [estimate] L2 weight on standardised coefficients: negligible beside n ~ 1000
# [estimate] fewer failures (or successes) than this, or than the number of unknowns (the
# least for an identifiable fit; the usual rule of thumb asks for ~10 per unknown): no fit
MIN_FAILURES = 5
_MARKERS = {  # failure label of robot_summary -> (marker, colour)
    "fell": ("x", "tab:red"),
    "feet lifted": ("^", "tab:orange"),
    "feet slid": ("s", "tab:purple"),
}


def binned_rates(
    values: Sequence[float], failed: Sequence[bool], levels: Sequence[float] | None = None
) -> list[dict[str, Any]]:
    """Failure rate per quartile of an axis (or per level).

    Parameters
    ----------
    values : sequence of float
        The axis's value in each trial.
    failed : sequence of bool
        Whether each trial failed.
    levels : sequence of float, optional
        The axis's discrete levels (grid or choice axis): one bin per level.

    Returns
    -------
    list of dict
        Per bin: ``label``, ``n``, ``failures``, ``rate`` and ``interval`` (Wilson 95 %).
    """
    x = np.asarray(values, dtype=float)
    f = np.asarray(failed, dtype=bool)
    if levels is not None:
        groups = [(f"{v:g}", x == v) for v in levels]
    else:
        e = np.quantile(x, [0, 0.25, 0.5, 0.75, 1.0])
        groups = [
            (
                f"[{e[q]:.3g}, {e[q + 1]:.3g}{')' if q < 3 else ']'}",
                (x >= e[q]) & ((x < e[q + 1]) if q < 3 else (x <= e[4])),
            )
            for q in range(4)
        ]
    counts = [(label, int(sel.sum()), int(f[sel].sum())) for label, sel in groups]
    return [
        {"label": label, "n": n, "failures": k, "rate": k / n, "interval": wilson_interval(k, n)}
        for label, n, k in counts
        if n
    ]


def logistic_fit(x: np.ndarray, failed: np.ndarray) -> dict[str, Any] | None:
    """Logistic regression of failure on standardised unknowns (module docstring).

    Parameters
    ----------
    x : numpy.ndarray, shape (n, k)
        The trials' axis values.
    failed : numpy.ndarray, shape (n,)
        Whether each trial failed.

    Returns
    -------
    dict or None
        ``coef`` (k,) per standard deviation [log-odds], ``se`` (k,), ``z`` (k,),
        ``intercept``; None with fewer failures or successes than :data:`MIN_FAILURES` or
        than unknowns, or an axis that does not vary.
    """
    from scipy.optimize import minimize

    y = np.asarray(failed, dtype=float)
    if min(y.sum(), (1 - y).sum()) < max(MIN_FAILURES, x.shape[1]):
        return None
    sd = x.std(axis=0)
    if np.any(sd == 0):
        return None
    a = np.column_stack([np.ones(len(y)), (x - x.mean(axis=0)) / sd])
    penalty = np.full(a.shape[1], RIDGE)
    penalty[0] = 0.0  # the intercept is not shrunk

    def nll(b: np.ndarray) -> tuple[float, np.ndarray]:
        eta = a @ b
        # log(1 + e^eta) - y eta, and its gradient, computed stably
        value = np.sum(np.logaddexp(0.0, eta) - y * eta) + 0.5 * np.sum(penalty * b * b)
        grad = a.T @ (1.0 / (1.0 + np.exp(-eta)) - y) + penalty * b
        return float(value), grad

    res = minimize(nll, np.zeros(a.shape[1]), jac=True, method="BFGS")
    p = 1.0 / (1.0 + np.exp(-(a @ res.x)))
    info = (a * (p * (1 - p))[:, None]).T @ a + np.diag(penalty)
    se = np.sqrt(np.diag(np.linalg.inv(info)))
    return {"coef": res.x[1:], "se": se[1:], "z": res.x[1:] / se[1:], "intercept": res.x[0]}


def telling_axes(
    columns: Sequence[str],
    fit: dict[str, Any] | None,
    values: dict[str, np.ndarray],
    failed: np.ndarray,
) -> list[str]:
    """The axes ordered by how much they tell about failure.

    Parameters
    ----------
    columns : sequence of str
        The axes.
    fit : dict, optional
        :func:`logistic_fit` (order by |z|).
    values : dict of str to numpy.ndarray
        Each axis's values per trial (without a fit: order by |mean over the failed trials -
        mean over the others| / sd of the axis).
    failed : numpy.ndarray of bool
        Whether each trial failed.

    Returns
    -------
    list of str
        The axes, most telling first.
    """
    if fit is not None:
        order = np.argsort(-np.abs(fit["z"]), kind="stable")
    else:
        f = np.asarray(failed, dtype=bool)
        score = []
        for c in columns:
            x = np.asarray(values[c], dtype=float)
            sd = x.std()
            ok = f.any() and (~f).any() and sd > 0
            score.append(abs(x[f].mean() - x[~f].mean()) / sd if ok else 0.0)
        order = np.argsort(-np.asarray(score), kind="stable")
    return [columns[i] for i in order]


def plot_stands(
    x: np.ndarray,
    y: np.ndarray,
    failure: Sequence[str],
    labels: tuple[str, str],
    title: str,
    path: Path,
) -> None:
    """Every trial over two unknowns: stood (green dot) or how it failed.

    Parameters
    ----------
    x, y : numpy.ndarray
        The two axes' values per trial.
    failure : sequence of str
        :func:`~biobalance.experiments.trials.robot_summary`'s ``failure`` ("" = stood).
    labels : (str, str)
        The axes' names.
    title : str
        The figure's title.
    path : Path
        The PNG.
    """
    plt = pyplot()
    fail = np.array([f or "" for f in failure])
    fig, ax = plt.subplots(figsize=(7.0, 5.5))
    ok = fail == ""
    ax.scatter(x[ok], y[ok], s=10, c="tab:green", alpha=0.5, label=f"stands ({ok.sum()})")
    for label in sorted(set(fail[~ok])):
        sel = fail == label
        marker, colour = _MARKERS.get(label, ("D", "tab:blue"))
        ax.scatter(x[sel], y[sel], s=36, marker=marker, c=colour, label=f"{label} ({sel.sum()})")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize=8, frameon=False)
    save_png(fig, path, dpi=110)
