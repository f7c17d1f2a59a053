"""``biobalance --version``, shell completion, and units in every command's ``--help``.

The version is checked against pyproject.toml (what a release is built from) and the
completion against the protocol the shells speak (typer's: the ``_BIOBALANCE_COMPLETE``
variable, bash's ``COMP_WORDS``/``COMP_CWORD``), through the installed ``biobalance`` script,
the way a shell calls it.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from biobalance.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = Path(sys.executable).with_name("biobalance")  # the console script pip installed
PYPROJECT_VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(SCRIPT), *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
    )


def test_version_is_the_projects():
    import biobalance

    r = run("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"biobalance {PYPROJECT_VERSION}\n"
    assert biobalance.__version__ == PYPROJECT_VERSION  # the package's constant agrees
    # Eager: it answers before a command would need its required options.
    r = run("--version", "simulate")
    assert (r.returncode, r.stdout) == (0, f"biobalance {PYPROJECT_VERSION}\n")


def test_top_level_help_lists_version_and_completion():
    r = run("--help")
    assert r.returncode == 0
    for option in ("--version", "--install-completion", "--show-completion"):
        assert option in r.stdout


def complete_bash(words: str) -> list[str]:
    """What bash would offer after ``words`` (the last word is the one being completed)."""
    r = run(
        env={
            "_BIOBALANCE_COMPLETE": "complete_bash",
            "COMP_WORDS": words,
            "COMP_CWORD": str(len(words.split()) - 1),
        }
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_bash_completion_offers_commands_and_options():
    commands = sorted(typer.main.get_command(app).commands)  # what --help lists
    assert sorted(complete_bash("biobalance ''")) == sorted(c for c in commands)
    assert complete_bash("biobalance sim") == ["simulate"]
    assert complete_bash("biobalance simulate --dur") == ["--duration"]
    assert "--command-rate" in complete_bash("biobalance run --comm")


def run_in_bash(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """The command typed at a bash prompt: typer detects the shell from the parent process
    (shellingham), so it must run under bash, whatever started the test suite (a second
    command, ``exit $?`` with the command's own status, keeps bash from exec'ing it in its
    own place)."""
    line = " ".join(shlex.quote(a) for a in (str(SCRIPT), *args)) + "; exit $?"
    return subprocess.run(
        ["bash", "-c", line],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
    )


def test_show_completion_prints_a_script_for_the_biobalance_command():
    r = run_in_bash("--show-completion")
    assert r.returncode == 0, r.stderr
    assert "_BIOBALANCE_COMPLETE=complete_bash" in r.stdout
    assert re.search(r"^complete .* biobalance$", r.stdout, re.MULTILINE)


def test_install_completion_writes_into_the_users_shell_files(tmp_path):
    # A throwaway HOME: the test must not touch the real ~/.bashrc.
    r = run_in_bash("--install-completion", env={"HOME": str(tmp_path)})
    assert r.returncode == 0, r.stderr
    bashrc = (tmp_path / ".bashrc").read_text()
    sourced = [shlex.split(ln)[1] for ln in bashrc.splitlines() if ln.startswith("source ")]
    assert sourced, bashrc
    script = Path(sourced[0])
    assert script.is_relative_to(tmp_path)  # under the (throwaway) home
    assert "_BIOBALANCE_COMPLETE=complete_bash" in script.read_text()


# ---- units in --help -------------------------------------------------------------------------

# A value an option takes is a physical quantity when it is a float (typer shows `<float>`, and
# releases before 0.27 `FLOAT`: both read as `<float>`) or
# when the option's name carries a unit (`--delay-ms`, `--sensor-noise-deg`). Its help must name
# the unit in brackets, as "[s]", "[N m]", "[rad]", "[Hz]".
UNIT_SUFFIX = re.compile(r"-(deg|rad|ms|s|us|hz|n|m|nm|kg)$")
# Floats that are pure numbers (ratios), each with the reason.
DIMENSIONLESS = {
    "--gain-scale": "a factor on Kp and Kd",
    "--speed": "a playback-speed factor",
}
# Help texts that still lack their unit, for their owners to fix. strict:
# a fixed one makes its command XPASS, which fails until it is taken off this list.
PENDING: dict[str, str] = {}  # command -> options still without a unit (none now)
OPTION_LINE = re.compile(r"^  (--[\w-]+)(?:, -\w)?(?: (<[^>]+>|[A-Z]+))?\s{2,}(.*)$")
BRACKETS = re.compile(r"\[([^\]]+)\]")


def option_helps(command: str) -> dict[str, tuple[str, str]]:
    """``--option -> (metavar, help text)`` as ``biobalance COMMAND --help`` prints them."""
    # One option per line: a terminal wide enough that click does not wrap the help.
    r = CliRunner().invoke(app, [command, "--help"], env={"COLUMNS": "1000"}, prog_name="bb")
    assert r.exit_code == 0, r.output
    found = {}
    for line in r.output.splitlines():
        m = OPTION_LINE.match(line)
        if m:
            metavar = m.group(2) or ""
            shown = f"<{metavar.lower()}>" if metavar.isupper() else metavar
            found[m.group(1)] = (shown, m.group(3))
    return found


def missing_units(command: str) -> list[str]:
    missing = []
    for option, (metavar, text) in option_helps(command).items():
        physical = metavar == "<float>" or UNIT_SUFFIX.search(option)
        if not physical or option in DIMENSIONLESS:
            continue
        units = [b for b in BRACKETS.findall(text) if not b.startswith(("default:", "required"))]
        if not units:
            missing.append(f"{option}: {text}")
    return missing


COMMANDS = sorted(typer.main.get_command(app).commands)


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=f"unit missing: {PENDING[c]}"))
        if c in PENDING
        else c
        for c in COMMANDS
    ],
)
def test_every_physical_option_names_its_unit(command):
    assert not missing_units(command), f"biobalance {command} --help"


def test_the_unit_check_can_fail():
    # The parser must see the options (a help layout it cannot read would pass everything).
    helps = option_helps("simulate")
    assert helps["--duration"][0] == "<float>" and "[s]" in helps["--duration"][1]
    assert "--delay-ms" in helps
