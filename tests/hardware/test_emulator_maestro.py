"""The emulator as a Pololu Maestro, driven by an independent client written from the Maestro
User's Guide's byte tables (sections 4.b, 4.e, 5.c, 5.e, 5.f), not from the project's encoder.

Every byte below is spelled as the guide spells it: command bytes, data bytes low 7 bits
first, replies low byte first, the error bits by their numbers in section 4.e. The client's
own bytes are first checked against the guide's printed examples.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from biobalance.hardware.config import load_hardware
from biobalance.hardware.emulator import LineHandler, serve

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"

# [MAESTRO 4.e] error register bit numbers
PROTOCOL_ERROR = 1 << 4
TIMEOUT_ERROR = 1 << 5


# --- the guide's byte tables, written out -------------------------------------------------------


def lo_hi(value: int) -> list[int]:
    """A 14-bit value as the guide's two data bytes: bits 0-6, then bits 7-13 [5.e]."""
    return [value & 0x7F, (value >> 7) & 0x7F]


def set_target(channel: int, quarter_us: int) -> bytes:
    return bytes([0x84, channel, *lo_hi(quarter_us)])  # [5.e Set Target, compact]


def pololu_set_target(device: int, channel: int, quarter_us: int) -> bytes:
    return bytes([0xAA, device, 0x04, channel, *lo_hi(quarter_us)])  # [5.e, Pololu protocol]


def set_multiple_targets(first: int, targets: list[int]) -> bytes:
    data = [b for t in targets for b in lo_hi(t)]
    return bytes([0x9F, len(targets), first, *data])  # [5.e Set Multiple Targets]


def minissc(servo: int, value: int) -> bytes:
    return bytes([0xFF, servo, value])  # [5.e Set Target, Mini SSC protocol]


def set_speed(channel: int, speed: int) -> bytes:
    return bytes([0x87, channel, *lo_hi(speed)])  # [5.e Set Speed]


def set_acceleration(channel: int, accel: int) -> bytes:
    return bytes([0x89, channel, *lo_hi(accel)])  # [5.e Set Acceleration]


def get_position(channel: int) -> bytes:
    return bytes([0x90, channel])  # [5.e Get Position]; reply: low 8 bits, high 8 bits


def pololu_get_position(device: int, channel: int) -> bytes:
    return bytes([0xAA, device, 0x10, channel])


GET_MOVING_STATE = b"\x93"  # reply: one byte, 0x00 not moving / 0x01 moving [5.e]
GET_ERRORS = b"\xa1"  # reply: error bits 0-7, bits 8-15 [5.e]
GO_HOME = b"\xa2"  # [5.e]
GET_SCRIPT_STATUS = b"\xae"  # reply: one byte, 0x00 running / 0x01 stopped [5.f]


def word(reply: bytes) -> int:
    assert len(reply) == 2, reply
    return reply[0] + 256 * reply[1]


def test_the_client_spells_the_guides_examples():
    # The guide's own examples [5.c, 5.e].
    assert set_target(2, 1500 * 4) == bytes.fromhex("84 02 70 2E")
    assert set_target(0, 6000) == bytes([132, 0, 112, 46])
    assert pololu_set_target(12, 0, 6000) == bytes([170, 12, 4, 0, 112, 46])
    assert set_speed(5, 140) == bytes.fromhex("87 05 0C 01")
    assert set_multiple_targets(3, [0, 6000]) == bytes.fromhex("9F 02 03 00 00 70 2E")
    assert minissc(0, 127) == bytes([255, 0, 127])


# --- a client on the pty ------------------------------------------------------------------------


