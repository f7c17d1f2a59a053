"""What a Maestro receives, decoded incrementally: compact, Pololu (0xAA) and Mini SSC packets.

:class:`MaestroDecoder` turns a byte stream into :class:`~biobalance.hardware.pololu.wire.
Command` objects as the board would read it [MAESTRO 5.c, 5.e]: Pololu packets only for its
own device number, a command byte interrupting a packet counted as an error. It is the
emulator's ears (:mod:`biobalance.hardware.emulator`) and the tests' reference.
"""

from __future__ import annotations

from collections.abc import Container

from biobalance.hardware.bus import checked_int
from biobalance.hardware.pololu.maestro.commands import (
    MAESTRO_DATA_BYTES,
    MAESTRO_GET_ERRORS,
    MAESTRO_GET_MOVING_STATE,
    MAESTRO_GET_POSITION,
    MAESTRO_GET_SCRIPT_STATUS,
    MAESTRO_GO_HOME,
    MAESTRO_MINISSC_NEUTRAL_US,
    MAESTRO_MINISSC_RANGE_US,
    MAESTRO_RESTART_SCRIPT,
    MAESTRO_RESTART_SCRIPT_PARAM,
    MAESTRO_SET_ACCELERATION,
    MAESTRO_SET_MULTIPLE_TARGETS,
    MAESTRO_SET_PWM,
    MAESTRO_SET_SPEED,
    MAESTRO_SET_TARGET,
    MAESTRO_STOP_SCRIPT,
    TARGET_UNITS_PER_US,
)
from biobalance.hardware.pololu.minissc import MINISSC_MAX_VALUE
from biobalance.hardware.pololu.wire import (
    POLOLU_PROTOCOL_START,
    ST_DATA,
    ST_POLOLU_COMMAND,
    ST_POLOLU_DEVICE,
    Command,
    Decoder,
)

__all__ = [
    "MaestroDecoder",
]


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
        self.device_number = (
            None if device_number is None else checked_int("device number", device_number, 0, 127)
        )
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

        if cmd == MAESTRO_SET_TARGET:
            ch, target = d[0], d[1] | (d[2] << 7)
            if not self._channel_ok(ch):
                return self._drop()
            self._done(out, [_target(proto, dev, ch, target)])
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
            ch = d[0]
            if not self._channel_ok(ch):
                return self._drop()
            kind = "set_speed" if cmd == MAESTRO_SET_SPEED else "set_acceleration"
            self._done(out, [mk(kind, channel=ch, raw=d[1] | (d[2] << 7))])
        elif cmd == MAESTRO_SET_PWM:
            self._done(out, [mk("set_pwm", values=(d[0] | (d[1] << 7), d[2] | (d[3] << 7)))])
        elif cmd == MAESTRO_GET_POSITION:
            if not self._channel_ok(d[0]):
                return self._drop()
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


def _target(proto: str, dev: int | None, ch: int, target: int) -> Command:
    if target == 0:
        return Command("set_off", proto, dev, ch, 0.0, 0)
    return Command("set_target", proto, dev, ch, target / TARGET_UNITS_PER_US, target)
