"""A table read back from a run's files: its column names, its values and their units.

The unit of each column of a run's log, a ground-reaction table or a sweep's table follows
from its name. The log's columns (``trajectory.csv``, ``trajectory.parquet``;
:data:`biobalance.trajectory.COLUMNS` and the plants' and disturbances' extras) are named by
what they hold; their units are SI (``docs/model.md``): ``q_*`` [rad], ``qd_*`` [rad/s],
``gain_*`` [1], ``u_*`` [rad], ``stretch_*`` [m], ``force_*`` [N], ``tau_*`` [N m],
``pulse_*`` [us]; other names end in their unit (``push_fx_N``, ``foot_pitch_rad``,
``floor_accel_m_s2``, ``sway_period_s``, ``ankle_max_deg``). A column whose name says no unit
has ``""`` (:func:`column_unit`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Table", "column_unit", "column_units"]


class Table(NamedTuple):
    """A log or table as read from a file; unpacks as ``columns, data``.

    ``table["q_ankle"]`` is one column, ``table.units`` each column's unit and
    ``table.to_pandas()`` a DataFrame.

    Attributes
    ----------
    columns : list of str
        The column names, in the file's order.
    data : numpy.ndarray, shape (n_rows, n_columns)
        The values.
    """

    columns: list[str]
    data: np.ndarray

    def __getitem__(self, key: Any) -> Any:  # type: ignore[override]
        """A column by name (``table["t"]``), else the tuple's item (``table[0]``)."""
        if isinstance(key, str):
            try:
                return self.data[:, self.columns.index(key)]
            except ValueError:
                raise KeyError(f"no column '{key}' (columns: {', '.join(self.columns)})") from None
        return tuple.__getitem__(self, key)

    @property
    def units(self) -> dict[str, str]:
        """Each column's unit (:func:`biobalance.io.table.column_unit`)."""
        return column_units(self.columns)

    def to_pandas(self) -> Any:
        """The table as a pandas DataFrame, its units in ``attrs["units"]``.

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        InputError
            Without pandas: the ``pip install 'biobalance[data]'`` to run.
        """
        from biobalance.config.extras import require

        pd = require("pandas", "data", "a table as a DataFrame")
        df = pd.DataFrame(self.data, columns=self.columns)
        df.attrs["units"] = self.units
        return df


# Prefixes of the log's own columns (trajectory.COLUMNS and the twin's), longest first.
_PREFIXES = (
    ("q_true_", "rad"),
    ("qd_true_", "rad/s"),
    ("qd_", "rad/s"),
    ("q_", "rad"),
    ("gain_", "1"),
    ("u_", "rad"),
    ("stretch_", "m"),
    ("force_", "N"),
    ("tau_", "N m"),
    ("pulse_", "us"),
    ("peak_abs_tau_", "N m"),
    ("rms_tau_", "N m"),
)
# Name endings that are units, longest first.
_SUFFIXES = (
    ("_m_s2", "m/s^2"),
    ("_rad_s", "rad/s"),
    ("_deg_s", "deg/s"),
    ("_per_s", "1/s"),
    ("_Ns", "N s"),
    ("_N_m", "N m"),
    ("_rad", "rad"),
    ("_deg", "deg"),
    ("_hz", "Hz"),
    ("_N", "N"),
    ("_J", "J"),
    ("_m", "m"),
    ("_s", "s"),
)
_NAMES = {"t": "s", "foot_left_contact": "1", "foot_right_contact": "1"}


def column_unit(name: str) -> str:
    """The unit of one column.

    Parameters
    ----------
    name : str
        The column's name, e.g. ``"qd_ankle"`` or ``"grf_cop_x_m"``.

    Returns
    -------
    str
        ``"rad/s"``, ``"m"``, ... (``"1"`` for a ratio or a flag); ``""`` when the name says
        none (``"outcome"``, an axis of a sweep).
    """
    if name in _NAMES:
        return _NAMES[name]
    for suffix, unit in _SUFFIXES:
        if name.endswith(suffix):
            return unit
    for prefix, unit in _PREFIXES:
        if name.startswith(prefix):
            return unit
    return ""


def column_units(names: Iterable[str]) -> dict[str, str]:
    """Each column's unit (:func:`column_unit`).

    Parameters
    ----------
    names : iterable of str
        Column names.

    Returns
    -------
    dict of str to str
        Name -> unit, in the names' order.
    """
    return {n: column_unit(n) for n in names}
