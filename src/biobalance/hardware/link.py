"""The hardware loop's glue between a hardware description and the serial line.

- :func:`open_serial`       the configured port via pyserial (bad port -> InputError)
- :class:`DryRunLine`       a stand-in port that prints every byte it is given (``--dry-run``)
- :class:`ServoLink`        one pulse per configured servo -> the boards' bus; slack-and-off
  of the servos that were commanded (and only those)
- :class:`MaestroPots`      the potentiometers on a Maestro's analog inputs
- :class:`AdcPots`          potentiometers on other A/D hardware, over the A/D line
- :func:`angle_source`      the AngleSource a hardware file's potentiometers need
- :class:`UprightPots`      a stand-in AngleSource for dry runs
- :func:`raw_counts_reader` the raw potentiometer counts, for calibration
- :func:`readable_angle_deg` how far from zero every potentiometer reads off its rails
- :func:`angle_reader`      any AngleSource -> the runner's AngleReader: (q [rad], qd [rad/s])

Loop side: the simulated twin must not import this (it uses :mod:`.boards` and :mod:`.budget`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TextIO

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.extras import require
from biobalance.config.params import JOINTS
from biobalance.hardware import boards, pipeline, safety
from biobalance.hardware.bus import BusError, SerialPort, checked_int, write_all
from biobalance.hardware.config import HardwareConfig, PotentiometerConfig
from biobalance.hardware.link_lock import stale_link
from biobalance.hardware.pololu.maestro import REPLY_BYTES, Maestro, maestro_get_position
from biobalance.hardware.pololu.maestro_usb import TIMEOUT_UNIT_S
from biobalance.hardware.pololu.wire import request_reply
from biobalance.hardware.run_options import ServoOutput
from biobalance.hardware.runner import AngleReader
from biobalance.hardware.sensors import AngleSource, VelocityFilter

__all__ = [
    "AdcPots",
    "DryRunLine",
    "MaestroPots",
    "ServoLink",
    "UprightPots",
    "angle_reader",
    "angle_source",
    "open_serial",
    "raw_counts_reader",
    "readable_angle_deg",
]


def open_serial(port: str | None, hw: HardwareConfig):
    """Open the serial port with the hardware file's baud rate and timeouts.

    Parameters
    ----------
    port : str or None
        The device (``/dev/ttyACM0``, a pty symlink); None or "" is refused.
    hw : HardwareConfig
        Gives ``serial.baud`` [bit/s] and ``serial.timeout_s`` [s] (read and write).

    Returns
    -------
    serial.Serial
        The open port, locked for this process (a port another process holds is refused).
        InputError (exit 2) for no port, one in use, an emulator's link whose emulator is
        gone (:func:`biobalance.hardware.link_lock.stale_link`), or one that cannot be opened.
    """
    serial = require("serial", "hardware", "the robot's serial line")

    if not port:
        raise InputError("run: no serial port: give --port or serial.port in the hardware file")
    gone = stale_link(port)
    if gone is not None:  # its pty's name may since be another terminal's: never open it
        raise InputError(
            f"{port}: a link left by an emulator that is no longer running (to {gone}); "
            "start the emulator again or remove the link"
        )
    try:
        # exclusive: a lock on the device (flock), so a second run or calibrate on the same
        # port is refused instead of driving the servos beside the first.
        return serial.Serial(
            port,
            baudrate=hw.serial.baud,
            timeout=hw.serial.timeout_s,
            write_timeout=hw.serial.timeout_s,
            exclusive=True,
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        if "exclusively lock" in str(exc):
            raise InputError(
                f"{port}: in use by another process (another run or calibrate has it "
                "open); stop it first"
            ) from None
        raise InputError(f"{port}: cannot open serial port ({exc})") from None


class DryRunLine(SerialPort):
    """Looks like a serial port; prints the bytes of each write as one hex line.

    Parameters
    ----------
    stream : TextIO
        Where the lines go: ``time [s]  length [B]  hex bytes``.
    """

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.timeout = 0.0
        self.t0 = time.perf_counter()

    def write(self, data: bytes) -> int:
        # one line per write: time since the start, length, the bytes in hex
        t = time.perf_counter() - self.t0
        self.stream.write(f"{t:9.4f} s  {len(data):3d} B  {data.hex(' ')}\n")
        return len(data)

    def read(self, n: int = 1) -> bytes:
        return b""  # nothing ever answers a dry run

    def flush(self) -> None:
        """Flush the stream."""
        self.stream.flush()

    # Closing only flushes: the stream stays open, it is usually stdout.
    close = flush


class ServoLink(ServoOutput):
    """The hardware file's servos, in file order, on their boards' bus.

    Implements the runner's ``ServoOutput``: :meth:`send` one pulse per servo, and
    :meth:`slack_and_off` for the safe stop, which touches only the servos that were
    commanded: a servo never sent a pulse is never powered by the stop.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description (boards of one kind on one line).
    port : SerialPort
        The line.
    settle_s : float, optional
        Time given to the servos to reach their slack pulse before they are switched off [s];
        None (the default): :meth:`settle_time_s`, from the pulses last sent.
    held_timeout_s : float, optional
        The shortest serial timeout the boards hold, read from them (over USB) [s] (0: off);
        None (the default): the file's ``boards.*.serial_timeout_s``.

    Attributes
    ----------
    driver : biobalance.hardware.bus.ServoBus
        The vendor's bus (:func:`biobalance.hardware.boards.make_bus`).
    keys : list of int
        Each servo's key on that bus, in ``hw.servos`` order.
    slack : numpy.ndarray
        Each servo's slack pulse [us] (:func:`biobalance.hardware.safety.slack_pulses`).
    commanded : numpy.ndarray
        Which servos have been sent a pulse (bool, ``hw.servos`` order).
    last_us : numpy.ndarray
        The pulse last sent to each servo [us] (NaN: not known), ``hw.servos`` order.
    waited_s : float or None
        How long the last safe stop waited between the slack pulses and the off [s].
    keepalive_s : float or None
        The longest the safe stop's wait goes without a command [s]: half the shortest
        serial timeout of the boards (in the Maestro's 10 ms units); None where no board
        has one.
    """

    def __init__(
        self,
        hw: HardwareConfig,
        port: SerialPort,
        settle_s: float | None = None,
        held_timeout_s: float | None = None,
    ):
        self.hw = hw
        self.driver = boards.make_bus(hw, port)
        self.keys = [boards.line_key(hw.board(s.board), s.channel) for s in hw.servos]
        self.slack = safety.slack_pulses(hw)
        self.commanded = np.zeros(len(self.keys), dtype=bool)
        self.last_us = np.full(len(self.keys), np.nan)
        self.settle_s = settle_s
        self.waited_s: float | None = None
        # The boards' serial timeouts as a Maestro holds them (10 ms units, 0: off).
        asked = [b.serial_timeout_s for b in hw.boards if b.serial_timeout_s is not None]
        unit = TIMEOUT_UNIT_S
        held = [round(t / unit) * unit for t in ([held_timeout_s] if held_timeout_s else asked)]
        held = [t for t in held if t > 0]
        self.keepalive_s = min(held) / 2 if held else None
        self._compiled = None
        # The vendor's frame encoder (numba) compiles, or loads from its cache, here and not at
        # the loop's first send, where a cold cache stalls the run for seconds: one frame of
        # the slack pulses, encoded and dropped (nothing is written, no clamp is counted).
        clamped = self.driver.clamped
        self.driver.frame(dict(zip(self.keys, (float(v) for v in self.slack), strict=True)))
        self.driver.clamped = clamped

    @property
    def clamped(self) -> int:
        """Pulses the driver clamped into their limits so far (the pipeline clamps first, so
        this stays 0 unless a caller sends pulses outside the limits); the compiled frames'
        included."""
        fast = self._compiled
        return self.driver.clamped + (0 if fast is None else int(fast.counts[-1]))

    def realisation_pulses(self, sig, moment_arms: np.ndarray) -> np.ndarray:
        """:meth:`~biobalance.hardware.run_options.ServoOutput.realisation_pulses` in ``hw.servos``
        order, by the file's ``[control]`` realisation (``sig.tau`` [N m], or ``sig.stretch_filt``
        [m] and R; :func:`biobalance.hardware.pipeline.command_pulses`): :meth:`compiled_step`'s."""
        c = self.hw.control
        return pipeline.command_pulses(
            self.hw, c.realisation, sig, moment_arms, None, c.pretension_m
        )

    def compiled_step(
        self,
        cfg,
        moment_arms: np.ndarray,
        start_us: np.ndarray,
        max_step_us: float | None,
        ramp_commands: int,
        bounds_us: tuple[np.ndarray, np.ndarray] | None,
        n_columns: int,
    ):
        """:meth:`~biobalance.hardware.run_options.ServoOutput.compiled_step`, with this link's
        hardware file, bus and servo keys; its frames go out through :meth:`write_frame`. TypeError
        for a bus without a compiled encoding."""
        from biobalance.hardware.fast_step import CompiledStep

        self._compiled = CompiledStep(
            self.hw,
            self.driver,
            self.keys,
            cfg,
            moment_arms,
            start_us,
            max_step_us,
            ramp_commands,
            bounds_us,
            n_columns,
        )
        return self._compiled

    def write_frame(self, frame) -> None:
        """Send a frame the compiled step encoded (every servo's command).

        Parameters
        ----------
        frame : bytes-like
            The bytes (``CompiledStep.frame[:n]``).
        """
        # Marked before the write: a write that fails half-way may have reached the servos.
        self.commanded[:] = True
        fast = self._compiled  # its pulses are the frame's (CompiledStep.step encodes them)
        self.last_us[:] = np.nan if fast is None else fast.pulses
        write_all(self.driver.port, bytes(frame), self.driver.error)

    def send(self, pulses_us: np.ndarray) -> None:
        """:meth:`~biobalance.hardware.run_options.ServoOutput.send`: ``hw.servos`` order, each
        clamped into its servo's limits."""
        # Marked before the write: a write that fails half-way may have reached the servos.
        self.commanded[:] = True
        self.last_us[:] = pulses_us
        self.driver.set_pulses(dict(zip(self.keys, (float(v) for v in pulses_us), strict=True)))

    def settle_time_s(self, which: np.ndarray) -> float:
        """How long the safe stop waits between the slack pulses and the off [s].

        The slowest of ``which`` from its last pulse to slack
        (:func:`biobalance.hardware.safety.slack_settle_s`), plus the time the slack command's
        bytes take on the line (10 bits a byte at ``serial.baud``): the write returns once
        they are in the port's buffer, not once they are on the wire. ``settle_s``, where
        given, instead.

        Parameters
        ----------
        which : numpy.ndarray of bool
            The servos the stop moves (``hw.servos`` order).

        Returns
        -------
        float
            The wait [s].
        """
        if self.settle_s is not None:
            return self.settle_s
        n = int(np.count_nonzero(which))
        on_the_line = 10.0 * self.driver.bytes_per_update(n) / self.hw.serial.baud
        return safety.slack_settle_s(self.hw, self.last_us, which) + on_the_line

    def device_errors(self) -> list[str] | None:
        """:meth:`~biobalance.hardware.run_options.ServoOutput.device_errors`: the boards'
        (:meth:`~biobalance.hardware.bus.ServoBus.device_errors`); None on a dry run (nothing
        answers)."""
        if isinstance(self.driver.port, DryRunLine):
            return None
        return self.driver.device_errors()

    def limit_wait_s(self, wait_s: float) -> None:
        """:meth:`~biobalance.hardware.run_options.ServoOutput.limit_wait_s`: the servo line's read
        timeout, lowered, never raised (where the potentiometers are on another line, the runner's
        watchdog limits only theirs)."""
        _limit_read_timeout(self.driver.port, wait_s)

    def slack_and_off(self) -> str | None:
        """The commanded servos to their slack pulse, :meth:`settle_time_s` to get there, then
        off where the protocol can.

        Returns
        -------
        str or None
            A note for the stop's reason: servos that could not be switched off (Mini SSC II
            mode has no off command: they stay powered at slack), or None.
        """
        which = [i for i in range(len(self.keys)) if self.commanded[i]]
        if not which:
            return None  # nothing was ever powered: touch nothing
        slack = {self.keys[i]: float(self.slack[i]) for i in which}
        self.driver.set_pulses(slack)
        self.waited_s = self.settle_time_s(self.commanded)
        # A Maestro whose serial timeout ran out during the wait would send its servos home,
        # not to slack [MAESTRO 4.e]: the slack command is sent again every keepalive_s.
        every = self.keepalive_s
        chunks = max(1, math.ceil(self.waited_s / every)) if every else 1
        for i in range(chunks):
            if i:
                try:
                    self.driver.set_pulses(slack)
                except (BusError, OSError):  # only a keepalive: the wait and the off go on
                    pass
            time.sleep(self.waited_s / chunks)
        stay = []
        for i in which:
            if self.driver.can_switch_off(self.keys[i]):
                self.driver.off(self.keys[i])
            else:
                stay.append(self.hw.servos[i].name)
        self.commanded[:] = False
        if stay:
            return (
                f"{len(stay)} servos cannot be switched off (Mini SSC mode has no off "
                f"command): left powered at their slack pulse"
            )
        return None


