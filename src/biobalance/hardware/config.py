"""The hardware file: servo boards, servos, springs, joint geometry, potentiometers.

A TOML file (format in docs/formats.md; examples in examples/hardware/) read by
:func:`load_hardware`, validated with pydantic. Any problem raises
:class:`biobalance.config.errors.InputError` with one line ``FILE: 'key': reason``, where ``key`` is
the dotted path inside the file (``servos.3.channel``), so the CLI can print it and exit 2.

Checks beyond the types: unknown keys, wrong types (an integer field refuses ``8.0`` and
``"8"``), non-finite numbers, values that are meaningless when negative or zero, servo boards
referenced by name, unique board and servo names, unique (board, channel), channels within
the board, pulse limits ordered and representable by the board's protocol, neutral inside the
limits, at least one servo on each side of each joint, potentiometers on analog-capable
channels of a Maestro not used by a servo.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    ValidationError,
    model_validator,
)

from biobalance.config.errors import InputError, read_toml
from biobalance.hardware import spring
from biobalance.hardware.pololu import maestro, ssc

__all__ = [
    "JOINTS",
    "MAESTRO_ANALOG_CHANNELS",
    "MAESTRO_SIZES",
    "MAESTRO_US",
    "MINISSC_US",
    "SIDES",
    "SSC_POLOLU_US",
    "BoardConfig",
    "ControlConfig",
    "Finite",
    "HardwareConfig",
    "JointGeometry",
    "JointsConfig",
    "Name",
    "NonNeg",
    "Positive",
    "PotentiometerConfig",
    "SafetyConfig",
    "SerialConfig",
    "ServoConfig",
    "ServoModel",
    "Sign",
    "SpringConfig",
    "example_path",
    "load_hardware",
    "moment_arm",
    "servos_on",
    "slack_force",
    "taut_angle_deg",
    "validate_hardware",
    "with_realisation",
]

JOINTS = ("ankle", "knee", "hip")
SIDES = ("pos", "neg")

# Floats accept TOML integers and floats (not strings or booleans), never nan/inf.
_Float = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Finite = _Float
Positive = Annotated[_Float, Field(gt=0)]
NonNeg = Annotated[_Float, Field(ge=0)]
Name = Annotated[StrictStr, Field(min_length=1)]

# Pulse widths each protocol can carry [us] (docs/servo-pipeline.md, "Protocols"), from the vendor
# modules: absolute position 500..5500 in 0.5 us units (250-2750 us); Mini SSC 0..254 over
# neutral -/+ range (500-2500 us at 180 degrees, 1000-2000 us at 90); a 14-bit Maestro target
# in quarter-microseconds (0-4095.75 us).
SSC_POLOLU_US = (
    ssc.SSC_ABSOLUTE_MIN / ssc.ABSOLUTE_UNITS_PER_US,
    ssc.SSC_ABSOLUTE_MAX / ssc.ABSOLUTE_UNITS_PER_US,
)
MINISSC_US = {
    deg: (ssc.SSC_MINISSC_NEUTRAL_US - r, ssc.SSC_MINISSC_NEUTRAL_US + r)
    for deg, r in ((180, ssc.SSC_MINISSC_RANGE_180_US), (90, ssc.SSC_MINISSC_RANGE_90_US))
}
MAESTRO_US = (0.0, maestro.MAESTRO_TARGET_MAX / maestro.TARGET_UNITS_PER_US)
MAESTRO_ANALOG_CHANNELS = maestro.ANALOG_CHANNELS  # Mini Maestro: channels 0-11 analog
MAESTRO_SIZES = (6, 12, 18, 24)


def _plus_minus_one(v: int) -> int:
    if v not in (1, -1):
        raise ValueError("must be +1 or -1")
    return v


Sign = Annotated[StrictInt, AfterValidator(_plus_minus_one)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SerialConfig(_Section):
    baud: Annotated[StrictInt, Field(gt=0)]
    timeout_s: Positive
    port: Name | None = None


class BoardConfig(_Section):
    name: Name
    kind: Literal["ssc", "maestro"]
    protocol: Literal["minissc", "pololu", "compact"]
    device_number: Annotated[StrictInt, Field(ge=0, le=127)]
    first_servo: Annotated[StrictInt, Field(ge=0)] = 0
    channels: Annotated[StrictInt, Field(gt=0)]
    # Mini SSC II mode only, and required there: 180 -> servo byte + 8, pulses 0.5-2.5 ms;
    # 90 -> the plain servo byte, 1.0-2.0 ms.
    minissc_range_deg: Literal[90, 180] | None = None
    # Maestro only: the serial timeout set in the device (``biobalance maestro-settings``),
    # 0 = off, None = not declared (``run`` then asks over USB) [MAESTRO 4.d, units 10 ms].
    serial_timeout_s: NonNeg | None = None

    @property
    def minissc_range(self) -> int:
        """90 or 180 (required for 'minissc' boards; 180 where irrelevant)."""
        return 180 if self.minissc_range_deg is None else self.minissc_range_deg

    def pulse_range_us(self) -> tuple[float, float]:
        """The pulse widths this board's protocol can express.

        Returns
        -------
        tuple of float
            (lowest, highest) [us], from the vendor modules' limits.
        """
        if self.kind == "maestro":
            return MAESTRO_US
        if self.protocol == "minissc":
            return MINISSC_US[self.minissc_range]
        return SSC_POLOLU_US


class SpringConfig(_Section):
    soft_N_per_m: Positive  # noqa: N815 (unit in the name, as in the TOML)
    stiff_N_per_m: Positive  # noqa: N815
    soft_travel_m: Positive


class JointGeometry(_Section):
    attach_distance_m: Positive
    wire_angle_deg: Annotated[_Float, Field(gt=0, lt=180)]


class JointsConfig(_Section):
    ankle: JointGeometry
    knee: JointGeometry
    hip: JointGeometry


class ServoModel(_Section):
    update_rate_hz: Positive
    speed_deg_per_s: Positive
    deadband_us: NonNeg


class ServoConfig(_Section):
    name: Name
    joint: Literal["ankle", "knee", "hip"]
    side: Literal["pos", "neg"]
    leg: Literal["left", "right"]
    board: Name
    channel: Annotated[StrictInt, Field(ge=0)]
    horn_radius_m: Positive
    slack_angle_deg: Finite
    neutral_us: Positive
    us_per_deg: Positive
    direction: Sign
    min_us: Positive
    max_us: Positive
    # The Maestro's per-channel home (where its own serial timeout or an error sends the
    # servo): 0 = off (no pulses, the servo goes limp) [MAESTRO 4.b "home"; 0 is the
    # device's own code for off]; else a pulse inside [min_us, max_us].
    home_us: NonNeg = 0.0


class SafetyConfig(_Section):
    # [estimate] 200 us = 20 deg of a 10 us/deg servo, what a 316 deg/s servo turns in 63 ms
    # (3 servo frames): it stops a jump across the range (1000 us), not the controller's
    # ordinary motion (50 us, one frame's travel, lagged the paper's gains into a fall).
    max_step_us: Positive = 200.0
    # [estimate] 0.5 s from the pulses that match the measured posture to the controller's
    # command: 25 servo frames at 50 Hz, long enough that no frame jumps.
    start_ramp_s: NonNeg = 0.5


class PotentiometerConfig(_Section):
    joint: Literal["ankle", "knee", "hip"]
    source: Literal["maestro", "adc", "emulator"]
    board: Name | None = None
    channel: Annotated[StrictInt, Field(ge=0)]
    counts_at_zero: Finite
    deg_per_count: Positive
    sign: Sign
    # The converter's largest reading [counts]: a reading at 0 or here is a rail (broken wire,
    # pot past its travel). A Maestro input is 10 bits (1023, the default for source
    # "maestro"); other A/D hardware must say (the paper's UEI board: 14 bits, 16383).
    counts_max: Annotated[StrictInt, Field(gt=0)] | None = None

    @property
    def full_scale(self) -> int:
        """The largest reading [counts] (1023 for a Maestro input unless given)."""
        if self.counts_max is not None:
            return self.counts_max
        return maestro.ADC_MAX

    def angle_deg(self, counts: float) -> float:
        """The joint angle a raw reading stands for (paper's convention: + = limb above fwd).

        Parameters
        ----------
        counts : float
            The reading [counts].

        Returns
        -------
        float
            ``sign * (counts - counts_at_zero) * deg_per_count`` [deg].
        """
        return self.sign * (counts - self.counts_at_zero) * self.deg_per_count


# How the controller's output becomes servo angles, the device's vocabulary (ControlConfig):
# "torque" is the paper's Fig. 5 (Section 2.2); "equilibrium" lets s_f set each spring's rest
# length (SPEC 6 allows it). The key a hardware file's [control], the twin, the pipeline and
# the sweep spec validate.
REALISATIONS: tuple[str, ...] = ("torque", "equilibrium")


class ControlConfig(_Section):
    """How the controller's output becomes servo angles (docs/servo-pipeline.md, "The
    realisations").

    - ``"torque"``: the paper's Fig. 5 (Section 2.2): the muscle model's joint torque is turned
      into the servo angle that makes the agonist's spring pull with it.
    - ``"equilibrium"``: the filtered muscle command s_f (Eq. 5) sets each servo's angle, i.e.
      the rest length of its series elastic muscle; the springs themselves are the muscles'
      stiffness, continuously, so no sampled torque has to be held (SPEC 6 allows this).
    """

    # The default is the realisation shown to stand (SPEC 6; docs/realisations.md):
    # the paper's Fig. 5 torque chain falls in the twin at every gain tried.
    realisation: Literal[REALISATIONS] = "equilibrium"  # type: ignore[valid-type]
    # [estimate] Equilibrium realisation only: every wire is wound this far [m] past the point
    # where its soft spring bottoms out, so that at upright both sides of a joint sit in the
    # stiff spring (the slack zone is not crossed while |a (u_f - q)| < pretension: 1 mm on
    # the 0.036 m ankle arm is +-1.6 deg, several times the sway). 1 mm of the 6355 N/m stiff
    # spring is 6.4 N + F_s 1.15 N = 7.5 N per wire at rest, under a third of a hobby servo's
    # ~25 N on a 12 mm horn; the horn turns 28.6 + 4.8 = 33.4 deg past taut at rest.
    pretension_m: Annotated[_Float, Field(ge=0, le=0.01)] = 0.001
    # Time constant of the filtered difference that estimates the joints' velocity from the
    # potentiometers (sensors.VelocityFilter) [s], either realisation. [estimate] 0.005 s
    # passes the ~1-2 Hz sway and cuts the 10-bit steps.
    velocity_filter_s: Annotated[_Float, Field(gt=0, le=1)] = 0.005
    # How the controller's velocity (and angle) is estimated from the potentiometers
    # (hardware/sensors.py): "difference", the filtered difference above, the paper's form
    # (its angle is the reading); "kalman", the steady-state Kalman filter of a
    # constant-velocity model (an alpha-beta tracker) whose angle and velocity are both
    # estimates, its gains from the two noise levels below.
    velocity_estimate: Literal["difference", "kalman"] = "difference"
    # "kalman" only: the reading's error the filter assumes [deg rms]. [estimate] 0.13 deg:
    # 0.1 deg rms noise (the twin's studies) and a 10-bit pot's rounding, 0.264 / sqrt(12) =
    # 0.076 deg, added in quadrature.
    estimate_noise_deg: Annotated[_Float, Field(gt=0, le=10)] = 0.13
    # "kalman" only: the motion's white acceleration the filter assumes [rad/s^2]. [estimate]
    # A 1 deg sway at 1 Hz accelerates 0.0175 x (2 pi)^2 = 0.69 rad/s^2 at its peak, the
    # servos' corrections faster; of 1-100 scanned in the twin on the compliant profile, 10
    # put the sustained sway in the middle of the paper's band (docs/compliant-robot.md;
    # studies/compliant_sway.py).
    estimate_accel_rad_s2: Annotated[_Float, Field(gt=0, le=1e4)] = 10.0
    # The controller acts on the angle predicted this far ahead, x + predict_s v [s], to make
    # up for the command interval and the servos' lag (0: the paper's, no prediction).
    predict_s: Annotated[_Float, Field(ge=0, le=0.5)] = 0.0
    # The controller gains this realisation was tuned with on this robot, given here because
    # their meaning depends on the realisation: with "equilibrium" Kp scales how far the
    # servos move the springs' rest length [rad of joint command per rad of error], not a
    # muscle model's stiffness. Given, they replace the parameter file's
    # controller.kp / controller.kd_over_kp wherever this hardware is in the loop
    # (`run`, `simulate --actuators servo`, sweeps and tune with a hardware file), unless
    # `--gains NAME` says otherwise. None: the parameter file's gains.
    kp: tuple[NonNeg, NonNeg, NonNeg] | None = None
    kd_over_kp: NonNeg | None = None

    def gain_updates(self) -> dict[str, Any]:
        """The parameter updates of this section's gains.

        Returns
        -------
        dict
            ``controller.kp`` [rad of command per rad] and ``controller.kd_over_kp`` [s],
            each only where the file gives it (empty for a file without gains).
        """
        updates: dict[str, Any] = {}
        if self.kp is not None:
            updates["controller.kp"] = [float(k) for k in self.kp]
        if self.kd_over_kp is not None:
            updates["controller.kd_over_kp"] = float(self.kd_over_kp)
        return updates

    def gains_line(self, source: str) -> str:
        """One line saying which gains the run takes from this section.

        Parameters
        ----------
        source : str
            Where the section was read (the hardware file's name).

        Returns
        -------
        str
            E.g. ``gains from maestro.toml [control] (equilibrium realisation): kp = ...``.
        """
        return f"gains from {source} [control] ({self.realisation} realisation): " + ", ".join(
            f"{k.split('.')[1]} = {v}" for k, v in self.gain_updates().items()
        )


class HardwareConfig(_Section):
    serial: SerialConfig
    boards: Annotated[tuple[BoardConfig, ...], Field(min_length=1)]
    spring: SpringConfig
    joints: JointsConfig
    servo_model: ServoModel
    servos: Annotated[tuple[ServoConfig, ...], Field(min_length=1)]
    potentiometers: tuple[PotentiometerConfig, ...] = ()
    safety: SafetyConfig = SafetyConfig()
    control: ControlConfig = ControlConfig()

    @model_validator(mode="after")
    def _consistent(self) -> HardwareConfig:
        problem = _cross_check(self)
        if problem is not None:
            key, reason = problem
            raise ValueError(f"{_KEY_MARK}{key}{_KEY_MARK}{reason}")
        return self

    def board(self, name: str) -> BoardConfig:
        """The board a servo or potentiometer names.

        Parameters
        ----------
        name : str
            A ``boards.*.name``.

        Returns
        -------
        BoardConfig
            That board; KeyError if there is none.
        """
        for b in self.boards:
            if b.name == name:
                return b
        raise KeyError(name)


_KEY_MARK = "\x00"  # separates the key from the reason inside a cross-check ValueError


def _cross_check(cfg: HardwareConfig) -> tuple[str, str] | None:
    """The first inconsistency as (dotted key, reason), or None."""
    boards: dict[str, BoardConfig] = {}
    for i, b in enumerate(cfg.boards):
        where = f"boards.{i}"
        if b.name in boards:
            return f"{where}.name", f"duplicate board name '{b.name}'"
        boards[b.name] = b
        if b.kind == "ssc":
            if b.protocol not in ("minissc", "pololu"):
                return f"{where}.protocol", "an ssc board speaks 'minissc' or 'pololu'"
            if b.channels != 8:
                return f"{where}.channels", "a Serial 8-Servo Controller has 8 channels"
            if b.first_servo % 8:
                return f"{where}.first_servo", "must be a multiple of 8 (0, 8, 16, ...)"
            if b.first_servo + b.channels > 128:
                return f"{where}.first_servo", "servo numbers end at 127"
            if b.protocol == "minissc":
                if b.minissc_range_deg is None:
                    return (
                        f"{where}.minissc_range_deg",
                        "required for protocol 'minissc' (90 or 180)",
                    )
                top = 2 * b.first_servo + (8 if b.minissc_range == 180 else 0) + b.channels - 1
                if top > 254:
                    return f"{where}.first_servo", "Mini SSC servo bytes end at 254"
        else:
            if b.protocol not in ("compact", "pololu"):
                return f"{where}.protocol", "a maestro board speaks 'compact' or 'pololu'"
            if b.channels not in MAESTRO_SIZES:
                return f"{where}.channels", "a Maestro has 6, 12, 18 or 24 channels"
        if b.minissc_range_deg is not None and b.protocol != "minissc":
            return f"{where}.minissc_range_deg", "only for protocol 'minissc'"
        if b.serial_timeout_s is not None and b.kind != "maestro":
            return f"{where}.serial_timeout_s", "only a maestro has a serial timeout"
        if b.serial_timeout_s is not None and round(b.serial_timeout_s * 100) > 0xFFFF:
            return f"{where}.serial_timeout_s", "the Maestro's timeout ends at 655.35 s"
    ssc = [b for b in boards.values() if b.kind == "ssc"]
    for a in ssc:
        for b in ssc:
            if a is not b and a.first_servo == b.first_servo:
                i = cfg.boards.index(b)
                return (
                    f"boards.{i}.first_servo",
                    f"servo numbers {b.first_servo}-{b.first_servo + 7} also used by "
                    f"board '{a.name}'",
                )
    seen: dict[int, str] = {}
    for i, b in enumerate(cfg.boards):
        if b.kind == "maestro":
            if b.device_number in seen:
                return (
                    f"boards.{i}.device_number",
                    f"device number {b.device_number} also used by board '{seen[b.device_number]}'",
                )
            seen[b.device_number] = b.name

    names: set[str] = set()
    used: dict[tuple[str, int], str] = {}
    for i, s in enumerate(cfg.servos):
        where = f"servos.{i}"
        if s.name in names:
            return f"{where}.name", f"duplicate servo name '{s.name}'"
        names.add(s.name)
        if s.board not in boards:
            return f"{where}.board", f"unknown board '{s.board}' (boards: {', '.join(boards)})"
        b = boards[s.board]
        if s.channel >= b.channels:
            return (
                f"{where}.channel",
                f"channel {s.channel} is outside board '{b.name}' (channels 0-{b.channels - 1})",
            )
        if (s.board, s.channel) in used:
            return (
                f"{where}.channel",
                f"board '{s.board}' channel {s.channel} already used by servo "
                f"'{used[(s.board, s.channel)]}'",
            )
        used[(s.board, s.channel)] = s.name
        if s.min_us >= s.max_us:
            return f"{where}.min_us", f"min_us {s.min_us:g} must be below max_us {s.max_us:g}"
        if not s.min_us <= s.neutral_us <= s.max_us:
            return (
                f"{where}.neutral_us",
                f"{s.neutral_us:g} is outside [min_us, max_us] = [{s.min_us:g}, {s.max_us:g}]",
            )
        if s.home_us and not s.min_us <= s.home_us <= s.max_us:
            return (
                f"{where}.home_us",
                f"{s.home_us:g} is neither 0 (off) nor inside [min_us, max_us]",
            )
        lo, hi = b.pulse_range_us()
        if s.min_us < lo or s.max_us > hi:
            return (
                f"{where}.min_us" if s.min_us < lo else f"{where}.max_us",
                f"board '{b.name}' ({b.kind}, {b.protocol}) carries pulses {lo:g}-{hi:g} us",
            )
    count = Counter((s.joint, s.side) for s in cfg.servos)
    for joint in JOINTS:
        for side in SIDES:
            if count[(joint, side)] == 0:
                return "servos", f"no servo on joint '{joint}' side '{side}'"

    pot_joints: set[str] = set()
    for i, p in enumerate(cfg.potentiometers):
        where = f"potentiometers.{i}"
        if p.joint in pot_joints:
            return f"{where}.joint", f"a second potentiometer on joint '{p.joint}'"
        pot_joints.add(p.joint)
        if p.source == "maestro" and p.counts_max not in (None, maestro.ADC_MAX):
            return (
                f"{where}.counts_max",
                f"a Maestro input reads 0-{maestro.ADC_MAX} (leave it out, or {maestro.ADC_MAX})",
            )
        if p.source != "maestro" and p.counts_max is None:
            return (
                f"{where}.counts_max",
                f"required for source '{p.source}' (the converter's largest reading)",
            )
        if not 0 < p.counts_at_zero < p.full_scale:
            return (
                f"{where}.counts_at_zero",
                f"{p.counts_at_zero:g} is not inside the reading range 0-{p.full_scale}",
            )
        if p.source != "maestro":
            if p.board is not None:
                return f"{where}.board", "only for source 'maestro'"
            continue
        if p.board is None:
            return f"{where}.board", "required when source = 'maestro'"
        if p.board not in boards:
            return f"{where}.board", f"unknown board '{p.board}'"
        b = boards[p.board]
        if b.kind != "maestro":
            return f"{where}.board", f"board '{b.name}' is not a maestro"
        if p.channel >= b.channels:
            return (
                f"{where}.channel",
                f"channel {p.channel} is outside board '{b.name}' (channels 0-{b.channels - 1})",
            )
        analog = min(b.channels, MAESTRO_ANALOG_CHANNELS)
        if p.channel >= analog:
            return (
                f"{where}.channel",
                f"channel {p.channel} of a {b.channels}-channel Maestro cannot read analog "
                f"(channels 0-{analog - 1} can)",
            )
        if (p.board, p.channel) in used:
            return (
                f"{where}.channel",
                f"board '{p.board}' channel {p.channel} is servo '{used[(p.board, p.channel)]}'",
            )
    return None


def _format(exc: ValidationError, where: str) -> str:
    err = exc.errors()[0]
    msg = str(err["msg"])
    if _KEY_MARK in msg:  # a cross-check: "Value error, \0key\0reason"
        _, key, reason = msg.split(_KEY_MARK, 2)
        return f"{where}: '{key}': {reason}"
    key = ".".join(str(p) for p in err["loc"]) or "<file>"
    msg = msg.removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        return f"{where}: '{key}': unknown key"
    if err["type"] == "missing":
        return f"{where}: '{key}': missing"
    return f"{where}: '{key}': {msg}"


def validate_hardware(data: dict[str, Any], where: str = "<hardware>") -> HardwareConfig:
    """Validate a parsed hardware file.

    Parameters
    ----------
    data : dict
        The TOML document, parsed.
    where : str
        The file's name, for the error message.

    Returns
    -------
    HardwareConfig
        The description; InputError ``WHERE: 'key': reason`` on the first problem.
    """
    try:
        return HardwareConfig.model_validate(data)
    except ValidationError as exc:
        raise InputError(_format(exc, where)) from None


def load_hardware(path: str | Path) -> HardwareConfig:
    """Read and validate a hardware TOML file.

    Parameters
    ----------
    path : str or Path
        The file (format in docs/formats.md).

    Returns
    -------
    HardwareConfig
        The description; InputError (one line) for an unreadable or invalid file.
    """
    path = Path(path)
    return validate_hardware(read_toml(path, "hardware file"), str(path))


# --- working with a loaded hardware file ----------------------------------------------------


def servos_on(cfg: HardwareConfig, joint: str, side: str) -> list[ServoConfig]:
    """The servos pulling on one side of a joint.

    Parameters
    ----------
    cfg : HardwareConfig
        The description.
    joint : str
        "ankle", "knee" or "hip".
    side : str
        "pos" or "neg".

    Returns
    -------
    list of ServoConfig
        Both legs' servos on that side, in file order.
    """
    if joint not in JOINTS or side not in SIDES:
        raise ValueError(f"servos_on: joint must be one of {JOINTS}, side one of {SIDES}")
    return [s for s in cfg.servos if s.joint == joint and s.side == side]


def moment_arm(cfg: HardwareConfig, joint: str) -> float:
    """A joint's effective moment arm (paper 2.2).

    Parameters
    ----------
    cfg : HardwareConfig
        Gives the joint's geometry.
    joint : str
        "ankle", "knee" or "hip".

    Returns
    -------
    float
        ``attach_distance * sin(wire_angle)`` [m].
    """
    g: JointGeometry = getattr(cfg.joints, joint)
    return g.attach_distance_m * math.sin(math.radians(g.wire_angle_deg))


def slack_force(cfg: HardwareConfig) -> float:
    """F_s, the tension that bottoms out the soft spring.

    Parameters
    ----------
    cfg : HardwareConfig
        Gives ``spring.soft_N_per_m`` and ``spring.soft_travel_m``.

    Returns
    -------
    float
        ``soft * travel`` [N] (:func:`biobalance.hardware.spring.slack_force`).
    """
    return spring.slack_force(cfg.spring.soft_N_per_m, cfg.spring.soft_travel_m)


def taut_angle_deg(cfg: HardwareConfig, servo: ServoConfig) -> float:
    """theta_taut: the horn angle at which a servo's wire just becomes taut.

    ``slack_angle_deg`` (theta_s) bottoms the soft spring out; the soft spring's travel takes
    ``travel / horn_radius`` rad of horn rotation, so the tension starts that much earlier.

    Parameters
    ----------
    cfg : HardwareConfig
        Gives the soft spring's travel.
    servo : ServoConfig
        Gives its slack angle and horn radius.

    Returns
    -------
    float
        ``theta_s - degrees(travel / r)`` [deg].
    """
    return servo.slack_angle_deg - math.degrees(cfg.spring.soft_travel_m / servo.horn_radius_m)


def example_path(name: str) -> Path:
    """A hardware description shipped with the package.

    Parameters
    ----------
    name : str
        "pololu-ssc" or "maestro" (also linked from the repository's examples/hardware/).

    Returns
    -------
    Path
        The TOML file inside the installed package.
    """
    from importlib import resources

    return Path(str(resources.files("biobalance").joinpath(f"data/hardware/{name}.toml")))


def with_realisation(cfg: HardwareConfig, realisation: str) -> HardwareConfig:
    """The same hardware with another realisation, e.g. the paper's ``"torque"`` chain for
    the studies of why the paper's robot kicked (diagnose), whatever the file's default.

    Parameters
    ----------
    cfg : HardwareConfig
        The hardware description.
    realisation : {"torque", "equilibrium"}
        The realisation wanted.

    Returns
    -------
    HardwareConfig
        A copy whose ``control.realisation`` is ``realisation``. Its ``[control]`` gains are
        dropped when the realisation changes: they were tuned for the other one.
    """
    if realisation not in ("torque", "equilibrium"):
        raise ValueError(f"unknown realisation {realisation!r}")
    if cfg.control.realisation == realisation:
        return cfg
    control = cfg.control.model_copy(
        update={"realisation": realisation, "kp": None, "kd_over_kp": None}
    )
    return cfg.model_copy(update={"control": control})
