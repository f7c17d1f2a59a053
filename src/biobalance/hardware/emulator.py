"""An emulated robot behind a pseudo-terminal: ``biobalance run`` can be tried with no hardware.

The emulator opens a pty pair and makes ``link`` a symlink to its slave end, so a client opens
``link`` exactly as it would open /dev/ttyACM0. It then runs in real time, every millisecond:

1. reads the bytes that arrived and decodes them with the configured protocol's decoder,
2. obeys them as the board would. A Maestro (:class:`MaestroState`) is emulated as its User's
   Guide defines it [MAESTRO = Pololu Maestro Servo Controller User's Guide, sections 4.b, 4.e,
   5.c, 5.e, 5.f]: targets clamped to each channel's min/max, Set Speed / Set Acceleration
   ramps, Get Position answering the pulse being sent (or a potentiometer's 10-bit reading),
   Get Moving State, Get Errors with the serial error bits (cleared on read), Go Home, Get
   Script Status, the serial timeout, and on every error all servos to their home setting
   (off unless configured),
3. queues the replies and writes them when the line can take them (:class:`OutputFifo`):
   a client that does not read its replies can never crash the emulator,
4. advances the robot's physics by one tick: any object with the
   :class:`~biobalance.sim.servo_robot.EmulatedRobot` interface (``command``, ``advance``,
   ``q``, ``powered``), given by the caller, so that this module needs no simulator.

Potentiometers read by "other A/D hardware" (``source = "adc"``, the paper's UEI board) are
served on a second pty, ``<link>.adc`` (:func:`adc_link_path`), in the line protocol of
:class:`AdcHandler`.

Closing the emulator (duration over, Ctrl-C, SIGTERM) closes the master end: the client then
sees its port fail, which is how the runner's lost-port handling is tested.

Settings read from the hardware file where present (``getattr`` with the Maestro's factory
default [MAESTRO 3 "Default Settings"] otherwise): board ``serial_timeout_s`` (0: off),
``minissc_offset`` (0); servo ``home_us`` (None or 0: off), ``speed`` and ``acceleration``
(the start-up limits, 0: none); potentiometer ``counts_max`` (the converter's largest reading).
"""

from __future__ import annotations

import gc
import math
import os
import select
import signal
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.hardware import boards
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pololu import maestro
from biobalance.hardware.pololu.maestro import (
    ADC_MAX,
    TARGET_UNITS_PER_US,
    MaestroErrorBits,
    maestro_reply,
)
from biobalance.hardware.pololu.wire import Command
from biobalance.hardware.sensors import Calibration

if TYPE_CHECKING:
    from biobalance.sim.servo_robot import EmulatedRobot

__all__ = [
    "ADC_COUNTS_MAX",
    "ADC_LINE_MAX_BYTES",
    "MAESTRO_ACCEL_UPDATES",
    "MAESTRO_MAX_ACCELERATION",
    "MAESTRO_MAX_SPEED",
    "MAESTRO_MAX_US",
    "MAESTRO_MIN_US",
    "MAESTRO_UPDATE_S",
    "OUTPUT_FIFO_BYTES",
    "AdcHandler",
    "LineHandler",
    "MaestroState",
    "OutputFifo",
    "adc_link_path",
    "open_link",
    "serve",
]

#: The Maestro moves each channel's output once per 10 ms: speed is in (0.25 us)/(10 ms) at
#: the default 20 ms period [MAESTRO 4.b "Speed"], and "the Micro Maestro does update the
#: position variable for each servo every 10 ms" (Pololu staff, forum thread 17541).
MAESTRO_UPDATE_S = 0.010
#: Acceleration is in (0.25 us)/(10 ms)/(80 ms) [MAESTRO 4.b]: the speed changes by the
#: setting once per 80 ms, i.e. by setting / 8 per 10 ms update.
MAESTRO_ACCEL_UPDATES = 8
#: Larger Set Speed / Set Acceleration values are truncated to these (Pololu staff, forum
#: "Speed and Acceleration in Arduino"; the Control Center's ranges 0-10000 and 0-255).
MAESTRO_MAX_SPEED = 10000
MAESTRO_MAX_ACCELERATION = 255
#: A channel's factory pulse limits, for channels the hardware file does not configure:
#: "a minimum pulse width of 992 us and a maximum pulse width of 2000 us" [MAESTRO 3
#: "Default Settings"].
MAESTRO_MIN_US = 992.0
MAESTRO_MAX_US = 2000.0
#: [estimate] Bytes of replies held for a client that is not reading (beyond the kernel's own
#: pty buffer, ~4 KB): a Maestro's transmit path holds no more than a few USB packets; 4 KB is
#: 2048 unread Get Position replies, ~2 s of the runner's reads, far more than any client that
#: reads at all leaves behind.
OUTPUT_FIFO_BYTES = 4096
#: [estimate] The emulated A/D converter's largest reading when the hardware file gives none:
#: the SSC profile's 14-bit converter (examples/hardware/pololu-ssc.toml), 0-16383.
ADC_COUNTS_MAX = 16383
#: [estimate] A request line longer than this is discarded (a request is ~10 bytes).
ADC_LINE_MAX_BYTES = 64