def _pots(hw: HardwareConfig, source: str | None = "maestro") -> list[PotentiometerConfig]:
    """The ankle, knee and hip potentiometers (one each), optionally all of one source."""
    pots = {p.joint: p for p in hw.potentiometers}
    missing = [j for j in JOINTS if j not in pots]
    if missing:
        raise InputError(f"hardware: no potentiometer for {', '.join(missing)}")
    bad = [p for p in pots.values() if source is not None and p.source != source]
    if bad:
        raise InputError(
            f"hardware: potentiometer source '{bad[0].source}' ({bad[0].joint}) has no reader "
            "built in; the Maestro's analog inputs are, other A/D hardware needs a class with "
            "read_counts() (biobalance.hardware.sensors.AngleSource, docs/hardware.md)"
        )
    return [pots[j] for j in JOINTS]


class _LinePots(AngleSource):
    """An ``AngleSource`` on a serial line (``self.port``): the wait is the line's read timeout."""

    port: SerialPort

    def limit_wait_s(self, wait_s: float) -> None:
        """:meth:`~biobalance.hardware.sensors.AngleSource.limit_wait_s`: the line's read timeout,
        lowered."""
        _limit_read_timeout(self.port, wait_s)


class AdcPots(_LinePots):
    """Potentiometers on other A/D hardware, over the A/D line (an ``AngleSource``).

    The exchange is the emulator's (:class:`biobalance.hardware.emulator.AdcHandler`, ASCII
    lines): request ``r <ch> <ch> <ch>\\n``, reply the readings, decimal, space-separated,
    ``\\n``-terminated. ``biobalance emulate`` serves it on ``<link>.adc``.

    Parameters
    ----------
    hw : HardwareConfig
        Its ankle, knee and hip potentiometers have a source other than "maestro".
    port : SerialPort
        The A/D line.
    """

    #: Longest reply accepted [B]: three 5-digit readings, two spaces, the newline.
    MAX_REPLY_BYTES = 64

    def __init__(self, hw: HardwareConfig, port: SerialPort) -> None:
        self.pots = _pots(hw, source=None)
        if any(p.source == "maestro" for p in self.pots):
            raise InputError("hardware: AdcPots reads A/D potentiometers, not Maestro inputs")
        self.port = port
        self.request = ("r " + " ".join(str(p.channel) for p in self.pots) + "\n").encode()

    def read_counts(self) -> np.ndarray:
        """:meth:`~biobalance.hardware.sensors.AngleSource.read_counts`: one request, one reply
        line; TimeoutError on a missing, short or malformed reply."""
        self.port.write(self.request)
        reply = self.port.read_until(b"\n", self.MAX_REPLY_BYTES)  # or the read timeout
        parts = reply.split()
        if not reply.endswith(b"\n") or len(parts) != len(self.pots):
            # A late reply would answer the next request: drop what is buffered.
            self.port.reset_input_buffer()
            raise TimeoutError(f"A/D line: reply {reply[:20]!r} is not {len(self.pots)} readings")
        try:
            return np.array([float(int(p)) for p in parts])
        except ValueError:
            raise TimeoutError(f"A/D line: reply {reply[:20]!r} is not numbers") from None


