"""What the floor must do for the robot, and what it did.

Fixed feet (the paper's assumption, Section 2.1.1) hide the ground reaction in the weld. It is
recovered from the logged motion (q, qd, and qdd as central differences of qd) by inverse
dynamics: the force F and the moment M_O (about the world origin) that the world exerts on
the feet are, by Newton and Euler for the whole robot (the feet do not move),

    F   = sum_b m_b (a_b - g) - sum F_ext
    M_O = sum_b [ p_b x m_b (a_b - g) ]_y + I_b alpha_b - sum [ p x F_ext ]_y

over every body b of the feet's subtree (COM p_b, acceleration a_b; pitch inertia I_b about
its COM, angular acceleration alpha_b; the feet and what is welded to them do not move).
Muscle forces are internal and cancel; gravity, motion and external pushes (and the inertial
force -m_b a_floor of floor motion, applied at each COM as gravity is) are what count. For
the plain three-link chain of :class:`biobalance.sim.batch.Chain` (the robot as MuJoCo
compiled it) the accelerations are written out in closed form, vectorised over the samples;
any other robot goes through MuJoCo's own inverse dynamics (``mj_rnePostConstraint``'s
``cfrc_int`` of the feet) one sample at a time, which is also what
``tests/sim/test_ground_closed_form.py`` checks the closed form against. The centre of pressure
on the floor (z = 0) is where the moment of F vanishes:

    x_cop = -M_O,y / F_z   (= c_x - (M_c,y + c_z F_x) / F_z about any point c)

The assumption holds while F_z > 0 (the floor only pushes), x_cop stays on the sole (else
the foot would tip about its heel or toe) and |F_x| / F_z stays below the friction
coefficient (else it would slide). With contact, the same quantities come from the contact
forces directly (:meth:`biobalance.sim.mujoco_plant.MujocoPlant.measure`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.mujoco_plant import MujocoPlant, foot_and_trunk_bodies, link_bodies, sole_x
from biobalance.trajectory import Trajectory

__all__ = [
    "LIFT_M",
    "REACTION_COLUMNS",
    "SLIP_M",
    "contact_summary",
    "fixed_feet_reaction",
    "reaction_summary",
    "sole_extent",
]

REACTION_COLUMNS = ("grf_x_N", "grf_z_N", "grf_cop_x_m")


def sole_extent(robot: Robot) -> tuple[float, float]:
    """Where the sole ends, from the foot body's colliding geoms.

    Parameters
    ----------
    robot : Robot
        The robot file.

    Returns
    -------
    heel_x, toe_x : float
        Heel and toe x in the foot frame [m] (a box's half length, another geom's bounding
        radius, about its centre); nan without colliding geoms
        (:func:`~biobalance.sim.mujoco_plant.sole_x`).
    """
    return sole_x(robot.model)


def fixed_feet_reaction(traj: Trajectory, robot: Robot, p: Params) -> np.ndarray:
    """The ground reaction the weld supplied to fixed feet, by inverse dynamics.

    At each sample the logged (true) q, qd and qdd (central differences of qd) and the
    disturbance forces give the force F and moment M_O the world exerts on the feet, and the
    centre of pressure on the floor is x_cop = -M_O,y / F_z (module docstring): in closed
    form for a plain three-link chain, else through MuJoCo's ``mj_rnePostConstraint``.

    Parameters
    ----------
    traj : Trajectory
        A fixed-feet run.
    robot : Robot
        Its robot.
    p : Params
        Its parameters (plant, disturbances).

    Returns
    -------
    numpy.ndarray, shape (n_samples, 3)
        F_x [N], F_z [N] and x_cop [m] (nan where F_z <= 0) at each logged sample:
        :data:`REACTION_COLUMNS`.
    """
    q, qd = traj.true_state()
    qdd = np.gradient(qd, traj.period, axis=0) if len(qd) > 1 else np.zeros_like(qd)
    out = _closed_form(q, qd, qdd, traj.t, robot.model, p)
    return out if out is not None else _by_mujoco(q, qd, qdd, traj, robot, p)


def _closed_form(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    t: np.ndarray,
    model: mujoco.MjModel,
    p: Params,
) -> np.ndarray | None:
    """The module docstring's sums for the plain chain, vectorised over the samples; None
    for a robot the closed form does not describe (then :func:`_by_mujoco`)."""
    from biobalance.sim.batch import Chain  # the batch engine's reading of the chain

    try:
        chain = Chain.from_model(model)
    except InputError:
        return None
    foot, _ = foot_and_trunk_bodies(model)
    links = link_bodies(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # at qpos0 = 0 (Chain refuses a joint ref)
    if not np.allclose(data.xmat[foot], np.eye(3).ravel(), rtol=0.0, atol=1e-12):
        return None  # feet rotated in the world: not the chain's frame
    # Bodies the weld carries: the feet's subtree. Chain refuses massive bodies welded to a
    # link, so apart from the three links they are still (the feet and what hangs on them).
    carried = [b for b in range(model.nbody) if _descends(model, b, foot)]
    still = [b for b in carried if not any(_descends(model, b, k) for k in links)]
    where = {b: ("link", i) for i, b in enumerate(links)} | {b: ("still", b) for b in still}
    pushes = []
    for push in p.disturbances.pushes:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, push.body)
        if b in where:
            pushes.append((where[b], push))
        elif b in carried or b < 0:
            return None  # a massless body on a link (or an unknown one: MuJoCo's message)
        # else: a body the feet do not carry; its force does not pass through the weld
    gx, gz = chain.gravity
    # Floor motion is an inertial force -m a(t) at every COM: a change of gravity along x.
    gx = np.full(t.shape, gx)
    for start, dur, a in p.disturbances.floor_accel:
        gx = gx - np.where((start <= t) & (t < start + dur), a, 0.0)
    # Absolute pitch, rate and angular acceleration of each link, one contiguous row per link.
    phi, om, al = (np.cumsum(np.ascontiguousarray(x.T), axis=0) for x in (q, qd, qdd))
    cos, sin = np.cos(phi), np.sin(phi)
    fx = np.zeros(t.shape)
    fz = np.zeros(t.shape)
    moment = np.zeros(t.shape)
    for b in still:  # at rest: only their weight
        m, (x, _, z) = model.body_mass[b], data.xipos[b]
        fx -= m * gx
        fz -= m * gz
        moment += z * (-m * gx) - x * (-m * gz)
    # The chain (sim.batch.plant_step's kinematics): joint origin o, COM c, their
    # accelerations; a body rotated by phi maps (x, z) to (x cos + z sin, -x sin + z cos),
    # e_y x r = (r_z, -r_x), so a point r off a body moving at (omega, alpha) accelerates
    # by alpha (r_z, -r_x) - omega^2 r relative to the body's origin.
    ox = data.xpos[foot, 0] + chain.offset[0, 0]
    oz = data.xpos[foot, 2] + chain.offset[0, 1]
    aox = aoz = 0.0
    pos = {}
    for i in range(3):
        if i > 0:
            dx = chain.offset[i, 0] * cos[i - 1] + chain.offset[i, 1] * sin[i - 1]
            dz = -chain.offset[i, 0] * sin[i - 1] + chain.offset[i, 1] * cos[i - 1]
            ox, oz = ox + dx, oz + dz
            aox = aox + al[i - 1] * dz - om[i - 1] ** 2 * dx
            aoz = aoz - al[i - 1] * dx - om[i - 1] ** 2 * dz
        rx = chain.com[i, 0] * cos[i] + chain.com[i, 1] * sin[i]
        rz = -chain.com[i, 0] * sin[i] + chain.com[i, 1] * cos[i]
        cx, cz = ox + rx, oz + rz
        # m (a - g): what the weld must supply for this link, less what gravity does
        px = chain.mass[i] * (aox + al[i] * rz - om[i] ** 2 * rx - gx)
        pz = chain.mass[i] * (aoz - al[i] * rx - om[i] ** 2 * rz - gz)
        fx += px
        fz += pz
        moment += cz * px - cx * pz + chain.iyy[i] * al[i]
        pos[i] = cx, cz
    for (kind, key), push in pushes:
        on = ((push.start_s <= t) & (t < push.start_s + push.duration_s)).astype(float)
        ex, ez = push.force_N[0] * on, push.force_N[1] * on
        x, z = pos[key] if kind == "link" else (data.xipos[key, 0], data.xipos[key, 2])
        fx -= ex
        fz -= ez
        moment -= z * ex - x * ez
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = np.where(fz > 0, -moment / fz, np.nan)
    return np.column_stack([fx, fz, cop])


def _descends(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    """Whether ``body`` is ``ancestor`` or below it in the kinematic tree."""
    while body != ancestor and body != 0:
        body = int(model.body_parentid[body])
    return body == ancestor


def _by_mujoco(
    q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, traj: Trajectory, robot: Robot, p: Params
) -> np.ndarray:
    """MuJoCo's inverse dynamics, one sample at a time: the force the world exerts on the
    feet, ``cfrc_int`` (a moment about the robot's centre of mass c, then a force), and
    x_cop = c_x - (M_y + c_z F_x) / F_z. ~12 us a sample; for robots :func:`_closed_form`
    does not describe."""
    plant = MujocoPlant.build(robot, p.with_updates({"simulation.muscles": "sampled"}))
    model, data, qidx, didx = plant.model, plant.data, plant.qpos_index, plant.dof_index
    foot = plant.meta["foot_body"]
    dist = Disturbances(model, p, traj.period) if p.disturbances.active() else None
    out = np.empty((len(q), 3))
    for k in range(len(q)):
        data.qpos[qidx], data.qvel[didx] = q[k], qd[k]
        if dist is not None:
            dist.forces(traj.t[k], data.xfrc_applied)
        mujoco.mj_forward(model, data)
        data.qacc[didx] = qdd[k]
        mujoco.mj_rnePostConstraint(model, data)
        moment, force = data.cfrc_int[foot, :3], data.cfrc_int[foot, 3:]
        c = data.subtree_com[model.body_rootid[foot]]
        cop = c[0] - (moment[1] + c[2] * force[0]) / force[2] if force[2] > 0 else np.nan
        out[k] = force[0], force[2], cop
    return out


def _first(mask: np.ndarray, t: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


LIFT_M = 1e-3  # [estimate] a heel or toe 1 mm up: far above contact penetration (~0.05 mm)
SLIP_M = 1e-3  # [estimate] 1 mm of sliding: far above the contact model's creep


def contact_summary(traj: Trajectory, friction: float) -> dict:
    """What the feet did on the floor in a contact run.

    Parameters
    ----------
    traj : Trajectory
        A run with ``plant.feet = "contact"`` (foot columns, sole in ``meta``).
    friction : float
        The foot-floor friction coefficient.

    Returns
    -------
    dict
        ``feet_lifted`` (a heel or toe more than :data:`LIFT_M` up), ``feet_lifted_at_s``
        [s], ``feet_lifted_how`` ("heel", "toes", "whole foot"), ``feet_slipped`` (more than
        :data:`SLIP_M` of sliding), ``feet_slipped_at_s`` [s], ``cop_margin_min_m`` [m] (the
        centre of pressure's least distance inside the sole), ``friction_ratio_max`` (largest
        |F_t| / F_n used), ``friction``; None where a quantity did not occur.
    """
    t = traj.t
    heel, toe = traj.meta["heel_x_m"], traj.meta["toe_x_m"]
    fz_cols = [c for c in traj.columns if c.startswith("foot_") and c.endswith("_normal_N")]
    names = [c.removeprefix("foot_").removesuffix("_normal_N") for c in fz_cols]
    x, z, pitch = traj["foot_x_m"], traj["foot_z_m"], traj["foot_pitch_rad"]
    # Sole corners' rise from where they started (the feet start settled on the floor, see
    # mujoco_plant.MujocoPlant._settle); rotation about +y takes a sole point x to z - x sin(pitch).
    z = z - z[0]
    z_heel = z - heel * np.sin(pitch)
    z_toe = z - toe * np.sin(pitch)
    lifted = (z_heel > LIFT_M) | (z_toe > LIFT_M)
    t_lift = _first(lifted, t)
    how = None
    if t_lift is not None:
        k = int(np.flatnonzero(lifted)[0])
        how = (
            "whole foot"
            if z_heel[k] > LIFT_M and z_toe[k] > LIFT_M
            else "heel"
            if z_heel[k] > LIFT_M
            else "toes"
        )
    slipped = np.abs(x - x[0]) > SLIP_M
    margins, ratios = [], []
    weight = traj.meta.get("weight_N", 1.0)
    for n in names:
        fz, ft = traj[f"foot_{n}_normal_N"], traj[f"foot_{n}_tangential_N"]
        cop = traj[f"foot_{n}_cop_x_m"]
        on = fz > 0.01 * weight / max(1, len(names))
        cop_foot = (cop - x)[on]  # in the foot's frame (small pitch)
        if cop_foot.size:
            margins.append(float(np.min(np.minimum(cop_foot - heel, toe - cop_foot))))
            ratios.append(float(np.max(np.abs(ft[on]) / fz[on])))
    return {
        "feet_lifted": t_lift is not None,
        "feet_lifted_at_s": t_lift,
        "feet_lifted_how": how,
        "feet_slipped": bool(slipped.any()),
        "feet_slipped_at_s": _first(slipped, t),
        "cop_margin_min_m": min(margins) if margins else None,
        "friction_ratio_max": max(ratios) if ratios else None,
        "friction": friction,
    }


def reaction_summary(
    reaction: np.ndarray, t: np.ndarray, sole: tuple[float, float], friction: float
) -> dict:
    """Whether the fixed-feet run needed a floor that pulls, holds an edge, or grips harder.

    Parameters
    ----------
    reaction : numpy.ndarray, shape (n, 3)
        F_x [N], F_z [N], x_cop [m] (:func:`fixed_feet_reaction`).
    t : numpy.ndarray, shape (n,)
        Sample times [s].
    sole : tuple of float
        Heel and toe x [m] (:func:`sole_extent`).
    friction : float
        The foot-floor friction coefficient.

    Returns
    -------
    dict
        ``weld_min_normal_N`` [N], ``weld_cop_margin_min_m`` [m], ``weld_friction_ratio_max``,
        ``weld_would_lift_at_s`` and ``weld_would_slip_at_s`` [s] (None: never), and
        ``paper_assumption_held`` (the floor never had to pull, hold an edge or grip beyond
        ``friction``: Section 2.1.1's fixed feet were a fair assumption).
    """
    fx, fz, cop = reaction.T
    heel, toe = sole
    margin = np.minimum(cop - heel, toe - cop)
    ratio = np.abs(fx) / np.where(fz > 0, fz, np.nan)
    pulls = fz <= 0
    tips = ~pulls & (margin < 0)
    slides = ~pulls & (ratio > friction)
    return {
        "weld_min_normal_N": float(np.min(fz)),
        "weld_cop_margin_min_m": float(np.nanmin(margin)) if np.isfinite(margin).any() else None,
        "weld_friction_ratio_max": float(np.nanmax(ratio)) if np.isfinite(ratio).any() else None,
        "weld_would_lift_at_s": _first(pulls | tips, t),
        "weld_would_slip_at_s": _first(slides, t),
        "paper_assumption_held": not bool((pulls | tips | slides).any()),
    }
