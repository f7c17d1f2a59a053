"""Opening, filling and closing a Rerun recording: live, to a viewer, or to an ``.rrd`` file.

:func:`open_recording` sets up the sinks (a spawned viewer, a viewer elsewhere, a served web
viewer: :class:`~biobalance.report.rerun.viewer.Viewer`; an ``.rrd`` file written
atomically), the blueprint, the series' names and the robot's geometry, and returns a
:class:`Recorder`; :func:`send_log` sends a block of rows (one ``send_columns`` per series,
never sample by sample). :func:`record_run` and :func:`record_run_folder` record a finished
simulated run or an existing run folder in one call.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.report.rerun.entities import (
    APPLICATION_ID,
    TIMELINE,
    _muscles,
    _rerun,
    _series,
    _static_series,
    blueprint,
)
from biobalance.report.rerun.robot_3d import _log_geometry, _send_poses
from biobalance.report.rerun.robot_file import robot_tree, send_joints
from biobalance.report.rerun.viewer import Viewer

if TYPE_CHECKING:
    from biobalance.config.params import Params
    from biobalance.config.robot import Robot
    from biobalance.report.animation.kinematics import Kinematics
    from biobalance.trajectory import Trajectory

__all__ = [
    "Recorder",
    "open_recording",
    "record_run",
    "record_run_folder",
    "send_log",
]


def send_log(
    rec: Any,
    columns: Sequence[str],
    rows: np.ndarray,
    kinematics: Kinematics | None = None,
    tree: Any = None,
) -> None:
    """Send a block of a log's rows: every column as a time series, the robot's pose.

    May be called again with the next block (a live run); the series' names, the robot's
    geometry and the blueprint are sent once by :func:`open_recording`.

    Parameters
    ----------
    rec : rerun.RecordingStream
        The recording (:func:`open_recording`).
    columns : sequence of str
        The log's column names, ``t`` [s] first (:data:`~biobalance.trajectory.COLUMNS`, then
        whatever the plant, the disturbances or the runner logged).
    rows : numpy.ndarray, shape (n, len(columns))
        The rows, SI units.
    kinematics : Kinematics, optional
        The robot's forward kinematics; given, each body's world pose is sent per row
        (needs ``q_ankle``, ``q_knee``, ``q_hip``, and uses the foot pose when logged). The
        true angles (``q_true_*``) are drawn when the log has them: the robot's own motion.
    tree : rerun.mjcf.MjcfTree or rerun.urdf.UrdfTree, optional
        Instead: the robot file as Rerun's loader drew it; each joint's transform is sent
        per row (:func:`~biobalance.report.rerun.robot_file.send_joints`).
    """
    rr = _rerun()
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != len(columns):
        raise InputError(
            f"the Rerun log has {rows.shape[-1]} values per row but {len(columns)} columns"
        )
    if rows.shape[0] == 0:
        return
    columns = list(columns)
    times = [rr.TimeColumn(TIMELINE, duration=rows[:, columns.index("t")])]
    for path, (i, _unit) in _series(columns).items():
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=rows[:, i]))
    for m in _muscles(columns):
        if f"force_active_{m}" in columns:
            total = rows[:, columns.index(f"force_passive_{m}")]
            total = total + rows[:, columns.index(f"force_active_{m}")]
            rec.send_columns(
                f"muscles/force/total/{m}", indexes=times, columns=rr.Scalars.columns(scalars=total)
            )
    if tree is not None:
        send_joints(rec, tree, columns, rows, times)
    elif kinematics is not None:
        _send_poses(rec, columns, rows, kinematics, times)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def open_recording(
    columns: Sequence[str],
    *,
    robot: Robot | None = None,
    save: Path | None = None,
    spawn: bool = False,
    name: str = "biobalance run",
    viewer: Viewer | None = None,
    robot_file: bool = False,
) -> Recorder:
    """Start a recording: its sinks, the blueprint, the series' names, the robot's geometry.

    Parameters
    ----------
    columns : sequence of str
        The log's columns, ``t`` [s] first.
    robot : Robot, optional
        The robot file; given, the recording has its 3-D pose.
    save : pathlib.Path, optional
        An ``.rrd`` file to write (atomically: a hidden temporary file renamed on
        :meth:`Recorder.close`).
    spawn : bool
        Open a Rerun viewer and stream to it (``viewer=Viewer(spawn=True)``).
    name : str
        The recording's name in the viewer.
    viewer : Viewer, optional
        The live destinations: a spawned viewer, a viewer elsewhere, a served web viewer.
    robot_file : bool
        Draw the robot from its own MJCF or URDF file with Rerun's loader, where that works
        (:mod:`~biobalance.report.rerun.robot_file`; feet fixed), instead of biobalance's
        drawing of its geoms; elsewhere the latter.

    Returns
    -------
    Recorder
        Send rows with :meth:`Recorder.send`, then :meth:`Recorder.close`.

    Raises
    ------
    InputError
        Neither a file nor a viewer; a ``save`` path that is a folder or whose folder does
        not exist; a viewer that cannot work here (:meth:`Viewer.check`).
    """
    rr = _rerun()
    if spawn:
        viewer = Viewer(spawn=True) if viewer is None else replace(viewer, spawn=True)
    viewer = viewer or Viewer()
    if save is None and not viewer.live:
        raise InputError("a Rerun recording needs a file to save to or a viewer to send to")
    if viewer.live:
        viewer.check()
    tmp = None
    if save is not None:
        save = Path(save)
        if save.is_dir():
            raise InputError(f"{save}: is a folder; give an .rrd file")
        if not save.parent.is_dir():
            raise InputError(f"{save}: folder {save.parent} does not exist")
        if not os.access(save.parent, os.W_OK):
            raise InputError(f"{save}: folder {save.parent} is not writable")
        tmp = save.with_name(f".{save.name}.{uuid.uuid4().hex[:8]}.tmp")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
    bp = blueprint(columns, robot is not None)
    sinks = viewer.sinks(rec)
    if tmp is not None:
        sinks.append(rr.FileSink(str(tmp)))
    rec.set_sinks(*sinks, default_blueprint=bp)
    web_url = viewer.start_web()
    rec.send_recording_name(name)
    _static_series(rec, columns)
    kin = tree = None
    if robot is not None and robot_file:
        tree = robot_tree(robot, columns)
        if tree is not None:
            tree.log_to_recording(rec)
    if robot is not None and tree is None:
        from biobalance.report.animation.kinematics import Kinematics

        kin = Kinematics(robot)
        _log_geometry(rec, kin)
    recorder = Recorder(rec, list(columns), kin, save, tmp, web_url)
    recorder.tree = tree
    return recorder


class Recorder:
    """An open recording (:func:`open_recording`): send blocks of rows, then close.

    Parameters
    ----------
    rec : rerun.RecordingStream
        The stream.
    columns : list of str
        The log's columns.
    kinematics : Kinematics or None
        The robot's forward kinematics, for its pose.
    save, tmp : pathlib.Path or None
        The ``.rrd`` file and the temporary file written until :meth:`close`.
    web_url : str or None
        Where a browser opens the served web viewer (``Viewer.serve_web``).
    """

    def __init__(
        self,
        rec: Any,
        columns: list[str],
        kinematics: Kinematics | None,
        save: Path | None,
        tmp: Path | None,
        web_url: str | None = None,
    ) -> None:
        self.rec, self.columns, self.kinematics = rec, columns, kinematics
        self.save, self.tmp, self.web_url = save, tmp, web_url
        self.tree: Any = None  # the robot file as Rerun's loader drew it (open_recording)

    def send(self, rows: np.ndarray) -> None:
        """Send a block of rows (:func:`send_log`).

        Parameters
        ----------
        rows : numpy.ndarray, shape (n, len(columns))
            The next rows of the log, SI units.
        """
        send_log(self.rec, self.columns, rows, self.kinematics, self.tree)

    def close(self, hold: Callable[[str], None] | None = None) -> Path | None:
        """Flush the stream; the ``.rrd`` file (if any) appears under its name whole.

        Parameters
        ----------
        hold : callable, optional
            With a served web viewer, ``hold(url)`` is called once everything is sent and
            the server stops when it returns (the CLI waits there for Ctrl-C).

        Returns
        -------
        pathlib.Path or None
            The ``.rrd`` file written.
        """
        try:
            self.rec.flush()
        except RuntimeError as exc:  # the viewer went away or never listened
            self.abort()
            raise InputError(
                f"the Rerun viewer did not take the recording ({_first_line(exc)})"
            ) from None
        if hold is not None and self.web_url is not None:
            try:
                hold(self.web_url)
            except KeyboardInterrupt:
                pass  # the server's end, as asked
        self.rec.disconnect()  # closes the file sink, writing its footer
        if self.tmp is not None and self.save is not None:
            os.replace(self.tmp, self.save)
        return self.save

    def abort(self) -> None:
        """Drop the recording and its temporary file (after an error)."""
        try:
            self.rec.disconnect()
        except RuntimeError:
            pass  # a viewer that never listened: nothing to hand over
        if self.tmp is not None:
            self.tmp.unlink(missing_ok=True)


def _record(
    columns: Sequence[str],
    rows: np.ndarray,
    hold: Callable[[str], None] | None,
    **recording: Any,
) -> Path | None:
    recorder = open_recording(columns, **recording)
    try:
        recorder.send(rows)
    except BaseException:
        recorder.abort()
        raise
    return recorder.close(hold)


def record_run(
    traj: Trajectory,
    p: Params,
    robot: Robot,
    *,
    save: Path | None = None,
    spawn: bool = False,
    viewer: Viewer | None = None,
    hold: Callable[[str], None] | None = None,
) -> Path | None:
    """A finished simulated run as a recording, with the ground reaction a run folder has.

    Parameters
    ----------
    traj : Trajectory
        The run (full precision, not the CSV's 10 digits).
    p : Params
        Its parameters (the fixed-feet reaction needs them).
    robot : Robot
        Its robot file (geometry, forward kinematics).
    save : pathlib.Path, optional
        The ``.rrd`` file to write.
    spawn : bool
        Open a viewer and stream to it.
    viewer : Viewer, optional
        Other live destinations (a viewer elsewhere, a served web viewer).
    hold : callable, optional
        With a served web viewer: called with its address once the run is sent; the server
        stops when it returns (:meth:`Recorder.close`).

    Returns
    -------
    pathlib.Path or None
        The ``.rrd`` file written, if any.
    """
    from biobalance.analysis.ground import REACTION_COLUMNS
    from biobalance.io.run_folder import ground

    columns, rows = list(traj.columns), traj.log
    reaction, _ = ground(traj, p, robot)
    if reaction is not None:
        columns += list(REACTION_COLUMNS)
        rows = np.column_stack([rows, reaction])
    name = f"biobalance simulate ({traj.stop})"
    return _record(
        columns, rows, hold, robot=robot, save=save, spawn=spawn, name=name, viewer=viewer
    )


def record_run_folder(
    run_dir: Path,
    *,
    save: Path | None = None,
    spawn: bool = False,
    viewer: Viewer | None = None,
    hold: Callable[[str], None] | None = None,
    robot_file: bool = False,
) -> Path | None:
    """An existing run folder as a recording.

    Reads ``trajectory.csv`` and ``summary.json`` (and the robot file it names) as the
    animation does, and ``ground_reaction.csv`` when present (fixed feet).

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder (``biobalance simulate --out``, ``run --log``, ``emulate``).
    save : pathlib.Path, optional
        The ``.rrd`` file to write.
    spawn : bool
        Open a viewer and stream to it.
    viewer : Viewer, optional
        Other live destinations (a viewer elsewhere, a served web viewer).
    hold : callable, optional
        With a served web viewer: called with its address once the run is sent.
    robot_file : bool
        Draw the robot from its file with Rerun's loader where that works
        (:func:`open_recording`).

    Returns
    -------
    pathlib.Path or None
        The ``.rrd`` file written, if any.

    Raises
    ------
    InputError
        A fault in the folder (naming the file), or a ``ground_reaction.csv`` whose times
        are not the trajectory's.
    """
    from biobalance.io.trajectory_csv import read_trajectory_csv
    from biobalance.report.animation.run_folder import load_run

    run = load_run(run_dir)
    columns, rows = list(run.header), run.data
    gpath = Path(run_dir) / "ground_reaction.csv"
    if gpath.is_file():
        gcols, gdata = read_trajectory_csv(gpath)  # an InputError naming it, if it must
        if gcols[:1] != ["t"] or gdata.shape[0] != rows.shape[0] or gdata.shape[1] != len(gcols):
            raise InputError(f"{gpath}: does not match trajectory.csv (its rows or columns)")
        if not np.allclose(gdata[:, 0], rows[:, 0], rtol=0, atol=1e-9):
            raise InputError(f"{gpath}: its times are not trajectory.csv's")
        columns += gcols[1:]
        rows = np.column_stack([rows, gdata[:, 1:]])
    outcome = run.summary.get("outcome", "")
    name = f"{Path(run_dir).name} ({outcome})" if outcome else Path(run_dir).name
    return _record(
        columns,
        rows,
        hold,
        robot=run.robot,
        save=save,
        spawn=spawn,
        name=name,
        viewer=viewer,
        robot_file=robot_file,
    )
