"""The Pololu Serial 8-Servo Controller: Mini SSC II mode and Pololu mode, for a chain of boards.

Wire facts relied on [SSC "Mini SSC II mode", "Pololu mode"; FORUM, see the package docstring]:

* Mini SSC II mode: ``0xFF, servo number 0-254, position 0-254``, three bytes; it cannot
  switch a servo off [FORUM "Micro servo controller"] (framing and position convention:
  :mod:`biobalance.hardware.pololu.wire`).
* Pololu mode: ``0x80, device ID (0x01 for this controller), command 0-5, servo number 0-127,
  data 1 [, data 2]``, every byte after the start byte 0-0x7F. Absolute position (command 4)
  is in 0.5 us units, 500-5500 (250-2750 us), sent **high bits first**: data 1 = bits 7-12,
  data 2 = bits 0-6. Set Parameters (command 0) has one data byte: bit 6 on (1) / off (0),
  bit 5 direction (1 = reversed), bits 0-4 range (default 15).
* Boards on one line are told apart by servo number: a board given servo-number setting N
  answers Pololu-mode servo numbers 8N..8N+7 and Mini SSC numbers 16N..16N+15, where 16N+k
  (k < 8) drives its output k over the 90-degree range and 16N+8+k the same output over the
  180-degree range [FORUM "Setting Servo Numbers", "Micro servo controller"].
"""

from __future__ import annotations

from collections.abc import Container, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

import biobalance.hardware.pololu.wire as wire
from biobalance.hardware.bus import (
    GridLimits,
    SerialPort,
    ServoBus,
    check_limits,
    checked_int,
    nearest_units,
    pulse_units,
    target_pulses,
)
from biobalance.hardware.pololu.wire import (
    MINISSC_COMMAND_BYTES,
    MINISSC_MAX_VALUE,
    NOMINAL_NEUTRAL_US,
    NOMINAL_RANGE_US,
    PLAN_ADDRESS,
    PLAN_COLUMNS,
    PLAN_COMMAND,
    PLAN_DEVICE,
    POLOLU_PROTOCOL_START,
    Command,
    Decoder,
    PololuError,
    UnsupportedCommandError,
    encoded,
    hi_lo7,
    minissc_pulse,
    minissc_put,
    minissc_rounded,
    minissc_step_us,
    plan_pulse,
    plan_value,
)

__all__ = [
    "ABSOLUTE_STEP_US",
    "ABSOLUTE_UNITS_PER_US",
    "MINISSC_WIDE_OFFSET",
    "PLAN_ABSOLUTE",
    "PLAN_MINISSC",
    "PLAN_NEUTRAL_US",
    "PLAN_ON_ABSOLUTE",
    "PLAN_RANGE_US",
    "SSC_ABSOLUTE_MAX",
    "SSC_ABSOLUTE_MIN",
    "SSC_CMD_SET_NEUTRAL",
    "SSC_CMD_SET_PARAMETERS",
    "SSC_CMD_SET_POSITION_7BIT",
    "SSC_CMD_SET_POSITION_8BIT",
    "SSC_CMD_SET_POSITION_ABSOLUTE",
    "SSC_CMD_SET_SPEED",
    "SSC_DATA_BYTES",
    "SSC_DEFAULT_RANGE",
    "SSC_DEVICE_ID",
    "SSC_MINISSC_NEUTRAL_US",
    "SSC_MINISSC_RANGE_90_US",
    "SSC_MINISSC_RANGE_180_US",
    "SSC_PLAN_COLUMNS",
    "SSC_POLOLU_START",
    "SscBoard",
    "SscChain",
    "SscDecoder",
    "ssc_absolute_units",
    "ssc_encode",
    "ssc_first_servo",
    "ssc_pololu_set_absolute",
    "ssc_pololu_set_parameters",
    "ssc_pololu_set_position_8bit",
]

# --- constants ------------------------------------------------------------------------------

