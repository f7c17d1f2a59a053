"""The actuator-true twin: the same controller and robot, with the paper's actuator path.

The controller's torque goes through the hardware pipeline (Fig. 5) to servo pulses, at the
command rate the serial line allows; each servo follows its pulse like a hobby servo (update
rate, speed limit, dead band, the protocol's pulse resolution, pulse limits), and pulls its
wire through the series elastic element (Fig. 6, with its slack zone); the springs' tensions
act on the joints through their moment arms. It is the emulator's physics
(``hardware/emulator.py``) stepped in simulated time instead of behind a serial line.

The realisation (:data:`~biobalance.hardware.pipeline.REALISATIONS`) decides how the
controller's output becomes pulses: the paper's torque chain (Fig. 5, the default) or the
equilibrium-point chain (s_f sets each spring's rest length), both through
:func:`biobalance.hardware.pipeline.command_pulses`. ``physical`` is the hardware the robot
really has (springs, servo speed, slack angles) where it differs from what the pipeline
believes: the uncertainty studies of sweep and tune.

Two engines run it: ``engine="python"`` (:func:`biobalance.sim.loop.run_python` over this
plant) and ``engine="compiled"`` (:mod:`biobalance.sim.twin_engine`, the same model in one
numba function, the same bytes).

Two options, both off by default:

- ``sensing``: the controller sees the robot through the hardware file's potentiometers
  (each reading rounded to its ``deg_per_count`` around ``counts_at_zero``, after any sensor
  noise and bias of ``[disturbances]``) and its velocity is the hardware runner's filtered
  difference (:class:`~biobalance.hardware.sensors.VelocityFilter`), as on the robot; off,
  it sees the true angles and velocities.
- ``physical``: the hardware the emulated robot really has (springs, servo model, slack
  angles) when it differs from what the pipeline believes (``hw``): miscalibration studies.

Every imperfection can be switched off on its own (:class:`ServoOptions`); with all of them
off ("ideal servos") the springs deliver exactly the commanded torque at every sample, and the
twin follows the plain torque-driven plant (``simulation.muscles = "sampled"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from biobalance.config.params import JOINTS, Params, moment_arms
from biobalance.config.robot import Robot
from biobalance.control.controller import Signals
from biobalance.hardware import boards, pipeline
from biobalance.hardware.budget import budget
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.sensors import VelocityFilter
from biobalance.sim.servo_robot import JOINT_DAMPING_N_M_S, STALL_TORQUE_N_M, EmulatedRobot

__all__ = ["ServoOptions", "ServoTwinPlant", "twin_hardware"]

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
    """

    update_rate: bool = True  # a servo takes a new pulse only every 1/update_rate_hz
    speed_limit: bool = True  # it turns at most speed_deg_per_s
    deadband: bool = True  # it ignores pulse changes below deadband_us
    quantization: bool = True  # pulses are rounded to the protocol's step
    pulse_limits: bool = True  # pulses are clamped to [min_us, max_us]
    slack: bool = True  # the soft spring's slack zone before a wire pulls hard
    friction: bool = True  # joint friction (emulator.JOINT_DAMPING_N_M_S)
    joint_angle_error: bool = True  # Fig. 5 ignores the joints' rotation (see pipeline)
    command_rate: bool = True  # commands only as often as the serial budget allows
    stall: bool = True  # tension saturates at the servo's stall torque over its horn radius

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


