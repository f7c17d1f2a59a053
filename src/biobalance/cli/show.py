"""``biobalance animate`` and ``biobalance view``: a run folder shown, as a GIF or MP4
(:mod:`biobalance.report.animation`) or as a Rerun recording opened in the viewer or saved
(:mod:`biobalance.report.rerun`).

Any run folder works (``simulate --out``, ``run``/``emulate`` logs); in the viewer every column
of ``trajectory.csv`` (and ``ground_reaction.csv`` when present) is a time series, and the
robot file the summary names is drawn in 3-D at the logged angles. Bad input (no run folder,
a malformed trajectory.csv, a robot file that is gone, an unsupported format, no ffmpeg for
.mp4, no OpenGL backend for --render, a ``--save`` path in a missing folder, no ``rerun-sdk``)
raises InputError, which the CLI prints as one line ``error: ...`` and exits 2; nothing is
written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from biobalance.cli.options import (
    CONNECT_HELP,
    SERVE_WEB_HELP,
    LazyProgress,
    err,
    hold_until_interrupted,
    out,
    viewer_of,
)

__all__ = ["animate", "register", "view"]


RunDirArg = Annotated[Path, typer.Argument(help="Run folder with trajectory.csv and summary.json.")]


def register(app: typer.Typer) -> None:
    """Add the ``animate`` and ``view`` commands to ``app`` (``cli.main.app``)."""
    app.command("animate")(animate)
    app.command("view")(view)


def animate(
    run_dir: RunDirArg,
    out_file: Annotated[
        Path, typer.Option("--out", help="Animation to write: .gif or .mp4 (needs ffmpeg).")
    ],
    fps: Annotated[float, typer.Option("--fps", help="Frame rate of the file [1/s].")] = 30.0,
    speed: Annotated[
        float, typer.Option("--speed", help="Playback speed: 0.5 = slow motion, 2 = twice.")
    ] = 1.0,
    render: Annotated[
        bool,
        typer.Option(
            "--render",
            help="Draw the robot with MuJoCo's offscreen renderer (needs EGL or OSMesa).",
        ),
    ] = False,
    start: Annotated[
        float | None,
        typer.Option("--start", help="First time shown [s] (default: the run's start)."),
    ] = None,
    end: Annotated[
        float | None,
        typer.Option("--end", help="Last time shown [s] (default: the run's end)."),
    ] = None,
) -> None:
    """Animate a run: the robot from the side next to its ankle angle, frame by frame.

    \f
    Parameters
    ----------
    run_dir : Path
        The run folder.
    out_file : Path
        The ``.gif`` or ``.mp4`` to write.
    fps : float
        Frames per second of the file.
    speed : float
        Playback speed.
    render : bool
        MuJoCo's offscreen renderer instead of the line drawing.
    start, end : float, optional
        First and last time shown [s].

    Prints ``wrote FILE (N frames at FPS fps, HOW)``; warnings go to stderr
    (:func:`biobalance.report.animation.animate`).
    """
    import math

    from biobalance.config.errors import InputError
    from biobalance.io.out_path import check_out_file
    from biobalance.report.animation import animate as run

    # Sizes before any frame is allocated: --fps 1e9 would ask for billions of frames.
    if not (math.isfinite(fps) and 0 < fps <= 240):
        raise InputError(f"animate: --fps {fps:g} is not in (0, 240] frames/s")
    if not (math.isfinite(speed) and 0.01 <= speed <= 100):
        raise InputError(f"animate: --speed {speed:g} is not in [0.01, 100]")
    check_out_file(out_file)  # before any frame is drawn
    bar = LazyProgress(f"animating {run_dir}", "frames")  # from the first frame on
    try:
        result = run(run_dir, out_file, fps, speed, render, start, end, progress=bar.update)
    finally:
        bar.stop()
    for warning in result.warnings:
        err.print(f"warning: {warning}", markup=False, highlight=False)
    how = f"rendered with {result.rendered}" if result.rendered else "line drawing"
    out.print(
        f"wrote {result.path} ({result.frames} frames at {result.fps:g} fps, {how})",
        markup=False,
        highlight=False,
    )


def view(
    run_dir: RunDirArg,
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
        str | None, typer.Option("--connect", metavar="URL", help=CONNECT_HELP)
    ] = None,
    serve_web: Annotated[bool, typer.Option("--serve-web", help=SERVE_WEB_HELP)] = False,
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
