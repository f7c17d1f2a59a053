"""Loading and checking the robot model (MJCF or URDF) that the plant simulates.

A robot file must contain three hinge joints named ``ankle``, ``knee`` and ``hip`` (SPEC 1):
each turning about the world +y axis at the upright posture (so that positive = the limb above
pitches forward, x forward, z up), chained foot -> ankle -> knee -> hip -> trunk. Any other
joints stay passive. A file that breaks these rules is refused with a message naming what is
wrong. See docs/robot.md.

This module is the package's doorway to MuJoCo, so importing it also routes MuJoCo's warnings
(an unstable simulation, a bad model) into Python's :mod:`warnings` as :class:`MujocoWarning`
(:func:`route_mujoco_warnings`): MuJoCo's default handler would print them and append them to
``MUJOCO_LOG.TXT`` in the working directory.
"""

from __future__ import annotations

import hashlib
import re
import sys
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS

__all__ = [
    "MujocoWarning",
    "Robot",
    "default_robot_path",
    "load_robot",
    "route_mujoco_warnings",
]


class MujocoWarning(RuntimeWarning):
    """A warning MuJoCo raised, e.g. "Nan, Inf or huge value in QACC ... unstable".

    MuJoCo counts its simulation warnings in ``MjData.warning`` and reports the first of each
    kind per ``MjData``; :func:`route_mujoco_warnings` turns that report into this warning.
    """


def _warn(message: str) -> None:
    # Called by MuJoCo from C: an exception must not escape (it would abort the process), so
    # a filter that turns warnings into errors gets the warning printed instead.
    try:
        warnings.warn(message, MujocoWarning, stacklevel=2)
    except Exception:
        print(f"MujocoWarning: {message}", file=sys.stderr)


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to :mod:`warnings`, never to ``MUJOCO_LOG.TXT``.

    Installs a MuJoCo warning handler (``mujoco.set_mju_user_warning``) that issues each
    warning as a :class:`MujocoWarning`, attributed to the Python line that called MuJoCo,
    unless another handler is installed already (the user's wins). It also switches off the
    default log handler's file output while that file is the relative ``MUJOCO_LOG.TXT``
    (``mujoco.MjLogConfig``), so that nothing MuJoCo logs lands in the working directory.
    Called once when this module is imported; calling it again does nothing new.
    """
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)
    config = mujoco.MjLogConfig.get()
    if config.logto_file and config.logfile == "MUJOCO_LOG.TXT":
        config.logto_file = False
        config.set()


route_mujoco_warnings()


@dataclass(frozen=True)
class Robot:
    """A compiled MuJoCo model plus where its three controlled joints live.

    Attributes
    ----------
    model : mujoco.MjModel
        The robot as compiled from its file (no muscles; :mod:`biobalance.sim.mujoco_plant`
        adds them).
    path : pathlib.Path
        The robot file.
    sha256 : str
        Hex digest of the file's bytes (recorded in each run's summary).
    qpos_index : numpy.ndarray, shape (3,)
        ``qpos`` address of ankle, knee, hip.
    dof_index : numpy.ndarray, shape (3,)
        DOF (``qvel``) address of ankle, knee, hip.
    """

    model: mujoco.MjModel
    path: Path
    sha256: str
    qpos_index: np.ndarray  # (3,) qpos address of ankle, knee, hip
    dof_index: np.ndarray  # (3,) dof address of ankle, knee, hip


def default_robot_path() -> Path:
    """The shipped robot file.

    Returns
    -------
    pathlib.Path
        ``data/robot.xml``, the estimated robot of SPEC 4.
    """
    return Path(str(resources.files("biobalance").joinpath("data/robot.xml")))


_MJ_XML_ERROR = re.compile(
    r"XML Error: (?P<what>.*?)\s*Element '(?P<el>[^']*)', line (?P<line>\d+)"
)


def _load_error(path: Path, raw: bytes, exc: Exception) -> str:
    """MuJoCo's refusal as one line naming the file and line, in words rather than its XML
    parser's (TinyXML2's "Error=XML_ERROR_PARSING_ELEMENT ErrorID=6 (0x6) Line number=2")."""
    import xml.etree.ElementTree as ET

    try:  # not well-formed XML: Python's expat says where and what, readably
        ET.fromstring(raw)
    except ET.ParseError as bad:
        line, column = bad.position
        what = str(bad).split(":")[0]
        return f"{path}:{line}:{column + 1}: invalid XML: {what}"
    text = " ".join(str(exc).split())
    m = _MJ_XML_ERROR.search(text)
    if m:
        return f"{path}:{m['line']}: <{m['el']}>: {m['what'].rstrip(' .:')}"
    return f"{path}: MuJoCo cannot load it: {text or type(exc).__name__}"


def load_robot(path: str | Path | None = None) -> Robot:
    """Compile a robot file and check its joints (SPEC 1, docs/robot.md).

    Parameters
    ----------
    path : str or pathlib.Path, optional
        An MJCF (``.xml``, ``.mjcf``) or URDF (``.urdf``) file. None: the shipped estimate
        (:func:`default_robot_path`).

    Returns
    -------
    Robot
        The compiled model and the addresses of ankle, knee and hip.

    Raises
    ------
    InputError
        Naming the file and what is wrong: unreadable, not MJCF/URDF, refused by MuJoCo, or
        joints missing, not hinges about +y, or not chained ankle -> knee -> hip.
    """
    path = Path(path) if path is not None else default_robot_path()
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read robot file ({exc.strerror})") from None
    if path.suffix.lower() not in (".xml", ".mjcf", ".urdf"):
        raise InputError(f"{path}: robot file must be MJCF (.xml) or URDF (.urdf)")
    try:
        # From the path, not the bytes, so that meshes and includes resolve relative to it.
        model = mujoco.MjModel.from_xml_path(str(path))
    except (ValueError, mujoco.FatalError) as exc:
        raise InputError(_load_error(path, raw, exc)) from None
    qpos_index, dof_index = _check_joints(model, path)
    return Robot(model, path, hashlib.sha256(raw).hexdigest(), qpos_index, dof_index)


def _check_joints(model: mujoco.MjModel, path: Path) -> tuple[np.ndarray, np.ndarray]:
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    missing = [n for n in JOINTS if n not in names]
    if missing:
        raise InputError(
            f"{path}: missing joint(s) {', '.join(missing)} "
            f"(found: {', '.join(n or '?' for n in names) or 'none'})"
        )
    ids = [names.index(n) for n in JOINTS]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # world-frame joint axes at qpos0
    for name, jid in zip(JOINTS, ids, strict=True):
        if model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"{path}: joint '{name}' must be a hinge")
        axis = data.xaxis[jid]
        if not np.allclose(axis, (0.0, 1.0, 0.0), atol=1e-6):
            raise InputError(
                f"{path}: joint '{name}' turns about {np.round(axis, 4).tolist()} "
                "in the world frame; it must be +y (x forward, z up, SPEC 1)"
            )
    bodies = [model.jnt_bodyid[j] for j in ids]
    for lower, upper, lname, uname in (
        (bodies[0], bodies[1], "ankle", "knee"),
        (bodies[1], bodies[2], "knee", "hip"),
    ):
        b = upper
        while b not in (0, lower):
            b = model.body_parentid[b]
        if b != lower:
            raise InputError(f"{path}: joint '{uname}' must sit above '{lname}' in the chain")
    qpos_index = np.array([model.jnt_qposadr[j] for j in ids], dtype=np.int64)
    dof_index = np.array([model.jnt_dofadr[j] for j in ids], dtype=np.int64)
    return qpos_index, dof_index
