"""What the Pololu controllers' serial protocols share: errors, 7-bit data, replies, decoding.

Every Pololu protocol here has command bytes with the most significant bit set and data bytes
with it clear (7 bits each), except Mini SSC, whose two data bytes may be 0-254 [MAESTRO 5.c;
SSC "Pololu mode"]. So one byte-at-a-time state machine (:class:`Decoder`) decodes both
controllers' lines; each vendor module adds its own commands to it.
"""

from __future__ import annotations

from collections.abc import Container, Iterable
from dataclasses import dataclass
from typing import ClassVar

from biobalance.hardware import bus
from biobalance.hardware.bus import BusError, BusTimeoutError, SerialPort, write_all
from biobalance.hardware.pololu.minissc import MINI_SSC_SYNC, minissc_pulse

__all__ = [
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
    "hi_lo7",
    "lo7_hi7",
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
    timeout = getattr(port, "timeout", None)
    if timeout is None:
        raise PololuError(
            f"{what}: the port has no read timeout (port.timeout is None), so a missing reply "
            "would block forever; open it with a timeout"
        )
    reset = getattr(port, "reset_input_buffer", None)
    if reset is not None:
        reset()  # a stale byte would be read as (half) the answer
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
        self.reset()

    def reset(self) -> None:
        """Forget a partly received packet (its bytes are counted as errors)."""
        self.errors += getattr(self, "_held", 0)
        self._state = ST_IDLE
        self._held = 0  # bytes of the current packet so far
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
