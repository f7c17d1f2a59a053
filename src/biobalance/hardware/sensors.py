"""Joint-angle sensing on the robot: potentiometer calibration and velocity estimation.

The paper's robot has potentiometers at the right leg's ankle, knee and hip, "calibrated to
read out the values of each joint angle in degrees", sampled at 1000 Hz (Section 3.1). Here:

    angle_deg = sign * (counts - counts_at_zero) * deg_per_count     (paper's sign convention)

Calibration, from recorded (counts, known angle) pairs:

- :func:`two_point`: two postures (e.g. upright = 0 deg and a jig at +10 deg),
- :func:`least_squares`: any number of pairs, fitted by linear least squares, with the
  residual RMS reported so a bad point shows.

Velocity: the controller's derivative term needs theta_dot, which the robot does not measure.
:class:`VelocityFilter` differentiates the angle and low-passes the difference with a
first-order filter (time constant ``tau_s``): qd[k] = a qd[k-1] + (1 - a)(q[k] - q[k-1]) / T,
a = exp(-T / tau_s). It is exact for a ramp after the transient and attenuates the
quantisation steps of a 10-bit reading. That is the paper's form ("difference").

The alternative ("kalman", a hardware file's ``[control] velocity_estimate``) is the
steady-state Kalman filter of a constant-velocity model, an alpha-beta tracker (Kalata 1984,
IEEE Trans. Aerosp. Electron. Syst. 20:174): predict x' = x + T v, then with the residual
r = q - x', x = x' + alpha r and v = v + (beta / T) r. Its gains follow from the tracking index
lambda = sigma_a T^2 / sigma_m of the reading's noise sigma_m [rad] and the motion's white
acceleration sigma_a [rad/s^2] (:func:`alpha_beta`). The difference filter is the same
recursion with alpha = 1 (the position is the reading) and beta = 1 - a, so one function
(:func:`filter_velocity`) runs both. With alpha < 1 the controller's angle is the filtered x,
not the reading. Either may look ``ahead_s`` into the future, x + ahead_s v: a prediction over
the command interval and the servos' lag (``[control] predict_s``).

Angle sources implement ``read_counts() -> np.ndarray`` (3,) of raw counts in joint order
ankle, knee, hip: the Maestro's analog inputs, the emulator, or any other A/D hardware
(write a class with that one method).

The A/D line. The paper read its potentiometers through a UEI PD2-MF board (a PCI card, read
through its vendor's driver). A/D hardware reached over a serial line (a microcontroller
bridge, or ``biobalance emulate``'s ``<link>.adc``) speaks the line protocol of
:class:`biobalance.hardware.emulator.AdcHandler`; ``biobalance.hardware.link.AdcPots`` is the
host's side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numba import njit

from biobalance.config.errors import InputError

__all__ = [
    "AngleSource",
    "Calibration",
    "VelocityFilter",
    "alpha_beta",
    "filter_velocity",
    "least_squares",
    "pot_reading",
    "two_point",
]


class AngleSource(Protocol):
    """Anything that reads the three potentiometers (a Maestro, an A/D board, an emulator).

    A source derives from this class and gives :meth:`read_counts`; one that waits for a
    reply on a line also gives :meth:`limit_wait_s`.
    """

    def read_counts(self) -> np.ndarray:
        """Raw readings of the ankle, knee and hip potentiometers.

        Returns
        -------
        numpy.ndarray
            Shape (3,), in counts; raise TimeoutError when a reading is missing.
        """
        ...

    def limit_wait_s(self, wait_s: float) -> None:
        """Wait at most ``wait_s`` for a reply from now on; by default nothing (a source with
        no reply to wait on, or one that keeps its own wait).

        Parameters
        ----------
        wait_s : float
            The longest wait for a reply [s] (the runner's watchdog, once the first reading is
            in: a later reply is a fault anyway).
        """


@dataclass(frozen=True)
class Calibration:
    """Counts -> degrees for one potentiometer (paper's sign convention).

    Parameters
    ----------
    counts_at_zero : float
        The reading at 0 deg [counts].
    deg_per_count : float
        Slope [deg/count], > 0.
    sign : int
        +1 if the reading grows as the limb above pitches forward, -1 otherwise.
    """

    counts_at_zero: float
    deg_per_count: float
    sign: int = 1

    def degrees(self, counts: float | np.ndarray) -> float | np.ndarray:
        """The joint angle a reading stands for.

        Parameters
        ----------
        counts : float or numpy.ndarray
            Raw reading(s) [counts].

        Returns
        -------
        float or numpy.ndarray
            ``sign * (counts - counts_at_zero) * deg_per_count`` [deg].
        """
        c = np.asarray(counts, dtype=float)
        return self.sign * (c - self.counts_at_zero) * self.deg_per_count

    def counts(self, degrees: float | np.ndarray) -> float | np.ndarray:
        """The inverse of :meth:`degrees`: the reading a joint angle gives.

        Parameters
        ----------
        degrees : float or numpy.ndarray
            Joint angle(s) in the paper's convention (+ = the limb above forward) [deg].

        Returns
        -------
        float or numpy.ndarray
            The reading [counts], unrounded.
        """
        d = np.asarray(degrees, dtype=float)
        return self.counts_at_zero + self.sign * d / self.deg_per_count


def two_point(counts_a: float, deg_a: float, counts_b: float, deg_b: float) -> Calibration:
    """Calibration through two postures.

    Parameters
    ----------
    counts_a, deg_a : float
        First reading [counts] and the angle it was taken at [deg].
    counts_b, deg_b : float
        Second ones; ``counts_b`` must differ from ``counts_a`` (InputError).

    Returns
    -------
    Calibration
        The line through both points; its sign follows the slope.
    """
    if counts_a == counts_b:
        raise InputError("calibration: the two readings are equal; move the joint further")
    slope = (deg_b - deg_a) / (counts_b - counts_a)  # deg per count, signed
    sign = 1 if slope > 0 else -1
    return Calibration(counts_at_zero=counts_a - deg_a / slope, deg_per_count=abs(slope), sign=sign)


def least_squares(counts: np.ndarray, degrees: np.ndarray) -> tuple[Calibration, float]:
    """Fit degrees = slope * counts + offset to recorded pairs, by linear least squares.

    Parameters
    ----------
    counts : numpy.ndarray
        Readings [counts], at least two distinct (InputError otherwise).
    degrees : numpy.ndarray
        The known angle of each [deg].

    Returns
    -------
    calibration : Calibration
        The fitted line.
    rms : float
        RMS residual [deg]: a bad point shows here.
    """
    c = np.asarray(counts, dtype=float)
    d = np.asarray(degrees, dtype=float)
    if c.size < 2 or np.ptp(c) == 0:
        raise InputError("calibration: need at least two distinct readings")
    A = np.column_stack([c, np.ones_like(c)])
    (slope, offset), *_ = np.linalg.lstsq(A, d, rcond=None)
    rms = float(np.sqrt(np.mean((A @ (slope, offset) - d) ** 2)))
    sign = 1 if slope > 0 else -1
    return Calibration(counts_at_zero=-offset / slope, deg_per_count=abs(slope), sign=sign), rms


def alpha_beta(period_s: float, noise_rad: float, accel_rad_s2: float) -> tuple[float, float]:
    """The steady-state Kalman gains of a constant-velocity model (module docstring).

    Kalata's closed form: lambda = sigma_a T^2 / sigma_m, r = (4 + lambda - sqrt(8 lambda +
    lambda^2)) / 4, alpha = 1 - r^2, beta = 2 (2 - alpha) - 4 sqrt(1 - alpha).

    Parameters
    ----------
    period_s : float
        Sample period T [s].
    noise_rad : float
        Standard deviation of one reading's error sigma_m [rad], > 0.
    accel_rad_s2 : float
        Standard deviation of the motion's white acceleration sigma_a [rad/s^2], > 0.

    Returns
    -------
    (float, float)
        alpha and beta, both in (0, 1).
    """
    lam = accel_rad_s2 * period_s**2 / noise_rad
    r = (4.0 + lam - math.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    beta = 2.0 * (2.0 - alpha) - 4.0 * math.sqrt(1.0 - alpha)
    return alpha, beta


@dataclass
class VelocityFilter:
    """The joints' angle and velocity the controller gets from the sampled angles [rad].

    The owner of :func:`filter_velocity`'s state; the compiled twin runs the same function on
    this object's :attr:`state`. By default the paper's filtered difference; with ``alpha``
    below 1 the alpha-beta tracker (module docstring), ``beta`` then its velocity gain.

    Parameters
    ----------
    period_s : float
        Sample period T [s].
    tau_s : float
        Time constant of the first-order low-pass of the difference [s] (alpha = 1 only).
    alpha : float
        The position gain: 1 = the reading itself (the filtered difference).
    beta : float, optional
        The velocity gain where alpha < 1 (:func:`alpha_beta`).
    ahead_s : float
        The controller's angle is the estimate predicted this far ahead [s] (0: now).

    Attributes
    ----------
    a : float
        The velocity recursion's coefficient: exp(-T / tau), or 1 - beta.
    state : numpy.ndarray, shape (3, 3)
        Row 0 the last angle estimate [rad], row 1 the rate [rad/s]; row 2 [0] 1 once there is
        a last sample, [1] 1 - alpha, [2] ``ahead_s``.
    """

    period_s: float
    tau_s: float = 0.005  # [estimate] 5 ms: passes the ~1-2 Hz sway, cuts 10-bit steps
    alpha: float = 1.0
    beta: float | None = None
    ahead_s: float = 0.0
    state: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)), repr=False)

    def __post_init__(self) -> None:
        if self.alpha < 1.0 and self.beta is not None:
            self.a = 1.0 - self.beta
        else:
            self.a = math.exp(-self.period_s / self.tau_s)
        self.state[2, 1] = 1.0 - self.alpha
        self.state[2, 2] = self.ahead_s

    @classmethod
    def of(cls, period_s: float, control: Any) -> VelocityFilter:
        """The estimator a hardware file's ``[control]`` section asks for.

        Parameters
        ----------
        period_s : float
            Sample period [s].
        control : ControlConfig
            Its ``velocity_estimate``, ``velocity_filter_s``, ``estimate_noise_deg``,
            ``estimate_accel_rad_s2`` and ``predict_s``.

        Returns
        -------
        VelocityFilter
        """
        ahead = control.predict_s
        if control.velocity_estimate == "kalman":
            alpha, beta = alpha_beta(
                period_s, math.radians(control.estimate_noise_deg), control.estimate_accel_rad_s2
            )
            return cls(period_s, control.velocity_filter_s, alpha, beta, ahead)
        return cls(period_s, control.velocity_filter_s, ahead_s=ahead)

    def estimate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Take the next sample: the angle and velocity the controller uses.

        Parameters
        ----------
        q : numpy.ndarray
            Joint angles read [rad], shape (3,).

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            The angle [rad] (the reading itself for the filtered difference without a
            prediction) and the velocity [rad/s] (zeros at the first sample).
        """
        qc = np.array(q, dtype=float)
        qd = np.empty(3)
        filter_velocity(self.state, self.a, self.period_s, qc, qd)
        return qc, qd


