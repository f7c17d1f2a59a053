"""Where a sweep's chunks run: in this process, a local process pool, or a Dask cluster.

A chunk is a run of consecutive pending trial indices (:func:`chunks`); every executor sends
chunks to :func:`run_chunk`, which runs them through the one trial runner
(:func:`biobalance.experiments.trials.run_trials`: engine ``"batch"``, or ``"mujoco"`` with
:func:`~biobalance.experiments.trials.robot_summary` for a sweep of the actuator twin), and
yields ``(indices, summaries)`` as chunks finish. A twin sweep's chunk run in this process
uses the runner's threads (the compiled twin releases the GIL); a pool gives each worker
process one chunk at a time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments import trials as runner

if TYPE_CHECKING:
    from biobalance.experiments.sweep.spec import Sweep

__all__ = [
    "DEFAULT_CHUNK_MAX",
    "PARENT_POLL_S",
    "VERDICTS",
    "chunks",
    "connect",
    "dask_workers",
    "default_chunk",
    "default_workers",
    "execute",
    "on_dask",
    "paired_verdict",
    "process_pool",
    "run_chunk",
    "serial",
    "watch_parent",
    "worker_pool",
]

DEFAULT_CHUNK_MAX = 32  # trials per chunk at most, unless --chunk says otherwise

Stream = Iterator[tuple[list[int], list[dict]]]  # (a chunk's trial indices, their summaries)


def run_chunk(
    base: Params,
    robot: Robot,
    trials: Sequence[Mapping[str, Any] | runner.Trial],
    threads: int | None = 1,
    engine: str = "batch",
    stand_ankle_deg: float = runner.STAND_ANKLE_DEG,
    controller_off: bool = False,
) -> list[dict]:
    """One chunk of trials: the unit a worker process or a Dask worker runs.

    Parameters
    ----------
    base : Params
        The sweep's base parameters.
    robot : Robot
        The robot.
    trials : sequence of mapping or Trial
        Each trial (:meth:`Sweep.runner_trial`).
    threads : int, optional
        Threads of the engine (None: the cores available).
    engine : {"batch", "mujoco"}
        ``"mujoco"``: the twin's trials, each summarised by
        :func:`~biobalance.experiments.trials.robot_summary`.
    stand_ankle_deg : float
        Its "stands" criterion [deg].
    controller_off : bool
        ``"mujoco"`` only: run every trial a second time with the controller off (the same
        draw and noise seed, ``controller.variant = "off"``) and add
        :func:`paired_verdict`'s keys to its summary (SPEC 7).

    Returns
    -------
    list of dict
        Each trial's summary, in order.

    Raises
    ------
    InputError
        For a bad key or value (from the batch engine).
    """
    if engine == "mujoco":
        n = threads if threads is not None else default_workers()
        out = runner.robot_output(stand_ankle_deg)
        on = runner.run_trials(base, robot, trials, out, engine="mujoco", threads=n)
        if not controller_off:
            return on
        off = runner.run_trials(
            base, robot, [_controller_off(t) for t in trials], out, engine="mujoco", threads=n
        )
        return [{**a, **paired_verdict(a, b)} for a, b in zip(on, off, strict=True)]
    return runner.run_trials(base, robot, trials, engine="batch", threads=threads)


VERDICTS = ("balanced by the controller", "held by the springs", "does not stand")


def _controller_off(trial: Mapping[str, Any] | runner.Trial) -> Mapping[str, Any] | runner.Trial:
    """The same trial (draw, noise seed, twin) with the controller off."""
    import dataclasses

    if isinstance(trial, runner.Trial):
        return dataclasses.replace(trial, updates={**trial.updates, "controller.variant": "off"})
    return {**trial, "controller.variant": "off"}


def paired_verdict(on: Mapping[str, Any], off: Mapping[str, Any]) -> dict[str, Any]:
    """What a trial's stand means, from it and the same trial with the controller off (SPEC 7).

    Parameters
    ----------
    on, off : mapping
        :func:`~biobalance.experiments.trials.robot_summary` of the trial and of the same
        trial with the controller off.

    Returns
    -------
    dict
        ``stands_off``, ``failure_off``, ``t_end_off_s`` (the controller-off run's), and
        ``balanced`` (it stands, and falls with the controller off), ``held`` (it stands
        either way) and ``verdict``, one of :data:`VERDICTS`.
    """
    stands, stands_off = bool(on["stands"]), bool(off["stands"])
    balanced, held = stands and not stands_off, stands and stands_off
    return {
        "stands_off": stands_off,
        "failure_off": off["failure"],
        "t_end_off_s": off["t_end_s"],
        "balanced": balanced,
        "held": held,
        "verdict": VERDICTS[0] if balanced else VERDICTS[1] if held else VERDICTS[2],
    }


def _chunk_args(sweep: Sweep) -> tuple[str, float, bool]:
    """run_chunk's engine, criterion and controller-off pairing for a sweep."""
    twin = sweep.twin
    if twin is None:
        return sweep.engine, runner.STAND_ANKLE_DEG, False
    return sweep.engine, twin.stand_ankle_deg, twin.controller_off


def chunks(pending: Sequence[int], size: int) -> list[list[int]]:
    """Pending trial indices in chunks, never spanning a finished trial.

    Each chunk is a run of consecutive indices, so the part files stay disjoint ranges.

    Parameters
    ----------
    pending : sequence of int
        The trials still to run, ascending.
    size : int
        Trials per chunk at most.

    Returns
    -------
    list of list of int
        The chunks, in order.
    """
    out: list[list[int]] = []
    run: list[int] = []
    for i in pending:
        if run and (i != run[-1] + 1 or len(run) == size):
            out.append(run)
            run = []
        run.append(i)
    if run:
        out.append(run)
    return out


default_workers = runner.default_threads  # local worker processes by default: every core


def default_chunk(n_pending: int, workers: int) -> int:
    """Trials per chunk by default: about four chunks per worker, at most 32 trials each.

    Parameters
    ----------
    n_pending : int
        The trials still to run.
    workers : int
        The workers that run chunks.

    Returns
    -------
    int
        The chunk size, at least 1.
    """
    return max(1, min(DEFAULT_CHUNK_MAX, math.ceil(n_pending / (4 * max(1, workers)))))


def serial(sweep: Sweep, robot: Robot, work: list[list[int]], threads: int | None) -> Stream:
    """Run the chunks in this process, one after another.

    Parameters
    ----------
    sweep : Sweep
        The spec whose trials the chunks index.
    robot : Robot
        The robot every trial runs on.
    work : list of list of int
        The chunks, run in this order.
    threads : int, optional
        Threads of the batch engine per chunk (None: every core).

    Yields
    ------
    (list of int, list of dict)
        A chunk's trial indices and their summaries, in the chunks' order.
    """
    for idx in work:
        trials = [sweep.runner_trial(i) for i in idx]
        yield idx, run_chunk(sweep.base, robot, trials, threads, *_chunk_args(sweep))


#: How often a worker checks that its parent is still alive [s].
PARENT_POLL_S = 0.5


def watch_parent(parent_pid: int) -> None:
    """A worker's initializer: the worker ends itself once its parent process is gone.

    A parent killed with SIGKILL (or by the OOM killer) runs no cleanup, and its pool's
    workers would otherwise go on computing for nobody (and holding their memory). A daemon
    thread checks every :data:`PARENT_POLL_S` whether the worker's parent is still
    ``parent_pid`` (a dead parent's children are re-parented) and ends the process at once.

    Parameters
    ----------
    parent_pid : int
        The process that started the pool.
    """
    import os
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # no cleanup to run: the parent that wanted the results is gone

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """Local worker processes that exit with their parent (:func:`watch_parent`).

    Parameters
    ----------
    workers : int
        How many.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
        Spawned processes: a fresh interpreter each, no threads inherited (rich's refresh
        thread, numba's).
    """
    import multiprocessing
    import os

    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=watch_parent, initargs=(os.getpid(),)
    )


