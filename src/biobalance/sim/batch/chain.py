"""The robot as a closed-form chain: the three moving links' numbers, read from MuJoCo's model.

:class:`Chain` holds what the batched engine's plant (:mod:`biobalance.sim.batch.kernel`)
needs of the robot file, read from the model as MuJoCo compiled it (body masses, COM offsets,
pitch inertias, joint offsets; the feet fixed, SPEC 4), and refuses a model the closed form
does not describe (more joints, rotated bodies, springs, its own actuators, ...), so that such
a robot runs on MuJoCo instead (:func:`biobalance.sim.batch.trial.mujoco_trial`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biobalance.config import params
from biobalance.config.errors import InputError
from biobalance.sim.mujoco_plant import link_bodies

__all__ = [
    "LINKS",
    "Chain",
]


LINKS = ("shanks", "thighs", "trunk")  # generic names of the three moving links, in order


@dataclass(frozen=True)
class Chain:
    """The three moving links' numbers, read from the compiled robot model (SI units).

    ``offset[i]`` is joint i's position (x, z) in its parent body's frame (``offset[0]``, the
    ankle in the feet, is kept for completeness: a constant offset does not enter the
    dynamics); ``com[i]`` the COM of link i in its own frame; ``iyy[i]`` its inertia about
    the pitch axis through the COM; ``gravity`` the (x, z) gravity vector.

    Attributes
    ----------
    names : tuple of 3 str
        The model's body names of the shank, thigh and trunk links.
    mass : numpy.ndarray, shape (3,)
        Link masses [kg].
    com : numpy.ndarray, shape (3, 2)
        Each link's COM (x, z) in its own frame [m].
    offset : numpy.ndarray, shape (3, 2)
        Each joint's position (x, z) in its parent body's frame [m].
    iyy : numpy.ndarray, shape (3,)
        Pitch inertia about the COM [kg m^2].
    gravity : numpy.ndarray, shape (2,)
        Gravity (x, z) [m/s^2].
    """

    names: tuple[str, str, str]  # the model's body names of shank, thigh, trunk links
    mass: np.ndarray  # (3,)
    com: np.ndarray  # (3, 2)
    offset: np.ndarray  # (3, 2)
    iyy: np.ndarray  # (3,)
    gravity: np.ndarray  # (2,)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> Chain:
        """Read the chain from a compiled robot model.

        Parameters
        ----------
        model : mujoco.MjModel
            The robot (:attr:`biobalance.config.robot.Robot.model`), without muscles.

        Returns
        -------
        Chain

        Raises
        ------
        InputError
            For a model the closed form does not describe: more than the three joints,
            rotated bodies, joint offsets, armature, damping, springs, friction loss, bodies
            welded to a link, its own actuators or tendons, fluid forces, lateral gravity.
        """

        def refuse(why: str) -> InputError:
            return InputError(f"the batched engine needs a plain planar chain: {why}")

        joints = [model.joint(n).id for n in params.JOINTS]
        bodies = link_bodies(model)
        base = int(model.body_parentid[bodies[0]])
        if model.nv != 3:
            raise refuse(f"the robot has {model.nv} degrees of freedom, not 3 (ankle, knee, hip)")
        if [int(model.body_parentid[b]) for b in bodies[1:]] != bodies[:2]:
            raise refuse("knee and hip bodies must be the children of the ankle and knee bodies")
        for b in (*bodies, base):
            if not np.allclose(model.body_quat[b], [1, 0, 0, 0]):
                raise refuse(f"body '{model.body(b).name}' is rotated in its parent's frame")
        for j, name in zip(joints, params.JOINTS, strict=True):
            if np.any(model.jnt_pos[j] != 0.0):
                raise refuse(f"joint '{name}' is not at its body's origin")
            if np.any(model.dof_armature[model.jnt_dofadr[j]] != 0.0) or np.any(
                model.dof_damping[model.jnt_dofadr[j]] != 0.0
            ):
                raise refuse(f"joint '{name}' has armature or damping")
            if model.jnt_stiffness[j] != 0.0 or model.dof_frictionloss[model.jnt_dofadr[j]]:
                raise refuse(f"joint '{name}' has a spring or friction loss")
        # Bodies welded to a moving link would add to its mass: not lumped here.
        for b in range(1, model.nbody):
            if b in bodies or model.body_mass[b] == 0.0:
                continue
            a = b
            while a not in (0, *bodies):
                a = int(model.body_parentid[a])
            if a in bodies:
                raise refuse(f"body '{model.body(b).name}' is welded to a moving link")
        if np.any(model.qpos0[[model.jnt_qposadr[j] for j in joints]] != 0.0):
            raise refuse("a joint has a nonzero reference angle (ref)")
        if model.nu or model.ntendon:
            raise refuse("the robot file has its own actuators or tendons")
        if np.any(model.body_gravcomp[bodies] != 0.0):
            raise refuse("a link has gravity compensation")
        if model.opt.density or model.opt.viscosity:
            raise refuse("the model has fluid forces (density or viscosity)")
        g = model.opt.gravity
        if g[1] != 0.0:
            raise refuse("gravity has a lateral component")
        # Pitch inertia about the COM: the world-y diagonal entry of the (rotated) inertia.
        iyy = np.zeros(3)
        for i, b in enumerate(bodies):
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.body_iquat[b])
            row = rot.reshape(3, 3)[1]
            iyy[i] = float(np.sum(row**2 * model.body_inertia[b]))
        return cls(
            names=tuple(model.body(b).name for b in bodies),
            mass=model.body_mass[bodies].astype(float).copy(),
            com=model.body_ipos[bodies][:, [0, 2]].astype(float).copy(),
            offset=model.body_pos[bodies][:, [0, 2]].astype(float).copy(),
            iyy=iyy,
            gravity=np.array([g[0], g[2]], dtype=float),
        )
