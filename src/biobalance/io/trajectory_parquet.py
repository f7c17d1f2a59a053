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

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.extras import require
from biobalance.io.atomic import atomic_write
from biobalance.io.table import Table, column_units
from biobalance.trajectory import Trajectory

__all__ = [
    "SUMMARY_KEY",
    "UNITS_KEY",
    "parquet_metadata",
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
    """
    pq = require("pyarrow.parquet", "sweep", "reading trajectory.parquet")
    path = Path(path)
    if path.is_dir():
        path = path / "trajectory.parquet"
    table = pq.read_table(path)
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
    """
    pq = require("pyarrow.parquet", "sweep", "reading trajectory.parquet")
    schema = pq.read_schema(path)
    meta = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    units = json.loads(meta[UNITS_KEY]) if UNITS_KEY in meta else column_units(schema.names)
    summary = json.loads(meta[SUMMARY_KEY]) if SUMMARY_KEY in meta else None
    return units, summary
