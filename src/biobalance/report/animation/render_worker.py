"""The child process of ``--render``: ``python -m biobalance.report.animation.render_worker
JOB.npz`` renders each frame of the job with MuJoCo's offscreen renderer and writes raw RGB to
stdout (:class:`~biobalance.report.animation.opengl.RenderedFrames` reads it).

It runs with ``MUJOCO_GL`` set before MuJoCo is imported; the package never imports it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from biobalance.config.robot import load_robot
from biobalance.envs.render import write_frames
from biobalance.report.animation.kinematics import Kinematics

__all__ = ["render"]


def render(job: Path) -> None:
    """Render each frame of ``job`` and write it to stdout, ``height x width x 3`` bytes.

    The camera looks along +y (x to the right, z up) from far away with a narrow field of
    view, so that the plane y = 0 maps linearly onto the image and the image can sit under
    the overlays at ``View.extent``.

    Parameters
    ----------
    job : Path
        An npz file: ``robot`` (its path), ``q`` ``(n, 3)`` [rad], ``foot`` ``(n, 3)`` x, z
        [m], pitch [rad] or empty, ``width``, ``height`` [px], ``view`` centre x, centre z,
        height [m].
    """
    z = np.load(job, allow_pickle=False)
    robot = load_robot(str(z["robot"]))
    kin = Kinematics(robot)
    m = kin.model
    width, height = int(z["width"]), int(z["height"])
    cx, cz, vh = (float(v) for v in z["view"])
    dist = 20.0 * max(vh, 0.1)
    m.vis.global_.fovy = math.degrees(2 * math.atan(vh / (2 * dist)))
    m.vis.map.zfar = max(m.vis.map.zfar, 4 * dist / max(m.stat.extent, 1e-6))
    q = z["q"]
    foot = z["foot"] if z["foot"].size else None
    states = (kin.set(q[i], None if foot is None else foot[i]) for i in range(len(q)))
    write_frames(m, width, height, (cx, cz, dist, 0.0), states)


if __name__ == "__main__":
    if len(sys.argv) == 2:
        render(Path(sys.argv[1]))
    else:
        sys.exit("usage: python -m biobalance.report.animation.render_worker JOB.npz")
