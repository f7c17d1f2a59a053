"""cma, as both searches use it (the muscle model's and the actuator twin's).

:func:`require_cma` is each search's first step: cma imported (or the one-line missing-extra
error) and the budget and seed checked, before any trial runs. :func:`strategy` starts cma's
evolution strategy with :data:`SIGMA0` (times the search's per-coordinate ``STDS``), quiet,
bounded to the search box and stopped by the budget only (:mod:`biobalance.experiments.tune`
explains why). :func:`generations` runs it: whole generations while the budget allows, each
evaluated in one batch, the best so far kept in the active checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import biobalance.experiments.tune.checkpoint as checkpoint
from biobalance.config.errors import InputError
from biobalance.config.extras import require

__all__ = ["SIGMA0", "generations", "require_cma", "strategy"]

P = TypeVar("P")


SIGMA0 = 0.5


def require_cma(budget: int, seed: int) -> Any:
    """cma, once a search's budget and seed are checked.

    Parameters
    ----------
    budget : int
        Gain sets to evaluate (at least 2).
    seed : int
        The search's seed (>= 0).

    Returns
    -------
    module
        ``cma``.

    Raises
    ------
    InputError
        Without cma (the ``pip install`` to run), or for a bad budget or seed.
    """
    cma = require("cma", "sweep", "tune")
    if budget < 2:
        raise InputError("--budget must be at least 2 (gain sets to evaluate)")
    if seed < 0:
        raise InputError("--seed must be >= 0")
    return cma


def strategy(
    cma: Any,
    x0: Sequence[float],
    seed: int,
    pop: int,
    bounds: Sequence[tuple[float, float]],
    stds: Sequence[float],
    budget: int,
) -> Any:
    """cma's evolution strategy for a search: quiet, bounded, stopped by the budget only.

    Parameters
    ----------
    cma : module
        :func:`require_cma`'s module.
    x0 : sequence of float
        The start.
    seed : int
        The user's seed S (cma's seed 0 means "from the clock": S + 1 is passed on).
    pop : int
        Gain sets per generation.
    bounds : sequence of (float, float)
        The search box, per coordinate.
    stds : sequence of float
        Per-coordinate steps, times :data:`SIGMA0`.
    budget : int
        Gain sets to evaluate.

    Returns
    -------
    cma.CMAEvolutionStrategy
        The strategy.
    """
    options = {
        "seed": seed + 1,
        "popsize": pop,
        "bounds": [[b[0] for b in bounds], [b[1] for b in bounds]],
        "CMA_stds": list(stds),
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
        "maxfevals": budget,
        # Only the budget stops the search: failed gain sets can tie (a plateau), which
        # cma's flat-fitness and function-value tolerances would take for convergence.
        "tolfun": 0.0,
        "tolfunhist": 0.0,
        "tolflatfitness": budget,
        "tolstagnation": budget,
        "tolx": 1e-9,
    }
    return cma.CMAEvolutionStrategy(list(x0), SIGMA0, options)


def generations(
    es: Any,
    pop: int,
    budget: int,
    point: Callable[[Sequence[float]], P],
    evaluate: Callable[[list[P]], list[list[dict]]],
    row: Callable[[P, list[dict]], dict],
    best: dict,
    best_runs: list[dict],
    progress: Callable[[int], None] | None = None,
) -> tuple[list[dict], dict, list[dict]]:
    """Run the strategy's generations while a whole one fits in the budget and cma goes on.

    Parameters
    ----------
    es : cma.CMAEvolutionStrategy
        :func:`strategy`'s strategy.
    pop : int
        Gain sets per generation.
    budget : int
        Gain sets to evaluate.
    point : callable
        ``point(x)``: the gain set of a point of the search space.
    evaluate : callable
        ``evaluate(points)``: per gain set, its summaries in IC order.
    row : callable
        ``row(point, summaries)``: the gain set's history row after ``evaluation`` and
        ``generation``; it holds ``cost``, the value cma minimises.
    best : dict
        The starting candidate's record (its ``cost`` among its keys); a better row replaces
        it with the same keys, so a search that finds nothing better reports the start.
    best_runs : list of dict
        The starting candidate's summaries.
    progress : callable, optional
        ``progress(n)`` with the gain sets just evaluated, once per generation.

    Returns
    -------
    history : list of dict
        Every evaluated gain set's row: ``evaluation`` (from 1), ``generation`` (from 1),
        then ``row``'s keys.
    best : dict
        The record of the least cost (the start unless a row costs less).
    best_runs : list of dict
        Its summaries.
    """
    history: list[dict] = []
    if (cp := checkpoint.active()) is not None:
        cp.best = {**best, "evaluations": 0}  # what an interrupt reports
    while len(history) + pop <= budget and not es.stop():
        xs = es.ask()
        points = [point(x) for x in xs]
        costs = []
        for g, summaries in zip(points, evaluate(points), strict=True):
            r = {"evaluation": len(history) + 1, "generation": es.countiter + 1}
            r.update(row(g, summaries))
            history.append(r)
            costs.append(r["cost"])
            if r["cost"] < best["cost"]:
                best, best_runs = {k: r[k] for k in best}, summaries
        if (cp := checkpoint.active()) is not None:
            cp.best = {**best, "evaluations": len(history)}
        es.tell(xs, costs)
        if progress is not None:
            progress(len(points))
    return history, best, best_runs