#: Pololu-mode start byte of the 8-servo controller [SSC "Pololu mode"].
SSC_POLOLU_START = 0x80
#: Its device ID byte: always 0x01 for the servo controller [SSC "Pololu mode"; FORUM].
SSC_DEVICE_ID = 0x01
#: Pololu-mode command numbers [SSC "Command 0" ... "Command 5"].
SSC_CMD_SET_PARAMETERS = 0
SSC_CMD_SET_SPEED = 1
SSC_CMD_SET_POSITION_7BIT = 2
SSC_CMD_SET_POSITION_8BIT = 3
SSC_CMD_SET_POSITION_ABSOLUTE = 4
SSC_CMD_SET_NEUTRAL = 5
#: Absolute positions and neutral, in 0.5 us units [SSC "Command 4"; FORUM: 500-5500]: the
#: board keeps "a servo position value that is two times the pulse width" [SSC].
SSC_ABSOLUTE_MIN = 500
SSC_ABSOLUTE_MAX = 5500
ABSOLUTE_UNITS_PER_US = 2
ABSOLUTE_STEP_US = 1 / ABSOLUTE_UNITS_PER_US
#: Default Set Parameters range (bits 0-4) [SSC "Command 0"; FORUM].
SSC_DEFAULT_RANGE = 15
#: Mini SSC convention used for the 8-servo controller (see :mod:`.wire`).
SSC_MINISSC_NEUTRAL_US = NOMINAL_NEUTRAL_US  # 1500 us
SSC_MINISSC_RANGE_90_US = NOMINAL_RANGE_US  # 500 us: 1000-2000 us
SSC_MINISSC_RANGE_180_US = 1000.0  # 500-2500 us [FORUM "... Controller - 180 degrees"]
#: Mini SSC servo number + 8 = the same output over the 180-degree range [FORUM].
MINISSC_WIDE_OFFSET = 8
#: Highest Pololu-mode servo number: a 7-bit data byte [SSC "Pololu mode"].
_POLOLU_MAX_SERVO = 127
#: Bytes of Set Position, Absolute: 0x80, device, 0x04, servo, data 1, data 2 [SSC "Command 4"].
_ABSOLUTE_BYTES = 6
#: Servo numbers a board answers per protocol: 8 in Pololu mode, 16 in Mini SSC [FORUM].
_BLOCK = {"pololu": 8, "minissc": 16}

#: Data bytes after the servo number, per Pololu-mode command [SSC "Command 0"-"5"].
SSC_DATA_BYTES: dict[int, int] = {0: 1, 1: 1, 2: 1, 3: 2, 4: 2, 5: 2}


def ssc_first_servo(pololu_first_servo: int, protocol: str) -> int:
    """The servo number of a board's output 0 in its protocol's numbering.

    Parameters
    ----------
    pololu_first_servo : int
        The board's block in Pololu-mode numbering, 8N for servo-number setting N.
    protocol : str
        ``"pololu"`` or ``"minissc"``.

    Returns
    -------
    int
        8N in Pololu mode, 16N in Mini SSC mode [FORUM "Setting Servo Numbers"].
    """
    return pololu_first_servo * _BLOCK[protocol] // _BLOCK["pololu"]


# --- encoders -------------------------------------------------------------------------------

#: A frame plan's command column (:data:`~biobalance.hardware.pololu.wire.PLAN_COMMAND`) for
#: the 8-servo controller: Pololu mode's Set Position, Absolute, the same after Set Parameters
#: "on" (forward, range 15), or the Mini SSC command.
PLAN_ABSOLUTE, PLAN_ON_ABSOLUTE, PLAN_MINISSC = range(3)
#: Its further columns: a Mini SSC servo's neutral and range [us]; the plan's width.
PLAN_NEUTRAL_US, PLAN_RANGE_US = PLAN_COLUMNS, PLAN_COLUMNS + 1
SSC_PLAN_COLUMNS = PLAN_COLUMNS + 2


def _parameters(on: bool, reverse: bool, range_value: int) -> int:
    """Set Parameters' data byte: bit 6 on, bit 5 reversed, bits 0-4 range [SSC "Command 0"]."""
    return (0x40 if on else 0) | (0x20 if reverse else 0) | range_value