class Client:
    """Opens the emulator's link like a serial port (raw) and talks bytes."""

    def __init__(self, link: Path) -> None:
        self.fd = os.open(link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)

    def close(self) -> None:
        os.close(self.fd)

    def send(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            select.select([], [self.fd], [], 1.0)
            try:
                view = view[os.write(self.fd, view) :]
            except BlockingIOError:
                continue

    def read(self, n: int, timeout_s: float = 2.0) -> bytes:
        out = b""
        t_end = time.monotonic() + timeout_s
        while len(out) < n and time.monotonic() < t_end:
            if select.select([self.fd], [], [], 0.05)[0]:
                with contextlib.suppress(BlockingIOError):
                    out += os.read(self.fd, n - len(out))
        return out

    def drain(self, quiet_s: float = 0.1) -> int:
        """Read and discard until nothing arrives for ``quiet_s``."""
        n = 0
        while select.select([self.fd], [], [], quiet_s)[0]:
            try:
                n += len(os.read(self.fd, 65536))
            except BlockingIOError:
                pass
        return n

    def ask(self, request: bytes, n: int) -> bytes:
        self.send(request)
        reply = self.read(n)
        assert len(reply) == n, f"{request.hex(' ')}: got {reply.hex(' ')}"
        return reply


class FakeRobot:
    """The physics interface the emulator drives; records every servo pulse."""

    def __init__(self, n: int, q=(0.0, 0.0, 0.0)) -> None:
        self.q = np.array(q, dtype=float)
        self.powered = np.zeros(n, dtype=bool)
        self.commanded_us = np.full(n, np.nan)
        self.pulse: list[float | None] = [None] * n

    def command(self, servo: int, pulse_us: float | None) -> None:
        self.pulse[servo] = pulse_us
        self.powered[servo] = pulse_us is not None
        self.commanded_us[servo] = np.nan if pulse_us is None else pulse_us

    def advance(self, dt: float) -> None:
        pass


@contextlib.contextmanager
def serving(hw, robot, tmp_path: Path, **kw):
    """serve() in a thread; yields (link, result dict filled when it stops)."""
    link = tmp_path / "maestro.tty"
    stop = threading.Event()
    result: dict = {}

    def run() -> None:
        try:
            result.update(serve(hw, robot, link, None, stop_event=stop, **kw))
        except BaseException as exc:  # reported by the test, not lost in the thread
            result["exception"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    t_end = time.monotonic() + 10
    while not link.is_symlink():
        assert thread.is_alive() and time.monotonic() < t_end, result
        time.sleep(0.01)
    try:
        yield link, result
    finally:
        stop.set()
        thread.join(10)
        assert not thread.is_alive()
    assert "exception" not in result, result.get("exception")


@pytest.fixture(scope="module")
def hw():
    return load_hardware(EXAMPLES / "maestro.toml")


def servo_on(hw, channel: int):
    return next((i, s) for i, s in enumerate(hw.servos) if s.channel == channel)


# --- the tests ----------------------------------------------------------------------------------


def test_targets_are_clamped_and_get_position_reports_the_pulse_sent(hw, tmp_path):
    robot = FakeRobot(len(hw.servos), q=(0.05, -0.02, 0.0))
    i, s = servo_on(hw, 3)
    used = {sv.channel for sv in hw.servos} | {p.channel for p in hw.potentiometers}
    free = next(c for c in range(hw.boards[0].channels) if c not in used)
    with serving(hw, robot, tmp_path) as (link, _):
        c = Client(link)
        try:
            assert word(c.ask(get_position(3), 2)) == 0  # at start-up a servo is off [3]
            c.send(set_target(3, 6000))
            assert word(c.ask(get_position(3), 2)) == 6000  # no speed limit: at once [5.e]
            assert robot.pulse[i] == 1500.0
            c.send(set_target(3, 2500 * 4))  # beyond the channel's max
            assert word(c.ask(get_position(3), 2)) == round(4 * s.max_us)
            c.send(set_target(3, 600 * 4))  # below its min
            assert word(c.ask(get_position(3), 2)) == round(4 * s.min_us)
            assert robot.pulse[i] == s.min_us
            c.send(set_target(3, 0))  # "0 tells the Maestro to stop sending pulses"
            assert word(c.ask(get_position(3), 2)) == 0
            assert robot.pulse[i] is None and not robot.powered[i]
            # A channel the hardware file does not use is still a servo channel with the
            # factory limits, 992-2000 us [3 "Default Settings"].
            assert word(c.ask(get_position(free), 2)) == 0
            c.send(set_target(free, 6000))
            assert word(c.ask(get_position(free), 2)) == 6000
            c.send(set_target(free, 3000 * 4))
            assert word(c.ask(get_position(free), 2)) == 2000 * 4
            c.send(set_target(free, 500 * 4))
            assert word(c.ask(get_position(free), 2)) == 992 * 4
            # An analog input answers its 10-bit reading, 0-1023 [5.e Get Position].
            for p in hw.potentiometers:
                joint = ("ankle", "knee", "hip").index(p.joint)
                counts = p.counts_at_zero + p.sign * math.degrees(robot.q[joint]) / p.deg_per_count
                assert word(c.ask(get_position(p.channel), 2)) == min(1023, max(0, round(counts)))
            assert c.ask(GET_ERRORS, 2) == b"\x00\x00"
        finally:
            c.close()


def test_get_errors_sets_the_protocol_bit_sends_servos_home_and_clears_on_read(hw, tmp_path):
    robot = FakeRobot(len(hw.servos))
    i, _ = servo_on(hw, 3)
    with serving(hw, robot, tmp_path) as (link, _):
        c = Client(link)
        try:
            c.send(set_target(3, 6000))
            assert word(c.ask(get_position(3), 2)) == 6000 and robot.powered[i]
            # "an unfinished command packet is interrupted by another command packet" [4.e]:
            # the interrupting Get Errors already sees the error.
            bits = word(c.ask(bytes([0x84, 0x03, 0x70]) + GET_ERRORS, 2))
            assert bits & PROTOCOL_ERROR
            # "When an error occurs ... the Maestro sends all of its servos ... to their home
            # positions" [4.e]; home is "off" by default [3].
            assert word(c.ask(get_position(3), 2)) == 0 and not robot.powered[i]
            assert c.ask(GET_ERRORS, 2) == b"\x00\x00"  # "cleared by the Get Errors command"
            # a command byte that is no known command [4.e]
            assert word(c.ask(b"\xb0" + GET_ERRORS, 2)) & PROTOCOL_ERROR
            # a channel this 24-channel Maestro does not have
            assert word(c.ask(set_target(30, 6000) + GET_ERRORS, 2)) & PROTOCOL_ERROR
            assert c.ask(GET_ERRORS, 2) == b"\x00\x00"
        finally:
            c.close()


def test_pololu_packets_only_for_its_device_number_compact_and_minissc_always(hw, tmp_path):
    dev = hw.boards[0].device_number
    robot = FakeRobot(len(hw.servos))
    with serving(hw, robot, tmp_path) as (link, _):
        c = Client(link)
        try:
            # "all other Pololu devices ignore the command" [5.c]: no reply, no error
            c.send(pololu_set_target((dev + 1) % 128, 3, 6000))
            c.send(pololu_get_position((dev + 1) % 128, 3))
            assert word(c.ask(get_position(3), 2)) == 0
            c.send(pololu_set_target(dev, 3, 5000))
            assert word(c.ask(pololu_get_position(dev, 3), 2)) == 5000
            c.send(set_target(3, 7000))  # compact: the protocol for a Maestro alone [5.c]
            assert word(c.ask(get_position(3), 2)) == 7000
            # Mini SSC: 127 = the 8-bit neutral 1500 us, 254 = neutral + range 476.25 us [4.b]
            c.send(minissc(3, 127))
            assert word(c.ask(get_position(3), 2)) == 6000
            c.send(minissc(3, 254))
            assert word(c.ask(get_position(3), 2)) == round(4 * (1500 + 476.25))
            c.send(minissc(254, 0))  # another device's Mini SSC number: ignored
            assert word(c.ask(get_position(3), 2)) == round(4 * (1500 + 476.25))
            # Set Multiple Targets, channels 3 and 4 [5.e]
            c.send(set_multiple_targets(3, [6400, 5600]))
            assert word(c.ask(get_position(3), 2)) == 6400
            assert word(c.ask(get_position(4), 2)) == 5600
            assert c.ask(GET_ERRORS, 2) == b"\x00\x00"
        finally:
            c.close()


def test_moving_state_go_home_and_script_status_over_the_line(hw, tmp_path):
    robot = FakeRobot(len(hw.servos))
    with serving(hw, robot, tmp_path) as (link, _):
        c = Client(link)
        try:
            assert c.ask(GET_SCRIPT_STATUS, 1) == b"\x01"  # no script: stopped [5.f]
            # Speed 14 (0.25 us per 10 ms units [5.e]): 350 us take 1 s, long enough that the
            # two questions below land mid-move on a loaded machine (the guide's own example,
            # speed 140 = 100 ms, is checked per emulated ms by
            # test_set_speed_ramps_as_the_guide_says).
            c.send(set_speed(3, 14) + set_target(3, 4000))  # from off: at once
            assert c.ask(GET_MOVING_STATE, 1) == b"\x00"
            c.send(set_target(3, 5400))
            assert c.ask(GET_MOVING_STATE, 1) == b"\x01"
            mid = word(c.ask(get_position(3), 2))
            assert 4000 <= mid < 5400
            # Poll (each poll is a valid command, so the file's serial timeout never fires).
            t_end = time.monotonic() + 3.0
            while c.ask(GET_MOVING_STATE, 1) == b"\x01" and time.monotonic() < t_end:
                time.sleep(0.02)
            assert c.ask(GET_MOVING_STATE, 1) == b"\x00"
            assert word(c.ask(get_position(3), 2)) == 5400
            c.send(set_target(4, 6000) + GO_HOME)  # every servo to home: off [5.e]
            assert word(c.ask(get_position(3), 2)) == 0
            assert word(c.ask(get_position(4), 2)) == 0
            assert not robot.powered.any()
            assert c.ask(GET_ERRORS, 2) == b"\x00\x00"  # Go Home is no error
        finally:
            c.close()


def _positions_per_ms(hw, commands: list[bytes], ms: int, channel: int = 3) -> np.ndarray:
    """Feed the commands, then Get Position every emulated millisecond."""
    h = LineHandler(hw, FakeRobot(len(hw.servos)))
    for cmd in commands:
        h.feed(cmd)
    out = []
    for _ in range(ms):
        h.tick(1e-3)
        out.append(word(h.feed(get_position(channel))))
    return np.array(out)


def test_set_speed_ramps_as_the_guide_says(hw):
    # "0x87, 0x05, 0x0C, 0x01 sets the speed ... to 140, ... 3.5 us/ms ... from 1000 us to
    # 1350 us, it will take 100 ms" [5.e]. The output moves once per 10 ms [4.b units].
    pos = _positions_per_ms(hw, [set_speed(3, 140), set_target(3, 4000), set_target(3, 5400)], 200)
    reached = int(np.argmax(pos == 5400)) + 1  # ms after the command
    assert 90 <= reached <= 110
    steps = np.diff(np.concatenate([[4000], pos]))
    assert steps.min() >= 0 and steps.max() <= 140  # at most 140 quarter-us per 10 ms
    assert np.count_nonzero(steps) == 10  # ten 10-ms updates of 35 us


def test_set_acceleration_ramps_up_and_down_as_the_guide_says(hw):
    # Acceleration 4 = "a maximum of 1250 us/s every second" [4.b], no speed limit: from
    # 1000 to 2000 us a triangle, half the way speeding up, half slowing down.
    a_us_s2, d_us = 4 * 0.25 / 0.010 / 0.080, 1000.0
    t_total = 2 * math.sqrt(d_us / a_us_s2)  # 1.789 s
    pos = _positions_per_ms(
        hw, [set_acceleration(3, 4), set_target(3, 4000), set_target(3, 8000)], 2500
    )
    t_mid = (int(np.argmax(pos >= 6000)) + 1) / 1e3
    t_end = (int(np.argmax(pos == 8000)) + 1) / 1e3
    assert t_mid == pytest.approx(t_total / 2, abs=0.03)
    speed = np.diff(pos[::10]) / 4 / 0.010  # us/s, per 10 ms update
    t = np.arange(1, len(speed) + 1) * 0.010
    assert speed.max() == pytest.approx(a_us_s2 * t_total / 2, rel=0.05)  # peak at midway
    up = (t > 0.1) & (t < t_mid - 0.1)
    down = (t > t_mid + 0.1) & (t < t_end - 0.1)
    assert np.polyfit(t[up], speed[up], 1)[0] == pytest.approx(a_us_s2, rel=0.05)
    assert np.polyfit(t[down], speed[down], 1)[0] == pytest.approx(-a_us_s2, rel=0.05)
    # The firmware starts slowing down at its stopping-distance test, up to one 10 ms update
    # late, so it arrives a little early with some speed left (at most ~sqrt(2 d a) early).
    assert t_total - 0.15 <= t_end <= t_total + 0.02


def test_go_home_sends_a_configured_home_pulse(hw):
    # Home "Go to" a position instead of off [4.b]; the hardware file's servo key home_us.
    s = hw.servos[0].model_copy(update={"home_us": 1400.0})
    hw2 = hw.model_copy(update={"servos": (s, *hw.servos[1:])})
    robot = FakeRobot(len(hw2.servos))
    h = LineHandler(hw2, robot)
    h.feed(set_target(s.channel, 7000) + set_target(hw2.servos[1].channel, 7000))
    h.feed(GO_HOME)
    assert word(h.feed(get_position(s.channel))) == 5600
    assert word(h.feed(get_position(hw2.servos[1].channel))) == 0
    assert robot.pulse[0] == 1400.0 and robot.pulse[1] is None


CLIENT = r"""
import os, sys, time, tty
fd = os.open(sys.argv[1], os.O_RDWR | os.O_NOCTTY)
tty.setraw(fd)
channels = [int(c) for c in sys.argv[2].split(",")]
frame = b"".join(bytes([0x84, c, 0x70, 0x2E]) for c in channels)  # Set Target 1500 us
os.write(fd, frame)
print("go", flush=True)
while True:
    os.write(fd, frame)
    time.sleep(0.01)
"""


def test_serial_timeout_sends_servos_off_when_the_host_is_killed(hw, tmp_path):
    """The host killed with kill -9: the Maestro's serial timeout switches the servos off."""
    timeout_s = 0.25
    robot = FakeRobot(len(hw.servos))
    channels = ",".join(str(s.channel) for s in hw.servos)
    with serving(hw, robot, tmp_path, serial_timeout_s=timeout_s) as (link, _):
        host = subprocess.Popen(
            [sys.executable, "-c", CLIENT, str(link), channels],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert host.stdout.readline().strip() == "go"
            t_end = time.monotonic() + 5
            while not robot.powered.all():
                assert time.monotonic() < t_end
                time.sleep(0.005)
            time.sleep(2 * timeout_s)
            assert robot.powered.all()  # a talking host keeps the timeout from firing
        finally:
            host.send_signal(signal.SIGKILL)
            host.wait(10)
        t_kill = time.monotonic()
        while robot.powered.any() and time.monotonic() - t_kill < 5:
            time.sleep(0.001)
        off_after = time.monotonic() - t_kill
        assert not robot.powered.any()
        # The last command left at most 10 ms before the kill; scheduling adds a little.
        assert timeout_s - 0.02 <= off_after <= timeout_s + 0.1
        c = Client(link)
        try:
            assert word(c.ask(GET_ERRORS, 2)) & TIMEOUT_ERROR
            assert word(c.ask(get_position(hw.servos[0].channel), 2)) == 0
        finally:
            c.close()


def test_adc_line_serves_the_ssc_profiles_potentiometers(tmp_path):
    """The 8-servo SSC profile reads its pots from other A/D hardware ("adc")."""
    hw = load_hardware(EXAMPLES / "pololu-ssc.toml")
    robot = FakeRobot(len(hw.servos), q=(0.02, -0.01, 0.03))
    with serving(hw, robot, tmp_path) as (link, result):
        adc = Client(link.with_name(link.name + ".adc"))
        servos = Client(link)
        try:
            pots = sorted(hw.potentiometers, key=lambda p: p.channel)
            expected = []
            for p in pots:
                joint = ("ankle", "knee", "hip").index(p.joint)
                deg = math.degrees(robot.q[joint])
                expected.append(round(p.counts_at_zero + p.sign * deg / p.deg_per_count))
            adc.send(b"r " + b" ".join(str(p.channel).encode() for p in pots) + b"\n")
            line = adc.read(64, timeout_s=0.5)
            assert line.endswith(b"\n")
            assert [int(v) for v in line.split()] == expected
            adc.send(b"r\r\n")  # every channel up to the highest configured
            assert [int(v) for v in adc.read(64, timeout_s=0.5).split()] == expected
            adc.send(b"hello\n")
            assert adc.read(64, timeout_s=0.5) == b"?\n"
            # The servo line still speaks the 8-servo controller's Pololu mode: absolute
            # position (command 4) of servo 0 to 1500 us = 3000 half-us, high bits first [SSC].
            servos.send(bytes([0x80, 0x01, 0x04, 0x00, 3000 >> 7, 3000 & 0x7F]))
            t_end = time.monotonic() + 2
            while robot.pulse[0] is None and time.monotonic() < t_end:
                time.sleep(0.005)
            assert robot.pulse[0] == 1500.0
        finally:
            adc.close()
            servos.close()
    assert result["adc_errors"] == 1
