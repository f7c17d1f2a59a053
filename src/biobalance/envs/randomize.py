"""Per-episode randomisation of the Gymnasium environments, with ranges as a sweep spec writes
them (``[random]`` of ``docs/sweep.md``).

Each key maps to ``[low, high]`` (uniform) or ``{"choices": [...]}`` (one of them, uniformly):

- a dotted parameter, ``"plant.friction": [0.4, 0.8]``; a vector parameter gets the one draw
  on every element (``"disturbances.sensor_bias_deg": [-0.5, 0.5]``), one element is
  ``"initial.q_rad[0]": [-0.02, 0.02]``;
- ``"ic"``: the ankle's initial angle [rad], the knee and hip upright (the paper's initial
  conditions are ``{"choices": [0.01, -0.01, 0.02, -0.02]}``);
- ``"push.force_x_N"``, ``"push.force_z_N"`` [N], ``"push.start_s"``, ``"push.duration_s"``
  [s], ``"push.body"`` (choices of body names): one push per episode on top of
  ``disturbances.pushes`` (unset fields: the trunk, 0 N, at 0.5 s for 0.1 s);
- the robot's unknowns (:mod:`biobalance.sim.unknowns`): ``mass_scale.<body>``,
  ``inertia_scale.<body>``, ``com_scale.<body>`` (body: feet, shanks, thighs, trunk) and, on
  the actuator twin, ``spring_scale``, ``servo_speed_scale``, ``slack_error_deg`` (one draw
  per servo) and ``slack_error_deg.<servo>``, each held to its physical range as a sweep
  spec's axis and a deviation file are (:func:`~biobalance.sim.unknowns.value_problem`: a
  scale in :data:`~biobalance.sim.unknowns.SCALE_RANGE`, an offset within
  +-:data:`~biobalance.sim.unknowns.OFFSET_LIMIT_DEG`).

Both ends of every range and every choice are checked when the environment is made.

Draws come from the environment's ``np_random`` in the keys' order, so ``reset(seed=...)``
fixes them.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import Params, is_finite_number
from biobalance.sim.unknowns import (
    BODY_SCALES,
    HARDWARE_SCALES,
    MODEL_BODIES,
    SLACK_KEY,
    value_problem,
)

__all__ = ["PUSH_DEFAULTS", "Draw", "Randomization"]

PUSH_DEFAULTS: dict[str, Any] = {
    "body": "trunk",
    "force_x_N": 0.0,
    "force_z_N": 0.0,
    "start_s": 0.5,
    "duration_s": 0.1,
}
_ELEMENT = re.compile(r"^(?P<param>[a-z_]+\.[A-Za-z_0-9]+)\[(?P<index>\d+)\]$")


def _range(key: str, value: Any) -> tuple[str, tuple]:
    if isinstance(value, Mapping):
        if set(value) != {"choices"} or not list(value["choices"]):
            raise InputError(f"randomize['{key}']: a choice is {{'choices': [v1, v2, ...]}}")
        return "choice", tuple(value["choices"])
    if (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(is_finite_number(v) for v in value)
        and value[0] <= value[1]
    ):
        return "uniform", (float(value[0]), float(value[1]))
    raise InputError(
        f"randomize['{key}']: {value!r} is neither [low, high] (low <= high) nor "
        "{'choices': [...]}"
    )


@dataclass
class Draw:
    """One episode's draw.

    Attributes
    ----------
    values : dict
        Each key's drawn value.
    params : dict
        Dotted parameter updates.
    bodies : dict of str to float
        Body scales (:func:`~biobalance.sim.unknowns.scale_bodies`).
    hardware : dict
        The twin's unknowns (:meth:`~biobalance.sim.unknowns.Deviation.from_keys`).
    """

    values: dict[str, Any]
    params: dict[str, Any]
    bodies: dict[str, float]
    hardware: dict[str, Any]


class Randomization:
    """What an environment draws at each reset (module docstring).

    Parameters
    ----------
    spec : mapping
        Key -> range.
    base : Params
        The environment's parameters (to check the keys and build vector updates).
    servos : tuple of str
        The twin's servo names (empty without a twin).

    Raises
    ------
    InputError
        For an unknown key, a malformed range, a twin-only key without a twin, or a drawn
        value the parameters refuse.
    """

    def __init__(self, spec: Mapping[str, Any], base: Params, servos: tuple[str, ...] = ()):
        self.base = base
        self.servos = servos
        self.ranges = {key: _range(key, value) for key, value in spec.items()}
        for key in self.ranges:
            self._check_key(key)
        # every choice and both ends of every range must be accepted: all keys at their
        # lows, at their highs, and each key's other choices with the rest at their lows
        for pick in (0, -1):
            self.apply({k: v[pick] for k, (_, v) in self.ranges.items()})
        lows = {k: v[0] for k, (_, v) in self.ranges.items()}
        for key, (_, v) in self.ranges.items():
            for choice in v[1:-1]:
                self.apply({**lows, key: choice})

    def _check_key(self, key: str) -> None:
        kind, _, name = key.partition(".")
        if kind in BODY_SCALES:
            if name not in MODEL_BODIES:
                raise InputError(
                    f"randomize['{key}']: unknown body '{name}' ({', '.join(MODEL_BODIES)})"
                )
        elif key in HARDWARE_SCALES or kind == SLACK_KEY:
            if not self.servos:
                raise InputError(f"randomize['{key}']: needs the actuator twin (StandTwin-v0)")
            if name and name not in self.servos:
                raise InputError(
                    f"randomize['{key}']: unknown servo '{name}' ({', '.join(self.servos)})"
                )
        elif kind == "push":
            if name not in PUSH_DEFAULTS:
                fields = ", ".join(f"push.{f}" for f in PUSH_DEFAULTS)
                raise InputError(f"randomize['{key}']: a push has {fields}")
        elif key != "ic" and "." not in key:
            raise InputError(
                f"randomize['{key}']: not a dotted parameter (section.key), 'ic', push.<field> "
                "or one of the robot's unknowns"
            )

    def draw(self, rng: np.random.Generator) -> Draw:
        """One episode's values.

        Parameters
        ----------
        rng : numpy.random.Generator
            The environment's ``np_random``.

        Returns
        -------
        Draw
            The values, sorted into parameters, body scales and hardware.
        """

        def one(kind: str, v: Any) -> Any:
            return float(rng.uniform(*v)) if kind == "uniform" else v[int(rng.integers(len(v)))]

        values: dict[str, Any] = {}
        for key, (kind, v) in self.ranges.items():
            if key == SLACK_KEY:  # one draw per servo (the key needs the twin: servos)
                values[key] = [one(kind, v) for _ in self.servos]
            else:
                values[key] = one(kind, v)
        return self.apply(values)

    def apply(self, values: Mapping[str, Any]) -> Draw:
        """The draw of given values (what :meth:`draw` returns for them).

        Parameters
        ----------
        values : mapping
            Key -> value.

        Returns
        -------
        Draw

        Raises
        ------
        InputError
            A value the parameters refuse.
        """
        params: dict[str, Any] = {}
        bodies: dict[str, float] = {}
        hardware: dict[str, Any] = {}
        push = dict(PUSH_DEFAULTS)
        pushed = False
        elements: dict[str, list] = {}
        p = self.base
        for key, value in values.items():
            kind, _, name = key.partition(".")
            if kind in BODY_SCALES:
                bodies[key] = _unknown(key, value)
            elif key in HARDWARE_SCALES:
                hardware[key] = _unknown(key, value)
            elif kind == SLACK_KEY:
                slack = hardware.setdefault(SLACK_KEY, {})
                if name:
                    slack[name] = _unknown(key, value)
                else:
                    vals = value if isinstance(value, list) else [value] * len(self.servos)
                    errors = [_unknown(key, v) for v in vals]
                    slack.update(zip(self.servos, errors, strict=True))
            elif kind == "push":
                push[name] = value
                pushed = True
            elif key == "ic":
                params["initial.q_rad"] = [float(value), 0.0, 0.0]
                params["initial.qd_rad_s"] = [0.0, 0.0, 0.0]
            elif m := _ELEMENT.match(key):
                param, i = m["param"], int(m["index"])
                if param not in elements:
                    current = _get(p, param, key)
                    if not isinstance(current, list) or i >= len(current):
                        raise InputError(f"randomize['{key}']: '{param}' has no element {i}")
                    elements[param] = list(current)
                elements[param][i] = value
            else:
                current = _get(p, key, key)
                params[key] = [value] * len(current) if isinstance(current, list) else value
        params.update(elements)
        if pushed:
            section = p.disturbances.model_dump()["pushes"]
            params["disturbances.pushes"] = [
                *section,
                {
                    "body": push["body"],
                    "force_N": [float(push["force_x_N"]), float(push["force_z_N"])],
                    "start_s": float(push["start_s"]),
                    "duration_s": float(push["duration_s"]),
                },
            ]
        if params:
            try:
                p.with_updates(params)
            except InputError as exc:
                raise InputError(f"randomize: {str(exc).removeprefix('<override>: ')}") from exc
        return Draw(dict(values), params, bodies, hardware)


def _unknown(key: str, value: Any) -> float:
    """One of the robot's unknowns, in its physical range (the sweep's and the deviation
    files' check, :func:`~biobalance.sim.unknowns.value_problem`)."""
    problem = value_problem(key, value)
    if problem is not None:
        raise InputError(f"randomize['{key}']: {problem}")
    return float(value)


def _get(p: Params, dotted: str, key: str) -> Any:
    section, _, name = dotted.partition(".")
    data = p.model_dump()
    if section not in data or not isinstance(data[section], dict) or name not in data[section]:
        raise InputError(f"randomize['{key}']: no parameter '{dotted}'")
    return data[section][name]