#: Set Parameters' data byte for "on", forward, the default range: 0x4F [FORUM "New user"].
_ON = _parameters(True, False, SSC_DEFAULT_RANGE)


@njit(cache=True, nogil=True)
def _head(out, nb, device, command, servo):
    # A Pololu-mode command's head at out[nb]: 0x80, device, command, servo [SSC "Pololu mode"].
    out[nb] = SSC_POLOLU_START
    out[nb + 1] = device
    out[nb + 2] = command
    out[nb + 3] = servo
    return nb + 4


@njit(cache=True, nogil=True)
def ssc_encode(pulses: np.ndarray, plan: np.ndarray, out: np.ndarray) -> tuple[int, int]:
    """A chain's frame: the driver's, the byte encoders' and the runner's compiled step's one
    encoder (as :func:`~biobalance.hardware.pololu.maestro.maestro_encode`) [SSC "Command 0",
    "Command 4", "Mini SSC II mode"].

    Each pulse goes as Set Position, Absolute (half-microseconds, high bits first), after Set
    Parameters "on" where the plan says, or as the Mini SSC command (the position by the
    board's convention, :func:`~biobalance.hardware.pololu.wire.minissc_rounded`).

    Parameters
    ----------
    pulses, plan, out : numpy.ndarray
        As for ``maestro_encode``; the plan is :meth:`SscChain.frame_plan`'s (its command
        column :data:`PLAN_ABSOLUTE`, :data:`PLAN_ON_ABSOLUTE` or :data:`PLAN_MINISSC`).

    Returns
    -------
    tuple of int
        As for ``maestro_encode``.
    """
    nb = clamped = 0
    for r in range(plan.shape[0]):
        x, c = plan_pulse(pulses, plan, r)
        clamped += c
        servo = int(plan[r, PLAN_ADDRESS])
        cmd = int(plan[r, PLAN_COMMAND])
        if cmd == PLAN_MINISSC:
            v = minissc_rounded(x, plan[r, PLAN_NEUTRAL_US], plan[r, PLAN_RANGE_US])
            nb = minissc_put(out, nb, servo, plan_value(plan, r, v))
            continue
        dev = int(plan[r, PLAN_DEVICE])
        if cmd == PLAN_ON_ABSOLUTE:
            nb = _head(out, nb, dev, SSC_CMD_SET_PARAMETERS, servo)
            out[nb] = _ON
            nb += 1
        nb = _head(out, nb, dev, SSC_CMD_SET_POSITION_ABSOLUTE, servo)
        hi, lo = hi_lo7(plan_value(plan, r, np.rint(x * ABSOLUTE_UNITS_PER_US)))
        out[nb] = hi
        out[nb + 1] = lo
        nb += 2
    return nb, clamped


def _frame(device: int, command: int, servo: int, data: Sequence[int]) -> bytes:
    d = checked_int("device ID", device, 0, 127)
    s = checked_int("servo number", servo, 0, _POLOLU_MAX_SERVO)
    out = np.empty(4 + len(data), dtype=np.uint8)
    out[_head(out, 0, d, command, s) :] = data
    return out.tobytes()


def ssc_absolute_units(pulse_us: float) -> int:
    """A pulse width in the controller's 0.5 us units [SSC "Command 4"].

    Parameters
    ----------
    pulse_us : float
        Pulse width [us].

    Returns
    -------
    int
        ``round(2 * pulse_us)``, 500..5500; ValueError outside or not finite.
    """
    return pulse_units(
        "absolute position", pulse_us, ABSOLUTE_UNITS_PER_US, SSC_ABSOLUTE_MIN, SSC_ABSOLUTE_MAX
    )


