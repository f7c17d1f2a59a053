"""The trials on an existing Dask cluster, here a local one the tests start: run_trials and
run_sweep given a client (what a dask-jobqueue SLURMCluster user passes), tune's searches
inside on_cluster, and the command line's --scheduler and DASK_SCHEDULER_ADDRESS for sweep and
tune; every result equal to this machine's, row for row."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import cli_process
import pytest

distributed = pytest.importorskip("distributed")
pq = pytest.importorskip("pyarrow.parquet")

from biobalance import load_params, load_robot  # noqa: E402
from biobalance.experiments import sweep as sw  # noqa: E402
from biobalance.experiments.trials import on_cluster, robot_output, run_trials  # noqa: E402

CLI = [sys.executable, "-m", "biobalance.cli"]
SPEC = """
[base]
simulation.duration_s = 0.5

[grid]
kp_ankle = [50.0, 185.0]
ic = [0.01, -0.02]

[map]
x = "kp_ankle"
y = "ic"
"""


@pytest.fixture(scope="module")
def cluster():
    """Two in-process workers behind a real TCP scheduler (a subprocess can connect)."""
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        dashboard_address=None,
    ) as c:
        yield c


@pytest.fixture
def client(cluster):
    with distributed.Client(cluster.scheduler_address, set_as_default=False) as c:
        yield c


@pytest.fixture(scope="module")
def base():
    return load_params().with_updates({"simulation.duration_s": 0.5})


def run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return cli_process.run(
        [*CLI, *args],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **(env or {})},
    )


def spec_file(tmp_path: Path) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return path


def computed_s(cluster) -> float:
    """The seconds the cluster's workers have spent on trial chunks so far (monotonic)."""
    prefixes = cluster.scheduler.task_prefixes.values()
    return sum(p.all_durations.get("compute", 0.0) for p in prefixes if "chunk" in p.name)


def rows(path: Path) -> list[dict]:
    return pq.read_table(path).to_pylist()


def test_run_trials_on_a_client_equals_this_machine(base, client):
    robot = load_robot()
    trials = [{"initial.q_rad": [ic, 0.0, 0.0]} for ic in (0.01, -0.01, 0.02)]
    here = run_trials(base, robot, trials, engine="batch")
    assert run_trials(base, robot, trials, engine="batch", client=client) == here
    done = []
    mujoco = run_trials(base, robot, trials, robot_output(), client=client, progress=done.append)
    assert mujoco == run_trials(base, robot, trials, robot_output())
    assert done[-1] == 3


def test_run_sweep_with_a_client_as_a_slurm_user_passes_it(tmp_path, base, client):
    """The documented call: run_sweep(sweep, robot, out, client=client) (a client of a
    dask-jobqueue SLURMCluster in docs/cluster.md; a LocalCluster's here)."""
    robot = load_robot()
    spec = sw.load_spec(spec_file(tmp_path), base, robot)
    sw.run_sweep(spec, robot, tmp_path / "here", workers=1)
    result = sw.run_sweep(spec, robot, tmp_path / "cluster", client=client)
    assert result.n_run == 4
    assert rows(tmp_path / "cluster" / "results.parquet") == rows(
        tmp_path / "here" / "results.parquet"
    )
    assert client.status == "running"  # a client it was given is left open


def test_tune_inside_on_cluster_is_the_same_search(base, client, cluster):
    pytest.importorskip("cma")
    from biobalance.experiments import tune as tn

    robot = load_robot()
    here = tn.tune(base, robot, budget=4, seed=3, popsize=2, margin_steps=1)
    with on_cluster(client):
        there = tn.tune(base, robot, budget=4, seed=3, popsize=2, margin_steps=1)
    assert there["history"] == here["history"] and there["best"] == here["best"]
    assert "batch_chunk" in cluster.scheduler.task_prefixes  # it did run there


def test_sweep_honours_dask_scheduler_address(tmp_path, base, cluster):
    robot = load_robot()
    spec = spec_file(tmp_path)
    sw.run_sweep(sw.load_spec(spec, base, robot), robot, tmp_path / "here", workers=1)
    before = computed_s(cluster)
    env = {"DASK_SCHEDULER_ADDRESS": cluster.scheduler_address}
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "env"), env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert rows(tmp_path / "env" / "results.parquet") == rows(tmp_path / "here" / "results.parquet")
    assert computed_s(cluster) > before  # the chunks ran on the cluster


def test_tune_scheduler_and_its_variable(tmp_path, cluster):
    pytest.importorskip("cma")
    args = ("--budget", "2", "--popsize", "2", "--duration", "0.5")
    before = computed_s(cluster)
    r = run("tune", "--out", str(tmp_path / "opt"), "--scheduler", cluster.scheduler_address, *args)
    assert r.returncode == 0, r.stderr[-2000:]
    assert computed_s(cluster) > before
    env = {"DASK_SCHEDULER_ADDRESS": cluster.scheduler_address}
    r2 = run("tune", "--out", str(tmp_path / "env"), *args, env=env)
    assert r2.returncode == 0, r2.stderr[-2000:]
    tuned = [line for line in r.stdout.splitlines() if line.startswith("tuned gains")]
    assert tuned and tuned == [ln for ln in r2.stdout.splitlines() if ln.startswith("tuned gains")]


def _dead_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def test_an_unreachable_variable_is_named_and_local_overrides_it(tmp_path):
    env = {"DASK_SCHEDULER_ADDRESS": _dead_address()}
    spec = spec_file(tmp_path)
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "a"), "--connect-timeout", "2",
            env=env)  # fmt: skip
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and "DASK_SCHEDULER_ADDRESS=" in lines[0] and "cannot connect" in lines[0]
    )
    assert not (tmp_path / "a").exists()
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "b"), "--scheduler", "local",
            "--workers", "1", env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "c"), "--workers", "1", env=env)
    assert r.returncode == 2 and "--scheduler local" in r.stderr
