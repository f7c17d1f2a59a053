"""Many fixed-feet trials at once: a compiled three-link plant, the paper's controller, threads.

:func:`run_trials` runs a sweep (gains, initial conditions, variants, body masses, sensor
noise) and returns one ``reduce(trajectory, params)`` per trial, in order (for example
:func:`biobalance.analysis.outcome.summarize`). It is the engine for gain searches and
robustness sweeps; :func:`biobalance.sim.loop.simulate` stays the reference (MuJoCo) and the
engine for everything else (contact, cable, pushes, the actuator twin).
``tests/test_batch.py`` checks the two against each other.

The plant (feet fixed, SPEC 4) is the serial planar chain feet -> shanks -> thighs -> trunk,
written out in closed form from the robot model's own numbers as MuJoCo compiled them (body
masses ``body_mass``, COM offsets ``body_ipos``, pitch inertias ``body_inertia[:, 1]``, joint
offsets ``body_pos``; the derivation of ``tests/test_plant.py``):

    M(q) qdd + C(q, qd) qd + g(q) = tau_muscles(q, qd, s_f)

with M = sum_i m_i J_i^T J_i + I_i w_i w_i^T, C qd = sum_i m_i J_i^T Jdot_i qd and
g = -sum_i m_i J_i^T g_vec, J_i the COM Jacobian of link i (column j: e_y x (c_i - o_j)).

The muscles are continuous, as in ``mujoco_plant.py``'s MuJoCo actuators: Eqs. 2-3 are evaluated at
every integrator step from the current state, with the controller's filtered stretch command
s_f held over the controller sample. The step mirrors MuJoCo's ``implicitfast``:

    (M + h D) a = f(q, qd),   qd <- qd + h a,   q <- q + h qd

where f is every force at the current state and D = sum over the muscle components that pull
(tension > 0) of b R_i R_i^T: their damping is treated implicitly (the hip's R^2 B =
14.9 N m s/rad against a trunk inertia of ~0.003 kg m^2 is stiff), slack components are left
out (MuJoCo skips clamped actuators). The step h is ``simulation.plant_timestep_s`` (0.5 ms,
2 steps per 1 ms sample). The controller is :func:`biobalance.control.controller.controller_step`
itself, called inside the compiled kernel, and the loop (sense, stop checks, log row, hold)
is that of :func:`biobalance.sim.loop.run_python`.

It agrees with MuJoCo to round-off (~1e-15 deg over a 20 s sway; tests/test_batch.py
states the tolerances and what they catch), because it integrates the same discrete
equations; per core it runs ~10x as many controller steps per second as the compiled MuJoCo
loop (three links written out, no general-purpose engine).

Trials run on ``threads`` worker threads, each calling the kernel (numba, ``nogil``) on one
trial at a time into its own log buffer, then summarising that log with ``summarize`` and
dropping it: memory holds ``threads`` logs (7.8 MB each for 20 s), whatever the number of
trials. Only a window of trials is in flight at once; the results list is the only thing
that grows (~1-2 kB per trial). The log is ``simulate``'s (COLUMNS, plus the disturbance
columns with the true state when the sensors err, so ``summarize`` reads the robot's own
motion, as it does for ``simulate``).

What it does not model (contact feet, the cable, sampled muscles, another integrator,
pushes, floor motion, feedback delay), and robots that are not a plain chain (see
:meth:`Chain.from_model`), run on MuJoCo in the same pool (:func:`mujoco_trial`), so any
trial ``simulate`` can run can be in a sweep; only slower.
"""

from __future__ import annotations

import os
import queue
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numba import njit

from biobalance.config import params
from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    configure,
    controller_step,
    initial_state,
    new_signals,
)
from biobalance.sim.disturbances import COLUMNS as DISTURBANCE_COLUMNS
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import n_samples, simulate
from biobalance.sim.mujoco_plant import GRAVITY, link_bodies
from biobalance.trajectory import (
    COLUMNS,
    COMPLETED,
    DIVERGED,
    FELL,
    SLICES,
    STOP_NAMES,
    Trajectory,
    stop_code,
)

