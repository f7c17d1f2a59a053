"""A table read back from a run's files: its column names, its values and their units."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from biobalance.io.units import column_units

__all__ = ["Table"]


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
        """Each column's unit (:func:`biobalance.io.units.column_unit`)."""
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
