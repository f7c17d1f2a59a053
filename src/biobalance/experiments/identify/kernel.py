"""The replay's inner loop in one numba function: the log's commands, then
``EmulatedRobot.advance`` per tick, composed of the same stages
(:mod:`biobalance.hardware.actuators`) on the same arrays, calling MuJoCo's C ``mj_step``
(as ``sim.compiled`` does).

An identification replays a log dozens of times; the Python loop over ``EmulatedRobot`` takes
~50 us per emulated millisecond, this kernel a few. ``tests/experiments/test_identify.py``
checks that both give the same angles.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biobalance.hardware.actuators import advance_servos, springs_torque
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
    c: np.ndarray,
    spring: np.ndarray,
    servo: np.ndarray,
    damping: float,
    clock: np.ndarray,
    angle: np.ndarray,
    target: np.ndarray,
    commanded: np.ndarray,
    powered: np.ndarray,
    pulses: np.ndarray,
    read_tick: np.ndarray,
    cmd_tick: np.ndarray,
    n_ticks: int,
    steps_per_tick: int,
    dt: float,
    out: np.ndarray,
) -> int:
    n = c.shape[0]
    held = True
    q = np.empty(3)
    tau = np.empty(3)
    tension = np.empty(n)
    row = 0
    crow = 0
    n_rows = pulses.shape[0]
    for m in range(n_ticks):
        while row < n_rows and read_tick[row] == m:
            for j in range(3):
                out[row, j] = qpos[qpos_index[j]] * (180.0 / np.pi)
            row += 1
        while crow < n_rows and cmd_tick[crow] == m:  # EmulatedRobot.command, every servo
            for i in range(n):
                powered[i] = True
                commanded[i] = pulses[crow, i]
                held = False
            crow += 1
        # EmulatedRobot.advance(dt)
        advance_servos(c, servo, dt, clock, commanded, powered, target, angle)
        if held:
            continue
        for _ in range(steps_per_tick):
            for j in range(3):
                q[j] = qpos[qpos_index[j]]
            springs_torque(c, spring, angle, powered, q, tension, tau)
            for j in range(3):
                qfrc[dof_index[j]] = tau[j] - damping * qvel[dof_index[j]]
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
        Built (held, no servo commanded); its servos, model and data are advanced in place.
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
    m, d = emu.plant.model, emu.plant.data
    steps = max(1, round(tick_s / m.opt.timestep))
    out = np.full((pulses_us.shape[0], 3), np.nan)
    emu.clock[1] = latch_phase_s  # the servo frame's phase against the run's clock
    _replay(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        np.asarray(emu.plant.qpos_index, dtype=np.int64),
        np.asarray(emu.plant.dof_index, dtype=np.int64),
        emu.table,
        emu.spring,
        emu.servo,
        float(emu.joint_damping),
        emu.clock,
        emu.angle_deg,
        emu.target_deg,
        emu.commanded_us,
        emu.powered,
        np.ascontiguousarray(pulses_us, dtype=float),
        np.asarray(read_tick, dtype=np.int64),
        np.asarray(cmd_tick, dtype=np.int64),
        int(n_ticks),
        steps,
        float(tick_s),
        out,
    )
    return out
