"""The servo line's byte handler: bytes in -> decoded commands -> the board and the robot.

:class:`LineHandler` knows the hardware file's boards and channels: for a Maestro it feeds
the emulated board (:class:`~biobalance.hardware.emulator.maestro_board.MaestroState`) byte by
byte and collects its replies; for the 8-servo controllers it commands the robot's servos
directly. The robot is any object with the
:class:`~biobalance.sim.servo_robot.EmulatedRobot` interface, so no simulator is imported.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from biobalance.config.errors import InputError
from biobalance.hardware import boards
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.emulator.maestro_board import MaestroState
from biobalance.hardware.emulator.pot_noise import PotNoise
from biobalance.hardware.pololu import maestro
from biobalance.hardware.pololu.maestro import ADC_MAX, TARGET_UNITS_PER_US, MaestroErrorBits
from biobalance.hardware.pololu.wire import Command
from biobalance.hardware.sensors import Calibration

__all__ = [
    "LineHandler",
    "RobotPhysics",
]


class RobotPhysics(Protocol):
    """What the emulator needs of the robot's physics.

    :class:`~biobalance.sim.servo_robot.EmulatedRobot` is one (the twin's servos, springs and
    MuJoCo body); the emulator names only this interface, so that the hardware side imports
    no simulator (the import contracts in pyproject.toml, type-only imports included).

    Attributes
    ----------
    q : numpy.ndarray, shape (3,)
        The joints' angles [rad] (ankle, knee, hip), which the potentiometers read.
    powered : numpy.ndarray of bool
        Per servo: it holds its pulse (False: limp, no pulse).
    commanded_us : numpy.ndarray
        Per servo: the latest pulse on the line [us] (nan: none, or off), which the emulator
        watches to time a safe stop's slack command.
    """

    q: np.ndarray
    powered: np.ndarray
    commanded_us: np.ndarray

    def command(self, servo: int, pulse_us: float | None) -> None:
        """Command one servo.

        Parameters
        ----------
        servo : int
            Its index in the hardware file's ``servos``.
        pulse_us : float or None
            The pulse [us] it is to hold; None turns it off (limp).
        """
        ...

    def advance(self, dt: float) -> None:
        """Move the servos and the body on in time.

        Parameters
        ----------
        dt : float
            The time step [s].
        """
        ...


class LineHandler:
    """Bytes in -> commands -> emulator; replies out. Knows the board/channel layout.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description (boards of one kind).
    robot : RobotPhysics
        The physics to command (``command``, ``q``, ``powered``).
    serial_timeout_s : float, optional
        Maestro only: override the board's serial timeout [s] (0: off).
    pot_noise : PotNoise, optional
        Noise and bias added to each potentiometer reading (default: exact readings).

    Attributes
    ----------
    decoder : biobalance.hardware.pololu.wire.Decoder
        The boards' decoder.
    maestro : MaestroState or None
        The emulated Maestro (None for 8-servo controllers).
    unknown_channel : int
        Commands for channels with neither a servo nor a potentiometer.
    """

    def __init__(
        self,
        hw: HardwareConfig,
        robot: RobotPhysics,
        serial_timeout_s: float | None = None,
        pot_noise: PotNoise | None = None,
    ) -> None:
        self.hw, self.robot = hw, robot
        self.pot_noise = pot_noise or PotNoise((0.0, 0.0, 0.0))  # exact readings
        self.boards = {b.name: b for b in hw.boards}
        kinds = {b.kind for b in hw.boards}
        if len(kinds) != 1:
            raise InputError("emulator: all boards on one line must be of one kind")
        self.kind = kinds.pop()
        self.unknown_channel = 0
        if self.kind == "maestro":
            if len(hw.boards) != 1:
                raise InputError("emulator: one Maestro per serial line is supported")
            b = hw.boards[0]
            self.maestro: MaestroState | None = MaestroState(hw, serial_timeout_s)
            # The Maestro has a device number whatever the host's protocol: compact packets
            # are obeyed, Pololu packets only for its own number [MAESTRO 5.c].
            self.decoder = maestro.MaestroDecoder(b.device_number, b.channels)
            self._sent: list[float | None] = [None] * len(hw.servos)
        else:
            self.maestro = None
            self.decoder = boards.make_decoder(hw)
        # the servo number on the line -> servo index
        self.servo_at = {
            boards.line_key(self.boards[s.board], s.channel): i for i, s in enumerate(hw.servos)
        }

    @property
    def errors(self) -> int:
        """Malformed or unknown bytes plus commands for unknown channels."""
        return self.decoder.errors + self.unknown_channel

    @property
    def error_bits(self) -> int:
        """The Maestro's error register now (0 for other boards)."""
        return 0 if self.maestro is None else self.maestro.error_bits

    def feed_replies(self, data: bytes) -> list[bytes]:
        """Decode what arrived, obey it, and list the replies one by one.

        Parameters
        ----------
        data : bytes
            The bytes a client sent.

        Returns
        -------
        list of bytes
            One entry per reply, in order.
        """
        if self.maestro is None:
            for cmd in self.decoder.feed(data):
                self._ssc(cmd)
            return []
        replies: list[bytes] = []
        m, dec = self.maestro, self.decoder
        # Byte by byte, so that a protocol error sets its bit (and sends the servos home)
        # before any later command of the same read is obeyed, as on the real line.
        for i in range(len(data)):
            before = dec.errors
            cmds = dec.feed(data[i : i + 1])
            if dec.errors != before:
                m.error(MaestroErrorBits.SERIAL_PROTOCOL)  # [MAESTRO 4.e bit 4]
            for cmd in cmds:
                if cmd.channel is not None and cmd.kind in (
                    "set_target",
                    "set_off",
                    "get_position",
                ):
                    if cmd.channel not in self.servo_at and cmd.channel not in m.inputs:
                        self.unknown_channel += 1
                reply = m.obey(cmd, self._read_input)
                if reply:
                    replies.append(reply)
        self._sync_robot()
        return replies

    def feed(self, data: bytes) -> bytes:
        """Decode what arrived, command the robot, answer the requests.

        Parameters
        ----------
        data : bytes
            The bytes a client sent.

        Returns
        -------
        bytes
            The replies (Get Position, Get Errors, Get Moving State...), in order.
        """
        return b"".join(self.feed_replies(data))

    def tick(self, dt: float) -> None:
        """Advance the board's own clock (Maestro ramps, serial timeout) by ``dt`` [s].

        Parameters
        ----------
        dt : float
            Time step [s].
        """
        if self.maestro is not None:
            self.maestro.tick(dt)
            self._sync_robot()

    def _read_input(self, joint: int, cal: Calibration) -> int:
        return self.pot_noise.counts(joint, self.robot.q[joint], cal, ADC_MAX)

    def _sync_robot(self) -> None:
        """Send the robot each servo's pulse where it changed (None: off)."""
        m = self.maestro
        assert m is not None
        for ch in m.channels:
            i = ch.servo
            if i is None:
                continue
            pulse = ch.position / TARGET_UNITS_PER_US if ch.position else None
            if pulse != self._sent[i]:
                self._sent[i] = pulse
                self.robot.command(i, pulse)

    def _ssc(self, cmd: Command) -> None:
        key = cmd.channel
        if cmd.kind in ("set_target", "set_off"):
            if key not in self.servo_at:
                self.unknown_channel += 1
                return
            off = cmd.kind == "set_off" or not cmd.pulse_us
            self.robot.command(self.servo_at[key], None if off else cmd.pulse_us)
        elif cmd.kind == "set_parameters" and key in self.servo_at and cmd.on is False:
            self.robot.command(self.servo_at[key], None)
