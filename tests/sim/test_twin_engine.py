"""The compiled actuator twin (sim.compiled) against the Python twin, and the twin's physics.

The Python loop over :class:`~biobalance.sim.twin.ServoTwinPlant` is the reference; the
compiled kernel repeats its operations in the same order, so every logged number must be the
same double (``np.array_equal``, NaN where the Python log has NaN: no tolerance). The physics
checks compare with closed forms (the stall force from the datasheet torque and the horn).
"""

from __future__ import annotations

import math

import cli_process
import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware.config import load_hardware
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import simulate
from biobalance.sim.servo_robot import JOINT_LIMITS_DEG, STALL_TORQUE_N_M, EmulatedRobot
from biobalance.sim.twin import ServoOptions

ROBOT = load_robot()
MAESTRO = load_hardware("examples/hardware/maestro.toml")
SSC = load_hardware("examples/hardware/pololu-ssc.toml")
COMPLIANT = "examples/hardware/maestro-compliant.toml"


def _both(p, hw, opts=None, realisation=None):
    from biobalance.sim.twin import ServoTwinPlant

    a = simulate(p, ServoTwinPlant.build(ROBOT, p, hw, opts, realisation=realisation), "python")
    b = simulate(p, ServoTwinPlant.build(ROBOT, p, hw, opts, realisation=realisation), "compiled")
    return a, b


