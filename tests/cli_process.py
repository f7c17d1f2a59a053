"""The command line in processes forked from one warm process: ``run`` and ``Popen`` as
:mod:`subprocess` has them, for ``python -m biobalance.cli ...``.

A test that runs a command as a user does (its exit status, its stdout and stderr, signals
sent to its pid) would pay, every time, the interpreter's start, the package's imports and
numba's first dispatch, which loads numba's lowering registries: about a second, more than
many of the commands themselves take. Here a server per test process imports
the package and makes numba's first dispatch once, then forks a child per command. The child is
a new process with its own pid, working directory, environment, standard streams and exit
status; it runs ``biobalance.cli`` as ``python -m`` does (``runpy``, ``sys.argv``, ``sys.path[0]``
the working directory), so what a test sees is what the same command line gives.

What a fork cannot change is what the package and its libraries read at import (numba's cache
and threads, numpy's CPU features, matplotlib's backend, the Python path, ...): each different
set of :data:`READ_AT_IMPORT` gets its own server, started with that environment. Any other
command line runs as a real subprocess, and so does every command where ``TEST_REAL_PROCESSES=1``
is set or the system is not Linux (the server's sequenced-packet socket and fd passing).

One thing the children of a server share, where real processes would each draw their own: the
string hash seed (``PYTHONHASHSEED``), so an output that depended on set order would not vary
between them; the golden cases' baselines were recorded by real processes, and a run with
``TEST_REAL_PROCESSES=1`` draws a seed per command.
"""

from __future__ import annotations

import atexit
import io
import json
import os
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

PREFIX = [sys.executable, "-m", "biobalance.cli"]
CONSOLE_SCRIPT = str(Path(sys.executable).parent / "biobalance")
MAX_REQUEST = 1 << 16  # bytes of a request (its command line and environment); larger: real

#: Environment variables read at import by the interpreter, the package or its libraries.
READ_AT_IMPORT = (
    "NUMBA_", "NPY_", "NUMPY_", "SCIPY_", "OPENBLAS_", "GOTO_", "OMP_", "KMP_", "MKL_", "MPL",
    "MUJOCO_", "DASK_", "TYPER_", "PYTHON", "BIOBALANCE_", "XDG_", "HOME", "TMPDIR", "LD_",
    "MALLOC_", "GLIBC_TUNABLES", "TZ", "LANG", "LC_", "COLUMNS", "LINES", "TERM", "COLORTERM",
    "TTY_", "NO_COLOR", "FORCE_COLOR",
)  # fmt: skip


def _command(argv) -> tuple[str, list[str]] | None:
    """("module", the arguments after ``python -m biobalance.cli``) or ("script", those after
    the console script), else None."""
    argv = [os.fspath(a) for a in argv] if isinstance(argv, list | tuple) else None
    if argv is None or os.environ.get("TEST_REAL_PROCESSES") or sys.platform != "linux":
        return None
    if argv[:3] == PREFIX:
        return "module", argv[3:]
    if argv[:1] == [CONSOLE_SCRIPT]:
        return "script", argv[1:]
    return None


def _read_at_import(env: dict[str, str]) -> tuple[tuple[str, str], ...]:
    return tuple(sorted((k, v) for k, v in env.items() if k.startswith(READ_AT_IMPORT)))


# --- the server ---------------------------------------------------------------------------------


