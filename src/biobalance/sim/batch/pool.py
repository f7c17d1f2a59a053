"""The batched engine's thread pool: :func:`run_batch` runs a sweep's trials on every core.

Each worker thread calls the compiled kernel (numba, ``nogil``) on one trial at a time into
its own log buffer and workspace, reduces the log (e.g. to
:func:`biobalance.analysis.outcome.summarize`) and reuses the buffer: memory holds one log per
thread (7.8 MB for 20 s), whatever the number of trials, and only a window of trials is in
flight at once; the results list is the only thing that grows (~1-2 kB per trial).
"""

from __future__ import annotations

import os
import queue
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any

import numpy as np

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.sim.batch.trial import (
    WIDTH,
    _chain_or_none,
    _prepare,
    _run,
    _trajectory,
    _Workspace,
    mujoco_trial,
)
from biobalance.trajectory import Trajectory

__all__ = [
    "default_threads",
    "run_batch",
]


def default_threads() -> int:
    """The default number of worker threads.

    Returns
    -------
    int
        The cores this process may run on (its CPU affinity), at least 1.
    """
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def run_batch(
    base: Params,
    robot: Robot,
    trials: Sequence[Mapping[str, Any]],
    reduce: Callable[[Trajectory, Params], Any],
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
) -> list[Any]:
    """Run every trial and return ``reduce(trajectory, params)`` of each, in the trials' order.

    Parameters
    ----------
    base : Params
        The parameters every trial starts from.
    robot : Robot
        The robot.
    trials : sequence of mapping
        One mapping of updates and perturbations per trial (below).
    reduce : callable
        ``reduce(trajectory, params)``, what to keep of each trial.
    progress : callable, optional
        ``progress(n)``, called from the calling thread with the number of trials finished
        so far.
    threads : int, optional
        Worker threads (default: :func:`default_threads`, the cores available).

    Returns
    -------
    list
        ``reduce``'s result for each trial, in order.

    Notes
    -----
    ``reduce`` (for example :func:`biobalance.analysis.outcome.summarize`) runs in the worker
    thread, on a log buffer the worker reuses: keep what it returns, not the trajectory. Use
    :func:`biobalance.experiments.trials.run_trials` (``engine="batch"``) to get summaries.

    Each trial is a mapping of dotted ``Params.with_updates`` keys applied to ``base`` (e.g.
    ``{"controller.kp": [25, 185, 0], "initial.q_rad": [0.01, 0, 0]}``) plus the
    perturbations ``mass_scale.<body>``, ``inertia_scale.<body>`` (body: shanks, thighs,
    trunk, or the model's own names of those links) and ``sensor_noise_deg``.

    Fixed-feet trials (continuous muscles, ``implicitfast``, sensor noise and bias allowed)
    run on the compiled engine; any other trial, or every trial of a robot the closed form
    does not describe, runs on MuJoCo (:func:`mujoco_trial`, as ``simulate``) in the same
    pool: same results, at MuJoCo's speed. Bad keys or values raise InputError.
    """
    if not trials:
        return []
    chain = _chain_or_none(robot)
    n_threads = max(1, int(threads) if threads is not None else default_threads())
    results: list[Any] = [None] * len(trials)
    # One log buffer and workspace per worker; the log grown to the largest trial it ran.
    spaces: queue.SimpleQueue[tuple[np.ndarray, _Workspace]] = queue.SimpleQueue()
    for _ in range(n_threads):
        spaces.put((np.zeros((0, WIDTH)), _Workspace()))

    def work(index: int) -> tuple[int, dict]:
        t = _prepare(base, robot.model, chain, trials[index])
        if t.cfg is None:
            return index, reduce(mujoco_trial(t.p, robot, t.mass_scale, t.inertia_scale), t.p)
        log, ws = spaces.get()
        try:
            if log.shape[0] < t.n:
                log = np.zeros((t.n, WIDTH))
            rows, code = _run(t, chain, log, ws)
            summary = reduce(_trajectory(t, log, rows, code), t.p)
        finally:
            spaces.put((log, ws))
        return index, summary

    window = 4 * n_threads  # trials in flight (being prepared, run or summarised)
    done = 0
    next_index = 0
    with ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="biobalance") as pool:
        pending: set[Future] = set()
        try:
            while done < len(trials):
                while next_index < len(trials) and len(pending) < window:
                    pending.add(pool.submit(work, next_index))
                    next_index += 1
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    index, summary = fut.result()
                    results[index] = summary
                    done += 1
                    if progress is not None:
                        progress(done)
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
    return results
