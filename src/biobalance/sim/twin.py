"""The actuator-true twin: the same controller and robot, with the paper's actuator path.

The controller's torque goes through the hardware pipeline (Fig. 5) to servo pulses, at the
command rate the serial line allows; each servo follows its pulse like a hobby servo (update
rate, speed limit, dead band, the protocol's pulse resolution, pulse limits), and pulls its
wire through the series elastic element (Fig. 6, with its slack zone); the springs' tensions
act on the joints through their moment arms. It is the emulator's physics
(``hardware/emulator/``) stepped in simulated time instead of behind a serial line.

What is sent is what ``run`` sends: the pulses go through the runner's own
:class:`~biobalance.hardware.safety.CommandShaper` (``ServoOptions.command_shaping``): a
bumpless start ramp over ``safety.start_ramp_s`` from the posture the controller first reads
(:func:`~biobalance.hardware.safety.start_pulses`: just taut for the torque realisation,
wound into the stiff springs around that posture for the equilibrium one), then the
per-command step limit ``safety.max_step_us``. The run starts with the servos at their first
command, the robot held until they are there (:meth:`ServoTwinPlant._wind_to_first_command`).

The realisation (:data:`~biobalance.hardware.pipeline.REALISATIONS`) decides how the
controller's output becomes pulses: the paper's torque chain (Fig. 5, the default) or the
equilibrium-point chain (s_f sets each spring's rest length), both through
:func:`biobalance.hardware.pipeline.command_pulses`. Both engines of :mod:`biobalance.sim.loop`
run it, to the same bytes.

Three options, all off by default:

- ``sensing``: the controller sees the robot through the hardware file's potentiometers
  (each reading rounded to its ``deg_per_count`` around ``counts_at_zero``, after any sensor
  noise and bias of ``[disturbances]``) and its velocity is the hardware runner's filtered
  difference (:class:`~biobalance.hardware.sensors.VelocityFilter`), as on the robot; off,
  it sees the true angles and velocities.
- ``physical``: the hardware the emulated robot really has (springs, servo model, slack
  angles) when it differs from what the pipeline believes (``hw``): the miscalibration and
  uncertainty studies of sweep and tune.
- ``reference``: a pulse source, t [s] -> one pulse per servo [us], that replaces the
  pipeline's pulses (``simulate --excite``: :class:`~biobalance.hardware.excite.Excitation`'s
  schedule), as ``run --excite`` replaces them on the robot (``hardware.runner.Runner``): the
  schedule on the run's clock (here exact, t = k T), starting from ``reference(0)`` (the
  excitation's pretensioned rest) through the runner's own
  :class:`~biobalance.hardware.safety.CommandShaper` (its start ramp and the hardware file's
  ``max_step_us``), then the protocol's pulse grid. The controller still runs and is logged;
  its output is not sent. The log gains ``t_sent_s`` (when the row's pulses were applied,
  from the start [s]) and ``period_s`` (the time since the previous sample [s], 0 on the
  first), the columns ``biobalance identify`` reads from a ``run`` log. Only the Python
  engine runs it (:attr:`ServoTwinPlant.compiled`).

Every imperfection can be switched off on its own (:class:`ServoOptions`); with all of them
off ("ideal servos") the springs deliver exactly the commanded torque at every sample, and the
twin follows the plain torque-driven plant (``simulation.muscles = "sampled"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params, moment_arms
from biobalance.config.robot import Robot
from biobalance.control.controller import Signals
from biobalance.hardware import boards, pipeline
from biobalance.hardware.budget import budget
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pipeline.pulses import grid_pulses
from biobalance.hardware.safety import CommandShaper, start_pulses, start_stretch_m
from biobalance.hardware.sensors import VelocityFilter, pot_reading
from biobalance.sim.plant import SERVOS, CompiledStage, Plant
from biobalance.sim.servo_robot import JOINT_DAMPING_N_M_S, STALL_TORQUE_N_M, EmulatedRobot

if TYPE_CHECKING:
    import mujoco

__all__ = ["ServoOptions", "ServoStage", "ServoTwinPlant", "twin_hardware"]

BIG = 1e12  # "infinite" rate or speed


@dataclass(frozen=True)
class ServoOptions:
    """Which actuator imperfections the twin models (True = modelled, as on the robot).

    Attributes
    ----------
    update_rate : bool
        A servo takes a new pulse only every 1 / ``update_rate_hz``.
    speed_limit : bool
        It turns at most ``speed_deg_per_s``.
    deadband : bool
        It ignores pulse changes below ``deadband_us``.
    quantization : bool
        Pulses are rounded to the protocol's step (Maestro 1/4 us, SSC 1/2 us).
    pulse_limits : bool
        Pulses are clamped to [``min_us``, ``max_us``].
    slack : bool
        The soft spring's slack zone before a wire pulls hard (Fig. 6).
    friction : bool
        Joint friction (``servo_robot.JOINT_DAMPING_N_M_S``).
    joint_angle_error : bool
        Fig. 5 ignores the joints' rotation (see ``hardware.pipeline``).
    command_rate : bool
        Commands only as often as the serial line allows.
    stall : bool
        A wire's tension saturates at the servo's stall force (``servo_robot``).
    command_shaping : bool
        What ``run`` sends is shaped as the runner shapes it
        (:class:`~biobalance.hardware.safety.CommandShaper`): a bumpless start ramp from the
        posture the controller first reads (:func:`~biobalance.hardware.safety.start_pulses`)
        over ``safety.start_ramp_s``, then the per-command step limit ``safety.max_step_us``.
    """

    update_rate: bool = True  # a servo takes a new pulse only every 1/update_rate_hz
    speed_limit: bool = True  # it turns at most speed_deg_per_s
    deadband: bool = True  # it ignores pulse changes below deadband_us
    quantization: bool = True  # pulses are rounded to the protocol's step
    pulse_limits: bool = True  # pulses are clamped to [min_us, max_us]
    slack: bool = True  # the soft spring's slack zone before a wire pulls hard
    friction: bool = True  # joint friction (servo_robot.JOINT_DAMPING_N_M_S)
    joint_angle_error: bool = True  # Fig. 5 ignores the joints' rotation (see pipeline)
    command_rate: bool = True  # commands only as often as the serial budget allows
    stall: bool = True  # tension saturates at the servo's stall torque over its horn radius
    command_shaping: bool = True  # the runner's start ramp and step limit (safety.CommandShaper)

    @classmethod
    def ideal(cls) -> ServoOptions:
        """Ideal servos: every imperfection off.

        Returns
        -------
        ServoOptions
            The springs deliver exactly the commanded torque at every sample.
        """
        return cls(**{f.name: False for f in fields(cls)})

    @classmethod
    def only(cls, name: str) -> ServoOptions:
        """Ideal servos with one imperfection switched on.

        Parameters
        ----------
        name : str
            One of :meth:`names`.

        Returns
        -------
        ServoOptions
        """
        return replace(cls.ideal(), **{name: True})

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The imperfections' names.

        Returns
        -------
        tuple of str
            The fields, in order.
        """
        return tuple(f.name for f in fields(cls))


