"""``trajectory.parquet``: a run's log in Apache Parquet, the columns of ``trajectory.csv``.

The same column names, in the same order, one row per controller sample, float64 in SI
units, exactly the logged values (CSV rounds to 10 significant digits). Parquet is written
and read by pyarrow, which the ``sweep`` extra already brings for the sweep tables
(``results.parquet``): one Parquet library for the whole package, and no new extra.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from biobalance.config.extras import require
from biobalance.io.atomic import atomic_write
from biobalance.trajectory import Trajectory

__all__ = ["read_trajectory_parquet", "trajectory_parquet", "write_trajectory_parquet"]


def trajectory_parquet(traj: Trajectory) -> bytes:
    """A run's log as the bytes of a Parquet file.

    Parameters
    ----------
    traj : Trajectory
        The run.

    Returns
    -------
    bytes
        A Parquet file with one float64 column per log column (names as ``traj.columns``).

    Raises
    ------
    InputError
        Without pyarrow: the ``pip install 'biobalance[sweep]'`` to run.
    """
    pa = require("pyarrow", "sweep", "--format parquet")
    pq = require("pyarrow.parquet", "sweep", "--format parquet")
    log = np.asarray(traj.log, dtype=np.float64)
    table = pa.table({name: log[:, i] for i, name in enumerate(traj.columns)})
    sink = pa.BufferOutputStream()
    # No dictionary encoding: a log's float64 samples hardly ever repeat, so building the
    # dictionaries only to drop them cost 3x the rest of the write (benchmarks/bench_cli.py);
    # without them the file is also ~20 % smaller. Snappy and the column statistics stay.
    pq.write_table(table, sink, use_dictionary=False)
    return sink.getvalue().to_pybytes()


def write_trajectory_parquet(path: Path, traj: Trajectory) -> None:
    """Write ``trajectory.parquet`` atomically.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    traj : Trajectory
        The run.
    """
    atomic_write(path, trajectory_parquet(traj))


def read_trajectory_parquet(path: Path) -> tuple[list[str], np.ndarray]:
    """Read a ``trajectory.parquet``.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    columns : list of str
        The column names.
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values.
    """
    pq = require("pyarrow.parquet", "sweep", "reading trajectory.parquet")
    table = pq.read_table(path)
    data = np.column_stack([table.column(c).to_numpy() for c in table.column_names])
    return list(table.column_names), data.reshape(table.num_rows, len(table.column_names))
