"""Where each log column goes in a Rerun recording, and the panels that show them.

:data:`RULES` maps a column's name (``q_ankle``, ``pulse_<servo>``, ``grf_z_N``, ...) to one
explicit entity path and its unit (:func:`entity_path`; anything else goes to
``/other/<column>``, so nothing logged is lost); :func:`blueprint` lays out the panels a
balance researcher watches for the series a log has. ``rerun`` is imported on first use
through :func:`biobalance.config.extras.require`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from types import ModuleType

__all__ = [
    "APPLICATION_ID",
    "RULES",
    "TIMELINE",
    "blueprint",
    "entity_path",
]


APPLICATION_ID = "biobalance"  # Rerun groups recordings (and their blueprint) by application
TIMELINE = "time"  # the one timeline: the log's t [s], as a Rerun duration


# Column name (full match) -> entity path ({0} = the group) and unit. The first match wins;
# anything else goes to /other/<column>, so no logged quantity is lost.
RULES: tuple[tuple[str, str, str], ...] = (
    (r"q_true_(.+)", "angles/true/{0}", "rad"),
    (r"q_(.+)", "angles/measured/{0}", "rad"),
    (r"qd_true_(.+)", "velocities/true/{0}", "rad/s"),
    (r"qd_(.+)", "velocities/measured/{0}", "rad/s"),
    (r"gain_(.+)", "gains/{0}", "1"),
    (r"u_(.+)", "neural_input/{0}", "rad"),
    (r"stretch_cmd_(.+)", "muscles/stretch/command/{0}", "m"),
    (r"stretch_filt_(.+)", "muscles/stretch/filtered/{0}", "m"),
    (r"force_passive_(.+)", "muscles/force/passive/{0}", "N"),
    (r"force_active_(.+)", "muscles/force/active/{0}", "N"),
    (r"tau_springs_(.+)", "torques/springs/{0}", "N m"),
    (r"tau_mean_(.+)", "torques/applied_mean/{0}", "N m"),
    (r"tau_(.+)", "torques/controller/{0}", "N m"),
    (r"pulse_(.+)", "servos/pulse/{0}", "us"),
    (r"servo_angle_(.+)_deg", "servos/angle/{0}", "deg"),
    (r"tension_(.+)_N", "springs/tension/{0}", "N"),
    (r"foot_(x|z)_m", "feet/{0}", "m"),
    (r"foot_(pitch)_rad", "feet/{0}", "rad"),
    (r"foot_(.+)_normal_N", "ground/force/{0}_normal", "N"),
    (r"foot_(.+)_tangential_N", "ground/force/{0}_tangential", "N"),
    (r"foot_(.+)_cop_x_m", "ground/cop/{0}", "m"),
    (r"foot_(.+)_contact", "ground/contact/{0}", "1"),
    (r"grf_(x|z)_N", "ground/force/{0}", "N"),
    (r"grf_cop_(x)_m", "ground/cop/{0}", "m"),
    (r"suspension_(tension)_N", "rig/cable_{0}", "N"),
    (r"push_f(x|z)_N", "disturbances/push/{0}", "N"),
    (r"floor_(accel)_m_s2", "disturbances/floor_{0}", "m/s^2"),
    (r"(period|step)_s", "timing/{0}", "s"),
)
_COMPILED = tuple((re.compile(pattern), path, unit) for pattern, path, unit in RULES)


def _rerun() -> ModuleType:
    from biobalance.config.extras import require

    return require("rerun", "viz", "view")


def entity_path(column: str) -> tuple[str, str]:
    """Where a log column goes in the recording, and its unit.

    Parameters
    ----------
    column : str
        A log column's name (``q_ankle``, ``pulse_ankle_left``, ``grf_z_N``, ...).

    Returns
    -------
    path : str
        The entity path, without the leading slash (:data:`RULES`; ``other/<column>`` when no
        rule matches); its parts are escaped as Rerun needs.
    unit : str
        The column's unit ("1" for dimensionless), shown in the series' name.
    """
    rr = _rerun()
    for pattern, path, unit in _COMPILED:
        m = pattern.fullmatch(column)
        if m:
            parts = path.format(m.group(1)).split("/")
            return "/".join(rr.escape_entity_path_part(p) for p in parts), unit
    return "other/" + rr.escape_entity_path_part(column), ""


def _series(columns: Sequence[str]) -> dict[str, tuple[int, str]]:
    """Entity path -> (column index, unit) for every column but ``t``."""
    out: dict[str, tuple[int, str]] = {}
    for i, c in enumerate(columns):
        if c == "t":
            continue
        path, unit = entity_path(c)
        out[path] = (i, unit)
    return out


def blueprint(columns: Sequence[str], robot: bool = True) -> Any:
    """The panels a balance researcher watches, for the series this log has.

    Parameters
    ----------
    columns : sequence of str
        The log's columns (panels for absent groups are left out).
    robot : bool
        Whether the recording has the 3-D robot (``/robot``).

    Returns
    -------
    rerun.blueprint.Blueprint
        Left: the 3-D view and the ground reaction; right: a grid of time series (joint
        angles, torques, muscle forces, gains and neural input, stretch commands, servo
        pulses, what else the log has).
    """
    rr = _rerun()
    rrb = rr.blueprint
    groups = {p.split("/")[0] for p in _series(columns)}

    def view(origin: str, name: str) -> Any:
        return rrb.TimeSeriesView(origin=origin, name=name)

    left = []
    if robot:
        left.append(rrb.Spatial3DView(origin="/robot", name="Robot (3-D)"))
    if "ground" in groups:
        left.append(view("/ground/force", "Ground reaction force [N]"))
        left.append(view("/ground/cop", "Centre of pressure x [m]"))
    panels = [
        ("angles", "/angles", "Joint angles [rad]"),
        ("torques", "/torques", "Joint torques [N m]"),
        ("muscles", "/muscles/force", "Muscle forces [N]"),
        ("gains", "/gains", "Gain multiplier G (Eq. 4)"),
        ("neural_input", "/neural_input", "Neural input u [rad]"),
        ("muscles", "/muscles/stretch", "Stretch commands [m]"),
        ("velocities", "/velocities", "Joint velocities [rad/s]"),
        ("servos", "/servos/pulse", "Servo pulses [us]"),
        ("servos", "/servos/angle", "Servo horn angles [deg]"),
        ("springs", "/springs", "Spring tensions [N]"),
        ("feet", "/feet", "Foot pose [m, rad]"),
        ("rig", "/rig", "Rig cable [N]"),
        ("disturbances", "/disturbances", "Disturbances"),
        ("timing", "/timing", "Loop timing [s]"),
        ("other", "/other", "Other columns"),
    ]
    paths = ["/" + p for p in _series(columns)]
    right = [
        view(origin, name)
        for group, origin, name in panels
        if group in groups and any(p.startswith(origin + "/") for p in paths)
    ]
    body = rrb.Horizontal(rrb.Vertical(*left), rrb.Grid(*right), column_shares=[2, 3])
    return rrb.Blueprint(body, collapse_panels=True)


def _static_series(rec: Any, columns: Sequence[str]) -> None:
    """Each series' name (joint or muscle, and unit), logged once."""
    rr = _rerun()
    for path, (_i, unit) in _series(columns).items():
        label = path.rsplit("/", 1)[-1] + (f" [{unit}]" if unit and unit != "1" else "")
        rec.log(path, rr.SeriesLines(names=label), static=True)
    if "force_passive_hip_pos" in columns and "force_active_hip_pos" in columns:
        for m in _muscles(columns):
            rec.log(f"muscles/force/total/{m}", rr.SeriesLines(names=f"{m} [N]"), static=True)


def _muscles(columns: Sequence[str]) -> list[str]:
    return [c.removeprefix("force_passive_") for c in columns if c.startswith("force_passive_")]
