"""A binary (non-UTF-8) TOML file to every command that reads one, and a non-UTF-8 output
path to every command that writes: one line naming the file or the option, exit 2, nothing
written. In process (each is refused before any run)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from one_line_refusal import refused as _refused

from biobalance.hardware.config import example_path

ROOT = Path(__file__).resolve().parents[2]
MAESTRO = str(example_path("maestro"))
BINARY = b"\xff\xfe[\x00s\x00]\x00\x80\x81"  # a UTF-16 byte order mark, then bytes


@pytest.mark.parametrize(
    "args",
    [
        ["params", "--params", "{bin}"],
        ["simulate", "--params", "{bin}", "--out", "{out}"],
        ["simulate", "--actuators", "servo", "--hardware", MAESTRO, "--physical", "{bin}",
         "--out", "{out}"],
        ["pipeline", "--hardware", "{bin}", "--torque", "0.1,0,0"],
        ["emulate", "--hardware", "{bin}", "--link", "{out}"],
        ["emulate", "--hardware", MAESTRO, "--params", "{bin}", "--link", "{out}"],
        ["reproduce", "--params", "{bin}", "--out", "{out}"],
        ["tune", "--params", "{bin}", "--out", "{out}"],
        ["sweep", "--spec", "{bin}", "--out", "{out}"],
        ["run", "--hardware", "{bin}", "--duration", "1", "--log", "{out}"],
        ["identify", "--hardware", "{bin}", "--log", "{out}", "--out", "{out}.toml"],
        ["calibrate", "--hardware", "{bin}"],
    ],
    ids=lambda a: " ".join(x for x in a if not x.startswith(("{", "/")))[:40],
)  # fmt: skip
def test_a_binary_toml_to_any_command_is_one_line(tmp_path, capsys, monkeypatch, args):
    binary = tmp_path / "file.toml"
    binary.write_bytes(BINARY)
    out = tmp_path / "out"
    argv = [a.replace("{bin}", str(binary)).replace("{out}", str(out)) for a in args]
    _refused(argv, capsys, monkeypatch, str(binary), "not UTF-8 text")
    assert not out.exists() and not out.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.toml"]


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "--duration", "0.05", "--out"],
        ["sweep", "--spec", str(ROOT / "examples" / "sweeps" / "gains.toml"),
         "--out"],
        ["run", "--hardware", MAESTRO, "--dry-run", "--duration", "0.1", "--log"],
        ["tune", "--budget", "2", "--out"],
        ["reproduce", "--out"],
    ],
    ids=lambda a: a[0],
)  # fmt: skip
def test_a_non_utf8_output_path_is_one_line(tmp_path, capsys, monkeypatch, args):
    out = os.fsdecode(os.path.join(os.fsencode(tmp_path), b"run\xff"))  # bytes, no text
    option = args[-1]
    _refused([*args, out], capsys, monkeypatch, f"{option} ", "run\\xff", "not UTF-8 text")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--duration", "nan", "emulate: --duration nan s is not in (0, 86400] s"),
        ("--duration", "-1", "emulate: --duration -1 s is not in (0, 86400] s"),
        ("--duration", "inf", "emulate: --duration inf s is not in (0, 86400] s"),
        ("--joint-damping", "-5", "emulate: --joint-damping -5 is not in [0, 100] N m s/rad"),
    ],
)
def test_emulate_refuses_a_duration_or_damping_out_of_range(
    tmp_path, capsys, monkeypatch, option, value, says
):
    link = tmp_path / "robot.tty"
    argv = ["emulate", "--hardware", MAESTRO, "--link", str(link), option, value]
    _refused(argv, capsys, monkeypatch, f"error: {says}")
    assert list(tmp_path.iterdir()) == []  # no link, no lock file
