"""cma's options, shared by both searches (the muscle model's and the actuator twin's).

:data:`SIGMA0` is the step size both start with (times their per-coordinate ``STDS``);
:func:`_cma_options` makes cma quiet, bounded to the search box and stopped by the budget
only (:mod:`biobalance.experiments.tune` explains why).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["SIGMA0"]


SIGMA0 = 0.5


def _cma_options(
    seed: int,
    pop: int,
    bounds: Sequence[tuple[float, float]],
    stds: Sequence[float],
    budget: int,
) -> dict[str, Any]:
    """cma's options for both searches (the muscle model's and the twin's): quiet, bounded,
    stopped by the budget only."""
    return {
        # cma's seed 0 means "from the clock": the user's seed S is passed on as S + 1.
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
