"""The Pololu Maestro (Micro 6, Mini 12/18/24): constants, encoders, decoder and driver.

Wire facts relied on [MAESTRO 5.c "Command Protocols", 5.e "Serial Servo Commands"]:

* A command byte has its most significant bit set, data bytes have it clear (7 bits each);
  the only exception is the Mini SSC command (0xFF), whose two data bytes may be 0-254
  (:mod:`biobalance.hardware.pololu.wire`).
* Compact protocol: ``cmd, data...``. Pololu protocol: ``0xAA, device number, cmd & 0x7F,
  data...``; only the Maestro whose device number matches obeys, the other Pololu devices
  ignore it. With "detect baud rate" a lone 0xAA is the baud-rate indication byte.
* 14-bit quantities (targets, speeds) go **low 7 bits first, then bits 7-13**; targets are in
  quarter-microseconds and a target of 0 stops the pulses ("off").
* Replies (Get Position, Get Errors) are two full 8-bit bytes, **low byte first**. Get
  Position of an input channel answers its 10-bit reading, 0-1023 over 0-5 V; only channels
  0-11 of a Mini Maestro can be analog inputs [MAESTRO 5.e "Get Position"; 4.b "Channel
  Settings"].

Here: the command bytes and constants, the error register's bits [MAESTRO 4.e], the
encoders (the frame of targets compiled once, :func:`maestro_encode`) and the decoders of the
two-byte replies; :class:`MaestroDecoder`, what a Maestro receives (the emulator's ears); and
the driver, :class:`Maestro`.
"""

from __future__ import annotations

import enum
from collections.abc import Container, Mapping, Sequence

import numpy as np
from numba import njit

from biobalance.hardware.bus import (
    GridLimits,
    SerialPort,
    ServoBus,
    checked_int,
    pulse_units,
    target_pulses,
)
from biobalance.hardware.pololu.wire import (
    MINISSC_MAX_VALUE,
    PLAN_ADDRESS,
    PLAN_COLUMNS,
    PLAN_COMMAND,
    PLAN_DEVICE,
    PLAN_LO_US,
    POLOLU_PROTOCOL_START,
    ST_DATA,
    ST_POLOLU_COMMAND,
    ST_POLOLU_DEVICE,
    Command,
    Decoder,
    PololuError,
    encoded,
    lo7_hi7,
    plan_pulse,
    plan_value,
    request_reply,
)

__all__ = [
    "ADC_MAX",
    "ANALOG_CHANNELS",
    "GET_POSITION_BYTES",
    "MAESTRO_DATA_BYTES",
    "MAESTRO_DEFAULT_DEVICE",
    "MAESTRO_GET_ERRORS",
    "MAESTRO_GET_MOVING_STATE",
    "MAESTRO_GET_POSITION",
    "MAESTRO_GET_SCRIPT_STATUS",
    "MAESTRO_GO_HOME",
    "MAESTRO_MINISSC_NEUTRAL_US",
    "MAESTRO_MINISSC_RANGE_US",
    "MAESTRO_RESTART_SCRIPT",
    "MAESTRO_RESTART_SCRIPT_PARAM",
    "MAESTRO_SET_ACCELERATION",
    "MAESTRO_SET_MULTIPLE_TARGETS",
    "MAESTRO_SET_PWM",
    "MAESTRO_SET_SPEED",
    "MAESTRO_SET_TARGET",
    "MAESTRO_STOP_SCRIPT",
    "MAESTRO_TARGET_MAX",
    "PLAN_NEXT_TARGET",
    "PLAN_SET_TARGET",
    "REPLY_BYTES",
    "TARGET_STEP_US",
    "TARGET_UNITS_PER_US",
    "Maestro",
    "MaestroDecoder",
    "MaestroErrorBits",
    "consecutive_runs",
    "maestro_decode_errors",
    "maestro_decode_position",
    "maestro_encode",
    "maestro_error_names",
    "maestro_get_errors",
    "maestro_get_position",
    "maestro_off",
    "maestro_reply",
    "maestro_set_multiple_targets",
    "maestro_set_speed",
    "maestro_set_target",
    "maestro_target_units",
]


# --- command bytes and constants ------------------------------------------------------------