__all__ = [
    "LINKS",
    "NOISE_KEY",
    "PERTURBATIONS",
    "SCRATCH_SIZE",
    "WIDTH",
    "WORK_SIZE",
    "Chain",
    "default_threads",
    "mujoco_trial",
    "plant_step",
    "run_trials",
    "simulate_fixed",
    "split_trial",
    "unsupported",
]

LINKS = ("shanks", "thighs", "trunk")  # generic names of the three moving links, in order
PERTURBATIONS = ("mass_scale.", "inertia_scale.")  # trial keys that are not Params keys
NOISE_KEY = "sensor_noise_deg"  # trial key for disturbances.sensor_noise_deg

# The kernel writes log rows element by element; the layout it assumes is simulate's
# (COLUMNS, then for sensor errors the disturbance columns with the true state at 3..8).
assert [(s.start, s.stop) for s in SLICES.values()] == [
    (0, 1), (1, 4), (4, 7), (7, 10), (10, 13), (13, 19), (19, 25), (25, 31), (31, 37), (37, 40),
    (40, 43),
]  # fmt: skip
assert (
    DISTURBANCE_COLUMNS[3:9] == tuple(f"{s}_true_{j}" for s in ("q", "qd") for j in params.JOINTS)
    and len(DISTURBANCE_COLUMNS) == 9
)


# --- the robot as a closed-form chain ---------------------------------------------------------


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
            names=(
                model.body(bodies[0]).name,
                model.body(bodies[1]).name,
                model.body(bodies[2]).name,
            ),
            mass=model.body_mass[bodies].astype(float).copy(),
            com=model.body_ipos[bodies][:, [0, 2]].astype(float).copy(),
            offset=model.body_pos[bodies][:, [0, 2]].astype(float).copy(),
            iyy=iyy,
            gravity=np.array([g[0], g[2]], dtype=float),
        )


# --- the compiled plant step and trial loop ---------------------------------------------------


# Scratch layout of plant_step (offsets into ``work``): joint origins, COMs, their
# velocities (x, z per link), the mass matrix (row-major) and the force vector; _T: the
# muscles' joint torque summed over the steps (plant_step adds to it, the caller zeroes it).
_OX, _OZ, _CX, _CZ, _VOX, _VOZ, _VCX, _VCZ, _M, _F, _T = 0, 3, 6, 9, 12, 15, 18, 21, 24, 33, 36
WORK_SIZE = 39
SCRATCH_SIZE = WORK_SIZE + 3 + 64  # work, the measured angles, s_f of up to 64 muscles