class _Robot(Protocol):
    """What the emulator needs of the physics (``EmulatedRobot`` has it)."""

    q: np.ndarray
    powered: np.ndarray

    def command(self, servo: int, pulse_us: float | None) -> None: ...

    def advance(self, dt: float) -> None: ...


class OutputFifo:
    """Replies waiting for the line, written when the pty can take them.

    A serial line cannot hold a device's replies back: the Maestro transmits each reply when
    it is ready, and a host that does not read loses what its full receive buffer cannot
    take, the newest bytes (a UART receiver's overrun). So the FIFO drops **new** replies
    when full (tail drop), never the oldest ones already "on the wire", and always whole
    replies, so that a client that later discards its input (``reset_input_buffer``) reads
    aligned replies again.

    Parameters
    ----------
    capacity : int
        Bytes held at most [B] (:data:`OUTPUT_FIFO_BYTES`).

    Attributes
    ----------
    dropped : int
        Replies dropped because the FIFO was full.
    written : int
        Bytes written to the line [B].
    """

    def __init__(self, capacity: int = OUTPUT_FIFO_BYTES) -> None:
        self.capacity = capacity
        self._buf = bytearray()
        self.dropped = 0
        self.written = 0

    def __len__(self) -> int:
        return len(self._buf)

    def push(self, reply: bytes) -> bool:
        """Queue one whole reply.

        Parameters
        ----------
        reply : bytes
            The reply.

        Returns
        -------
        bool
            False when it did not fit and was dropped.
        """
        if len(self._buf) + len(reply) > self.capacity:
            self.dropped += 1
            return False
        self._buf += reply
        return True

    def write_to(self, fd: int) -> int:
        """Write as much as the (non-blocking) line takes now.

        Parameters
        ----------
        fd : int
            The pty master.

        Returns
        -------
        int
            Bytes written [B]; 0 when the line is full (the bytes stay queued).
        """
        if not self._buf:
            return 0
        try:
            n = os.write(fd, self._buf)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:  # no client on the line (EIO): what is sent now is lost, as on a wire
            n = len(self._buf)
        del self._buf[:n]
        self.written += n
        return n


@dataclass
class _Channel:
    """One Maestro channel. Positions and targets in quarter-us (0: off) [MAESTRO 5.e]."""

    min_units: int
    max_units: int
    home_units: int = 0  # 0: off on error / Go Home [MAESTRO 4.b "Off"]
    servo: int | None = None  # index into hw.servos
    target: int = 0
    position: float = 0.0
    velocity: float = 0.0  # quarter-us per 10 ms update, signed
    speed: int = 0  # (0.25 us)/(10 ms); 0: unlimited
    acceleration: int = 0  # (0.25 us)/(10 ms)/(80 ms); 0: unlimited

    def set_target(self, units: int) -> None:
        if units == 0:  # "A target value of 0 tells the Maestro to stop sending pulses"
            self.target, self.position, self.velocity = 0, 0.0, 0.0
            return
        self.target = min(self.max_units, max(self.min_units, units))  # [MAESTRO 4.b Min/Max]
        if self.position == 0 or (self.speed == 0 and self.acceleration == 0):
            # From off the Maestro cannot know where the servo is, so the first target is sent
            # at once (Pololu staff, forum "First Servo Movement always at full speed"); with
            # no limits "setting the target ... will immediately affect the position" [5.e].
            self.position, self.velocity = float(self.target), 0.0

    def update(self) -> None:
        """One 10 ms step of the output toward the target [MAESTRO 4.b Speed, Acceleration]."""
        d = self.target - self.position
        if self.target == 0 or d == 0:
            self.velocity = 0.0
            return
        direction = 1.0 if d > 0 else -1.0
        if self.acceleration == 0:
            v = direction * (self.speed if self.speed else abs(d))
        else:
            a = self.acceleration / MAESTRO_ACCEL_UPDATES
            v = self.velocity
            # Ramp down when heading to the target and within the stopping distance: the
            # firmware's test "abs(target - position) x acceleration <= velocity^2 x 4"
            # (Pololu staff, forum "How does acceleration work?"), i.e. v^2 / (2 a / 8).
            if v * d > 0 and abs(d) * self.acceleration <= 4 * v * v:
                v -= math.copysign(min(a, abs(v)), v)
                if v == 0:  # stopped short by the discrete steps: creep on
                    v = direction * a
            else:
                v += direction * a
            if self.speed:
                v = max(-self.speed, min(self.speed, v))
        self.velocity = v
        p = self.position + v
        if (p - self.target) * direction >= 0:  # reached (or passed) the target
            p, self.velocity = float(self.target), 0.0
        self.position = p

    @property
    def moving(self) -> bool:
        return self.target != 0 and self.position != self.target

    def units(self) -> int:
        """Get Position's answer: the pulse being sent, quarter-us (0 when off)."""
        return round(self.position)


