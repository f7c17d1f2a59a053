"""The Gymnasium environments: Gymnasium's own checker, the paper's controller as a policy
reproducing ``simulate`` to the bit, the episode's end, the reward, the example script."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import biobalance.envs  # noqa: E402  (registers the ids)
from biobalance import build_plant, load_hardware, load_robot, simulate  # noqa: E402
from biobalance.envs.stand import DEFAULT_HARDWARE, PaperController  # noqa: E402

IDS = ("biobalance/Stand-v0", "biobalance/StandContact-v0", "biobalance/StandTwin-v0")
EXAMPLE = Path(__file__).parents[2] / "examples" / "gym_policy_loop.py"


def run_episode(env, policy):
    """Steps until the end; the observations, rewards, infos and the policy's gains."""
    obs, info = env.reset()
    observations, rewards, infos, gains = [obs], [], [info], []
    while True:
        action = policy(obs)
        gains.append(policy.signals.gain.copy() if hasattr(policy, "signals") else None)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            return np.array(observations), np.array(rewards), infos, gains, terminated


def test_the_ids_are_registered_with_gymnasium():
    assert set(IDS) <= set(gym.registry)
    assert set(biobalance.envs.IDS) == set(IDS)


def _has_offscreen_renderer() -> bool:
    from biobalance.report.animation.opengl import opengl_backend

    return opengl_backend() is not None


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasiums_checker_passes_without_a_warning(env_id):
    """check_env: the API, seeding (two resets with one seed agree), the bounded spaces and,
    where an offscreen renderer works, each render mode; every warning is an error here."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, updates={"simulation.duration_s": 0.02})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=not _has_offscreen_renderer())
    assert env.action_space.shape == (3,) and env.observation_space.shape == (6,)
    assert np.all(env.action_space.high == 1.0) and np.all(env.action_space.low == -1.0)
    assert np.all(np.isfinite(env.observation_space.high))


@pytest.mark.parametrize(
    ("env_id", "updates"),
    [
        ("biobalance/Stand-v0", {}),  # the compiled engine
        ("biobalance/StandContact-v0", {}),
        ("biobalance/StandTwin-v0", {}),
        ("biobalance/Stand-v0", {"disturbances.sensor_noise_deg": [0.05, 0.05, 0.0]}),
    ],
)
def test_the_papers_controller_as_a_policy_reproduces_simulate_bit_for_bit(env_id, updates):
    env = gym.make(env_id, updates={"simulation.duration_s": 0.3, **updates})
    e = env.unwrapped
    policy = PaperController(e.params)
    _, _, infos, gains, terminated = run_episode(env, policy)
    hw = load_hardware(DEFAULT_HARDWARE) if e.kind == "twin" else None
    ref = simulate(e.params, build_plant(e.params, load_robot(), hw))
    traj = e.trajectory()
    assert not terminated and ref.stop == "completed" and infos[-1]["stop"] == "completed"
    assert traj.columns == ref.columns and traj.log.shape == ref.log.shape
    body = [i for i, c in enumerate(ref.columns) if not c.startswith("gain_")]
    # Bit for bit (NaN where both have none: centre of pressure without contact).
    assert np.array_equal(traj.log[:, body], ref.log[:, body], equal_nan=True)
    # G of Eq. 4 is the policy's: the same as simulate's.
    assert np.array_equal(np.array(gains), ref["gain"])
    assert np.isnan(traj["gain"]).all()  # the body never sees it


def test_a_fall_terminates_at_the_fall_angle_and_matches_simulate():
    """Controller off, leaning 0.3 rad: the robot falls; the episode ends on the first
    observation past simulation.fall_angle_deg, never before."""
    updates = {
        "simulation.duration_s": 3.0,
        "initial.q_rad": [0.3, 0.0, 0.0],
        "controller.variant": "off",
    }
    env = gym.make("biobalance/Stand-v0", updates=updates)
    e = env.unwrapped
    fall = np.radians(e.params.simulation.fall_angle_deg)
    obs, rewards, infos, _, terminated = run_episode(env, PaperController(e.params))
    assert terminated and infos[-1]["stop"] == "fell"
    q_true = np.array([i["q_true"] for i in infos])
    assert np.all(np.abs(q_true[:-1]) <= fall) and np.any(np.abs(q_true[-1]) > fall)
    assert rewards[-1] == 0.0
    # The standing steps' reward: 1 - mean (q / fall)^2 of the new state.
    np.testing.assert_allclose(rewards[:-1], 1 - np.mean((q_true[1:-1] / fall) ** 2, axis=1))
    ref = simulate(e.params, load_robot())
    assert ref.stop == "fell"
    # simulate also logs the controller's answer at the fallen state: one row more.
    traj = e.trajectory()
    assert ref.log.shape[0] == traj.log.shape[0] + 1
    body = [i for i, c in enumerate(ref.columns) if not c.startswith("gain_")]
    assert np.array_equal(traj.log[:, body], ref.log[:-1, body])
    np.testing.assert_array_equal(obs[-1], ref.log[-1, 1:7])
    with pytest.raises(Exception, match="reset"):
        env.step(np.zeros(3))


def test_truncation_at_the_duration_and_reset_options():
    env = gym.make("biobalance/Stand-v0", updates={"simulation.duration_s": 0.05})
    obs, info = env.reset(options={"q_rad": [0.001, 0.0, 0.0], "qd_rad_s": [0.0, 0.0, 0.0]})
    assert obs[0] == 0.001 and info["t"] == 0.0
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(np.zeros(3))
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert steps == 51  # t = 0, 1, ..., 50 ms: 0.05 s at 1000 Hz (SPEC 3), both ends
    from biobalance.config.errors import InputError

    with pytest.raises(InputError, match="unknown 'q0'"):
        env.reset(options={"q0": [0, 0, 0]})


def test_a_reused_twin_env_repeats_fresh_ones_byte_for_byte():
    """Each reset starts the twin afresh (servos switched off, commands from the start): two
    episodes on one StandTwin env log what the same episodes on two fresh envs log."""
    updates = {"simulation.duration_s": 0.1}

    def episode(env, seed):
        obs, _ = env.reset(seed=seed)
        policy = PaperController(env.unwrapped.params)
        while True:
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            if terminated or truncated:
                return env.unwrapped.trajectory().log

    env = gym.make("biobalance/StandTwin-v0", updates=updates)
    reused = [episode(env, seed) for seed in (1, 2)]
    fresh = [episode(gym.make("biobalance/StandTwin-v0", updates=updates), s) for s in (1, 2)]
    for a, b in zip(reused, fresh, strict=True):
        assert a.shape == b.shape and a.tobytes() == b.tobytes()


def test_the_example_runs_both_policies():
    r = subprocess.run(
        [sys.executable, str(EXAMPLE), "--duration", "0.3"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if "paper" in line or "random" in line]
    assert len(lines) == 6
    assert all("completed" in line for line in lines if "paper" in line)


NOISY = {"simulation.duration_s": 0.05, "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1]}


def _rollout(env, seed, steps=20):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(np.zeros(3))[0])
    return np.array(out)


def test_reset_seed_seeds_the_sensor_noise():
    env = gym.make("biobalance/Stand-v0", updates=NOISY)
    a, b, a2 = _rollout(env, 1), _rollout(env, 2), _rollout(env, 1)
    assert not np.array_equal(a, b)  # two seeds, two noise sequences
    assert np.array_equal(a, a2)  # one seed, the same episode
    # Later resets without a seed draw on: a new noise sequence each episode.
    env.reset(seed=1)
    c = _rollout(env, None)
    assert not np.array_equal(c, a)
    # The episode's parameters carry the drawn seed, which simulate reproduces.
    _, info = env.reset(seed=3)
    assert info["noise_seed"] == env.unwrapped.params.disturbances.noise_seed
    assert env.unwrapped.base_params.disturbances.noise_seed == 0


def test_make_vec_sub_environments_differ():
    envs = gym.make_vec("biobalance/Stand-v0", num_envs=2, vectorization_mode="sync", updates=NOISY)
    obs, info = envs.reset(seed=5)
    assert obs.shape == (2, 6) and info["noise_seed"][0] != info["noise_seed"][1]
    for _ in range(5):
        obs, *_ = envs.step(np.zeros((2, 3)))
    assert not np.array_equal(obs[0], obs[1])
    envs.close()


def test_randomize_draws_each_episode_from_the_seed():
    spec = {
        "ic": {"choices": [0.01, -0.01, 0.02, -0.02]},
        "mass_scale.trunk": [0.8, 1.2],
        "plant.friction": [0.4, 0.8],
        "disturbances.sensor_bias_deg": [-0.5, 0.5],
        "push.force_x_N": [-5.0, 5.0],
        "push.start_s": [0.01, 0.02],
    }
    env = gym.make(
        "biobalance/StandContact-v0", updates={"simulation.duration_s": 0.05}, randomize=spec
    )
    e = env.unwrapped
    _, info1 = env.reset(seed=1)
    drawn = info1["randomized"]
    assert set(drawn) == set(spec)
    assert drawn["ic"] in spec["ic"]["choices"] and 0.8 <= drawn["mass_scale.trunk"] <= 1.2
    p = e.params
    assert p.initial.q_rad == [drawn["ic"], 0.0, 0.0]
    assert p.plant.friction == drawn["plant.friction"]
    assert p.disturbances.sensor_bias_deg == [drawn["disturbances.sensor_bias_deg"]] * 3
    (push,) = p.disturbances.pushes
    assert push.body == "trunk" and push.force_N == [drawn["push.force_x_N"], 0.0]
    weight = e.plant.meta["weight_N"]
    _, info2 = env.reset()
    assert info2["randomized"] != drawn and e.plant.meta["weight_N"] != weight
    _, again = env.reset(seed=1)
    assert again["randomized"] == drawn and e.plant.meta["weight_N"] == weight
    # The pushed, scaled episode is simulate's with the same parameters and bodies.
    obs, _ = env.reset(seed=1)
    policy = PaperController(e.params)
    while True:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    from biobalance.experiments.trials import Trial, build_trial_plant

    bodies = {"mass_scale.trunk": drawn["mass_scale.trunk"]}
    ref = simulate(e.params, build_trial_plant(e.params, load_robot(), Trial(updates=bodies)))
    body = [i for i, c in enumerate(ref.columns) if not c.startswith("gain_")]
    assert np.array_equal(e.trajectory().log[:, body], ref.log[:, body], equal_nan=True)


def test_randomize_refuses_what_it_cannot_draw():
    from biobalance.config.errors import InputError

    for spec, match in [
        ({"mass_scale.arm": [0.8, 1.2]}, "unknown body 'arm'"),
        ({"spring_scale": [0.8, 1.2]}, "needs the actuator twin"),
        ({"plant.friction": [0.8, 0.4]}, "low <= high"),
        ({"plant.nothing": [0.1, 0.2]}, "no parameter 'plant.nothing'"),
        ({"plant.friction": [-1.0, 0.5]}, "randomize"),
        ({"push.colour": {"choices": ["red"]}}, "a push has"),
    ]:
        with pytest.raises(InputError, match=match):
            gym.make("biobalance/Stand-v0", randomize=spec)


def test_randomize_the_twins_unknowns():
    env = gym.make(
        "biobalance/StandTwin-v0",
        updates={"simulation.duration_s": 0.02},
        randomize={"spring_scale": [0.8, 1.2], "slack_error_deg": [-1.0, 1.0]},
    )
    _, info = env.reset(seed=0)
    slack = info["randomized"]["slack_error_deg"]
    assert len(slack) == len(env.unwrapped._hw.servos) and len(set(slack)) == len(slack)
    _, again = env.reset(seed=0)
    assert again["randomized"] == info["randomized"]
    for _ in range(5):
        env.step(np.zeros(3))


def test_frame_skip_holds_the_action_and_sums_the_reward():
    one = gym.make("biobalance/Stand-v0", updates={"simulation.duration_s": 0.05})
    four = gym.make("biobalance/Stand-v0", updates={"simulation.duration_s": 0.05}, frame_skip=4)
    assert four.unwrapped.dt == 4 * one.unwrapped.dt and four.unwrapped.max_steps == 13
    assert four.metadata["render_fps"] == pytest.approx(250.0)
    one.reset(seed=0)
    four.reset(seed=0)
    a = np.array([0.01, -0.01, 0.0])
    steps1 = [one.step(a) for _ in range(4)]
    obs4, r4, _, _, info4 = four.step(a)
    assert info4["t"] == pytest.approx(0.004)
    assert r4 == pytest.approx(sum(s[1] for s in steps1))
    assert np.array_equal(obs4, steps1[-1][0])
    steps = 1
    while True:
        *_, terminated, truncated, _ = four.step(a)
        steps += 1
        if terminated or truncated:
            break
    assert truncated and steps == 13  # 51 periods, 4 a step: the last step has 3
    assert four.unwrapped.trajectory().log.shape[0] == 51
    from biobalance.config.errors import InputError

    with pytest.raises(InputError, match="frame_skip"):
        gym.make("biobalance/Stand-v0", frame_skip=0)


def test_render_rgb_array_draws_the_robot_from_its_side():
    if not _has_offscreen_renderer():
        pytest.skip("no offscreen OpenGL backend (EGL or OSMesa) here")
    env = gym.make(
        "biobalance/Stand-v0",
        updates={"simulation.duration_s": 0.5, "initial.q_rad": [0.3, 0.0, 0.0]},
        render_mode="rgb_array",
        width=96,
        height=80,
        frame_skip=50,
    )
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (80, 96, 3) and first.dtype == np.uint8
    assert first.std() > 5  # not a blank image
    for _ in range(5):
        env.step(np.zeros(3))  # the controller off: the robot leans further
    later = env.render()
    assert not np.array_equal(first, later)
    env.close()
    with pytest.warns(UserWarning, match="ansi"), pytest.raises(Exception, match="render_mode"):
        gym.make("biobalance/Stand-v0", render_mode="ansi")


def test_the_vectorised_rollout_example_runs():
    r = subprocess.run(
        [sys.executable, str(EXAMPLE.with_name("gym_vector_rollout.py")), "--envs", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if line.startswith("env ")]
    assert len(lines) == 2 and all("completed" in line for line in lines)


def test_render_human_without_a_display_says_rgb_array(monkeypatch):
    """MuJoCo's viewer ends the process when GLFW has no display: the environment refuses
    first, in one line naming the offscreen mode."""
    from biobalance.config.errors import InputError
    from biobalance.envs import render

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(render.sys, "platform", "linux")
    assert not render.has_display()
    env = gym.make("biobalance/Stand-v0", updates={"simulation.duration_s": 0.01}).unwrapped
    env.render_mode = "human"  # as gym.make(..., render_mode="human") sets it
    with pytest.raises(InputError, match="rgb_array"):
        env.reset(seed=0)  # a human-mode reset draws the first frame


def _servos() -> tuple[str, ...]:
    return tuple(s.name for s in load_hardware(DEFAULT_HARDWARE).servos)


@pytest.mark.parametrize(
    ("key", "values", "says"),
    [
        ("mass_scale.trunk", [0.5, 1e9], "1e+09 is not in [0.1, 10]"),
        ("inertia_scale.feet", [-1.0, 1.0], "a scale must be > 0"),
        ("com_scale.shanks", [0.05, 1.0], "0.05 is not in [0.1, 10]"),
        ("spring_scale", [0.5, 20.0], "20 is not in [0.1, 10]"),
        ("servo_speed_scale", {"choices": [1.0, 50.0, 1.0]}, "50 is not in [0.1, 10]"),
        ("mass_scale.thighs", {"choices": [1.0, True]}, "True is not a number"),
        ("slack_error_deg", [-500.0, 1.0], "-500 deg is not within +-90 deg"),
        ("slack_error_deg.{servo}", [0.0, 90.0], "90 deg is not within +-90 deg"),
        ("plant.friction", {"choices": [0.5, -1.0, 0.6]}, "greater than 0"),
    ],
)
def test_randomize_refuses_an_end_or_a_choice_out_of_its_physical_range(key, values, says):
    """The robot's unknowns in the ranges a sweep spec and a deviation file hold them to
    (sim.unknowns.value_problem): both ends of a range and every choice, in one line naming
    the key."""
    from biobalance.config.errors import InputError
    from biobalance.config.params import load_params
    from biobalance.envs.randomize import Randomization

    servos = _servos()
    key = key.format(servo=servos[0])
    with pytest.raises(InputError) as exc:
        Randomization({key: values}, load_params(), servos)
    msg = str(exc.value)
    assert "\n" not in msg and says in msg, msg
    where = "randomize: 'plant.friction': " if key == "plant.friction" else f"randomize['{key}']: "
    assert msg.startswith(where), msg


def test_randomize_takes_the_ends_of_the_physical_ranges():
    from biobalance.config.params import load_params
    from biobalance.envs.randomize import Randomization

    servos = _servos()
    spec = {
        "mass_scale.trunk": [0.1, 10.0],
        "spring_scale": {"choices": [0.1, 1.0, 10.0]},
        "slack_error_deg": [-89.9, 89.9],
        f"slack_error_deg.{servos[-1]}": [-1.0, 1.0],
    }
    r = Randomization(spec, load_params(), servos)
    d = r.draw(np.random.default_rng(0))
    assert 0.1 <= d.bodies["mass_scale.trunk"] <= 10.0
    assert all(abs(v) < 90 for v in d.hardware["slack_error_deg"].values())
