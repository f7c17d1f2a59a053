"""The batched engine's compiled kernels: the plant step and the trial loop (numba, ``nogil``).

:func:`plant_step` is one ``implicitfast``-like step of the three-link chain with its
continuous muscles (Eqs. 2-3, as MuJoCo's affine tendon actuators; the equations are in
:mod:`biobalance.sim.batch`'s docstring); ``_trial`` is the closed loop of
:func:`biobalance.sim.loop.run_python` around it, calling
:func:`biobalance.control.controller.controller_step` itself and writing each log row element
by element (the layout asserted below is :data:`biobalance.trajectory.COLUMNS`, then the
disturbance columns). They live in one module because ``_trial`` inlines the others.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biobalance.config import params
from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
)
from biobalance.sim.disturbances import COLUMNS as DISTURBANCE_COLUMNS
from biobalance.trajectory import COMPLETED, DIVERGED, FELL, SLICES, log_row, stop_code

__all__ = [
    "SCRATCH_SIZE",
    "WORK_SIZE",
    "plant_step",
]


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
        log_row(log[k], k * cfg.period, qm, v, sig)
        if noisy:
            _write_true(log[k], q, v)
        for i in range(sf.shape[0]):
            sf[i] = sig.stretch_filt[i]
        # Every row's period (the last one's too), for its tau_mean (Plant.advance).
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
