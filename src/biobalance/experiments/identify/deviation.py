"""How a physical robot differs from its model: the hidden deviations of ``emulate --perturb``
and what ``biobalance identify`` fits.

A :class:`~biobalance.sim.unknowns.Deviation` is a set of named scalars in the one vocabulary of
the robot's unknowns (:mod:`biobalance.sim.unknowns`: the keys a sweep's axes use, e.g.
``mass_scale.trunk``, ``spring_scale.stiff``, ``sensor_offset_deg.knee``) plus, optionally, one
slack-angle error per servo. :data:`PRIORS` gives each fitted scalar's nominal value and its
prior range: the Monte Carlo ranges of the realisations study (``studies/realisations.py``,
``robust_cases``; masses and COM heights +-20 %, spring stiffnesses +-20 %, servo speed +-30 %,
sensor bias +-0.5 deg, slack miscalibration +-1 deg) and trunk inertia +-30 %
(``examples/sweeps/robot-robust.toml``).

Per-joint slack offsets. In the stiff spring, a wire's tension is linear in its contraction, so
a joint's torque depends on its servos' slack errors e_i only through sum_i s_i e_i (s_i = +1
for a ``pos`` servo, -1 for ``neg``; equal servo counts per side). The identifiable quantity
is therefore the joint's *slack offset* eps_j = mean over the joint's servos of s_i e_i [deg];
applying eps_j means e_i = s_i eps_j (:func:`physical_hardware`). eps_j > 0 loosens the pos
wires and tightens the neg ones: the joint's spring equilibrium moves negative.

The deviation file (TOML, a ``[deviation]`` table of these keys, e.g. ``mass_scale.trunk =
0.9``; ``slack_error_deg`` a list, one per servo, or a table by servo name) is what
``simulate``/``emulate --physical``, ``sweep`` and ``tune`` read and what ``identify`` writes.
A file in the earlier spelling (``mass_scale_trunk``, ``trunk_inertia_scale``,
``soft_scale``, ``sensor_offset_deg_knee``, ...) is read as its keys (:data:`EARLIER_NAMES`).
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params
from biobalance.hardware.config import HardwareConfig
from biobalance.sim.unknowns import (
    MODEL_BODIES,
    SLACK_KEY,
    Deviation,
    kind_of,
    nominal,
    physical_hardware,
    value_problem,
)

__all__ = [
    "BODIES",
    "EARLIER_NAMES",
    "PRIORS",
    "Deviation",
    "Prior",
    "canonical",
    "deviation_toml",
    "draw",
    "equivalent_slack_offsets",
    "load_physical",
    "physical_hardware",
    "read_deviation",
    "with_sensor_offsets",
]

#: The robot file's bodies a mass or COM scale applies to (``data/robot.xml``).
BODIES = MODEL_BODIES


@dataclass(frozen=True)
class Prior:
    """A parameter's nominal value and prior range.

    Attributes
    ----------
    nominal : float
        The model's value (1 for scales, 0 for offsets).
    half_range : float
        The prior range is nominal +- half_range (uniform).
    unit : str
        "" for a scale, "deg" for an offset.
    source : str
        Where the range comes from.
    """

    nominal: float
    half_range: float
    unit: str
    source: str


_MC = "realisations study Monte Carlo (studies/realisations.py robust_cases)"
PRIORS: dict[str, Prior] = {
    **{f"mass_scale.{b}": Prior(1.0, 0.2, "", _MC + ": masses +-20 %") for b in BODIES},
    # the feet's COM is not moved (moving it makes contact feet sink at the settle,
    # docs/realisations.md section 5)
    **{f"com_scale.{b}": Prior(1.0, 0.2, "", _MC + ": COM heights +-20 %") for b in BODIES[1:]},
    "inertia_scale.trunk": Prior(1.0, 0.3, "", "robot-robust.toml: trunk inertia +-30 %"),
    "spring_scale.soft": Prior(1.0, 0.2, "", _MC + ": spring stiffness +-20 %"),
    "spring_scale.stiff": Prior(1.0, 0.2, "", _MC + ": spring stiffness +-20 %"),
    "servo_speed_scale": Prior(1.0, 0.3, "", _MC + ": servo speed +-30 %"),
    **{f"sensor_offset_deg.{j}": Prior(0.0, 0.5, "deg", _MC + ": sensor bias") for j in JOINTS},
    **{
        f"slack_offset_deg.{j}": Prior(0.0, 1.0, "deg", _MC + ": slack error +-1 deg a servo")
        for j in JOINTS
    },
}

#: The earlier spelling of the deviation files' names -> the vocabulary's keys (read only).
EARLIER_NAMES: dict[str, str] = {
    **{f"{k}_{b}": f"{k}.{b}" for k in ("mass_scale", "com_scale") for b in BODIES},
    "trunk_inertia_scale": "inertia_scale.trunk",
    "soft_scale": "spring_scale.soft",
    "stiff_scale": "spring_scale.stiff",
    **{f"{k}_{j}": f"{k}.{j}" for k in ("sensor_offset_deg", "slack_offset_deg") for j in JOINTS},
}


def canonical(name: str) -> str:
    """A deviation's name in the vocabulary's spelling (an earlier name translated).

    Parameters
    ----------
    name : str
        A key of :mod:`biobalance.sim.unknowns`, or one of :data:`EARLIER_NAMES`.

    Returns
    -------
    str
    """
    return EARLIER_NAMES.get(name, name)


def draw(seed: int, n_servos: int, only: tuple[str, ...] | None = None) -> Deviation:
    """Hidden deviations, uniform within :data:`PRIORS` (a stand-in for an unknown robot).

    Parameters
    ----------
    seed : int
        The generator's seed.
    n_servos : int
        Servos in the hardware file (one slack error each, +-1 deg).
    only : tuple of str, optional
        Draw only these names (and ``slack_error_deg`` if named); the rest stay nominal.
        None: all of them. Per-joint ``slack_offset_deg.*`` are never drawn (the per-servo
        errors are the truth; :func:`equivalent_slack_offsets` gives their joint offsets).

    Returns
    -------
    Deviation
    """
    rng = np.random.default_rng(seed)
    names = [n for n in PRIORS if not n.startswith("slack_offset")]
    values = {}
    for n in names:
        pr = PRIORS[n]
        v = float(rng.uniform(pr.nominal - pr.half_range, pr.nominal + pr.half_range))
        if only is None or n in only:
            values[n] = v
    slack = tuple(float(e) for e in rng.uniform(-1.0, 1.0, n_servos))
    if only is not None and "slack_error_deg" not in only:
        slack = ()
    return Deviation(values, slack)


def equivalent_slack_offsets(hw: HardwareConfig, dev: Deviation) -> dict[str, float]:
    """The per-joint slack offsets eps_j that act like a deviation's slack errors.

    Parameters
    ----------
    hw : HardwareConfig
        Gives each servo's joint and side.
    dev : Deviation
        Its ``slack_error_deg`` and ``slack_offset_deg_*``.

    Returns
    -------
    dict of str to float
        ``slack_offset_deg.<joint>`` = its own value + mean of s_i e_i over the joint [deg].
    """
    out = {}
    for j in JOINTS:
        idx = [i for i, s in enumerate(hw.servos) if s.joint == j]
        signs = [1.0 if hw.servos[i].side == "pos" else -1.0 for i in idx]
        e = [dev.slack_error_deg[i] for i in idx] if dev.slack_error_deg else [0.0] * len(idx)
        extra = float(np.mean([s * x for s, x in zip(signs, e, strict=True)])) if idx else 0.0
        out[f"slack_offset_deg.{j}"] = dev.get(f"slack_offset_deg.{j}") + extra
    return out


def deviation_toml(values: dict[str, float], header: str = "") -> str:
    """A deviation file's text.

    Parameters
    ----------
    values : dict of str to float
        :data:`PRIORS` names and values.
    header : str
        Comment lines to put first (each without its ``#``).

    Returns
    -------
    str
        TOML with a ``[deviation]`` table.
    """
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    lines.append("[deviation]")
    for k, v in values.items():
        lines.append(f"{k} = {v:.6g}")
    return "\n".join(lines) + "\n"


def read_deviation(path: Path) -> Deviation:
    """Read a deviation file (TOML ``[deviation]``, or the JSON ``emulate --truth`` writes).

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    Deviation

    Raises
    ------
    InputError
        Unreadable, unknown names, a value that is not a finite number in its physical
        range (:func:`biobalance.sim.unknowns.value_problem`; a bool is not a number).

    Notes
    -----
    TOML's dotted keys (``mass_scale.trunk = 0.9``) are tables; both they and flat dotted
    names (the JSON's) are read as the vocabulary's keys, and the earlier names
    (:data:`EARLIER_NAMES`) as theirs.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read a deviation file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")  # TOML and JSON are UTF-8, whatever the locale
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: deviation file is not UTF-8 text (byte {raw[exc.start]:#04x} at offset "
            f"{exc.start})"
        ) from None
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, RecursionError) as exc:
        raise InputError(f"{path}: cannot read a deviation file ({exc})") from None
    table = data.get("deviation") if isinstance(data, dict) else None  # JSON may be a list
    if not isinstance(table, dict):
        raise InputError(f"{path}: no [deviation] table")
    slack = table.get(SLACK_KEY, [])
    flat: dict[str, object] = {}
    for k, v in table.items():
        if isinstance(v, dict):  # a TOML dotted key: mass_scale.trunk, slack_error_deg.<servo>
            flat.update({f"{k}.{sub}": x for sub, x in v.items()})
        elif k != SLACK_KEY or not isinstance(v, list):
            flat[k] = v
    values = {}
    for k, v in flat.items():
        key = canonical(k)
        if kind_of(key) is None:
            raise InputError(f"{path}: 'deviation.{k}': unknown parameter")
        problem = value_problem(key, v)  # a finite number in its physical range, no bool
        if problem is not None:  # the name as the file spells it, and as the key it reads as
            said = f"'deviation.{k}'" + ("" if key == k else f" ({key})")
            raise InputError(f"{path}: {said}: {problem}")
        values[key] = float(v)
    if isinstance(slack, dict):
        slack = []
    if not isinstance(slack, list):
        raise InputError(f"{path}: 'deviation.slack_error_deg': must be a list of numbers")
    for i, e in enumerate(slack):
        problem = value_problem(SLACK_KEY, e)
        if problem is not None:
            raise InputError(f"{path}: 'deviation.slack_error_deg[{i}]': {problem}")
    return Deviation(values, tuple(float(e) for e in slack))


def load_physical(path: Path, hw: HardwareConfig, where: str = "physical") -> Deviation:
    """Read a deviation file and check it against the hardware file (the one reader of
    ``emulate``, ``simulate``, ``sweep`` and ``tune``).

    Parameters
    ----------
    path : Path
        The file (:func:`~biobalance.experiments.identify.deviation.read_deviation`: TOML
        ``[deviation]`` or ``emulate --truth``'s JSON).
    hw : HardwareConfig
        The hardware file (its servo count must match a per-servo ``slack_error_deg``).
    where : str
        Where the file was named (a spec file, "tune", "--physical"), for messages.

    Returns
    -------
    Deviation

    Raises
    ------
    InputError
        One line naming the file and the key: missing, unreadable, unknown names, values
        outside their physical range (:func:`~biobalance.sim.unknowns.value_problem`; with the
        hardware file, a slack outside its servo's travel or a potentiometer's zero off its
        rails: :func:`~biobalance.sim.unknowns.physical_hardware`), the wrong number of slack
        errors.
    """
    if not path.is_file():
        raise InputError(f"{where}: 'physical': no such file {path}")
    dev = read_deviation(path)  # its errors name the file
    bad = [n for n, v in dev.values.items() if nominal(n) == 1.0 and not v > 0]
    if bad:
        raise InputError(f"{path}: 'deviation.{bad[0]}': a scale must be > 0")
    try:
        physical_hardware(hw, dev)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return dev


def with_sensor_offsets(p: Params, dev: Deviation) -> Params:
    """The parameters with a deviation's sensor offsets as sensor biases.

    The twin's controller reads the angles through the *believed* potentiometers
    (``ServoTwinPlant.digitise``), so a real potentiometer that reads q + b (the deviation's
    ``sensor_offset_deg.<joint>``, as :func:`physical_hardware` puts it into the counts) is a
    sensor bias b before the rounding: the same counts.

    Parameters
    ----------
    p : Params
        The run's parameters.
    dev : Deviation
        The robot's deviation.

    Returns
    -------
    Params
        ``p`` with ``disturbances.sensor_bias_deg`` + the offsets [deg] (``p`` itself where
        every offset is 0).
    """
    offsets = dev.sensor_offsets()
    if not any(offsets):
        return p
    bias = [b + o for b, o in zip(p.disturbances.sensor_bias_deg, offsets, strict=True)]
    return p.with_updates({"disturbances.sensor_bias_deg": bias})
