"""The serial budget: can the line carry the commands at the rate asked for?

A UART sends 10 bits per byte (start, 8 data, stop). Per controller update the runner sends
``bytes_out`` (servo targets, plus position requests when the sensors share the line) and
receives ``bytes_in``; the line is full duplex, so the busier direction sets the limit:

    max_rate_hz = baud / (10 * max(bytes_out, bytes_in))

Hobby servos also only take a new pulse every ~20 ms (their update rate), so commands faster
than that are wasted; the budget reports both. A Maestro's error register is read every
:data:`~biobalance.hardware.bus.DEVICE_CHECK_S` of a run, and that traffic counts too.

:func:`budget` counts the bytes with the vendor's own driver (:func:`boards.make_bus` on a
port that only counts), so the budget and the wire cannot disagree. Device side: nothing of
the hardware loop is imported, so the simulated twin can use it.
"""

from __future__ import annotations

from dataclasses import dataclass

from biobalance.hardware import boards
from biobalance.hardware.bus import BITS_PER_BYTE, DEVICE_CHECK_S, NullPort
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pololu import maestro

__all__ = ["Budget", "budget"]


@dataclass(frozen=True)
class Budget:
    """Bytes on one serial line per command update and per sensor sample.

    Parameters
    ----------
    baud : int
        Line speed [bit/s].
    bytes_out, bytes_in : int
        Bytes sent / received per command update [B].
    sample_bytes_out, sample_bytes_in : int
        Bytes sent / received per sample (sensor requests at the sample rate) [B].
    servo_update_hz : float
        How often the servos take a new pulse [Hz].
    check_bytes_out, check_bytes_in : int
        Bytes sent / received per read of the controller's error register, one every
        :data:`~biobalance.hardware.bus.DEVICE_CHECK_S` [B] (0: a controller without one).
    """

    baud: int
    bytes_out: int  # per command update
    bytes_in: int  # per command update
    sample_bytes_out: int  # per sample (sensor requests sent at the sample rate)
    sample_bytes_in: int
    servo_update_hz: float
    check_bytes_out: int = 0  # per error-register read, one every DEVICE_CHECK_S
    check_bytes_in: int = 0

    def _steady(self, sample_hz: float) -> tuple[float, float]:
        """Bytes a second out and in besides the commands: sensor requests and replies at
        ``sample_hz``, the error register's reads."""
        return (
            self.sample_bytes_out * sample_hz + self.check_bytes_out / DEVICE_CHECK_S,
            self.sample_bytes_in * sample_hz + self.check_bytes_in / DEVICE_CHECK_S,
        )

    def load(self, sample_hz: float, command_hz: float) -> float:
        """Fraction of the line's capacity used, busier direction.

        Parameters
        ----------
        sample_hz : float
            Sensor sample rate [Hz].
        command_hz : float
            Servo command rate [Hz].

        Returns
        -------
        float
            Above 1 the line cannot keep up.
        """
        steady_out, steady_in = self._steady(sample_hz)
        out = self.bytes_out * command_hz + steady_out
        inn = self.bytes_in * command_hz + steady_in
        return BITS_PER_BYTE * max(out, inn) / self.baud

    def max_command_hz(self, sample_hz: float) -> float:
        """The highest command rate that fits beside the sensor traffic.

        Parameters
        ----------
        sample_hz : float
            Sensor sample rate [Hz].

        Returns
        -------
        float
            [Hz]; 0 if the sensors alone fill the line, inf if commands cost nothing.
        """
        steady_out, steady_in = self._steady(sample_hz)
        spare_out = self.baud / BITS_PER_BYTE - steady_out
        spare_in = self.baud / BITS_PER_BYTE - steady_in
        limits = [
            s / b for s, b in ((spare_out, self.bytes_out), (spare_in, self.bytes_in)) if b > 0
        ]
        return max(0.0, min(limits)) if limits else float("inf")

    def describe(self, sample_hz: float, command_hz: float) -> str:
        """One line for the user: bytes, load and the highest feasible command rate.

        Parameters
        ----------
        sample_hz, command_hz : float
            The rates to describe [Hz], as for :meth:`load`.

        Returns
        -------
        str
            The description.
        """
        check = ""
        if self.check_bytes_out or self.check_bytes_in:
            check = (
                f", {self.check_bytes_out} B out + {self.check_bytes_in} B in per read of "
                f"the error register every {DEVICE_CHECK_S:g} s"
            )
        return (
            f"{self.bytes_out} B out per command update, {self.sample_bytes_out} B out + "
            f"{self.sample_bytes_in} B in per sample{check}, at {self.baud} baud: "
            f"{100 * self.load(sample_hz, command_hz):.0f} % of the line at "
            f"{sample_hz:g} Hz sampling / {command_hz:g} Hz commands; highest feasible "
            f"command rate {self.max_command_hz(sample_hz):.0f} Hz; the servos themselves "
            f"update at {self.servo_update_hz:g} Hz"
        )


def budget(hw: HardwareConfig) -> Budget:
    """The line's budget for a hardware description: every servo updated, pots read.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description.

    Returns
    -------
    Budget
        Bytes per command update as the vendor driver sends them (all servos); per sample,
        one Get Position request per Maestro potentiometer as the encoder frames it for its
        board's protocol (compact 2 B, Pololu protocol 4 B) and its 2-byte reply; on a
        Maestro, one Get Errors (compact 1 B, Pololu protocol 3 B) and its 2-byte reply every
        :data:`~biobalance.hardware.bus.DEVICE_CHECK_S`. InputError for boards a driver
        cannot serve.
    """
    bus_bytes = boards.make_bus(hw, NullPort()).bytes_per_update(len(hw.servos))
    n_pots = sum(p.source == "maestro" for p in hw.potentiometers)
    maestros = [b for b in hw.boards if b.kind == "maestro"]
    device = boards.maestro_device(maestros[0]) if maestros else None
    request = len(maestro.maestro_get_position(0, device)) if n_pots else 0
    return Budget(
        baud=hw.serial.baud,
        bytes_out=bus_bytes,
        bytes_in=0,
        sample_bytes_out=request * n_pots,
        sample_bytes_in=maestro.REPLY_BYTES * n_pots,
        servo_update_hz=hw.servo_model.update_rate_hz,
        check_bytes_out=len(maestro.maestro_get_errors(device)) if maestros else 0,
        check_bytes_in=maestro.REPLY_BYTES if maestros else 0,
    )
