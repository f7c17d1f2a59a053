"""One owner per port and per link: a serial port is opened exclusively (a second ``run`` on
it is refused in one line), and ``emulate --link`` never replaces, takes over or deletes a
path it did not create."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from biobalance.config.errors import InputError
from biobalance.hardware import link as hwlink
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.emulator import server

MAESTRO = example_path("maestro")


def test_a_second_run_on_a_port_in_use_is_refused(tmp_path):
    master, slave = os.openpty()
    name = os.ttyname(slave)
    first = hwlink.open_serial(name, load_hardware(MAESTRO))  # the first run
    try:
        r = subprocess.run(
            [sys.executable, "-m", "biobalance.cli", "run", "--hardware", str(MAESTRO),
             "--port", name, "--duration", "1", "--log", str(tmp_path / "log")],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        first.close()
        os.close(master)
        os.close(slave)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {name}: in use"), line
    assert not (tmp_path / "log").exists()


def test_the_port_is_free_again_once_closed():
    master, slave = os.openpty()
    try:
        hw = load_hardware(MAESTRO)
        hwlink.open_serial(os.ttyname(slave), hw).close()
        hwlink.open_serial(os.ttyname(slave), hw).close()  # not refused
        with pytest.raises(InputError, match="in use"):
            port = hwlink.open_serial(os.ttyname(slave), hw)
            try:
                hwlink.open_serial(os.ttyname(slave), hw)
            finally:
                port.close()
    finally:
        os.close(master)
        os.close(slave)


def test_emulate_refuses_an_existing_symlink_and_leaves_it(tmp_path):
    link = tmp_path / "by-id-link"
    target = tmp_path / "the-real-device"
    target.write_text("")
    link.symlink_to(target)
    with pytest.raises(InputError, match=r"exists \(a symlink to .*refusing to replace it"):
        server.open_link(link)
    assert os.readlink(link) == str(target)  # untouched


def test_emulate_removes_only_a_link_that_is_still_its_own(tmp_path):
    link = tmp_path / "robot.tty"
    master, slave = server.open_link(link)
    assert os.readlink(link) == os.ttyname(slave)
    link.unlink()  # someone else's link now stands there
    link.symlink_to(tmp_path / "theirs")
    server._close([server._Line(link, master, slave, None, server.OutputFifo())])
    assert os.readlink(link) == str(tmp_path / "theirs")
    link.unlink()
    master, slave = server.open_link(link)
    server._close([server._Line(link, master, slave, None, server.OutputFifo())])
    assert not link.is_symlink()  # its own link is removed


def test_a_second_emulator_on_one_link_is_refused(tmp_path):
    link = tmp_path / "robot.tty"
    master, slave = server.open_link(link)  # the first emulator
    try:
        r = subprocess.run(
            [sys.executable, "-m", "biobalance.cli", "emulate", "--hardware", str(MAESTRO),
             "--link", str(link), "--duration", "0.1"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        assert "refusing to replace it" in r.stderr and "Traceback" not in r.stderr
        assert os.readlink(link) == os.ttyname(slave)  # still the first one's
    finally:
        server._close([server._Line(link, master, slave, None, server.OutputFifo())])
