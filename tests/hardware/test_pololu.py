"""Pololu serial protocols and drivers (biobalance.hardware.pololu: maestro, ssc, minissc).

The expected bytes are written out by hand from the vendors' manuals (section cited at each),
not produced by the package, so these tests can fail:

[MAESTRO] Pololu Maestro Servo Controller User's Guide, 5.c "Command Protocols", 5.e "Serial
    Servo Commands", 4.e "Errors".
[SSC] Pololu Serial 8-Servo Controller User's Guide, "Mini SSC II mode", "Pololu mode",
    "Command 0: Set Parameters", "Command 4: Set Position, Absolute"; [FORUM] Pololu staff
    restating it on forum.pololu.com.

Driver tests run over a real pseudo-terminal: the driver writes to the slave end through
pyserial and the test reads the master end raw.
"""

from __future__ import annotations

import os
import random
import select
import threading
import time
import tty

import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biobalance.hardware import pololu as p
from biobalance.hardware.bus import SerialPort
from biobalance.hardware.pololu import (
    Maestro,
    PololuError,
    PololuTimeoutError,
    SscBoard,
    SscChain,
    UnsupportedCommandError,
    serial_load,
)

H = bytes.fromhex
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------------------------
# Maestro encodings: the guide's own examples
# --------------------------------------------------------------------------------------------


def test_maestro_set_target_examples():
    # [MAESTRO 5.e "Set Target"]: channel 2 to 1500 us (6000 quarter-us) is 84 02 70 2E
    assert p.maestro_set_target(2, 1500) == H("84 02 70 2e")
    # [MAESTRO 5.c "Compact Protocol"]: servo 0 to 1500 us is 84 00 70 2E
    assert p.maestro_set_target(0, 1500.0) == bytes([132, 0, 112, 46])
    # [MAESTRO 5.c "Pololu Protocol"]: the same for device number 12 is AA 0C 04 00 70 2E
    assert p.maestro_set_target(0, 1500, device=12) == H("aa 0c 04 00 70 2e")
    # quarter-microsecond resolution: 1500.25 us = 6001
    assert p.maestro_set_target(0, 1500.25) == H("84 00 71 2e")


def test_maestro_set_multiple_targets_example():
    # [MAESTRO 5.e "Set Multiple Targets"]: channel 3 to 0 (off) and channel 4 to 6000
    assert p.maestro_set_multiple_targets(3, [0, 1500]) == H("9f 02 03 00 00 70 2e")
    assert p.maestro_set_multiple_targets(3, [0, 1500], device=12) == H(
        "aa 0c 1f 02 03 00 00 70 2e"
    )


def test_maestro_other_command_formats():
    # [MAESTRO 5.e "Get Position"]: compact 0x90, channel; Pololu 0xAA, device, 0x10, channel
    assert p.maestro_get_position(0) == H("90 00")
    assert p.maestro_get_position(11, device=12) == H("aa 0c 10 0b")
    # [MAESTRO 5.e "Get Errors"]: compact 0xA1; Pololu 0xAA, device, 0x21
    assert p.maestro_get_errors() == H("a1")
    assert p.maestro_get_errors(device=12) == H("aa 0c 21")
    # [MAESTRO 5.e "Set Target"]: a target of 0 stops the pulses
    assert p.maestro_off(5) == H("84 05 00 00")
    # [MAESTRO 5.e "Set Speed"]: channel 5 to speed 140 is 87 05 0C 01
    assert p.maestro_set_speed(5, 140) == H("87 05 0c 01")


def test_maestro_replies_are_low_byte_first():
    # [MAESTRO 5.e "Get Position"]: position low 8 bits, then high 8 bits
    assert p.maestro_decode_position(bytes([0x70, 0x17])) == 6000
    assert p.maestro_decode_position(bytes([0xFF, 0x03])) == 1023
    # [MAESTRO 5.e "Get Errors"]: error bits 0-7, then bits 8-15; [4.e] bit 4 protocol error
    assert p.maestro_decode_errors(bytes([0x10, 0x01])) == 0x0110
    assert p.maestro_error_names(0x0110) == ["serial_protocol", "script_program_counter"]
    with pytest.raises(ValueError):
        p.maestro_decode_position(b"\x01")