def ssc_pololu_set_absolute(device: int, servo: int, pulse_us: float) -> bytes:
    """Pololu-mode Command 4, Set Position, Absolute [SSC "Command 4: Set Position, Absolute
    (2 data bytes)"]. The position is exact: range, direction and neutral do not apply [FORUM].

    Parameters
    ----------
    device, servo : int
        Device ID byte (0x01) and servo number (0-127) of the board's output.
    pulse_us : float
        Pulse width [us], 250-2750, sent in 0.5 us units (nearest).

    Returns
    -------
    bytes
        ``0x80, device, 0x04, servo, data 1 (bits 7-12), data 2 (bits 0-6)``.

    >>> ssc_pololu_set_absolute(1, 0, 1500).hex(" ")  # 3000 = 0b10111_0111000
    '80 01 04 00 17 38'
    """
    d = checked_int("device ID", device, 0, 127)
    s = checked_int("servo number", servo, 0, _POLOLU_MAX_SERVO)
    v = ssc_absolute_units(pulse_us)
    x = v / ABSOLUTE_UNITS_PER_US  # exact: the limits are the value itself
    plan = np.array([[0, d, s, x, x, v, v, PLAN_ABSOLUTE, 0.0, 1.0]])
    return encoded(ssc_encode, np.array([x]), plan)[0]


def ssc_pololu_set_parameters(
    device: int,
    servo: int,
    on: bool,
    *,
    reverse: bool = False,
    range_value: int = SSC_DEFAULT_RANGE,
) -> bytes:
    """Pololu-mode Command 0, Set Parameters [SSC "Command 0: Set Parameters (1 data byte)"].

    Parameters
    ----------
    device, servo : int
        The board's device ID (0x01) and the servo to configure, 0-127.
    on : bool
        Send pulses (True) or stop them (False).
    reverse : bool
        Reverse the direction of the 7- and 8-bit commands.
    range_value : int
        Range of the 7- and 8-bit commands, 0-31 (default 15).

    Returns
    -------
    bytes
        ``0x80, device, 0x00, servo, data``: bit 6 on, bit 5 reversed, bits 0-4 range.

    >>> ssc_pololu_set_parameters(1, 0, True).hex(" ")  # on, forward, range 15: 0x4F [FORUM]
    '80 01 00 00 4f'
    """
    r = checked_int("range", range_value, 0, 31)
    return _frame(device, SSC_CMD_SET_PARAMETERS, servo, (_parameters(on, reverse, r),))


def ssc_pololu_set_position_8bit(device: int, servo: int, position: int) -> bytes:
    """Pololu-mode Command 3, Set Position 8-bit, scaled like command 2 [SSC "Command 3"].

    Parameters
    ----------
    device, servo : int
        Device ID (0x01); servo number 0-127.
    position : int
        0-255.

    Returns
    -------
    bytes
        ``0x80, device, 0x03, servo, data 1 (bit 7), data 2 (bits 0-6)``.
    """
    p = checked_int("position", position, 0, 255)
    return _frame(device, SSC_CMD_SET_POSITION_8BIT, servo, hi_lo7(p))


# --- decoder --------------------------------------------------------------------------------


