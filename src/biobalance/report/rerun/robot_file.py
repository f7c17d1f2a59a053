"""The robot drawn from its own MJCF or URDF file by Rerun's loader (rerun-sdk >= 0.47:
``rerun.mjcf.MjcfTree``, ``rerun.urdf.UrdfTree``), its joints posed by the logged angles.

Rerun reads the file itself: every visual geometry under its body's frame, the static
transforms of the model (``/tf_static``), and each joint's transform computed by Rerun from
its axis and anchor (``compute_transform_columns``), one entity per joint
(``/robot/joints/<joint>``, one row per sample). That is the drawing a robot file's author
sees in Rerun's own viewer, without biobalance's forward kinematics. It works where the
file's joints are the whole motion: feet fixed to the floor. A run whose feet move (contact:
the log's foot pose), an SDK without the loader, or a file it cannot read keep the drawing
of :mod:`biobalance.report.rerun.robot_3d` (:func:`robot_tree` returns None).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.config.params import JOINTS

if TYPE_CHECKING:
    from biobalance.config.robot import Robot

__all__ = ["JOINT_ENTITY", "PREFIX", "robot_tree", "send_joints"]

PREFIX = "/robot"  # where the model's entities go (the blueprint's 3-D view)
JOINT_ENTITY = "/robot/joints/{joint}"  # one transform per sample and joint


def robot_tree(robot: Robot, columns: Sequence[str]) -> Any | None:
    """The robot file as Rerun's kinematic tree, where Rerun can draw this log with it.

    Parameters
    ----------
    robot : Robot
        The robot file (``.xml`` MJCF or ``.urdf``).
    columns : sequence of str
        The log's columns: a log with the foot pose (contact feet) is not drawn this way.

    Returns
    -------
    rerun.mjcf.MjcfTree or rerun.urdf.UrdfTree or None
        None where the SDK has no loader for the file, the file does not load, the log moves
        the feet, or a joint the log has is missing from the file.
    """
    from biobalance.report.animation.run_folder import FOOT_POSE

    if any(c in columns for c in FOOT_POSE):
        return None
    suffix = str(robot.path).lower().rsplit(".", 1)[-1]
    try:
        if suffix == "urdf":
            from rerun.urdf import UrdfTree as Tree
        else:
            from rerun.mjcf import MjcfTree as Tree
        tree = Tree.from_file_path(str(robot.path), entity_path_prefix=PREFIX)
    except Exception:  # an older SDK (ImportError) or a file its loader refuses
        return None
    names = {j.name for j in tree.joints()}
    return tree if all(j in names for j in JOINTS) else None


def send_joints(
    rec: Any, tree: Any, columns: Sequence[str], rows: np.ndarray, times: list[Any]
) -> None:
    """Each joint's transform per row, computed by Rerun from the file's joint.

    Parameters
    ----------
    rec : rerun.RecordingStream
        The recording.
    tree : rerun.mjcf.MjcfTree or rerun.urdf.UrdfTree
        :func:`robot_tree`'s.
    columns : sequence of str
        The log's columns (the true angles ``q_true_*`` where the log has them, as the
        robot's own motion, else ``q_*``).
    rows : numpy.ndarray, shape (n, len(columns))
        The rows [SI units].
    times : list
        The rows' ``rerun.TimeColumn``.
    """
    columns = list(columns)
    true = all(f"q_true_{j}" in columns for j in JOINTS)
    for j in JOINTS:
        q = rows[:, columns.index(f"q_true_{j}" if true else f"q_{j}")]
        joint = tree.get_joint_by_name(j)
        rec.send_columns(
            JOINT_ENTITY.format(joint=j),
            indexes=times,
            columns=joint.compute_transform_columns(q, clamp=False),
        )
