"""How a physical robot differs from its model: the hidden deviations of ``emulate --perturb``
and what ``biobalance identify`` fits.

A :class:`Deviation` is a set of named scalars (scales of masses, centre-of-mass heights,
trunk inertia, springs and servo speed; offsets of sensors and slack angles) plus, optionally,
one slack-angle error per servo. :data:`PRIORS` gives each scalar's nominal value and its prior
range: the Monte Carlo ranges of the realisations study
(``studies/realisations.py``, ``robust_cases``; masses and COM heights +-20 %, spring stiffnesses
+-20 %, servo speed +-30 %, sensor bias +-0.5 deg, slack miscalibration +-1 deg) and trunk
inertia +-30 % (``examples/sweeps/robot-robust.toml``).

Per-joint slack offsets. In the stiff spring, a wire's tension is linear in its contraction, so
a joint's torque depends on its servos' slack errors e_i only through sum_i s_i e_i (s_i = +1
for a ``pos`` servo, -1 for ``neg``; equal servo counts per side). The identifiable quantity
is therefore the joint's *slack offset* eps_j = mean over the joint's servos of s_i e_i [deg];
applying eps_j means e_i = s_i eps_j (:func:`physical_hardware`). eps_j > 0 loosens the pos
wires and tightens the neg ones: the joint's spring equilibrium moves negative.

The deviation file (TOML, ``[deviation]`` table of these names; ``slack_error_deg`` a list,
one per servo) is what ``emulate --physical`` reads and what ``identify`` writes.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, Params
from biobalance.hardware.config import HardwareConfig

__all__ = [
    "BODIES",
    "PRIORS",
    "Deviation",
    "Prior",
    "apply_to_model",
    "deviation_toml",
    "draw",
    "equivalent_slack_offsets",
    "load_physical",
    "physical_hardware",
    "read_deviation",
    "with_sensor_offsets",
]

#: The robot file's bodies a mass or COM scale applies to (``data/robot.xml``).
BODIES = ("feet", "shanks", "thighs", "trunk")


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
    **{f"mass_scale_{b}": Prior(1.0, 0.2, "", _MC + ": masses +-20 %") for b in BODIES},
    # the feet's COM is not moved (moving it makes contact feet sink at the settle,
    # docs/realisations.md section 5)
    **{f"com_scale_{b}": Prior(1.0, 0.2, "", _MC + ": COM heights +-20 %") for b in BODIES[1:]},
    "trunk_inertia_scale": Prior(1.0, 0.3, "", "robot-robust.toml: trunk inertia +-30 %"),
    "soft_scale": Prior(1.0, 0.2, "", _MC + ": spring stiffness +-20 %"),
    "stiff_scale": Prior(1.0, 0.2, "", _MC + ": spring stiffness +-20 %"),
    "servo_speed_scale": Prior(1.0, 0.3, "", _MC + ": servo speed +-30 %"),
    **{f"sensor_offset_deg_{j}": Prior(0.0, 0.5, "deg", _MC + ": sensor bias") for j in JOINTS},
    **{
        f"slack_offset_deg_{j}": Prior(0.0, 1.0, "deg", _MC + ": slack error +-1 deg a servo")
        for j in JOINTS
    },
}


@dataclass
class Deviation:
    """Named deviations (``PRIORS`` names; missing ones are nominal) and per-servo slack errors.

    Attributes
    ----------
    values : dict of str to float
        Scales [-] and offsets [deg] by name.
    slack_error_deg : tuple of float
        Per servo (hardware file order): real slack angle minus believed [deg]; empty: none.
    """

    values: dict[str, float] = field(default_factory=dict)
    slack_error_deg: tuple[float, ...] = ()

    def get(self, name: str) -> float:
        """The value of ``name`` (nominal if unset).

        Parameters
        ----------
        name : str
            A :data:`PRIORS` name.

        Returns
        -------
        float
            Scale [-] or offset [deg].
        """
        return float(self.values.get(name, PRIORS[name].nominal))

    def with_values(self, updates: dict[str, float]) -> Deviation:
        """A copy with some named values replaced.

        Parameters
        ----------
        updates : dict of str to float
            New values by name.

        Returns
        -------
        Deviation
        """
        return Deviation({**self.values, **updates}, self.slack_error_deg)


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
        None: all of them. Per-joint ``slack_offset_deg_*`` are never drawn (the per-servo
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
        ``slack_offset_deg_<joint>`` = its own value + mean of s_i e_i over the joint [deg].
    """
    out = {}
    for j in JOINTS:
        idx = [i for i, s in enumerate(hw.servos) if s.joint == j]
        signs = [1.0 if hw.servos[i].side == "pos" else -1.0 for i in idx]
        e = [dev.slack_error_deg[i] for i in idx] if dev.slack_error_deg else [0.0] * len(idx)
        extra = float(np.mean([s * x for s, x in zip(signs, e, strict=True)])) if idx else 0.0
        out[f"slack_offset_deg_{j}"] = dev.get(f"slack_offset_deg_{j}") + extra
    return out


