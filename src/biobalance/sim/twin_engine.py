"""The compiled actuator twin: contact, servos, springs and the controller in one numba function.

The loop :func:`biobalance.sim.loop.run_python` runs over a
:class:`~biobalance.sim.twin.ServoTwinPlant`, with MuJoCo's C ``mj_step`` (and ``mj_forward``,
``mj_contactForce`` for the contact columns) called through ctypes on the plant's own
``MjData``, as :mod:`biobalance.sim.compiled` does for fixed feet. Every stage is the Python
twin's, written again with the same operations in the same order so that the bytes agree
(tests/test_twin_engine.py):

- controller output -> pulses, one small function per realisation
  (:data:`~biobalance.hardware.pipeline.REALISATIONS`): :func:`_torque_pulses` (the paper's
  Fig. 5, ``pipeline.servo_pulses``), :func:`_equilibrium_pulses`
  (``pipeline.equilibrium_pulses``); then the protocol's pulse grid
  (``boards.pulse_resolution``);
- the servos (``servo_robot.EmulatedRobot.advance``): latch at the update rate, dead band,
  speed limit;
- the springs (``EmulatedRobot.tensions``: Fig. 6 with its slack zone, saturated at the stall
  force), joint torques (``pipeline.joint_torques``), joint friction;
- sensor bias, noise (drawn beforehand from the same generator, in the same order) and delay;
  pushes and floor motion (evaluated beforehand per sample);
- with ``sensing`` (``ServoTwinPlant.digitise``): each reading rounded to its
  potentiometer's counts (ties to even, as ``np.round``) and back to radians, and the
  velocity from :class:`~biobalance.hardware.sensors.VelocityFilter`'s recursion, whose
  coefficient ``exp(-T / tau)`` is computed once outside the kernel by the same expression
  (so libm's ``exp`` gives it, not LLVM's); the filter's state comes from the plant's filter
  and goes back to it after the run;
- the contact columns (``MujocoPlant.measure``: foot forces, centre of pressure, contact
  flags, foot pose) and the cable's tension;
- the springs' torque averaged over the period's plant steps (``tau_mean_*``,
  ``EmulatedRobot.springs_mean_N_m``), the last row's period included.

Where the time goes (a 20 s trial with contact, benchmarks/bench_twin.py): MuJoCo, almost
all of it. Each sample needs the contact columns' ``mj_forward`` at the sample instant and two
0.5 ms plant steps; the first of those starts from the state that ``mj_forward`` has just
processed, so it runs ``mj_forwardSkip`` past the position and velocity stages and then the
integrator alone (``_FINISH``): the same numbers as ``mj_step`` for about a third less
of a step. The kernel's own arithmetic (controller, pipeline, servos, springs, the row) is a
few per cent; writing ``trajectory.csv`` is the CLI's next largest share.

The servo state lives in the :class:`~biobalance.sim.servo_robot.EmulatedRobot`'s own arrays,
which the kernel updates in place, so after a run the plant is where the Python loop leaves it.

The kernel is cached (numba ``cache=True``): MuJoCo's functions are external symbols of the
loaded libmujoco, not addresses.

mjData's ``ncon`` and ``contact`` are not exposed as arrays by the Python bindings; their
addresses are found once per plant (:func:`_contact_layout`) from fields that are, and checked
against the bindings' own values before the kernel trusts them.
"""

from __future__ import annotations

import ctypes
import math

import mujoco
import numpy as np
from numba import carray, njit, types

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
    initial_state,
    new_signals,
)
from biobalance.hardware import boards
from biobalance.hardware.pipeline import GEAR_RATIO, REALISATIONS, ServoArrays
from biobalance.hardware.safety import CommandShaper, start_stretch_m
from biobalance.sim.compiled import MJ_STEP as _MJ_STEP
from biobalance.sim.compiled import void_pointer as _void_pointer
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.twin import ServoTwinPlant
from biobalance.trajectory import COLUMNS, COMPLETED, DIVERGED, FELL, SLICES, log_row, stop_code

__all__ = ["can_run", "run_twin_compiled"]

