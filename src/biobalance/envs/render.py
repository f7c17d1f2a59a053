"""Rendering for the Gymnasium environments: ``render_mode="rgb_array"`` and ``"human"``.

``rgb_array`` draws the environment's own MuJoCo model with MuJoCo's offscreen renderer, as
``biobalance animate --render`` does: MuJoCo fixes its OpenGL backend (``MUJOCO_GL``) when it
is first imported, which in a Python session is long before an environment asks for a frame,
so the renderer runs in a child process started with ``MUJOCO_GL`` set (the user's ``egl`` or
``osmesa``, else ``egl``, then ``osmesa``). The child loads the model (saved as an ``.mjb``
file: body scales and contact feet included), reads each frame's ``qpos`` on its stdin and
writes raw RGB to its stdout. The camera looks at the robot from its side (along +y), as the
animations do.

``human`` opens MuJoCo's interactive viewer (``mujoco.viewer.launch_passive``) on the
environment's own data; it needs a display, and is offered (:data:`RENDER_MODES`) only where
there is one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.errors import InputError

__all__ = [
    "BACKENDS",
    "HEIGHT",
    "RENDER_MODES",
    "WIDTH",
    "FrameRenderer",
    "RenderChild",
    "Viewer",
    "backend_order",
    "gl_env",
    "has_display",
    "write_frames",
]

BACKENDS = ("egl", "osmesa")
WIDTH, HEIGHT = 480, 480  # [px] Gymnasium's MuJoCo environments' default size
_WORKER = "biobalance.envs.render"  # ``python -m _WORKER MODEL.mjb WIDTH HEIGHT``
_READY = b"ready\n"


def has_display() -> bool:
    """Whether a window can open here (macOS and Windows always; Linux with X11 or Wayland).

    Returns
    -------
    bool
        True where MuJoCo's viewer can show a window.
    """
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# The modes an environment offers here: "human" only where a window can open (MuJoCo's viewer
# ends the process when it cannot initialise GLFW, so it is never tried without a display).
RENDER_MODES = ["rgb_array", "human"] if has_display() else ["rgb_array"]


def backend_order() -> list[str]:
    """The OpenGL backends to try, in order.

    Returns
    -------
    list of str
        The user's ``MUJOCO_GL`` if it is one of :data:`BACKENDS`, then egl, then osmesa.
    """
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    return ([user] if user in BACKENDS else []) + [b for b in BACKENDS if b != user]


def gl_env(backend: str) -> dict[str, str]:
    """This process's environment with ``MUJOCO_GL=backend``, for a rendering child.

    Parameters
    ----------
    backend : str
        One of :data:`BACKENDS`.

    Returns
    -------
    dict
        The environment (``PYOPENGL_PLATFORM`` left out: mujoco.egl / mujoco.osmesa set it
        to match).
    """
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    return env


def write_frames(
    model: Any,
    width: int,
    height: int,
    look: tuple[float, float, float, float],
    states: Iterable[Any],
    ready: bytes = b"",
) -> None:
    """Draw each state from the robot's side and write its RGB bytes (height x width x 3,
    uint8) to stdout, each frame flushed.

    Parameters
    ----------
    model : mujoco.MjModel
        The model (its offscreen buffer is enlarged to the image and its headlight set, as
        every biobalance image is lit: ambient 0.35, diffuse 0.6).
    width, height : int
        The image's size [px].
    look : tuple of float
        The free camera, looking along +y at the point (x, 0, z): x, z and its distance from
        there [m], its elevation [deg] (negative: from above).
    states : iterable of mujoco.MjData
        The states to draw, in order (their kinematics are computed here).
    ready : bytes
        Written first, once the model at rest is drawn (a backend that cannot draw fails
        there, before the reader is told); empty: nothing.
    """
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    x, z, cam.distance, cam.elevation = look
    cam.lookat[:] = (x, 0.0, z)
    cam.azimuth = 90.0
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.6
    renderer = mujoco.Renderer(model, height, width)
    out = sys.stdout.buffer
    if ready:
        rest = mujoco.MjData(model)
        mujoco.mj_forward(model, rest)
        renderer.update_scene(rest, cam)
        renderer.render()
        out.write(ready)
        out.flush()
    try:
        for data in states:
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, cam)
            out.write(np.ascontiguousarray(renderer.render(), dtype=np.uint8).tobytes())
            out.flush()
    finally:
        renderer.close()


class RenderChild:
    """A child process rendering with one OpenGL backend, writing raw RGB to its stdout.

    MuJoCo fixes its backend when first imported, so every image is drawn in a child started
    with ``MUJOCO_GL`` set (:func:`gl_env`); its stderr goes to a file in ``folder``, so a
    failure can be said in the child's own last line.

    Parameters
    ----------
    module_args : list of str
        ``python -m`` and its arguments.
    backend : str
        One of :data:`BACKENDS`.
    folder : Path
        The caller's temporary folder (the child's stderr is written there).
    what : str
        What a failure names first (``--render``, ``render``).
    stdin : bool
        Open a pipe to the child's stdin.
    """

    def __init__(
        self, module_args: list[str], backend: str, folder: Path, what: str, stdin: bool = False
    ) -> None:
        self.what = what
        self._err = open(folder / f"stderr-{backend}.txt", "w+")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", *module_args],
            env=gl_env(backend),
            stdin=subprocess.PIPE if stdin else None,
            stdout=subprocess.PIPE,
            stderr=self._err,
        )

    def read(self, height: int, width: int) -> np.ndarray:
        """The next frame from the child.

        Parameters
        ----------
        height, width : int
            The image's size [px].

        Returns
        -------
        numpy.ndarray, shape (height, width, 3), uint8
            RGB (a read-only view of the bytes read).

        Raises
        ------
        InputError
            The renderer failed: its last line of stderr, or its exit code.
        """
        n = height * width * 3
        raw = self.proc.stdout.read(n)
        if len(raw) != n:
            self.proc.wait()
            self._err.seek(0)
            lines = [s for s in self._err.read().splitlines() if s.strip()]
            raise InputError(
                f"{self.what}: MuJoCo's offscreen renderer failed: "
                + (lines[-1].strip() if lines else f"exit code {self.proc.returncode}")
            )
        return np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)

    def close(self, wait_s: float = 0.0) -> None:
        """End the child: its stdin closed, then up to ``wait_s`` to exit, else killed.

        Parameters
        ----------
        wait_s : float
            How long the child may take to exit on its own [s] (0: killed at once).
        """
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self._err.close()


class FrameRenderer:
    """A child process that renders frames of one MuJoCo model.

    Parameters
    ----------
    model : mujoco.MjModel
        The model to draw (saved for the child as it is now).
    width, height : int
        The image's size [px].

    Raises
    ------
    InputError
        No OpenGL backend (EGL or OSMesa) renders here.
    """

    def __init__(self, model: Any, width: int = WIDTH, height: int = HEIGHT) -> None:
        import mujoco

        self.size = (height, width)
        self.nq = int(model.nq)
        self._dir = tempfile.TemporaryDirectory(prefix="biobalance-env-render-")
        folder = Path(self._dir.name)
        path = folder / "model.mjb"
        mujoco.mj_saveModel(model, str(path), None)
        self._child: RenderChild | None = None
        for backend in backend_order():
            args = [_WORKER, str(path), str(width), str(height)]
            child = RenderChild(args, backend, folder, "render", stdin=True)
            if child.proc.stdout.readline() == _READY:
                self._child, self.backend = child, backend
                return
            child.close()
        self._dir.cleanup()
        raise InputError(
            "render_mode 'rgb_array': no OpenGL backend (EGL or OSMesa) is available here for "
            "MuJoCo's offscreen renderer (install one, e.g. apt-get install libegl1 or "
            "libosmesa6); render_mode=None needs none"
        )

    def frame(self, qpos: np.ndarray) -> np.ndarray:
        """The image of the model at a configuration.

        Parameters
        ----------
        qpos : numpy.ndarray, shape (nq,)
            The model's generalised positions.

        Returns
        -------
        numpy.ndarray, shape (height, width, 3), uint8
            RGB.

        Raises
        ------
        InputError
            The renderer failed: its last line of stderr.
        """
        assert self._child is not None, "renderer closed"
        q = np.ascontiguousarray(qpos, dtype=np.float64).reshape(self.nq)
        try:
            self._child.proc.stdin.write(q.tobytes())
            self._child.proc.stdin.flush()
        except BrokenPipeError:
            pass  # the read below says why, from the child's stderr
        return self._child.read(*self.size).copy()

    def close(self) -> None:
        """End the child and remove its files (repeated calls do nothing)."""
        if self._child is None:
            return
        child, self._child = self._child, None
        child.close(wait_s=5.0)
        self._dir.cleanup()


class Viewer:
    """MuJoCo's interactive viewer on an environment's model and data (``render_mode="human"``).

    Parameters
    ----------
    model : mujoco.MjModel
        The model.
    data : mujoco.MjData
        Its data, which the environment steps.

    Raises
    ------
    InputError
        The viewer cannot open (no display): saying to use ``rgb_array``.
    """

    def __init__(self, model: Any, data: Any) -> None:
        if not has_display():
            raise InputError(
                "render_mode 'human': no display here (DISPLAY and WAYLAND_DISPLAY are unset) "
                "for MuJoCo's viewer; render_mode='rgb_array' renders offscreen"
            )
        try:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(
                model, data, show_left_ui=False, show_right_ui=False
            )
        except Exception as exc:  # no display, no GLFW: the viewer's own errors vary
            raise InputError(
                f"render_mode 'human': MuJoCo's viewer cannot open here ({exc}); "
                "render_mode='rgb_array' renders offscreen"
            ) from exc
        self._viewer.cam.azimuth, self._viewer.cam.elevation = 90.0, -5.0

    def sync(self) -> None:
        """Show the data's current state."""
        if self._viewer.is_running():
            self._viewer.sync()

    def close(self) -> None:
        """Close the window."""
        self._viewer.close()


def _serve(model_path: str, width: int, height: int) -> None:
    """The child: frames of the model at each ``qpos`` read from stdin, RGB bytes to stdout."""
    import mujoco

    m = mujoco.MjModel.from_binary_path(model_path)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    # The robot's standing centre of mass, seen from its side at a distance that shows it
    # whole (its height is about twice its COM's, and MuJoCo's default view is 45 deg high).
    com = d.subtree_com[0].copy()
    look = (com[0], com[2], 3.5 * max(com[2], 0.05), -5.0)
    write_frames(m, width, height, look, _read_states(m, d), ready=_READY)


def _read_states(m: Any, d: Any) -> Iterator[Any]:
    """``d`` at each ``qpos`` read from stdin (nq float64), until stdin ends."""
    size = 8 * m.nq
    while len(raw := sys.stdin.buffer.read(size)) == size:
        d.qpos[:] = np.frombuffer(raw)
        yield d


if __name__ == "__main__":
    if len(sys.argv) == 4:
        _serve(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
    else:
        sys.exit("usage: python -m biobalance.envs.render MODEL.mjb WIDTH HEIGHT")
