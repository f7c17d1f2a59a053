"""The emulator's serving loop (not only its byte handler) under 10 s of random bytes and
floods of requests whose replies are never read; afterwards it must still answer correctly.

Before the fix the loop wrote replies with a bare ``os.write`` on the non-blocking pty and died
with BlockingIOError as soon as the client's input buffer filled.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty
from pathlib import Path

import numpy as np

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware.config import load_hardware
from biobalance.hardware.emulator import serve
from biobalance.sim.servo_robot import EmulatedRobot

# Not marked realtime: nothing here is judged on the clock (the loop must survive the flood
# and answer exactly after it, however late its ticks), so it runs beside the other tests.

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"
FUZZ_S = 10.5

# Bytes spelled from the Maestro User's Guide [5.e], not from the project's encoder.
GET_ERRORS = b"\xa1"  # reply: error bits 0-7, bits 8-15
PROTOCOL_ERROR = 1 << 4  # [4.e] bit 4
# From any state of a Maestro's decoder, 0xFF starts a Mini SSC packet (its data bytes are
# 0-254, so 0xFF is never data) [5.c]; servo number 254 is another device's (this Maestro
# answers 0-23), so the packet is ignored and the decoder is idle again.
RESYNC = bytes([0xFF, 0xFE, 0x7F])


def test_serving_loop_survives_random_bytes_and_unread_replies(tmp_path):
    hw = load_hardware(EXAMPLES / "maestro.toml")
    robot = EmulatedRobot.build(hw, load_params(), load_robot(), np.zeros(3))
    link = tmp_path / "fuzz.tty"
    stop = threading.Event()
    result: dict = {}

    def run() -> None:
        try:
            # The serial timeout is off here (its own test is in test_emulator_maestro.py): the
            # error register should show only what the bytes did.
            result.update(serve(hw, robot, link, None, stop_event=stop, serial_timeout_s=0.0))
        except BaseException as exc:
            result["exception"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    t_end = time.monotonic() + 10
    while not link.is_symlink():
        assert thread.is_alive() and time.monotonic() < t_end, result
        time.sleep(0.01)
    fd = os.open(link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    rng = np.random.default_rng(10)
    servo = hw.servos[0].channel
    requests = bytes([0x90, servo]) * 1000 + GET_ERRORS * 200  # 2400 B of replies each
    sent = 0
    try:
        t_stop = time.monotonic() + FUZZ_S
        while time.monotonic() < t_stop:
            assert thread.is_alive(), result.get("exception")
            chunk = rng.integers(0, 256, 2048, dtype=np.uint8).tobytes()
            for data in (chunk, requests):
                try:
                    sent += os.write(fd, data)  # never read a reply
                except BlockingIOError:  # the emulator is behind: its input is full
                    select.select([], [fd], [], 0.01)
        assert thread.is_alive(), result.get("exception")

        def drain() -> None:
            while select.select([fd], [], [], 0.2)[0]:
                with contextlib.suppress(BlockingIOError):
                    os.read(fd, 65536)

        def ask(request: bytes, n: int) -> bytes:
            os.write(fd, request)
            out, t_end = b"", time.monotonic() + 2
            while len(out) < n and time.monotonic() < t_end:
                if select.select([fd], [], [], 0.05)[0]:
                    with contextlib.suppress(BlockingIOError):
                        out += os.read(fd, n - len(out))
            return out

        drain()  # the replies still queued come out, then the line is quiet
        os.write(fd, RESYNC)
        ask(GET_ERRORS, 2)  # whatever the fuzz's last bytes left (its own Get Errors clear it)
        # A Set Target cut short by another command byte is a protocol error [4.e]: the
        # decoder still parses exactly after the flood.
        os.write(fd, bytes([0x84, servo, 0x70]) + RESYNC)
        first = ask(GET_ERRORS, 2)
        assert len(first) == 2
        assert (first[0] | first[1] << 8) & PROTOCOL_ERROR
        assert ask(GET_ERRORS, 2) == b"\x00\x00"  # cleared by the read [4.e]
        # Speed and acceleration off (the fuzz may have set them), then Set Target 1500 us.
        os.write(fd, bytes([0x87, servo, 0, 0, 0x89, servo, 0, 0, 0x84, servo, 0x70, 0x2E]))
        assert ask(bytes([0x90, servo]), 2) == bytes([0x70, 0x17])  # 6000 = 0x1770, low first
        assert ask(GET_ERRORS, 2) == b"\x00\x00"
    finally:
        os.close(fd)
        stop.set()
        thread.join(10)
    assert not thread.is_alive() and "exception" not in result, result.get("exception")
    assert sent > 1_000_000  # the loop really was flooded
    assert result["replies_dropped"] > 0  # the unread replies overflowed the queue
    assert result["errors"] > 0