# More of MuJoCo's C functions as external symbols (sim.compiled loads the library and
# declares mj_step): the kernel is cached, not recompiled per process.
_MJ_FORWARD = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))
_MJ_CONTACT_FORCE = types.ExternalFunction(
    "mj_contactForce", types.void(types.voidptr, types.voidptr, types.intc, types.voidptr)
)
# mj_step is mj_forward then the integrator (after checks that, with autoreset off, only
# warn). After the contact columns' mj_forward at the sample instant, the first step of the
# period starts from the same qpos and qvel, so its position and velocity stages (kinematics,
# collision, constraint rows: about half of a step) would recompute the same numbers:
# mj_forwardSkip(mjSTAGE_VEL) and the integrator alone give the same bytes for less
# (tests/test_twin_engine.py checks them against the Python twin's plain mj_step).
_MJ_FORWARD_SKIP = types.ExternalFunction(
    "mj_forwardSkip", types.void(types.voidptr, types.voidptr, types.intc, types.intc)
)
_MJ_EULER = types.ExternalFunction("mj_Euler", types.void(types.voidptr, types.voidptr))
_MJ_IMPLICIT = types.ExternalFunction("mj_implicit", types.void(types.voidptr, types.voidptr))
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_MEAN = SLICES["tau_mean"].start  # the row's tau_mean_* columns
# The integrator the first step may finish with: 0 none (RK4 re-evaluates: plain mj_step).
_FINISH = {
    int(mujoco.mjtIntegrator.mjINT_EULER): 1,
    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): 2,
    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): 2,
}

# Columns of the per-servo constant table the kernel reads (ServoArrays, one row per servo).
_C_JOINT, _C_MUSCLE, _C_SIDE, _C_N, _C_ARM, _C_R, _C_TAUT = 0, 1, 2, 3, 4, 5, 6
_C_NEUTRAL, _C_USPD, _C_DIR, _C_MIN, _C_MAX = 7, 8, 9, 10, 11
_C_STEP, _C_ORIGIN, _C_STALL = 12, 13, 14
_NC = 15


def _contact_layout(plant: ServoTwinPlant) -> tuple[np.ndarray, np.ndarray]:
    """Addresses of mjData's ``ncon`` and of the contact array, and mjContact's field offsets.

    ``ncon`` sits 96 bytes before ``energy`` in mjData (mjdata.h of MuJoCo 4: 21 ints and 4
    mjtBool flags, then ``time``), checked against the bindings' value. The contact array is
    MuJoCo's: allocated at the start of the data's arena, so its address is the same at every
    step of a run (checked after the run by :func:`_check_contact_base`); the kernel reads it
    from a one-element array (the second array returned; keep it alive during the run).
    A mismatch (another MuJoCo layout) raises RuntimeError (use ``--engine python``).
    """
    m, d = plant.plant.model, plant.plant.data
    mujoco.mj_forward(m, d)
    if d.ncon == 0:
        raise RuntimeError("no contact to learn mjContact's layout from")
    energy = d.energy.__array_interface__["data"][0]
    ncon_at = energy - 96
    if ctypes.c_int.from_address(ncon_at).value != d.ncon:
        raise RuntimeError("mjData layout: ncon not where expected")
    c = d.contact
    base = c.dist.__array_interface__["data"][0]
    holder = np.array([base], dtype=np.int64)
    hits = [holder.__array_interface__["data"][0]]

    def offset(name: str) -> int:
        return getattr(c, name).__array_interface__["data"][0] - base

    stride = c.dist.strides[0]
    return np.array(
        [
            ncon_at,
            hits[0],
            stride,
            offset("pos"),
            offset("frame"),
            offset("geom1"),
            offset("geom2"),
        ],
        dtype=np.int64,
    ), holder


def _check_contact_base(plant: ServoTwinPlant, holder: np.ndarray) -> None:
    """The contact array did not move during the run (the kernel read it at ``holder[0]``)."""
    d = plant.plant.data
    if d.ncon and d.contact.dist.__array_interface__["data"][0] != holder[0]:
        raise RuntimeError("mjData layout: the contact array moved during the run")


@njit(cache=True, nogil=True)
def _contraction(f: float, soft: float, stiff: float, travel: float) -> float:
    """``spring.contraction``: the element's shortening that carries tension f >= 0 [m]."""
    fs = soft * travel
    if f <= fs:
        return f / soft
    return travel + (f - fs) / stiff