#: The Maestro's factory device number [MAESTRO 5.c].
MAESTRO_DEFAULT_DEVICE = 12

#: Set Target, compact protocol (Pololu protocol: 0x04) [MAESTRO 5.e "Set Target"].
MAESTRO_SET_TARGET = 0x84
#: Set Speed (0x07) [MAESTRO 5.e "Set Speed"].
MAESTRO_SET_SPEED = 0x87
#: Set Acceleration (0x09) [MAESTRO 5.e "Set Acceleration"].
MAESTRO_SET_ACCELERATION = 0x89
#: Set PWM (0x0A), Mini Maestros only [MAESTRO 5.e "Set PWM"].
MAESTRO_SET_PWM = 0x8A
#: Get Position (0x10); reply: position low 8 bits, high 8 bits [MAESTRO 5.e "Get Position"].
MAESTRO_GET_POSITION = 0x90
#: Get Moving State (0x13) [MAESTRO 5.e "Get Moving State"].
MAESTRO_GET_MOVING_STATE = 0x93
#: Set Multiple Targets (0x1F), Mini Maestro 12/18/24 only [MAESTRO 5.e].
MAESTRO_SET_MULTIPLE_TARGETS = 0x9F
#: Get Errors (0x21); reply: error bits 0-7, bits 8-15 [MAESTRO 5.e "Get Errors"].
MAESTRO_GET_ERRORS = 0xA1
#: Go Home (0x22) [MAESTRO 5.e "Go Home"].
MAESTRO_GO_HOME = 0xA2
#: Stop Script (0x24) [MAESTRO 5.f].
MAESTRO_STOP_SCRIPT = 0xA4
#: Restart Script at Subroutine (0x27) [MAESTRO 5.f].
MAESTRO_RESTART_SCRIPT = 0xA7
#: Restart Script at Subroutine with Parameter (0x28) [MAESTRO 5.f].
MAESTRO_RESTART_SCRIPT_PARAM = 0xA8
#: Get Script Status (0x2E) [MAESTRO 5.f].
MAESTRO_GET_SCRIPT_STATUS = 0xAE

#: Largest 14-bit value (targets in quarter-microseconds: 4095.75 us) [MAESTRO 5.e].
MAESTRO_TARGET_MAX = 0x3FFF
#: Targets are in quarter-microseconds [MAESTRO 5.e "Set Target"]: the pulse resolution.
TARGET_UNITS_PER_US = 4
TARGET_STEP_US = 1 / TARGET_UNITS_PER_US
#: The Maestro's default 8-bit (Mini SSC) neutral and range [MAESTRO 3 "Default Settings"].
MAESTRO_MINISSC_NEUTRAL_US = 1500.0
MAESTRO_MINISSC_RANGE_US = 476.25
#: Readings of an analog input: 10 bits, 0-1023 over 0-5 V [MAESTRO 5.e "Get Position"].
ADC_MAX = 1023
#: Channels 0-11 of a Mini Maestro 12/18/24 can be analog inputs (all 6 of a Micro Maestro)
#: [MAESTRO 4.b "Channel Settings"].
ANALOG_CHANNELS = 12
#: Bytes of a compact Get Position request (0x90, channel) and of any reply [MAESTRO 5.e].
GET_POSITION_BYTES = 2
REPLY_BYTES = 2

#: Bytes after the compact command byte, per command (None: Set Multiple Targets, whose
#: length is in its first data byte) [MAESTRO 5.e, 5.f].
MAESTRO_DATA_BYTES: dict[int, int | None] = {
    MAESTRO_SET_TARGET: 3,
    MAESTRO_SET_SPEED: 3,
    MAESTRO_SET_ACCELERATION: 3,
    MAESTRO_SET_PWM: 4,
    MAESTRO_GET_POSITION: 1,
    MAESTRO_GET_MOVING_STATE: 0,
    MAESTRO_SET_MULTIPLE_TARGETS: None,
    MAESTRO_GET_ERRORS: 0,
    MAESTRO_GO_HOME: 0,
    MAESTRO_STOP_SCRIPT: 0,
    MAESTRO_RESTART_SCRIPT: 1,
    MAESTRO_RESTART_SCRIPT_PARAM: 3,
    MAESTRO_GET_SCRIPT_STATUS: 0,
}


