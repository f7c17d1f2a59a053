"""Gymnasium environments: the standing robot with a policy as its nervous system.

Importing this package registers (the ``gym`` extra, ``pip install 'biobalance[gym]'``):

==============================  ==============================================================
``biobalance/Stand-v0``         feet welded to the ground (the paper's plant, Section 2.1.1)
``biobalance/StandContact-v0``  feet on the floor with contact (they may lift, slide, tip)
``biobalance/StandTwin-v0``     the actuator twin: torques through Fig. 5's servos and springs
==============================  ==============================================================

::

    import gymnasium as gym
    import biobalance.envs  # registers the ids
    env = gym.make("biobalance/Stand-v0", updates={"simulation.duration_s": 2.0})

(or ``gym.make("biobalance.envs:biobalance/Stand-v0")``, which imports this package itself).
Action, observation, reward, episode end, seeding, ``frame_skip`` and ``render_mode``:
:mod:`biobalance.envs.stand`; per-episode randomisation: :mod:`biobalance.envs.randomize`.
"""

from __future__ import annotations

from biobalance.config.extras import require

__all__ = ["IDS", "register_envs"]

# id -> the StandEnv plant kind
IDS = {
    "biobalance/Stand-v0": "fixed",
    "biobalance/StandContact-v0": "contact",
    "biobalance/StandTwin-v0": "twin",
}


def register_envs() -> None:
    """Register :data:`IDS` with Gymnasium (done on import; repeated calls do nothing)."""
    gym = require("gymnasium", "gym", "biobalance.envs (the Gymnasium environments)")
    for env_id, plant in IDS.items():
        if env_id not in gym.registry:
            # No max_episode_steps: the environment truncates at simulation.duration_s itself.
            gym.register(
                id=env_id, entry_point="biobalance.envs.stand:StandEnv", kwargs={"plant": plant}
            )


register_envs()
