"""A log that is being written, streamed to Rerun as it grows: ``biobalance run --rerun``.

The hardware runner appends whole rows to ``trajectory.csv`` as its loop runs
(:mod:`biobalance.hardware.run_log`). :func:`follow` reads what is new every
:data:`POLL_S`, complete lines only, and sends each block with :meth:`Recorder.send`; the
viewer shows the run while it runs. ``run`` starts it in a child process at low priority
(``python -m biobalance.report.rerun.follow LOG ...``), so that the 1 kHz loop shares neither
its interpreter nor its core; the child ends once its stdin closes (the run's end) and it has
sent the last rows, or, serving a web viewer, when it is interrupted.
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.report.rerun.viewer import Viewer, connect_url

__all__ = ["POLL_S", "follow", "follow_command"]

POLL_S = 0.1  # [s] between reads of the growing log
MTIME_SLACK_NS = 50_000_000  # [ns]


def _wait_for_header(path: Path, after_ns: int, stop: Callable[[], bool]) -> tuple[list, int]:
    """The header of the log written after ``after_ns`` and the offset past it."""
    while True:
        try:
            st = path.stat()
            # a file's times come from the kernel's coarse clock, some ms behind time_ns
            if st.st_mtime_ns >= after_ns - MTIME_SLACK_NS and st.st_size:
                with open(path, "rb") as f:
                    line = f.readline()
                if line.endswith(b"\n"):
                    return line.decode().strip().split(","), len(line)
        except FileNotFoundError:
            pass
        if stop():
            return [], 0
        time.sleep(POLL_S / 4)


def follow(
    path: Path,
    open_recorder: Callable[[list[str]], Any],
    stop: Callable[[], bool],
    *,
    after_ns: int = 0,
    poll_s: float = POLL_S,
) -> Any:
    """Stream a growing CSV log to a recording until ``stop()`` and its last rows are sent.

    Parameters
    ----------
    path : pathlib.Path
        The log (``trajectory.csv``), which may not exist yet.
    open_recorder : callable
        ``open_recorder(columns)`` returns a :class:`~biobalance.report.rerun.Recorder` (or
        anything with ``send(rows)``), called once the header is there.
    stop : callable
        True once the writer has finished: the rows on disk then are the last.
    after_ns : int
        Ignore a file last modified before this (``time.time_ns()``): an older run's log in
        the same folder, before the runner truncates it.
    poll_s : float
        Seconds between reads.

    Returns
    -------
    recorder or None
        What ``open_recorder`` returned (None when no log appeared before ``stop()``).
    """
    columns, offset = _wait_for_header(path, after_ns, stop)
    if not columns:
        return None
    recorder = open_recorder(columns)
    pending = b""
    with open(path, "rb") as f:
        f.seek(offset)
        while True:
            done = stop()  # read after deciding: the rows of a finished writer are all there
            pending += f.read()
            cut = pending.rfind(b"\n") + 1
            if cut:
                block, pending = pending[:cut], pending[cut:]
                rows = np.loadtxt(io.BytesIO(block), delimiter=",", ndmin=2)
                if rows.size:
                    recorder.send(rows)
            if done:
                return recorder
            time.sleep(poll_s)


def follow_command(log: Path, viewer: Viewer, after_ns: int) -> list[str]:
    """The child process's command line for :func:`_main`.

    Parameters
    ----------
    log : pathlib.Path
        The run's ``trajectory.csv``.
    viewer : Viewer
        Where to stream it.
    after_ns : int
        The run's start (``time.time_ns()``).

    Returns
    -------
    list of str
        ``[python, -m, biobalance.report.rerun.follow, ...]``.
    """
    cmd = [sys.executable, "-m", "biobalance.report.rerun.follow", str(log), str(after_ns)]
    if viewer.spawn:
        cmd.append("--spawn")
    if viewer.connect is not None:
        cmd += ["--connect", viewer.connect]
    if viewer.serve_web:
        cmd.append("--serve-web")
    return cmd


def _main(argv: list[str] | None = None) -> int:
    from biobalance.config.errors import InputError
    from biobalance.config.robot import load_robot
    from biobalance.report.rerun.recording import open_recording

    ap = argparse.ArgumentParser(prog="python -m biobalance.report.rerun.follow")
    ap.add_argument("log", type=Path)
    ap.add_argument("after_ns", type=int)
    ap.add_argument("--spawn", action="store_true")
    ap.add_argument("--connect")
    ap.add_argument("--serve-web", action="store_true")
    a = ap.parse_args(argv)
    try:
        os.nice(10)  # below the loop it watches
    except OSError:
        pass
    ended = threading.Event()

    def watch_stdin() -> None:
        sys.stdin.buffer.read()  # returns at EOF: the parent's run has ended
        ended.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    viewer = Viewer(
        spawn=a.spawn,
        connect=None if a.connect is None else connect_url(a.connect),
        serve_web=a.serve_web,
    )
    robot = load_robot()

    def opened(columns: list[str]) -> Any:
        rec = open_recording(columns, robot=robot, viewer=viewer, name="biobalance run")
        if rec.web_url is not None:
            print(f"serving the run at {rec.web_url}", file=sys.stderr, flush=True)
        return rec

    try:
        recorder = follow(a.log, opened, ended.is_set, after_ns=a.after_ns)
        if recorder is not None:
            recorder.close(hold=_wait_for_interrupt)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _wait_for_interrupt(url: str) -> None:
    print(f"the run has ended; still serving it at {url} (Ctrl-C to stop)", file=sys.stderr)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    while True:
        time.sleep(3600)


if __name__ == "__main__":
    sys.exit(_main())