def _limit_read_timeout(port: SerialPort, wait_s: float) -> None:
    """Lower ``port``'s read timeout to ``wait_s`` [s] (never raise it; None waits forever).
    Set once: pyserial reconfigures the line on each change."""
    if port.timeout is None or port.timeout > wait_s:
        port.timeout = wait_s


def angle_source(
    hw: HardwareConfig, port: SerialPort | None, adc_port: SerialPort | None
) -> AngleSource:
    """The ``AngleSource`` a hardware file's potentiometers need.

    Parameters
    ----------
    hw : HardwareConfig
        All three potentiometers of one source: "maestro" (read on the servo line) or another
        (read on the A/D line).
    port : SerialPort or None
        The servo line (None: a dry run, the robot assumed upright).
    adc_port : SerialPort or None
        The A/D line, for non-Maestro sources (InputError if needed and missing).

    Returns
    -------
    AngleSource
        :class:`MaestroPots`, :class:`AdcPots` or, for a dry run, :class:`UprightPots`.
    """
    pots = _pots(hw, source=None)
    if port is None:
        return UprightPots(hw)
    sources = {p.source for p in pots}
    if sources == {"maestro"}:
        return MaestroPots(hw, port)
    if "maestro" in sources:
        raise InputError("hardware: the potentiometers mix Maestro inputs and other A/D hardware")
    if adc_port is None:
        raise InputError(
            f"run: the potentiometers are on A/D hardware (source '{pots[0].source}'): give "
            "--adc-port (docs/hardware.md, 'Read the potentiometers through other A/D hardware')"
        )
    return AdcPots(hw, adc_port)


