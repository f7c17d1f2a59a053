"""StandTwin-v0 is a control task: on its default, compliant hardware (ankle springs below
gravity's toppling stiffness) the zero action and a random policy fall, the shipped
controller as a policy stands; on the stiff maestro.toml the zero action stands as well (the
springs hold the robot up)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import biobalance.envs  # noqa: E402, F401  (registers the ids)
from biobalance.config.robot import load_robot  # noqa: E402
from biobalance.envs.stand import DEFAULT_HARDWARE, PaperController  # noqa: E402
from biobalance.hardware.config import load_hardware  # noqa: E402
from biobalance.hardware.stiffness import stiffness_budget  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DURATION_S = 3.0


def _episode(policy: str, hardware: Path | None = None, seed: int = 0) -> tuple[float, bool]:
    kwargs = {"hardware": str(hardware)} if hardware is not None else {}
    env = gym.make(
        "biobalance/StandTwin-v0", updates={"simulation.duration_s": DURATION_S}, **kwargs
    )
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    pc = PaperController(env.unwrapped.params)
    ret, done, term = 0.0, False, False
    while not done:
        if policy == "zero":
            a = np.zeros(3)
        elif policy == "random":
            a = env.action_space.sample()
        else:
            a = pc(obs)
        obs, r, term, trunc, _ = env.step(a)
        ret += r
        done = term or trunc
    return ret, term


def test_the_default_twin_is_compliant_and_carries_its_gains():
    hw = load_hardware(DEFAULT_HARDWARE)
    assert stiffness_budget(hw, load_robot()).ratio["ankle"] < 1
    env = gym.make("biobalance/StandTwin-v0", updates={"simulation.duration_s": 0.1})
    assert list(env.unwrapped.params.controller.kp) == list(hw.control.kp)
    named = gym.make(
        "biobalance/StandTwin-v0",
        updates={"simulation.duration_s": 0.1, "controller.kp": [1.0, 0.0, 0.0]},
    )
    assert list(named.unwrapped.params.controller.kp) == [1.0, 0.0, 0.0]


def test_only_the_controller_keeps_the_compliant_twin_up():
    controller, fell = _episode("controller")
    assert not fell
    for policy in ("zero", "random"):
        ret, fell = _episode(policy)
        assert fell and ret < 0.6 * controller, policy


def test_on_the_stiff_profile_the_zero_action_stands_too():
    _, fell = _episode("zero", ROOT / "examples" / "hardware" / "maestro.toml")
    assert not fell
