"""CMA-ES tuning of the controller's gains: one set that sways from every initial condition
(the paper's four, Section 3.3, plus any extra), at the least effort (docs/sweep.md).

Search space: x = (ln Kp_ankle, ln Kp_knee, Kd/Kp); the hip gain stays 0 as in the paper.
The search starts at the paper's gains (185, 185, 0.75) with step sizes (1, 1, 0.6) x
``cma_options.SIGMA0`` = (0.5, 0.5, 0.3), inside the box ``BOUNDS``.

Cost of a gain set g over the initial conditions I (ankle angles, knee, hip and velocities
zero), each run for ``simulation.duration_s``:

    cost(g) = PENALTY * sum_{i not sway} miss_i
              + mean_{i sway} min(5, F_i / F_ref + |ankle_min_i - 0.25| + |ankle_max_i - 1.0|)

- ``F_i`` = active_tension_time_Ns / (t_end - window_start): the mean total active muscle
  tension over the metric window [N] (the effort proxy of ``analysis.outcome.effort``);
  ``F_ref`` the same averaged over the ICs with the paper's gains (those that stay up), so
  the first term is 1 for effort equal to the paper's;
- the second and third terms [deg]: how far the sway's range is from the paper's band, "from
  about 0.25 degrees to 1 degree and back" (Section 5), as in ``experiments.gain_search``;
- ``PENALTY`` = 10 per initial condition that does not sway, times miss_i in [1, 3], which
  grades the failure so that CMA-ES sees a slope rather than a plateau: for a fall (or
  divergence) 3 - t_end / duration in [2, 3] (earlier is worse, and a fall never cheaper
  than a run that stood); for ``settled`` or ``decaying``
  2 - min(1, (ankle_max - ankle_min) / 0.75 deg) in [1, 2] (the less the ankle still moved
  in the window, against the paper's 0.75 deg of sway, the worse).

Each IC's sway term is capped at ``cost.SWAY_TERM_CAP`` = 5, so any gain set that sways
everywhere (cost <= 5) costs less than any that does not (cost >= 10). ``--budget N`` is
the number of gain sets CMA-ES evaluates (whole generations of ``popsize``, never more than
N), besides the paper's reference. Deterministic for a seed.

Robustness margin of the result: for each gain alone, the largest factor by which it can be
multiplied (up) or divided (down) with every IC still swaying, found by bisection on a log
scale in [1, ``margins.MARGIN_MAX``]; ">= MARGIN_MAX" when the edge itself still sways.

Modules: :mod:`~biobalance.experiments.tune.gains` (the muscle model's search space,
:class:`Gains`, :func:`~biobalance.experiments.tune.gains.evaluate`),
:mod:`~biobalance.experiments.tune.cost` (the cost above),
:mod:`~biobalance.experiments.tune.margins` (the robustness margins),
:mod:`~biobalance.experiments.tune.cma_options` (cma's options and its generation loop,
shared by both searches), :mod:`~biobalance.experiments.tune.muscle_search` (:func:`tune`),
:mod:`~biobalance.experiments.tune.twin_search` (the search on the actuator twin,
:func:`tune_robot`, its target and cost) and :mod:`~biobalance.experiments.tune.report`
(``tune.json`` and ``report.md``, :func:`write_tune`). Every name in ``__all__`` is
importable from ``biobalance.experiments.tune`` itself.
"""

from __future__ import annotations

from biobalance.experiments.tune.cost import PENALTY, cost
from biobalance.experiments.tune.gains import BOUNDS, Gains
from biobalance.experiments.tune.muscle_search import n_evaluations, tune
from biobalance.experiments.tune.report import report_markdown, write_tune
from biobalance.experiments.tune.twin_search import (
    FALL_MISS,
    LIFT_MISS,
    RobotGains,
    evaluate_robot,
    robot_cost,
    robot_ic_cost,
    tune_robot,
)

__all__ = [
    "BOUNDS",
    "FALL_MISS",
    "LIFT_MISS",
    "PENALTY",
    "Gains",
    "RobotGains",
    "cost",
    "evaluate_robot",
    "n_evaluations",
    "report_markdown",
    "robot_cost",
    "robot_ic_cost",
    "tune",
    "tune_robot",
    "write_tune",
]
