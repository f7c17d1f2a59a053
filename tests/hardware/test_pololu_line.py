"""What the Pololu controllers' serial lines share, and the emulator-side decoders, against
the vendors' byte layouts [MAESTRO 5.c-5.e; SSC "Pololu mode", "Mini SSC II mode"]: 14-bit
values as two 7-bit data bytes (the Maestro low bits first, the 8-servo controller high bits
first), a request and its reply within the port's timeout, and the decoders' accounting of
every byte fed (accepted, an error, ignored, or pending)."""

from __future__ import annotations

import pytest

from biobalance.hardware.pololu.wire import (
    PololuError,
    PololuTimeoutError,
    hi_lo7,
    lo7_hi7,
    request_reply,
)


def test_14_bit_values_as_two_7_bit_bytes_in_each_vendors_order():
    # Set Target 1500 us = 6000 quarter-us = 0x1770: 0x70, 0x2E [MAESTRO 5.e]
    assert lo7_hi7(6000) == (0x70, 0x2E)
    assert lo7_hi7(0x3FFF) == (0x7F, 0x7F) and lo7_hi7(0) == (0, 0)
    assert lo7_hi7(0x4080) == (0x00, 0x01)  # bit 14 and up are not sent
    # absolute 1500 us = 3000 half-us = 0b10111_0111000: 0x17, 0x38 [SSC "Command 4"]
    assert hi_lo7(3000) == (0x17, 0x38)
    assert hi_lo7(0x3FFF) == (0x7F, 0x7F) and hi_lo7(0x4080) == (0x01, 0x00)


class Port:
    def __init__(self, reply: bytes, timeout=0.05, resettable=True) -> None:
        self.timeout = timeout
        self.reply = reply
        self.written = bytearray()
        self.events: list[str] = []
        if resettable:
            self.reset_input_buffer = lambda: self.events.append("reset")

    def write(self, data) -> int:
        self.events.append("write")
        self.written += data
        return len(data)

    def read(self, n: int) -> bytes:
        self.events.append(f"read {n}")
        out, self.reply = self.reply[:n], self.reply[n:]
        return out


def test_a_request_clears_stale_input_writes_then_reads_its_reply():
    port = Port(b"\x01\x02\x03\x04")
    assert request_reply(port, b"\xa1", "Get Errors") == b"\x01\x02"
    assert port.events == ["reset", "write", "read 2"] and bytes(port.written) == b"\xa1"
    port = Port(b"\x01\x02\x03\x04", resettable=False)
    assert request_reply(port, b"\x90\x00\x90\x01", "Get Position", reply_bytes=4) == (
        b"\x01\x02\x03\x04"
    )
    assert port.events == ["write", "read 4"]


def test_a_short_reply_is_a_timeout_naming_the_request_and_the_port_timeout():
    with pytest.raises(
        PololuTimeoutError,
        match=r"^Get Errors: expected a 2-byte reply, got 1 byte\(s\) within the port timeout "
        r"of 0\.05 s \(is the controller powered, on this port, at this baud rate, and for "
        r"the Pololu protocol set to this device number\?\)$",
    ):
        request_reply(Port(b"\x01"), b"\xa1", "Get Errors")


def test_a_port_without_a_timeout_is_refused_before_writing():
    port = Port(b"\x01\x02", timeout=None)
    with pytest.raises(
        PololuError,
        match=r"^Get Position: the port has no read timeout \(port\.timeout is None\), so a "
        r"missing reply would block forever; open it with a timeout$",
    ) as e:
        request_reply(port, b"\x90\x00", "Get Position")
    assert not isinstance(e.value, PololuTimeoutError) and port.events == []
