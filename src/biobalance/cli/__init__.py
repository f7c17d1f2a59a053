"""The ``biobalance`` command line (typer): one module per group of commands.

``main`` holds the app and the simulation commands; ``hardware`` (run, calibrate), ``emulate``,
``pipeline``, ``sweep`` (sweep, tune) and ``animate`` register theirs on it; ``options`` holds
the option types they share. Only this layer prints, parses arguments or calls ``sys.exit``.
"""

from biobalance.cli.main import app, main

__all__ = ["app", "main"]
