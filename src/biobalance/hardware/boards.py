"""A hardware file's ``[[boards]]`` -> the vendor's driver, decoder, numbering and resolution.

The one place that knows which vendor module serves which ``kind`` of board: "maestro" ->
:mod:`biobalance.hardware.pololu.maestro`, "ssc" -> :mod:`biobalance.hardware.pololu.ssc`.
Everything else asks here:

- :func:`make_bus`         the :class:`~biobalance.hardware.bus.ServoBus` for the file's boards
- :func:`make_decoder`     the decoder of what those boards receive (for the emulator)
- :func:`line_key`         the key a driver uses for a board's output
- :func:`protocol_address` the servo number sent on the line for it
- :func:`protocol_value`   the position integer the board's protocol carries for a pulse
- :func:`pulse_step_us`, :func:`pulse_resolution`  the protocols' pulse resolution

Device side: no serial port is opened and nothing of the hardware loop is imported, so the
simulated twin (:mod:`biobalance.sim.twin`) can use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biobalance.config.errors import InputError
from biobalance.hardware.bus import SerialPort, ServoBus, nearest_units
from biobalance.hardware.config import BoardConfig, HardwareConfig
from biobalance.hardware.pololu import maestro, ssc
from biobalance.hardware.pololu.wire import Decoder

__all__ = [
    "PulseResolution",
    "line_key",
    "maestro_device",
    "make_bus",
    "make_decoder",
    "protocol_address",
    "protocol_value",
    "pulse_resolution",
    "pulse_step_us",
    "ssc_board",
]


def maestro_device(board: BoardConfig) -> int | None:
    """The device number a Maestro driver is given.

    Parameters
    ----------
    board : BoardConfig
        A "maestro" board.

    Returns
    -------
    int or None
        None for the compact protocol, else the board's ``device_number`` (Pololu protocol).
    """
    return None if board.protocol == "compact" else board.device_number


def ssc_board(board: BoardConfig) -> ssc.SscBoard:
    """An "ssc" board of the hardware file as the 8-servo controller driver sees it.

    Parameters
    ----------
    board : BoardConfig
        An "ssc" board; its ``first_servo`` is in Pololu-mode numbering (8N).

    Returns
    -------
    SscBoard
        First servo in the board's protocol numbering, 180-degree servo numbers for
        ``minissc_range_deg = 180``, the default Mini SSC convention.
    """
    return ssc.SscBoard(
        board.device_number,
        ssc.ssc_first_servo(board.first_servo, board.protocol),
        board.protocol,
        board.channels,
        wide=board.protocol == "minissc" and board.minissc_range == 180,
    )


def line_key(board: BoardConfig, channel: int) -> int:
    """The key a driver (and the emulator) uses for output ``channel`` of ``board``.

    Parameters
    ----------
    board : BoardConfig
        The servo's board.
    channel : int
        The output on that board.

    Returns
    -------
    int
        Maestro: the channel. 8-servo controller: its servo number, ``first_servo + channel``
        in Pololu mode, ``2 first_servo + channel`` in Mini SSC mode (board setting N answers
        16 N + channel [Pololu 8-servo controller guide, servo numbers]); the 180-degree offset
        is the driver's business.
    """
    if board.kind == "maestro":
        return channel
    return ssc_board(board).first_servo + channel


def protocol_address(board: BoardConfig, channel: int) -> int:
    """The number that selects the servo on the line.

    Parameters
    ----------
    board, channel : BoardConfig, int
        A board of the hardware file and one of its outputs.

    Returns
    -------
    int
        ssc, "pololu": servo number ``first_servo + channel`` (the device byte is the board's
        ``device_number``). ssc, "minissc": the Mini SSC II servo byte ``2 first_servo +
        channel``, + 8 in 180-degree mode. maestro: the channel (with ``device_number`` in the
        Pololu protocol).
    """
    if board.kind == "maestro":
        return channel
    return ssc_board(board).wire_servo(channel)


def protocol_value(board: BoardConfig, pulse_us: float) -> int:
    """The position integer the board's protocol carries for a pulse (Fig. 5's last stage).

    Rounded to the nearest unit, ties to even (Python's ``round``), and clamped into what the
    protocol can carry, as the drivers in :mod:`biobalance.hardware.pololu` round.

    Parameters
    ----------
    board : BoardConfig
        The servo's board.
    pulse_us : float
        Pulse width [us], finite.

    Returns
    -------
    int
        ssc, "pololu": absolute position in 0.5 us units (1500 us -> 3000), 500..5500.
        ssc, "minissc": one byte 0..254, 127 = 1500 us, spanning 500..2500 us in 180-degree
        mode (``minissc_range_deg`` = 180) or 1000..2000 us in 90-degree mode: 127 + 127 *
        (pulse - 1500) / 1000 (or / 500). maestro (either protocol): target in
        quarter-microseconds (1500 us -> 6000), 0..16383.
    """
    if board.kind == "maestro":
        return nearest_units(pulse_us, maestro.TARGET_UNITS_PER_US, 0, maestro.MAESTRO_TARGET_MAX)
    return ssc_board(board).nearest_value(pulse_us)


def pulse_step_us(board: BoardConfig) -> float:
    """The pulse resolution of a board's protocol.

    Parameters
    ----------
    board : BoardConfig
        A board.

    Returns
    -------
    float
        [us]: Maestro 0.25 (quarter-us targets); ssc Pololu mode 0.5; ssc Mini SSC range / 127,
        3.94 (90-degree range) or 7.87 (180-degree range).
    """
    if board.kind == "maestro":
        return maestro.TARGET_STEP_US
    return ssc_board(board).pulse_step_us


@dataclass(frozen=True)
class PulseResolution:
    """Each servo's pulse grid: the pulses its board's protocol can send (the pulse stages'
    ``grid_pulses`` rounds to it, from the servo table's columns).

    Parameters
    ----------
    step_us : numpy.ndarray
        Grid step per servo [us] (:func:`pulse_step_us`).
    origin_us : numpy.ndarray
        A pulse on the grid per servo [us] (0 for the Maestro and Pololu mode, the neutral
        1500 us for Mini SSC).
    """

    step_us: np.ndarray
    origin_us: np.ndarray


def pulse_resolution(hw: HardwareConfig) -> PulseResolution:
    """The pulse grid of every servo, from its board's protocol.

    Parameters
    ----------
    hw : HardwareConfig
        The boards and servos (the servos' order is kept).

    Returns
    -------
    PulseResolution
        Arrays in ``hw.servos`` order.
    """
    steps, origins = [], []
    for s in hw.servos:
        b = hw.board(s.board)
        steps.append(pulse_step_us(b))
        origins.append(0.0 if b.kind == "maestro" else ssc_board(b).pulse_grid_origin_us)
    return PulseResolution(np.array(steps), np.array(origins))


def _one_kind(hw: HardwareConfig) -> str:
    kinds = {b.kind for b in hw.boards}
    if len(kinds) != 1:
        raise InputError("hardware: all boards on one serial line must be of one kind")
    return kinds.pop()


def make_bus(hw: HardwareConfig, port: SerialPort) -> ServoBus:
    """The driver for the hardware file's boards on ``port``, with every servo's limits.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description: boards of one kind on one line.
    port : SerialPort
        The line (a ``serial.Serial``, a dry-run line, a
        :class:`~biobalance.hardware.bus.NullPort`).

    Returns
    -------
    ServoBus
        A :class:`~biobalance.hardware.pololu.maestro.Maestro` or an
        :class:`~biobalance.hardware.pololu.ssc.SscChain`, keyed by :func:`line_key`.
        InputError for boards of two kinds or more than one Maestro.
    """
    kind = _one_kind(hw)
    limits = {line_key(hw.board(s.board), s.channel): (s.min_us, s.max_us) for s in hw.servos}
    if kind == "maestro":
        if len(hw.boards) != 1:
            raise InputError("hardware: one Maestro per serial line is supported")
        b = hw.boards[0]
        return maestro.Maestro(port, maestro_device(b), b.channels, limits=limits)
    return ssc.SscChain(port, [ssc_board(b) for b in hw.boards], limits=limits)


def make_decoder(hw: HardwareConfig) -> Decoder:
    """The decoder of what the hardware file's boards receive (the emulator's ears).

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description; its boards are of one kind (checked by the caller), the
        first one's kind is used.

    Returns
    -------
    Decoder
        Maestro: a :class:`~biobalance.hardware.pololu.maestro.MaestroDecoder` for its device
        number (compact: any) and channel count. ssc: an
        :class:`~biobalance.hardware.pololu.ssc.SscDecoder` for the boards' device IDs.
    """
    if hw.boards[0].kind == "maestro":
        b = hw.boards[0]
        return maestro.MaestroDecoder(maestro_device(b), b.channels)
    return ssc.SscDecoder(tuple({b.device_number for b in hw.boards}))
