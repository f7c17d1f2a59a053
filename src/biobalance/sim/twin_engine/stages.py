"""The compiled twin's stages, one numba function each, as the Python twin computes them:
controller output -> pulses (:func:`_torque_pulses`, :func:`_equilibrium_pulses`, both
through :func:`_finish_pulse`), the springs' tensions and joint torques
(:func:`_springs_torque`) and the contact columns (:func:`_measure_contact`). The loop of
:mod:`~biobalance.sim.twin_engine.kernel` calls them.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from biobalance.hardware.pipeline import GEAR_RATIO
from biobalance.sim.compiled import void_pointer as _void_pointer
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
    _MJ_CONTACT_FORCE,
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
    layout: np.ndarray,
    foot_geoms: np.ndarray,
    xpos: np.ndarray,
    qpos: np.ndarray,
    foot_body: int,
    foot_pitch_adr: int,
    acc: np.ndarray,
    force6: np.ndarray,
    out: np.ndarray,
) -> int:
    """``MujocoPlant.measure`` with contact: per foot geom normal, tangential, COP x, flag;
    then the foot's x, z and pitch. Returns the columns written."""
    _MJ_FORWARD(_void_pointer(m_ptr), _void_pointer(d_ptr))
    ncon = carray(_void_pointer(layout[0]), (1,), np.int32)[0]
    base = carray(_void_pointer(layout[1]), (1,), np.int64)[0]
    ng = foot_geoms.size
    for g in range(ng):
        acc[g, 0] = 0.0
        acc[g, 1] = 0.0
        acc[g, 2] = 0.0
    for i in range(ncon):
        rec = base + i * layout[2]
        g1 = carray(_void_pointer(rec + layout[5]), (1,), np.int32)[0]
        g2 = carray(_void_pointer(rec + layout[6]), (1,), np.int32)[0]
        slot = -1
        for g in range(ng):
            if foot_geoms[g] == g1:
                slot = g
                break
        first = slot >= 0
        if not first:
            for g in range(ng):
                if foot_geoms[g] == g2:
                    slot = g
                    break
        if slot < 0:
            continue
        _MJ_CONTACT_FORCE(
            _void_pointer(m_ptr),
            _void_pointer(d_ptr),
            np.intc(i),
            _void_pointer(force6.ctypes.data),
        )
        fr = carray(_void_pointer(rec + layout[4]), (9,), np.float64)
        pos = carray(_void_pointer(rec + layout[3]), (3,), np.float64)
        # frame.reshape(3, 3).T @ force6[:3], rows x and z (the force on geom2)
        wx = fr[0] * force6[0] + fr[3] * force6[1] + fr[6] * force6[2]
        wz = fr[2] * force6[0] + fr[5] * force6[1] + fr[8] * force6[2]
        if first:
            wx = -wx
            wz = -wz
        acc[slot, 0] += wz
        acc[slot, 1] += wx
        acc[slot, 2] += pos[0] * wz
    k = 0
    for g in range(ng):
        n = acc[g, 0]
        out[k] = n
        out[k + 1] = acc[g, 1]
        out[k + 2] = acc[g, 2] / n if n > 0 else np.nan
        out[k + 3] = 1.0 if n > 0 else 0.0
        k += 4
    out[k] = xpos[foot_body, 0]
    out[k + 1] = xpos[foot_body, 2]
    out[k + 2] = qpos[foot_pitch_adr]
    return k + 3
