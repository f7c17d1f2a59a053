"""The robot in 3-D in a Rerun recording: its geometry once, each body's pose per sample.

Each geom of the robot file is logged once (static) under its body's entity; each body's
world pose per row comes from MuJoCo's forward kinematics of the logged joint angles (the
:class:`~biobalance.report.animation.kinematics.Kinematics` the animation uses, so a contact
run's logged foot pose moves the whole robot), with the ground reaction drawn as an arrow
from the centre of pressure.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.report.rerun.entities import _rerun

if TYPE_CHECKING:
    from biobalance.report.animation.kinematics import Kinematics

__all__ = [
    "ARROW_M_PER_WEIGHT",
]


# [estimate] The ground reaction arrow's length per robot weight: half a metre for the whole
# weight is about the height of a small humanoid, so the arrow reads beside the robot.
ARROW_M_PER_WEIGHT = 0.5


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