def serve(path: str) -> None:
    """Import, warm numba, then fork a child per request until stdin closes."""
    start_env = dict(os.environ)
    import numba

    import biobalance.cli.main
    import biobalance.io.run_folder  # noqa: F401  (what most commands write through)

    numba.njit(lambda x: x + 1)(1)  # numba's first dispatch: its registries, once
    # A fork copies only the forking thread: with another one running, a lock it held would stay
    # held in every child.
    if threading.active_count() != 1:
        raise RuntimeError(f"the server has threads before forking: {threading.enumerate()}")
    # What the imports added to the environment (the package's numba cache folder): a child's
    # environment gets it where its own lacks it, as its imports would have set it.
    added = {k: v for k, v in os.environ.items() if k not in start_env}
    # The path without `-c`'s '' and this folder: the child puts its own first entry in front.
    here = str(Path(__file__).parent)
    base_path = [p for p in sys.path if p not in ("", here)]
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    listener.bind(path)
    listener.listen(64)
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ, "accept")
    sel.register(sys.stdin, selectors.EVENT_READ, "stdin")
    exited, wake = os.pipe()  # a child's exit wakes the loop (SIGCHLD, through this pipe)
    os.set_blocking(wake, False)
    signal.set_wakeup_fd(wake)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    sel.register(exited, selectors.EVENT_READ, "exited")
    waiting: dict[int, socket.socket] = {}
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    while True:
        for key, _ in sel.select():
            if key.data == "exited":
                os.read(exited, 4096)
            elif key.data == "stdin":
                if not sys.stdin.readline():
                    return
            elif key.data == "accept":
                conn, _ = listener.accept()
                fds: list[int] = []
                try:  # a client that goes away, or a bad request, ends only its own request
                    conn.settimeout(10.0)
                    # twice the client's limit: its check counts the command and environment only
                    msg, fds, _, _ = socket.recv_fds(conn, 2 * MAX_REQUEST, 3)
                    request = json.loads(msg)
                    pid = os.fork()
                    if pid == 0:
                        signal.set_wakeup_fd(-1)
                        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                        sel.close()
                        os.close(exited)
                        os.close(wake)
                        listener.close()
                        for other in waiting.values():
                            other.close()
                        conn.close()
                        _child(request, fds, base_path, added)  # never returns
                    waiting[pid] = conn
                    conn.sendall(json.dumps({"pid": pid}).encode())
                except (OSError, ValueError, KeyError) as exc:
                    try:
                        conn.sendall(json.dumps({"error": repr(exc)}).encode())
                    except OSError:
                        pass
                    if conn not in waiting.values():
                        conn.close()
                finally:
                    for fd in fds:
                        os.close(fd)
        while waiting:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            conn = waiting.pop(pid, None)
            if conn is not None:
                try:
                    conn.sendall(json.dumps({"status": status}).encode())
                except OSError:
                    pass
                conn.close()


def _child(request: dict, fds: list[int], base_path: list[str], added: dict) -> None:
    """The command, in the forked child: its streams, folder, environment, signals and path,
    then ``biobalance.cli``, then the interpreter's own exit (threads, atexit, the flush)."""
    import runpy
    import traceback

    code = 1
    try:
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
        for fd in set(fds):
            if fd > 2:
                os.close(fd)
        # stdin as CPython opens it: buffered, no newline translation, the same encoding
        sys.stdin = io.TextIOWrapper(
            io.BufferedReader(io.FileIO(0, "r", closefd=False)),
            encoding=sys.__stdin__.encoding,
            errors=sys.__stdin__.errors,
            newline="\n",
        )
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        for k, v in added.items():
            os.environ.setdefault(k, v)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        how, args = request["command"]
        interrupted = False
        try:
            if how == "module":  # as `python -m`: the folder first on the path
                sys.argv = ["-m", *args]
                sys.path[:] = [os.getcwd(), *base_path]
                runpy.run_module("biobalance.cli", run_name="__main__", alter_sys=True)
            else:  # as the console script: its folder first
                sys.argv = [CONSOLE_SCRIPT, *args]
                sys.path[:] = [os.path.dirname(CONSOLE_SCRIPT), *base_path]
                from biobalance.cli.main import main

                main()
            code = 0
        except SystemExit as e:
            if e.code is None or isinstance(e.code, int):
                code = e.code or 0
            else:
                print(e.code, file=sys.stderr)
                code = 1
        except KeyboardInterrupt:
            traceback.print_exc()
            interrupted = True
        except BaseException:
            traceback.print_exc()
            code = 1
        # The interpreter's exit: non-daemon threads (after threading's own exit hooks, which
        # stop idle executors), then atexit, then the streams' flush (120 where it fails).
        threading._shutdown()
        atexit._run_exitfuncs()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                code = code or 120
        if interrupted:  # as Python ends on an unhandled Ctrl-C: by the signal
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGINT)
    except BaseException:
        traceback.print_exc()
    finally:
        os._exit(code)


# --- the client ---------------------------------------------------------------------------------