def process_pool(sweep: Sweep, robot: Robot, work: list[list[int]], workers: int) -> Stream:
    """Run the chunks on local worker processes, one thread each.

    Parameters
    ----------
    sweep : Sweep
        The spec; each chunk's trials are built here and sent to a worker.
    robot : Robot
        Pickled to the worker with each chunk.
    work : list of list of int
        The chunks, at most two per worker submitted at a time.
    workers : int
        Worker processes (spawned: no threads inherited).

    Yields
    ------
    (list of int, list of dict)
        A chunk's trial indices and their summaries, as chunks finish.
    """
    with worker_pool(workers) as pool:
        todo = iter(work)
        running: dict[Future, list[int]] = {}
        try:
            while True:
                while len(running) < 2 * workers:
                    idx = next(todo, None)
                    if idx is None:
                        break
                    trials = [sweep.runner_trial(i) for i in idx]
                    fut = pool.submit(run_chunk, sweep.base, robot, trials, 1, *_chunk_args(sweep))
                    running[fut] = idx
                if not running:
                    return
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in sorted(done, key=lambda f: running[f][0]):
                    idx = running.pop(fut)
                    yield idx, fut.result()
        except BaseException:
            for fut in running:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _cannot_connect(address: str, exc: BaseException) -> InputError:
    detail = " ".join(str(exc).split()) or type(exc).__name__
    return InputError(f"--scheduler {address}: cannot connect ({detail})")


