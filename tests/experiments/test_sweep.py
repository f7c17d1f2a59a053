"""Sweeps, resume, Dask, Monte Carlo statistics and CMA-ES tuning
(biobalance.experiments.sweep and its modules spec, axes, store, executors, stats, report;
biobalance.experiments.tune).

Every run here is 1 s of simulated time on tiny grids, so the file stays well under a minute.
"""

from __future__ import annotations

import itertools
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import cli_process
import pytest

from biobalance.analysis.outcome import summarize
from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.experiments import sweep as sw
from biobalance.experiments import trials as runner
from biobalance.sim.loop import simulate

pq = pytest.importorskip("pyarrow.parquet")

GRID_SPEC = """
[base]
simulation.duration_s = 1.0

[grid]
kp_ankle = [50.0, 185.0]
"controller.kd_over_kp" = [0.3, 0.75]
ic = [0.01, -0.02]

[map]
x = "kp_ankle"
y = "controller.kd_over_kp"
"""


@pytest.fixture(scope="module")
def base():
    return load_params()


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def counted(monkeypatch):
    """Count the trials that reach the one trial runner (in-process runs only)."""
    calls: list[int] = []
    real = runner.run_trials

    def counting(base, robot, trials, output=None, **kwargs):
        calls.append(len(trials))
        return real(base, robot, trials, output, **kwargs)

    monkeypatch.setattr(runner, "run_trials", counting)
    return calls


