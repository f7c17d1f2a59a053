"""``trajectory.parquet``: a run's log in Apache Parquet, the columns of ``trajectory.csv``.

The same column names, in the same order, one row per controller sample, float64 in SI
units, exactly the logged values (CSV rounds to 10 significant digits). Each field's metadata
holds its ``unit`` (:mod:`biobalance.io.table`); the schema's metadata holds
``biobalance.units`` (name -> unit, JSON) and, when the run folder wrote it,
``biobalance.summary`` (``summary.json``'s content, JSON), so the file alone says what its
numbers are and how the run ended. Parquet is written and read by pyarrow, which the
``sweep`` extra already brings for the sweep tables (``results.parquet``).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.extras import require
from biobalance.io.atomic import atomic_write
from biobalance.io.table import Table, column_units
from biobalance.trajectory import Trajectory

__all__ = [
    "SUMMARY_KEY",
    "UNITS_KEY",
    "parquet_metadata",
    "parquet_refusals",
    "read_trajectory_parquet",
    "trajectory_parquet",
    "write_trajectory_parquet",
]

UNITS_KEY = "biobalance.units"  # schema metadata: column name -> unit (JSON)
SUMMARY_KEY = "biobalance.summary"  # schema metadata: summary.json's content (JSON)


def trajectory_parquet(traj: Trajectory, summary: Mapping[str, Any] | None = None) -> bytes:
    """A run's log as the bytes of a Parquet file.

    Parameters
    ----------
    traj : Trajectory
        The run.
    summary : mapping, optional
        The run's summary (``summary.json``), kept in the schema's metadata.

    Returns
    -------
    bytes
        A Parquet file with one float64 column per log column (names as ``traj.columns``),
        each with its unit; the units and the summary in the schema's metadata.

    Raises
    ------
    InputError
        Without pyarrow: the ``pip install 'biobalance[sweep]'`` to run.
    """
    pa = require("pyarrow", "sweep", "--format parquet")
    pq = require("pyarrow.parquet", "sweep", "--format parquet")
    log = np.asarray(traj.log, dtype=np.float64)
    units = column_units(traj.columns)
    fields = [pa.field(name, pa.float64(), metadata={"unit": units[name]}) for name in traj.columns]
    meta = {UNITS_KEY: json.dumps(units)}
    if summary is not None:
        meta[SUMMARY_KEY] = json.dumps(summary)
    table = pa.table(
        [log[:, i] for i in range(len(traj.columns))], schema=pa.schema(fields, metadata=meta)
    )
    sink = pa.BufferOutputStream()
    # No dictionary encoding: a log's float64 samples hardly ever repeat, so building the
    # dictionaries only to drop them cost 3x the rest of the write (benchmarks/bench_cli.py);
    # without them the file is also ~20 % smaller. Snappy and the column statistics stay.
    pq.write_table(table, sink, use_dictionary=False)
    return sink.getvalue().to_pybytes()


def write_trajectory_parquet(
    path: Path, traj: Trajectory, summary: Mapping[str, Any] | None = None
) -> None:
    """Write ``trajectory.parquet`` atomically.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    traj : Trajectory
        The run.
    summary : mapping, optional
        The run's summary, kept in the file's metadata.
    """
    atomic_write(path, trajectory_parquet(traj, summary))


@contextlib.contextmanager
def parquet_refusals(path: Path) -> Iterator[None]:
    """pyarrow's refusal of a file inside the block (not Parquet, damaged, cut short) as an
    InputError naming the file, in one line.

    Parameters
    ----------
    path : pathlib.Path
        The file read in the block.

    Yields
    ------
    None
        The block runs inside it.

    Raises
    ------
    InputError
        Naming the file and pyarrow's reason.
    """
    pa = require("pyarrow", "sweep", "reading Parquet files")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        yield
    except (OSError, ValueError, RecursionError, pa.ArrowException) as exc:
        detail = " ".join(str(exc).split()).replace(f" '{path}'", "") or type(exc).__name__
        raise InputError(f"{path}: not a readable Parquet file ({detail})") from None


def read_trajectory_parquet(path: str | Path) -> Table:
    """Read a ``trajectory.parquet``.

    Parameters
    ----------
    path : str or pathlib.Path
        The file, or a run folder (its ``trajectory.parquet``).

    Returns
    -------
    Table
        ``columns`` and ``data`` (numpy.ndarray, shape (n_rows, n_columns)), as
        :func:`~biobalance.io.trajectory_csv.read_trajectory_csv` returns them.

    Raises
    ------
    InputError
        Naming the file: not a Parquet file (:func:`parquet_refusals`), or a column that is
        not numbers.
    """
    pa = require("pyarrow", "sweep", "reading trajectory.parquet")
    pq = require("pyarrow.parquet", "sweep", "reading trajectory.parquet")
    path = Path(path)
    if path.is_dir():
        path = path / "trajectory.parquet"
    with parquet_refusals(path):
        table = pq.read_table(path)
        for field in table.schema:
            if not (pa.types.is_floating(field.type) or pa.types.is_integer(field.type)):
                raise InputError(f"{path}: column '{field.name}' is {field.type}, not numbers")
        data = np.column_stack([table.column(c).to_numpy() for c in table.column_names])
    return Table(list(table.column_names), data.reshape(table.num_rows, len(table.column_names)))


def parquet_metadata(path: str | Path) -> tuple[dict[str, str], dict[str, Any] | None]:
    """The units and the summary a ``trajectory.parquet`` keeps in its schema.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    units : dict of str to str
        Column -> unit (from the names, for a file written before the units were kept).
    summary : dict or None
        The run's summary, None when the file has none.

    Raises
    ------
    InputError
        Naming the file: not a Parquet file (:func:`parquet_refusals`), or metadata that is
        not the JSON :func:`trajectory_parquet` writes.
    """
    pq = require("pyarrow.parquet", "sweep", "reading trajectory.parquet")
    path = Path(path)
    with parquet_refusals(path):
        schema = pq.read_schema(path)
    try:
        meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
        units = json.loads(meta[UNITS_KEY]) if UNITS_KEY in meta else column_units(schema.names)
        summary = json.loads(meta[SUMMARY_KEY]) if SUMMARY_KEY in meta else None
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError, JSONDecodeError
        detail = str(exc) if isinstance(exc, ValueError) else "nested too deeply"
        raise InputError(f"{path}: its metadata is not valid JSON ({detail})") from None
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        raise InputError(f"{path}: its '{UNITS_KEY}' metadata is not column -> unit")
    if summary is not None and not isinstance(summary, dict):
        raise InputError(f"{path}: its '{SUMMARY_KEY}' metadata is not a JSON object")
    return units, summary
