"""``biobalance params``: print the default parameter file, or check one and show the result."""

from __future__ import annotations

import re
import sys
import tomllib
from typing import Annotated, Any

import typer

from biobalance.cli.options import ParamsOpt
from biobalance.config.errors import InputError

__all__ = ["params_cmd", "register", "toml_with_marks"]

MARK = "  # <- set by "  # the comment that marks a key the user's file set


def toml_with_marks(params: dict[str, Any], overridden: set[str], source: str) -> str:
    """The validated parameters as TOML, each key the user's file set marked with a comment.

    Parameters
    ----------
    params : dict
        ``Params.model_dump()``: tables of keys.
    overridden : set of str
        Dotted keys (``controller.kp``) the file set.
    source : str
        The file's name, for the marks.

    Returns
    -------
    str
        TOML (written by tomli-w, so it reads back with ``tomllib`` to the same values), with
        ``# <- set by FILE`` after each overridden key.
    """
    import tomli_w

    lines = []
    section = ""
    for line in _inline_arrays(tomli_w.dumps(params).splitlines()):
        if line.startswith("[["):
            if line.strip("[]") in overridden:
                line += f"{MARK}{source}"
        elif line.startswith("["):
            section = line.strip("[]")
        elif "=" in line:
            key = line.split("=", 1)[0].strip()
            if f"{section}.{key}" in overridden:
                line += f"{MARK}{source}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def _inline_arrays(lines: list[str]) -> list[str]:
    """tomli-w writes every array one item per line; a parameter's three or six numbers read
    better on one line, as in data/params.toml."""
    out: list[str] = []
    block: list[str] = []
    depth = 0
    for line in lines:
        if not block and not line.rstrip().endswith("= ["):
            out.append(line)
            continue
        block.append(line.strip())
        depth += line.count("[") - line.count("]")
        if depth == 0:
            text = " ".join(block)
            text = re.sub(r",\s*\]", "]", text)
            out.append(re.sub(r"\[\s+", "[", text))
            block = []
    return out


def params_cmd(
    show: Annotated[bool, typer.Option("--show", help="Print the default parameter file.")] = False,
    params: ParamsOpt = None,
) -> None:
    """Print the default parameters (--show), or check a parameter file (--params FILE) and
    print the parameters it gives as TOML, its own keys marked."""
    from biobalance.config.errors import dotted_keys, read_toml
    from biobalance.config.params import default_text, load_params

    if params is not None:
        p = load_params(params)
        overridden = set(dotted_keys(read_toml(params, "parameter file")))
        text = toml_with_marks(p.model_dump(), overridden, params.name)
        if tomllib.loads(text) != p.model_dump():  # what is printed reads back as itself
            raise RuntimeError("params: the TOML written does not read back")  # a bug, not input
        sys.stdout.write(text)
        return
    if show:
        sys.stdout.write(default_text())
        return
    raise InputError("params: give --show or --params FILE")


def register(app: typer.Typer) -> None:
    """Add ``params`` to ``app``."""
    app.command("params")(params_cmd)
