"""What the Pololu controllers' serial protocols share: 7-bit data, Mini SSC II, replies,
errors, decoding, and the frame plan their compiled encoders follow.

Every Pololu protocol here has command bytes with the most significant bit set and data bytes
with it clear (7 bits each), except Mini SSC, whose two data bytes may be 0-254 [MAESTRO 5.c;
SSC "Pololu mode"]. So one byte-at-a-time state machine (:class:`Decoder`) decodes both
controllers' lines; each vendor module adds its own commands to it.

Mini SSC II, as both controllers speak it
-----------------------------------------
One 3-byte command, ``0xFF, servo number 0-254, position 0-254`` [SSC "Mini SSC II mode";
MAESTRO 5.e "Set Target (Mini SSC protocol)"]: 0xFF is only ever the sync byte, so neither data
byte may be 255. There is no command to switch a servo off [FORUM "Micro servo controller"].

An 8-bit position ``v`` (0-254) means ``neutral + (v - 127) / 127 * range`` (stated, not
measured): 127 is neutral, 0 and 254 are neutral minus / plus the range. That is the Maestro's
documented rule [MAESTRO 5.e "Set Target (Mini SSC protocol)"; defaults neutral 1500 us, range
476.25 us]. For the 8-servo controller we use the same rule with neutral 1500 us and range
500 us for the 90-degree servo numbers (1000-2000 us) and 1000 us for the 180-degree ones
(500-2500 us, the span Pololu gives for its Mini SSC mode [FORUM "Pololu Micro Serial Servo
Controller - 180 degrees"]); the 90-degree span is the Mini SSC II's nominal one, an
assumption: check it on the board (or use Pololu mode, whose absolute positions are exact). So
one position step is ``range / 127``: 3.94 us over the 90-degree range, 7.87 us over the
180-degree one, 3.75 us for a Maestro's default range (:func:`minissc_step_us`).

Frames, compiled once
---------------------
A driver's frame is written by one numba function per vendor, ``encode(pulses, plan, out) ->
(bytes written, pulses clamped)`` (:func:`~biobalance.hardware.pololu.maestro.maestro_encode`,
:func:`~biobalance.hardware.pololu.ssc.ssc_encode`), which the drivers' ``frame``, the byte
encoders and the runner's compiled step all call. It follows the driver's *frame plan*
(``frame_plan``), one row per servo in frame order, columns :data:`PLAN_INDEX` ...
:data:`PLAN_COMMAND`; ``out`` holds :data:`FRAME_ROW_BYTES` per row. Each pulse (none NaN:
:func:`~biobalance.hardware.bus.target_pulses`) is clamped into its limits (:func:`plan_pulse`),
rounded to the wire's grid (``np.rint``: ties to even, as Python's ``round``) and clamped
into its wire values (:func:`plan_value`), so the value *sent* lies inside the limits.
"""

from __future__ import annotations

import math
from collections.abc import Container, Iterable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from biobalance.hardware import bus
from biobalance.hardware.bus import BusError, BusTimeoutError, SerialPort, checked_int, write_all

__all__ = [
    "FRAME_ROW_BYTES",
    "MINISSC_COMMAND_BYTES",
    "MINISSC_MAX_VALUE",
    "MINISSC_NEUTRAL_VALUE",
    "MINI_SSC_SYNC",
    "NOMINAL_NEUTRAL_US",
    "NOMINAL_RANGE_US",
    "PLAN_ADDRESS",
    "PLAN_COLUMNS",
    "PLAN_COMMAND",
    "PLAN_DEVICE",
    "PLAN_HI_US",
    "PLAN_INDEX",
    "PLAN_LO_US",
    "PLAN_VALUE_HI",
    "PLAN_VALUE_LO",
    "POLOLU_PROTOCOL_START",
    "ST_DATA",
    "ST_IDLE",
    "ST_MINISSC",
    "ST_POLOLU_COMMAND",
    "ST_POLOLU_DEVICE",
    "ST_SKIP",
    "Command",
    "Decoder",
    "PololuError",
    "PololuTimeoutError",
    "UnsupportedCommandError",
    "encoded",
    "hi_lo7",
    "lo7_hi7",
    "minissc_position",
    "minissc_pulse",
    "minissc_put",
    "minissc_rounded",
    "minissc_step_us",
    "minissc_value",
    "plan_pulse",
    "plan_value",
    "request_reply",
]

