"""The standing robot as a Gymnasium environment: a policy in place of the paper's nervous system.

The paper's loop (Fig. 4) splits where the nervous system ends and the body begins: the
controller turns the measured joints into a *neural input* u per joint (the gain-scheduled PD,
Eq. 4 and SPEC 3); the body turns u into stretch commands s = R u, filters them (Eq. 5) and
pulls with its muscles (Eqs. 1-3) on the robot. :class:`StandEnv` is the body and the robot;
a policy is the nervous system:

- **action** a, shape (3,), ankle, knee, hip, in [-1, 1]: the neural input u = a
  :data:`U_MAX_RAD` [rad], held over ``frame_skip`` controller periods (zero-order hold,
  paper 3.1). The environment applies it as it is (it does not clip: a command beyond the
  box is the policy's); the paper's controller stays inside it.
- **observation** (q [rad], qd [rad/s]) of ankle, knee, hip, shape (6,), float64: what the
  controller measures (with sensor bias, noise and delay when ``[disturbances]`` has them),
  saturated at the sensors' range :data:`Q_MAX_RAD`, :data:`QD_MAX_RAD_S` (which a standing
  or falling robot never reaches; ``info["q_true"]`` is not saturated).
- **reward** per controller period, dimensionless: ``1 - mean_j (q_true_j / theta_fall)^2`` at
  the new state, 1 upright falling to 0 at the fall angle, and 0 on the period that ends in a
  fall; a step's reward is the sum over its periods, so an episode's return is about the
  number of samples the robot stood, discounted by its lean, whatever ``frame_skip``.
- **termination**: a joint past ``simulation.fall_angle_deg`` (or, with contact, the feet
  pitched past it), or a state that is not finite; **truncation** when the period at
  t = ``simulation.duration_s`` has been taken (``round(duration * rate) + 1`` periods, the
  samples of :func:`~biobalance.sim.loop.simulate`).

Every random source follows the environment's ``np_random``, which ``reset(seed=...)`` seeds
(Gymnasium's convention): each reset draws the sensor noise's seed
(``disturbances.noise_seed``) and the episode's randomisation (``randomize``, ranges as a
sweep spec writes them: :mod:`biobalance.envs.randomize`), so two seeds, or the
sub-environments of ``gym.make_vec``, differ. :attr:`StandEnv.params` is the episode's
parameters, which ``simulate`` reproduces. ``render_mode="rgb_array"`` draws the robot with
MuJoCo's offscreen renderer from its side (:mod:`biobalance.envs.render`), ``"human"`` opens
MuJoCo's viewer.

Each step is one controller period of the plant through the :class:`~biobalance.sim.plant.Plant`
protocol (``build_plant``), in the order :func:`~biobalance.sim.loop.run_python` uses, and the
body's blocks are the same compiled functions :func:`~biobalance.control.controller.controller_step`
calls. So :class:`PaperController`, the paper's controller run as a policy, reproduces
``simulate``'s log to the bit (``tests/envs/test_gym.py``); :meth:`StandEnv.trajectory` is the log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.extras import require
from biobalance.config.params import Params, load_params
from biobalance.config.robot import Robot, load_robot
from biobalance.control.controller import (
    configure,
    controller_step,
    initial_state,
    muscle_step,
    new_signals,
)
from biobalance.envs.randomize import Draw, Randomization
from biobalance.envs.render import RENDER_MODES, FrameRenderer, Viewer
from biobalance.sim.disturbances import COLUMNS as DISTURBANCE_COLUMNS
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import actuate, n_samples
from biobalance.sim.unknowns import Deviation, physical_hardware
from biobalance.trajectory import (
    COLUMNS,
    COMPLETED,
    RUNNING,
    STOP_NAMES,
    Trajectory,
    log_row,
    stop_code,
)

gym = require("gymnasium", "gym", "biobalance.envs (the Gymnasium environments)")
spaces = gym.spaces

__all__ = [
    "DEFAULT_HARDWARE",
    "PLANTS",
    "QD_MAX_RAD_S",
    "Q_MAX_RAD",
    "U_MAX_RAD",
    "PaperController",
    "StandEnv",
]

PLANTS = ("fixed", "contact", "twin")  # Stand-v0, StandContact-v0, StandTwin-v0
# The actuator twin's default hardware: the package's compliant Maestro robot, whose ankle
# springs are softer than gravity's toppling stiffness (SPEC 7; docs/realisations.md, "The
# compliant profile"): with no nervous system it falls, so standing is the policy's work. On
# maestro.toml the springs hold the robot up whatever the policy does (hardware="...").
DEFAULT_HARDWARE = (
    Path(__file__).resolve().parents[1] / "data" / "hardware" / "maestro-compliant.toml"
)
# [estimate] The neural input of action 1 [rad]. The paper's controller commands
# u = G (Kp e + Kd e_dot) with Kp = 185 and Kd = 0.75 Kp: at the 45 deg fall angle Kp e alone
# is 145 rad, and a falling robot's few rad/s add a few hundred more. 1024 rad keeps every
# command of the paper's controller inside the box while a random policy's commands (s = R u
# up to 37 m of stretch) still show what an untrained nervous system does. A power of two, so
# that u / U_MAX_RAD * U_MAX_RAD is u to the bit (PaperController reproduces simulate).
U_MAX_RAD = 1024.0
# The observation's bounds (the sensors' range): every angle the episode can reach (it ends
# at the fall angle, 45 deg by default) and [estimate] 1000 rad/s, several times the fastest
# joint seen under a random policy (about 150 rad/s as the robot falls, within 20 ms).
Q_MAX_RAD = math.pi
QD_MAX_RAD_S = 1000.0


def _params(plant: str, params: Params | None, updates: dict[str, Any] | None) -> Params:
    """The parameters of a plant kind: the twin runs the muscle model in the body's sample
    loop (``simulation.muscles = "sampled"``), as ``simulate --actuators servo`` does."""
    if plant not in PLANTS:
        raise InputError(f"plant: '{plant}' must be one of {', '.join(PLANTS)}")
    p = params if params is not None else load_params()
    forced: dict[str, Any] = {"plant.feet": "contact" if plant == "contact" else "fixed"}
    if plant == "twin":
        forced["simulation.muscles"] = "sampled"
    return p.with_updates({**forced, **(updates or {})})


class StandEnv(gym.Env):
    """The robot standing under a policy's neural input (module docstring: spaces, reward).

    Parameters
    ----------
    plant : {"fixed", "contact", "twin"}
        Feet welded (the paper's), feet on the floor, or the actuator twin (servos and
        springs, Fig. 5) with welded feet.
    params : Params, optional
        The parameters (default: the package's, :func:`~biobalance.config.params.load_params`).
    updates : dict, optional
        Dotted parameter updates on top, e.g. ``{"simulation.duration_s": 2.0}``.
    robot : Robot, optional
        The robot file (default: the package's).
    hardware : str or Path, optional
        The twin's hardware file (default :data:`DEFAULT_HARDWARE`); only for ``"twin"``. Its
        ``[control]`` gains replace the parameters' unless ``updates`` name them.
    render_mode : {None, "rgb_array", "human"}
        ``"rgb_array"``: :meth:`render` returns the robot seen from its side, (height, width,
        3) uint8, drawn by MuJoCo's offscreen renderer (needs EGL or OSMesa); ``"human"``:
        MuJoCo's viewer, updated every step (needs a display).
    frame_skip : int
        Controller periods per step, the action held over them (default 1: one step is one
        controller period, 1 ms at the paper's 1000 Hz).
    randomize : mapping, optional
        What each reset draws (key -> ``[low, high]`` or ``{"choices": [...]}``):
        parameters, the initial ankle angle (``ic``), a push (``push.<field>``) and the
        robot's unknowns (:mod:`biobalance.envs.randomize`).
    width, height : int
        The ``rgb_array`` image's size [px].

    Attributes
    ----------
    base_params : Params
        The parameters every episode starts from.
    params : Params
        The current episode's: ``base_params`` with its randomisation and noise seed.
    plant : Plant
        The robot's physics, from :func:`~biobalance.sim.factory.build_plant`.
    period_s : float
        One controller period [s].
    dt : float
        One step [s]: ``frame_skip`` periods.
    fall_rad : float
        The fall angle [rad].
    n_periods : int
        Controller periods until truncation.
    max_steps : int
        Steps until truncation.
    draw : Draw or None
        The current episode's randomisation (``draw.values``: each key's value).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 1000}  # noqa: RUF012

    def __init__(
        self,
        plant: str = "fixed",
        params: Params | None = None,
        updates: dict[str, Any] | None = None,
        robot: Robot | None = None,
        hardware: str | Path | None = None,
        render_mode: str | None = None,
        frame_skip: int = 1,
        randomize: Mapping[str, Any] | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        if render_mode not in (None, "rgb_array", "human"):
            raise InputError(
                f"render_mode: '{render_mode}' is not offered (None, 'rgb_array' or 'human')"
            )
        if not isinstance(frame_skip, int) or isinstance(frame_skip, bool) or frame_skip < 1:
            raise InputError(f"frame_skip: {frame_skip!r} must be a whole number >= 1")
        if hardware is not None and plant != "twin":
            raise InputError("hardware: only the 'twin' plant has a hardware file")
        self.params = _params(plant, params, updates)
        self.base_params = self.params
        self.robot = robot if robot is not None else load_robot()
        hw = None
        if plant == "twin":
            from biobalance.hardware.config import load_hardware

            hw = load_hardware(hardware if hardware is not None else DEFAULT_HARDWARE)
            # the gains the file's realisation was tuned with, as `simulate --actuators servo`
            # takes them (so PaperController is the shipped controller), unless updates say
            gains = {k: v for k, v in hw.control.gain_updates().items() if k not in (updates or {})}
            if gains:
                self.params = self.base_params = self.params.with_updates(gains)
        self.kind = plant
        self._hw = hw
        servos = tuple(s.name for s in hw.servos) if hw is not None else ()
        self._random = Randomization(randomize, self.params, servos) if randomize else None
        self.draw: Draw | None = None
        self.plant = build_plant(self.params, self.robot, hw)
        self.cfg = configure(self.params)
        self.period_s = self.cfg.period
        self.frame_skip = frame_skip
        self.dt = frame_skip * self.period_s
        self.fall_rad = float(np.radians(self.params.simulation.fall_angle_deg))
        self.n_periods = n_samples(self.params)
        self.max_steps = -(-self.n_periods // frame_skip)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.dt}
        self._size = (width, height)
        self._renderer: Any = None
        self._rendered_model: Any = None
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float64)
        high = np.array([Q_MAX_RAD] * 3 + [QD_MAX_RAD_S] * 3)
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self._columns(self.params)
        self._log = np.zeros((0, len(self.columns)))
        self._k = 0
        self._stop = COMPLETED

    def _columns(self, p: Params) -> None:
        """The log's columns for an episode's parameters (disturbances add theirs)."""
        self._dist_on = p.disturbances.active()
        extra = self.plant.extra_columns
        self.columns = (*COLUMNS, *extra, *(DISTURBANCE_COLUMNS if self._dist_on else ()))

    def _episode_plant(self, draw: Draw) -> None:
        """A fresh plant for the episode's parameters, the draw's unknowns applied."""
        hw = self._hw
        if draw.hardware:
            from biobalance.sim.twin import ServoTwinPlant

            physical = physical_hardware(hw, Deviation.from_keys(draw.hardware))
            self.plant = ServoTwinPlant.build(self.robot, self.params, hw, physical=physical)
        else:
            self.plant = build_plant(self.params, self.robot, hw)
        if draw.bodies:
            self.plant.scale_bodies(draw.bodies)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at the parameters' initial state (or ``options``').

        Parameters
        ----------
        seed : int, optional
            Seeds :attr:`np_random`, from which this and later resets draw the episode's
            randomisation and the sensor noise's seed (``disturbances.noise_seed``); the
            dynamics themselves are deterministic.
        options : dict, optional
            ``q_rad`` [rad] and ``qd_rad_s`` [rad/s], three each, replace the episode's
            initial state.

        Returns
        -------
        observation : numpy.ndarray, shape (6,)
            Measured q [rad], qd [rad/s] at t = 0.
        info : dict
            ``t`` [s], ``q_true`` [rad], ``qd_true`` [rad/s], ``noise_seed`` and
            ``randomized`` (each randomised key's value; empty without ``randomize``).
        """
        super().reset(seed=seed)
        options = options or {}
        unknown = sorted(set(options) - {"q_rad", "qd_rad_s"})
        if unknown:
            raise InputError(f"reset options: unknown '{unknown[0]}' (q_rad, qd_rad_s)")
        rng = self.np_random
        draw = self._random.draw(rng) if self._random is not None else None
        noise_seed = int(rng.integers(2**31 - 1))
        updates = {**(draw.params if draw is not None else {})}
        updates.setdefault("disturbances.noise_seed", noise_seed)
        self.params = self.base_params.with_updates(updates)
        self.draw = draw
        if draw is not None:
            self._episode_plant(draw)  # the episode's plant, friction and unknowns
        self._columns(self.params)
        q0 = np.array(options.get("q_rad", self.params.initial.q_rad), dtype=float)
        qd0 = np.array(options.get("qd_rad_s", self.params.initial.qd_rad_s), dtype=float)
        if q0.shape != (3,) or qd0.shape != (3,) or not np.all(np.isfinite([*q0, *qd0])):
            raise InputError("reset options: q_rad and qd_rad_s must be 3 finite numbers each")
        self.plant.reset(q0, qd0)
        self._dist = (
            Disturbances(self.plant.model, self.params, self.period_s) if self._dist_on else None
        )
        self._xfrc = np.zeros((self.plant.model.nbody, 6)) if self._dist_on else None
        self._state, self._sig = initial_state(), new_signals()
        self._log = np.zeros((self.n_periods, len(self.columns)))
        self._k = 0
        self._stop = COMPLETED
        self._done = False
        q_true, qd_true = self.plant.sense()
        code = stop_code(q_true, qd_true, self.fall_rad)
        if code != RUNNING:
            raise InputError(
                f"initial state: q = {q0.tolist()} rad is already "
                f"{STOP_NAMES[code]} (fall angle {self.params.simulation.fall_angle_deg} deg)"
            )
        info = {
            "t": 0.0,
            "q_true": q_true,
            "qd_true": qd_true,
            "noise_seed": self.params.disturbances.noise_seed,
            "randomized": dict(draw.values) if draw is not None else {},
        }
        obs = self._observe(q_true, qd_true)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _observe(self, q_true: np.ndarray, qd_true: np.ndarray) -> np.ndarray:
        """What the sensors report (SPEC 3; disturbances' bias, noise, delay)."""
        self._q_true, self._qd_true = q_true, qd_true
        if self._dist is not None:
            self._q, self._qd = self._dist.measured(q_true, qd_true)
        else:
            self._q, self._qd = q_true, qd_true
        high = self.observation_space.high
        return np.clip(np.concatenate([self._q, self._qd]), -high, high)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the neural input for ``frame_skip`` controller periods.

        Parameters
        ----------
        action : numpy.ndarray, shape (3,)
            Neural input u / :data:`U_MAX_RAD`, ankle, knee, hip.

        Returns
        -------
        observation : numpy.ndarray, shape (6,)
            Measured q [rad], qd [rad/s] after the step.
        reward : float
            Dimensionless: the sum of the step's periods' (module docstring).
        terminated : bool
            The robot fell or the state stopped being finite.
        truncated : bool
            The period at t = duration was taken.
        info : dict
            ``t`` [s] of the new observation, ``q_true`` [rad], ``qd_true`` [rad/s], ``tau``
            [N m] the torque the muscle model gave the last period, ``stop`` ("running",
            "completed", "fell", "diverged").
        """
        if self._done:
            raise InputError("step after the episode ended: call reset()")
        u = U_MAX_RAD * np.asarray(action, dtype=np.float64).reshape(3)
        reward = 0.0
        for _ in range(self.frame_skip):
            obs, r, terminated, truncated = self._period(u)
            reward += r
            if terminated or truncated:
                break
        info = {
            "t": self._k * self.period_s,
            "q_true": self._q_true,
            "qd_true": self._qd_true,
            "tau": self._sig.tau.copy(),
            "stop": STOP_NAMES[self._stop] if self._done else "running",
        }
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _period(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, bool]:
        """One controller period with neural input u [rad]: observation, reward, ends."""
        k, sig, log = self._k, self._sig, self._log
        t = k * self.period_s
        sig.gain[:] = np.nan  # the policy's own (the body never sees it)
        # The body's half of Fig. 4: s = R u -> s_f (Eq. 5) -> F (Eqs. 1-3) -> tau = R^T F,
        # controller_step's own blocks after its neural input (the same numbers to the bit).
        sig.u[:] = u
        muscle_step(self.cfg, self._state, self._q, self._qd, sig)
        log_row(log[k], t, self._q, self._qd, sig)
        # the plant acts for the period as in simulate's loop (FELL: the feet tipped over)
        code = actuate(
            self.plant, sig, log[k], t, self._q_true, self._qd_true, self.fall_rad,
            self._dist, self._xfrc,
        )  # fmt: skip
        self._k = k + 1
        q_true, qd_true = self.plant.sense()
        if code == RUNNING:
            code = stop_code(q_true, qd_true, self.fall_rad)
        obs = self._observe(q_true, qd_true)
        terminated = code != RUNNING
        truncated = not terminated and self._k == self.n_periods
        if terminated:
            self._stop = code
            reward = 0.0
        else:
            self._stop = COMPLETED
            reward = float(1.0 - np.mean((q_true / self.fall_rad) ** 2))
        self._done = terminated or truncated
        return obs, reward, terminated, truncated

    def render(self) -> np.ndarray | None:
        """The robot now: an RGB image (``rgb_array``) or the viewer updated (``human``).

        Returns
        -------
        numpy.ndarray or None
            (height, width, 3) uint8 for ``rgb_array``; None otherwise.

        Raises
        ------
        InputError
            No OpenGL backend, or no display for ``human``.
        """
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: gym.make(..., render_mode=...)")
            return None
        model = self.plant.model
        data = self.plant.data
        if self._renderer is not None and self._rendered_model is not model:
            self._renderer.close()  # a new episode's plant: a new model to draw
            self._renderer = None
        if self._renderer is None:
            if self.render_mode == "rgb_array":
                self._renderer = FrameRenderer(model, *self._size)
            else:
                self._renderer = Viewer(model, data)
            self._rendered_model = model
        if self.render_mode == "rgb_array":
            return self._renderer.frame(data.qpos)
        self._renderer.sync()
        return None

    def close(self) -> None:
        """Close the renderer or viewer, if one is open."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    def trajectory(self) -> Trajectory:
        """The episode so far as ``simulate`` logs it: one row per step taken.

        The gain columns (``gain_*``) are NaN: G belongs to the policy, which the body does
        not see. When a joint passes the fall angle, ``simulate`` logs one more row, the
        controller's response at the fallen state, which no policy step here makes.

        Returns
        -------
        Trajectory
            Rows t = 0, T, ... of the steps taken; ``stop`` the episode's end ("completed"
            while it runs).
        """
        return Trajectory(
            self._log[: self._k].copy(),
            STOP_NAMES[self._stop],
            self.period_s,
            self.params.simulation.duration_s,
            self.columns,
            dict(self.plant.meta),
        )


class PaperController:
    """The paper's controller (Fig. 4, gain-scheduled PD) as a policy for :class:`StandEnv`.

    Runs :func:`~biobalance.control.controller.controller_step`, the very function
    ``simulate`` runs, on each observation and returns its neural input u; its own muscle and
    filter half is not used (the environment is the body).

    Parameters
    ----------
    params : Params
        The controller's parameters (``env.unwrapped.params``).

    Attributes
    ----------
    signals : Signals
        The last sample's signals (its ``gain`` is the G of Eq. 4).
    """

    def __init__(self, params: Params) -> None:
        self.cfg = configure(params)
        self.reset()

    def reset(self) -> None:
        """Forget the last episode (filter states, error integral)."""
        self.state = initial_state()
        self.signals = new_signals()

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The neural input for one observation.

        Parameters
        ----------
        observation : numpy.ndarray, shape (6,)
            Measured q [rad], qd [rad/s].

        Returns
        -------
        numpy.ndarray, shape (3,)
            The action: u / :data:`U_MAX_RAD` (u [rad], ankle, knee, hip), exact (a power
            of two), so the environment applies the controller's u to the bit.
        """
        obs = np.asarray(observation, dtype=np.float64)
        controller_step(self.cfg, self.state, obs[:3].copy(), obs[3:].copy(), self.signals)
        return self.signals.u / U_MAX_RAD