@njit(nogil=True, inline="always")
def plant_step(
    q: np.ndarray,
    v: np.ndarray,
    sf: np.ndarray,
    mass: np.ndarray,
    com: np.ndarray,
    offset: np.ndarray,
    iyy: np.ndarray,
    gravity: np.ndarray,
    R: np.ndarray,
    k_pass: np.ndarray,
    b_pass: np.ndarray,
    k_act: np.ndarray,
    b_act: np.ndarray,
    h: float,
    work: np.ndarray,
) -> None:
    """One ``implicitfast``-like step of the chain with its continuous muscles, in place.

    Solves (M + h D) a = f(q, qd), then qd <- qd + h a, q <- q + h qd (module docstring),
    with the muscles of Eqs. 2-3 as MuJoCo's affine tendon actuators. World frame (x, z),
    origin at the ankle; a body rotated by phi about +y maps (x, z) to
    (x cos phi + z sin phi, -x sin phi + z cos phi), and e_y x r = (r_z, -r_x).

    Parameters
    ----------
    q : numpy.ndarray, shape (3,)
        Joint angles [rad], advanced in place.
    v : numpy.ndarray, shape (3,)
        Joint velocities [rad/s], advanced in place.
    sf : numpy.ndarray, shape (n_muscles,)
        The held filtered stretch commands s_f [m].
    mass, com, offset, iyy, gravity : numpy.ndarray
        The :class:`Chain`'s numbers (SI units), masses and inertias possibly scaled.
    R : numpy.ndarray, shape (n_muscles, 3)
        Moment arms [m].
    k_pass, b_pass, k_act, b_act : numpy.ndarray, shape (n_muscles,)
        Muscle stiffness [N/m] and damping [N s/m].
    h : float
        The step [s].
    work : numpy.ndarray, shape (WORK_SIZE,)
        Scratch.
    """
    phi = 0.0
    om = 0.0
    px = 0.0
    pz = 0.0
    pvx = 0.0
    pvz = 0.0
    pc = 1.0  # cos, sin and rate of the parent's pitch (the feet: 0)
    ps = 0.0
    pom = 0.0
    for i in range(3):
        if i > 0:  # joint i sits at offset[i] in its parent's frame
            rx = offset[i, 0] * pc + offset[i, 1] * ps
            rz = -offset[i, 0] * ps + offset[i, 1] * pc
            px += rx
            pz += rz
            pvx += pom * rz
            pvz -= pom * rx
        phi += q[i]
        om += v[i]
        c = np.cos(phi)
        s = np.sin(phi)
        rx = com[i, 0] * c + com[i, 1] * s
        rz = -com[i, 0] * s + com[i, 1] * c
        work[_OX + i] = px
        work[_OZ + i] = pz
        work[_VOX + i] = pvx
        work[_VOZ + i] = pvz
        work[_CX + i] = px + rx
        work[_CZ + i] = pz + rz
        work[_VCX + i] = pvx + om * rz
        work[_VCZ + i] = pvz - om * rx
        pc = c
        ps = s
        pom = om
    # Mass matrix M and f = -(C qd + g): M qdd = f + tau.
    for a in range(12):
        work[_M + a] = 0.0
    for i in range(3):
        # velocity-product acceleration of COM i, Jdot_i qd = sum_j qd_j e_y x (vc_i - vo_j)
        ax = 0.0
        az = 0.0
        for j in range(i + 1):
            ax += v[j] * (work[_VCZ + i] - work[_VOZ + j])
            az -= v[j] * (work[_VCX + i] - work[_VOX + j])
        ax -= gravity[0]
        az -= gravity[1]
        for j in range(i + 1):
            jx = work[_CZ + i] - work[_OZ + j]  # column j of COM i's Jacobian
            jz = -(work[_CX + i] - work[_OX + j])
            work[_F + j] -= mass[i] * (jx * ax + jz * az)
            for k in range(i + 1):
                kx = work[_CZ + i] - work[_OZ + k]
                kz = -(work[_CX + i] - work[_OX + k])
                work[_M + 3 * j + k] += mass[i] * (jx * kx + jz * kz) + iyy[i]
    # Muscles, as MuJoCo's affine actuators: f = gain*ctrl + (kp*len + kv*vel), clamped to
    # f <= 0; tendon length = -R q, moment = -R_i; tension = -f. Pulling ones: implicit.
    nm = R.shape[0]
    for kind in range(2):
        for i in range(nm):
            ln = 0.0
            vel = 0.0
            for j in range(3):
                ln += -R[i, j] * q[j]
                vel += -R[i, j] * v[j]
            if kind == 0:
                k = k_pass[i]
                b = b_pass[i]
                f = 0.0 + ((-k) * ln + (-b) * vel)
            else:
                k = k_act[i]
                b = b_act[i]
                f = (-k) * sf[i] + ((-k) * ln + (-b) * vel)
            if f < 0.0:  # pulling (f = 0 is clamped: skipped, as MuJoCo does)
                for j in range(3):
                    work[_F + j] += -R[i, j] * f
                    work[_T + j] += -R[i, j] * f  # MuJoCo's qfrc_actuator, summed
                    for kk in range(3):
                        work[_M + 3 * j + kk] += h * b * R[i, j] * R[i, kk]
    # Solve (M + h D) a = f by Cholesky (symmetric positive definite).
    l00 = np.sqrt(work[_M + 0])
    l10 = work[_M + 3] / l00
    l20 = work[_M + 6] / l00
    l11 = np.sqrt(work[_M + 4] - l10 * l10)
    l21 = (work[_M + 7] - l20 * l10) / l11
    l22 = np.sqrt(work[_M + 8] - l20 * l20 - l21 * l21)
    y0 = work[_F + 0] / l00
    y1 = (work[_F + 1] - l10 * y0) / l11
    y2 = (work[_F + 2] - l20 * y0 - l21 * y1) / l22
    a2 = y2 / l22
    a1 = (y1 - l21 * a2) / l11
    a0 = (y0 - l10 * a1 - l20 * a2) / l00
    v[0] += h * a0
    v[1] += h * a1
    v[2] += h * a2
    for j in range(3):
        q[j] += h * v[j]


