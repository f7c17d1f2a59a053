"""The runner's safety layers (docs/servo-pipeline.md, "Safety layers"), in-process and fast:
bumpless start, step limit, clamp counting, the lifecycle and its one safe stop (idempotent,
under a second signal), commanded-only stops, a full disk, the device-side watchdog check,
and the serial budget that the example files' comments state.

Expected numbers are worked out by hand from the equations in docs/servo-pipeline.md, not taken
from the code.
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import signal
import subprocess
import sys

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.hardware import runner as runner_mod
from biobalance.hardware import safety
from biobalance.hardware.budget import budget
from biobalance.hardware.bus import DEVICE_CHECK_S, NullPort
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.link import ServoLink
from biobalance.hardware.run_options import ServoOutput
from biobalance.hardware.runner import AngleReader, CsvLog, Runner, RunOptions

MAESTRO = example_path("maestro")
SSC = example_path("pololu-ssc")


class Recorder(ServoOutput):
    """A servo output that records what it is asked to do."""

    def __init__(self, on_slack=None) -> None:
        self.sent: list[np.ndarray] = []
        self.events: list[str] = []
        self.on_slack = on_slack

    def send(self, pulses: np.ndarray) -> None:
        self.sent.append(pulses.copy())
        self.events.append("send")

    def slack_and_off(self):
        self.events.append("slack_and_off")
        if self.on_slack is not None:
            self.on_slack()
        self.events.append("off")
        return None


def upright():
    return np.zeros(3), np.zeros(3)


def make(tmp_path, out, target=1900.0, read=upright, posture=1500.0, limits=None, **opts):
    options = RunOptions(**{"duration_s": 0.2, "watchdog_s": 0.5, **opts})
    return Runner(
        load_params(),
        ["a", "b"],
        AngleReader(read),
        lambda sig: np.full(2, target),
        out,
        tmp_path,
        options,
        posture_pulses=lambda q: np.full(2, posture),
        pulse_limits_us=limits,
    )


def log(tmp_path):
    path = tmp_path / "trajectory.csv"
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


# --- bumpless start and step limit ------------------------------------------------------------


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_bumpless_start_ramps_from_the_posture_and_never_jumps(tmp_path):
    out = Recorder()
    # Up to 500 samples (0.5 s of wall time: fewer where the machine stalls), a command
    # every 4 (250 Hz), ramp 0.1 s = 25 commands, step limit 10 us.
    r = make(
        tmp_path, out, command_rate_hz=250.0, max_step_us=10.0, start_ramp_s=0.1, duration_s=0.5
    ).run()
    assert r.ok
    sent = np.array(out.sent)[:, 0]
    assert len(sent) == (r.samples + 3) // 4 >= 50
    # Hand arithmetic: ramp r_k = 1500 + 400 (k+1)/25, i.e. 16 us a command, capped at 10 us:
    # p_k = 1500 + 10 (k+1) until 1900 is reached (k = 39).
    want = np.minimum(1500 + 10 * np.arange(1, len(sent) + 1), 1900.0)
    np.testing.assert_allclose(sent, want)
    assert np.abs(np.diff(np.r_[1500.0, sent])).max() <= 10.0 + 1e-9
    # 39 commands held back x 2 servos; the log's column says the same per command.
    assert r.step_limited_pulses == 2 * 39
    header, rows = log(tmp_path)
    held = rows[:, header.index("pulses_step_limited")]
    assert held[::4].sum() == 2 * 39
    assert json.loads((tmp_path / "timing.json").read_text())["step_limited_pulses"] == 78


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_without_ramp_the_step_limit_alone_starts_from_the_posture(tmp_path):
    out = Recorder()
    make(tmp_path, out, target=1000.0, max_step_us=50.0, duration_s=0.02).run()
    sent = np.array(out.sent)[:, 0]
    np.testing.assert_allclose(sent[:10], 1500 - 50 * np.arange(1, 11))  # 50 us a command


def test_posture_pulses_make_every_wire_just_taut():
    hw = load_hardware(MAESTRO)
    q = np.radians([3.0, -5.0, 2.0])
    got = safety.posture_pulses(hw, q)
    travel = hw.spring.soft_travel_m
    for s, p in zip(hw.servos, got, strict=True):
        j = ("ankle", "knee", "hip").index(s.joint)
        g = getattr(hw.joints, s.joint)
        a = g.attach_distance_m * math.sin(math.radians(g.wire_angle_deg))
        side = 1 if s.side == "pos" else -1
        # x = r (theta - theta_taut) - s a q = 0, theta_taut = theta_s - travel / r  [rad]
        theta = (
            math.radians(s.slack_angle_deg)
            - travel / s.horn_radius_m
            + side * a * q[j] / (s.horn_radius_m)
        )
        want = s.neutral_us + s.direction * s.us_per_deg * math.degrees(theta)
        assert p == pytest.approx(min(s.max_us, max(s.min_us, want)), abs=1e-9), s.name


def test_the_equilibrium_start_winds_every_wire_into_its_stiff_spring_at_the_posture():
    """From the spring's own law (Fig. 6: soft k_s over the travel, then stiff k), not from
    the pipeline: at the start pulses and the measured posture every wire carries
    k_s travel + k pretension, so each joint's two sides cancel; the torque realisation starts
    just taut (zero tension)."""
    hw = load_hardware(MAESTRO)
    q = np.radians([1.2, -0.8, 0.5])
    sp = hw.spring
    want = sp.soft_N_per_m * sp.soft_travel_m + sp.stiff_N_per_m * hw.control.pretension_m
    for realisation, tension in (("equilibrium", want), ("torque", 0.0)):
        pulses = safety.start_pulses(hw, q, realisation)
        for s, p in zip(hw.servos, pulses, strict=True):
            j = ("ankle", "knee", "hip").index(s.joint)
            g = getattr(hw.joints, s.joint)
            a = g.attach_distance_m * math.sin(math.radians(g.wire_angle_deg))
            side = 1 if s.side == "pos" else -1
            theta = math.radians((p - s.neutral_us) / (s.direction * s.us_per_deg))  # horn
            taut = math.radians(s.slack_angle_deg) - sp.soft_travel_m / s.horn_radius_m
            x = s.horn_radius_m * (theta - taut) - side * a * q[j]  # the wire's stretch [m]
            f = sp.soft_N_per_m * min(max(x, 0.0), sp.soft_travel_m) + sp.stiff_N_per_m * max(
                x - sp.soft_travel_m, 0.0
            )
            assert f == pytest.approx(tension, abs=1e-9), (realisation, s.name)


# --- clamps ------------------------------------------------------------------------------------


@pytest.mark.realtime  # samples counted on the wall clock: alone on the cores
def test_clamped_pulses_count_what_sits_at_a_limit(tmp_path):
    lo, hi = np.array([1000.0, 1000.0]), np.array([2000.0, 1950.0])
    # target 1950: servo b is at its limit on every command, servo a never.
    r = make(tmp_path, Recorder(), target=1950.0, limits=(lo, hi), command_rate_hz=100.0).run()
    # 0.2 s at 100 Hz (fewer where a stall of the machine skipped samples: --duration is
    # wall time), one servo each command
    assert r.clamped_pulses == (r.samples + 9) // 10 > 10
    header, rows = log(tmp_path)
    assert set(rows[:, header.index("pulses_clamped")]) == {1.0}


# --- lifecycle and the one safe stop -------------------------------------------------------------


def test_lifecycle_and_safe_stop_is_idempotent(tmp_path):
    out = Recorder()
    run = make(tmp_path, out)
    assert run.state == "unconfigured"
    run.configure()
    assert run.state == "inactive"
    run.activate()
    first = run.deactivate("completed")
    assert run.deactivate("something else") == first == "completed"
    assert out.events.count("slack_and_off") == 1 and run.state == "stopped"


def test_a_second_ctrl_c_during_the_hold_cannot_escape(tmp_path):
    calls = {"n": 0}

    def read():
        calls["n"] += 1
        if calls["n"] == 30:
            os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C, mid-run
        return upright()

    def hold():  # the second Ctrl-C, and a SIGTERM, while the servos settle
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):
            pass

    out = Recorder(on_slack=hold)
    # what the process had before the run (Python's default_int_handler, or SIG_IGN where the
    # suite was started in the background of a non-interactive shell)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    report = make(tmp_path, out, read=read, duration_s=5.0).run()  # no KeyboardInterrupt
    assert report.reason == "interrupted (Ctrl-C)"
    assert out.events[-2:] == ["slack_and_off", "off"]  # the stop ran to its end, once
    after = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert after == before  # restored


def test_a_fault_at_start_touches_no_servo(tmp_path):
    hw = load_hardware(MAESTRO)

    class Port(NullPort):
        def __init__(self):
            self.out = bytearray()

        def write(self, data):
            self.out += data
            return len(data)

    port = Port()
    link = ServoLink(hw, port, settle_s=0.0)

    def no_sensor():
        raise TimeoutError("no reply")

    run = Runner(
        load_params(),
        [s.name for s in hw.servos],
        AngleReader(no_sensor),
        lambda sig: np.full(len(hw.servos), 1500.0),
        link,
        tmp_path,
        RunOptions(duration_s=1.0, watchdog_s=0.5),
    )
    report = run.run()
    assert report.reason.startswith("sensor watchdog: no reading at start")
    assert bytes(port.out) == b""  # never commanded: not powered, not moved, not switched off


def test_mini_ssc_stop_says_the_servos_stay_powered(tmp_path):
    hw = load_hardware(SSC)
    data = hw.model_dump()
    for b in data["boards"]:
        b["protocol"], b["minissc_range_deg"] = "minissc", 90
    from biobalance.hardware.config import validate_hardware

    mini = validate_hardware(data)
    link = ServoLink(mini, NullPort(), settle_s=0.0)
    run = Runner(
        load_params(),
        [s.name for s in mini.servos],
        AngleReader(upright),
        lambda sig: np.full(len(mini.servos), 1500.0),
        link,
        tmp_path,
        RunOptions(duration_s=0.01, watchdog_s=0.5),
    )
    reason = run.run().reason
    assert reason.startswith("completed; 20 servos cannot be switched off (Mini SSC mode")


@pytest.mark.parametrize("profile", ["maestro", "pololu-ssc"])
def test_a_servo_link_loads_its_frame_encoder_before_the_loop_sends(profile):
    # In a fresh process nothing has called the vendor's numba encoder: the link must, when it
    # is made, so that the loop's first send does not compile it (with a cold cache that
    # stalled a 10 ms run for 2 s, and the run stopped as a timing fault).
    code = (
        "from biobalance.hardware.bus import NullPort\n"
        "from biobalance.hardware.config import example_path, load_hardware\n"
        "from biobalance.hardware.link import ServoLink\n"
        "from biobalance.hardware.pololu.maestro import maestro_encode\n"
        "from biobalance.hardware.pololu.ssc import ssc_encode\n"
        f"link = ServoLink(load_hardware(example_path({profile!r})), NullPort())\n"
        "print(len(maestro_encode.signatures) + len(ssc_encode.signatures), link.clamped,\n"
        "      int(link.commanded.any()))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    # one encoder loaded; no clamp counted and no servo commanded by that frame
    assert r.stdout.split() == ["1", "0", "0"]


# --- a full disk ---------------------------------------------------------------------------------


def test_a_disk_that_fills_mid_run_stops_safely_with_whole_rows(tmp_path, monkeypatch):
    class FillingLog(CsvLog):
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
    report = make(tmp_path, out, duration_s=2.0).run()
    assert report.reason.startswith("log: disk full")
    assert "200 rows on disk" in report.reason and "\n" not in report.reason
    assert out.events[-2:] == ["slack_and_off", "off"]  # servos stopped first
    header, rows = log(tmp_path)
    assert rows.shape == (200, len(header))  # two flushes of 100, every row whole
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["reason"] == report.reason


def test_timing_json_that_cannot_be_written_is_said(tmp_path, monkeypatch):
    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(runner_mod, "atomic_write", full)
    report = make(tmp_path, Recorder(), duration_s=0.01).run()
    assert report.reason.startswith("completed; timing.json not written ([Errno 28]")


# --- the device-side watchdog --------------------------------------------------------------------


def test_device_watchdog_verdicts():
    from biobalance.hardware.safety import device_watchdog

    hw = load_hardware(MAESTRO)
    assert device_watchdog(hw).ok  # the example declares 0.5 s (unverified without USB)
    data = hw.model_dump()
    data["boards"][0]["serial_timeout_s"] = None
    from biobalance.hardware.config import validate_hardware

    unknown = validate_hardware(data)
    assert not device_watchdog(unknown).ok
    assert device_watchdog(unknown, lambda b: 0.25).line.endswith(
        "0.25 s after the last command (read from the device over USB)"
    )
    off = device_watchdog(unknown, lambda b: 0.0)
    assert not off.ok and off.can_have and "serial timeout off (read over USB)" in off.line
    ssc = device_watchdog(load_hardware(SSC))
    assert not ssc.ok and not ssc.can_have


def test_run_refuses_a_maestro_whose_timeout_is_off(tmp_path):
    text = MAESTRO.read_text().replace("serial_timeout_s = 0.5", "serial_timeout_s = 0")
    hw_file = tmp_path / "hw.toml"
    hw_file.write_text(text)
    args = [sys.executable, "-m", "biobalance.cli", "run", "--hardware", str(hw_file)]
    args += ["--port", "/dev/null", "--duration", "1", "--log", str(tmp_path / "log")]
    r = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.startswith("error: run: device watchdog: board 'maestro': serial timeout off")
    assert not (tmp_path / "log").exists()


# --- the serial budget the files' comments state -------------------------------------------------


def test_maestro_comment_numbers_are_what_the_driver_sends():
    text = MAESTRO.read_text()
    b = budget(load_hardware(MAESTRO))
    per_update = int(re.search(r"= (\d+) bytes per update", text).group(1))
    idle = int(re.search(r"/ \d+ B = (\d+) updates/s", text).group(1))
    beside = int(re.search(r"/ \d+ = (\d+) updates/s", text).group(1))
    assert per_update == b.bytes_out  # what the Maestro driver frames
    assert idle == math.floor(b.baud / 10 / b.bytes_out)
    assert beside == math.floor(b.max_command_hz(1000.0))
    check = int(re.search(r"- 6000 - (\d+)\) /", text).group(1))
    assert check == round(b.check_bytes_out / DEVICE_CHECK_S)  # the error register's reads
    text = SSC.read_text()
    b = budget(load_hardware(SSC))
    assert int(re.search(r"(\d+) B per update", text).group(1)) == b.bytes_out
    assert int(re.search(r"carries (\d+) full updates", text).group(1)) == math.floor(
        b.max_command_hz(1000.0)
    )
