"""Robustness margins of a gain set: per gain and direction, the largest factor by which it
can be multiplied (up) or divided (down) with every initial condition still swaying,
found by bisection on a log scale in [1, :data:`MARGIN_MAX`].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.tune.gains import GAIN_NAMES, Gains, evaluate

__all__ = ["MARGIN_MAX", "MARGIN_STEPS", "margins", "n_margin_evaluations"]


MARGIN_MAX = 10.0
MARGIN_STEPS = 7  # bisection steps: factor resolution MARGIN_MAX ** (1 / 2**7) ~ 1.8 %


def margins(
    base: Params,
    robot: Robot,
    gains: Gains,
    ics: Sequence[float],
    steps: int = MARGIN_STEPS,
    factor_max: float = MARGIN_MAX,
    threads: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per gain and direction, the largest verified factor with every IC swaying.

    The six searches (3 gains x up/down) run in lockstep, one batch per bisection step:
    first the edge ``factor_max``; if it fails, ``steps`` bisections of ln(factor) between
    the last factor that swayed and the first that did not.

    Parameters
    ----------
    base, robot
        As for :func:`evaluate`.
    gains : Gains
        The gain set whose margins are sought.
    ics : sequence of float
        The initial ankle angles [rad].
    steps : int
        Bisection steps.
    factor_max : float
        The largest factor tried.
    threads : int, optional
        Threads of the batch engine.
    progress : callable, optional
        ``progress(n)`` with the gain sets just evaluated.

    Returns
    -------
    dict
        Per gain name, ``up`` and ``down``: ``factor`` (the largest that swayed),
        ``at_limit`` (``factor_max`` itself swayed), ``fails_at_factor`` and
        ``first_failing_ic`` (the IC that failed first at the boundary).
    """
    searches = [(name, sign) for name in GAIN_NAMES for sign in (+1, -1)]
    lo = {k: 0.0 for k in searches}  # ln factor known to sway
    hi = {k: math.log(factor_max) for k in searches}  # ln factor to test / known to fail
    failed_at: dict[tuple, str | None] = {k: None for k in searches}
    edge_ok: dict[tuple, bool] = {}

    def all_sway(summaries: Sequence[dict]) -> tuple[bool, str | None]:
        for ic, s in zip(ics, summaries, strict=True):
            if s.get("outcome") != "sway":
                return False, f"{ic:+.3f} ({s.get('outcome')})"
        return True, None

    def tried(which: Sequence[tuple], where: dict) -> list[tuple[tuple, bool, str | None]]:
        """(search, all sway?, the IC that failed) of each search at its ln factor ``where``."""
        scaled = [gains.scaled(name, math.exp(sign * where[(name, sign)])) for name, sign in which]
        results = evaluate(base, robot, scaled, ics, threads)
        if progress is not None:
            progress(len(which))
        return [(k, *all_sway(res)) for k, res in zip(which, results, strict=True)]

    for k, ok, why in tried(searches, hi):
        edge_ok[k] = ok
        if ok:
            lo[k] = hi[k]
        else:
            failed_at[k] = why
    open_ = [k for k in searches if not edge_ok[k]]
    for _ in range(steps):
        if not open_:
            break
        mid = {k: 0.5 * (lo[k] + hi[k]) for k in open_}
        for k, ok, why in tried(open_, mid):
            if ok:
                lo[k] = mid[k]
            else:
                hi[k] = mid[k]
                failed_at[k] = why
    out: dict[str, dict[str, Any]] = {}
    for name in GAIN_NAMES:
        entry: dict[str, Any] = {}
        for sign, label in ((+1, "up"), (-1, "down")):
            k = (name, sign)
            entry[label] = {
                "factor": math.exp(lo[k]),
                "at_limit": edge_ok[k],  # the edge factor_max itself still swayed
                "fails_at_factor": None if edge_ok[k] else math.exp(hi[k]),
                "first_failing_ic": failed_at[k],
            }
        out[name] = entry
    return out


def n_margin_evaluations(steps: int = MARGIN_STEPS) -> int:
    """The most gain sets :func:`margins` evaluates.

    Parameters
    ----------
    steps : int
        Bisection steps.

    Returns
    -------
    int
        6 searches x (the edge + ``steps``).
    """
    return 6 * (1 + steps)
