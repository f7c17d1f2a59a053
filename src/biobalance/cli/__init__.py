"""The ``biobalance`` command line (typer): one module per group of commands.

``main`` holds the app; ``simulate``, ``experiments`` (reproduce, diagnose), ``params``,
``pipeline``, ``hardware`` (run, emulate, calibrate, maestro-settings; emulate's own module is
``emulate``), ``identify``, ``show`` (animate, view) and ``sweep`` (sweep, tune) register theirs
on it; ``options`` holds what several of them share (option types, checks, the Rerun
destinations, the progress bar). Only this layer prints, parses arguments or calls
``sys.exit``.
"""

from biobalance.cli.main import app, main

__all__ = ["app", "main"]
