"""The robot's unknowns: what the physical robot may have other than its files say.

One vocabulary, the same keys wherever a robot's deviations are given: a sweep's axes, a
trial's updates (:mod:`biobalance.experiments.trials`), a deviation file's ``[deviation]``
table (``simulate --physical``, ``emulate --physical``, what ``identify`` writes, ``tune``),
the Gymnasium environments' per-episode randomisation (:mod:`biobalance.envs.stand`). Scales
are 1 and offsets 0 where not given:

- ``mass_scale.<body>`` (mass and inertia), ``inertia_scale.<body>`` (inertia only),
  ``com_scale.<body>`` (the centre-of-mass offset from the body's frame), body one of
  :data:`MODEL_BODIES`: the MuJoCo model, scaled before the feet settle (:func:`scale_bodies`);
- ``spring_scale`` (both springs), ``spring_scale.soft``, ``spring_scale.stiff`` (one spring;
  they multiply ``spring_scale``), ``servo_speed_scale``;
- ``slack_error_deg.<servo>`` (a servo's real slack angle minus the file's [deg]; a deviation
  file may give ``slack_error_deg`` as a list, one per servo in the file's order) and
  ``slack_offset_deg.<joint>`` (the joint's servos' slack errors as one offset: +eps on its
  ``pos`` servos, -eps on its ``neg`` ones [deg]);
- ``sensor_offset_deg.<joint>``: the joint's potentiometer reads the angle plus this [deg].

The hardware keys make the hardware the actuator twin's robot really has
(:func:`physical_hardware`) while its pipeline keeps the file's. A :class:`Deviation` holds a
set of them; deviations compose (:meth:`Deviation.compose`: scales multiply, offsets add).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.sim.mujoco_plant import BODY_SCALES, MODEL_BODIES, scale_bodies

if TYPE_CHECKING:
    from biobalance.hardware.config import HardwareConfig

__all__ = [
    "BODY_SCALES",
    "HARDWARE_SCALES",
    "JOINT_OFFSETS",
    "MODEL_BODIES",
    "OFFSET_LIMIT_DEG",
    "SCALE_RANGE",
    "SLACK_KEY",
    "SPRING_KEYS",
    "Deviation",
    "kind_of",
    "nominal",
    "physical_hardware",
    "scale_bodies",
    "value_problem",
]

#: [convention] The range of every scale (mass, inertia, COM offset, springs, servo speed): a
#: factor of 10 either way of the files. The priors the deviations are drawn and identified
#: in are +-20-30 % (``experiments.identify.deviation.PRIORS``; identify's search box is 1.5x
#: them), so this leaves a robot 30 times their room, while a units slip in a file (g for kg
#: or mm for m: x1000, cm for m: x100, deg for rad: x57) lands outside it. A robot 10 times
#: heavier or stiffer than its files is another robot: its robot or hardware file is wrong.
SCALE_RANGE = (0.1, 10.0)
#: The largest offset [deg], exclusive, of a sensor or a servo's slack: no joint of the robot
#: turns 90 deg from upright (a limb there lies flat; ``run --joint-limit-deg`` is at most
#: 90), and a hobby servo's 180 deg of travel is +-90 deg about its neutral. With the
#: hardware file at hand, :func:`physical_hardware` holds each one tighter: the slack angle
#: inside its servo's pulse range, the potentiometer's zero inside its reading range.
OFFSET_LIMIT_DEG = 90.0
HARDWARE_SCALES = ("spring_scale", "servo_speed_scale")
SPRING_KEYS = ("spring_scale.soft", "spring_scale.stiff")
SLACK_KEY = "slack_error_deg"
JOINT_OFFSETS = ("sensor_offset_deg", "slack_offset_deg")  # per joint [deg]


def kind_of(key: str) -> str | None:
    """Whether a key is one of the robot's unknowns, and which side it deviates.

    Parameters
    ----------
    key : str
        A trial's update key or a deviation file's name.

    Returns
    -------
    str or None
        ``"body"`` (the MuJoCo model), ``"hardware"`` (the twin's robot, or for
        ``sensor_offset_deg.<joint>`` its potentiometers), None for any other key (a
        parameter).
    """
    kind, _, name = key.partition(".")
    if kind in BODY_SCALES and name:
        return "body"
    per_name = kind == SLACK_KEY or kind in JOINT_OFFSETS  # a servo's or a joint's
    if key in HARDWARE_SCALES or key in SPRING_KEYS or (per_name and name):
        return "hardware"
    return None


def value_problem(key: str, value: Any) -> str | None:
    """What is wrong with a value of one of the unknowns, if anything.

    Parameters
    ----------
    key : str
        One of the unknowns (module docstring).
    value : Any
        Its value as given (a file's, an axis's).

    Returns
    -------
    str or None
        None for a finite number in the key's physical range (a scale in
        :data:`SCALE_RANGE`, an offset within +-:data:`OFFSET_LIMIT_DEG`); else the reason,
        for a message that names the key and where it was given. A bool (TOML's ``true``)
        is not a number.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{value!r} is not a number"
    if not math.isfinite(value):
        return f"{value!r} is not a finite number"
    if nominal(key) == 0.0:
        if not abs(value) < OFFSET_LIMIT_DEG:
            return (
                f"{value:g} deg is not within +-{OFFSET_LIMIT_DEG:g} deg (no joint or servo "
                "turns that far from its rest)"
            )
        return None
    lo, hi = SCALE_RANGE
    if value <= 0:
        return "a scale must be > 0"
    if not lo <= value <= hi:
        return (
            f"{value:g} is not in [{lo:g}, {hi:g}] (a scale of the files' value: beyond a "
            "factor of 10 the robot or hardware file itself is wrong)"
        )
    return None


def nominal(key: str) -> float:
    """A key's value where it is not given: 0 for an offset or error [deg], else 1 (a scale).

    Parameters
    ----------
    key : str
        One of the unknowns (module docstring).

    Returns
    -------
    float
    """
    return 0.0 if key.partition(".")[0] in (SLACK_KEY, *JOINT_OFFSETS) else 1.0


@dataclass
class Deviation:
    """How a physical robot differs from its robot and hardware files (module docstring).

    Attributes
    ----------
    values : dict of str to float
        Scales [-] and offsets [deg] by key; missing ones are nominal (:func:`nominal`).
    slack_error_deg : tuple of float
        Per servo (hardware file order): real slack angle minus believed [deg]; empty: none
        (``slack_error_deg.<servo>`` values add to it).
    """

    values: dict[str, float] = field(default_factory=dict)
    slack_error_deg: tuple[float, ...] = ()

    @classmethod
    def from_keys(cls, keys: Mapping[str, Any]) -> Deviation:
        """A deviation from flat keys (a trial's unknowns, a randomisation's draw).

        Parameters
        ----------
        keys : mapping
            Keys of the vocabulary; ``slack_error_deg`` itself may map servo names to errors
            or list one error per servo.

        Returns
        -------
        Deviation
        """
        values: dict[str, float] = {}
        slack: tuple[float, ...] = ()
        for k, v in keys.items():
            if k == SLACK_KEY and isinstance(v, Mapping):
                values.update({f"{SLACK_KEY}.{n}": float(e) for n, e in v.items()})
            elif k == SLACK_KEY:
                slack = tuple(float(e) for e in v)
            else:
                values[k] = float(v)
        return cls(values, slack)

    def get(self, name: str) -> float:
        """The value of ``name`` (nominal if unset).

        Parameters
        ----------
        name : str
            A key of the vocabulary.

        Returns
        -------
        float
            Scale [-] or offset [deg].
        """
        return float(self.values.get(name, nominal(name)))

    def with_values(self, updates: Mapping[str, float]) -> Deviation:
        """A copy with some named values replaced.

        Parameters
        ----------
        updates : mapping of str to float
            New values by name.

        Returns
        -------
        Deviation
        """
        return Deviation({**self.values, **updates}, self.slack_error_deg)

    def compose(self, other: Deviation) -> Deviation:
        """This robot deviated further by ``other``: scales multiply, offsets add.

        Parameters
        ----------
        other : Deviation
            The deviations on top (a trial's unknowns on an identified robot).

        Returns
        -------
        Deviation
        """
        values = dict(self.values)
        for k, v in other.values.items():
            if k not in values:
                values[k] = v
            elif nominal(k) == 0.0:
                values[k] = values[k] + v
            else:
                values[k] = values[k] * v
        a, b = self.slack_error_deg, other.slack_error_deg
        if a and b and len(a) != len(b):
            raise InputError(f"{SLACK_KEY}: {len(a)} and {len(b)} slack errors do not compose")
        slack = tuple(x + y for x, y in zip(a, b, strict=True)) if a and b else a or b
        return Deviation(values, slack)

    def body_scales(self) -> dict[str, float]:
        """The :func:`scale_bodies` keys that are not 1, body by body (:data:`MODEL_BODIES`),
        mass before inertia before COM: the same model whichever way they were given.

        Returns
        -------
        dict of str to float
        """
        out = {
            f"{kind}.{b}": self.get(f"{kind}.{b}")
            for b in MODEL_BODIES
            for kind in BODY_SCALES
            if self.get(f"{kind}.{b}") != 1.0
        }
        # an unknown body stays in, for scale_bodies to name
        out.update({k: v for k, v in self.values.items() if kind_of(k) == "body" and k not in out})
        return {k: v for k, v in out.items() if v != 1.0}

    def hardware_keys(self) -> list[str]:
        """The keys that deviate the twin's robot (not the MuJoCo model's bodies).

        Returns
        -------
        list of str
            Those given and not nominal, ``slack_error_deg`` where its list is given.
        """
        keys = [k for k, v in self.values.items() if kind_of(k) != "body" and v != nominal(k)]
        return keys + ([SLACK_KEY] if any(self.slack_error_deg) else [])

    def sensor_offsets(self) -> list[float]:
        """``sensor_offset_deg.<joint>`` of every joint, :data:`~biobalance.config.params.JOINTS`
        order [deg].

        Returns
        -------
        list of float
        """
        return [self.get(f"sensor_offset_deg.{j}") for j in JOINTS]


def physical_hardware(belief: HardwareConfig, dev: Deviation) -> HardwareConfig:
    """The hardware the deviated robot really has (its springs, servos, potentiometers).

    Parameters
    ----------
    belief : HardwareConfig
        The hardware file (what the pipeline believes).
    dev : Deviation
        Its hardware keys (module docstring); the body scales are :func:`scale_bodies`'.

    Returns
    -------
    HardwareConfig
        A copy: each spring's stiffness times ``spring_scale`` and its own scale (the soft
        spring closes after the same travel), the servos' speed times ``servo_speed_scale``,
        each servo's ``slack_angle_deg`` moved by its error (listed and by name) plus s_i eps_j
        (s_i = +1 for a ``pos`` servo, -1 for ``neg``; eps_j its joint's ``slack_offset_deg``),
        each potentiometer's ``counts_at_zero`` moved so that it reads the joint angle plus
        its ``sensor_offset_deg``.

    Raises
    ------
    InputError
        For a servo or joint the file does not have, or a list of slack errors of the wrong
        length.
    """
    servos = belief.servos
    names = [s.name for s in servos]
    listed = dev.slack_error_deg or (0.0,) * len(servos)
    if len(listed) != len(servos):
        raise InputError(f"{SLACK_KEY}: {len(listed)} slack errors for {len(servos)} servos")
    named: dict[str, float] = {}
    for key, value in dev.values.items():
        kind, _, name = key.partition(".")
        if kind == SLACK_KEY:
            if name not in names:
                raise InputError(
                    f"unknown servo '{name}' in {SLACK_KEY}.<servo> (the hardware file has: "
                    f"{', '.join(names)})"
                )
            named[name] = value
        elif kind in JOINT_OFFSETS and name not in JOINTS:
            raise InputError(f"unknown joint '{name}' in {kind}.<joint> ({', '.join(JOINTS)})")
        elif kind_of(key) is None:
            raise InputError(f"unknown deviation '{key}'")
    servos = tuple(
        s.model_copy(
            update={
                "slack_angle_deg": s.slack_angle_deg
                + (e + named[s.name] if s.name in named else e)
                + (1.0 if s.side == "pos" else -1.0) * dev.get(f"slack_offset_deg.{s.joint}")
            }
        )
        for s, e in zip(servos, listed, strict=True)
    )
    for i, (was, now) in enumerate(zip(belief.servos, servos, strict=True)):
        if now.slack_angle_deg != was.slack_angle_deg:
            _check_slack(now, _slack_keys(dev, i, now))
    pots = tuple(
        # reads q + b: counts(q) of the real pot = believed counts(q + b)
        p.model_copy(
            update={
                "counts_at_zero": p.counts_at_zero
                + p.sign * dev.get(f"sensor_offset_deg.{p.joint}") / p.deg_per_count
            }
        )
        for p in belief.potentiometers
    )
    for p in pots:
        if not 0 < p.counts_at_zero < p.full_scale:  # the upright posture read at a rail
            b = dev.get(f"sensor_offset_deg.{p.joint}")
            raise InputError(
                f"'sensor_offset_deg.{p.joint}' = {b:g} deg: the {p.joint} potentiometer "
                f"would read the upright posture at {p.counts_at_zero:.0f} counts, outside "
                f"its reading range 0-{p.full_scale}"
            )
    spring, sm = belief.spring, belief.servo_model
    both = dev.get("spring_scale")
    return belief.model_copy(
        update={
            "spring": spring.model_copy(
                update={
                    "soft_N_per_m": spring.soft_N_per_m * (both * dev.get("spring_scale.soft")),
                    "stiff_N_per_m": spring.stiff_N_per_m * (both * dev.get("spring_scale.stiff")),
                }
            ),
            "servo_model": sm.model_copy(
                update={"speed_deg_per_s": sm.speed_deg_per_s * dev.get("servo_speed_scale")}
            ),
            "servos": servos,
            "potentiometers": pots,
        }
    )


def _slack_keys(dev: Deviation, i: int, servo) -> str:
    """The keys that move servo ``i``'s slack angle, for a message."""
    keys = [f"{SLACK_KEY}[{i}]"] if dev.slack_error_deg and dev.slack_error_deg[i] else []
    keys += [
        k
        for k in (f"{SLACK_KEY}.{servo.name}", f"slack_offset_deg.{servo.joint}")
        if dev.get(k) != 0.0
    ]
    return ", ".join(f"'{k}'" for k in keys)


def _check_slack(servo, keys: str) -> None:
    """A servo's real slack angle must be one it can turn to: inside its pulse range (the
    hardware file's ``min_us``-``max_us``). Past it the servo could never take up its wire's
    slack: the wire is off its spool, not miscalibrated."""
    from biobalance.hardware.pipeline.stages import pulse_from_servo_angle, servo_angle

    pulse = float(pulse_from_servo_angle(servo, servo_angle(servo.slack_angle_deg)))
    if not servo.min_us <= pulse <= servo.max_us:
        raise InputError(
            f"{keys}: servo '{servo.name}' would take up its wire's slack at "
            f"{servo.slack_angle_deg:.4g} deg, "
            f"a pulse of {pulse:.0f} us outside its range {servo.min_us:g}-{servo.max_us:g} us"
        )