class ServoTwinPlant:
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

    Attributes
    ----------
    extra_columns : tuple of str
        The robot plant's columns, then ``pulse_<servo>`` [us] of each servo and
        ``tau_springs_<joint>`` [N m], the torque the springs deliver at the sample instant
        (its mean over the sample is the log's ``tau_mean_<joint>``).
    meta : dict
        The robot plant's, plus ``actuators``, ``command_rate_hz``, ``servo_options``.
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
    ) -> None:
        self.emu, self.hw, self.opts = emu, hw, opts
        self.realisation = pipeline.check_realisation(realisation)
        self.moment_arms = np.zeros((6, 3)) if moment_arms is None else moment_arms
        self.sensing = sensing
        if sensing:
            pots = {pot.joint: pot for pot in hw.potentiometers}
            missing = [j for j in JOINTS if j not in pots]
            if missing:
                raise ValueError(f"twin sensing: no potentiometer for {', '.join(missing)}")
            # signed rad per count (the pot's sign convention, as in Calibration)
            self._pot_step = np.radians([pots[j].sign * pots[j].deg_per_count for j in JOINTS])
            self._pot_zero = np.array([pots[j].counts_at_zero for j in JOINTS])  # counts
            self._velocity = VelocityFilter(period, hw.control.velocity_filter_s)
        self.plant = emu.plant
        self.model = emu.plant.model
        self.command_every = command_every
        self.period = period
        self._k = 0
        self._pulses = np.array([s.neutral_us for s in hw.servos], dtype=float)
        # Each servo's protocol resolution, from the vendor modules: Maestro 1/4 us, 8-servo
        # controller 1/2 us in Pololu mode, range/127 in Mini SSC mode (3.9 us at 90 degrees).
        self._resolution = boards.pulse_resolution(hw)
        self.extra_columns = (
            *emu.plant.extra_columns,
            *(f"pulse_{s.name}" for s in hw.servos),
            *(f"tau_springs_{j}" for j in JOINTS),
        )
        self.meta = {
            **emu.plant.meta,
            "actuators": "servo",
            "realisation": self.realisation,
            "sensing": sensing,
            "command_rate_hz": 1.0 / (command_every * period),
            "servo_options": {f.name: getattr(opts, f.name) for f in fields(opts)},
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
        return cls(emu, twin, opts, every, 1.0 / rate, realisation, arms, sensing)

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.reset` of the robot; commands start afresh."""
        self.plant.reset(q, qd)
        self._k = 0
        if self.sensing:
            self._velocity = VelocityFilter(self.period, self.hw.control.velocity_filter_s)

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
            return q, qd
        # counts = round(counts_at_zero + q / step), step signed; angle = (counts - zero) * step
        counts = np.round(self._pot_zero + q / self._pot_step)
        qq = (counts - self._pot_zero) * self._pot_step
        return qq, self._velocity.update(qq)

    def apply(self, sig: Signals) -> None:
        """Turn the sample's torque into servo pulses (when a command is due) and send them.

        Parameters
        ----------
        sig : Signals
            ``sig.tau`` [N m] through Fig. 5, or ``sig.stretch_filt`` [m] through the
            equilibrium chain (:func:`~biobalance.hardware.pipeline.command_pulses`).
        """
        if self._k % self.command_every == 0:
            q = None if self.opts.joint_angle_error else self.emu.q
            pulses = pipeline.command_pulses(
                self.hw, self.realisation, sig, self.moment_arms, q, self.hw.control.pretension_m
            )
            if self.opts.quantization:
                pulses = self._resolution.quantize(pulses)
            self._pulses = pulses
            for i, pulse in enumerate(pulses):
                self.emu.command(i, float(pulse))
        self._k += 1

    def push(self, xfrc: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.push` on the robot."""
        self.plant.push(xfrc)

    def advance(self) -> None:
        """Move the servos and integrate the robot for one controller period."""
        self.emu.advance(self.period)

    def applied_torque_mean(self) -> np.ndarray:
        """The torque the springs applied to the joints, averaged over the last period.

        Returns
        -------
        numpy.ndarray, shape (3,)
            [N m], the mean over the period's plant steps of ``tau_springs`` as each step
            applied it (the log's ``tau_mean_*``; the joint friction is not included).
        """
        return self.emu.springs_mean_N_m

    def measure(self, out: np.ndarray) -> None:
        """Write the :attr:`extra_columns` quantities of this instant.

        Parameters
        ----------
        out : numpy.ndarray, shape (len(extra_columns),)
            Receives the robot plant's quantities, each servo's pulse [us] and the springs'
            joint torques [N m].
        """
        n = len(self.plant.extra_columns)
        if n:
            self.plant.measure(out[:n])
        out[n : n + self._pulses.size] = self._pulses
        out[n + self._pulses.size :] = pipeline.joint_torques(self.hw, self.emu.tensions())
