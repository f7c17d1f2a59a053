"""The runs of the paper's experiment, each through the one trial runner
(:func:`biobalance.experiments.trials.run_trials`).

- :func:`run_set`: the four initial conditions with one gain set, each written as a run folder
  with its figure;
- :func:`run_sampled`: one run with the muscle model inside the 1 kHz loop;
- :func:`run_variants`: the controller variants :data:`COMPARED_VARIANTS` at the four initial
  conditions, all with the same gains;
- :func:`like_for_like_gains`: the knee gain lowered until both the scheduled and the
  constant-gain robot stay up (a second, one-dimensional gain search);
- :func:`run_sampled_off`: the sampled-muscles run with the controller off (is it the gains or
  the muscles?);
- :func:`matched_lean`: the constant-gain robot whose mean lean matches the scheduled run's
  (the energy claim at matched behaviour, docs/model.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.analysis.outcome import summarize
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_FIGURE, PAPER_ICS_RAD, ic_label, ic_updates
from biobalance.experiments.trials import run_trials
from biobalance.experiments.tune.gains import Gains
from biobalance.io.run_folder import write_run
from biobalance.report.figures import plot_ankle_torque, plot_trajectory
from biobalance.trajectory import Trajectory

__all__ = [
    "COMPARED_VARIANTS",
    "FAILED",
    "LIKE_FOR_LIKE_KNEE",
    "MATCH_ANKLE_KP",
    "MATCH_TOLERANCE_DEG",
    "ExperimentRuns",
    "MatchedRun",
    "PaperRun",
    "VariantRun",
    "by_ic",
    "like_for_like_gains",
    "matched_lean",
    "per_run",
    "run_sampled",
    "run_sampled_off",
    "run_set",
    "run_variants",
]

# The variants compared with the same gains: the paper's, constant gain (G = 1), integral term.
COMPARED_VARIANTS = ("scheduled", "constant", "pid")
# Knee gains tried, in order, when constant gain falls with the compared set: the knee loop at
# G = 1 is what falls (its Kp = 185 through the 30 rad/s filter), the ankle's can stay.
LIKE_FOR_LIKE_KNEE = (20.0, 10.0, 5.0)
FAILED = ("fell", "diverged")  # the outcomes of a robot that did not stay up
# The matched-lean comparison (docs/model.md): constant-gain ankle gains tried, 0.5 to 500 on a
# log scale [estimate: brackets the equilibrium leans of 0.1-2 deg on the default robot, whose
# constant-gain lean is m g x_off / (R^2 K (1 + 3 Kp) - m g h)], and how close the mean leans
# must be to count as matched [estimate: 0.05 deg, a tenth of the paper's 0.25-1 deg sway].
MATCH_ANKLE_KP = tuple(float(x) for x in np.geomspace(0.5, 500.0, 31))
MATCH_TOLERANCE_DEG = 0.05

PaperRun = tuple[float, Trajectory, dict[str, Any]]  # (initial ankle [rad], run, summary)
Tick = Callable[[], None]


def per_run(progress: Tick | None) -> Callable[[int], None] | None:
    """A ``progress()`` called once per finished run as ``run_trials``' ``progress(n)``.

    Parameters
    ----------
    progress : callable, optional
        ``progress()``.

    Returns
    -------
    callable or None
        ``progress(n)`` (the trials run on one thread or one at a time: one call per run).
    """
    return (lambda _n: progress()) if progress is not None else None


def _keep(
    folder: Path, traj: Trajectory, p: Params, robot: Robot, title: Callable[[dict], str]
) -> dict[str, Any]:
    """Write the run folder and its trajectory.png titled ``title(summary)``; the summary."""
    summary = write_run(folder, traj, p, robot)
    plot_trajectory(traj, folder / "trajectory.png", title(summary))
    return summary


def run_set(
    p: Params, robot: Robot, out: Path, name: str, progress: Tick | None = None
) -> list[PaperRun]:
    """The four initial conditions with parameters ``p``, written under ``out``.

    Parameters
    ----------
    p : Params
        The gains and everything else; the initial state is the paper's (``ic_updates``).
    robot : Robot
        The robot file.
    out : Path
        ``out/ic_<+0.01>/`` gets each run (trajectory.csv, summary.json, trajectory.png in
        the style of Figs. 10-13), ``out/ankle_torque.png`` the four ankle torques.
    name : str
        The gain set's name in the figures' titles, e.g. ``"paper's gains"``.
    progress : callable, optional
        Called once per finished run.

    Returns
    -------
    list of (float, Trajectory, dict)
        Per initial ankle angle [rad], in :data:`PAPER_ICS_RAD` order: the run and its summary.
    """

    def keep(k: int, traj: Trajectory, pic: Params) -> PaperRun:
        ic = PAPER_ICS_RAD[k]
        summary = _keep(
            out / ic_label(ic),
            traj,
            pic,
            robot,
            lambda s: (
                f"{name}: initial ankle {ic:+.2f} rad ({math.degrees(ic):+.2f} deg), "
                f"cf. paper Fig. {PAPER_FIGURE[ic]}; outcome: {s['outcome']}"
            ),
        )
        return ic, traj, summary

    trials = [ic_updates(ic) for ic in PAPER_ICS_RAD]
    runs = run_trials(p, robot, trials, keep, progress=per_run(progress))
    plot_ankle_torque(
        [(f"initial ankle {ic:+.2f} rad", t) for ic, t, _ in runs],
        out / "ankle_torque.png",
        f"Ankle torque, {name}",
    )
    return runs


def run_sampled(p: Params, robot: Robot, out: Path, progress: Tick | None = None) -> dict[str, Any]:
    """One run with the muscle model inside the 1 kHz loop, torque held (as on the robot).

    Parameters
    ----------
    p : Params
        The gains and everything else; ``simulation.muscles`` becomes ``"sampled"``, the
        initial ankle angle the paper's first, :data:`PAPER_ICS_RAD` ``[0]`` [rad].
    robot : Robot
        The robot file.
    out : Path
        The run folder (trajectory.csv, summary.json, trajectory.png).
    progress : callable, optional
        Called once when the run is finished.

    Returns
    -------
    dict
        The run's summary.
    """
    base = p.with_updates({"simulation.muscles": "sampled"})
    title = "muscle model inside the 1 kHz loop (torque held), paper's gains"
    (summary,) = run_trials(
        base,
        robot,
        [ic_updates(PAPER_ICS_RAD[0])],
        lambda _k, traj, ps: _keep(out, traj, ps, robot, lambda _s: title),
        progress=per_run(progress),
    )
    return summary


def run_sampled_off(p: Params, robot: Robot, progress: Tick | None = None) -> dict[str, Any]:
    """:func:`run_sampled` with the controller off: what the muscles do without the gains.

    Parameters
    ----------
    p : Params
        As :func:`run_sampled`; ``controller.variant`` becomes ``"off"``.
    robot : Robot
        The robot file.
    progress : callable, optional
        Called once when the run is finished.

    Returns
    -------
    dict
        The run's summary (nothing written).
    """
    base = p.with_updates({"simulation.muscles": "sampled", "controller.variant": "off"})
    (summary,) = run_trials(base, robot, [ic_updates(PAPER_ICS_RAD[0])], progress=per_run(progress))
    return summary


@dataclass(frozen=True)
class VariantRun:
    """One run of :func:`run_variants`: its summary and the ankle angle for the figure.

    Attributes
    ----------
    ic : float
        Initial ankle angle [rad].
    variant : str
        ``controller.variant``.
    summary : dict
        ``summarize`` of the run.
    t : ndarray
        Sample times [s].
    ankle_deg : ndarray
        Ankle angle [deg].
    """

    ic: float
    variant: str
    summary: dict[str, Any]
    t: np.ndarray  # [s]
    ankle_deg: np.ndarray  # [deg]


def run_variants(p: Params, robot: Robot, progress: Tick | None = None) -> list[VariantRun]:
    """:data:`COMPARED_VARIANTS` at the four initial conditions, all with the gains of ``p``.

    Parameters
    ----------
    p : Params
        The gains and everything else.
    robot : Robot
        The robot file.
    progress : callable, optional
        Called once per finished run.

    Returns
    -------
    list of VariantRun
        Initial condition by initial condition, the variants in their order; nothing written.
    """
    cases = [(ic, variant) for ic in PAPER_ICS_RAD for variant in COMPARED_VARIANTS]

    def keep(k: int, traj: Trajectory, pv: Params) -> VariantRun:
        ic, variant = cases[k]
        summary = summarize(traj, pv)
        return VariantRun(ic, variant, summary, traj.t.copy(), np.degrees(traj["q"][:, 0]))

    trials = [{"controller.variant": variant, **ic_updates(ic)} for ic, variant in cases]
    return run_trials(p, robot, trials, keep, progress=per_run(progress))


def by_ic(runs: list[VariantRun]) -> dict[float, dict[str, dict[str, Any]]]:
    """The summaries of ``runs`` by initial ankle angle [rad], then by variant.

    Parameters
    ----------
    runs : list of VariantRun
        As :func:`run_variants` returns them.

    Returns
    -------
    dict
        ``{ic: {variant: summary}}``, in the runs' order.
    """
    out: dict[float, dict[str, dict[str, Any]]] = {}
    for r in runs:
        out.setdefault(r.ic, {})[r.variant] = r.summary
    return out


def like_for_like_gains(p: Params, robot: Robot) -> Params | None:
    """The compared gains with the knee gain lowered until both variants stand.

    Each of :data:`LIKE_FOR_LIKE_KNEE` in turn; a knee gain is rejected at the first run (in
    the order initial condition, then scheduled before constant) that falls or diverges.

    Parameters
    ----------
    p : Params
        The compared gains (``controller.kp``, ``controller.kd_over_kp``) and the rest.
    robot : Robot
        The robot file.

    Returns
    -------
    Params or None
        ``p`` with Kp = diag(its ankle gain, the knee gain, 0) at the first knee gain at which
        both the scheduled and the constant-gain robot stay up at all four initial
        conditions; None if at none.
    """
    for kp_knee in LIKE_FOR_LIKE_KNEE:
        trial = p.with_updates({"controller.kp": [p.controller.kp[0], kp_knee, 0.0]})
        cases = (
            {"controller.variant": variant, **ic_updates(ic)}
            for ic in PAPER_ICS_RAD
            for variant in ("scheduled", "constant")
        )
        if all(run_trials(trial, robot, [u])[0]["outcome"] not in FAILED for u in cases):
            return trial
    return None


@dataclass(frozen=True)
class MatchedRun:
    """The energy claim at one initial condition, at matched mean lean (docs/model.md).

    Attributes
    ----------
    ic : float
        Initial ankle angle [rad].
    scheduled : dict
        The scheduled run's summary.
    constant : dict or None
        The standing constant-gain run whose mean ankle angle is closest to the scheduled
        run's, None if none stood.
    constant_kp : list of float or None
        Its Kp diagonal.
    matched : bool
        Their mean ankle angles differ by at most :data:`MATCH_TOLERANCE_DEG`.
    """

    ic: float
    scheduled: dict[str, Any]
    constant: dict[str, Any] | None
    constant_kp: list[float] | None
    matched: bool


def matched_lean(
    p: Params, robot: Robot, scheduled: list[VariantRun], knee_kp: float
) -> list[MatchedRun]:
    """Per initial condition, the constant-gain robot that leans as the scheduled one does.

    The constant-gain variant runs on the batch engine at every ankle gain of
    :data:`MATCH_ANKLE_KP` (knee gain ``knee_kp``, Kd/Kp and the rest of ``p``); among the runs
    that stay up to the end, the one whose mean ankle angle over the metric window is closest
    to the scheduled run's is its match.

    Parameters
    ----------
    p : Params
        The scheduled gains and everything else.
    robot : Robot
        The robot file.
    scheduled : list of VariantRun
        The scheduled runs (others are ignored).
    knee_kp : float
        The constant-gain robot's knee gain (one at which it stands: the compared set's, or
        the like-for-like one).

    Returns
    -------
    list of MatchedRun
        One per scheduled run that stayed up, in their order.
    """
    sched = [
        r for r in scheduled if r.variant == "scheduled" and r.summary["outcome"] not in FAILED
    ]
    cases = [(r, kp) for r in sched for kp in MATCH_ANKLE_KP]
    trials = [
        {
            "controller.variant": "constant",
            "controller.kp": [kp, knee_kp, 0.0],
            **ic_updates(r.ic),
        }
        for r, kp in cases
    ]
    summaries = run_trials(p, robot, trials, engine="batch") if trials else []
    out = []
    for r in sched:
        target = r.summary["ankle_mean_deg"]
        tried = [
            (abs(s["ankle_mean_deg"] - target), kp, s)
            for (rr, kp), s in zip(cases, summaries, strict=True)
            if rr is r and s["outcome"] not in FAILED and s.get("ankle_mean_deg") is not None
        ]
        if not tried or target is None:
            out.append(MatchedRun(r.ic, r.summary, None, None, False))
            continue
        gap, kp, s = min(tried, key=lambda x: x[0])
        out.append(MatchedRun(r.ic, r.summary, s, [kp, knee_kp, 0.0], gap <= MATCH_TOLERANCE_DEG))
    return out


@dataclass(frozen=True)
class ExperimentRuns:
    """Everything :func:`biobalance.experiments.reproduce.reproduce` ran, for its report.

    Attributes
    ----------
    paper : list of (float, Trajectory, dict)
        The four initial conditions with the paper's gains (:func:`run_set`).
    best : Gains or None
        The searched gain set (:func:`~biobalance.experiments.gain_search.search`), if any.
    search_rows : list of dict
        Every grid point's row of the search.
    found : list of (float, Trajectory, dict) or None
        The four initial conditions with the searched gains.
    sampled : dict
        The summary of :func:`run_sampled`.
    variant_params : Params
        The gains the variants share: the searched set, else the paper's.
    variants : list of VariantRun
        :func:`run_variants` with them.
    fair_params : Params or None
        :func:`like_for_like_gains`, when the variants could not be compared and it found some.
    fair : list of VariantRun or None
        :func:`run_variants` with ``fair_params``.
    sampled_off : dict or None
        The summary of :func:`run_sampled_off`.
    matched : list of MatchedRun or None
        :func:`matched_lean`: the energy claim at matched mean lean.
    grid : dict or None
        The search's axes.
    on_robot : OnRobot or None
        The section "On the robot" (:func:`~.on_robot.run_on_robot`), None when skipped.
    """

    paper: list[PaperRun]
    best: Gains | None
    search_rows: list[dict[str, Any]]
    found: list[PaperRun] | None
    sampled: dict[str, Any]
    variant_params: Params
    variants: list[VariantRun]
    fair_params: Params | None = None
    fair: list[VariantRun] | None = None
    sampled_off: dict[str, Any] | None = None
    matched: list[MatchedRun] | None = None
    grid: dict[str, Any] | None = None
    on_robot: Any = None  # on_robot.OnRobot (imported there: on_robot imports this module)
