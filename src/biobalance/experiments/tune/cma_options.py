"""cma, as both searches use it (the muscle model's and the actuator twin's).

:func:`require_cma` is each search's first step: cma imported (or the one-line missing-extra
error) and the budget and seed checked, before any trial runs. :func:`strategy` starts cma's
evolution strategy with :data:`SIGMA0` (times the search's per-coordinate ``STDS``), quiet,
bounded to the search box and stopped by the budget only (:mod:`biobalance.experiments.tune`
explains why).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from biobalance.config.errors import InputError
from biobalance.config.extras import require

__all__ = ["SIGMA0", "require_cma", "strategy"]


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
