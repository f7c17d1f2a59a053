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
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.errors import InputError

__all__ = ["BACKENDS", "HEIGHT", "RENDER_MODES", "WIDTH", "FrameRenderer", "Viewer", "has_display"]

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


def _order() -> list[str]:
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    return ([user] if user in BACKENDS else []) + [b for b in BACKENDS if b != user]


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
        path = Path(self._dir.name) / "model.mjb"
        mujoco.mj_saveModel(model, str(path), None)
        self._err = open(Path(self._dir.name) / "stderr.txt", "w+")
        self._proc: subprocess.Popen | None = None
        for backend in _order():
            env = dict(os.environ, MUJOCO_GL=backend)
            env.pop("PYOPENGL_PLATFORM", None)  # mujoco.egl / mujoco.osmesa set it to match
            proc = subprocess.Popen(
                [sys.executable, "-m", _WORKER, str(path), str(width), str(height)],
                env=env,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=self._err,
            )
            if proc.stdout.readline() == _READY:
                self._proc, self.backend = proc, backend
                return
            proc.kill()
            proc.wait()
            proc.stdin.close()
            proc.stdout.close()
        self._err.close()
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
        assert self._proc is not None, "renderer closed"
        h, w = self.size
        q = np.ascontiguousarray(qpos, dtype=np.float64).reshape(self.nq)
        n = h * w * 3
        try:
            self._proc.stdin.write(q.tobytes())
            self._proc.stdin.flush()
            raw = self._proc.stdout.read(n)
        except BrokenPipeError:
            raw = b""
        if len(raw) != n:
            self._proc.wait()
            self._err.seek(0)
            lines = [s for s in self._err.read().splitlines() if s.strip()]
            raise InputError(
                "render: MuJoCo's offscreen renderer failed: "
                + (lines[-1].strip() if lines else f"exit code {self._proc.returncode}")
            )
        return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3).copy()

    def close(self) -> None:
        """End the child and remove its files (repeated calls do nothing)."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        proc.stdin.close()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        self._err.close()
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
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
    m.vis.global_.offheight = max(m.vis.global_.offheight, height)
    m.vis.headlight.ambient[:] = 0.35
    m.vis.headlight.diffuse[:] = 0.6
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    # The robot's standing centre of mass, seen from its side at a distance that shows it
    # whole (its height is about twice its COM's, and MuJoCo's default view is 45 deg high).
    com = d.subtree_com[0].copy()
    cam.lookat[:] = (com[0], 0.0, com[2])
    cam.distance, cam.azimuth, cam.elevation = 3.5 * max(com[2], 0.05), 90.0, -5.0
    renderer = mujoco.Renderer(m, height, width)
    renderer.update_scene(d, cam)
    renderer.render()  # a backend that cannot draw fails here, before the parent is told ready
    out, inp = sys.stdout.buffer, sys.stdin.buffer
    size = 8 * m.nq
    out.write(_READY)
    out.flush()
    try:
        while True:
            raw = inp.read(size)
            if len(raw) != size:
                return
            d.qpos[:] = struct.unpack(f"{m.nq}d", raw)
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, cam)
            out.write(np.ascontiguousarray(renderer.render(), dtype=np.uint8).tobytes())
            out.flush()
    finally:
        renderer.close()


if __name__ == "__main__":
    if len(sys.argv) == 4:
        _serve(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
    else:
        sys.exit("usage: python -m biobalance.envs.render MODEL.mjb WIDTH HEIGHT")