@njit(cache=True, nogil=True, inline="always")
def filter_velocity(
    state: np.ndarray, a: float, period_s: float, q: np.ndarray, qd: np.ndarray
) -> None:
    """One sample of the estimate (module docstring): the filtered difference
    qd = a qd + (1 - a) (q - q_last) / T, or the alpha-beta tracker where state[2, 1] > 0.

    Parameters
    ----------
    state : numpy.ndarray, shape (3, 3)
        :attr:`VelocityFilter.state`; advanced.
    a : float
        exp(-T / tau), or 1 - beta.
    period_s : float
        T [s].
    q : numpy.ndarray, shape (3,)
        This sample's angles [rad]; with the tracker or a prediction, replaced by the angle the
        controller uses (x + ahead v).
    qd : numpy.ndarray, shape (3,)
        Receives the velocity [rad/s] (zeros at the first sample).
    """
    gain = state[2, 1]  # 1 - alpha: 0 for the filtered difference, whose angle is the reading
    ahead = state[2, 2]
    if state[2, 0] == 0.0:
        state[2, 0] = 1.0
        for j in range(3):
            state[0, j] = q[j]
            qd[j] = state[1, j]
            q[j] = q[j] + ahead * state[1, j] if ahead != 0.0 else q[j]
        return
    for j in range(3):
        if gain == 0.0:
            state[1, j] = a * state[1, j] + (1 - a) * (q[j] - state[0, j]) / period_s
            state[0, j] = q[j]
        else:
            x = state[0, j] + period_s * state[1, j]  # the prediction to this sample
            r = q[j] - x
            state[0, j] = x + (1.0 - gain) * r
            state[1, j] = state[1, j] + (1 - a) * r / period_s
        qd[j] = state[1, j]
        if gain != 0.0 or ahead != 0.0:
            q[j] = state[0, j] + ahead * state[1, j]


@njit(cache=True, nogil=True, inline="always")
def pot_reading(pots: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """What calibrated potentiometers read at the angles q: each rounded to its counts.

    counts = round(counts_at_zero + q / step) (ties to even), angle = (counts -
    counts_at_zero) x step, with the signed step in rad per count (the paper's sign
    convention, as :class:`Calibration`).

    Parameters
    ----------
    pots : numpy.ndarray, shape (2, 3)
        Row 0 counts at zero, row 1 signed rad per count, per joint.
    q : numpy.ndarray, shape (3,)
        Joint angles [rad].
    out : numpy.ndarray, shape (3,)
        Receives the readings [rad].
    """
    for j in range(3):
        counts = np.rint(pots[0, j] + q[j] / pots[1, j])
        out[j] = (counts - pots[0, j]) * pots[1, j]
