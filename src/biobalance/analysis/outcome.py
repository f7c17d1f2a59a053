"""What a run did: its outcome and the sway metrics the paper talks about (Sections 4, 5).

Outcome, from measurable criteria, checked in this order (:data:`OUTCOMES`):

``diverged``   the state became non-finite (the run stopped), or the log is empty.
``fell``       a joint passed ``simulation.fall_angle_deg`` (the run stopped).
``too_short``  the metric window spans less than :data:`MIN_WINDOW_S`: too little of the run
               to say whether the robot froze, sways or is still settling (a one-sample run
               is not "settled").
``settled``    every joint's peak-to-peak over the last quarter of the metric window is below
               ``simulation.settled_band_deg``: the robot froze, the rigid behaviour the
               paper's gain schedule is meant to avoid.
``decaying``   still moving, but its amplitude dies out: the fitted amplitude decay time is
               shorter than :data:`SUSTAIN_RUNS` run lengths.
``growing``    still up, but its amplitude grows with a growth time shorter than
               :data:`SUSTAIN_RUNS` run lengths (a fall in the making, or a run too short to
               see where it ends).
``sway``       a sustained oscillation: at least :data:`MIN_CYCLES` cycles in the window and an
               amplitude that neither decays nor grows within :data:`SUSTAIN_RUNS` run lengths.

The amplitude trend (:func:`amplitude_trend`) is a log-decrement fit: the peak-to-peak of each
full cycle of the joint that moves most (cycles between upward crossings of its mean, with the
hysteresis of :func:`sway_period`), ln(amplitude) fitted by a straight line against the cycle's
mid time; its slope lambda [1/s] gives the decay time -1/lambda (or growth time 1/lambda). A
motion with fewer than :data:`MIN_CYCLES` cycles in the window (a creep rather than a sway) is
fitted over four equal segments of the window instead, and is never ``sway``: when it neither
decays nor grows it is ``too_short`` (run longer to see whether it oscillates).

The metric window is the part after the transient: samples with
``t >= transient_fraction * t_end`` (default: the last half of the run).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from biobalance.config.params import Params, moment_arms
from biobalance.trajectory import Trajectory

__all__ = [
    "MIN_CYCLES",
    "MIN_WINDOW_S",
    "OUTCOMES",
    "STANDING",
    "SUSTAIN_RUNS",
    "amplitude_trend",
    "classify",
    "effort",
    "metric_window",
    "muscle_strain",
    "summarize",
    "sway_period",
]

# Every label summarize can give, in the order they are checked.
OUTCOMES = ("diverged", "fell", "too_short", "settled", "decaying", "growing", "sway")
# The outcomes of a robot that stayed up to the end of the run.
STANDING = ("settled", "decaying", "growing", "sway")
# [estimate] A metric window shorter than 1 s (a run under 2 s at the default
# transient_fraction) leaves a last quarter of < 0.25 s, under half a cycle of the default
# robot's sway (period ~0.6-0.7 s, report.md): too little to tell standing still from swaying.
MIN_WINDOW_S = 1.0
# The logarithmic decrement needs two full cycles (ln(A_1 / A_2)); more are fitted by least
# squares. Fewer in the window is a creep, or a run too short for its period, not a sway.
MIN_CYCLES = 2
# [estimate] "Sustained" = the fitted amplitude's decay (or growth) time is longer than two
# run lengths: over the run the amplitude changes by less than a factor e^(1/2) = 1.65. A
# limit cycle fits |lambda| x t_end ~ 1e-3 on the default robot; an oscillation decaying with
# a 5 s time constant over a 20 s run has lambda x t_end = -4.
SUSTAIN_RUNS = 2.0
# Segments of the window for the trend of a motion without enough cycles.
_SEGMENTS = 4


def metric_window(traj: Trajectory, p: Params) -> np.ndarray:
    """The samples metrics are taken over: those after the transient.

    Parameters
    ----------
    traj : Trajectory
        The run.
    p : Params
        ``simulation.transient_fraction``.

    Returns
    -------
    numpy.ndarray of bool, shape (n_samples,)
        True where ``t >= transient_fraction * t_end``.
    """
    t = traj.t
    return t >= p.simulation.transient_fraction * t[-1]


def _upward_crossings(x: np.ndarray) -> list[int]:
    """Indices where ``x`` crosses its mean upward, with a hysteresis of a quarter of its
    standard deviation (chatter riding on the sway, paper Section 5, adds no crossing)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    h = 0.25 * np.std(x)
    if h == 0.0:
        return []
    ups: list[int] = []
    armed = False
    for k, v in enumerate(x):
        if v < -h:
            armed = True
        elif armed and v > h:
            ups.append(k)
            armed = False
    return ups


