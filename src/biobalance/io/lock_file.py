"""Lock files that are biobalance's own: made with a marker line in them, and an existing file
at a lock file's path reused (or removed) only when it has that marker.

A lock file's name (``.<name>.lock`` beside a folder or a link) may already be taken by a file
of the user's; such a file, or anything at that path that is not a regular file (a folder, a
symlink, a pipe), is refused in one line and left as it is. A new lock file appears with its
marker already in it (written aside, then hard-linked into place), so that another process
never finds one of ours without it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

from biobalance.config.errors import InputError

__all__ = ["LOCK_MARKER", "lock_body", "open_lock_file", "write_lock_body"]

#: The first line of every lock file biobalance writes.
LOCK_MARKER = "biobalance lock"


def open_lock_file(path: Path, where: str) -> int:
    """Open the lock file at ``path`` for reading and writing (not locked yet), made with
    :data:`LOCK_MARKER` if there is none.

    Parameters
    ----------
    path : pathlib.Path
        The lock file.
    where : str
        What it locks, for messages (``--out run``).

    Returns
    -------
    int
        The open file.

    Raises
    ------
    InputError
        One line: something at ``path`` that is not a lock file of biobalance's (left
        untouched), or a lock file that cannot be made.
    """
    for _ in range(3):
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            st = os.lstat(path)
        except FileNotFoundError:
            _create(path, where)
            continue
        except OSError as exc:
            raise InputError(f"{where}: cannot lock it ({exc.strerror or exc})") from None
        if not stat.S_ISREG(st.st_mode):
            raise _foreign(path, where)
        try:
            fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW | os.O_NONBLOCK)
        except FileNotFoundError:
            continue  # removed by its holder meanwhile
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise _foreign(path, where) from None
            raise InputError(f"{where}: cannot lock it ({exc.strerror or exc})") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode) or not _read(fd).startswith(LOCK_MARKER):
            os.close(fd)
            raise _foreign(path, where)
        return fd
    raise InputError(f"{where}: cannot lock it (its lock file keeps changing)")


def lock_body(fd: int) -> str:
    """What a lock file of ours says after its marker line (its holder's record), stripped.

    Parameters
    ----------
    fd : int
        The open lock file.

    Returns
    -------
    str
    """
    _, _, body = _read(fd).partition("\n")
    return body.strip()


def write_lock_body(fd: int, body: str) -> None:
    """Record ``body`` in a lock file of ours, after its marker line (which stays there at every
    moment: the file is written over, then cut to its new length).

    Parameters
    ----------
    fd : int
        The open lock file.
    body : str
        One line.
    """
    data = f"{LOCK_MARKER}\n{body}\n".encode()
    os.pwrite(fd, data, 0)
    os.ftruncate(fd, len(data))


def _foreign(path: Path, where: str) -> InputError:
    return InputError(
        f"{where}: {path} is in the way of its lock file and is not one of biobalance's (left "
        "as it is); move it away or choose another name"
    )


def _create(path: Path, where: str) -> None:
    """Put a new lock file with its marker at ``path``, unless one appeared meanwhile."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"{where}: cannot lock it ({exc.strerror or exc})") from None
    try:
        os.write(fd, f"{LOCK_MARKER}\n".encode())
        os.fchmod(fd, 0o644)
        os.close(fd)
        fd = -1
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass  # another process made it: the next round looks at it
        except OSError:
            # No hard links here (some file systems): the file is made with its marker at
            # once instead, which another process could see empty for an instant.
            with contextlib.suppress(FileExistsError):
                new = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                os.write(new, f"{LOCK_MARKER}\n".encode())
                os.close(new)
    except OSError as exc:
        raise InputError(f"{where}: cannot lock it ({exc.strerror or exc})") from None
    finally:
        if fd >= 0:
            os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _read(fd: int) -> str:
    try:
        return os.pread(fd, 4096, 0).decode("utf-8", "replace")
    except OSError:
        return ""