# --- spec validation ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("[grid]\nkp_ankle = [1.0]\n[bogus]\nx = 1\n", ["unknown section", "bogus"]),
        ("[grid]\nkp_elbow = [1.0, 2.0]\n", ["grid.kp_elbow", "unknown key"]),
        ('[grid]\n"controller.kd_over_kp" = [0.5, -1.0]\n', ["grid.controller.kd_over_kp", "-1"]),
        ('[grid]\n"controller.variant" = ["scheduled", "fuzzy"]\n', ["controller.variant"]),
        ("[grid]\nkp_ankle = []\n", ["grid.kp_ankle", "non-empty"]),
        ("[grid]\nkp_ankle = [50.0, 50.0]\n", ["grid.kp_ankle", "repeat"]),
        ("[grid]\nkp_ankle = [1.0]\n[random]\nn = 2\nseed = 0\n", ["exactly one"]),
        ("[base]\nsimulation.duration_s = 1.0\n", ["exactly one"]),
        ("[base]\nsimulation.bogus = 1\n[grid]\nic = [0.01]\n", ["[base]", "simulation.bogus"]),
        (
            '[grid]\nic = [0.01]\n"controller.kp" = [[1.0, 2.0, 0.0]]\nkp_knee = [3.0]\n',
            ["grid.kp_knee", "same parameter", "controller.kp"],
        ),
        ('[grid]\n"mass_scale.arm" = [1.0]\n', ["grid.mass_scale.arm", "unknown body"]),
        ('[grid]\n"mass_scale.trunk" = [0.0]\n', ["grid.mass_scale.trunk", "> 0"]),
        (
            '[random]\nn = 4\nseed = 0\n"muscles.active_to_passive_stiffness" = [4.0, 2.0]\n',
            ["random.muscles.active_to_passive_stiffness", "below high"],
        ),
        (
            '[random]\nn = 4\nseed = 0\nstiffness_scale = {low = 0.0, high = 2.0, scale = "log"}\n',
            ["random.stiffness_scale", "low > 0"],
        ),
        (
            '[random]\nn = 4\nseed = 0\n"disturbances.noise_seed" = [0.0, 9.0]\n',
            ["random.disturbances.noise_seed", "real-valued"],
        ),
        ("[random]\nn = 0\nseed = 0\nic = [0.0, 0.01]\n", ["random.n"]),
        # a TOML bool is not a number: not n = 1, not seed = 0, not a range's end
        ("[random]\nn = true\nseed = 0\nic = [0.0, 0.01]\n", ["random.n", "valid integer"]),
        ("[random]\nn = 2\nseed = false\nic = [0.0, 0.01]\n", ["random.seed"]),
        ("[random]\nn = 2\nseed = 0\nkp_ankle = [true, 9.0]\n", ["random.kp_ankle.low"]),
        ("[random]\nn = 2\nseed = 0\nic = {choices = [false]}\n", ["random.ic.choices"]),
        (
            '[grid]\nic = [0.01]\nkp_ankle = [1.0]\n[map]\nx = "ic"\ny = "kp_ankle"\nbins = true\n',
            ["map.bins"],
        ),
        ("[random]\nn = 4\nseed = 0\nbananas = 3\nic = [0.0, 0.01]\n", ["random"]),
        (
            '[grid]\nic = [0.01]\nkp_ankle = [1.0]\n[map]\nx = "ic"\ny = "kp_knee"\n',
            ["map.y", "not an axis"],
        ),
        (
            '[grid]\nic = [0.01]\nkp_ankle = [1.0]\n[map]\nx = "ic"\ny = "kp_ankle"\nz = 1\n',
            ["map.z"],
        ),
        ("[grid\nic = [0.01]\n", ["not valid TOML"]),
        ('[grid]\n"controller.rate_hz" = [1000.0, 333.0]\n', ["controller.rate_hz", "divide"]),
    ],
)
def test_bad_specs_name_file_key_and_reason(tmp_path, base, robot, text, fragments):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as exc:
        sw.load_spec(path, base, robot)
    message = str(exc.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message


def test_missing_spec_file_is_input_error(tmp_path, base, robot):
    with pytest.raises(InputError, match="cannot read sweep spec"):
        sw.load_spec(tmp_path / "nope.toml", base, robot)


# --- trials -------------------------------------------------------------------------------


def test_grid_expands_to_the_product_in_order(tmp_path, base, robot):
    text = (
        "[grid]\nkp_ankle = [25, 50.0, 185]\nkp_knee = [100.0, 185.0]\n"
        'ic = [0.01, -0.02]\n"disturbances.sensor_noise_deg" = [0.0, 0.1]\n'
    )
    spec = sw.load_spec(write(tmp_path, text), base, robot)
    assert len(spec.trials) == 3 * 2 * 2 * 2
    expected = list(
        itertools.product([25.0, 50.0, 185.0], [100.0, 185.0], [0.01, -0.02], [0.0, 0.1])
    )
    got = [tuple(t.values()) for t in spec.trials]
    assert got == expected
    assert [tuple(spec.trials[i].values()) for i in range(len(expected))] == expected
    # What a trial sets: one element of Kp (the others from base), the paper's IC, a
    # vector parameter broadcast from a scalar.
    u = spec.trials.engine_trial(spec.base, 7)  # (25, 185, -0.02, 0.1)
    assert u["controller.kp"] == [25.0, 185.0, 0.0]
    assert u["initial.q_rad"] == [-0.02, 0.0, 0.0]
    assert u["initial.qd_rad_s"] == [0.0, 0.0, 0.0]
    assert u["disturbances.sensor_noise_deg"] == [0.1, 0.1, 0.1]
    ids = [sw.trial_id(t) for t in spec.trials]
    assert len(set(ids)) == len(ids)
    assert sw.trial_id({"ic": 0.01, "kp_ankle": 25.0}) == sw.trial_id(
        {"kp_ankle": 25.0, "ic": 0.01}
    )


def test_special_keys_element_and_stiffness_scale(tmp_path, base, robot):
    text = (
        '[grid]\n"controller.kp[1]" = [120.0]\nstiffness_scale = [2.0]\n'
        '"mass_scale.trunk" = [1.1]\n"controller.kd_over_kp" = [0.4]\n'
    )
    spec = sw.load_spec(write(tmp_path, text), base, robot)
    u = spec.trials.engine_trial(spec.base, 0)
    assert u["controller.kp"] == [185.0, 120.0, 0.0]
    assert u["muscles.passive_stiffness_N_per_mm"] == pytest.approx(
        [2 * 2.1378, 2 * 2.1378, 2 * 2.1097, 2 * 2.1097, 2 * 0.4079, 2 * 0.4079]
    )
    assert u["mass_scale.trunk"] == 1.1
    assert u["controller.kd_over_kp"] == 0.4


def test_random_sample_is_seeded_and_in_range(tmp_path, base, robot):
    text = (
        "[random]\nn = 200\nseed = 4\nstiffness_scale = [0.8, 1.2]\n"
        '"disturbances.sensor_noise_deg" = {low = 0.01, high = 1.0, scale = "log"}\n'
    )
    spec = sw.load_spec(write(tmp_path, text), base, robot)
    trials = list(spec.trials)
    assert len(trials) == 200
    s = [t["stiffness_scale"] for t in trials]
    noise = [t["disturbances.sensor_noise_deg"] for t in trials]
    assert all(0.8 <= v <= 1.2 for v in s)
    assert all(0.01 <= v <= 1.0 for v in noise)
    # log-uniform: about half the draws below the geometric mean 0.1
    assert 70 < sum(v < 0.1 for v in noise) < 130
    seeds = {t["disturbances.noise_seed"] for t in trials}
    assert len(seeds) == 200  # each trial its own noise
    again = sw.load_spec(write(tmp_path, text, "again.toml"), base, robot)
    assert list(again.trials) == trials
    other = sw.load_spec(write(tmp_path, text.replace("seed = 4", "seed = 5"), "o.toml"), base)
    assert list(other.trials) != trials


def test_chunks_are_runs_of_consecutive_pending_trials():
    assert sw.chunks([0, 1, 2, 3, 4], 2) == [[0, 1], [2, 3], [4]]
    assert sw.chunks([0, 1, 5, 6, 7, 9], 10) == [[0, 1], [5, 6, 7], [9]]
    assert sw.chunks([], 3) == []


# --- running ------------------------------------------------------------------------------


def test_parquet_has_one_row_per_trial_equal_to_run_by_run(tmp_path, base, robot, monkeypatch):
    # The chunks through the runner's reference engine (simulate + summarize per trial), so
    # the values must be equal.
    real = runner.run_trials

    def reference(base_, robot_, trials, output=None, *, engine, progress=None, threads=None):
        assert engine == "batch"
        return real(base_, robot_, trials, output, engine="mujoco", progress=progress)

    monkeypatch.setattr(runner, "run_trials", reference)
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    result = sw.run_sweep(spec, robot, tmp_path / "out", workers=1, chunk=3)
    table = pq.read_table(tmp_path / "out" / "results.parquet")
    assert table.num_rows == len(spec.trials) == result.n_trials == 8
    assert table.column_names == [
        "trial_index",
        "trial_id",
        "kp_ankle",
        "controller.kd_over_kp",
        "ic",
        *sw.METRIC_COLUMNS,
    ]
    rows = table.to_pylist()
    assert [r["trial_index"] for r in rows] == list(range(8))
    for index in (1, 6):
        row = rows[index]
        trial = spec.trials[index]
        assert {k: row[k] for k in trial} == trial
        p = spec.base.with_updates(
            {
                "controller.kp": [trial["kp_ankle"], 185.0, 0.0],
                "controller.kd_over_kp": trial["controller.kd_over_kp"],
                "initial.q_rad": [trial["ic"], 0.0, 0.0],
            }
        )
        expected = summarize(simulate(p, robot), p)
        assert {k: row[k] for k in expected} == expected
    assert sum(result.outcomes.values()) == 8
    assert result.sway == sum(r["outcome"] == "sway" for r in rows)
    assert (tmp_path / "out" / "heatmap.png").read_bytes()[:4] == b"\x89PNG"
    assert "Wilson" in (tmp_path / "out" / "summary.md").read_text()


def test_batch_engine_rows_match_simulate(tmp_path, base, robot):
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    sw.run_sweep(spec, robot, tmp_path / "out", workers=1)
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    for index in (0, 5):
        p = spec.base.with_updates(spec.trials.engine_trial(spec.base, index))
        expected = summarize(simulate(p, robot), p)
        assert rows[index]["outcome"] == expected["outcome"]
        for key, value in expected.items():
            if isinstance(value, float):
                assert rows[index][key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


def test_rerun_simulates_nothing_and_keeps_the_file(tmp_path, base, robot, counted):
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    out = tmp_path / "out"
    first = sw.run_sweep(spec, robot, out, workers=1, chunk=3)
    assert sum(counted) == 8 and first.n_run == 8
    before = (out / "results.parquet").read_bytes()
    counted.clear()
    again = sw.run_sweep(sw.load_spec(spec.path, base, robot), robot, out, workers=1, chunk=3)
    assert counted == []
    assert again.n_run == 0 and again.n_resumed == 8
    assert (out / "results.parquet").read_bytes() == before


def test_interrupted_run_resumes_each_trial_exactly_once(tmp_path, base, robot, monkeypatch):
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    out = tmp_path / "out"
    real = runner.run_trials
    seen: list[str] = []

    def failing(base_, robot_, trials, output=None, **kwargs):
        if seen:
            raise KeyboardInterrupt  # as Ctrl-C after the first chunk
        seen.append("x")
        return real(base_, robot_, trials, output, **kwargs)

    monkeypatch.setattr(runner, "run_trials", failing)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(spec, robot, out, workers=1, chunk=3)
    parts = sorted(p.name for p in (out / "parts").iterdir())
    assert parts == ["part-000000000-000000002.parquet"]  # one chunk, no temporary files
    assert not (out / "results.parquet").exists()

    ran: list[dict] = []

    def recording(base_, robot_, trials, output=None, **kwargs):
        ran.extend(trials)
        return real(base_, robot_, trials, output, **kwargs)

    monkeypatch.setattr(runner, "run_trials", recording)
    result = sw.run_sweep(spec, robot, out, workers=1, chunk=2)  # another chunk size is fine
    assert len(ran) == 8 - 3 and result.n_run == 5 and result.n_resumed == 3
    table = pq.read_table(out / "results.parquet")
    assert table["trial_index"].to_pylist() == list(range(8))
    assert len(set(table["trial_id"].to_pylist())) == 8

    # The same folder with another spec is refused; a changed [map] is not.
    other = write(tmp_path, GRID_SPEC.replace("0.75]", "0.8]"), "other.toml")
    with pytest.raises(InputError, match="different spec"):
        sw.run_sweep(sw.load_spec(other, base, robot), robot, out, workers=1)
    remap = write(tmp_path, GRID_SPEC.replace('y = "controller.kd_over_kp"', 'y = "ic"'), "m.toml")
    assert sw.run_sweep(sw.load_spec(remap, base, robot), robot, out, workers=1).n_run == 0


def _content(path: Path):
    return pq.read_table(path).to_pylist()


def test_dask_local_cluster_gives_the_in_process_results(tmp_path, base, robot):
    distributed = pytest.importorskip("distributed")
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    sw.run_sweep(spec, robot, tmp_path / "local", workers=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        result = sw.run_sweep(spec, robot, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert result.n_run == 8
    assert _content(tmp_path / "dask" / "results.parquet") == _content(
        tmp_path / "local" / "results.parquet"
    )


def test_local_process_pool_gives_the_in_process_results(tmp_path, base, robot):
    spec = sw.load_spec(write(tmp_path, GRID_SPEC), base, robot)
    sw.run_sweep(spec, robot, tmp_path / "local", workers=1)
    sw.run_sweep(spec, robot, tmp_path / "pool", workers=2, chunk=2)
    assert len(list((tmp_path / "pool" / "parts").iterdir())) == 4
    assert _content(tmp_path / "pool" / "results.parquet") == _content(
        tmp_path / "local" / "results.parquet"
    )


# --- Monte Carlo statistics ---------------------------------------------------------------


def test_wilson_interval_against_hand_values():
    # Hand-computed, z = 1.96 (p = k/n; centre = (p + z^2/2n)/(1 + z^2/n);
    # half = z/(1 + z^2/n) sqrt(p(1-p)/n + z^2/4n^2)):
    # 8/10: centre 0.99207/1.38415 = 0.71674, half 0.31362/1.38415 = 0.22658
    lo, hi = sw.wilson_interval(8, 10)
    assert (lo, hi) == (pytest.approx(0.4902, abs=1e-4), pytest.approx(0.9433, abs=1e-4))
    # 50/100: centre 0.5, half 0.099863/1.038415 = 0.096168
    assert sw.wilson_interval(50, 100) == (
        pytest.approx(0.40383, abs=1e-5),
        pytest.approx(0.59617, abs=1e-5),
    )
    # 0/10: upper = (z^2/n) / (1 + z^2/n) = 0.38415/1.38415 = 0.27753; lower 0
    assert sw.wilson_interval(0, 10) == (
        pytest.approx(0.0, abs=1e-12),
        pytest.approx(0.27753, abs=1e-5),
    )
    assert sw.wilson_interval(10, 10) == (pytest.approx(0.72247, abs=1e-5), pytest.approx(1.0))
    with pytest.raises(ValueError):
        sw.wilson_interval(0, 0)
    with pytest.raises(ValueError):
        sw.wilson_interval(3, 2)


def test_outcome_counts_list_every_outcome_then_the_others():
    counts, k, interval = sw.monte_carlo_summary(["fell", "sway", "odd", "sway"])
    # every label of analysis.outcome (zero included), sway first, then the unknown ones
    assert list(counts) == ["sway", "diverged", "fell", "too_short", "settled", "decaying",
                            "growing", "odd"]  # fmt: skip
    assert counts["sway"] == 2 and counts["fell"] == 1 and counts["odd"] == 1
    assert sum(counts.values()) == 4
    assert k == 2 and interval == sw.wilson_interval(2, 4)
    assert sw.monte_carlo_summary([]) == ({o: 0 for o in sw.OUTCOMES}, 0, (0.0, 1.0))


MC_SPEC = """
[base]
simulation.duration_s = 1.0
controller.kp = [50.0, 100.0, 0.0]
controller.kd_over_kp = 0.3

[random]
n = 6
seed = 2
"muscles.active_to_passive_stiffness" = [2.0, 4.0]
"disturbances.sensor_noise_deg" = [0.0, 0.3]
{extra}
"""


def _check_mc(tmp_path, base, robot, extra: str) -> None:
    spec = sw.load_spec(write(tmp_path, MC_SPEC.format(extra=extra)), base, robot)
    result = sw.run_sweep(spec, robot, tmp_path / "mc", workers=1)
    outcomes = pq.read_table(tmp_path / "mc" / "results.parquet")["outcome"].to_pylist()
    k = outcomes.count("sway")
    assert result.sway == k and result.n_trials == 6
    lo, hi = sw.wilson_interval(k, 6)
    assert result.interval == (lo, hi)
    text = (tmp_path / "mc" / "summary.md").read_text()
    assert f"{k} of 6" in text and f"[{lo:.3f}, {hi:.3f}]" in text


def test_monte_carlo_reports_sway_fraction_with_wilson_interval(tmp_path, base, robot):
    _check_mc(tmp_path, base, robot, "stiffness_scale = [0.9, 1.1]")


def test_monte_carlo_over_body_masses(tmp_path, base, robot):
    _check_mc(
        tmp_path,
        base,
        robot,
        '"mass_scale.trunk" = [0.8, 1.2]\n"inertia_scale.shanks" = [0.5, 2.0]',
    )


@pytest.mark.parametrize(
    ("trial", "message"),
    [
        ({"mass_scale.arm": 1.1}, "unknown body 'arm'"),
        ({"mass_scale.trunk": -1.0}, "positive number"),
        ({"controller.bogus": 1.0}, "unknown parameter"),
    ],
)
def test_a_chunk_with_a_bad_key_is_an_input_error_from_the_runner(base, robot, trial, message):
    # load_spec refuses these first; a chunk built by other means meets the runner's check.
    with pytest.raises(InputError, match=message):
        sw.run_chunk(base, robot, [trial])


# --- tuning -------------------------------------------------------------------------------


def test_tune_with_a_tiny_budget_reports_the_four_ics(tmp_path, base, robot):
    pytest.importorskip("cma")
    from biobalance.experiments import tune as tn

    p = base.with_updates({"simulation.duration_s": 1.0})
    result = tn.tune(p, robot, budget=4, seed=3, popsize=2, margin_steps=1)
    assert result["evaluations"] == 4 and len(result["history"]) == 4
    best = result["best"]
    # the best of the evaluations and the start (the paper's gains, a candidate too)
    assert best["cost"] == min([result["paper"]["cost"], *(h["cost"] for h in result["history"])])
    assert best["cost"] <= result["paper"]["cost"]
    for key, (lo, hi) in zip(("kp_ankle", "kp_knee"), tn.BOUNDS[:2], strict=True):
        assert math.exp(lo) <= best[key] <= math.exp(hi)
    assert [r["ic_rad"] for r in result["runs"]["tuned"]] == [0.01, -0.01, 0.02, -0.02]
    tn.write_tune(tmp_path / "tune", result)
    saved = json.loads((tmp_path / "tune" / "tune.json").read_text())
    assert saved["best"] == best
    report = (tmp_path / "tune" / "report.md").read_text()
    for ic in ("+0.010", "-0.010", "+0.020", "-0.020"):
        assert report.count(f"| {ic} | tuned |") == 1
        assert report.count(f"| {ic} | paper |") == 1
    assert "185" in report
    # Deterministic with the seed.
    again = tn.tune(p, robot, budget=4, seed=3, popsize=2, margin_steps=1)
    assert again["history"] == result["history"]


def test_tune_cost_penalises_ics_that_do_not_sway():
    from biobalance.experiments import tune as tn

    sway = {
        "outcome": "sway",
        "t_end_s": 2.0,
        "window_start_s": 1.0,
        "active_tension_time_Ns": 3.0,
        "ankle_min_deg": 0.25,
        "ankle_max_deg": 1.5,
    }
    fell = {"outcome": "fell", "t_end_s": 0.5, "window_start_s": 0.25}
    c, n = tn.cost([sway, sway], f_ref=3.0, duration=2.0)
    assert n == 2 and c == pytest.approx(1.0 + 0.5)
    c, n = tn.cost([sway, fell], f_ref=3.0, duration=2.0)
    assert n == 1 and c == pytest.approx(tn.PENALTY * (3 - 0.25) + 1.5)
    # settled: graded by how much the ankle still moved against the paper's 0.75 deg band
    settled = {**sway, "outcome": "settled", "ankle_min_deg": 0.3, "ankle_max_deg": 0.675}
    c, n = tn.cost([settled, sway], f_ref=3.0, duration=2.0)
    assert n == 1 and c == pytest.approx(tn.PENALTY * (2 - 0.5) + 1.5)
    # any fall, however late, costs more than any run that stood
    late = {**fell, "t_end_s": 1.99}
    still = {**settled, "ankle_min_deg": 0.5, "ankle_max_deg": 0.5}
    assert tn.cost([late], 3.0, 2.0)[0] > tn.cost([still], 3.0, 2.0)[0]


# --- the command line ---------------------------------------------------------------------

# The commands as the user runs them.
CLI = [sys.executable, "-m", "biobalance.cli"]


def run(*args: str) -> subprocess.CompletedProcess:
    return cli_process.run([*CLI, *args], capture_output=True, text=True, timeout=300)


def test_cli_bad_spec_exits_2_with_one_line(tmp_path):
    spec = write(tmp_path, "[grid]\nkp_elbow = [1.0]\n")
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "kp_elbow" in lines[0]
    assert not (tmp_path / "out").exists()


def test_cli_unreachable_scheduler_exits_2(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = write(tmp_path, GRID_SPEC)
    r = run(
        "sweep",
        "--spec",
        str(spec),
        "--out",
        str(tmp_path / "out"),
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "--connect-timeout",
        "2",
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot connect" in lines[0]
    assert not (tmp_path / "out").exists()


def test_cli_tune_bad_extra_ics_exits_2(tmp_path):
    r = run("tune", "--out", str(tmp_path / "t"), "--extra-ics", "0.01,abc")
    assert r.returncode == 2 and "--extra-ics" in r.stderr


def test_cli_sweep_runs_and_prints_the_sway_fraction(tmp_path):
    spec = write(tmp_path, GRID_SPEC)
    r = run("sweep", "--spec", str(spec), "--out", str(tmp_path / "out"), "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert "95 % Wilson interval" in r.stdout
    import pyarrow.parquet as pq

    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(rows) == 8  # 2 x 2 x 2 grid
    n_sway = sum(row["outcome"] == "sway" for row in rows)
    assert f"{n_sway / 8:.3f} ({n_sway} of 8)" in r.stdout, r.stdout


def test_tune_never_reports_gains_worse_than_its_start(base, robot):
    """2 s runs, a budget of 4: every set CMA-ES tries falls from all four angles, where the
    paper's gains (the start) stand at two. A fall costs more than any run that stood, and
    the start is a candidate: the result is the paper's gains, evaluation 0."""
    pytest.importorskip("cma")
    from biobalance.experiments import tune as tn

    p = base.with_updates({"simulation.duration_s": 2.0})
    result = tn.tune(p, robot, budget=4, seed=0, margin_steps=1)
    falls = [sum(o == "fell" for o in h["outcomes"].values()) for h in result["history"]]
    paper = [r["outcome"] for r in result["runs"]["paper"]]
    tuned = [r["outcome"] for r in result["runs"]["tuned"]]
    assert min(falls) > paper.count("fell")  # nothing tried does as well as the start
    assert result["best_evaluation"] == 0 and tuned == paper
    assert result["best"]["kp_ankle"] == result["paper"]["kp_ankle"]
    assert "the start" in tn.report_markdown(result)