def connect(address: str, timeout_s: float = 10.0) -> Any:
    """A Dask client for a scheduler.

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://HOST:8786``.
    timeout_s : float
        Seconds to wait for it to answer [s].

    Returns
    -------
    distributed.Client
        Connected, not set as the default client.

    Raises
    ------
    InputError
        Without dask.distributed, or where no scheduler answers.
    """
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            "--scheduler needs dask.distributed: pip install 'dask[distributed]'"
        ) from None
    import socket

    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme == "tcp":
            # Probe first: a Client that fails to connect complains again when collected.
            host, port = parse_host_port(location)
            socket.create_connection((host, port), timeout=timeout_s).close()
    except (OSError, ValueError, TypeError) as exc:
        raise _cannot_connect(address, exc) from None
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise _cannot_connect(address, exc) from None


def dask_workers(client: Any) -> int:
    """The workers a Dask client's scheduler has now.

    Parameters
    ----------
    client : distributed.Client
        The client.

    Returns
    -------
    int
        At least 1.
    """
    return max(1, len(client.scheduler_info().get("workers", {})))


def on_dask(sweep: Sweep, robot: Robot, work: list[list[int]], client: Any) -> Stream:
    """Run the chunks on a Dask cluster, two per worker in flight.

    The base parameters and the robot are scattered to the workers once; each chunk's task
    key is ``biobalance-chunk-<spec>-<first>-<last>-<run>``.

    Parameters
    ----------
    sweep : Sweep
        The spec (its hash names the tasks).
    robot : Robot
        Scattered to every worker once, with the base parameters.
    work : list of list of int
        The chunks, two per worker in flight.
    client : distributed.Client
        The cluster's client.

    Yields
    ------
    (list of int, list of dict)
        A chunk's trial indices and their summaries, as chunks finish.
    """
    import uuid

    from distributed import as_completed

    n_workers = dask_workers(client)
    base_f, robot_f = client.scatter([sweep.base, robot], broadcast=True)
    run = uuid.uuid4().hex[:8]  # a re-run on the same scheduler gets fresh task keys
    todo = iter(work)
    keys: dict[str, list[int]] = {}
    futures: list = []

    def submit():
        idx = next(todo, None)
        if idx is None:
            return None
        trials = [sweep.runner_trial(i) for i in idx]
        key = f"biobalance-chunk-{sweep.spec_hash[:12]}-{idx[0]}-{idx[-1]}-{run}"
        args = (base_f, robot_f, trials, 1, *_chunk_args(sweep))
        fut = client.submit(run_chunk, *args, key=key, pure=False)
        keys[fut.key] = idx
        futures.append(fut)
        return fut

    try:
        first = [f for f in (submit() for _ in range(2 * n_workers)) if f is not None]
        if not first:
            return
        pool = as_completed(first, loop=client.loop)
        for fut in pool:
            idx = keys.pop(fut.key)
            result = fut.result()
            fut.release()
            yield idx, result
            nxt = submit()
            if nxt is not None:
                pool.add(nxt)
    except BaseException:
        client.cancel(futures)
        raise


def execute(
    sweep: Sweep, robot: Robot, work: list[list[int]], workers: int, client: Any = None
) -> Stream:
    """The chunks on the executor a sweep asked for.

    Parameters
    ----------
    sweep, robot, work
        As for :func:`serial`.
    workers : int
        Local workers: 1 runs everything in this process on one thread; more start a
        process pool (unless there is only one chunk, which runs here on every core).
    client : distributed.Client, optional
        Given, the chunks go to its cluster.

    Returns
    -------
    iterator of (list of int, list of dict)
        A chunk's trial indices and their summaries, as chunks finish.
    """
    if client is not None:
        return on_dask(sweep, robot, work, client)
    if workers == 1 or len(work) <= 1:
        return serial(sweep, robot, work, threads=1 if workers == 1 else None)
    return process_pool(sweep, robot, work, min(workers, len(work)))
