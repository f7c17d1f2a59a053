"""A vectorised rollout: the paper's controller on several randomised robots at once.

Trains nothing. ``gym.make_vec`` runs ``--envs`` copies of ``biobalance/Stand-v0``,
each episode drawing its own robot (trunk mass +-10 %), initial ankle angle
(one of the paper's four) and push, with sensor noise whose seed each reset draws too; the
paper's controller, with the gains the paper experiment's grid search finds (``simulate
--gains searched``), runs one copy per sub-environment. It prints, per sub-environment, what
it drew, how long the robot stood [s] and why the episode ended. ``reset(seed=...)``
makes the whole rollout repeatable.

Run: ``python examples/gym_vector_rollout.py [--envs 4] [--duration 1] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

try:  # without the gym extra: one line saying what to install, no traceback
    import biobalance.envs  # noqa: F401  (registers biobalance/Stand-v0 and the others)
except ImportError as exc:
    sys.exit(f"error: {exc}")
import gymnasium as gym

from biobalance.envs.stand import PaperController

RANDOMIZE = {
    "ic": {"choices": [0.01, -0.01, 0.02, -0.02]},  # the paper's initial ankle angles [rad]
    "mass_scale.trunk": [0.9, 1.1],
    "push.force_x_N": [-2.0, 2.0],  # on the trunk, at 0.5 s for 0.1 s
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=4, help="sub-environments")
    parser.add_argument("--duration", type=float, default=1.0, help="episode length [s]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first reset")
    args = parser.parse_args()
    envs = gym.make_vec(
        "biobalance/Stand-v0",
        num_envs=args.envs,
        vectorization_mode="sync",
        updates={
            "simulation.duration_s": args.duration,
            "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
            # the searched gains (biobalance simulate --gains searched), which sway but stand
            "controller.kp": [12.5, 185.0, 0.0],
            "controller.kd_over_kp": 0.2,
        },
        randomize=RANDOMIZE,
        # frame_skip=10 would hold each action for 10 ms: fine for a learned policy, but
        # the paper's controller is designed for its 1 kHz loop.
    )
    obs, info = envs.reset(seed=args.seed)
    policies = [PaperController(e.unwrapped.params) for e in envs.envs]
    stood = np.zeros(args.envs)
    ends = [""] * args.envs
    done = np.zeros(args.envs, dtype=bool)
    while not done.all():
        actions = np.stack([pol(o) for pol, o in zip(policies, obs, strict=True)])
        obs, _, terminated, truncated, step_info = envs.step(actions)
        for i in np.flatnonzero((terminated | truncated) & ~done):
            done[i] = True
            stood[i] = min(step_info["t"][i], args.duration)
            ends[i] = step_info["stop"][i]
    for i in range(args.envs):
        drawn = {k: info["randomized"][k][i] for k in RANDOMIZE}
        print(
            f"env {i}: ic {drawn['ic']:+.2f} rad, trunk x{drawn['mass_scale.trunk']:.2f}, "
            f"push {drawn['push.force_x_N']:+.1f} N: "
            f"stood {stood[i]:.2f} s, {ends[i]}"
        )
    envs.close()


if __name__ == "__main__":
    main()
