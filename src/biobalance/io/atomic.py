"""Files appear whole or not at all.

A file is written to a temporary name in the same folder and renamed into place, so a reader
never sees half a file and an interrupted run never leaves one: Ctrl-C (KeyboardInterrupt)
and SIGTERM (what ``kill`` and job schedulers send) both remove the temporary file. A failed
write (a full disk, a folder that cannot be written) is an :class:`InputError` naming the file.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from biobalance.config.errors import InputError

__all__ = ["atomic_write", "terminate_as_exit"]


@contextlib.contextmanager
def terminate_as_exit() -> Iterator[None]:
    """Turn SIGTERM into ``SystemExit(143)`` while the block runs, so that ``finally`` and
    ``except`` clauses (which remove temporary files) run; Python's default for SIGTERM ends
    the process at once. Outside the main thread (where signals cannot be handled) it does
    nothing.

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _exit(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)  # the shell's code for "killed by signal signum"

    try:
        previous = signal.signal(signal.SIGTERM, _exit)
    except (ValueError, OSError):  # no signal handling here (e.g. an embedded interpreter)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def atomic_write(path: Path, data: bytes | str | Iterable[bytes | memoryview]) -> None:
    """Write a file whole or not at all: a temporary file in the same folder, then a rename.

    Parameters
    ----------
    path : pathlib.Path
        The file; its folder is created if needed.
    data : bytes, str or iterable of bytes
        The content (str is encoded as UTF-8), or its pieces in order, each written as it
        comes (:func:`biobalance.io.trajectory_csv.table_chunks`: the disk works while the
        rest is formatted).

    Raises
    ------
    InputError
        When the folder or file cannot be written (no permission, a full disk, a file where
        a folder should be), naming the path; nothing is left behind.
    """
    pieces = (
        [data.encode()] if isinstance(data, str) else [data] if isinstance(data, bytes) else data
    )
    tmp = None
    with terminate_as_exit():
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                for piece in pieces:
                    f.write(piece)
            # mkstemp makes the file private (0600); give it the permissions a plain open would.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
        except OSError as exc:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
        except BaseException:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            raise
