"""``tune`` keeps its evaluations as it goes: interrupted, it says its best gain set so far,
and resumed (``--resume``) it runs only what is missing and ends with the result the
uninterrupted tune has."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("cma")

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments import tune as tn
from biobalance.experiments.tune import gains as gains_mod
from biobalance.experiments.tune.checkpoint import checkpointing

ARGS = {"budget": 4, "seed": 3, "popsize": 2, "margin_steps": 1}


def test_an_interrupted_tune_resumes_to_the_same_result(tmp_path, monkeypatch):
    p = load_params().with_updates({"simulation.duration_s": 1.0})
    robot = load_robot()
    real = gains_mod.run_trials
    counted: list[int] = []

    def counting(base, robot_, trials, **kw):
        counted.append(len(trials))
        return real(base, robot_, trials, **kw)

    monkeypatch.setattr(gains_mod, "run_trials", counting)
    with checkpointing(tmp_path / "full.jsonl", resume=False):
        full = tn.tune(p, robot, **ARGS)
    n_full = sum(counted)

    calls: list[int] = []

    def interrupted_after_two(base, robot_, trials, **kw):
        if len(calls) == 2:  # the paper's gains, one generation: then Ctrl-C
            raise KeyboardInterrupt
        calls.append(len(trials))
        return real(base, robot_, trials, **kw)

    monkeypatch.setattr(gains_mod, "run_trials", interrupted_after_two)
    saved = tmp_path / "cp.jsonl"
    with pytest.raises(KeyboardInterrupt), checkpointing(saved, resume=False) as cp:
        tn.tune(p, robot, **ARGS)
    assert len(cp.done) == sum(calls) == 4 + 2 * 4  # 3 gain sets x 4 ICs kept
    assert cp.best is not None and cp.best["evaluations"] == 2  # the best so far, said

    counted.clear()
    monkeypatch.setattr(gains_mod, "run_trials", counting)
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 12
        resumed = tn.tune(p, robot, **ARGS)
    assert sum(counted) == n_full - 12  # only what was missing ran
    assert json.dumps(resumed, sort_keys=True) == json.dumps(full, sort_keys=True)


def test_without_resume_an_old_checkpoint_is_not_used(tmp_path):
    saved = tmp_path / "cp.jsonl"
    saved.write_text('{"key": "k", "summary": {}}\n')
    with checkpointing(saved, resume=False) as cp:
        assert cp.resumed == 0 and cp.get("k") is None


def _twin_case():
    from biobalance.experiments.sweep.twin import twin_setup
    from biobalance.hardware.config import example_path

    keys = {"actuators": "servo", "hardware": str(example_path("maestro")), "feet": "fixed"}
    twin, feet = twin_setup(keys, "test")
    p = load_params().with_updates(
        {"plant.feet": feet, "simulation.duration_s": 0.2, **twin.gain_updates()}
    )
    return p, twin


def test_an_interrupted_robot_tune_resumes_to_the_same_result(tmp_path, monkeypatch):
    """The twin's tune (``tune_robot``) keeps its runs too: Ctrl-C after the start and one
    generation, then ``--resume``, ends with the uninterrupted tune's record, each run made
    once, and the interrupt knows the best gain set so far."""
    from biobalance.cli import sweep as sweep_cli
    from biobalance.experiments.tune import twin_search

    p, twin = _twin_case()
    robot = load_robot()
    args = {"budget": 4, "seed": 2, "popsize": 2, "workers": 1}
    real = twin_search.run_trials
    counted: list[int] = []

    def counting(base, robot_, trials, output, **kw):
        counted.append(len(trials))
        return real(base, robot_, trials, output, **kw)

    monkeypatch.setattr(twin_search, "run_trials", counting)
    with checkpointing(tmp_path / "full.jsonl", resume=False):
        full = tn.tune_robot(p, robot, twin, **args)
    n_full = sum(counted)
    assert n_full == 4 * (1 + 4 + 1)  # start, two generations of two, controller off

    calls: list[int] = []

    def interrupted_after_two(base, robot_, trials, output, **kw):
        if len(calls) == 2:  # the start and one generation: then Ctrl-C
            raise KeyboardInterrupt
        calls.append(len(trials))
        return real(base, robot_, trials, output, **kw)

    monkeypatch.setattr(twin_search, "run_trials", interrupted_after_two)
    saved = tmp_path / "cp.jsonl"
    with pytest.raises(KeyboardInterrupt), checkpointing(saved, resume=False) as cp:
        tn.tune_robot(p, robot, twin, **args)
    assert len(cp.done) == sum(calls) == 4 + 2 * 4
    assert cp.best is not None and cp.best["evaluations"] == 2
    line = sweep_cli._best_so_far([cp], saved)
    assert f"best so far after 2 gain sets: Kp ankle {cp.best['kp_ankle']:.4g}" in line
    assert "12 trials kept" in line and "--resume" in line

    counted.clear()
    monkeypatch.setattr(twin_search, "run_trials", counting)
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 12
        resumed = tn.tune_robot(p, robot, twin, **args)
    assert sum(counted) == n_full - 12  # only what was missing ran
    assert json.dumps(resumed, sort_keys=True) == json.dumps(full, sort_keys=True)


def test_a_checkpoint_line_cut_short_by_sigkill_runs_again(tmp_path):
    """SIGKILL in the middle of an append leaves a last line cut short: the trials before it
    resume, that one runs again."""
    saved = tmp_path / "cp.jsonl"
    saved.write_text('{"key": "a", "summary": {"outcome": "sway"}}\n{"key": "b", "summ')
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 1 and cp.get("a") == {"outcome": "sway"} and cp.get("b") is None
