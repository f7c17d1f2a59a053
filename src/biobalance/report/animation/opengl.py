"""MuJoCo's offscreen renderer for ``--render``: which OpenGL backend works here, and the frames
of a child process that renders them.

MuJoCo fixes its OpenGL backend (``MUJOCO_GL``) when it is first imported, so this process can
neither try several backends nor switch to one: each probe and the rendering itself run in a
subprocess with ``MUJOCO_GL`` set (:mod:`biobalance.report.animation.render_worker`).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from functools import cache
from pathlib import Path

import numpy as np

from biobalance.config.errors import InputError
from biobalance.envs.render import BACKENDS, RenderChild, backend_order, gl_env
from biobalance.report.animation.layout import View
from biobalance.report.animation.run_folder import Run

__all__ = ["BACKENDS", "RenderedFrames", "opengl_backend", "probe_backend", "require_backend"]

WORKER = "biobalance.report.animation.render_worker"  # run as ``python -m WORKER JOB.npz``

_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=".1"/></worldbody></mujoco>')
r = mujoco.Renderer(m, 16, 16)
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r.update_scene(d)
ok = r.render().shape == (16, 16, 3)
r.close()
print("ok" if ok else "bad")
"""


@cache
def probe_backend(backend: str) -> bool:
    """Whether MuJoCo can render offscreen with ``MUJOCO_GL=backend``, tried in a subprocess.

    Parameters
    ----------
    backend : str
        One of :data:`BACKENDS`.

    Returns
    -------
    bool
        True when a 16 x 16 image came back (within 60 s).
    """
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=gl_env(backend),
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0 and r.stdout.strip().endswith("ok")


def opengl_backend() -> str | None:
    """The first working backend: the user's ``MUJOCO_GL`` if it is one of :data:`BACKENDS`,
    then egl, then osmesa.

    Returns
    -------
    str or None
        The backend, or None when none works here.
    """
    return next((b for b in backend_order() if probe_backend(b)), None)


def require_backend() -> str:
    """The working backend (:func:`opengl_backend`).

    Returns
    -------
    str
        One of :data:`BACKENDS`.

    Raises
    ------
    InputError
        None works: saying that the default line drawing needs none.
    """
    backend = opengl_backend()
    if backend is None:
        raise InputError(
            "--render: no OpenGL backend (EGL or OSMesa) is available here for MuJoCo's "
            "offscreen renderer; leave out --render: the default line drawing needs none "
            "(or install one, e.g. apt-get install libosmesa6)"
        )
    return backend


class RenderedFrames:
    """Frames from a child process running the render worker with ``MUJOCO_GL`` set.

    The child starts at once and writes raw RGB frames to a pipe; :meth:`next` reads them in
    order. Close it when done (:meth:`close`), also after a failure.

    Parameters
    ----------
    run : Run
        The run folder.
    idx : ndarray
        The sample of each frame.
    view : View
        The side view's window [m], which the image must cover.
    width, height : int
        The image's size [px].
    backend : str
        One of :data:`BACKENDS`.
    """

    def __init__(
        self, run: Run, idx: np.ndarray, view: View, width: int, height: int, backend: str
    ):
        self.size = (height, width)
        foot = run.foot_pose()
        self._dir = tempfile.TemporaryDirectory(prefix="biobalance-render-")
        job = Path(self._dir.name) / "job.npz"
        np.savez(
            job,
            robot=str(run.robot.path),
            q=run.q[idx],
            foot=np.empty(0) if foot is None else foot[idx],
            width=width,
            height=height,
            view=np.array([view.cx, view.cz, view.height]),
        )
        self._child = RenderChild([WORKER, str(job)], backend, Path(self._dir.name), "--render")

    def next(self) -> np.ndarray:
        """The next frame.

        Returns
        -------
        ndarray
            ``(height, width, 3)`` uint8 RGB.

        Raises
        ------
        InputError
            The renderer failed: its last line of stderr, or its exit code.
        """
        return self._child.read(*self.size)

    def close(self) -> None:
        """Stop the child (if it still runs) and remove its files."""
        self._child.close()
        self._dir.cleanup()
