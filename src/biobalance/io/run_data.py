"""Runs and sweeps as pandas DataFrames (the ``data`` extra: ``pip install 'biobalance[data]'``).

::

    from biobalance import load_run, load_sweep

    run = load_run("runs/first")               # one row per controller sample
    run.attrs["summary"]["outcome"]            # summary.json
    run.attrs["units"]["qd_ankle"]             # 'rad/s'
    run.plot(x="t", y=["q_ankle", "q_knee", "q_hip"])

    sweep = load_sweep("results/robot-robust") # one row per trial
    sweep.groupby("outcome").size()

A run folder's log is ``trajectory.parquet`` or ``trajectory.csv`` (both the same columns,
Parquet at full precision); its ``summary.json`` becomes ``attrs["summary"]`` (a Parquet log
also keeps it in its own metadata). A sweep folder's table is ``results.parquet`` (or, while
the sweep has not finished, its part files), its ``sweep.json`` ``attrs["sweep"]``. Every
frame's ``attrs["units"]`` names each column's unit (:mod:`biobalance.io.table`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from biobalance.config.errors import InputError
from biobalance.config.extras import require
from biobalance.io.table import column_units

__all__ = ["load_run", "load_sweep"]


def _pandas() -> Any:
    return require("pandas", "data", "load_run and load_sweep")


def _json(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError) as exc:  # UnicodeDecodeError, JSONDecodeError
        raise InputError(f"{path}: not readable JSON ({exc})") from None
    except RecursionError:  # a file of nested brackets, thousands deep
        raise InputError(f"{path}: not readable JSON (nested too deeply)") from None


def _parquet(pd: Any, path: Path) -> Any:
    from biobalance.io.trajectory_parquet import parquet_refusals

    with parquet_refusals(path):
        return pd.read_parquet(path)


def load_run(path: str | Path) -> Any:
    """A run folder (``simulate``, ``reproduce``'s runs, a Gymnasium episode's ``write_run``)
    as a DataFrame.

    Parameters
    ----------
    path : str or pathlib.Path
        The run folder, or its ``trajectory.csv`` / ``trajectory.parquet``.

    Returns
    -------
    pandas.DataFrame
        One row per controller sample, the log's columns (``t`` [s], ``q_ankle`` [rad], ...);
        ``attrs["units"]`` each column's unit, ``attrs["summary"]`` the run's summary
        (outcome, metrics, parameters; None when the folder has none), ``attrs["path"]``
        the file read.

    Raises
    ------
    InputError
        Naming the file, in one line: no such folder or log, a log or summary that is not
        what a run folder holds (not Parquet, a CSV value that is not a number, JSON that
        does not parse), or without pandas the ``pip install`` to run.
    """
    pd = _pandas()
    path = Path(path)
    if path.is_dir():
        folder = path
        logs = [folder / n for n in ("trajectory.parquet", "trajectory.csv")]
        log = next((f for f in logs if f.is_file()), None)
        if log is None:
            raise InputError(f"{path}: no trajectory.parquet or trajectory.csv in this folder")
    elif path.is_file():
        folder, log = path.parent, path
    else:
        raise InputError(f"{path}: no such run folder or file")
    summary = _json(folder / "summary.json")
    if log.suffix == ".parquet":
        from biobalance.io.trajectory_parquet import parquet_metadata

        df = _parquet(pd, log)
        units, kept = parquet_metadata(log)
        summary = summary if summary is not None else kept
    else:  # the one reader of trajectory.csv: numbers in every column, or refused
        from biobalance.io.trajectory_csv import read_trajectory_csv

        df = read_trajectory_csv(log).to_pandas()
        units = column_units(df.columns)
    df.attrs.update({"units": units, "summary": summary, "path": str(log)})
    return df


def load_sweep(path: str | Path) -> Any:
    """A sweep's folder (``biobalance sweep`` or ``tune``'s trials) as a DataFrame.

    Parameters
    ----------
    path : str or pathlib.Path
        The sweep's folder, or its ``results.parquet``.

    Returns
    -------
    pandas.DataFrame
        One row per trial: its id, its axes' values and its metrics (``outcome``,
        ``ankle_max_deg``, ...); ``attrs["units"]`` each column's unit (``""`` for an axis
        whose name says none), ``attrs["sweep"]`` the folder's ``sweep.json`` (None when
        absent), ``attrs["complete"]`` whether ``results.parquet`` was read (else the part
        files of the trials finished so far).

    Raises
    ------
    InputError
        Naming the file, in one line: no results in the folder, a table that is not
        Parquet, a ``sweep.json`` that is not JSON, or without pandas the ``pip install`` to
        run.
    """
    pd = _pandas()
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    results = path if path.is_file() else folder / "results.parquet"
    if not path.exists():
        raise InputError(f"{path}: no such sweep folder or file")
    if results.is_file():
        df, complete = _parquet(pd, results), True
    else:
        parts = sorted((folder / "parts").glob("part-*.parquet"))
        if not parts:
            raise InputError(f"{folder}: no results.parquet and no finished trials (parts/)")
        df = pd.concat([_parquet(pd, p) for p in parts], ignore_index=True)
        complete = False
    df.attrs.update(
        {
            "units": column_units(df.columns),
            "sweep": _json(folder / "sweep.json"),
            "complete": complete,
        }
    )
    return df
