"""One owner per emulator link: a lock file beside the link, held with ``flock``.

A serial port is opened exclusively (pyserial's ``exclusive``: a ``flock`` on the device,
whichever path names it, a pty's included). The *link* an emulator makes (``emulate --link``, a
symlink to its pty) is a name, not a device: two emulators could each make one, and a killed
one leaves its link behind. So the emulator holds ``<parent>/.<name>.lock`` with
``flock(LOCK_EX)`` for as long as it serves the link, and writes into it, after the marker line
that makes it one of biobalance's (:mod:`biobalance.io.lock_file`), its pid and the pty the
link points to:

- a second emulator on the same link finds the lock held and is refused;
- the kernel releases a ``flock`` when its process dies, SIGKILL included, so a lock file
  left by a killed emulator is free: the next emulator takes it, and a link still pointing
  where the file says (the dead emulator's own link) is replaced, while any other path there
  (a ``/dev/serial/by-id`` link, a file) is still refused and left untouched;
- a file of the user's at the lock file's path (no marker, or not a regular file) is refused
  and left untouched;
- ``run`` on a link whose lock file is free refuses it: its emulator is gone, and the pty
  name it points to may since have been given to another terminal.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from biobalance.config.errors import InputError
from biobalance.io.lock_file import lock_body, open_lock_file, write_lock_body

__all__ = ["LinkLock", "link_lock_path", "stale_link"]

#: [estimate] How long a link's lock is waited for before it counts as held: ``run``'s check
#: of a link (:func:`stale_link`) holds it for microseconds, an emulator for its whole run.
_WAIT_S = 0.2


def link_lock_path(link: Path) -> Path:
    """The lock file of an emulator link: ``<parent>/.<name>.lock``.

    Parameters
    ----------
    link : pathlib.Path
        The link.

    Returns
    -------
    pathlib.Path
    """
    link = Path(link).absolute()
    return link.parent / f".{link.name}.lock"


class LinkLock:
    """An emulator's hold on its link (module docstring).

    Parameters
    ----------
    link : pathlib.Path
        The link.
    fd : int
        The lock file, opened and locked.
    previous : str
        What the lock file said before (``"<pid> <target>"`` of an earlier holder, or "").
    """

    def __init__(self, link: Path, fd: int, previous: str) -> None:
        self.link = link
        self.path = link_lock_path(link)
        self._fd = fd
        self.previous = previous

    @classmethod
    def take(cls, link: Path) -> LinkLock:
        """Lock ``link`` for this process.

        Parameters
        ----------
        link : pathlib.Path
            The link to serve.

        Returns
        -------
        LinkLock

        Raises
        ------
        InputError
            The link is another live process's (its pid named), or the lock file cannot be
            made.
        """
        path = link_lock_path(link)
        for _ in range(3):
            fd = open_lock_file(path, str(link))  # a file there not of ours: refused, kept
            if not _flock(fd, fcntl.LOCK_EX, _WAIT_S):
                said = lock_body(fd)
                os.close(fd)
                pid = said.split(" ", 1)[0] if said else "?"
                raise InputError(
                    f"{link}: in use by another emulator (pid {pid}); stop it first or choose "
                    "another --link"
                )
            try:  # still the file at the path (not one an earlier holder removed meanwhile)
                if os.fstat(fd).st_ino == os.stat(path).st_ino:
                    return cls(Path(link), fd, lock_body(fd))
            except OSError:
                pass
            os.close(fd)
        raise InputError(f"{link}: cannot lock it (its lock file keeps changing)")

    def previous_target(self) -> str | None:
        """Where the link of the lock file's earlier holder pointed (a killed emulator's pty).

        Returns
        -------
        str or None
        """
        _, _, target = self.previous.partition(" ")
        return target or None

    def record(self, target: str) -> None:
        """Write this process's pid and the link's target into the lock file.

        Parameters
        ----------
        target : str
            The pty the link points to.
        """
        write_lock_body(self._fd, f"{os.getpid()} {target}")

    def release(self) -> None:
        """Remove the lock file (while still locked, only if it is still this one) and give
        the lock back. Called after the link itself is removed."""
        if self._fd < 0:
            return
        try:
            if os.fstat(self._fd).st_ino == os.stat(self.path).st_ino:
                self.path.unlink()
        except OSError:
            pass
        os.close(self._fd)
        self._fd = -1


def stale_link(port: str) -> str | None:
    """Whether ``port`` is an emulator's link left behind by a dead emulator.

    Parameters
    ----------
    port : str
        The path ``run`` is about to open.

    Returns
    -------
    str or None
        The pty the link points to, where ``port`` is a symlink with a lock file beside it that
        no process holds and that names that same pty; None otherwise (a device, a live
        emulator's link, any other link).
    """
    link = Path(port)
    path = link_lock_path(link)
    if not link.is_symlink() or not path.is_file():
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        if not _flock(fd, fcntl.LOCK_SH, 0.0):
            return None  # held: its emulator is alive
        target = os.readlink(link)
        _, _, said = lock_body(fd).partition(" ")
        return target if said == target else None
    except OSError:
        return None
    finally:
        os.close(fd)  # (releases the shared lock at once)


def _flock(fd: int, how: int, wait_s: float) -> bool:
    """``flock(fd, how)`` without blocking, tried again for up to ``wait_s`` [s]."""
    t_end = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(fd, how | fcntl.LOCK_NB)
            return True
        except OSError:
            if time.monotonic() >= t_end:
                return False
            time.sleep(0.01)
