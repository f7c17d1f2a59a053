"""What the servo controllers do if ``run`` dies: the Maestro's serial timeout as the
*device* holds it (read back over USB, in its 10 ms units), not as the file says."""

from __future__ import annotations

import cli_process
import pytest

from biobalance.cli import hardware as cli
from biobalance.config.errors import InputError
from biobalance.hardware import link, safety
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import example_path, load_hardware, validate_hardware
from biobalance.hardware.emulator.maestro_board import MaestroState
from biobalance.hardware.pololu.maestro_usb import MaestroUsb

MAESTRO = example_path("maestro")


def maestro_with(timeout_s):
    data = load_hardware(MAESTRO).model_dump()
    data["boards"][0]["serial_timeout_s"] = timeout_s
    return validate_hardware(data)


def test_a_file_timeout_that_rounds_to_zero_is_off():
    dog = safety.device_watchdog(maestro_with(0.004))
    assert not dog.ok and dog.can_have
    assert "the file's 0.004 s rounds to 0 in the device's 10 ms units" in dog.line


def test_a_file_timeout_is_said_in_the_devices_units_and_unverified_without_usb():
    dog = safety.device_watchdog(maestro_with(0.016), lambda b: None)
    assert dog.ok
    assert "'maestro' 0.02 s by the hardware file, not read from the device" in dog.line
    assert "unverified" in dog.line


def test_the_device_is_believed_over_the_file():
    dog = safety.device_watchdog(maestro_with(0.5), lambda b: 0.0)  # the device: off
    assert not dog.ok and "the device is set to off (read over USB)" in dog.line
    dog = safety.device_watchdog(maestro_with(0.5), lambda b: 0.25)
    assert not dog.ok and "the device is set to 0.25 s" in dog.line
    dog = safety.device_watchdog(maestro_with(0.5), lambda b: 0.5)
    assert dog.ok and "off 0.5 s after the last command (read from the device" in dog.line
    dog = safety.device_watchdog(maestro_with(None), lambda b: 0.3)
    assert dog.ok and "0.3 s" in dog.line


def test_an_ssc_has_no_device_watchdog():
    dog = safety.device_watchdog(load_hardware(example_path("pololu-ssc")))
    assert not dog.ok and not dog.can_have and "have no serial timeout" in dog.line


def test_the_emulated_maestro_counts_in_the_same_units():
    assert MaestroState(maestro_with(0.004)).serial_timeout_s == 0.0  # off, as the device
    assert MaestroState(maestro_with(0.016)).serial_timeout_s == pytest.approx(0.02)


class _UsbMaestro:
    """pyusb's ctrl_transfer over a settings memory: the serial timeout at bytes 6-7."""

    idProduct = 0x008C  # noqa: N815 (pyusb's attribute name)

    def __init__(self, units: int) -> None:
        self.mem = bytearray(256)
        self.mem[6:8] = units.to_bytes(2, "little")

    def ctrl_transfer(self, bm_request_type, b_request, w_value=0, w_index=0, data=None):
        assert bm_request_type == 0xC0 and b_request == 0x81
        return bytes(self.mem[w_index : w_index + data])


def _run_on_a_usb_maestro(monkeypatch, hardware, tmp_path, units: int) -> None:
    """``run`` (in process) with a Maestro on USB whose serial timeout is ``units`` x 10 ms."""
    dev = _UsbMaestro(units)
    monkeypatch.setattr(MaestroUsb, "find", classmethod(lambda cls, sn=None: cls(dev, 24)))
    cli.run(
        hardware, duration=0.1, log=tmp_path / "log", port="/dev/null", command_rate=50.0,
        joint_limit=30.0, watchdog_ms=50.0, max_overruns_pct=10.0, gain_scale=1.0,
        dry_run=False, rerun=False, rerun_save=None, adc_port=None,
        no_device_watchdog=False, realtime=False, params=None, excite=None,
    )  # fmt: skip


@pytest.mark.parametrize(("units", "refused"), [(0, True), (50, False)])
def test_run_reads_the_devices_timeout_over_usb(monkeypatch, tmp_path, units, refused):
    """maestro.toml says 0.5 s; the device says off (refused, one line, before any port is
    opened) or 0.5 s (the run goes on to open its port)."""

    def no_port(*_a):
        raise InputError("opened")

    monkeypatch.setattr(link, "open_serial", no_port)
    with pytest.raises(InputError) as info:
        _run_on_a_usb_maestro(monkeypatch, MAESTRO, tmp_path, units)
    if refused:
        assert "the device is set to off (read over USB)" in str(info.value)
    else:
        assert str(info.value) == "opened"
    assert not (tmp_path / "log").exists()


