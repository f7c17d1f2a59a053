"""Controller and plant in a loop at the controller's rate, with zero-order hold.

At each sample k (t = k T): the plant is sensed, :func:`controller_step` computes the torque,
the row (what the controller saw and commanded) is logged, the torque is applied and held
while the plant integrates to t + T, and the row gets the mean of the torque the actuators
applied over that period (``tau_mean_*``, :meth:`Plant.advance
<biobalance.sim.plant.Plant.advance>`; the run integrates one period past
its last row for it). The run stops early when a joint passes the fall angle (``fell``) or
the state stops being finite (``diverged``); the log up to then is kept.

Two engines run the same controller code:

- ``"compiled"``: the whole loop in one numba function that calls MuJoCo's C ``mj_step``
  directly on the plant's own ``MjData``, no Python per step (:mod:`biobalance.sim.compiled`):
  the muscle plant and the actuator twin, fixed or contact feet, any disturbance, the same
  bytes as ``"python"``.
- ``"python"``: a plain per-step loop over any :class:`~biobalance.sim.plant.Plant`
  (:func:`run_python`); the reference the compiled engine is tested against, and the shape the
  hardware loop has.

The compiled engines call MuJoCo's documented C functions on the bindings' own ``mjModel`` and
``mjData`` and read the bindings' arrays; what a kernel cannot prove is that the installed
libraries behave as the ones it was tested with. So the first compiled run of a process is
preceded by :func:`compiled_engine_problem`: a short case on each compiled engine against the
reference, which must give the same bytes. Where it fails, ``auto`` runs the reference engine
and says why in one line (:class:`EngineFallbackWarning`), and ``compiled`` is refused
(:func:`choose_engine`).
"""

from __future__ import annotations

import functools
import warnings
from typing import TYPE_CHECKING

import numpy as np

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.control.controller import configure, controller_step, initial_state, new_signals
from biobalance.sim.disturbances import COLUMNS as DISTURBANCE_COLUMNS
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.factory import build_plant, resolve_engine
from biobalance.trajectory import (
    COLUMNS,
    COMPLETED,
    DIVERGED,
    FELL,
    RUNNING,
    SLICES,
    STOP_NAMES,
    Trajectory,
    log_row,
    stop_code,
)

if TYPE_CHECKING:
    from biobalance.control.controller import ControllerConfig, Signals
    from biobalance.sim.plant import Plant

__all__ = [
    "ENGINES",
    "EngineFallbackWarning",
    "actuate",
    "choose_engine",
    "compiled_engine_problem",
    "n_samples",
    "run_python",
    "simulate",
]

ENGINES = ("auto", "compiled", "python")


def n_samples(p: Params) -> int:
    """The number of samples in a full run.

    Parameters
    ----------
    p : Params
        ``simulation.duration_s`` and ``controller.rate_hz``.

    Returns
    -------
    int
        Samples t = 0, T, ..., duration (inclusive).
    """
    return round(p.simulation.duration_s * p.controller.rate_hz) + 1


def simulate(p: Params, plant: Plant | Robot, engine: str = "auto") -> Trajectory:
    """Run the closed loop of Fig. 4 for ``p.simulation.duration_s`` seconds.

    Parameters
    ----------
    p : Params
        The controller, muscles, initial state ``p.initial`` and disturbances.
    plant : Plant or Robot
        What is controlled: any :class:`~biobalance.sim.plant.Plant`, for example one made by
        :func:`~biobalance.sim.factory.build_plant` (contact feet, the actuator twin). A
        :class:`~biobalance.config.robot.Robot` is shorthand for ``build_plant(p, robot)``.
    engine : {"auto", "compiled", "python"}
        ``compiled`` runs the muscle plant and the actuator twin with any feet and
        disturbances (:attr:`~biobalance.sim.plant.Plant.compiled`), ``python`` anything,
        ``auto`` picks ``compiled`` where it can. Both give the same bytes.

    Returns
    -------
    Trajectory
        One row per sample, t = 0, T, ..., duration (fewer if the robot fell or diverged).
    """
    if isinstance(plant, Robot):
        plant = build_plant(p, plant)
    return _run(p, plant, choose_engine(plant, p, engine)[0])


