"""Every file in examples/ is exercised by some test; those no other test runs are run here.

The README's commands (tests/test_readme.py) run examples/hardware/*.toml and
examples/sweeps/robot-robust.toml; tests/test_gym.py runs gym_policy_loop.py; the golden cases
run examples/sweeps/gains.toml. examples/sweeps/robust.toml is named only in its own comment
and docs/sweep.md, so it is run here.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pyarrow.parquet as pq

from biobalance.analysis.outcome import OUTCOMES
from biobalance.config.gains import GAIN_SETS
from biobalance.config.params import load_params
from biobalance.experiments.sweep.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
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
    r = subprocess.run(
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
