"""Replay a run folder's logged pulses open loop through the robot's physics.

The same physics as the emulator and the twin (``sim.servo_robot.EmulatedRobot``: servos
latched at their update rate, speed-limited, dead band; Fig. 6 springs with slack and stall;
the MuJoCo robot), with a candidate ``identify.deviation.Deviation`` applied:
the output of an output-error fit is the joint angles a potentiometer would read.

Time base: the log's rows are the runner's samples. ``t`` is nominal (k / rate) and drifts
from the wall clock whenever the runner overruns (it re-anchors its schedule rather than burst),
so the replay never uses it: a row's potentiometer reading is placed at its measured time, the
cumulative ``period_s``, and the row's pulses at the moment their bytes were written,
``t_sent_s`` (a column of the runner's log; a log without it falls back to the sample's time,
up to a sample period plus the read and step early). On a loaded machine the two differ by
milliseconds to tens of milliseconds (docs/identification.md). The replay runs in 1 ms ticks as the
emulator does. The servo's update instants have an unknown phase against the run
(``latch_phase_s``, the command latency of a 50 Hz servo frame, 0-20 ms).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params
from biobalance.config.robot import Robot
from biobalance.experiments.identify.deviation import Deviation, physical_hardware
from biobalance.experiments.identify.kernel import run_replay
from biobalance.hardware.config import HardwareConfig
from biobalance.io.trajectory_csv import read_trajectory_csv
from biobalance.sim.servo_robot import EmulatedRobot
from biobalance.sim.unknowns import scale_bodies

__all__ = ["MIN_MOVING_S", "TICK_S", "RunLog", "load_log", "replay"]

TICK_S = 1e-3  # the emulator's tick (hardware.emulator.serve's period_s)
#: [estimate] The least logged time with the servos moving that can identify anything: a
#: few periods of the slowest (ankle, ~1.6 Hz) mode.
MIN_MOVING_S = 2.0


@dataclass(frozen=True)
class RunLog:
    """What the fit needs of one run folder.

    Attributes
    ----------
    path : Path
        The run folder.
    t_s : numpy.ndarray, shape (n,)
        Each sample's real time from the first (its potentiometer reading) [s].
    q_deg : numpy.ndarray, shape (n, 3)
        The potentiometers' joint angles [deg].
    pulses_us : numpy.ndarray, shape (n, n_servos)
        The pulse last sent to each servo at each sample [us].
    t_sent_s : numpy.ndarray, shape (n,), optional
        When each row's pulses were written, same origin as ``t_s`` [s]; None: at ``t_s``.
    """

    path: Path
    t_s: np.ndarray
    q_deg: np.ndarray
    pulses_us: np.ndarray
    t_sent_s: np.ndarray | None = None


def load_log(run_dir: Path, hw: HardwareConfig) -> RunLog:
    """Read a ``biobalance run`` folder's ``trajectory.csv``.

    Parameters
    ----------
    run_dir : Path
        The folder (``--log`` of ``run``).
    hw : HardwareConfig
        Names the servos whose ``pulse_<name>`` columns are needed.

    Returns
    -------
    RunLog

    Raises
    ------
    InputError
        No log, missing columns, non-finite values, or too short: under
        :data:`MIN_MOVING_S` of samples after the first command.
    """
    path = Path(run_dir) / "trajectory.csv"
    if not path.is_file():
        raise InputError(f"{run_dir}: no trajectory.csv (a biobalance run --log folder)")
    columns, data = read_trajectory_csv(path)  # an InputError naming it, if it must
    need = ["t", *(f"q_{j}" for j in JOINTS), "period_s", *(f"pulse_{s.name}" for s in hw.servos)]
    missing = [c for c in need if c not in columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}")
    data = np.atleast_2d(data)
    col = {c: i for i, c in enumerate(columns)}
    q = np.degrees(data[:, [col[f"q_{j}"] for j in JOINTS]])
    pulses = data[:, [col[f"pulse_{s.name}"] for s in hw.servos]]
    period = data[:, col["period_s"]].copy()
    if data.shape[0] < 2 or not (np.all(np.isfinite(q)) and np.all(np.isfinite(period))):
        raise InputError(f"{path}: too short or not finite")
    period[0] = 0.0
    t = np.cumsum(period)
    sent = None
    if "t_sent_s" in col:
        sent = data[:, col["t_sent_s"]].copy()
        if not (np.all(np.isfinite(sent)) and np.all(np.diff(sent) >= 0)):
            raise InputError(f"{path}: t_sent_s not finite and non-decreasing")
    # n samples stand for n periods: the span from the first to the last plus the last one's
    # period, compared to the millisecond it is reported in (2000 samples of 1 ms are 2 s
    # however their measured periods' sum rounds).
    moving_s = float(t[-1] + period[-1])
    if round(moving_s, 3) < MIN_MOVING_S or not np.all(np.isfinite(pulses)):
        raise InputError(
            f"{path}: {moving_s:.3f} s of commanded samples; at least {MIN_MOVING_S:g} s needed "
            "to identify anything"
        )
    if np.ptp(pulses, axis=0).max() <= 0:
        raise InputError(f"{path}: the pulses never change: nothing excites the robot")
    return RunLog(Path(run_dir), t, q, pulses, sent)


def replay(
    log: RunLog,
    hw: HardwareConfig,
    p: Params,
    robot: Robot,
    dev: Deviation,
    latch_phase_s: float = 0.0,
    *,
    feet: str = "fixed",
    compiled: bool = True,
) -> np.ndarray:
    """The joint angles the potentiometers would read if the robot had deviation ``dev``.

    Parameters
    ----------
    log : RunLog
        The pulses and their times.
    hw : HardwareConfig
        What the pipeline believes (the hardware file the run used).
    p : Params
        Plant settings (integrator step).
    robot : Robot
        The robot file.
    dev : Deviation
        The candidate deviations.
    latch_phase_s : float
        The servos' first update instant after the log's start [s], in [0, 1/update_rate).
    feet : {"fixed", "contact"}
        How the robot was held (the excitation wants the feet clamped: "fixed").
    compiled : bool
        Run the numba kernel (:mod:`~biobalance.experiments.identify.kernel`); False: the
        Python ``EmulatedRobot`` itself (the reference the kernel is tested against).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Joint angles plus sensor offsets [deg] at the log's samples; nan after the robot
        left the physics' range (a diverging candidate).
    """
    offsets = np.array(dev.sensor_offsets())
    q0 = np.radians(log.q_deg[0] - offsets)
    emu = EmulatedRobot.build(physical_hardware(hw, dev), p, robot, q0, feet=feet)
    scale_bodies(emu.plant.model, dev.body_scales())
    n_ticks = int(np.ceil(log.t_s[-1] / TICK_S)) + 1
    read_tick = np.minimum(np.round(log.t_s / TICK_S).astype(int), n_ticks - 1)
    sent = log.t_s if log.t_sent_s is None else log.t_sent_s
    # a row's pulses were written no earlier than its reading (the runner reads, then sends)
    cmd_tick = np.maximum(np.round(sent / TICK_S).astype(int), read_tick)
    cmd_tick = np.minimum(np.maximum.accumulate(cmd_tick), n_ticks)
    if not compiled:
        return _replay_python(emu, log, read_tick, cmd_tick, n_ticks, latch_phase_s) + offsets
    out = run_replay(emu, log.pulses_us, read_tick, cmd_tick, n_ticks, TICK_S, latch_phase_s)
    return out + offsets


def _replay_python(
    emu: EmulatedRobot,
    log: RunLog,
    read_tick: np.ndarray,
    cmd_tick: np.ndarray,
    n_ticks: int,
    phase: float,
) -> np.ndarray:
    emu.clock[1] = phase  # the servo frame's phase against the run's clock
    n = log.t_s.size
    out = np.full((n, 3), np.nan)
    row = crow = 0
    for m in range(n_ticks):
        # the samples read at this tick: the state before the tick's step; a command that
        # reaches the emulator during a tick acts from that tick's step on
        while row < n and read_tick[row] == m:
            out[row] = np.degrees(emu.q)
            row += 1
        while crow < n and cmd_tick[crow] == m:
            for i, pulse in enumerate(log.pulses_us[crow]):
                emu.command(i, float(pulse))
            crow += 1
        emu.advance(TICK_S)
        if not np.all(np.abs(emu.q) < 3.0):  # beyond any joint's range: diverged
            break
    return out