class SscDecoder(Decoder):
    """Incremental decoder of what Pololu Serial 8-servo controllers receive: Mini SSC II
    (0xFF) and Pololu-mode (0x80) commands on one line, for any number of boards [SSC].

    Mini SSC commands get ``pulse_us`` by the convention of :mod:`.wire`: servo numbers
    16N+0..7 over ``minissc_range_90_us``, 16N+8..15 over ``minissc_range_180_us``, around
    ``minissc_neutral_us``. Pololu-mode absolute positions outside 500-5500, or an 8-bit
    position whose data 1 is not 0 or 1, are malformed.

    Parameters
    ----------
    device_ids : Container[int]
        Pololu-mode device IDs to decode (default 0x01, the servo controller's); packets with
        another ID are for other devices (ignored).
    pololu_servos, minissc_servos : Container[int], optional
        The servo numbers (as sent) of the boards being emulated; commands for other numbers
        are ignored. None: all.
    minissc_neutral_us, minissc_range_90_us, minissc_range_180_us : float
        The Mini SSC convention [us].
    foreign_start_bytes : Container[int]
        Command bytes of other devices' packets (default 0xAA, the newer Pololu protocol's
        start byte), skipped up to the next command byte (ignored).
    """

    POLOLU_START = SSC_POLOLU_START

    def __init__(
        self,
        device_ids: Container[int] = (SSC_DEVICE_ID,),
        *,
        pololu_servos: Container[int] | None = None,
        minissc_servos: Container[int] | None = None,
        minissc_neutral_us: float = SSC_MINISSC_NEUTRAL_US,
        minissc_range_90_us: float = SSC_MINISSC_RANGE_90_US,
        minissc_range_180_us: float = SSC_MINISSC_RANGE_180_US,
        foreign_start_bytes: Container[int] = (POLOLU_PROTOCOL_START,),
    ) -> None:
        self.device_ids = device_ids
        self.pololu_servos = pololu_servos
        self.minissc_servos = minissc_servos
        self.minissc_neutral_us = float(minissc_neutral_us)
        self.minissc_range_90_us = float(minissc_range_90_us)
        self.minissc_range_180_us = float(minissc_range_180_us)
        self.foreign_start_bytes = foreign_start_bytes
        super().__init__()

    def _command_byte(self, b: int, out: list[Command]) -> None:
        self.errors += 1  # the 8-servo controller has no compact commands

    def _data_byte(self, b: int, out: list[Command]) -> None:
        st = self._state
        if st == wire.ST_POLOLU_DEVICE:
            self._device = b
            if b in self.device_ids:
                self._state = wire.ST_POLOLU_COMMAND
            else:
                self._skip()
            return
        if st == wire.ST_POLOLU_COMMAND:
            if b not in SSC_DATA_BYTES:
                self._drop()
                return
            self._cmd, self._need, self._state = b, 1 + SSC_DATA_BYTES[b], wire.ST_DATA
            return
        self._data.append(b)  # servo number, then the data bytes
        if len(self._data) >= self._need:
            self._finish(out)

    def _finish(self, out: list[Command]) -> None:
        cmd, dev = self._cmd, self._device
        servo, *d = self._data
        if self.pololu_servos is not None and servo not in self.pololu_servos:
            self._ignore_complete()
            return

        def mk(kind: str, **kw: object) -> Command:
            return Command(kind, "pololu", dev, servo, **kw)  # type: ignore[arg-type]

        if cmd == SSC_CMD_SET_PARAMETERS:
            p = d[0]
            c = mk(
                "set_parameters",
                raw=p,
                on=bool(p & 0x40),
                reverse=bool(p & 0x20),
                range_value=p & 0x1F,
            )
        elif cmd == SSC_CMD_SET_SPEED:
            c = mk("set_speed", raw=d[0])
        elif cmd == SSC_CMD_SET_POSITION_7BIT:
            c = mk("set_position_7bit", raw=d[0])
        elif cmd == SSC_CMD_SET_POSITION_8BIT:
            if d[0] > 1:
                self._drop()
                return
            c = mk("set_position_8bit", raw=(d[0] << 7) | d[1])
        else:  # 4: absolute, 5: neutral
            value = (d[0] << 7) | d[1]
            if not SSC_ABSOLUTE_MIN <= value <= SSC_ABSOLUTE_MAX:
                self._drop()
                return
            kind = "set_target" if cmd == SSC_CMD_SET_POSITION_ABSOLUTE else "set_neutral"
            c = mk(kind, pulse_us=value / ABSOLUTE_UNITS_PER_US, raw=value)
        self._done(out, [c])

    def _finish_minissc(self, out: list[Command]) -> None:
        address = self._data[0]
        if self.minissc_servos is not None and address not in self.minissc_servos:
            self._ignore_complete()
            return
        wide = address % _BLOCK["minissc"] >= MINISSC_WIDE_OFFSET
        rng = self.minissc_range_180_us if wide else self.minissc_range_90_us
        channel = address - MINISSC_WIDE_OFFSET if wide else address
        self._done_minissc(out, channel, self.minissc_neutral_us, rng)