class MaestroPots(_LinePots):
    """The potentiometers on a Maestro's analog inputs, as an ``AngleSource``.

    Parameters
    ----------
    hw : HardwareConfig
        Its ankle, knee and hip potentiometers all have source "maestro".
    port : SerialPort
        The Maestro's line.
    """

    def __init__(self, hw: HardwareConfig, port: SerialPort) -> None:
        self.pots = _pots(hw)
        b = next(b for b in hw.boards if b.kind == "maestro")
        # A driver for reads only: no servo limits, it never sends a target.
        self.maestro = Maestro(port, boards.maestro_device(b), b.channels, limits={})
        for p in self.pots:  # refused here, not in the loop
            checked_int("potentiometer channel", p.channel, 0, b.channels - 1)
        # The three Get Position requests in one write, the three replies in one read: one
        # round trip a sample instead of three (the Maestro answers in order [MAESTRO 5.e]).
        self.request = b"".join(
            maestro_get_position(p.channel, boards.maestro_device(b)) for p in self.pots
        )
        self.port = port

    def read_counts(self) -> np.ndarray:
        """:meth:`~biobalance.hardware.sensors.AngleSource.read_counts`: Get Position of each
        potentiometer's channel (one request, one reply), 0-1023; PololuTimeoutError (a
        TimeoutError) on a missing or short reply."""
        n = REPLY_BYTES * len(self.pots)
        reply = request_reply(self.port, self.request, "Get Position of the potentiometers", n)
        return np.array([float(reply[i] | (reply[i + 1] << 8)) for i in range(0, n, REPLY_BYTES)])


