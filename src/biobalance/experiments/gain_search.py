"""A documented, reproducible search for one gain set that sways from all four of the paper's
initial conditions (Section 3.3: "a single set of gains was desired ...").

Search space: a fixed grid (below) over the ankle and knee proportional gains and the
derivative ratio Kd/Kp; the hip gain stays 0 as in the paper. Every point runs the four
initial conditions; a point qualifies when all four end in outcome ``sway`` (a sustained
oscillation, :mod:`biobalance.analysis.outcome`; ``decaying`` or ``growing`` do not count).
Among qualifying points the cost is the distance of the steady sway to the one the paper
reports, "from about 0.25 degrees to 1 degree and back" (Section 5), averaged over the four runs:

    cost = mean_ic( |ankle_min_deg - 0.25| + |ankle_max_deg - 1.0| )

Ties (to 1e-9) go to the point closest to the paper's gains in log-gain distance. The grid
is deterministic, so the result depends only on the robot and the other parameters.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_ICS_RAD, PAPER_SWAY_DEG
from biobalance.experiments.trials import run_trials
from biobalance.experiments.tune.gains import Gains, ic_trial

__all__ = ["GRID", "grid_points", "search"]

# The axes. On ankle 12.5-185, knee 20-185 and Kd/Kp 0.2-0.75 alone the optimum sits on two
# edges (the lowest ankle gain and the lowest ratio), so the axes reach below them (ankle
# 6.25, Kd/Kp 0.1 and 0.15, knee 10), and the report says on which edge, if any, the optimum
# still sits and how much the cost changes towards it (``markdown``). ``reproduce`` runs it on
# the batch engine (960 runs).
GRID = {
    "kp_ankle": (6.25, 12.5, 25.0, 50.0, 100.0, 185.0),
    "kp_knee": (10.0, 20.0, 50.0, 100.0, 185.0),
    "kd_over_kp": (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.75),
}


def _row(
    p: Params, point: Gains, ics: Sequence[float], summaries: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """A point's row of the search table from its runs' summaries (:func:`search`)."""
    qualifies = all(s["outcome"] == "sway" for s in summaries)
    lo, hi = PAPER_SWAY_DEG
    cost = (
        sum(abs(s["ankle_min_deg"] - lo) + abs(s["ankle_max_deg"] - hi) for s in summaries)
        / len(summaries)
        if qualifies
        else math.inf
    )
    paper = p.controller
    distance = math.dist(
        [math.log(g) for g in (point.kp_ankle, point.kp_knee, point.kd_over_kp)],
        [math.log(max(g, 1e-9)) for g in (paper.kp[0], paper.kp[1], paper.kd_over_kp)],
    )
    row: dict[str, Any] = {
        **point.__dict__,
        "all_sway": qualifies,
        "cost": cost,
        "log_distance_to_paper": distance,
    }
    for ic, s in zip(ics, summaries, strict=True):
        row[f"outcome_{ic:+.2f}"] = s["outcome"]
    return row


def grid_points(grid: dict[str, Sequence[float]] = GRID) -> list[Gains]:
    """Every point of ``grid``.

    Parameters
    ----------
    grid : dict
        ``kp_ankle``, ``kp_knee``, ``kd_over_kp``: the values of each axis.

    Returns
    -------
    list of Gains
        Their product, the ankle gain varying slowest, the derivative ratio fastest.
    """
    return [
        Gains(a, k, d)
        for a, k, d in itertools.product(grid["kp_ankle"], grid["kp_knee"], grid["kd_over_kp"])
    ]


def search(
    p: Params,
    robot: Robot,
    grid: dict[str, Sequence[float]] = GRID,
    progress: Callable[[], None] | None = None,
) -> tuple[Gains | None, list[dict]]:
    """Evaluate every point of the grid and pick the best qualifying one.

    Parameters
    ----------
    p : Params
        The parameters the gains replace.
    robot : Robot
        The robot file.
    grid : dict
        The axes (:func:`grid_points`).
    progress : callable, optional
        Called once per evaluated point. Every point's runs go to the batch engine
        (:func:`~biobalance.experiments.trials.run_trials`) in one call: it keeps every core
        busy.

    Returns
    -------
    best : Gains or None
        The qualifying point of least cost (ties to 1e-9 to the one closest to the paper's
        gains), None if no point qualifies.
    rows : list of dict
        Every point's row of the search table, in grid order: the gains, ``all_sway`` (every
        run ends in ``sway``), ``cost`` [deg] (inf unless all sway), ``log_distance_to_paper``,
        and ``outcome_<+0.01>`` per initial condition.
    """
    points = grid_points(grid)
    ics = PAPER_ICS_RAD
    trials = [ic_trial(point, ic) for point in points for ic in ics]
    done = [0]  # points reported so far

    def tick(n_trials: int) -> None:
        while progress is not None and done[0] < n_trials // len(ics):
            done[0] += 1
            progress()

    summaries = run_trials(p, robot, trials, engine="batch", progress=tick)
    rows = [
        _row(p, point, ics, summaries[k * len(ics) : (k + 1) * len(ics)])
        for k, point in enumerate(points)
    ]
    best = min(
        (r for r in rows if r["all_sway"]),
        key=lambda r: (round(r["cost"], 9), r["log_distance_to_paper"]),
        default=None,
    )
    if best is None:
        return None, rows
    return Gains(best["kp_ankle"], best["kp_knee"], best["kd_over_kp"]), rows
