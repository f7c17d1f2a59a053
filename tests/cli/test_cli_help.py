"""Every command's --help in the user's words: no project history (issue numbers, SPEC
sections), no module paths, value names a user reads (NUMBER, PATH, BODY,FX,FZ,...) instead of
Python types, and the defaults that the options leave to the parameter file named."""

from __future__ import annotations

import re

import cli_process
import pytest
import typer
from click.testing import CliRunner

from biobalance.cli.main import app
from biobalance.cli.options import readable_metavars

COMMAND = readable_metavars(typer.main.get_command(app))
NAMES = sorted(COMMAND.commands)


def help_text(*args: str) -> str:
    r = CliRunner().invoke(COMMAND, [*args, "--help"], terminal_width=100)
    assert r.exit_code == 0, r.output
    return r.output


@pytest.mark.parametrize("name", NAMES)
def test_help_speaks_the_users_words(name):
    text = help_text(name)
    flat = " ".join(text.split())
    for word in ("issue", "SPEC", "helper", "draw 1"):
        assert word not in flat, (name, word)
    assert not re.search(r"\b[\w/]+\.py\b", flat), (name, re.findall(r"[\w/]+\.py", flat))
    options = text.split("Options:", 1)[1]
    assert not re.search(r"<(float|int|str|list\[[^>]*\]|Path)>", options), name


def test_main_help_lists_every_command():
    text = help_text()
    for name in NAMES:
        assert name in text


def test_options_that_defer_to_the_parameters_say_their_default():
    options = help_text("simulate").split("Options:", 1)[1]
    flat = " ".join(options.split())
    for option in ("--duration", "--gains", "--controller", "--feet", "--ic-ankle"):
        shown = re.split(r" --[a-z]", flat.split(f"{option} ", 1)[1], maxsplit=1)[0]
        assert "default" in shown, (option, shown)
    assert "--push BODY,FX,FZ,START,DURATION" in flat
    assert "--gains paper|searched" in flat and "--duration NUMBER" in flat
    assert "--log FOLDER" in " ".join(help_text("identify").split())


def test_the_console_script_shows_the_same_names():
    """`biobalance` itself (main()) applies them, not only this test's command."""
    import sys

    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "simulate", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "--duration NUMBER" in r.stdout and "<float>" not in r.stdout
