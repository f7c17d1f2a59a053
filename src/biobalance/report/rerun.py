"""A run as a Rerun recording: every logged signal as a time series, the robot in 3-D.

`Rerun <https://rerun.io>`_ (``rerun-sdk``, the ``viz`` extra) is the viewer LeRobot and many
MuJoCo users record with; a recording can be scrubbed, zoomed and compared, live or from an
``.rrd`` file. This module turns a run's log (any ``columns`` + ``rows`` table: a
:class:`~biobalance.trajectory.Trajectory`, a run folder's ``trajectory.csv``, the hardware
runner's log) into one, following Rerun's conventions:

- one *explicit entity path* per signal (:func:`entity_path`): ``/angles/measured/ankle``,
  ``/torques/controller/hip``, ``/muscles/force/active/hip_pos``, ``/servos/pulse/<servo>``,
  ``/ground/force/z``, ... (values in the log's SI units, the unit in the series' name);
- high-rate series sent in one call per entity with ``send_columns`` on the ``time`` timeline
  (a duration [s] = the log's ``t``), never logged sample by sample;
- the robot's 3-D pose from the robot file's own geometry: each geom of the file drawn once
  (static) under its body's entity, each body's world pose per sample as a ``Transform3D``,
  computed with MuJoCo's forward kinematics of the logged joint angles (the same
  :class:`~biobalance.report.animation.kinematics.Kinematics` the animation uses, so a contact
  run's logged foot pose moves the whole robot);
- a blueprint (:func:`blueprint`) with the panels a balance researcher watches: the 3-D view
  with the ground reaction arrow at the centre of pressure, joint angles, torques, muscle
  forces, the ground reaction, gains and neural input, stretch commands, servo pulses.

``rerun`` is imported through :func:`biobalance.config.extras.require`, so a missing extra
ends a command with one line.
"""

from __future__ import annotations

import os
import re
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS

if TYPE_CHECKING:
    from types import ModuleType

    from biobalance.config.params import Params
    from biobalance.config.robot import Robot
    from biobalance.report.animation.kinematics import Kinematics
    from biobalance.sim.servo_robot import EmulatedRobot
    from biobalance.trajectory import Trajectory

__all__ = [
    "APPLICATION_ID",
    "ARROW_M_PER_WEIGHT",
    "EMULATOR_BLOCK_S",
    "RULES",
    "TIMELINE",
    "EmulatorStream",
    "Recorder",
    "blueprint",
    "emulator_columns",
    "entity_path",
    "open_recording",
    "record_run",
    "record_run_folder",
    "send_log",
]

APPLICATION_ID = "biobalance"  # Rerun groups recordings (and their blueprint) by application
TIMELINE = "time"  # the one timeline: the log's t [s], as a Rerun duration
# [estimate] The ground reaction arrow's length per robot weight: half a metre for the whole
# weight is about the height of a small humanoid, so the arrow reads beside the robot.
ARROW_M_PER_WEIGHT = 0.5
# [estimate] The emulator's rows go to Rerun in blocks of this much emulated time: a viewer
# redraws at ~60 Hz, so 0.1 s looks live, and one send_columns per series per block (not per
# 1 ms tick) keeps the recording's cost out of the emulator's real-time loop.
EMULATOR_BLOCK_S = 0.1

