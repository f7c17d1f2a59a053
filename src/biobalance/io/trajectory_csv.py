"""``trajectory.csv``: the one writer and reader of a run's log.

One header line with the column names (:data:`biobalance.trajectory.COLUMNS` first, then the
plant's and the disturbances' columns), then one row per controller sample, comma-separated,
10 significant digits, SI units.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from biobalance.config.errors import InputError
from biobalance.io.table import Table

__all__ = [
    "format_table",
    "read_trajectory_csv",
    "table_chunks",
]


def format_table(data: np.ndarray, columns: tuple[str, ...] | list[str]) -> str:
    """A table as CSV text: a header line, then rows with 10 significant digits.

    Parameters
    ----------
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values (SI units).
    columns : sequence of str
        The header's names.

    Returns
    -------
    str
        Comma-separated text, one line per row: :func:`table_chunks`, joined and decoded.
    """
    return b"".join(table_chunks(data, columns)).decode("ascii")


def table_chunks(
    data: np.ndarray, columns: tuple[str, ...] | list[str]
) -> Iterator[bytes | memoryview]:
    """A table as CSV bytes in order, the header first, block by block as they are
    formatted (for :func:`biobalance.io.atomic.atomic_write`, which writes each as it comes).

    Parameters
    ----------
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values (SI units).
    columns : sequence of str
        The header's names (ASCII).

    Returns
    -------
    iterator of bytes or memoryview
        The header line, then the rows (:func:`biobalance.io.fast_format.format_rows_chunks`).
    """
    from biobalance.io.fast_format import format_rows_chunks

    # np.savetxt's bytes (header, then "%.10g" values), formatted in compiled code: savetxt
    # took longer than the simulation it wrote (io.fast_format).
    rows = np.atleast_2d(data).reshape(-1, len(columns))
    return format_rows_chunks(rows, prefix=(",".join(columns) + "\n").encode("ascii"))


def read_trajectory_csv(path: str | Path) -> Table:
    """Read a ``trajectory.csv`` (or any table :func:`format_table` wrote).

    Parameters
    ----------
    path : str or pathlib.Path
        The file, or a run folder (its ``trajectory.csv``).

    Returns
    -------
    Table
        ``columns`` (the header's names) and ``data`` (numpy.ndarray, shape (n_rows,
        n_columns)); it unpacks as ``columns, data``, ``table["q_ankle"]`` is a column,
        ``table.units`` the units and ``table.to_pandas()`` a DataFrame (zero rows where
        the file has only its header: the caller says whether that will do).

    Raises
    ------
    InputError
        In one line naming the file: it cannot be read, is not UTF-8 text, or holds a value
        that is not a number, a row of another length or rows of another length than the
        header.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "trajectory.csv"
    try:
        with open(path, encoding="utf-8") as f:
            header = f.readline().strip().split(",")
        with warnings.catch_warnings():  # no rows: an empty table, for the caller to refuse
            warnings.filterwarnings("ignore", "loadtxt: input contained no data")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x}): not a CSV table"
        ) from None
    except ValueError as exc:  # numpy's words, less its advice to select columns
        detail = " ".join(str(exc).split()).partition("; use `usecols`")[0]
        raise InputError(f"{path}: cannot parse the numbers: {detail}") from None
    if data.shape[0] and data.shape[1] != len(header):
        raise InputError(
            f"{path}: {data.shape[1]} values per row but {len(header)} columns in the header"
        )
    return Table(header, data)