class _Server:
    def __init__(self, env: dict[str, str]) -> None:
        # A Unix socket's path has at most 107 bytes: a long TMPDIR falls back to /tmp.
        short = len(tempfile.gettempdir()) < 80 or not os.path.isdir("/tmp")
        self.folder = tempfile.mkdtemp(prefix="cli-", dir=None if short else "/tmp")
        self.path = os.path.join(self.folder, "s")
        self.env = env
        tests = str(Path(__file__).parent)
        self.proc = subprocess.Popen(
            [sys.executable, "-c",
             f"import sys; sys.path.insert(0, {tests!r}); import cli_process; "
             f"cli_process.serve({self.path!r})"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=self.env,
        )  # fmt: skip
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the command-line server did not start")
        atexit.register(self.close)

    def close(self) -> None:
        self.proc.stdin.close()  # the server returns when its stdin ends
        self.proc.wait(timeout=30)
        self.proc.stdout.close()
        shutil.rmtree(self.folder, ignore_errors=True)


_servers: dict[tuple, _Server] = {}
_lock = threading.Lock()


def _server_for(env: dict[str, str]) -> _Server:
    """The server whose imports saw the same :data:`READ_AT_IMPORT` as ``env``: one per
    such environment (most tests: the test process's own)."""
    key = _read_at_import(env)
    with _lock:
        server = _servers.get(key)
        if server is None or server.proc.poll() is not None:
            server = _servers[key] = _Server(env)
        return server


def _fd_for(spec, mode: str, default: int) -> tuple[int, object]:
    """(the child's fd, what the parent keeps: a pipe end to read/write, or None)."""
    if spec == subprocess.PIPE:
        r, w = os.pipe()
        return (w, r) if mode == "r" else (r, w)
    if spec == subprocess.DEVNULL:
        return os.open(os.devnull, os.O_RDWR), None
    if spec is None:
        return os.dup(default), None
    fd = spec if isinstance(spec, int) else spec.fileno()
    return os.dup(fd), None


class Popen:
    """:class:`subprocess.Popen` for a command line: a child forked from the server for its
    environment where :func:`_command` knows the command line, a real process otherwise (also
    for a request over :data:`MAX_REQUEST` or a stream left to a terminal, whose kind the
    server's streams cannot take on)."""

    def __new__(cls, args, **kwargs):
        command = _command(args)
        env = kwargs.get("env")
        known = {"stdin", "stdout", "stderr", "text", "cwd", "env", "universal_newlines"}
        streams = ("stdin", "stdout", "stderr")
        if (
            command is None
            or set(kwargs) - known
            or len(json.dumps([command, dict(os.environ if env is None else env)])) > MAX_REQUEST
            or any(kwargs.get(n) is None and os.isatty(fd) for fd, n in enumerate(streams))
        ):
            return subprocess.Popen(args, **kwargs)
        return super().__new__(cls)

    def __init__(self, args, stdin=None, stdout=None, stderr=None, text=False, cwd=None,
                 env=None, universal_newlines=None):  # fmt: skip
        self.args = args
        self.returncode: int | None = None
        self._lock = threading.Lock()
        cwd = os.path.abspath(os.fspath(cwd) if cwd is not None else os.getcwd())
        if not os.path.isdir(cwd):  # as subprocess: the caller's error, not the child's
            raise FileNotFoundError(2, "No such directory", cwd)
        text = bool(text or universal_newlines)
        kept: list[int] = []
        fds: list[int] = []
        try:
            for spec, mode, default in ((stdin, "w", 0), (stdout, "r", 1)):
                child, keep = _fd_for(spec, mode, default)
                fds.append(child)
                kept.append(keep)
            if stderr == subprocess.STDOUT:
                fds.append(os.dup(fds[1]))
                kept.append(None)
            else:
                child, keep = _fd_for(stderr, "r", 2)
                fds.append(child)
                kept.append(keep)
            env = dict(os.environ if env is None else env)
            request = {"command": _command(args), "cwd": cwd, "env": env}
            self._conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            try:
                self._conn.connect(_server_for(env).path)
                socket.send_fds(self._conn, [json.dumps(request).encode()], fds)
                self._conn.settimeout(60.0)
                reply = json.loads(self._conn.recv(1 << 16) or b'{"error": "no reply"}')
                self._conn.settimeout(None)
            except BaseException:
                self._conn.close()
                raise
            if "pid" not in reply:
                self._conn.close()
                raise RuntimeError(f"the command-line server refused {args!r}: {reply['error']}")
        except BaseException:
            for fd in kept:
                if fd is not None:
                    os.close(fd)
            raise
        finally:
            for fd in fds:
                os.close(fd)
        self.pid = reply["pid"]
        # as subprocess opens its ends of the pipes: buffered, text ones writing through
        keep_in, keep_out, keep_err = kept
        self.stdin = None if keep_in is None else open(keep_in, "wb")
        if text and self.stdin is not None:
            self.stdin = io.TextIOWrapper(self.stdin, write_through=True)
        self.stdout = None if keep_out is None else open(keep_out, "r" if text else "rb")
        self.stderr = None if keep_err is None else open(keep_err, "r" if text else "rb")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            for f in (self.stdout, self.stderr):
                if f is not None:
                    f.close()
        finally:
            try:
                if self.stdin is not None:
                    self.stdin.close()
            except BrokenPipeError:
                pass
            finally:
                self.wait()

    def _status(self, timeout: float | None) -> int | None:
        """The exit status once the server has sent it (waiting up to ``timeout``)."""
        with self._lock:
            if self.returncode is None:
                self._conn.settimeout(timeout)
                try:
                    msg = self._conn.recv(1 << 16)
                except (TimeoutError, BlockingIOError):
                    return None
                finally:
                    self._conn.settimeout(None)
                if not msg:
                    raise RuntimeError(f"the command-line server ended before {self.args!r}")
                self.returncode = os.waitstatus_to_exitcode(json.loads(msg)["status"])
                self._conn.close()
            return self.returncode

    def poll(self) -> int | None:
        return self._status(0.0)

    def wait(self, timeout: float | None = None) -> int:
        code = self._status(timeout)
        if code is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return code

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # it ended before the server said so
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def communicate(self, input=None, timeout: float | None = None):
        """As :meth:`subprocess.Popen.communicate`: write ``input`` and read both streams to
        their end (each on a thread of its own, so that a timeout holds for all of it), then
        wait for the exit."""
        if not hasattr(self, "_threads"):
            self._read: dict[str, object] = {}
            self._failed: list[BaseException] = []
            jobs = [(self._drain, (n, getattr(self, n))) for n in ("stdout", "stderr")]
            jobs.append((self._feed, (input,)))
            self._threads = [threading.Thread(target=f, args=a, daemon=True) for f, a in jobs]
            for t in self._threads:
                t.start()
        t_end = None if timeout is None else time.monotonic() + timeout
        for t in self._threads:
            t.join(None if t_end is None else max(0.0, t_end - time.monotonic()))
            if t.is_alive():
                raise subprocess.TimeoutExpired(self.args, timeout)
        if self._failed:
            raise self._failed[0]
        self.wait(None if t_end is None else max(0.0, t_end - time.monotonic()))
        return self._read.get("stdout"), self._read.get("stderr")

    def _drain(self, name: str, f) -> None:
        if f is None:
            return
        try:
            self._read[name] = f.read()
        except BaseException as exc:
            self._failed.append(exc)
        finally:
            f.close()

    def _feed(self, input) -> None:
        if self.stdin is None:
            return
        try:
            if input:
                self.stdin.write(input)
            self.stdin.close()
        except BrokenPipeError:  # it ended without reading all of it, as subprocess allows
            pass
        except BaseException as exc:
            self._failed.append(exc)


def run(args, *, input=None, capture_output=False, timeout=None, check=False, **kwargs):
    """:func:`subprocess.run` for a command line (see :class:`Popen`)."""
    if capture_output:
        kwargs["stdout"] = kwargs["stderr"] = subprocess.PIPE
    if input is not None:
        kwargs["stdin"] = subprocess.PIPE
    with Popen(args, **kwargs) as proc:  # a forked child, or a real process
        try:
            out, err = proc.communicate(input, timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()  # then only the exit, as subprocess.run: a descendant may hold the pipes
            proc.wait()
            raise
    result = subprocess.CompletedProcess(args, proc.returncode, out, err)
    if check:
        result.check_returncode()
    return result