class UprightPots(AngleSource):
    """A stand-in ``AngleSource`` for dry runs: every joint reads its zero (no reply to wait
    for: :meth:`limit_wait_s` does nothing).

    Parameters
    ----------
    hw : HardwareConfig
        Gives each potentiometer's ``counts_at_zero``.
    """

    def __init__(self, hw: HardwareConfig) -> None:
        self.counts = np.array([p.counts_at_zero for p in _pots(hw, source=None)])

    def read_counts(self) -> np.ndarray:
        """:meth:`~biobalance.hardware.sensors.AngleSource.read_counts`: the zero readings (each
        ``counts_at_zero``)."""
        return self.counts.copy()


def readable_angle_deg(hw: HardwareConfig) -> float:
    """The largest joint angle every potentiometer reads off its rails, either way [deg].

    A joint limit must lie inside it: past it the reading is at a rail (a fault of its own).

    Parameters
    ----------
    hw : HardwareConfig
        Gives each potentiometer's calibration and full scale.

    Returns
    -------
    float
        min over the potentiometers of the angle from zero to the nearer rail [deg].
    """
    return min(
        min(p.counts_at_zero, p.full_scale - p.counts_at_zero) * p.deg_per_count
        for p in _pots(hw, source=None)
    )


def raw_counts_reader(hw: HardwareConfig, port: SerialPort) -> Callable[[], dict[str, float]]:
    """A reader of the raw potentiometer counts on a Maestro, for calibration.

    Parameters
    ----------
    hw : HardwareConfig
        Its potentiometers have source "maestro".
    port : SerialPort
        The Maestro's line.

    Returns
    -------
    callable
        () -> {joint: counts}.
    """
    source = MaestroPots(hw, port)
    return lambda: dict(zip(JOINTS, source.read_counts(), strict=True))