def test_maestro_encoders_refuse_what_the_wire_cannot_carry():
    with pytest.raises(ValueError):
        p.maestro_set_target(128, 1500)  # channel is a 7-bit data byte
    with pytest.raises(ValueError):
        p.maestro_set_target(0, 4096)  # 16384 quarter-us needs 15 bits
    with pytest.raises(ValueError):
        p.maestro_set_target(0, float("nan"))
    with pytest.raises(ValueError):
        p.maestro_set_target(0, 1500, device=128)
    with pytest.raises(ValueError):
        p.maestro_set_multiple_targets(0, [])


# --------------------------------------------------------------------------------------------
# Serial 8-servo controller encodings
# --------------------------------------------------------------------------------------------


def test_ssc_minissc_command():
    # [SSC "Mini SSC II mode"]: 0xFF, servo number, position 0-254 (0xFF is the sync only)
    assert p.minissc_position(0, 254) == H("ff 00 fe")
    assert p.minissc_position(9, 127) == H("ff 09 7f")
    with pytest.raises(ValueError):
        p.minissc_position(0, 255)


def test_ssc_minissc_convention():
    # 127 is neutral, 0 / 254 are neutral -/+ range (stated convention, see pololu/wire.py)
    assert p.minissc_value(1500) == 127
    assert p.minissc_value(1000) == 0
    assert p.minissc_value(2000) == 254
    assert p.minissc_value(500, range_us=p.SSC_MINISSC_RANGE_180_US) == 0
    assert p.minissc_pulse(254, range_us=1000) == 2500
    with pytest.raises(ValueError):
        p.minissc_value(2100)


def test_ssc_pololu_mode_commands():
    # [SSC "Pololu mode"]: 0x80, device ID 0x01, command, servo, data; command 4 absolute in
    # 0.5 us units, data 1 = upper bits, data 2 = lower 7 bits: 1500 us = 3000 = 0x17 0x38
    assert p.ssc_pololu_set_absolute(1, 0, 1500) == H("80 01 04 00 17 38")
    assert p.ssc_pololu_set_absolute(1, 7, 250) == H("80 01 04 07 03 74")  # 500 = 3*128+116
    assert p.ssc_pololu_set_absolute(1, 15, 2750) == bytes([0x80, 1, 4, 15, 5500 >> 7, 5500 & 0x7F])
    # [FORUM "Understanding Pololu Mode"]: 80 01 04 00 00 00 is invalid, the range is 500-5500
    with pytest.raises(ValueError):
        p.ssc_pololu_set_absolute(1, 0, 0)
    # [SSC "Command 0: Set Parameters"; FORUM "New user"]: servo 0 on, forward, range 15 is
    # data byte 0x4F; 80 01 00 00 0F sets it off
    assert p.ssc_pololu_set_parameters(1, 0, True) == H("80 01 00 00 4f")
    assert p.ssc_pololu_set_parameters(1, 0, False) == H("80 01 00 00 0f")
    assert p.ssc_pololu_set_parameters(1, 3, True, reverse=True, range_value=0) == H(
        "80 01 00 03 60"
    )
    # command 3: 8-bit position, data 1 = bit 7, data 2 = bits 0-6
    assert p.ssc_pololu_set_position_8bit(1, 2, 200) == H("80 01 03 02 01 48")


def test_ssc_decoder_rejects_the_forum_users_bad_packet():
    # [FORUM "Pololu 8-channel servo controller help"]: 80 01 03 02 FE is wrong: bytes 2-6 must
    # be 0-0x7F. The 0xFE interrupts the packet: 4 bytes dropped, 0xFE unknown.
    d = p.SscDecoder()
    assert d.feed(H("80 01 03 02 fe")) == []
    assert d.errors == 5


# --------------------------------------------------------------------------------------------
# Decoders
# --------------------------------------------------------------------------------------------


def test_maestro_decoder_examples():
    d = p.MaestroDecoder()
    cmds = d.feed(H("84 02 70 2eaa 0c 04 00 70 2e9f 02 03 00 00 70 2e90 05 a1aa 0c 10 0b"))
    assert [(c.kind, c.protocol, c.device, c.channel, c.pulse_us) for c in cmds] == [
        ("set_target", "compact", None, 2, 1500.0),
        ("set_target", "pololu", 12, 0, 1500.0),
        ("set_off", "compact", None, 3, 0.0),
        ("set_target", "compact", None, 4, 1500.0),
        ("get_position", "compact", None, 5, None),
        ("get_errors", "compact", None, None, None),
        ("get_position", "pololu", 12, 11, None),
    ]
    assert d.errors == 0 and d.pending == 0


