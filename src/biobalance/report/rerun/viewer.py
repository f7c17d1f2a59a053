"""Where a recording is shown: a viewer spawned here, a viewer (or Rerun Relay) elsewhere, or a
web viewer served from this process for browsers on other machines.

- ``spawn``: start the native Rerun viewer on this machine (needs a display; without one the
  command ends at once with one line naming ``--save``, instead of the viewer's own errors);
- ``connect``: stream to a viewer or Rerun Relay that is already listening, by its URL
  (``rerun+http://HOST:9876/proxy``; ``HOST:PORT`` or a bare port is expanded to that), e.g.
  a viewer on a laptop (``rerun``) reached from a robot's computer over the network;
- ``serve_web``: host a Rerun Relay (gRPC, port 9876) and Rerun's web viewer (HTTP, port 9090)
  in this process, on every interface, so that a browser anywhere opens
  ``http://THIS-HOST:9090``; the command keeps serving after it has sent the run until it
  is interrupted (Ctrl-C). Needs rerun-sdk >= 0.47 (its ``RelayServerSink``).
"""

from __future__ import annotations

import os
import re
import socket
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from biobalance.config.errors import InputError
from biobalance.envs.render import has_display

__all__ = ["GRPC_PORT", "WEB_PORT", "Viewer", "connect_url"]

GRPC_PORT = 9876  # Rerun's own default for its gRPC server
WEB_PORT = 9090  # and for its web viewer
_URL = re.compile(r"^rerun(\+https?)?://[^/\s]+/(proxy|relay)$")


def connect_url(address: str, option: str = "--connect") -> str:
    """A viewer's or Relay's gRPC URL from what a user types.

    Parameters
    ----------
    address : str
        ``rerun+http://HOST:PORT/proxy`` (or ``/relay``, ``rerun://``, ``rerun+https://``) as
        it is, ``HOST:PORT``, ``HOST`` (port 9876) or ``PORT`` (this machine).
    option : str
        The option's name, for the message.

    Returns
    -------
    str
        ``rerun+http://HOST:PORT/proxy`` or the URL given.

    Raises
    ------
    InputError
        For anything else.
    """
    a = address.strip()
    if "://" in a and _URL.match(a):
        return a
    host, _, port = a.rpartition(":") if ":" in a else ("", "", a)
    if not port.isdigit() and not host:
        host, port = a, str(GRPC_PORT)
    bad_port = not port.isdigit() or not 0 < int(port) < 65536
    if "://" in a or bad_port or any(c in host for c in "/ "):
        raise InputError(
            f"{option}: '{address}' is not a Rerun URL (rerun+http://HOST:PORT/proxy, "
            "HOST:PORT or PORT)"
        )
    return f"rerun+http://{host or '127.0.0.1'}:{port}/proxy"


