"""The one way to run many trials: gain search, reproduce, diagnose, tune and sweep all use it.

Like Drake's ``MonteCarloSimulation(make_simulator, output, ...)``: a trial is a set of dotted
parameter updates relative to a base (:meth:`Params.with_updates`), optionally the hardware
of an actuator twin; :func:`run_trials` builds each trial's plant
(:func:`build_trial_plant`), runs the closed loop and hands the trajectory to
``output(k, trajectory, params)``, which returns what the caller keeps (by default the run's
:func:`~biobalance.analysis.outcome.summarize` dict) and may write the run's files.

Two engines:

- ``"mujoco"``: every trial through :func:`~biobalance.sim.loop.simulate` (the reference;
  contact, twin, disturbances, any robot), any ``output``; one after another, or on
  ``threads`` threads (the compiled engines release the GIL) or ``processes`` processes
  (what the Python loop needs to use more than one core).
- ``"batch"``: summaries only, through :func:`biobalance.sim.batch.run_batch` (the compiled
  closed-form fixed-feet engine on every core, MuJoCo in the same pool for what it does not
  model); also understands ``mass_scale.<body>`` and ``inertia_scale.<body>`` updates.
  It agrees with ``"mujoco"`` to round-off (tests/sim/test_batch.py), not to the bit.

The robot's unknowns (the physical robot against what the pipeline believes) are keys of a
trial's updates beside the parameters, for the ``"mujoco"`` engine, in the one vocabulary of
:mod:`biobalance.sim.unknowns` that deviation files use too: ``mass_scale.<body>``,
``inertia_scale.<body>``, ``com_scale.<body>`` (the MuJoCo model, scaled before the feet
settle: :func:`scale_bodies`) and, with a twin, ``spring_scale`` (``.soft``, ``.stiff``),
``servo_speed_scale``, ``slack_error_deg.<servo>``, ``slack_offset_deg.<joint>`` (the
emulated robot gets :func:`physical_hardware`, the pipeline keeps the file's values) and
``sensor_offset_deg.<joint>`` (a sensor bias, :func:`trial_params`).

A trial's ``deviation`` (an identified robot, ``identify``'s ``identified.toml``, or a truth
file: :class:`~biobalance.sim.unknowns.Deviation`) is the physical robot the updates' unknowns
deviate *from*: its scales multiply the updates', its offsets add to theirs
(:func:`trial_deviation`), so the same robot given as a file or as axes is the same trial. The
pipeline still believes the hardware file (:func:`trial_params`, :func:`build_trial_plant`;
docs/identification.md says why).

Sensor bias (``disturbances.sensor_bias_deg``), friction (``plant.friction``) and noise are
parameters. :func:`robot_summary` is the output a robot study needs: ``summarize`` plus what
the feet did (:func:`~biobalance.analysis.ground.contact_summary`), the largest |ankle| of the
whole run, the late rms sway and whether the robot ``stands`` (:data:`STAND_ANKLE_DEG`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.analysis.ground import contact_summary
from biobalance.analysis.outcome import summarize
from biobalance.config.errors import InputError
from biobalance.config.params import Params, is_finite_number
from biobalance.config.robot import Robot
from biobalance.sim.batch import default_threads, run_batch
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import simulate
from biobalance.sim.unknowns import (
    HARDWARE_SCALES,
    MODEL_BODIES,
    SLACK_KEY,
    Deviation,
    kind_of,
    nominal,
    physical_hardware,
    scale_bodies,
)
from biobalance.trajectory import Trajectory

if TYPE_CHECKING:
    from biobalance.hardware.config import HardwareConfig
    from biobalance.sim.plant import Plant
    from biobalance.sim.twin import ServoOptions

__all__ = [
    "ENGINES",
    "HARDWARE_SCALES",
    "MODEL_BODIES",
    "SLACK_KEY",
    "STAND_ANKLE_DEG",
    "Trial",
    "build_trial_plant",
    "default_threads",
    "on_cluster",
    "physical_hardware",
    "robot_output",
    "robot_summary",
    "run_trials",
    "scale_bodies",
    "split_updates",
    "trial_deviation",
    "trial_params",
]

ENGINES = ("mujoco", "batch")
# "stand" [SPEC 7] = not fallen, feet down, ankle within +-5 deg over the whole run.
STAND_ANKLE_DEG = 5.0


@dataclass(frozen=True)
class Trial:
    """One run of a set: updates to the base parameters and, optionally, the actuator twin.

    Attributes
    ----------
    updates : mapping
        Dotted :meth:`Params.with_updates` keys, e.g. ``{"controller.kp": [25, 185, 0]}``,
        and the robot's unknowns (module docstring).
    hardware : HardwareConfig, optional
        Given, the joint torques come from the servos and springs of this hardware
        (:class:`~biobalance.sim.twin.ServoTwinPlant`) instead of the muscle model; it is
        what the pipeline believes.
    servo_options : ServoOptions, optional
        The twin's imperfections (default: all on).
    sensing : bool
        The twin's controller sees the hardware file's potentiometers (resolution, filtered
        difference velocity) instead of the true state.
    deviation : Deviation, optional
        The physical robot's deviations from the robot and hardware files (an identified
        robot); the updates' unknowns compose on top (module docstring). Needs ``hardware``.
    """

    updates: Mapping[str, Any] = field(default_factory=dict)
    hardware: HardwareConfig | None = None
    servo_options: ServoOptions | None = None
    sensing: bool = False
    deviation: Deviation | None = None


Output = Callable[[int, Trajectory, Params], Any]


def _summary(k: int, traj: Trajectory, p: Params) -> dict[str, Any]:
    return summarize(traj, p)


def split_updates(updates: Mapping[str, Any]) -> tuple[dict[str, Any], Deviation]:
    """A trial's updates split into parameters and the robot's unknowns.

    Parameters
    ----------
    updates : mapping
        The trial's keys (module docstring).

    Returns
    -------
    params : dict
        The :meth:`Params.with_updates` keys.
    unknowns : Deviation
        The keys of :mod:`biobalance.sim.unknowns` (``mass_scale.<body>``, ``spring_scale``,
        ``slack_error_deg.<servo>``, ``sensor_offset_deg.<joint>``, ...), where given.

    Raises
    ------
    InputError
        For a scale that is not a number > 0 or an offset that is not a finite number.
    """
    params: dict[str, Any] = {}
    unknowns: dict[str, float] = {}
    for key, value in updates.items():
        if kind_of(key) is None:
            params[key] = value
        elif nominal(key) == 1.0 and not (is_finite_number(value) and value > 0):
            raise InputError(f"'{key}' must be a number > 0, got {value!r}")
        elif not is_finite_number(value):
            raise InputError(f"'{key}' must be a finite number [deg], got {value!r}")
        else:
            unknowns[key] = float(value)
    return params, Deviation(unknowns)


def trial_deviation(trial: Trial) -> Deviation:
    """The physical robot of a trial: its deviation with its updates' unknowns on top.

    Parameters
    ----------
    trial : Trial
        The trial.

    Returns
    -------
    Deviation
        ``trial.deviation`` composed with the updates' unknowns (scales multiply, offsets
        add: :meth:`~biobalance.sim.unknowns.Deviation.compose`).
    """
    _, unknowns = split_updates(trial.updates)
    return unknowns if trial.deviation is None else trial.deviation.compose(unknowns)


def trial_params(base: Params, trial: Trial) -> Params:
    """A trial's parameters: its updates applied and, with a deviation, the physical robot's
    sensor offsets added to ``disturbances.sensor_bias_deg``.

    Parameters
    ----------
    base : Params
        The parameters every trial starts from.
    trial : Trial
        The trial.

    Returns
    -------
    Params
        What :func:`build_trial_plant` and the closed loop get.

    Notes
    -----
    The robot's sensor offsets (``sensor_offset_deg.<joint>``, of the deviation and the
    updates) are sensor biases here
    (:func:`~biobalance.experiments.identify.deviation.with_sensor_offsets`).
    """
    params, _ = split_updates(trial.updates)
    p = base.with_updates(params) if params else base
    dev = trial_deviation(trial)
    if any(dev.sensor_offsets()):
        from biobalance.experiments.identify.deviation import with_sensor_offsets

        p = with_sensor_offsets(p, dev)
    return p


def build_trial_plant(p: Params, robot: Robot, trial: Trial) -> Plant:
    """The plant of one trial of the ``"mujoco"`` engine, not yet reset.

    Parameters
    ----------
    p : Params
        The trial's parameters (:func:`trial_params`: its updates and the deviation's sensor
        offsets applied).
    robot : Robot
        The robot file.
    trial : Trial
        The hardware (belief), imperfections and sensing; its updates' body scales and
        hardware unknowns, composed with its deviation (module docstring).

    Returns
    -------
    Plant
        :func:`~biobalance.sim.factory.build_plant`'s plant, or the twin with the physical
        hardware, its bodies scaled.

    Raises
    ------
    InputError
        For a hardware unknown without a twin, an unknown body or servo.
    """
    dev = trial_deviation(trial)
    unknowns = dev.hardware_keys()
    if trial.hardware is None:
        if unknowns or trial.sensing or trial.deviation is not None:
            what = ", ".join(unknowns) or ("sensing" if trial.sensing else "a deviation")
            raise InputError(f"{what}: needs the actuator twin (a hardware file)")
        plant = build_plant(p, robot)
    elif not unknowns and not trial.sensing and trial.deviation is None:
        plant = build_plant(p, robot, trial.hardware, trial.servo_options)
    else:
        from biobalance.sim.twin import ServoTwinPlant

        # the pipeline keeps trial.hardware; the robot is the deviated one
        plant = ServoTwinPlant.build(
            robot,
            p,
            trial.hardware,
            trial.servo_options,
            physical=physical_hardware(trial.hardware, dev) if unknowns else None,
            sensing=trial.sensing,
        )
    bodies = dev.body_scales()
    if bodies:
        plant.scale_bodies(bodies)
    return plant


def robot_summary(
    traj: Trajectory, p: Params, stand_ankle_deg: float = STAND_ANKLE_DEG
) -> dict[str, Any]:
    """What a robot study needs of one run: did it stand, and how.

    Parameters
    ----------
    traj : Trajectory
        The run (true angles where it sensed through the pots).
    p : Params
        Its parameters (``plant.feet``, ``plant.friction``).
    stand_ankle_deg : float
        The largest |ankle| [deg] over the whole run that still counts as standing.

    Returns
    -------
    dict
        :func:`~biobalance.analysis.outcome.summarize`'s keys; ``fell`` (fell or diverged);
        with contact feet :func:`~biobalance.analysis.ground.contact_summary`'s
        ``feet_lifted``, ``feet_lifted_at_s``, ``feet_slipped``, ``feet_slipped_at_s``,
        ``friction_ratio_max``, ``cop_margin_min_m``; ``ankle_abs_max_deg`` (whole run)
        and ``ankle_rms_late_deg`` (rms about its mean over the second half) [deg];
        ``stands`` (not fallen, feet down, |ankle| <= ``stand_ankle_deg``) and ``failure``
        (the first reason it does not stand, "" if it stands).
    """
    s = summarize(traj, p)
    fell = s["outcome"] in ("fell", "diverged")
    out: dict[str, Any] = {**s, "fell": fell}
    lifted = slipped = False
    if p.plant.feet == "contact" and traj.log.shape[0]:
        g = contact_summary(traj, p.plant.friction)
        lifted, slipped = g["feet_lifted"], g["feet_slipped"]
        for k in (
            "feet_lifted",
            "feet_lifted_at_s",
            "feet_slipped",
            "feet_slipped_at_s",
            "friction_ratio_max",
            "cop_margin_min_m",
        ):
            out[k] = g[k]
    ankle = np.degrees(traj.true_state()[0][:, 0]) if traj.log.shape[0] else np.zeros(1)
    late = ankle[len(ankle) // 2 :]
    finite = bool(np.all(np.isfinite(ankle)))
    out["ankle_abs_max_deg"] = float(np.max(np.abs(ankle))) if finite else None
    rms = float(np.sqrt(np.mean((late - late.mean()) ** 2))) if finite else None
    out["ankle_rms_late_deg"] = rms
    tilted = not finite or out["ankle_abs_max_deg"] > stand_ankle_deg
    failure = (
        "fell"
        if fell
        else "feet lifted"
        if lifted
        else "feet slid"
        if slipped
        else f"|ankle| > {stand_ankle_deg:g} deg"
        if tilted
        else ""
    )
    out["stands"] = failure == ""
    out["failure"] = failure
    return out


def _robot_output(stand_ankle_deg: float, k: int, traj: Trajectory, p: Params) -> dict:
    return robot_summary(traj, p, stand_ankle_deg)


def robot_output(stand_ankle_deg: float = STAND_ANKLE_DEG) -> Output:
    """:func:`robot_summary` as a :func:`run_trials` output (picklable, for processes).

    Parameters
    ----------
    stand_ankle_deg : float
        As for :func:`robot_summary` [deg].

    Returns
    -------
    callable
        ``output(k, traj, p)``.
    """
    return functools.partial(_robot_output, stand_ankle_deg)


def _one(base: Params, robot: Robot, trial: Trial, k: int, output: Output) -> Any:
    p = trial_params(base, trial)
    return output(k, simulate(p, build_trial_plant(p, robot, trial)), p)


def _chunk(base: Params, robot: Robot, items: list[tuple[int, Trial]], output: Output) -> list:
    return [_one(base, robot, t, k, output) for k, t in items]


def run_trials(
    base: Params,
    robot: Robot,
    trials: Sequence[Trial | Mapping[str, Any]],
    output: Output | None = None,
    *,
    engine: str = "mujoco",
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
    processes: int | None = None,
    client: Any = None,
) -> list[Any]:
    """Run every trial and return ``output(k, trajectory, params)`` of each, in order.

    Parameters
    ----------
    base : Params
        The parameters every trial starts from.
    robot : Robot
        The robot file.
    trials : sequence of Trial or mapping
        A mapping is ``Trial(updates=mapping)``.
    output : callable, optional
        ``output(k, traj, p) -> result`` for trial ``k``, ``p`` its parameters (default: the
        run's ``summarize`` dict). Only the ``"mujoco"`` engine takes one; with
        ``processes`` it must be picklable (a module-level function, :func:`robot_output`).
    engine : {"mujoco", "batch"}
        See the module docstring.
    progress : callable, optional
        ``progress(n)`` with the number of trials finished so far.
    threads : int, optional
        Worker threads: of the ``"batch"`` engine (default: the cores available); of the
        ``"mujoco"`` engine (default 1: one after another), which uses more than one core
        where its engine is compiled (the twin's, the fixed-feet loop: they release the GIL).
    processes : int, optional
        ``"mujoco"`` engine only: worker processes (spawned), for what runs in the Python
        loop (which holds the GIL: a plant the compiled engines cannot run). Not with
        ``threads``.
    client : distributed.Client, optional
        A Dask client: the trials go to its cluster's workers in chunks, one thread each
        (``threads`` and ``processes`` are then ignored). Without one, the client of an
        enclosing :func:`on_cluster`, if any. ``output`` must then be picklable.

    Returns
    -------
    list
        One result per trial, in the trials' order.
    """
    items = [t if isinstance(t, Trial) else Trial(updates=t) for t in trials]
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; expected one of {ENGINES}")
    if engine == "batch" and (
        output is not None or any(t.hardware is not None or t.sensing for t in items)
    ):
        raise ValueError("the batch engine returns summaries only, without the twin")
    client = client if client is not None else _CLIENT.get()
    if client is not None and items:
        return _on_dask(base, robot, items, output, progress, engine, client)
    if engine == "batch":
        updates = [t.updates for t in items]
        return run_batch(base, robot, updates, summarize, progress, threads)
    if threads and processes:
        raise ValueError("run_trials: threads or processes, not both")
    output = output or _summary
    n_workers = min(len(items), max(threads or 1, processes or 1))
    if n_workers <= 1:  # one after another, each its own chunk
        runs = (([(k, t)], [_one(base, robot, t, k, output)]) for k, t in enumerate(items))
        return _gather(len(items), runs, progress)
    return _pooled(base, robot, items, output, progress, n_workers, bool(processes))


_CLIENT: ContextVar[Any] = ContextVar("biobalance_trials_client", default=None)


@contextmanager
def on_cluster(client: Any) -> Iterator[Any]:
    """Run every :func:`run_trials` inside the block on a Dask cluster.

    What calls the trial runner many times (``tune``'s searches: every generation, the
    margins, the controller-off runs) then sends each batch of trials to the cluster without
    being told about it::

        with on_cluster(Client("tcp://HOST:8786")) as client:
            result = tune_robot(p, robot, twin, budget=120)

    Parameters
    ----------
    client : distributed.Client or None
        The cluster's client (None: the block runs as without it).

    Yields
    ------
    distributed.Client or None
        The client.
    """
    token = _CLIENT.set(client)
    try:
        yield client
    finally:
        _CLIENT.reset(token)


def _chunks(items: list[Trial], workers: int, most: int) -> list[list[tuple[int, Trial]]]:
    """``(index, trial)`` of every trial, in the trials' order, in chunks of about a quarter
    of a worker's share and at most ``most`` trials."""
    size = max(1, min(most, math.ceil(len(items) / (4 * workers))))
    indexed = list(enumerate(items))
    return [indexed[i : i + size] for i in range(0, len(indexed), size)]


def _gather(n: int, finished: Iterable[tuple[list[tuple[int, Trial]], list]], progress) -> list:
    """The results of ``n`` trials in their order, from ``(chunk, its results)`` as chunks
    finish; ``progress(done)`` after each."""
    results: list[Any] = [None] * n
    done = 0
    for chunk, out in finished:
        for (k, _), r in zip(chunk, out, strict=True):
            results[k] = r
        done += len(chunk)
        if progress is not None:
            progress(done)
    return results


def _batch_chunk(base: Params, robot: Robot, updates: list) -> list:
    """A chunk of the batch engine's trials on one thread (a Dask task)."""
    return run_batch(base, robot, updates, summarize, None, 1)


def _on_dask(base, robot, items, output, progress, engine: str, client: Any) -> list:
    """The trials in chunks on a Dask cluster (the base and the robot scattered once);
    results in the trials' order."""
    from distributed import as_completed

    workers = max(1, len(client.scheduler_info().get("workers", {})))
    work = _chunks(items, workers, 32)
    # unique keys: a later call scattering equal objects must not share (and lose) these
    base_f, robot_f = client.scatter([base, robot], broadcast=True, hash=False)
    futures = {}
    for chunk in work:
        if engine == "batch":
            fut = client.submit(
                _batch_chunk, base_f, robot_f, [t.updates for _, t in chunk], pure=False
            )
        else:
            fut = client.submit(_chunk, base_f, robot_f, chunk, output or _summary, pure=False)
        futures[fut] = chunk
    try:
        finished = as_completed(list(futures), loop=client.loop)
        return _gather(len(items), ((futures[f], f.result()) for f in finished), progress)
    except BaseException:
        client.cancel(list(futures))
        raise


def _pooled(base, robot, items, output, progress, n_workers: int, processes: bool) -> list:
    """The trials on a pool, in chunks of a few trials (a process receives the base and the
    robot once per chunk); results in the trials' order."""
    if processes:
        import multiprocessing

        # spawn: a fresh interpreter, no threads inherited (rich's refresh thread, numba's)
        pool = ProcessPoolExecutor(n_workers, mp_context=multiprocessing.get_context("spawn"))
    else:
        pool = ThreadPoolExecutor(n_workers)
    with pool:
        work = _chunks(items, n_workers, 8 if processes else 1)
        futures = [(c, pool.submit(_chunk, base, robot, c, output)) for c in work]
        try:
            return _gather(len(items), ((c, fut.result()) for c, fut in futures), progress)
        except BaseException:
            for _, fut in futures:
                fut.cancel()
            raise
