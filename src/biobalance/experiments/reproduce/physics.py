"""The robot's and the muscles' numbers that the reports' explanations quote, computed from the
robot file and the parameters actually used (never written into the prose by hand).

:func:`robot_numbers` reads the compiled model at the upright posture with MuJoCo's own
functions (``mj_forward`` for ``subtree_com``/``body_subtreemass``, ``mj_fullM`` for the mass
matrix); :func:`loop_numbers` combines them with the muscle model (Eqs. 2-3, App. A) and the
gains. Each stiffness is that of one side of an antagonist pair: near upright one muscle of the
pair is stretched and pulls, the other is slack (Eqs. 2-3 clip at zero), so a joint's stiffness
is R^2 K of one muscle, averaged over the pair's two sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from biobalance.config.params import JOINTS, Params, moment_arms, muscle_gains
from biobalance.config.robot import Robot

__all__ = ["LoopNumbers", "RobotNumbers", "loop_numbers", "robot_numbers"]


@dataclass(frozen=True)
class RobotNumbers:
    """The robot at the upright posture (q = 0), from MuJoCo.

    Attributes
    ----------
    moving_mass_kg : float
        Mass of everything the ankle joint moves [kg].
    com_height_floor_m : float
        Height of that mass's centre above the floor (world z = 0) [m].
    com_height_ankle_m : float
        The same above the ankle axis [m].
    gravity_stiffness_ankle_Nm_per_rad : float
        m g h: gravity's toppling stiffness about the ankle, the whole robot rigid [N m/rad].
    hip_effective_inertia_kg_m2 : float
        1 / (M^-1)_hip: the inertia the hip torque sees in the coupled chain [kg m^2].
    gravity_m_s2 : float
        |gravity| [m/s^2].
    """

    moving_mass_kg: float
    com_height_floor_m: float
    com_height_ankle_m: float
    gravity_stiffness_ankle_Nm_per_rad: float  # noqa: N815 (unit in the name)
    hip_effective_inertia_kg_m2: float
    gravity_m_s2: float


def robot_numbers(robot: Robot) -> RobotNumbers:
    """The robot's mass, centre of mass and inertias at q = 0, read through MuJoCo.

    Parameters
    ----------
    robot : Robot
        The robot file, compiled.

    Returns
    -------
    RobotNumbers
    """
    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # qpos0: upright (docs/robot.md)
    ankle = model.joint(JOINTS[0]).id
    shank = int(model.jnt_bodyid[ankle])
    mass = float(model.body_subtreemass[shank])
    com_z = float(data.subtree_com[shank][2])
    ankle_z = float(data.xanchor[ankle][2])
    g = float(np.linalg.norm(model.opt.gravity))
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    hip = int(robot.dof_index[2])
    return RobotNumbers(
        moving_mass_kg=mass,
        com_height_floor_m=com_z,
        com_height_ankle_m=com_z - ankle_z,
        gravity_stiffness_ankle_Nm_per_rad=mass * g * (com_z - ankle_z),
        hip_effective_inertia_kg_m2=float(1.0 / np.linalg.inv(full)[hip, hip]),
        gravity_m_s2=g,
    )


@dataclass(frozen=True)
class LoopNumbers:
    """The muscle model's stiffness and damping at each joint, one side of a pair (module
    docstring), and what they mean for the loop.

    Attributes
    ----------
    arm_m : numpy.ndarray, shape (3,)
        The pair's moment arm per joint [m] (mean |R| of the pair).
    passive_stiffness_Nm_per_rad, active_stiffness_Nm_per_rad : numpy.ndarray, shape (3,)
        R^2 K_pass, R^2 K_act [N m/rad].
    damping_Nm_s_per_rad : numpy.ndarray, shape (3,)
        R^2 (B_pass + B_act) [N m s/rad].
    muscle_k_pass_plus_act_N_per_m : numpy.ndarray, shape (3,)
        K_pass + K_act of the pair's muscle [N/m].
    muscle_k_act_N_per_m : numpy.ndarray, shape (3,)
        K_act [N/m].
    muscle_b_N_s_per_m : numpy.ndarray, shape (3,)
        B_pass + B_act [N s/m].
    loop_stiffness_Nm_per_rad : numpy.ndarray, shape (3,)
        R^2 K_act Kp: the neural loop's stiffness at G = 1 [N m/rad].
    sample_period_s : float
        The controller period T [s].
    """

    arm_m: np.ndarray
    passive_stiffness_Nm_per_rad: np.ndarray  # noqa: N815
    active_stiffness_Nm_per_rad: np.ndarray  # noqa: N815
    damping_Nm_s_per_rad: np.ndarray  # noqa: N815
    muscle_k_pass_plus_act_N_per_m: np.ndarray  # noqa: N815
    muscle_k_act_N_per_m: np.ndarray  # noqa: N815
    muscle_b_N_s_per_m: np.ndarray  # noqa: N815
    loop_stiffness_Nm_per_rad: np.ndarray  # noqa: N815
    sample_period_s: float

    def critical_inertia_kg_m2(self, joint: int) -> float:
        """Inertia below which a damping torque held for one sample over-corrects.

        Parameters
        ----------
        joint : int
            Index in :data:`~biobalance.config.params.JOINTS`.

        Returns
        -------
        float
            B T / 2 [kg m^2]: with I below it, T > 2 I / B (docs/model.md).
        """
        return float(self.damping_Nm_s_per_rad[joint] * self.sample_period_s / 2.0)

    def hold_limit_s(self, inertia_kg_m2: float, joint: int) -> float:
        """The sample-and-hold limit: the longest a damping torque can be held unchanged.

        Parameters
        ----------
        inertia_kg_m2 : float
            The inertia the joint's torque moves [kg m^2] (for the hip,
            :attr:`RobotNumbers.hip_effective_inertia_kg_m2`).
        joint : int
            Index in :data:`~biobalance.config.params.JOINTS`.

        Returns
        -------
        float
            2 I / B [s]: a damping torque held for T > 2 I / B over-corrects (docs/model.md);
            inf where the joint has no damping (B = 0).
        """
        b = self.damping_Nm_s_per_rad[joint]
        return float(2.0 * inertia_kg_m2 / b) if b > 0 else math.inf


def _pair_mean(per_muscle: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Per joint: the mean of ``per_muscle`` over the muscles with an arm at that joint."""
    out = np.zeros(arms.shape[1])
    for j in range(arms.shape[1]):
        acting = arms[:, j] != 0.0
        out[j] = float(per_muscle[acting, j].mean()) if acting.any() else 0.0
    return out


