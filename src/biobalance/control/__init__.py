"""The blocks of the paper's controller (Fig. 4), and the controller they compose.

- :mod:`~biobalance.control.gain_schedule`  the gain multiplier G (Eq. 4)
- :mod:`~biobalance.control.pd`             the neural input u, gain-scheduled PD (+ I)
- :mod:`~biobalance.control.muscle_map`     joint space <-> muscle space through R
- :mod:`~biobalance.control.activation`     the activation filter F(s) (Eq. 5)
- :mod:`~biobalance.control.muscle`         the muscle model (Eqs. 1-3)
- :mod:`~biobalance.control.controller`     one sample of the whole diagram,
  :func:`controller_step`, the same code in simulation and on the robot

The blocks are numba-compiled; the names below are imported on first use, so
``import biobalance.control`` compiles nothing.
"""

from __future__ import annotations

from biobalance.config.extras import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "VARIANTS": "controller",
        "ControllerConfig": "controller",
        "ControllerState": "controller",
        "Signals": "controller",
        "configure": "controller",
        "controller_step": "controller",
        "initial_state": "controller",
        "new_signals": "controller",
        "discretize": "activation",
        "filter_output": "activation",
        "filter_update": "activation",
        "gain_multiplier": "gain_schedule",
        "gain_multiplier_deg": "gain_schedule",
        "integrate_error": "pd",
        "neural_input": "pd",
        "joint_to_muscle": "muscle_map",
        "muscle_to_joint": "muscle_map",
        "muscle_forces": "muscle",
    },
)
