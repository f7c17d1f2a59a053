"""The stiffness budget: do the springs hold the robot up, or must the controller? (SPEC 7)

Per joint j, at the rest posture (q = 0) with the controller's output at zero:

- **passive stiffness** k_j [N m/rad]: the springs' joint stiffness, as the twin's springs act
  (``pipeline.spring_tension``, ``pipeline.joint_torques``). A wire of servo i on j stretches
  by x_i(q) = x_i0 - s_i a_j q (s_i = +1 "pos", -1 "neg"; a_j the effective moment arm,
  attach distance x sin(wire angle)) and pulls with the bilinear spring F(x) of
  :mod:`biobalance.hardware.spring`; the joint's torque is sum_i s_i a_j F(x_i(q)), so

      k_j = -d tau_j / dq = sum_i a_j^2 F'(x_i0)

  over both sides and both legs. The rest stretch x_i0 is what the realisation winds at a
  zero command: ``travel + pretension`` for ``"equilibrium"`` (every wire wound that far past
  just taut: into the stiff spring for pretension > 0), 0 for ``"torque"`` (every servo at its
  taut angle); ``safety.start_stretch_m``, where a run's bumpless start winds. Where x_i0 sits
  on a corner of F (just taut, or the soft spring just bottomed out) F' is the mean of its two
  one-sided slopes: the limit of the central difference (tau(-h) - tau(+h)) / 2h, and, as
  both sides of a joint are wound alike, the stiffness the joint has on either side of q = 0.
  A wire whose rest tension reaches its servo's stall force adds nothing (the servo is
  back-driven; ``stall_force_N``).
- **toppling stiffness** g_j = m_j g h_j [N m/rad]: gravity's negative stiffness about joint
  j at upright, m_j the mass the joint carries (every body above it) and h_j the height of
  their centre of mass above the joint's axis; the ankle's is the whole moving body's. It is
  the diagonal of gravity's stiffness matrix at q = 0 (the tests check it against MuJoCo's
  gravity torques).
- **ratio** k_j / g_j: above 1 the springs alone hold that joint up; below 1 it falls unless
  the controller keeps it up. People's intrinsic ankle stiffness is below 1: 0.91 +- 0.23
  (Loram & Lakie 2002, J Physiol 545:1041).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.hardware import spring
from biobalance.hardware.config import JOINTS, HardwareConfig, moment_arm
from biobalance.hardware.safety import start_stretch_m

if TYPE_CHECKING:
    from biobalance.config.robot import Robot

__all__ = [
    "StiffnessBudget",
    "budget_lines",
    "passive_stiffness",
    "stiffness_budget",
    "toppling_stiffness",
    "verdict",
]


def _slope(x: float, soft: float, stiff: float, travel: float) -> float:
    """F'(x) of the bilinear spring, the mean of its one-sided slopes on a corner [N/m]."""
    left = float(spring.stiffness(math.nextafter(x, -math.inf), soft, stiff, travel))
    right = float(spring.stiffness(math.nextafter(x, math.inf), soft, stiff, travel))
    return 0.5 * (left + right)


def passive_stiffness(
    cfg: HardwareConfig,
    realisation: str | None = None,
    stall_force_N: float | None = None,
) -> dict[str, float]:
    """The springs' joint stiffness at q = 0 with a zero command, per joint [N m/rad].

    Parameters
    ----------
    cfg : HardwareConfig
        The hardware description.
    realisation : {"torque", "equilibrium"}, optional
        The realisation (None: the file's).
    stall_force_N : float, optional
        The tension at which a servo is back-driven [N]; a wire at or above it at rest adds
        no stiffness (None: no limit).

    Returns
    -------
    dict
        ``{joint: k_j}``, sum over the joint's wires of a_j^2 F'(x_0) (module docstring).
    """
    sp = cfg.spring
    x0 = start_stretch_m(cfg, realisation or cfg.control.realisation)
    slope = _slope(x0, sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m)
    tension = float(spring.force(x0, sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m))
    if stall_force_N is not None and tension >= stall_force_N:
        slope = 0.0
    out = {}
    for j in JOINTS:
        n = sum(1 for s in cfg.servos if s.joint == j)
        out[j] = n * moment_arm(cfg, j) ** 2 * slope
    return out


def toppling_stiffness(robot: Robot) -> dict[str, float]:
    """Gravity's toppling stiffness m g h about each joint at upright [N m/rad].

    Parameters
    ----------
    robot : Robot
        The robot file, compiled (its MuJoCo model at ``qpos0``, upright).

    Returns
    -------
    dict
        ``{joint: m_j g h_j}``: the mass of the subtree the joint carries times gravity times
        its centre of mass's height above the joint's axis.
    """
    import mujoco

    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = float(np.linalg.norm(model.opt.gravity))
    out = {}
    for j in JOINTS:
        jid = model.joint(j).id
        body = int(model.jnt_bodyid[jid])
        mass = float(model.body_subtreemass[body])
        height = float(data.subtree_com[body][2] - data.xanchor[jid][2])
        out[j] = mass * g * height
    return out


