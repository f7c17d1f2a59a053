"""Optional parts of biobalance and the one-line error when one is missing.

The core (parameters, controller, MuJoCo simulation, analysis, files, figures, the CLI) needs
only what ``pip install biobalance`` brings. Each optional part is an *extra* (pyproject.toml);
code that needs one imports it through :func:`require`, so a missing extra ends a command with
one line naming the ``pip install`` to run (exit code 2), the way Gymnasium does for its own.

The same holds for the package's own modules: each subpackage re-exports its main public names
(python-control style: ``from biobalance.sim import simulate``), but importing a subpackage
must stay cheap: ``import biobalance.sim`` must not load MuJoCo, nor ``import
biobalance.control`` compile anything with numba, until a name is used. :func:`attach` gives a
package the module-level ``__getattr__`` and ``__dir__`` (PEP 562) that import a name's
defining module on first use, and its ``__all__`` (the same shape as ``lazy_loader.attach`` of
the Scientific Python ecosystem).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any

from biobalance.config.errors import InputError

__all__ = ["DISTRIBUTIONS", "EXTRAS", "MissingExtraError", "attach", "require"]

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


def attach(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """Module-level ``__getattr__``, ``__dir__`` and ``__all__`` for lazy re-exports.

    Parameters
    ----------
    package : str
        The package's ``__name__``; it must already be in ``sys.modules`` (call this from the
        package's ``__init__``).
    exports : mapping of str to str
        Public name -> the submodule that defines it, relative to ``package`` (``"loop"`` for
        ``biobalance.sim.loop``).

    Returns
    -------
    getattr : callable
        ``__getattr__(name)``: the name's value, imported once and then kept in the package's
        namespace; AttributeError for a name that is not exported.
    dir : callable
        ``__dir__()``: the package's names, the not yet imported exports included.
    all : list of str
        The exported names, sorted.

    Examples
    --------
    In ``biobalance/sim/__init__.py``::

        __getattr__, __dir__, __all__ = attach(__name__, {"simulate": "loop"})
    """
    namespace = sys.modules[package].__dict__

    def getattr_(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def dir_() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return getattr_, dir_, sorted(exports)
