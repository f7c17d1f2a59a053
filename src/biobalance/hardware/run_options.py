"""What a hardware run is given and what it gives back: options, report, the servo output.

:class:`RunOptions` (duration, the paper's 1000 Hz sample rate [paper 3.1], command rate,
joint limit, watchdog, step limit, bumpless ramp), :class:`RunReport` (why it stopped, the
loop's timing, written to ``timing.json``), and :class:`ServoOutput`, the protocol of where
the pulses go (:class:`biobalance.hardware.link.ServoLink` or a test's recorder). The loop
itself is :class:`biobalance.hardware.runner.Runner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from biobalance.hardware.bus import DEVICE_CHECK_S

if TYPE_CHECKING:
    from biobalance.control.controller import Signals
    from biobalance.hardware.fast_step import CompiledStep

__all__ = [
    "MAX_DURATION_S",
    "MAX_RATE_HZ",
    "WATCHDOG_RANGE_S",
    "RunOptions",
    "RunReport",
    "ServoOutput",
    "option_problems",
]


#: The sensor watchdog's allowed range [s]: at least a millisecond (one sample at the paper's
#: 1000 Hz), at most half a second (a fall of the robot takes about that long: a watchdog
#: beyond it no longer protects anything).
WATCHDOG_RANGE_S = (1e-3, 0.5)
#: [estimate] The longest run [s]: the loop keeps two floats a sample for its timing report
#: (~64 B), 230 MB an hour at 1000 Hz.
MAX_DURATION_S = 3600.0
#: [estimate] The highest sample rate [Hz] the loop is asked to keep (10x the paper's).
MAX_RATE_HZ = 10_000.0


def option_problems(
    duration_s: float, rate_hz: float, command_rate_hz: float | None, watchdog_s: float
) -> list[str]:
    """What is wrong with a run's timing options, one phrase each (empty: nothing).

    Parameters
    ----------
    duration_s : float
        Run length [s]: finite, in (0, :data:`MAX_DURATION_S`].
    rate_hz : float
        Sample rate [Hz]: finite, in (0, :data:`MAX_RATE_HZ`].
    command_rate_hz : float or None
        Servo command rate [Hz]: finite, positive (None: every sample).
    watchdog_s : float
        Sensor watchdog [s]: in :data:`WATCHDOG_RANGE_S`.

    Returns
    -------
    list of str
        One phrase per problem, naming the option's value and its range.
    """
    out = []
    if not (math.isfinite(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        out.append(f"duration {duration_s:g} s is not in (0, {MAX_DURATION_S:g}] s")
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        out.append(f"rate {rate_hz:g} Hz is not in (0, {MAX_RATE_HZ:g}] Hz")
    if command_rate_hz is not None and not (
        math.isfinite(command_rate_hz) and 0 < command_rate_hz <= MAX_RATE_HZ
    ):
        out.append(f"command rate {command_rate_hz:g} Hz is not in (0, {MAX_RATE_HZ:g}] Hz")
    lo, hi = WATCHDOG_RANGE_S
    if not (math.isfinite(watchdog_s) and lo <= watchdog_s <= hi):
        out.append(f"watchdog {1e3 * watchdog_s:g} ms is not in {1e3 * lo:g}-{1e3 * hi:g} ms")
    return out


class ServoOutput(Protocol):
    """Where servo pulses go: the robot's servos (:class:`biobalance.hardware.link.ServoLink`)
    or a recorder in a test.

    An output derives from this class; what it does not give has the default below (a
    test's recorder: no realisation of its own, no compiled step, no wait).

    Attributes
    ----------
    waited_s : float or None
        How long the last safe stop waited between the slack pulses and the off [s] (None:
        no stop yet, or an output that does not wait); ``timing.json``'s
        ``extra.slack_wait_s``.
    """

    waited_s: float | None = None

    def send(self, pulses_us: np.ndarray) -> None:
        """Command the servos.

        Parameters
        ----------
        pulses_us : numpy.ndarray
            One pulse [us] per configured servo.
        """
        ...

    def slack_and_off(self) -> str | None:
        """Every commanded servo to its slack pulse, a wait for the slowest to get there
        (:func:`biobalance.hardware.safety.slack_settle_s`, from the pulses it was last sent),
        then off where it can be.

        Returns
        -------
        str or None
            A note for the stop's reason (servos it could not switch off), or None.
        """
        ...

    def device_errors(self) -> list[str] | None:
        """The servo controller's error register, read and cleared: the runner reads it
        before the run (what an idle controller gathered), during it and after the safe stop
        (what happened in the run: a Maestro that flags an error also sends its servos home
        [MAESTRO 4.e]).

        Returns
        -------
        list of str or None
            The names of the errors it held (empty: none). None by default: no register.
        """
        return None

    def limit_wait_s(self, wait_s: float) -> None:
        """Wait at most ``wait_s`` [s] for a reply from now on: the runner's watchdog, before it
        reads the error register during the run (by default: an output that waits for none).

        Parameters
        ----------
        wait_s : float
            The longest wait [s].
        """

    def realisation_pulses(self, sig: Signals, moment_arms: np.ndarray) -> np.ndarray:
        """One controller sample -> one pulse per servo by the output's own hardware file
        (the runner's pulses when it is given no ``to_pulses``).

        Parameters
        ----------
        sig : Signals
            The controller's sample.
        moment_arms : numpy.ndarray, shape (6, 3)
            The muscle model's moment arms R [m].

        Returns
        -------
        numpy.ndarray
            One pulse per servo [us]. By default a TypeError: an output without a hardware
            file needs the runner's ``to_pulses``.
        """
        raise TypeError(f"{type(self).__name__} has no realisation of its own: give to_pulses")

    def compiled_step(
        self,
        cfg: Any,
        moment_arms: np.ndarray,
        start_us: np.ndarray,
        max_step_us: float | None,
        ramp_commands: int,
        bounds_us: tuple[np.ndarray, np.ndarray] | None,
        n_columns: int,
    ) -> CompiledStep | None:
        """The runner's compiled step for this output (the realisation's stages and the
        frame's encoding in one compiled function).

        Parameters
        ----------
        cfg, moment_arms, start_us, max_step_us, ramp_commands, bounds_us, n_columns
            As for :class:`~biobalance.hardware.fast_step.CompiledStep`.

        Returns
        -------
        CompiledStep or None
            None by default: no compiled encoding, the runner's Python path runs.
        """
        return None


@dataclass
class RunOptions:
    """How long, how fast and how safely to run.

    Parameters
    ----------
    duration_s : float
        Run length [s] of wall time (a stalled loop runs fewer samples, not longer).
    rate_hz : float
        Sample rate [Hz] (the paper's 1000 Hz, Section 3.1).
    command_rate_hz : float, optional
        Servo command rate [Hz]; None: a command every sample.
    joint_limit_deg : float
        Stop when a joint passes this angle [deg].
    watchdog_s : float
        Stop after this long without a good sensor reading [s], on the wall clock: judged
        after each read, so a read that fails or comes late counts at once
        (:data:`WATCHDOG_RANGE_S`).
    flush_every : int
        Rows between log flushes.
    max_step_us : float, optional
        Per-command step limit [us] (the hardware file's ``safety.max_step_us``); None: none.
    start_ramp_s : float
        Bumpless start: ramp from the posture's pulses over this long [s]; 0: no ramp.
    realtime : bool
        Garbage collector off during the loop (``--realtime``; the objects that exist are
        frozen in any case).
    compiled : bool
        Use the output's compiled step (``ServoLink.compiled_step``, hardware/fast_step.py)
        where it gives the same pulses as ``to_pulses``; False: always the Python path.
    max_overrun_fraction : float
        The run stops (a fault, never "completed") once more than this fraction of its wall
        time is lost to late samples: a sample that starts over a period late moves the
        schedule on by its lateness (the loop re-anchors rather than bursts), and the sum of
        those latenesses over the time since the first sample is judged against this, from the
        first second on. One stall of 50 ms costs as much as fifty samples a period late.
    device_check_s : float
        Read the servo controller's error register this often during the run [s]
        (:data:`~biobalance.hardware.bus.DEVICE_CHECK_S`), where the read before the run was
        answered; an error it names stops the run. 0: only before the run and after the stop.

    Raises
    ------
    ValueError
        A value outside its range (:data:`WATCHDOG_RANGE_S`, :data:`MAX_DURATION_S`, finite
        and positive rates and limits); the CLI says the same with the option's name first.
    """

    duration_s: float
    rate_hz: float = 1000.0
    command_rate_hz: float | None = None  # None: a command every sample
    joint_limit_deg: float = 30.0  # [estimate] well inside the 45 deg "fallen" angle
    watchdog_s: float = 0.05  # [estimate] 50 samples without a good reading
    flush_every: int = 100
    max_step_us: float | None = None
    start_ramp_s: float = 0.0
    realtime: bool = False
    compiled: bool = True
    # [estimate] a loop that loses a tenth of its time (100 ms a second) to stalls is broken
    max_overrun_fraction: float = 0.1
    device_check_s: float = DEVICE_CHECK_S

    def __post_init__(self) -> None:
        problems = option_problems(
            self.duration_s, self.rate_hz, self.command_rate_hz, self.watchdog_s
        )
        if not (math.isfinite(self.joint_limit_deg) and 0 < self.joint_limit_deg <= 90):
            problems.append(f"joint_limit_deg {self.joint_limit_deg:g} is not in (0, 90] deg")
        if not 0 <= self.max_overrun_fraction <= 1:
            problems.append(f"max_overrun_fraction {self.max_overrun_fraction:g} is not in [0, 1]")
        if not (math.isfinite(self.device_check_s) and self.device_check_s >= 0):
            problems.append(f"device_check_s {self.device_check_s:g} must be finite and >= 0")
        if problems:
            raise ValueError("RunOptions: " + "; ".join(problems))

    @property
    def command_every(self) -> int:
        """Samples per command: the smallest whole number that keeps the command rate at or
        below ``command_rate_hz`` (rounding up, so a rate that fits the line still fits)."""
        if self.command_rate_hz is None:
            return 1
        return max(1, math.ceil(self.rate_hz / self.command_rate_hz - 1e-9))


@dataclass
class RunReport:
    """How a run went: why it stopped and the loop's timing (``timing.json``).

    Parameters
    ----------
    reason : str
        "completed" or why it stopped.
    samples : int
        Samples logged.
    period_p50_ms, period_p99_ms, period_max_ms : float
        Sample period statistics [ms].
    overruns : int
        Samples that started more than a period late (each moved the schedule on).
    step_p50_us, step_p99_us : float
        Step time, sensors in to commands out [us].
    clamped_pulses : int
        Pulses the pipeline held at a limit (commands x servos).
    step_limited_pulses : int
        Pulses the per-command step limit held back.
    extra : dict
        More measurements (``stop_latency_ms``, ``overrun_lost_s``: the time the late
        samples moved the schedule on [s], ``slack_wait_s``: how long the safe stop waited
        between the slack pulses and the off [s], where the output says).
    """

    reason: str  # "completed" or why it stopped
    samples: int
    period_p50_ms: float
    period_p99_ms: float
    period_max_ms: float
    overruns: int
    step_p50_us: float
    step_p99_us: float
    clamped_pulses: int = 0
    step_limited_pulses: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the run completed."""
        return self.reason == "completed"
