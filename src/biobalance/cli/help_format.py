"""Readable value names in ``--help``: ``--duration NUMBER``, ``--out PATH``, not the Python
types typer would print (``<float>``, ``<list[str]>``).

An option that names its own ``metavar`` (``--push BODY,FX,FZ,START,DURATION``) keeps it;
every other option gets one from its type, and a choice keeps its choices.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, get_args, get_origin

import click

__all__ = ["TYPE_NAMES", "readable_metavars"]

# a value's Python type -> what --help shows for it
TYPE_NAMES = {float: "NUMBER", int: "INTEGER", str: "TEXT", Path: "PATH"}
_CLICK_NAMES = {"float": "NUMBER", "integer": "INTEGER", "text": "TEXT", "path": "PATH"}


def _name(param: click.Parameter) -> str | None:
    """The readable name of a parameter's value type; None for a choice (shown as its
    choices) or a type without one."""
    desc = getattr(param, "type_descriptor", None)
    if desc is None:  # typer before 0.21: click's own types
        if isinstance(param.type, click.Choice):
            return None
        return _CLICK_NAMES.get(param.type.name)
    if desc.is_choice:
        return None
    if desc.is_path:
        return "PATH"
    annotation = desc.annotation
    if get_origin(annotation) is list:
        (annotation,) = get_args(annotation)
    return TYPE_NAMES.get(annotation)


def readable_metavars(command: click.Command) -> click.Command:
    """Give every option of ``command`` (and its subcommands) a readable metavar where it
    has none.

    Parameters
    ----------
    command : click.Command
        The command line (``typer.main.get_command(app)``).

    Returns
    -------
    click.Command
        The same command, changed in place.
    """
    for param in command.params:
        if param.metavar is not None or getattr(param, "is_flag", False):
            continue
        if param.param_type_name == "argument":
            continue  # typer shows an argument as its name and what it is
        name = _name(param)
        if name is not None:
            param.metavar = name
    sub: Any = getattr(command, "commands", {})
    for child in sub.values():
        readable_metavars(child)
    return command