#: The (newer) Pololu-protocol start byte: the Maestro's, which the 8-servo controller's decoder
#: skips as another device's [MAESTRO 5.c]; also the Maestro's baud-rate indication byte.
POLOLU_PROTOCOL_START = 0xAA


class PololuError(BusError):
    """A Pololu servo controller did not do what was asked (bad reply, short write...)."""


class PololuTimeoutError(PololuError, BusTimeoutError):
    """No (or a short) reply within the port's read timeout."""


class UnsupportedCommandError(PololuError, bus.UnsupportedCommandError):
    """The board's protocol has no such command (e.g. switching a servo off in Mini SSC)."""


@njit(cache=True, nogil=True)
def lo7_hi7(value: int) -> tuple[int, int]:
    """A 14-bit value as two data bytes in the Maestro's order [MAESTRO 5.e "Set Target"].

    Parameters
    ----------
    value : int
        0..16383.

    Returns
    -------
    tuple of int
        (bits 0-6, bits 7-13).
    """
    return value & 0x7F, (value >> 7) & 0x7F


@njit(cache=True, nogil=True)
def hi_lo7(value: int) -> tuple[int, int]:
    """A value as two data bytes in the 8-servo controller's order [SSC "Command 4"].

    Parameters
    ----------
    value : int
        Up to 14 bits (absolute positions need 13).

    Returns
    -------
    tuple of int
        (bits 7 and up, bits 0-6).
    """
    return (value >> 7) & 0x7F, value & 0x7F


# --- the frame plan (the drivers' frame_plan, their encoders' input) ------------------------

#: Columns of a frame plan, one row per servo in frame order: which pulse (its index in the
#: pulses given), the device number (-1: none sent), the address (channel or servo number as
#: sent), the limits [us] the pulse is clamped into, the lowest and highest value on the wire,
#: and the vendor's command code (see its encoder). Vendors may add columns after these.
PLAN_INDEX, PLAN_DEVICE, PLAN_ADDRESS, PLAN_LO_US, PLAN_HI_US = range(5)
PLAN_VALUE_LO, PLAN_VALUE_HI, PLAN_COMMAND = range(5, 8)
PLAN_COLUMNS = 8
#: The most bytes one plan row writes, any vendor: an 8-servo controller's Set Parameters
#: "on" (5) and Set Position, Absolute (6) [SSC]. A frame buffer holds this per row.
FRAME_ROW_BYTES = 11


@njit(cache=True, nogil=True)
def plan_pulse(pulses: np.ndarray, plan: np.ndarray, r: int) -> tuple[float, int]:
    """Row ``r``'s pulse, clamped into its limits (the bus contract's clamp).

    Parameters
    ----------
    pulses, plan, r : numpy.ndarray, numpy.ndarray, int
        The pulses [us] (none NaN), a frame plan, its row.

    Returns
    -------
    tuple
        The pulse inside [``PLAN_LO_US``, ``PLAN_HI_US``] [us]; 1 where it was moved, else 0.
    """
    x = pulses[int(plan[r, PLAN_INDEX])]
    if x < plan[r, PLAN_LO_US]:
        return plan[r, PLAN_LO_US], 1
    if x > plan[r, PLAN_HI_US]:
        return plan[r, PLAN_HI_US], 1
    return x, 0