def loop_numbers(p: Params) -> LoopNumbers:
    """The muscles' joint stiffness and damping and the loop stiffness at G = 1.

    Parameters
    ----------
    p : Params
        ``muscles`` (R, K_pass and the ratios of Eqs. 2-3) and ``controller`` (Kp, rate).

    Returns
    -------
    LoopNumbers
    """
    R = moment_arms(p)
    k_pass, b_pass, k_act, b_act = muscle_gains(p)
    r2 = R**2
    per = {
        "arm": np.abs(R),
        "kp": r2 * k_pass[:, None],
        "ka": r2 * k_act[:, None],
        "b": r2 * (b_pass + b_act)[:, None],
        "k": np.broadcast_to((k_pass + k_act)[:, None], R.shape),
        "kact": np.broadcast_to(k_act[:, None], R.shape),
        "bm": np.broadcast_to((b_pass + b_act)[:, None], R.shape),
    }
    m = {key: _pair_mean(v, R) for key, v in per.items()}
    return LoopNumbers(
        arm_m=m["arm"],
        passive_stiffness_Nm_per_rad=m["kp"],
        active_stiffness_Nm_per_rad=m["ka"],
        damping_Nm_s_per_rad=m["b"],
        muscle_k_pass_plus_act_N_per_m=m["k"],
        muscle_k_act_N_per_m=m["kact"],
        muscle_b_N_s_per_m=m["bm"],
        loop_stiffness_Nm_per_rad=m["ka"] * np.array(p.controller.kp),
        sample_period_s=1.0 / p.controller.rate_hz,
    )