class MaestroErrorBits(enum.IntFlag):
    """The Maestro's error register, one bit per error [MAESTRO 4.e "Errors"]."""

    SERIAL_SIGNAL = 1 << 0
    SERIAL_OVERRUN = 1 << 1
    SERIAL_BUFFER_FULL = 1 << 2
    SERIAL_CRC = 1 << 3
    SERIAL_PROTOCOL = 1 << 4
    SERIAL_TIMEOUT = 1 << 5
    SCRIPT_STACK = 1 << 6
    SCRIPT_CALL_STACK = 1 << 7
    SCRIPT_PROGRAM_COUNTER = 1 << 8


# --- encoders -------------------------------------------------------------------------------


#: A frame plan's command column (:data:`~biobalance.hardware.pololu.wire.PLAN_COMMAND`) for a
#: Maestro: n > 0, the row starts a Set Multiple Targets of n targets; 0, a Set Target; -1, the
#: row is the next target of the Set Multiple Targets above.
PLAN_SET_TARGET, PLAN_NEXT_TARGET = 0, -1


@njit(cache=True, nogil=True)
def _head(out, nb, device, command):
    # A command's head at out[nb]: the compact command byte (device -1), or the Pololu
    # protocol's 0xAA, device number, command byte without its top bit [MAESTRO 5.c].
    if device < 0:
        out[nb] = command
        return nb + 1
    out[nb] = POLOLU_PROTOCOL_START
    out[nb + 1] = device
    out[nb + 2] = command & 0x7F
    return nb + 3


@njit(cache=True, nogil=True)
def maestro_encode(pulses: np.ndarray, plan: np.ndarray, out: np.ndarray) -> tuple[int, int]:
    """A Maestro's frame of targets: the drivers', the byte encoders' and the runner's compiled
    step's one encoder (the contract: :mod:`~biobalance.hardware.pololu.wire`) [MAESTRO 5.e
    "Set Target", "Set Multiple Targets"].

    Each pulse goes as a target in quarter-microseconds, two data bytes, low 7 bits first; a
    row starting a command first writes its head  and channel (Set
    Multiple Targets: its count, then the first channel).

    Parameters
    ----------
    pulses, plan, out : numpy.ndarray
        Pulses [us], none NaN (the callers refuse one); :meth:`Maestro.frame_plan` (command
        column: :data:`PLAN_SET_TARGET`, :data:`PLAN_NEXT_TARGET` or a Set Multiple Targets'
        count); the buffer.

    Returns
    -------
    tuple of int
        Bytes written, pulses clamped into their limits.
    """
    nb = clamped = 0
    for r in range(plan.shape[0]):
        x, c = plan_pulse(pulses, plan, r)
        clamped += c
        cmd = int(plan[r, PLAN_COMMAND])
        if cmd != PLAN_NEXT_TARGET:
            op = MAESTRO_SET_TARGET if cmd == PLAN_SET_TARGET else MAESTRO_SET_MULTIPLE_TARGETS
            nb = _head(out, nb, int(plan[r, PLAN_DEVICE]), op)
            if cmd != PLAN_SET_TARGET:
                out[nb] = cmd
                nb += 1
            out[nb] = int(plan[r, PLAN_ADDRESS])
            nb += 1
        lo, hi = lo7_hi7(plan_value(plan, r, np.rint(x * TARGET_UNITS_PER_US)))
        out[nb] = lo
        out[nb + 1] = hi
        nb += 2
    return nb, clamped


def _device(device: int | None) -> int:
    """The head's device argument: -1 for None (compact), else a checked device number."""
    return -1 if device is None else checked_int("device number", device, 0, 127)


def _frame(command: int, data: Sequence[int], device: int | None) -> bytes:
    """A compact packet, or with a device number a Pololu-protocol packet [MAESTRO 5.c]."""
    out = np.empty(3 + len(data), dtype=np.uint8)
    nb = _head(out, 0, _device(device), command)
    out[nb : nb + len(data)] = data
    return out[: nb + len(data)].tobytes()