@njit(nogil=True, inline="always")
def _write_row(row: np.ndarray, t: float, q: np.ndarray, qd: np.ndarray, sig: Signals) -> None:
    """:func:`biobalance.trajectory.log_row`, element by element (no temporary views)."""
    row[0] = t
    for j in range(3):
        row[1 + j] = q[j]
        row[4 + j] = qd[j]
        row[7 + j] = sig.gain[j]
        row[10 + j] = sig.u[j]
        row[37 + j] = sig.tau[j]
    for i in range(6):
        row[13 + i] = sig.stretch_cmd[i]
        row[19 + i] = sig.stretch_filt[i]
        row[25 + i] = sig.force_passive[i]
        row[31 + i] = sig.force_active[i]


@njit(nogil=True, inline="always")
def _write_true(row: np.ndarray, q: np.ndarray, qd: np.ndarray) -> None:
    """The disturbance columns of a row: no push, no floor motion, the true state."""
    for j in range(3):
        row[43 + j] = 0.0
        row[46 + j] = q[j]
        row[49 + j] = qd[j]


# Cached on disk: numba checks a cached kernel against this file only, but the cache folder is
# keyed by a hash of every module of the package (biobalance/__init__.py), so an edit to
# controller.py (or a block) starts a fresh cache instead of running the old controller_step.
# No NRT: the kernel allocates nothing, and without it numba emits no atomic reference
# counting on every array it takes out of the controller's named tuples (1.6x faster here).
@njit(nogil=True, _nrt=False, cache=True)
def _trial(
    cfg: ControllerConfig,
    state: ControllerState,
    sig: Signals,
    mass: np.ndarray,
    com: np.ndarray,
    offset: np.ndarray,
    iyy: np.ndarray,
    gravity: np.ndarray,
    h: float,
    substeps: int,
    q: np.ndarray,
    v: np.ndarray,
    fall_rad: float,
    sensor_bias: np.ndarray,
    sensor_noise: np.ndarray,
    log: np.ndarray,
    scratch: np.ndarray,
) -> tuple[int, int]:
    """One trial, the loop of ``run_python`` with the plant above; ``log`` rows as COLUMNS.

    ``q``, ``v`` (3,) hold the initial state and are advanced in place. With sensor errors,
    ``sensor_noise`` (n, 3) [rad] is each sample's noise and ``sensor_bias`` (3,) [rad] the
    bias, added to the measured angles, and ``log`` gets the disturbance columns too (the
    true state); without, ``sensor_noise`` has shape (0, 3). ``scratch``: SCRATCH_SIZE.
    """
    work = scratch[:WORK_SIZE]
    qm = scratch[WORK_SIZE : WORK_SIZE + 3]
    sf = scratch[WORK_SIZE + 3 : WORK_SIZE + 3 + cfg.moment_arms.shape[0]]
    for i in range(sf.shape[0]):
        sf[i] = 0.0
    noisy = sensor_noise.shape[0] > 0
    n = log.shape[0]
    for k in range(n):
        code = stop_code(q, v, fall_rad)
        if code == DIVERGED:
            return k, code
        if noisy:  # Disturbances.measured: (q + bias) + noise; velocities as they are
            for j in range(3):
                qm[j] = (q[j] + sensor_bias[j]) + sensor_noise[k, j]
        else:
            for j in range(3):
                qm[j] = q[j]
        controller_step(cfg, state, qm, v, sig)
        _write_row(log[k], k * cfg.period, qm, v, sig)
        if noisy:
            _write_true(log[k], q, v)
        for i in range(sf.shape[0]):
            sf[i] = sig.stretch_filt[i]
        # Every row's period (the last one's too), for its tau_mean (sim.loop.advance).
        for j in range(3):
            work[_T + j] = 0.0
        for _ in range(substeps):
            plant_step(
                q,
                v,
                sf,
                mass,
                com,
                offset,
                iyy,
                gravity,
                cfg.moment_arms,
                cfg.k_pass,
                cfg.b_pass,
                cfg.k_act,
                cfg.b_act,
                h,
                work,
            )
        for j in range(3):
            log[k, 40 + j] = work[_T + j] / substeps
        if code == FELL:
            return k + 1, code
    return n, COMPLETED


