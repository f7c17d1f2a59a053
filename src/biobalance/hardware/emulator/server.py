"""The emulator's real-time loop on its pseudo-terminals: :func:`serve`.

:func:`open_link` opens a pty pair and links its slave end where a client expects a serial
port; :func:`serve` then runs every millisecond: reads and answers what arrived (the servo
line's :class:`~biobalance.hardware.emulator.handler.LineHandler`, the A/D line's
:class:`~biobalance.hardware.emulator.adc.AdcHandler`), writes the queued replies when the
line can take them (:class:`OutputFifo`: a client that does not read can never stall the
loop), and advances the board's clock and the robot's physics by one tick.
"""

from __future__ import annotations

import gc
import os
import select
import signal
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biobalance.config.errors import InputError
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.emulator.adc import AdcHandler, adc_link_path
from biobalance.hardware.emulator.handler import LineHandler, RobotPhysics
from biobalance.hardware.emulator.pot_noise import PotNoise
from biobalance.hardware.link_lock import LinkLock

__all__ = [
    "OUTPUT_FIFO_BYTES",
    "OutputFifo",
    "open_link",
    "serve",
]


#: [estimate] Bytes of replies held for a client that is not reading (beyond the kernel's own
#: pty buffer, ~4 KB): a Maestro's transmit path holds no more than a few USB packets; 4 KB is
#: 2048 unread Get Position replies, ~2 s of the runner's reads, far more than any client that
#: reads at all leaves behind.
OUTPUT_FIFO_BYTES = 4096


class OutputFifo:
    """Replies waiting for the line, written when the pty can take them.

    A serial line cannot hold a device's replies back: the Maestro transmits each reply when
    it is ready, and a host that does not read loses what its full receive buffer cannot
    take, the newest bytes (a UART receiver's overrun). So the FIFO drops **new** replies
    when full (tail drop), never the oldest ones already "on the wire", and always whole
    replies, so that a client that later discards its input (``reset_input_buffer``) reads
    aligned replies again.

    Parameters
    ----------
    capacity : int
        Bytes held at most [B] (:data:`OUTPUT_FIFO_BYTES`).

    Attributes
    ----------
    dropped : int
        Replies dropped because the FIFO was full.
    written : int
        Bytes written to the line [B].
    """

    def __init__(self, capacity: int = OUTPUT_FIFO_BYTES) -> None:
        self.capacity = capacity
        self._buf = bytearray()
        self.dropped = 0
        self.written = 0

    def __len__(self) -> int:
        return len(self._buf)

    def push(self, reply: bytes) -> bool:
        """Queue one whole reply.

        Parameters
        ----------
        reply : bytes
            The reply.

        Returns
        -------
        bool
            False when it did not fit and was dropped.
        """
        if len(self._buf) + len(reply) > self.capacity:
            self.dropped += 1
            return False
        self._buf += reply
        return True

    def write_to(self, fd: int) -> int:
        """Write as much as the (non-blocking) line takes now.

        Parameters
        ----------
        fd : int
            The pty master.

        Returns
        -------
        int
            Bytes written [B]; 0 when the line is full (the bytes stay queued).
        """
        if not self._buf:
            return 0
        try:
            n = os.write(fd, self._buf)
        except (BlockingIOError, InterruptedError):
            return 0
        except OSError:  # no client on the line (EIO): what is sent now is lost, as on a wire
            n = len(self._buf)
        del self._buf[:n]
        self.written += n
        return n


def open_link(link: Path) -> tuple[int, int]:
    """A pty pair whose slave end a symlink points to, the link locked for this process.

    Parameters
    ----------
    link : Path
        The symlink to create. Its lock file (:mod:`biobalance.hardware.link_lock`) is held
        until :func:`_close`: a second emulator on the link is refused. Anything already there
        (a symlink included: a ``/dev/serial/by-id`` link) is refused and left untouched,
        except the link of an emulator that was killed (its lock file free, naming the pty
        the link points to), which is replaced. The symlink is made in one step (``symlink``
        fails on an existing name).

    Returns
    -------
    tuple of int
        (master fd, slave fd); the master is non-blocking, the slave raw.
    """
    lock = LinkLock.take(link)
    try:
        if link.is_symlink() and os.readlink(link) == lock.previous_target():
            link.unlink()  # a killed emulator's own link: its lock was free
        if link.exists() or link.is_symlink():
            raise InputError(_in_use(link))
        master, slave = os.openpty()
        try:
            tty.setraw(slave)  # no line discipline: bytes pass untouched
            os.set_blocking(master, False)
            link.parent.mkdir(parents=True, exist_ok=True)
            os.symlink(os.ttyname(slave), link)
        except OSError as exc:
            os.close(master)
            os.close(slave)
            if isinstance(exc, FileExistsError):
                raise InputError(_in_use(link)) from None
            raise InputError(f"{link}: cannot make the link ({exc.strerror or exc})") from None
        lock.record(os.ttyname(slave))
    except BaseException:
        lock.release()
        raise
    _LOCKS[master] = lock
    return master, slave


