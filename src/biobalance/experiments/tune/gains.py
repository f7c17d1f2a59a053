"""The muscle model's search space: a gain set, its search point, its trials.

:class:`Gains` is one point of the search: x = (ln Kp_ankle, ln Kp_knee, Kd/Kp), the hip
gain 0, inside the box :data:`BOUNDS`, with per-coordinate steps :data:`STDS` (times
:data:`~biobalance.experiments.tune.cma_options.SIGMA0`). :func:`evaluate` runs gain sets at
the initial conditions in one batch of the one trial runner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import biobalance.experiments.tune.checkpoint as checkpoint
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_GAINS, ic_updates
from biobalance.experiments.trials import run_trials

__all__ = ["BOUNDS", "GAIN_NAMES", "STDS", "Gains", "evaluate", "ic_trial"]


STDS = (1.0, 1.0, 0.6)  # per coordinate, times SIGMA0: factor e^0.5 on a gain, 0.3 on Kd/Kp
BOUNDS = ((math.log(1.0), math.log(1000.0)), (math.log(1.0), math.log(1000.0)), (0.01, 3.0))


GAIN_NAMES = ("kp_ankle", "kp_knee", "kd_over_kp")


@dataclass(frozen=True)
class Gains:
    """One gain set: Kp = diag(kp_ankle, kp_knee, 0), Kd = kd_over_kp x Kp (a point of the
    CMA-ES search and of the grid search, :mod:`biobalance.experiments.gain_search`).

    Attributes
    ----------
    kp_ankle, kp_knee : float
        Proportional gains of the ankle and the knee [rad of command per rad] (SPEC 2); the
        hip gain is 0.
    kd_over_kp : float
        The derivative ratio Kd/Kp [s].
    """

    kp_ankle: float
    kp_knee: float
    kd_over_kp: float

    @classmethod
    def paper(cls) -> Gains:
        """The paper's gains [paper App. A].

        Returns
        -------
        Gains
            Kp = (185, 185), Kd/Kp = 0.75 (:data:`biobalance.experiments.paper.PAPER_GAINS`).
        """
        return cls(
            PAPER_GAINS["kp_ankle"], PAPER_GAINS["kp_knee"], PAPER_GAINS["controller.kd_over_kp"]
        )

    @classmethod
    def from_x(cls, x: Sequence[float]) -> Gains:
        """The gains of a point of the search space.

        Parameters
        ----------
        x : sequence of float
            (ln Kp_ankle, ln Kp_knee, Kd/Kp).

        Returns
        -------
        Gains
            The point's gains.
        """
        return cls(float(math.exp(x[0])), float(math.exp(x[1])), float(x[2]))

    def x(self) -> list[float]:
        """The point in the search space.

        Returns
        -------
        list of float
            (ln Kp_ankle, ln Kp_knee, Kd/Kp).
        """
        return [math.log(self.kp_ankle), math.log(self.kp_knee), self.kd_over_kp]

    def scaled(self, name: str, factor: float) -> Gains:
        """These gains with one multiplied by a factor.

        Parameters
        ----------
        name : {"kp_ankle", "kp_knee", "kd_over_kp"}
            The gain.
        factor : float
            Its multiplier.

        Returns
        -------
        Gains
            The scaled set.
        """
        d = asdict(self)
        d[name] *= factor
        return Gains(**d)

    def updates(self) -> dict[str, Any]:
        """The gains as parameter updates.

        Returns
        -------
        dict
            ``controller.kp`` (hip 0) and ``controller.kd_over_kp``.
        """
        return {
            "controller.kp": [self.kp_ankle, self.kp_knee, 0.0],
            "controller.kd_over_kp": self.kd_over_kp,
        }

    def __str__(self) -> str:
        """``Kp = diag(12.5, 185, 0), Kd = 0.2 Kp``: the gain set as the paper writes one."""
        return f"Kp = diag({self.kp_ankle:g}, {self.kp_knee:g}, 0), Kd = {self.kd_over_kp:g} Kp"


def ic_trial(gains: Gains, ic: float) -> dict[str, Any]:
    """One trial: a gain set from the paper's initial condition at ankle angle ``ic``.

    Parameters
    ----------
    gains : Gains
        The gains.
    ic : float
        The initial ankle angle [rad]; knee, hip and velocities 0.

    Returns
    -------
    dict
        The trial's parameter updates.
    """
    return {**gains.updates(), **ic_updates(ic)}


def evaluate(
    base: Params,
    robot: Robot,
    points: Sequence[Gains],
    ics: Sequence[float],
    threads: int | None = None,
) -> list[list[dict]]:
    """Every point at every IC, in one batch of the one trial runner (engine ``"batch"``).

    Parameters
    ----------
    base : Params
        The parameters the gains and the initial condition are applied to.
    robot : Robot
        The robot the trials run on.
    points : sequence of Gains
        The gain sets.
    ics : sequence of float
        The initial ankle angles [rad].
    threads : int, optional
        Threads of the batch engine (default: the cores available).

    Returns
    -------
    list of list of dict
        Per point, its summaries in IC order.
    """
    trials = [ic_trial(g, ic) for g in points for ic in ics]
    cp = checkpoint.active()
    if cp is None:
        flat = run_trials(base, robot, trials, engine="batch", threads=threads) if trials else []
    else:  # a tune's checkpoint: run what it does not hold yet, keep it before using it
        keys = [cp.key(base, robot, t) for t in trials]
        todo = [i for i, k in enumerate(keys) if cp.get(k) is None]
        ran = (
            run_trials(base, robot, [trials[i] for i in todo], engine="batch", threads=threads)
            if todo
            else []
        )
        cp.add([(keys[i], s) for i, s in zip(todo, ran, strict=True)])
        flat = [cp.get(k) for k in keys]
    n = len(ics)
    return [flat[k * n : (k + 1) * n] for k in range(len(points))]