def physical_hardware(hw: HardwareConfig, dev: Deviation) -> HardwareConfig:
    """The hardware the deviated robot really has (its springs, servos, potentiometers).

    Parameters
    ----------
    hw : HardwareConfig
        What the pipeline believes (the hardware file).
    dev : Deviation
        Spring and servo-speed scales, slack errors and offsets, sensor offsets.

    Returns
    -------
    HardwareConfig
        A copy: springs scaled, servo speed scaled, each servo's ``slack_angle_deg`` moved by
        its error plus s_i eps_j, each potentiometer's ``counts_at_zero`` moved so that it
        reads the joint angle plus its sensor offset.
    """
    sp, sm = hw.spring, hw.servo_model
    n = len(hw.servos)
    errors = dev.slack_error_deg or (0.0,) * n
    if len(errors) != n:
        raise InputError(f"deviation: {len(errors)} slack errors for {n} servos")
    servos = tuple(
        s.model_copy(
            update={
                "slack_angle_deg": s.slack_angle_deg
                + e
                + (1.0 if s.side == "pos" else -1.0) * dev.get(f"slack_offset_deg_{s.joint}")
            }
        )
        for s, e in zip(hw.servos, errors, strict=True)
    )
    pots = tuple(
        # reads q + b: counts(q) of the real pot = believed counts(q + b)
        p.model_copy(
            update={
                "counts_at_zero": p.counts_at_zero
                + p.sign * dev.get(f"sensor_offset_deg_{p.joint}") / p.deg_per_count
            }
        )
        for p in hw.potentiometers
    )
    return hw.model_copy(
        update={
            "spring": sp.model_copy(
                update={
                    "soft_N_per_m": sp.soft_N_per_m * dev.get("soft_scale"),
                    "stiff_N_per_m": sp.stiff_N_per_m * dev.get("stiff_scale"),
                }
            ),
            "servo_model": sm.model_copy(
                update={"speed_deg_per_s": sm.speed_deg_per_s * dev.get("servo_speed_scale")}
            ),
            "servos": servos,
            "potentiometers": pots,
        }
    )


def apply_to_model(model: mujoco.MjModel, dev: Deviation) -> None:
    """Scale the robot's masses, COM offsets and trunk inertia in place.

    Parameters
    ----------
    model : mujoco.MjModel
        The robot's model (bodies :data:`BODIES`); its inertias scale with the mass (same
        shape), the trunk's also by ``trunk_inertia_scale``.
    dev : Deviation
        The scales.
    """
    for b in BODIES:
        i = model.body(b).id
        ms = dev.get(f"mass_scale_{b}")
        model.body_mass[i] *= ms
        model.body_inertia[i] *= ms * (dev.get("trunk_inertia_scale") if b == "trunk" else 1.0)
        if b != "feet":
            model.body_ipos[i] *= dev.get(f"com_scale_{b}")


def deviation_toml(values: dict[str, float], header: str = "", slack: tuple = ()) -> str:
    """A deviation file's text.

    Parameters
    ----------
    values : dict of str to float
        :data:`PRIORS` names and values.
    header : str
        Comment lines to put first (each without its ``#``).
    slack : tuple of float
        Per-servo slack errors [deg] (omitted when empty).

    Returns
    -------
    str
        TOML with a ``[deviation]`` table.
    """
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    lines.append("[deviation]")
    for k, v in values.items():
        lines.append(f"{k} = {v:.6g}")
    if slack:
        lines.append("slack_error_deg = [" + ", ".join(f"{e:.6g}" for e in slack) + "]")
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
        Unreadable, unknown names, non-finite values.
    """
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read a deviation file ({exc})") from None
    table = data.get("deviation")
    if not isinstance(table, dict):
        raise InputError(f"{path}: no [deviation] table")
    slack = table.get("slack_error_deg", [])
    values = {}
    for k, v in table.items():
        if k == "slack_error_deg":
            continue
        if k not in PRIORS:
            raise InputError(f"{path}: 'deviation.{k}': unknown parameter")
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{path}: 'deviation.{k}': must be a finite number")
        values[k] = float(v)
    if not isinstance(slack, list) or not all(
        isinstance(e, int | float) and math.isfinite(e) for e in slack
    ):
        raise InputError(f"{path}: 'deviation.slack_error_deg': must be a list of numbers")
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
        One line naming the file: missing, unreadable, unknown names, non-finite values,
        the wrong number of slack errors, a scale <= 0.
    """
    if not path.is_file():
        raise InputError(f"{where}: 'physical': no such file {path}")
    dev = read_deviation(path)  # its errors name the file
    bad = [n for n, v in dev.values.items() if PRIORS[n].unit == "" and not v > 0]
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
    ``sensor_offset_deg_<joint>``, as :func:`physical_hardware` puts it into the counts) is a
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
    offsets = [dev.get(f"sensor_offset_deg_{j}") for j in JOINTS]
    if not any(offsets):
        return p
    bias = [b + o for b, o in zip(p.disturbances.sensor_bias_deg, offsets, strict=True)]
    return p.with_updates({"disturbances.sensor_bias_deg": bias})
