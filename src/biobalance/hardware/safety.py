"""The robot's safety layers that shape what is sent (docs/servo-pipeline.md, "Safety layers").

- :func:`slack_pulses`    each servo's slack position: the pulse at which its wire carries no
  tension with the joint upright, computed from its ``slack_angle_deg`` through the
  pipeline's own stages (servo angle -> pulse); where the safe stop sends it
- :func:`slack_settle_s`  how long the safe stop waits for the servos to get there before it
  switches them off: the slowest one's travel at its rated speed, with a margin, plus a frame
- :func:`posture_pulses`  the pulses that match a measured posture: every wire just taut at
  the joint angles the sensors read (zero tension), or wound a given stretch into its springs
- :func:`start_pulses`    where a bumpless start ramps from: just taut for the torque
  realisation, wound into the stiff springs around the posture for the equilibrium one
- :class:`CommandShaper`  bumpless start (a ramp from :func:`posture_pulses` to the
  controller's command over ``safety.start_ramp_s``) and the per-command step limit
  (``safety.max_step_us``, LeRobot's ``max_relative_target``), counting what it held back
- :func:`device_watchdog` whether the servo controllers' own serial timeout will stop the
  servos if this process dies: the Maestro's as the device holds it (read over USB where it
  can be), an 8-servo controller having none

The slack position. The wire of a servo at horn angle theta, its joint at q, is stretched by
x = r (theta - theta_taut) - s a q (``pipeline.spring_tension``); theta_taut = theta_s -
degrees(travel / r) (``config.taut_angle_deg``) is where it carries no tension at q = 0, the
zero-tension end of the slack zone, and what the pipeline commands for tau = 0. Neutral (0
deg) would leave theta_taut of loose wire or, for theta_taut < 0, hold a pretension. Device
side: no port is opened, nothing of the loop is imported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from biobalance.hardware import pipeline
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pipeline.pulses import posture_pulses as posture_pulses_into
from biobalance.hardware.pololu.maestro_usb import TIMEOUT_UNIT_S

__all__ = [
    "SLACK_SPEED_MARGIN",
    "CommandShaper",
    "WatchdogState",
    "device_watchdog",
    "posture_pulses",
    "shape_command",
    "slack_pulses",
    "slack_settle_s",
    "start_pulses",
    "start_stretch_m",
]


def slack_pulses(hw: HardwareConfig) -> np.ndarray:
    """Each servo's slack pulse: zero wire tension with its joint at 0.

    Parameters
    ----------
    hw : HardwareConfig
        Gives each servo's ``slack_angle_deg``, horn radius, pulse mapping and limits, and
        the soft spring's travel.

    Returns
    -------
    numpy.ndarray
        ``neutral_us + direction * us_per_deg * theta_taut`` per servo, clamped to its limits
        [us], ``hw.servos`` order: :func:`posture_pulses` at q = 0 with no stretch.
    """
    return posture_pulses(hw, np.zeros(3))


#: [estimate] The safe stop's wait is the rated-speed travel time times this. The hardware
#: file's speed is a datasheet figure (maestro.toml: 0.19 s per 60 deg at 5 V, an HS-422 /
#: S3003 class servo); the same class is rated 0.21-0.23 s per 60 deg at 4.8 V, and twenty
#: servos starting at once sag a shared supply: 25 % covers that spread. The load does not slow
#: the travel: on the way to slack a wound wire's spring pulls the horn the way it turns, and a
#: loose wire carries nothing until slack (the rated speed is the unloaded one). Not covered: a
#: servo still on its way to its last pulse when the stop comes (it lags a command that moved
#: faster than it turns) starts farther from slack by that lag.
SLACK_SPEED_MARGIN = 1.25


def slack_settle_s(
    hw: HardwareConfig,
    last_pulses_us: np.ndarray | None = None,
    which: np.ndarray | None = None,
) -> float:
    """How long the safe stop waits for the servos to reach their slack pulses [s].

    The slowest servo's travel from the pulse it was last sent to its slack pulse
    (:func:`slack_pulses`) at the rated speed, times a margin, plus one servo frame:

        t = m * max_i |p_i - s_i| / (u_i * v) + 1 / f

    with p_i the last pulse [us], clipped into [min_us, max_us] (the driver sends no other),
    s_i the slack pulse [us], u_i the servo's ``us_per_deg`` [us/deg] (so |p_i - s_i| / u_i
    is the shaft's travel [deg]), v = ``servo_model.speed_deg_per_s`` [deg/s], m =
    :data:`SLACK_SPEED_MARGIN` and f = ``servo_model.update_rate_hz`` [Hz]: a hobby servo takes
    a new pulse only once a frame (every 20 ms at 50 Hz), so the slack pulse may wait up to a
    frame before the servo starts to turn. A servo whose last pulse is not known (NaN) counts
    at the worst case over its pulse range, max(max_us - s_i, s_i - min_us).

    Parameters
    ----------
    hw : HardwareConfig
        The servos (pulse mapping, limits, ``slack_angle_deg``) and ``servo_model``.
    last_pulses_us : numpy.ndarray, optional
        The pulse last sent to each servo [us], ``hw.servos`` order; NaN or None: not known.
    which : numpy.ndarray of bool, optional
        The servos the stop moves (default: all).

    Returns
    -------
    float
        The wait [s]; 0 when ``which`` names no servo.
    """
    n = len(hw.servos)
    mask = np.ones(n, dtype=bool) if which is None else np.asarray(which, dtype=bool)
    if not mask.any():
        return 0.0
    slack = slack_pulses(hw)
    lo = np.array([s.min_us for s in hw.servos])
    hi = np.array([s.max_us for s in hw.servos])
    us_per_deg = np.array([s.us_per_deg for s in hw.servos])
    last = np.full(n, np.nan) if last_pulses_us is None else np.asarray(last_pulses_us, float)
    worst = np.maximum(hi - slack, slack - lo)
    travel_us = np.where(np.isnan(last), worst, np.abs(np.clip(last, lo, hi) - slack))
    travel_deg = travel_us[mask] / us_per_deg[mask]
    sm = hw.servo_model
    return float(
        SLACK_SPEED_MARGIN * travel_deg.max() / sm.speed_deg_per_s + 1.0 / sm.update_rate_hz
    )


def posture_pulses(hw: HardwareConfig, q_rad: np.ndarray, stretch_m: float = 0.0) -> np.ndarray:
    """The pulses that match a posture: every wire stretched ``stretch_m`` at ``q_rad``.

    From x = r (theta - theta_taut) - s a q: theta = theta_taut + degrees((x + s a q) / r).
    With x = 0 (the default) every wire is just taut, zero tension; with x = travel +
    pretension every wire is wound into its stiff spring as at the equilibrium realisation's
    rest (``pipeline.equilibrium_contraction`` with s_f = 0), but around the measured posture:
    both sides of each joint pull equally there (no net spring torque at ``q_rad``), with the
    springs' full stiffness (:func:`start_pulses`).

    Parameters
    ----------
    hw : HardwareConfig
        The description.
    q_rad : numpy.ndarray
        Measured joint angles (ankle, knee, hip) [rad].
    stretch_m : float, optional
        Each wire's stretch x beyond just taut [m] (default 0).

    Returns
    -------
    numpy.ndarray
        One pulse per servo, clamped to its limits [us], ``hw.servos`` order.

    Raises
    ------
    ValueError
        ``q_rad`` is not three angles.
    """
    q = np.asarray(q_rad, dtype=float)
    if q.shape != (3,):
        raise ValueError(f"posture_pulses: q_rad must be the three joint angles, got {q_rad!r}")
    a = pipeline.ServoArrays.of(hw)
    out = np.empty(a.joint_index.size)
    posture_pulses_into(a.pipeline_table, float(stretch_m), q, out)
    return out


def start_stretch_m(hw: HardwareConfig, realisation: str) -> float:
    """Each wire's stretch [m] at the posture a run's bumpless start ramps from.

    The torque realisation (the paper's Fig. 5) starts from just taut (0): its muscles start
    relaxed, and tau = 0 commands just taut. The equilibrium realisation starts wound into the
    stiff springs (``soft_travel_m + control.pretension_m``) around the measured posture: its
    springs are the muscles' stiffness, and a start from just taut leaves the robot on its
    soft springs (~1 N m/rad at the ankle against gravity's ~6.7, docs/realisations.md) for the
    whole ramp, so that it slumps while the springs stiffen; a start at the upright rest
    instead would release the robot from a tilt q against the full stiffness at once (at
    0.02 rad ~0.8 N m at the ankle, enough to lift a heel of a light robot).

    Parameters
    ----------
    hw : HardwareConfig
        The springs and ``control.pretension_m``.
    realisation : {"torque", "equilibrium"}
        How the controller's output becomes pulses.

    Returns
    -------
    float
        The stretch x [m] for :func:`posture_pulses`.
    """
    if pipeline.check_realisation(realisation) == "equilibrium":
        return hw.spring.soft_travel_m + hw.control.pretension_m
    return 0.0


def start_pulses(hw: HardwareConfig, q_rad: np.ndarray, realisation: str) -> np.ndarray:
    """The pulses a run's bumpless start ramps from, at the measured posture.

    Parameters
    ----------
    hw : HardwareConfig
        The description.
    q_rad : numpy.ndarray
        Measured joint angles (ankle, knee, hip) [rad].
    realisation : {"torque", "equilibrium"}
        How the controller's output becomes pulses (:func:`start_stretch_m`).

    Returns
    -------
    numpy.ndarray
        :func:`posture_pulses` at :func:`start_stretch_m` [us], ``hw.servos`` order.
    """
    return posture_pulses(hw, q_rad, start_stretch_m(hw, realisation))


class CommandShaper:
    """Target pulses -> the pulses sent: bumpless start ramp, then the per-command step limit.

    Command k (k = 0, 1, ...) of the run sends

        ramp    r_k = start + min(1, (k + 1) / n_ramp) (target_k - start)
        limit   p_k = clip(r_k, p_{k-1} - max_step, p_{k-1} + max_step),  p_{-1} = start

    so the first command is within ``max_step`` of the posture's pulses and no later one moves
    a servo by more than ``max_step`` [us].

    Parameters
    ----------
    start_us : numpy.ndarray
        The pulses matching the measured posture (:func:`posture_pulses`) [us].
    max_step_us : float or None
        The step limit per command [us]; None: none.
    ramp_commands : int
        Commands over which the ramp runs (0 or 1: no ramp).

    Attributes
    ----------
    step_limited : int
        Pulses held back by the step limit so far.
    last_step_limited : int
        Of those, in the last command.
    """

    def __init__(self, start_us: np.ndarray, max_step_us: float | None, ramp_commands: int) -> None:
        self.start = np.array(start_us, dtype=float)
        self.last = self.start.copy()
        self.max_step = max_step_us
        self.n_ramp = max(1, int(ramp_commands))
        self.k = 0
        self.step_limited = 0
        self.last_step_limited = 0

    def __call__(self, target_us: np.ndarray) -> np.ndarray:
        """The next command (:func:`shape_command`).

        Parameters
        ----------
        target_us : numpy.ndarray
            What the controller and the pipeline ask for [us].

        Returns
        -------
        numpy.ndarray
            What to send [us].
        """
        out = np.empty(self.start.size)
        m = np.nan if self.max_step is None else float(self.max_step)
        target = np.asarray(target_us, dtype=float)
        held = shape_command(self.start, self.last, self.k, self.n_ramp, m, target, out)
        if self.max_step is not None:
            self.last_step_limited = held
            self.step_limited += held
        self.k += 1
        return out


@njit(cache=True, nogil=True, inline="always")
def shape_command(
    start: np.ndarray,
    last: np.ndarray,
    k: int,
    n_ramp: int,
    max_step_us: float,
    target: np.ndarray,
    out: np.ndarray,
) -> int:
    """Command k of a run through the start ramp and the step limit (:class:`CommandShaper`).

    The one form of the shaper: :class:`CommandShaper`, the compiled twin and the runner's
    compiled step call it.

    Parameters
    ----------
    start : numpy.ndarray
        The ramp's start pulses [us].
    last : numpy.ndarray
        The last command sent [us] (``start`` before the first); updated to this one.
    k : int
        This command's index in the run (0 first).
    n_ramp : int
        Commands of the ramp (>= 1).
    max_step_us : float
        The step limit per command [us]; NaN: none.
    target : numpy.ndarray
        What the pipeline asks for [us].
    out : numpy.ndarray
        Receives what to send [us].

    Returns
    -------
    int
        Pulses the step limit held back in this command.
    """
    a = min(1.0, (k + 1) / n_ramp)
    held = 0
    for i in range(target.shape[0]):
        p = start[i] + a * (target[i] - start[i])
        if not math.isnan(max_step_us):
            lo, hi = last[i] - max_step_us, last[i] + max_step_us
            if p < lo or p > hi:
                held += 1
            p = min(max(p, lo), hi)
        out[i] = p
        last[i] = p
    return held


@dataclass(frozen=True)
class WatchdogState:
    """Whether the device side will stop the servos if the host dies.

    Parameters
    ----------
    ok : bool
        Every board has a device-side timeout on.
    can_have : bool
        Every board could have one (a Maestro); False for boards that have none (an SSC).
    line : str
        One line for the user.
    """

    ok: bool
    can_have: bool
    line: str


def device_watchdog(hw: HardwareConfig, read_timeout_s=None) -> WatchdogState:
    """What the servo controllers themselves will do if this process dies.

    A Maestro's serial timeout is what the *device* holds: read back over USB where
    ``read_timeout_s`` can (the file's ``boards.*.serial_timeout_s`` must then agree, in the
    device's 10 ms units). Where it cannot be read, the file's value is rounded to those
    units and said as the file's, unverified: a value that rounds to 0 is off. A Pololu
    Serial 8-Servo Controller has no timeout: its servos keep their last pulse.

    Parameters
    ----------
    hw : HardwareConfig
        The description.
    read_timeout_s : callable, optional
        board -> the device's timeout [s] (0: off), or None where it cannot be read
        (no pyusb, no device, a pty); None: nothing is read (a dry run).

    Returns
    -------
    WatchdogState
        ``ok`` only when every board will switch its servos off by itself, with one line
        that says what each device will do.
    """
    # The Maestro keeps its timeout in units of 10 ms (0: off; its settings, maestro_usb);
    # what the file asks is rounded to them, as ``maestro-settings --set`` writes it.
    unit = TIMEOUT_UNIT_S
    problems, ok_boards = [], []
    ssc = [b.name for b in hw.boards if b.kind != "maestro"]
    if ssc:
        problems.append(f"boards {', '.join(ssc)} (8-servo controllers) have no serial timeout")
    for b in hw.boards:
        if b.kind != "maestro":
            continue
        asked = b.serial_timeout_s
        asked_units = None if asked is None else round(asked / unit)
        held = None if read_timeout_s is None else read_timeout_s(b)
        if held is not None:
            held_units = round(held / unit)
            if asked_units is not None and asked_units != held_units:
                problems.append(
                    f"board '{b.name}': the file says {asked:g} s "
                    f"({asked_units * unit:g} s in the device's 10 ms units), the device is "
                    + (f"set to {held_units * unit:g} s" if held_units else "set to off")
                    + " (read over USB)"
                )
            elif held_units == 0:
                problems.append(f"board '{b.name}': serial timeout off (read over USB)")
            else:
                ok_boards.append(
                    f"'{b.name}' switches its servos off {held_units * unit:g} s after the "
                    "last command (read from the device over USB)"
                )
        elif asked is None:
            problems.append(f"board '{b.name}': serial timeout unknown (not in the file, no USB)")
        elif asked_units == 0:
            problems.append(
                f"board '{b.name}': serial timeout off"
                + (
                    f" (the file's {asked:g} s rounds to 0 in the device's 10 ms units)"
                    if asked > 0
                    else " (hardware file)"
                )
            )
        else:
            ok_boards.append(
                f"'{b.name}' {asked_units * unit:g} s by the hardware file, not read from the "
                "device (no USB access): unverified"
            )
    if problems:
        line = (
            "device watchdog: "
            + "; ".join(problems)
            + ": if this process dies the servos keep their last pulse"
        )
        return WatchdogState(False, not ssc, line)
    return WatchdogState(True, True, "device watchdog: " + ", ".join(ok_boards))
