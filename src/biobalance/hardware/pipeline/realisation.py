"""How the controller's output becomes servo angles: the realisations, and the equilibrium one.

:data:`REALISATIONS` are the hardware file's choices: ``"torque"`` (the paper's Fig. 5,
:mod:`~biobalance.hardware.pipeline.torque`) and ``"equilibrium"``, where the filtered
stretch command s_f (Eq. 5) sets each spring's rest length (:func:`equilibrium_pulses`; the
derivation is in :mod:`biobalance.hardware.pipeline`'s docstring). :func:`command_pulses` is
the one call the twin and the robot share to pick between them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from biobalance.hardware.config import REALISATIONS, ControlConfig, HardwareConfig
from biobalance.hardware.pipeline.pulses import equilibrium_pulses as equilibrium_kernel
from biobalance.hardware.pipeline.pulses import equilibrium_windings
from biobalance.hardware.pipeline.servo_arrays import ServoArrays, spring_row
from biobalance.hardware.pipeline.torque import servo_pulses

__all__ = [
    "PRETENSION_M",
    "REALISATIONS",
    "check_realisation",
    "command_pulses",
    "equilibrium_contraction",
    "equilibrium_pulses",
]


# The realisations (hardware.config.REALISATIONS, the device's vocabulary) and the equilibrium
# realisation's default pretension are the hardware file's ([control],
# hardware.config.ControlConfig, where the estimate is reasoned): one definition, read here.
PRETENSION_M: float = ControlConfig.model_fields["pretension_m"].default


def check_realisation(name: str, where: str = "realisation") -> str:
    """A realisation key, validated.

    Parameters
    ----------
    name : str
        One of :data:`REALISATIONS`.
    where : str
        What to name in the error (the key's place).

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    InputError
        For an unknown key.
    """
    if name not in REALISATIONS:
        from biobalance.config.errors import InputError

        raise InputError(
            f"{where}: unknown realisation {name!r} (one of: {', '.join(REALISATIONS)})"
        )
    return name


def equilibrium_contraction(
    cfg: HardwareConfig,
    stretch_filt: ArrayLike,
    moment_arms: ArrayLike,
    pretension_m: float = PRETENSION_M,
) -> np.ndarray:
    """Each servo's wound contraction c_i [m] (>= 0) of the equilibrium realisation.

    Parameters
    ----------
    cfg : HardwareConfig
        The description.
    stretch_filt : array_like, shape (6,)
        The controller's s_f [m], muscle order of SPEC 2.
    moment_arms : array_like, shape (6, 3)
        The muscle model's R [m] that s_f was made with.
    pretension_m : float
        Extra winding into the stiff spring at rest [m] (:data:`PRETENSION_M`).

    Returns
    -------
    numpy.ndarray
        ``max(travel + pretension + a_j s_f / |R|, 0)`` per servo [m], ``cfg.servos`` order
        (``pulses.equilibrium_windings``, the loop's own kernel).
    """
    return _equilibrium(equilibrium_windings, cfg, stretch_filt, moment_arms, pretension_m)


def _equilibrium(
    kernel,
    cfg: HardwareConfig,
    stretch_filt: ArrayLike,
    moment_arms: ArrayLike,
    pretension_m: float,
) -> np.ndarray:
    """``kernel`` (a :mod:`~biobalance.hardware.pipeline.pulses` function of the equilibrium
    realisation) on the file's servos, its inputs checked: one value per servo."""
    a = ServoArrays.of(cfg)
    s_f = np.asarray(stretch_filt, dtype=float)
    r_m = np.asarray(moment_arms, dtype=float)
    if s_f.shape != (6,) or r_m.shape != (6, 3) or not np.all(np.isfinite(s_f)):
        raise ValueError("equilibrium: need s_f (6,) finite and R (6, 3)")
    out = np.empty(a.joint_index.size)
    kernel(a.pipeline_table, spring_row(cfg, pretension_m), s_f, r_m, out)
    return out


def equilibrium_pulses(
    cfg: HardwareConfig,
    stretch_filt: ArrayLike,
    moment_arms: ArrayLike,
    pretension_m: float = PRETENSION_M,
) -> np.ndarray:
    """Equilibrium-point realisation: filtered muscle commands s_f [m] -> clamped pulses [us].

    :func:`~biobalance.hardware.pipeline.pulses.equilibrium_pulses` (what the compiled twin
    and the runner's step call too) on the file's servos.

    Parameters
    ----------
    cfg, stretch_filt, moment_arms, pretension_m
        As for :func:`equilibrium_contraction`.

    Returns
    -------
    numpy.ndarray
        One pulse per servo [us], ``cfg.servos`` order.
    """
    return _equilibrium(equilibrium_kernel, cfg, stretch_filt, moment_arms, pretension_m)


def command_pulses(
    cfg: HardwareConfig,
    realisation: str,
    sig: Any,
    moment_arms: ArrayLike,
    q: ArrayLike | None = None,
    pretension_m: float = PRETENSION_M,
) -> np.ndarray:
    """The pulses for one controller sample, by realisation: the one call twin and robot share.

    Parameters
    ----------
    cfg : HardwareConfig
        The description.
    realisation : {"torque", "equilibrium"}
        :data:`REALISATIONS`.
    sig : Signals
        The controller's sample: ``tau`` [N m] (torque) or ``stretch_filt`` [m] (equilibrium).
    moment_arms : array_like, shape (6, 3)
        The muscle model's R [m] (equilibrium only).
    q : array_like, optional
        Joint angles [rad] for the torque realisation's joint-angle correction.
    pretension_m : float
        Equilibrium only: winding into the stiff spring at rest [m].

    Returns
    -------
    numpy.ndarray
        One pulse per servo [us], ``cfg.servos`` order.
    """
    if realisation == "equilibrium":
        return equilibrium_pulses(cfg, sig.stretch_filt, moment_arms, pretension_m)
    return servo_pulses(cfg, sig.tau, q)