@njit(cache=True, nogil=True)
def _finish_pulse(c: np.ndarray, i: int, wound: float, out: np.ndarray) -> None:
    """Stages 6-8 and the protocol grid for servo i: horn angle, pulse, clamp, quantise."""
    horn = c[i, _C_TAUT] + (wound / c[i, _C_R]) * (180.0 / np.pi)
    shaft = horn * GEAR_RATIO
    raw = c[i, _C_NEUTRAL] + c[i, _C_DIR] * c[i, _C_USPD] * shaft
    pulse = min(max(raw, c[i, _C_MIN]), c[i, _C_MAX])
    out[i] = pulse


@njit(cache=True, nogil=True)
def _torque_pulses(
    c: np.ndarray,
    spring: np.ndarray,
    tau: np.ndarray,
    q: np.ndarray,
    correct: bool,
    out: np.ndarray,
) -> None:
    """The torque realisation (``pipeline.servo_pulses``, Fig. 5), unquantised [us]."""
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        t = tau[j]
        sign = 1.0 if t > 0 else (-1.0 if t < 0 else 0.0)
        f_muscle = abs(t) / c[i, _C_ARM] if sign == c[i, _C_SIDE] else 0.0
        f_motor = f_muscle / c[i, _C_N]
        wound = _contraction(f_motor, spring[0], spring[1], spring[2])
        if correct:
            wound = wound + c[i, _C_SIDE] * c[i, _C_ARM] * q[j]
        _finish_pulse(c, i, wound, out)


@njit(cache=True, nogil=True)
def _equilibrium_pulses(
    c: np.ndarray, spring: np.ndarray, s_f: np.ndarray, arms: np.ndarray, out: np.ndarray
) -> None:
    """The equilibrium realisation (``pipeline.equilibrium_pulses``), unquantised [us]."""
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        m = int(c[i, _C_MUSCLE])
        arm = abs(arms[m, j])
        u_f = s_f[m] / arm if arm > 0 else 0.0
        wound = max(spring[2] + spring[3] + c[i, _C_ARM] * u_f, 0.0)
        _finish_pulse(c, i, wound, out)


@njit(cache=True, nogil=True)
def _springs_torque(
    c: np.ndarray,
    spring: np.ndarray,
    angle: np.ndarray,
    powered: np.ndarray,
    q: np.ndarray,
    tension: np.ndarray,
    tau: np.ndarray,
) -> None:
    """``EmulatedRobot.tensions`` then ``pipeline.joint_torques`` (same sums, same order)."""
    for j in range(3):
        tau[j] = 0.0
    for i in range(c.shape[0]):
        j = int(c[i, _C_JOINT])
        x = (
            c[i, _C_R] * ((angle[i] / GEAR_RATIO - c[i, _C_TAUT]) * (np.pi / 180.0))
            - c[i, _C_SIDE] * c[i, _C_ARM] * q[j]
        )
        f = spring[0] * min(max(x, 0.0), spring[2]) + spring[1] * max(x - spring[2], 0.0)
        f = min(f, c[i, _C_STALL])
        tension[i] = f if powered[i] else 0.0
        tau[j] += c[i, _C_SIDE] * c[i, _C_ARM] * tension[i]


