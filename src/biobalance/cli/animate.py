"""``biobalance animate``: a run folder as a GIF or MP4 (see biobalance.report.animation).

Bad input (no run folder, a malformed trajectory.csv, a robot file that is gone, an
unsupported format, no ffmpeg for .mp4, no OpenGL backend for --render) raises InputError,
which the CLI prints as one line ``error: ...`` and exits 2; nothing is written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import Progress

from biobalance.cli.options import progress_columns

__all__ = ["animate", "register"]

err = Console(stderr=True, soft_wrap=True)
out = Console()


def register(app: typer.Typer) -> None:
    """Add the ``animate`` command to ``app``.

    Parameters
    ----------
    app : typer.Typer
        The ``biobalance`` command (``cli.main.app``).
    """
    app.command("animate")(animate)


def animate(
    run_dir: Annotated[
        Path, typer.Argument(help="Run folder with trajectory.csv and summary.json.")
    ],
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

    columns = progress_columns("frames")
    # The bar starts with the first frame, after every check, so that bad input prints
    # exactly one line on stderr.
    bar = Progress(*columns, console=err)
    task = bar.add_task(f"animating {run_dir}", total=None)
    started = []

    def progress(done: int, total: int) -> None:
        if not started:
            bar.start()
            started.append(True)
        bar.update(task, completed=done, total=total)

    try:
        result = run(run_dir, out_file, fps, speed, render, start, end, progress=progress)
    finally:
        if started:
            bar.stop()
    for warning in result.warnings:
        err.print(f"warning: {warning}", markup=False, highlight=False)
    how = f"rendered with {result.rendered}" if result.rendered else "line drawing"
    out.print(
        f"wrote {result.path} ({result.frames} frames at {result.fps:g} fps, {how})",
        markup=False,
        highlight=False,
    )
