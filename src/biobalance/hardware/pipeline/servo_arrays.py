"""Each servo's constants as arrays (``cfg.servos`` order), for vectorised pipeline stages.

:class:`ServoArrays` gathers, per servo, its joint and model muscle (SPEC 2 order), side,
the number of motors on that joint side, moment arm, horn radius, taut angle and pulse
mapping, read once from a hardware description (cached per description object). The chains
(:mod:`~biobalance.hardware.pipeline.torque`,
:mod:`~biobalance.hardware.pipeline.realisation`), the compiled step, the twin and the
identification kernel all read it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biobalance.config.params import MUSCLES
from biobalance.hardware.config import JOINTS, HardwareConfig, moment_arm, servos_on, taut_angle_deg

__all__ = [
    "ServoArrays",
]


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
