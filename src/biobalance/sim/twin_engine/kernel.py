"""The compiled twin's closed loop, :func:`_loop`: sensing, the controller, the commands,
the servos, the springs and MuJoCo's steps for every sample of a run, in one numba function
(nogil). :func:`~biobalance.sim.twin_engine.driver.run_twin_compiled` prepares its arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
)
from biobalance.sim.compiled import MJ_STEP as _MJ_STEP
from biobalance.sim.compiled import void_pointer as _void_pointer
from biobalance.sim.twin_engine.stages import (
    _equilibrium_pulses,
    _finish_pulse,
    _measure_contact,
    _springs_torque,
    _torque_pulses,
)
from biobalance.sim.twin_engine.symbols import (
    _C_ARM,
    _C_DIR,
    _C_JOINT,
    _C_NEUTRAL,
    _C_ORIGIN,
    _C_SIDE,
    _C_STEP,
    _C_USPD,
    _MEAN,
    _MJ_EULER,
    _MJ_FORWARD_SKIP,
    _MJ_IMPLICIT,
    _STAGE_NONE,
    _STAGE_VEL,
)
from biobalance.trajectory import COLUMNS, COMPLETED, DIVERGED, FELL, log_row, stop_code

__all__: list[str] = []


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
    sensordata: np.ndarray,
    qpos_index: np.ndarray,
    dof_index: np.ndarray,
    ints: np.ndarray,
    reals: np.ndarray,
    c: np.ndarray,
    c_phys: np.ndarray,
    spring: np.ndarray,
    spring_phys: np.ndarray,
    arms: np.ndarray,
    contact_sensors: np.ndarray,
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
                sensordata,
                contact_sensors,
                xpos,
                qpos,
                foot_body,
                pitch_adr,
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
            if contact and finish > 0:
                # The first step starts from the state _measure_contact forwarded: its
                # position and velocity stages are done. No step needs the feet's contact
                # sensors, which only the sample's row reads (after _measure_contact's
                # forward): every step skips them.
                skip = _STAGE_VEL if s == 0 else _STAGE_NONE
                _MJ_FORWARD_SKIP(_void_pointer(m_ptr), _void_pointer(d_ptr), skip, 1)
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