def test_maestro_decoder_device_filter_baud_byte_and_minissc():
    d = p.MaestroDecoder(device_number=12)
    # another Maestro's packet is ignored; a lone 0xAA (baud-rate indication) is no error
    cmds = d.feed(H("aa 0d 04 00 70 2eaa84 01 70 2eff 03 7f"))
    assert [(c.kind, c.channel, c.protocol) for c in cmds] == [
        ("set_target", 1, "compact"),
        ("set_target", 3, "minissc"),
    ]
    assert cmds[1].pulse_us == pytest.approx(1500.0)  # 8-bit 127 = the neutral [MAESTRO 5.e]
    assert d.errors == 0 and d.ignored == 6


def test_ssc_decoder_examples_and_board_numbering():
    d = p.SscDecoder()
    cmds = d.feed(
        H("80 01 04 08 17 3880 01 00 08 0fff 00 feff 18 00aa 0c 04 00 70 2e")
    )  # the last is a Maestro's packet: ignored
    got = [(c.kind, c.protocol, c.servo, c.pulse_us, c.on) for c in cmds]
    assert got == [
        ("set_target", "pololu", 8, 1500.0, None),
        ("set_parameters", "pololu", 8, None, False),
        ("set_target", "minissc", 0, 2000.0, None),
        # Mini SSC 24 = 16*1 + 8: board 1's output 0 over the 180-degree range
        ("set_target", "minissc", 16, 500.0, None),
    ]
    assert cmds[3].values == (24,)
    assert d.errors == 0 and d.ignored == 6


def _maestro_ops(device_st):
    ch = st.integers(0, 23)
    target = st.integers(0, p.MAESTRO_TARGET_MAX)
    single = st.tuples(st.just("target"), device_st, ch, target)
    multi = st.integers(0, 23).flatmap(
        lambda first: st.tuples(
            st.just("multi"),
            device_st,
            st.just(first),
            st.lists(target, min_size=1, max_size=24 - first),
        )
    )
    get = st.tuples(st.just("get"), device_st, ch)
    errs = st.tuples(st.just("errors"), device_st)
    return st.lists(st.one_of(single, multi, get, errs), max_size=20)


def _encode_maestro(op):
    """(bytes, expected [(kind, device, channel, raw)])"""
    kind, dev = op[0], op[1]
    if kind == "target":
        _, _, ch, t = op
        return (
            p.maestro_set_target(ch, t / 4, dev),
            [("set_off" if t == 0 else "set_target", dev, ch, t)],
        )
    if kind == "multi":
        _, _, first, ts = op
        return (
            p.maestro_set_multiple_targets(first, [t / 4 for t in ts], dev),
            [("set_off" if t == 0 else "set_target", dev, first + i, t) for i, t in enumerate(ts)],
        )
    if kind == "get":
        return p.maestro_get_position(op[2], dev), [("get_position", dev, op[2], None)]
    return p.maestro_get_errors(dev), [("get_errors", dev, None, None)]


def _ssc_ops():
    absolute = st.tuples(st.just("abs"), st.integers(0, 127), st.integers(500, 5500))
    params = st.tuples(
        st.just("par"), st.integers(0, 127), st.booleans(), st.booleans(), st.integers(0, 31)
    )
    mini = st.tuples(st.just("mini"), st.integers(0, 254), st.integers(0, 254))
    return st.lists(st.one_of(absolute, params, mini), max_size=20)


def _encode_ssc(op):
    if op[0] == "abs":
        _, s, v = op
        return p.ssc_pololu_set_absolute(1, s, v / 2), [("set_target", s, v, v / 2, None)]
    if op[0] == "par":
        _, s, on, rev, rng = op
        b = p.ssc_pololu_set_parameters(1, s, on, reverse=rev, range_value=rng)
        return b, [("set_parameters", s, b[-1], None, (on, rev, rng))]
    _, a, v = op
    wide = a % 16 >= 8
    pulse = 1500 + (v - 127) * (1000 if wide else 500) / 127
    return p.minissc_position(a, v), [("set_target", a - 8 if wide else a, v, pulse, None)]


