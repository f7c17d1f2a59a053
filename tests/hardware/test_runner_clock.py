"""The hardware loop on a virtual clock: ``time.perf_counter`` and ``time.sleep`` of the runner
and its log replaced by a clock that moves only when slept on (and by a microsecond a reading),
so every sample's schedule, the watchdog's and the overrun judge's times, the timing report and
``timing.json`` are exact numbers, the same on a loaded machine as on an idle one.

Expected values come from the loop's contract (docs/hardware.md, the runner's docstring): a
sample every 1 / rate_hz on the schedule, --duration of wall time, the watchdog's limit on the
time between good readings, an overrun a sample that starts more than a period late (the
schedule then re-anchored: its lateness is lost time), the lost time judged after the first
second against max_overrun_fraction of the time since the first sample."""

from __future__ import annotations

import gc
import json
import math
import re
import signal
import types

import numpy as np
import pytest

import biobalance.hardware.run_log as run_log
import biobalance.hardware.runner as runner_mod
from biobalance.config.params import load_params
from biobalance.hardware.bus import SerialPort
from biobalance.hardware.run_options import ServoOutput
from biobalance.hardware.runner import (
    AngleReader,
    FaultError,
    Runner,
    RunOptions,
    fault_reason,
    wait_until,
)

TICK = 1e-6  # [s] what each clock reading costs


class Clock:
    """perf_counter and sleep on virtual time; :meth:`hold` stops it at one moment."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t
        self.tick = TICK
        self.sleeps: list[float] = []

    def perf_counter(self) -> float:
        self.t += self.tick
        return self.t

    def hold(self, t: float) -> None:
        """Jump to ``t`` [s] and read exactly that until :meth:`run` (a reading's cost 0)."""
        self.t, self.tick = t, 0.0

    def run(self) -> None:
        """Move on again, ``TICK`` a reading."""
        self.tick = TICK

    def sleep(self, dt: float) -> None:
        assert dt >= 0
        self.sleeps.append(dt)
        self.t += dt


class Gc:
    """The garbage collector's switches, real; its full collections, skipped (each walks the
    whole process, a tenth of a second with numba and MuJoCo loaded), and counted."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.isenabled, self.enable, self.disable = gc.isenabled, gc.enable, gc.disable

    def collect(self) -> None:
        self.calls.append("collect")

    def freeze(self) -> None:
        self.calls.append("freeze")

    def unfreeze(self) -> None:
        self.calls.append("unfreeze")


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    fake = types.SimpleNamespace(perf_counter=c.perf_counter, sleep=c.sleep)
    monkeypatch.setattr(runner_mod, "time", fake)
    monkeypatch.setattr(run_log, "time", fake)
    c.gc = Gc()
    monkeypatch.setattr(runner_mod, "gc", c.gc)
    return c


class Recorder(ServoOutput):
    def __init__(self, clock=None, fail_after=None, note=None, raises=None) -> None:
        self.sent: list[np.ndarray] = []
        self.events: list[str] = []
        self.clock, self.fail_after, self.note, self.raises = clock, fail_after, note, raises
        self.t_stop = None

    def send(self, pulses) -> None:
        if self.fail_after is not None and len(self.sent) >= self.fail_after:
            raise OSError(5, "Input/output error")
        self.sent.append(np.array(pulses, dtype=float))
        self.events.append("send")

    def slack_and_off(self):
        self.events.append("slack_and_off")
        if self.clock is not None:
            self.t_stop = self.clock.t
        if self.raises is not None:
            raise self.raises
        return self.note


PARAMS = load_params()


def make(tmp_path, read, out, n_servos=2, pulses=None, reader=None, **opts) -> Runner:
    """A runner that reads with the function ``read`` (or with ``reader``, an AngleReader)."""
    options = RunOptions(**{"duration_s": 0.2, "watchdog_s": 0.05, **opts})
    base = np.full(n_servos, 1500.0)
    return Runner(
        PARAMS,
        [f"s{i}" for i in range(n_servos)],
        AngleReader(read) if reader is None else reader,
        (lambda sig: base + sig.tau[:n_servos]) if pulses is None else pulses,
        out,
        tmp_path,
        options,
    )


def still():
    return np.zeros(3), np.zeros(3)


def rows_of(tmp_path):
    return np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)


def header_of(tmp_path):
    return (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")


def test_a_completed_run_has_one_sample_a_period_for_its_duration(tmp_path, clock):
    out = Recorder()
    report = make(tmp_path, still, out, duration_s=0.2).run()
    assert report.reason == "completed" and report.ok
    assert report.samples == 200 and report.overruns == 0
    assert out.events == ["send"] * 200 + ["slack_and_off"]
    rows = rows_of(tmp_path)
    assert rows.shape[0] == 200
    np.testing.assert_allclose(rows[:, 0], 1e-3 * np.arange(200), rtol=0, atol=1e-12)
    # the period column: 1 ms but the first (from configure's clock reading), within the ticks
    np.testing.assert_allclose(rows[1:, -2], 1e-3, atol=50 * TICK)
    assert 0 < rows[0, -2] < 1e-3
    assert report.period_p50_ms == pytest.approx(1.0, abs=0.05)
    assert report.period_p99_ms == pytest.approx(1.0, abs=0.05)
    assert report.period_max_ms == pytest.approx(1.0, abs=0.05)
    assert 0 < report.step_p50_us <= report.step_p99_us < 50
    # the step time column is what the report's statistics are taken over
    assert report.step_p50_us == pytest.approx(np.percentile(rows[:, -1], 50) * 1e6, rel=1e-6)
    assert report.step_p99_us == pytest.approx(np.percentile(rows[:, -1], 99) * 1e6, rel=1e-6)
    # the pulses sent each sample are in the log, in the servos' columns
    header = header_of(tmp_path)
    i = header.index("pulse_s0")
    assert header[i : i + 2] == ["pulse_s0", "pulse_s1"]
    assert header[i + 2 :] == [
        "pulses_clamped",
        "pulses_step_limited",
        "t_sent_s",
        "period_s",
        "step_s",
    ]
    np.testing.assert_array_equal(rows[:, i : i + 2], np.array(out.sent))
    # each command's write time, from the first sample: after its own sample's start
    assert np.all(rows[:, -3] >= rows[:, 0]) and np.all(rows[:, -3] < rows[:, 0] + 1e-3)
    assert report.extra["stopped_at_s"] == pytest.approx(0.2, abs=1e-3)
    assert (
        report.extra["step_path"] == "python (to_pulses is the caller's, not the hardware file's)"
    )
    assert report.clamped_pulses == 0 and report.step_limited_pulses == 0
    assert not rows[:, -5].any() and not rows[:, -4].any()  # no limits, no step limit


def test_timing_json_holds_the_report(tmp_path, clock):
    report = make(tmp_path, still, Recorder(), duration_s=0.05).run()
    text = (tmp_path / "timing.json").read_text()
    assert text.endswith("}\n") and text.startswith('{\n  "reason": "completed",\n')
    timing = json.loads(text)
    assert timing == {
        "reason": "completed",
        "samples": 50,
        "period_p50_ms": report.period_p50_ms,
        "period_p99_ms": report.period_p99_ms,
        "period_max_ms": report.period_max_ms,
        "overruns": 0,
        "step_p50_us": report.step_p50_us,
        "step_p99_us": report.step_p99_us,
        "clamped_pulses": 0,
        "step_limited_pulses": 0,
        "extra": report.extra,
    }
    assert set(report.extra) == {"step_path", "stop_latency_ms", "stopped_at_s", "overrun_lost_s"}
    assert report.extra["overrun_lost_s"] == 0.0


def test_a_run_longer_in_samples_than_its_wall_time_ends_on_the_wall_clock(tmp_path, clock):
    """Reads of 2.5 ms at 1000 Hz: every sample after the first starts over a period late, and
    the schedule is re-anchored each time; a 0.5 s run (under a second: not judged) ends after
    0.5 s of (virtual) wall time with about 0.5 / 2.5 ms = 200 samples, not after 500."""

    def slow():
        clock.sleep(0.0025)
        return still()

    report = make(tmp_path, slow, Recorder(), duration_s=0.5).run()
    assert report.ok, report.reason
    assert 195 <= report.samples <= 201
    assert report.overruns >= report.samples - 2
    assert report.period_p50_ms == pytest.approx(2.5, abs=0.05)
    assert report.extra["stopped_at_s"] == pytest.approx(0.5, abs=3e-3)


TIMING = re.compile(
    r"timing: (\d+) ms of (\d+\.\d\d) s lost to late samples \((\d+\.\d) %, limit "
    r"([\d.]+) %; (\d+) samples started over a period late\): the loop cannot keep 1000 Hz"
)


def test_a_loop_that_cannot_keep_up_is_a_timing_fault_after_its_first_second(tmp_path, clock):
    """Reads of 2.5 ms at 1000 Hz: each sample after the first starts 1.5 ms late, 1.5 of
    every 2.5 ms lost (60 %), judged at the first sample at or after 1 s: about 400 samples
    in, 600 ms lost."""

    def slow():
        clock.sleep(0.0025)
        return still()

    report = make(tmp_path, slow, Recorder(clock), duration_s=3.0).run()
    m = report.overruns
    assert 395 <= m <= 402
    got = TIMING.fullmatch(report.reason)
    assert got, report.reason
    lost_ms, elapsed_s, pct, limit, late = got.groups()
    assert (elapsed_s, limit, int(late)) == ("1.00", "10", m)
    # each late by 1.5 ms and the few microseconds its clock readings cost (TICK each)
    lost = report.extra["overrun_lost_s"]
    assert 1.5e-3 * m < lost < 1.52e-3 * m and int(lost_ms) == round(1e3 * lost)
    assert float(pct) == pytest.approx(100 * lost / float(elapsed_s), abs=0.3)
    assert float(pct) == pytest.approx(60.0, abs=0.5)
    assert report.extra["stopped_at_s"] == pytest.approx(1.0, abs=3e-3)


def every_nth_read_stalls(clock, n: int, stall_s: float):
    """The reads of samples n - 1, 2 n - 1, ... take ``stall_s``: each makes the next sample
    start stall_s - 1 ms late (configure's read, the first, never stalls)."""
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] > 1 and (calls["n"] - 1) % n == 0:
            clock.sleep(stall_s)
        return still()

    return read


def test_many_barely_late_samples_lose_little_time_and_are_allowed(tmp_path, clock):
    """Every 3rd sample starts 1.05 periods late: a third of the samples are late (over the
    30 % a count of late samples would allow), but the time lost is 1.05 ms of every 3 + 1.05
    ms, 25.9 %, under 30 %: the run completes."""
    read = every_nth_read_stalls(clock, 3, 0.00205)
    report = make(tmp_path, read, Recorder(), duration_s=1.5, max_overrun_fraction=0.3).run()
    assert report.ok, report.reason
    assert report.overruns == pytest.approx(report.samples / 3, abs=1)
    assert report.overruns > 0.3 * report.samples  # the old count would have stopped it
    lost = report.extra["overrun_lost_s"]
    assert lost == pytest.approx(1.05e-3 * report.overruns, rel=0.01)
    assert lost / 1.5 == pytest.approx(1.05 / 4.05, abs=0.01)


def test_few_very_late_samples_lose_much_time_and_stop_the_run(tmp_path, clock):
    """Two reads stall for 80 ms (within the 200 ms watchdog), at samples 300 and 1100: two
    late samples in 1100 (0.2 % of them), but 2 x 79 ms = 158 ms lost of the 1.26 s since the
    first sample, 12.5 %, over the 10 %: a timing fault at the second stall's next sample."""
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] in (302, 1102):  # configure's read, then samples 0..300 and 0..1100
            clock.sleep(0.08)
        return still()

    report = make(tmp_path, read, Recorder(clock), duration_s=3.0, watchdog_s=0.2).run()
    got = TIMING.fullmatch(report.reason)
    assert got, report.reason
    lost_ms, elapsed_s, pct, limit, late = got.groups()
    assert (lost_ms, elapsed_s, limit, late) == ("158", "1.26", "10", "2")
    assert float(pct) == pytest.approx(100 * 0.158 / 1.26, abs=0.1)
    assert report.overruns == 2 and report.samples == 1101
    assert report.extra["overrun_lost_s"] == pytest.approx(0.158, abs=1e-4)
    assert report.extra["stopped_at_s"] == pytest.approx(1.26, abs=1e-3)


