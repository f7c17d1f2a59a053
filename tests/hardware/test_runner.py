"""The hardware runner with stand-in sensors and servos: its stops, in-process and fast."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.hardware.bus import SerialPort
from biobalance.hardware.pololu.maestro import maestro_get_errors
from biobalance.hardware.run_options import ServoOutput
from biobalance.hardware.runner import AngleReader, Runner, RunOptions


class Recorder(ServoOutput):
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
    # A watchdog of 0.5 s: this shared machine stalls processes for up to 0.2 s at times,
    # and the watchdog judges the wall clock (a stall is as blind as a lost reply).
    options = RunOptions(**{"duration_s": 0.5, "watchdog_s": 0.5, **opts})
    return Runner(
        load_params(),
        ["a", "b"],
        AngleReader(read),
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
    # 0.5 s of wall time: 500 samples, fewer by the ones a stall of the machine skipped
    assert report.ok and 500 - report.overruns * 50 <= report.samples <= 500
    assert log_rows(tmp_path).shape[0] == report.samples
    assert out.events[-1] == "slack_and_off" and out.events.count("send") == report.samples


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


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_command_rate_below_sample_rate(tmp_path):
    out = Recorder()
    report = make_runner(
        tmp_path, lambda: (np.zeros(3), np.zeros(3)), out, command_rate_hz=50.0
    ).run()
    rows = log_rows(tmp_path)
    assert rows.shape[0] == report.samples
    # 0.5 s at 50 Hz: every 20th sample is a command
    assert out.events.count("send") == (report.samples + 19) // 20
    assert report.samples > 250  # (a loaded machine's stalls skip samples)


class BytePort(SerialPort):
    """A serial port that keeps every byte written (no replies)."""

    timeout = 0.0

    def __init__(self) -> None:
        self.out = bytearray()
        self.writes: list[bytes] = []

    def write(self, data) -> int:
        self.out += data
        self.writes.append(bytes(data))
        return len(data)

    def read(self, n: int = 1) -> bytes:
        return b""


@pytest.mark.parametrize("realisation", ["equilibrium", "torque"])
def test_the_compiled_step_sends_and_logs_what_the_python_path_does(tmp_path, realisation):
    """A run through ServoLink takes the compiled step (fast_step.py) and writes the same
    bytes and the same log as the same run forced onto the Python path."""
    from biobalance.hardware.config import example_path, load_hardware, with_realisation

    hw = with_realisation(load_hardware(example_path("maestro")), realisation)
    p = load_params()
    arms = np.array(p.muscles.moment_arms_m, dtype=float)
    lo = np.array([s.min_us for s in hw.servos])
    hi = np.array([s.max_us for s in hw.servos])
    got = _compiled_and_python_runs(tmp_path, hw, p, arms, lo, hi)
    (w1, rows1, r1), (w0, rows0, r0) = got[True], got[False]
    # The error register's reads, before the first command and after the stop, set aside:
    # the commands and the stop are compared below.
    board = hw.boards[0]
    get_errors = maestro_get_errors(None if board.protocol == "compact" else board.device_number)
    for w in (w1, w0):
        assert [i for i, b in enumerate(w) if b == get_errors] == [0, len(w) - 1]
        del w[0], w[-1]
    assert r1.extra["step_path"] == "compiled" and r0.extra["step_path"].startswith("python")
    # --duration is wall time: a stall of this shared machine skips samples in one run and
    # not the other, so the runs are compared over the samples both ran (a command every
    # 4th sample, one write each), and by the safe stop's writes that end each.
    m = min(r1.samples, r0.samples)
    assert m > 100
    c = (m + 3) // 4
    assert w1[:c] == w0[:c] and len(w1[0]) > 0  # every command, byte for byte
    stop1, stop0 = w1[(r1.samples + 3) // 4 :], w0[(r0.samples + 3) // 4 :]
    assert stop1 == stop0 and len(stop1) > 1  # the safe stop: slack, then off
    np.testing.assert_array_equal(rows1[:m], rows0[:m])  # the log, less period and step time
    if r1.samples == r0.samples:
        assert r1.step_limited_pulses == r0.step_limited_pulses > 0
        assert r1.clamped_pulses == r0.clamped_pulses


def _compiled_and_python_runs(tmp_path, hw, p, arms, lo, hi) -> dict:
    from biobalance.hardware import link, safety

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
            AngleReader(read),
            None,  # the hardware file's realisation
            out,
            tmp_path / str(compiled),
            RunOptions(
                duration_s=0.3,
                command_rate_hz=250.0,
                max_step_us=20.0,  # small: the step limit acts
                start_ramp_s=0.02,
                compiled=compiled,
                watchdog_s=0.5,  # this shared machine's stalls must not stop it
            ),
            posture_pulses=lambda q: safety.posture_pulses(hw, q),
            pulse_limits_us=(lo, hi),
        )
        report = runner.run()
        assert report.ok, report.reason
        rows = log_rows(tmp_path / str(compiled))
        got[compiled] = (port.writes, rows[:, :-3], report)
    return got


def test_a_to_pulses_that_is_not_the_realisation_keeps_the_python_path(tmp_path):
    from biobalance.hardware import link
    from biobalance.hardware.config import example_path, load_hardware

    hw = load_hardware(example_path("maestro"))
    out = link.ServoLink(hw, BytePort(), settle_s=0.0)
    n = len(hw.servos)
    runner = Runner(
        load_params(),
        [s.name for s in hw.servos],
        AngleReader(lambda: (np.zeros(3), np.zeros(3))),
        lambda sig: np.full(n, 1500.0) + sig.tau[0],
        out,
        tmp_path,
        RunOptions(duration_s=0.05, watchdog_s=0.5),
    )
    report = runner.run()
    assert report.ok and report.extra["step_path"].startswith("python (to_pulses")


class TimedRecorder(Recorder):
    """A Recorder that also notes when the safe stop began (perf_counter [s])."""

    t_stop: float | None = None

    def slack_and_off(self) -> None:
        import time

        self.t_stop = time.perf_counter()
        super().slack_and_off()


def test_a_flaky_line_stops_the_run_at_the_first_lost_reply(tmp_path):
    """Every other reply lost, each costing the line's timeout (60 ms, above the 50 ms
    watchdog): the watchdog judges on the wall clock after the read, so the first lost
    reply stops the run; judged before the read it never fired and the run went on blind."""
    import time

    calls = {"n": 0, "t_flaky": None}

    def read():
        calls["n"] += 1
        if calls["n"] > 100 and calls["n"] % 2:
            if calls["t_flaky"] is None:
                calls["t_flaky"] = time.perf_counter()
            time.sleep(0.06)  # the serial timeout of a reply that never comes
            raise TimeoutError("no reply")
        return np.zeros(3), np.zeros(3)

    out = TimedRecorder()
    report = make_runner(tmp_path, read, out, duration_s=0.5, watchdog_s=0.05).run()
    assert not report.ok
    assert report.reason.startswith("sensor watchdog: no reading for"), report.reason
    assert out.events[-1] == "slack_and_off"
    assert out.t_stop - calls["t_flaky"] < 0.2  # servos to slack within 0.2 s of the fault


def test_a_late_reading_counts_as_a_missing_one(tmp_path):
    import time

    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 50:
            time.sleep(0.08)  # a reply that comes, but 80 ms late
        return np.zeros(3), np.zeros(3)

    report = make_runner(tmp_path, read, Recorder(), duration_s=0.5, watchdog_s=0.05).run()
    assert report.reason.startswith("sensor watchdog: "), report.reason
    assert "between readings" in report.reason


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_duration_is_wall_time_and_a_loop_that_cannot_keep_up_stops(tmp_path):
    """Reads of 3 ms at 1000 Hz: every sample overruns. The run stops as a timing fault
    after its first second (never "completed"), at about a second of wall time, not after
    counting 2000 samples (6 s)."""
    import time

    def read():
        time.sleep(0.003)
        return np.zeros(3), np.zeros(3)

    t0 = time.perf_counter()
    report = make_runner(tmp_path, read, Recorder(), duration_s=2.0, watchdog_s=0.05).run()
    took = time.perf_counter() - t0
    assert report.reason.startswith("timing: "), report.reason
    assert took < 2.0, took


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_a_slow_loop_ends_on_the_wall_clock(tmp_path):
    """Within the overrun bound (its first second is not judged): a 0.5 s run of 3 ms
    reads ends after 0.5 s of wall time with fewer samples, not after 500 samples (1.5 s)."""
    import time

    def read():
        time.sleep(0.003)
        return np.zeros(3), np.zeros(3)

    t0 = time.perf_counter()
    report = make_runner(tmp_path, read, Recorder(), duration_s=0.5, watchdog_s=0.05).run()
    took = time.perf_counter() - t0
    assert report.ok, report.reason
    assert report.samples < 400
    assert took < 1.2, took


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("watchdog_s", math.inf),
        ("watchdog_s", 0.0),
        ("watchdog_s", 0.6),
        ("duration_s", math.nan),
        ("duration_s", -1.0),
        ("duration_s", 1e9),
        ("joint_limit_deg", -5.0),
        ("joint_limit_deg", 1e9),
        ("rate_hz", math.inf),
        ("device_check_s", -0.1),
        ("device_check_s", math.nan),
        ("device_check_s", math.inf),
    ],
)
def test_run_options_refuse_values_outside_their_range(field, value):
    with pytest.raises(ValueError, match=f"RunOptions: .*{field.split('_')[0]}"):
        RunOptions(**{"duration_s": 1.0, field: value})
    RunOptions(duration_s=1.0, device_check_s=0.0)  # 0: no reads during the run


def test_timing_json_is_strict_json_when_no_sample_ran(tmp_path):
    def read():
        raise TimeoutError("no reply")

    report = make_runner(tmp_path, read, Recorder()).run()
    assert report.reason.startswith("sensor watchdog: no reading at start")
    text = (tmp_path / "timing.json").read_text()
    assert "NaN" not in text
    timing = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in timing.json"))
    assert timing["period_p50_ms"] is None and timing["samples"] == 0