class MaestroState:
    """A Pololu Maestro's channels, error register, serial timeout, and commands.

    Error bits [MAESTRO 4.e] the emulator sets: serial protocol error (bit 4: an unknown
    command byte, a packet interrupted by another command byte, a channel the board does not
    have, a zero-length Set Multiple Targets) and serial timeout (bit 5). It never sets bits
    0-3: it stands for the Maestro on its USB command port (what /dev/ttyACM0 is), where no
    UART framing (bit 0), hardware overrun (bit 1) or lost RX byte (bit 2; a pty pushes back
    on a writer instead of losing bytes) can occur, and CRC mode (bit 3) is off, the factory
    setting [MAESTRO 3]. Nor the script bits 6-8: there is no user script.

    Parameters
    ----------
    hw : HardwareConfig
        One board of kind "maestro", its servos and potentiometers.
    serial_timeout_s : float, optional
        The Maestro's serial timeout [s]; default the board's ``serial_timeout_s`` setting,
        else 0 (off, the factory setting [MAESTRO 3]).

    Attributes
    ----------
    error_bits : int
        The error register (:class:`~biobalance.hardware.pololu.maestro.MaestroErrorBits`).
    channels : list
        Per channel: limits, home, target, position, speed, acceleration.
    t : float
        The Maestro's clock [s] (advanced by :meth:`tick`).
    """

    def __init__(self, hw: HardwareConfig, serial_timeout_s: float | None = None) -> None:
        board = hw.boards[0]
        self.board = board
        if serial_timeout_s is None:
            serial_timeout_s = float(getattr(board, "serial_timeout_s", 0.0) or 0.0)
        # The device keeps its timeout in 10 ms units (0-655.35 s, the Control Center's
        # "Timeout (s)" field) [MAESTRO 5.a "Serial Settings"].
        self.serial_timeout_s = round(serial_timeout_s * 100) / 100
        lo, hi = (round(TARGET_UNITS_PER_US * v) for v in (MAESTRO_MIN_US, MAESTRO_MAX_US))
        self.channels = [_Channel(lo, hi) for _ in range(board.channels)]
        for i, s in enumerate(hw.servos):
            ch = self.channels[s.channel]
            ch.servo = i
            ch.min_units = round(TARGET_UNITS_PER_US * s.min_us)
            ch.max_units = round(TARGET_UNITS_PER_US * s.max_us)
            home = getattr(s, "home_us", None)
            ch.home_units = round(TARGET_UNITS_PER_US * home) if home else 0
            ch.speed = int(getattr(s, "speed", 0) or 0)
            ch.acceleration = int(getattr(s, "acceleration", 0) or 0)
        self.inputs: dict[int, tuple[int, Calibration]] = {
            p.channel: (JOINTS.index(p.joint), _calibration(p))
            for p in hw.potentiometers
            if p.source == "maestro"
        }
        self.error_bits = 0
        self.t = 0.0
        self._next_update = MAESTRO_UPDATE_S
        self._last_command_t = 0.0

    def error(self, bit: int) -> None:
        """An error occurred: set its bit and send every channel home [MAESTRO 4.e].

        Parameters
        ----------
        bit : int
            A :class:`~biobalance.hardware.pololu.maestro.MaestroErrorBits` value.
        """
        self.error_bits |= int(bit)
        self.go_home()

    def go_home(self) -> None:
        """Every servo channel to its home setting: off, or its home target [MAESTRO 5.e]."""
        for ch in self.channels:
            ch.set_target(ch.home_units)

    def obey(self, cmd: Command, read_input) -> bytes:
        """Carry out one decoded command for this Maestro.

        Parameters
        ----------
        cmd : Command
            A command addressed to this Maestro.
        read_input : callable
            (joint index, Calibration) -> 10-bit reading, for input channels.

        Returns
        -------
        bytes
            The reply (empty for commands that have none).
        """
        self._last_command_t = self.t  # a valid command: the serial timeout restarts
        kind, ch = cmd.kind, cmd.channel
        if kind in ("set_target", "set_off"):
            if ch in self.inputs:
                return b""  # a target has no effect on an input channel [MAESTRO 5.e]
            if kind == "set_off":
                units = 0
            elif cmd.protocol == "minissc":  # an 8-bit target: neutral +- range [5.e]
                units = round(TARGET_UNITS_PER_US * float(cmd.pulse_us or 0.0))
            else:
                units = int(cmd.raw or 0)
            self.channels[ch].set_target(units)
        elif kind == "set_speed":
            self.channels[ch].speed = min(int(cmd.raw or 0), MAESTRO_MAX_SPEED)
        elif kind == "set_acceleration":
            self.channels[ch].acceleration = min(int(cmd.raw or 0), MAESTRO_MAX_ACCELERATION)
        elif kind == "get_position":
            if ch in self.inputs:
                return maestro_reply(read_input(*self.inputs[ch]))
            return maestro_reply(self.channels[ch].units())
        elif kind == "get_moving_state":  # one byte: 1 while any output is still ramping
            return bytes((int(any(c.moving for c in self.channels)),))
        elif kind == "get_errors":  # two bytes, low first; reading clears the register
            bits, self.error_bits = self.error_bits, 0
            return maestro_reply(bits)
        elif kind == "go_home":
            self.go_home()
        elif kind == "get_script_status":  # no user script: always stopped (1) [5.f]
            return b"\x01"
        # set_pwm, stop_script, restart_script: no PWM output nor script is emulated.
        return b""

    def tick(self, dt: float) -> None:
        """Advance the Maestro's clock: 10 ms output updates, the serial timeout.

        Parameters
        ----------
        dt : float
            Time step [s].
        """
        self.t += dt
        while self.t >= self._next_update - 1e-12:
            self._next_update += MAESTRO_UPDATE_S
            for ch in self.channels:
                if ch.moving:
                    ch.update()
        timeout = self.serial_timeout_s
        if timeout and self.t - self._last_command_t >= timeout - 1e-12:
            # "this error occurs whenever the timeout period has elapsed without the Maestro
            # receiving any valid serial commands" [MAESTRO 4.e]; it recurs each period.
            self._last_command_t = self.t
            self.error(MaestroErrorBits.SERIAL_TIMEOUT)


