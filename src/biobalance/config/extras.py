"""Optional parts of biobalance and the one-line error when one is missing.

The core (parameters, controller, MuJoCo simulation, analysis, files, figures, the CLI) needs
only what ``pip install biobalance`` brings. Each optional part is an *extra* (pyproject.toml);
code that needs one imports it through :func:`require`, so a missing extra ends a command with
one line naming the ``pip install`` to run (exit code 2), the way Gymnasium does for its own.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from biobalance.config.errors import InputError

__all__ = ["DISTRIBUTIONS", "EXTRAS", "MissingExtraError", "require"]

# extra -> what it is for (the modules each brings are named where they are required)
EXTRAS = {
    "hardware": "the robot's serial line and the Maestro's USB settings (pyserial, pyusb)",
    "sweep": "sweeps, Monte Carlo and tuning (pyarrow, dask, cma)",
    "viz": "videos and live views (imageio-ffmpeg, rerun-sdk)",
    "gym": "the Gymnasium environments (gymnasium)",
    "data": "runs and sweeps as pandas DataFrames (pandas, pyarrow)",
    "docs": "the documentation site (Sphinx, MyST-NB, numpydoc, Furo)",
}


# module -> the distribution pip installs it from, where the names differ
DISTRIBUTIONS = {"serial": "pyserial", "usb": "pyusb", "rerun": "rerun-sdk", "cma": "cma"}


class MissingExtraError(InputError, ImportError):
    """An optional part is not installed: an :class:`InputError` (one line, exit 2, on the
    command line) and an :class:`ImportError` (what ``try: import ... except ImportError``
    and ``pytest.importorskip`` expect of a module that cannot be imported)."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module``, or fail with the extra that provides it.

    Parameters
    ----------
    module : str
        The module to import, e.g. ``"pyarrow"``.
    extra : str
        The extra of :data:`EXTRAS` that installs it.
    what : str
        What needs it, for the message (e.g. ``"sweep"``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingExtraError
        ``<what> needs <distribution>: pip install 'biobalance[<extra>]'`` (the name pip
        knows: pyserial for ``serial``); an InputError and an ImportError.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}")
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        name = DISTRIBUTIONS.get(top, top)
        raise MissingExtraError(
            f"{what} needs {name}: pip install 'biobalance[{extra}]'", name=top
        ) from None
