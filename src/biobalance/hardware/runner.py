"""The hardware loop: the simulation's controller, driving real servos at a fixed rate.

Each sample (default 1000 Hz, paper Section 3.1):

    read potentiometers -> q (calibrated), qd (filtered difference)       sensors.py
    safety: joint limits, sensor watchdog, stop requests
    controller_step(q, qd) -> tau           the SAME code as the simulation (controller.py)
    every command period: Signals -> servo pulses, by the hardware file's
                          realisation (torque: Fig. 5; equilibrium: s_f)   pipeline/
                          -> bytes on the serial line            link.py, bus.py, pololu/
    log the row (trajectory.log_row + pulses, timing); wait for the next sample

With the torque realisation the muscle model runs inside this loop (the controller's output
is a torque); see docs/model.md for what that means for the paper's muscle damping. With the
equilibrium realisation the springs are the muscles and only the command s_f is sampled.

Lifecycle (the states and transitions of ros2_control's hardware components):

    unconfigured --configure()--> inactive --activate()--> active --deactivate()--> stopped

- :meth:`Runner.configure` opens the log, loads the compiled controller, proves the sensors
  answer and reads the posture the first commands ramp from (bumpless start);
- :meth:`Runner.activate` reads (clears) the servo controller's error register
  (``ServoOutput.device_errors``), then runs the fixed-rate loop until the duration is over
  or a fault, reading the register again every ``RunOptions.device_check_s`` where that first
  read was answered (an error it names is a fault);
- :meth:`Runner.deactivate` (= :meth:`Runner.safe_stop`) is the one way out, for every fault
  and for a completed run: the servos that were commanded go to their slack position (from
  their ``slack_angle_deg``, ``safety.slack_pulses``), get the time the slowest needs to get
  there from its last pulse (``safety.slack_settle_s``) and are switched off where the
  protocol can (``ServoOutput.slack_and_off``); then the log is flushed and closed. It runs
  once (a second call returns the first's reason) and with the run's signal handlers still
  installed, so a second Ctrl-C or SIGTERM during the hold only records a request: it cannot
  interrupt the stop or print a traceback. The error register is read again once the servos
  are off and the log closed, and an error it holds is named in the reason: the run did not
  complete as logged.

``--duration`` is wall time: a stalled loop runs fewer samples, never a longer run. The sensor
watchdog judges each reading on the wall clock after its read, so a read that fails or comes
late counts at once; the loop's :class:`AngleReader` is told the watchdog
(:meth:`AngleReader.limit_wait_s`), and one on a line (``link.AdcPots``, ``link.MaestroPots``)
waits for a reply no longer than it, so a lost reply is seen at the watchdog, not at the
line's longer timeout. A loop that loses more than ``max_overrun_fraction`` of its wall time
to late samples (the time each one moved the schedule on) stops as a timing fault, never
"completed".

Joint limit, watchdog, timing, Ctrl-C, SIGTERM, a serial error, a lost port, a log that cannot
be written (disk full) are all "faults" (non-zero exit). Rows already logged are on disk, whole:
the log is written every ``flush_every`` rows, and a write that fails is cut back to the last
complete row. A ``timing.json`` that cannot be written is said in the reason.

What the loop reads the joints from is an :class:`AngleReader`
(``link.angle_reader``'s, or ``AngleReader(read)`` for a read function). What the loop is given
and gives back (:class:`RunOptions`, :class:`RunReport`, the
:class:`ServoOutput` protocol) is in
:mod:`biobalance.hardware.run_options`; its log (:class:`CsvLog`, :class:`LogWriteError`) in
:mod:`biobalance.hardware.run_log`; their names are importable from this module too.
"""

from __future__ import annotations

import gc
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.control.controller import (
    Signals,
    configure,
    controller_step,
    initial_state,
    new_signals,
)
from biobalance.hardware.bus import BusError
from biobalance.hardware.run_log import CsvLog, LogWriteError
from biobalance.hardware.run_options import RunOptions, RunReport, ServoOutput
from biobalance.hardware.safety import CommandShaper
from biobalance.io.atomic import atomic_write
from biobalance.trajectory import COLUMNS, log_row