def _targets(first: int, units: Sequence[int], device: int | None, multiple: bool) -> bytes:
    """Targets in quarter-us for the channels from ``first`` (one Set Multiple Targets, or one
    Set Target each), through :func:`maestro_encode`."""
    n, dev = len(units), _device(device)
    cmds = [n] + [PLAN_NEXT_TARGET] * (n - 1) if multiple else [PLAN_SET_TARGET] * n
    rows = [
        (i, dev, first + i, u / 4, u / 4, u, u, c)
        for i, (u, c) in enumerate(zip(units, cmds, strict=True))
    ]
    plan = np.array(rows, dtype=float).reshape(len(rows), PLAN_COLUMNS)
    return encoded(maestro_encode, plan[:, PLAN_LO_US].copy(), plan)[0]


def _channel(channel: int) -> int:
    return checked_int("channel", channel, 0, 127)


def maestro_target_units(pulse_us: float) -> int:
    """A pulse width as a Maestro target.

    Parameters
    ----------
    pulse_us : float
        Pulse width [us] (0: off).

    Returns
    -------
    int
        The target in quarter-microseconds, 0..16383 (nearest, ties to even). ValueError
        outside or not finite.
    """
    return pulse_units("target", pulse_us, TARGET_UNITS_PER_US, 0, MAESTRO_TARGET_MAX)


def maestro_set_target(channel: int, pulse_us: float, device: int | None = None) -> bytes:
    """Set Target [MAESTRO 5.e "Set Target (Pololu/Compact protocol)"].

    Parameters
    ----------
    channel : int
        0-127.
    pulse_us : float
        Pulse width [us], sent in quarter-microseconds (nearest); 0 stops the pulses (prefer
        :func:`maestro_off`).
    device : int, optional
        Device number for the Pololu protocol; None for the compact protocol.

    Returns
    -------
    bytes
        ``0x84, channel, target low 7 bits, target bits 7-13`` (compact), or ``0xAA, device,
        0x04, channel, low, high``.

    >>> maestro_set_target(2, 1500).hex(" ")  # the guide's example (5.e)
    '84 02 70 2e'
    """
    return _targets(_channel(channel), [maestro_target_units(pulse_us)], device, False)


def maestro_off(channel: int, device: int | None = None) -> bytes:
    """Set Target with a target of 0: "stop sending pulses to the servo" [MAESTRO 5.e].

    Parameters
    ----------
    channel, device : int
        The channel to switch off (0-127), and the device number as for
        :func:`maestro_set_target` (None: compact protocol).

    Returns
    -------
    bytes
        The Set Target packet.
    """
    return maestro_set_target(channel, 0, device)


def maestro_set_multiple_targets(
    first_channel: int, pulses: Sequence[float], device: int | None = None
) -> bytes:
    """Set Multiple Targets, consecutive channels from ``first_channel`` [MAESTRO 5.e "Set
    Multiple Targets (Mini Maestro 12, 18, and 24 only)"].

    Parameters
    ----------
    first_channel : int
        The first channel, 0-127.
    pulses : Sequence[float]
        One pulse [us] per channel (0 switches its channel off); at least one, and none past
        channel 127.
    device : int, optional
        Pololu-protocol device number, or None (compact).

    Returns
    -------
    bytes
        ``0x9F, count, first channel, (low, high) per target`` (compact), or ``0xAA, device,
        0x1F, ...``.

    >>> maestro_set_multiple_targets(3, [0, 1500]).hex(" ")  # the guide's example (5.e)
    '9f 02 03 00 00 70 2e'
    """
    n = len(pulses)
    if n < 1:
        raise ValueError("Set Multiple Targets needs at least one target")
    first = checked_int("first channel", first_channel, 0, 127)
    checked_int("number of targets", n, 1, 128 - first)
    return _targets(first, [maestro_target_units(p) for p in pulses], device, True)


def maestro_set_speed(channel: int, speed: int, device: int | None = None) -> bytes:
    """Set Speed [MAESTRO 5.e "Set Speed"].

    Parameters
    ----------
    channel : int
        The channel, 0-127.
    speed : int
        0-16383, in (0.25 us)/(10 ms); 0 = unlimited.
    device : int, optional
        As for :func:`maestro_set_target`.

    Returns
    -------
    bytes
        ``0x87, channel, speed low 7 bits, bits 7-13`` (the guide's example: channel 5, speed
        140 is ``87 05 0C 01``).
    """
    speed_bytes = lo7_hi7(checked_int("speed", speed, 0, 0x3FFF))
    return _frame(MAESTRO_SET_SPEED, (_channel(channel), *speed_bytes), device)


