"""Output folders, checked before any computation: one line naming the problem, not a
traceback after minutes of work.

:func:`check_out_dir` is what every command that writes a folder calls first: the path must be
(or be creatable as) a writable folder with room for what will be written, and a folder that
already holds another run is refused unless the user asked to replace it (``--overwrite``).
A folder is "a run" only when it holds the :data:`MARKER` file that every writer puts in the
folders it writes, never by common file names: a folder biobalance did not write (a
repository, a thesis) is never emptied, ``--overwrite`` or not.

:func:`claim_out_dir` is the writer's side: it checks the folder, takes its lock (one writer
per folder: a second one is refused in one line) and, where an old run is to be replaced,
gives a new folder beside it to write into; :meth:`OutDir.commit` swaps the new run in
(one ``renameat2`` exchange where the system has it), so an interrupt leaves the old run or
the new one, never neither. The new folder gets the old one's permissions, and a symlinked
folder is replaced where the link points, the link kept (it is the user's choice of where
runs go, a larger disk say, as a first run through it already writes there).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import errno
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

from biobalance.config.errors import InputError
from biobalance.io.lock_file import open_lock_file

__all__ = [
    "MARKER",
    "OutDir",
    "check_out_dir",
    "check_out_file",
    "claim_out_dir",
    "holds_run",
    "lock_out_dir",
    "lock_path",
    "write_marker",
]

#: The file every writer puts in the folders it writes: what makes a folder "a run" that
#: ``--overwrite`` may replace.
MARKER = ".biobalance-run"
_SPACE_MARGIN = 1.10  # [estimate] 10 % above the estimated size, for figures and rounding


def holds_run(folder: Path) -> bool:
    """Whether ``folder`` holds the output of a biobalance command (its :data:`MARKER`).

    Parameters
    ----------
    folder : pathlib.Path
        The folder.

    Returns
    -------
    bool
        True when the marker file is in it.
    """
    return (folder / MARKER).is_file()


def write_marker(folder: Path, command: str) -> None:
    """Mark ``folder`` as written by ``command`` (:data:`MARKER`, a small JSON file).

    Parameters
    ----------
    folder : pathlib.Path
        The folder (created if needed).
    command : str
        The command that writes it (``simulate``, ``run``, ...).
    """
    from biobalance import __version__
    from biobalance.io.atomic import atomic_write

    text = json.dumps({"written_by": "biobalance", "command": command, "version": __version__})
    atomic_write(folder / MARKER, text + "\n")


def lock_path(out: Path) -> Path:
    """The lock file of an output folder: beside it, so that it outlives a swap.

    Parameters
    ----------
    out : pathlib.Path
        The folder.

    Returns
    -------
    pathlib.Path
        ``<parent>/.<name>.lock``.
    """
    out = out.absolute()
    return out.parent / f".{out.name}.lock"


def _check_utf8(path: Path, option: str) -> None:
    """Refuse a path that is not UTF-8 text (bytes the file system takes, but no name):
    Parquet files (pyarrow) and the JSON records name their files in UTF-8, so a run
    written there could not be read back or named."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        shown = str(path).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
        raise InputError(f"{option} {shown}: the path is not UTF-8 text; choose another") from None


