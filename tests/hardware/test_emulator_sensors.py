"""The emulator's physics and protocol handling, sensors, calibration and the serial budget."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from biobalance.cli.hardware import calibration_toml
from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware import pipeline
from biobalance.hardware.budget import Budget, budget
from biobalance.hardware.config import load_hardware, moment_arm
from biobalance.hardware.emulator import LineHandler
from biobalance.hardware.pololu import maestro
from biobalance.hardware.sensors import Calibration, VelocityFilter, least_squares, two_point
from biobalance.sim.servo_robot import EmulatedRobot

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"


@pytest.fixture(scope="module")
def hw():
    return load_hardware(EXAMPLES / "maestro.toml")


@pytest.fixture
def emu(hw):
    return EmulatedRobot.build(hw, load_params(), load_robot(), np.zeros(3))


def test_round_trip_torque_servo_spring_torque(hw, emu):
    """torque -> pipeline pulses -> emulated servos reach them -> springs -> torque."""
    tau = np.array([0.6, -1.2, 0.9])  # beyond every slack zone, inside the pulse limits
    result = pipeline.torque_to_servos(hw, tau)
    assert not result.clamped.any()
    for i, pulse in enumerate(result.pulse_us):
        emu.command(i, float(pulse))
    emu.held = True  # keep the robot at q = 0 while the servos travel
    for _ in range(400):  # 0.4 s: servos at 316 deg/s cover any command here
        emu.advance(1e-3)
    np.testing.assert_allclose(emu.angle_deg, result.servo_angle_deg, atol=1e-9)
    np.testing.assert_allclose(pipeline.joint_torques(hw, emu.tensions()), tau, rtol=1e-9)


def test_servo_speed_limit_and_update_rate(hw, emu):
    s = hw.servos[0]
    start = emu.angle_deg[0]
    emu.command(0, s.neutral_us + s.direction * s.us_per_deg * 40.0)  # +40 deg
    emu.held = True
    emu.advance(1e-3)  # the servo latches the pulse at its first update instant
    steps = [emu.angle_deg[0]]
    for _ in range(49):
        emu.advance(1e-3)
        steps.append(emu.angle_deg[0])
    moved = np.diff([start, *steps])
    speed = hw.servo_model.speed_deg_per_s
    assert np.all(moved <= speed * 1e-3 + 1e-12)
    assert steps[-1] - start == pytest.approx(50 * speed * 1e-3)
    # A new pulse waits for the next update (every 1/update_rate s).
    emu2 = EmulatedRobot.build(hw, load_params(), load_robot(), np.zeros(3))
    emu2.held = True
    emu2.advance(1e-3)  # the first update instant passes with no pulse
    emu2.command(0, s.neutral_us + s.direction * s.us_per_deg * 40.0)
    period_ms = round(1e3 / hw.servo_model.update_rate_hz)
    for _ in range(period_ms - 2):
        emu2.advance(1e-3)
    assert emu2.angle_deg[0] == emu2.target_deg[0]  # not yet latched: still at rest
    for _ in range(3):
        emu2.advance(1e-3)
    assert emu2.angle_deg[0] != start


def test_off_servo_is_limp_and_robot_falls_without_commands(hw, emu):
    assert not emu.tensions().any()
    emu.held = False
    for _ in range(300):
        emu.advance(1e-3)
    assert np.abs(emu.q).max() > math.radians(5)  # nothing holds it: it topples


def test_line_handler_answers_potentiometers_and_survives_garbage(hw, emu):
    handler = LineHandler(hw, emu)
    pot = next(p for p in hw.potentiometers if p.joint == "ankle")
    reply = handler.feed(maestro.maestro_get_position(pot.channel))
    assert maestro.maestro_decode_position(reply) == round(pot.counts_at_zero)
    rng = np.random.default_rng(7)
    garbage = rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    handler.feed(garbage)  # must not raise
    assert handler.errors > 0
    handler.decoder.reset()
    reply = handler.feed(maestro.maestro_get_position(pot.channel))
    assert len(reply) == 2  # still answering after the garbage


def test_pot_counts_follow_the_joint(hw):
    q0 = np.array([0.1, 0.0, 0.0])
    emu = EmulatedRobot.build(hw, load_params(), load_robot(), q0)
    handler = LineHandler(hw, emu)
    pot = next(p for p in hw.potentiometers if p.joint == "ankle")
    value = maestro.maestro_decode_position(handler.feed(maestro.maestro_get_position(pot.channel)))
    expected = pot.counts_at_zero + pot.sign * math.degrees(0.1) / pot.deg_per_count
    assert value == round(expected)


def test_spring_tension_slackens_with_joint_rotation(hw):
    s = next(s for s in hw.servos if s.joint == "ankle" and s.side == "pos")
    angle = pipeline.torque_to_servos(hw, [0.5, 0, 0]).servo_angle_deg[hw.servos.index(s)]
    t0 = pipeline.spring_tension(hw, s, angle, 0.0)
    t1 = pipeline.spring_tension(hw, s, angle, 0.01)  # joint turns the way the wire pulls
    k = hw.spring.stiff_N_per_m
    assert t0 - t1 == pytest.approx(k * moment_arm(hw, "ankle") * 0.01, rel=1e-9)


def test_two_point_and_least_squares_calibration():
    cal = two_point(400.0, -10.0, 600.0, 10.0)
    assert cal.counts_at_zero == pytest.approx(500.0)
    assert cal.deg_per_count == pytest.approx(0.1) and cal.sign == 1
    flipped = two_point(400.0, 10.0, 600.0, -10.0)
    assert flipped.sign == -1 and flipped.degrees(450.0) == pytest.approx(5.0)
    counts = np.array([300.0, 400.0, 500.0, 600.0])
    degrees = 0.25 * (counts - 480.0) + np.array([0.1, -0.1, 0.1, -0.1])
    fit, rms = least_squares(counts, degrees)
    # The +-0.1 deg pattern's own least-squares line is -0.0004 deg/count through 450 counts,
    # leaving residuals (0.04, -0.12, 0.12, -0.04) deg: rms sqrt(0.008).
    assert fit.deg_per_count == pytest.approx(0.2496, rel=1e-12)
    assert fit.counts_at_zero == pytest.approx(119.82 / 0.2496, rel=1e-12)
    assert rms == pytest.approx(np.sqrt(0.008), rel=1e-12)
    assert Calibration(512, 0.264).counts(Calibration(512, 0.264).degrees(700)) == 700
    with pytest.raises(InputError):
        two_point(500.0, 0.0, 500.0, 10.0)


def test_calibration_flow_writes_loadable_tables(hw, tmp_path):
    truth = {p.joint: (300.0 + 40 * i, 0.3, 1) for i, p in enumerate(hw.potentiometers)}
    posture = {}

    def ask(joint, angle):
        posture["joint"], posture["angle"] = joint, angle

    def read():
        out = {}
        for joint, (zero, dpc, sign) in truth.items():
            a = posture["angle"] if joint == posture["joint"] else 0.0
            out[joint] = zero + sign * a / dpc
        return out

    said = []
    text = calibration_toml(hw, read, [0.0, 10.0, -10.0], 3, ask, said.append)
    assert len(said) == 3
    import tomllib

    tables = tomllib.loads(text)["potentiometers"]
    for t in tables:
        zero, dpc, sign = truth[t["joint"]]
        assert t["counts_at_zero"] == pytest.approx(zero, abs=1e-3)
        assert t["deg_per_count"] == pytest.approx(dpc, rel=1e-5)
        assert t["sign"] == sign


def test_velocity_filter_tracks_a_ramp():
    f = VelocityFilter(period_s=1e-3, tau_s=0.005)
    rate = np.array([0.2, -0.1, 0.05])
    out = None
    for k in range(200):
        _, out = f.estimate(rate * k * 1e-3)
    np.testing.assert_allclose(out, rate, rtol=1e-9)


def test_budget_arithmetic(hw):
    b = Budget(
        baud=115200,
        bytes_out=43,
        bytes_in=0,
        sample_bytes_out=6,
        sample_bytes_in=6,
        servo_update_hz=50,
    )
    assert b.load(1000, 50) == pytest.approx(10 * (43 * 50 + 6 * 1000) / 115200)
    assert b.max_command_hz(1000) == pytest.approx((11520 - 6000) / 43)
    # With a Get Errors (3 B out, 2 B in) every 0.1 s: 30 B/s out, 20 B/s in besides.
    checked = dataclasses.replace(b, check_bytes_out=3, check_bytes_in=2)
    assert checked.load(1000, 50) == pytest.approx(10 * (43 * 50 + 6000 + 30) / 115200)
    assert checked.max_command_hz(1000) == pytest.approx((11520 - 6000 - 30) / 43)
    said = checked.describe(1000, 50)
    assert "3 B out + 2 B in per read of the error register every 0.1 s" in said
    assert "error register" not in b.describe(1000, 50)
    measured = budget(hw)
    # Set Multiple Targets for 20 contiguous channels: 3 + 2 x 20 bytes; 3 Get Positions;
    # a compact Get Errors (0xA1) and its 2-byte reply.
    assert (measured.bytes_out, measured.sample_bytes_out, measured.sample_bytes_in) == (43, 6, 6)
    assert (measured.check_bytes_out, measured.check_bytes_in) == (1, 2)
