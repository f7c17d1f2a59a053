"""The servo-angle end of the paper's Fig. 5 (Section 2.2, SPEC 6), and the springs' side.

Stage 7 (:func:`servo_angle`) and stage 8 before its clamp (:func:`pulse_from_servo_angle`)
on one servo's numbers or arrays of them, for the configuration checks, and stage 8
backwards (:func:`pulse_to_servo_angle`). The chain itself, torque -> contraction -> horn ->
shaft -> clamped pulse, is the numba stages of :mod:`biobalance.hardware.pipeline.pulses`,
which every loop, the pipeline's table, the excitation and the safety layer call (one source).

The inverse pieces, what the springs do with a servo angle (for the emulator and checks):
:func:`spring_tension` is a wire's tension at a servo angle and its joint's angle (the series
elastic element of Fig. 6); :func:`joint_torques` sums the wires' tensions into the joint
torques. The tests check that the chain delivers the commanded torque through them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from biobalance.hardware import spring
from biobalance.hardware.config import HardwareConfig, ServoConfig, moment_arm, taut_angle_deg
from biobalance.hardware.pipeline.servo_arrays import ServoArrays

__all__ = [
    "GEAR_RATIO",
    "joint_torques",
    "pulse_from_servo_angle",
    "pulse_to_servo_angle",
    "servo_angle",
    "spring_tension",
]


GEAR_RATIO = 1.0  # servo output shaft turns per horn turn (the horn is on the shaft)


# --- stages 7 and 8 on their own -----------------------------------------------------------


def servo_angle(horn_angle_deg: ArrayLike, gear_ratio: float = GEAR_RATIO) -> np.ndarray:
    """Stage 7: the servo shaft's angle for a horn angle.

    Parameters
    ----------
    horn_angle_deg : array_like
        Horn rotation [deg].
    gear_ratio : float
        Shaft turns per horn turn (1: the horn is on the shaft).

    Returns
    -------
    numpy.ndarray
        Shaft angle [deg].
    """
    return (np.asarray(horn_angle_deg, dtype=float) * gear_ratio)[()]


def pulse_from_servo_angle(servo: ServoConfig, servo_angle_deg: ArrayLike) -> np.ndarray:
    """Stage 8, before clamping: the pulse that commands a servo angle.

    Parameters
    ----------
    servo : ServoConfig
        Gives neutral_us, direction and us_per_deg.
    servo_angle_deg : array_like
        Shaft angle from rest [deg].

    Returns
    -------
    numpy.ndarray
        ``neutral_us + direction * us_per_deg * angle`` [us].
    """
    a = np.asarray(servo_angle_deg, dtype=float)
    return (servo.neutral_us + servo.direction * servo.us_per_deg * a)[()]


def pulse_to_servo_angle(servo: ServoConfig, pulse_us: ArrayLike) -> np.ndarray:
    """The inverse of stage 8: the servo angle a pulse commands.

    Parameters
    ----------
    servo : ServoConfig
        The servo's pulse mapping.
    pulse_us : array_like
        Pulse [us].

    Returns
    -------
    numpy.ndarray
        Shaft angle from rest [deg].
    """
    p = np.asarray(pulse_us, dtype=float)
    return ((p - servo.neutral_us) / (servo.direction * servo.us_per_deg))[()]


def spring_tension(
    cfg: HardwareConfig, servo: ServoConfig, servo_angle_deg: float, joint_angle_rad: float
) -> float:
    """Wire tension [N] of ``servo`` at a servo angle [deg] and its joint's angle [rad].

    x = r * (radians(angle / gear) - radians(theta_taut)) - s * a * q, s = +1 for a "pos"
    servo, -1 for "neg": a pos-side wire slackens when its joint turns positive (like the
    muscle model's dl = -R theta). Tension = spring.force(x).

    Parameters
    ----------
    cfg : HardwareConfig
        Gives the springs and the joint's moment arm.
    servo : ServoConfig
        The servo whose wire it is.
    servo_angle_deg : float
        Its shaft angle from rest [deg].
    joint_angle_rad : float
        Its joint's angle q [rad].

    Returns
    -------
    float
        Wire tension [N].
    """
    r = servo.horn_radius_m
    s = 1.0 if servo.side == "pos" else -1.0
    horn = float(servo_angle_deg) / GEAR_RATIO
    q = float(joint_angle_rad)
    x = r * math.radians(horn - taut_angle_deg(cfg, servo)) - s * moment_arm(cfg, servo.joint) * q
    sp = cfg.spring
    return spring.force(x, sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m)


def joint_torques(cfg: HardwareConfig, tensions: ArrayLike) -> np.ndarray:
    """Joint torques [N m] (ankle, knee, hip) from each servo's wire tension [N].

    tau_j = sum over servos on j of (+a_j for "pos", -a_j for "neg") * tension.

    Parameters
    ----------
    cfg : HardwareConfig
        Gives the servos' joints, sides and moment arms.
    tensions : array_like
        One wire tension per servo [N], ``cfg.servos`` order.

    Returns
    -------
    numpy.ndarray
        (3,) joint torques [N m], ankle, knee, hip.
    """
    a = ServoArrays.of(cfg)
    t = np.asarray(tensions, dtype=float)
    if t.shape != a.joint_index.shape:
        raise ValueError(f"joint_torques: need {a.joint_index.size} tensions, got {t.shape}")
    return np.bincount(a.joint_index, weights=a.side_sign * a.moment_arm_m * t, minlength=3)
