"""``tune`` keeps its evaluations as it goes: interrupted, it says its best gain set so far,
and resumed (``--resume``) it runs only what is missing and ends with the result the
uninterrupted tune has."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("cma")

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments import tune as tn
from biobalance.experiments.tune import gains as gains_mod
from biobalance.experiments.tune.checkpoint import checkpointing

ARGS = {"budget": 4, "seed": 3, "popsize": 2, "margin_steps": 1}
KEY_A, KEY_B, KEY_C = ("a" * 64, "b" * 64, "c" * 64)  # sha256 hex digests, as Checkpoint.key
GOOD = '{"key": "%s", "summary": {"outcome": "sway", "t_end_s": 20.0, "ankle_max_deg": 1.5}}'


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
    saved.write_text(GOOD % KEY_A + "\n" + _rec()[:20])
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 1 and cp.get(KEY_A)["outcome"] == "sway" and cp.get(KEY_B) is None


def test_a_torn_last_line_is_cut_off_so_that_the_next_append_starts_a_line(tmp_path):
    """The torn line is removed on resume: the trials appended after it are read back by the
    next resume, not glued to the torn bytes."""
    saved = tmp_path / "cp.jsonl"
    saved.write_text(GOOD % KEY_A + "\n" + '{"key": "b", "summ')
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 1
        cp.add([(KEY_B, {"outcome": "fell", "t_end_s": 3.0})])
    with checkpointing(saved, resume=True) as cp:
        assert cp.resumed == 2 and cp.get(KEY_B) == {"outcome": "fell", "t_end_s": 3.0}


def _rec(summary=None, **top):
    """A checkpoint line: key KEY_B and a summary over a valid one."""
    return json.dumps(
        {"key": KEY_B, "summary": {"outcome": "sway", "t_end_s": 1.0, **(summary or {})}, **top}
    )


def _without(name):
    return json.dumps({k: v for k, v in json.loads(_rec()).items() if k != name})


@pytest.mark.parametrize(
    ("line", "says"),
    [
        ("[1, 2]", "a JSON object"),
        ("3", "a JSON object"),
        ("null", "a JSON object"),
        ('"text"', "a JSON object"),
        (_without("summary"), "'summary'"),
        (_without("key"), "'key'"),
        (_rec(key=5), "'key'"),
        (_rec(key="k"), "'key'"),
        (json.dumps({"key": KEY_B, "summary": [1]}), "'summary'"),
        (json.dumps({"key": KEY_B, "summary": {"t_end_s": 1.0}}), "'summary.outcome'"),
        (_rec({"outcome": 5}), "'summary.outcome'"),
        (_rec({"outcome": "walk"}), "'summary.outcome'"),
        (_rec({"t_end_s": math.nan}), "'summary.t_end_s'"),
        (_rec({"t_end_s": True}), "'summary.t_end_s'"),
        (_rec({"t_end_s": "1"}), "'summary.t_end_s'"),
        (_rec({"t_end_s": -1}), "'summary.t_end_s'"),
        (_rec({"ankle_max_deg": math.inf}), "'summary.ankle_max_deg'"),
        (_rec({"ankle_max_deg": False}), "'summary.ankle_max_deg'"),
        (_rec({"fell": 0}), "'summary.fell'"),
        (_rec({"failure": 3}), "'summary.failure'"),
        (_rec({"new_metric": math.nan}), "'summary.new_metric'"),
        (_rec({"new_metric": [1]}), "'summary.new_metric'"),
        (_rec(x=1), "'x'"),
        ('{"key": "b", "summ', "not JSON"),  # cut short, but not the last line: not a kill's
        ("", "not JSON"),
        ("[" * 100_000, "not JSON"),
    ],
    ids=lambda v: v[:60] if isinstance(v, str) else None,
)
def test_a_checkpoint_line_of_the_wrong_shape_is_refused_naming_the_line(tmp_path, line, says):
    """Valid JSON of the wrong shape (or a line cut short before the last) is no trial's
    result: refused in one line naming the file and the line, not skipped or used."""
    saved = tmp_path / "cp.jsonl"
    saved.write_text(f"{GOOD % KEY_A}\n{line}\n{GOOD % KEY_C}\n")
    before = saved.read_bytes()
    with pytest.raises(InputError) as exc:
        checkpointing(saved, resume=True).__enter__()
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"{saved}: line 2: "), msg
    assert says in msg, msg
    assert saved.read_bytes() == before  # left as it was, for the user to look at


def test_a_complete_last_line_of_the_wrong_shape_is_refused_too(tmp_path):
    """Only a last line without its newline can be a kill's: one that ends in a newline was
    written whole, and a wrong one is refused."""
    saved = tmp_path / "cp.jsonl"
    saved.write_text(f'{GOOD % KEY_A}\n{{"key": "{KEY_B}", "summary": 3}}\n')
    with pytest.raises(InputError, match=r": line 2: .*'summary'"):
        checkpointing(saved, resume=True).__enter__()
