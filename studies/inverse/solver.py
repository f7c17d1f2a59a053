"""The whole loop continuous, integrated by an adaptive solver: the paper's Simulink ode45.

The paper ran Simulink, whose default solver is the variable-step ode45 (Dormand-Prince,
relative tolerance 1e-3). :func:`continuous_run` integrates plant, Eq. 4-5 controller and
Eqs. 1-3 muscles, all continuous (no 1 kHz sampling), with scipy's
``solve_ivp(method="RK45")`` at those tolerances, the plant's accelerations from MuJoCo
(``mj_forward``), to compare with the fixed-step, sampled loop the project runs.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from numba import njit

from biobalance.config.params import Params, moment_arms, muscle_gains
from biobalance.config.robot import Robot
from biobalance.control.gain_schedule import gain_multiplier
from biobalance.control.muscle import muscle_forces
from biobalance.control.muscle_map import joint_to_muscle, muscle_to_joint
from biobalance.control.pd import neural_input
from biobalance.sim.unknowns import scale_bodies

__all__ = [
    "continuous_run",
]


# [estimate] Length of the solver comparison's runs [s]: the adaptive solver, driven from
# Python with MuJoCo's accelerations, takes minutes per 20 s run on this stiff loop (hip
# damping over trunk inertia ~ 8e3 1/s), so it compares the first 4 s: past the transient the
# fixed-step runs have reached their outcome (report.md's trajectories).
SOLVER_DURATION_S = 4.0


# --- the continuous loop with an adaptive solver ------------------------------------------------


def continuous_run(
    p: Params,
    robot: Robot,
    ankle_rad: float,
    scales: dict[str, float] | None = None,
    rtol: float = 1e-3,
    atol: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, str]:
    """The whole loop continuous, integrated by ``solve_ivp(method="RK45")`` (ode45's pair).

    State: q, qd (MuJoCo's plant, accelerations from ``mj_forward`` with the muscle torques as
    ``qfrc_applied``) and the two first-order stages of Eq. 5's filter per muscle. The neural
    input u = G(e) (Kp e + Kd e_dot) (Eq. 4, SPEC 3) and the muscles (Eqs. 1-3, each
    component clipped at zero) are evaluated at every solver stage, as in a Simulink model
    without a sample time. The variant is the paper's (scheduled); a joint beyond
    ``simulation.fall_angle_deg`` stops the run.

    Parameters
    ----------
    p : Params
        Gains, muscles, filter corner, duration, fall angle.
    robot : Robot
        The robot.
    ankle_rad : float
        Initial ankle angle [rad] (knee, hip and velocities zero [paper 3.3]).
    scales : dict, optional
        ``mass_scale.<link>`` / ``inertia_scale.<link>`` as the batch engine reads them.
    rtol, atol : float
        The solver's tolerances (default: Simulink's and scipy's default relative 1e-3).

    Returns
    -------
    t : numpy.ndarray, shape (n,)
        Output times [s] (every 1 ms).
    q_deg : numpy.ndarray, shape (n, 3)
        Joint angles [deg].
    stop : str
        ``"completed"`` or ``"fell"``.
    """
    from scipy.integrate import solve_ivp

    model = _scaled_model(robot, scales or {})
    data = mujoco.MjData(model)
    qi, di = robot.qpos_index, robot.dof_index
    R = moment_arms(p)
    k_pass, b_pass, k_act, b_act = muscle_gains(p)
    c = p.controller
    kp, kd = np.array(c.kp), np.array(c.kp) * c.kd_over_kp
    reference = np.array(c.reference_rad)
    rho = c.rho_rad_s
    fall = math.radians(p.simulation.fall_angle_deg)
    s, tau = np.empty(6), np.empty(3)

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, qd, f1, f2 = x[:3], x[3:6], x[6:12], x[12:18]
        _muscle_torque(q, qd, f2, reference, c.schedule_slope_per_deg,
                       c.schedule_half_width_deg, kp, kd, R, k_pass, b_pass, k_act, b_act, s,
                       tau)  # fmt: skip
        data.qpos[qi], data.qvel[di] = q, qd
        data.qfrc_applied[di] = tau
        mujoco.mj_forward(model, data)
        # Eq. 5's filter as the ODE it is (the sampled loop runs its discretization)
        return np.concatenate([qd, data.qacc[di], rho * (s - f1), rho * (f1 - f2)])

    def fell(_t: float, x: np.ndarray) -> float:
        return fall - float(np.max(np.abs(x[:3])))

    fell.terminal = True  # type: ignore[attr-defined]
    x0 = np.zeros(18)
    x0[0] = ankle_rad
    t_eval = np.arange(0.0, p.simulation.duration_s + 1e-12, 1.0 / c.rate_hz)
    sol = solve_ivp(
        rhs,
        (0.0, p.simulation.duration_s),
        x0,
        method="RK45",
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
        events=fell,
    )
    return sol.t, np.degrees(sol.y[:3].T), ("fell" if sol.status == 1 else "completed")


@njit(cache=True)
def _muscle_torque(
    q: np.ndarray,
    qd: np.ndarray,
    stretch_filt: np.ndarray,
    reference: np.ndarray,
    slope_per_deg: float,
    half_width_deg: float,
    kp: np.ndarray,
    kd: np.ndarray,
    R: np.ndarray,
    k_pass: np.ndarray,
    b_pass: np.ndarray,
    k_act: np.ndarray,
    b_act: np.ndarray,
    s: np.ndarray,
    tau: np.ndarray,
) -> None:
    """Eqs. 1-4 at one solver stage, by the controller's and muscles' own stages (control/):
    writes the stretch command ``s`` = R u [m] and the muscles' joint torques ``tau`` [N m]
    (the scheduled variant: no integral term)."""
    e = reference - q
    g, u, none = np.empty(3), np.empty(3), np.zeros(3)
    gain_multiplier(e, slope_per_deg, half_width_deg, g)  # Eq. 4's G
    neural_input(e, -qd, g, kp, kd, none, none, u)
    joint_to_muscle(R, u, 1.0, s)
    dl, dl_dot = np.empty(6), np.empty(6)
    joint_to_muscle(R, q, -1.0, dl)  # dl = -R theta
    joint_to_muscle(R, qd, -1.0, dl_dot)
    f_pass, f_act = np.empty(6), np.empty(6)
    muscle_forces(dl, dl_dot, stretch_filt, k_pass, b_pass, k_act, b_act, f_pass, f_act)
    muscle_to_joint(R, f_pass + f_act, tau)  # Eq. 1's F on the joints


def _scaled_model(robot: Robot, scales: dict[str, float]) -> mujoco.MjModel:
    """A copy of the robot's model with the candidate's body scales applied (``mass_scale.<link>``,
    ``inertia_scale.<link>``: :func:`~biobalance.sim.unknowns.scale_bodies`, as the trials')."""
    model = mujoco.MjModel.from_xml_path(str(robot.path))
    scale_bodies(model, {k: s for k, s in scales.items() if s != 1.0})
    return model


def _summaries_of(t: np.ndarray, q_deg: np.ndarray, stop: str, p: Params) -> dict[str, Any]:
    """``summarize`` of a continuous run (its angles in a log of the project's layout)."""
    from biobalance.analysis.outcome import summarize
    from biobalance.trajectory import COLUMNS, Trajectory

    log = np.zeros((t.size, len(COLUMNS)))
    log[:, 0] = t
    for j, name in enumerate(("q_ankle", "q_knee", "q_hip")):
        log[:, COLUMNS.index(name)] = np.radians(q_deg[:, j])
    return summarize(Trajectory(log, stop, 1.0 / p.controller.rate_hz, float(t[-1])), p)
