"""The Maestro's USB settings at their edges: finding the one Maestro among USB devices the way
pyusb's ``usb.core.find`` answers (vendor id 0x1FFB, product ids 0x0089-0x008C for 6, 12, 18
and 24 channels), each refusal's message, the read-back of a subset of channels, and each
write limit's last accepted value and first refused one. The fake Maestro is the one built
from Pololu's request table (``stand_ins.FakeMaestro``)."""

from __future__ import annotations

import types

import pytest
import usb.core
from stand_ins import FakeMaestro

from biobalance.config.errors import InputError
from biobalance.config.extras import MissingExtraError
from biobalance.hardware.pololu import maestro_usb
from biobalance.hardware.pololu.maestro_usb import ChannelSettings, MaestroUsb


class _Device(FakeMaestro):
    """A USB device as pyusb lists it: vendor and product id, a serial number."""

    def __init__(self, vendor: int, product: int, serial: str | None) -> None:
        super().__init__()
        self.idVendor = vendor  # pyusb's attribute names
        self.idProduct = product
        self._sn = serial

    @property
    def serial_number(self) -> str:
        if self._sn is None:
            raise ValueError("The device has no langid (permission?)")
        if self._sn == "oserror":
            raise OSError("access denied")
        return self._sn


def _bus(monkeypatch, devices):
    """usb.core.find over ``devices`` as pyusb does: keyword matches on attributes; find_all
    gives an iterator of every match, otherwise the first match or None."""
    seen = []

    def find(find_all=False, **match):
        seen.append(find_all)
        hits = [d for d in devices if all(getattr(d, k) == v for k, v in match.items())]
        if find_all:
            return iter(hits)
        return hits[0] if hits else None

    monkeypatch.setattr(usb.core, "find", find)
    return seen


def test_find_takes_the_one_pololu_maestro_and_its_channel_count(monkeypatch):
    for product, channels in ((0x0089, 6), (0x008A, 12), (0x008B, 18), (0x008C, 24)):
        dev = _Device(0x1FFB, product, "0001")
        other_vendor = _Device(0x1234, 0x008A, "0002")  # same product id, another vendor
        other_product = _Device(0x1FFB, 0x0101, "0003")  # a Pololu device, not a Maestro
        seen = _bus(monkeypatch, [other_vendor, dev, other_product])
        found = MaestroUsb.find()
        assert found.device is dev and found.channels == channels
        assert seen == [True]


def test_find_by_serial_number_skips_devices_whose_number_cannot_be_read(monkeypatch):
    a, b = _Device(0x1FFB, 0x0089, "A1"), _Device(0x1FFB, 0x008C, "B2")
    hidden, denied = _Device(0x1FFB, 0x008A, None), _Device(0x1FFB, 0x008B, "oserror")
    _bus(monkeypatch, [hidden, a, denied, b])
    found = MaestroUsb.find("B2")
    assert found.device is b and found.channels == 24
    assert MaestroUsb.find(serial_number="A1").device is a


def test_find_refuses_none_or_several_in_one_line(monkeypatch):
    _bus(monkeypatch, [])
    with pytest.raises(
        InputError, match=r"^maestro-settings: 0 Maestros found on USB; need exactly one$"
    ):
        MaestroUsb.find()
    _bus(monkeypatch, [_Device(0x1FFB, 0x0089, "A"), _Device(0x1FFB, 0x008A, "B")])
    with pytest.raises(
        InputError,
        match=r"^maestro-settings: 2 Maestros found on USB; need exactly one "
        r"\(give --serial-number\)$",
    ):
        MaestroUsb.find()
    with pytest.raises(
        InputError,
        match=r"^maestro-settings: 0 Maestros found on USB with serial number C; need exactly "
        r"one$",
    ):
        MaestroUsb.find("C")


def test_find_without_a_backend_says_so(monkeypatch):
    def find(**_k):
        raise usb.core.NoBackendError("No backend available")

    monkeypatch.setattr(usb.core, "find", find)
    with pytest.raises(InputError) as e:
        MaestroUsb.find()
    assert str(e.value) == "maestro-settings: pyusb has no USB backend (install libusb-1.0)"
    assert e.value.__suppress_context__


def test_find_without_pyusb_names_the_extra(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "usb.core", None)  # import fails
    with pytest.raises(MissingExtraError) as e:
        MaestroUsb.find()
    assert str(e.value) == "maestro-settings needs pyusb: pip install 'biobalance[hardware]'"


