"""What an axis key of a sweep spec sets, and a trial's axis values as parameter updates.

An axis key is a dotted parameter (``controller.kd_over_kp``; a scalar for a vector parameter
sets every element), one element of a vector (``controller.kp[1]``), or a special key:
``kp_ankle`` / ``kp_knee`` / ``kp_hip`` (one element of ``controller.kp``), ``ic`` (the paper's
initial condition, :func:`biobalance.experiments.paper.ic_updates`), ``stiffness_scale``
(multiplies ``muscles.passive_stiffness_N_per_mm``), ``mass_scale.<body>`` /
``inertia_scale.<body>`` (passed to the batch engine as they are), ``friction``
(``plant.friction``), ``sensor_bias_deg.<joint>`` (one element of
``disturbances.sensor_bias_deg``), and, for a sweep of the actuator twin (:class:`AxisContext`),
the robot's unknowns (:mod:`biobalance.sim.unknowns`, the deviation files' vocabulary):
``com_scale.<body>``, ``mass_scale.feet`` and the other bodies of the MuJoCo model,
``spring_scale`` (``.soft``, ``.stiff``), ``servo_speed_scale``, ``slack_error_deg.<servo>``,
``slack_error_deg`` (every servo), ``slack_offset_deg.<joint>`` and ``sensor_offset_deg.<joint>``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params, is_finite_number
from biobalance.experiments.paper import ic_updates
from biobalance.experiments.trials import HARDWARE_SCALES, MODEL_BODIES, SLACK_KEY
from biobalance.sim.unknowns import JOINT_OFFSETS, SPRING_KEYS, value_problem

__all__ = [
    "BODIES",
    "TWIN_BODIES",
    "Axis",
    "AxisContext",
    "check_value",
    "overlap",
    "resolve_axis",
    "trial_updates",
    "writes",
]

BODIES = ("shanks", "thighs", "trunk")  # the batch engine's links
TWIN_BODIES = MODEL_BODIES  # the MuJoCo model's bodies, feet included (twin sweeps)
BIAS_KEY = "sensor_bias_deg"  # sensor_bias_deg.<joint>: disturbances.sensor_bias_deg[i]


@dataclass(frozen=True)
class AxisContext:
    """What a sweep runs on, for the axes only a twin sweep has.

    Attributes
    ----------
    twin : bool
        The trials run the actuator twin on MuJoCo (``actuators = "servo"``).
    servos : tuple of str
        The hardware file's servo names (``slack_error_deg.<servo>``).
    """

    twin: bool = False
    servos: tuple[str, ...] = ()


_ELEMENT = re.compile(r"^(?P<param>[a-z_]+\.[A-Za-z_0-9]+)\[(?P<index>\d+)\]$")
_SPECIAL_ELEMENTS = {"kp_ankle": 0, "kp_knee": 1, "kp_hip": 2}


@dataclass(frozen=True)
class Axis:
    """What one axis key sets.

    Attributes
    ----------
    key : str
        The key as the spec spells it.
    kind : {"param", "element", "ic", "stiffness_scale", "body_scale", "unknown", "slack_all"}
        How its value becomes parameter updates (:func:`trial_updates`); ``unknown`` keys
        (hardware scales, one servo's slack error) pass to the runner as they are,
        ``slack_all`` sets every servo's slack error.
    param : str
        The dotted parameter it writes (kinds param, element, ic, stiffness_scale).
    index : int
        The element it writes (kind element).
    """

    key: str
    kind: str
    param: str = ""
    index: int = 0


def _twin_only(key: str, ctx: AxisContext) -> None:
    if not ctx.twin:
        raise InputError(
            f"'{key}' is an unknown of the robot's hardware or MuJoCo model: it needs the "
            'actuator twin (actuators = "servo", hardware = FILE; docs/sweep.md)'
        )


def _robot_axis(key: str, ctx: AxisContext) -> Axis | None:
    """The robot's unknowns (module docstring), or None for another key."""
    prefix, _, name = key.partition(".")
    if prefix in ("mass_scale", "inertia_scale", "com_scale"):
        bodies = TWIN_BODIES if ctx.twin else BODIES
        if name not in bodies:
            if name in TWIN_BODIES:
                _twin_only(key, ctx)
            raise InputError(f"unknown body '{name}' (one of: {', '.join(bodies)})")
        if prefix == "com_scale":
            _twin_only(key, ctx)
        return Axis(key, "body_scale")
    if key in HARDWARE_SCALES or key in SPRING_KEYS:
        _twin_only(key, ctx)
        return Axis(key, "unknown")
    if prefix in JOINT_OFFSETS and name:  # the deviation files' per-joint offsets
        _twin_only(key, ctx)
        if name not in JOINTS:
            raise InputError(f"unknown joint '{name}' (one of: {', '.join(JOINTS)})")
        return Axis(key, "unknown")
    if prefix == SLACK_KEY:
        _twin_only(key, ctx)
        if not name:
            return Axis(key, "slack_all")
        if name not in ctx.servos:
            raise InputError(
                f"unknown servo '{name}' (the hardware file has: {', '.join(ctx.servos)})"
            )
        return Axis(key, "unknown")
    if prefix == BIAS_KEY and name:
        if name not in JOINTS:
            raise InputError(f"unknown joint '{name}' (one of: {', '.join(JOINTS)})")
        return Axis(key, "element", "disturbances.sensor_bias_deg", JOINTS.index(name))
    if key == "friction":
        return Axis(key, "param", "plant.friction")
    return None


def resolve_axis(key: str, base: Params, ctx: AxisContext | None = None) -> Axis:
    """The meaning of an axis key.

    Parameters
    ----------
    key : str
        The spec's key, e.g. ``"kp_ankle"``, ``"controller.kp[1]"``, ``"mass_scale.trunk"``.
    base : Params
        The parameters the key must name one of.
    ctx : AxisContext, optional
        Whether the sweep runs the twin, and its servos (default: no twin).

    Returns
    -------
    Axis
        What the key sets.

    Raises
    ------
    InputError
        For an unknown key, body or element (the message leaves the file to the caller).
    """
    data = base.model_dump()
    if key in _SPECIAL_ELEMENTS:
        return Axis(key, "element", "controller.kp", _SPECIAL_ELEMENTS[key])
    if key == "ic":
        return Axis(key, "ic", "initial.q_rad")
    if key == "stiffness_scale":
        return Axis(key, "stiffness_scale", "muscles.passive_stiffness_N_per_mm")
    robot_axis = _robot_axis(key, ctx or AxisContext())
    if robot_axis is not None:
        return robot_axis
    m = _ELEMENT.match(key)
    param = m["param"] if m else key
    section, _, name = param.partition(".")
    if section not in data or name not in data[section]:
        raise InputError(
            "unknown key (a dotted parameter such as controller.kd_over_kp, an element such as "
            "controller.kp[0], or one of: kp_ankle, kp_knee, kp_hip, ic, stiffness_scale, "
            f"mass_scale.<body>, inertia_scale.<body> with body in {', '.join(BODIES)}; "
            "friction, sensor_bias_deg.<joint>; with the twin com_scale.<body>, "
            "spring_scale, servo_speed_scale, slack_error_deg[.<servo>])"
        )
    if m:
        current = data[section][name]
        index = int(m["index"])
        if not isinstance(current, list) or index >= len(current):
            raise InputError(f"'{param}' has no element {index}")
        return Axis(key, "element", param, index)
    return Axis(key, "param", param)


def writes(axis: Axis) -> tuple[str, ...]:
    """The targets an axis writes, to find two axes that set the same parameter.

    Parameters
    ----------
    axis : Axis
        The axis.

    Returns
    -------
    tuple of str
        Dotted parameters, ``param[i]`` for one element, the key itself for a body scale.
    """
    if axis.kind == "ic":
        return ("initial.q_rad", "initial.qd_rad_s")
    if axis.kind in ("body_scale", "unknown"):
        prefix, _, name = axis.key.partition(".")
        return (f"{SLACK_KEY}[{name}]",) if prefix == SLACK_KEY else (axis.key,)
    if axis.kind == "slack_all":
        return (SLACK_KEY,)
    if axis.kind == "element":
        return (f"{axis.param}[{axis.index}]",)
    return (axis.param,)


def overlap(a: str, b: str) -> bool:
    """Whether two targets of :func:`writes` collide: the same, or a whole vector and one of
    its elements.

    Parameters
    ----------
    a, b : str
        Two targets.

    Returns
    -------
    bool
        True where both axes would set the same value.
    """
    return a == b or a.split("[")[0] == b or b.split("[")[0] == a


def trial_updates(
    base: Params,
    axes: Mapping[str, Axis],
    trial: Mapping[str, Any],
    servos: tuple[str, ...] = (),
) -> dict:
    """A trial's axis values as a trial of the batch engine.

    Parameters
    ----------
    base : Params
        The parameters the updates are relative to (elements and scales start from its
        values).
    axes : mapping of str to Axis
        The spec's axes by key.
    trial : mapping of str to value
        One value per axis key.
    servos : tuple of str
        The hardware file's servos (what ``slack_error_deg`` without a servo sets).

    Returns
    -------
    dict
        Dotted :meth:`Params.with_updates` keys, plus any body scales and hardware
        unknowns as :func:`biobalance.experiments.trials.run_trials` reads them.
    """
    data = base.model_dump()
    updates: dict[str, Any] = {}
    vectors: dict[str, list] = {}

    def current(param: str) -> Any:
        section, _, name = param.partition(".")
        return data[section][name]

    for key, value in trial.items():
        axis = axes[key]
        if axis.kind == "param":
            now = current(axis.param)
            if isinstance(now, list) and not isinstance(value, list):
                value = [value] * len(now)
            updates[axis.param] = value
        elif axis.kind == "element":
            vec = vectors.setdefault(axis.param, list(current(axis.param)))
            vec[axis.index] = value
        elif axis.kind == "ic":
            updates.update(ic_updates(value))
        elif axis.kind == "stiffness_scale":
            updates[axis.param] = [k * value for k in current(axis.param)]
        elif axis.kind in ("body_scale", "unknown"):
            updates[key] = value
        elif axis.kind == "slack_all":
            updates.update({f"{SLACK_KEY}.{name}": value for name in servos})
    for param, vec in vectors.items():
        updates[param] = vec
    return updates


def _in_range(key: str, value: Any) -> None:
    """An unknown's value inside its physical range (:func:`~biobalance.sim.unknowns.value_problem`
    names it)."""
    problem = value_problem(key, value)
    if problem is not None:
        raise InputError(problem)


def check_value(base: Params, axes: Mapping[str, Axis], key: str, value: Any) -> None:
    """Check one axis value as ``biobalance simulate --params`` would check it.

    Parameters
    ----------
    base : Params
        The parameters the trial starts from.
    axes : mapping of str to Axis
        The spec's axes by key.
    key : str
        The axis.
    value : Any
        One of its values (a scale must be a number > 0, an element or ``ic`` a finite
        number, one of the robot's unknowns inside its physical range,
        :func:`biobalance.sim.unknowns.value_problem`; the plant step must still divide the
        controller's sample period).

    Raises
    ------
    InputError
        Naming the value and the reason (not the file).
    """
    axis = axes[key]
    slack = axis.key.partition(".")[0] in (SLACK_KEY, *JOINT_OFFSETS)  # offsets [deg]
    if axis.kind in ("body_scale", "stiffness_scale", "unknown") and not slack:
        if not (is_finite_number(value) and value > 0):
            raise InputError(f"{value!r}: a scale must be a number > 0")
        if axis.kind != "stiffness_scale":  # the robot's unknowns: their physical range
            _in_range(axis.key, value)
        return
    if slack:
        if not is_finite_number(value):
            raise InputError(f"{value!r}: an offset must be a finite number [deg]")
        _in_range(axis.key, value)
        return
    if axis.kind in ("element", "ic") and not is_finite_number(value):
        raise InputError(f"{value!r}: must be a finite number")
    updates = trial_updates(base, axes, {key: value})
    base.with_updates(updates).substeps()  # also: the plant step divides the sample period
