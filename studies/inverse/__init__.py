"""Inverse reproduction: is there a plausible robot on which the paper's *own* gains
(Kp = diag(185, 185, 0), Kd = 0.75 Kp [paper App. A]) give its Figs. 10-13?

The paper gives no masses, centres of mass or inertias (they came from its CAD model [paper
2.1.1]); the default robot is an estimate. This module searches those unknowns and judges each
candidate robot by the paper's own descriptions (:func:`judge`, the criteria of
:data:`CRITERIA`), with the batch engine (``experiments.trials.run_trials(engine="batch")``):

- link masses (``mass_scale.<link>``, which scales the link's inertia with it) and the trunk's
  inertia (``inertia_scale.trunk``), a Latin hypercube over :data:`SCALE_RANGES`;
- the trunk's centre of mass (height above the hip axis and forward offset), the grid
  :data:`TRUNK_COM_HEIGHT_SCALES` x :data:`TRUNK_COM_X_M`, each a copy of the robot file with
  that ``<inertial pos>`` (:func:`robot_variant`);
- kept only when the moving mass lies in :data:`PLAUSIBLE_MASS_KG`, what 20 hobby servos and a
  light frame weigh.

And the solver: the paper ran Simulink, whose default solver is the variable-step ode45
(Dormand-Prince, relative tolerance 1e-3). :func:`continuous_run` integrates the whole loop
(plant, Eq. 4-5 controller, Eqs. 1-3 muscles, all continuous, no 1 kHz sampling) with scipy's
``solve_ivp(method="RK45")`` at those tolerances, the plant's accelerations from MuJoCo
(``mj_forward``); it is compared with the fixed-step, sampled loop the project runs.

``inverse(p, robot, out)`` writes ``out/inverse.csv`` (one row per candidate),
``out/inverse.json`` (the verdict, the best candidates, the solver comparison),
``out/inverse_candidates.png`` and ``out/inverse_solver.png``; the command also writes
``out/inverse.md`` (:func:`report`). From the repository's root (docs/reproduce.md):

    python -m studies.inverse --out results/inverse

Modules: :mod:`~studies.inverse.candidates` (the unknowns, the variants),
:mod:`~studies.inverse.criteria` (the paper's descriptions, :func:`judge`),
:mod:`~studies.inverse.solver` (the continuous loop, RK45),
:mod:`~studies.inverse.search` (:func:`inverse`) and :mod:`~studies.inverse.report`
(``inverse.md``).
"""

from __future__ import annotations

from studies.inverse.candidates import (
    LINKS,
    PLAUSIBLE_MASS_KG,
    SCALE_RANGES,
    TRUNK_COM_HEIGHT_SCALES,
    TRUNK_COM_X_M,
    robot_variant,
)
from studies.inverse.criteria import (
    BAND_TOLERANCE_DEG,
    CRITERIA,
    DISTINCT_EQUILIBRIA_DEG,
    TALLER_RATIO,
    judge,
)
from studies.inverse.report import report
from studies.inverse.search import inverse
from studies.inverse.solver import continuous_run

__all__ = [
    "BAND_TOLERANCE_DEG",
    "CRITERIA",
    "DISTINCT_EQUILIBRIA_DEG",
    "LINKS",
    "PLAUSIBLE_MASS_KG",
    "SCALE_RANGES",
    "TALLER_RATIO",
    "TRUNK_COM_HEIGHT_SCALES",
    "TRUNK_COM_X_M",
    "continuous_run",
    "inverse",
    "judge",
    "report",
    "robot_variant",
]