@njit(cache=True, nogil=True)
def plan_value(plan: np.ndarray, r: int, value: float) -> int:
    """A rounded wire value clamped into row ``r``'s wire values.

    Parameters
    ----------
    plan, r, value : numpy.ndarray, int, float
        The plan, its row, the nearest value on the wire's grid.

    Returns
    -------
    int
        Inside [``PLAN_VALUE_LO``, ``PLAN_VALUE_HI``].
    """
    return int(min(plan[r, PLAN_VALUE_HI], max(plan[r, PLAN_VALUE_LO], value)))


def encoded(encoder, pulses: np.ndarray, plan: np.ndarray) -> tuple[bytes, int]:
    """A vendor encoder's frame as bytes, and the pulses it clamped (its Python side).

    Parameters
    ----------
    encoder, pulses, plan
        ``maestro_encode`` or ``ssc_encode``, and its pulses [us] and plan.

    Returns
    -------
    tuple
        The frame, the number of pulses clamped into their limits.
    """
    out = np.empty(FRAME_ROW_BYTES * plan.shape[0], dtype=np.uint8)
    nb, clamped = encoder(pulses, plan, out)
    return out[:nb].tobytes(), clamped


# --- Mini SSC II (see the module docstring) -------------------------------------------------

#: The sync byte that starts every command [SSC "Mini SSC II mode"; MAESTRO 5.e].
MINI_SSC_SYNC = 0xFF
#: Bytes of a command: sync, servo number, position.
MINISSC_COMMAND_BYTES = 3
#: Highest servo number and position: 255 would read as a sync byte [SSC; FORUM].
MINISSC_MAX_VALUE = 254
#: The position that means neutral (see the module docstring).
MINISSC_NEUTRAL_VALUE = 127
#: The Mini SSC II's nominal convention, 1000-2000 us (the 90-degree span; the defaults here,
#: and the 8-servo controller's 90-degree servo numbers).
NOMINAL_NEUTRAL_US = 1500.0
NOMINAL_RANGE_US = 500.0


@njit(cache=True, nogil=True)
def minissc_put(out: np.ndarray, nb: int, servo: int, position: int) -> int:
    """Write the Mini SSC II command ``0xFF, servo number, position`` at ``out[nb]``.

    Parameters
    ----------
    out, nb : numpy.ndarray of uint8, int
        The buffer, and where the command starts.
    servo, position : int
        Servo number as sent and 8-bit position, each 0-254 (not checked).

    Returns
    -------
    int
        Where the next command starts.
    """
    out[nb] = MINI_SSC_SYNC
    out[nb + 1] = servo
    out[nb + 2] = position
    return nb + MINISSC_COMMAND_BYTES


def minissc_position(servo: int, position: int) -> bytes:
    """The Mini SSC II command: ``0xFF, servo number, position``.

    Parameters
    ----------
    servo : int
        Servo number as sent, 0-254 (on the 8-servo controller, board setting N answers
        16N..16N+15; 16N+8+k is output k over the 180-degree range [FORUM "Setting Servo
        Numbers"]; on a Maestro, channel + its Mini SSC offset).
    position : int
        8-bit position, 0-254.

    Returns
    -------
    bytes
        Three bytes [SSC "Mini SSC II mode"; MAESTRO 5.e "Set Target (Mini SSC protocol)"].

    >>> minissc_position(9, 127).hex(" ")
    'ff 09 7f'
    """
    s = checked_int("servo number", servo, 0, MINISSC_MAX_VALUE)
    p = checked_int("position", position, 0, MINISSC_MAX_VALUE)
    out = np.empty(MINISSC_COMMAND_BYTES, dtype=np.uint8)
    minissc_put(out, 0, s, p)
    return out.tobytes()


