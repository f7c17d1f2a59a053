"""The Maestro driver: :class:`Maestro`, a :class:`~biobalance.hardware.bus.ServoBus` on a port.

It frames targets with Set Multiple Targets for runs of consecutive channels on the Mini
Maestros (one Set Target each otherwise), switches a channel off with a target of 0, reads
positions (the analog inputs' 10-bit readings) and the error register, and counts the bytes
one update takes for the serial budget [MAESTRO 5.e].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from biobalance.hardware.bus import GridLimits, SerialPort, ServoBus, checked_int
from biobalance.hardware.pololu.maestro.commands import (
    MAESTRO_TARGET_MAX,
    TARGET_UNITS_PER_US,
    maestro_decode_errors,
    maestro_decode_position,
    maestro_get_errors,
    maestro_get_position,
    maestro_off,
    maestro_set_multiple_targets,
    maestro_set_target,
)
from biobalance.hardware.pololu.wire import PololuError, request_reply

__all__ = [
    "Maestro",
    "consecutive_runs",
]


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
        self.device_number = (
            None if device_number is None else checked_int("device number", device_number, 0, 127)
        )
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
        self.clamped = 0

    def frame(self, targets: Mapping[int, float]) -> bytes:
        # Set Multiple Targets per run of consecutive channels (Mini Maestro), else one
        # Set Target per channel [MAESTRO 5.e].
        self._refuse_unknown(targets)
        units: dict[int, int] = {}
        clamped = 0
        for ch, pulse in targets.items():
            units[ch], c = self._grid.to_units(ch, pulse)
            clamped += c
        out = bytearray()
        dev = self.device_number
        per_us = TARGET_UNITS_PER_US
        for run in consecutive_runs(sorted(units)):
            if self.multiple_targets and len(run) > 1:
                out += maestro_set_multiple_targets(run[0], [units[c] / per_us for c in run], dev)
            else:
                for c in run:
                    out += maestro_set_target(c, units[c] / per_us, dev)
        self.clamped += clamped
        return bytes(out)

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

    def bytes_per_update(self, n_servos: int | None = None) -> int:
        single = 4 if self.device_number is None else 6  # [MAESTRO 5.e "Set Target"]
        total = 0
        for run in consecutive_runs(self._first_keys(n_servos)):
            if self.multiple_targets and len(run) > 1:
                total += single - 1 + 2 * len(run)  # 0x9F, count, first, 2 per target
            else:
                total += single * len(run)
        return total