def _ssc_seen(c):
    extra = (c.on, c.reverse, c.range_value) if c.kind == "set_parameters" else None
    return (c.kind, c.channel, c.raw, c.pulse_us, extra)


@FAST
@given(_maestro_ops(st.one_of(st.none(), st.integers(0, 127))), st.data())
def test_maestro_round_trip(ops, data):
    stream, expected = b"", []
    for op in ops:
        b, e = _encode_maestro(op)
        stream += b
        expected += e
    d = p.MaestroDecoder()
    cmds = []
    # fed in random pieces: the decoder is incremental
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        cmds += d.feed(stream[a:b])
    assert [(c.kind, c.device, c.channel, c.raw) for c in cmds] == expected
    for c in cmds:
        if c.kind == "set_target":
            assert c.pulse_us == c.raw / 4
    assert d.errors == 0 and d.pending == 0 and d.accepted == len(stream)


@FAST
@given(_ssc_ops())
def test_ssc_round_trip(ops):
    stream, expected = b"", []
    for op in ops:
        b, e = _encode_ssc(op)
        stream += b
        expected += e
    d = p.SscDecoder()
    cmds = [c for i in range(len(stream)) for c in d.feed(stream[i : i + 1])]  # byte by byte
    assert [_ssc_seen(c) for c in cmds] == [
        (k, s, raw, pytest.approx(pulse) if pulse is not None else None, extra)
        for k, s, raw, pulse, extra in expected
    ]
    assert d.errors == 0 and d.accepted == len(stream)


# garbage that cannot start a valid packet: data bytes, and unknown command bytes
MAESTRO_GARBAGE = [
    b for b in range(256) if b < 0x80 or (b not in p.MAESTRO_DATA_BYTES and b not in (0xAA, 0xFF))
]
SSC_GARBAGE = [b for b in range(256) if b not in (0x80, 0xAA, 0xFF)]


@FAST
@given(
    _maestro_ops(st.one_of(st.none(), st.integers(0, 127))),
    st.lists(st.lists(st.sampled_from(MAESTRO_GARBAGE), max_size=5), min_size=21, max_size=21),
)
def test_maestro_garbage_is_counted_and_skipped(ops, junk):
    stream, expected = bytes(junk[0]), []
    for op, j in zip(ops, junk[1:], strict=False):
        b, e = _encode_maestro(op)
        stream += b + bytes(j)
        expected += e
    n_junk = len(stream) - sum(len(_encode_maestro(op)[0]) for op in ops)
    d = p.MaestroDecoder()
    cmds = d.feed(stream)
    assert [(c.kind, c.device, c.channel, c.raw) for c in cmds] == expected
    assert d.errors == n_junk


@FAST
@given(
    _ssc_ops(),
    st.lists(st.lists(st.sampled_from(SSC_GARBAGE), max_size=5), min_size=21, max_size=21),
)
def test_ssc_garbage_is_counted_and_skipped(ops, junk):
    stream, expected = bytes(junk[0]), []
    for op, j in zip(ops, junk[1:], strict=False):
        b, e = _encode_ssc(op)
        stream += b + bytes(j)
        expected += e
    n_junk = len(stream) - sum(len(_encode_ssc(op)[0]) for op in ops)
    d = p.SscDecoder()
    cmds = d.feed(stream)
    assert [(c.kind, c.channel, c.raw) for c in cmds] == [e[:3] for e in expected]
    assert d.errors == n_junk


def test_interrupted_packet_is_dropped_and_the_next_one_decodes():
    d = p.MaestroDecoder()
    cmds = d.feed(H("84 02 7084 03 70 2eaa 0c 0490 01"))
    assert [(c.kind, c.channel) for c in cmds] == [("set_target", 3), ("get_position", 1)]
    assert d.errors == 6
    # a channel beyond the Maestro's count is malformed (the whole packet)
    d = p.MaestroDecoder(channels=6)
    assert d.feed(H("84 06 70 2e9f 02 05 70 2e 70 2e84 05 70 2e"))[0].channel == 5
    assert d.errors == 4 + 7
    # 8-servo controller: out-of-range absolute position, interrupted Mini SSC
    d = p.SscDecoder()
    cmds = d.feed(H("80 01 04 00 00 00ff 05ff 05 7f"))
    assert [(c.kind, c.channel, c.raw) for c in cmds] == [("set_target", 5, 127)]
    assert d.errors == 6 + 2


