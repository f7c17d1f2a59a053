"""The replay's inner loop in one numba function: ``EmulatedRobot.advance`` and its commands,
operation for operation, calling MuJoCo's C ``mj_step`` (as ``sim.twin_engine`` does).

An identification replays a log dozens of times; the Python ``EmulatedRobot`` takes ~50 us
per emulated millisecond, this kernel a few. ``tests/test_identify.py`` checks that both give
the same angles.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biobalance.hardware.pipeline import GEAR_RATIO, ServoArrays
from biobalance.sim.compiled import MJ_STEP, void_pointer
from biobalance.sim.servo_robot import EmulatedRobot

__all__ = ["run_replay"]


@njit(cache=True, nogil=True)
def _replay(
    m_ptr: int,
    d_ptr: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qfrc: np.ndarray,
    qpos_index: np.ndarray,
    dof_index: np.ndarray,
    c: np.ndarray,  # per servo: joint, side, arm, radius, taut, neutral, us/deg, dir, stall
    spring: np.ndarray,  # soft, stiff, travel
    servo: np.ndarray,  # update period, speed [deg/s], deadband [us], latch phase, damping
    pulses: np.ndarray,
    read_tick: np.ndarray,
    cmd_tick: np.ndarray,
    n_ticks: int,
    steps_per_tick: int,
    dt: float,
    out: np.ndarray,
) -> int:
    n = c.shape[0]
    angle = np.zeros(n)
    for i in range(n):  # at rest: the neutral pulse's angle, 0
        angle[i] = (c[i, 5] - c[i, 5]) / (c[i, 7] * c[i, 6])
    target = angle.copy()
    commanded = np.full(n, np.nan)
    powered = np.zeros(n, dtype=np.bool_)
    held = True
    t = 0.0
    next_latch = servo[3]
    tau = np.zeros(3)
    row = 0
    crow = 0
    n_rows = pulses.shape[0]
    for m in range(n_ticks):
        while row < n_rows and read_tick[row] == m:
            for j in range(3):
                out[row, j] = qpos[qpos_index[j]] * (180.0 / np.pi)
            row += 1
        while crow < n_rows and cmd_tick[crow] == m:
            for i in range(n):
                powered[i] = True
                commanded[i] = pulses[crow, i]
                held = False
            crow += 1
        # EmulatedRobot.advance(dt)
        if t >= next_latch:
            next_latch += servo[0]
            for i in range(n):
                if powered[i] and not np.isnan(commanded[i]):
                    tg = (commanded[i] - c[i, 5]) / (c[i, 7] * c[i, 6])
                    if abs(tg - target[i]) > servo[2] / c[i, 6]:
                        target[i] = tg
        step = servo[1] * dt
        for i in range(n):
            angle[i] += min(max(target[i] - angle[i], -step), step)
        t += dt
        if held:
            continue
        for _ in range(steps_per_tick):
            for j in range(3):
                tau[j] = 0.0
            for i in range(n):
                j = int(c[i, 0])
                x = (
                    c[i, 3] * np.radians(angle[i] / GEAR_RATIO - c[i, 4])
                    - c[i, 1] * c[i, 2] * qpos[qpos_index[j]]
                )
                f = spring[0] * min(max(x, 0.0), spring[2]) + spring[1] * max(x - spring[2], 0.0)
                f = min(f, c[i, 8])
                if powered[i]:
                    tau[j] += c[i, 1] * c[i, 2] * f
            for j in range(3):
                qfrc[dof_index[j]] = tau[j] - servo[4] * qvel[dof_index[j]]
            MJ_STEP(void_pointer(m_ptr), void_pointer(d_ptr))
        for j in range(3):
            if not abs(qpos[qpos_index[j]]) < 3.0:  # beyond any joint's range: diverged
                return m
    return n_ticks


def run_replay(
    emu: EmulatedRobot,
    pulses_us: np.ndarray,
    read_tick: np.ndarray,
    cmd_tick: np.ndarray,
    n_ticks: int,
    tick_s: float,
    latch_phase_s: float,
) -> np.ndarray:
    """Replay pulses on a freshly built, held :class:`EmulatedRobot`.

    Parameters
    ----------
    emu : EmulatedRobot
        Built (held, no servo commanded); its model and data are stepped in place.
    pulses_us : numpy.ndarray, shape (n_rows, n_servos)
        Each row's pulses [us], commanded at the row's tick.
    read_tick : numpy.ndarray of int, shape (n_rows,)
        The tick each row's reading falls on (non-decreasing).
    cmd_tick : numpy.ndarray of int, shape (n_rows,)
        The tick each row's pulses are commanded at (non-decreasing).
    n_ticks : int
        Ticks to run.
    tick_s : float
        The tick [s].
    latch_phase_s : float
        The servos' first update instant [s].

    Returns
    -------
    numpy.ndarray, shape (n_rows, 3)
        Joint angles at each row's reading, before that tick's step [deg]; nan for rows
        after a divergence.
    """
    a = ServoArrays.of(emu.hw)
    hw = emu.hw
    c = np.column_stack(
        [
            a.joint_index.astype(float),
            a.side_sign,
            a.moment_arm_m,
            a.horn_radius_m,
            a.taut_angle_deg,
            a.neutral_us,
            a.us_per_deg,
            a.direction.astype(float),
            np.broadcast_to(np.asarray(emu.stall_force_N, dtype=float), a.neutral_us.shape),
        ]
    )
    sp, sm = hw.spring, hw.servo_model
    spring = np.array([sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m])
    servo = np.array(
        [
            1.0 / sm.update_rate_hz,
            sm.speed_deg_per_s,
            sm.deadband_us,
            latch_phase_s,
            emu.joint_damping,
        ]
    )
    m, d = emu.plant.model, emu.plant.data
    steps = max(1, round(tick_s / m.opt.timestep))
    out = np.full((pulses_us.shape[0], 3), np.nan)
    _replay(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        np.asarray(emu.plant.qpos_index, dtype=np.int64),
        np.asarray(emu.plant.dof_index, dtype=np.int64),
        np.ascontiguousarray(c),
        spring,
        servo,
        np.ascontiguousarray(pulses_us, dtype=float),
        np.asarray(read_tick, dtype=np.int64),
        np.asarray(cmd_tick, dtype=np.int64),
        int(n_ticks),
        steps,
        float(tick_s),
        out,
    )
    return out
