"""The compiled twin's stages, one numba function each, as the Python twin computes them:
controller output -> pulses (:func:`_torque_pulses`, :func:`_equilibrium_pulses`, both
through :func:`_finish_pulse`), the springs' tensions and joint torques
(:func:`_springs_torque`) and the contact columns (:func:`_measure_contact`). The loop of
:mod:`~biobalance.sim.twin_engine.kernel` calls them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biobalance.hardware.pipeline import GEAR_RATIO
from biobalance.sim.compiled import void_pointer as _void_pointer
from biobalance.sim.mujoco_plant import foot_forces
from biobalance.sim.twin_engine.symbols import (
    _C_ARM,
    _C_DIR,
    _C_JOINT,
    _C_MAX,
    _C_MIN,
    _C_MUSCLE,
    _C_N,
    _C_NEUTRAL,
    _C_R,
    _C_SIDE,
    _C_STALL,
    _C_TAUT,
    _C_USPD,
    _MJ_FORWARD,
)

__all__: list[str] = []


@njit(cache=True, nogil=True)
def _contraction(f: float, soft: float, stiff: float, travel: float) -> float:
    """``spring.contraction``: the element's shortening that carries tension f >= 0 [m]."""
    fs = soft * travel
    if f <= fs:
        return f / soft
    return travel + (f - fs) / stiff


@njit(cache=True, nogil=True)
def _finish_pulse(c: np.ndarray, i: int, wound: float, out: np.ndarray) -> None:
    """Stages 6-8 and the protocol grid for servo i: horn angle, pulse, clamp, quantise."""
    horn = c[i, _C_TAUT] + (wound / c[i, _C_R]) * (180.0 / np.pi)
    shaft = horn * GEAR_RATIO
    raw = c[i, _C_NEUTRAL] + c[i, _C_DIR] * c[i, _C_USPD] * shaft
    pulse = min(max(raw, c[i, _C_MIN]), c[i, _C_MAX])
    out[i] = pulse


@njit(cache=True, nogil=True)
def _torque_pulses(
    c: np.ndarray,
    spring: np.ndarray,
    tau: np.ndarray,
    q: np.ndarray,
    correct: bool,
    out: np.ndarray,
) -> None:
    """The torque realisation (``pipeline.servo_pulses``, Fig. 5), unquantised [us]."""
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        t = tau[j]
        sign = 1.0 if t > 0 else (-1.0 if t < 0 else 0.0)
        f_muscle = abs(t) / c[i, _C_ARM] if sign == c[i, _C_SIDE] else 0.0
        f_motor = f_muscle / c[i, _C_N]
        wound = _contraction(f_motor, spring[0], spring[1], spring[2])
        if correct:
            wound = wound + c[i, _C_SIDE] * c[i, _C_ARM] * q[j]
        _finish_pulse(c, i, wound, out)


@njit(cache=True, nogil=True)
def _equilibrium_pulses(
    c: np.ndarray, spring: np.ndarray, s_f: np.ndarray, arms: np.ndarray, out: np.ndarray
) -> None:
    """The equilibrium realisation (``pipeline.equilibrium_pulses``), unquantised [us]."""
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        m = int(c[i, _C_MUSCLE])
        arm = abs(arms[m, j])
        u_f = s_f[m] / arm if arm > 0 else 0.0
        wound = max(spring[2] + spring[3] + c[i, _C_ARM] * u_f, 0.0)
        _finish_pulse(c, i, wound, out)


@njit(cache=True, nogil=True)
def _springs_torque(
    c: np.ndarray,
    spring: np.ndarray,
    angle: np.ndarray,
    powered: np.ndarray,
    q: np.ndarray,
    tension: np.ndarray,
    tau: np.ndarray,
) -> None:
    """``EmulatedRobot.tensions`` then ``pipeline.joint_torques`` (same sums, same order)."""
    for j in range(3):
        tau[j] = 0.0
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        x = (
            c[i, _C_R] * ((angle[i] / GEAR_RATIO - c[i, _C_TAUT]) * (np.pi / 180.0))
            - c[i, _C_SIDE] * c[i, _C_ARM] * q[j]
        )
        f = spring[0] * min(max(x, 0.0), spring[2]) + spring[1] * max(x - spring[2], 0.0)
        f = min(f, c[i, _C_STALL])
        tension[i] = f if powered[i] else 0.0
        tau[j] += c[i, _C_SIDE] * c[i, _C_ARM] * tension[i]


@njit(cache=True, nogil=True)
def _measure_contact(
    m_ptr: int,
    d_ptr: int,
    sensordata: np.ndarray,
    sensors: np.ndarray,
    xpos: np.ndarray,
    qpos: np.ndarray,
    foot_body: int,
    foot_pitch_adr: int,
    out: np.ndarray,
) -> int:
    """``MujocoPlant.measure`` with contact: per foot geom normal, tangential, COP x, flag
    (:func:`~biobalance.sim.mujoco_plant.foot_forces` on its contact sensor); then the foot's
    x, z and pitch. Returns the columns written."""
    _MJ_FORWARD(_void_pointer(m_ptr), _void_pointer(d_ptr))
    k = 0
    for g in range(sensors.shape[0]):
        foot_forces(sensordata, sensors[g, 0], sensors[g, 1], out[k : k + 4])
        k += 4
    out[k] = xpos[foot_body, 0]
    out[k + 1] = xpos[foot_body, 2]
    out[k + 2] = qpos[foot_pitch_adr]
    return k + 3