def test_overruns_within_the_fraction_are_allowed_and_past_it_stop(tmp_path, clock):
    """A sample in 20 stalls for 2.5 ms: the next one starts 1.5 ms late, 1.5 of every 21.5 ms
    lost (7.0 %): within the default 10 %, past 4 %."""
    calls = {"n": 0}

    def stalls():
        calls["n"] += 1
        if calls["n"] % 20 == 0:
            clock.sleep(0.0025)
        return still()

    report = make(tmp_path, stalls, Recorder(), duration_s=1.5).run()
    assert report.ok, report.reason
    assert 60 <= report.overruns <= 75
    assert report.extra["overrun_lost_s"] / 1.5 == pytest.approx(1.5 / 21.5, abs=0.002)
    calls["n"] = 0
    report = make(tmp_path, stalls, Recorder(), duration_s=1.5, max_overrun_fraction=0.04).run()
    got = TIMING.fullmatch(report.reason)
    assert got and got.group(4) == "4", report.reason
    assert float(got.group(3)) == pytest.approx(100 * 1.5 / 21.5, abs=0.2)
    assert report.extra["stopped_at_s"] == pytest.approx(1.0, abs=0.05)


def test_the_watchdog_stops_a_watchdog_period_after_the_last_good_reading(tmp_path, clock):
    calls = {"n": 0, "t_last": None}

    def read():
        calls["n"] += 1
        if calls["n"] > 50:  # the warm-up read and 49 samples
            raise TimeoutError("no reply")
        calls["t_last"] = clock.t
        return still()

    out = Recorder(clock)
    report = make(tmp_path, read, out, duration_s=1.0, watchdog_s=0.02).run()
    assert report.reason == "sensor watchdog: no reading for 21 ms (limit 20 ms; no reply)"
    assert report.samples == 49 and rows_of(tmp_path).shape[0] == 49
    assert out.t_stop - calls["t_last"] == pytest.approx(0.021, abs=1e-4)
    assert out.events == ["send"] * 49 + ["slack_and_off"]


def test_a_late_reading_counts_as_a_missing_one(tmp_path, clock):
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 30:
            clock.sleep(0.03)  # a reply that comes, but 30 ms late
        return still()

    report = make(tmp_path, read, Recorder(), duration_s=1.0, watchdog_s=0.02).run()
    assert report.reason == (
        "sensor watchdog: 31 ms between readings (limit 20 ms): a late reply or a stalled loop"
    )
    assert report.samples == 28


def test_a_stall_moves_the_schedule_and_the_run_still_ends_on_the_wall_clock(tmp_path, clock):
    """A read of sample 9 that takes 10.3 ms: sample 10 starts 9.3 ms late (one overrun), the
    schedule moves by that much, and the loop stops at the first sample due within half a
    period of the 100 ms end: k T + 9.3 ms >= 99.5 ms, k = 91, so samples 0..90 ran."""
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 11:  # configure's read, then samples 0..9
            clock.sleep(0.0103)
        return still()

    report = make(tmp_path, read, Recorder(), duration_s=0.1, watchdog_s=0.02).run()
    assert report.ok and report.overruns == 1
    assert report.samples == 91
    assert report.period_max_ms == pytest.approx(10.3, abs=0.05)  # sample 9 to sample 10


def test_the_first_period_is_not_a_period(tmp_path, clock):
    """Two samples: one period between them (1 ms), not the time from configure to the first."""
    report = make(tmp_path, still, Recorder(), duration_s=0.002).run()
    assert report.samples == 2
    assert report.period_p50_ms == pytest.approx(1.0, abs=0.01)
    assert report.period_p50_ms == report.period_max_ms


def test_an_excitation_reference_replaces_the_controllers_pulses(tmp_path, clock):
    seen = []

    def ref(t):
        seen.append(t)
        return np.array([1500.0 + 1e3 * t, 1400.0])

    out = Recorder()
    r = Runner(
        PARAMS,
        ["a", "b"],
        AngleReader(still),
        lambda sig: np.array([1500.0, 1500.0]) + sig.tau[:2],
        out,
        tmp_path,
        RunOptions(duration_s=0.01, command_rate_hz=500.0),
        reference=ref,
    )
    report = r.run()
    assert report.extra["step_path"] == "python (an excitation reference)"
    # on the wall clock from the first sample: 0, 2, 4, 6, 8 ms
    np.testing.assert_allclose(seen, [0.0, 0.002, 0.004, 0.006, 0.008], atol=5e-5)
    np.testing.assert_allclose([p[0] for p in out.sent], 1500.0 + 1e3 * np.array(seen))
    assert all(p[1] == 1400.0 for p in out.sent)