def _run(p: Params, plant: Plant, engine: str) -> Trajectory:
    """:func:`simulate` on an engine already chosen (``"compiled"`` or ``"python"``)."""
    cfg = configure(p)
    plant.reset(np.array(p.initial.q_rad), np.array(p.initial.qd_rad_s))
    # With sensing the log's q, qd are the sensors'; the true ones are logged beside them.
    active = p.disturbances.active() or plant.sensing
    dist = Disturbances(plant.model, p, cfg.period) if active else None
    columns = (*COLUMNS, *plant.extra_columns, *(DISTURBANCE_COLUMNS if dist else ()))
    log = np.zeros((n_samples(p), len(columns)))
    fall_rad = np.radians(p.simulation.fall_angle_deg)
    if engine == "compiled":
        from biobalance.sim.compiled import run_compiled

        rows, code = run_compiled(plant, cfg, log, fall_rad, dist)
    else:
        rows, code = run_python(plant, cfg, log, fall_rad, dist)
    return Trajectory(
        log[:rows], STOP_NAMES[code], cfg.period, p.simulation.duration_s, columns, dict(plant.meta)
    )


class EngineFallbackWarning(RuntimeWarning):
    """``--engine auto`` runs the reference engine: the compiled one failed its start-up check."""


# The start-up check's cases: the shipped robot, 25 controller samples (0.024 s at 1 kHz), on
# the twin with contact feet (the Maestro profile, every imperfection, sensor noise), on the
# muscle plant with the same feet and noise, and on the fixed-feet muscle plant: between them
# both actuator stages and every MuJoCo call of the compiled kernel.
_CHECK_DURATION_S = 0.024