if TYPE_CHECKING:
    from biobalance.hardware.fast_step import CompiledStep

__all__ = [
    "IDLE_MARGIN_S",
    "AngleReader",
    "CsvLog",
    "FaultError",
    "LogWriteError",
    "RunOptions",
    "RunReport",
    "Runner",
    "ServoOutput",
    "fault_reason",
    "wait_until",
]


#: [estimate] Idle-time work (formatting log rows, ~20 us each) stops this long before the
#: next sample's deadline: wait_until's spin (0.3 ms) plus one row's worth of margin.
IDLE_MARGIN_S = 4e-4


try:  # a vanished pty or USB port can surface as termios.error, which is not an OSError
    import termios

    _LINE_ERRORS: tuple[type[BaseException], ...] = (OSError, ConnectionError, termios.error)
except ImportError:  # not on POSIX
    _LINE_ERRORS = (OSError, ConnectionError)


class FaultError(Exception):
    """A reason to stop the run (the message is the one-line reason)."""


class AngleReader:
    """What the loop reads the joints from: the angles and velocities, and a cap on the wait.

    ``AngleReader(read)`` reads with a function and has no wait to cap;
    :func:`biobalance.hardware.link.angle_reader` gives one that reads the potentiometers and
    caps the wait for their reply.

    Parameters
    ----------
    read : callable
        () -> (q [rad], qd [rad/s]), each (3,); raises TimeoutError on a missing reading.
    limit_wait : callable, optional
        wait_s [s] -> None: caps the wait for a reading (the source's
        ``AngleSource.limit_wait_s``). None: nothing to cap.
    """

    def __init__(
        self,
        read: Callable[[], tuple[np.ndarray, np.ndarray]],
        limit_wait: Callable[[float], None] | None = None,
    ) -> None:
        self._read = read
        self._limit_wait = limit_wait

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """One reading of the joints.

        Returns
        -------
        q : numpy.ndarray
            (3,) joint angles [rad], ankle, knee, hip.
        qd : numpy.ndarray
            (3,) joint velocities [rad/s].

        Raises
        ------
        TimeoutError
            A missing reading (the sensor watchdog's business).
        """
        return self._read()

    def limit_wait_s(self, wait_s: float) -> None:
        """Wait at most ``wait_s`` for a reading from now on (nothing to do without
        ``limit_wait``).

        The runner calls it once the first reading is in, with its watchdog: a later reading
        is a fault anyway.

        Parameters
        ----------
        wait_s : float
            The longest wait for a reading [s].
        """
        if self._limit_wait is not None:
            self._limit_wait(wait_s)


