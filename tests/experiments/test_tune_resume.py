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
