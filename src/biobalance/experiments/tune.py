"""CMA-ES tuning of the controller's gains: one set that sways from every initial condition
(the paper's four, Section 3.3, plus any extra), at the least effort (docs/sweep.md).

Search space: x = (ln Kp_ankle, ln Kp_knee, Kd/Kp); the hip gain stays 0 as in the paper.
The search starts at the paper's gains (185, 185, 0.75) with step sizes (1, 1, 0.6) x
``SIGMA0`` = (0.5, 0.5, 0.3), inside the box ``BOUNDS``.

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
- ``PENALTY`` = 10 per initial condition that does not sway, times miss_i in [1, 2], which
  grades the failure so that CMA-ES sees a slope rather than a plateau: for a fall (or
  divergence) 2 - t_end / duration (earlier is worse); for ``settled``
  2 - min(1, (ankle_max - ankle_min) / 0.75 deg) (the less the ankle still moved in the
  window, against the paper's 0.75 deg of sway, the worse).

Each IC's sway term is capped at ``SWAY_TERM_CAP`` = 5, so any gain set that sways
everywhere (cost <= 5) costs less than any that does not (cost >= 10). ``--budget N`` is
the number of gain sets CMA-ES evaluates (whole generations of ``popsize``, never more than
N), besides the paper's reference. Deterministic for a seed.

Robustness margin of the result: for each gain alone, the largest factor by which it can be
multiplied (up) or divided (down) with every IC still swaying, found by bisection on a log
scale in [1, ``MARGIN_MAX``]; ">= MARGIN_MAX" when the edge itself still sways.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.analysis.outcome import STANDING
from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_GAINS, PAPER_ICS_RAD, PAPER_SWAY_DEG, ic_updates
from biobalance.experiments.trials import run_trials
from biobalance.io.atomic import atomic_write
from biobalance.report.format import fmt

__all__ = [
    "BOUNDS",
    "FALL_MISS",
    "GAIN_NAMES",
    "LIFT_MISS",
    "MARGIN_MAX",
    "MARGIN_STEPS",
    "PENALTY",
    "ROBOT_ANKLE_DEG",
    "ROBOT_BOUNDS",
    "ROBOT_GAIN_NAMES",
    "ROBOT_STDS",
    "SIGMA0",
    "STDS",
    "SWAY_TERM_CAP",
    "Gains",
    "RobotGains",
    "cost",
    "evaluate",
    "evaluate_robot",
    "ic_trial",
    "margins",
    "mean_active_tension",
    "n_evaluations",
    "n_margin_evaluations",
    "population",
    "reference_tension",
    "report_markdown",
    "robot_cost",
    "robot_ic_cost",
    "robot_report_markdown",
    "tune",
    "tune_robot",
    "write_tune",
]

PENALTY = 10.0
SWAY_TERM_CAP = PENALTY / 2  # so that swaying everywhere always beats any failure
SIGMA0 = 0.5
STDS = (1.0, 1.0, 0.6)  # per coordinate, times SIGMA0: factor e^0.5 on a gain, 0.3 on Kd/Kp
BOUNDS = ((math.log(1.0), math.log(1000.0)), (math.log(1.0), math.log(1000.0)), (0.01, 3.0))
MARGIN_MAX = 10.0
MARGIN_STEPS = 7  # bisection steps: factor resolution MARGIN_MAX ** (1 / 2**7) ~ 1.8 %
GAIN_NAMES = ("kp_ankle", "kp_knee", "kd_over_kp")


@dataclass(frozen=True)
class Gains:
    """One point of the search: the ankle and knee Kp [rad of command per rad] and Kd/Kp [s];
    the hip gain is 0."""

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
    flat = run_trials(base, robot, trials, engine="batch", threads=threads) if trials else []
    n = len(ics)
    return [flat[k * n : (k + 1) * n] for k in range(len(points))]


def mean_active_tension(s: dict) -> float | None:
    """Mean active tension over the metric window.

    Parameters
    ----------
    s : dict
        A run's summary.

    Returns
    -------
    float or None
        ``active_tension_time_Ns`` / window length [N]; None without a window.
    """
    t = s.get("active_tension_time_Ns")
    span = (s.get("t_end_s") or 0.0) - (s.get("window_start_s") or 0.0)
    if t is None or span <= 0 or not math.isfinite(t):
        return None
    return t / span


def reference_tension(summaries: Sequence[dict]) -> float:
    """F_ref: the mean active tension of the paper's gains where the robot stayed up.

    Parameters
    ----------
    summaries : sequence of dict
        The paper's gains' summaries, one per IC.

    Returns
    -------
    float
        The mean of :func:`mean_active_tension` over the ICs that sway or settled [N]; 1 N
        if none did.
    """
    values = [mean_active_tension(s) for s in summaries if s.get("outcome") in STANDING]
    values = [v for v in values if v is not None and v > 0]
    return float(np.mean(values)) if values else 1.0


def cost(summaries: Sequence[dict], f_ref: float, duration: float) -> tuple[float, int]:
    """The cost of one gain set (the module docstring gives its definition).

    Parameters
    ----------
    summaries : sequence of dict
        Its summaries, one per IC.
    f_ref : float
        :func:`reference_tension` [N].
    duration : float
        ``simulation.duration_s`` [s].

    Returns
    -------
    cost : float
        The cost (dimensionless).
    n_sway : int
        The ICs that sway.
    """
    penalty = 0.0
    terms = []
    width = PAPER_SWAY_DEG[1] - PAPER_SWAY_DEG[0]
    for s in summaries:
        outcome = s.get("outcome")
        if outcome in ("settled", "decaying"):  # stands, but the sway does not last
            moved = (s.get("ankle_max_deg") or 0.0) - (s.get("ankle_min_deg") or 0.0)
            penalty += PENALTY * (2.0 - min(1.0, max(0.0, moved / width)))
            continue
        if outcome != "sway":
            frac = min(1.0, max(0.0, (s.get("t_end_s") or 0.0) / duration))
            penalty += PENALTY * (2.0 - frac)
            continue
        effort = (mean_active_tension(s) or 0.0) / f_ref
        band = abs(s["ankle_min_deg"] - PAPER_SWAY_DEG[0]) + abs(
            s["ankle_max_deg"] - PAPER_SWAY_DEG[1]
        )
        terms.append(min(effort + band, SWAY_TERM_CAP))
    n_sway = len(terms)
    return penalty + (float(np.mean(terms)) if terms else 0.0), n_sway


def _row(g: Gains, summaries: Sequence[dict], ics: Sequence[float], c: float, n: int) -> dict:
    return {
        **asdict(g),
        "cost": c,
        "n_sway": n,
        "outcomes": {f"{ic:+.3f}": s.get("outcome") for ic, s in zip(ics, summaries, strict=True)},
    }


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

    def points(which: Sequence[tuple], where: dict) -> list[Gains]:
        return [gains.scaled(name, math.exp(sign * where[(name, sign)])) for name, sign in which]

    def all_sway(summaries: Sequence[dict]) -> tuple[bool, str | None]:
        for ic, s in zip(ics, summaries, strict=True):
            if s.get("outcome") != "sway":
                return False, f"{ic:+.3f} ({s.get('outcome')})"
        return True, None

    results = evaluate(base, robot, points(searches, hi), ics, threads)
    if progress is not None:
        progress(len(searches))
    for k, res in zip(searches, results, strict=True):
        ok, why = all_sway(res)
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
        results = evaluate(base, robot, points(open_, mid), ics, threads)
        if progress is not None:
            progress(len(open_))
        for k, res in zip(open_, results, strict=True):
            ok, why = all_sway(res)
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
    """The most gain sets :func:`tune` evaluates: the progress bar's total (issue 12).

    CMA-ES runs whole generations only, so a budget that is not a multiple of the population
    leaves its remainder unevaluated; counting it (``1 + budget + ...``) left the bar short.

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
        never counts evaluations that are skipped (issue 12).

    Returns
    -------
    dict
        The result record (what ``tune.json`` holds).

    Raises
    ------
    InputError
        Without the cma package, or for a bad budget or seed.
    """
    try:
        import cma
    except ImportError:
        raise InputError("tune needs the cma package: pip install cma") from None

    if budget < 2:
        raise InputError("--budget must be at least 2 (gain sets to evaluate)")
    if seed < 0:
        raise InputError("--seed must be >= 0")
    ics = [*PAPER_ICS_RAD, *extra_ics]
    duration = base.simulation.duration_s

    def tick(n: int) -> None:
        if progress is not None:
            progress(n)

    paper = Gains.paper()
    paper_runs = evaluate(base, robot, [paper], ics, threads)[0]
    done = 1
    tick(1)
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
        tick(n)

    opts = _cma_options(seed, pop, BOUNDS, STDS, budget)
    es = cma.CMAEvolutionStrategy(paper.x(), SIGMA0, opts)
    history: list[dict] = []
    best: dict | None = None
    best_runs: list[dict] = []
    while len(history) + pop <= budget and not es.stop():
        xs = es.ask()
        points = [Gains.from_x(x) for x in xs]
        runs = evaluate(base, robot, points, ics, threads)
        costs = []
        for g, summaries in zip(points, runs, strict=True):
            c, n = cost(summaries, f_ref, duration)
            row = {"evaluation": len(history) + 1, "generation": es.countiter + 1}
            row.update(_row(g, summaries, ics, c, n))
            history.append(row)
            costs.append(c)
            if best is None or c < best["cost"]:
                best, best_runs = row, summaries
        es.tell(xs, costs)
        counted(len(points))
    # cma may stop before the budget; what is left of it is never evaluated
    retotal(done + n_margin_evaluations(margin_steps))
    assert best is not None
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
            "2 - t_end/duration for a fall, 2 - min(1, ankle range / 0.75 deg) if settled"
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


def _f(v: Any) -> str:
    return fmt(v, 3, spec="g")


def _margin_factor(d: dict) -> str:
    return f">= {d['factor']:.3g}" if d["at_limit"] else f"{d['factor']:.3g}"


def _first_failure(d: dict) -> str:
    if d["at_limit"]:
        return "none up to the limit"
    return f"{d['first_failing_ic']} at {d['fails_at_factor']:.3g}"


def report_markdown(r: dict[str, Any]) -> str:
    """The text of ``report.md``.

    Parameters
    ----------
    r : dict
        The record of :func:`tune`.

    Returns
    -------
    str
        Markdown: the paper's and the tuned gains with their costs, the runs at each initial
        condition, the tuned gains' robustness margins.
    """
    b, p = r["best"], r["paper"]
    lines = [
        "# Gain tuning (CMA-ES)",
        "",
        f"Search: CMA-ES over (ln Kp_ankle, ln Kp_knee, Kd/Kp), hip gain 0; {r['evaluations']} "
        f"gain sets evaluated (budget {r['budget']}, population {r['popsize']}, seed "
        f"{r['seed']}), each at {len(r['ics_rad'])} initial conditions of {r['duration_s']:g} s.",
        "",
        f"Cost: {r['cost_definition']}; F_ref = {r['reference_tension_N']:.4g} N.",
        "",
        "## Gains",
        "",
        "| | Kp ankle | Kp knee | Kp hip | Kd/Kp | cost | ICs that sway |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| paper [App. A] | {p['kp_ankle']:.4g} | {p['kp_knee']:.4g} | 0 | "
        f"{p['kd_over_kp']:.3g} | {p['cost']:.4g} | {p['n_sway']} of {len(r['ics_rad'])} |",
        f"| tuned (evaluation {r['best_evaluation']}) | {b['kp_ankle']:.4g} | "
        f"{b['kp_knee']:.4g} | 0 | {b['kd_over_kp']:.3g} | {b['cost']:.4g} | "
        f"{sum(x['outcome'] == 'sway' for x in r['runs']['tuned'])} of {len(r['ics_rad'])} |",
        "",
    ]
    if not r["all_sway"]:
        lines += [
            "**No gain set within the budget sways from every initial condition**; the best "
            "found is listed. Raise --budget.",
            "",
        ]
    lines += [
        "## Runs at each initial condition",
        "",
        "| IC ankle [rad] | gains | outcome | ankle min [deg] | ankle max [deg] | "
        "mean active tension [N] | tension-time [N s] | peak ankle torque [N m] |",
        "|---:|---|---|---:|---:|---:|---:|---:|",
    ]
    for which in ("paper", "tuned"):
        for row in r["runs"][which]:
            lines.append(
                f"| {row['ic_rad']:+.3f} | {which} | {row['outcome']} | "
                f"{_f(row['ankle_min_deg'])} | {_f(row['ankle_max_deg'])} | "
                f"{_f(row['mean_active_tension_N'])} | {_f(row['active_tension_time_Ns'])} | "
                f"{_f(row['peak_abs_tau_ankle'])} |"
            )
    lines += ["", "## Robustness margin of the tuned gains", ""]
    if r["margins"] is None:
        lines += ["Not computed: the tuned gains do not sway from every initial condition.", ""]
    else:
        fmax = r["margin_search"]["factor_max"]
        lines += [
            "Each gain alone multiplied (up) or divided (down) by a factor; the largest factor "
            f"found with every IC still swaying (bisection of ln factor in [1, {fmax:g}], "
            f"{r['margin_search']['bisection_steps']} steps), and the IC that failed first.",
            "",
            "| gain | tuned value | up: x factor | first failure up | down: / factor | "
            "first failure down |",
            "|---|---:|---:|---|---:|---|",
        ]
        for name in GAIN_NAMES:
            up, down = r["margins"][name]["up"], r["margins"][name]["down"]
            lines.append(
                f"| {name} | {b[name]:.4g} | {_margin_factor(up)} | {_first_failure(up)} | "
                f"{_margin_factor(down)} | {_first_failure(down)} |"
            )
        lines.append("")
    return "\n".join(lines)


def write_tune(out: str | Path, result: dict[str, Any]) -> None:
    """Write ``tune.json`` and ``report.md`` (atomically).

    Parameters
    ----------
    out : str or Path
        The folder.
    result : dict
        The record of :func:`tune`.
    """
    out = Path(out)
    atomic_write(out / "tune.json", json.dumps(result, indent=2) + "\n")
    text = (
        robot_report_markdown(result) if result.get("mode") == "robot" else report_markdown(result)
    )
    atomic_write(out / "report.md", text)


# --- tuning on the actuator twin (issue 9, item 3) -------------------------------------------
#
# The robot's target [issue 9]: from +-0.01 and +-0.02 rad the robot stays up for the whole
# run, its feet never lift or slip, its ankle stays within +-ROBOT_ANKLE_DEG. Search space:
# x = (ln Kp_ankle, ln Kd/Kp) of the equilibrium realisation (knee and hip left to the
# springs, docs/realisations.md), starting at the gains the run starts from (the shipped
# ones). Cost over the initial conditions, failures graded so that CMA-ES sees a slope:
#
#     cost = sum_(ICs failed) miss + mean_(ICs feet down) (max|ankle| + rms_late) / limit
#     miss = 20 + 10 (1 - t_end / T)            fell (earlier is worse)
#            10 + 10 (1 - t_event / T)          feet lifted or slid at t_event
#
# A set that meets the target everywhere costs at most ~2 (each term <= 1 + rms / limit);
# one whose ankle passes the limit with the feet down costs more, continuously; any lift or
# slip costs >= 10, any fall >= 20.

ROBOT_ANKLE_DEG = 2.0  # [issue 9, item 3] ankle within +-2 deg
ROBOT_BOUNDS = ((math.log(0.005), math.log(1.0)), (math.log(0.05), math.log(10.0)))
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
    from biobalance.experiments.trials import robot_output
    from biobalance.sim.batch import default_threads

    trials = [twin.trial({**g.updates(), **ic_updates(ic)}) for g in points for ic in ics]
    n = workers or default_threads()
    flat = run_trials(base, robot, trials, robot_output(twin.stand_ankle_deg), threads=n)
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
        their cost and per-IC runs, whether each meets the target, the history.

    Raises
    ------
    InputError
        Without cma, for a bad budget or seed, or a start outside the search box.
    """
    try:
        import cma
    except ImportError:
        raise InputError("tune needs the cma package: pip install cma") from None
    if budget < 2:
        raise InputError("--budget must be at least 2 (gain sets to evaluate)")
    if seed < 0:
        raise InputError("--seed must be >= 0")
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

    def tick(n: int) -> None:
        if progress is not None:
            progress(n)

    start_runs = evaluate_robot(base, robot, twin, [start], ics, workers)[0]
    tick(1)
    start_cost, start_met = robot_cost(start_runs, duration, limit_deg)
    pop = max(2, min(popsize or 6, budget))
    opts = _cma_options(seed, pop, ROBOT_BOUNDS, ROBOT_STDS, budget)
    es = cma.CMAEvolutionStrategy(start.x(), SIGMA0, opts)
    history: list[dict] = []
    best = {**asdict(start), "cost": start_cost, "n_met": start_met, "evaluation": 0}
    best_runs = start_runs
    while len(history) + pop <= budget and not es.stop():
        xs = es.ask()
        points = [RobotGains.from_x(x) for x in xs]
        runs = evaluate_robot(base, robot, twin, points, ics, workers)
        costs = []
        for g, summaries in zip(points, runs, strict=True):
            cst, met = robot_cost(summaries, duration, limit_deg)
            row = {
                "evaluation": len(history) + 1,
                "generation": es.countiter + 1,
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
            history.append(row)
            costs.append(cst)
            if cst < best["cost"]:
                best = {**asdict(g), "cost": cst, "n_met": met, "evaluation": row["evaluation"]}
                best_runs = summaries
        es.tell(xs, costs)
        tick(len(points))
    return {
        "mode": "robot",
        "twin": twin.record(),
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


def robot_report_markdown(r: dict[str, Any]) -> str:
    """The text of ``report.md`` of a robot tune (:func:`tune_robot`).

    Parameters
    ----------
    r : dict
        Its record.

    Returns
    -------
    str
        Markdown: the search, the start's (shipped) and the best gains, the runs at each
        initial condition with their outcome labels, and whether each set meets the target.
    """
    s, b, tw = r["start"], r["best"], r["twin"]
    n = len(r["ics_rad"])
    lines = [
        "# Gain tuning on the actuator twin (CMA-ES)",
        "",
        f"Twin: {tw['hardware']}, realisation `{tw['realisation']}`, sensing "
        f"{'on' if tw['sensing'] else 'off'}, stall torque {'on' if tw['stall'] else 'off'}; "
        f"sensor noise {r['noise_deg']} deg rms; {r['duration_s']:g} s per run from "
        f"{n} initial ankle angles.",
        "",
        *_physical_lines(tw),
        f"Search: CMA-ES over (ln Kp_ankle, ln Kd/Kp), knee and hip Kp 0; {r['evaluations']} gain "
        f"sets (budget {r['budget']}, population {r['popsize']}, seed {r['seed']}).",
        "",
        f"Target: stays up for the whole run, feet never lift or slip, |ankle| <= "
        f"{r['limit_ankle_deg']:g} deg. Cost: {r['cost_definition']}.",
        "",
        "| gains | Kp ankle | Kd/Kp [s] | Kd ankle [s] | cost | ICs meeting the target |",
        "|---|---:|---:|---:|---:|---:|",
        f"| start (shipped) | {s['kp_ankle']:.4g} | {s['kd_over_kp']:.4g} | "
        f"{s['kp_ankle'] * s['kd_over_kp']:.4g} | {s['cost']:.4g} | {s['n_met']} of {n} |",
        f"| best (evaluation {b['evaluation']}) | {b['kp_ankle']:.4g} | {b['kd_over_kp']:.4g} | "
        f"{b['kp_ankle'] * b['kd_over_kp']:.4g} | {b['cost']:.4g} | {b['n_met']} of {n} |",
        "",
        "## Runs at each initial condition",
        "",
        "| IC [rad] | gains | outcome | max abs ankle [deg] | late rms [deg] | feet | "
        "meets target |",
        "|---:|---|---|---:|---:|---|---|",
    ]
    for which in ("start", "best"):
        for row in r["runs"][which]:
            feet = (
                row["failure"] if row["failure"] in ("feet lifted", "feet slid", "fell") else "down"
            )
            met = "yes" if row["meets_target"] else "no"
            lines.append(
                f"| {row['ic_rad']:+.3f} | {which} | {row['outcome']} | "
                f"{_f(row['ankle_abs_max_deg'])} | {_f(row['ankle_rms_late_deg'])} | {feet} | "
                f"{met} |"
            )
    lines += [
        "",
        "Outcome labels (analysis/outcome.py): `sway` = sustained oscillation, `decaying` = "
        "its amplitude dies out, `settled` = froze, `growing`, `fell`.",
        "",
    ]
    return "\n".join(lines)


def _physical_lines(tw: dict[str, Any]) -> list[str]:
    """The report's line on the twin's physical robot (``physical``: a deviation file)."""
    if "physical" not in tw:
        return []
    dev = {k: v for k, v in tw["deviation"].items() if k != "slack_error_deg"}
    named = ", ".join(f"{k} = {v:.4g}" for k, v in dev.items()) or "none named"
    slack = " and per-servo slack errors" if tw["deviation"].get("slack_error_deg") else ""
    return [
        f"Physical robot: {tw['physical']} ({named}{slack}); the pipeline believes "
        f"{tw['hardware']}.",
        "",
    ]