@dataclass(frozen=True)
class Viewer:
    """The live destinations of a recording (module docstring); none of them is a file.

    Attributes
    ----------
    spawn : bool
        A native viewer on this machine.
    connect : str or None
        The URL of a listening viewer or Relay (:func:`connect_url`).
    serve_web : bool
        A Relay and a web viewer served from this process.
    bind : str
        The address the served ports listen on (every interface by default).
    grpc_port, web_port : int
        Their ports.
    """

    spawn: bool = False
    connect: str | None = None
    serve_web: bool = False
    bind: str = "0.0.0.0"
    grpc_port: int = GRPC_PORT
    web_port: int = WEB_PORT

    @property
    def live(self) -> bool:
        """Whether there is any destination."""
        return self.spawn or self.connect is not None or self.serve_web

    def check(self, save_option: str = "--save") -> None:
        """Refuse, at once and in one line, what cannot work here (before anything is run or
        written).

        Parameters
        ----------
        save_option : str
            The command's option that saves an ``.rrd`` file instead, for the message.

        Raises
        ------
        InputError
            Without rerun-sdk (the ``viz`` extra); a native viewer without a display; a
            viewer elsewhere that does not answer; a web viewer with an SDK too old for it.
        """
        from biobalance.config.extras import require

        if self.spawn and not has_display():  # first: it needs no import, so it is quick
            raise InputError(
                "no display here for the Rerun viewer (DISPLAY and WAYLAND_DISPLAY are unset): "
                f"use {save_option} FILE.rrd and open it elsewhere with `rerun FILE.rrd`, or "
                "serve it to a browser (--serve-web) or a viewer elsewhere (--connect URL)"
            )
        rr = require("rerun", "viz", "a Rerun recording")
        if self.connect is not None:
            _answers(self.connect)
        if self.serve_web and not hasattr(rr, "RelayServerSink"):
            raise InputError(
                f"a web viewer needs rerun-sdk >= 0.47 (this is {rr.__version__}): "
                "pip install -U rerun-sdk"
            )

    def sinks(self, rec: Any) -> list[Any]:
        """The stream's sinks for these destinations (a spawned viewer is started here).

        Parameters
        ----------
        rec : rerun.RecordingStream
            The recording.

        Returns
        -------
        list
            ``rerun`` sinks for ``set_sinks``.

        Raises
        ------
        InputError
            The viewer cannot start, or a served port is taken.
        """
        import rerun as rr

        sinks: list[Any] = []
        if self.spawn:
            _spawn_viewer(rec)
            sinks.append(rr.GrpcSink())
        if self.connect is not None:
            sinks.append(rr.GrpcSink(self.connect))
        if self.serve_web:
            _port_free(self.bind, self.grpc_port, "the Rerun Relay")
            _port_free(self.bind, self.web_port, "the web viewer")
            sinks.append(rr.RelayServerSink(self.bind, self.grpc_port))
        return sinks

    def start_web(self) -> str | None:
        """Serve the web viewer (after the sinks are set), connected to this process's Relay.

        Returns
        -------
        str or None
            The address a browser opens, None without ``serve_web``.
        """
        if not self.serve_web:
            return None
        import rerun as rr

        relay = f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"
        rr.serve_web_viewer(
            bind_ip=self.bind, web_port=self.web_port, open_browser=False, connect_to=relay
        )
        host = socket.gethostname() if self.bind in ("0.0.0.0", "::") else self.bind
        return f"http://{host}:{self.web_port}/?url=rerun%2Bhttp://{host}:{self.grpc_port}/proxy"


def _answers(url: str, timeout_s: float = 3.0) -> None:
    """Refuse a viewer URL nothing listens at (before a run, instead of Rerun's own errors
    after it)."""
    parsed = urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "https://", 1))
    host = parsed.hostname or "127.0.0.1"
    port = parsed.port or (443 if parsed.scheme == "https" else GRPC_PORT)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise InputError(
            f"{url}: no Rerun viewer answers at {host}:{port} ({exc.strerror or exc}); "
            "start one there (`rerun`) or check the address"
        ) from None


def _port_free(bind: str, port: int, what: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((bind, port))
        except OSError:
            raise InputError(
                f"--serve-web: port {port} for {what} is in use here (another viewer or "
                "recording is serving)"
            ) from None


def _spawn_viewer(rec: Any) -> None:
    """Start a Rerun viewer: the one rerun-sdk installed beside this Python first (a venv's
    ``bin`` need not be on PATH), else the one on PATH."""
    here = str(Path(sys.executable).parent)
    if (Path(here) / "rerun").is_file() and here not in os.environ.get("PATH", "").split(
        os.pathsep
    ):
        os.environ["PATH"] = here + os.pathsep + os.environ.get("PATH", "")
    try:
        rec.spawn(connect=False)
    except RuntimeError as exc:
        text = str(exc).strip()
        first = text.splitlines()[0] if text else type(exc).__name__
        raise InputError(f"cannot open a Rerun viewer ({first}); use a .rrd file") from None
