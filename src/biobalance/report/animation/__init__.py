"""Animating a run folder: the robot seen from the side next to its ankle-angle trace.

``animate(run_dir, out)`` reads ``trajectory.csv`` and ``summary.json`` of a run
(:func:`biobalance.io.run_folder.write_run`), loads the robot file the summary names and writes
a GIF or MP4. Each frame shows

* left: the robot at that instant, drawn from MuJoCo's own forward kinematics of the logged
  joint angles, or with ``render=True`` an image from MuJoCo's offscreen renderer (needs an
  EGL or OSMesa OpenGL backend) under the same overlays;
* right: the ankle angle [deg] over the whole run with a cursor at the frame's time.

The pieces, in the order :func:`animate` uses them:

- :mod:`.run_folder`     reading and checking the run folder (:func:`load_run`)
- :mod:`.kinematics`     the robot's pose per frame, from MuJoCo's forward kinematics
- :mod:`.layout`         the figure: which samples become frames, the side view with the
  ground reaction arrows (from a free-foot run's columns) and the ankle trace, drawn per frame
- :mod:`.opengl`         ``--render``: the OpenGL backend, the rendering child process
  (:mod:`.render_worker`)
- :mod:`.video`          the GIF or MP4 file, ffmpeg, written whole or not at all
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biobalance.report.animation.kinematics import Kinematics
from biobalance.report.animation.layout import DPI, WEIGHT_ARROW_M, Scene, frame_indices, grf_arrows
from biobalance.report.animation.opengl import RenderedFrames, require_backend
from biobalance.report.animation.run_folder import load_run
from biobalance.report.animation.video import Progress, check_target, write_movie

__all__ = ["Animation", "animate"]


@dataclass(frozen=True)
class Animation:
    """What :func:`animate` wrote.

    Attributes
    ----------
    path : Path
        The file.
    frames : int
        How many frames it has.
    fps : float
        Its frames per second.
    rendered : str or None
        The OpenGL backend used, or None for the line drawing.
    warnings : tuple of str
        What the user should know (e.g. the robot file changed since the run).
    """

    path: Path
    frames: int
    fps: float
    rendered: str | None  # the OpenGL backend used, or None for the line drawing
    warnings: tuple[str, ...]


def animate(
    run_dir: str | Path,
    out: str | Path,
    fps: float = 30.0,
    speed: float = 1.0,
    render: bool = False,
    start: float | None = None,
    end: float | None = None,
    progress: Progress | None = None,
) -> Animation:
    """Write the animation of a run folder.

    Parameters
    ----------
    run_dir : str or Path
        The run folder (trajectory.csv, summary.json).
    out : str or Path
        The file to write: ``.gif`` or ``.mp4`` (needs ffmpeg).
    fps : float
        Frames per second of the file.
    speed : float
        Playback speed: 0.5 slow motion, 2 twice as fast.
    render : bool
        Draw the robot with MuJoCo's offscreen renderer (needs EGL or OSMesa).
    start, end : float, optional
        First and last time shown [s] (default: the run's start and end).
    progress : callable, optional
        ``progress(frames done, frames in all)``, first after every check.

    Returns
    -------
    Animation
        What was written.

    Raises
    ------
    InputError
        Bad input, before anything is written: no run folder, a malformed trajectory.csv, a
        robot file that is gone, an unsupported format, no ffmpeg for .mp4, no OpenGL backend
        for ``render``.
    """
    out = Path(out)
    check_target(out)
    backend = require_backend() if render else None
    run = load_run(run_dir)
    idx, times = frame_indices(run.t, fps, speed, start, end)

    kin = Kinematics(run.robot)
    foot = run.foot_pose()
    q = run.q
    poses = [kin.pose(q[i], None if foot is None else foot[i]) for i in idx]
    weight = float(np.sum(run.robot.model.body_mass)) * 9.81
    scale = WEIGHT_ARROW_M / weight if weight > 0 else 0.01
    arrows = [grf_arrows(run.header, run.data[i], scale) for i in idx]

    scene = Scene(run, poses, arrows, times, speed / fps, rendered=backend is not None)
    frames = None
    if backend is not None:
        frames = RenderedFrames(run, idx, scene.view, *scene.render_size, backend)
    try:
        write_movie(
            out,
            scene.fig,
            DPI,
            fps,
            len(idx),
            lambda k: scene.draw(k, None if frames is None else frames.next()),
            progress,
        )
    finally:
        if frames is not None:
            frames.close()
    return Animation(out, len(idx), fps, backend, run.warnings)
