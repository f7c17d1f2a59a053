"""Analysis of a run's log: its outcome, the sway metrics, the ground reaction.

- :mod:`~biobalance.analysis.outcome`  outcome (sway, settled, fell, diverged), sway metrics
  and muscle effort (:func:`summarize`)
- :mod:`~biobalance.analysis.ground`   what the floor did (contact) or had to do (fixed feet,
  by inverse dynamics)

The names below are imported on first use (``ground`` needs MuJoCo).
"""

from __future__ import annotations

from biobalance.config.extras import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "effort": "outcome",
        "metric_window": "outcome",
        "summarize": "outcome",
        "sway_period": "outcome",
        "REACTION_COLUMNS": "ground",
        "contact_summary": "ground",
        "fixed_feet_reaction": "ground",
        "reaction_summary": "ground",
        "sole_extent": "ground",
    },
)
