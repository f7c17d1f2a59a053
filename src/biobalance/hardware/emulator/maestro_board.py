"""The emulated Pololu Maestro: its channels, error register, serial timeout and commands.

:class:`MaestroState` obeys the decoded commands as the board does [MAESTRO = Pololu Maestro
Servo Controller User's Guide, sections 4.b, 4.e, 5.c, 5.e, 5.f]: targets clamped to each
channel's min/max, the Set Speed / Set Acceleration ramps advanced every 10 ms, Get Position
(the pulse being sent, or an analog input's 10-bit reading), Get Moving State, Get Errors
(the serial error bits, cleared on read), Go Home, Get Script Status, the serial timeout, and
on every error all servos to their home setting (off unless configured). The constants are
the Maestro's own numbers, each with its source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from biobalance.config.params import JOINTS
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pololu.maestro import TARGET_UNITS_PER_US, MaestroErrorBits, maestro_reply
from biobalance.hardware.pololu.wire import Command
from biobalance.hardware.sensors import Calibration

__all__ = [
    "MAESTRO_ACCEL_UPDATES",
    "MAESTRO_MAX_ACCELERATION",
    "MAESTRO_MAX_SPEED",
    "MAESTRO_MAX_US",
    "MAESTRO_MIN_US",
    "MAESTRO_UPDATE_S",
    "MaestroState",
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
            serial_timeout_s = board.serial_timeout_s or 0.0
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
            ch.home_units = round(TARGET_UNITS_PER_US * s.home_us)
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
