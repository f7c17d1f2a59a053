"""Parameter sweeps: many trials from one TOML spec, run locally or on a Dask cluster,
resumable, written to one Parquet table with a heat map and a summary (docs/sweep.md).

The modules, in the order a sweep uses them:

- :mod:`~biobalance.experiments.sweep.spec`       the spec file: schema, reading, its trials
  (grid or random), its hash
- :mod:`~biobalance.experiments.sweep.axes`       what an axis key sets (``kp_ankle``, ``ic``,
  ``controller.kp[1]``, ``stiffness_scale``, ``mass_scale.<body>``, ...)
- :mod:`~biobalance.experiments.sweep.executors`  chunks of trials in this process, a local
  process pool or on Dask, each through :func:`biobalance.experiments.trials.run_trials`
  (engine ``"batch"``)
- :mod:`~biobalance.experiments.sweep.store`      the folder: part files, resume by trial id,
  ``results.parquet``
- :mod:`~biobalance.experiments.sweep.stats`      outcome counts, the Wilson interval
- :mod:`~biobalance.experiments.sweep.report`     ``heatmap.png`` and ``summary.md``
- this module                                      :func:`run_sweep`, which ties them together

Output folder (:func:`run_sweep`):

- ``sweep.json``       the spec's hash (spec, resolved base parameters and robot file), the
                       spec itself, the number of trials; a different spec is refused
- ``spec.toml``        the spec file's text
- ``parts/part-<first>-<last>.parquet``  finished chunks, each written to a temporary file
                       and renamed, so a part file is complete or absent; a re-run reads the
                       trial ids in them and runs only the others
- ``results.parquet``  one row per trial in trial order: ``trial_index``, ``trial_id``, the
                       axes' values, every summary metric (``analysis.outcome.summarize``)
- ``heatmap.png``      the fraction of trials with outcome ``sway`` (or a metric's mean) over
                       the two map axes, other axes aggregated; the paper's gains marked
- ``summary.md``       trial counts per outcome, the sway fraction with its 95 % Wilson
                       interval, per-axis breakdowns; for a twin sweep the fraction that
                       stands, its failures and the unknowns that cause them
- ``stands.png``       twin sweeps: every trial over the two most telling unknowns

A spec may name the actuator twin (:mod:`~biobalance.experiments.sweep.twin`): its trials run
on MuJoCo (``experiments.trials.run_trials``, engine ``"mujoco"``) with the robot's unknowns
as axes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from biobalance.config.errors import InputError
from biobalance.config.robot import Robot
from biobalance.experiments.sweep.columns import METRIC_COLUMNS
from biobalance.experiments.sweep.executors import (
    chunks,
    connect,
    dask_workers,
    default_chunk,
    default_workers,
    execute,
    run_chunk,
)
from biobalance.experiments.sweep.report import plot_heatmap, summary_markdown
from biobalance.experiments.sweep.result import SweepResult
from biobalance.experiments.sweep.spec import Sweep, load_spec
from biobalance.experiments.sweep.stats import OUTCOMES, monte_carlo_summary, wilson_interval
from biobalance.experiments.sweep.store import (
    chunk_table,
    finished_ids,
    is_complete,
    merge_parts,
    part_name,
    prepare_folder,
    read_table,
    trial_id,
    write_parquet,
)
from biobalance.io.atomic import atomic_write

__all__ = [
    "METRIC_COLUMNS",
    "OUTCOMES",
    "Sweep",
    "SweepResult",
    "chunks",
    "connect",
    "default_chunk",
    "default_workers",
    "finished_ids",
    "load_spec",
    "merge_parts",
    "monte_carlo_summary",
    "plot_heatmap",
    "run_chunk",
    "run_sweep",
    "summary_markdown",
    "trial_id",
    "wilson_interval",
]


def _check_options(workers: int | None, chunk: int | None, scheduler: str | None) -> None:
    if chunk is not None and chunk < 1:
        raise InputError("--chunk must be at least 1")
    if workers is not None and workers < 1:
        raise InputError("--workers must be at least 1")
    if scheduler is not None and workers is not None:
        raise InputError(
            "--workers is for the local pool; a scheduler's workers are started with "
            "`dask worker` (docs/sweep.md)"
        )


def _pending(out: Path, sweep: Sweep) -> list[int]:
    """The trial indices not yet in the folder's part files."""
    done = finished_ids(out)
    ids = [trial_id(t) for t in sweep.trials]
    stray = [i for i, idx in done.items() if idx >= len(ids) or ids[idx] != i]
    if stray:
        raise InputError(f"{out}/parts: holds trials that are not this spec's; start over")
    return [i for i, tid in enumerate(ids) if tid not in done]


