"""One trial of a sweep, from its mapping of updates to a log: parameters, scales, the kernel.

:func:`split_trial` separates a trial's ``Params`` updates from its perturbations (link mass
and inertia scales, sensor noise); :func:`unsupported` says why the closed-form engine cannot
run a trial (contact feet, the cable, sampled muscles, ...); such a trial runs on MuJoCo
(:func:`mujoco_trial`). :func:`simulate_fixed` runs one trial on the batched engine with its
full log (for checks and plots); the per-thread workspace and the glue that calls the kernel
(:mod:`biobalance.sim.batch.kernel`) are shared with the thread pool
(:mod:`biobalance.sim.batch.pool`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    configure,
    initial_state,
    new_signals,
)
from biobalance.sim.batch.chain import LINKS, Chain
from biobalance.sim.batch.kernel import SCRATCH_SIZE, _trial
from biobalance.sim.disturbances import COLUMNS as DISTURBANCE_COLUMNS
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import n_samples, simulate
from biobalance.sim.mujoco_plant import link_bodies
from biobalance.trajectory import COLUMNS, STOP_NAMES, Trajectory

__all__ = [
    "NOISE_KEY",
    "PERTURBATIONS",
    "WIDTH",
    "mujoco_trial",
    "simulate_fixed",
    "split_trial",
    "unsupported",
]


PERTURBATIONS = ("mass_scale.", "inertia_scale.")  # trial keys that are not Params keys
NOISE_KEY = "sensor_noise_deg"  # trial key for disturbances.sensor_noise_deg


def unsupported(p: Params) -> list[str]:
    """Why the batched engine cannot run these parameters.

    Parameters
    ----------
    p : Params
        One trial's parameters.

    Returns
    -------
    list of str
        One reason per unsupported feature (contact feet, suspension, sampled muscles, another
        integrator, pushes, floor motion, delay); empty when the engine can run them.
    """
    s, d = p.simulation, p.disturbances
    why = []
    if p.plant.feet != "fixed":
        why.append("plant.feet is not 'fixed'")
    if p.suspension.enabled:
        why.append("the suspension is enabled")
    if s.muscles != "continuous":
        why.append("simulation.muscles is not 'continuous'")
    if s.integrator != "implicitfast":
        why.append("simulation.integrator is not 'implicitfast' (the step mirrors it)")
    if d.pushes or d.floor_accel or d.feedback_delay_s > 0:
        why.append("pushes, floor motion and feedback delay are not modelled")
    return why


def _link_index(model: mujoco.MjModel, name: str) -> int:
    names = [model.body(b).name for b in link_bodies(model)]
    if name in names:
        return names.index(name)
    if name in LINKS:
        return LINKS.index(name)
    raise InputError(
        f"unknown body '{name}' (the moving links are {', '.join(LINKS)}"
        f" or, in this robot, {', '.join(names)})"
    )


def split_trial(
    trial: Mapping[str, Any], model: mujoco.MjModel
) -> tuple[dict, np.ndarray, np.ndarray]:
    """Split one trial's mapping into parameter updates and link scales.

    Parameters
    ----------
    trial : mapping
        ``mass_scale.<body>`` scales the link's mass and inertia, ``inertia_scale.<body>``
        its inertia only (a link's inertia is scaled by the product of the two); body is
        shanks, thighs, trunk or the model's own name of the link. ``sensor_noise_deg`` (a
        number [deg] for all three joints, or three numbers) is
        ``disturbances.sensor_noise_deg``. Every other key goes to ``Params.with_updates``.
    model : mujoco.MjModel
        The robot, for its link names.

    Returns
    -------
    updates : dict
        Dotted ``Params`` keys -> values.
    mass_scale : numpy.ndarray, shape (3,)
        Per link (shanks, thighs, trunk).
    inertia_scale : numpy.ndarray, shape (3,)
        Per link.

    Raises
    ------
    InputError
        For a scale that is not a positive number, or an unknown body.
    """
    updates: dict[str, Any] = {}
    mass = np.ones(3)
    inertia = np.ones(3)
    for key, value in trial.items():
        if key.startswith(PERTURBATIONS):
            kind, _, body = key.partition(".")
            try:
                scale = float(value)
            except (TypeError, ValueError):
                scale = float("nan")
            if not (np.isfinite(scale) and scale > 0):
                raise InputError(f"'{key}' must be a positive number, got {value!r}")
            i = _link_index(model, body)
            if kind == "mass_scale":
                mass[i] *= scale  # mass and, through it, inertia
            else:
                inertia[i] *= scale  # inertia only
        elif key == NOISE_KEY:
            noise = [value] * 3 if np.isscalar(value) else list(value)
            updates["disturbances.sensor_noise_deg"] = noise
        else:
            updates[key] = value
    return updates, mass, inertia


@dataclass
class _Trial:
    """One trial, resolved: parameters, scales, and what the kernel needs (``cfg`` is None
    when the trial runs on MuJoCo instead)."""

    p: Params
    mass_scale: np.ndarray
    inertia_scale: np.ndarray
    n: int
    cfg: ControllerConfig | None = None
    mass: np.ndarray | None = None
    iyy: np.ndarray | None = None
    bias: np.ndarray | None = None
    noise: np.ndarray | None = None

    @property
    def width(self) -> int:
        """Log columns: COLUMNS, and the disturbance columns when the sensors err."""
        return len(COLUMNS) + (len(DISTURBANCE_COLUMNS) if self.noise.shape[0] else 0)


WIDTH = len(COLUMNS) + len(DISTURBANCE_COLUMNS)  # of the kernel's log buffers


def _prepare(base: Params, model: mujoco.MjModel, chain: Chain | None, trial) -> _Trial:
    updates, ms, js = split_trial(trial, model)
    p = base.with_updates(updates) if updates else base
    t = _Trial(p, ms, js, n_samples(p))
    if chain is None or unsupported(p):
        return t
    d = p.disturbances
    if any(d.sensor_noise_deg) or any(d.sensor_bias_deg):
        # The stream of Disturbances.measured: a fresh generator, 3 normals per sample.
        rng = np.random.default_rng(d.noise_seed)
        z = rng.standard_normal((t.n, 3)) if any(d.sensor_noise_deg) else np.zeros((t.n, 3))
        t.noise = np.radians(d.sensor_noise_deg) * z
        t.bias = np.radians(d.sensor_bias_deg)
    else:
        t.noise = np.zeros((0, 3))
        t.bias = np.zeros(3)
    t.cfg = configure(p)
    t.mass = chain.mass * ms
    t.iyy = chain.iyy * ms * js
    return t


class _Workspace:
    """What a trial writes at every step (state, velocities, the controller's state and
    signals, scratch), in one block per worker thread, 64-byte aligned and padded: two
    threads writing small arrays that happen to share a cache line (numpy places small
    arrays side by side) slow each other down to about one core's speed (false sharing)."""

    PAD = 16  # doubles (128 bytes) before and after

    def __init__(self) -> None:
        state, sig = initial_state(), new_signals()
        shapes = [(3,), (3,), (SCRATCH_SIZE,)] + [a.shape for a in (*state, *sig)]
        sizes = [int(np.prod(s)) for s in shapes]
        self._buf = np.zeros(sum(sizes) + 2 * self.PAD + 8)
        offset = self.PAD + (-(self._buf.ctypes.data // 8)) % 8
        views = []
        for shape, size in zip(shapes, sizes, strict=True):
            views.append(self._buf[offset : offset + size].reshape(shape))
            offset += size
        self.q, self.v, self.scratch = views[:3]
        self.state = ControllerState(*views[3 : 3 + len(state)])
        self.sig = Signals(*views[3 + len(state) :])

    def reset(self, q: list[float], qd: list[float]) -> None:
        """Zero everything (the controller's initial state, SPEC 3) and set the state."""
        self._buf[:] = 0.0
        self.q[:] = q
        self.v[:] = qd


def _run(t: _Trial, chain: Chain, log: np.ndarray, ws: _Workspace) -> tuple[int, int]:
    """The kernel on one prepared trial; ``log`` (C order) has >= t.n rows, WIDTH columns."""
    p = t.p
    ws.reset(p.initial.q_rad, p.initial.qd_rad_s)
    return _trial(
        t.cfg,
        ws.state,
        ws.sig,
        t.mass,
        chain.com,
        chain.offset,
        t.iyy,
        chain.gravity,
        p.simulation.plant_timestep_s,
        p.substeps(),
        ws.q,
        ws.v,
        float(np.radians(p.simulation.fall_angle_deg)),
        t.bias,
        t.noise,
        log[: t.n],
        ws.scratch,
    )


def _trajectory(t: _Trial, log: np.ndarray, rows: int, code: int) -> Trajectory:
    columns = COLUMNS if t.width == len(COLUMNS) else (*COLUMNS, *DISTURBANCE_COLUMNS)
    return Trajectory(
        log[:rows, : t.width],
        STOP_NAMES[code],
        t.cfg.period,
        t.p.simulation.duration_s,
        columns,
        {"feet": "fixed", "engine": "batch"},
    )


def mujoco_trial(
    p: Params, robot: Robot, mass_scale: np.ndarray, inertia_scale: np.ndarray
) -> Trajectory:
    """One trial on MuJoCo, the reference path: ``simulate`` with link masses scaled.

    Parameters
    ----------
    p : Params
        The trial's parameters.
    robot : Robot
        The robot.
    mass_scale : numpy.ndarray, shape (3,)
        Scale of each link's mass and inertia (shanks, thighs, trunk).
    inertia_scale : numpy.ndarray, shape (3,)
        Further scale of each link's inertia.

    Returns
    -------
    Trajectory
        As :func:`~biobalance.sim.loop.simulate` returns it; when a scale is not 1, run with
        the Python engine on a plant whose compiled model has the scaled links.
    """
    if np.all(mass_scale == 1.0) and np.all(inertia_scale == 1.0):
        return simulate(p, robot)
    plant = build_plant(p, robot)
    scales = {f"mass_scale.{b}": float(s) for b, s in zip(LINKS, mass_scale, strict=True)}
    scales |= {f"inertia_scale.{b}": float(s) for b, s in zip(LINKS, inertia_scale, strict=True)}
    plant.scale_bodies({k: s for k, s in scales.items() if s != 1})
    return simulate(p, plant, "python")


def _chain_or_none(robot: Robot) -> Chain | None:
    try:
        return Chain.from_model(robot.model)
    except InputError:
        return None


def simulate_fixed(p: Params, robot: Robot, trial: Mapping[str, Any] | None = None) -> Trajectory:
    """One trial on the batched engine, with its full log: for checks and plots.

    Parameters
    ----------
    p : Params
        The base parameters.
    robot : Robot
        The robot; it must be a plain chain (:meth:`Chain.from_model`).
    trial : mapping, optional
        Updates and perturbations, as one trial of :func:`~biobalance.sim.batch.pool.run_batch`.

    Returns
    -------
    Trajectory
        The log :func:`~biobalance.sim.loop.simulate` returns for these parameters (to
        round-off), ``meta`` ``{"feet": "fixed", "engine": "batch"}``.

    Raises
    ------
    InputError
        Where the batched engine cannot run the trial (:func:`unsupported`) or the robot.
    """
    chain = Chain.from_model(robot.model)
    t = _prepare(p, robot.model, chain, trial or {})
    if t.cfg is None:
        raise InputError("the batched engine cannot run this trial: " + "; ".join(unsupported(t.p)))
    log = np.zeros((t.n, WIDTH))
    rows, code = _run(t, chain, log, _Workspace())
    traj = _trajectory(t, log, rows, code)
    traj.log = traj.log.copy()  # its own, C-ordered array
    return traj