@njit(cache=True, nogil=True)
def _measure_contact(
    m_ptr: int,
    d_ptr: int,
    layout: np.ndarray,
    foot_geoms: np.ndarray,
    xpos: np.ndarray,
    qpos: np.ndarray,
    foot_body: int,
    foot_pitch_adr: int,
    acc: np.ndarray,
    force6: np.ndarray,
    out: np.ndarray,
) -> int:
    """``MujocoPlant.measure`` with contact: per foot geom normal, tangential, COP x, flag;
    then the foot's x, z and pitch. Returns the columns written."""
    _MJ_FORWARD(_void_pointer(m_ptr), _void_pointer(d_ptr))
    ncon = carray(_void_pointer(layout[0]), (1,), np.int32)[0]
    base = carray(_void_pointer(layout[1]), (1,), np.int64)[0]
    ng = foot_geoms.size
    for g in range(ng):
        acc[g, 0] = 0.0
        acc[g, 1] = 0.0
        acc[g, 2] = 0.0
    for i in range(ncon):
        rec = base + i * layout[2]
        g1 = carray(_void_pointer(rec + layout[5]), (1,), np.int32)[0]
        g2 = carray(_void_pointer(rec + layout[6]), (1,), np.int32)[0]
        slot = -1
        for g in range(ng):
            if foot_geoms[g] == g1:
                slot = g
                break
        first = slot >= 0
        if not first:
            for g in range(ng):
                if foot_geoms[g] == g2:
                    slot = g
                    break
        if slot < 0:
            continue
        _MJ_CONTACT_FORCE(
            _void_pointer(m_ptr),
            _void_pointer(d_ptr),
            np.intc(i),
            _void_pointer(force6.ctypes.data),
        )
        fr = carray(_void_pointer(rec + layout[4]), (9,), np.float64)
        pos = carray(_void_pointer(rec + layout[3]), (3,), np.float64)
        # frame.reshape(3, 3).T @ force6[:3], rows x and z (the force on geom2)
        wx = fr[0] * force6[0] + fr[3] * force6[1] + fr[6] * force6[2]
        wz = fr[2] * force6[0] + fr[5] * force6[1] + fr[8] * force6[2]
        if first:
            wx = -wx
            wz = -wz
        acc[slot, 0] += wz
        acc[slot, 1] += wx
        acc[slot, 2] += pos[0] * wz
    k = 0
    for g in range(ng):
        n = acc[g, 0]
        out[k] = n
        out[k + 1] = acc[g, 1]
        out[k + 2] = acc[g, 2] / n if n > 0 else np.nan
        out[k + 3] = 1.0 if n > 0 else 0.0
        k += 4
    out[k] = xpos[foot_body, 0]
    out[k + 1] = xpos[foot_body, 2]
    out[k + 2] = qpos[foot_pitch_adr]
    return k + 3