# --- driver ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SscBoard:
    """One Pololu Serial 8-servo controller on the chain.

    Parameters
    ----------
    device_number : int
        The Pololu-mode device ID byte (0x01 for this controller [SSC]); unused in Mini SSC.
    first_servo : int
        The servo number of its output 0 as configured on the board (servo-number setting N:
        8N in Pololu mode, 16N in Mini SSC mode, :func:`ssc_first_servo`); the chain's servo
        keys are ``first_servo + channel``.
    protocol : str
        ``"pololu"`` (absolute positions, 0.5 us steps, switchable off) or ``"minissc"``
        (8-bit positions).
    channels : int
        Outputs used, 1-8.
    wide : bool
        Mini SSC only: address the outputs through the 180-degree servo numbers (+8).
    neutral_us : float
        Mini SSC only: the pulse of position 127 [us].
    range_us : float, optional
        Mini SSC only: pulse change to position 0 / 254 [us] (default 500, or 1000 if
        ``wide``).
    """

    device_number: int
    first_servo: int
    protocol: str
    channels: int = 8
    wide: bool = False
    neutral_us: float = SSC_MINISSC_NEUTRAL_US
    range_us: float | None = None

    @property
    def minissc_range_us(self) -> float:
        """The Mini SSC range [us]: ``range_us``, else 1000 if ``wide``, else 500."""
        if self.range_us is not None:
            return self.range_us
        return SSC_MINISSC_RANGE_180_US if self.wide else SSC_MINISSC_RANGE_90_US

    def wire_servo(self, channel: int) -> int:
        """The servo number sent on the line for an output.

        Parameters
        ----------
        channel : int
            The board's output, 0-7.

        Returns
        -------
        int
            ``first_servo + channel``, + 8 for a ``wide`` Mini SSC board.
        """
        wide = self.protocol == "minissc" and self.wide
        return self.first_servo + channel + (MINISSC_WIDE_OFFSET if wide else 0)

    @property
    def pulse_step_us(self) -> float:
        """The board's pulse resolution [us]: 0.5 in Pololu mode; range / 127 in Mini SSC
        (3.94 us over 90 degrees, 7.87 us over 180) [SSC; :mod:`.wire`]."""
        if self.protocol == "pololu":
            return ABSOLUTE_STEP_US
        return minissc_step_us(self.minissc_range_us)

    @property
    def pulse_grid_origin_us(self) -> float:
        """A pulse on the board's grid [us]: 0 in Pololu mode, the neutral in Mini SSC."""
        return 0.0 if self.protocol == "pololu" else self.neutral_us

    def nearest_value(self, pulse_us: float) -> int:
        """The position value the board's protocol carries nearest to a pulse.

        Parameters
        ----------
        pulse_us : float
            Pulse width [us], finite.

        Returns
        -------
        int
            Pololu mode: absolute position in 0.5 us units, clamped to 500..5500. Mini SSC:
            the 8-bit position, clamped to 0..254. Ties round to even.
        """
        if self.protocol == "pololu":
            return nearest_units(
                pulse_us, ABSOLUTE_UNITS_PER_US, SSC_ABSOLUTE_MIN, SSC_ABSOLUTE_MAX
            )
        v = minissc_rounded(float(pulse_us), self.neutral_us, self.minissc_range_us)
        return int(min(MINISSC_MAX_VALUE, max(0, v)))


