"""Files: written whole or not at all, the one trajectory.csv format, run folders.

- :mod:`~biobalance.io.atomic`          :func:`atomic_write`
- :mod:`~biobalance.io.trajectory_csv`  the one writer and reader of a run's log
- :mod:`~biobalance.io.fast_format`     ``'%.10g'`` for whole arrays (np.savetxt's bytes, faster)
- :mod:`~biobalance.io.trajectory_parquet`  the log as Parquet (``--format parquet``)
- :mod:`~biobalance.io.out_path`        output folders checked before computing
- :mod:`~biobalance.io.lock_file`       lock files that are biobalance's own (a marker in them)
- :mod:`~biobalance.io.run_folder`      a run folder: trajectory.csv, ground_reaction.csv,
  summary.json (:func:`write_run`)
- :mod:`~biobalance.io.run_data`        runs and sweeps as pandas DataFrames (:func:`load_run`,
  :func:`load_sweep`)
- :mod:`~biobalance.io.table`           a table read back (columns, values) and each
  column's unit

The names below are imported on first use.
"""

from __future__ import annotations

from biobalance.config.extras import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "atomic_write": "atomic",
        "check_out_dir": "out_path",
        "check_out_file": "out_path",
        "format_rows": "fast_format",
        "format_table": "trajectory_csv",
        "load_run": "run_data",
        "load_sweep": "run_data",
        "column_unit": "table",
        "read_trajectory_parquet": "trajectory_parquet",
        "read_trajectory_csv": "trajectory_csv",
        "summary_dict": "run_folder",
        "write_run": "run_folder",
    },
)