def maestro_get_position(channel: int, device: int | None = None) -> bytes:
    """Get Position [MAESTRO 5.e "Get Position"].

    A servo channel answers its pulse in quarter-us; an input channel its reading, 0-1023
    (channels 0-11 analog, 0-5 V). Decode the reply with :func:`maestro_decode_position`.

    Parameters
    ----------
    channel : int
        The servo or input channel, 0-127.
    device : int, optional
        The Pololu protocol's device number; None: compact.

    Returns
    -------
    bytes
        ``0x90, channel`` (compact) or ``0xAA, device, 0x10, channel``.
    """
    return _frame(MAESTRO_GET_POSITION, (_channel(channel),), device)


def maestro_get_errors(device: int | None = None) -> bytes:
    """Get Errors: the Maestro answers its error register and clears it [MAESTRO 5.e].

    Parameters
    ----------
    device : int, optional
        The Maestro to ask, by Pololu-protocol device number (None: compact protocol).

    Returns
    -------
    bytes
        ``0xA1`` (compact) or ``0xAA, device, 0x21``.
    """
    return _frame(MAESTRO_GET_ERRORS, (), device)


def _decode_reply(two_bytes: bytes | bytearray | Sequence[int], what: str) -> int:
    b = bytes(two_bytes)
    if len(b) != REPLY_BYTES:
        raise ValueError(f"a {what} reply is 2 bytes, got {len(b)}")
    return b[0] | (b[1] << 8)


def maestro_decode_position(two_bytes: bytes | bytearray | Sequence[int]) -> int:
    """The Get Position reply as a number [MAESTRO 5.e "Get Position"].

    Parameters
    ----------
    two_bytes : bytes-like
        The reply: low byte, high byte.

    Returns
    -------
    int
        Quarter-us for a servo channel, 0-1023 for an input. ValueError unless 2 bytes.
    """
    return _decode_reply(two_bytes, "Get Position")


def maestro_decode_errors(two_bytes: bytes | bytearray | Sequence[int]) -> int:
    """The Get Errors reply as a number [MAESTRO 5.e "Get Errors"].

    Parameters
    ----------
    two_bytes : bytes-like
        The reply: bits 0-7, bits 8-15.

    Returns
    -------
    int
        The error register (:class:`MaestroErrorBits`). ValueError unless 2 bytes.
    """
    return _decode_reply(two_bytes, "Get Errors")


def maestro_reply(value: int) -> bytes:
    """What a Maestro answers to Get Position or Get Errors (the emulator's side).

    Parameters
    ----------
    value : int
        The position, reading or error register, 0-65535.

    Returns
    -------
    bytes
        Low byte, high byte [MAESTRO 5.e].
    """
    return bytes((value & 0xFF, (value >> 8) & 0xFF))


def maestro_error_names(bits: int) -> list[str]:
    """Names of the set bits of the error register [MAESTRO 4.e].

    Parameters
    ----------
    bits : int
        The register, as :func:`maestro_decode_errors` gives it.

    Returns
    -------
    list of str
        Lower-case names of :class:`MaestroErrorBits`; unknown bits as ``bit N``.
    """
    names = [f.name.lower() for f in MaestroErrorBits if bits & f.value and f.name]
    known = sum(int(f) for f in MaestroErrorBits)
    names += [f"bit {i}" for i in range(16) if bits & (1 << i) and not known & (1 << i)]
    return names


# --- decoder --------------------------------------------------------------------------------