def test_run_refuses_a_file_timeout_that_rounds_to_zero(tmp_path):
    import sys

    text = MAESTRO.read_text()
    assert "serial_timeout_s = 0.5" in text
    hw = tmp_path / "hw.toml"
    hw.write_text(text.replace("serial_timeout_s = 0.5", "serial_timeout_s = 0.004"))
    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "run", "--hardware", str(hw), "--port",
         "/dev/null", "--duration", "1", "--log", str(tmp_path / "log")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "rounds to 0 in the device's 10 ms units" in line, line
    assert not (tmp_path / "log").exists()


def _run_on_a_bare_pty(tmp_path):
    """``run`` through the command line on a pty nothing answers: it prints what the device
    watchdog is, then stops at the first missing reading (exit 1)."""
    import os

    from typer.testing import CliRunner

    from biobalance.cli.main import app

    master, slave = os.openpty()
    try:
        return CliRunner().invoke(
            app,
            ["run", "--hardware", str(MAESTRO), "--port", os.ttyname(slave), "--duration",
             "0.2", "--log", str(tmp_path / "log")],
        )  # fmt: skip
    finally:
        os.close(master)
        os.close(slave)


def _no_pyusb(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "usb.core", None)  # import usb.core fails


def _no_device(monkeypatch):
    import usb.core

    monkeypatch.setattr(usb.core, "find", lambda **kw: iter(()))


def _no_backend(monkeypatch):
    import usb.core

    def find(**kw):
        raise usb.core.NoBackendError("No backend available")

    monkeypatch.setattr(usb.core, "find", find)


@pytest.mark.parametrize("no_usb", [_no_pyusb, _no_device, _no_backend])
def test_run_without_usb_never_claims_the_devices_timeout(monkeypatch, tmp_path, no_usb):
    """No pyusb, no Maestro on USB, no libusb: run says the file's 0.5 s, unverified, and
    nothing of what the device holds."""
    no_usb(monkeypatch)
    r = _run_on_a_bare_pty(tmp_path)
    assert r.exit_code == 1, r.output  # the bare pty never answers: the watchdog stops it
    dog = next(line for line in r.stderr.splitlines() if line.startswith("device watchdog"))
    assert dog == (
        "device watchdog: 'maestro' 0.5 s by the hardware file, not read from the device "
        "(no USB access): unverified"
    )


def test_run_with_usb_says_what_the_device_holds(monkeypatch, tmp_path):
    """The same run with a Maestro on USB (the fake one, Pololu's request table) set to
    0.5 s: the line is the device's, read over USB."""
    import usb.core

    from tests.stand_ins import FakeMaestro

    fake = FakeMaestro()
    fake.mem[6:8] = (50).to_bytes(2, "little")  # 50 x 10 ms
    monkeypatch.setattr(usb.core, "find", lambda **kw: iter([fake]))
    r = _run_on_a_bare_pty(tmp_path)
    assert r.exit_code == 1, r.output
    dog = next(line for line in r.stderr.splitlines() if line.startswith("device watchdog"))
    assert dog == (
        "device watchdog: 'maestro' switches its servos off 0.5 s after the last command "
        "(read from the device over USB)"
    )


def test_the_safe_stop_keeps_alive_the_timeout_the_device_holds(monkeypatch, tmp_path):
    """A hardware file that does not say its Maestro's serial timeout, a device set to 0.1 s
    (10 units, read over USB): the run is accepted, and its safe stop repeats the slack
    command every 0.05 s, half of what the device holds, not of what the file says."""
    text = MAESTRO.read_text()
    assert text.count("serial_timeout_s = 0.5\n") == 1
    hardware = tmp_path / "maestro-no-timeout.toml"
    hardware.write_text(text.replace("serial_timeout_s = 0.5\n", ""))
    assert load_hardware(hardware).boards[0].serial_timeout_s is None

    class Line(NullPort):
        def close(self) -> None:
            pass

    monkeypatch.setattr(link, "open_serial", lambda *_a: Line())
    built = {}
    file_only = link.ServoLink(load_hardware(hardware), NullPort())
    assert file_only.keepalive_s is None  # the file alone: no timeout to keep alive

    class Link(link.ServoLink):
        def __init__(self, *a, **kw) -> None:
            super().__init__(*a, **kw)
            built["keepalive_s"] = self.keepalive_s
            raise InputError("built")

    monkeypatch.setattr(link, "ServoLink", Link)
    with pytest.raises(InputError, match=r"^built$"):
        _run_on_a_usb_maestro(monkeypatch, hardware, tmp_path, 10)
    assert built["keepalive_s"] == pytest.approx(0.05)
