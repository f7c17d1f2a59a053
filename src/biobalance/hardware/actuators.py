"""The servos and their series-elastic springs (Fig. 6) as numba stages over plain arrays.

What a pulse on the line does to the joints, written once: the emulated robot
(:class:`~biobalance.sim.servo_robot.EmulatedRobot`) owns the state arrays and calls these,
and so do the compiled twin's loop and the identification replay.

- :func:`advance_servos`: each servo samples its latest pulse at its update rate, ignores a
  change inside its dead band, and turns toward its target at its speed limit;
- :func:`springs_torque`: each wire's stretch from its horn's and its joint's rotation,
  x = r (theta / gear - theta_taut) - s a q (``pipeline.spring_tension``), the bilinear
  spring's tension (soft travel, then stiff; slack below taut), saturated at the servo's
  stall force (back-driven above it) and zero for a servo that is off (limp); then the joint
  torques tau_j = sum of s a tension over the servos on j (``pipeline.joint_torques``).

The servo table ``c`` is :meth:`~biobalance.hardware.pipeline.ServoArrays.table` (with the
stall force); ``spring`` is :func:`~biobalance.hardware.pipeline.spring_row`. Device side:
nothing of the loop, no MuJoCo.

Each is ``inline="always"``, as the pulse stages are (:mod:`biobalance.hardware.pipeline.pulses`
says why).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from biobalance.hardware.pipeline.servo_arrays import (
    C_ARM,
    C_DIRECTION,
    C_HORN,
    C_JOINT,
    C_NEUTRAL,
    C_SIDE,
    C_STALL,
    C_TAUT,
    C_US_PER_DEG,
)
from biobalance.hardware.pipeline.stages import GEAR_RATIO
from biobalance.hardware.spring import force

__all__ = ["advance_servos", "pulse_angle", "springs_torque"]

_RAD_PER_DEG = np.pi / 180.0  # numpy's radians(): x * (pi / 180)


@njit(cache=True, nogil=True, inline="always")
def pulse_angle(c: np.ndarray, i: int, pulse_us: float) -> float:
    """The servo angle a pulse commands (``pipeline.pulse_to_servo_angle``).

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    i : int
        The servo.
    pulse_us : float
        Pulse [us].

    Returns
    -------
    float
        (pulse - neutral) / (direction x us_per_deg) [deg].
    """
    return (pulse_us - c[i, C_NEUTRAL]) / (c[i, C_DIRECTION] * c[i, C_US_PER_DEG])


@njit(cache=True, nogil=True, inline="always")
def advance_servos(
    c: np.ndarray,
    servo: np.ndarray,
    dt: float,
    clock: np.ndarray,
    commanded: np.ndarray,
    powered: np.ndarray,
    target: np.ndarray,
    angle: np.ndarray,
) -> None:
    """Move every servo for ``dt`` seconds.

    At each update instant (every 1 / update rate) a powered servo takes its latest pulse as
    its target unless the change is inside its dead band; then every servo turns toward its
    target by at most speed x dt.

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    servo : numpy.ndarray, shape (3,)
        Update rate [Hz], speed [deg/s], dead band [us] (``[servo_model]``).
    dt : float
        How long [s].
    clock : numpy.ndarray, shape (2,)
        The time now and the next update instant [s]; advanced.
    commanded : numpy.ndarray
        The latest pulse on the line per servo [us] (NaN: none yet).
    powered : numpy.ndarray of bool
        Servos switched on.
    target, angle : numpy.ndarray
        Each servo's target and horn angle [deg]; updated.
    """
    if clock[0] >= clock[1]:
        clock[1] += 1.0 / servo[0]
        for i in range(c.shape[0]):
            if powered[i] and not math.isnan(commanded[i]):
                goal = pulse_angle(c, i, commanded[i])
                if abs(goal - target[i]) > servo[2] / c[i, C_US_PER_DEG]:
                    target[i] = goal
    step = servo[1] * dt
    for i in range(c.shape[0]):
        angle[i] += min(max(target[i] - angle[i], -step), step)
    clock[0] += dt


@njit(cache=True, nogil=True, inline="always")
def springs_torque(
    c: np.ndarray,
    spring: np.ndarray,
    angle: np.ndarray,
    powered: np.ndarray,
    q: np.ndarray,
    tension: np.ndarray,
    tau: np.ndarray,
) -> None:
    """Each wire's tension and the joint torques they make.

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table (its stall force).
    spring : numpy.ndarray, shape (4,)
        Soft and stiff spring [N/m], soft travel [m] (the pretension is not read).
    angle : numpy.ndarray
        Each servo's horn angle [deg].
    powered : numpy.ndarray of bool
        Servos switched on.
    q : numpy.ndarray, shape (3,)
        Joint angles [rad].
    tension : numpy.ndarray, shape (n_servos,)
        Receives each wire's tension [N].
    tau : numpy.ndarray, shape (3,)
        Receives the joint torques (ankle, knee, hip) [N m].
    """
    for j in range(3):
        tau[j] = 0.0
    for i in range(c.shape[0]):
        j = int(c[i, C_JOINT])
        x = (
            c[i, C_HORN] * ((angle[i] / GEAR_RATIO - c[i, C_TAUT]) * _RAD_PER_DEG)
            - c[i, C_SIDE] * c[i, C_ARM] * q[j]
        )
        # above the stall force the servo is back-driven
        f = min(force(x, spring[0], spring[1], spring[2]), c[i, C_STALL])
        tension[i] = f if powered[i] else 0.0  # a servo that is off is limp
        tau[j] += c[i, C_SIDE] * c[i, C_ARM] * tension[i]