def _probe_writable(folder: Path, option: str, shown: Path) -> None:
    """Create and remove a file in ``folder``: the only test that also holds for root and
    for read-only mounts (``os.access`` answers yes to root whatever the mode)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".biobalance-probe.", suffix=".tmp")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if exc.errno == errno.ENOSPC:
            reason = "the disk is full"
        raise InputError(f"{option} {shown}: cannot write in {folder} ({reason})") from None


def _check_space(folder: Path, need_bytes: int, option: str, shown: Path) -> None:
    if need_bytes <= 0:
        return
    free = shutil.disk_usage(folder).free
    if need_bytes * _SPACE_MARGIN > free:
        raise InputError(
            f"{option} {shown}: about {need_bytes / 2**20:.0f} MiB to write, "
            f"{free / 2**20:.0f} MiB free on {folder}"
        )


def _check_writable(start: Path, option: str, shown: Path, need_bytes: int = 0) -> None:
    """Refuse ``shown`` where the first folder that exists on the way to ``start`` (the one
    it will be created in) is a file, cannot be written or lacks ``need_bytes`` of space."""
    base = start.absolute()
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise InputError(f"{option} {shown}: {base} is a file, not a folder")
    _probe_writable(base, option, shown)
    _check_space(base, need_bytes, option, shown)


def check_out_dir(
    out: Path,
    *,
    option: str = "--out",
    overwrite: bool = False,
    need_bytes: int = 0,
    reuse: bool = False,
) -> None:
    """Refuse an output folder that cannot take a new run, before anything is computed.

    Parameters
    ----------
    out : pathlib.Path
        The folder the command will write (it need not exist yet).
    option : str
        The option the user gave it with, for the message (``--out``).
    overwrite : bool
        Allow a folder that holds another run (``--overwrite``); the command then replaces
        it whole (:func:`claim_out_dir`).
    need_bytes : int
        The size of what will be written [bytes] (0: not checked).
    reuse : bool
        The command manages the folder's content itself (a resumable sweep): only the path,
        permissions and space are checked.

    Raises
    ------
    InputError
        One line: a file (or a file on the way) where the folder should be, a folder that
        cannot be written, a full disk, or a folder holding another run without
        ``overwrite`` (or a non-empty folder that holds no run), a path that is not UTF-8.
    """
    _check_utf8(out, option)
    if out.exists() and not out.is_dir():
        raise InputError(f"{option} {out}: is a file, not a folder")
    # Content before writability: an existing ``out`` is its own first existing folder, so
    # _check_writable's "is a file" cannot fire where this check can.
    if out.is_dir() and not reuse and any(out.iterdir()):
        if not holds_run(out):
            raise InputError(
                f"{option} {out}: folder is not empty and holds no biobalance run (no "
                f"{MARKER} file); choose a new or empty folder"
            )
        if not overwrite:
            raise InputError(
                f"{option} {out}: holds another run; give --overwrite to replace it "
                "or choose a new folder"
            )
    _check_writable(out, option, out, need_bytes)


def check_out_file(
    path: Path,
    *,
    option: str = "--out",
    overwrite: bool = True,
    beside: Sequence[Path] = (),
) -> None:
    """Refuse an output file that cannot be written, before anything is computed.

    Parameters
    ----------
    path : pathlib.Path
        The file (it need not exist).
    option : str
        The option the user gave it with.
    overwrite : bool
        Replace an existing file (``--overwrite``, or a command whose files are always
        replaced); False refuses one, ``path`` or one of ``beside``.
    beside : sequence of pathlib.Path
        The files the command writes next to ``path`` (a report beside its data).

    Raises
    ------
    InputError
        One line: a folder where the file should be, a file that exists (without
        ``overwrite``), a file on the way to its folder, a folder that cannot be written, a
        full disk, or a path that is not UTF-8.
    """
    _check_utf8(path, option)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder, not a file")
    for f in () if overwrite else (path, *beside):  # the first that exists is refused
        if f.is_symlink() or f.exists():
            which = "" if f == path else f"{f} "
            raise InputError(
                f"{option} {path}: {which}exists; give --overwrite to replace it or choose "
                "another name"
            )
    _check_writable(path.parent, option, path)


class OutDir:
    """An output folder claimed by this process (:func:`claim_out_dir`).

    Attributes
    ----------
    out : pathlib.Path
        The folder the user named.
    path : pathlib.Path
        Where to write: ``out`` itself for a new or empty folder, else a new hidden folder
        beside it that :meth:`commit` swaps in for the old run.
    """

    def __init__(self, out: Path, command: str, lock_fd: int) -> None:
        self.out = out
        self.command = command
        self._lock_fd = lock_fd
        self.path = out
        self._target = out  # the folder an old run is in (where a symlinked ``out`` points)
        self._staged = False
        self._done = False
        _HELD[str(lock_path(out))] = self
        atexit.register(self.release)

    def start(self) -> Path:
        """Make the folder to write into, marked; where an old run is replaced, beside it.

        Returns
        -------
        pathlib.Path
            :attr:`path`.
        """
        out = self.out
        try:
            if out.is_dir() and any(out.iterdir()):  # an old run (check_out_dir said so)
                # A symlinked folder is replaced where it lies, the user's link kept.
                target = self._target = _real(out)
                self.path = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.new-"))
                # the old folder's permissions, not mkdtemp's owner-only ones
                os.chmod(self.path, stat.S_IMODE(target.stat().st_mode))
                self._staged = True
                # A run that never commits (an error, Ctrl-C) leaves no new folder behind.
                atexit.register(self.abandon)
            else:
                out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{out}: cannot make the folder ({exc.strerror or exc})") from None
        write_marker(self.path, self.command)
        return self.path

    def commit(self) -> None:
        """Put the new run in place of the old one: one exchange of the two folders, then
        the old one removed. Stop requests wait until both folders are where they belong."""
        if self._done:
            return
        self._done = True
        if not self._staged:
            return
        old = None
        target = self._target
        with _signals_held():
            if _exchange(self.path, target):
                old = self.path  # the old run now lies where the new one was written
            else:
                old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-"))
                os.rename(target, old / "run")
                os.rename(self.path, target)
        shutil.rmtree(old, ignore_errors=True)

    def abandon(self) -> None:
        """Drop a new run that was not committed (the old one stays as it was)."""
        if self._staged and not self._done:
            self._done = True
            shutil.rmtree(self.path, ignore_errors=True)

    def release(self) -> None:
        """Give the folder's lock back and remove its lock file (at the process's exit too).

        The file is removed while still locked: a process that opened it meanwhile finds,
        once it has the lock, that the path no longer names its file, and tries again."""
        if self._lock_fd >= 0:
            path = lock_path(self.out)
            try:
                if os.fstat(self._lock_fd).st_ino == os.stat(path).st_ino:
                    path.unlink()
            except OSError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = -1
            if _HELD.get(str(path)) is self:
                del _HELD[str(path)]

    @contextlib.contextmanager
    def writing(self):
        """:meth:`start`, then :meth:`commit` when the block ends well, :meth:`abandon` when
        it raises (Ctrl-C included); the lock is released at the end.

        Yields
        ------
        pathlib.Path
            Where to write.
        """
        path = self.start()
        try:
            yield path
        except BaseException:
            self.abandon()
            raise
        else:
            self.commit()
        finally:
            self.release()


def claim_out_dir(
    out: Path,
    *,
    command: str,
    option: str = "--out",
    overwrite: bool = False,
    need_bytes: int = 0,
) -> OutDir:
    """Check an output folder (:func:`check_out_dir`) and take its lock: one writer per folder.

    Parameters
    ----------
    out : pathlib.Path
        The folder.
    command : str
        The writing command, recorded in the :data:`MARKER`.
    option : str
        The option that named it, for messages.
    overwrite : bool
        Replace an old run (a folder with the marker).
    need_bytes : int
        The size of what will be written [bytes] (0: not checked).

    Returns
    -------
    OutDir
        Write under :meth:`OutDir.start`'s folder (or in :meth:`OutDir.writing`'s block).

    Raises
    ------
    InputError
        What :func:`check_out_dir` refuses, and a folder another process is writing.
    """
    check_out_dir(out, option=option, overwrite=overwrite, need_bytes=need_bytes)
    fd = _lock(lock_path(out), option, out)
    # Checked again under the lock: a writer that finished meanwhile may have left a run.
    try:
        check_out_dir(out, option=option, overwrite=overwrite, need_bytes=0)
    except BaseException:
        os.close(fd)
        raise
    return OutDir(out, command, fd)


def lock_out_dir(out: Path) -> OutDir:
    """Take an output folder's lock only (a writer that manages its folder's content itself,
    a resumable sweep): one writer per folder.

    Parameters
    ----------
    out : pathlib.Path
        The folder (``--out`` in messages).

    Returns
    -------
    OutDir
        Holds the lock until :meth:`OutDir.release` or the process's end.

    Raises
    ------
    InputError
        A folder another process is writing.
    """
    return OutDir(out, "biobalance", _lock(lock_path(out), "--out", out))


_HELD: dict[str, OutDir] = {}  # lock file -> this process's holder


def _lock(path: Path, option: str, out: Path) -> int:
    import fcntl

    # One owner per folder is one *process*: a command run again in this process (a test's,
    # a notebook's) takes over the lock its earlier run still holds.
    earlier = _HELD.pop(str(path), None)
    if earlier is not None:
        earlier.release()
    for _ in range(3):
        # a file at the lock's path that biobalance did not write is refused and kept
        fd = open_lock_file(path, f"{option} {out}")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError(
                f"{option} {out}: another biobalance process is writing this folder; wait "
                "for it or choose another folder"
            ) from None
        try:  # the lock file still the one at the path (not one removed under us)
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                return fd
        except OSError:
            pass
        os.close(fd)
    raise InputError(f"{option} {out}: cannot lock it (its lock file keeps changing)")


def _real(out: Path) -> Path:
    """The folder ``out`` names: where it points when it is a symlink, else itself."""
    out = out.absolute()
    return Path(os.path.realpath(out)) if out.is_symlink() else out


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the system
    cannot (then nothing was done)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM held back (delivered after the block) in the main thread."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
