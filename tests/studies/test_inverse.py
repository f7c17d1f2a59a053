"""The inverse reproduction (studies/inverse): the paper's criteria on made-up summaries whose
answer is known, the robot variant's moved centre of mass, the adaptive-step continuous loop
against the project's fixed-step loop over a short run, and the study's command end to end."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from biobalance.config.gains import gain_updates
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.sim.loop import simulate
from studies.inverse import (
    CRITERIA,
    continuous_run,
    judge,
    robot_variant,
)


def _s(lo, hi, mean, outcome="sway"):
    return {"outcome": outcome, "ankle_min_deg": lo, "ankle_max_deg": hi, "ankle_mean_deg": mean}


def test_judge_recognises_the_papers_figures():
    # +0.01 and -0.02 taller (1.0 deg p-p against 0.75), four distinct positive means.
    runs = [_s(0.2, 1.2, 0.60), _s(0.25, 1.0, 0.55), _s(0.26, 1.01, 0.58), _s(0.1, 1.1, 0.62)]
    j = judge(runs)
    assert all(j[c] for c in CRITERIA) and j["n_met"] == len(CRITERIA)
    assert j["taller_ratio"] == pytest.approx(1.0 / 0.75)


def test_judge_rejects_one_cycle_for_all_and_a_fall():
    same = [_s(0.25, 0.8, 0.5)] * 4  # one limit cycle: equal bumps, one equilibrium
    j = judge(same)
    assert j["all_sway"] and not j["taller_pair"] and not j["distinct_equilibria"]
    fell = [_s(0.25, 0.8, 0.5)] * 3 + [_s(-30, 9, 0.1, "fell")]
    assert judge(fell)["n_met"] == 0


def test_robot_variant_moves_the_trunk_com(tmp_path):
    robot = load_robot()
    hip_body = int(robot.model.jnt_bodyid[robot.model.joint("hip").id])
    z0 = robot.model.body_ipos[hip_body][2]
    v = robot_variant(robot, 2.0, 0.02, tmp_path)
    np.testing.assert_allclose(v.model.body_ipos[hip_body], [0.02, 0.0, 2.0 * z0], rtol=1e-5)
    assert v.model.body_mass[hip_body] == robot.model.body_mass[hip_body]


def test_continuous_rk45_loop_follows_the_fixed_step_loop_early_on():
    """Two independent integrations of the same equations (scipy RK45, all continuous, against
    MuJoCo fixed step with the 1 kHz controller) agree while the 1 ms sampling has not yet
    mattered: the first 0.15 s from +0.01 rad."""
    p = load_params().with_updates(
        {**gain_updates("paper"), "simulation.duration_s": 0.15, "initial.q_rad": [0.01, 0, 0]}
    )
    robot = load_robot()
    t, q, stop = continuous_run(p, robot, 0.01, rtol=1e-5, atol=1e-8)
    ref = simulate(p, robot)
    assert stop == "completed"
    n = min(t.size, ref.t.size)
    np.testing.assert_allclose(q[:n, 0], np.degrees(ref["q"][:n, 0]), atol=0.02)


ROOT = Path(__file__).resolve().parents[2]


def _study(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "studies.inverse", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_command_writes_the_search_and_the_page_quotes_its_table_and_verdict(tmp_path):
    """``python -m studies.inverse`` as docs/reproduce.md gives it: the report's counts and
    verdict are those of the candidates it wrote, row by row, and the page quotes the
    criteria table and the verdict line for line."""
    r = _study("--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for name in ("inverse.csv", "inverse.json", "inverse_candidates.png", "inverse.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    rows = list(csv.DictReader((tmp_path / "inverse.csv").open()))
    result = json.loads((tmp_path / "inverse.json").read_text())
    assert result["n_candidates"] == len(rows) > 0
    for criterion in CRITERIA:
        met = sum(row[criterion] == "True" for row in rows)
        assert result["counts"][criterion] == met, criterion
    text = (tmp_path / "inverse.md").read_text().splitlines()
    assert f"verdict: {result['verdict']}" in r.stdout
    head = text.index("| criterion (paper's description) | candidates meeting it |")
    table = text[head : head + 2 + len(CRITERIA)]
    assert (
        table[2]
        == f"| all four sway, sustained [3.3, 5] | {result['counts']['all_sway']}/{len(rows)} |"
    )
    (verdict,) = [line for line in text if line.startswith("**Verdict: ")]
    assert verdict.startswith("**Verdict: a plausible robot") == (result["verdict"] == "found")
    page = (ROOT / "docs" / "reproduce.md").read_text().splitlines()
    missing = [line for line in table if line not in page]
    assert not missing, "docs/reproduce.md does not quote:\n" + "\n".join(missing)
    assert verdict.removesuffix(" Figure: `inverse_candidates.png`.") in page


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (("--params", "{bad}"), "bad.toml"),
        (("--samples", "0"), "--samples 0"),
        (("--duration", "-1"), "duration_s"),
    ],
)
def test_bad_input_is_one_line_and_exit_2_with_nothing_written(tmp_path, args, named):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\n")
    r = _study("--out", str(tmp_path / "out"), *(a.format(bad=bad) for a in args))
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert named in r.stderr
    assert not (tmp_path / "out").exists()