@pytest.mark.parametrize(
    "make",
    [
        p.MaestroDecoder,
        p.SscDecoder,
        lambda: p.MaestroDecoder(12, None, foreign_start_bytes=(0x80,)),
        lambda: p.SscDecoder(pololu_servos=range(8)),
    ],
)
def test_fuzz_100k_random_bytes_never_raises(make):
    rng = random.Random(1234)
    blob = rng.randbytes(100_000)
    d, whole = make(), make()
    cmds, i = [], 0
    while i < len(blob):
        n = rng.randint(1, 64)
        cmds += d.feed(blob[i : i + n])
        i += n
    # every byte accounted for, and piecewise feeding = one feed
    assert d.accepted + d.errors + d.ignored + d.pending == len(blob)
    assert cmds == whole.feed(blob)
    assert all(isinstance(c, p.Command) for c in cmds)


# --------------------------------------------------------------------------------------------
# Drivers over a real pseudo-terminal
# --------------------------------------------------------------------------------------------


@pytest.fixture
def pty_port():
    master, slave = os.openpty()
    tty.setraw(master)
    port = serial.Serial(os.ttyname(slave), baudrate=115200, timeout=0.2)
    try:
        yield port, master
    finally:
        port.close()
        os.close(slave)
        os.close(master)


def read_master(master: int, n: int, timeout: float = 1.0) -> bytes:
    """Exactly ``n`` bytes from the master end (fewer on timeout)."""
    out = b""
    end = time.monotonic() + timeout
    while len(out) < n:
        ready, _, _ = select.select([master], [], [], max(0.0, end - time.monotonic()))
        if not ready:
            break
        out += os.read(master, n - len(out))
    return out


def nothing_more(master: int) -> bool:
    return not select.select([master], [], [], 0.05)[0]


LIMITS = {c: (900.0, 2100.0) for c in range(24)}


def test_maestro_compact_bytes_on_the_wire(pty_port):
    port, master = pty_port
    m = Maestro(port, limits=LIMITS)
    sent = m.set_pulses({0: 1500, 1: 1500.25, 2: 2000, 7: 1000})
    want = H("9f 03 00 70 2e 71 2e 40 3e84 07 20 1f")  # 8000 = 0x40 + 0x3e<<7
    assert sent == want
    assert read_master(master, len(want)) == want and nothing_more(master)
    assert m.clamped == 0 and m.bytes_per_update() == 3 + 2 * 24  # all 24: one 0x9F
    m.off(7)
    assert read_master(master, 4) == H("84 07 00 00")


def test_maestro_pololu_protocol_on_the_wire(pty_port):
    port, master = pty_port
    m = Maestro(port, device_number=12, limits={0: (992, 2000)})
    m.set_pulses({0: 1500})
    assert read_master(master, 6) == H("aa 0c 04 00 70 2e") and nothing_more(master)  # [5.c]


def test_micro_maestro_has_no_set_multiple_targets(pty_port):
    port, master = pty_port
    m = Maestro(port, channels=6, limits={0: (992, 2000), 1: (992, 2000)})
    m.set_pulses({1: 1500, 0: 1500})
    assert read_master(master, 8) == H("84 00 70 2e 84 01 70 2e")
    assert m.bytes_per_update() == 8


def _answer(master: int, request: bytes, reply: bytes) -> threading.Thread:
    def run():
        got = read_master(master, len(request), timeout=2.0)
        if got == request:
            os.write(master, reply)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_maestro_read_position_and_errors(pty_port):
    port, master = pty_port
    m = Maestro(port, limits=LIMITS)
    t = _answer(master, H("90 03"), bytes([0xFF, 0x03]))
    assert m.read_position(3) == 1023
    t.join(2)
    t = _answer(master, H("a1"), bytes([0x10, 0x00]))
    assert m.errors() == p.MaestroErrorBits.SERIAL_PROTOCOL
    t.join(2)


