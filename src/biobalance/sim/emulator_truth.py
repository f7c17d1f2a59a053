"""What the emulated robot really did while a controller drove it: its true state as a run log.

A ``run`` over the emulator's pty logs what the *controller* saw: the potentiometers' readings,
rounded and noisy, and nothing of the feet. The twin's verdict on a gain set ("stands": not
fallen, feet down, |ankle| within a bound; ``experiments.trials.robot_summary``) needs the
truth: the joints' true angles and the feet's contact. :class:`EmulatorTruth` samples it from
the emulator's physics once per tick (the twin logs at its 1 kHz controller rate; the
emulator ticks at 1 ms) and gives it back as a :class:`~biobalance.trajectory.Trajectory`, so
that the twin's own summaries judge it, number for number the same code.

The log covers the span a controller drove the robot: from the first tick with every servo
powered and the robot released (``EmulatedRobot.held`` false), time 0 there, to the end of
the control. ``run``'s safe stop (``hardware.link.ServoLink.slack_and_off``) sends every
servo its slack pulse, waits for the slowest to get there from the pulse it was last sent
(:func:`~biobalance.hardware.safety.slack_settle_s`), then switches them off, and the robot
sags and collapses: that is not the run. So when a servo goes off, the span ends at the last
change of the pulses, and no later than that same wait, computed from the pulses in force
before that change, before the off. For a board that does not ramp (every board ``run``
drives: nothing it sends sets a Maestro's speed or acceleration) the last change is the slack
command, and the stop's own wait makes the off come at least that long after it: the span
ends at the slack command. Servos switched off with no slack command first (the Maestro's
serial timeout) end it that wait before the off. A board that ramps its outputs to slack
changes them during the wait: its last change is the ramp's last step, and the pulses before
it are near slack, so the span then ends about a servo frame before the off and holds the
ramp to slack. It stops at a fall as the twin does (``trajectory.stop_code``). It records one
run: after the span ends, a second ``run`` against the same emulator is not recorded.

Columns: :data:`~biobalance.trajectory.COLUMNS` with ``q_*``/``qd_*`` the true angles
[rad] and velocities [rad/s] and ``tau_mean_*`` the springs' mean joint torque over the tick
[N m] (``EmulatedRobot.springs_mean_N_m``); the controller's columns (gains, stretches,
muscle forces, ``tau_*``) are NaN: the emulator does not know them, the run's own log has
them. Then the plant's extra columns (feet, cable) and ``servos_powered``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from biobalance.config.params import Params
from biobalance.hardware.safety import slack_settle_s
from biobalance.trajectory import (
    COLUMNS,
    COMPLETED,
    RUNNING,
    SLICES,
    STOP_NAMES,
    Trajectory,
    stop_code,
)

if TYPE_CHECKING:
    from biobalance.sim.servo_robot import EmulatedRobot

__all__ = [
    "TRUTH_MAX_S",
    "EmulatorTruth",
]

#: [estimate] The longest span kept [s]: 10 min of 1 ms rows of ~70 float64 columns is
#: 340 MB; an emulator left running longer keeps its first 10 min (``truncated``).
TRUTH_MAX_S = 600.0
_BLOCK_ROWS = 4096


class EmulatorTruth:
    """Samples the emulated robot's true state while a controller drives it.

    Parameters
    ----------
    robot : EmulatedRobot
        The emulator's physics (``q``, ``powered``, ``held``, ``plant``).
    p : Params
        ``simulation.fall_angle_deg`` (where the log stops) and the run's other settings.
    period_s : float
        The time between two :meth:`sample` calls [s] (the emulator's tick, 1 ms).

    Attributes
    ----------
    columns : tuple of str
        The log's columns (module docstring).
    truncated : bool
        The span passed :data:`TRUTH_MAX_S` and only its start was kept.
    """

    def __init__(self, robot: EmulatedRobot, p: Params, period_s: float = 1e-3) -> None:
        self.robot, self.p, self.period_s = robot, p, period_s
        self.columns = (*COLUMNS, *robot.plant.extra_columns, "servos_powered")
        self._extra = np.zeros(len(robot.plant.extra_columns))
        self._blocks: list[np.ndarray] = []
        self._n = 0  # rows in the last block
        self._t0: float | None = None  # emulator time of the first controlled tick
        self._done = False  # the span ended (servos off, a fall, or the cap)
        self._stop = STOP_NAMES[COMPLETED]
        self._fall_rad = np.radians(p.simulation.fall_angle_deg)
        self._pulses = np.full(len(robot.hw.servos), np.nan)  # the last pulses seen
        self._before = np.full(len(robot.hw.servos), np.nan)  # those before the last change
        self._last_change = 0  # the row at which the pulses last changed
        self._end: int | None = None  # rows that are the run (None: all so far)
        self.truncated = False

    def sample(self) -> None:
        """Record this tick (``serve``'s ``on_tick``): only numbers are copied."""
        r = self.robot
        controlled = not r.held and bool(np.all(r.powered))
        if self._done or (self._t0 is None and not controlled):
            return
        if not controlled:  # a servo went off: the run ended with the stop's slack command
            wait_s = slack_settle_s(r.hw, self._before)
            self._end = max(0, min(self._last_change, self.rows - round(wait_s / self.period_s)))
            self._done = True
            return
        if self._t0 is None:
            self._t0 = r.t
        if r.t - self._t0 > TRUTH_MAX_S:
            self._done = self.truncated = True
            return
        if not self._blocks or self._n == _BLOCK_ROWS:
            self._blocks.append(np.full((_BLOCK_ROWS, len(self.columns)), np.nan))
            self._n = 0
        row = self._blocks[-1][self._n]
        plant = r.plant
        q = plant.data.qpos[plant.qpos_index]
        qd = plant.data.qvel[plant.dof_index]
        row[0] = r.t - self._t0
        row[SLICES["q"]] = q
        row[SLICES["qd"]] = qd
        row[SLICES["tau_mean"]] = r.springs_mean_N_m
        n_extra = self._extra.size
        if n_extra:
            plant.measure(self._extra)
            row[len(COLUMNS) : len(COLUMNS) + n_extra] = self._extra
        row[-1] = float(np.count_nonzero(r.powered))
        if not np.array_equal(r.commanded_us, self._pulses, equal_nan=True):
            self._before[:] = self._pulses
            self._pulses[:] = r.commanded_us
            self._last_change = self.rows
        self._n += 1
        code = stop_code(q, qd, self._fall_rad)
        if code != RUNNING:  # fell or diverged: the twin's run stops here too
            self._stop = STOP_NAMES[code]
            self._done = True

    @property
    def controlled_s(self) -> float:
        """How long the controller drove the robot, as logged [s] (0: not at all)."""
        return self.period_s * self.rows

    @property
    def rows(self) -> int:
        """Rows that are the run (module docstring)."""
        logged = 0 if not self._blocks else _BLOCK_ROWS * (len(self._blocks) - 1) + self._n
        return logged if self._end is None else min(logged, self._end)

    def trajectory(self) -> Trajectory:
        """The log so far as a run.

        Returns
        -------
        Trajectory
            Stop "completed" unless it fell or diverged; ``period`` the tick, ``duration``
            the span logged, ``meta`` the plant's (feet, sole) with the weight of the
            emulated (possibly deviating) robot.
        """
        log = (
            np.concatenate(self._blocks)[: self.rows]
            if self._blocks
            else np.zeros((0, len(self.columns)))
        )
        model = self.robot.plant.model
        weight_N = float(model.body_mass.sum() * -model.opt.gravity[2])
        meta = {**self.robot.plant.meta, "weight_N": weight_N, "source": "emulator truth"}
        return Trajectory(log, self._stop, self.period_s, self.controlled_s, self.columns, meta)
