"""The options that send a run to a Rerun viewer elsewhere: ``--rerun-connect URL`` and
``--rerun-serve-web`` (on ``simulate``, ``emulate`` and ``run``, beside ``--rerun`` and
``--rerun-save``), and what they become (:class:`~biobalance.report.rerun.viewer.Viewer`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console

if TYPE_CHECKING:
    from biobalance.report.rerun.viewer import Viewer

__all__ = ["RerunConnectOpt", "RerunServeWebOpt", "hold_until_interrupted", "viewer_of"]

err = Console(stderr=True, soft_wrap=True)

RerunConnectOpt = Annotated[
    str | None,
    typer.Option(
        "--rerun-connect",
        metavar="URL",
        help="Send the run to a Rerun viewer already listening elsewhere (start one with "
        "`rerun` on your laptop): rerun+http://HOST:9876/proxy, HOST:PORT or PORT. Needs "
        "[viz].",
    ),
]
RerunServeWebOpt = Annotated[
    bool,
    typer.Option(
        "--rerun-serve-web",
        help="Serve the run to browsers on other machines: a web viewer at "
        "http://THIS-HOST:9090 (and Rerun's gRPC on 9876), kept up after the run until "
        "Ctrl-C. Needs [viz].",
    ),
]


def viewer_of(
    spawn: bool, connect: str | None, serve_web: bool, option: str = "--rerun-connect"
) -> Viewer | None:
    """The live destinations the options ask for, checked at once (one line if they cannot
    work here).

    Parameters
    ----------
    spawn : bool
        ``--rerun``: a viewer on this machine.
    connect : str or None
        ``--rerun-connect``'s value.
    serve_web : bool
        ``--rerun-serve-web``.
    option : str
        The connect option's name, for the message.

    Returns
    -------
    Viewer or None
        None when no live destination is asked for.

    Raises
    ------
    InputError
        A malformed URL, no rerun-sdk, no display for ``--rerun``.
    """
    if not (spawn or connect is not None or serve_web):
        return None
    from biobalance.report.rerun.viewer import Viewer, connect_url

    url = None if connect is None else connect_url(connect, option)
    viewer = Viewer(spawn=spawn, connect=url, serve_web=serve_web)
    save = "--save" if option == "--connect" else "--rerun-save"
    viewer.check(save_option=save)
    return viewer


def hold_until_interrupted(url: str) -> None:
    """Keep serving a sent run until Ctrl-C (``Recorder.close``'s ``hold``).

    Parameters
    ----------
    url : str
        Where a browser opens the web viewer.
    """
    err.print(f"serving the run at {url} (Ctrl-C to stop)", markup=False, highlight=False)
    while True:
        time.sleep(3600)