class SscChain(ServoBus):
    """Pololu Serial 8-servo controllers sharing ``port``, each in Mini SSC II mode or Pololu
    mode, addressed by servo number.

    Parameters
    ----------
    port : SerialPort
        The line (a ``serial.Serial`` or alike).
    boards : Sequence[SscBoard or tuple]
        :class:`SscBoard` or ``(device_number, first_servo, protocol, channels)`` tuples.
    limits : Mapping[int, tuple[float, float]]
        ``{servo: (min_us, max_us)}`` [us] keyed by the chain's servo number ``first_servo +
        channel``; only these servos can be commanded.
    power_on_first : bool
        Pololu-mode servos are sent Set Parameters "on" (forward, range 15) before their first
        position and after :meth:`off` (harmless if the board turns them on by itself).

    Notes
    -----
    The :class:`~biobalance.hardware.bus.ServoBus` methods are documented there; the keys
    are servo numbers, only Pololu-mode servos can be switched off, none can be read.
    """

    error = PololuError
    key_name = "servo"

    def __init__(
        self,
        port: SerialPort,
        boards: Sequence[SscBoard | tuple[int, int, str, int]],
        *,
        limits: Mapping[int, tuple[float, float]],
        power_on_first: bool = True,
    ) -> None:
        self.port = port
        self.boards: list[SscBoard] = [
            b if isinstance(b, SscBoard) else SscBoard(*b) for b in boards
        ]
        self._board_of: dict[int, tuple[SscBoard, int]] = {}
        wire: dict[str, list[tuple[int, int, int]]] = {"pololu": [], "minissc": []}
        for i, b in enumerate(self.boards):
            if b.protocol not in wire:
                raise ValueError(
                    f"board {i}: protocol must be 'minissc' or 'pololu', got {b.protocol!r}"
                )
            checked_int(f"board {i} device number", b.device_number, 0, 127)
            checked_int(f"board {i} channels", b.channels, 1, 8)
            block = _BLOCK[b.protocol]
            top = _POLOLU_MAX_SERVO if b.protocol == "pololu" else MINISSC_MAX_VALUE
            checked_int(f"board {i} first servo", b.first_servo, 0, top)
            if b.first_servo % block:
                raise ValueError(
                    f"board {i}: first servo {b.first_servo} is not a multiple of "
                    f"{block}; a {b.protocol} board answers servo numbers in "
                    f"blocks of {block}"
                )
            if b.wire_servo(b.channels - 1) > top:
                raise ValueError(f"board {i}: servo numbers run past {top}")
            lo, hi = b.first_servo, b.first_servo + block
            for j, lo2, hi2 in wire[b.protocol]:
                if lo < hi2 and lo2 < hi:
                    raise ValueError(
                        f"boards {j} and {i} answer the same {b.protocol} servo numbers"
                    )
            wire[b.protocol].append((i, lo, hi))
            for ch in range(b.channels):
                key = b.first_servo + ch
                if key in self._board_of:
                    raise ValueError(f"servo {key} is on two boards")
                self._board_of[key] = (b, ch)
        self._limits_us: dict[int, tuple[float, float]] = {}
        self._half_us: dict[int, tuple[int, int]] = {}
        self._minissc: dict[int, tuple[int, int]] = {}
        for servo, (lo, hi) in limits.items():
            if servo not in self._board_of:
                raise ValueError(f"servo {servo}: limits given for a servo on no board")
            lo, hi = check_limits(servo, lo, hi)
            b, _ = self._board_of[servo]
            if b.protocol == "pololu":
                grid = (ABSOLUTE_UNITS_PER_US, SSC_ABSOLUTE_MIN, SSC_ABSOLUTE_MAX, "Pololu mode")
                self._half_us[servo] = GridLimits({servo: (lo, hi)}, *grid).units[servo]
            else:
                self._minissc[servo] = self._minissc_window(servo, b, lo, hi)
            self._limits_us[servo] = (lo, hi)
        pololu = {s for s in self._limits_us if self._board_of[s][0].protocol == "pololu"}
        self._needs_on: set[int] = pololu if power_on_first else set()
        self.power_on_first = power_on_first
        self._plans: dict[tuple, np.ndarray] = {}
        self.clamped = 0

    @staticmethod
    def _minissc_window(servo: int, b: SscBoard, lo: float, hi: float) -> tuple[int, int]:
        """The 8-bit positions whose pulses (by the board's convention) lie in [lo, hi]."""
        ok = [
            v
            for v in range(MINISSC_MAX_VALUE + 1)
            if lo <= minissc_pulse(v, neutral_us=b.neutral_us, range_us=b.minissc_range_us) <= hi
        ]
        if not ok:
            raise ValueError(
                f"servo {servo}: no Mini SSC position lies in {lo:g}..{hi:g} us "
                f"(span {b.neutral_us - b.minissc_range_us:g}.."
                f"{b.neutral_us + b.minissc_range_us:g} us)"
            )
        return ok[0], ok[-1]

    def frame(self, targets: Mapping[int, float]) -> bytes:
        # One command per servo in servo order (ssc_encode, as the plan says); a Pololu-mode
        # servo not yet on is preceded by Set Parameters "on".
        self._refuse_unknown(targets)
        keys = sorted(targets)
        plan = self.frame_plan(keys)
        owed = [r for r, k in enumerate(keys) if k in self._needs_on]
        if owed:
            plan = plan.copy()
            plan[owed, PLAN_COMMAND] = PLAN_ON_ABSOLUTE
        data, clamped = encoded(ssc_encode, target_pulses(targets, keys), plan)
        self.clamped += clamped
        return data

    def frame_plan(self, keys: Sequence[int]) -> np.ndarray:
        """:meth:`~biobalance.hardware.bus.ServoBus.frame_plan` for :func:`ssc_encode`: one row
        per servo in servo order: its pulse's index in ``keys``, its board's device ID (-1 in
        Mini SSC mode), the servo number sent, its limits [us] and wire values (half-us in
        Pololu mode, 8-bit positions in Mini SSC mode), the command (:data:`PLAN_ABSOLUTE` or
        :data:`PLAN_MINISSC`: no Set Parameters "on", which :meth:`frame` adds while
        :attr:`owes_on`), a Mini SSC servo's neutral and range [us]."""
        self._refuse_unknown(keys)
        memo = tuple(keys)
        plan = self._plans.get(memo)
        if plan is None:
            where = {k: i for i, k in enumerate(keys)}
            rows = []
            for key in sorted(keys):
                b, ch = self._board_of[key]
                lo, hi = self._limits_us[key]
                if b.protocol == "pololu":
                    head = (b.device_number, b.wire_servo(ch), lo, hi, *self._half_us[key])
                    rows.append((where[key], *head, PLAN_ABSOLUTE, 0.0, 1.0))
                else:
                    head = (-1, b.wire_servo(ch), lo, hi, *self._minissc[key])
                    rng = (b.neutral_us, b.minissc_range_us)
                    rows.append((where[key], *head, PLAN_MINISSC, *rng))
            plan = np.array(rows, dtype=float).reshape(len(rows), SSC_PLAN_COLUMNS)
            self._plans[memo] = plan
        return plan

    def set_pulses(self, targets: Mapping[int, float]) -> bytes:
        data = super().set_pulses(targets)
        self._needs_on.difference_update(targets)  # on now: no more Set Parameters "on"
        return data

    @property
    def owes_on(self) -> bool:
        """Whether a Pololu-mode servo still waits for its Set Parameters "on", which
        :meth:`frame` sends before its next target."""
        return bool(self._needs_on)

    def can_switch_off(self, key: int) -> bool:
        # Pololu mode: Set Parameters with the on bit clear [SSC "Command 0"]; Mini SSC
        # has no such command [FORUM "Micro servo controller"].
        return self._board_of[key][0].protocol == "pololu"

    def off(self, key: int) -> bytes:
        self._refuse_unknown([key])
        b, ch = self._board_of[key]
        if not self.can_switch_off(key):
            raise UnsupportedCommandError(
                f"servo {key}: its board is in Mini SSC II mode, which has no command to "
                "switch a servo off (use Pololu mode)"
            )
        data = self._write(ssc_pololu_set_parameters(b.device_number, b.wire_servo(ch), False))
        self._needs_on.add(key)
        return data

    def bytes_per_update(self, n_servos: int | None = None) -> int:
        # 6 per Pololu-mode servo, 3 per Mini SSC servo [SSC].
        keys = self._first_keys(n_servos)
        pololu, minissc = _ABSOLUTE_BYTES, MINISSC_COMMAND_BYTES
        return sum(pololu if self._board_of[s][0].protocol == "pololu" else minissc for s in keys)
