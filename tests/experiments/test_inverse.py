"""Inverse reproduction (experiments.inverse): the paper's criteria on made-up summaries whose
answer is known, the robot variant's moved centre of mass, and the adaptive-step continuous
loop against the project's fixed-step loop over a short run."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.inverse import (
    CRITERIA,
    continuous_run,
    judge,
    paper_gain_updates,
    report_section,
    robot_variant,
)
from biobalance.sim.loop import simulate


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
        {**paper_gain_updates(), "simulation.duration_s": 0.15, "initial.q_rad": [0.01, 0, 0]}
    )
    robot = load_robot()
    t, q, stop = continuous_run(p, robot, 0.01, rtol=1e-5, atol=1e-8)
    ref = simulate(p, robot)
    assert stop == "completed"
    n = min(t.size, ref.t.size)
    np.testing.assert_allclose(q[:n, 0], np.degrees(ref["q"][:n, 0]), atol=0.02)


def test_the_report_says_when_it_was_not_run():
    text = "\n".join(report_section(None, cached=False))
    assert "biobalance reproduce --inverse" in text