class Realising(Recorder):
    """An output with the hardware file's realisation and, maybe, a compiled step."""

    def __init__(self, compiled_step=None) -> None:
        super().__init__()
        self.arms = []
        if compiled_step is not None:
            self.compiled_step = compiled_step

    def realisation_pulses(self, sig, arms):
        self.arms.append(arms)
        return np.array([1500.0, 1500.0]) + sig.tau[:2]


def test_an_output_without_a_realisation_of_its_own_stops_the_run_before_a_sample(tmp_path, clock):
    # The protocol's default: a recorder has no hardware file to turn a sample into pulses.
    r = Runner(
        PARAMS, ["a", "b"], AngleReader(still), None, Recorder(), tmp_path, RunOptions(0.005)
    )
    report = r.run()
    assert not report.ok and report.samples == 0
    assert report.reason == "TypeError: Recorder has no realisation of its own: give to_pulses"


def test_the_outputs_realisation_runs_with_the_muscles_moment_arms(tmp_path, clock):
    out = Realising()
    r = Runner(
        PARAMS, ["a", "b"], AngleReader(still), None, out, tmp_path, RunOptions(duration_s=0.005)
    )
    report = r.run()
    assert report.extra["step_path"] == "python (no compiled step for this output)"
    want = np.array(PARAMS.muscles.moment_arms_m, dtype=float)
    assert all(np.array_equal(a, want) and a.dtype == np.float64 for a in out.arms)
    assert len(out.sent) == 5

    def no_encoding(*args):
        raise ValueError("no compiled encoding for this bus")

    out = Realising(no_encoding)
    r = Runner(
        PARAMS, ["a", "b"], AngleReader(still), None, out, tmp_path, RunOptions(duration_s=0.005)
    )
    assert r.run().extra["step_path"] == "python (no compiled encoding for this bus)"
    calls = []

    def wrong_type(*args):
        calls.append(args)
        raise TypeError("not a frame encoder")

    out = Realising(wrong_type)
    opts = RunOptions(duration_s=0.005, max_step_us=7.0, start_ramp_s=0.004)
    r = Runner(PARAMS, ["a", "b"], AngleReader(still), None, out, tmp_path, opts)
    assert r.run().extra["step_path"] == "python (not a frame encoder)"
    ((cfg, arms, start, step, ramp, limits, n_columns),) = calls
    np.testing.assert_array_equal(arms, want)
    np.testing.assert_array_equal(start, [1500.0, 1500.0])  # no posture: the first command
    assert (step, ramp, limits, n_columns) == (7.0, 4, None, len(r.columns))
    assert cfg.period == 1e-3


def test_a_failed_first_reading_is_a_start_fault(tmp_path, clock):
    def read():
        raise TimeoutError("silent")

    out = Recorder()
    report = make(tmp_path, read, out).run()
    assert report.reason == "sensor watchdog: no reading at start (silent)"
    assert report.samples == 0 and out.events == ["slack_and_off"]
    assert "stopped_at_s" not in report.extra
    assert report.clamped_pulses == 0 and report.step_limited_pulses == 0  # no shaper yet
    assert report.extra["step_path"] == "python"  # configure never got to choose
    assert math.isnan(report.period_p50_ms) and math.isnan(report.period_max_ms)
    assert math.isnan(report.step_p99_us)
    assert json.loads((tmp_path / "timing.json").read_text())["period_max_ms"] is None


