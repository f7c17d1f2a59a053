"""The compiled engine: the whole closed loop in one numba function, for every plant it runs.

The loop of :func:`biobalance.sim.loop.run_python`, sample for sample, over the plant's own
arrays, with MuJoCo's C ``mj_step`` (and ``mj_forward`` for the contact columns) called on
the plant's ``MjData``: no Python per step. One loop, :func:`_loop`, with a pluggable actuator
stage:

- muscles (a :class:`~biobalance.sim.mujoco_plant.MujocoPlant`): s_f drives MuJoCo's muscle
  actuators (continuous muscles) or the torque is held on the joints (sampled ones);
- servos and springs (the actuator twin, :class:`~biobalance.sim.twin.ServoTwinPlant`):
  the pulses (:mod:`biobalance.hardware.pipeline.pulses`: torque or equilibrium
  realisation, the start posture's pulses, the protocol's grid) through the runner's ramp
  and step limit (:func:`~biobalance.hardware.safety.shape_command`), then the servos and
  springs (:mod:`biobalance.hardware.actuators`) on the
  :class:`~biobalance.sim.servo_robot.EmulatedRobot`'s arrays, with the joint friction.

Either way, with fixed or contact feet, the cable, and any disturbance: the sensors' bias,
noise (drawn beforehand from the same generator, in the same order,
``Disturbances.noise_draws``) and delay (:func:`~biobalance.sim.disturbances.sensor_errors`),
pushes and floor motion (evaluated beforehand per sample); with the twin's ``sensing``, the
potentiometers and the velocity estimate (:func:`~biobalance.hardware.sensors.pot_reading`,
:func:`~biobalance.hardware.sensors.filter_velocity`); the contact columns
(:func:`_measure_contact` over :func:`~biobalance.sim.mujoco_plant.foot_forces`, the Python
plant's own function); and the mean of the applied torque over the period's plant steps
(``tau_mean_*``), the last row's period included.

It is a composition, not a copy: every stage is the numba function the Python plants call,
on the same arrays, so tests/sim/test_engines.py and tests/sim/test_twin_engine.py, which require
the same bytes from both engines, test the composition (the order of the stages, the
disturbances, MuJoCo's steps).

Where the time goes (a 20 s trial with contact, benchmarks/bench_twin.py): MuJoCo, almost
all of it. Each sample needs the contact columns' ``mj_forward`` at the sample instant and the
period's plant steps; the first of those starts from the state that ``mj_forward`` has just
processed, so it runs ``mj_forwardSkip`` past the position and velocity stages and then the
integrator alone (:data:`FINISH`): the same numbers as ``mj_step`` for about a third less of
a step.

The kernel is cached (numba ``cache=True``): MuJoCo's functions are external symbols of the
loaded libmujoco, not addresses, so a new process does not recompile it. It reads no MuJoCo
struct by offset, only the bindings' arrays; what it cannot prove, that the installed MuJoCo
behaves as the tested one, :func:`biobalance.sim.loop.compiled_engine_problem` checks at
start-up.
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import binding as llvm_binding
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
    initial_state,
    new_signals,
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
from biobalance.sim.disturbances import Disturbances, sensor_errors
from biobalance.sim.mujoco_plant import foot_forces
from biobalance.sim.plant import CONTINUOUS_MUSCLES, SAMPLED_MUSCLES, SERVOS, Plant
from biobalance.sim.twin import ServoStage
from biobalance.trajectory import COLUMNS, COMPLETED, DIVERGED, FELL, SLICES, log_row, stop_code

# MJ_STEP and void_pointer are shared with the identification replay (it calls MuJoCo too).
__all__ = ["FINISH", "mujoco_library", "run_compiled"]


def mujoco_library() -> ctypes.CDLL:
    """The libmujoco the Python bindings already loaded (same file, so the same instance).

    Returns
    -------
    ctypes.CDLL
        The shared library.
    """
    folder = Path(mujoco.__file__).parent
    patterns = {"linux": "libmujoco.so*", "darwin": "libmujoco*.dylib", "win32": "mujoco*.dll"}
    for candidate in sorted(folder.glob(patterns.get(sys.platform, "libmujoco*"))):
        return ctypes.CDLL(str(candidate))
    raise RuntimeError(f"no MuJoCo shared library found in {folder}")


# MuJoCo's C functions as external symbols, resolved when the machine code is loaded (not a
# ctypes address baked into it, which changes per process): so the kernels that call them can
# be cached on disk, and a new process (every `biobalance simulate`) does not recompile them.
llvm_binding.load_library_permanently(mujoco_library()._name)
MJ_STEP = types.ExternalFunction("mj_step", types.void(types.voidptr, types.voidptr))


@intrinsic
def void_pointer(typingctx, address):
    """An integer address as a ``void*`` (for MuJoCo's functions and ``numba.carray``)."""
    sig = types.voidptr(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


_MJ_FORWARD = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))
# The first step after the contact columns' mj_forward skips what that forward did (module
# docstring, FINISH).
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
    qfrc_actuator: np.ndarray,
    ctrl: np.ndarray,
    ctrl_index: np.ndarray,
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
    #       (-1: none), cable tendon (-1: none), foot body, foot pitch qpos, the actuator
    #       stage (SERVOS, CONTINUOUS_MUSCLES, SAMPLED_MUSCLES),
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
    actuator, with_dist, with_push, finish = ints[10], ints[11], ints[12], ints[13]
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
        # Plant.apply. Muscles (MujocoPlant.apply): hold s_f on the muscle actuators, or the
        # torque on the joints; servos (ServoTwinPlant.apply): a command when one is due.
        if actuator == CONTINUOUS_MUSCLES:
            for i in range(ctrl_index.size):
                ctrl[ctrl_index[i]] = sig.stretch_filt[i]
        elif actuator == SAMPLED_MUSCLES:
            for j in range(3):
                qfrc_applied[dof_index[j]] = sig.tau[j]
        elif k % every == 0:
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
        if actuator == SERVOS:  # ServoTwinPlant.measure's own columns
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
        # Plant.advance (for the last row too: its tau_mean, as run_python does). The servos
        # (EmulatedRobot.advance): they move, and each step gets the springs' torque at the
        # state it starts from; muscles (MujocoPlant.advance): each step's applied torque.
        if actuator == SERVOS:
            advance_servos(c_phys, servo, dt, clock, commanded, powered, target, angle)
        for j in range(3):
            total[j] = 0.0
        for s in range(substeps):
            if actuator == SERVOS:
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
            if actuator != SERVOS:
                for j in range(3):
                    total[j] += qfrc_actuator[dof_index[j]] + qfrc_applied[dof_index[j]]
        for j in range(3):
            row[_MEAN + j] = total[j] / substeps
        if code == FELL:
            return k + 1, code
    return log.shape[0], COMPLETED