@njit(cache=True, nogil=True)
def minissc_rounded(pulse_us: float, neutral_us: float, range_us: float) -> float:
    """The position nearest to a pulse, ``round(127 + 127 (pulse - neutral) / range)`` (ties to
    even), as a float; not range-checked.

    Parameters
    ----------
    pulse_us, neutral_us, range_us : float
        A finite pulse width, the pulse position 127 stands for, and the pulse change from
        there to position 0 or 254 (> 0) [us].

    Returns
    -------
    float
        The nearest position; may lie outside 0..254.
    """
    return np.rint(127 + 127 * (pulse_us - neutral_us) / range_us)  # ties to even


def minissc_value(
    pulse_us: float, *, neutral_us: float = NOMINAL_NEUTRAL_US, range_us: float = NOMINAL_RANGE_US
) -> int:
    """The 8-bit position nearest to a pulse (:func:`minissc_rounded`), refused outside 0..254.

    Parameters
    ----------
    pulse_us : float
        Pulse width [us]; NaN and infinities are refused.
    neutral_us, range_us : float
        The convention [us], as for :func:`minissc_rounded` (default: the nominal
        1500 us and 500 us).

    Returns
    -------
    int
        The position, 0..254. ValueError if not finite or outside the span.
    """
    p = float(pulse_us)
    if not math.isfinite(p):
        raise ValueError(f"pulse must be finite, got {pulse_us!r}")
    if not range_us > 0:
        raise ValueError(f"range_us must be > 0, got {range_us!r}")
    v = int(minissc_rounded(p, float(neutral_us), float(range_us)))
    if not 0 <= v <= MINISSC_MAX_VALUE:
        raise ValueError(
            f"pulse {p:g} us is outside the Mini SSC span {neutral_us - range_us:g}.."
            f"{neutral_us + range_us:g} us"
        )
    return v


def minissc_pulse(
    value: int, *, neutral_us: float = NOMINAL_NEUTRAL_US, range_us: float = NOMINAL_RANGE_US
) -> float:
    """The pulse an 8-bit position stands for (the inverse of :func:`minissc_value`).

    Exact for every position, whereas a pulse between two positions rounds to the nearer.

    Parameters
    ----------
    value : int
        Position, 0..254.
    neutral_us, range_us : float
        Pulse of position 127, and its change to 0 or 254 [us].

    Returns
    -------
    float
        ``neutral + (value - 127) * range / 127`` [us].
    """
    v = checked_int("position", value, 0, MINISSC_MAX_VALUE)
    return neutral_us + (v - 127) * range_us / 127


def minissc_step_us(range_us: float) -> float:
    """The pulse change of one position step: the protocol's resolution.

    Parameters
    ----------
    range_us : float
        Pulse change from neutral to position 0 or 254 [us].

    Returns
    -------
    float
        ``range / 127`` [us] (254 steps over twice the range).
    """
    return range_us / MINISSC_NEUTRAL_VALUE


def request_reply(port: SerialPort, frame: bytes, what: str, reply_bytes: int = 2) -> bytes:
    """Send a request and read the controller's reply (2 bytes) within the port's timeout.

    Parameters
    ----------
    port : SerialPort
        The line; it must have a read timeout.
    frame : bytes
        The request.
    what : str
        The request's name, for the error message ("Get Errors").
    reply_bytes : int
        Bytes to read: 2, or 2 per request for several requests in one frame (the
        controller answers them in order).

    Returns
    -------
    bytes
        The reply bytes. PololuError without a timeout, PololuTimeoutError on no or a short
        reply.
    """
    timeout = port.timeout
    if timeout is None:
        raise PololuError(
            f"{what}: the port has no read timeout (port.timeout is None), so a missing reply "
            "would block forever; open it with a timeout"
        )
    port.reset_input_buffer()  # a stale byte would be read as (half) the answer
    write_all(port, frame, PololuError)
    reply = bytes(port.read(reply_bytes))
    if len(reply) != reply_bytes:
        raise PololuTimeoutError(
            f"{what}: expected a {reply_bytes}-byte reply, got {len(reply)} byte(s) within the "
            f"port timeout of {timeout:g} s (is the controller powered, on this port, at this baud "
            "rate, and for the Pololu protocol set to this device number?)"
        )
    return reply


