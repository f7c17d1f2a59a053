"""The robot's physics with its servos and series-elastic springs: the actuator-true twin's core.

No I/O: the pty emulator (:mod:`biobalance.hardware.emulator`) serves it over a serial line,
and :class:`~biobalance.sim.twin.ServoTwinPlant` runs it inside the closed loop.

Each servo takes a new pulse only at its update rate (``servo_model``), turns toward it at its
speed limit and ignores changes inside its deadband; a switched-off servo goes limp (its wire
carries no tension). The robot is held at its initial posture until the first servo command
arrives, as the paper's experimenters held it by hand until the control routine ran (Section
3.3); then each servo's series-elastic element (Fig. 6) is stretched by its horn's rotation and
by the joint's rotation (``pipeline.spring_tension``), and the joint torques
``pipeline.joint_torques`` drive the core's MuJoCo robot, plus a small joint damping (bearing
and wire friction, an estimate, ``joint_damping``).

What a real robot adds to that, here for the emulator and the twin alike:

- stall torque: a hobby servo cannot hold more than its stall torque; above the stall force
  ``stall_torque_N_m / horn radius`` its gear train is back-driven and the wire's tension
  stays at the stall force (the tension saturates; :data:`STALL_TORQUE_N_M`);
- joint limits: the robot file's joint ranges where it declares them, else the documented
  estimates :data:`JOINT_LIMITS_DEG`, as MuJoCo limit constraints (they act where the
  constraint solver runs, i.e. with the feet on the floor);
- the feet: :meth:`EmulatedRobot.build` puts them on the floor (contact) unless told
  otherwise; the twin passes the parameters' ``plant.feet``.

The servos' and springs' arithmetic is :mod:`biobalance.hardware.actuators` (numba), over
this object's own arrays: the compiled engine (:mod:`biobalance.sim.compiled`) and the
identification replay call the same functions on the same arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.hardware import pipeline
from biobalance.hardware.actuators import advance_servos, springs_torque
from biobalance.hardware.config import HardwareConfig
from biobalance.sim.mujoco_plant import MujocoPlant

__all__ = [
    "JOINT_DAMPING_N_M_S",
    "JOINT_LIMITS_DEG",
    "STALL_TORQUE_N_M",
    "UNUSED_STAGES",
    "EmulatedRobot",
    "apply_joint_limits",
]

JOINT_DAMPING_N_M_S = 0.05  # [estimate] per joint: a damping ratio of ~0.1 for the hip's
#  spring mode (2 * 0.1 * sqrt(64 N m/rad * 0.0018 kg m^2) = 0.07); bearings and wires.

# [vendor: Hitec HS-422 datasheet, 3.3 kg cm at 4.8 V = 0.324 N m; the paper powers its servos
# at 5 V (Section 3.1) and names none; the hardware files assume the HS-422 / S3003 class].
# On the 12 mm horn that is a 27 N stall force per wire.
STALL_TORQUE_N_M = 0.324

# [estimate] Joint ranges [deg] (ankle, knee, hip; + = the limb above forward) where the robot
# file declares none. The robot's wire-driven hinges have no documented stops; a hobby servo's
# horn turns about +-90 deg and the frame meets itself roughly where a human's would (ankle
# 50 deg either way, knee 120 deg of flexion, hip 120 deg of flexion, 50 deg of extension).
# Every stop lies beyond the parameters' 45 deg fall angle, so the twin's runs (which stop at
# the fall angle) do not reach them; the emulator, which keeps running after a fall, lies on
# its stops instead of reporting -220 deg.
JOINT_LIMITS_DEG = ((-50.0, 50.0), (-120.0, 50.0), (-50.0, 120.0))

# MuJoCo stages that only organise work for models unlike this one, switched off (15 % of the
# twin's time with contact, benchmarks/bench_twin.py). Constraint islands partition the
# constraints into independent groups (for sleeping bodies and per-island solving): the
# robot's joints and feet form one kinematic tree on one floor, so there is one island and
# the solver solves the same rows. The midphase is a bounding-volume tree over the geoms of a
# body pair; the feet have two boxes against one floor plane, so every pair is tested
# either way. tests/sim/test_twin_engine.py runs the twin with and without these flags and
# requires the same bytes.
UNUSED_STAGES = int(mujoco.mjtDisableBit.mjDSBL_ISLAND) | int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)


def apply_joint_limits(model: mujoco.MjModel, plant: MujocoPlant) -> np.ndarray:
    """Limit the ankle, knee and hip to the robot file's ranges or :data:`JOINT_LIMITS_DEG`.

    Parameters
    ----------
    model : mujoco.MjModel
        The plant's model, changed in place (``jnt_limited``, ``jnt_range``).
    plant : MujocoPlant
        Gives the joints' ids through its ``qpos_index``.

    Returns
    -------
    numpy.ndarray, shape (3, 2)
        The ranges in force [rad].
    """
    out = np.zeros((3, 2))
    for j in range(3):
        jid = int(np.flatnonzero(model.jnt_qposadr == plant.qpos_index[j])[0])
        if not model.jnt_limited[jid]:
            model.jnt_limited[jid] = 1
            model.jnt_range[jid] = np.radians(JOINT_LIMITS_DEG[j])
        out[j] = model.jnt_range[jid]
    return out


@dataclass
class EmulatedRobot:
    """The robot's physics and its servos; no I/O.

    The pty loop is :func:`biobalance.hardware.emulator.serve`; the closed-loop twin is
    :class:`~biobalance.sim.twin.ServoTwinPlant`. Build one with :meth:`build`.

    Attributes
    ----------
    hw : HardwareConfig
        Servos, springs, boards.
    plant : MujocoPlant
        The torque-driven robot (sampled muscles).
    joint_damping : float
        Joint friction [N m s/rad].
    stall_torque_N_m : float
        Each servo's stall torque [N m]; a wire's tension saturates at it over the horn
        radius.
    angle_deg : numpy.ndarray
        Each servo's horn angle [deg].
    target_deg : numpy.ndarray
        The angle each servo is turning to [deg].
    commanded_us : numpy.ndarray
        The latest pulse on the line per servo [us] (nan: none yet).
    powered : numpy.ndarray of bool
        Servos switched on.
    held : bool
        Held at the initial posture until the first servo command.
    jig : bool
        Held for good, as in a calibration jig: servo commands do not release it
        (:meth:`hold_at` sets its posture).
    clock : numpy.ndarray, shape (2,)
        Emulated time and the servos' next update instant [s] (:attr:`t` is the first).
    table : numpy.ndarray
        The servo table of the physical hardware, with the stall force
        (:meth:`~biobalance.hardware.pipeline.ServoArrays.table`).
    springs_mean_N_m : numpy.ndarray, shape (3,)
        The springs' joint torque [N m] averaged over the plant steps of the last
        :meth:`advance` (each step's at the state it started from; without the joint
        friction); NaN before the first or while held.
    """

    hw: HardwareConfig
    plant: MujocoPlant
    joint_damping: float = JOINT_DAMPING_N_M_S
    stall_torque_N_m: float = STALL_TORQUE_N_M  # noqa: N815 (unit in the name)
    angle_deg: np.ndarray = field(init=False)  # each servo's horn angle
    target_deg: np.ndarray = field(init=False)  # the pulse the servo is executing
    commanded_us: np.ndarray = field(init=False)  # latest pulse on the line (nan: none yet)
    powered: np.ndarray = field(init=False)
    held: bool = True  # held at its initial posture until the first servo command
    jig: bool = False  # held for good (a calibration jig): commands do not release it
    clock: np.ndarray = field(default_factory=lambda: np.zeros(2))  # t, next update [s]
    springs_mean_N_m: np.ndarray = field(  # noqa: N815 (unit in the name)
        default_factory=lambda: np.full(3, np.nan)
    )

    def __post_init__(self) -> None:
        n = len(self.hw.servos)
        self.angle_deg, self.target_deg = np.empty(n), np.empty(n)
        self.commanded_us, self.powered = np.empty(n), np.empty(n, dtype=bool)
        self.switch_off()
        arrays = pipeline.ServoArrays.of(self.hw)
        # The tension above which a servo is back-driven [N]: stall torque over horn radius.
        self.stall_force_N = self.stall_torque_N_m / arrays.horn_radius_m
        self.table = arrays.table(self.stall_force_N)
        self.spring = pipeline.spring_row(self.hw)
        sm = self.hw.servo_model
        self.servo = np.array([sm.update_rate_hz, sm.speed_deg_per_s, sm.deadband_us])
        self._tension = np.empty(n)

    @classmethod
    def build(
        cls,
        hw: HardwareConfig,
        params: Params,
        robot: Robot,
        q0: np.ndarray,
        joint_damping: float = JOINT_DAMPING_N_M_S,
        *,
        feet: str | None = "contact",
        stall_torque_N_m: float = STALL_TORQUE_N_M,
    ) -> EmulatedRobot:
        """The emulated robot at a posture.

        Parameters
        ----------
        hw : HardwareConfig
            The hardware description.
        params : Params
            Plant settings (step, integrator, feet); the muscles are the springs, so the
            plant is built with ``simulation.muscles = "sampled"``.
        robot : Robot
            The robot file.
        q0 : numpy.ndarray, shape (3,)
            Initial joint angles [rad].
        joint_damping : float, optional
            Joint friction [N m s/rad] (default :data:`JOINT_DAMPING_N_M_S`).
        feet : {"contact", "fixed"} or None, optional
            The feet on the floor (default, a real robot's) or welded; None takes
            ``params.plant.feet``.
        stall_torque_N_m : float, optional
            Each servo's stall torque [N m] (default :data:`STALL_TORQUE_N_M`).

        Returns
        -------
        EmulatedRobot
            Held at ``q0`` until the first servo command, joints limited
            (:func:`apply_joint_limits`).
        """
        updates = {"simulation.muscles": "sampled"}  # the springs are the muscles
        if feet is not None:
            updates["plant.feet"] = feet
        p = params.with_updates(updates)
        plant = MujocoPlant.build(robot, p)
        apply_joint_limits(plant.model, plant)
        plant.model.opt.disableflags |= UNUSED_STAGES
        plant.reset(q0, np.zeros(3))
        robot = cls(hw, plant, joint_damping, stall_torque_N_m)
        robot._warm()
        return robot

    def _warm(self) -> None:
        """Compile (or load from numba's cache) the servo and spring stages now, on scratch
        copies: a served robot's first tick must not be the one that loads them (a pty
        emulator's clock runs from its first tick)."""
        n = len(self.hw.servos)
        clock, commanded = self.clock.copy(), np.full(n, np.nan)
        powered, target, angle = np.zeros(n, dtype=bool), np.zeros(n), np.zeros(n)
        advance_servos(self.table, self.servo, 1e-3, clock, commanded, powered, target, angle)
        springs_torque(
            self.table, self.spring, angle, powered, np.zeros(3), np.empty(n), np.empty(3)
        )

    @property
    def q(self) -> np.ndarray:
        """The joint angles now [rad], shape (3,) (a copy)."""
        return self.plant.data.qpos[self.plant.qpos_index].copy()

    def command(self, servo: int, pulse_us: float | None) -> None:
        """A pulse arrived for a servo.

        Parameters
        ----------
        servo : int
            Index into ``hw.servos``.
        pulse_us : float or None
            Pulse width [us]; None switches the servo off (it goes limp).
        """
        if pulse_us is None:
            self.powered[servo] = False
            self.commanded_us[servo] = np.nan
        else:
            self.powered[servo] = True
            self.commanded_us[servo] = pulse_us
            self.held = self.jig

    def switch_off(self) -> None:
        """Every servo as at power-up: off, nothing commanded, its horn at the neutral pulse's
        angle; the emulated clock at 0. In place (the arrays stay the same objects)."""
        self.angle_deg[:] = self.target_deg[:] = [
            pipeline.pulse_to_servo_angle(s, s.neutral_us) for s in self.hw.servos
        ]
        self.commanded_us[:] = np.nan
        self.powered[:] = False
        self.clock[:] = 0.0
        self.springs_mean_N_m[:] = np.nan

    def hold_at(self, q_rad: np.ndarray) -> None:
        """Hold the robot still at a posture (a jig, or the experimenter's hands).

        Parameters
        ----------
        q_rad : numpy.ndarray, shape (3,)
            Joint angles (ankle, knee, hip) [rad]; velocities are set to zero (with contact
            feet the plant's reset lets the feet settle onto the floor).
        """
        self.plant.reset(np.asarray(q_rad, dtype=float), np.zeros(3))
        self.held = True

    def wind_to_commands(self) -> None:
        """Every powered servo at the angle of its latest pulse, at once.

        For a start with the robot held while its servos turn to their first pulses
        (``sim.twin.ServoTwinPlant``); the dead band and speed limit apply from then on.
        """
        for i, s in enumerate(self.hw.servos):
            if self.powered[i] and not math.isnan(self.commanded_us[i]):
                angle = pipeline.pulse_to_servo_angle(s, self.commanded_us[i])
                self.angle_deg[i] = self.target_deg[i] = angle

    @property
    def t(self) -> float:
        """Emulated time [s]."""
        return float(self.clock[0])

    def tensions(self) -> np.ndarray:
        """Each wire's tension now (:func:`~biobalance.hardware.actuators.springs_torque`).

        Returns
        -------
        numpy.ndarray, shape (n_servos,)
            Tension [N], at most the stall force; zero for a servo that is off.
        """
        tension = np.empty(len(self.hw.servos))
        springs_torque(
            self.table, self.spring, self.angle_deg, self.powered, self.q, tension, np.empty(3)
        )
        return tension

    def springs_torque(self) -> np.ndarray:
        """The springs' joint torques now (:func:`~biobalance.hardware.actuators.springs_torque`).

        Returns
        -------
        numpy.ndarray, shape (3,)
            Ankle, knee, hip [N m], without the joint friction.
        """
        tau = np.empty(3)
        springs_torque(
            self.table, self.spring, self.angle_deg, self.powered, self.q, self._tension, tau
        )
        return tau

    def advance(self, dt: float) -> None:
        """Move the servos and integrate the robot.

        Parameters
        ----------
        dt : float
            How long [s]; the robot takes ``dt / plant_timestep_s`` MuJoCo steps (at least
            one) with the springs' torques, unless it is still held. Their mean is
            :attr:`springs_mean_N_m`.
        """
        advance_servos(
            self.table,
            self.servo,
            dt,
            self.clock,
            self.commanded_us,
            self.powered,
            self.target_deg,
            self.angle_deg,
        )
        if self.held:
            self.springs_mean_N_m = np.full(3, np.nan)  # held by hand: no spring acts
            return
        m, d = self.plant.model, self.plant.data
        qi, di = self.plant.qpos_index, self.plant.dof_index
        n = max(1, round(dt / m.opt.timestep))
        total = np.zeros(3)
        tau = np.empty(3)
        c, sp, angle, on = self.table, self.spring, self.angle_deg, self.powered
        for _ in range(n):
            springs_torque(c, sp, angle, on, d.qpos[qi], self._tension, tau)
            total += tau
            d.qfrc_applied[di] = tau - self.joint_damping * d.qvel[di]
            mujoco.mj_step(m, d)
        self.springs_mean_N_m = total / n
