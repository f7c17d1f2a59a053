"""``biobalance view``: a run folder as a Rerun recording, opened in the viewer or saved.

Any run folder works (``simulate --out``, ``run``/``emulate`` logs): every column of
``trajectory.csv`` (and ``ground_reaction.csv`` when present) becomes a time series, and the
robot file the summary names is drawn in 3-D at the logged angles
(:mod:`biobalance.report.rerun`). Bad input (no folder, a malformed CSV, a robot file that is
gone, a ``--save`` path in a missing folder, no ``rerun-sdk``) is one line, exit 2, nothing
written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

__all__ = ["register", "view"]

err = Console(stderr=True, soft_wrap=True)
out = Console()


def register(app: typer.Typer) -> None:
    """Add the ``view`` command to ``app``.

    Parameters
    ----------
    app : typer.Typer
        The ``biobalance`` command (``cli.main.app``).
    """
    app.command("view")(view)


def view(
    run_dir: Annotated[
        Path, typer.Argument(help="Run folder with trajectory.csv and summary.json.")
    ],
    save: Annotated[
        Path | None,
        typer.Option(
            "--save",
            metavar="FILE.rrd",
            help="Write the recording to this file instead of opening a viewer (open it "
            "later, anywhere, with `rerun FILE.rrd`).",
        ),
    ] = None,
    connect: Annotated[
        str | None,
        typer.Option(
            "--connect",
            metavar="URL",
            help="Send the run to a Rerun viewer already listening elsewhere (`rerun` on your "
            "laptop): rerun+http://HOST:9876/proxy, HOST:PORT or PORT.",
        ),
    ] = None,
    serve_web: Annotated[
        bool,
        typer.Option(
            "--serve-web",
            help="Serve the run to browsers on other machines: a web viewer at "
            "http://THIS-HOST:9090 (and Rerun's gRPC on 9876), until Ctrl-C.",
        ),
    ] = False,
    robot_file: Annotated[
        bool,
        typer.Option(
            "--robot-file",
            help="Draw the robot from its own MJCF or URDF file with Rerun's loader (feet "
            "fixed; a run whose feet move keeps the default drawing).",
        ),
    ] = False,
) -> None:
    """Open a run in the Rerun viewer: every signal over time [SI units], the robot in 3-D.

    Without --save, --connect or --serve-web a viewer opens on this machine, which needs a
    display; on a machine without one (a robot's computer, a cluster) use one of those.

    \f
    Parameters
    ----------
    run_dir : Path
        The run folder.
    save : Path, optional
        The ``.rrd`` file to write; without it (and without ``connect`` or ``serve_web``) a
        viewer is spawned.
    connect : str, optional
        A listening viewer's URL.
    serve_web : bool
        Serve a web viewer from this process until Ctrl-C.
    robot_file : bool
        The robot drawn by Rerun's own MJCF/URDF loader, where that works.
    """
    from biobalance.cli.rerun_options import hold_until_interrupted, viewer_of

    spawn = save is None and connect is None and not serve_web
    viewer = viewer_of(spawn, connect, serve_web, option="--connect")  # before rerun loads
    from biobalance.report.rerun import record_run_folder

    status = err.status(f"recording {run_dir} ...")

    def hold(url: str) -> None:
        status.stop()  # sent: the spinner gives way to the address
        hold_until_interrupted(url)

    with status:
        written = record_run_folder(
            run_dir, save=save, viewer=viewer, hold=hold, robot_file=robot_file
        )
    where = "the Rerun viewer" if connect is None else connect
    out.print(f"wrote {written}" if written else f"sent {run_dir} to {where}")