@dataclass(frozen=True)
class Command:
    """One decoded command.

    Parameters
    ----------
    kind : str
        ``"set_target"`` (pulse_us, raw = wire value), ``"set_off"`` (Maestro target 0),
        ``"get_position"``, ``"get_errors"``, ``"set_parameters"`` (on, reverse, range_value,
        raw = data byte), and the rest of the command sets: ``"set_speed"``,
        ``"set_acceleration"``, ``"set_pwm"`` (values = on time, period), ``"get_moving_state"``,
        ``"go_home"``, ``"stop_script"``, ``"restart_script"`` (values = subroutine[, parameter]),
        ``"get_script_status"``, ``"set_position_7bit"`` / ``"set_position_8bit"`` (raw; the
        pulse depends on the board's settings), ``"set_neutral"`` (pulse_us, raw).
    protocol : str
        ``"compact"``, ``"pololu"`` or ``"minissc"``.
    device : int or None
        The Pololu-protocol device number / device ID (None in compact and Mini SSC).
    channel : int or None
        The Maestro channel, or the 8-servo controller's servo number. For Mini SSC commands to
        an 8-servo controller the 180-degree offset is removed (a board's output k is
        ``16N + k`` whichever range was addressed) and the address as sent is ``values[0]``;
        for a Maestro it is the address minus its Mini SSC offset.
    pulse_us : float or None
        The pulse the command asks for [us].
    raw : int or None
        The value on the wire.
    on, reverse : bool or None
        Set Parameters: servo on, direction reversed.
    range_value : int or None
        Set Parameters: the range setting, 0-31.
    values : tuple of int
        Other data, per kind.
    """

    kind: str
    protocol: str
    device: int | None = None
    channel: int | None = None
    pulse_us: float | None = None
    raw: int | None = None
    on: bool | None = None
    reverse: bool | None = None
    range_value: int | None = None
    values: tuple[int, ...] = ()

    @property
    def servo(self) -> int | None:
        """Alias of :attr:`channel` (the 8-servo controller calls it the servo number)."""
        return self.channel


#: The decoder's states: waiting for a command byte, skipping another device's packet, inside
#: a Mini SSC packet, after a Pololu-protocol start byte, after its device byte, in the data.
ST_IDLE, ST_SKIP, ST_MINISSC, ST_POLOLU_DEVICE, ST_POLOLU_COMMAND, ST_DATA = range(6)


