"""The columns of a sweep's table: the metrics every trial reports and the Arrow type of
each axis (a leaf module, so that the spec and the store can both use it)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from biobalance.config.errors import InputError

__all__ = ["METRIC_COLUMNS", "ROBOT_COLUMNS", "arrow", "param_types", "robot_type"]

# The keys of analysis.outcome.summarize() for a normal run, in its order: the metric columns.
# Keys a batch engine adds beyond these follow, sorted.
METRIC_COLUMNS = (
    "outcome",
    "t_end_s",
    "window_start_s",
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_deg",
    "ankle_peak_to_peak_last_quarter_deg",
    "sway_period_s",
    "amplitude_rate_per_s",
    "peak_abs_tau_ankle",
    "rms_tau_ankle",
    "knee_min_deg",
    "knee_max_deg",
    "hip_min_deg",
    "hip_max_deg",
    "active_positive_work_J",
    "active_tension_time_Ns",
    "peak_abs_muscle_strain",
)

# The keys experiments.trials.robot_summary adds for a twin sweep, with their Arrow types
# fixed (a chunk where every value is None must not guess another type than its neighbours).
ROBOT_COLUMNS = {
    "ankle_abs_max_deg": "float64",
    "ankle_rms_late_deg": "float64",
    "cop_margin_min_m": "float64",
    "failure": "string",
    "feet_lifted": "bool",
    "feet_lifted_at_s": "float64",
    "feet_slipped": "bool",
    "feet_slipped_at_s": "float64",
    "fell": "bool",
    "friction_ratio_max": "float64",
    "stands": "bool",
    # the same trial with the controller off (twin key controller_off, SPEC 7)
    "stands_off": "bool",
    "failure_off": "string",
    "t_end_off_s": "float64",
    "balanced": "bool",
    "held": "bool",
    "verdict": "string",
}


def robot_type(pa: Any, key: str) -> Any:
    """The Arrow type of a :data:`ROBOT_COLUMNS` key.

    Parameters
    ----------
    pa : module
        pyarrow.
    key : str
        One of :data:`ROBOT_COLUMNS`.

    Returns
    -------
    pyarrow.DataType
    """
    return {"float64": pa.float64(), "bool": pa.bool_(), "string": pa.string()}[ROBOT_COLUMNS[key]]


def arrow() -> tuple[Any, Any]:
    """pyarrow, imported on first use.

    Returns
    -------
    (module, module)
        ``pyarrow`` and ``pyarrow.parquet``.

    Raises
    ------
    InputError
        Naming the package to install, where pyarrow is missing.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - a dependency
        raise InputError("sweeps need pyarrow: pip install pyarrow") from None
    return pa, pq


def param_types(
    columns: Sequence[str], grid: Mapping[str, Sequence[Any]] | None, where: str = "spec"
) -> dict[str, Any]:
    """The Arrow type of each axis column.

    Parameters
    ----------
    columns : sequence of str
        The spec's axis keys.
    grid : mapping of str to values, optional
        The grid's values per axis (a grid axis: the type inferred from its values); None
        for random trials (float64, noise seeds int64).
    where : str
        The spec file, for the error message.

    Returns
    -------
    dict of str to pyarrow.DataType
        Per axis column, in the columns' order.

    Raises
    ------
    InputError
        For a grid axis whose values mix types Arrow cannot hold in one column.
    """
    pa, _ = arrow()
    types = {}
    for key in columns:
        if grid is not None:
            try:
                t = pa.array(grid[key]).type
            except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
                raise InputError(f"{where}: 'grid.{key}': values of mixed types ({exc})") from None
            types[key] = pa.float64() if pa.types.is_null(t) else t
        else:
            types[key] = pa.int64() if key == "disturbances.noise_seed" else pa.float64()
    return types
