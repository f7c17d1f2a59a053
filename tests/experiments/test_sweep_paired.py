"""A twin sweep pairs every trial with the same trial with the controller off (SPEC 7): the
labels follow from the two runs, the report gives both fractions with Wilson intervals and
the stiffness budget; ``controller_off = false`` skips the second run and says so."""

from __future__ import annotations

from pathlib import Path

import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments import sweep as sw
from biobalance.experiments import trials as runner
from biobalance.experiments.sweep.executors import VERDICTS, paired_verdict
from biobalance.hardware.config import load_hardware
from biobalance.hardware.stiffness import stiffness_budget

pq = pytest.importorskip("pyarrow.parquet")

ROOT = Path(__file__).resolve().parents[2]
HW = ROOT / "examples" / "hardware"

SPEC = """
feet = "contact"
actuators = "servo"
hardware = "{hardware}"
sensing = false
{extra}
[base]
simulation.duration_s = {duration}

[grid]
ic = [0.01, -0.02]
"""


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _sweep(tmp_path: Path, robot, profile: str, duration: float, extra: str = ""):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(hardware=HW / profile, duration=duration, extra=extra))
    s = sw.load_spec(spec, load_params(), robot)
    r = sw.run_sweep(s, robot, tmp_path / "out", workers=1)
    t = pq.read_table(tmp_path / "out" / "results.parquet").to_pydict()
    return s, r, t, (tmp_path / "out" / "summary.md").read_text()


@pytest.mark.parametrize(
    ("on", "off", "verdict"),
    [(True, False, VERDICTS[0]), (True, True, VERDICTS[1]), (False, False, VERDICTS[2])],
)
def test_paired_verdict(on, off, verdict):
    v = paired_verdict(
        {"stands": on, "failure": ""},
        {"stands": off, "failure": "" if off else "fell", "t_end_s": 1},
    )
    assert v["verdict"] == verdict and v["stands_off"] == off
    assert v["balanced"] == (on and not off) and v["held"] == (on and off)


def test_the_stiff_maestro_profile_is_held_by_its_springs(tmp_path, robot):
    s, _, t, md = _sweep(tmp_path, robot, "maestro.toml", 1.0)
    assert s.twin.controller_off and s.twin.record()["controller_off"] is True
    assert t["stands"] == [True, True] and t["stands_off"] == [True, True]
    assert t["held"] == [True, True] and t["verdict"] == [VERDICTS[1]] * 2
    assert "| held by the springs (stands either way) | 2 | 1.000 |" in md
    assert "the springs, not the controller, hold this robot up" in md
    b = stiffness_budget(load_hardware(HW / "maestro.toml"), robot)
    assert f"| ankle | {b.passive_N_m_per_rad['ankle']:.3g} |" in md


def test_the_compliant_profile_falls_with_the_controller_off(tmp_path, robot):
    _, _, t, md = _sweep(tmp_path, robot, "maestro-compliant.toml", 3.0)
    assert t["stands_off"] == [False, False] and t["failure_off"] == ["fell", "fell"]
    assert all(v < 3.0 for v in t["t_end_off_s"])
    assert t["balanced"] == t["stands"]
    assert "| stands with the controller off | 0 | 0.000 |" in md


def test_controller_off_false_runs_once_and_says_the_stands_are_not_labelled(tmp_path, robot):
    s, _, t, md = _sweep(tmp_path, robot, "maestro.toml", 0.2, "controller_off = false\n")
    assert not s.twin.controller_off and "stands_off" not in t
    assert "do not say whether the controller or the springs" in md
    assert runner.STAND_ANKLE_DEG == s.twin.stand_ankle_deg