def run_sweep(
    sweep: Sweep,
    robot: Robot,
    out: str | Path,
    *,
    workers: int | None = None,
    chunk: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    connect_timeout_s: float = 10.0,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run every trial of ``sweep`` not yet in ``out``; write results, heat map, summary.

    Interrupted, the finished chunks stay on disk; the same call again resumes.

    Parameters
    ----------
    sweep : Sweep
        The spec (:func:`load_spec`).
    robot : Robot
        The robot (the one whose hash is in the spec's hash).
    out : str or Path
        The sweep folder.
    workers : int, optional
        Local worker processes (default: the cores here); 1 runs every chunk in this
        process. Not with a scheduler.
    chunk : int, optional
        Trials per chunk (default :func:`default_chunk`).
    scheduler : str, optional
        A Dask scheduler's address: the chunks go to its workers.
    client : distributed.Client, optional
        Instead of ``scheduler``: a client already connected (not closed here).
    connect_timeout_s : float
        Seconds to wait for ``scheduler`` to answer [s].
    progress : callable, optional
        ``progress(done, total)`` [trials] before the first chunk and after each.

    Returns
    -------
    SweepResult
        The counts, the sway fraction's interval and the files.

    Raises
    ------
    InputError
        For bad options, an unreachable scheduler, a folder of another sweep.
    """
    out = Path(out)
    _check_options(workers, chunk, scheduler)
    own_client = None
    if scheduler is not None and client is None:
        client = own_client = connect(scheduler, connect_timeout_s)
    try:
        prepare_folder(out, sweep)
        pending = _pending(out, sweep)
        total = len(sweep.trials)
        n_workers = workers or default_workers()
        size = chunk or default_chunk(
            len(pending), n_workers if client is None else dask_workers(client)
        )
        stream = execute(sweep, robot, chunks(pending, size), n_workers, client)
        finished = total - len(pending)
        if progress is not None:
            progress(finished, total)
        for idx, summaries in stream:
            try:
                write_parquet(out / "parts" / part_name(idx), chunk_table(sweep, idx, summaries))
            except InputError as exc:  # a full disk: what is saved stays whole, and resumes
                raise InputError(_saved(exc, out, finished, total)) from None
            finished += len(idx)
            if progress is not None:
                progress(finished, total)
    finally:
        if own_client is not None:
            own_client.close()
    results = out / "results.parquet"
    if pending or not is_complete(results, sweep.spec_hash, total):
        try:
            merge_parts(out, sweep.spec_hash)
        except InputError as exc:
            raise InputError(_saved(exc, out, total, total)) from None
    return _finish(out, sweep, n_run=len(pending), n_resumed=total - len(pending), robot=robot)


def _saved(exc: InputError, out: Path, finished: int, total: int) -> str:
    """A failed write's line, with what is kept and how to go on."""
    return (
        f"{exc}: {finished} of {total} trials are saved in {out}; once it can be written "
        "(space freed), run the same command again to resume"
    )


def _finish(
    out: Path, sweep: Sweep, n_run: int, n_resumed: int, robot: Robot | None = None
) -> SweepResult:
    """Count the outcomes, draw the heat map, write summary.md."""
    path = out / "results.parquet"
    outcome = read_table(path, ["outcome"])["outcome"].to_pylist()
    counts, sway, interval = monte_carlo_summary(outcome)
    heatmap = None
    if sweep.map is not None:
        heatmap = out / "heatmap.png"
        plot_heatmap(path, sweep, heatmap)
    result = SweepResult(out, len(outcome), n_run, n_resumed, counts, sway, interval, heatmap)
    if sweep.twin is not None:
        stands = sum(bool(v) for v in read_table(path, ["stands"])["stands"].to_pylist())
        result.stands = stands
        result.stands_interval = wilson_interval(stands, len(outcome)) if outcome else (0.0, 1.0)
    atomic_write(out / "summary.md", summary_markdown(sweep, result, path, robot))
    return result
