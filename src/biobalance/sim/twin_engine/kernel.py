"""The compiled twin's closed loop, :func:`_loop`: sensing, the controller, the commands,
the servos, the springs and MuJoCo's steps for every sample of a run, in one numba function
(nogil), composed of the stages the Python twin calls:

- the controller: :func:`~biobalance.control.controller.controller_step`;
- the sensors' bias, noise and delay: :func:`~biobalance.sim.disturbances.sensor_errors`;
- the potentiometers and the velocity estimate: :func:`~biobalance.hardware.sensors.pot_reading`,
  :func:`~biobalance.hardware.sensors.filter_velocity`;
- the pulses: :mod:`biobalance.hardware.pipeline.pulses` (torque or equilibrium
  realisation, the start posture's pulses, the protocol grid) and the runner's shaper,
  :func:`~biobalance.hardware.safety.shape_command`;
- the servos and springs: :mod:`biobalance.hardware.actuators`;
- the contact columns: :func:`_measure_contact` over
  :func:`~biobalance.sim.mujoco_plant.foot_forces`.

:func:`~biobalance.sim.twin_engine.driver.run_twin_compiled` hands it the plant's own arrays.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit, types

from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
)
from biobalance.hardware.actuators import advance_servos, pulse_angle, springs_torque
from biobalance.hardware.pipeline.pulses import (
    equilibrium_pulses,
    grid_pulses,
    posture_pulses,
    torque_pulses,
)
from biobalance.hardware.safety import shape_command
from biobalance.hardware.sensors import filter_velocity, pot_reading
from biobalance.sim.compiled import MJ_STEP, void_pointer
from biobalance.sim.disturbances import sensor_errors
from biobalance.sim.mujoco_plant import foot_forces
from biobalance.trajectory import COLUMNS, COMPLETED, DIVERGED, FELL, SLICES, log_row, stop_code

__all__: list[str] = []

# More of MuJoCo's C functions as external symbols (sim.compiled loads the library and
# declares mj_step): the kernel is cached, not recompiled per process.
_MJ_FORWARD = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))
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
_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)  # forward from the start: a full step
_MEAN = SLICES["tau_mean"].start  # the row's tau_mean_* columns
#: The integrator the first step may finish with: 0 none (RK4 re-evaluates: plain mj_step).
FINISH = {
    int(mujoco.mjtIntegrator.mjINT_EULER): 1,
    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): 2,
    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): 2,
}


@njit(cache=True, nogil=True)
def _measure_contact(
    m_ptr: int,
    d_ptr: int,
    sensordata: np.ndarray,
    sensors: np.ndarray,
    xpos: np.ndarray,
    qpos: np.ndarray,
    foot_body: int,
    foot_pitch_adr: int,
    out: np.ndarray,
) -> int:
    """``MujocoPlant.measure`` with contact: per foot geom normal, tangential, COP x, flag
    (:func:`~biobalance.sim.mujoco_plant.foot_forces` on its contact sensor); then the foot's
    x, z and pitch. Returns the columns written."""
    _MJ_FORWARD(void_pointer(m_ptr), void_pointer(d_ptr))
    k = 0
    for g in range(sensors.shape[0]):
        foot_forces(sensordata, sensors[g, 0], sensors[g, 1], out[k : k + 4])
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
    sensordata: np.ndarray,
    qpos_index: np.ndarray,
    dof_index: np.ndarray,
    ints: np.ndarray,
    reals: np.ndarray,
    c: np.ndarray,
    c_phys: np.ndarray,
    spring: np.ndarray,
    spring_phys: np.ndarray,
    servo: np.ndarray,
    arms: np.ndarray,
    contact_sensors: np.ndarray,
    angle: np.ndarray,
    target: np.ndarray,
    commanded: np.ndarray,
    powered: np.ndarray,
    clock: np.ndarray,
    history: np.ndarray,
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
    #       (-1: none), cable tendon (-1: none), foot body, foot pitch qpos, (unused),
    #       disturbance columns (0/1), pushes (0/1), first step's integrator (FINISH),
    #       sensing (0/1), command shaping (0/1), its ramp's commands
    # reals: joint damping, cable stiffness, cable rest length, dt, bias (3), the velocity
    #        filter's a = exp(-T / tau), its T [s], the step limit [us] (nan: none), the start
    #        posture's wire stretch [m]
    # c, spring: what the pipeline believes (its servo table with the grid, spring_row);
    # c_phys, spring_phys, servo: the robot's (EmulatedRobot.table, .spring, .servo)
    # angle, target, commanded, powered, clock: the EmulatedRobot's arrays, advanced in place
    # pots: ServoTwinPlant.pots; vel: its VelocityFilter.state (advanced)
    # history, noise: Disturbances.history (its delay line, advanced) and noise_draws
    # shape (command shaping, updated in place): row 0 the start pulses, row 1 the last sent
    substeps, every, realisation, correct, quantise = ints[0], ints[1], ints[2], ints[3], ints[4]
    contact, pitch_col, cable, foot_body, pitch_adr = ints[5], ints[6], ints[7], ints[8], ints[9]
    with_dist, with_push, finish = ints[11], ints[12], ints[13]
    sensing, shaping, n_ramp = ints[14], ints[15], max(1, ints[16])
    damping, cable_k, cable_rest, dt = reals[0], reals[1], reals[2], reals[3]
    bias = reals[4:7]
    vf_a, vf_period = reals[7], reals[8]
    max_step, start_stretch = reals[9], reals[10]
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
    no_noise = np.zeros(3)
    nbody = xfrc_applied.shape[0]
    for k in range(log.shape[0]):
        for j in range(3):
            q_true[j] = qpos[qpos_index[j]]
            qd_true[j] = qvel[dof_index[j]]
        code = stop_code(q_true, qd_true, fall_rad)
        if code == DIVERGED:
            return k, code
        if with_dist:  # Disturbances.measured: bias, noise, then the delay
            noisy = noise.shape[0] > 0
            sensor_errors(k, q_true, qd_true, bias, noise[k] if noisy else no_noise, noisy,
                          history, q, qd)  # fmt: skip
        else:
            q[:] = q_true
            qd[:] = qd_true
        if sensing:  # ServoTwinPlant.digitise
            pot_reading(pots, q, q)
            filter_velocity(vel, vf_a, vf_period, q, qd)
        controller_step(cfg, state, q, qd, sig)
        log_row(log[k], k * cfg.period, q, qd, sig)
        # ServoTwinPlant.apply: a command when one is due
        if k % every == 0:
            if realisation == 1:
                equilibrium_pulses(c, spring, sig.stretch_filt, arms, raw)
            else:
                torque_pulses(c, spring, sig.tau, q_true, correct == 1, raw)
            if shaping:
                if k == 0:  # safety.start_pulses at the first reading (the runner's start)
                    posture_pulses(c, start_stretch, q, shape[0])
                    shape[1] = shape[0]
                shape_command(shape[0], shape[1], k // every, n_ramp, max_step, raw, raw)
            if quantise:
                grid_pulses(c, raw, raw)
            for i in range(n_servo):
                commanded[i] = raw[i]
                powered[i] = True
                if k == 0:  # ServoTwinPlant._wind_to_first_command
                    angle[i] = target[i] = pulse_angle(c_phys, i, raw[i])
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
        springs_torque(c_phys, spring_phys, angle, powered, q_true, tension, tau)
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
        # EmulatedRobot.advance (for the last row too: its tau_mean, as run_python does)
        advance_servos(c_phys, servo, dt, clock, commanded, powered, target, angle)
        for j in range(3):
            total[j] = 0.0
        for s in range(substeps):
            for j in range(3):
                q_true[j] = qpos[qpos_index[j]]
            springs_torque(c_phys, spring_phys, angle, powered, q_true, tension, tau)
            for j in range(3):
                total[j] += tau[j]
                qfrc_applied[dof_index[j]] = tau[j] - damping * qvel[dof_index[j]]
            if contact and finish > 0:
                # The first step starts from the state _measure_contact forwarded: its
                # position and velocity stages are done. No step needs the feet's contact
                # sensors, which only the sample's row reads (after _measure_contact's
                # forward): every step skips them.
                skip = _STAGE_VEL if s == 0 else _STAGE_NONE
                _MJ_FORWARD_SKIP(void_pointer(m_ptr), void_pointer(d_ptr), skip, 1)
                if finish == 1:
                    _MJ_EULER(void_pointer(m_ptr), void_pointer(d_ptr))
                else:
                    _MJ_IMPLICIT(void_pointer(m_ptr), void_pointer(d_ptr))
            else:
                MJ_STEP(void_pointer(m_ptr), void_pointer(d_ptr))
        for j in range(3):
            row[_MEAN + j] = total[j] / substeps
        if code == FELL:
            return k + 1, code
    return log.shape[0], COMPLETED