# Column name (full match) -> entity path ({0} = the group) and unit. The first match wins;
# anything else goes to /other/<column>, so no logged quantity is lost.
RULES: tuple[tuple[str, str, str], ...] = (
    (r"q_true_(.+)", "angles/true/{0}", "rad"),
    (r"q_(.+)", "angles/measured/{0}", "rad"),
    (r"qd_true_(.+)", "velocities/true/{0}", "rad/s"),
    (r"qd_(.+)", "velocities/measured/{0}", "rad/s"),
    (r"gain_(.+)", "gains/{0}", "1"),
    (r"u_(.+)", "neural_input/{0}", "rad"),
    (r"stretch_cmd_(.+)", "muscles/stretch/command/{0}", "m"),
    (r"stretch_filt_(.+)", "muscles/stretch/filtered/{0}", "m"),
    (r"force_passive_(.+)", "muscles/force/passive/{0}", "N"),
    (r"force_active_(.+)", "muscles/force/active/{0}", "N"),
    (r"tau_springs_(.+)", "torques/springs/{0}", "N m"),
    (r"tau_mean_(.+)", "torques/applied_mean/{0}", "N m"),
    (r"tau_(.+)", "torques/controller/{0}", "N m"),
    (r"pulse_(.+)", "servos/pulse/{0}", "us"),
    (r"servo_angle_(.+)_deg", "servos/angle/{0}", "deg"),
    (r"tension_(.+)_N", "springs/tension/{0}", "N"),
    (r"foot_(x|z)_m", "feet/{0}", "m"),
    (r"foot_(pitch)_rad", "feet/{0}", "rad"),
    (r"foot_(.+)_normal_N", "ground/force/{0}_normal", "N"),
    (r"foot_(.+)_tangential_N", "ground/force/{0}_tangential", "N"),
    (r"foot_(.+)_cop_x_m", "ground/cop/{0}", "m"),
    (r"foot_(.+)_contact", "ground/contact/{0}", "1"),
    (r"grf_(x|z)_N", "ground/force/{0}", "N"),
    (r"grf_cop_(x)_m", "ground/cop/{0}", "m"),
    (r"suspension_(tension)_N", "rig/cable_{0}", "N"),
    (r"push_f(x|z)_N", "disturbances/push/{0}", "N"),
    (r"floor_(accel)_m_s2", "disturbances/floor_{0}", "m/s^2"),
    (r"(period|step)_s", "timing/{0}", "s"),
)
_COMPILED = tuple((re.compile(pattern), path, unit) for pattern, path, unit in RULES)


def _rerun() -> ModuleType:
    from biobalance.config.extras import require

    return require("rerun", "viz", "view")


def entity_path(column: str) -> tuple[str, str]:
    """Where a log column goes in the recording, and its unit.

    Parameters
    ----------
    column : str
        A log column's name (``q_ankle``, ``pulse_ankle_left``, ``grf_z_N``, ...).

    Returns
    -------
    path : str
        The entity path, without the leading slash (:data:`RULES`; ``other/<column>`` when no
        rule matches); its parts are escaped as Rerun needs.
    unit : str
        The column's unit ("1" for dimensionless), shown in the series' name.
    """
    rr = _rerun()
    for pattern, path, unit in _COMPILED:
        m = pattern.fullmatch(column)
        if m:
            parts = path.format(m.group(1)).split("/")
            return "/".join(rr.escape_entity_path_part(p) for p in parts), unit
    return "other/" + rr.escape_entity_path_part(column), ""


def _series(columns: Sequence[str]) -> dict[str, tuple[int, str]]:
    """Entity path -> (column index, unit) for every column but ``t``."""
    out: dict[str, tuple[int, str]] = {}
    for i, c in enumerate(columns):
        if c == "t":
            continue
        path, unit = entity_path(c)
        out[path] = (i, unit)
    return out


def blueprint(columns: Sequence[str], robot: bool = True) -> Any:
    """The panels a balance researcher watches, for the series this log has.

    Parameters
    ----------
    columns : sequence of str
        The log's columns (panels for absent groups are left out).
    robot : bool
        Whether the recording has the 3-D robot (``/robot``).

    Returns
    -------
    rerun.blueprint.Blueprint
        Left: the 3-D view and the ground reaction; right: a grid of time series (joint
        angles, torques, muscle forces, gains and neural input, stretch commands, servo
        pulses, what else the log has).
    """
    rr = _rerun()
    rrb = rr.blueprint
    groups = {p.split("/")[0] for p in _series(columns)}

    def view(origin: str, name: str) -> Any:
        return rrb.TimeSeriesView(origin=origin, name=name)

    left = []
    if robot:
        left.append(rrb.Spatial3DView(origin="/robot", name="Robot (3-D)"))
    if "ground" in groups:
        left.append(view("/ground/force", "Ground reaction force [N]"))
        left.append(view("/ground/cop", "Centre of pressure x [m]"))
    panels = [
        ("angles", "/angles", "Joint angles [rad]"),
        ("torques", "/torques", "Joint torques [N m]"),
        ("muscles", "/muscles/force", "Muscle forces [N]"),
        ("gains", "/gains", "Gain multiplier G (Eq. 4)"),
        ("neural_input", "/neural_input", "Neural input u [rad]"),
        ("muscles", "/muscles/stretch", "Stretch commands [m]"),
        ("velocities", "/velocities", "Joint velocities [rad/s]"),
        ("servos", "/servos/pulse", "Servo pulses [us]"),
        ("servos", "/servos/angle", "Servo horn angles [deg]"),
        ("springs", "/springs", "Spring tensions [N]"),
        ("feet", "/feet", "Foot pose [m, rad]"),
        ("rig", "/rig", "Rig cable [N]"),
        ("disturbances", "/disturbances", "Disturbances"),
        ("timing", "/timing", "Loop timing [s]"),
        ("other", "/other", "Other columns"),
    ]
    paths = ["/" + p for p in _series(columns)]
    right = [
        view(origin, name)
        for group, origin, name in panels
        if group in groups and any(p.startswith(origin + "/") for p in paths)
    ]
    body = rrb.Horizontal(rrb.Vertical(*left), rrb.Grid(*right), column_shares=[2, 3])
    return rrb.Blueprint(body, collapse_panels=True)


