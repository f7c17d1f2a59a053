"""The paper's experiment, in one place: its initial conditions, what it reports, its gains.

Every constant cites where the paper (``shared/paper``) or ``shared/SPEC.md`` gives it.
"""

from __future__ import annotations

from biobalance.config.gains import GAIN_SETS

__all__ = [
    "PAPER_FIGURE",
    "PAPER_GAINS",
    "PAPER_ICS_RAD",
    "PAPER_SWAY_DEG",
    "ic_label",
    "ic_updates",
]

PAPER_ICS_RAD = (0.01, -0.01, 0.02, -0.02)  # initial ankle angles [rad] [paper 3.3, SPEC 5]
PAPER_SWAY_DEG = (0.25, 1.0)  # "from about 0.25 degrees to 1 degree and back" [paper 5]
PAPER_FIGURE = {0.01: 10, -0.01: 11, 0.02: 12, -0.02: 13}  # figure per initial angle [paper 4]
# The paper's gain set [paper App. A]: Kp = diag(185, 185, 0), Kd = 0.75 Kp, as
# config.gains.GAIN_SETS["paper"] writes it, named both as a sweep's gain axes and as the
# parameter keys they set.
_KP = GAIN_SETS["paper"]["controller.kp"]
PAPER_GAINS: dict[str, float] = {
    "kp_ankle": _KP[0],
    "kp_knee": _KP[1],
    "kp_hip": _KP[2],
    **{f"controller.kp[{j}]": kp for j, kp in enumerate(_KP)},
    "controller.kd_over_kp": GAIN_SETS["paper"]["controller.kd_over_kp"],
}


def ic_updates(ankle_rad: float) -> dict[str, list[float]]:
    """The paper's initial condition as parameter updates [paper 3.3].

    Parameters
    ----------
    ankle_rad : float
        Initial ankle angle [rad]; knee, hip and all velocities start at zero.

    Returns
    -------
    dict
        ``initial.q_rad`` and ``initial.qd_rad_s`` for
        :meth:`~biobalance.config.params.Params.with_updates`.
    """
    return {"initial.q_rad": [ankle_rad, 0.0, 0.0], "initial.qd_rad_s": [0.0, 0.0, 0.0]}


def ic_label(ic: float) -> str:
    """The folder name of a run.

    Parameters
    ----------
    ic : float
        Initial ankle angle [rad].

    Returns
    -------
    str
        e.g. ``ic_+0.01``.
    """
    return f"ic_{ic:+.2f}"