def sway_period(x: np.ndarray, dt: float) -> float | None:
    """Mean period [s] between upward crossings of the signal's mean, with hysteresis.

    A crossing counts only after the signal has been below mean - h, with h a quarter of its
    standard deviation, so chatter riding on the sway (paper Section 5) does not add crossings.

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
        The signal, sampled uniformly (e.g. the ankle angle [deg]).
    dt : float
        Sample period [s].

    Returns
    -------
    float or None
        The period [s]; None when fewer than two full cycles are seen.
    """
    ups = _upward_crossings(x)
    if len(ups) < 3:
        return None
    return float(np.mean(np.diff(ups)) * dt)


def amplitude_trend(x: np.ndarray, t: np.ndarray) -> tuple[float | None, int]:
    """The exponential trend of a signal's amplitude: a log-decrement fit (module docstring).

    Parameters
    ----------
    x : numpy.ndarray, shape (n,)
        The signal (e.g. a joint angle [deg]).
    t : numpy.ndarray, shape (n,)
        Its sample times [s].

    Returns
    -------
    rate_per_s : float or None
        lambda [1/s] of amplitude ~ exp(lambda t): negative decays, positive grows; None when
        the signal does not move or is too short to fit.
    cycles : int
        Full cycles found; when fewer than :data:`MIN_CYCLES`, ``rate_per_s`` comes from the
        peak-to-peak of four equal segments instead.
    """
    x = np.asarray(x, dtype=float)
    ups = _upward_crossings(x)
    cycles = max(0, len(ups) - 1)
    if cycles >= MIN_CYCLES:
        amp = np.array([np.ptp(x[a:b]) for a, b in itertools.pairwise(ups)])
        mid = np.array([0.5 * (t[a] + t[b - 1]) for a, b in itertools.pairwise(ups)])
    else:
        parts = np.array_split(np.arange(x.size), _SEGMENTS)
        if min(len(k) for k in parts) < 2:
            return None, cycles
        amp = np.array([np.ptp(x[k]) for k in parts])
        mid = np.array([0.5 * (t[k[0]] + t[k[-1]]) for k in parts])
    if np.any(amp <= 0.0) or np.ptp(mid) == 0.0:
        return None, cycles
    return float(np.polyfit(mid, np.log(amp), 1)[0]), cycles


def classify(
    stop: str,
    t: np.ndarray,
    q_deg: np.ndarray,
    settled_band_deg: float,
    t_end_s: float,
) -> tuple[str, float | None]:
    """The outcome of a run from its stop reason and its motion over the metric window.

    Parameters
    ----------
    stop : str
        The run's stop reason (``"completed"``, ``"fell"``, ``"diverged"``).
    t : numpy.ndarray, shape (n,)
        Sample times of the metric window [s].
    q_deg : numpy.ndarray, shape (n, 3)
        Joint angles over the window [deg].
    settled_band_deg : float
        ``simulation.settled_band_deg`` [deg].
    t_end_s : float
        The run's length [s], the yardstick of "sustained" (:data:`SUSTAIN_RUNS`).

    Returns
    -------
    outcome : str
        One of :data:`OUTCOMES` (module docstring).
    rate_per_s : float or None
        The fitted amplitude trend lambda [1/s] of the joint that moves most, where fitted.
    """
    if stop in ("diverged", "fell"):
        return stop, None
    if t.size < 2 or t[-1] - t[0] < MIN_WINDOW_S or not np.all(np.isfinite(q_deg)):
        return ("too_short" if np.all(np.isfinite(q_deg)) else "diverged"), None
    last_quarter = t >= t[0] + 0.75 * (t[-1] - t[0])
    if np.all(np.ptp(q_deg[last_quarter], axis=0) < settled_band_deg):
        return "settled", None
    joint = int(np.argmax(np.ptp(q_deg, axis=0)))
    rate, cycles = amplitude_trend(q_deg[:, joint], t)
    if rate is None:
        return "too_short", None
    limit = 1.0 / (SUSTAIN_RUNS * t_end_s)  # [1/s]
    if rate < -limit:
        return "decaying", rate
    if rate > limit:
        return "growing", rate
    return ("sway" if cycles >= MIN_CYCLES else "too_short"), rate


