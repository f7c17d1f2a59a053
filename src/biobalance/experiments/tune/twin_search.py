"""The CMA-ES search on the actuator twin (``mode`` "robot", docs/sweep.md): the
equilibrium realisation's gains (:class:`RobotGains`), their cost against the robot's target
(:func:`robot_ic_cost`, :func:`robot_cost`, defined in the comment above
:data:`ROBOT_ANKLE_DEG`), their runs on the twin (:func:`evaluate_robot`) and the search
(:func:`tune_robot`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

import biobalance.experiments.tune.checkpoint as checkpoint
from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_ICS_RAD, ic_updates
from biobalance.experiments.trials import default_threads, robot_output, run_trials
from biobalance.experiments.tune.cma_options import generations, require_cma, strategy

__all__ = [
    "FALL_MISS",
    "LIFT_MISS",
    "ROBOT_ANKLE_DEG",
    "ROBOT_BOUNDS",
    "ROBOT_GAIN_NAMES",
    "ROBOT_STDS",
    "RobotGains",
    "evaluate_robot",
    "robot_cost",
    "robot_ic_cost",
    "tune_robot",
]


# --- tuning on the actuator twin -------------------------------------------------------------
#
# The robot's target (docs/sweep.md, "On the robot"): from +-0.01 and +-0.02 rad the robot
# stays up for the whole run, its feet never lift or slip, its ankle stays within
# +-ROBOT_ANKLE_DEG. Search space: x = (ln Kp_ankle, ln Kd/Kp) of the equilibrium realisation
# (knee and hip left to the springs, docs/realisations.md), starting at the gains the run
# starts from (the shipped ones). Cost over the initial conditions, failures graded so that
# CMA-ES sees a slope:
#
#     cost = sum_(ICs failed) miss + mean_(ICs feet down) (max|ankle| + rms_late) / limit
#     miss = 20 + 10 (1 - t_end / T)            fell (earlier is worse)
#            10 + 10 (1 - t_event / T)          feet lifted or slid at t_event
#
# A set that meets the target everywhere costs at most ~2 (each term <= 1 + rms / limit);
# one whose ankle passes the limit with the feet down costs more, continuously; any lift or
# slip costs >= 10, any fall >= 20.

ROBOT_ANKLE_DEG = 2.0  # the target's ankle bound: within +-2 deg
# Kp_ankle up to 20: the compliant profile (springs below m g h) needs Kp of a few to stand
ROBOT_BOUNDS = ((math.log(0.005), math.log(20.0)), (math.log(0.05), math.log(10.0)))
ROBOT_STDS = (1.0, 1.0)  # x SIGMA0: a factor e^0.5 on each gain
ROBOT_GAIN_NAMES = ("kp_ankle", "kd_over_kp")
LIFT_MISS = 10.0
FALL_MISS = 20.0


@dataclass(frozen=True)
class RobotGains:
    """The equilibrium realisation's gains: ankle Kp [rad of command per rad] and Kd/Kp [s];
    knee and hip Kp 0 (the springs hold them)."""

    kp_ankle: float
    kd_over_kp: float

    @classmethod
    def from_x(cls, x: Sequence[float]) -> RobotGains:
        """The gains of a search point.

        Parameters
        ----------
        x : sequence of float
            (ln Kp_ankle, ln Kd/Kp).

        Returns
        -------
        RobotGains
        """
        return cls(float(math.exp(x[0])), float(math.exp(x[1])))

    def x(self) -> list[float]:
        """The search point.

        Returns
        -------
        list of float
            (ln Kp_ankle, ln Kd/Kp).
        """
        return [math.log(self.kp_ankle), math.log(self.kd_over_kp)]

    def updates(self) -> dict[str, Any]:
        """The gains as parameter updates.

        Returns
        -------
        dict
            ``controller.kp`` (knee, hip 0) and ``controller.kd_over_kp``.
        """
        return {
            "controller.kp": [self.kp_ankle, 0.0, 0.0],
            "controller.kd_over_kp": self.kd_over_kp,
        }


def robot_ic_cost(
    s: dict, duration: float, limit_deg: float = ROBOT_ANKLE_DEG
) -> tuple[float, bool, bool]:
    """One initial condition's share of the robot cost (comment above :data:`ROBOT_ANKLE_DEG`).

    Parameters
    ----------
    s : dict
        The run's :func:`~biobalance.experiments.trials.robot_summary`.
    duration : float
        ``simulation.duration_s`` [s].
    limit_deg : float
        The ankle limit [deg].

    Returns
    -------
    cost : float
        The miss (failed) or the sway term (feet down).
    feet_down : bool
        Not fallen, feet neither lifted nor slid (the sway term applies).
    met : bool
        Also |ankle| <= ``limit_deg`` over the whole run: the target.
    """
    if s.get("fell") or s.get("ankle_abs_max_deg") is None:
        return (
            FALL_MISS + 10.0 * (1.0 - min(1.0, (s.get("t_end_s") or 0.0) / duration)),
            False,
            False,
        )
    events = [t for t in (s.get("feet_lifted_at_s"), s.get("feet_slipped_at_s")) if t is not None]
    if events:
        return LIFT_MISS + 10.0 * (1.0 - min(1.0, min(events) / duration)), False, False
    term = (s["ankle_abs_max_deg"] + (s.get("ankle_rms_late_deg") or 0.0)) / limit_deg
    return term, True, s["ankle_abs_max_deg"] <= limit_deg


def robot_cost(
    summaries: Sequence[dict], duration: float, limit_deg: float = ROBOT_ANKLE_DEG
) -> tuple[float, int]:
    """The robot cost of one gain set over its initial conditions.

    Parameters
    ----------
    summaries : sequence of dict
        One :func:`~biobalance.experiments.trials.robot_summary` per IC.
    duration : float
        ``simulation.duration_s`` [s].
    limit_deg : float
        The ankle limit [deg].

    Returns
    -------
    cost : float
        Misses summed, plus the mean sway term of the ICs with the feet down.
    n_met : int
        The ICs that meet the target.
    """
    misses, terms, met = 0.0, [], 0
    for s in summaries:
        c, down, ok = robot_ic_cost(s, duration, limit_deg)
        if down:
            terms.append(c)
        else:
            misses += c
        met += ok
    return misses + (float(np.mean(terms)) if terms else 0.0), met


def evaluate_robot(
    base: Params,
    robot: Robot,
    twin: Any,
    points: Sequence[RobotGains],
    ics: Sequence[float],
    workers: int | None = None,
) -> list[list[dict]]:
    """Every point at every IC on the twin, in one call of the one trial runner.

    Parameters
    ----------
    base : Params
        The parameters (feet, noise, duration).
    robot : Robot
        The robot.
    twin : TwinSetup
        The twin (:func:`biobalance.experiments.sweep.twin.twin_setup`).
    points : sequence of RobotGains
        The gain sets.
    ics : sequence of float
        Initial ankle angles [rad].
    workers : int, optional
        Threads (the compiled twin releases the GIL, sensing included); default: the cores
        available.

    Returns
    -------
    list of list of dict
        Per point, its :func:`~biobalance.experiments.trials.robot_summary` per IC.
    """
    updates = [{**g.updates(), **ic_updates(ic)} for g in points for ic in ics]
    trials = [twin.trial(u) for u in updates]
    n = workers or default_threads()
    output = robot_output(twin.stand_ankle_deg)
    cp = checkpoint.active()
    if cp is None:
        flat = run_trials(base, robot, trials, output, threads=n) if trials else []
    else:  # a tune's checkpoint: run what it does not hold yet, keep it before using it
        # keyed by what decides a run: the twin's record (its files' hashes, the deviation)
        # and the trial's updates
        keys = [cp.key(base, robot, {"twin": twin.record(), "updates": u}) for u in updates]
        todo = [i for i, key in enumerate(keys) if cp.get(key) is None]
        ran = run_trials(base, robot, [trials[i] for i in todo], output, threads=n) if todo else []
        cp.add([(keys[i], s) for i, s in zip(todo, ran, strict=True)])
        flat = [cp.get(key) for key in keys]
    k = len(ics)
    return [flat[i * k : (i + 1) * k] for i in range(len(points))]


def _robot_row(ic: float, s: dict, duration: float, limit: float) -> dict:
    keys = (
        "outcome",
        "t_end_s",
        "ankle_abs_max_deg",
        "ankle_rms_late_deg",
        "ankle_mean_deg",
        "feet_lifted",
        "feet_lifted_at_s",
        "feet_slipped",
        "feet_slipped_at_s",
        "failure",
    )
    _, _, met = robot_ic_cost(s, duration, limit)
    return {"ic_rad": ic, **{k: s.get(k) for k in keys}, "meets_target": met}


def tune_robot(
    base: Params,
    robot: Robot,
    twin: Any,
    budget: int = 24,
    seed: int = 0,
    popsize: int | None = None,
    extra_ics: Sequence[float] = (),
    limit_deg: float = ROBOT_ANKLE_DEG,
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """CMA-ES over the equilibrium gains on the actuator twin, from the gains ``base`` has.

    Parameters
    ----------
    base : Params
        The parameters (its ``controller.kp[0]`` and ``kd_over_kp`` the start, the shipped
        gains; ``simulation.duration_s`` per run).
    robot : Robot
        The robot.
    twin : TwinSetup
        The twin every run uses.
    budget : int
        Gain sets CMA-ES may evaluate (whole generations), at least 2.
    seed : int
        The random seed, >= 0.
    popsize : int, optional
        The population (default 6 for 2 dimensions, at most ``budget``).
    extra_ics : sequence of float
        Initial ankle angles [rad] beside the paper's four.
    limit_deg : float
        The ankle limit of the target [deg].
    workers : int, optional
        Processes or threads (:func:`evaluate_robot`).
    progress : callable, optional
        ``progress(n)`` with the gain sets just evaluated.

    Returns
    -------
    dict
        The record (``tune.json``): ``mode`` "robot", the start and the best gains with
        their cost and per-IC runs, whether each meets the target, the history, the
        stiffness budget (``stiffness_budget``) and the same runs with the controller off
        (``controller_off``: ``stands``, ``failure``, ``t_end_s`` per IC).

    Raises
    ------
    InputError
        Without cma, for a bad budget or seed, or a start outside the search box.
    """
    cma = require_cma(budget, seed)
    c = base.controller
    start = RobotGains(float(c.kp[0]), float(c.kd_over_kp))
    if start.kp_ankle <= 0 or start.kd_over_kp <= 0:
        raise InputError("tune: the robot search starts from ankle Kp > 0 and Kd/Kp > 0")
    for (lo, hi), v, name in zip(ROBOT_BOUNDS, start.x(), ROBOT_GAIN_NAMES, strict=True):
        if not lo <= v <= hi:
            raise InputError(
                f"tune: the start's {name} = {math.exp(v):.3g} lies outside the search box "
                f"[{math.exp(lo):.3g}, {math.exp(hi):.3g}]"
            )
    ics = [*PAPER_ICS_RAD, *extra_ics]
    duration = base.simulation.duration_s

    start_runs = evaluate_robot(base, robot, twin, [start], ics, workers)[0]
    if progress is not None:
        progress(1)
    start_cost, start_met = robot_cost(start_runs, duration, limit_deg)
    pop = max(2, min(popsize or 6, budget))
    es = strategy(cma, start.x(), seed, pop, ROBOT_BOUNDS, ROBOT_STDS, budget)

    def row(g: RobotGains, summaries: list[dict]) -> dict:
        cst, met = robot_cost(summaries, duration, limit_deg)
        return {
            **asdict(g),
            "cost": cst,
            "n_met": met,
            "outcomes": {
                f"{ic:+.3f}": s.get("outcome") for ic, s in zip(ics, summaries, strict=True)
            },
            "failures": {
                f"{ic:+.3f}": s.get("failure") for ic, s in zip(ics, summaries, strict=True)
            },
        }

    history, best, best_runs = generations(
        es,
        pop,
        budget,
        RobotGains.from_x,
        lambda points: evaluate_robot(base, robot, twin, points, ics, workers),
        row,
        {**asdict(start), "cost": start_cost, "n_met": start_met, "evaluation": 0},
        start_runs,
        progress,
    )
    # SPEC 7: the same runs with the controller off say whether a stand is the controller's
    off_runs = evaluate_robot(
        base.with_updates({"controller.variant": "off"}), robot, twin, [start], ics, workers
    )[0]
    from biobalance.hardware.stiffness import stiffness_budget

    budget_doc = stiffness_budget(twin.hardware, robot, twin.realisation).as_dict()
    return {
        "mode": "robot",
        "twin": twin.record(),
        "stiffness_budget": budget_doc,
        "controller_off": [
            {"ic_rad": ic, **{k: s.get(k) for k in ("stands", "failure", "t_end_s")}}
            for ic, s in zip(ics, off_runs, strict=True)
        ],
        "limit_ankle_deg": limit_deg,
        "ics_rad": ics,
        "seed": seed,
        "budget": budget,
        "popsize": pop,
        "evaluations": len(history),
        "duration_s": duration,
        "noise_deg": list(base.disturbances.sensor_noise_deg),
        "cost_definition": (
            f"sum_(ICs failed) miss + mean_(ICs feet down) (max|ankle| + late rms) / "
            f"{limit_deg:g} deg; miss = {FALL_MISS:g} + 10 (1 - t_end/T) for a fall, "
            f"{LIFT_MISS:g} + 10 (1 - t_event/T) for feet lifted or slid"
        ),
        "start": {**asdict(start), "cost": start_cost, "n_met": start_met},
        "best": best,
        "meets_target": {"start": start_met == len(ics), "best": best["n_met"] == len(ics)},
        "runs": {
            "start": [
                _robot_row(ic, s, duration, limit_deg)
                for ic, s in zip(ics, start_runs, strict=True)
            ],
            "best": [
                _robot_row(ic, s, duration, limit_deg) for ic, s in zip(ics, best_runs, strict=True)
            ],
        },
        "history": history,
    }