# --- one trial from parameters ----------------------------------------------------------------


def unsupported(p: Params) -> list[str]:
    """Why the batched engine cannot run these parameters.

    Parameters
    ----------
    p : Params
        One trial's parameters.

    Returns
    -------
    list of str
        One reason per unsupported feature (contact feet, suspension, sampled muscles, another
        integrator, pushes, floor motion, delay); empty when the engine can run them.
    """
    s, d = p.simulation, p.disturbances
    why = []
    if p.plant.feet != "fixed":
        why.append("plant.feet is not 'fixed'")
    if p.suspension.enabled:
        why.append("the suspension is enabled")
    if s.muscles != "continuous":
        why.append("simulation.muscles is not 'continuous'")
    if s.integrator != "implicitfast":
        why.append("simulation.integrator is not 'implicitfast' (the step mirrors it)")
    if d.pushes or d.floor_accel or d.feedback_delay_s > 0:
        why.append("pushes, floor motion and feedback delay are not modelled")
    return why


def _link_index(model: mujoco.MjModel, name: str) -> int:
    names = [model.body(b).name for b in link_bodies(model)]
    if name in names:
        return names.index(name)
    if name in LINKS:
        return LINKS.index(name)
    raise InputError(
        f"unknown body '{name}' (the moving links are {', '.join(LINKS)}"
        f" or, in this robot, {', '.join(names)})"
    )


def split_trial(
    trial: Mapping[str, Any], model: mujoco.MjModel
) -> tuple[dict, np.ndarray, np.ndarray]:
    """Split one trial's mapping into parameter updates and link scales.

    Parameters
    ----------
    trial : mapping
        ``mass_scale.<body>`` scales the link's mass and inertia, ``inertia_scale.<body>``
        its inertia only (a link's inertia is scaled by the product of the two); body is
        shanks, thighs, trunk or the model's own name of the link. ``sensor_noise_deg`` (a
        number [deg] for all three joints, or three numbers) is
        ``disturbances.sensor_noise_deg``. Every other key goes to ``Params.with_updates``.
    model : mujoco.MjModel
        The robot, for its link names.

    Returns
    -------
    updates : dict
        Dotted ``Params`` keys -> values.
    mass_scale : numpy.ndarray, shape (3,)
        Per link (shanks, thighs, trunk).
    inertia_scale : numpy.ndarray, shape (3,)
        Per link.

    Raises
    ------
    InputError
        For a scale that is not a positive number, or an unknown body.
    """
    updates: dict[str, Any] = {}
    mass = np.ones(3)
    inertia = np.ones(3)
    for key, value in trial.items():
        if key.startswith(PERTURBATIONS):
            kind, _, body = key.partition(".")
            try:
                scale = float(value)
            except (TypeError, ValueError):
                scale = float("nan")
            if not (np.isfinite(scale) and scale > 0):
                raise InputError(f"'{key}' must be a positive number, got {value!r}")
            i = _link_index(model, body)
            if kind == "mass_scale":
                mass[i] *= scale  # mass and, through it, inertia
            else:
                inertia[i] *= scale  # inertia only
        elif key == NOISE_KEY:
            noise = [value] * 3 if np.isscalar(value) else list(value)
            updates["disturbances.sensor_noise_deg"] = noise
        else:
            updates[key] = value
    return updates, mass, inertia


