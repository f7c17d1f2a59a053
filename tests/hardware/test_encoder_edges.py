"""The vendor encoders at their edges: each range's first and last accepted value and the
first refused one, each refusal naming what it refused, a non-default Mini SSC convention,
the Pololu protocol's device byte, and the Maestro's baud register."""

from __future__ import annotations

import pytest

from biobalance.hardware.pololu.maestro import (
    maestro_decode_errors,
    maestro_decode_position,
    maestro_error_names,
    maestro_off,
    maestro_reply,
    maestro_set_speed,
)
from biobalance.hardware.pololu.maestro_usb import BAUD_CLOCK_HZ, baud_from_spbrg
from biobalance.hardware.pololu.wire import minissc_position, minissc_value


def test_set_speed_accepts_0_to_16383_and_refuses_past_them():
    """Compact protocol: 0x87, channel, speed low 7 bits, high 7 bits [MAESTRO 5.e]."""
    assert maestro_set_speed(1, 0) == bytes([0x87, 1, 0, 0])
    assert maestro_set_speed(1, 0x3FFF) == bytes([0x87, 1, 0x7F, 0x7F])
    for bad in (-1, 0x4000):
        with pytest.raises(ValueError, match=rf"^speed must be in 0\.\.16383, got {bad}$"):
            maestro_set_speed(1, bad)


def test_set_speed_with_a_device_number_is_the_pololu_protocol():
    """Pololu protocol: 0xAA, device, command without its top bit, then the data."""
    assert maestro_set_speed(1, 5, device=12) == bytes([0xAA, 12, 0x07, 1, 5, 0])


def test_a_get_position_reply_of_the_wrong_length_is_named():
    assert maestro_decode_position(bytes([0x70, 0x17])) == 6000
    with pytest.raises(ValueError, match=r"^a Get Position reply is 2 bytes, got 1$"):
        maestro_decode_position(b"\x01")


def test_minissc_refusals_name_the_servo_number_or_the_position():
    assert minissc_position(254, 254) == bytes([0xFF, 254, 254])
    with pytest.raises(ValueError, match=r"^servo number must be in 0\.\.254, got 255$"):
        minissc_position(255, 0)
    with pytest.raises(ValueError, match=r"^position must be in 0\.\.254, got 255$"):
        minissc_position(0, 255)


def test_minissc_value_uses_the_convention_it_is_given():
    """127 + 127 (p - neutral) / range: 1600 us around 1400 +- 500 is 127 + 50.8 -> 178."""
    assert minissc_value(1500) == 127
    assert minissc_value(1600, neutral_us=1400.0, range_us=500.0) == 178
    assert minissc_value(1600, neutral_us=1500.0, range_us=250.0) == 178
    with pytest.raises(
        ValueError, match=r"^pulse 2100 us is outside the Mini SSC span 1000\.\.2000 us$"
    ):
        minissc_value(2100)
    with pytest.raises(ValueError, match=r"span 700\.\.1700 us$"):
        minissc_value(1800, neutral_us=1200.0, range_us=500.0)


def test_the_baud_register_is_the_clock_over_spbrg_plus_one():
    assert BAUD_CLOCK_HZ == 12_000_000
    assert baud_from_spbrg(0) == 0  # 0: no fixed baud rate (autodetect)
    assert baud_from_spbrg(1) == 6_000_000
    assert baud_from_spbrg(103) == 115_385  # 12 MHz / 104, rounded
    assert baud_from_spbrg(1249) == 9600


def test_a_get_errors_reply_of_the_wrong_length_is_named():
    assert maestro_decode_errors(bytes([0x01, 0x02])) == 0x0201
    with pytest.raises(ValueError, match=r"^a Get Errors reply is 2 bytes, got 3$"):
        maestro_decode_errors(b"\x00\x00\x00")


def test_the_emulators_reply_is_low_byte_then_high_byte():
    assert maestro_reply(6000) == bytes([0x70, 0x17])
    assert maestro_reply(0xABCD) == bytes([0xCD, 0xAB])
    assert maestro_decode_position(maestro_reply(0x1FFF)) == 0x1FFF


def test_error_names_name_the_known_bits_and_number_the_rest_of_sixteen():
    """Bits 0-8 have names [MAESTRO 4.e]; 9-15 are numbered; nothing past bit 15 exists."""
    names = maestro_error_names(0xFFFF)
    assert names[:2] == ["serial_signal", "serial_overrun"] and len(names) == 16
    assert names[9:] == [f"bit {i}" for i in range(9, 16)]
    assert maestro_error_names(1 << 15) == ["bit 15"]
    assert maestro_error_names((1 << 16) | 1) == ["serial_signal"]
    assert maestro_error_names(0) == []


def test_off_is_a_target_of_zero_in_either_protocol():
    assert maestro_off(3) == bytes([0x84, 3, 0, 0])
    assert maestro_off(3, device=12) == bytes([0xAA, 12, 0x04, 3, 0, 0])


def test_minissc_value_refuses_a_pulse_that_is_not_finite_and_a_range_that_is_not_positive():
    with pytest.raises(ValueError, match=r"^pulse must be finite, got nan$"):
        minissc_value(float("nan"))
    with pytest.raises(ValueError, match=r"^range_us must be > 0, got 0.0$"):
        minissc_value(1500.0, range_us=0.0)
    assert minissc_value(1500.25, range_us=0.5) == 190  # 127 + 127 x 0.25 / 0.5 = 190.5: to even


def test_set_multiple_targets_refuses_no_targets_and_channels_past_127():
    from biobalance.hardware.pololu.maestro import maestro_set_multiple_targets

    assert maestro_set_multiple_targets(127, [1500.0]) == bytes([0x9F, 1, 127, 0x70, 0x2E])
    with pytest.raises(ValueError, match=r"^Set Multiple Targets needs at least one target$"):
        maestro_set_multiple_targets(0, [])
    with pytest.raises(ValueError, match=r"^first channel must be in 0\.\.127, got 128$"):
        maestro_set_multiple_targets(128, [1500.0])
    with pytest.raises(ValueError, match=r"^number of targets must be in 1\.\.1, got 2$"):
        maestro_set_multiple_targets(127, [1500.0, 1500.0])


def test_a_maestro_target_is_0_to_4095_75_us():
    from biobalance.hardware.pololu.maestro import maestro_target_units

    assert maestro_target_units(0.0) == 0 and maestro_target_units(4095.75) == 0x3FFF
    with pytest.raises(ValueError, match=r"^target 4096 us is outside 0\.\.4095\.75 us"):
        maestro_target_units(4096.0)
    with pytest.raises(ValueError, match=r"^target must be finite, got inf$"):
        maestro_target_units(float("inf"))


def test_a_maestro_commands_channel_and_device_number_are_7_bit():
    from biobalance.hardware.pololu.maestro import maestro_set_target

    assert maestro_set_target(127, 1500.0, device=127) == bytes([0xAA, 127, 0x04, 127, 0x70, 0x2E])
    with pytest.raises(ValueError, match=r"^channel must be in 0\.\.127, got 128$"):
        maestro_set_target(128, 1500.0)
    with pytest.raises(ValueError, match=r"^device number must be in 0\.\.127, got 128$"):
        maestro_set_target(0, 1500.0, device=128)