def test_get_parameter_is_a_vendor_in_request_of_its_size():
    calls = []

    def ctrl_transfer(*args):
        calls.append(args)
        return bytes([0x34, 0x12])

    dev = MaestroUsb(types.SimpleNamespace(ctrl_transfer=ctrl_transfer), 6)
    assert dev.get_raw(6, 2) == 0x1234  # little-endian
    assert calls == [(0xC0, 0x81, 0, 6, 2)]
    with pytest.raises(
        InputError, match=r"^maestro-settings: parameter 3: 2 of 1 bytes came back$"
    ):
        dev.get_raw(3, 1)


def test_set_parameter_is_a_vendor_out_request_with_the_size_in_the_index():
    calls = []
    dev = MaestroUsb(types.SimpleNamespace(ctrl_transfer=lambda *a: calls.append(a)), 6)
    dev.set_raw(4, 2, 0xFFFF)
    dev.set_raw(3, 1, 0)
    dev.reinitialize()
    assert calls == [
        (0x40, 0x82, 0xFFFF, 4 + 512, None),
        (0x40, 0x82, 0, 3 + 256, None),
        (0x40, 0x90, 0, 0, None),
    ]
    with pytest.raises(ValueError, match=r"^parameter 4: 65536 does not fit 2 byte\(s\)$"):
        dev.set_raw(4, 2, 0x10000)
    with pytest.raises(ValueError, match=r"^parameter 3: -1 does not fit 1 byte\(s\)$"):
        dev.set_raw(3, 1, -1)
    dev.set_raw(3, 1, 255)
    with pytest.raises(ValueError, match=r"^parameter 3: 256 does not fit 1 byte\(s\)$"):
        dev.set_raw(3, 1, 256)


def test_read_gives_the_channels_asked_for_in_their_units():
    fake = FakeMaestro()
    fake.mem[3] = 3
    fake.mem[4:6] = (1249).to_bytes(2, "little")  # 12 MHz / 1250 = 9600 baud
    fake.mem[6:8] = (250).to_bytes(2, "little")  # 2.5 s
    fake.mem[30 + 9 * 2 : 32 + 9 * 2] = (6000).to_bytes(2, "little")  # 1500 us
    fake.mem[30 + 9 * 5 : 32 + 9 * 5] = (1).to_bytes(2, "little")  # ignore
    fake.mem[32 + 9 * 5], fake.mem[33 + 9 * 5] = 40, 160
    st = MaestroUsb(fake, 6).read(channels=[2, 5])
    assert (st.serial_mode, st.baud, st.serial_timeout_s) == ("uart-fixed-baud", 9600, 2.5)
    assert st.channels == {
        2: ChannelSettings(home_us=1500.0, min_us=992.0, max_us=2000.0),
        5: ChannelSettings(home_us=None, min_us=640.0, max_us=2560.0),
    }
    assert MaestroUsb(fake, 6).serial_timeout_s() == 2.5
    assert sorted(MaestroUsb(fake, 6).read().channels) == [0, 1, 2, 3, 4, 5]
    fake.mem[3] = 9
    assert MaestroUsb(fake, 6).read(channels=[]).serial_mode == "unknown (9)"


def test_a_channel_past_the_maestros_last_is_refused():
    dev = MaestroUsb(FakeMaestro(), 6)
    assert dev.read(channels=[0, 5]).channels[5].max_us == 2000.0
    for bad in (6, -1):
        with pytest.raises(
            InputError,
            match=rf"^maestro-settings: channel {bad} is outside this 6-channel Maestro$",
        ):
            dev.read(channels=[bad])


def test_each_serial_mode_name_writes_its_code():
    for code, name in maestro_usb.SERIAL_MODES.items():
        fake = FakeMaestro()
        MaestroUsb(fake, 6).write(serial_mode=name)
        assert fake.mem[3] == code
    with pytest.raises(
        InputError,
        match=r"^maestro-settings: serial mode 'uart' is not one of usb-dual-port, usb-chained, "
        r"uart-detect-baud, uart-fixed-baud$",
    ):
        MaestroUsb(FakeMaestro(), 6).write(serial_mode="uart")


def test_baud_200_to_250000_is_written_as_its_divider():
    for baud, spbrg in ((200, 59999), (250_000, 47)):
        fake = FakeMaestro()
        MaestroUsb(fake, 6).write(baud=baud)
        assert int.from_bytes(fake.mem[4:6], "little") == spbrg  # 12 MHz / baud - 1
    for bad in (199, 250_001):
        with pytest.raises(
            InputError, match=rf"^maestro-settings: baud {bad} is outside 200-250000$"
        ):
            MaestroUsb(FakeMaestro(), 6).write(baud=bad)


