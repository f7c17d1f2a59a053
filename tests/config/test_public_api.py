"""The public API: the top-level names, cheap subpackage imports, numpydoc
docstrings on the core layers, and ``__all__`` in every module."""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys

import pytest

import biobalance

# The layers whose public API is documented here; the rest are owned elsewhere (see below).
CORE = ("biobalance", "config", "control", "sim", "analysis", "io")


def test_the_readme_names_import_from_the_top() -> None:
    from biobalance import load_params, load_robot, simulate, summarize, write_run

    assert load_params.__module__ == "biobalance.config.params"
    assert load_robot.__module__ == "biobalance.config.robot"
    assert simulate.__module__ == "biobalance.sim.loop"
    assert summarize.__module__ == "biobalance.analysis.outcome"
    assert write_run.__module__ == "biobalance.io.run_folder"


def test_the_top_level_all_names_every_lazy_name_and_the_version() -> None:
    """``__all__`` is written out for linters; it must name what ``__getattr__`` serves."""
    assert set(biobalance.__all__) == {*biobalance._API, "__version__"}
    assert "simulate" in dir(biobalance)
    with pytest.raises(AttributeError, match=r"^module 'biobalance' has no attribute 'nope'$"):
        _ = biobalance.nope


def test_subpackages_reexport_their_main_names() -> None:
    import biobalance.analysis
    import biobalance.config
    import biobalance.control
    import biobalance.io
    import biobalance.sim
    from biobalance.analysis import outcome
    from biobalance.config import params
    from biobalance.control import controller
    from biobalance.io import run_folder
    from biobalance.sim import loop

    assert biobalance.config.load_params is params.load_params
    assert biobalance.control.controller_step is controller.controller_step
    assert biobalance.sim.simulate is loop.simulate
    assert biobalance.analysis.summarize is outcome.summarize
    assert biobalance.io.write_run is run_folder.write_run
    assert "simulate" in dir(biobalance.sim)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = biobalance.sim.nope


def test_importing_a_subpackage_loads_neither_numba_nor_mujoco(tmp_path) -> None:
    """The subpackages' re-exports are lazy. (NUMBA_CACHE_DIR is set so that the top-level
    package's numba cache hook, which imports numba, stays out of the picture.)"""
    code = (
        "import sys, biobalance.config, biobalance.control, biobalance.sim, "
        "biobalance.analysis, biobalance.io\n"
        "print(sorted(m for m in ('numba', 'mujoco', 'pydantic') if m in sys.modules))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


# --- every module defines __all__ ---------------------------------------------------------------


def _modules() -> dict[str, str]:
    """Every module of the package -> its group: the subpackage it is in, or "biobalance"
    for the top-level package and its plain modules (trajectory)."""
    modules = {"biobalance": "biobalance"}
    for info in pkgutil.walk_packages(biobalance.__path__, "biobalance."):
        parts = info.name.split(".")
        if parts[-1] == "__main__":  # importing it would run the CLI
            continue
        inside = len(parts) > 2 or info.ispkg
        modules[info.name] = parts[1] if inside else "biobalance"
    return modules


def _all_offenders(group: str) -> list[str]:
    offenders = []
    for name, in_group in _modules().items():
        if in_group != group:
            continue
        module = importlib.import_module(name)
        exported = getattr(module, "__all__", None)
        if exported is None:
            offenders.append(f"{name}: no __all__")
            continue
        missing = [n for n in exported if not hasattr(module, n)]
        if missing:
            offenders.append(f"{name}: __all__ names that do not exist: {missing}")
        if len(set(exported)) != len(exported):
            offenders.append(f"{name}: __all__ repeats a name")
    return offenders


@pytest.mark.parametrize(
    "group",
    [
        *CORE,
        "experiments",
        "report",
        "hardware",
        "cli",
        "envs",
    ],
)
def test_every_module_defines_an_all_whose_names_exist(group: str) -> None:
    offenders = _all_offenders(group)
    assert not offenders, "\n".join(offenders)


def test_every_module_belongs_to_a_checked_group() -> None:
    groups = set(_modules().values())
    assert groups <= {*CORE, "experiments", "report", "hardware", "cli", "envs"}, groups


# --- numpydoc docstrings on the core layers -----------------------------------------------------


def _section(doc: str, title: str) -> bool:
    return f"\n{title}\n{'-' * len(title)}\n" in f"\n{inspect.cleandoc(doc)}\n"


def _check_callable(where: str, func, problems: list[str]) -> None:
    func = getattr(func, "py_func", func)  # a numba dispatcher: the Python function
    doc = inspect.getdoc(func)
    if not doc:
        problems.append(f"{where}: no docstring")
        return
    if re.search(rf":meth:`~?[\w.]+\.{func.__name__}`", doc):
        return  # implements an interface method (Plant.reset), documented there
    params = [
        p for p in inspect.signature(func).parameters.values() if p.name not in ("self", "cls")
    ]
    if params and not _section(doc, "Parameters"):
        problems.append(f"{where}: no 'Parameters' section")
    returns = inspect.signature(func).return_annotation
    documented = _section(doc, "Returns") or _section(doc, "Yields")  # a generator yields
    if returns not in (inspect.Signature.empty, None, "None") and not documented:
        problems.append(f"{where}: returns {returns} but has no 'Returns' section")


def _docstring_problems(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    problems: list[str] = []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name)
        if getattr(obj, "__module__", None) != module_name:
            continue  # a constant, or a name re-exported from where it is documented
        where = f"{module_name}.{name}"
        if inspect.isclass(obj):
            if not inspect.getdoc(obj):
                problems.append(f"{where}: no docstring")
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, property):
                    if not inspect.getdoc(member):
                        problems.append(f"{where}.{attr}: no docstring")
                    continue
                member = getattr(member, "__func__", member)  # classmethod, staticmethod
                if inspect.isfunction(member):
                    _check_callable(f"{where}.{attr}", member, problems)
        elif callable(obj):
            _check_callable(where, obj, problems)
    return problems


# The cli's functions are typer commands: their docstrings are the commands' --help text
# (tests/cli/test_cli.py checks it, with units), not a Python API.
DOCUMENTED_MODULES = sorted(name for name, group in _modules().items() if group != "cli")


@pytest.mark.parametrize("module_name", DOCUMENTED_MODULES)
def test_public_functions_have_numpydoc_docstrings(module_name: str) -> None:
    problems = _docstring_problems(module_name)
    assert not problems, "\n".join(problems)
