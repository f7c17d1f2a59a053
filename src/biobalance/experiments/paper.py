"""The paper's experiment, in one place: its initial conditions, what it reports, its gains.

Every constant cites where the paper (``shared/paper``) or ``shared/SPEC.md`` gives it.
"""

from __future__ import annotations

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
# The paper's gain set [paper App. A]: Kp = diag(185, 185, 0), Kd = 0.75 Kp, named both as a
# sweep's gain axes and as the parameter keys they set.
PAPER_GAINS: dict[str, float] = {
    "kp_ankle": 185.0,
    "kp_knee": 185.0,
    "kp_hip": 0.0,
    "controller.kp[0]": 185.0,
    "controller.kp[1]": 185.0,
    "controller.kp[2]": 0.0,
    "controller.kd_over_kp": 0.75,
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
