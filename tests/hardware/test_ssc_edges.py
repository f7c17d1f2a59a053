"""The Pololu Serial 8-Servo Controller's chain at its edges, byte for byte against the
controller's manual [SSC "Pololu mode" Commands 0-5, "Mini SSC II mode"]: Pololu-mode frames
are 0x80, device 0x01, command, servo number, data; Set Parameters' data byte has bit 6 on,
bit 5 reversed, bits 0-4 the range (15 by default); Command 3's 8-bit position is data 1 =
bit 7, data 2 = bits 0-6; Mini SSC is 0xFF, servo number, position (three bytes)."""

from __future__ import annotations

import pytest

from biobalance.hardware.pololu.ssc import SscChain, UnsupportedCommandError
from biobalance.hardware.pololu.ssc import ssc_pololu_set_position_8bit as set_8bit


class Port:
    timeout = 0.1

    def __init__(self) -> None:
        self.out = bytearray()

    def write(self, data) -> int:
        self.out += data
        return len(data)


def test_the_8_bit_position_is_0_to_255_high_bit_first():
    assert set_8bit(1, 3, 0) == bytes([0x80, 0x01, 0x03, 0x03, 0x00, 0x00])
    assert set_8bit(1, 3, 255) == bytes([0x80, 0x01, 0x03, 0x03, 0x01, 0x7F])
    assert set_8bit(1, 7, 128) == bytes([0x80, 0x01, 0x03, 0x07, 0x01, 0x00])
    for bad in (-1, 256):
        with pytest.raises(ValueError, match=rf"^position must be in 0\.\.255, got {bad}$"):
            set_8bit(1, 3, bad)


def chain(port):
    """A Pololu-mode board at servo numbers 0-7 and a Mini SSC one at 16-31 (its outputs'
    keys 16-23)."""
    return SscChain(
        port,
        [(1, 0, "pololu", 8), (1, 16, "minissc", 8)],
        limits={0: (1000, 2000), 5: (1000, 2000), 16: (1000, 2000), 17: (1000, 2000)},
    )


def test_off_is_set_parameters_with_the_on_bit_clear_and_the_default_range():
    port = Port()
    c = chain(port)
    assert c.off(5) == bytes([0x80, 0x01, 0x00, 0x05, 0x0F])
    assert bytes(port.out) == bytes([0x80, 0x01, 0x00, 0x05, 0x0F])
    # switched off, the servo is sent "on" (0x4F) again before its next position
    assert c.set_pulses({5: 1500.0}) == bytes([0x80, 1, 0, 5, 0x4F, 0x80, 1, 4, 5, 0x17, 0x38])
    with pytest.raises(
        UnsupportedCommandError,
        match=r"^servo 16: its board is in Mini SSC II mode, which has no command to switch a "
        r"servo off \(use Pololu mode\)$",
    ):
        c.off(16)


def test_bytes_per_update_counts_6_per_pololu_servo_and_3_per_mini_ssc_one():
    c = chain(Port())
    assert c.bytes_per_update() == 6 + 6 + 3 + 3  # every servo with limits
    assert c.bytes_per_update(None) == 18
    assert [c.bytes_per_update(n) for n in range(5)] == [0, 6, 12, 15, 18]