class MaestroDecoder(Decoder):
    """Incremental decoder of what a Maestro receives: compact, Pololu (0xAA) and Mini SSC
    (0xFF) commands mixed on one line, as the Maestro accepts them [MAESTRO 5.c].

    A lone 0xAA followed by a command byte is the baud-rate indication byte: no error.

    Parameters
    ----------
    device_number : int, optional
        The Maestro's device number; Pololu-protocol packets for another number are ignored
        (counted in ``ignored``). None: accept every device number (each command says which in
        ``device``).
    channels : int, optional
        Channel count (default 24); a command naming a channel beyond it is malformed (the
        Maestro flags a protocol error). None: any 0-127.
    minissc_offset : int
        The Maestro's Mini SSC offset; Mini SSC addresses outside offset..offset+channels-1 are
        for another device (ignored) [MAESTRO 5.e "Set Target (Mini SSC protocol)"].
    minissc_neutral_us, minissc_range_us : float
        The Maestro's 8-bit neutral and range settings [us].
    foreign_start_bytes : Container[int]
        Command bytes that start other devices' packets, skipped (ignored) up to the next
        command byte; default none.
    """

    POLOLU_START = POLOLU_PROTOCOL_START
    LONE_START_IS_BAUD_BYTE = True

    def __init__(
        self,
        device_number: int | None = None,
        channels: int | None = 24,
        *,
        minissc_offset: int = 0,
        minissc_neutral_us: float = MAESTRO_MINISSC_NEUTRAL_US,
        minissc_range_us: float = MAESTRO_MINISSC_RANGE_US,
        foreign_start_bytes: Container[int] = (),
    ) -> None:
        self.device_number = None if device_number is None else _device(device_number)
        self.channels = None if channels is None else checked_int("channels", channels, 1, 128)
        self.minissc_offset = checked_int("Mini SSC offset", minissc_offset, 0, MINISSC_MAX_VALUE)
        self.minissc_neutral_us = float(minissc_neutral_us)
        self.minissc_range_us = float(minissc_range_us)
        self.foreign_start_bytes = foreign_start_bytes
        super().__init__()

    def _channel_ok(self, ch: int) -> bool:
        return self.channels is None or ch < self.channels

    def _command_byte(self, b: int, out: list[Command]) -> None:
        if b not in MAESTRO_DATA_BYTES:
            self.errors += 1
            return
        self._held, self._device = 1, None
        self._start(b, out)

    def _start(self, cmd: int, out: list[Command]) -> None:
        self._cmd, self._data = cmd, []
        need = MAESTRO_DATA_BYTES[cmd]
        self._need = 2 if need is None else need
        self._state = ST_DATA
        if self._need == 0:
            self._finish(out)

    def _data_byte(self, b: int, out: list[Command]) -> None:
        st = self._state
        if st == ST_POLOLU_DEVICE:
            self._device = b
            if self.device_number is not None and b != self.device_number:
                self._skip()
            else:
                self._state = ST_POLOLU_COMMAND
            return
        if st == ST_POLOLU_COMMAND:
            cmd = b | 0x80
            if cmd not in MAESTRO_DATA_BYTES:
                self._drop()
                return
            self._start(cmd, out)
            return
        # ST_DATA
        self._data.append(b)
        if self._cmd == MAESTRO_SET_MULTIPLE_TARGETS and len(self._data) == 1:
            if b == 0:  # zero targets: nonsensical
                self._drop()
                return
            self._need = 2 + 2 * b
        if len(self._data) >= self._need:
            self._finish(out)

    def _finish(self, out: list[Command]) -> None:
        cmd, d, dev = self._cmd, self._data, self._device
        proto = "compact" if dev is None else "pololu"

        def mk(kind: str, **kw: object) -> Command:
            return Command(kind, proto, dev, **kw)  # type: ignore[arg-type]

        if cmd in _CHANNEL_COMMANDS and not self._channel_ok(d[0]):
            return self._drop()
        if cmd == MAESTRO_SET_TARGET:
            self._done(out, [_target(proto, dev, d[0], d[1] | (d[2] << 7))])
        elif cmd == MAESTRO_SET_MULTIPLE_TARGETS:
            n, first = d[0], d[1]
            if first + n > (self.channels if self.channels is not None else 128):
                return self._drop()
            self._done(
                out,
                [
                    _target(proto, dev, first + i, d[2 + 2 * i] | (d[3 + 2 * i] << 7))
                    for i in range(n)
                ],
            )
        elif cmd in (MAESTRO_SET_SPEED, MAESTRO_SET_ACCELERATION):
            kind = "set_speed" if cmd == MAESTRO_SET_SPEED else "set_acceleration"
            self._done(out, [mk(kind, channel=d[0], raw=d[1] | (d[2] << 7))])
        elif cmd == MAESTRO_SET_PWM:
            self._done(out, [mk("set_pwm", values=(d[0] | (d[1] << 7), d[2] | (d[3] << 7)))])
        elif cmd == MAESTRO_GET_POSITION:
            self._done(out, [mk("get_position", channel=d[0])])
        elif cmd == MAESTRO_RESTART_SCRIPT:
            self._done(out, [mk("restart_script", values=(d[0],))])
        elif cmd == MAESTRO_RESTART_SCRIPT_PARAM:
            self._done(out, [mk("restart_script", values=(d[0], d[1] | (d[2] << 7)))])
        else:
            kind = {
                MAESTRO_GET_MOVING_STATE: "get_moving_state",
                MAESTRO_GET_ERRORS: "get_errors",
                MAESTRO_GO_HOME: "go_home",
                MAESTRO_STOP_SCRIPT: "stop_script",
                MAESTRO_GET_SCRIPT_STATUS: "get_script_status",
            }[cmd]
            self._done(out, [mk(kind)])
        return None

    def _finish_minissc(self, out: list[Command]) -> None:
        ch = self._data[0] - self.minissc_offset
        if ch < 0 or not self._channel_ok(ch):
            self._ignore_complete()
            return
        self._done_minissc(out, ch, self.minissc_neutral_us, self.minissc_range_us)


