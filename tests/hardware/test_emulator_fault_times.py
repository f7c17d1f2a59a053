"""The emulator's own clock of a fault: when its flaky A/D line lost the first reply, when the
safe stop's slack command was in and when the last powered servo went off (``serve``'s
``adc_first_lost_s``, ``slack_command_s`` and ``servos_off_s``, and the line ``emulate`` ends
with), so a test can time a safe stop on the device's side."""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty

import numpy as np
import pytest

from biobalance.cli.emulate import _fault_times
from biobalance.hardware import link as link_mod
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.emulator import serve


class FakeRobot:
    """Joint angles held still; servos powered while they hold a pulse."""

    def __init__(self, n: int) -> None:
        self.q = np.zeros(3)
        self.powered = np.zeros(n, dtype=bool)
        self.commanded_us = np.full(n, np.nan)

    def command(self, servo: int, pulse_us: float | None) -> None:
        self.powered[servo] = pulse_us is not None
        self.commanded_us[servo] = np.nan if pulse_us is None else pulse_us

    def advance(self, dt: float) -> None:
        pass


class Pty:
    """An emulator's link opened as a raw, blocking serial port."""

    timeout = 1.0

    def __init__(self, path) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def write(self, data: bytes) -> int:
        return os.write(self.fd, data)

    def read_line(self, timeout_s: float) -> bytes:
        out = b""
        t_end = time.monotonic() + timeout_s
        while not out.endswith(b"\n") and time.monotonic() < t_end:
            if select.select([self.fd], [], [], 0.01)[0]:
                out += os.read(self.fd, 64)
        return out


def test_the_emulator_times_the_first_lost_reply_and_the_servos_off(tmp_path):
    hw = load_hardware(example_path("pololu-ssc"))
    robot = FakeRobot(len(hw.servos))
    link = tmp_path / "robot.tty"
    stop = threading.Event()
    result: dict = {}

    def run() -> None:
        result.update(serve(hw, robot, link, None, stop_event=stop, adc_lose_after=2))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    t_end = time.monotonic() + 10
    while not link.is_symlink():
        assert thread.is_alive() and time.monotonic() < t_end
        time.sleep(0.01)
    adc, servos = Pty(link.with_name(link.name + ".adc")), Pty(link)
    try:
        # A stop waits at least a servo frame between the slack pulses and the off (the
        # emulator tells them apart by it): 50 ms here.
        out = link_mod.ServoLink(hw, servos, settle_s=0.05)
        out.send(np.full(len(hw.servos), 1500.0))  # every servo powered
        for answered in (True, True, False):  # the third reply is lost
            adc.write(b"r 0 1 2\n")
            # an answer may come late on a loaded machine; the lost one is waited for 0.3 s
            assert bool(adc.read_line(2.0 if answered else 0.3)) == answered
        time.sleep(0.2)
        out.slack_and_off()
        time.sleep(0.05)
    finally:
        stop.set()
        thread.join(10)
        for port in (adc, servos):
            with contextlib.suppress(OSError):
                os.close(port.fd)
    lost, off = result["adc_first_lost_s"], result["servos_off_s"]
    slack = result["slack_command_s"]
    assert result["adc_lost"] == 1 and result["powered"] == 0
    # on the emulator's clock: the 0.3 s wait for the lost reply and the 0.2 s sleep between;
    # the slack pulses (not the 1500 us sent first) in before the off, 50 ms later
    assert 0.4 < slack - lost <= off - lost < 2.0, (lost, slack, off)
    assert 0.04 < off - slack < 0.5, (slack, off)
    line = _fault_times(result)
    assert line == (
        f"; first A/D reply lost at {lost:.3f} s, the slack command in at {slack:.3f} s "
        f"({1e3 * (slack - lost):.0f} ms after), the last servo off at {off:.3f} s "
        f"({1e3 * (off - lost):.0f} ms after) (emulator time)"
    )


@pytest.mark.parametrize(
    ("lost", "off", "said"),
    [
        (None, 1.5, ""),
        (1.25, None, "; first A/D reply lost at 1.250 s (emulator time)"),
        (1.25, 1.0, "; first A/D reply lost at 1.250 s (emulator time)"),  # off before: not it
        (
            1.25,
            1.5,
            "; first A/D reply lost at 1.250 s, the last servo off at 1.500 s (250 ms after) "
            "(emulator time)",
        ),
    ],
)
def test_the_summary_says_the_fault_times_it_has(lost, off, said):
    got = {"adc_first_lost_s": lost, "servos_off_s": off, "slack_command_s": None}
    assert _fault_times(got) == said