# nogil: trials on threads (experiments.trials.run_trials) run their kernels side by side.
@njit(cache=True, nogil=True)
def _loop(
    m_ptr: int,
    d_ptr: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qfrc_applied: np.ndarray,
    xfrc_applied: np.ndarray,
    xpos: np.ndarray,
    ten_length: np.ndarray,
    qpos_index: np.ndarray,
    dof_index: np.ndarray,
    ints: np.ndarray,
    reals: np.ndarray,
    c: np.ndarray,
    c_phys: np.ndarray,
    spring: np.ndarray,
    spring_phys: np.ndarray,
    arms: np.ndarray,
    foot_geoms: np.ndarray,
    layout: np.ndarray,
    angle: np.ndarray,
    target: np.ndarray,
    commanded: np.ndarray,
    powered: np.ndarray,
    clock: np.ndarray,
    noise: np.ndarray,
    forces: np.ndarray,
    xfrc_samples: np.ndarray,
    pots: np.ndarray,
    vel: np.ndarray,
    shape: np.ndarray,
    cfg: ControllerConfig,
    state: ControllerState,
    sig: Signals,
    log: np.ndarray,
    fall_rad: float,
) -> tuple[int, int]:
    # ints: substeps, command_every, realisation, correct_q, quantise, contact, pitch column
    #       (-1: none), cable tendon (-1: none), foot body, foot pitch qpos, delay samples,
    #       disturbance columns (0/1), pushes (0/1), first step's integrator (_FINISH),
    #       sensing (0/1), command shaping (0/1), its ramp's commands
    # reals: update rate [Hz], speed [deg/s], deadband [us], joint damping, cable stiffness,
    #        cable rest length, dt, bias (3), velocity filter's a = exp(-T / tau), its T [s],
    #        the step limit [us] (nan: none), the start posture's wire stretch [m]
    # shape (command shaping, updated in place): row 0 the start pulses, row 1 the last sent
    # pots (sensing): row 0 counts_at_zero [counts], row 1 signed rad per count
    # vel (sensing, updated in place): row 0 the filter's last angles [rad], row 1 its
    #     rate [rad/s], row 2 [0] 1 once it has a last sample
    substeps, every, realisation, correct, quantise = ints[0], ints[1], ints[2], ints[3], ints[4]
    contact, pitch_col, cable, foot_body, pitch_adr = ints[5], ints[6], ints[7], ints[8], ints[9]
    delay, with_dist, with_push, finish = ints[10], ints[11], ints[12], ints[13]
    sensing, shaping, n_ramp = ints[14], ints[15], max(1, ints[16])
    rate, speed, deadband, damping = reals[0], reals[1], reals[2], reals[3]
    cable_k, cable_rest, dt = reals[4], reals[5], reals[6]
    bias = reals[7:10]
    vf_a, vf_period = reals[10], reals[11]
    max_step, start_stretch = reals[12], reals[13]
    n_servo = c.shape[0]
    n_base = len(COLUMNS)
    q_true = np.empty(3)
    qd_true = np.empty(3)
    q = np.empty(3)
    qd = np.empty(3)
    raw = np.empty(n_servo)
    tension = np.empty(n_servo)
    tau = np.empty(3)
    total = np.empty(3)  # the springs' torque summed over the period's steps
    hist_q = np.zeros((delay + 1, 3))
    hist_qd = np.zeros((delay + 1, 3))
    acc = np.zeros((max(foot_geoms.size, 1), 3))
    force6 = np.zeros(6)
    nbody = xfrc_applied.shape[0]
    for k in range(log.shape[0]):
        for j in range(3):
            q_true[j] = qpos[qpos_index[j]]
            qd_true[j] = qvel[dof_index[j]]
        code = stop_code(q_true, qd_true, fall_rad)
        if code == DIVERGED:
            return k, code
        # Disturbances.measured: bias, noise, then the delay (the first reading until there
        # is an older one).
        for j in range(3):
            q[j] = q_true[j] + bias[j] if with_dist else q_true[j]
            if with_dist and noise.shape[0] > 0:
                q[j] = q[j] + noise[k, j]
            qd[j] = qd_true[j]
        if delay > 0:
            slot = k % (delay + 1)
            hist_q[slot] = q
            hist_qd[slot] = qd
            old = (k - delay) % (delay + 1) if k >= delay else 0
            q[:] = hist_q[old]
            qd[:] = hist_qd[old]
        if sensing:
            # ServoTwinPlant.digitise: counts = round(zero + q / step); q = (counts - zero) *
            # step; then VelocityFilter.update on those angles (zeros at its first sample).
            for j in range(3):
                counts = np.rint(pots[0, j] + q[j] / pots[1, j])
                q[j] = (counts - pots[0, j]) * pots[1, j]
            if vel[2, 0] == 0.0:
                vel[2, 0] = 1.0
                for j in range(3):
                    vel[0, j] = q[j]
                    qd[j] = vel[1, j]
            else:
                for j in range(3):
                    vel[1, j] = vf_a * vel[1, j] + (1 - vf_a) * (q[j] - vel[0, j]) / vf_period
                    vel[0, j] = q[j]
                    qd[j] = vel[1, j]
        controller_step(cfg, state, q, qd, sig)
        log_row(log[k], k * cfg.period, q, qd, sig)
        # ServoTwinPlant.apply: a command when one is due
        if k % every == 0:
            if realisation == 1:
                _equilibrium_pulses(c, spring, sig.stretch_filt, arms, raw)
            else:
                _torque_pulses(c, spring, sig.tau, q_true, correct == 1, raw)
            if shaping:
                if k == 0:
                    # safety.start_pulses at the controller's first reading (the runner's start)
                    for i in range(n_servo):
                        j = int(c[i, _C_JOINT])
                        _finish_pulse(
                            c, i, start_stretch + c[i, _C_SIDE] * c[i, _C_ARM] * q[j], shape[0]
                        )
                        shape[1, i] = shape[0, i]
                # safety.CommandShaper.__call__: the ramp, then the step limit, in its order
                a = min(1.0, (k // every + 1) / n_ramp)
                for i in range(n_servo):
                    p = shape[0, i] + a * (raw[i] - shape[0, i])
                    if not math.isnan(max_step):
                        p = min(max(p, shape[1, i] - max_step), shape[1, i] + max_step)
                    shape[1, i] = p
                    raw[i] = p
            for i in range(n_servo):
                p = raw[i]
                if quantise:
                    o = c[i, _C_ORIGIN]
                    p = o + np.rint((p - o) / c[i, _C_STEP]) * c[i, _C_STEP]
                commanded[i] = p
                powered[i] = True
                if k == 0:  # ServoTwinPlant._wind_to_first_command
                    cp = c_phys
                    goal = (p - cp[i, _C_NEUTRAL]) / (cp[i, _C_DIR] * cp[i, _C_USPD])
                    angle[i] = goal
                    target[i] = goal
        row = log[k]
        col = n_base
        if with_push:
            for b in range(nbody):
                for e in range(6):
                    xfrc_applied[b, e] = xfrc_samples[k, b, e]
        if contact:
            col += _measure_contact(
                m_ptr,
                d_ptr,
                layout,
                foot_geoms,
                xpos,
                qpos,
                foot_body,
                pitch_adr,
                acc,
                force6,
                row[col:],
            )
        if cable >= 0:
            row[col] = cable_k * max(0.0, ten_length[cable] - cable_rest)
            col += 1
        for i in range(n_servo):
            row[col + i] = commanded[i]
        col += n_servo
        _springs_torque(c_phys, spring_phys, angle, powered, q_true, tension, tau)
        for j in range(3):
            row[col + j] = tau[j]
        col += 3
        if with_dist:
            row[col] = forces[k, 0]
            row[col + 1] = forces[k, 1]
            row[col + 2] = forces[k, 2]
            for j in range(3):
                row[col + 3 + j] = q_true[j]
                row[col + 6 + j] = qd_true[j]
        if pitch_col >= 0 and abs(row[n_base + pitch_col]) > fall_rad:
            code = FELL
        # EmulatedRobot.advance (for the last row too: its tau_mean, as run_python does):
        # latch at the update rate, dead band, speed limit
        if clock[0] >= clock[1]:
            clock[1] += 1.0 / rate
            for i in range(n_servo):
                if powered[i] and not math.isnan(commanded[i]):
                    cp = c_phys
                    goal = (commanded[i] - cp[i, _C_NEUTRAL]) / (cp[i, _C_DIR] * cp[i, _C_USPD])
                    if abs(goal - target[i]) > deadband / cp[i, _C_USPD]:
                        target[i] = goal
        step = speed * dt
        for i in range(n_servo):
            angle[i] += min(max(target[i] - angle[i], -step), step)
        clock[0] += dt
        for j in range(3):
            total[j] = 0.0
        for s in range(substeps):
            for j in range(3):
                q_true[j] = qpos[qpos_index[j]]
            _springs_torque(c_phys, spring_phys, angle, powered, q_true, tension, tau)
            for j in range(3):
                total[j] += tau[j]
                qfrc_applied[dof_index[j]] = tau[j] - damping * qvel[dof_index[j]]
            if s == 0 and contact and finish > 0:  # the state _measure_contact forwarded
                _MJ_FORWARD_SKIP(_void_pointer(m_ptr), _void_pointer(d_ptr), _STAGE_VEL, 1)
                if finish == 1:
                    _MJ_EULER(_void_pointer(m_ptr), _void_pointer(d_ptr))
                else:
                    _MJ_IMPLICIT(_void_pointer(m_ptr), _void_pointer(d_ptr))
            else:
                _MJ_STEP(_void_pointer(m_ptr), _void_pointer(d_ptr))
        for j in range(3):
            row[_MEAN + j] = total[j] / substeps
        if code == FELL:
            return k + 1, code
    return log.shape[0], COMPLETED


def can_run(plant: object, p: Params) -> bool:
    """Whether the compiled twin can run this case.

    Parameters
    ----------
    plant : Plant
        The plant to run.
    p : Params
        The parameters (unused: every disturbance is modelled; kept for symmetry with
        :func:`~biobalance.sim.factory.can_compile`).

    Returns
    -------
    bool
        True for a :class:`~biobalance.sim.twin.ServoTwinPlant` whose servos are powered only
        through the loop (not held), whose realisation the kernel knows and whose pulses come
        from the controller (not a ``reference``: ``simulate --excite`` runs the Python twin);
        ``sensing`` included (the same bytes as the Python twin, tests/test_twin_engine.py).
    """
    return (
        isinstance(plant, ServoTwinPlant)
        and plant.reference is None
        and not plant.emu.held
        and plant.realisation in REALISATIONS
        and not np.any(plant.emu.powered)
    )


def _table(hw, res: boards.PulseResolution, stall_force_N: np.ndarray) -> np.ndarray:
    """The per-servo constants of one hardware description, one row per servo."""
    a = ServoArrays.of(hw)
    c = np.zeros((a.joint_index.size, _NC))
    c[:, _C_JOINT] = a.joint_index
    c[:, _C_MUSCLE] = a.muscle_index
    c[:, _C_SIDE] = a.side_sign
    c[:, _C_N] = a.n_motors
    c[:, _C_ARM] = a.moment_arm_m
    c[:, _C_R] = a.horn_radius_m
    c[:, _C_TAUT] = a.taut_angle_deg
    c[:, _C_NEUTRAL] = a.neutral_us
    c[:, _C_USPD] = a.us_per_deg
    c[:, _C_DIR] = a.direction
    c[:, _C_MIN] = a.min_us
    c[:, _C_MAX] = a.max_us
    c[:, _C_STEP] = res.step_us
    c[:, _C_ORIGIN] = res.origin_us
    c[:, _C_STALL] = stall_force_N
    return c


def _spring(hw) -> np.ndarray:
    sp = hw.spring
    # the equilibrium realisation's winding into the stiff spring [m]: the file's [control]
    return np.array([sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m, hw.control.pretension_m])


def run_twin_compiled(
    plant: ServoTwinPlant,
    cfg: ControllerConfig,
    log: np.ndarray,
    fall_rad: float,
    dist: Disturbances | None = None,
) -> tuple[int, int]:
    """The actuator twin's closed loop in one compiled function.

    Parameters
    ----------
    plant : ServoTwinPlant
        Reset to the initial state already (:func:`can_run`).
    cfg : ControllerConfig
        From :func:`~biobalance.control.controller.configure`.
    log : numpy.ndarray, shape (n_samples, n_columns)
        As :func:`~biobalance.sim.loop.run_python` fills it: ``COLUMNS``, the plant's
        ``extra_columns``, then (with ``dist``) the disturbance columns.
    fall_rad : float
        Fall angle [rad].
    dist : Disturbances, optional
        Sensor bias, noise and delay, pushes and floor motion.

    Returns
    -------
    tuple of int
        The rows filled and the stop code, as :func:`~biobalance.sim.loop.run_python`
        returns them for this plant (the same bytes, tests/test_twin_engine.py).
    """
    emu, mp = plant.emu, plant.plant
    m, d = mp.model, mp.data
    # What the pipeline believes (plant.hw) and what the robot has (emu.hw): the pulses come
    # from the first, the servos' and springs' response from the second.
    a_b, a_r = ServoArrays.of(plant.hw), ServoArrays.of(emu.hw)
    if not (
        np.array_equal(a_b.joint_index, a_r.joint_index)
        and np.array_equal(a_b.side_sign, a_r.side_sign)
    ):
        raise InputError("twin: the physical hardware must have the believed servos")
    c_pipe = _table(plant.hw, plant._resolution, emu.stall_force_N)
    c_phys = _table(emu.hw, plant._resolution, emu.stall_force_N)
    n = log.shape[0]
    contact = mp.feet == "contact"
    extra = mp.extra_columns
    pitch_col = extra.index("foot_pitch_rad") if "foot_pitch_rad" in extra else -1
    cable = int(mp.meta["cable"][0]) if "cable" in mp.meta else -1
    cable_k = float(mp.meta["cable"][1]) if "cable" in mp.meta else 0.0
    cable_rest = float(mp.meta["cable"][2]) if "cable" in mp.meta else 0.0
    sm = emu.hw.servo_model
    with_dist = dist is not None
    noise = np.zeros((0, 3))
    forces = np.zeros((0, 3))
    xfrc_samples = np.zeros((0, m.nbody, 6))
    with_push = False
    bias = np.zeros(3)
    delay = 0
    if with_dist:
        dp = dist.p.disturbances
        bias = np.radians(dp.sensor_bias_deg)
        if any(dp.sensor_noise_deg):
            # the generator's draws in the Python loop's order: 3 per sample
            noise = np.radians(dp.sensor_noise_deg) * dist._rng.standard_normal((n, 3))
        delay = dist.delay_samples
        forces = np.zeros((n, 3))
        if dp.pushes or dp.floor_accel:
            with_push = True
            xfrc_samples = np.zeros((n, m.nbody, 6))
            for k in range(n):
                forces[k] = dist.forces(k * cfg.period, xfrc_samples[k])
    # ServoTwinPlant.digitise's constants and its VelocityFilter's state (a fresh one after
    # reset: no last sample yet).
    pots = np.zeros((2, 3))
    vel = np.zeros((3, 3))
    vf_a = vf_period = 0.0
    if plant.sensing:
        vf = plant._velocity
        pots[0] = plant._pot_zero
        pots[1] = plant._pot_step
        # VelocityFilter.update's coefficient, by its own expression (libm's exp, in Python)
        vf_a = math.exp(-vf.period_s / vf.tau_s)
        vf_period = vf.period_s
        vel[1] = vf._rate
        if vf._last is not None:
            vel[0] = vf._last
            vel[2, 0] = 1.0
    # The runner's shaping (ServoTwinPlant._controller_shaper): made at the first command.
    safety = plant.hw.safety
    shaping = plant.opts.command_shaping
    if shaping and plant._shaper is not None:
        raise RuntimeError("twin: the compiled engine starts a run; reset the plant first")
    shape = np.zeros((2, c_pipe.shape[0]))
    if contact:
        layout, contact_base = _contact_layout(plant)
    else:
        layout, contact_base = np.zeros(7, dtype=np.int64), None
    ints = np.array(
        [
            mp.substeps,
            plant.command_every,
            REALISATIONS.index(plant.realisation),
            0 if plant.opts.joint_angle_error else 1,
            1 if plant.opts.quantization else 0,
            1 if contact else 0,
            pitch_col,
            cable,
            int(mp.meta["foot_body"]),
            int(mp.meta["foot_qpos"][2]) if contact else 0,
            delay,
            1 if with_dist else 0,
            1 if with_push else 0,
            _FINISH.get(int(m.opt.integrator), 0),
            1 if plant.sensing else 0,
            1 if shaping else 0,
            plant.ramp_commands,
        ],
        dtype=np.int64,
    )
    reals = np.array(
        [
            sm.update_rate_hz,
            sm.speed_deg_per_s,
            sm.deadband_us,
            emu.joint_damping,
            cable_k,
            cable_rest,
            plant.period,
            *bias,
            vf_a,
            vf_period,
            math.nan if safety.max_step_us is None else safety.max_step_us,
            start_stretch_m(plant.hw, plant.realisation),
        ]
    )
    clock = np.array([emu.t, emu._next_latch])
    rows, code = _loop(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        d.xfrc_applied,
        d.xpos,
        d.ten_length,
        mp.qpos_index,
        mp.dof_index,
        ints,
        reals,
        c_pipe,
        c_phys,
        _spring(plant.hw),
        _spring(emu.hw),
        plant.moment_arms,
        mp.foot_geoms,
        layout,
        emu.angle_deg,
        emu.target_deg,
        emu.commanded_us,
        emu.powered,
        clock,
        noise,
        forces,
        xfrc_samples,
        pots,
        vel,
        shape,
        cfg,
        initial_state(),
        new_signals(),
        log,
        fall_rad,
    )
    if contact_base is not None:
        _check_contact_base(plant, contact_base)
    emu.t, emu._next_latch = float(clock[0]), float(clock[1])
    if plant.sensing and vel[2, 0]:  # the filter where the Python loop leaves it
        plant._velocity._last = vel[0].copy()
        plant._velocity._rate = vel[1].copy()
    if shaping and rows > 0:  # the shaper where the Python loop leaves it
        plant._shaper = CommandShaper(shape[0].copy(), safety.max_step_us, plant.ramp_commands)
        plant._shaper.last = shape[1].copy()
        plant._shaper.k = (rows - 1) // plant.command_every + 1
    plant._k = rows
    return rows, code