def angle_reader(hw: HardwareConfig, source: AngleSource, period_s: float) -> AngleReader:
    """Joint angles and velocities from any ``AngleSource``, in the paper's convention.

    A reading at either end of its converter's range (0 or the potentiometer's full scale:
    1023 for a Maestro input, its ``counts_max`` for other A/D hardware) means a broken
    wire or a pot past its travel: it raises TimeoutError like a missing reply, so the
    watchdog handles both.

    Parameters
    ----------
    hw : HardwareConfig
        Gives each potentiometer's calibration.
    source : AngleSource
        Raw readings, ankle, knee, hip; the reader's ``limit_wait_s`` is the source's (this
        module's readers on a line lower its read timeout; AngleSource's default leaves the
        wait alone).
    period_s : float
        Sample period [s], for the velocity filter.

    Returns
    -------
    biobalance.hardware.runner.AngleReader
        ``read()`` -> (q [rad], qd [rad/s]), each (3,); ``limit_wait_s(wait_s)`` lowers the
        source's wait for a reply to ``wait_s`` [s] (the runner's watchdog).
    """
    pots = _pots(hw, source=None)
    zero = np.array([p.counts_at_zero for p in pots])
    scale = np.radians([p.sign * p.deg_per_count for p in pots])
    full = np.array([float(p.full_scale) for p in pots])
    velocity = VelocityFilter.of(period_s, hw.control)

    def read() -> tuple[np.ndarray, np.ndarray]:
        counts = source.read_counts()
        at_rail = (counts <= 0) | (counts >= full)
        if at_rail.any():
            j = int(np.argmax(at_rail))
            raise TimeoutError(f"{JOINTS[j]} potentiometer reads {counts[j]:g} (at a rail)")
        q = (counts - zero) * scale
        return velocity.estimate(q)

    return AngleReader(read, source.limit_wait_s)