@dataclass
class _Trial:
    """One trial, resolved: parameters, scales, and what the kernel needs (``cfg`` is None
    when the trial runs on MuJoCo instead)."""

    p: Params
    mass_scale: np.ndarray
    inertia_scale: np.ndarray
    n: int
    cfg: ControllerConfig | None = None
    mass: np.ndarray | None = None
    iyy: np.ndarray | None = None
    bias: np.ndarray | None = None
    noise: np.ndarray | None = None

    @property
    def width(self) -> int:
        """Log columns: COLUMNS, and the disturbance columns when the sensors err."""
        return len(COLUMNS) + (len(DISTURBANCE_COLUMNS) if self.noise.shape[0] else 0)


WIDTH = len(COLUMNS) + len(DISTURBANCE_COLUMNS)  # of the kernel's log buffers


def _prepare(base: Params, model: mujoco.MjModel, chain: Chain | None, trial) -> _Trial:
    updates, ms, js = split_trial(trial, model)
    p = base.with_updates(updates) if updates else base
    t = _Trial(p, ms, js, n_samples(p))
    if chain is None or unsupported(p):
        return t
    d = p.disturbances
    if any(d.sensor_noise_deg) or any(d.sensor_bias_deg):
        # The stream of Disturbances.measured: a fresh generator, 3 normals per sample.
        rng = np.random.default_rng(d.noise_seed)
        z = rng.standard_normal((t.n, 3)) if any(d.sensor_noise_deg) else np.zeros((t.n, 3))
        t.noise = np.radians(d.sensor_noise_deg) * z
        t.bias = np.radians(d.sensor_bias_deg)
    else:
        t.noise = np.zeros((0, 3))
        t.bias = np.zeros(3)
    t.cfg = configure(p)
    t.mass = chain.mass * ms
    t.iyy = chain.iyy * ms * js
    return t


