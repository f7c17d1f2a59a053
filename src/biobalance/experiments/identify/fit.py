"""Output-error identification: fit the robot's deviations to its logged joint angles.

For candidate parameters theta the logged pulses are replayed open loop through the robot's
physics (:func:`~biobalance.experiments.identify.replay.replay`), and the residual is the
simulated minus the measured potentiometer angle at every logged sample [deg].
``scipy.optimize.least_squares`` (trust-region reflective, bounded, finite-difference
Jacobian) minimises its sum of squares over theta, scaled to the prior ranges
(x = (theta - nominal) / half_range, bounds |x| <= ``BOUND_FACTOR``).

Why scipy and not ``mujoco.sysid``: the installed mujoco 4.0.1 ships the ``mujoco.sysid``
package, but importing it gives an empty module (its dependencies, absl among them, are not
installed: its ``__init__`` swallows the ModuleNotFoundError), and its rollouts are MuJoCo
models driven through MuJoCo actuators' ``ctrl``; this robot's actuators are Python (servo
latch, speed limit, dead band, springs with slack and stall applied as ``qfrc_applied``,
``sim.servo_robot``), which its rollout cannot step. Its own optimiser is
scipy's ``least_squares`` too, and its intervals are the same (J^T J)^-1 s^2 formula.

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
a discrete effect a finite-difference Jacobian cannot see: it is found first by a grid search
at the nominal parameters, per log, and held.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params
from biobalance.config.robot import Robot
from biobalance.experiments.identify.deviation import PRIORS, Deviation
from biobalance.experiments.identify.replay import RunLog, replay
from biobalance.hardware.config import HardwareConfig

__all__ = [
    "BOUND_FACTOR",
    "COARSE_NFEV",
    "DEFAULT_FIT",
    "DIVERGED_RMS_DEG",
    "FIT_JOINTS",
    "PHASE_ROUNDS",
    "Estimate",
    "Identification",
    "hac_covariance",
    "identify",
    "rounding_covariance",
]

#: What ``identify`` fits by default: what an excitation of the held robot (fixed feet) moves.
#: The feet's mass does not act on welded feet, and the soft spring's stiffness only adds
#: the same force on both sides of a joint while the wires stay taut.
DEFAULT_FIT = (
    "stiff_scale",
    "servo_speed_scale",
    "mass_scale_trunk",
    "com_scale_trunk",
    "trunk_inertia_scale",
    "sensor_offset_deg_ankle",
    "sensor_offset_deg_knee",
    "sensor_offset_deg_hip",
    "slack_offset_deg_ankle",
    "slack_offset_deg_knee",
    "slack_offset_deg_hip",
)
#: The joints the residual compares by default: knee and hip. The ankle's mode (the whole
#: robot on its ankle springs, ~1.6 Hz, damping ratio ~0.01) rings through the whole run, and
#: its phase is set by command timing to the millisecond, which the log cannot pin down: on
#: an emulated run over a pty the fit with the ankle put the stiff spring 5 % and the trunk
#: mass 7 % off, outside their own intervals; without it, 2 % and 4 %, inside them
#: (docs/sim-to-real.md).
FIT_JOINTS = ("knee", "hip")
BOUND_FACTOR = 1.5  # the search box: 1.5 x the prior range, so a truth at its edge is inside
#: [estimate] An rms residual above this after the fit means the model did not follow the
#: robot at all (the potentiometers' step is 0.26 deg; a good fit is near it).
DIVERGED_RMS_DEG = 5.0
Z95 = 1.959963984540054  # two-sided 95 % normal quantile
#: [estimate] The autocorrelation below which the residuals count as uncorrelated when
#: choosing the HAC bandwidth: above the ~1/sqrt(n) ~ 0.01 noise of an estimate from 10^4
#: samples, low enough that a ringing error's long tail is inside the window.
ACF_CUTOFF = 0.1
#: [estimate] Least-squares steps of each coarse fit of the phase search: enough to tell
#: which phase leads to the lowest valley (a full fit follows from the best one).
COARSE_NFEV = 1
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
    correlation : numpy.ndarray
        The estimates' correlation matrix.
    hac_lag : int
        The HAC bandwidth L [samples].
    effective_samples : float
        Residuals m over their integrated autocorrelation time.
    residuals : int
        Residuals m (samples x joints x logs).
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
    correlation: np.ndarray
    hac_lag: int = 0
    effective_samples: float = math.nan
    residuals: int = 0

    def deviation(self) -> Deviation:
        """The identifiable estimates as a deviation (the rest nominal).

        Returns
        -------
        Deviation
        """
        return Deviation({e.name: e.value for e in self.estimates if e.identifiable})


def hac_covariance(
    jac: np.ndarray, res: np.ndarray, lengths: list[int], n_out: int = 3
) -> tuple[np.ndarray, int, float]:
    """Newey-West (HAC) covariance of least-squares estimates with serially correlated residuals.

    Parameters
    ----------
    jac : numpy.ndarray, shape (m, n)
        The residuals' Jacobian at the optimum (rows: log by log, sample by sample, the
        ``n_out`` outputs of a sample together).
    res : numpy.ndarray, shape (m,)
        The residuals at the optimum.
    lengths : list of int
        Samples per log (sum(lengths) * n_out == m); logs are independent of each other.
    n_out : int
        Outputs per sample (3 joint angles).

    Returns
    -------
    cov : numpy.ndarray, shape (n, n)
        The covariance of the estimates (the Jacobian's units).
    lag : int
        The bandwidth L used [samples].
    effective : float
        m / tau, tau the residuals' integrated autocorrelation time with the same weights.
    """
    m, n = jac.shape
    scores, acfs, start = [], [], 0
    for length in lengths:
        j = jac[start : start + n_out * length].reshape(length, n_out, n)
        r = res[start : start + n_out * length].reshape(length, n_out)
        start += n_out * length
        scores.append(np.einsum("tjk,tj->tk", j, r))
        # the residuals' autocorrelation, per output, through the FFT (zero-padded)
        rc = r - r.mean(axis=0)
        f = np.fft.rfft(rc, 2 * length, axis=0)
        ac = np.fft.irfft(f * np.conj(f), axis=0)[:length]
        acfs.append(ac / np.maximum(ac[:1], 1e-300))
    shortest = min(lengths)
    rho = np.mean([a[:shortest].mean(axis=1) for a in acfs], axis=0)
    above = np.flatnonzero(np.abs(rho[: max(2, shortest // 4)]) >= ACF_CUTOFF)
    # Twice the lag where it dies out: Bartlett's taper then weighs every lag that still
    # correlates by at least one half (Bartlett's estimate is biased low by sum w_l rho_l
    # short of the long-run sum; persistent errors need the wider window).
    lag = min(2 * (int(above[-1]) + 1), max(2, shortest // 4)) if above.size else 1
    w = 1.0 - np.arange(lag + 1) / (lag + 1)
    meat = np.zeros((n, n))
    for g in scores:
        meat += g.T @ g
        for ell in range(1, min(lag, g.shape[0] - 1) + 1):
            gamma = g[ell:].T @ g[:-ell]
            meat += w[ell] * (gamma + gamma.T)
    bread = np.linalg.pinv(jac.T @ jac)
    cov = bread @ meat @ bread * m / max(m - n, 1)
    # a direction the residuals do not see has no information: infinite variance, not the
    # zero pinv would give it
    ev, vec = np.linalg.eigh(jac.T @ jac)
    blind = ev <= 1e-9 * max(float(ev.max()), 1e-300)
    for i in np.flatnonzero(np.any(np.abs(vec[:, blind]) > 1e-6, axis=1)):
        cov[i, i] = math.inf
    tau = max(1.0, 1.0 + 2.0 * float(np.sum(w[1:] * rho[1 : lag + 1])))
    return cov, lag, m / tau


def rounding_covariance(
    jac: np.ndarray, readings: list[np.ndarray], steps_deg: np.ndarray
) -> np.ndarray:
    """The estimates' covariance from the potentiometers' rounding, constant while a reading holds.

    The rounding error round(x) - x depends on the joint angle x alone, so while x moves by
    less than a count it is nearly one error (uniform over a count: variance step^2 / 12),
    whether the reading flickers between two counts or not; a stretch ends where the angle
    has moved a whole count from the stretch's start, and stretches are taken as independent.
    Through the least-squares map P = (J^T J)^-1 J^T that is
    sum_stretches step^2 / 12 (sum_{t in stretch} P_t)(sum_{t in stretch} P_t)^T. A held
    posture is one long stretch, which no window of residual autocorrelation can see.

    Parameters
    ----------
    jac : numpy.ndarray, shape (m, n)
        The Jacobian (rows log by log, sample by sample, the fitted joints together).
    readings : list of numpy.ndarray
        Per log, shape (samples, joints): the fitted joints' angles (the fitted model's,
        which the readings round) [deg].
    steps_deg : numpy.ndarray, shape (joints,)
        Each fitted joint's potentiometer step [deg].

    Returns
    -------
    numpy.ndarray, shape (n, n)
        The covariance (the Jacobian's units).
    """
    pmap = np.linalg.pinv(jac)  # (n, m)
    n = jac.shape[1]
    cov = np.zeros((n, n))
    start = 0
    for q in readings:
        length, n_out = q.shape
        block = pmap[:, start : start + length * n_out].reshape(n, length, n_out)
        start += length * n_out
        for j in range(n_out):
            starts, ref = [0], q[0, j]
            for t in np.flatnonzero(np.abs(np.diff(q[:, j])) > 0) + 1:
                if abs(q[t, j] - ref) >= steps_deg[j]:  # a whole count on: a new stretch
                    starts.append(int(t))
                    ref = q[t, j]
            edges = np.array(starts[1:], dtype=int)
            sums = np.add.reduceat(block[:, :, j], np.r_[0, edges], axis=1)  # (n, stretches)
            cov += steps_deg[j] ** 2 / 12.0 * (sums @ sums.T)
    return cov


def _deviation(names: tuple[str, ...], x: np.ndarray) -> Deviation:
    pairs = zip(names, x, strict=True)
    return Deviation({n: PRIORS[n].nominal + float(v) * PRIORS[n].half_range for n, v in pairs})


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
    progress : callable, optional
        Called with a one-line note after each stage.

    Returns
    -------
    Identification

    Raises
    ------
    InputError
        Unknown names, or a fit that diverged (non-finite, or rms above
        :data:`DIVERGED_RMS_DEG`).
    """
    unknown = [n for n in names if n not in PRIORS]
    if unknown or not names:
        raise InputError(f"identify: unknown parameter(s) {', '.join(unknown) or '(none)'}")
    if not joints or any(j not in JOINTS for j in joints):
        raise InputError(f"identify: joints must be some of {', '.join(JOINTS)}")
    cols = [JOINTS.index(j) for j in joints]
    say = progress or (lambda _msg: None)
    count = {"n": 0}

    def sim(dev: Deviation, k: int, phase: float) -> np.ndarray:
        count["n"] += 1
        return replay(logs[k], hw, p, robot, dev, phase, feet=feet)

    nominal = Deviation()
    period = 1.0 / hw.servo_model.update_rate_hz
    phases = [0.0] * len(logs)

    def find_phases(dev: Deviation, step_s: float) -> None:
        for k, log in enumerate(logs):
            grid = np.arange(0.0, period, step_s)
            errs = [np.nanmean((sim(dev, k, ph) - log.q_deg)[:, cols] ** 2) for ph in grid]
            phases[k] = float(grid[int(np.nanargmin(errs))])

    def residual(x: np.ndarray) -> np.ndarray:
        dev = _deviation(names, x)
        r = [(sim(dev, k, phases[k]) - log.q_deg)[:, cols] for k, log in enumerate(logs)]
        r = np.concatenate([e.ravel() for e in r])
        return np.where(np.isfinite(r), r, PENALTY_DEG)

    def solve(x0: np.ndarray, nfev: int):
        try:
            return least_squares(
                residual,
                x0,
                bounds=(-BOUND_FACTOR, BOUND_FACTOR),
                diff_step=5e-2,
                x_scale=1.0,
                max_nfev=nfev,
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise InputError(f"identify: the fit diverged ({exc})") from None

    x = np.zeros(len(names))
    rms0 = math.inf
    # The phase and the parameters trade off (a later servo frame looks like a slower servo
    # or a softer spring): a short fit from each phase of a coarse grid (all logs alike),
    # the best one refined on a 1 ms grid per log, then the full fit.
    best = None
    for ph in np.arange(0.0, period, phase_step_s):
        phases[:] = [float(ph)] * len(logs)
        rms0 = min(rms0, float(np.sqrt(np.mean(residual(np.zeros(len(names))) ** 2))))
        res = solve(np.zeros(len(names)), COARSE_NFEV)
        if best is None or res.cost < best[0]:
            best = (res.cost, float(ph), res.x)
    assert best is not None
    phases[:] = [best[1]] * len(logs)
    x = best[2]
    say(f"nominal model: best rms {rms0:.3f} deg; coarse fits: phase {1e3 * best[1]:.0f} ms")
    find_phases(_deviation(names, x), 0.001)
    res = solve(x, max_nfev)
    # Phase and parameters trade off, so alternate: the phase again at the fitted
    # parameters, and the fit again from there, until the phase stays (at most PHASE_ROUNDS).
    for _ in range(PHASE_ROUNDS):
        before = list(phases)
        find_phases(_deviation(names, res.x), 0.001)
        if phases == before:
            break
        res = solve(res.x, max_nfev)
    say(
        f"fit: rms {np.sqrt(np.mean(res.fun**2)):.3f} deg, servo frame phase "
        f"{', '.join(f'{1e3 * ph:.0f}' for ph in phases)} ms"
    )
    rms = float(np.sqrt(np.mean(res.fun**2)))
    if not math.isfinite(rms) or rms > DIVERGED_RMS_DEG or np.any(res.fun == PENALTY_DEG):
        raise InputError(
            f"identify: the fit diverged (rms {rms:.2f} deg after {count['n']} replays; the "
            "model does not follow the log: check the hardware file, --feet and the log)"
        )
    say(f"fitted: rms {rms:.3f} deg after {count['n']} replays ({res.message})")
    J = res.jac
    m, n = J.shape
    s2 = float(res.fun @ res.fun) / max(m - n, 1)
    naive = np.sqrt(np.maximum(np.diag(s2 * np.linalg.pinv(J.T @ J)), 0.0))
    cov, lag, n_eff = hac_covariance(J, res.fun, [log.t_s.size for log in logs], len(cols))
    steps = np.array([_pot_step(hw, JOINTS[c]) for c in cols])
    fitted_dev = _deviation(names, res.x)
    fitted = [sim(fitted_dev, k, phases[k]) for k in range(len(logs))]
    cov = cov + rounding_covariance(J, [np.nan_to_num(f[:, cols]) for f in fitted], steps)
    sd_x = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd_x, sd_x)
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
        correlation=corr,
        hac_lag=lag,
        effective_samples=n_eff,
        residuals=m,
    )