class Runner:
    """One run of the controller on a robot (or an emulated one), with its lifecycle.

    Parameters
    ----------
    params : Params
        The controller's parameters (``controller.rate_hz`` is the sample rate).
    servo_names : list of str
        One name per servo, for the log's ``pulse_<name>`` columns [us].
    read_angles : AngleReader
        The joints' readings (``read()`` -> (q [rad], qd [rad/s]), each (3,); raises
        TimeoutError on a missing reading); told the watchdog once the first reading is in
        (``limit_wait_s``).
    to_pulses : callable or None
        The sample's Signals -> one pulse per servo [us]. None: the output's own hardware
        file's realisation (``output.realisation_pulses``, a
        :class:`~biobalance.hardware.link.ServoLink`'s: torque through Fig. 5, or the
        equilibrium chain from s_f), which lets the loop take the output's compiled step
        (:mod:`biobalance.hardware.fast_step`: the same stages, compiled with the frame's
        encoding); any other callable runs the Python path.
    output : ServoOutput
        Where the pulses go.
    log_dir : Path
        Folder for ``trajectory.csv`` (opened by :meth:`configure`) and ``timing.json``.
    opts : RunOptions
        Duration, rates, limits, watchdog, step limit, ramp.
    posture_pulses : callable, optional
        q [rad] -> the pulses that match that posture [us] (``safety.posture_pulses``): where
        the bumpless start ramps from. None: from the first command.
    pulse_limits_us : tuple of numpy.ndarray, optional
        (min_us, max_us) per servo: a target at or beyond a limit counts as clamped (the
        pipeline clips to them).
    reference : callable, optional
        t [s] -> one pulse per servo [us]: a reference source that replaces the
        controller's pulses (an identification excitation, ``hardware.excite``); the
        controller still runs and is logged, and the ramp, step limit and every safety
        layer apply as usual. None: the controller's pulses.
    """

    def __init__(
        self,
        params: Params,
        servo_names: list[str],
        read_angles: AngleReader,
        to_pulses: Callable[[Signals], np.ndarray] | None,
        output: ServoOutput,
        log_dir: Path,
        opts: RunOptions,
        posture_pulses: Callable[[np.ndarray], np.ndarray] | None = None,
        pulse_limits_us: tuple[np.ndarray, np.ndarray] | None = None,
        reference: Callable[[float], np.ndarray] | None = None,
    ) -> None:
        self.params = params
        self.cfg = configure(params)
        self.read_angles = read_angles  # .read() -> (q [rad], qd [rad/s]); raises on failure
        # the sample's Signals -> one pulse per servo; None: the output's realisation, with
        # the muscle model's R [m] for the equilibrium one
        self.own_realisation = to_pulses is None
        if to_pulses is None:
            arms = np.array(params.muscles.moment_arms_m, dtype=float)
            realisation_pulses = output.realisation_pulses
            self.to_pulses = lambda sig: realisation_pulses(sig, arms)
        else:
            self.to_pulses = to_pulses
        self.output = output
        self.opts = opts
        self.servo_names = servo_names
        self.posture_pulses = posture_pulses
        self.limits = pulse_limits_us
        self.reference = reference  # t [s] -> pulses, instead of the controller's (excite)
        self.columns = [
            *COLUMNS,
            *(f"pulse_{n}" for n in servo_names),
            "pulses_clamped",
            "pulses_step_limited",
            "t_sent_s",  # when the last command's bytes were written, from the start [s]
            "period_s",
            "step_s",
        ]
        self.log_dir = log_dir
        self.log: CsvLog | None = None
        self.state = "unconfigured"
        self.shaper: CommandShaper | None = None
        self.fast: CompiledStep | None = None  # where configure found one
        self.step_path = "python"
        self.clamped = 0
        self._stop_request: str | None = None
        self._stop_reason: str | None = None
        self._stats: dict[str, Any] = {
            "k": 0,
            "periods": [],
            "steps": [],
            "overruns": 0,
            "lost_s": 0.0,  # the time the late samples moved the schedule on [s]
            "device_checks": 0,  # reads of the error register during the run
            "device_errors_in_run": [],  # what the one that stopped it named
        }

    def request_stop(self, reason: str) -> None:
        """Ask the loop to stop at its next sample (from a signal handler, say).

        Only the first request's reason is kept; the call does nothing else, so it is safe at
        any moment, during the safe stop included.

        Parameters
        ----------
        reason : str
            The stop's one-line reason.
        """
        if self._stop_request is None:
            self._stop_request = reason

    def _install_signals(self) -> dict:
        old = {}
        for sig, name in (
            (signal.SIGINT, "interrupted (Ctrl-C)"),
            (signal.SIGTERM, "terminated (SIGTERM)"),
        ):
            old[sig] = signal.signal(sig, lambda *_a, n=name: self.request_stop(n))
        return old

    # --- lifecycle -------------------------------------------------------------------------

    def configure(self) -> None:
        """unconfigured -> inactive: open the log, load the controller, read the posture.

        The compiled controller and the pipeline are loaded before the clock starts, so the
        first samples are not late; the read proves the sensors answer (FaultError if not)
        and gives the posture the bumpless start ramps from.
        """
        self.log = CsvLog(self.log_dir / "trajectory.csv", self.columns)
        try:
            q, qd = self.read_angles.read()
        except TimeoutError as exc:
            raise FaultError(f"sensor watchdog: no reading at start ({exc})") from None
        # From now on a reply later than the watchdog is a fault whatever comes: the reader
        # waits no longer than that for one (this first read had the line's own timeout).
        self.read_angles.limit_wait_s(self.opts.watchdog_s)
        sig = new_signals()
        controller_step(self.cfg, initial_state(), q, qd, sig)
        log_row(np.zeros(len(self.columns)), 0.0, q, qd, sig)  # compiled (or loaded) now
        first = np.asarray(self.to_pulses(new_signals()), dtype=float)
        start = first if self.posture_pulses is None else self.posture_pulses(q)
        opts = self.opts
        command_hz = opts.rate_hz / opts.command_every
        ramp = round(opts.start_ramp_s * command_hz)
        self.shaper = CommandShaper(start, opts.max_step_us, ramp)
        # What the first command compiles or loads (the shaper's kernel) is paid here, before
        # the clock starts: the watchdog counts a stall of the loop as a blind one.
        CommandShaper(start, opts.max_step_us, ramp)(first)
        self.fast = self._compiled_step(start, ramp)
        self.state = "inactive"

    def _compiled_step(self, start: np.ndarray, ramp: int) -> CompiledStep | None:
        """The output's compiled step, where the pulses are the output's own realisation.

        The compiled step (hardware/fast_step.py) calls the stages ``to_pulses`` calls
        (:mod:`biobalance.hardware.pipeline.pulses`, ``safety.shape_command``), so it is used
        whenever the pulses are the hardware file's realisation (``to_pulses`` None) and the
        output has one; else the Python path runs, and ``timing.json``'s ``step_path`` says
        why.
        """
        if self.reference is not None:  # the excitation's pulses are not the controller's
            self.step_path = "python (an excitation reference)"
            return None
        if not self.own_realisation:
            self.step_path = "python (to_pulses is the caller's, not the hardware file's)"
            return None
        if not self.opts.compiled:
            self.step_path = "python (RunOptions.compiled is off)"
            return None
        arms = np.array(self.params.muscles.moment_arms_m, dtype=float)  # as to_pulses's
        try:
            fast = self.output.compiled_step(
                self.cfg, arms, start, self.opts.max_step_us, ramp, self.limits, len(self.columns)
            )
        except (TypeError, ValueError) as exc:  # a bus without a compiled encoding
            self.step_path = f"python ({exc})"
            return None
        if fast is None:
            self.step_path = "python (no compiled step for this output)"
            return None
        self.step_path = "compiled"
        return fast

    def activate(self) -> None:
        """inactive -> active: the fixed-rate loop, until the duration is over (returns) or a
        fault (raises: FaultError, a line error, LogWriteError, anything)."""
        if self.state != "inactive":
            raise RuntimeError(f"activate: the runner is {self.state}, not inactive")
        self.state = "active"
        # What an idle controller gathered (a Maestro's serial timeout recurs while nothing
        # is sent [MAESTRO 4.e], configure's compiles included) is read, and so cleared, just
        # before the first sample: the reads during the run and after the stop then name what
        # happened in the run.
        self._stats["device_errors_at_start"] = self._device_errors()
        opts = self.opts
        # During the run, where that read was answered: an error sends every servo home
        # [MAESTRO 4.e] until the next frame commands it again, a jolt the log does not show,
        # and the line noise behind it may have changed a target. So an error stops the run.
        check_every = 0
        if isinstance(self._stats["device_errors_at_start"], list) and opts.device_check_s:
            check_every = max(1, round(opts.device_check_s * opts.rate_hz))
            # A lost reply is then seen at the watchdog, as a sensor's is, not at the line's
            # own timeout (the potentiometers may be on another line).
            self.output.limit_wait_s(opts.watchdog_s)
        log = self.log
        shaper = self.shaper
        assert log is not None and shaper is not None
        period = 1.0 / opts.rate_hz
        every = opts.command_every
        n = round(opts.duration_s * opts.rate_hz)  # samples at the nominal rate, at most
        watchdog = opts.watchdog_s
        # The time lost to late samples is judged once the loop has run a second: a start-up
        # stall is counted, but against at least a second of running.
        judge_after_s = 1.0
        max_lost = opts.max_overrun_fraction
        limit = math.radians(opts.joint_limit_deg)
        state, sig = initial_state(), new_signals()
        pulses = np.full(len(self.servo_names), np.nan)
        row = np.zeros(len(self.columns))  # COLUMNS, pulses, 2 counts, t_sent_s, period_s, step_s
        n_log = len(COLUMNS)
        st = self._stats
        periods, steps = st["periods"], st["steps"]
        lo, hi = self.limits if self.limits is not None else (None, None)
        n_clamped = n_held = 0
        fast = self.fast
        if fast is not None:
            row = fast.row  # the kernel writes the row; the last two entries are ours
        output, to_pulses, read_angles = self.output, self.to_pulses, self.read_angles.read
        perf = time.perf_counter
        last_good = perf()
        t0 = t_prev = t_origin = st["t_origin"] = perf()
        t_end = t_origin + opts.duration_s  # --duration is wall time on the robot
        t_sent = 0.0  # the log's t_sent_s: a replay commands each pulse when it was written
        k = -1
        while True:
            k += 1
            st["k"] = k
            deadline = t0 + k * period
            if k >= n or deadline >= t_end - 0.5 * period:
                break
            # Idle time: format log rows until shortly before the deadline, so the write
            # of a whole block never lands on one sample (hardware/run_log.CsvLog).
            log.format_until(deadline - IDLE_MARGIN_S)
            wait_until(deadline)
            t_now = perf()
            late = t_now - deadline
            if late > period:
                # A missed sample: re-anchor the schedule rather than burst through the
                # missed ones (the controller's filter assumes samples T apart). The time it
                # moves the schedule on is lost: what the judge counts.
                st["overruns"] += 1
                st["lost_s"] += late
                t0 += late
                elapsed = t_now - t_origin
                if elapsed >= judge_after_s and st["lost_s"] > max_lost * elapsed:
                    raise FaultError(
                        f"timing: {1e3 * st['lost_s']:.0f} ms of {elapsed:.2f} s lost to late "
                        f"samples ({100 * st['lost_s'] / elapsed:.1f} %, limit "
                        f"{100 * max_lost:g} %; {st['overruns']} samples started over a period "
                        f"late): the loop cannot keep {opts.rate_hz:g} Hz"
                    )
            if self._stop_request:
                raise FaultError(self._stop_request)
            # The watchdog judges each reading on the wall clock *after* the read: a read
            # that fails costs the line's timeout and counts at once, and a reading that
            # comes late (a slow reply, a stalled loop) is as stale as a missing one.
            try:
                q, qd = read_angles()
            except TimeoutError as exc:
                blind = perf() - last_good
                if blind > watchdog:
                    raise FaultError(
                        f"sensor watchdog: no reading for {1e3 * blind:.0f} ms "
                        f"(limit {1e3 * watchdog:g} ms; {exc})"
                    ) from None
                continue
            t_read = perf()
            if t_read - last_good > watchdog:
                raise FaultError(
                    f"sensor watchdog: {1e3 * (t_read - last_good):.0f} ms between readings "
                    f"(limit {1e3 * watchdog:g} ms): a late reply or a stalled loop"
                )
            last_good = t_read
            t_step = perf()
            command = k % every == 0
            if fast is not None:
                # One compiled call: limit check, controller, pipeline, clamp count, ramp,
                # step limit, the frame's bytes, the log row (hardware/fast_step.py).
                nb = fast.step(state, q, qd, sig, limit, command, k * period)
                if nb < 0:
                    self._compiled_fault(nb, q, sig)
                step_s = perf() - t_step
                if command:
                    if fast.steady:
                        output.write_frame(fast.frame[:nb])
                    else:  # the driver's own first frame (an 8-servo controller's "on")
                        output.send(fast.pulses.copy())
                    t_sent = perf() - t_origin
            else:
                if np.any(np.abs(q) > limit):
                    self._limit_fault(int(np.argmax(np.abs(q) > limit)), q)
                controller_step(self.cfg, state, q, qd, sig)
                if command:
                    ref = self.reference  # an excitation runs on the wall clock, not on k
                    target = to_pulses(sig) if ref is None else ref(t_now - t_origin)
                    if lo is not None:
                        n_clamped = int(np.count_nonzero((target <= lo) | (target >= hi)))
                        self.clamped += n_clamped
                    pulses = shaper(target)
                    n_held = shaper.last_step_limited
                    step_s = perf() - t_step
                    output.send(pulses)
                    t_sent = perf() - t_origin
                else:
                    step_s = perf() - t_step
                log_row(row, k * period, q, qd, sig)
                row[n_log : n_log + pulses.size] = pulses
                row[-5], row[-4] = n_clamped, n_held
            row[-3], row[-2], row[-1] = t_sent, t_now - t_prev, step_s
            log.add(row)
            if k > 0:
                periods.append(t_now - t_prev)
            steps.append(step_s)
            t_prev = t_now
            if check_every and k % check_every == check_every - 1:
                errors = output.device_errors()
                st["device_checks"] += 1
                if errors:
                    st["device_errors_in_run"] = errors
                    raise FaultError(
                        f"the servo controller reported {', '.join(errors)} at "
                        f"{t_now - t_origin:.3f} s"
                    )
            if log.queued >= opts.flush_every:
                log.flush()

    def _limit_fault(self, j: int, q: np.ndarray) -> None:
        raise FaultError(
            f"joint limit: {('ankle', 'knee', 'hip')[j]} at {math.degrees(q[j]):+.1f} deg "
            f"(limit {self.opts.joint_limit_deg:g})"
        )

    def _compiled_fault(self, code: int, q: np.ndarray, sig: Signals) -> None:
        from biobalance.hardware.fast_step import NONFINITE

        if code == NONFINITE:
            # The pipeline's input is not finite: the reference path raises its own error.
            self.to_pulses(sig)
            raise FaultError("compiled step: the pipeline's input is not finite")
        self._limit_fault(-1 - code, q)

    def run(self) -> RunReport:
        """configure, activate, deactivate: the whole run, stopped safely whatever happens.

        Each sample's row is :data:`~biobalance.trajectory.COLUMNS` (filled by
        :func:`~biobalance.trajectory.log_row`, the simulators' own row layout), then the pulse
        last sent to each servo [us], that command's clamped and step-limited pulse counts,
        when its bytes were written (``t_sent_s``, from the first sample [s]), the period
        since the previous sample [s] and the step time [s].

        Returns
        -------
        RunReport
            Why it stopped and the loop's timing (also written to ``timing.json``; a
            ``timing.json`` that cannot be written is said in the reason).
        """
        reason = "completed"
        old_handlers = self._install_signals()
        gc_was_enabled = gc.isenabled()
        try:
            try:
                self.configure()
                # A full garbage collection walks every object of numpy, numba, MuJoCo and
                # pydantic: tens of ms. Freezing what exists now keeps the loop's ones small;
                # --realtime switches the collector off for the loop altogether.
                gc.collect()
                gc.freeze()
                if self.opts.realtime:
                    gc.disable()
                self.activate()
            except BaseException as exc:  # a hardware loop must stop safely whatever happens
                reason = fault_reason(exc)
            t_noticed = time.perf_counter()
            # The handlers stay installed through the stop: a second signal only records.
            reason = self.deactivate(reason)
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
        st = self._stats
        report = _report(reason, st["periods"], st["steps"], st["overruns"])
        if self.fast is not None:
            report.clamped_pulses = self.fast.clamped
            report.step_limited_pulses = self.fast.step_limited
        else:
            report.clamped_pulses = self.clamped
            report.step_limited_pulses = self.shaper.step_limited if self.shaper else 0
        report.extra["step_path"] = self.step_path
        report.extra["overrun_lost_s"] = st["lost_s"]
        if self.output.waited_s is not None:  # the safe stop's wait, slack to off [s]
            report.extra["slack_wait_s"] = self.output.waited_s
        # From the moment the loop saw the problem to servos stopped and log closed.
        report.extra["stop_latency_ms"] = 1e3 * (st["t_stopped"] - t_noticed)
        if "t_origin" in st:  # when the loop saw it, from its first sample [s]
            report.extra["stopped_at_s"] = t_noticed - st["t_origin"]
        if "device_errors" in st:
            report.extra["device_errors_at_start"] = st["device_errors_at_start"]
            report.extra["device_errors"] = st["device_errors"]
            report.extra["device_checks"] = st["device_checks"]
            report.extra["device_errors_in_run"] = st["device_errors_in_run"]
        try:
            atomic_write(self.log_dir / "timing.json", _json(report))
        except (OSError, InputError) as exc:  # atomic_write says an OSError as InputError
            report.reason += f"; timing.json not written ({exc})"
        return report

    def _device_errors(self) -> list[str] | str | None:
        """The output's error register (:meth:`ServoOutput.device_errors`), or why it could
        not be read (a line that carries no replies): never a fault of its own."""
        try:
            return self.output.device_errors()
        except (BusError, *_LINE_ERRORS) as exc:
            return f"not read ({fault_reason(exc)})"

    def safe_stop(self, reason: str) -> str:
        """The one way out: commanded servos to slack, then off; flush and close the log.

        Idempotent: a second call does nothing and returns the first one's reason. Servos
        first, log second: a log that cannot be written never delays the stop.

        Parameters
        ----------
        reason : str
            Why the run stops ("completed" or the fault), as the log will say.

        Returns
        -------
        str
            The reason, with what went wrong while stopping appended (one line).
        """
        if self._stop_reason is not None:
            return self._stop_reason
        self._stop_reason = reason  # set first: a re-entrant call returns at once
        notes = []
        try:
            note = self.output.slack_and_off()
            if note:
                notes.append(note)
        except BaseException as exc:  # a stop must finish: the log still closes
            notes.append(f"servos could not be sent to slack ({fault_reason(exc)})")
        if self.log is not None:
            note = self.log.close()
            if note and note not in reason:
                notes.append(note)
        self._stats["t_stopped"] = time.perf_counter()  # the stop's latency ends here
        if self._stats.get("device_errors_at_start") is not None:  # servos off: it delays none
            errors = self._stats["device_errors"] = self._device_errors()
            if isinstance(errors, list) and errors:
                notes.append(f"the servo controller reported {', '.join(errors)}")
        self.state = "stopped"
        self._stop_reason = "; ".join([reason, *notes])
        return self._stop_reason

    # The lifecycle's active/inactive -> stopped is the safe stop itself: one method under
    # two names, so there is no second way out to keep equal.
    deactivate = safe_stop


