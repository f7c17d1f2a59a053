"""``biobalance emulate --rerun``: the emulated robot recorded while the emulator runs.

:class:`EmulatorStream` records it; :func:`emulator_columns` names what is recorded.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biobalance.config.params import JOINTS
from biobalance.report.rerun.recording import open_recording
from biobalance.report.rerun.viewer import Viewer

if TYPE_CHECKING:
    from biobalance.config.robot import Robot
    from biobalance.sim.servo_robot import EmulatedRobot

__all__ = [
    "EMULATOR_BLOCK_S",
    "EmulatorStream",
    "emulator_columns",
]


# [estimate] The emulator's rows go to Rerun in blocks of this much emulated time: a viewer
# redraws at ~60 Hz, so 0.1 s looks live, and one send_columns per series per block (not per
# 1 ms tick) keeps the recording's cost out of the emulator's real-time loop.
EMULATOR_BLOCK_S = 0.1


def emulator_columns(robot: EmulatedRobot) -> list[str]:
    """The columns :class:`EmulatorStream` records of an emulated robot.

    Parameters
    ----------
    robot : EmulatedRobot
        The emulated robot (:class:`biobalance.sim.servo_robot.EmulatedRobot`).

    Returns
    -------
    list of str
        ``t`` [s]; the true joint angles ``q_true_<joint>`` [rad] and velocities
        ``qd_true_<joint>`` [rad/s]; per servo the pulse it received ``pulse_<servo>`` [us]
        (nan: none, or off), its horn angle ``servo_angle_<servo>_deg`` [deg] and its wire's
        tension ``tension_<servo>_N`` [N]; the springs' joint torques ``tau_springs_<joint>``
        [N m] (mean over the last tick; nan while held); then the plant's own columns (with
        the feet on the floor: each foot's normal and tangential force [N], centre of
        pressure x [m], contact, and the feet's pose).
    """
    names = [s.name for s in robot.hw.servos]
    return [
        "t",
        *(f"q_true_{j}" for j in JOINTS),
        *(f"qd_true_{j}" for j in JOINTS),
        *(f"pulse_{n}" for n in names),
        *(f"servo_angle_{n}_deg" for n in names),
        *(f"tension_{n}_N" for n in names),
        *(f"tau_springs_{j}" for j in JOINTS),
        *robot.plant.extra_columns,
    ]


class EmulatorStream:
    """``biobalance emulate --rerun``: the emulated robot, sampled every tick, sent in blocks.

    :meth:`sample` (called by the emulator after each tick, :func:`biobalance.hardware.
    emulator.serve`'s ``on_tick``) copies the robot's state into a row; every
    :data:`EMULATOR_BLOCK_S` of emulated time the block goes to a sender thread, which sends
    it with :meth:`Recorder.send` (``send_columns`` per series, the robot's pose), so the
    real-time loop only copies numbers.

    Parameters
    ----------
    robot : EmulatedRobot
        The emulated robot.
    model_robot : Robot
        Its robot file (geometry and forward kinematics for the 3-D view).
    save : pathlib.Path, optional
        The ``.rrd`` file to write.
    spawn : bool
        Open a viewer and stream to it.
    period_s : float
        The emulator's tick [s] (sets the block's rows).
    viewer : Viewer, optional
        Other live destinations (a viewer elsewhere, a served web viewer).
    """

    def __init__(
        self,
        robot: EmulatedRobot,
        model_robot: Robot,
        *,
        save: Path | None = None,
        spawn: bool = False,
        period_s: float = 1e-3,
        viewer: Viewer | None = None,
    ) -> None:
        import queue
        import threading

        self.robot = robot
        self.columns = emulator_columns(robot)
        self.recorder = open_recording(
            self.columns,
            robot=model_robot,
            save=save,
            spawn=spawn,
            name="biobalance emulate",
            viewer=viewer,
        )
        self._rows = max(1, round(EMULATOR_BLOCK_S / period_s))
        self._block = np.empty((self._rows, len(self.columns)))
        self._n = 0
        self._extra = np.empty(len(robot.plant.extra_columns))
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._send, name="rerun-emulate", daemon=True)
        self._thread.start()
        self.sample()  # the posture it starts from, t = 0

    def sample(self) -> None:
        """Record the robot's state now as one row (sent with its block)."""
        r, plant = self.robot, self.robot.plant
        row = self._block[self._n]
        ns = len(r.hw.servos)
        row[0] = r.t
        row[1:4] = plant.data.qpos[plant.qpos_index]
        row[4:7] = plant.data.qvel[plant.dof_index]
        k = 7
        row[k : k + ns] = np.where(r.powered, r.commanded_us, np.nan)
        row[k + ns : k + 2 * ns] = r.angle_deg
        row[k + 2 * ns : k + 3 * ns] = r.tensions()
        k += 3 * ns
        row[k : k + 3] = r.springs_mean_N_m
        if self._extra.size:
            plant.measure(self._extra)
            row[k + 3 :] = self._extra
        self._n += 1
        if self._n == self._rows:
            self._queue.put(self._block)
            self._block = np.empty_like(self._block)
            self._n = 0

    def _send(self) -> None:
        while (block := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self.recorder.send(block)
                except BaseException as exc:  # reported by close(), in the caller's thread
                    self._error = exc

    def close(self, hold: Callable[[str], None] | None = None) -> Path | None:
        """Send what is left, stop the sender and close the recording.

        Parameters
        ----------
        hold : callable, optional
            With a served web viewer: called with its address before the server stops.

        Returns
        -------
        pathlib.Path or None
            The ``.rrd`` file written, if any.
        """
        if self._n:
            self._queue.put(self._block[: self._n].copy())
            self._n = 0
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            self.recorder.abort()
            raise self._error
        return self.recorder.close(hold)