def _static_series(rec: Any, columns: Sequence[str]) -> None:
    """Each series' name (joint or muscle, and unit), logged once."""
    rr = _rerun()
    for path, (_i, unit) in _series(columns).items():
        label = path.rsplit("/", 1)[-1] + (f" [{unit}]" if unit and unit != "1" else "")
        rec.log(path, rr.SeriesLines(names=label), static=True)
    if "force_passive_hip_pos" in columns and "force_active_hip_pos" in columns:
        for m in _muscles(columns):
            rec.log(f"muscles/force/total/{m}", rr.SeriesLines(names=f"{m} [N]"), static=True)


def _muscles(columns: Sequence[str]) -> list[str]:
    return [c.removeprefix("force_passive_") for c in columns if c.startswith("force_passive_")]


def send_log(
    rec: Any,
    columns: Sequence[str],
    rows: np.ndarray,
    kinematics: Kinematics | None = None,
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
    if kinematics is not None:
        _send_poses(rec, columns, rows, kinematics, times)


def _body_name(model: Any, b: int) -> str:
    import mujoco

    rr = _rerun()
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
    return rr.escape_entity_path_part("world" if b == 0 else name)


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's quaternions (w, x, y, z) in Rerun's order (x, y, z, w)."""
    return np.asarray(wxyz)[..., [1, 2, 3, 0]]


def _send_poses(
    rec: Any, columns: list[str], rows: np.ndarray, kin: Kinematics, times: list[Any]
) -> None:
    """Each body's world pose per row, by MuJoCo forward kinematics of the logged angles."""
    from biobalance.report.animation.run_folder import FOOT_POSE

    rr = _rerun()
    true = all(f"q_true_{j}" in columns for j in JOINTS)
    names = [f"q_true_{j}" if true else f"q_{j}" for j in JOINTS]
    missing = [c for c in names if c not in columns]
    if missing:
        raise InputError(f"the robot's pose needs the column {missing[0]}")
    q = rows[:, [columns.index(c) for c in names]]
    foot = (
        rows[:, [columns.index(c) for c in FOOT_POSE]]
        if all(c in columns for c in FOOT_POSE)
        else None
    )
    m = kin.model
    n = rows.shape[0]
    pos = np.empty((n, m.nbody, 3))
    quat = np.empty((n, m.nbody, 4))
    for k in range(n):
        d = kin.set(q[k], None if foot is None else foot[k])
        pos[k], quat[k] = d.xpos, d.xquat
    for b in range(1, m.nbody):
        rec.send_columns(
            f"robot/{_body_name(m, b)}",
            indexes=times,
            columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=_xyzw(quat[:, b])),
        )
    _send_ground_arrow(rec, columns, rows, kin, times)