@dataclass(frozen=True)
class StiffnessBudget:
    """Per joint, the springs' passive stiffness, gravity's toppling stiffness, their ratio.

    Attributes
    ----------
    realisation : str
        The realisation the rest stretch is the one of.
    rest_stretch_m : float
        Every wire's stretch at rest [m]: at a zero command, where a run starts
        (:func:`biobalance.hardware.safety.start_stretch_m`).
    passive_N_m_per_rad, toppling_N_m_per_rad : dict
        ``{joint: value}`` [N m/rad].
    """

    realisation: str
    rest_stretch_m: float
    passive_N_m_per_rad: dict[str, float]  # noqa: N815 (unit in the name)
    toppling_N_m_per_rad: dict[str, float]  # noqa: N815

    @property
    def ratio(self) -> dict[str, float]:
        """passive / toppling per joint (inf where the toppling stiffness is <= 0)."""
        out = {}
        for j in JOINTS:
            g = self.toppling_N_m_per_rad[j]
            out[j] = self.passive_N_m_per_rad[j] / g if g > 0 else math.inf
        return out

    @property
    def held_by_springs(self) -> bool:
        """Whether the springs alone out-stiffen gravity at every joint (every ratio > 1)."""
        return all(r > 1.0 for r in self.ratio.values())

    def as_dict(self) -> dict[str, Any]:
        """The budget as plain values (``summary.json``'s ``stiffness_budget``).

        Returns
        -------
        dict
            ``realisation``, ``rest_stretch_m`` [m], and under ``joints`` per joint
            ``passive_N_m_per_rad``, ``toppling_N_m_per_rad`` and ``ratio`` (None for an
            infinite ratio).
        """
        ratio = self.ratio
        return {
            "realisation": self.realisation,
            "rest_stretch_m": self.rest_stretch_m,
            "joints": {
                j: {
                    "passive_N_m_per_rad": self.passive_N_m_per_rad[j],
                    "toppling_N_m_per_rad": self.toppling_N_m_per_rad[j],
                    "ratio": ratio[j] if math.isfinite(ratio[j]) else None,
                }
                for j in JOINTS
            },
        }


def stiffness_budget(
    cfg: HardwareConfig,
    robot: Robot,
    realisation: str | None = None,
    stall_force_N: float | None = None,
) -> StiffnessBudget:
    """The stiffness budget of a hardware file on a robot (module docstring).

    Parameters
    ----------
    cfg : HardwareConfig
        The hardware description.
    robot : Robot
        The robot file.
    realisation : {"torque", "equilibrium"}, optional
        The realisation (None: the file's).
    stall_force_N : float, optional
        As for :func:`passive_stiffness`.

    Returns
    -------
    StiffnessBudget
    """
    name = realisation or cfg.control.realisation
    return StiffnessBudget(
        realisation=name,
        rest_stretch_m=start_stretch_m(cfg, name),
        passive_N_m_per_rad=passive_stiffness(cfg, name, stall_force_N),
        toppling_N_m_per_rad=toppling_stiffness(robot),
    )


def budget_lines(budget: Mapping[str, Any]) -> list[str]:
    """A budget as a Markdown table and one sentence computed from it.

    Parameters
    ----------
    budget : mapping
        :meth:`StiffnessBudget.as_dict`, as computed or as read back from a run's record
        (``joints``: per joint ``passive_N_m_per_rad``, ``toppling_N_m_per_rad`` and
        ``ratio``, None for an infinite one).

    Returns
    -------
    list of str
        Lines (no trailing blank).
    """
    joints = budget["joints"]
    ratio = {j: math.inf if b["ratio"] is None else b["ratio"] for j, b in joints.items()}
    lines = [
        "| joint | springs' passive stiffness [N m/rad] | gravity's toppling stiffness m g h "
        "[N m/rad] | ratio |",
        "|---|---:|---:|---:|",
    ]
    for j, b in joints.items():
        lines.append(
            f"| {j} | {b['passive_N_m_per_rad']:.3g} | "
            f"{b['toppling_N_m_per_rad']:.3g} | {ratio[j]:.3g} |"
        )
    lines += ["", verdict(ratio["ankle"])]
    return lines


def verdict(ankle_ratio: float) -> str:
    """One sentence on what an ankle stiffness ratio means, computed from it.

    Parameters
    ----------
    ankle_ratio : float
        The ankle's passive / toppling stiffness.

    Returns
    -------
    str
        Held by the springs (ratio > 1) or left to the controller (ratio <= 1).
    """
    if ankle_ratio > 1.0:
        return (
            f"The ankle's springs are {ankle_ratio:.2f} times as stiff as gravity's toppling: "
            "they hold the robot up by themselves, with no control at all (held by the "
            "springs)."
        )
    return (
        f"The ankle's springs give {ankle_ratio:.2f} of gravity's toppling stiffness: without "
        "the controller the robot falls; standing is the controller's work."
    )