class Decoder:
    """Incremental decoder of a Pololu line: the byte accounting and the states both share.

    Every byte fed ends up in exactly one of ``accepted`` (part of a decoded command),
    ``errors`` (malformed or unknown: a data byte where a command byte was due, an unknown
    command byte, the bytes of a packet interrupted by a command byte or with a field out of
    range), ``ignored`` (a packet for another device) or :attr:`pending` (the packet still
    being received).

    A subclass sets :attr:`POLOLU_START` (its Pololu-protocol start byte), ``foreign_start_bytes``
    and implements ``_command_byte`` (another command byte in the idle state), ``_data_byte``
    (a data byte of a Pololu-protocol packet) and ``_finish_minissc`` (a complete Mini SSC
    packet, its address and position in ``_data``).

    Attributes
    ----------
    errors, ignored, accepted : int
        Bytes counted so far [B].
    """

    #: The start byte of the vendor's Pololu-protocol packets.
    POLOLU_START: ClassVar[int]
    #: Whether a start byte directly followed by a command byte is a baud-rate byte (no error).
    LONE_START_IS_BAUD_BYTE: ClassVar[bool] = False
    foreign_start_bytes: Container[int] = ()

    def __init__(self) -> None:
        self.errors = 0
        self.ignored = 0
        self.accepted = 0
        self._held = 0  # bytes of the current packet so far
        self.reset()

    def reset(self) -> None:
        """Forget a partly received packet (its bytes are counted as errors)."""
        self.errors += self._held
        self._state = ST_IDLE
        self._held = 0
        self._data: list[int] = []
        self._device: int | None = None
        self._cmd = 0
        self._need = 0

    @property
    def pending(self) -> int:
        """Bytes of the packet being received (not yet counted anywhere else) [B]."""
        return self._held

    def feed(self, data: bytes | bytearray | memoryview | Iterable[int]) -> list[Command]:
        """Decode the bytes that arrived.

        Parameters
        ----------
        data : bytes-like or iterable of int
            The next bytes of the line, in any pieces.

        Returns
        -------
        list of Command
            The commands they complete, in order. Never raises on any input; malformed bytes
            are counted in :attr:`errors` and skipped, and decoding resumes at the next
            command byte.
        """
        out: list[Command] = []
        step = self._byte
        for b in bytes(data):
            step(b, out)
        return out

    def _drop(self) -> None:
        """The held partial packet is malformed: count it, go idle."""
        self.errors += self._held
        self._held = 0
        self._state = ST_IDLE

    def _done(self, out: list[Command], cmds: Iterable[Command]) -> None:
        out.extend(cmds)
        self.accepted += self._held
        self._held = 0
        self._state = ST_IDLE

    def _skip(self) -> None:
        """The packet is for another device: ignore it up to the next command byte."""
        self.ignored += self._held
        self._held = 0
        self._state = ST_SKIP

    def _ignore_complete(self) -> None:
        """The complete packet just received is for another device: ignore it, go idle."""
        self._skip()
        self._state = ST_IDLE  # the packet is complete: nothing more to skip

    def _byte(self, b: int, out: list[Command]) -> None:
        st = self._state
        if st == ST_MINISSC:
            self._minissc_byte(b, out)
            return
        if st == ST_SKIP:
            if b < 0x80:
                self.ignored += 1
                return
            self._state = ST_IDLE
        elif st != ST_IDLE:
            if b < 0x80:
                self._held += 1
                self._data_byte(b, out)
                return
            # a command byte interrupts the packet
            if st == ST_POLOLU_DEVICE and self.LONE_START_IS_BAUD_BYTE:
                self.accepted += self._held
                self._held = 0
                self._state = ST_IDLE
            else:
                self._drop()
        # ST_IDLE: a command byte is due
        if b < 0x80:
            self.errors += 1
        elif b == MINI_SSC_SYNC:
            self._state, self._held, self._data = ST_MINISSC, 1, []
        elif b == self.POLOLU_START:
            self._state, self._held, self._device, self._data = ST_POLOLU_DEVICE, 1, None, []
        elif b in self.foreign_start_bytes:
            self.ignored += 1
            self._state = ST_SKIP
        else:
            self._command_byte(b, out)

    def _minissc_byte(self, b: int, out: list[Command]) -> None:
        """A byte inside a Mini SSC packet: its address, then its position."""
        self._held += 1
        if b == MINI_SSC_SYNC:  # a new sync interrupts the packet
            self._held -= 1
            self._drop()
            self._state, self._held, self._data = ST_MINISSC, 1, []
            return
        self._data.append(b)
        if len(self._data) == 2:
            self._finish_minissc(out)

    def _done_minissc(
        self, out: list[Command], channel: int, neutral_us: float, range_us: float
    ) -> None:
        """Emit the complete Mini SSC packet as a ``set_target`` of ``channel``."""
        address, value = self._data
        pulse = minissc_pulse(value, neutral_us=neutral_us, range_us=range_us)
        self._done(
            out,
            [Command("set_target", "minissc", None, channel, pulse, value, values=(address,))],
        )

    def _command_byte(self, b: int, out: list[Command]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _data_byte(self, b: int, out: list[Command]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _finish_minissc(self, out: list[Command]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
