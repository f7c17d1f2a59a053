"""The inverse pieces: what the springs do with a servo angle (for the emulator and checks).

:func:`spring_tension` is a wire's tension at a servo angle and its joint's angle (the series
elastic element of Fig. 6); :func:`joint_torques` sums the wires' tensions into the joint
torques. The tests check that the chain delivers the commanded torque through them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from biobalance.hardware import spring
from biobalance.hardware.config import HardwareConfig, ServoConfig, moment_arm, taut_angle_deg
from biobalance.hardware.pipeline.servo_arrays import ServoArrays
from biobalance.hardware.pipeline.stages import GEAR_RATIO

__all__ = [
    "joint_torques",
    "spring_tension",
]


# --- the inverse pieces: what the springs do with a servo angle -----------------------------


def spring_tension(
    cfg: HardwareConfig, servo: ServoConfig, servo_angle_deg: ArrayLike, joint_angle_rad: ArrayLike
) -> np.ndarray:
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
    servo_angle_deg : array_like
        Its shaft angle from rest [deg].
    joint_angle_rad : array_like
        Its joint's angle q [rad].

    Returns
    -------
    numpy.ndarray
        Wire tension [N].
    """
    r = servo.horn_radius_m
    s = 1.0 if servo.side == "pos" else -1.0
    horn = np.asarray(servo_angle_deg, dtype=float) / GEAR_RATIO
    q = np.asarray(joint_angle_rad, dtype=float)
    x = r * np.radians(horn - taut_angle_deg(cfg, servo)) - s * moment_arm(cfg, servo.joint) * q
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