def twin_hardware(hw: HardwareConfig, opts: ServoOptions) -> HardwareConfig:
    """The hardware description the twin simulates.

    Parameters
    ----------
    hw : HardwareConfig
        The robot's hardware file.
    opts : ServoOptions
        Which imperfections are modelled.

    Returns
    -------
    HardwareConfig
        A copy with the switched-off imperfections removed (infinite update rate and speed,
        no dead band, no slack travel, no pulse limits).
    """
    sm = hw.servo_model
    model = sm.model_copy(
        update={
            "update_rate_hz": sm.update_rate_hz if opts.update_rate else BIG,
            "speed_deg_per_s": sm.speed_deg_per_s if opts.speed_limit else BIG,
            "deadband_us": sm.deadband_us if opts.deadband else 0.0,
        }
    )
    spring = hw.spring if opts.slack else hw.spring.model_copy(update={"soft_travel_m": 1e-12})
    servos = (
        hw.servos
        if opts.pulse_limits
        else tuple(s.model_copy(update={"min_us": -BIG, "max_us": BIG}) for s in hw.servos)
    )
    return hw.model_copy(update={"servo_model": model, "spring": spring, "servos": servos})


@dataclass(frozen=True)
class ServoStage:
    """The twin's servo stage as the compiled engine runs it
    (:meth:`ServoTwinPlant.compiled_stage`): the plant's own arrays, advanced in place, and
    its settings as numbers."""

    c_pipe: np.ndarray  # what the pipeline believes: its servo table with the grid
    c_phys: np.ndarray  # what the robot has (EmulatedRobot.table)
    spring_pipe: np.ndarray
    spring_phys: np.ndarray
    servo: np.ndarray  # update rate, speed, dead band (EmulatedRobot.servo)
    arms: np.ndarray  # R [m], the equilibrium realisation's
    angle: np.ndarray
    target: np.ndarray
    commanded: np.ndarray
    powered: np.ndarray
    clock: np.ndarray
    pots: np.ndarray  # ServoTwinPlant.pots
    vel: np.ndarray  # the twin's VelocityFilter.state
    shape: np.ndarray  # the shaper's start pulses and last command, made in the kernel
    every: int = 1
    realisation: int = 0
    correct: int = 0
    quantise: int = 0
    sensing: int = 0
    shaping: int = 0
    ramp_commands: int = 0
    damping: float = 0.0
    period: float = 0.0
    vf_a: float = 0.0
    vf_period: float = 1.0
    max_step_us: float = math.nan
    start_stretch_m: float = 0.0


