"""The hardware runner with stand-in sensors and servos: its stops, in-process and fast."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.hardware.runner import Runner, RunOptions


class Recorder:
    """A servo output that records what it is asked to do."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.sent: list[np.ndarray] = []
        self.events: list[str] = []
        self.fail_after = fail_after

    def send(self, pulses: np.ndarray) -> None:
        if self.fail_after is not None and len(self.sent) >= self.fail_after:
            raise OSError(5, "Input/output error")
        self.sent.append(pulses.copy())
        self.events.append("send")

    def slack_and_off(self) -> None:
        self.events.append("slack_and_off")


def make_runner(tmp_path, read, output, **opts):
    options = RunOptions(**{"duration_s": 0.5, "watchdog_s": 0.02, **opts})
    return Runner(
        load_params(),
        ["a", "b"],
        read,
        lambda sig: np.array([1500.0, 1500.0]) + sig.tau[:2],
        output,
        tmp_path,
        options,
    )


def log_rows(tmp_path) -> np.ndarray:
    return np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)


def test_completed_run_logs_every_sample(tmp_path):
    out = Recorder()
    report = make_runner(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out).run()
    assert report.ok and report.samples == 500
    assert log_rows(tmp_path).shape[0] == 500
    assert out.events[-1] == "slack_and_off" and out.events.count("send") == 500


def test_watchdog_mid_run(tmp_path):
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] > 100:
            raise TimeoutError("no reply")
        return np.zeros(3), np.zeros(3)

    out = Recorder()
    report = make_runner(tmp_path, read, out, duration_s=5.0).run()
    assert report.reason.startswith("sensor watchdog: no reading for")
    assert out.events[-1] == "slack_and_off"
    rows = log_rows(tmp_path)
    assert rows.shape[0] == report.samples == 99  # warm-up read + 99 good samples
    # Stopped a watchdog period after the last good sample, not at the end of 5 s.
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["reason"] == report.reason


def test_joint_limit_mid_run(tmp_path):
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        return np.array([math.radians(0.1 * calls["n"]), 0, 0]), np.zeros(3)

    report = make_runner(tmp_path, read, Recorder(), duration_s=5.0).run()
    assert report.reason.startswith("joint limit: ankle at +30.")
    assert log_rows(tmp_path)[:, 1].max() <= math.radians(30.0) + 1e-9  # (10 digits in the CSV)


def test_serial_error_while_sending(tmp_path):
    out = Recorder(fail_after=50)
    report = make_runner(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out, duration_s=5.0).run()
    assert report.reason.startswith("serial error:")
    assert out.events[-1] == "slack_and_off"
    assert log_rows(tmp_path).shape[0] == 50
    assert report.extra["stop_latency_ms"] < 100


def test_command_rate_below_sample_rate(tmp_path):
    out = Recorder()
    make_runner(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out, command_rate_hz=50.0).run()
    assert out.events.count("send") == 25  # 0.5 s at 50 Hz
    rows = log_rows(tmp_path)
    assert rows.shape[0] == 500


class BytePort:
    """A serial port that keeps every byte written (no replies)."""

    timeout = 0.0

    def __init__(self) -> None:
        self.out = bytearray()

    def write(self, data) -> int:
        self.out += data
        return len(data)

    def read(self, n: int = 1) -> bytes:
        return b""


@pytest.mark.parametrize("realisation", ["equilibrium", "torque"])
def test_the_compiled_step_sends_and_logs_what_the_python_path_does(tmp_path, realisation):
    """A run through ServoLink takes the compiled step (fast_step.py) and writes the same
    bytes and the same log as the same run forced onto the Python path."""
    from biobalance.hardware import link, safety
    from biobalance.hardware.config import example_path, load_hardware, with_realisation

    hw = with_realisation(load_hardware(example_path("maestro")), realisation)
    p = load_params()
    lo = np.array([s.min_us for s in hw.servos])
    hi = np.array([s.max_us for s in hw.servos])
    got = {}
    for compiled in (True, False):
        calls = {"n": 0}

        def read(calls=calls):  # the same swaying posture in both runs, +-8 deg
            calls["n"] += 1
            t = 1e-3 * calls["n"]
            q = np.radians(8.0) * np.sin(2 * np.pi * np.array([2.0, 3.0, 5.0]) * t)
            return q, 10.0 * q

        port = BytePort()
        out = link.ServoLink(hw, port, settle_s=0.0)
        runner = Runner(
            p,
            [s.name for s in hw.servos],
            read,
            None,  # the hardware file's realisation
            out,
            tmp_path / str(compiled),
            RunOptions(
                duration_s=0.3,
                command_rate_hz=250.0,
                max_step_us=20.0,  # small: the step limit acts
                start_ramp_s=0.02,
                compiled=compiled,
            ),
            posture_pulses=lambda q: safety.posture_pulses(hw, q),
            pulse_limits_us=(lo, hi),
        )
        report = runner.run()
        assert report.ok, report.reason
        rows = log_rows(tmp_path / str(compiled))
        got[compiled] = (bytes(port.out), rows[:, :-3], report)
    (b1, rows1, r1), (b0, rows0, r0) = got[True], got[False]
    assert r1.extra["step_path"] == "compiled" and r0.extra["step_path"].startswith("python")
    assert b1 == b0 and len(b1) > 0  # every command and the safe stop, byte for byte
    np.testing.assert_array_equal(rows1, rows0)  # the log, less period and step time
    assert r1.step_limited_pulses == r0.step_limited_pulses > 0
    assert r1.clamped_pulses == r0.clamped_pulses


def test_a_to_pulses_that_is_not_the_realisation_keeps_the_python_path(tmp_path):
    from biobalance.hardware import link
    from biobalance.hardware.config import example_path, load_hardware

    hw = load_hardware(example_path("maestro"))
    out = link.ServoLink(hw, BytePort(), settle_s=0.0)
    n = len(hw.servos)
    runner = Runner(
        load_params(),
        [s.name for s in hw.servos],
        lambda: (np.zeros(3), np.zeros(3)),
        lambda sig: np.full(n, 1500.0) + sig.tau[0],
        out,
        tmp_path,
        RunOptions(duration_s=0.05),
    )
    report = runner.run()
    assert report.ok and report.extra["step_path"].startswith("python (to_pulses")
