"""What a sweep did and found (the result type, apart from the code that runs sweeps)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["SweepResult"]


@dataclass
class SweepResult:
    """What :func:`run_sweep` did and found.

    Attributes
    ----------
    out : Path
        The sweep folder.
    n_trials : int
        The spec's trials.
    n_run : int
        Trials simulated by this call.
    n_resumed : int
        Trials already in the folder.
    outcomes : dict of str to int
        Trials per outcome (:func:`~biobalance.experiments.sweep.stats.outcome_counts`).
    sway : int
        Trials that sway.
    interval : (float, float)
        The sway fraction's 95 % Wilson interval.
    heatmap : Path, optional
        ``heatmap.png``, where the spec has a map.
    stands : int, optional
        A twin sweep's trials that stand (``robot_summary``'s criterion); None otherwise.
    stands_interval : (float, float), optional
        Their fraction's 95 % Wilson interval.
    """

    out: Path
    n_trials: int
    n_run: int
    n_resumed: int
    outcomes: dict[str, int]
    sway: int
    interval: tuple[float, float]
    heatmap: Path | None
    stands: int | None = None
    stands_interval: tuple[float, float] | None = None
