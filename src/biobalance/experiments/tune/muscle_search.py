"""The CMA-ES search on the muscle model: :func:`tune` from the paper's gains, then the
margins of the best gain set; :func:`population` and :func:`n_evaluations` (the progress
bar's total).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.experiments.tune.cma_options import generations, require_cma, strategy
from biobalance.experiments.tune.cost import (
    PENALTY,
    SWAY_TERM_CAP,
    cost,
    mean_active_tension,
    reference_tension,
)
from biobalance.experiments.tune.gains import BOUNDS, STDS, Gains, evaluate
from biobalance.experiments.tune.margins import (
    MARGIN_MAX,
    MARGIN_STEPS,
    margins,
    n_margin_evaluations,
)

__all__ = ["n_evaluations", "population", "tune"]


def _row(g: Gains, summaries: Sequence[dict], ics: Sequence[float], c: float, n: int) -> dict:
    return {
        **asdict(g),
        "cost": c,
        "n_sway": n,
        "outcomes": {f"{ic:+.3f}": s.get("outcome") for ic, s in zip(ics, summaries, strict=True)},
    }


def population(budget: int, popsize: int | None = None) -> int:
    """The CMA-ES population :func:`tune` uses.

    Parameters
    ----------
    budget : int
        Gain sets CMA-ES may evaluate.
    popsize : int, optional
        The population asked for (default 7).

    Returns
    -------
    int
        ``popsize`` (or 7) clipped to [2, budget].
    """
    default_pop = 4 + int(3 * math.log(3))  # CMA-ES's default for 3 dimensions
    return max(2, min(popsize or default_pop, budget))


def n_evaluations(budget: int, popsize: int | None = None, steps: int = MARGIN_STEPS) -> int:
    """The most gain sets :func:`tune` evaluates: the progress bar's total.

    CMA-ES runs whole generations only, so a budget that is not a multiple of the population
    leaves its remainder unevaluated (and uncounted).

    Parameters
    ----------
    budget : int
        Gain sets CMA-ES may evaluate.
    popsize : int, optional
        The population asked for.
    steps : int
        Bisection steps of :func:`margins`.

    Returns
    -------
    int
        1 (the paper's gains) + whole generations + :func:`n_margin_evaluations`.
    """
    pop = population(budget, popsize)
    return 1 + pop * (budget // pop) + n_margin_evaluations(steps)


def tune(
    base: Params,
    robot: Robot,
    extra_ics: Sequence[float] = (),
    budget: int = 120,
    seed: int = 0,
    popsize: int | None = None,
    margin_steps: int = MARGIN_STEPS,
    margin_max: float = MARGIN_MAX,
    threads: int | None = None,
    progress: Callable[[int], None] | None = None,
    total: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run CMA-ES from the paper's gains, then the margins of the best gain set.

    The paper's gains are a candidate too: where no evaluated set costs less, they are the
    result (``best_evaluation`` 0), so the tuned gains never do worse than the start.

    Parameters
    ----------
    base : Params
        The parameters every trial starts from (its ``simulation.duration_s`` per run).
    robot : Robot
        The robot.
    extra_ics : sequence of float
        Initial ankle angles [rad] beside the paper's four.
    budget : int
        Gain sets CMA-ES may evaluate (whole generations, never more), at least 2.
    seed : int
        The random seed, >= 0 (the same seed gives the same history).
    popsize : int, optional
        The CMA-ES population (default 7, at most ``budget``).
    margin_steps : int
        Bisection steps of :func:`margins`.
    margin_max : float
        The largest factor :func:`margins` tries.
    threads : int, optional
        Threads of the batch engine.
    progress : callable, optional
        ``progress(n)`` with the number of gain sets just evaluated.
    total : callable, optional
        ``total(n)`` whenever the number of gain sets the run will evaluate changes (it
        starts at :func:`n_evaluations`; the margins are skipped where the best set does not
        sway from every IC, and end early once every search has converged), so a progress bar
        never counts evaluations that are skipped.

    Returns
    -------
    dict
        The result record (what ``tune.json`` holds).

    Raises
    ------
    InputError
        Without the cma package, or for a bad budget or seed.
    """
    cma = require_cma(budget, seed)
    ics = [*PAPER_ICS_RAD, *extra_ics]
    duration = base.simulation.duration_s

    paper = Gains.paper()
    paper_runs = evaluate(base, robot, [paper], ics, threads)[0]
    if progress is not None:
        progress(1)
    f_ref = reference_tension(paper_runs)
    paper_cost, paper_n = cost(paper_runs, f_ref, duration)

    pop = population(budget, popsize)
    planned = n_evaluations(budget, popsize, margin_steps)
    done = 0

    def retotal(n: int) -> None:
        nonlocal planned
        if total is not None and n != planned:
            total(n)
        planned = n

    def counted(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(n)

    def row(g: Gains, summaries: list[dict]) -> dict:
        return _row(g, summaries, ics, *cost(summaries, f_ref, duration))

    es = strategy(cma, paper.x(), seed, pop, BOUNDS, STDS, budget)
    # The starting point is a candidate: a search that finds nothing better reports the
    # paper's gains (evaluation 0), never gains worse than where it started.
    start = {"evaluation": 0, "generation": 0, **_row(paper, paper_runs, ics, paper_cost, paper_n)}
    history, best, best_runs = generations(
        es,
        pop,
        budget,
        Gains.from_x,
        lambda points: evaluate(base, robot, points, ics, threads),
        row,
        start,
        paper_runs,
        counted,
    )
    # cma may stop before the budget; what is left of it is never evaluated
    retotal(done + n_margin_evaluations(margin_steps))
    best_gains = Gains(best["kp_ankle"], best["kp_knee"], best["kd_over_kp"])
    qualifies = best["n_sway"] == len(ics)
    if not qualifies:
        retotal(done)  # no margins: the best set does not sway from every IC
    margin = (
        margins(base, robot, best_gains, ics, margin_steps, margin_max, threads, counted)
        if qualifies
        else None
    )
    retotal(done)  # the margins' searches may all converge before their last step
    return {
        "best": {**asdict(best_gains), "kp_hip": 0.0, "cost": best["cost"]},
        "all_sway": qualifies,
        "best_evaluation": best["evaluation"],
        "ics_rad": ics,
        "extra_ics_rad": list(extra_ics),
        "seed": seed,
        "budget": budget,
        "popsize": pop,
        "evaluations": len(history),
        "duration_s": duration,
        "reference_tension_N": f_ref,
        "cost_definition": (
            f"{PENALTY:g} * sum_(ICs not sway) miss + mean_(ICs sway) min({SWAY_TERM_CAP:g}, "
            "F/F_ref + |ankle_min_deg - 0.25| + |ankle_max_deg - 1.0|), F = mean active "
            "tension over the metric window [N], F_ref = the paper's gains' F; miss = "
            "3 - t_end/duration for a fall, 2 - min(1, ankle range / 0.75 deg) if settled or "
            "decaying"
        ),
        "paper": {**asdict(paper), "kp_hip": 0.0, "cost": paper_cost, "n_sway": paper_n},
        "runs": {
            "tuned": [_ic_row(ic, s) for ic, s in zip(ics, best_runs, strict=True)],
            "paper": [_ic_row(ic, s) for ic, s in zip(ics, paper_runs, strict=True)],
        },
        "margins": margin,
        "margin_search": {"factor_max": margin_max, "bisection_steps": margin_steps},
        "history": history,
    }


def _ic_row(ic: float, s: dict) -> dict:
    keys = (
        "outcome",
        "t_end_s",
        "ankle_min_deg",
        "ankle_max_deg",
        "ankle_mean_deg",
        "sway_period_s",
        "peak_abs_tau_ankle",
        "active_tension_time_Ns",
        "active_positive_work_J",
    )
    row = {"ic_rad": ic, **{k: s.get(k) for k in keys}}
    row["mean_active_tension_N"] = mean_active_tension(s)
    return row