def effort(traj: Trajectory, p: Params, window: np.ndarray) -> dict[str, float | None]:
    """Effort spent by the muscles over the window.

    - ``active_positive_work_J``: integral of the active muscles' positive mechanical power,
      sum_i max(0, F_act,i * v_i) dt, with v_i = -dl_dot_i = (R theta_dot)_i the shortening
      speed. The energy the "servos" must supply; scheduling is meant to cut it [paper 5].
    - ``active_tension_time_Ns``: sum_i integral F_act,i dt, the classic metabolic proxy
      (force held costs energy even without motion).

    Parameters
    ----------
    traj : Trajectory
        The run.
    p : Params
        Its parameters (moment arms).
    window : numpy.ndarray of bool
        The samples to integrate over (:func:`metric_window`).

    Returns
    -------
    dict
        ``active_positive_work_J`` [J] and ``active_tension_time_Ns`` [N s]; None where the
        log has no muscle forces (NaN: the emulator's true-state log,
        ``sim.emulator_truth``).
    """
    dt = traj.period
    R = moment_arms(p)
    f_act = traj["force_active"][window]
    v_short = traj.true_state()[1][window] @ R.T
    power = np.maximum(0.0, f_act * v_short)
    return {
        "active_positive_work_J": _finite_or_none(power.sum() * dt),
        "active_tension_time_Ns": _finite_or_none(f_act.sum() * dt),
    }


def muscle_strain(q_rad: np.ndarray, p: Params) -> np.ndarray:
    """Each muscle's strain, its length change over its effective length [SPEC 2, App. A].

    Parameters
    ----------
    q_rad : numpy.ndarray, shape (n, 3)
        Joint angles [rad].
    p : Params
        ``muscles.moment_arms_m`` and ``muscles.effective_length_m``.

    Returns
    -------
    numpy.ndarray, shape (n, 6)
        dl / L = (-R theta) / L per muscle (dimensionless; positive = stretched).
    """
    dl = -np.asarray(q_rad, dtype=float) @ moment_arms(p).T  # [m]
    return dl / np.array(p.muscles.effective_length_m)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def summarize(traj: Trajectory, p: Params) -> dict[str, Any]:
    """The run's outcome and sway metrics (module docstring; paper Sections 4, 5).

    Parameters
    ----------
    traj : Trajectory
        The run; metrics use the robot's true motion (:meth:`Trajectory.true_state`).
    p : Params
        Its parameters (``simulation`` thresholds, moment arms, effective muscle lengths).

    Returns
    -------
    dict
        ``outcome`` (one of :data:`OUTCOMES`), ``t_end_s`` and ``window_start_s`` [s], the
        ankle's min, max, mean and last-quarter peak-to-peak [deg], ``sway_period_s`` [s]
        (sway only), ``amplitude_rate_per_s`` [1/s] (the fitted amplitude trend of
        :func:`amplitude_trend`, where fitted), ``peak_abs_tau_ankle`` and ``rms_tau_ankle``
        [N m], knee and hip min and max [deg], :func:`effort`'s keys and
        ``peak_abs_muscle_strain`` (the largest |dl| / L of the six muscles over the window,
        :func:`muscle_strain`). Non-finite values are None. An empty log gives only
        ``outcome`` "diverged" and ``t_end_s`` 0.
    """
    if traj.log.shape[0] == 0:
        return {"outcome": "diverged", "t_end_s": 0.0}
    window = metric_window(traj, p)
    q_true = traj.true_state()[0][window]  # the robot's motion, not the sensors'
    q_deg = np.degrees(q_true)
    t_w = traj.t[window]

    tau_a = traj["tau"][window, 0]
    last_quarter = t_w >= t_w[0] + 0.75 * (traj.t[-1] - t_w[0])
    ptp_last = np.ptp(q_deg[last_quarter], axis=0) if last_quarter.any() else np.zeros(3)
    outcome, rate = classify(
        traj.stop, t_w, q_deg, p.simulation.settled_band_deg, float(traj.t[-1])
    )
    ankle = q_deg[:, 0]
    out: dict[str, Any] = {
        "outcome": outcome,
        "t_end_s": float(traj.t[-1]),
        "window_start_s": float(t_w[0]),
        "ankle_min_deg": _finite_or_none(ankle.min()),
        "ankle_max_deg": _finite_or_none(ankle.max()),
        "ankle_mean_deg": _finite_or_none(ankle.mean()),
        "ankle_peak_to_peak_last_quarter_deg": _finite_or_none(ptp_last[0]),
        "sway_period_s": (sway_period(ankle, traj.period) if outcome == "sway" else None),
        "amplitude_rate_per_s": rate,
        "peak_abs_tau_ankle": _finite_or_none(np.abs(tau_a).max()),
        "rms_tau_ankle": _finite_or_none(np.sqrt(np.mean(tau_a**2))),
        "knee_min_deg": _finite_or_none(q_deg[:, 1].min()),
        "knee_max_deg": _finite_or_none(q_deg[:, 1].max()),
        "hip_min_deg": _finite_or_none(q_deg[:, 2].min()),
        "hip_max_deg": _finite_or_none(q_deg[:, 2].max()),
    }
    out.update(effort(traj, p, window))
    out["peak_abs_muscle_strain"] = _finite_or_none(np.abs(muscle_strain(q_true, p)).max())
    return out