def test_maestro_missing_or_short_reply_times_out(pty_port):
    port, master = pty_port
    m = Maestro(port, device_number=12, limits=LIMITS)
    t0 = time.monotonic()
    with pytest.raises(PololuTimeoutError, match="Get Position of channel 2"):
        m.read_position(2)
    elapsed = time.monotonic() - t0
    assert 0.15 < elapsed < 0.2 + 0.5  # within the port timeout (0.2 s), plus scheduling
    assert read_master(master, 4) == H("aa 0c 10 02")
    t = _answer(master, H("aa 0c 21"), b"\x01")  # one byte of two
    with pytest.raises(PololuTimeoutError, match="got 1 byte"):
        m.errors()
    t.join(2)
    port.timeout = None
    with pytest.raises(PololuError, match="no read timeout"):
        m.read_position(2)


def test_ssc_chain_bytes_on_the_wire(pty_port):
    port, master = pty_port
    boards = [(1, 0, "pololu", 8), SscBoard(1, 16, "minissc", 4), (1, 32, "minissc", 2)]
    limits = {0: (500, 2500), 3: (1000, 2000), 16: (1000, 2000), 17: (1000, 2000), 32: (1000, 2000)}
    chain = SscChain(port, boards, limits=limits)
    first = chain.set_pulses({0: 1500, 16: 2000, 32: 1000})
    want = H("80 01 00 00 4f80 01 04 00 17 38ff 10 feff 20 00")
    assert first == want and read_master(master, len(want)) == want
    # running: no power-on packet for servo 0 any more
    assert chain.set_pulses({0: 1500, 16: 1500}) == H("80 01 04 00 17 38ff 10 7f")
    read_master(master, 9)
    chain.off(0)
    assert read_master(master, 5) == H("80 01 00 00 0f")
    assert chain.set_pulses({0: 1000})[:5] == H("80 01 00 00 4f")  # back on first
    read_master(master, 11)
    assert chain.bytes_per_update() == 6 + 6 + 3 + 3 + 3
    with pytest.raises(UnsupportedCommandError):
        chain.off(16)
    assert nothing_more(master)


def test_ssc_chain_wide_minissc_and_board_checks():
    chain = SscChain(
        FakePort(), [SscBoard(1, 16, "minissc", 8, wide=True)], limits={16: (500, 2500)}
    )
    assert chain.frame({16: 2500}) == H("ff 18 fe")  # 180-degree servo number 16 + 8
    with pytest.raises(ValueError, match="multiple of 8"):
        SscChain(FakePort(), [(1, 4, "pololu", 4)], limits={})
    with pytest.raises(ValueError, match="same minissc"):
        SscChain(FakePort(), [(1, 0, "minissc", 8), (1, 0, "minissc", 2)], limits={})
    with pytest.raises(ValueError, match="outside what Pololu mode"):
        SscChain(FakePort(), [(1, 0, "pololu", 8)], limits={0: (100, 2000)})


# --------------------------------------------------------------------------------------------
# Limits: never a pulse outside them, unknown channels refused
# --------------------------------------------------------------------------------------------


class FakePort(SerialPort):
    timeout = 0.1

    def __init__(self) -> None:
        self.written = bytearray()

    def write(self, data: bytes) -> int:
        self.written += data
        return len(data)

    def read(self, size: int = 1) -> bytes:
        return b""


limit_pair = st.tuples(st.floats(500, 2500), st.floats(0.25, 1000)).map(
    lambda t: (t[0], min(2750.0, t[0] + t[1]))
)
requests = st.one_of(st.floats(allow_nan=False), st.floats(-1e4, 1e4))


@FAST
@given(
    st.dictionaries(st.integers(0, 23), limit_pair, min_size=1),
    st.data(),
    st.sampled_from([None, 12]),
)
def test_maestro_never_sends_outside_its_limits(limits, data, device):
    port = FakePort()
    m = Maestro(port, device_number=device, limits=limits)
    targets = data.draw(st.dictionaries(st.sampled_from(sorted(limits)), requests))
    m.set_pulses(targets)
    cmds = p.MaestroDecoder().feed(bytes(port.written))
    assert sorted(c.channel for c in cmds) == sorted(targets)
    for c in cmds:
        lo, hi = limits[c.channel]
        assert c.kind == "set_target" and lo <= c.pulse_us <= hi
        if lo <= targets[c.channel] <= hi:
            assert abs(c.pulse_us - targets[c.channel]) <= 0.25
    assert m.clamped == sum(
        not lo <= targets[c] <= hi for c, (lo, hi) in ((c, limits[c]) for c in targets)
    )