#: The commands whose first data byte is a channel, malformed past :attr:`MaestroDecoder.channels`.
_CHANNEL_COMMANDS = (
    MAESTRO_SET_TARGET,
    MAESTRO_SET_SPEED,
    MAESTRO_SET_ACCELERATION,
    MAESTRO_GET_POSITION,
)


def _target(proto: str, dev: int | None, ch: int, target: int) -> Command:
    if target == 0:
        return Command("set_off", proto, dev, ch, 0.0, 0)
    return Command("set_target", proto, dev, ch, target / TARGET_UNITS_PER_US, target)


# --- driver ---------------------------------------------------------------------------------


def consecutive_runs(channels: Sequence[int]) -> list[list[int]]:
    """Sorted channels split into runs of consecutive numbers (one Set Multiple Targets each).

    Parameters
    ----------
    channels : sequence of int
        Channels, sorted.

    Returns
    -------
    list of list of int
        The runs, in order.
    """
    runs: list[list[int]] = []
    for ch in channels:
        if runs and ch == runs[-1][-1] + 1:
            runs[-1].append(ch)
        else:
            runs.append([ch])
    return runs


class Maestro(ServoBus):
    """A Pololu Maestro on ``port``: the compact protocol or, with a device number, the
    Pololu protocol; Set Multiple Targets for runs of consecutive channels on the Mini
    Maestros; Get Position (analog inputs read 0-1023) and Get Errors.

    Parameters
    ----------
    port : SerialPort
        The line (a ``serial.Serial`` or alike).
    device_number : int, optional
        None for the compact protocol (the Maestro alone on its line), or its device number
        (default 12 on the board) for the Pololu protocol [MAESTRO 5.c].
    channels : int
        6, 12, 18 or 24 (any 1-24 accepted).
    limits : Mapping[int, tuple[float, float]]
        ``{channel: (min_us, max_us)}`` [us]; only these channels can be commanded.
    multiple_targets : bool, optional
        Use Set Multiple Targets for runs of consecutive channels; default on for the Mini
        Maestros (channels > 6), which have it, and off for the Micro Maestro.

    Notes
    -----
    The :class:`~biobalance.hardware.bus.ServoBus` methods are documented there; the keys
    are channels, every channel can be switched off and read.
    """

    error = PololuError
    key_name = "channel"

    def __init__(
        self,
        port: SerialPort,
        device_number: int | None = None,
        channels: int = 24,
        *,
        limits: Mapping[int, tuple[float, float]],
        multiple_targets: bool | None = None,
    ) -> None:
        self.port = port
        self.device_number = None if device_number is None else _device(device_number)
        self.channels = checked_int("channels", channels, 1, 24)
        self.multiple_targets = channels > 6 if multiple_targets is None else multiple_targets
        for ch in limits:
            if isinstance(ch, bool) or not isinstance(ch, int) or not 0 <= ch < self.channels:
                raise ValueError(
                    f"channel {ch!r}: limits given for a channel this "
                    f"{self.channels}-channel Maestro does not have"
                )
        self._grid = GridLimits(
            limits, TARGET_UNITS_PER_US, 1, MAESTRO_TARGET_MAX, "a Maestro target"
        )
        self._limits_us = self._grid.us
        self._plans: dict[tuple, np.ndarray] = {}
        self.clamped = 0

    def frame(self, targets: Mapping[int, float]) -> bytes:
        # Set Multiple Targets per run of consecutive channels (Mini Maestro), else one
        # Set Target per channel [MAESTRO 5.e]: maestro_encode, as the plan says.
        self._refuse_unknown(targets)
        keys = sorted(targets)
        data, clamped = encoded(maestro_encode, target_pulses(targets, keys), self.frame_plan(keys))
        self.clamped += clamped
        return data

    def frame_plan(self, keys: Sequence[int]) -> np.ndarray:
        """:meth:`~biobalance.hardware.bus.ServoBus.frame_plan` for :func:`maestro_encode`: one
        row per channel, ascending: its pulse's index in ``keys``, the device number (-1:
        compact protocol), the channel, its limits [us] and in quarter-us, the command (a Set
        Multiple Targets per run of consecutive channels where :attr:`multiple_targets`, else
        one Set Target each)."""
        self._refuse_unknown(keys)
        memo = (tuple(keys), self.device_number, self.multiple_targets)
        plan = self._plans.get(memo)
        if plan is None:
            where = {k: i for i, k in enumerate(keys)}
            dev = _device(self.device_number)
            rows = []
            for run in consecutive_runs(sorted(keys)):
                multi = self.multiple_targets and len(run) > 1
                for j, ch in enumerate(run):
                    cmd = (len(run) if j == 0 else PLAN_NEXT_TARGET) if multi else PLAN_SET_TARGET
                    lo, hi = self._grid.us[ch]
                    ulo, uhi = self._grid.units[ch]
                    rows.append((where[ch], dev, ch, lo, hi, ulo, uhi, cmd))
            plan = np.array(rows, dtype=float).reshape(len(rows), PLAN_COLUMNS)
            self._plans[memo] = plan
        return plan

    def can_switch_off(self, key: int) -> bool:
        # A target of 0 stops any channel's pulses [MAESTRO 5.e "Set Target"].
        return True

    def off(self, key: int) -> bytes:
        self._refuse_unknown([key])
        return self._write(maestro_off(key, self.device_number))

    @property
    def can_read_position(self) -> bool:
        # Get Position reads servo pulses and analog inputs [MAESTRO 5.e].
        return True

    def read_position(self, channel: int) -> int:
        # Any channel of this Maestro (reading sends no target, so no limits are needed);
        # an input answers its reading, 0-1023, a servo its pulse in quarter-us [MAESTRO 5.e].
        ch = checked_int("channel", channel, 0, self.channels - 1)
        reply = request_reply(
            self.port,
            maestro_get_position(ch, self.device_number),
            f"Get Position of channel {ch}",
        )
        return maestro_decode_position(reply)

    def errors(self) -> int:
        """Get Errors; the Maestro then clears its register [MAESTRO 5.e].

        Returns
        -------
        int
            The error register (bits: :class:`MaestroErrorBits`).
        """
        reply = request_reply(self.port, maestro_get_errors(self.device_number), "Get Errors")
        return maestro_decode_errors(reply)

    def device_errors(self) -> list[str]:
        # Get Errors, named by bit [MAESTRO 4.e]; the read clears the register.
        return maestro_error_names(self.errors())

    def bytes_per_update(self, n_servos: int | None = None) -> int:
        single = 4 if self.device_number is None else 6  # [MAESTRO 5.e "Set Target"]
        total = 0
        for run in consecutive_runs(self._first_keys(n_servos)):
            if self.multiple_targets and len(run) > 1:
                total += single - 1 + 2 * len(run)  # 0x9F, count, first, 2 per target
            else:
                total += single * len(run)
        return total
