"""The Maestro's command bytes, constants and byte-exact encoders [MAESTRO 5.c, 5.e, 5.f].

The command bytes of the compact protocol (a Pololu-protocol packet is ``0xAA, device,
command & 0x7F, data...``), the data bytes each takes, target units (quarter-microseconds),
the analog inputs' range, the error register's bits [MAESTRO 4.e], and the encoders of
Set Target, Set Multiple Targets, Set Speed, Get Position and Get Errors with the decoders of
their two-byte replies.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence

from biobalance.hardware.bus import checked_int, pulse_units
from biobalance.hardware.pololu.wire import POLOLU_PROTOCOL_START, lo7_hi7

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
    "REPLY_BYTES",
    "TARGET_STEP_US",
    "TARGET_UNITS_PER_US",
    "MaestroErrorBits",
    "maestro_decode_errors",
    "maestro_decode_position",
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


def _frame(command: int, data: Iterable[int], device: int | None) -> bytes:
    """A compact packet, or with a device number a Pololu-protocol packet [MAESTRO 5.c]."""
    if device is None:
        return bytes((command, *data))
    d = checked_int("device number", device, 0, 127)
    return bytes((POLOLU_PROTOCOL_START, d, command & 0x7F, *data))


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
    return _frame(
        MAESTRO_SET_TARGET, (_channel(channel), *lo7_hi7(maestro_target_units(pulse_us))), device
    )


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
    data = [n, first]
    for p in pulses:
        data.extend(lo7_hi7(maestro_target_units(p)))
    return _frame(MAESTRO_SET_MULTIPLE_TARGETS, data, device)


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