def test_a_command_every_nth_sample(tmp_path, clock):
    out = Recorder()
    report = make(tmp_path, still, out, duration_s=0.1, command_rate_hz=250.0).run()
    assert report.samples == 100 and len(out.sent) == 25
    rows = rows_of(tmp_path)
    i = header_of(tmp_path).index("pulse_s0")
    sent_at = rows[:, -3]
    # the command's pulse is held in the log until the next command, and so is its time
    for k in range(100):
        np.testing.assert_array_equal(rows[k, i : i + 2], out.sent[k // 4])
        assert sent_at[k] == sent_at[4 * (k // 4)]
    assert len(set(sent_at)) == 25
    assert np.all((rows[:, -1] > 0) & (rows[:, -1] < 1e-4))  # every sample's step time


def test_a_stop_request_ends_the_run_at_the_next_sample(tmp_path, clock):
    calls = {"n": 0}
    out = Recorder()

    def read():
        calls["n"] += 1
        if calls["n"] == 10:
            r.request_stop("first")
            r.request_stop("second")  # only the first reason is kept
        return still()

    r = make(tmp_path, read, out, duration_s=1.0)
    report = r.run()
    assert report.reason == "first" and report.samples == 9


def test_signals_ask_for_a_stop_and_the_old_handlers_come_back(tmp_path, clock):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 5:
            signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        if calls["n"] == 6:
            signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
        return still()

    report = make(tmp_path, read, Recorder(), duration_s=1.0).run()
    assert report.reason == "terminated (SIGTERM)"
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    calls["n"] = 5
    report = make(tmp_path, read, Recorder(), duration_s=1.0).run()
    assert report.reason == "interrupted (Ctrl-C)"


def test_the_joint_limit_names_the_joint_and_its_angle(tmp_path, clock):
    def read():
        return np.radians([0.0, -30.5, 31.0]), np.zeros(3)

    report = make(tmp_path, read, Recorder(), joint_limit_deg=30.0).run()
    assert report.reason == "joint limit: knee at -30.5 deg (limit 30)"
    report = make(tmp_path, lambda: (np.radians([0, 0, 30.0]), np.zeros(3)), Recorder()).run()
    assert report.ok  # at the limit is inside it
    at_and_past = np.radians([30.0, 0.0, -31.0])  # the ankle at the limit, the hip past it
    report = make(tmp_path, lambda: (at_and_past.copy(), np.zeros(3)), Recorder()).run()
    assert report.reason == "joint limit: hip at -31.0 deg (limit 30)"


def test_clamped_pulses_count_targets_at_or_beyond_a_limit(tmp_path, clock):
    lo, hi = np.array([1000.0, 1000.0, 1000.0]), np.array([2000.0, 2000.0, 2000.0])
    r = Runner(
        PARAMS,
        ["a", "b", "c"],
        AngleReader(still),
        lambda sig: np.array([1000.0, 1500.0, 2000.0]),
        Recorder(),
        tmp_path,
        RunOptions(duration_s=0.01),
        pulse_limits_us=(lo, hi),
    )
    report = r.run()
    assert report.clamped_pulses == 20  # 10 commands x 2 servos at a limit
    rows = rows_of(tmp_path)
    assert np.all(rows[:, -5] == 2)


def test_the_step_limit_and_the_ramp_are_counted(tmp_path, clock):
    out = Recorder()
    r = Runner(
        PARAMS,
        ["a"],
        AngleReader(still),
        lambda sig: np.array([1600.0]),
        out,
        tmp_path,
        RunOptions(duration_s=0.01, watchdog_s=0.05, max_step_us=30.0),
        posture_pulses=lambda q: np.array([1500.0]),
    )
    report = r.run()
    assert [p[0] for p in out.sent[:5]] == [1530.0, 1560.0, 1590.0, 1600.0, 1600.0]
    assert report.step_limited_pulses == 3
    assert list(rows_of(tmp_path)[:5, -4]) == [1, 1, 1, 0, 0]
    out = Recorder()
    r = Runner(
        PARAMS,
        ["a"],
        AngleReader(still),
        lambda sig: np.array([1600.0]),
        out,
        tmp_path / "ramp",
        RunOptions(duration_s=0.01, watchdog_s=0.05, start_ramp_s=0.004, command_rate_hz=500),
        posture_pulses=lambda q: np.array([1500.0]),
    )
    (tmp_path / "ramp").mkdir()
    r.run()
    # 4 ms at 500 Hz: a ramp of 2 commands, then the target
    assert [p[0] for p in out.sent] == [1550.0, 1600.0, 1600.0, 1600.0, 1600.0]


def test_a_serial_error_stops_the_run_and_the_rows_logged_stay(tmp_path, clock):
    out = Recorder(fail_after=30)
    report = make(tmp_path, still, out, duration_s=1.0).run()
    assert report.reason == "serial error: [Errno 5] Input/output error"
    assert report.samples == 30 and rows_of(tmp_path).shape[0] == 30
    assert out.events[-1] == "slack_and_off"


def test_the_log_is_written_every_flush_every_rows(tmp_path, clock):
    calls = {"n": 0, "lines": []}

    def read():
        calls["n"] += 1
        calls["lines"].append(len((tmp_path / "trajectory.csv").read_text().splitlines()))
        return still()

    make(tmp_path, read, Recorder(), duration_s=0.03, flush_every=10).run()
    # before sample k's read: the header and the rows of the whole blocks of 10 before it
    lines = calls["lines"][1:]  # (the first is configure's)
    assert lines == [1 + 10 * (k // 10) for k in range(30)]


def test_what_the_stop_says_is_added_to_the_reason(tmp_path, clock):
    report = make(tmp_path, still, Recorder(note="servo 3 did not answer"), duration_s=0.01).run()
    assert report.reason == "completed; servo 3 did not answer" and not report.ok
    gone = Recorder(raises=OSError(19, "No such device"))
    report = make(tmp_path, still, gone, duration_s=0.01).run()
    assert report.reason == (
        "completed; servos could not be sent to slack (serial error: [Errno 19] No such device)"
    )


def test_a_timing_json_that_cannot_be_written_is_said(tmp_path, clock):
    (tmp_path / "timing.json").mkdir()  # a folder where the file goes
    report = make(tmp_path, still, Recorder(), duration_s=0.01).run()
    assert report.reason == (
        f"completed; timing.json not written ({tmp_path / 'timing.json'}: cannot write (Is a "
        "directory))"
    )


def test_the_safe_stop_runs_once(tmp_path, clock):
    out = Recorder(note="held")
    r = make(tmp_path, still, out, duration_s=0.01)
    report = r.run()
    assert report.reason == "completed; held" and r.state == "stopped"
    assert r.safe_stop("again") == "completed; held" == r.deactivate("and again")
    assert out.events.count("slack_and_off") == 1


def test_activate_only_from_inactive(tmp_path, clock):
    r = make(tmp_path, still, Recorder(), duration_s=0.01)
    with pytest.raises(RuntimeError, match=r"^activate: the runner is unconfigured, not inactive$"):
        r.activate()
    r.configure()
    assert r.state == "inactive"
    r.activate()
    assert r.state == "active"
    with pytest.raises(RuntimeError, match=r"^activate: the runner is active, not inactive$"):
        r.activate()
    r.safe_stop("x")


def test_fault_reason_per_kind_of_exception():
    assert fault_reason(FaultError("joint limit: x")) == "joint limit: x"
    assert fault_reason(ConnectionError("gone")) == "serial error: gone"
    assert fault_reason(KeyboardInterrupt()) == "interrupted (Ctrl-C)"
    assert fault_reason(SystemExit(3)) == "exit requested (3)"
    assert fault_reason(ZeroDivisionError("division by zero")) == (
        "ZeroDivisionError: division by zero"
    )
    import termios

    assert fault_reason(termios.error(5, "I/O")) == "serial error: (5, 'I/O')"


def test_wait_until_sleeps_then_spins_the_last_0_3_ms(clock):
    wait_until(clock.t + 0.01)
    assert clock.sleeps == [pytest.approx(0.01 - 3e-4 - TICK, abs=1e-9)]
    t = clock.t
    wait_until(t - 1.0)  # a deadline past: at once, no sleep
    assert len(clock.sleeps) == 1 and clock.t == t + TICK
    clock.sleeps.clear()
    target = clock.t + 2e-4
    wait_until(target)  # under the spin margin: no sleep at all
    assert clock.sleeps == [] and target <= clock.t < target + 2 * TICK


def test_the_collector_is_frozen_for_the_loop_and_off_with_realtime(tmp_path, clock):
    seen = []

    def read():
        seen.append(gc.isenabled())
        return still()

    was = gc.isenabled()
    gc.enable()
    try:
        make(tmp_path, read, Recorder(), duration_s=0.005).run()
        assert clock.gc.calls == ["collect", "freeze", "unfreeze"] and all(seen)
        assert gc.isenabled()
        seen.clear()
        make(tmp_path, read, Recorder(), duration_s=0.005, realtime=True).run()
        assert seen == [True] + [False] * 5  # configure's read, then the loop's
        assert gc.isenabled()  # back on after the run
        gc.disable()
        make(tmp_path, read, Recorder(), duration_s=0.005).run()
        assert not gc.isenabled()  # a collector that was off stays off
    finally:
        (gc.enable if was else gc.disable)()


# --- the joint limit on both paths, the stop, a full disk ------------------------------------

import os  # noqa: E402

from biobalance.config.params import JOINTS  # noqa: E402
from biobalance.hardware import link, safety  # noqa: E402
from biobalance.hardware.config import (  # noqa: E402
    example_path,
    load_hardware,
    validate_hardware,
    with_realisation,
)


class BytePort(SerialPort):
    """A serial port that keeps every write (no replies)."""

    timeout = 0.0

    def __init__(self) -> None:
        self.writes: list[bytes] = []

    def write(self, data) -> int:
        self.writes.append(bytes(data))
        return len(data)

    def read(self, n: int = 1) -> bytes:
        return b""


def ramp(joint: int, sign: float, deg_per_sample: float = 0.1):
    """A reading that walks one joint away from zero, ``deg_per_sample`` a call."""
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        q = np.zeros(3)
        q[joint] = sign * math.radians(deg_per_sample * calls["n"])
        return q, np.zeros(3)

    return read


def servo_link_runner(tmp_path, hw, read, compiled=True, port=None, **opts):
    port = BytePort() if port is None else port
    r = Runner(
        PARAMS,
        [s.name for s in hw.servos],
        AngleReader(read),
        None,  # the hardware file's realisation
        link.ServoLink(hw, port, settle_s=0.0),
        tmp_path,
        RunOptions(**{"duration_s": 1.0, "watchdog_s": 0.05, "compiled": compiled, **opts}),
        posture_pulses=lambda q: safety.posture_pulses(hw, q),
        pulse_limits_us=(
            np.array([s.min_us for s in hw.servos]),
            np.array([s.max_us for s in hw.servos]),
        ),
    )
    return r, port


@pytest.mark.parametrize("compiled", [False, True], ids=["python", "compiled"])
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["positive", "negative"])
@pytest.mark.parametrize("joint", [0, 1, 2], ids=list(JOINTS))
def test_each_joint_stops_at_the_limit_either_way_on_either_path(
    tmp_path, clock, joint, sign, compiled
):
    """0.1 deg a reading: the 300th reading (the 299th sample, after configure's) is at
    30.0 deg, inside; the 301st, 30.1 deg, is past the limit and stops the run unlogged."""
    hw = load_hardware(example_path("maestro"))
    r, _ = servo_link_runner(tmp_path, hw, ramp(joint, sign), compiled=compiled)
    report = r.run()
    assert report.extra["step_path"].startswith("compiled" if compiled else "python (")
    s = "+" if sign > 0 else "-"
    assert report.reason == f"joint limit: {JOINTS[joint]} at {s}30.1 deg (limit 30)"
    assert report.samples == 299
    q = np.degrees(rows_of(tmp_path)[:, 1:4])
    np.testing.assert_allclose(q[-1, joint], sign * 30.0, atol=1e-6)


@pytest.mark.parametrize("example", ["maestro", "pololu-ssc"])
def test_the_compiled_step_sends_and_logs_what_the_python_path_does(tmp_path, clock, example):
    """Byte for byte and row for row; on the 8-servo controllers the first command carries
    the driver's Set Parameters "on" (not the steady frame)."""
    for realisation in ("equilibrium", "torque"):
        hw = with_realisation(load_hardware(example_path(example)), realisation)
        got = {}
        for compiled in (True, False):

            def read(calls={"n": 0}):  # noqa: B006 (one counter per run)
                calls["n"] += 1
                t = 1e-3 * calls["n"]
                q = np.radians(8.0) * np.sin(2 * np.pi * np.array([2.0, 3.0, 5.0]) * t)
                return q, 10.0 * q

            where = tmp_path / f"{realisation}-{compiled}"
            r, port = servo_link_runner(
                where,
                hw,
                read,
                compiled,
                duration_s=0.2,
                command_rate_hz=250.0,
                max_step_us=20.0,
                start_ramp_s=0.02,
            )
            where.mkdir()
            report = r.run()
            assert report.ok, report.reason
            rows = rows_of(where)
            got[compiled] = (port.writes, rows[:, :-3], report)
            # each command's write time after its sample's start, the step time small
            commands = rows[::4]
            assert np.all(commands[:, -3] >= commands[:, 0])
            assert np.all(commands[:, -3] < commands[:, 0] + 5e-4)
            assert np.all((rows[:, -1] > 0) & (rows[:, -1] < 1e-4))
            assert 0 < report.step_p50_us <= report.step_p99_us < 100
        (w1, rows1, r1), (w0, rows0, r0) = got[True], got[False]
        assert r1.extra["step_path"] == "compiled"
        assert r0.extra["step_path"] == "python (RunOptions.compiled is off)"
        assert r1.samples == r0.samples == 200
        assert w1 == w0 and len(w1) > 50  # 50 commands, then the safe stop's writes
        np.testing.assert_array_equal(rows1, rows0)
        assert r1.step_limited_pulses == r0.step_limited_pulses > 0
        assert r1.clamped_pulses == r0.clamped_pulses


def test_a_fault_at_start_touches_no_servo(tmp_path, clock):
    def no_sensor():
        raise TimeoutError("no reply")

    r, port = servo_link_runner(tmp_path, load_hardware(example_path("maestro")), no_sensor)
    report = r.run()
    assert report.reason == "sensor watchdog: no reading at start (no reply)"
    assert port.writes == []  # never commanded: not powered, not moved, not switched off


def test_a_mini_ssc_stop_says_its_servos_stay_powered(tmp_path, clock):
    data = load_hardware(example_path("pololu-ssc")).model_dump()
    for b in data["boards"]:
        b["protocol"], b["minissc_range_deg"] = "minissc", 90
    mini = validate_hardware(data)
    r, _ = servo_link_runner(tmp_path, mini, still, duration_s=0.01)
    assert r.run().reason.startswith("completed; 20 servos cannot be switched off (Mini SSC mode")


def test_a_second_ctrl_c_during_the_hold_cannot_escape(tmp_path, clock):
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 30:
            os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C, mid-run
        return still()

    class Holding(Recorder):
        def slack_and_off(self):  # the second Ctrl-C, and a SIGTERM, while servos settle
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)
            self.events.append("held")
            return super().slack_and_off()

    out = Holding()
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    report = make(tmp_path, read, out, duration_s=1.0).run()  # no KeyboardInterrupt
    assert report.reason == "interrupted (Ctrl-C)" and report.samples == 29
    assert out.events[-2:] == ["held", "slack_and_off"]
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_a_disk_that_fills_mid_run_stops_safely_with_whole_rows(tmp_path, clock, monkeypatch):
    class FillingLog(run_log.CsvLog):
        flushes = 0

        def flush(self):
            FillingLog.flushes += 1
            if FillingLog.flushes == 3:  # the disk is full from the third write on
                full = os.open("/dev/full", os.O_WRONLY)
                os.dup2(full, self.fd)
                os.close(full)
            super().flush()

    monkeypatch.setattr(runner_mod, "CsvLog", FillingLog)
    out = Recorder()
    report = make(tmp_path, still, out, duration_s=1.0).run()
    assert report.reason == (
        "log: disk full ([Errno 28] No space left on device): 200 rows on disk in "
        "trajectory.csv, 100 lost"
    )
    assert out.events[-1] == "slack_and_off" and len(out.sent) == 300  # servos stopped
    assert rows_of(tmp_path).shape == (200, len(header_of(tmp_path)))  # whole rows only
    assert json.loads((tmp_path / "timing.json").read_text())["reason"] == report.reason


@pytest.mark.parametrize("limit_deg", [10.0, 45.0])
def test_the_limit_is_the_option_given(tmp_path, clock, limit_deg):
    r = make(tmp_path, ramp(1, -1.0), Recorder(), joint_limit_deg=limit_deg, duration_s=1.0)
    report = r.run()
    assert report.reason == f"joint limit: knee at -{limit_deg + 0.1:.1f} deg (limit {limit_deg:g})"
    assert report.samples == round(10 * limit_deg) - 1


def test_a_gap_shorter_than_the_watchdog_is_ridden_through(tmp_path, clock):
    """Readings missing for 20 samples, the watchdog at 50 ms: the run completes, the silent
    samples unlogged, the failed reads retried every sample."""
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if 100 < calls["n"] <= 120:
            raise TimeoutError("no reply")
        return still()

    report = make(tmp_path, read, Recorder(), duration_s=0.3, watchdog_s=0.05).run()
    assert report.ok, report.reason
    assert report.samples == 300 - 20 and calls["n"] == 301


def test_a_non_finite_reading_stops_either_path_with_the_pipelines_own_error(tmp_path, clock):
    hw = load_hardware(example_path("maestro"))
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        q = np.zeros(3)
        if calls["n"] > 20:
            q[1] = np.nan  # a broken potentiometer's reading
        return q, np.zeros(3)

    reasons = {}
    for compiled in (True, False):
        calls["n"] = 0
        where = tmp_path / str(compiled)
        where.mkdir()
        r, _ = servo_link_runner(where, hw, read, compiled=compiled)
        report = r.run()
        reasons[compiled] = report.reason
        # sample 19 reads the NaN; its command is from the filter's state before the update,
        # still finite; sample 20's is not
        assert report.samples == 20 and report.extra["step_path"].startswith(
            "compiled" if compiled else "python"
        )
    assert reasons[True] == reasons[False]
    assert reasons[True].startswith("ValueError: ") and "finite" in reasons[True]


def test_configure_takes_the_outputs_compiled_step(tmp_path, clock):
    hw = load_hardware(example_path("maestro"))
    r, _ = servo_link_runner(tmp_path, hw, still)
    r.configure()
    assert r.step_path == "compiled" and r.fast is not None and r.state == "inactive"
    r.safe_stop("done")
    r, _ = servo_link_runner(tmp_path / "py", hw, still, compiled=False)
    (tmp_path / "py").mkdir()
    r.configure()
    assert r.step_path == "python (RunOptions.compiled is off)" and r.fast is None
    r.safe_stop("done")


def test_a_non_finite_input_the_python_stages_accept_is_still_a_fault(tmp_path, clock):
    hw = load_hardware(example_path("maestro"))
    r, _ = servo_link_runner(tmp_path, hw, lambda: (np.array([0.0, np.nan, 0.0]), np.zeros(3)))
    r.configure()
    seen = []
    r.to_pulses = lambda sig: seen.append(sig.stretch_filt.copy())  # raises nothing
    with pytest.raises(FaultError, match=r"^compiled step: the pipeline's input is not finite$"):
        r.activate()
    assert len(seen) == 1  # asked once, with the sample's signals
    r.safe_stop("done")


def test_the_watchdogs_times_are_said_in_whole_milliseconds(tmp_path, clock):
    """A silence of 20.48 ms is said as 20 ms, a gap of 40.48 ms as 40 ms (rounded, not
    scaled by anything but 1000)."""
    calls = {"n": 0}

    def silent():
        calls["n"] += 1
        if calls["n"] > 10:
            clock.sleep(0.01948)  # each lost reply costs this, after a sample's 1 ms
            raise TimeoutError("no reply")
        return still()

    report = make(tmp_path, silent, Recorder(), duration_s=1.0, watchdog_s=0.02).run()
    assert report.reason == "sensor watchdog: no reading for 20 ms (limit 20 ms; no reply)"
    calls["n"] = 0

    def late():
        calls["n"] += 1
        if calls["n"] == 10:
            clock.sleep(0.03948)  # the reply, late
        return still()

    report = make(tmp_path, late, Recorder(), duration_s=1.0, watchdog_s=0.04).run()
    assert report.reason == (
        "sensor watchdog: 40 ms between readings (limit 40 ms): a late reply or a stalled loop"
    )


def test_lost_time_just_under_the_fraction_is_allowed_and_just_over_it_stops(tmp_path, clock):
    """A stall in every 4th sample's read makes the next sample 1.5 ms late: 1.5 of every
    5.5 ms lost, 27.3 %; a fraction of 0.28 allows it, 0.27 does not ("more than")."""
    read = every_nth_read_stalls(clock, 4, 0.0025)
    report = make(tmp_path, read, Recorder(), duration_s=1.5, max_overrun_fraction=0.28).run()
    assert report.ok, report.reason
    assert report.overruns == report.samples // 4 and report.overruns > 250
    read = every_nth_read_stalls(clock, 4, 0.0025)
    report = make(tmp_path, read, Recorder(), duration_s=1.5, max_overrun_fraction=0.27).run()
    got = TIMING.fullmatch(report.reason)
    assert got and got.group(4) == "27", report.reason
    assert float(got.group(3)) == pytest.approx(100 * 1.5 / 5.5, abs=0.2)


def test_the_stop_latency_is_from_the_fault_to_servos_stopped_and_log_closed(tmp_path, clock):
    class Settling(Recorder):
        def slack_and_off(self):
            clock.sleep(0.5)  # the servos' settle time
            return super().slack_and_off()

    calls = {"n": 0}

    def read():
        calls["n"] += 1
        return np.radians([40.0 if calls["n"] == 20 else 0.0, 0, 0]), np.zeros(3)

    report = make(tmp_path, read, Settling(), duration_s=1.0).run()
    assert report.reason == "joint limit: ankle at +40.0 deg (limit 30)"
    assert report.extra["stop_latency_ms"] == pytest.approx(500.0, abs=0.1)
    assert report.extra["stopped_at_s"] == pytest.approx(0.018, abs=5e-4)  # sample 18


def test_the_timing_report_takes_the_percentiles_of_the_periods_and_steps():
    periods = [1e-3 * i for i in range(1, 102)]  # 1..101 ms
    steps = [1e-6 * i for i in range(201)]  # 0..200 us
    r = runner_mod._report("why", periods, steps, 7)
    assert (r.reason, r.samples, r.overruns) == ("why", 201, 7)
    exact = {"rel": 1e-12}  # milliseconds and microseconds, not a part per million off
    assert r.period_p50_ms == pytest.approx(51.0, **exact)
    assert r.period_p99_ms == pytest.approx(100.0, **exact)
    assert r.period_max_ms == pytest.approx(101.0, **exact)
    assert r.step_p50_us == pytest.approx(100.0, **exact)
    assert r.step_p99_us == pytest.approx(198.0, **exact)


def test_a_log_that_cannot_be_opened_stops_before_any_servo_moves(tmp_path, clock):
    (tmp_path / "a-file").write_text("")
    out = Recorder()
    r = make(tmp_path / "a-file" / "run", still, out)  # a folder inside a file
    report = r.run()
    assert "Not a directory" in report.reason and report.samples == 0
    assert out.events == ["slack_and_off"] and r.state == "stopped"


def test_a_log_that_cannot_take_its_last_rows_is_said_after_the_reason(
    tmp_path, clock, monkeypatch
):
    class FullAtClose(run_log.CsvLog):
        def flush(self):
            full = os.open("/dev/full", os.O_WRONLY)
            os.dup2(full, self.fd)
            os.close(full)
            super().flush()

    monkeypatch.setattr(runner_mod, "CsvLog", FullAtClose)
    report = make(tmp_path, still, Recorder(), duration_s=0.05).run()  # 50 rows, one flush
    assert report.reason == (
        "completed; log: disk full ([Errno 28] No space left on device): 0 rows on disk in "
        "trajectory.csv, 50 lost"
    )


def test_a_stop_asked_for_during_the_stop_returns_at_once(tmp_path, clock):
    class Reentrant(Recorder):
        def slack_and_off(self):
            self.inner = runner.safe_stop("again")  # a signal handler's stop, say
            return super().slack_and_off()

    out = Reentrant()
    runner = make(tmp_path, still, out, duration_s=0.01)
    report = runner.run()
    assert report.reason == "completed" and out.inner == "completed"
    assert out.events.count("slack_and_off") == 1


class AdcLine(SerialPort):
    """The A/D line on the virtual clock: a reply to each request until ``answer`` of them,
    then none; a read with no reply waits the port's read timeout, as pyserial's does."""

    def __init__(self, clock: Clock, answer: int, timeout: float = 0.1) -> None:
        self.clock, self.answer, self.timeout = clock, answer, timeout
        self.requests = 0
        self.waits: list[float] = []
        self._reply = b""

    def write(self, data) -> int:
        self.requests += 1
        if self.requests <= self.answer:
            self._reply = b"11878 11878 11878\n"  # every pot at its zero
        return len(data)

    def read_until(self, end=b"\n", size=None) -> bytes:
        reply, self._reply = self._reply, b""
        if not reply:
            self.waits.append(self.timeout)
            self.clock.sleep(self.timeout)
        return reply

    def reset_input_buffer(self) -> None:
        self._reply = b""


def test_a_lost_a_d_reply_is_seen_at_the_watchdog_not_at_the_line_timeout(tmp_path, clock):
    """The SSC profile's A/D line (its 0.1 s read timeout) answers configure's read and 49
    samples, then nothing. The runner lowers the wait for a reply to its 20 ms watchdog once
    the first reading is in, so the first lost reply waits 20 ms and the watchdog stops the
    run 21 ms after the last good reading (the line's timeout would have made it 100 ms)."""
    hw = load_hardware(example_path("pololu-ssc"))
    line = AdcLine(clock, answer=50)
    read = link.angle_reader(hw, link.AdcPots(hw, line), 1e-3)

    class Limits(Recorder):
        def slack_and_off(self):
            self.timeout = line.timeout
            return super().slack_and_off()

    out = Limits(clock)
    report = make(tmp_path, None, out, reader=read, duration_s=1.0, watchdog_s=0.02).run()
    assert report.reason == (
        "sensor watchdog: no reading for 21 ms (limit 20 ms; A/D line: reply b'' is not 3 readings)"
    )
    assert report.samples == 49 and line.waits == [0.02] and out.timeout == 0.02


def test_the_reply_wait_is_only_ever_lowered():
    hw = load_hardware(example_path("pololu-ssc"))
    for before, after in ((0.1, 0.05), (0.03, 0.03), (None, 0.05)):
        line = AdcLine(Clock(), answer=0, timeout=before)
        link.AdcPots(hw, line).limit_wait_s(0.05)
        assert line.timeout == after


# The limits at their exact values. Clock readings near 100 s are whole multiples of 2**-46 s,
# so a difference of two readings is exact and can equal a limit that is such a multiple too:
# a period of 1/1024 s, a watchdog of 1/32 s, one second. The clock is held at the moment a
# sample is to see (Clock.hold), so every reading up to the next sample's read is that moment.

RATE = 1024.0  # [Hz] a period of exactly 2**-10 s
PERIOD = 1.0 / RATE
WATCHDOG = 1 / 32  # [s] 31.25 ms, exactly
TIMING_1024 = re.compile(TIMING.pattern.replace("1000 Hz", "1024 Hz"))


class HeldReads:
    """Readings that hold the clock: on call n (configure's read is call 1, sample k's call
    k + 2) at ``at[n](self)``, until the next call; the calls in ``fail`` raise TimeoutError.
    ``t_read`` is when the runner took the last good reading (its next clock reading)."""

    def __init__(self, clock, at, fail=()) -> None:
        self.clock, self.at, self.fail = clock, at, set(fail)
        self.n = 0
        self.runner: Runner | None = None
        self.t_read = math.nan

    @property
    def t_origin(self) -> float:
        """The runner's first sample time [s]."""
        return self.runner._stats["t_origin"]

    def __call__(self):
        self.n += 1
        self.clock.run()
        if self.n in self.at:
            self.clock.hold(self.at[self.n](self))
        if self.n in self.fail:
            raise TimeoutError("no reply")
        self.t_read = self.clock.t + self.clock.tick  # what perf_counter says next
        return still()


def bits_later(t: float, n: int) -> float:
    """``t`` [s], ``n`` floating-point steps later."""
    for _ in range(n):
        t = math.nextafter(t, math.inf)
    return t


def exact_run(tmp_path, clock, read: HeldReads, name: str, **opts):
    """One run at 1024 Hz from the clock at 100 s: runs alike read the clock alike."""
    clock.t = 100.0
    clock.run()
    where = tmp_path / name
    where.mkdir()
    read.runner = make(where, read, Recorder(), rate_hz=RATE, **opts)
    return read.runner.run()


def test_the_lost_time_is_judged_from_exactly_one_second_and_only_past_the_fraction(
    tmp_path, clock
):
    """Sample 770's read returns exactly 1 s after the first sample (a 0.248 s stall): sample
    771 starts there, 0.247 s late, the only late sample. Judged at exactly 1 s, its lost
    time is over 10 % of it: a timing fault. Lost time exactly at the fraction is allowed
    (the run completes: "more than"); one bit over it stops the run."""

    def stall():
        return HeldReads(clock, {772: lambda r: r.t_origin + 1.0})

    opts = {"duration_s": 1.5, "watchdog_s": 0.3}
    read = stall()
    report = exact_run(tmp_path, clock, read, "a", **opts)
    assert (read.t_origin + 1.0) - read.t_origin == 1.0  # judged at 1 s to the last bit
    got = TIMING_1024.fullmatch(report.reason)
    assert got, report.reason
    lost_ms, elapsed_s, _, limit, late = got.groups()
    assert (elapsed_s, limit, late) == ("1.00", "10", "1")
    lost = report.extra["overrun_lost_s"]
    assert lost == 1.0 - 771 * PERIOD and lost_ms == "247"
    assert report.overruns == 1 and report.samples == 771
    assert report.extra["stopped_at_s"] == pytest.approx(1.0, abs=1e-5)

    report = exact_run(tmp_path, clock, stall(), "at", max_overrun_fraction=lost, **opts)
    assert report.ok, report.reason
    assert report.overruns == 1 and report.extra["overrun_lost_s"] == lost
    under = math.nextafter(lost, 0.0)
    report = exact_run(tmp_path, clock, stall(), "over", max_overrun_fraction=under, **opts)
    assert TIMING_1024.fullmatch(report.reason), report.reason
    assert report.samples == 771 and report.extra["overrun_lost_s"] == lost


@pytest.mark.parametrize(("later", "overruns"), [(0, 0), (1, 1)])
def test_a_sample_exactly_a_period_late_is_on_time_and_one_bit_later_is_not(
    tmp_path, clock, later, overruns
):
    """Sample 99's read returns at sample 101's deadline: sample 100 starts exactly a period
    late, which is not "over a period": no overrun, the schedule kept. A bit later, it is one
    (the schedule moves on by its lateness)."""
    t = {}

    def at_sample_101(r):
        t["due"] = r.t_origin + 100 * PERIOD  # sample 100's deadline
        return bits_later(r.t_origin + 101 * PERIOD, later)

    read = HeldReads(clock, {101: at_sample_101})
    report = exact_run(tmp_path, clock, read, "run", duration_s=0.2)
    assert report.ok, report.reason
    late = at_sample_101(read) - t["due"]  # sample 100's lateness, as the loop saw it
    assert late == PERIOD if not later else late > PERIOD
    assert report.overruns == overruns
    assert report.extra["overrun_lost_s"] == (late if overruns else 0.0)


@pytest.mark.parametrize("later", [0, 1])
def test_a_reading_exactly_a_watchdog_after_the_last_good_one_is_in_time(tmp_path, clock, later):
    """Sample 50's reading comes 31.25 ms (the watchdog, exactly) after sample 49's: in time,
    the run completes. A bit later, it is a late reply: the watchdog stops the run there."""
    read = HeldReads(clock, {52: lambda r: bits_later(r.t_read + WATCHDOG, later)})
    report = exact_run(tmp_path, clock, read, "run", duration_s=0.2, watchdog_s=WATCHDOG)
    if not later:
        assert report.ok, report.reason
        return
    assert report.reason == (
        "sensor watchdog: 31 ms between readings (limit 31.25 ms): a late reply or a stalled loop"
    )
    assert report.samples == 50


@pytest.mark.parametrize("later", [0, 1])
def test_a_silence_of_exactly_the_watchdog_is_ridden_through(tmp_path, clock, later):
    """Sample 50's read fails 31.25 ms (the watchdog, exactly) after sample 49's good reading:
    not yet blind for longer than the watchdog, the run goes on, and sample 51's reading, a
    clock tick later still, is a late reply. A bit later, the failed read itself stops it."""
    read = HeldReads(clock, {52: lambda r: bits_later(r.t_read + WATCHDOG, later)}, fail={52})
    report = exact_run(tmp_path, clock, read, "run", duration_s=0.2, watchdog_s=WATCHDOG)
    assert report.samples == 50
    if not later:
        assert report.reason == (
            "sensor watchdog: 31 ms between readings (limit 31.25 ms): a late reply or a "
            "stalled loop"
        )
        assert read.n == 53  # sample 51 read
    else:
        assert report.reason == "sensor watchdog: no reading for 31 ms (limit 31.25 ms; no reply)"
        assert read.n == 52


@pytest.mark.parametrize(("beyond", "samples"), [(0.0, 11), (2.0**-46, 12)])
def test_a_sample_due_exactly_half_a_period_before_the_end_is_not_run(
    tmp_path, clock, beyond, samples
):
    """A run of 11.5 periods: sample 11 is due exactly half a period before its end, so samples
    0-10 run. An end a clock bit later (2**-46 s, near 100 s) lets sample 11 in."""
    read = HeldReads(clock, {})
    report = exact_run(tmp_path, clock, read, "run", duration_s=11.5 * PERIOD + beyond)
    assert report.ok, report.reason
    assert report.samples == samples and report.overruns == 0


class Waiting(Recorder):
    """An output whose safe stop waited for its servos (ServoLink's ``waited_s``)."""

    waited_s = 0.375


def test_the_safe_stops_wait_is_in_the_report_and_timing_json(tmp_path, clock):
    report = make(tmp_path, still, Waiting(), duration_s=0.01).run()
    assert report.ok, report.reason
    assert report.extra["slack_wait_s"] == 0.375
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["extra"]["slack_wait_s"] == 0.375


class EmulatedMaestroLine(SerialPort):
    """The emulated Maestro (``emulator.handler.LineHandler``) in process: what is written is
    obeyed at once, its replies wait to be read."""

    timeout = 0.0

    def __init__(self, hw) -> None:
        from test_emulator_maestro import FakeRobot

        from biobalance.hardware.emulator.handler import LineHandler

        self.handler = LineHandler(hw, FakeRobot(len(hw.servos)))
        self.replies = bytearray()

    def write(self, data) -> int:
        self.replies += self.handler.feed(bytes(data))
        return len(data)

    def read(self, n: int = 1) -> bytes:
        out = bytes(self.replies[:n])
        del self.replies[:n]
        return out


def emulated_maestro_run(tmp_path, noise_at_read=None, **opts):
    """A 1 s run at 1000 Hz on the in-process emulated Maestro, idle past its serial timeout
    before the run; ``noise_at_read``: a byte of line noise (a stray data byte, a protocol
    error [MAESTRO 4.e]) on the line at that reading (configure's is the first)."""
    hw = load_hardware(example_path("maestro"))
    port = EmulatedMaestroLine(hw)
    port.handler.maestro.tick(2 * hw.boards[0].serial_timeout_s)  # idle past its timeout
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == noise_at_read:
            port.handler.feed(b"\x55")  # noise on the line: a data byte with no command
        return np.zeros(3), np.zeros(3)

    r, _ = servo_link_runner(tmp_path, hw, read, port=port, command_rate_hz=250.0, **opts)
    report = r.run()
    assert report.extra["device_errors_at_start"] == ["serial_timeout"]  # read and cleared
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["reason"] == report.reason
    for key in ("device_errors_at_start", "device_errors", "device_checks", "device_errors_in_run"):
        assert timing["extra"][key] == report.extra[key]
    assert port.handler.error_bits == 0  # the read after the stop cleared it
    assert not port.handler.robot.powered.any()  # the stop switched every servo off
    return report


def test_a_clean_run_reads_the_register_every_tenth_of_a_second(tmp_path, clock):
    """The Maestro's error register [MAESTRO 5.e "Get Errors"] is read before the run, every
    ``device_check_s`` (0.1 s: samples 99, 199, ..., 999 of 1000) and after the stop; an idle
    Maestro's serial timeout is read, and cleared, before the first command."""
    report = emulated_maestro_run(tmp_path)
    assert report.ok, report.reason
    assert report.samples == 1000
    assert report.extra["device_errors"] == [] and report.extra["device_checks"] == 10
    assert report.extra["device_errors_in_run"] == []


def test_line_noise_mid_run_stops_the_run_at_the_next_read_of_the_register(tmp_path, clock):
    """Noise at sample 38's reading: the Maestro flags a protocol error (and sends its servos
    home [MAESTRO 4.e]); the read at sample 99, 0.099 s into the run, finds it and stops the
    run there, with the servos off."""
    report = emulated_maestro_run(tmp_path, noise_at_read=40)
    assert report.reason == "the servo controller reported serial_protocol at 0.099 s"
    assert not report.ok and report.samples == 100
    assert report.extra["device_checks"] == 1 and report.extra["device_errors"] == []
    assert report.extra["device_errors_in_run"] == ["serial_protocol"]  # cleared by that read


def test_without_reads_during_the_run_the_same_noise_is_only_named_after_the_stop(tmp_path, clock):
    """The counterfactual: ``device_check_s = 0`` reads the register before the run and after
    the stop only, so the same noise leaves the run going to its end and is named then."""
    report = emulated_maestro_run(tmp_path, noise_at_read=40, device_check_s=0.0)
    assert report.reason == "completed; the servo controller reported serial_protocol"
    assert not report.ok and report.samples == 1000
    assert report.extra["device_checks"] == 0 and report.extra["device_errors_in_run"] == []
    assert report.extra["device_errors"] == ["serial_protocol"]


@pytest.mark.parametrize(("check_s", "timeout_s"), [(0.1, 0.05), (0.0, 0.1)])
def test_the_servo_lines_wait_is_the_watchdog_where_the_register_is_read_in_the_run(
    tmp_path, clock, check_s, timeout_s
):
    """The potentiometers may be on another line, whose wait the watchdog (50 ms) already
    limits: the servo line's own 0.1 s timeout is lowered to it where the register is read
    during the run, so a lost reply there is seen as soon as a lost sensor reply is; without
    those reads it is left alone."""
    hw = load_hardware(example_path("maestro"))
    port = EmulatedMaestroLine(hw)
    port.timeout = 0.1
    r, _ = servo_link_runner(tmp_path, hw, still, port=port, device_check_s=check_s)
    assert r.run().ok
    assert port.timeout == timeout_s


class ErrorsRecorder(Recorder):
    """An output whose error register holds ``reads`` in turn, the first before the run and
    the last after the stop (an exception is raised); the reads in between hold ``during``
    (empty by default) in turn."""

    def __init__(self, reads, during=()) -> None:
        super().__init__()
        self.reads, self.during = list(reads), list(during)

    def device_errors(self):
        mid_run = bool(self.events) and "slack_and_off" not in self.events
        if mid_run:
            self.events.append("device_check")
            got = self.during.pop(0) if self.during else []
        else:
            got = self.reads.pop(0)
            self.events.append("device_errors")
        if isinstance(got, BaseException):
            raise got
        return got


def test_every_error_the_register_names_is_in_the_reason_and_the_read_comes_last(tmp_path, clock):
    out = ErrorsRecorder([["serial_timeout"], ["serial_protocol", "serial_crc"]])
    report = make(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out).run()
    assert report.reason == ("completed; the servo controller reported serial_protocol, serial_crc")
    assert out.events[0] == "device_errors" and out.events[-2:] == [
        "slack_and_off",
        "device_errors",
    ]  # cleared before the first command; read again once the servos are off
    assert report.extra["device_errors_at_start"] == ["serial_timeout"]
    assert report.extra["device_errors"] == ["serial_protocol", "serial_crc"]
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["reason"] == report.reason
    assert timing["extra"]["device_errors"] == ["serial_protocol", "serial_crc"]


def test_a_register_that_cannot_be_read_is_said_and_is_no_fault(tmp_path, clock):
    """A line that carries no replies (the pots on another line): not read, and the run
    completes."""
    out = ErrorsRecorder([OSError(5, "Input/output error"), TimeoutError("no reply")])
    report = make(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out).run()
    assert report.ok, report.reason
    assert report.extra["device_errors_at_start"] == (
        "not read (serial error: [Errno 5] Input/output error)"
    )
    assert report.extra["device_errors"] == "not read (serial error: no reply)"
    assert "device_check" not in out.events and report.extra["device_checks"] == 0


def test_errors_read_during_the_run_stop_it_where_they_are_read(tmp_path, clock):
    """The second read during the run (sample 199) names two errors: the run stops there,
    each named, and the read after the stop (empty) adds nothing."""
    out = ErrorsRecorder([[], []], during=[[], ["serial_crc", "serial_protocol"]])
    report = make(tmp_path, still, out, duration_s=0.5).run()
    assert report.reason == "the servo controller reported serial_crc, serial_protocol at 0.199 s"
    assert report.samples == 200 and report.extra["device_checks"] == 2
    assert report.extra["device_errors_in_run"] == ["serial_crc", "serial_protocol"]
    assert out.events.count("device_check") == 2
    assert out.events[-2:] == ["slack_and_off", "device_errors"]


@pytest.mark.parametrize(("check_s", "checks"), [(1e-3, 50), (2e-3, 25), (0.0251, 2)])
def test_the_register_is_read_every_whole_number_of_samples_nearest_the_option(
    tmp_path, clock, check_s, checks
):
    """50 samples at 1000 Hz: every sample (1 ms), every other (2 ms), every 25th (25.1 ms
    rounds to 25 samples: samples 24 and 49)."""
    out = ErrorsRecorder([[], []])
    report = make(tmp_path, still, out, duration_s=0.05, device_check_s=check_s).run()
    assert report.ok, report.reason
    assert report.samples == 50 and report.extra["device_checks"] == checks
    assert out.events.count("device_check") == checks


def test_a_register_that_stops_answering_during_the_run_is_a_line_fault(tmp_path, clock):
    """It answered before the run: a read during the run that gets no reply (within the
    watchdog: the line's wait is lowered to it) is a fault of the line and stops the run,
    stricter than a lost sensor reply, which the watchdog tolerates for its length."""
    out = ErrorsRecorder([[], []], during=[TimeoutError("no reply")])
    report = make(tmp_path, still, out, duration_s=0.5).run()
    assert report.reason == "serial error: no reply"
    assert report.samples == 100 and out.events[-2:] == ["slack_and_off", "device_errors"]


def test_a_maestro_on_a_line_with_no_replies_is_not_read_and_completes(tmp_path, clock):
    hw = load_hardware(example_path("maestro"))
    r, _ = servo_link_runner(tmp_path, hw, lambda: (np.zeros(3), np.zeros(3)))
    report = r.run()
    assert report.ok, report.reason
    for key in ("device_errors_at_start", "device_errors"):
        said = report.extra[key]
        assert said.startswith("not read (serial error: Get Errors: expected a 2-byte reply")
    assert report.extra["device_checks"] == 0  # not read during the run either


def test_an_output_with_no_register_records_none(tmp_path, clock):
    report = make(tmp_path, lambda: (np.zeros(3), np.zeros(3)), Recorder()).run()
    assert report.ok and "device_errors" not in report.extra
    assert "device_errors_at_start" not in report.extra


def test_a_ctrl_c_during_the_read_after_the_stop_is_only_recorded(tmp_path, clock):
    """The read after the stop runs with the run's signal handlers still installed: a Ctrl-C
    that comes during it is recorded, never raised, and timing.json is written."""

    class CtrlCDuringTheLastRead(ErrorsRecorder):
        def device_errors(self):
            got = super().device_errors()
            if not self.reads:  # the read after the stop
                signal.raise_signal(signal.SIGINT)
            return got

    out = CtrlCDuringTheLastRead([[], ["serial_protocol"]])
    report = make(tmp_path, lambda: (np.zeros(3), np.zeros(3)), out).run()
    assert report.reason == "completed; the servo controller reported serial_protocol"
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["reason"] == report.reason


def test_the_stop_latency_ends_at_the_closed_log_not_after_the_last_read(tmp_path, clock):
    """The read after the stop may wait for a line's timeout: it is not counted in the
    stop's latency (from the loop noticing to servos off and log closed)."""

    class SlowLastRead(ErrorsRecorder):
        def device_errors(self):
            got = super().device_errors()
            if not self.reads:
                clock.sleep(0.5)  # a reply that comes at the line's timeout
            return got

    report = make(tmp_path, lambda: (np.zeros(3), np.zeros(3)), SlowLastRead([[], []])).run()
    assert report.ok, report.reason
    assert 0 < report.extra["stop_latency_ms"] < 1.0  # virtual time: a few readings' ticks