def _send_ground_arrow(
    rec: Any, columns: list[str], rows: np.ndarray, kin: Kinematics, times: list[Any]
) -> None:
    """The floor's total force on the feet as an arrow from the centre of pressure."""
    rr = _rerun()
    if "grf_z_N" in columns:  # fixed feet: the weld's reaction (ground_reaction.csv)
        fx, fz = rows[:, columns.index("grf_x_N")], rows[:, columns.index("grf_z_N")]
        cop = rows[:, columns.index("grf_cop_x_m")]
        pose = kin.pose([0.0, 0.0, 0.0])
        sole_z = min(float(f[:, 1].min()) for f in pose.feet) if pose.feet else 0.0
    else:  # contact: the sum over the foot geoms, the centre of pressure weighted by force
        normal = [c for c in columns if re.fullmatch(r"foot_(.+)_normal_N", c)]
        if not normal:
            return
        fz = sum(rows[:, columns.index(c)] for c in normal)
        fx = sum(rows[:, columns.index(c.replace("_normal_N", "_tangential_N"))] for c in normal)
        moment = sum(
            np.nan_to_num(rows[:, columns.index(c.replace("_normal_N", "_cop_x_m"))])
            * rows[:, columns.index(c)]
            for c in normal
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where(fz > 0, moment / np.where(fz > 0, fz, 1.0), np.nan)
        sole_z = 0.0  # the floor plane MuJoCo adds (sim.mujoco_plant) lies at z = 0
    weight = float(kin.model.body_mass.sum()) * 9.81  # [N]; g as in robot.xml
    scale = ARROW_M_PER_WEIGHT / weight if weight > 0 else 0.0
    n = rows.shape[0]
    origins = np.column_stack([np.nan_to_num(cop), np.zeros(n), np.full(n, sole_z)])
    vectors = np.column_stack([fx * scale, np.zeros(n), fz * scale])
    rec.log("robot/ground_reaction", rr.Arrows3D.from_fields(colors=[[230, 120, 20]]), static=True)
    rec.send_columns(
        "robot/ground_reaction",
        indexes=times,
        columns=rr.Arrows3D.columns(origins=origins, vectors=vectors),
    )


def _log_geometry(rec: Any, kin: Kinematics) -> None:
    """The robot file's geoms, once, each under its body's entity in the body's frame."""
    import mujoco

    rr = _rerun()
    m = kin.model
    G = mujoco.mjtGeom
    kin.set([0.0, 0.0, 0.0])
    rec.log("robot", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # SPEC 1: x fwd, z up
    for g in range(m.ngeom):
        body = _body_name(m, int(m.geom_bodyid[g]))
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        path = f"robot/{body}/{rr.escape_entity_path_part(name)}"
        size = m.geom_size[g]
        color = (np.clip(m.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
        kind = int(m.geom_type[g])
        if kind == G.mjGEOM_BOX:
            shape = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
        elif kind == G.mjGEOM_CAPSULE:  # MuJoCo: centred on z; Rerun: from 0 to length on z
            shape = rr.Capsules3D(
                lengths=[2 * size[1]],
                radii=[size[0]],
                translations=[[0, 0, -size[1]]],
                colors=[color],
            )
        elif kind == G.mjGEOM_CYLINDER:
            shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color])
        elif kind in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID):
            half = [size[0]] * 3 if kind == G.mjGEOM_SPHERE else size
            shape = rr.Ellipsoids3D(half_sizes=[half], colors=[color], fill_mode="solid")
        elif kind == G.mjGEOM_PLANE:  # an infinite plane (size 0) drawn 1 m wide [estimate]
            sx, sy = (s if s > 0 else 1.0 for s in size[:2])
            shape = rr.Boxes3D(half_sizes=[[sx, sy, 0.0]], colors=[color], fill_mode="solid")
        elif kind == G.mjGEOM_MESH:
            mid = int(m.geom_dataid[g])
            v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            f0, nf = m.mesh_faceadr[mid], m.mesh_facenum[mid]
            shape = rr.Mesh3D(
                vertex_positions=m.mesh_vert[v0 : v0 + nv],
                triangle_indices=m.mesh_face[f0 : f0 + nf],
                albedo_factor=color,
            )
        else:
            continue  # heightfields, SDFs: nothing a sagittal balance robot is drawn with
        rec.log(
            path,
            rr.Transform3D(translation=m.geom_pos[g], quaternion=_xyzw(m.geom_quat[g])),
            shape,
            static=True,
        )


def _spawn_viewer(rec: Any) -> None:
    """Start a Rerun viewer: the one rerun-sdk installed beside this Python first (a venv's
    ``bin`` need not be on PATH), else the one on PATH."""
    import sys

    here = str(Path(sys.executable).parent)
    if (Path(here) / "rerun").is_file() and here not in os.environ.get("PATH", "").split(
        os.pathsep
    ):
        os.environ["PATH"] = here + os.pathsep + os.environ.get("PATH", "")
    try:
        rec.spawn(connect=False)
    except RuntimeError as exc:
        raise InputError(
            f"cannot open a Rerun viewer ({_first_line(exc)}); use a .rrd file"
        ) from None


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
        Open a Rerun viewer and stream to it.
    name : str
        The recording's name in the viewer.

    Returns
    -------
    Recorder
        Send rows with :meth:`Recorder.send`, then :meth:`Recorder.close`.

    Raises
    ------
    InputError
        Neither ``save`` nor ``spawn``; a ``save`` path that is a folder or whose folder does
        not exist.
    """
    rr = _rerun()
    if save is None and not spawn:
        raise InputError("a Rerun recording needs a file to save to or a viewer to spawn")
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
    sinks = []
    if spawn:
        _spawn_viewer(rec)
        sinks.append(rr.GrpcSink())
    if tmp is not None:
        sinks.append(rr.FileSink(str(tmp)))
    rec.set_sinks(*sinks, default_blueprint=bp)
    rec.send_recording_name(name)
    _static_series(rec, columns)
    kin = None
    if robot is not None:
        from biobalance.report.animation.kinematics import Kinematics

        kin = Kinematics(robot)
        _log_geometry(rec, kin)
    return Recorder(rec, list(columns), kin, save, tmp)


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
    """

    def __init__(
        self,
        rec: Any,
        columns: list[str],
        kinematics: Kinematics | None,
        save: Path | None,
        tmp: Path | None,
    ) -> None:
        self.rec, self.columns, self.kinematics = rec, columns, kinematics
        self.save, self.tmp = save, tmp

    def send(self, rows: np.ndarray) -> None:
        """Send a block of rows (:func:`send_log`).

        Parameters
        ----------
        rows : numpy.ndarray, shape (n, len(columns))
            The next rows of the log, SI units.
        """
        send_log(self.rec, self.columns, rows, self.kinematics)

    def close(self) -> Path | None:
        """Flush the stream; the ``.rrd`` file (if any) appears under its name whole.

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
    robot: Robot | None,
    save: Path | None,
    spawn: bool,
    name: str,
) -> Path | None:
    recorder = open_recording(columns, robot=robot, save=save, spawn=spawn, name=name)
    try:
        recorder.send(rows)
    except BaseException:
        recorder.abort()
        raise
    return recorder.close()


def record_run(
    traj: Trajectory,
    p: Params,
    robot: Robot,
    *,
    save: Path | None = None,
    spawn: bool = False,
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
    return _record(columns, rows, robot, save, spawn, f"biobalance simulate ({traj.stop})")


def record_run_folder(
    run_dir: Path, *, save: Path | None = None, spawn: bool = False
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
        try:
            gcols, gdata = read_trajectory_csv(gpath)
        except ValueError as exc:
            raise InputError(f"{gpath}: cannot parse the numbers: {exc}") from None
        if gcols[:1] != ["t"] or gdata.shape[0] != rows.shape[0] or gdata.shape[1] != len(gcols):
            raise InputError(f"{gpath}: does not match trajectory.csv (its rows or columns)")
        if not np.allclose(gdata[:, 0], rows[:, 0], rtol=0, atol=1e-9):
            raise InputError(f"{gpath}: its times are not trajectory.csv's")
        columns += gcols[1:]
        rows = np.column_stack([rows, gdata[:, 1:]])
    outcome = run.summary.get("outcome", "")
    name = f"{Path(run_dir).name} ({outcome})" if outcome else Path(run_dir).name
    return _record(columns, rows, run.robot, save, spawn, name)


def emulator_columns(robot: EmulatedRobot) -> list[str]:
    """The columns :class:`EmulatorStream` records of an emulated robot.

    Parameters
    ----------
    robot : EmulatedRobot
        The emulated robot (:class:`biobalance.sim.servo_robot.EmulatedRobot`).

    Returns
    -------
    list of str
        ``t`` [s]; the true joint angles ``q_true_<joint>`` [rad] and velocities
        ``qd_true_<joint>`` [rad/s]; per servo the pulse it received ``pulse_<servo>`` [us]
        (nan: none, or off), its horn angle ``servo_angle_<servo>_deg`` [deg] and its wire's
        tension ``tension_<servo>_N`` [N]; the springs' joint torques ``tau_springs_<joint>``
        [N m] (mean over the last tick; nan while held); then the plant's own columns (with
        the feet on the floor: each foot's normal and tangential force [N], centre of
        pressure x [m], contact, and the feet's pose).
    """
    names = [s.name for s in robot.hw.servos]
    return [
        "t",
        *(f"q_true_{j}" for j in JOINTS),
        *(f"qd_true_{j}" for j in JOINTS),
        *(f"pulse_{n}" for n in names),
        *(f"servo_angle_{n}_deg" for n in names),
        *(f"tension_{n}_N" for n in names),
        *(f"tau_springs_{j}" for j in JOINTS),
        *robot.plant.extra_columns,
    ]


class EmulatorStream:
    """``biobalance emulate --rerun``: the emulated robot, sampled every tick, sent in blocks.

    :meth:`sample` (called by the emulator after each tick, :func:`biobalance.hardware.
    emulator.serve`'s ``on_tick``) copies the robot's state into a row; every
    :data:`EMULATOR_BLOCK_S` of emulated time the block goes to a sender thread, which sends
    it with :meth:`Recorder.send` (``send_columns`` per series, the robot's pose), so the
    real-time loop only copies numbers.

    Parameters
    ----------
    robot : EmulatedRobot
        The emulated robot.
    model_robot : Robot
        Its robot file (geometry and forward kinematics for the 3-D view).
    save : pathlib.Path, optional
        The ``.rrd`` file to write.
    spawn : bool
        Open a viewer and stream to it.
    period_s : float
        The emulator's tick [s] (sets the block's rows).
    """

    def __init__(
        self,
        robot: EmulatedRobot,
        model_robot: Robot,
        *,
        save: Path | None = None,
        spawn: bool = False,
        period_s: float = 1e-3,
    ) -> None:
        import queue
        import threading

        self.robot = robot
        self.columns = emulator_columns(robot)
        self.recorder = open_recording(
            self.columns, robot=model_robot, save=save, spawn=spawn, name="biobalance emulate"
        )
        self._rows = max(1, round(EMULATOR_BLOCK_S / period_s))
        self._block = np.empty((self._rows, len(self.columns)))
        self._n = 0
        self._extra = np.empty(len(robot.plant.extra_columns))
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._send, name="rerun-emulate", daemon=True)
        self._thread.start()
        self.sample()  # the posture it starts from, t = 0

    def sample(self) -> None:
        """Record the robot's state now as one row (sent with its block)."""
        r, plant = self.robot, self.robot.plant
        row = self._block[self._n]
        ns = len(r.hw.servos)
        row[0] = r.t
        row[1:4] = plant.data.qpos[plant.qpos_index]
        row[4:7] = plant.data.qvel[plant.dof_index]
        k = 7
        row[k : k + ns] = np.where(r.powered, r.commanded_us, np.nan)
        row[k + ns : k + 2 * ns] = r.angle_deg
        row[k + 2 * ns : k + 3 * ns] = r.tensions()
        k += 3 * ns
        row[k : k + 3] = r.springs_mean_N_m
        if self._extra.size:
            plant.measure(self._extra)
            row[k + 3 :] = self._extra
        self._n += 1
        if self._n == self._rows:
            self._queue.put(self._block)
            self._block = np.empty_like(self._block)
            self._n = 0

    def _send(self) -> None:
        while (block := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self.recorder.send(block)
                except BaseException as exc:  # reported by close(), in the caller's thread
                    self._error = exc

    def close(self) -> Path | None:
        """Send what is left, stop the sender and close the recording.

        Returns
        -------
        pathlib.Path or None
            The ``.rrd`` file written, if any.
        """
        if self._n:
            self._queue.put(self._block[: self._n].copy())
            self._n = 0
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            self.recorder.abort()
            raise self._error
        return self.recorder.close()