def test_serial_timeout_0_to_655_35_s_in_10_ms_steps():
    for seconds, units in ((0.0, 0), (655.35, 0xFFFF), (0.014, 1), (0.016, 2)):
        fake = FakeMaestro()
        fake.mem[6:8] = b"\x07\x07"
        MaestroUsb(fake, 6).write(serial_timeout_s=seconds)
        assert int.from_bytes(fake.mem[6:8], "little") == units
    for bad, shown in ((655.36, "655.36"), (-0.01, "-0.01")):
        with pytest.raises(
            InputError,
            match=rf"^maestro-settings: serial timeout {shown} s is outside 0-655\.35 s$",
        ):
            MaestroUsb(FakeMaestro(), 6).write(serial_timeout_s=bad)


def test_nothing_given_is_left_as_it_is_and_still_reinitialized():
    fake = FakeMaestro()
    before = bytes(fake.mem)
    MaestroUsb(fake, 6).write()
    assert bytes(fake.mem) == before and fake.requests == [0x90]


def test_channel_home_and_limits_edges():
    fake = FakeMaestro()
    MaestroUsb(fake, 6).write(
        channels={
            0: ChannelSettings(None, 0.0, 4080.0),  # ignore; the widest limits
            1: ChannelSettings(16383.75, 1000.0, 1000.0),  # the largest home; min == max
            2: ChannelSettings(0.5, 16.0, 16.0),  # 2 quarter-us: the smallest home after "ignore"
        }
    )
    m = fake.mem
    assert int.from_bytes(m[30:32], "little") == 1 and (m[32], m[33]) == (0, 255)
    assert int.from_bytes(m[39:41], "little") == 0xFFFF and (m[41], m[42]) == (62, 63)
    assert int.from_bytes(m[48:50], "little") == 2 and (m[50], m[51]) == (1, 1)
    for home, shown in ((0.25, "0.25"), (16384.0, "16384"), (-0.25, "-0.25")):
        with pytest.raises(InputError, match=rf"^maestro-settings: channel 3: home {shown} us$"):
            MaestroUsb(FakeMaestro(), 6).write(channels={3: ChannelSettings(home, 1000, 2000)})
    for lo, hi in ((-1.0, 2000.0), (1000.0, 4081.0), (2000.0, 1000.0)):
        fake = FakeMaestro()
        with pytest.raises(
            InputError,
            match=rf"^maestro-settings: channel 4: limits {lo:g}-{hi:g} us are outside "
            r"0-4080 us$",
        ):
            MaestroUsb(fake, 6).write(channels={4: ChannelSettings(0.0, lo, hi)})
        assert fake.requests == []  # refused before anything was written


# Each parameter's size in bytes, from Pololu's protocol.h (the SET request carries it in
# wIndex's high byte, the GET request as wLength): a request of another size reads or writes
# the neighbouring parameter's bytes.
SIZES = {3: 1, 4: 2, 6: 2} | {
    base + 9 * c: size for c in range(24) for base, size in ((30, 2), (32, 1), (33, 1))
}


class StrictMaestro(FakeMaestro):
    """The fake Maestro, refusing a request whose size is not its parameter's."""

    def ctrl_transfer(self, bm_request_type, b_request, w_value=0, w_index=0, data=None):
        if b_request == 0x81:
            assert data == SIZES[w_index], f"GET of parameter {w_index}: {data} bytes"
        if b_request == 0x82:
            size, parameter = w_index >> 8, w_index & 0xFF
            assert size == SIZES[parameter], f"SET of parameter {parameter}: {size} bytes"
        return super().ctrl_transfer(bm_request_type, b_request, w_value, w_index, data)


def test_every_request_has_its_parameters_size():
    fake = StrictMaestro()
    dev = MaestroUsb(fake, 24)
    dev.write(
        serial_mode="uart-fixed-baud",
        baud=9600,
        serial_timeout_s=1.0,
        channels={c: ChannelSettings(0.0, 992.0, 2000.0) for c in range(24)},
    )
    st = dev.read()
    assert (st.serial_mode, st.baud, st.serial_timeout_s) == ("uart-fixed-baud", 9600, 1.0)
    assert set(st.channels.values()) == {ChannelSettings(0.0, 992.0, 2000.0)}
    assert dev.serial_timeout_s() == 1.0