@FAST
@given(
    st.dictionaries(
        st.integers(0, 15),
        # limits inside the SSC protocol's 1000-2000 us, at least 8.5 us wide, built rather than
        # filtered (a filter rejecting a quarter of the draws trips hypothesis's health check)
        st.tuples(st.floats(1000.0, 1991.5), st.floats(8.5, 1000.0)).map(
            lambda t: (t[0], min(2000.0, t[0] + t[1]))
        ),
        min_size=1,
    ),
    st.data(),
)
def test_ssc_chain_never_sends_outside_its_limits(limits, data):
    port = FakePort()
    chain = SscChain(
        port,
        [(1, 0, "pololu", 8), (1, 16, "minissc", 8)],
        limits={(s if s < 8 else s + 8): lim for s, lim in limits.items()},
    )
    targets = data.draw(st.dictionaries(st.sampled_from(sorted(chain.limits)), requests))
    chain.set_pulses(targets)
    cmds = [c for c in p.SscDecoder().feed(bytes(port.written)) if c.kind == "set_target"]
    assert sorted(c.channel for c in cmds) == sorted(targets)
    for c in cmds:
        lo, hi = chain.limits[c.channel]
        assert lo <= c.pulse_us <= hi
    assert chain.clamped == sum(
        not chain.limits[s][0] <= t <= chain.limits[s][1] for s, t in targets.items()
    )


def test_drivers_refuse_channels_without_limits_and_nan():
    port = FakePort()
    m = Maestro(port, limits={0: (1000, 2000)})
    with pytest.raises(ValueError, match="channel 5"):
        m.set_pulses({0: 1500, 5: 1500})
    with pytest.raises(ValueError, match="channel 5"):
        m.off(5)
    with pytest.raises(ValueError, match="NaN"):
        m.set_pulses({0: float("nan")})
    chain = SscChain(port, [(1, 0, "pololu", 8)], limits={1: (1000, 2000)})
    with pytest.raises(ValueError, match="servo 2"):
        chain.set_pulses({2: 1500})
    assert port.written == b""  # nothing went out
    with pytest.raises(ValueError, match="channel 24"):
        Maestro(port, limits={24: (1000, 2000)})
    with pytest.raises(ValueError, match=r"no 0\.25 us step"):
        Maestro(port, limits={0: (1000.01, 1000.2)})


def test_clamping_counts_and_quantisation_stays_inside():
    port = FakePort()
    m = Maestro(port, limits={0: (1000.1, 1999.9)})
    m.set_pulses({0: 5000})
    m.set_pulses({0: -1})
    m.set_pulses({0: 1000.12})  # inside, but 4000.48 would round below the limit
    pulses = [c.pulse_us for c in p.MaestroDecoder().feed(bytes(port.written))]
    assert pulses == [1999.75, 1000.25, 1000.25]
    assert m.clamped == 2


def test_bytes_per_update_and_serial_load():
    m = Maestro(FakePort(), limits={c: (1000, 2000) for c in range(6)})
    assert m.bytes_per_update() == 3 + 2 * 6  # one Set Multiple Targets
    mp = Maestro(FakePort(), device_number=12, limits={c: (1000, 2000) for c in (0, 1, 5)})
    assert mp.bytes_per_update() == (5 + 2 * 2) + 6
    assert mp.bytes_per_update(1) == 6
    # [MAESTRO 5.e]: 24 targets at 115.2 kbps, Pololu protocol, take 4.6 ms in one command
    m24 = Maestro(FakePort(), device_number=12, limits={c: (1000, 2000) for c in range(24)})
    assert m24.bytes_per_update() * 10 / 115200 == pytest.approx(4.6e-3, abs=0.05e-3)
    assert serial_load(15, 1000, 115200) == pytest.approx(15 * 1000 * 10 / 115200)
