"""Each servo's constants as arrays (``cfg.servos`` order), and as the servo table.

:class:`ServoArrays` gathers, per servo, its joint and model muscle (SPEC 2 order), side,
the number of motors on that joint side, moment arm, horn radius, taut angle and pulse
mapping, read once from a hardware description (cached per description object).

The numba stages (:mod:`~biobalance.hardware.pipeline.pulses`,
:mod:`~biobalance.hardware.actuators`) read the same constants as one float table, a row per
servo and a column per constant (:data:`C_JOINT` ... :data:`C_STALL`), made by
:meth:`ServoArrays.table`, with :func:`spring_row` for the springs: plain arrays, so that the
Python classes, the compiled twin, the runner's step and the identification replay pass the
same numbers to the same functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from biobalance.config.params import MUSCLES
from biobalance.hardware.config import JOINTS, HardwareConfig, moment_arm, servos_on, taut_angle_deg

__all__ = [
    "C_ARM",
    "C_DIRECTION",
    "C_HORN",
    "C_JOINT",
    "C_MAX",
    "C_MIN",
    "C_MUSCLE",
    "C_NEUTRAL",
    "C_N_MOTORS",
    "C_ORIGIN",
    "C_SIDE",
    "C_STALL",
    "C_STEP",
    "C_TAUT",
    "C_US_PER_DEG",
    "ServoArrays",
    "spring_row",
]

# Columns of the servo table (ServoArrays.table): joint index, model muscle index, side sign,
# motors on the joint side, moment arm [m], horn radius [m], taut angle [deg], neutral [us],
# us per deg, direction, pulse limits [us], the protocol grid's step and origin [us], the
# stall force [N].
(
    C_JOINT,
    C_MUSCLE,
    C_SIDE,
    C_N_MOTORS,
    C_ARM,
    C_HORN,
    C_TAUT,
    C_NEUTRAL,
    C_US_PER_DEG,
    C_DIRECTION,
    C_MIN,
    C_MAX,
    C_STEP,
    C_ORIGIN,
    C_STALL,
) = range(15)
_N_COLUMNS = 15


# --- per-servo constants as arrays ----------------------------------------------------------


@dataclass(frozen=True)
class ServoArrays:
    """Each servo's constants, in ``cfg.servos`` order, for vectorised stages."""

    joint_index: np.ndarray  # 0 ankle, 1 knee, 2 hip
    muscle_index: np.ndarray  # the model muscle "<joint>_<side>" (SPEC 2 order)
    side_sign: np.ndarray  # +1 pos, -1 neg
    n_motors: np.ndarray  # servos on this servo's joint side (both legs)
    moment_arm_m: np.ndarray
    horn_radius_m: np.ndarray
    taut_angle_deg: np.ndarray
    neutral_us: np.ndarray
    us_per_deg: np.ndarray
    direction: np.ndarray
    min_us: np.ndarray
    max_us: np.ndarray

    @cached_property
    def pipeline_table(self) -> np.ndarray:
        """:meth:`table` with no stall force and no grid: what the pulse stages read (cached).

        Returns
        -------
        numpy.ndarray, shape (n_servos, 15)
            Read only: it is shared by every caller of this description.
        """
        c = self.table()
        c.flags.writeable = False
        return c

    def table(
        self,
        stall_force_N: ArrayLike = math.inf,
        step_us: ArrayLike = 0.0,
        origin_us: ArrayLike = 0.0,
    ) -> np.ndarray:
        """The constants as the numba stages' servo table, one row per servo.

        Parameters
        ----------
        stall_force_N : array_like, optional
            Tension at which each servo is back-driven [N] (default: none).
        step_us, origin_us : array_like, optional
            Each servo's protocol grid (``boards.pulse_resolution``) [us]; only the grid
            rounding reads them.

        Returns
        -------
        numpy.ndarray, shape (n_servos, 15)
            Columns :data:`C_JOINT` ... :data:`C_STALL`.
        """
        c = np.zeros((self.joint_index.size, _N_COLUMNS))
        c[:, C_JOINT] = self.joint_index
        c[:, C_MUSCLE] = self.muscle_index
        c[:, C_SIDE] = self.side_sign
        c[:, C_N_MOTORS] = self.n_motors
        c[:, C_ARM] = self.moment_arm_m
        c[:, C_HORN] = self.horn_radius_m
        c[:, C_TAUT] = self.taut_angle_deg
        c[:, C_NEUTRAL] = self.neutral_us
        c[:, C_US_PER_DEG] = self.us_per_deg
        c[:, C_DIRECTION] = self.direction
        c[:, C_MIN] = self.min_us
        c[:, C_MAX] = self.max_us
        c[:, C_STEP] = step_us
        c[:, C_ORIGIN] = origin_us
        c[:, C_STALL] = stall_force_N
        return c

    @classmethod
    def of(cls, cfg: HardwareConfig) -> ServoArrays:
        """The arrays for a hardware description (cached per description object).

        Parameters
        ----------
        cfg : HardwareConfig
            The description.

        Returns
        -------
        ServoArrays
            One entry per servo, ``cfg.servos`` order.
        """
        key = id(cfg)
        hit = _CACHE.get(key)
        if hit is not None and hit[0] is cfg:
            return hit[1]
        arms = {j: moment_arm(cfg, j) for j in JOINTS}
        counts = {(j, s): len(servos_on(cfg, j, s)) for j in JOINTS for s in ("pos", "neg")}
        ss = cfg.servos
        out = cls(
            joint_index=np.array([JOINTS.index(s.joint) for s in ss]),
            muscle_index=np.array([MUSCLES.index(f"{s.joint}_{s.side}") for s in ss]),
            side_sign=np.array([1.0 if s.side == "pos" else -1.0 for s in ss]),
            n_motors=np.array([float(counts[(s.joint, s.side)]) for s in ss]),
            moment_arm_m=np.array([arms[s.joint] for s in ss]),
            horn_radius_m=np.array([s.horn_radius_m for s in ss]),
            taut_angle_deg=np.array([taut_angle_deg(cfg, s) for s in ss]),
            neutral_us=np.array([s.neutral_us for s in ss]),
            us_per_deg=np.array([s.us_per_deg for s in ss]),
            direction=np.array([float(s.direction) for s in ss]),
            min_us=np.array([s.min_us for s in ss]),
            max_us=np.array([s.max_us for s in ss]),
        )
        if len(_CACHE) >= 16:
            _CACHE.clear()
        _CACHE[key] = (cfg, out)
        return out


_CACHE: dict[int, tuple[HardwareConfig, ServoArrays]] = {}


def spring_row(cfg: HardwareConfig, pretension_m: float | None = None) -> np.ndarray:
    """The springs' constants for the numba stages.

    Parameters
    ----------
    cfg : HardwareConfig
        The description (one spring model for every wire, ``[spring]``).
    pretension_m : float, optional
        The equilibrium realisation's winding into the stiff spring [m]; default the file's
        ``[control] pretension_m``.

    Returns
    -------
    numpy.ndarray, shape (4,)
        Soft and stiff spring [N/m], the soft spring's travel [m], the pretension [m].
    """
    sp = cfg.spring
    pre = cfg.control.pretension_m if pretension_m is None else pretension_m
    return np.array([sp.soft_N_per_m, sp.stiff_N_per_m, sp.soft_travel_m, pre])
