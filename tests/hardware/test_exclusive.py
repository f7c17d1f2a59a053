"""One owner per port and per link: a serial port is opened exclusively (a second ``run`` on
it is refused in one line), ``emulate --link`` never replaces, takes over or deletes a path
it did not create, and its lock file (``hardware/link_lock.py``) refuses a second emulator
while a killed one's leaves the next emulator free."""

from __future__ import annotations

import os
import signal
import sys
import time

import cli_process
import pytest

from biobalance.config.errors import InputError
from biobalance.hardware import link as hwlink
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.emulator import server
from biobalance.hardware.link_lock import link_lock_path
from biobalance.io.lock_file import LOCK_MARKER

MAESTRO = example_path("maestro")


def test_a_second_run_on_a_port_in_use_is_refused(tmp_path):
    master, slave = os.openpty()
    name = os.ttyname(slave)
    first = hwlink.open_serial(name, load_hardware(MAESTRO))  # the first run
    try:
        r = cli_process.run(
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
    assert not link_lock_path(link).exists()  # and no lock file left beside it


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
        r = cli_process.run(
            [sys.executable, "-m", "biobalance.cli", "emulate", "--hardware", str(MAESTRO),
             "--link", str(link), "--duration", "0.1"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        line = r.stderr.strip()
        assert "\n" not in line, line
        assert line.startswith(f"error: {link}: in use by another emulator (pid {os.getpid()})")
        assert os.readlink(link) == os.ttyname(slave)  # still the first one's
    finally:
        server._close([server._Line(link, master, slave, None, server.OutputFifo())])


def _close(link, master, slave):
    server._close([server._Line(link, master, slave, None, server.OutputFifo())])


def test_a_second_run_on_an_emulator_link_is_refused(tmp_path):
    link = tmp_path / "robot.tty"
    master, slave = server.open_link(link)
    hw = load_hardware(MAESTRO)
    try:
        first = hwlink.open_serial(str(link), hw)  # the first run, on the link's path
        try:
            with pytest.raises(InputError, match=f"{link}: in use by another process"):
                hwlink.open_serial(str(link), hw)
        finally:
            first.close()
    finally:
        _close(link, master, slave)
    assert not link.is_symlink() and not link_lock_path(link).exists()  # nothing left


def _killed_emulator(link):
    """A process that makes the link and is then killed with SIGKILL (no clean-up of its
    own); forked, so that it starts in milliseconds."""
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: hold the link until killed
        try:
            server.open_link(link)
            os.write(ready_w, b"ready")
            time.sleep(60)
        finally:
            os._exit(1)
    os.close(ready_w)
    try:
        assert os.read(ready_r, 5) == b"ready"
        target = os.readlink(link)
        with pytest.raises(InputError, match=f"in use by another emulator \\(pid {pid}\\)"):
            server.open_link(link)  # refused while it lives
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(ready_r)
    assert os.readlink(link) == target and link_lock_path(link).is_file()  # left behind
    return target


def test_a_killed_emulators_link_is_refused_by_run_and_free_for_the_next_emulator(tmp_path):
    link = tmp_path / "robot.tty"
    target = _killed_emulator(link)
    t0 = time.monotonic()
    with pytest.raises(InputError, match=f"no longer running \\(to {target}\\)"):
        hwlink.open_serial(str(link), load_hardware(MAESTRO))
    assert time.monotonic() - t0 < 0.1  # a free lock is seen at once, not waited for
    master, slave = server.open_link(link)  # the kernel released the dead one's flock
    try:
        assert os.readlink(link) == os.ttyname(slave)
        with pytest.raises(InputError, match="in use by another emulator"):
            server.open_link(link)
    finally:
        _close(link, master, slave)
    assert not link.is_symlink() and not link_lock_path(link).exists()


def test_a_stale_lock_file_never_lets_the_emulator_replace_another_path(tmp_path):
    link = tmp_path / "by-id-link"
    link.symlink_to(tmp_path / "the-real-device")
    # free, of a biobalance emulator, naming another target
    link_lock_path(link).write_text(f"{LOCK_MARKER}\n999999 /dev/pts/999\n")
    with pytest.raises(InputError, match="refusing to replace it"):
        server.open_link(link)
    assert os.readlink(link) == str(tmp_path / "the-real-device")
