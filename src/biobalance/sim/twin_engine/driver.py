"""The compiled twin from Python: :func:`can_run` (which cases it runs) and
:func:`run_twin_compiled` (the plant's, the disturbances' and the controller's state as the
kernel's arrays, the kernel, and the shaper's state written back). The servos', the
velocity filter's and the robot's state are the objects' own arrays, which the kernel
advances in place.
"""

from __future__ import annotations

import math

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.control.controller import ControllerConfig, initial_state, new_signals
from biobalance.hardware.pipeline import REALISATIONS, ServoArrays, spring_row
from biobalance.hardware.safety import CommandShaper, start_stretch_m
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.twin import ServoTwinPlant
from biobalance.sim.twin_engine.kernel import FINISH, _loop

__all__ = ["can_run", "run_twin_compiled"]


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
    c_pipe, c_phys = plant.table, emu.table
    n = log.shape[0]
    contact = mp.feet == "contact"
    extra = mp.extra_columns
    pitch_col = extra.index("foot_pitch_rad") if "foot_pitch_rad" in extra else -1
    cable = int(mp.meta["cable"][0]) if "cable" in mp.meta else -1
    cable_k = float(mp.meta["cable"][1]) if "cable" in mp.meta else 0.0
    cable_rest = float(mp.meta["cable"][2]) if "cable" in mp.meta else 0.0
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
    # ServoTwinPlant.digitise's calibration and its VelocityFilter (whose state the kernel
    # advances in place).
    pots, vel, vf_a, vf_period = np.ones((2, 3)), np.zeros((3, 3)), 0.0, 1.0
    if plant.sensing:
        pots, vel = plant.pots, plant.velocity.state
        vf_a, vf_period = plant.velocity.a, plant.velocity.period_s
    # The runner's shaping (ServoTwinPlant._shaped): made at the first command.
    safety = plant.hw.safety
    shaping = plant.opts.command_shaping
    if shaping and plant.shaper is not None:
        raise RuntimeError("twin: the compiled engine starts a run; reset the plant first")
    shape = np.zeros((2, c_pipe.shape[0]))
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
            0,
            1 if with_dist else 0,
            1 if with_push else 0,
            FINISH.get(int(m.opt.integrator), 0),
            1 if plant.sensing else 0,
            1 if shaping else 0,
            plant.ramp_commands,
        ],
        dtype=np.int64,
    )
    reals = np.array(
        [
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
    rows, code = _loop(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        d.xfrc_applied,
        d.xpos,
        d.ten_length,
        d.sensordata,
        mp.qpos_index,
        mp.dof_index,
        ints,
        reals,
        c_pipe,
        c_phys,
        spring_row(plant.hw),
        emu.spring,
        emu.servo,
        plant.moment_arms,
        mp.contact_sensors,
        emu.angle_deg,
        emu.target_deg,
        emu.commanded_us,
        emu.powered,
        emu.clock,
        history,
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
    if shaping and rows > 0:  # the shaper where the Python loop leaves it
        plant.shaper = CommandShaper(shape[0].copy(), safety.max_step_us, plant.ramp_commands)
        plant.shaper.last = shape[1].copy()
        plant.shaper.k = (rows - 1) // plant.command_every + 1
    plant.k = rows
    if with_dist:
        dist.k = rows
    return rows, code