class _Workspace:
    """What a trial writes at every step (state, velocities, the controller's state and
    signals, scratch), in one block per worker thread, 64-byte aligned and padded: two
    threads writing small arrays that happen to share a cache line (numpy places small
    arrays side by side) slow each other down to about one core's speed (false sharing)."""

    PAD = 16  # doubles (128 bytes) before and after

    def __init__(self) -> None:
        state, sig = initial_state(), new_signals()
        shapes = [(3,), (3,), (SCRATCH_SIZE,)] + [a.shape for a in (*state, *sig)]
        sizes = [int(np.prod(s)) for s in shapes]
        self._buf = np.zeros(sum(sizes) + 2 * self.PAD + 8)
        offset = self.PAD + (-(self._buf.ctypes.data // 8)) % 8
        views = []
        for shape, size in zip(shapes, sizes, strict=True):
            views.append(self._buf[offset : offset + size].reshape(shape))
            offset += size
        self.q, self.v, self.scratch = views[:3]
        self.state = ControllerState(*views[3 : 3 + len(state)])
        self.sig = Signals(*views[3 + len(state) :])

    def reset(self, q: list[float], qd: list[float]) -> None:
        """Zero everything (the controller's initial state, SPEC 3) and set the state."""
        self._buf[:] = 0.0
        self.q[:] = q
        self.v[:] = qd


def _run(t: _Trial, chain: Chain, log: np.ndarray, ws: _Workspace) -> tuple[int, int]:
    """The kernel on one prepared trial; ``log`` (C order) has >= t.n rows, WIDTH columns."""
    p = t.p
    ws.reset(p.initial.q_rad, p.initial.qd_rad_s)
    return _trial(
        t.cfg,
        ws.state,
        ws.sig,
        t.mass,
        chain.com,
        chain.offset,
        t.iyy,
        chain.gravity,
        p.simulation.plant_timestep_s,
        p.substeps(),
        ws.q,
        ws.v,
        float(np.radians(p.simulation.fall_angle_deg)),
        t.bias,
        t.noise,
        log[: t.n],
        ws.scratch,
    )


def _trajectory(t: _Trial, log: np.ndarray, rows: int, code: int) -> Trajectory:
    columns = COLUMNS if t.width == len(COLUMNS) else (*COLUMNS, *DISTURBANCE_COLUMNS)
    return Trajectory(
        log[:rows, : t.width],
        STOP_NAMES[code],
        t.cfg.period,
        t.p.simulation.duration_s,
        columns,
        {"feet": "fixed", "engine": "batch"},
    )


def mujoco_trial(
    p: Params, robot: Robot, mass_scale: np.ndarray, inertia_scale: np.ndarray
) -> Trajectory:
    """One trial on MuJoCo, the reference path: ``simulate`` with link masses scaled.

    Parameters
    ----------
    p : Params
        The trial's parameters.
    robot : Robot
        The robot.
    mass_scale : numpy.ndarray, shape (3,)
        Scale of each link's mass and inertia (shanks, thighs, trunk).
    inertia_scale : numpy.ndarray, shape (3,)
        Further scale of each link's inertia.

    Returns
    -------
    Trajectory
        As :func:`~biobalance.sim.loop.simulate` returns it; when a scale is not 1, run with
        the Python engine on a plant whose compiled model has the scaled links.
    """
    if np.all(mass_scale == 1.0) and np.all(inertia_scale == 1.0):
        return simulate(p, robot)
    plant = build_plant(p, robot)
    m = plant.model
    for i, b in enumerate(link_bodies(m)):
        m.body_mass[b] *= mass_scale[i]
        m.body_inertia[b] *= mass_scale[i] * inertia_scale[i]
    plant.meta["weight_N"] = float(m.body_mass.sum() * GRAVITY)
    return simulate(p, plant, "python")


def _chain_or_none(robot: Robot) -> Chain | None:
    try:
        return Chain.from_model(robot.model)
    except InputError:
        return None


def simulate_fixed(p: Params, robot: Robot, trial: Mapping[str, Any] | None = None) -> Trajectory:
    """One trial on the batched engine, with its full log: for checks and plots.

    Parameters
    ----------
    p : Params
        The base parameters.
    robot : Robot
        The robot; it must be a plain chain (:meth:`Chain.from_model`).
    trial : mapping, optional
        Updates and perturbations, as one trial of :func:`run_trials`.

    Returns
    -------
    Trajectory
        The log :func:`~biobalance.sim.loop.simulate` returns for these parameters (to
        round-off), ``meta`` ``{"feet": "fixed", "engine": "batch"}``.

    Raises
    ------
    InputError
        Where the batched engine cannot run the trial (:func:`unsupported`) or the robot.
    """
    chain = Chain.from_model(robot.model)
    t = _prepare(p, robot.model, chain, trial or {})
    if t.cfg is None:
        raise InputError("the batched engine cannot run this trial: " + "; ".join(unsupported(t.p)))
    log = np.zeros((t.n, WIDTH))
    rows, code = _run(t, chain, log, _Workspace())
    traj = _trajectory(t, log, rows, code)
    traj.log = traj.log.copy()  # its own, C-ordered array
    return traj


def default_threads() -> int:
    """The default number of worker threads.

    Returns
    -------
    int
        The cores this process may run on (its CPU affinity), at least 1.
    """
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def run_trials(
    base: Params,
    robot: Robot,
    trials: Sequence[Mapping[str, Any]],
    reduce: Callable[[Trajectory, Params], Any],
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
) -> list[Any]:
    """Run every trial and return ``reduce(trajectory, params)`` of each, in the trials' order.

    Parameters
    ----------
    base : Params
        The parameters every trial starts from.
    robot : Robot
        The robot.
    trials : sequence of mapping
        One mapping of updates and perturbations per trial (below).
    reduce : callable
        ``reduce(trajectory, params)``, what to keep of each trial.
    progress : callable, optional
        ``progress(n)``, called with the number of trials finished so far.
    threads : int, optional
        Worker threads (default: :func:`default_threads`).

    Returns
    -------
    list
        ``reduce``'s result for each trial, in order.

    Notes
    -----
    ``reduce`` (for example :func:`biobalance.analysis.outcome.summarize`) runs in the worker
    thread, on a log buffer the worker reuses: keep what it returns, not the trajectory. Use
    :func:`biobalance.experiments.trials.run_trials` (``engine="batch"``) to get summaries.

    Each trial is a mapping of dotted ``Params.with_updates`` keys applied to ``base`` (e.g.
    ``{"controller.kp": [25, 185, 0], "initial.q_rad": [0.01, 0, 0]}``) plus the
    perturbations ``mass_scale.<body>``, ``inertia_scale.<body>`` (body: shanks, thighs,
    trunk, or the model's own names of those links) and ``sensor_noise_deg``.

    Fixed-feet trials (continuous muscles, ``implicitfast``, sensor noise and bias allowed)
    run on the compiled engine; any other trial, or every trial of a robot the closed form
    does not describe, runs on MuJoCo (:func:`mujoco_trial`, as ``simulate``) in the same
    pool: same results, at MuJoCo's speed. ``progress(n)`` is called from the calling thread
    with the number of trials finished so far. ``threads``: worker threads (default: the
    cores available). Bad keys or values raise InputError.
    """
    if not trials:
        return []
    chain = _chain_or_none(robot)
    n_threads = max(1, int(threads) if threads is not None else default_threads())
    results: list[Any] = [None] * len(trials)
    # One log buffer and workspace per worker; the log grown to the largest trial it ran.
    spaces: queue.SimpleQueue[tuple[np.ndarray, _Workspace]] = queue.SimpleQueue()
    for _ in range(n_threads):
        spaces.put((np.zeros((0, WIDTH)), _Workspace()))

    def work(index: int) -> tuple[int, dict]:
        t = _prepare(base, robot.model, chain, trials[index])
        if t.cfg is None:
            return index, reduce(mujoco_trial(t.p, robot, t.mass_scale, t.inertia_scale), t.p)
        log, ws = spaces.get()
        try:
            if log.shape[0] < t.n:
                log = np.zeros((t.n, WIDTH))
            rows, code = _run(t, chain, log, ws)
            summary = reduce(_trajectory(t, log, rows, code), t.p)
        finally:
            spaces.put((log, ws))
        return index, summary

    window = 4 * n_threads  # trials in flight (being prepared, run or summarised)
    done = 0
    next_index = 0
    with ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="biobalance") as pool:
        pending: set[Future] = set()
        try:
            while done < len(trials):
                while next_index < len(trials) and len(pending) < window:
                    pending.add(pool.submit(work, next_index))
                    next_index += 1
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    index, summary = fut.result()
                    results[index] = summary
                    done += 1
                    if progress is not None:
                        progress(done)
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
    return results