class ServoTwinPlant(Plant):
    """The actuator twin as a :class:`~biobalance.sim.plant.Plant`.

    The controller's torque goes through Fig. 5's pipeline to servo pulses every
    ``command_every`` samples; the servos and springs of
    :class:`~biobalance.sim.servo_robot.EmulatedRobot` act on the robot. Build one with
    :meth:`build`.

    Parameters
    ----------
    emu : EmulatedRobot
        The robot with its servos.
    hw : HardwareConfig
        The (twin's) hardware description.
    opts : ServoOptions
        The imperfections modelled.
    command_every : int
        Send servo commands every this many samples.
    period : float
        Controller sample period [s].
    realisation : {"torque", "equilibrium"}
        How the controller's output becomes pulses (:func:`pipeline.command_pulses`).
    moment_arms : numpy.ndarray, shape (6, 3), optional
        The muscle model's R [m] (the equilibrium realisation's s_f -> joint space).
    sensing : bool, optional
        The controller sees the potentiometers (:meth:`digitise`).
    reference : callable, optional
        t [s] -> one pulse per servo [us] (``hw.servos`` order): sent instead of the
        pipeline's pulses, through the runner's start ramp and step limit (module docstring).

    Attributes
    ----------
    extra_columns : tuple of str
        The robot plant's columns, then ``pulse_<servo>`` [us] of each servo and
        ``tau_springs_<joint>`` [N m], the torque the springs deliver at the sample instant
        (its mean over the sample is the log's ``tau_mean_<joint>``); with a ``reference``
        also ``t_sent_s`` and ``period_s`` [s].
    meta : dict
        The robot plant's, plus ``actuators``, ``command_rate_hz``, ``servo_options`` (and
        ``pulse_source``: "controller" or "reference").
    """

    def __init__(
        self,
        emu: EmulatedRobot,
        hw: HardwareConfig,
        opts: ServoOptions,
        command_every: int,
        period: float,
        realisation: str = "torque",
        moment_arms: np.ndarray | None = None,
        sensing: bool = False,
        *,
        reference: Callable[[float], np.ndarray] | None = None,
    ) -> None:
        self.emu, self.hw, self.opts = emu, hw, opts
        self.reference = reference  # t [s] -> pulses, instead of the pipeline's (excite)
        self.shaper: CommandShaper | None = None  # made at the start, as the runner's is
        self._q_read: np.ndarray | None = None  # the controller's latest reading [rad]
        self._t_sent = self._t_sample = 0.0  # [s] the last command's and sample's time
        self.realisation = pipeline.check_realisation(realisation)
        self.moment_arms = np.zeros((6, 3)) if moment_arms is None else moment_arms
        self.sensing = sensing
        if sensing:
            pots = {pot.joint: pot for pot in hw.potentiometers}
            missing = [j for j in JOINTS if j not in pots]
            if missing:
                raise ValueError(f"twin sensing: no potentiometer for {', '.join(missing)}")
            # row 0 counts at zero, row 1 signed rad per count (the pot's sign convention, as
            # in Calibration): sensors.pot_reading's calibration
            self.pots = np.array(
                [
                    [pots[j].counts_at_zero for j in JOINTS],
                    np.radians([pots[j].sign * pots[j].deg_per_count for j in JOINTS]),
                ]
            )
            self.velocity = VelocityFilter.of(period, hw.control)
        self.plant = emu.plant
        self.model = emu.plant.model
        self.command_every = command_every
        self.period = period
        self.k = 0
        self._pulses = np.array([s.neutral_us for s in hw.servos], dtype=float)
        # Each servo's protocol resolution, from the vendor modules: Maestro 1/4 us, 8-servo
        # controller 1/2 us in Pololu mode, range/127 in Mini SSC mode (3.9 us at 90 degrees).
        res = boards.pulse_resolution(hw)
        # What the pipeline believes, as the pulse stages' servo table (with the grid).
        self.table = pipeline.ServoArrays.of(hw).table(
            emu.stall_force_N, res.step_us, res.origin_us
        )
        self.extra_columns = (
            *emu.plant.extra_columns,
            *(f"pulse_{s.name}" for s in hw.servos),
            *(f"tau_springs_{j}" for j in JOINTS),
            *(("t_sent_s", "period_s") if reference is not None else ()),
        )
        self.meta = {
            **emu.plant.meta,
            "actuators": "servo",
            "realisation": self.realisation,
            "sensing": sensing,
            "command_rate_hz": 1.0 / (command_every * period),
            "servo_options": {f.name: getattr(opts, f.name) for f in fields(opts)},
            "pulse_source": "controller" if reference is None else "reference",
        }

    @classmethod
    def build(
        cls,
        robot: Robot,
        p: Params,
        hw: HardwareConfig,
        opts: ServoOptions | None = None,
        *,
        realisation: str | None = None,
        physical: HardwareConfig | None = None,
        stall_torque_N_m: float = STALL_TORQUE_N_M,
        sensing: bool = False,
        reference: Callable[[float], np.ndarray] | None = None,
    ) -> ServoTwinPlant:
        """The twin the parameters and hardware file describe.

        Parameters
        ----------
        robot : Robot
            The robot file.
        p : Params
            Plant settings and ``controller.rate_hz``.
        hw : HardwareConfig
            The hardware description.
        opts : ServoOptions, optional
            The imperfections modelled (default: all).
        realisation : {"torque", "equilibrium"}, optional
            Default: the hardware file's ``[control] realisation`` where it has one, else
            "torque" (the paper's Fig. 5).
        physical : HardwareConfig, optional
            The hardware the robot really has, where it differs from ``hw`` (what the
            pipeline believes): miscalibrated slack angles, other springs or servos.
        stall_torque_N_m : float, optional
            Each servo's stall torque [N m] (:data:`~biobalance.sim.servo_robot.STALL_TORQUE_N_M`).
        sensing : bool, optional
            The controller sees the potentiometers (:meth:`digitise`).
        reference : callable, optional
            t [s] -> pulses [us] sent instead of the pipeline's (an excitation,
            ``hardware.excite.Excitation.pulses``); the Python engine only.

        Returns
        -------
        ServoTwinPlant
            With the command rate the serial line allows (``opts.command_rate``).
        """
        opts = opts or ServoOptions()
        if realisation is None:
            realisation = hw.control.realisation
        twin = twin_hardware(hw, opts)
        real = twin if physical is None else twin_hardware(physical, opts)
        emu = EmulatedRobot.build(
            real,
            p,
            robot,
            np.array(p.initial.q_rad),
            JOINT_DAMPING_N_M_S if opts.friction else 0.0,
            feet=p.plant.feet,
            stall_torque_N_m=stall_torque_N_m if opts.stall else math.inf,
        )
        emu.held = False
        rate = p.controller.rate_hz
        if opts.command_rate:
            best = budget(hw).max_command_hz(rate)
            every = max(1, math.ceil(rate / best)) if best > 0 else 10**9
        else:
            every = 1
        arms = moment_arms(p)
        return cls(
            emu, twin, opts, every, 1.0 / rate, realisation, arms, sensing, reference=reference
        )

    @property
    def data(self) -> mujoco.MjData:
        """The robot plant's state (:attr:`~biobalance.sim.plant.Plant.data`)."""
        return self.plant.data

    def scale_bodies(self, scales: Mapping[str, float]) -> float:
        """:meth:`~biobalance.sim.plant.Plant.scale_bodies` of the robot plant."""
        self.meta["weight_N"] = weight = self.plant.scale_bodies(scales)
        return weight

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.reset` of the robot; the servos switched off
        (:meth:`~biobalance.sim.servo_robot.EmulatedRobot.switch_off`), so commands start
        afresh, and either engine can run the plant again."""
        self.plant.reset(q, qd)
        self.emu.switch_off()
        self.k = 0
        self._t_sent = self._t_sample = 0.0
        self._q_read = None  # the controller's first reading: the posture the start ramps from
        self.shaper = None  # made at the first command (_shaped)
        if self.sensing:
            self.velocity = VelocityFilter.of(self.period, self.hw.control)

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`~biobalance.sim.plant.Plant.sense` of the robot."""
        return self.plant.sense()

    def digitise(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the controller gets from the (possibly noisy) angles.

        Parameters
        ----------
        q : numpy.ndarray
            Joint angles [rad] after sensor noise and bias.
        qd : numpy.ndarray
            Joint velocities [rad/s].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            With ``sensing``: the potentiometers' readings [rad] (rounded to their counts) and
            the filtered-difference velocity [rad/s]; else ``q`` and ``qd`` unchanged.
        """
        if not self.sensing:
            self._q_read = q
            return q, qd
        qq = np.empty(3)
        pot_reading(self.pots, q, qq)
        self._q_read = qq
        return self.velocity.estimate(qq)

    def apply(self, sig: Signals) -> None:
        """Turn the sample's torque into servo pulses (when a command is due) and send them.

        Parameters
        ----------
        sig : Signals
            ``sig.tau`` [N m] through Fig. 5, or ``sig.stretch_filt`` [m] through the
            equilibrium chain (:func:`~biobalance.hardware.pipeline.command_pulses`); with a
            ``reference`` unused (its pulses are sent instead).
        """
        self._t_sample = self.k * self.period
        if self.k % self.command_every == 0:
            if self.reference is None:
                q = None if self.opts.joint_angle_error else self.emu.q
                hw = self.hw
                pulses = pipeline.command_pulses(
                    hw, self.realisation, sig, self.moment_arms, q, hw.control.pretension_m
                )
                if self.opts.command_shaping:
                    pulses = self._shaped(pulses)
            else:  # run --excite shapes its reference always
                pulses = self._shaped(np.asarray(self.reference(self._t_sample), dtype=float))
            if self.opts.quantization:
                grid = np.empty(pulses.size)
                grid_pulses(self.table, pulses, grid)
                pulses = grid
            self._pulses = pulses
            for i, pulse in enumerate(pulses):
                self.emu.command(i, float(pulse))
            if self.k == 0 and self.reference is None:
                # an excitation's robot is the emulator's, which identify replays from neutral
                self._wind_to_first_command()
            self._t_sent = self._t_sample  # applied at the sample instant, before advance
        self.k += 1

    def _wind_to_first_command(self) -> None:
        """The run starts with every servo at its first command, the robot held until then.

        A hobby servo reports no position; at power-up it sits wherever it was left and
        turns to its first pulse at full speed (~0.1 s for the ~32 deg from neutral to the
        equilibrium realisation's rest at 316 deg/s). Someone starting a balance run holds
        the robot meanwhile, as the paper's initial conditions hold it at q0 [SPEC 5]; so the
        twin's run begins once the wires are wound: from neutral with a free robot, the wires
        would take up their tension unevenly ~0.1 s in and jolt it (docs/realisations.md).
        Not for a ``reference`` (an excitation): its servos start at neutral, as the emulator's
        do, whose physics ``biobalance identify`` replays (experiments/identify/replay.py).
        """
        self.emu.wind_to_commands()

    def _shaped(self, pulses: np.ndarray) -> np.ndarray:
        """``pulses`` through the runner's shaper (``Runner.configure``), made at the run's
        first command: from the reference's t = 0 pulses (``run --excite``'s start) or from
        :func:`~biobalance.hardware.safety.start_pulses` at the posture the controller read
        there (the true one where nothing was read)."""
        if self.shaper is None:
            if self.reference is not None:
                start = np.asarray(self.reference(0.0), dtype=float)
            else:
                q = self.emu.q if self._q_read is None else self._q_read
                start = start_pulses(self.hw, q, self.realisation)
            self.shaper = CommandShaper(start, self.hw.safety.max_step_us, self.ramp_commands)
        return self.shaper(pulses)

    @property
    def ramp_commands(self) -> int:
        """Commands over which the start ramp runs (``Runner.configure``'s count).

        Returns
        -------
        int
            ``round(safety.start_ramp_s x command rate)``.
        """
        command_hz = 1.0 / (self.command_every * self.period)
        return round(self.hw.safety.start_ramp_s * command_hz)

    @property
    def compiled(self) -> bool:
        """:attr:`~biobalance.sim.plant.Plant.compiled`: the robot not held (a jig's), a
        realisation the kernel knows, the pulses from the controller (a ``reference``,
        ``simulate --excite``, runs on the Python twin); ``sensing`` included. The servos
        start switched off whatever the last run left (:meth:`reset`)."""
        return (
            self.reference is None
            and not self.emu.held
            and self.realisation in pipeline.REALISATIONS
        )

    def compiled_stage(self) -> CompiledStage:
        """:meth:`~biobalance.sim.plant.Plant.compiled_stage`: the robot plant, and the servo
        stage over the pipeline's and the emulated robot's arrays.

        Returns
        -------
        CompiledStage
            Its ``finish`` leaves the command count and the shaper where the Python loop
            leaves them.

        Raises
        ------
        InputError
            The physical hardware has other servos than the believed one.
        RuntimeError
            The plant has run since its last :meth:`reset`.
        """
        emu = self.emu
        # What the pipeline believes (self.hw) and what the robot has (emu.hw): the pulses come
        # from the first, the servos' and springs' response from the second.
        a_b, a_r = pipeline.ServoArrays.of(self.hw), pipeline.ServoArrays.of(emu.hw)
        if not (
            np.array_equal(a_b.joint_index, a_r.joint_index)
            and np.array_equal(a_b.side_sign, a_r.side_sign)
        ):
            raise InputError("twin: the physical hardware must have the believed servos")
        shaping = self.opts.command_shaping
        if shaping and self.shaper is not None:  # the runner's shaping: made at the first command
            raise RuntimeError("twin: the compiled engine starts a run; reset the plant first")
        pots, vel, vf_a, vf_period = np.ones((2, 3)), np.zeros((3, 3)), 0.0, 1.0
        if self.sensing:  # digitise's calibration and the VelocityFilter
            pots, vel = self.pots, self.velocity.state
            vf_a, vf_period = self.velocity.a, self.velocity.period_s
        max_step = self.hw.safety.max_step_us
        stage = ServoStage(
            self.table,
            emu.table,
            pipeline.spring_row(self.hw),
            emu.spring,
            emu.servo,
            self.moment_arms,
            emu.angle_deg,
            emu.target_deg,
            emu.commanded_us,
            emu.powered,
            emu.clock,
            pots,
            vel,
            np.zeros((2, self.table.shape[0])),
            every=self.command_every,
            realisation=pipeline.REALISATIONS.index(self.realisation),
            correct=0 if self.opts.joint_angle_error else 1,
            quantise=1 if self.opts.quantization else 0,
            sensing=1 if self.sensing else 0,
            shaping=1 if shaping else 0,
            ramp_commands=self.ramp_commands,
            damping=emu.joint_damping,
            period=self.period,
            vf_a=vf_a,
            vf_period=vf_period,
            max_step_us=math.nan if max_step is None else max_step,
            start_stretch_m=start_stretch_m(self.hw, self.realisation),
        )
        return CompiledStage(self.plant, SERVOS, stage, partial(self._compiled_finish, stage))

    def _compiled_finish(self, stage: ServoStage, rows: int) -> None:
        if stage.shaping and rows > 0:  # the shaper where the Python loop leaves it
            max_step = self.hw.safety.max_step_us  # None: no limit (stage.max_step_us nan)
            self.shaper = CommandShaper(stage.shape[0].copy(), max_step, self.ramp_commands)
            self.shaper.last = stage.shape[1].copy()
            self.shaper.k = (rows - 1) // self.command_every + 1
        self.k = rows

    def push(self, xfrc: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.push` on the robot."""
        self.plant.push(xfrc)

    def advance(self, tau_mean: np.ndarray) -> None:
        """Move the servos and integrate the robot for one controller period.

        Parameters
        ----------
        tau_mean : numpy.ndarray, shape (3,)
            Receives the torque the springs applied to the joints [N m], the mean over the
            period's plant steps of ``tau_springs`` as each step applied it (the joint
            friction is not included).
        """
        self.emu.advance(self.period)
        tau_mean[:] = self.emu.springs_mean_N_m

    def measure(self, out: np.ndarray) -> None:
        """Write the :attr:`extra_columns` quantities of this instant.

        Parameters
        ----------
        out : numpy.ndarray, shape (len(extra_columns),)
            Receives the robot plant's quantities, each servo's pulse [us], the springs'
            joint torques [N m] and, with a ``reference``, the last command's time and the
            sample period [s].
        """
        n = len(self.plant.extra_columns)
        if n:
            self.plant.measure(out[:n])
        m = n + self._pulses.size
        out[n:m] = self._pulses
        out[m : m + 3] = self.emu.springs_torque()
        if self.reference is not None:
            out[m + 3] = self._t_sent
            out[m + 4] = self.period if self._t_sample > 0 else 0.0