def _calibration(p) -> Calibration:
    return Calibration(p.counts_at_zero, p.deg_per_count, p.sign)


class LineHandler:
    """Bytes in -> commands -> emulator; replies out. Knows the board/channel layout.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description (boards of one kind).
    robot : EmulatedRobot
        The physics to command (``command``, ``q``, ``powered``).
    serial_timeout_s : float, optional
        Maestro only: override the board's serial timeout [s] (0: off).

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
        robot: EmulatedRobot | _Robot,
        serial_timeout_s: float | None = None,
    ) -> None:
        self.hw, self.robot = hw, robot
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
            self.decoder = maestro.MaestroDecoder(
                b.device_number, b.channels, minissc_offset=getattr(b, "minissc_offset", 0)
            )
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
        counts = cal.counts(math.degrees(self.robot.q[joint]))
        return int(min(ADC_MAX, max(0, round(float(counts)))))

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


class AdcHandler:
    """The "other A/D hardware" (``source = "adc"`` potentiometers) on a line of its own.

    Protocol (ASCII lines; ours, the paper's UEI board sits on a PCI bus, not a serial line):

    * request ``r`` followed by channel numbers, each after one space, ending in ``\\n``
      (a ``\\r`` before it is ignored): ``r 0 1 2\\n``. A bare ``r\\n`` names every channel
      from 0 to the highest configured one.
    * reply: the named channels' raw readings, decimal, separated by single spaces, ending
      in ``\\n``: ``11878 11902 11870\\n``. A channel with no potentiometer reads 0.
    * anything else (unknown request, bad number, a line over :data:`ADC_LINE_MAX_BYTES`):
      the reply ``?\\n``, counted in :attr:`errors`.

    Parameters
    ----------
    hw : HardwareConfig
        Its ``source = "adc"`` potentiometers: channel, calibration and ``counts_max``
        (default :data:`ADC_COUNTS_MAX`); readings are clamped to 0..counts_max.
    robot : EmulatedRobot
        Gives the joint angles ``q`` [rad].

    Attributes
    ----------
    errors : int
        Malformed requests.
    """

    def __init__(self, hw: HardwareConfig, robot: EmulatedRobot | _Robot) -> None:
        self.robot = robot
        self.pots = {
            p.channel: (
                JOINTS.index(p.joint),
                _calibration(p),
                int(getattr(p, "counts_max", None) or ADC_COUNTS_MAX),
            )
            for p in hw.potentiometers
            if p.source == "adc"
        }
        self.n_channels = max(self.pots, default=-1) + 1
        self.errors = 0
        self._line = bytearray()
        self._overlong = False

    def reading(self, channel: int) -> int:
        """The raw reading of one channel now.

        Parameters
        ----------
        channel : int
            The converter's channel.

        Returns
        -------
        int
            Counts, 0..counts_max (0 for a channel with no potentiometer).
        """
        if channel not in self.pots:
            return 0
        joint, cal, top = self.pots[channel]
        counts = cal.counts(math.degrees(self.robot.q[joint]))
        return int(min(top, max(0, round(float(counts)))))

    def feed_replies(self, data: bytes) -> list[bytes]:
        """Answer every complete request line.

        Parameters
        ----------
        data : bytes
            What the client sent.

        Returns
        -------
        list of bytes
            One reply line per request.
        """
        out: list[bytes] = []
        for b in data:
            if b != 0x0A:
                if len(self._line) >= ADC_LINE_MAX_BYTES:
                    self._overlong = True
                else:
                    self._line.append(b)
                continue
            line, overlong = bytes(self._line).rstrip(b"\r"), self._overlong
            self._line.clear()
            self._overlong = False
            out.append(b"?\n" if overlong else self._answer(line))
        return out

    def _answer(self, line: bytes) -> bytes:
        parts = line.split(b" ")
        if parts[0] != b"r":
            self.errors += 1
            return b"?\n"
        if len(parts) == 1:
            channels = list(range(self.n_channels))
        else:
            if not all(p.isdigit() and len(p) <= 3 for p in parts[1:]):
                self.errors += 1
                return b"?\n"
            channels = [int(p) for p in parts[1:]]
        return (" ".join(str(self.reading(c)) for c in channels) + "\n").encode()


def adc_link_path(link: Path) -> Path:
    """Where the emulator serves the "adc" potentiometers, beside the servo line's link.

    Parameters
    ----------
    link : Path
        The servo line's symlink (``--link``).

    Returns
    -------
    Path
        ``<link>.adc`` (``/tmp/robot.tty`` -> ``/tmp/robot.tty.adc``).
    """
    return link.with_name(link.name + ".adc")


def open_link(link: Path) -> tuple[int, int]:
    """A pty pair whose slave end a symlink points to.

    Parameters
    ----------
    link : Path
        The symlink to create (an existing symlink is replaced; anything else refused).

    Returns
    -------
    tuple of int
        (master fd, slave fd); the master is non-blocking, the slave raw.
    """
    if link.exists() or link.is_symlink():
        if not link.is_symlink():
            raise InputError(f"{link}: exists and is not a symlink; refusing to replace it")
        link.unlink()
    master, slave = os.openpty()
    tty.setraw(slave)  # no line discipline: bytes pass untouched
    os.set_blocking(master, False)
    link.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(os.ttyname(slave), link)
    return master, slave


@dataclass
class _Line:
    """One served pty: its handler and its queue of replies."""

    link: Path
    master: int
    slave: int
    handler: LineHandler | AdcHandler
    out: OutputFifo
    received: int = 0


def _read(line: _Line, left_s: float) -> None:
    try:
        data = os.read(line.master, 4096)
    except (BlockingIOError, InterruptedError):
        return
    except OSError:  # no client has the slave open: nothing to read
        time.sleep(min(max(left_s, 0.0), 1e-4))
        return
    if data:
        line.received += len(data)
        for reply in line.handler.feed_replies(data):
            line.out.push(reply)


def serve(
    hw: HardwareConfig,
    robot: EmulatedRobot,
    link: Path,
    duration_s: float | None,
    period_s: float = 1e-3,
    on_ready=None,
    *,
    adc_link: Path | None = None,
    serial_timeout_s: float | None = None,
    stop_event: threading.Event | None = None,
    on_tick=None,
) -> dict:
    """Run the emulator on ``link`` in real time.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description.
    robot : EmulatedRobot
        The physics, advanced by ``period_s`` each tick.
    link : Path
        Where to put the symlink to the pty.
    duration_s : float or None
        Emulated time [s]; None: until SIGINT/SIGTERM (or ``stop_event``).
    period_s : float
        Tick [s] (1 ms).
    on_ready : callable, optional
        Called once the link exists.
    adc_link : Path, optional
        Where to serve the "adc" potentiometers (:class:`AdcHandler`); default
        :func:`adc_link_path` when the hardware file has any, else none.
    serial_timeout_s : float, optional
        Maestro: override the board's serial timeout [s] (0: off).
    stop_event : threading.Event, optional
        Stop when set (signals are only caught when running in the main thread).
    on_tick : callable, optional
        Called with no arguments after each tick's physics (e.g. to record the robot's state:
        ``biobalance emulate --rerun``); it runs inside the real-time loop, so it should only
        copy numbers.

    Returns
    -------
    dict
        seconds, bytes_received, errors, late_ticks, late_max_ms, powered, q_deg,
        replies_dropped, error_bits (the Maestro's register at the end, 0 otherwise), adc_link
        (str or None), adc_errors.
    """
    handler = LineHandler(hw, robot, serial_timeout_s)
    if adc_link is None and any(p.source == "adc" for p in hw.potentiometers):
        adc_link = adc_link_path(link)
    # The A/D line first: a client waits for the servo line's link to appear (tests, `run`
    # after `emulate &`), so that link must mean both are ready.
    adc_lines = []
    if adc_link is not None:
        adc_lines = [_Line(adc_link, *open_link(adc_link), AdcHandler(hw, robot), OutputFifo())]
    try:
        lines = [_Line(link, *open_link(link), handler, OutputFifo()), *adc_lines]
    except BaseException:
        _close(adc_lines)
        raise
    stop = {"flag": False}

    def _stop(*_a) -> None:
        stop["flag"] = True

    in_main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    late_max, late_ticks = 0.0, 0
    t0 = time.perf_counter()
    k = 0
    gc.collect()
    gc.freeze()  # see runner.Runner.run: keep garbage collections short in the real-time loop
    by_fd = {ln.master: ln for ln in lines}
    try:
        if on_ready is not None:
            on_ready()
        while not stop["flag"] and not (stop_event is not None and stop_event.is_set()):
            if duration_s is not None and k * period_s >= duration_s:
                break
            deadline = t0 + (k + 1) * period_s
            stalled: set[int] = set()  # lines whose pty took nothing this tick
            # Until this tick's deadline: read and answer bytes as they come, and write the
            # queued replies whenever the pty can take them (never blocking, never raising).
            while True:
                left = deadline - time.perf_counter()
                writers = [ln.master for ln in lines if ln.out and ln.master not in stalled]
                readable, writable, _ = select.select(list(by_fd), writers, [], max(0.0, left))
                for fd in readable:
                    _read(by_fd[fd], left)
                for fd in writable:
                    if by_fd[fd].out.write_to(fd) == 0:
                        stalled.add(fd)
                if left <= 0:
                    break
            lateness = time.perf_counter() - deadline
            late_max = max(late_max, lateness)
            late_ticks += lateness > period_s
            handler.tick(period_s)
            robot.advance(period_s)
            if on_tick is not None:
                on_tick()
            k += 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        gc.unfreeze()
        _close(lines)
    adc = lines[1] if len(lines) > 1 else None
    return {
        "seconds": k * period_s,
        "bytes_received": sum(ln.received for ln in lines),
        "errors": handler.errors,
        "late_ticks": late_ticks,
        "late_max_ms": 1e3 * late_max,
        "powered": int(np.asarray(robot.powered).sum()),
        "q_deg": np.degrees(robot.q).tolist(),
        "replies_dropped": sum(ln.out.dropped for ln in lines),
        "error_bits": handler.error_bits,
        "adc_link": None if adc is None else str(adc.link),
        "adc_errors": 0 if adc is None else adc.handler.errors,
    }


def _close(lines: list[_Line]) -> None:
    for ln in lines:
        os.close(ln.master)
        os.close(ln.slave)
        if ln.link.is_symlink():
            ln.link.unlink()