CASES = {
    "maestro_contact": ({"plant.feet": "contact"}, MAESTRO, None, "torque"),
    "ssc_fixed": ({}, SSC, None, "torque"),
    "ideal_deadband": ({}, MAESTRO, ServoOptions.only("deadband"), "torque"),
    "equilibrium_contact": (
        {"plant.feet": "contact", "controller.kp": [0.5, 0.0, 0.0], "controller.kd_over_kp": 0.5},
        MAESTRO,
        None,
        "equilibrium",
    ),
    "disturbed_contact": (
        {
            "plant.feet": "contact",
            "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
            "disturbances.sensor_bias_deg": [0.2, 0.0, -0.1],
            "disturbances.feedback_delay_s": 0.002,
            "disturbances.pushes": [
                {"body": "trunk", "start_s": 0.1, "duration_s": 0.05, "force_N": [1.0, 0.0]}
            ],
        },
        MAESTRO,
        None,
        None,
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_compiled_twin_gives_the_python_twins_bytes(name):
    updates, hw, opts, realisation = CASES[name]
    p = load_params().with_updates({"simulation.duration_s": 0.5, **updates})
    a, b = _both(p, hw, opts, realisation)
    assert a.columns == b.columns
    assert a.stop == b.stop
    assert a.log.shape == b.log.shape
    assert np.array_equal(a.log, b.log, equal_nan=True), name


# The robot's sensing (ServoTwinPlant's ``sensing``: potentiometer counts, VelocityFilter):
# both realisations, the Maestro's 10-bit pots (0.264 deg/count) and the SSC profile's 14-bit
# A/D board (0.0366 deg/count), with sensor noise, bias and (in one case) a delay.
_NOISY = {
    "plant.feet": "contact",
    "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
    "disturbances.sensor_bias_deg": [0.3, -0.2, 0.1],
}
_EQ_GAINS = {"controller.kp": [0.5, 0.0, 0.0], "controller.kd_over_kp": 0.5}
SENSING_CASES = {
    "maestro_equilibrium": ({**_NOISY, **_EQ_GAINS}, MAESTRO, "equilibrium"),
    "maestro_torque": (_NOISY, MAESTRO, "torque"),
    "ssc_equilibrium": (
        {**_NOISY, **_EQ_GAINS, "disturbances.feedback_delay_s": 0.002},
        SSC,
        "equilibrium",
    ),
    "ssc_torque": (_NOISY, SSC, "torque"),
}


def _run_sensing(p, hw, realisation, engine):
    """simulate()'s steps for a sensing twin, with the engine's runner called directly."""
    from biobalance.control.controller import configure
    from biobalance.sim.compiled import run_compiled as run_twin_compiled
    from biobalance.sim.disturbances import COLUMNS as DIST_COLUMNS
    from biobalance.sim.disturbances import Disturbances
    from biobalance.sim.loop import n_samples, run_python
    from biobalance.sim.twin import ServoTwinPlant
    from biobalance.trajectory import COLUMNS

    plant = ServoTwinPlant.build(ROBOT, p, hw, realisation=realisation, sensing=True)
    cfg = configure(p)
    plant.reset(np.array(p.initial.q_rad), np.array(p.initial.qd_rad_s))
    dist = Disturbances(plant.model, p, cfg.period)
    log = np.zeros((n_samples(p), len(COLUMNS) + len(plant.extra_columns) + len(DIST_COLUMNS)))
    fall_rad = np.radians(p.simulation.fall_angle_deg)
    run = run_twin_compiled if engine == "compiled" else run_python
    rows, code = run(plant, cfg, log, fall_rad, dist)
    return plant, log[:rows], code


@pytest.mark.parametrize("name", sorted(SENSING_CASES))
def test_compiled_twin_with_sensing_gives_the_python_twins_bytes(name):
    from biobalance.config.params import JOINTS
    from biobalance.trajectory import COLUMNS

    updates, hw, realisation = SENSING_CASES[name]
    p = load_params().with_updates({"simulation.duration_s": 0.5, **updates})
    pa, a, code_a = _run_sensing(p, hw, realisation, "python")
    pb, b, code_b = _run_sensing(p, hw, realisation, "compiled")
    assert code_a == code_b
    assert a.shape == b.shape and a.shape[0] > 100
    assert np.array_equal(a, b, equal_nan=True), name
    # the filter is left where the Python loop leaves it
    assert np.array_equal(pa.velocity.state, pb.velocity.state)
    # Independent of both engines: what the controller saw is on the hardware file's count
    # grid, angle = sign (counts - counts_at_zero) deg_per_count (sensors.Calibration), and
    # its velocity follows the filter's recursion (sensors module docstring).
    pots = {pot.joint: pot for pot in hw.potentiometers}
    step_deg = np.array([pots[j].sign * pots[j].deg_per_count for j in JOINTS])
    zero = np.array([pots[j].counts_at_zero for j in JOINTS])
    q = b[:, [COLUMNS.index(f"q_{j}") for j in JOINTS]]
    qd = b[:, [COLUMNS.index(f"qd_{j}") for j in JOINTS]]
    counts = zero + np.degrees(q) / step_deg
    assert np.allclose(counts, np.round(counts), atol=1e-6, rtol=0)
    assert np.ptp(counts[:, 0]) >= 1  # the noise moves the ankle's reading by counts
    T, tau = 1.0 / p.controller.rate_hz, hw.control.velocity_filter_s
    alpha = math.exp(-T / tau)
    assert np.all(qd[0] == 0.0)
    want = alpha * qd[:-1] + (1 - alpha) * np.diff(q, axis=0) / T
    assert np.allclose(qd[1:], want, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("predict_s", [0.0, 0.03])
def test_compiled_twin_with_the_kalman_estimate_gives_the_python_twins_bytes(predict_s):
    # the compliant profile's estimate (hardware/sensors.py: the alpha-beta tracker), with and
    # without the prediction ahead: the controller's angle is the estimate, not the reading
    from biobalance.config.params import JOINTS
    from biobalance.trajectory import COLUMNS

    hw = load_hardware(COMPLIANT)
    hw = hw.model_copy(update={"control": hw.control.model_copy(update={"predict_s": predict_s})})
    assert hw.control.velocity_estimate == "kalman"
    p = load_params().with_updates(
        {"simulation.duration_s": 0.5, **_NOISY, **hw.control.gain_updates()}
    )
    pa, a, code_a = _run_sensing(p, hw, "equilibrium", "python")
    pb, b, code_b = _run_sensing(p, hw, "equilibrium", "compiled")
    assert code_a == code_b
    assert a.shape == b.shape and a.shape[0] > 100
    assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(pa.velocity.state, pb.velocity.state)
    q = b[:, [COLUMNS.index(f"q_{j}") for j in JOINTS]]
    step = np.radians(0.264)  # the Maestro's pots: the estimate leaves their count grid
    assert not np.allclose(q / step, np.round(q / step), atol=1e-6, rtol=0)


def test_auto_picks_the_compiled_twin_with_sensing():
    from biobalance.sim.twin import ServoTwinPlant

    p = load_params().with_updates({"plant.feet": "contact", "simulation.duration_s": 0.01})
    for hw in (MAESTRO, SSC):
        assert ServoTwinPlant.build(ROBOT, p, hw, sensing=True).compiled


def test_auto_picks_the_compiled_twin():
    p = load_params().with_updates({"plant.feet": "contact", "simulation.duration_s": 0.01})
    assert build_plant(p, ROBOT, MAESTRO).compiled


@pytest.mark.parametrize("first", ["compiled", "python"])
def test_a_twin_runs_again_on_either_engine_as_a_fresh_one(first):
    """One twin plant simulated twice (a user's loop over initial conditions): the second run
    starts with the servos off, as a fresh plant's first, and gives a fresh plant's bytes on
    either engine. (A run used to leave the servos powered: the compiled engine refused the
    plant from then on, and auto fell back to Python.)"""
    p = load_params().with_updates({"plant.feet": "contact", "simulation.duration_s": 0.3})
    again = p.with_updates({"initial.q_rad": [-0.01, 0.0, 0.01]})
    fresh = simulate(again, build_plant(again, ROBOT, MAESTRO), "python")
    plant = build_plant(p, ROBOT, MAESTRO)
    simulate(p, plant, first)
    for engine in ("compiled", "python"):
        second = simulate(again, plant, engine)
        assert np.array_equal(second.log, fresh.log, equal_nan=True), engine


def test_unknown_realisation_is_an_input_error():
    from biobalance.config.errors import InputError
    from biobalance.sim.twin import ServoTwinPlant

    with pytest.raises(InputError, match="realisation"):
        ServoTwinPlant.build(ROBOT, load_params(), MAESTRO, realisation="magic")


def test_wire_tension_saturates_at_the_stall_force():
    # HS-422: 3.3 kg cm = 0.324 N m; on the 12 mm horn that is 27 N (closed form).
    emu = EmulatedRobot.build(MAESTRO, load_params(), ROBOT, np.zeros(3))
    r = MAESTRO.servos[0].horn_radius_m
    emu.command(0, MAESTRO.servos[0].max_us)
    emu.angle_deg[0] = emu.target_deg[0] = 80.0  # far into the stiff spring
    assert emu.tensions()[0] == pytest.approx(STALL_TORQUE_N_M / r)
    assert STALL_TORQUE_N_M == pytest.approx(3.3 * 9.80665 / 100, rel=2e-3)


def test_emulated_robot_stands_on_its_feet_within_joint_limits():
    emu = EmulatedRobot.build(MAESTRO, load_params(), ROBOT, np.zeros(3))
    assert emu.plant.feet == "contact"
    m = emu.plant.model
    for j, (lo, hi) in enumerate(JOINT_LIMITS_DEG):
        jid = int(np.flatnonzero(m.jnt_qposadr == emu.plant.qpos_index[j])[0])
        assert m.jnt_limited[jid]
        assert np.allclose(m.jnt_range[jid], np.radians([lo, hi]))
    # unpowered (limp) servos: the robot collapses onto its stops, never past them
    emu.held = False
    for _ in range(3000):
        emu.advance(0.001)
    q = np.degrees(emu.q)
    for j, (lo, hi) in enumerate(JOINT_LIMITS_DEG):
        assert lo - 3.0 <= q[j] <= hi + 3.0, (j, q[j])
    assert math.isfinite(float(q.sum()))


@pytest.mark.parametrize("realisation", ["torque", "equilibrium"])
def test_the_switched_off_mujoco_stages_change_no_number(realisation):
    """servo_robot.UNUSED_STAGES (islands, midphase) only organise MuJoCo's work: the twin
    with contact gives the same bytes with them on as with them off (the torque chain falls,
    its feet rock and lift: contacts come and go)."""
    from biobalance.sim.servo_robot import UNUSED_STAGES
    from biobalance.sim.twin import ServoTwinPlant

    p = load_params().with_updates({"plant.feet": "contact", "simulation.duration_s": 1.0})
    runs = []
    for flags_on in (True, False):
        plant = ServoTwinPlant.build(ROBOT, p, MAESTRO, realisation=realisation)
        assert plant.model.opt.disableflags & UNUSED_STAGES == UNUSED_STAGES
        if not flags_on:
            plant.model.opt.disableflags &= ~UNUSED_STAGES
        runs.append(simulate(p, plant, "compiled"))
    a, b = runs
    assert a.log.shape == b.log.shape and a.log.shape[0] > 100
    assert np.array_equal(a.log, b.log, equal_nan=True)


def test_simulate_command_runs_the_twin_on_the_compiled_engine(tmp_path):
    """``biobalance simulate --actuators servo`` resolves ``auto`` by the same rule as
    :func:`simulate` (sim.factory.resolve_engine): the compiled twin, said in summary.json."""
    import json
    import sys

    from biobalance.sim.factory import resolve_engine

    p = load_params().with_updates({"plant.feet": "contact", "simulation.duration_s": 0.05})
    assert resolve_engine(build_plant(p, ROBOT, MAESTRO)) == "compiled"
    assert resolve_engine(build_plant(p, ROBOT)) == "compiled"  # the muscles, contact too
    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "simulate", "--out", str(tmp_path / "t"),
         "--duration", "0.05", "--feet", "contact", "--actuators", "servo",
         "--hardware", "examples/hardware/maestro.toml"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "t" / "summary.json").read_text())["engine"] == "compiled"
