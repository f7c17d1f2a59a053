"""Named gain sets for ``--gains NAME``: the paper's, and the one the grid search finds.

Each is a set of parameter updates (dotted keys of :class:`~biobalance.config.params.Params`).

- ``paper``: Kp = diag(185, 185, 0), Kd = 0.75 Kp [paper App. A; SPEC 3] (the defaults of
  ``data/params.toml``). On the shipped robot estimate they hold the posture still ("settled"),
  not the sway the paper reports. The package writes them here only:
  :data:`biobalance.experiments.paper.PAPER_GAINS` reads them.
- ``searched``: Kp = diag(12.5, 185, 0), Kd = 0.2 Kp, the optimum of the first gain grid of
  ``biobalance reproduce`` (:mod:`biobalance.experiments.gain_search`, ``GRID``: ankle
  12.5-185, knee 20-185, Kd/Kp 0.2-0.75; report.md's "searched gains"): with them the default
  robot sways from the paper's initial angles, as the paper's robot did [paper 5].
"""

from __future__ import annotations

from typing import Any

from biobalance.config.errors import InputError

__all__ = ["GAIN_SETS", "gain_updates"]

GAIN_SETS: dict[str, dict[str, Any]] = {
    "paper": {"controller.kp": [185.0, 185.0, 0.0], "controller.kd_over_kp": 0.75},
    "searched": {"controller.kp": [12.5, 185.0, 0.0], "controller.kd_over_kp": 0.2},
}


def gain_updates(name: str) -> dict[str, Any]:
    """The parameter updates of a named gain set.

    Parameters
    ----------
    name : str
        One of :data:`GAIN_SETS` (``paper``, ``searched``).

    Returns
    -------
    dict
        Dotted key -> value: ``controller.kp`` [rad of command per rad] and
        ``controller.kd_over_kp`` [s].

    Raises
    ------
    InputError
        For an unknown name, listing the known ones.
    """
    if name not in GAIN_SETS:
        raise InputError(f"--gains: unknown gain set '{name}' (one of: {', '.join(GAIN_SETS)})")
    return {k: (list(v) if isinstance(v, list) else v) for k, v in GAIN_SETS[name].items()}