def run_compiled(
    plant: Plant,
    cfg: ControllerConfig,
    log: np.ndarray,
    fall_rad: float,
    dist: Disturbances | None = None,
) -> tuple[int, int]:
    """The closed loop in one compiled function, on the plant's own arrays.

    Parameters
    ----------
    plant : Plant
        One whose :attr:`~biobalance.sim.plant.Plant.compiled` is True, reset to the initial
        state already: the loop runs its :meth:`~biobalance.sim.plant.Plant.compiled_stage`.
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
        returns them for this plant (the same bytes, tests/sim/test_engines.py and
        tests/sim/test_twin_engine.py).
    """
    stage = plant.compiled_stage()
    mp, actuator = stage.physics, stage.actuator
    s = _NO_SERVOS if stage.servos is None else stage.servos
    m, d = mp.model, mp.data
    n = log.shape[0]
    contact = mp.feet == "contact"
    extra = mp.extra_columns
    pitch_col = extra.index("foot_pitch_rad") if "foot_pitch_rad" in extra else -1
    cable, cable_k, cable_rest = mp.meta.get("cable", (-1, 0.0, 0.0))  # -1: no cable
    with_dist = dist is not None
    noise = np.zeros((0, 3))
    forces = np.zeros((0, 3))
    xfrc_samples = np.zeros((0, m.nbody, 6))
    with_push = False
    bias = np.zeros(3)
    history = np.zeros((2, 1, 3))
    if with_dist:
        dp = dist.p.disturbances
        bias, history = dist.bias_rad, dist.history  # the delay line, advanced in place
        if dist.noisy:  # the generator's draws in the Python loop's order: 3 per sample
            noise = dist.noise_draws(n)
        forces = np.zeros((n, 3))
        if dp.pushes or dp.floor_accel:
            with_push = True
            xfrc_samples = np.zeros((n, m.nbody, 6))
            for k in range(n):
                forces[k] = dist.forces(k * cfg.period, xfrc_samples[k])
    ints = np.array(
        [
            mp.substeps,
            s.every,
            s.realisation,
            s.correct,
            s.quantise,
            1 if contact else 0,
            pitch_col,
            cable,
            int(mp.meta["foot_body"]),
            int(mp.meta["foot_qpos"][2]) if contact else 0,
            actuator,
            1 if with_dist else 0,
            1 if with_push else 0,
            FINISH.get(int(m.opt.integrator), 0),
            s.sensing,
            s.shaping,
            s.ramp_commands,
        ],
        dtype=np.int64,
    )
    reals = np.array(
        [s.damping, cable_k, cable_rest, s.period, *bias, s.vf_a, s.vf_period, s.max_step_us,
         s.start_stretch_m]
    )  # fmt: skip
    rows, code = _loop(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        d.qfrc_actuator,
        d.ctrl,
        mp.ctrl_index,
        d.xfrc_applied,
        d.xpos,
        d.ten_length,
        d.sensordata,
        mp.qpos_index,
        mp.dof_index,
        ints,
        reals,
        s.c_pipe,
        s.c_phys,
        s.spring_pipe,
        s.spring_phys,
        s.servo,
        s.arms,
        mp.contact_sensors,
        s.angle,
        s.target,
        s.commanded,
        s.powered,
        s.clock,
        history,
        noise,
        forces,
        xfrc_samples,
        s.pots,
        s.vel,
        s.shape,
        cfg,
        initial_state(),
        new_signals(),
        log,
        fall_rad,
    )
    if stage.finish is not None:
        stage.finish(rows)
    if with_dist:
        dist.k = rows
    return rows, code


_EMPTY = np.zeros((0, 15))
_NO_SERVOS = ServoStage(
    _EMPTY, _EMPTY, np.zeros(4), np.zeros(4), np.ones(3), np.zeros((6, 3)), np.zeros(0),
    np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), np.zeros(2), np.ones((2, 3)),
    np.zeros((3, 3)), np.zeros((2, 0)),
)  # fmt: skip
