"""``maestro-settings`` against a fake Maestro on USB, built from the request table Pololu
documents (pololu-usb-sdk Maestro/protocol.h, the Maestro User's Guide 4.b/4.d), not from
the driver: a vendor IN request 0x81 reads ``wLength`` bytes of the settings memory at offset
``wIndex``; a vendor OUT request 0x82 writes ``wValue`` as ``wIndex >> 8`` little-endian
bytes at offset ``wIndex & 0xFF``; 0x90 reinitializes. Offsets: serial mode 3, fixed baud
(SPBRG) 4-5, serial timeout 6-7 (10 ms units), channel c's home at 30 + 9c (2 bytes,
quarter-us, 0 = off), min at 32 + 9c and max at 33 + 9c (1 byte, 16 us units)."""

from __future__ import annotations

import pytest
from stand_ins import FakeMaestro
from typer.testing import CliRunner

from biobalance.cli.main import app
from biobalance.config.errors import InputError
from biobalance.hardware import safety
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.pololu import maestro_usb
from biobalance.hardware.pololu.maestro_usb import ChannelSettings, MaestroUsb


def test_read_the_factory_settings():
    st = MaestroUsb(FakeMaestro(), 24).read()
    assert st.serial_mode == "uart-detect-baud" and st.serial_timeout_s == 0.0
    assert st.channels[5] == ChannelSettings(home_us=0.0, min_us=992.0, max_us=2000.0)


def test_write_sets_the_bytes_pololu_documents():
    fake = FakeMaestro()
    MaestroUsb(fake, 24).write(
        serial_mode="uart-fixed-baud",
        baud=115200,
        serial_timeout_s=0.5,
        channels={3: ChannelSettings(0.0, 1000.0, 2000.0), 4: ChannelSettings(1500.0, 1010, 1990)},
    )
    m = fake.mem
    assert m[3] == 3
    assert int.from_bytes(m[4:6], "little") == 103  # 12 MHz / 115200 - 1 = 103.2
    assert int.from_bytes(m[6:8], "little") == 50  # 0.5 s in 10 ms units
    assert int.from_bytes(m[30 + 27 : 32 + 27], "little") == 0  # channel 3 home: off
    assert (m[32 + 27], m[33 + 27]) == (62, 125)  # 1000 us -> 992 (floor), 2000 us -> 2000
    assert int.from_bytes(m[30 + 36 : 32 + 36], "little") == 6000  # 1500 us in quarter-us
    assert (m[32 + 36], m[33 + 36]) == (63, 125)  # 1010 -> 1008 (floor), 1990 -> 2000 (ceil)
    assert fake.requests[-1] == 0x90  # reinitialized after writing


@pytest.fixture
def fake(monkeypatch):
    dev = FakeMaestro()
    monkeypatch.setattr(MaestroUsb, "find", classmethod(lambda cls, sn=None: cls(dev, 24)))
    return dev


def test_cli_sets_the_hardware_files_watchdog_then_shows_it(fake):
    hw = load_hardware(example_path("maestro"))
    r = CliRunner().invoke(
        app, ["maestro-settings", "--set", "--show", "--hardware", str(example_path("maestro"))]
    )
    assert r.exit_code == 0, r.output
    assert "serial timeout 0.5 s" in r.output
    assert int.from_bytes(fake.mem[6:8], "little") == 50
    for s in hw.servos:  # every servo channel's home off, limits around the file's
        base = 9 * s.channel
        assert int.from_bytes(fake.mem[30 + base : 32 + base], "little") == 0
        assert 16 * fake.mem[32 + base] <= s.min_us and 16 * fake.mem[33 + base] >= s.max_us
    # ... and `run` reading it over USB agrees it is on.
    dev = MaestroUsb.find()
    data = hw.model_dump()
    data["boards"][0]["serial_timeout_s"] = None
    from biobalance.hardware.config import validate_hardware

    state = safety.device_watchdog(validate_hardware(data), lambda b: dev.serial_timeout_s())
    assert state.ok and "off 0.5 s after the last command (read from the device" in state.line


def test_cli_without_pyusb_backend_says_so_in_one_line(monkeypatch):
    import types

    class NoBackendError(Exception):
        pass

    def find(**_k):
        raise NoBackendError

    core = types.SimpleNamespace(find=find, NoBackendError=NoBackendError)
    monkeypatch.setattr(maestro_usb, "require", lambda *a: core)
    r = CliRunner().invoke(app, ["maestro-settings", "--show"])
    # The InputError reaches biobalance's entry point, which prints it and exits 2.
    assert isinstance(r.exception, InputError)
    assert "no USB backend" in str(r.exception) and "\n" not in str(r.exception)
