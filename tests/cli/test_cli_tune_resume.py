"""``tune`` on the actuator twin through the command line: Ctrl-C ends it with its best gain
set so far and its runs kept beside the output folder, and ``--resume`` goes on from them."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from biobalance.cli.main import app
from biobalance.experiments.tune import twin_search
from biobalance.experiments.tune.checkpoint import checkpoint_path
from biobalance.hardware.config import example_path

pytest.importorskip("cma")


def test_cli_robot_tune_reports_its_best_on_ctrl_c_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "o"
    args = ["tune", "--actuators", "servo", "--hardware", str(example_path("maestro")),
            "--feet", "fixed", "--duration", "0.2", "--budget", "2", "--popsize", "2",
            "--workers", "1", "--out", str(out)]  # fmt: skip
    real = twin_search.run_trials
    calls: list[int] = []

    def ctrl_c_after_the_start(base, robot, trials, output, **kw):
        if calls:
            raise KeyboardInterrupt
        calls.append(len(trials))
        return real(base, robot, trials, output, **kw)

    monkeypatch.setattr(twin_search, "run_trials", ctrl_c_after_the_start)
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 130, r.output
    assert "best so far after 0 gain sets: Kp ankle 0.02" in r.stderr
    assert "4 trials kept" in r.stderr and "--resume" in r.stderr
    assert checkpoint_path(out).is_file() and not out.exists()

    ran: list[int] = []

    def counting(base, robot, trials, output, **kw):
        ran.append(len(trials))
        return real(base, robot, trials, output, **kw)

    monkeypatch.setattr(twin_search, "run_trials", counting)
    r = CliRunner().invoke(app, [*args, "--resume"])
    assert r.exit_code == 0, r.output
    assert "resuming: 4 trials" in r.stderr
    assert sum(ran) == 2 * 4 + 4  # one generation and the controller-off runs: not the start
    assert (out / "tune.json").is_file() and not checkpoint_path(out).exists()
