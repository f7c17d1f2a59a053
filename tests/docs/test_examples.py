"""Every file in examples/ is exercised by some test; those no other test runs are run here.

The README's commands (tests/docs/test_readme.py) run examples/hardware/*.toml and
examples/sweeps/robot-robust.toml; tests/envs/test_gym.py runs gym_policy_loop.py; the golden cases
run examples/sweeps/gains.toml. examples/sweeps/robust.toml is named only in its own comment
and docs/sweep.md, so it is run here.
"""

from __future__ import annotations

import math
import re
import shutil
import sys
import tomllib
from pathlib import Path

import cli_process
import pyarrow.parquet as pq

from biobalance.analysis.outcome import OUTCOMES
from biobalance.config.gains import GAIN_SETS
from biobalance.config.params import load_params
from biobalance.experiments.sweep.spec import load_spec

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
ROBUST = EXAMPLES / "sweeps" / "robust.toml"


def test_every_example_file_is_named_by_a_test():
    """A file's name, not as the tail of a longer name (robust.toml in robot-robust.toml)."""
    tests = "\n".join(p.read_text() for p in (ROOT / "tests").rglob("*.py"))
    files = [p for p in sorted(EXAMPLES.rglob("*")) if p.is_file() and "__pycache__" not in p.parts]
    assert files
    unnamed = [
        str(p.relative_to(ROOT))
        for p in files
        if not re.search(rf"(?<![\w.-]){re.escape(p.name)}", tests)
    ]
    assert not unnamed, f"example files no test runs: {unnamed}"


def test_robust_spec_is_the_searched_gains_under_model_error():
    """Its comment: 'Does the searched gain set survive model error? A Monte Carlo ...'."""
    sweep = load_spec(ROBUST, load_params())
    searched = GAIN_SETS["searched"]
    assert list(sweep.base.controller.kp) == searched["controller.kp"]
    assert sweep.base.controller.kd_over_kp == searched["controller.kd_over_kp"]
    assert sweep.spec.random is not None and len(sweep.trials) == 1000
    assert sweep.twin is None and sweep.engine == "batch"  # the paper's model, no twin


def test_robust_sweep_runs_and_draws_within_its_ranges(tmp_path):
    """Four of its 1000 trials (the spec's n edited, nothing else), through the CLI as
    docs/sweep.md types it; every drawn value inside the range the file gives."""
    text = ROBUST.read_text()
    assert text.count("\nn = 1000\n") == 1
    spec = tmp_path / "robust.toml"
    spec.write_text(text.replace("\nn = 1000\n", "\nn = 4\n"))
    out = tmp_path / "out"
    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "sweep", "--spec", str(spec), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("results.parquet", "heatmap.png", "summary.md"):  # sweep --help's words
        assert (out / name).stat().st_size > 0, name
    table = pq.read_table(out / "results.parquet").to_pydict()
    assert len(table["outcome"]) == 4 and set(table["outcome"]) <= set(OUTCOMES)
    ranges = tomllib.loads(text)["random"]
    drawn = {k: v for k, v in ranges.items() if k not in ("n", "seed")}
    assert len(drawn) == 5
    for key, rng in drawn.items():
        low, high = (rng["low"], rng["high"]) if isinstance(rng, dict) else rng
        values = table[key]
        assert all(low <= v <= high for v in values), (key, values)
        assert len(set(values)) == 4, key  # drawn per trial, not one value for all


def _run_spec_cut(spec_path: Path, tmp_path: Path, edits: dict[str, str]) -> dict:
    """A spec run through the CLI with ``edits`` (exact text -> replacement) applied, from
    a copy of the examples folder (the spec's relative paths resolve in it as in the
    original, and the original folder is never written to)."""
    text = spec_path.read_text()
    for old, new in edits.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    shutil.copytree(EXAMPLES, tmp_path / "examples")
    spec = tmp_path / "examples" / spec_path.relative_to(EXAMPLES)
    spec.write_text(text)
    out = tmp_path / "out"
    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "sweep", "--spec", str(spec), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("results.parquet", "heatmap.png", "summary.md"):
        assert (out / name).stat().st_size > 0, name
    return pq.read_table(out / "results.parquet").to_pydict()


def test_robot_gains_spec_draws_the_gains_around_the_shipped_ones(tmp_path):
    """robot-gains.toml (docs/realisations.md section 3c): the shipped Maestro gains lie
    inside the gain region it draws, at least a fifth of each range (log scale) from either
    edge; three of its trials (n and duration cut) run through the CLI with the gains drawn
    per trial."""
    from biobalance.hardware.config import example_path, load_hardware

    spec = EXAMPLES / "sweeps" / "robot-gains.toml"
    ranges = tomllib.loads(spec.read_text())["random"]
    control = load_hardware(example_path("maestro")).control
    for key, shipped in (
        ("kp_ankle", control.kp[0]),
        ("controller.kd_over_kp", control.kd_over_kp),
    ):
        low, high = ranges[key]
        # gains span decades: the distance to an edge on a log scale
        low, high, shipped = math.log(low), math.log(high), math.log(shipped)
        margin = min(shipped - low, high - shipped) / (high - low)
        assert margin >= 0.2, (key, shipped, low, high)
    table = _run_spec_cut(
        spec,
        tmp_path,
        {"\nn = 800\n": "\nn = 3\n", "simulation.duration_s = 20.0": "simulation.duration_s = 0.5"},
    )
    assert len(set(table["kp_ankle"])) == 3 and len(set(table["controller.kd_over_kp"])) == 3
    assert all(isinstance(s, bool) for s in table["stands"])


