"""The Gymnasium loop with two policies: the paper's controller and a random one.

Trains nothing. It shows the loop a learning method would drive (``reset``, then ``step``
until ``terminated`` or ``truncated``) on each registered environment, and prints how each
policy did: how long the robot stood [s], why the episode ended, its return, and the ankle's
range [deg]. The paper's controller keeps the robot up (and reproduces ``biobalance
simulate`` to the bit); a random neural input does not.

Run: ``python examples/gym_policy_loop.py [--duration 2] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from rich.console import Console
from rich.table import Table

try:  # without the gym extra: one line saying what to install, no traceback
    import biobalance.envs  # registers biobalance/Stand-v0, StandContact-v0, StandTwin-v0
except ImportError as exc:
    sys.exit(f"error: {exc}")
import gymnasium as gym

from biobalance.envs.stand import PaperController


def episode(env: gym.Env, policy, seed: int) -> dict:
    """One episode; the policy maps an observation (q [rad], qd [rad/s]) to u [rad]."""
    obs, info = env.reset(seed=seed)
    ret, steps, ankle = 0.0, 0, [obs[0]]
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        ret += reward
        steps += 1
        ankle.append(obs[0])
        if terminated or truncated:
            break
    ankle_deg = np.degrees(np.array(ankle))
    return {
        "stood_s": min(info["t"], env.unwrapped.params.simulation.duration_s),
        "stop": info["stop"],
        "return": ret,
        "steps": steps,
        "ankle_deg": (float(np.nanmin(ankle_deg)), float(np.nanmax(ankle_deg))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="episode length [s]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    args = parser.parse_args()
    table = Table(title=f"biobalance environments, {args.duration:g} s episodes")
    for column in ("environment", "policy", "stood [s]", "end", "return", "ankle [deg]"):
        table.add_column(column, no_wrap=True)
    for env_id in biobalance.envs.IDS:
        env = gym.make(env_id, updates={"simulation.duration_s": args.duration})
        paper = PaperController(env.unwrapped.params)
        rng = np.random.default_rng(args.seed)
        # A random nervous system: uniform neural input over the action space, a fresh
        # draw every controller period.
        space = env.action_space

        def random_policy(obs, rng=rng, space=space):
            return rng.uniform(space.low, space.high)

        for name, policy in (("paper", paper), ("random", random_policy)):
            if name == "paper":
                paper.reset()
            r = episode(env, policy, args.seed)
            lo, hi = r["ankle_deg"]
            table.add_row(
                env_id.removeprefix("biobalance/"),
                name,
                f"{r['stood_s']:.3f}",
                r["stop"],
                f"{r['return']:.1f}",
                f"{lo:.2f} .. {hi:.2f}",
            )
        env.close()
    Console().print(table)


if __name__ == "__main__":
    main()
