"""The ``biobalance`` command line: the app, its commands, and the one error exit.

Bad input (a malformed parameter file, an unknown key, a robot file without the needed
joints, an impossible option) prints one line ``error: <what and where>`` on stderr and exits
with code 2, before anything is written. Each command lives in its own module and registers
itself here, in the order ``--help`` lists them.

``biobalance --version`` prints the installed distribution's version (importlib.metadata);
``biobalance --install-completion`` / ``--show-completion`` are typer's shell completion
(bash, zsh, fish, PowerShell), which completes commands, options and file paths.
"""

from __future__ import annotations

import sys
import warnings
from typing import Annotated

import typer

from biobalance.cli.experiments import register as add_experiments
from biobalance.cli.hardware import register as add_hardware
from biobalance.cli.identify import register as add_identify
from biobalance.cli.options import err, readable_metavars
from biobalance.cli.params import register as add_params
from biobalance.cli.pipeline import register as add_pipeline
from biobalance.cli.show import register as add_show
from biobalance.cli.simulate import register as add_simulate
from biobalance.cli.sweep import register as add_sweep
from biobalance.config.errors import InputError

__all__ = ["PROG", "app", "main", "run_cli"]

# The command's name for usage lines and completion scripts, also under `python -m biobalance.cli`
# (whose argv[0] would otherwise name the completion `__main__.py`).
PROG = "biobalance"

app = typer.Typer(
    # --install-completion / --show-completion (typer; the shell detected by shellingham).
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # Help texts carry units in brackets ("[s]", "[rad]"); rich markup would eat them.
    rich_markup_mode=None,
    help="Biomimetic balance control of a small humanoid robot (MuJoCo).",
)


def _print_version(value: bool) -> None:
    """Print ``biobalance VERSION`` and exit (eager: before any command or check runs)."""
    if not value:
        return
    from importlib.metadata import PackageNotFoundError, version

    try:
        text = version(PROG)  # the installed distribution's, the one pip reports
    except PackageNotFoundError:
        # A source tree on sys.path that was never installed: the package's own constant.
        # (Read from sys.modules: importing the package from inside it would be a cycle.)
        text = f"{sys.modules['biobalance'].__version__} (not installed)"
    typer.echo(f"{PROG} {text}")
    raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="Print the version and exit.",
        ),
    ] = False,
) -> None:
    # No docstring: the app's help= above is the text `biobalance --help` shows.
    pass


for _add in (
    add_simulate,
    add_experiments,
    add_params,
    add_pipeline,
    add_hardware,
    add_identify,
    add_show,
    add_sweep,
):
    _add(app)


def _one_line_engine_notes() -> None:
    """Show an :class:`~biobalance.sim.loop.EngineFallbackWarning` as one line on stderr.

    Matched by name, so that the command line does not import the simulation to start.
    """
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if category.__name__ == "EngineFallbackWarning":
            err.print(f"note: {message}", markup=False, highlight=False, soft_wrap=True)
            return
        default(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def main(args: list[str] | None = None) -> None:
    """Run the command line (``args``, else the process's); an InputError ends it with one line
    on stderr and exit code 2."""
    _one_line_engine_notes()
    try:
        readable_metavars(typer.main.get_command(app))(args=args, prog_name=PROG)
    except InputError as exc:
        err.print(f"error: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)


def run_cli(args: list[str]) -> int:
    """Run ``biobalance <args>`` in this process; the exit code it ends with (0 done, 2 bad
    input or usage, as :func:`main` gives)."""
    try:
        main(list(args))
    except SystemExit as exc:  # typer ends every run with sys.exit
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    return 0


if __name__ == "__main__":
    main()
