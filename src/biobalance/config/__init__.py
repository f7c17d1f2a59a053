"""Configuration, the lowest layer: validated parameters, the robot file, the input error.

- :mod:`~biobalance.config.params`  the parameters (``data/params.toml``), :class:`Params`,
  and the arrays the blocks use (moment arms, muscle gains) in SI units
- :mod:`~biobalance.config.robot`   the robot file (MJCF or URDF) and its three joints;
  MuJoCo's warnings routed into Python's :mod:`warnings`
- :mod:`~biobalance.config.errors`  :class:`InputError`, the one exception for bad input
- :mod:`~biobalance.config.extras`  the optional parts (a one-line error when one is missing)
  and the lazy re-exports of the subpackages' ``__init__``

The names below are imported on first use (pydantic and MuJoCo load only when needed).
"""

from __future__ import annotations

from biobalance.config.extras import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "InputError": "errors",
        "read_toml": "errors",
        "JOINTS": "params",
        "MUSCLES": "params",
        "Params": "params",
        "cross_section_cm2": "params",
        "default_text": "params",
        "load_params": "params",
        "moment_arms": "params",
        "muscle_gains": "params",
        "MujocoWarning": "robot",
        "Robot": "robot",
        "default_robot_path": "robot",
        "load_robot": "robot",
    },
)