def test_a_robot_tune_pairs_its_runs_with_the_controller_off(robot, tmp_path):
    from biobalance.experiments import tune as tn
    from biobalance.experiments.sweep.twin import twin_setup

    keys = {"actuators": "servo", "hardware": str(HW / "maestro.toml"), "feet": "contact"}
    twin, feet = twin_setup(keys, "test")
    p = load_params().with_updates(
        {
            "plant.feet": feet,
            "simulation.duration_s": 0.3,
            "controller.kp": [0.05, 0.0, 0.0],
            "controller.kd_over_kp": 1.0,
        }
    )
    r = tn.tune_robot(p, robot, twin, budget=2, popsize=2, seed=1, workers=2)
    assert [o["stands"] for o in r["controller_off"]] == [True] * 4  # the stiff springs
    assert r["stiffness_budget"]["joints"]["ankle"]["ratio"] > 1
    tn.write_tune(tmp_path, r)
    md = (tmp_path / "report.md").read_text()
    assert "with the controller off |" in md and "stands: held by the springs" in md
    assert "With the controller off, 4 of 4 initial angles stand." in md


@pytest.mark.parametrize(("profile", "held"), [("maestro", True), ("maestro-compliant", False)])
def test_on_the_robot_pairs_the_equilibrium_runs_with_the_controller_off(robot, profile, held):
    from biobalance.experiments.reproduce.on_robot import on_robot_section, run_on_robot

    hw = load_hardware(HW / f"{profile}.toml")
    p = load_params().with_updates({"simulation.duration_s": 3.0})
    runs = run_on_robot(p, robot, hw, f"{profile}.toml", 3.0)
    text = "\n".join(on_robot_section(runs, p, robot))
    assert [r["q0"] for r in runs.off_rows] == [0.01, -0.01, 0.02, -0.02]
    up = sum(r["outcome"] not in ("fell", "diverged") for r in runs.off_rows)
    assert (up == 4) if held else (up == 0)
    assert "**Balanced by the controller, or held by the springs.**" in text
    b = stiffness_budget(hw, robot, "equilibrium")
    assert (
        f"| ankle | {b.passive_N_m_per_rad['ankle']:.3g} | {b.toppling_N_m_per_rad['ankle']:.3g}"
        in text
    )
    if held:
        assert "stand as well: on this hardware the springs hold the robot up" in text
        assert "*held by the springs*" in text
    else:
        assert "With the controller off all 4 fall" in text


def test_compliant_robust_spec_is_robot_robust_on_the_compliant_profile(robot):
    import tomllib

    sweeps = ROOT / "examples" / "sweeps"
    mine = tomllib.loads((sweeps / "compliant-robust.toml").read_text())
    theirs = tomllib.loads((sweeps / "robot-robust.toml").read_text())
    assert mine["random"] == theirs["random"] and mine["base"] == theirs["base"]
    s = sw.load_spec(sweeps / "compliant-robust.toml", load_params(), robot)
    assert s.twin.hardware_path.name == "maestro-compliant.toml" and s.twin.controller_off
    b = stiffness_budget(s.twin.hardware, robot)
    assert b.ratio["ankle"] <= 0.9 and not b.held_by_springs
    assert s.base.controller.kp[0] == s.twin.hardware.control.kp[0]


def test_push_and_long_specs_load_on_their_profiles(robot):
    sweeps = ROOT / "examples" / "sweeps"
    push = {}
    for name, profile in (
        ("compliant-push.toml", "maestro-compliant.toml"),
        ("robot-push.toml", "maestro.toml"),
    ):
        s = sw.load_spec(sweeps / name, load_params(), robot)
        assert s.twin.hardware_path.name == profile and s.twin.sensing and s.twin.controller_off
        push[name] = [t["disturbances.pushes"] for t in (s.trials[i] for i in range(len(s.trials)))]
        forces = sorted({p[0]["force_N"][0] for p in push[name]})
        assert forces == sorted(-f for f in forces)  # as far forward as backward
    assert push["compliant-push.toml"] == push["robot-push.toml"]  # the same pushes on both
    s = sw.load_spec(sweeps / "compliant-long.toml", load_params(), robot)
    assert s.base.simulation.duration_s == 60.0 and len(s.trials) == 4


def test_compliant_stiffness_spec_scales_the_springs_across_a_ratio_of_one(robot):
    s = sw.load_spec(
        ROOT / "examples" / "sweeps" / "compliant-stiffness.toml", load_params(), robot
    )
    ratio = stiffness_budget(s.twin.hardware, robot).ratio["ankle"]
    scales = s.spec.grid["spring_scale"]
    assert min(scales) * ratio < 0.5 and max(scales) * ratio > 1.5 and s.twin.controller_off
