"""Disturbances, composable, from the parameters' ``[disturbances]`` table (or the CLI).

- initial conditions on any joint: ``initial.q_rad`` / ``initial.qd_rad_s`` (not here);
- pushes: a force [N] (x, z) on a body's centre of mass over a time window;
- floor translation: rectangular pulses of floor acceleration along x, as in the platform
  perturbations of Jo and Massaquoi (2004), cited by the paper. The robot is simulated in the
  floor's frame, where an accelerating floor is exactly an inertial force -m_i a(t) on every
  body's centre of mass (no rotation, so no other fictitious forces);
- sensor errors on the measured angles: Gaussian noise (seeded) and a constant bias;
- a transmission delay in the feedback path, a whole number of controller samples.

Forces are evaluated at each controller sample and held over it (1 ms resolution). The
quantities the plant receives are logged (``push_fx_N``, ``push_fz_N``, ``floor_accel_m_s2``)
so tests and users can check timing, magnitude and frame against the log, and so are the true
angles and velocities (``q_true_*``, ``qd_true_*``) beside the measured ``q_*``, ``qd_*``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

from biobalance.config.errors import InputError
from biobalance.config.params import Params

__all__ = ["COLUMNS", "Disturbances", "sensor_errors"]

# The columns a run with disturbances logs after the plant's: what the plant received, and
# the robot's true state beside the measured q, qd.
COLUMNS = (
    "push_fx_N",
    "push_fz_N",
    "floor_accel_m_s2",
    "q_true_ankle",
    "q_true_knee",
    "q_true_hip",
    "qd_true_ankle",
    "qd_true_knee",
    "qd_true_hip",
)


@dataclass
class Disturbances:
    """Everything that acts on the loop from outside the controller and the robot.

    Parameters
    ----------
    model : mujoco.MjModel
        The plant's model (body names for pushes, body masses for floor motion).
    p : Params
        The ``[disturbances]`` table.
    period : float
        Controller sample period [s]; forces are held per sample.

    Attributes
    ----------
    delay_samples : int
        The feedback delay in samples.

    Raises
    ------
    InputError
        For a push shorter than a sample or on an unknown body, or a delay that is not a
        whole number of samples.
    """

    model: mujoco.MjModel
    p: Params
    period: float
    _push_bodies: list[int] = field(default_factory=list)
    _rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        d = self.p.disturbances
        for push in d.pushes:
            if push.duration_s < self.period:
                raise InputError(
                    f"disturbances.pushes: a {push.duration_s:g} s push is shorter "
                    f"than a controller sample ({self.period:g} s); forces are held "
                    "per sample"
                )
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, push.body)
            if bid < 0:
                raise InputError(f"disturbances.pushes: no body named '{push.body}' in the robot")
            self._push_bodies.append(bid)
        self._rng = np.random.default_rng(d.noise_seed)
        n = d.feedback_delay_s / self.period
        if abs(n - round(n)) > 1e-9:
            raise InputError(
                f"disturbances.feedback_delay_s={d.feedback_delay_s} is not a whole "
                f"number of controller samples ({self.period:g} s)"
            )
        self.delay_samples = round(n)
        self.bias_rad = np.radians(d.sensor_bias_deg)
        self.noisy = bool(any(d.sensor_noise_deg))
        # sensor_errors' delay line: the last delay_samples + 1 readings, and the sample count
        self.history = np.zeros((2, self.delay_samples + 1, 3))
        self.k = 0

    def forces(self, t: float, xfrc: np.ndarray) -> tuple[float, float, float]:
        """The external forces of the sample at a time, held over the sample.

        Parameters
        ----------
        t : float
            Sample time [s].
        xfrc : numpy.ndarray, shape (nbody, 6)
            Receives force [N] and torque [N m] on each body's centre of mass, world frame:
            the pushes, and the inertial force -m_i a(t) of floor motion (the robot is
            simulated in the floor's frame).

        Returns
        -------
        push_fx, push_fz : float
            Total push force, x and z [N].
        floor_accel : float
            The floor's acceleration [m/s^2]: the sum of the pulses active at ``t``.
        """
        xfrc[:] = 0.0
        fx = fz = 0.0
        for push, bid in zip(self.p.disturbances.pushes, self._push_bodies, strict=True):
            if push.start_s <= t < push.start_s + push.duration_s:
                xfrc[bid, 0] += push.force_N[0]
                xfrc[bid, 2] += push.force_N[1]
                fx += push.force_N[0]
                fz += push.force_N[1]
        pulses = self.p.disturbances.floor_accel
        a = sum(accel for start, dur, accel in pulses if start <= t < start + dur)
        if a:
            xfrc[:, 0] -= self.model.body_mass * a  # inertial force in the floor's frame
        return fx, fz, a

    def noise_draws(self, n: int) -> np.ndarray:
        """The sensor noise of the next ``n`` samples, drawn as :meth:`measured` draws it.

        The generator's draws in :meth:`measured`'s order (three per sample), for a loop
        that adds them itself (the compiled engine); the generator advances as if
        :meth:`measured` had run ``n`` times.

        Parameters
        ----------
        n : int
            Samples.

        Returns
        -------
        numpy.ndarray, shape (n, 3)
            Noise [rad] per sample and joint.
        """
        return np.radians(self.p.disturbances.sensor_noise_deg) * self._rng.standard_normal((n, 3))

    def measured(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the sensors report: bias, noise, then the feedback delay.

        Parameters
        ----------
        q : numpy.ndarray, shape (3,)
            True joint angles [rad].
        qd : numpy.ndarray, shape (3,)
            True joint velocities [rad/s].

        Returns
        -------
        q_measured : numpy.ndarray, shape (3,)
            Angles with bias and noise [rad], ``delay_samples`` old (the first reading until
            there is an older one).
        qd_measured : numpy.ndarray, shape (3,)
            Velocities [rad/s], as old.
        """
        noise = self.noise_draws(1)[0] if self.noisy else np.zeros(3)
        q_meas, qd_meas = np.empty(3), np.empty(3)
        sensor_errors(
            self.k,
            np.asarray(q, dtype=float),
            np.asarray(qd, dtype=float),
            self.bias_rad,
            noise,
            self.noisy,
            self.history,
            q_meas,
            qd_meas,
        )
        self.k += 1
        return q_meas, qd_meas


@njit(cache=True, nogil=True, inline="always")
def sensor_errors(
    k: int,
    q_true: np.ndarray,
    qd_true: np.ndarray,
    bias_rad: np.ndarray,
    noise_rad: np.ndarray,
    noisy: bool,
    history: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
) -> None:
    """Sample k's reading: the true angles plus bias and noise, then the feedback delay.

    The one form of :meth:`Disturbances.measured`, which the compiled engine calls too.

    Parameters
    ----------
    k : int
        The sample's index in the run (0 first).
    q_true, qd_true : numpy.ndarray, shape (3,)
        True joint angles [rad] and velocities [rad/s].
    bias_rad, noise_rad : numpy.ndarray, shape (3,)
        The sensors' bias and this sample's noise [rad].
    noisy : bool
        Whether noise is added (without it, no addition: a reading of -0.0 stays -0.0).
    history : numpy.ndarray, shape (2, delay + 1, 3)
        The delay line (angles, velocities) of the last readings; updated.
    q, qd : numpy.ndarray, shape (3,)
        Receive what the sensors report: ``delay`` samples old, the first reading until
        there is an older one.
    """
    slots = history.shape[1]
    delay = slots - 1
    slot = k % slots
    for j in range(3):
        history[0, slot, j] = q_true[j] + bias_rad[j]
        if noisy:
            history[0, slot, j] = history[0, slot, j] + noise_rad[j]
        history[1, slot, j] = qd_true[j]
    old = (k - delay) % slots if k >= delay else 0
    for j in range(3):
        q[j] = history[0, old, j]
        qd[j] = history[1, old, j]
