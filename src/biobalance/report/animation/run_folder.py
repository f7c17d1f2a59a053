"""What an animation reads: a run folder's ``trajectory.csv`` and ``summary.json``, checked.

Every fault (no folder, a malformed CSV, a summary without the robot, a robot file that is
gone) is an :class:`~biobalance.config.errors.InputError` naming the file, so that the command
prints one line and writes nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.config.robot import Robot, load_robot
from biobalance.io.trajectory_csv import read_trajectory_csv

__all__ = ["FOOT_POSE", "REQUIRED", "Run", "load_run", "read_csv"]

REQUIRED = ("t", *(f"q_{j}" for j in JOINTS))  # the columns an animation cannot do without
FOOT_POSE = ("foot_x_m", "foot_z_m", "foot_pitch_rad")  # a free-foot plant's foot pose


@dataclass(frozen=True)
class Run:
    """A run folder: the trajectory's columns and data, the summary, the robot it used.

    Attributes
    ----------
    path : Path
        The run folder.
    header : list of str
        The column names of ``trajectory.csv``.
    data : ndarray
        ``(n_samples, len(header))``, SI units.
    summary : dict
        ``summary.json``.
    robot : Robot
        The robot file the summary names.
    warnings : tuple of str
        What the user should know but which does not stop the animation.
    """

    path: Path
    header: list[str]
    data: np.ndarray  # (n_samples, len(header))
    summary: dict[str, Any]
    robot: Robot
    warnings: tuple[str, ...] = ()

    def col(self, name: str) -> np.ndarray:
        """One column of the trajectory.

        Parameters
        ----------
        name : str
            The column's name (its unit is in its name, e.g. ``q_ankle`` [rad]).

        Returns
        -------
        ndarray
            One value per sample.
        """
        return self.data[:, self.header.index(name)]

    @property
    def t(self) -> np.ndarray:
        """Sample times [s]."""
        return self.col("t")

    @property
    def q(self) -> np.ndarray:
        """``(n, 3)`` joint angles ankle, knee, hip [rad]."""
        return np.stack([self.col(f"q_{j}") for j in JOINTS], axis=1)

    def foot_pose(self) -> np.ndarray | None:
        """The foot body's logged world pose.

        Returns
        -------
        ndarray or None
            ``(n, 3)`` foot x, z [m], pitch [rad]; None when the run has no foot pose columns.
        """
        if not all(c in self.header for c in FOOT_POSE):
            return None
        return np.stack([self.col(c) for c in FOOT_POSE], axis=1)


def _header(path: Path) -> list[str]:
    """The first line's column names, checked before any number is parsed (a file that is
    not a trajectory says so, instead of failing on its numbers)."""
    try:
        with open(path) as f:
            header = f.readline().strip().split(",")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text CSV file") from None
    missing = [c for c in REQUIRED if c not in header]
    if header[:1] != ["t"] or missing:
        shown = ",".join(header[:4]) + (",..." if len(header) > 4 else "")
        raise InputError(
            f"{path}: malformed header '{shown}': expected a biobalance trajectory.csv "
            f"with columns {', '.join(REQUIRED)}"
            + (f" (missing: {', '.join(missing)})" if missing else "")
        )
    return header


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """A trajectory.csv through the one reader, checked for what an animation needs.

    Parameters
    ----------
    path : Path
        The ``trajectory.csv`` file.

    Returns
    -------
    header : list of str
        The column names, ``t`` first.
    data : ndarray
        ``(n_samples, len(header))``, at least one sample, ``t`` [s] finite and increasing.

    Raises
    ------
    InputError
        Naming the file and the fault.
    """
    _header(path)
    header, data = read_trajectory_csv(path)  # InputError naming the file, for any bad value
    if data.shape[0] == 0:
        raise InputError(f"{path}: no samples after the header")
    t = data[:, 0]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(f"{path}: column t must be finite and increasing")
    return header, data


def load_run(run_dir: str | Path) -> Run:
    """Read the run folder ``run_dir`` and the robot file its summary names.

    Parameters
    ----------
    run_dir : str or Path
        A folder with ``trajectory.csv`` and ``summary.json`` (``io.run_folder.write_run``).

    Returns
    -------
    Run
        With a warning when the robot file changed since the run (its sha256 differs).

    Raises
    ------
    InputError
        Every fault, naming the file.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run folder")
    header, data = read_csv(run_dir / "trajectory.csv")
    spath = run_dir / "summary.json"
    try:
        summary = json.loads(spath.read_text())
    except OSError as exc:
        raise InputError(f"{spath}: cannot read ({exc.strerror})") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{spath}: not valid JSON ({exc})") from None
    except RecursionError:  # a file of nested brackets, thousands deep
        raise InputError(f"{spath}: not valid JSON (nested too deeply)") from None
    robot_info = summary.get("robot") if isinstance(summary, dict) else None
    if not isinstance(robot_info, dict) or not isinstance(robot_info.get("path"), str):
        raise InputError(f"{spath}: has no robot.path (the robot file the run used)")
    rpath = Path(robot_info["path"])
    if not rpath.is_absolute() and not rpath.exists():
        rpath = run_dir / rpath  # a relative path may be meant relative to the run
    if not rpath.is_file():
        raise InputError(f"{rpath}: robot file named in {spath} no longer exists")
    robot = load_robot(rpath)
    warnings = []
    sha = robot_info.get("sha256")
    if sha and sha != robot.sha256:
        warnings.append(f"{rpath}: robot file changed since the run (sha256 differs)")
    return Run(run_dir, header, data, summary, robot, tuple(warnings))
