"""The emulator's potentiometer noise (against Sheppard's closed form for a rounded Gaussian)
and its true-state log (``sim.emulator_truth``): what it records, when, and the verdict the
twin's own summary gives on it."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cli_process
import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.trials import robot_summary
from biobalance.hardware import safety
from biobalance.hardware.config import load_hardware
from biobalance.hardware.emulator import AdcHandler, LineHandler, PotNoise
from biobalance.hardware.pololu import maestro
from biobalance.sim.emulator_truth import EmulatorTruth
from biobalance.sim.servo_robot import EmulatedRobot
from biobalance.trajectory import COLUMNS

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"


@pytest.fixture(scope="module")
def hw():
    return load_hardware(EXAMPLES / "maestro.toml")


def _readings_deg(handler, pot, n: int) -> np.ndarray:
    counts = [
        maestro.maestro_decode_position(handler.feed(maestro.maestro_get_position(pot.channel)))
        for _ in range(n)
    ]
    return pot.sign * (np.array(counts) - pot.counts_at_zero) * pot.deg_per_count


def test_pot_noise_on_the_maestro_line_is_the_rounded_gaussian_of_sheppards_correction(hw):
    """Readings of a still joint with noise sigma and bias b, rounded by a converter of step
    d: for sigma well above d / 2 the rounding is unbiased and adds d^2 / 12 to the variance
    (Sheppard's correction), so the readings' mean is q + b and their std
    sqrt(sigma^2 + d^2 / 12)."""
    q = np.array([0.031, -0.02, 0.015])
    emu = EmulatedRobot.build(hw, load_params(), load_robot(), q)
    sigma, bias = np.array([0.4, 0.3, 0.5]), np.array([0.25, -0.6, 0.0])
    handler = LineHandler(hw, emu, pot_noise=PotNoise(sigma, bias, seed=3))
    n = 20_000
    for pot in hw.potentiometers:
        j = ("ankle", "knee", "hip").index(pot.joint)
        r = _readings_deg(handler, pot, n)
        d = pot.deg_per_count
        expected_std = math.sqrt(sigma[j] ** 2 + d**2 / 12)
        assert abs(r.mean() - (math.degrees(q[j]) + bias[j])) < 4 * expected_std / math.sqrt(n)
        assert r.std() == pytest.approx(expected_std, rel=0.03)
    # The same seed gives the same readings; no noise gives the exact rounded reading.
    again = LineHandler(hw, emu, pot_noise=PotNoise(sigma, bias, seed=3))
    pot = hw.potentiometers[0]
    first = LineHandler(hw, emu, pot_noise=PotNoise(sigma, bias, seed=3))
    np.testing.assert_array_equal(_readings_deg(first, pot, 50), _readings_deg(again, pot, 50))
    exact = _readings_deg(LineHandler(hw, emu), pot, 5)
    assert np.ptp(exact) == 0
    assert abs(exact[0] - math.degrees(q[0])) <= pot.deg_per_count / 2


def test_pot_noise_on_the_adc_line_too():
    hw = load_hardware(EXAMPLES / "pololu-ssc.toml")
    adc = [p for p in hw.potentiometers if p.source == "adc"]
    assert adc, "the SSC profile reads its pots on the A/D line"
    emu = EmulatedRobot.build(hw, load_params(), load_robot(), np.zeros(3))
    handler = AdcHandler(hw, emu, PotNoise([0.5, 0.5, 0.5], seed=1))
    pot = adc[0]
    counts = np.array([handler.reading(pot.channel) for _ in range(5000)], dtype=float)
    deg = pot.sign * (counts - pot.counts_at_zero) * pot.deg_per_count
    assert deg.std() == pytest.approx(math.sqrt(0.25 + pot.deg_per_count**2 / 12), rel=0.05)


def test_pot_noise_refuses_bad_values():
    for bad in ([0.1, 0.1], [0.1, -0.1, 0.1], [0.1, math.nan, 0.1]):
        with pytest.raises(ValueError):
            PotNoise(bad)
    assert not PotNoise([0, 0, 0]).active and PotNoise([0, 0, 0], [0, 0.1, 0]).active


def _standing_robot(hw, p):
    """The emulated robot at q = 0 on the floor, every servo at ``run``'s start pulses."""
    emu = EmulatedRobot.build(hw, p, load_robot(), np.zeros(3), feet="contact")
    for i, pulse in enumerate(safety.start_pulses(hw, np.zeros(3), "equilibrium")):
        emu.command(i, float(pulse))
    emu.wind_to_commands()
    return emu


def _drive(emu, truth, ticks: int, pulses=None) -> None:
    """``ticks`` ms of emulation, ``pulses`` (every servo) sent at the first."""
    if pulses is not None:
        for i, pulse in enumerate(pulses):
            emu.command(i, float(pulse))
    for _ in range(ticks):
        emu.advance(1e-3)
        truth.sample()


def test_truth_logs_while_a_controller_drives_the_robot_and_ends_at_runs_stop(hw):
    """From the first tick with every servo on and the robot released; ``run``'s stop (slack
    pulses, the wait for the slowest servo to get there, then off) ends it at the slack
    command."""
    p = load_params()
    emu = EmulatedRobot.build(hw, p, load_robot(), np.zeros(3), feet="contact")
    truth = EmulatorTruth(emu, p)
    _drive(emu, truth, 50)  # held, nothing commanded: no run yet
    assert truth.rows == 0
    emu = _standing_robot(hw, p)
    start = safety.start_pulses(hw, np.zeros(3), "equilibrium")
    truth = EmulatorTruth(emu, p)
    for k in range(40):  # 800 ms of commands every 20 ms, each a little different
        _drive(emu, truth, 20, start + 0.25 * (k % 2))
    q_then = emu.q
    _drive(emu, truth, 300, safety.slack_pulses(hw))  # the stop: slack, settle ...
    for i in range(len(hw.servos)):  # ... then off, one by one
        emu.command(i, None)
        _drive(emu, truth, 1)
    traj = truth.trajectory()
    assert traj.log.shape == (800, len(truth.columns))
    assert traj.columns[: len(COLUMNS)] == COLUMNS
    np.testing.assert_allclose(traj.t, np.arange(800) * 1e-3, atol=1e-12)  # from the first
    np.testing.assert_array_equal(traj["q"][-1], q_then)  # the true state, not a reading
    assert np.all(np.isnan(traj["tau"])) and np.all(np.isfinite(traj["tau_mean"]))
    assert traj["servos_powered"].min() == len(hw.servos) and traj.stop == "completed"
    assert truth.controlled_s == pytest.approx(0.8)
    # Switched off with no slack command first: the span ends the stop's wait before the off,
    # the wait from the pulses before the last change (``start``, k = 38) to slack. By hand:
    # ``start`` winds every wire soft_travel_m + pretension_m = 7 mm past just taut (slack),
    # degrees(0.007 / 0.012) = 33.42 deg of a 12 mm horn, 334 us at 10 us/deg; at the rated
    # 316 deg/s, times the margin, plus one 20 ms servo frame: 0.152 s, 152 ticks.
    emu = _standing_robot(hw, p)
    truth = EmulatorTruth(emu, p)
    for k in range(40):
        _drive(emu, truth, 20, start + 0.25 * (k % 2))
    emu.command(0, None)
    _drive(emu, truth, 5)
    travel_deg = math.degrees((hw.spring.soft_travel_m + hw.control.pretension_m) / 0.012)
    assert {s_.horn_radius_m for s_ in hw.servos} == {0.012}  # the hand numbers' horn
    assert travel_deg == pytest.approx(33.42, abs=0.01)
    wait_s = safety.SLACK_SPEED_MARGIN * travel_deg / 316.0 + 1 / 50.0
    assert (hw.servo_model.speed_deg_per_s, hw.servo_model.update_rate_hz) == (316.0, 50.0)
    assert truth.rows == 800 - round(wait_s / 1e-3) == 648


def test_truth_judges_a_standing_robot_and_a_fall_as_the_twin_does(hw):
    p = load_params().with_updates({"plant.feet": "contact"})
    emu = _standing_robot(hw, p)  # springs wound around q = 0: it stays up a while
    truth = EmulatorTruth(emu, p)
    ankle_max = 0.0  # [rad] the robot's own ankle, read off the emulator at each tick
    for _ in range(1500):
        emu.advance(1e-3)
        truth.sample()
        ankle_max = max(ankle_max, abs(float(emu.q[0])))
    s = robot_summary(truth.trajectory(), p)
    assert s["stands"] and not s["feet_lifted"] and s["failure"] == ""
    assert 0.0 < ankle_max < math.radians(p.simulation.fall_angle_deg)
    assert s["ankle_abs_max_deg"] == pytest.approx(np.degrees(ankle_max), rel=1e-12)
    # Servos on but their wires slack (neutral pulses): nothing holds the robot, it falls.
    emu = EmulatedRobot.build(hw, p, load_robot(), np.array([0.05, 0.0, 0.0]), feet="contact")
    for i, s_ in enumerate(hw.servos):
        emu.command(i, s_.neutral_us)
    truth = EmulatorTruth(emu, p)
    for _ in range(4000):
        emu.advance(1e-3)
        truth.sample()
    traj = truth.trajectory()
    fall = math.radians(p.simulation.fall_angle_deg)
    assert traj.stop == "fell"
    assert np.abs(traj["q"][-1]).max() > fall and np.abs(traj["q"][:-1]).max() <= fall
    assert robot_summary(traj, p)["failure"] == "fell"


CLI = [sys.executable, "-m", "biobalance.cli"]


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--sensor-noise-deg", "0.1,0.1"], "--sensor-noise-deg: '0.1,0.1' must be 3"),
        (["--sensor-noise-deg", "0.1,-1,0.1"], "must be 3 comma-separated numbers >= 0"),
        (["--record-truth", "{busy}"], "--record-truth"),
    ],
)
def test_emulate_refuses_bad_noise_and_a_busy_truth_folder_in_one_line(tmp_path, args, says):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    link = tmp_path / "robot.tty"
    args = [a.replace("{busy}", str(busy)) for a in args]
    r = cli_process.run(
        [*CLI, "emulate", "--hardware", str(EXAMPLES / "maestro.toml"), "--link", str(link),
         "--duration", "0.1", *args],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not link.exists() and sorted(p.name for p in busy.iterdir()) == ["notes.txt"]


def test_emulate_with_no_commands_records_nothing_and_says_so(tmp_path):
    out = tmp_path / "truth"
    r = cli_process.run(
        [*CLI, "emulate", "--hardware", str(EXAMPLES / "maestro.toml"), "--link",
         str(tmp_path / "robot.tty"), "--duration", "0.2", "--record-truth", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "nothing written" in r.stderr and not (out / "summary.json").exists()


def test_a_stop_request_while_the_run_files_are_written_is_dropped():
    # After serving, emulate writes its recording and truth: a SIGTERM or Ctrl-C then (the
    # usual way to end an emulator) must not cut them short, and the handlers come back after.
    import os
    import signal

    from biobalance.cli.emulate import _stop_requests_ignored

    before = signal.getsignal(signal.SIGTERM)
    with _stop_requests_ignored():
        os.kill(os.getpid(), signal.SIGTERM)  # would end this process with default handling
        os.kill(os.getpid(), signal.SIGINT)  # would raise KeyboardInterrupt here
        written = True
    assert written and signal.getsignal(signal.SIGTERM) == before
