"""The fit residuals' statistics: the estimates' covariance under serially correlated residuals
(Newey-West HAC) and under the potentiometers' rounding, and the noise floor a perfect model
would leave. ``identify.fit`` uses them; its module docstring says why each is needed.
"""

from __future__ import annotations

import math

import numpy as np

from biobalance.config.params import JOINTS
from biobalance.experiments.identify.replay import RunLog

__all__ = ["ACF_CUTOFF", "hac_covariance", "noise_floor", "rounding_covariance"]

#: [estimate] The autocorrelation below which the residuals count as uncorrelated when
#: choosing the HAC bandwidth: above the ~1/sqrt(n) ~ 0.01 noise of an estimate from 10^4
#: samples, low enough that a ringing error's long tail is inside the window.
ACF_CUTOFF = 0.1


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


def noise_floor(logs: list[RunLog], joints: tuple[str, ...], steps_deg: np.ndarray) -> float:
    """The residual rms the measurement alone explains: what a perfect model would leave.

    Two parts, per joint. White sensor noise of variance s^2, estimated from the log itself by
    its second differences: q[t+1] - 2 q[t] + q[t-1] has variance 6 s^2 from the noise,
    while the motion adds only q'' dt^2 (~1e-3 deg at 1 kHz in an excitation). And the
    potentiometer's rounding, uniform over a count (variance step^2 / 12). A reading the
    noise dithers shows both in its second differences; an undithered one holds a count
    for many samples, its second differences see only the count changes and miss most of
    the rounding: so each joint's variance is the larger of the two, not their sum.

    Parameters
    ----------
    logs : list of RunLog
        The logs fitted.
    joints : tuple of str
        The joints the residual compares.
    steps_deg : numpy.ndarray, shape (joints,)
        Their potentiometers' steps [deg] (0: no rounding).

    Returns
    -------
    float
        The floor [deg rms] over the compared joints, as the fit's rms is taken.
    """
    var = []
    for joint, step in zip(joints, steps_deg, strict=True):
        c = JOINTS.index(joint)
        d2 = np.concatenate([np.diff(log.q_deg[:, c], 2) for log in logs])
        var.append(max(float(np.mean(d2**2)) / 6.0, float(step) ** 2 / 12.0))
    return math.sqrt(float(np.mean(var)))