def fault_reason(exc: BaseException) -> str:
    """The one-line reason a run stops for an exception (every fault takes this one path).

    Parameters
    ----------
    exc : BaseException
        What stopped the loop.

    Returns
    -------
    str
        The reason as ``stopped: <reason>`` will print it.
    """
    if isinstance(exc, FaultError | LogWriteError):
        return str(exc)
    if isinstance(exc, _LINE_ERRORS):
        return f"serial error: {exc}"
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (Ctrl-C)"
    if isinstance(exc, SystemExit):
        return f"exit requested ({exc.code})"
    return f"{type(exc).__name__}: {exc}"


def wait_until(deadline: float) -> None:
    """Return at ``deadline`` (a ``time.perf_counter()`` value [s]), or at once if it passed.

    Sleeps for most of the wait and spins for the last 0.3 ms: ``time.sleep`` alone overshoots
    by tens of microseconds to a millisecond on a loaded Linux box.

    Parameters
    ----------
    deadline : float
        The moment to return at [s, perf_counter clock].
    """
    while True:
        left = deadline - time.perf_counter()
        if left <= 0:
            return
        if left > 3e-4:
            time.sleep(left - 3e-4)


def _pct(x: list[float], p: float, scale: float) -> float:
    return float(np.percentile(x, p) * scale) if x else math.nan


def _report(reason, periods, steps, overruns) -> RunReport:
    return RunReport(
        reason=reason,
        samples=len(steps),
        period_p50_ms=_pct(periods, 50, 1e3),
        period_p99_ms=_pct(periods, 99, 1e3),
        period_max_ms=max(periods) * 1e3 if periods else math.nan,
        overruns=overruns,
        step_p50_us=_pct(steps, 50, 1e6),
        step_p99_us=_pct(steps, 99, 1e6),
    )


def _json(report: RunReport) -> str:
    """``timing.json``: strict JSON, a statistic with no samples behind it (NaN) is null."""
    import json

    def strict(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: strict(x) for k, x in v.items()}
        return v

    return json.dumps(strict(dict(report.__dict__)), indent=2, allow_nan=False) + "\n"
