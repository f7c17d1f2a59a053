"""How numbers appear in reports and tables: one formatter for every Markdown cell, and rows
as CSV text (one header line, then one line per row, the ``csv`` module's dialect with
``\\r\\n`` line ends) for the files an experiment writes beside its report."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["SIG_PLAIN_RANGE", "csv_text", "fmt", "sig"]

# Magnitudes :func:`sig` writes without an exponent [estimate]: four leading zeros
# (0.0001234) or six digits before the point still read at a glance; beyond, an exponent.
SIG_PLAIN_RANGE = (1e-4, 1e6)


def fmt(
    x: Any,
    digits: int = 3,
    *,
    spec: str = "f",
    nan: str | None = None,
    yes_no: bool = False,
    unit: str = "",
) -> str:
    """One value as report text.

    Parameters
    ----------
    x : Any
        The value; ``None`` is ``-``, floats are formatted, other values printed with ``str``.
    digits : int
        Digits after the point (``spec="f"``) or significant digits (``spec="g"``).
    spec : {"f", "g"}
        The float presentation type.
    nan : str, optional
        Text for a NaN float (default: Python's own ``nan``).
    yes_no : bool
        Print booleans as ``yes`` / ``no`` instead of ``True`` / ``False``.
    unit : str
        Appended after a space to a number (``1.234 deg``); a missing value or a NaN gets
        ``-`` alone (never ``nan deg``).

    Returns
    -------
    str
        The cell's text.
    """
    if x is None:
        return "-"
    if isinstance(x, bool):
        return ("yes" if x else "no") if yes_no else str(x)
    tail = f" {unit}" if unit else ""
    if isinstance(x, float):
        if math.isnan(x):
            if unit:
                return "-" if nan is None else nan
            if nan is not None:
                return nan
        return f"{x:.{digits}{spec}}{tail}"
    if isinstance(x, int):
        return f"{x}{tail}"
    return str(x)


def sig(x: float | None, figures: int = 4) -> str:
    """``x`` to ``figures`` significant figures, without an exponent inside
    :data:`SIG_PLAIN_RANGE` (for values that span orders of magnitude, e.g. effort from 1e-3
    to 1e3).

    Parameters
    ----------
    x : float or None
        The value.
    figures : int
        Significant figures.

    Returns
    -------
    str
        ``-`` for None; zero, infinities and NaN as Python's ``g`` prints them; outside
        :data:`SIG_PLAIN_RANGE` with an exponent (``8.684e-17``).
    """
    if x is None or x == 0.0 or not math.isfinite(x):
        return fmt(x, spec="g")
    if not SIG_PLAIN_RANGE[0] <= abs(x) < SIG_PLAIN_RANGE[1]:
        # 0.00000000000000008684 J reads as nothing; 8.684e-17 says how small it is.
        return fmt(float(x), figures, spec="g")
    return fmt(float(x), max(0, figures - 1 - math.floor(math.log10(abs(x)))))


def csv_text(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """``rows`` as CSV text.

    Parameters
    ----------
    rows : sequence of mapping
        One mapping per row, column name to value (written with ``str``; None as empty).
    columns : sequence of str, optional
        The columns, in order (default: the first row's keys).

    Returns
    -------
    str
        The header line and one line per row.
    """
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns if columns is not None else rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()
