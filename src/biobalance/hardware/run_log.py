"""The hardware run's log: ``trajectory.csv`` appended as the loop runs, never cut mid-row.

:class:`CsvLog` queues rows without allocating, formats them in the loop's idle time and
writes whole chunks straight to the file descriptor; a write that fails (disk full) is cut
back to the last complete row and raises :class:`LogWriteError`, one of the faults that stop
a run safely (:mod:`biobalance.hardware.runner`).
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import numpy as np

__all__ = [
    "CsvLog",
    "LogWriteError",
]


class LogWriteError(Exception):
    """The log could not be written (disk full, say); the message says how much is on disk."""


class CsvLog:
    """The run's CSV, appended as it goes: a stop never loses logged rows, nor cuts one.

    Rows are queued and written in whole chunks straight to the file descriptor; a write that
    fails (disk full) is cut back to the last complete row (``ftruncate``) and raises
    :class:`LogWriteError`, so the file on disk always ends with a whole row.

    Parameters
    ----------
    path : Path
        The file, created with its folder.
    columns : list of str
        The header.

    Attributes
    ----------
    written : int
        Rows on disk.
    lost : int
        Rows that could not be written.
    """

    def __init__(self, path: Path, columns: list[str], capacity: int = 256) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.good_bytes = 0  # file size after the last complete write
        self.rows: list[str] = []  # formatted, not yet written
        # Rows added but not yet formatted: copied here (no allocation), formatted in the
        # loop's idle time (format_until) or at the latest by flush.
        self._block = np.zeros((max(1, capacity), len(columns)))
        self._added = self._done = 0
        # One %-format for a whole row: the same text as f"{v:.10g}" per value, in half the
        # time (Python's float formatting either way).
        self._fmt = ",".join(["%.10g"] * len(columns))
        self.written = 0
        self.lost = 0
        self.error: OSError | None = None
        self._write((",".join(columns) + "\n").encode(), 0)

    @property
    def queued(self) -> int:
        """Rows added and not yet written."""
        return len(self.rows) + self._added - self._done

    def add(self, row: np.ndarray) -> None:
        """Queue one row (10 significant digits a value); formatted later.

        Parameters
        ----------
        row : numpy.ndarray
            One value per column (copied).
        """
        if self._added == self._block.shape[0]:  # idle time never came: format them now
            self._format(self._added)
        self._block[self._added] = row
        self._added += 1

    def format_until(self, until: float) -> None:
        """Format queued rows while ``time.perf_counter()`` is before ``until`` [s].

        Parameters
        ----------
        until : float
            When to stop [s, perf_counter clock]; a row takes ~20 us.
        """
        while self._done < self._added and time.perf_counter() < until:
            self._format(self._done + 1)

    def _format(self, upto: int) -> None:
        fmt, rows = self._fmt, self.rows
        for values in self._block[self._done : upto].tolist():
            rows.append(fmt % tuple(values))
        self._done = upto
        if self._done == self._added:
            self._done = self._added = 0

    def _write(self, data: bytes, n_rows: int) -> None:
        if self.error is not None:  # the disk already refused: do not try again mid-stop
            self.lost += n_rows
            raise LogWriteError(self._say())
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self.fd, view) :]
        except OSError as exc:
            self.error = exc
            self.lost += n_rows
            try:  # keep whole rows only
                os.ftruncate(self.fd, self.good_bytes)
            except OSError:
                pass
            raise LogWriteError(self._say()) from None
        self.good_bytes += len(data)
        self.written += n_rows

    def _say(self) -> str:
        what = "disk full" if self.error and self.error.errno == errno.ENOSPC else "write failed"
        return (
            f"log: {what} ({self.error}): {self.written} rows on disk in {self.path.name}, "
            f"{self.lost} lost"
        )

    def flush(self) -> None:
        """Write the queued rows."""
        self._format(self._added)
        if self.rows:
            rows, self.rows = self.rows, []
            self._write(("\n".join(rows) + "\n").encode(), len(rows))

    def close(self) -> str | None:
        """Write what is queued and close; never raises.

        Returns
        -------
        str or None
            None if every row is on disk, else the one-line loss.
        """
        note = None
        try:
            self.flush()
        except LogWriteError as exc:
            note = str(exc)
        if self.fd >= 0:
            try:
                os.close(self.fd)
            except OSError as exc:
                note = note or f"log: closing {self.path.name} failed ({exc})"
            self.fd = -1
        return note