def _check_cases() -> list[tuple[Params, Plant, Plant]]:
    """(parameters, plant for the reference, plant for the compiled engine) per case."""
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.hardware.config import example_path, load_hardware

    robot = load_robot()
    fixed = load_params().with_updates({"simulation.duration_s": _CHECK_DURATION_S})
    twin = fixed.with_updates(
        {"plant.feet": "contact", "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1]}
    )
    hw = load_hardware(example_path("maestro"))
    return [
        (twin, build_plant(twin, robot, hw), build_plant(twin, robot, hw)),
        (twin, build_plant(twin, robot), build_plant(twin, robot)),
        (fixed, build_plant(fixed, robot), build_plant(fixed, robot)),
    ]


@functools.cache
def compiled_engine_problem() -> str | None:
    """Why the compiled engines cannot run here, or None: checked once per process.

    Each case of the check runs on the reference engine and on the compiled one, and the two
    logs must be the same doubles (NaN where the reference has NaN), as the test suite demands
    of every case. A compiled engine that cannot load (a missing MuJoCo symbol, numba unable
    to compile) or that differs fails the check.

    Returns
    -------
    str or None
        One line saying what failed, or None when the compiled engines agree with the
        reference on the installed libraries.
    """
    import mujoco

    try:
        for p, reference, compiled in _check_cases():
            want = _run(p, reference, "python")
            got = _run(p, compiled, "compiled")
            if not np.array_equal(want.log, got.log, equal_nan=True):
                return (
                    "the compiled engine differs from the reference engine on MuJoCo "
                    f"{mujoco.__version__}"
                )
    except Exception as exc:  # any failure to load or run means: do not use it
        first = str(exc).strip().splitlines()
        return (
            f"the compiled engine does not run ({type(exc).__name__}: {first[0] if first else ''})"
        )
    return None


def choose_engine(plant: Plant, p: Params, engine: str = "auto") -> tuple[str, str | None]:
    """The engine that runs this case, after :func:`compiled_engine_problem`.

    Parameters
    ----------
    plant : Plant
        The plant to run.
    p : Params
        The parameters.
    engine : {"auto", "compiled", "python"}
        What was asked for.

    Returns
    -------
    engine : str
        ``"compiled"`` or ``"python"``: :func:`~biobalance.sim.factory.resolve_engine`'s
        choice, except that ``auto`` takes ``"python"`` where the compiled engine failed its
        start-up check (with an :class:`EngineFallbackWarning`).
    why : str or None
        The check's line when ``auto`` fell back to the reference engine, else None.

    Raises
    ------
    InputError
        ``compiled`` asked for a case it cannot run, or where it failed its start-up check.
    """
    ran = resolve_engine(plant, engine)
    if ran != "compiled":
        return ran, None
    problem = compiled_engine_problem()
    if problem is None:
        return ran, None
    if engine == "compiled":
        from biobalance.config.errors import InputError

        raise InputError(f"--engine compiled: {problem}; use --engine python (or auto)")
    warnings.warn(
        f"{problem}; running the reference engine (--engine python)",
        EngineFallbackWarning,
        stacklevel=2,
    )
    return "python", problem


def run_python(
    plant: Plant,
    cfg: ControllerConfig,
    log: np.ndarray,
    fall_rad: float,
    dist: Disturbances | None = None,
) -> tuple[int, int]:
    """The plain per-step loop of Fig. 4 over any plant, with zero-order hold.

    The reference the compiled engine is tested against, and the engine for every plant the
    compiled one does not run (:attr:`~biobalance.sim.plant.Plant.compiled` False).

    Parameters
    ----------
    plant : Plant
        Reset to the initial state already.
    cfg : ControllerConfig
        From :func:`~biobalance.control.controller.configure`.
    log : numpy.ndarray, shape (n_samples, n_columns)
        Filled row by row: :data:`~biobalance.trajectory.COLUMNS`, then the plant's
        ``extra_columns``, then (with ``dist``) the disturbance columns.
    fall_rad : float
        Fall angle [rad]; a joint (or, with contact, the feet's pitch) beyond it stops the
        run.
    dist : Disturbances, optional
        Pushes, floor motion, sensor errors and delay.

    Returns
    -------
    rows : int
        Rows of ``log`` filled.
    code : int
        :data:`~biobalance.trajectory.COMPLETED`, ``FELL`` or ``DIVERGED``.
    """
    state, sig = initial_state(), new_signals()
    xfrc = np.zeros((plant.model.nbody, 6)) if dist is not None else None
    for k in range(log.shape[0]):
        t = k * cfg.period
        q_true, qd_true = plant.sense()
        code = stop_code(q_true, qd_true, fall_rad)
        if code == DIVERGED:
            return k, code
        q, qd = dist.measured(q_true, qd_true) if dist is not None else (q_true, qd_true)
        q, qd = plant.digitise(q, qd)  # the potentiometers, where the plant models them
        controller_step(cfg, state, q, qd, sig)
        log_row(log[k], t, q, qd, sig)
        tipped = actuate(plant, sig, log[k], t, q_true, qd_true, fall_rad, dist, xfrc) == FELL
        if code == FELL or tipped:  # a joint past the fall angle, or the feet tipped over
            return k + 1, FELL
    return log.shape[0], COMPLETED


def actuate(
    plant: Plant,
    sig: Signals,
    row: np.ndarray,
    t: float,
    q_true: np.ndarray,
    qd_true: np.ndarray,
    fall_rad: float,
    dist: Disturbances | None = None,
    xfrc: np.ndarray | None = None,
) -> int:
    """A sample's second half, after the controller: the plant acts for one period.

    The output is held (``plant.apply``), the disturbances' forces act (``plant.push``), the
    plant's own columns are measured at the sample instant and the period is integrated
    (``plant.advance``), its mean applied torque into the row. :func:`run_python` and the
    Gymnasium environments (:mod:`biobalance.envs`) call it, so both step a plant alike.

    Parameters
    ----------
    plant : Plant
        The plant.
    sig : Signals
        The controller's sample (its ``tau`` or ``stretch_filt``).
    row : numpy.ndarray
        The sample's log row: :data:`~biobalance.trajectory.COLUMNS` (filled by
        :func:`~biobalance.trajectory.log_row`), the plant's ``extra_columns``, then (with
        ``dist``) the disturbance columns; the plant's and disturbance columns and
        ``tau_mean_*`` are written here.
    t : float
        Sample time [s].
    q_true, qd_true : numpy.ndarray, shape (3,)
        The true state at the sample [rad, rad/s] (logged with ``dist``).
    fall_rad : float
        Fall angle [rad]: with contact, the feet's pitch beyond it is a fall.
    dist : Disturbances, optional
        Pushes and floor motion.
    xfrc : numpy.ndarray, shape (nbody, 6), optional
        Scratch for the forces (with ``dist``).

    Returns
    -------
    int
        :data:`~biobalance.trajectory.FELL` when the feet tipped past the fall angle, else
        :data:`~biobalance.trajectory.RUNNING`; the period is integrated either way (every
        row has its mean torque, the last one's too).
    """
    n_base, n_extra = len(COLUMNS), len(plant.extra_columns)
    plant.apply(sig)
    if dist is not None:
        assert xfrc is not None
        fx, fz, a = dist.forces(t, xfrc)
        plant.push(xfrc)
        row[n_base + n_extra :] = (fx, fz, a, *q_true, *qd_true)
    code = RUNNING
    if n_extra:
        plant.measure(row[n_base : n_base + n_extra])
        pitch = _pitch_column(plant)
        if pitch is not None and abs(row[n_base + pitch]) > fall_rad:
            code = FELL  # the whole robot tipped over its feet
    plant.advance(row[SLICES["tau_mean"]])
    return code


def _pitch_column(plant: Plant) -> int | None:
    extra = plant.extra_columns
    return extra.index("foot_pitch_rad") if "foot_pitch_rad" in extra else None
