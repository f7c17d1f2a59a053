"""Output-error identification: fit the robot's deviations to its logged joint angles.

For candidate parameters theta the logged pulses are replayed open loop through the robot's
physics (:func:`~biobalance.experiments.identify.replay.replay`), and the residual is the
simulated minus the measured potentiometer angle at every logged sample [deg].
``scipy.optimize.least_squares`` (trust-region reflective, bounded, finite-difference
Jacobian) minimises its sum of squares over theta, scaled to the prior ranges
(x = (theta - nominal) / half_range, bounds |x| <= ``BOUND_FACTOR``).

Why scipy and not ``mujoco.sysid``: MuJoCo (4.0.1 and 4.2.0, the locked release) ships the
``mujoco.sysid`` package, but importing it gives an empty module (its dependencies, absl among
them, are not installed: its ``__init__`` swallows the ModuleNotFoundError), and its rollouts
are MuJoCo models driven through MuJoCo actuators' ``ctrl``; this robot's actuators are Python
(servo latch, speed limit, dead band, springs with slack and stall applied as ``qfrc_applied``,
``sim.servo_robot``), which its rollout cannot step. Its own optimiser is scipy's
``least_squares`` too, and its intervals are the same (J^T J)^-1 s^2 formula.

Confidence intervals. The textbook cov = s^2 (J^T J)^-1 (what ``mujoco.sysid`` and most
tools report) assumes independent residuals. At 1 kHz they are not: the potentiometer's
0.26 deg steps hold for tens of samples, and the command timing the log cannot pin down
(the servo frame, the runner's and emulator's scheduling) leaves errors that ring with the
robot's modes for hundreds of milliseconds; on an emulated run that formula gave intervals
50-100 times narrower than the actual errors. So the covariance is the heteroskedasticity-
and autocorrelation-consistent (HAC) sandwich of Newey and West (1987, Econometrica 55:703):

    cov = (J^T J)^-1 B (J^T J)^-1,   B = sum_l w_l (G_l + G_l^T) / (1 + [l = 0]),
    G_l = sum_t g_t g_{t-l}^T,       g_t = sum_joints J_t^T r_t  (the score of sample t),

with Bartlett weights w_l = 1 - l / (L + 1), per log (logs are independent), times
m / (m - n). The bandwidth L is where the residuals' autocorrelation (mean over joints and
logs) has died out, twice the first lag after which it stays below :data:`ACF_CUTOFF`, at
most a quarter of the log. The report also gives the effective sample count m / tau, tau = 1 + 2
sum_l w_l rho_l the integrated autocorrelation time (how many independent samples the
residuals are worth). To that is added the potentiometers' rounding (:func:`rounding_covariance`):
a reading that holds one count carries one rounding error for the whole stretch, and a held
posture is a stretch of seconds, longer than any window the autocorrelation can be estimated
over from one log (on an emulated run it doubled the sensor offset's interval, from 0.02 to
0.06 deg, and widened the mass's by a quarter, enough to cover its error). The two overlap for
short stretches, so the sum errs wide. 95 % half-width 1.96 sqrt(cov_ii). A parameter whose
95 % interval is wider than its prior range (half-width > half_range) is *not identifiable*
from these logs: reported as such and left nominal, not guessed. (scipy has no HAC
covariance and statsmodels, which has one, is not a dependency; the estimator is the dozen
lines of :func:`hac_covariance`.)

The servo frame's phase against each run (``latch_phase_s``, 0-20 ms of command latency) is
a discrete effect a finite-difference Jacobian cannot see: it is found by a grid search, per
log, alternated with the fit until it stays.

Search. The residual is no bowl: where the model's modes ring out of step with the log's, it
is a plateau (a wrong frequency leaves about the rings' rms whatever the parameters), and the
truth sits in a narrow valley of it (stiffness and trunk mass together set the knee and hip
modes; servo speed and the frame's phase together set when each step lands: on seed 12 of
docs/identification.md, the other parameters at the truth, the rms goes from 0.100 deg at the
true servo speed to 0.168 half a prior half-range off). So the fit runs in stages, each
only while the rms is above what the measurement explains (:data:`FLOOR_RATIO` x
:func:`noise_floor`):

1. from the nominal model (most robots stop here, at the cost of one fit);
2. a multi-start: a scrambled Sobol set (``scipy.stats.qmc``, fixed seed, so every run tries
   the same starts) of :data:`MULTI_STARTS` points over the prior box and the phase, each
   screened by one replay per log with its sensor offsets profiled out (an offset adds to its
   joint's reading: the residual's mean is its error), short fits (:data:`MULTI_NFEV`) from
   the :data:`MULTI_KEEP` best;
3. line scans: from the best so far, each parameter but the offsets over
   :data:`SCAN_POINTS` values across the search box, the rest held (the servo speed's valley
   is narrow in that one direction), a short fit from the best point if it is clearly lower
   (:data:`SCAN_GAIN`), at most :data:`SCAN_ROUNDS` times;
4. the full fit from the best short fit.

Goodness of fit. The parameters are reported only if the final rms is at most
:data:`FLOOR_RATIO` times the noise floor: the rms a perfect model would leave, from the
potentiometers' rounding (step / sqrt(12)) and the log's own white noise (from its second
differences, :func:`noise_floor`). Above it the model does not explain the log (a stuck fit,
or an effect ``--fit`` leaves out), and the intervals, computed from the residuals as if the
model were right, would be about the wrong minimum: ``identify`` raises instead (the CLI: one
line naming the log and the residual, exit 2, nothing written), so that no script goes on to
tune against a twin that was never identified. (A chi-square test on the whitened residuals
would reject any fit of a real log, whose timing the model cannot follow to the millisecond;
the ratio asks the practical question: is the unexplained part small beside the noise.)
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import qmc

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params
from biobalance.config.robot import Robot
from biobalance.experiments.identify.deviation import PRIORS, Deviation, canonical
from biobalance.experiments.identify.replay import RunLog, replay
from biobalance.experiments.identify.residual_stats import (
    hac_covariance,
    noise_floor,
    rounding_covariance,
)
from biobalance.hardware.config import HardwareConfig

__all__ = [
    "BOUND_FACTOR",
    "DEFAULT_FIT",
    "DIVERGED_RMS_DEG",
    "FIT_JOINTS",
    "FLOOR_RATIO",
    "MULTI_KEEP",
    "MULTI_NFEV",
    "MULTI_STARTS",
    "PHASE_ROUNDS",
    "SCAN_GAIN",
    "SCAN_POINTS",
    "SCAN_ROUNDS",
    "STOP_TOL",
    "Estimate",
    "Identification",
    "hac_covariance",
    "identify",
    "noise_floor",
    "rounding_covariance",
]

#: What ``identify`` fits by default: what an excitation of the held robot (fixed feet) moves.
#: The feet's mass does not act on welded feet, and the soft spring's stiffness only adds
#: the same force on both sides of a joint while the wires stay taut.
DEFAULT_FIT = (
    "spring_scale.stiff",
    "servo_speed_scale",
    "mass_scale.trunk",
    "com_scale.trunk",
    "inertia_scale.trunk",
    "sensor_offset_deg.ankle",
    "sensor_offset_deg.knee",
    "sensor_offset_deg.hip",
    "slack_offset_deg.ankle",
    "slack_offset_deg.knee",
    "slack_offset_deg.hip",
)
#: The joints the residual compares by default: knee and hip. The ankle's mode (the whole
#: robot on its ankle springs, ~1.6 Hz, damping ratio ~0.01) rings through the whole run, and
#: its phase is set by command timing to the millisecond, which the log cannot pin down: on
#: an emulated run over a pty the fit with the ankle put the stiff spring 5 % and the trunk
#: mass 7 % off, outside their own intervals; without it, 2 % and 4 %, inside them
#: (docs/identification.md).
FIT_JOINTS = ("knee", "hip")
BOUND_FACTOR = 1.5  # the search box: 1.5 x the prior range, so a truth at its edge is inside
#: [estimate] An rms residual above this after the fit means the model did not follow the
#: robot at all (the potentiometers' step is 0.26 deg; a good fit is near it).
DIVERGED_RMS_DEG = 5.0
Z95 = 1.959963984540054  # two-sided 95 % normal quantile
#: [estimate] Starts of the multi-start: 16 Sobol points in (parameters + phase) put one
#: within ~0.3 of a prior half-range of any point in the 2-3 directions that matter (stiffness
#: and trunk mass's valley, servo speed); each costs one replay per log.
MULTI_STARTS = 16
#: [estimate] Screened starts (lowest residual after profiling their sensor offsets) that get
#: a short fit.
MULTI_KEEP = 3
#: [estimate] Residual evaluations of each short fit (each with n more for its Jacobian):
#: from inside the truth's valley 6 reach the noise floor (seeds 12, 13 of the docs); from
#: outside, the rms stays on the plateau, and a longer fit would not leave it.
MULTI_NFEV = 6
#: [estimate] Values per parameter of a line scan: 9 over 3 prior half-ranges (1.5 x the
#: prior range), 0.375 apart, inside the servo speed's valley (~0.4 wide) at one of them.
SCAN_POINTS = 9
#: [estimate] A scan point must lower the cost (sum of squares) by 10 % to be fitted from:
#: the plateau's own ripple is a few percent.
SCAN_GAIN = 0.9
#: [estimate] Rounds of line scans: seed 1 of the docs needed one.
SCAN_ROUNDS = 2
#: [estimate] scipy's ``xtol`` and ``ftol``: a step below 1e-4 of a prior half-range, or a
#: cost change below 1e-4, is far inside every interval (the narrowest, 0.002 on servo speed,
#: is 0.007 of its half-range).
STOP_TOL = 1e-4
#: [estimate] The most the final rms may exceed the noise floor by: 1.5, i.e. the part the
#: floor does not explain, sqrt(rms^2 - floor^2), at most 1.1 x the floor. Measured
#: (docs/identification.md): fits in the truth's basin 1.01 x on twin logs (timing exact) and
#: 1.09-1.34 x over a pty (the scheduling's millisecond jitter, which the replay cannot
#: follow); fits from the nominal model stuck in a local minimum 2.1-3.0 x (0.212-0.298 deg
#: against 0.100), the best short fit of seed 12's multi-start 1.7 x.
FLOOR_RATIO = 1.5
#: [estimate] Rounds of phase search and refit after the first fit; in tests the phase
#: settles after one or two.
PHASE_ROUNDS = 3
PENALTY_DEG = 90.0  # residual for a sample after the candidate's robot diverged


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter.

    Attributes
    ----------
    name : str
        A :data:`~biobalance.experiments.identify.deviation.PRIORS` name.
    value : float
        The estimate (scale [-] or offset [deg]).
    half_width_95 : float
        Half the 95 % interval, same unit.
    identifiable : bool
        The interval is narrower than the prior range.
    naive_half_width_95 : float
        Half the 95 % interval of s^2 (J^T J)^-1, which ignores the residuals' correlation
        (shown for comparison; not used).
    """

    name: str
    value: float
    half_width_95: float
    identifiable: bool
    naive_half_width_95: float = math.nan


@dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    estimates : list of Estimate
        The fitted parameters.
    latch_phase_s : list of float
        Per log, the servo frame phase found [s].
    rms_deg, rms_nominal_deg : float
        Residual rms after the fit and at the nominal model [deg].
    measured_deg, fitted_deg, nominal_deg : list of numpy.ndarray
        Per log (n, 3): measured, fitted and nominal joint angles [deg].
    t_s : list of numpy.ndarray
        Per log, the sample times [s].
    evaluations : int
        Replays run.
    hac_lag : int
        The HAC bandwidth L [samples].
    effective_samples : float
        Residuals m over their integrated autocorrelation time.
    residuals : int
        Residuals m (samples x joints x logs).
    noise_floor_deg : float
        The rms the measurement alone explains (:func:`noise_floor`) [deg].
    """

    estimates: list[Estimate]
    latch_phase_s: list[float]
    rms_deg: float
    rms_nominal_deg: float
    measured_deg: list[np.ndarray]
    fitted_deg: list[np.ndarray]
    nominal_deg: list[np.ndarray]
    t_s: list[np.ndarray]
    evaluations: int
    hac_lag: int = 0
    effective_samples: float = math.nan
    residuals: int = 0
    noise_floor_deg: float = math.nan


def _deviation(names: tuple[str, ...], x: np.ndarray) -> Deviation:
    pairs = zip(names, x, strict=True)
    return Deviation({n: PRIORS[n].nominal + float(v) * PRIORS[n].half_range for n, v in pairs})


def _profile_offsets(
    names: tuple[str, ...], joints: tuple[str, ...], x: np.ndarray, parts: list[np.ndarray]
) -> tuple[np.ndarray, float]:
    """A start with its fitted sensor offsets moved to zero their joints' mean residual.

    A sensor offset adds to its joint's replayed reading (and moves the replay's initial
    posture by as much, a transient), so the residual's mean over that joint is, nearly, the
    offset's error: removing it ranks the starts by what the other parameters explain.

    Parameters
    ----------
    names : tuple of str
        The fitted parameters.
    joints : tuple of str
        The joints the residual compares (its columns).
    x : numpy.ndarray
        The start (scaled: (theta - nominal) / half_range).
    parts : list of numpy.ndarray
        Per log, (samples, joints): simulated minus measured at ``x`` [deg] (nan: diverged).

    Returns
    -------
    x : numpy.ndarray
        The start with those offsets moved (within the search box).
    cost : float
        Half the residuals' sum of squares after the move (least_squares' cost) [deg^2].
    """
    x = x.copy()
    r = np.concatenate(parts)
    r = np.where(np.isfinite(r), r, PENALTY_DEG)
    for i, name in enumerate(names):
        joint = name.removeprefix("sensor_offset_deg.")
        if name.startswith("sensor_offset_deg.") and joint in joints:
            c, half = joints.index(joint), PRIORS[name].half_range
            moved = min(max(x[i] - float(np.mean(r[:, c])) / half, -BOUND_FACTOR), BOUND_FACTOR)
            r[:, c] += (moved - x[i]) * half  # the reading moves with the offset
            x[i] = moved
    return x, 0.5 * float(np.sum(r**2))


def _pot_step(hw: HardwareConfig, joint: str) -> float:
    steps = [abs(pot.deg_per_count) for pot in hw.potentiometers if pot.joint == joint]
    return max(steps, default=0.0)


def identify(
    logs: list[RunLog],
    hw: HardwareConfig,
    p: Params,
    robot: Robot,
    names: tuple[str, ...] = DEFAULT_FIT,
    *,
    feet: str = "fixed",
    joints: tuple[str, ...] = FIT_JOINTS,
    phase_step_s: float = 0.004,
    max_nfev: int = 40,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> Identification:
    """Fit the deviations ``names`` to the logs by output error.

    Parameters
    ----------
    logs : list of RunLog
        One or more excitation runs (:func:`~biobalance.experiments.identify.replay.load_log`).
    hw : HardwareConfig
        The hardware file the runs used (what the pipeline believed).
    p : Params
        Plant settings.
    robot : Robot
        The robot file (the nominal masses, COM and inertias).
    names : tuple of str
        Parameters to fit (:data:`DEFAULT_FIT`).
    feet : {"fixed", "contact"}
        How the robot was held during the runs.
    joints : tuple of str
        The joints whose angles the residual compares (:data:`FIT_JOINTS`).
    phase_step_s : float
        Coarse grid step of the servo-frame phase search [s] (then refined to 1 ms).
    max_nfev : int
        Most least-squares iterations' residual evaluations (scipy's ``max_nfev``).
    workers : int, optional
        Replays run at once, in threads: the Jacobian's columns (scipy's ``workers``), the
        phase grids, the multi-start's screening and the line scans. The replay kernel
        releases the GIL, so they run in parallel; the result does not depend on it (every
        replay is independent and deterministic). None: one per CPU.
    progress : callable, optional
        Called with a one-line note after each stage.

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Unknown names, a fit that diverged (non-finite, or rms above
        :data:`DIVERGED_RMS_DEG`), or one that did not reach the noise floor (rms above
        :data:`FLOOR_RATIO` x :func:`noise_floor`).
    """
    names = tuple(canonical(n) for n in names)  # an earlier spelling read as its key
    unknown = [n for n in names if n not in PRIORS]
    if unknown or not names:
        raise InputError(f"identify: unknown parameter(s) {', '.join(unknown) or '(none)'}")
    if not joints or any(j not in JOINTS for j in joints):
        raise InputError(f"identify: joints must be some of {', '.join(JOINTS)}")
    cols = [JOINTS.index(j) for j in joints]
    say = progress or (lambda _msg: None)
    n_workers = max(1, os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise InputError(f"identify: workers must be at least 1, not {workers}")
    with ThreadPoolExecutor(n_workers) as pool:
        return _identify(logs, hw, p, robot, names, feet, joints, cols, phase_step_s, max_nfev,
                         pool.map if n_workers > 1 else map, say)  # fmt: skip


def _identify(logs, hw, p, robot, names, feet, joints, cols, phase_step_s, max_nfev, pmap, say):
    """:func:`identify`'s stages, with ``pmap`` (a map-like callable) for independent replays."""
    count = {"n": 0}
    counting = threading.Lock()

    def sim(dev: Deviation, k: int, phase: float) -> np.ndarray:
        with counting:
            count["n"] += 1
        return replay(logs[k], hw, p, robot, dev, phase, feet=feet)

    nominal = Deviation()
    period = 1.0 / hw.servo_model.update_rate_hz
    phases = [0.0] * len(logs)

    def find_phases(dev: Deviation, step_s: float) -> None:
        for k, log in enumerate(logs):
            grid = np.arange(0.0, period, step_s)

            def err(ph, k=k, log=log):
                return np.nanmean((sim(dev, k, ph) - log.q_deg)[:, cols] ** 2)

            errs = list(pmap(err, grid))
            phases[k] = float(grid[int(np.nanargmin(errs))])

    def blocks(x: np.ndarray, ph: list[float] | None = None) -> list[np.ndarray]:
        dev, ph = _deviation(names, x), phases if ph is None else ph
        return [(sim(dev, k, ph[k]) - log.q_deg)[:, cols] for k, log in enumerate(logs)]

    def flat(parts: list[np.ndarray]) -> np.ndarray:
        r = np.concatenate([e.ravel() for e in parts])
        return np.where(np.isfinite(r), r, PENALTY_DEG)

    def residual(x: np.ndarray) -> np.ndarray:
        return flat(blocks(x))

    def solve(x0: np.ndarray, nfev: int):
        try:
            return least_squares(
                residual,
                x0,
                bounds=(-BOUND_FACTOR, BOUND_FACTOR),
                diff_step=5e-2,
                x_scale=1.0,
                max_nfev=nfev,
                xtol=STOP_TOL,
                ftol=STOP_TOL,
                workers=pmap,
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise InputError(f"identify: the fit diverged ({exc})") from None

    def rms_of(res) -> float:
        return float(np.sqrt(np.mean(res.fun**2)))

    def refine(x0: np.ndarray):
        """The full fit from x0, alternating with each log's phase on a 1 ms grid (phase and
        parameters trade off) until the phase stays (at most PHASE_ROUNDS)."""
        find_phases(_deviation(names, x0), 0.001)
        res = solve(x0, max_nfev)
        for _ in range(PHASE_ROUNDS):
            before = list(phases)
            find_phases(_deviation(names, res.x), 0.001)
            if phases == before:
                break
            res = solve(res.x, max_nfev)
        return res, list(phases), True

    def short_fit(x0: np.ndarray, ph: list[float]):
        phases[:] = ph
        return solve(x0, MULTI_NFEV), list(ph), False

    def explained(fit) -> bool:
        return rms_of(fit[0]) <= FLOOR_RATIO * floor

    n = len(names)
    steps = np.array([_pot_step(hw, JOINTS[c]) for c in cols])
    floor = noise_floor(logs, joints, steps)
    # 1. The nominal model at each phase of a coarse grid (all logs alike): the report's
    #    nominal rms, and the phase the fit from the nominal model starts at.
    grid = np.arange(0.0, period, phase_step_s)

    def nominal_cost(ph: float) -> float:
        return float(np.mean(flat(blocks(np.zeros(n), [float(ph)] * len(logs))) ** 2))

    costs = list(pmap(nominal_cost, grid))
    rms0 = math.sqrt(min(costs))
    phases[:] = [float(grid[int(np.argmin(costs))])] * len(logs)
    best = refine(np.zeros(n))
    say(f"nominal model: rms {rms0:.3f} deg; the fit from it: rms {rms_of(best[0]):.3f} deg "
        f"(noise floor {floor:.3f} deg; {count['n']} replays)")  # fmt: skip
    # 2. Not at the noise floor: a local minimum (module docstring, "Search"). Multi-start:
    #    a Sobol set over the prior box and the phase, each start's sensor offsets profiled
    #    out, short fits from the MULTI_KEEP best.
    if not explained(best):

        def screen(u):
            ph = [1e-3 * math.floor(u[n] * period * 1e3)] * len(logs)
            x0 = 2.0 * u[:n] - 1.0
            return (*_profile_offsets(names, joints, x0, blocks(x0, ph)), ph)

        screened = list(pmap(screen, qmc.Sobol(n + 1, scramble=True, seed=0).random(MULTI_STARTS)))
        for x0, _, ph in sorted(screened, key=lambda s: s[1])[:MULTI_KEEP]:
            best = min(best, short_fit(x0, ph), key=lambda f: f[0].cost)
        say(f"multi-start: {MULTI_STARTS} starts, {MULTI_KEEP} short fits: rms "
            f"{rms_of(best[0]):.3f} deg ({count['n']} replays)")  # fmt: skip
    # 3. Still not: line scans. Each parameter but the profiled offsets over a grid across the
    #    search box, the rest held; a short fit from the best point if clearly lower.
    for _ in range(SCAN_ROUNDS):
        if explained(best):
            break
        phases[:] = best[1]
        cost, y = SCAN_GAIN * float(best[0].cost), None
        trials = []
        for i, name in enumerate(names):
            if name.startswith("sensor_offset_deg."):
                continue
            for v in np.linspace(-BOUND_FACTOR, BOUND_FACTOR, SCAN_POINTS):
                trial = best[0].x.copy()
                trial[i] = v
                trials.append(trial)
        for trial, c in pmap(lambda t: _profile_offsets(names, joints, t, blocks(t)), trials):
            if c < cost:  # in the scan's order, as one at a time
                cost, y = c, trial
        if y is None:
            break
        best = min(best, short_fit(y, best[1]), key=lambda f: f[0].cost)
        say(f"line scans: rms {rms_of(best[0]):.3f} deg ({count['n']} replays)")
    # 4. The full fit from the best, if that is a short fit.
    if not best[2]:
        phases[:] = best[1]
        best = refine(best[0].x)
    res = best[0]
    phases[:] = best[1]
    rms = rms_of(res)
    say(
        f"fit: rms {rms:.3f} deg, servo frame phase "
        f"{', '.join(f'{1e3 * ph:.0f}' for ph in phases)} ms"
    )
    if not math.isfinite(rms) or rms > DIVERGED_RMS_DEG or np.any(res.fun == PENALTY_DEG):
        raise InputError(
            f"identify: the fit diverged (rms {rms:.2f} deg after {count['n']} replays; the "
            "model does not follow the log: check the hardware file, --feet and the log)"
        )
    if rms > FLOOR_RATIO * floor:
        raise InputError(
            f"identify: {', '.join(str(log.path) for log in logs)}: the fit did not converge to "
            f"the noise floor: rms {rms:.3f} deg after {count['n']} replays is "
            f"{rms / floor:.1f} x the {floor:.3f} deg the potentiometers' rounding and the log's "
            f"own noise explain (at most {FLOOR_RATIO:g} x): the model cannot explain this log "
            "(check the hardware file, --feet and what --fit leaves out) or the fit is in a "
            "local minimum; nothing written"
        )
    say(f"fitted: rms {rms:.3f} deg after {count['n']} replays ({res.message})")
    J = res.jac
    m, n = J.shape
    s2 = float(res.fun @ res.fun) / max(m - n, 1)
    naive = np.sqrt(np.maximum(np.diag(s2 * np.linalg.pinv(J.T @ J)), 0.0))
    cov, lag, n_eff = hac_covariance(J, res.fun, [log.t_s.size for log in logs], len(cols))
    fitted_dev = _deviation(names, res.x)
    fitted = [sim(fitted_dev, k, phases[k]) for k in range(len(logs))]
    cov = cov + rounding_covariance(J, [np.nan_to_num(f[:, cols]) for f in fitted], steps)
    sd_x = np.sqrt(np.maximum(np.diag(cov), 0.0))
    say(f"intervals: HAC bandwidth {lag} samples, {n_eff:.0f} effective of {m} residuals")
    estimates = []
    for i, name in enumerate(names):
        pr = PRIORS[name]
        half = Z95 * sd_x[i] * pr.half_range
        estimates.append(
            Estimate(
                name,
                pr.nominal + float(res.x[i]) * pr.half_range,
                float(half),
                bool(half < pr.half_range),
                float(Z95 * naive[i] * pr.half_range),
            )
        )
    nominal_q = [sim(nominal, k, phases[k]) for k in range(len(logs))]
    return Identification(
        estimates=estimates,
        latch_phase_s=phases,
        rms_deg=rms,
        rms_nominal_deg=rms0,
        measured_deg=[log.q_deg for log in logs],
        fitted_deg=fitted,
        nominal_deg=nominal_q,
        t_s=[log.t_s for log in logs],
        evaluations=count["n"],
        hac_lag=lag,
        effective_samples=n_eff,
        residuals=m,
        noise_floor_deg=floor,
    )