def test_robot_identified_spec_runs_its_gain_grid(tmp_path):
    """robot-identified.toml (docs/identification.md, "Closing the loop"): its [grid] runs
    through the CLI (cut to one initial angle, one noise draw, 0.5 s), every gain pair of the
    grid once."""
    spec = EXAMPLES / "sweeps" / "robot-identified.toml"
    grid = tomllib.loads(spec.read_text())["grid"]
    table = _run_spec_cut(
        spec,
        tmp_path,
        {
            "ic = [0.01, -0.01, 0.02, -0.02]": "ic = [0.01]",
            '"disturbances.noise_seed" = [1, 2, 3]': '"disturbances.noise_seed" = [1]',
            "simulation.duration_s = 20.0": "simulation.duration_s = 0.5",
        },
    )
    pairs = {(a, b) for a in grid["kp_ankle"] for b in grid["controller.kd_over_kp"]}
    got = set(zip(table["kp_ankle"], table["controller.kd_over_kp"], strict=True))
    assert got == pairs


def test_stand_in_deviation_lies_beyond_the_monte_carlo_inside_identify_bounds():
    """examples/deviations/stand-in.toml (docs/identification.md, "Closing the loop"): the robot
    the shipped gains are checked on must lie beyond the ranges of the Monte Carlo on which
    they were chosen (robot-robust.toml, read here, not the PRIORS table alone: its
    spring_scale scales both springs, so a stiff spring beyond it is beyond the draws), and
    inside identify's search box (1.5 x PRIORS' half ranges), or identify cannot find it."""
    from biobalance.experiments.identify.deviation import PRIORS, load_physical
    from biobalance.experiments.identify.fit import BOUND_FACTOR
    from biobalance.hardware.config import example_path, load_hardware

    path = EXAMPLES / "deviations" / "stand-in.toml"
    dev = load_physical(path, load_hardware(example_path("maestro")))
    values = dev.values
    assert set(values) == {
        "spring_scale.stiff",
        "mass_scale.trunk",
        "servo_speed_scale",
        "sensor_offset_deg.knee",
    }
    mc = tomllib.loads((EXAMPLES / "sweeps" / "robot-robust.toml").read_text())["random"]
    beyond = {  # each scale's Monte Carlo range: the spec's axis that draws it
        "spring_scale.stiff": mc["spring_scale"],
        "mass_scale.trunk": mc["mass_scale.trunk"],
        "servo_speed_scale": mc["servo_speed_scale"],
    }
    for name, (low, high) in beyond.items():
        assert not low <= values[name] <= high, (name, values[name], low, high)
        pr = PRIORS[name]  # the prior identify uses is the Monte Carlo's range
        assert math.isclose(pr.nominal - pr.half_range, low)
        assert math.isclose(pr.nominal + pr.half_range, high)
    for name, v in values.items():
        pr = PRIORS[name]
        assert abs(v - pr.nominal) < BOUND_FACTOR * pr.half_range, (name, v)


def test_ankle_bias_deviation_is_a_whole_draw_inside_identify_bounds():
    """examples/deviations/ankle-bias.toml (docs/identification.md, "Closing the loop", second
    robot): every unknown of a Monte Carlo draw (all 14 scales and offsets the deviation
    format has, and one slack error per servo), each inside identify's search box
    (1.5 x PRIORS' half ranges; slack errors within 1.5 x the Monte Carlo's +-1 deg)."""
    from biobalance.experiments.identify.deviation import PRIORS, load_physical
    from biobalance.experiments.identify.fit import BOUND_FACTOR
    from biobalance.hardware.config import example_path, load_hardware

    hw = load_hardware(example_path("maestro"))
    dev = load_physical(EXAMPLES / "deviations" / "ankle-bias.toml", hw)
    wanted = {n for n in PRIORS if not n.startswith("slack_offset")}
    assert set(dev.values) == wanted
    for name, v in dev.values.items():
        pr = PRIORS[name]
        assert abs(v - pr.nominal) < BOUND_FACTOR * pr.half_range, (name, v)
    assert len(dev.slack_error_deg) == len(hw.servos)
    assert all(abs(e) <= BOUND_FACTOR * 1.0 for e in dev.slack_error_deg)