_LOCKS: dict[int, LinkLock] = {}  # a served pty's master fd -> its link's lock


def _in_use(link: Path) -> str:
    what = f"a symlink to {os.readlink(link)}" if link.is_symlink() else "not a symlink"
    return (
        f"{link}: exists ({what}); refusing to replace it: choose another --link, or remove "
        "it if it is a stale emulator's"
    )


@dataclass
class _Line:
    """One served pty: its handler and its queue of replies."""

    link: Path
    master: int
    slave: int
    handler: LineHandler | AdcHandler
    out: OutputFifo
    received: int = 0


def _read(line: _Line, left_s: float) -> None:
    try:
        data = os.read(line.master, 4096)
    except (BlockingIOError, InterruptedError):
        return
    except OSError:  # no client has the slave open: nothing to read
        time.sleep(min(max(left_s, 0.0), 1e-4))
        return
    if data:
        line.received += len(data)
        for reply in line.handler.feed_replies(data):
            line.out.push(reply)


def serve(
    hw: HardwareConfig,
    robot: RobotPhysics,
    link: Path,
    duration_s: float | None,
    period_s: float = 1e-3,
    on_ready=None,
    *,
    adc_link: Path | None = None,
    serial_timeout_s: float | None = None,
    stop_event: threading.Event | None = None,
    on_tick=None,
    pot_noise: PotNoise | None = None,
    adc_lose_after: int | None = None,
) -> dict:
    """Run the emulator on ``link`` in real time.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware description.
    robot : RobotPhysics
        The physics, advanced by ``period_s`` each tick.
    link : Path
        Where to put the symlink to the pty.
    duration_s : float or None
        Emulated time [s]; None: until SIGINT/SIGTERM (or ``stop_event``).
    period_s : float
        Tick [s] (1 ms).
    on_ready : callable, optional
        Called once the link exists.
    adc_link : Path, optional
        Where to serve the "adc" potentiometers (:class:`AdcHandler`); default
        :func:`adc_link_path` when the hardware file has any, else none.
    serial_timeout_s : float, optional
        Maestro: override the board's serial timeout [s] (0: off).
    stop_event : threading.Event, optional
        Stop when set (signals are only caught when running in the main thread).
    on_tick : callable, optional
        Called with no arguments after each tick's physics (e.g. to record the robot's state:
        ``biobalance emulate --rerun``); it runs inside the real-time loop, so it should only
        copy numbers.
    pot_noise : PotNoise, optional
        Noise and bias on every potentiometer reading served, on either line (default: the
        true angle, rounded by the converter).
    adc_lose_after : int, optional
        A flaky A/D line: after this many replies, every other one is lost
        (:class:`AdcHandler`'s ``lose_after``).

    Returns
    -------
    dict
        seconds, bytes_received, errors, late_ticks, late_max_ms, powered, q_deg,
        replies_dropped, error_bits (the Maestro's register at the end, 0 otherwise), adc_link
        (str or None), adc_errors, adc_lost; on the emulator's clock (k ticks: k x
        ``period_s``, the tick whose bytes did it), adc_first_lost_s (when the first A/D
        reply was lost, None: none was), servos_off_s (when the last powered servo last
        went off, None: never) and slack_command_s (the last change of the pulses while
        every servo was powered, before the first went off: a safe stop's slack command
        complete, which the stop's wait of at least a servo frame keeps apart from the off;
        None: no servo went off).
    """
    handler = LineHandler(hw, robot, serial_timeout_s, pot_noise)
    # Before any link appears (a client may start sending the moment one does): see
    # runner.Runner.run, keep garbage collections short in the real-time loop.
    gc.collect()
    gc.freeze()
    if adc_link is None and any(p.source == "adc" for p in hw.potentiometers):
        adc_link = adc_link_path(link)
    # The A/D line first: a client waits for the servo line's link to appear (tests, `run`
    # after `emulate &`), so that link must mean both are ready.
    adc_lines = []
    try:
        if adc_link is not None:
            adc = AdcHandler(hw, robot, pot_noise, adc_lose_after)
            adc_lines = [_Line(adc_link, *open_link(adc_link), adc, OutputFifo())]
        lines = [_Line(link, *open_link(link), handler, OutputFifo()), *adc_lines]
    except BaseException:
        _close(adc_lines)
        gc.unfreeze()
        raise
    stop = {"flag": False}

    def _stop(*_a) -> None:
        stop["flag"] = True

    in_main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    late_max, late_ticks = 0.0, 0
    adc_handler = adc_lines[0].handler if adc_lines else None
    first_lost_s: float | None = None  # emulator time of the first lost A/D reply [s]
    off_s: float | None = None  # emulator time the last powered servo went off [s]
    was_powered = False
    # The safe stop's slack command: the last change of the pulses while every servo was
    # powered, taken when the first one goes off [s] (emulator time).
    slack_s: float | None = None
    changed_s: float | None = None
    last_pulses = np.full(len(hw.servos), np.nan)
    all_were_on = False
    t0 = time.perf_counter()
    k = 0
    by_fd = {ln.master: ln for ln in lines}
    try:
        if on_ready is not None:
            on_ready()
        while not stop["flag"] and not (stop_event is not None and stop_event.is_set()):
            if duration_s is not None and k * period_s >= duration_s:
                break
            deadline = t0 + (k + 1) * period_s
            stalled: set[int] = set()  # lines whose pty took nothing this tick
            # Until this tick's deadline: read and answer bytes as they come, and write the
            # queued replies whenever the pty can take them (never blocking, never raising).
            while True:
                left = deadline - time.perf_counter()
                writers = [ln.master for ln in lines if ln.out and ln.master not in stalled]
                readable, writable, _ = select.select(list(by_fd), writers, [], max(0.0, left))
                for fd in readable:
                    _read(by_fd[fd], left)
                for fd in writable:
                    if by_fd[fd].out.write_to(fd) == 0:
                        stalled.add(fd)
                if left <= 0:
                    break
            lateness = time.perf_counter() - deadline
            late_max = max(late_max, lateness)
            late_ticks += lateness > period_s
            handler.tick(period_s)
            # What this tick's bytes (and the board's clock) did, at this tick's time.
            if first_lost_s is None and adc_handler is not None and adc_handler.lost:
                first_lost_s = k * period_s
            # Each tick, beside the robot's physics: ndarray methods and a comparison of the
            # pulses' bytes (a changed pulse changes its bytes; NaN, not commanded, is NaN
            # again) cost about 3 us where np.any, np.all and np.array_equal cost 11 us (timeit,
            # 8 servos, this project's 2-core development machine).
            powered = bool(robot.powered.any())
            if was_powered and not powered:
                off_s = k * period_s
            was_powered = powered
            all_on = bool(robot.powered.all())
            if all_on and robot.commanded_us.tobytes() != last_pulses.tobytes():
                last_pulses[:] = robot.commanded_us
                changed_s = k * period_s
            if all_were_on and not all_on:
                slack_s = changed_s
            all_were_on = all_on
            robot.advance(period_s)
            if on_tick is not None:
                on_tick()
            k += 1
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        gc.unfreeze()
        _close(lines)
    adc = lines[1] if len(lines) > 1 else None
    return {
        "seconds": k * period_s,
        "bytes_received": sum(ln.received for ln in lines),
        "errors": handler.errors,
        "late_ticks": late_ticks,
        "late_max_ms": 1e3 * late_max,
        "powered": int(np.asarray(robot.powered).sum()),
        "q_deg": np.degrees(robot.q).tolist(),
        "replies_dropped": sum(ln.out.dropped for ln in lines),
        "error_bits": handler.error_bits,
        "adc_link": None if adc is None else str(adc.link),
        "adc_errors": 0 if adc is None else adc.handler.errors,
        "adc_lost": 0 if adc is None else adc.handler.lost,
        "adc_first_lost_s": first_lost_s,
        "servos_off_s": off_s,
        "slack_command_s": slack_s,
    }


def _close(lines: list[_Line]) -> None:
    """Close each line's pty and remove its link, only while the link is still ours (points
    to this pty): a link someone replaced meanwhile is theirs."""
    for ln in lines:
        try:
            ours = os.ttyname(ln.slave)
        except OSError:
            ours = None
        lock = _LOCKS.pop(ln.master, None)
        os.close(ln.master)
        os.close(ln.slave)
        try:
            if ours is not None and ln.link.is_symlink() and os.readlink(ln.link) == ours:
                ln.link.unlink()
        except OSError:
            pass
        if lock is not None:  # after the link: a lock file always outlives its link
            lock.release()
