"""Every file reader answers bad bytes with one line naming the file, never a traceback:
random bytes, a binary (non-UTF-8) file, a file cut short, brackets nested too deep, and valid
files mutated at random (bytes changed, lost, a value made odd).

In process, each reader gets every case and must read the file or raise an InputError whose
message is one line naming the file. Through the real command line (a subprocess of
``python -m biobalance.cli``), a small sample of the cases each reader refused must end in
exit 2 with one line on standard error and nothing written.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import cli_process
import numpy as np
import pytest
from stand_ins import URDF

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.identify.deviation import load_physical, read_deviation
from biobalance.experiments.identify.replay import load_log
from biobalance.experiments.sweep.spec import load_spec
from biobalance.experiments.sweep.store import finished_ids
from biobalance.experiments.sweep.twin import load_twin_spec
from biobalance.experiments.tune.checkpoint import Checkpoint, checkpoint_path
from biobalance.hardware.config import load_hardware
from biobalance.io.trajectory_csv import format_table, read_trajectory_csv
from biobalance.io.trajectory_parquet import (
    parquet_metadata,
    read_trajectory_parquet,
    write_trajectory_parquet,
)

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "src" / "biobalance" / "data"
MAESTRO = ROOT / "examples" / "hardware" / "maestro.toml"
CLI = [sys.executable, "-m", "biobalance.cli"]
N_MUTATIONS = 40  # valid files mutated at random, per reader
N_CLI = 1  # refused cases per reader through the command line (~1-2 s each)


def _mutations(valid: bytes, rng: np.random.Generator, n: int) -> Iterator[bytes]:
    yield bytes(rng.integers(0, 256, 300, dtype=np.uint8))  # random bytes
    yield b"\xff\xfe" + valid  # a UTF-16 byte order mark: binary to a UTF-8 reader
    yield valid[: len(valid) // 2]  # cut short
    yield b"[" * 5000  # nested too deeply
    yield b""  # empty
    yield b"[]\n"  # well-formed JSON of the wrong shape (malformed TOML, a CSV of no numbers)
    yield b"{}\n"
    for _ in range(n):
        b = bytearray(valid)
        for _ in range(int(rng.integers(1, 6))):
            if not b:  # all of it lost
                break
            i = int(rng.integers(0, len(b)))
            kind = int(rng.integers(0, 3))
            if kind == 0:
                b[i] = int(rng.integers(0, 256))  # a byte changed
            elif kind == 1:
                del b[i : i + int(rng.integers(1, 40))]  # some bytes lost
            else:  # a line duplicated or a value made odd
                odd = [b"nan", b"inf", b"true", b"-1e308", b"\n[x]\n", b'"', b"\x00", b"\xc3", b","]
                b[i:i] = odd[int(rng.integers(len(odd)))]
        yield bytes(b)


# --- the valid files each reader's cases start from ------------------------------------------


def _copy(src: Path, name: str) -> Callable[[Path, Path], None]:
    def make(case: Path, runs: Path) -> None:
        shutil.copyfile(src, case / name)

    return make


def _twin_spec(case: Path, runs: Path) -> None:
    """A robot sweep spec whose hardware file is found from anywhere, four trials."""
    text = (ROOT / "examples" / "sweeps" / "robot-robust.toml").read_text()
    text = text.replace('"../hardware/maestro.toml"', json.dumps(str(MAESTRO)))
    (case / "spec.toml").write_text(text.replace("n = 1000", "n = 4"))


def _truth_json(case: Path, runs: Path) -> None:
    """A deviation as ``emulate --truth`` writes it (JSON, flat dotted names)."""
    dev = read_deviation(ROOT / "examples" / "deviations" / "ankle-bias.toml")
    doc = {"deviation": {**dev.values, "slack_error_deg": list(dev.slack_error_deg)}}
    (case / "truth.json").write_text(json.dumps(doc, indent=2))


def _checkpoint(case: Path, runs: Path) -> None:
    """What an interrupted tune into ``case/out`` left: five trials' results."""
    summary = {"outcome": "sway", "t_end_s": 0.05, "ankle_max_deg": 1.25, "fell": False}
    lines = [json.dumps({"key": f"{i:064x}", "summary": summary}) for i in range(5)]
    checkpoint_path(case / "out").write_text("\n".join(lines) + "\n")


def _folder(name: str) -> Callable[[Path, Path], None]:
    def make(case: Path, runs: Path) -> None:
        shutil.copytree(runs / name, case / name)

    return make


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """A run folder as ``simulate`` writes it (``run``: trajectory.csv, summary.json,
    ground_reaction.csv; 50 ms of a sway, made up), the same run in Parquet (``pq``:
    trajectory.parquet, summary.json), a hardware run's log (``log``: 2.5 s of pulses at
    10 Hz), a sweep's folder (``sweep``: results.parquet, sweep.json) and an interrupted
    sweep (``resume``) to mutate."""
    pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    from biobalance.analysis.ground import REACTION_COLUMNS
    from biobalance.trajectory import COLUMNS

    root = tmp_path_factory.mktemp("runs")
    rng = np.random.default_rng(0)
    t = np.arange(51) * 1e-3
    run = root / "run"
    run.mkdir()
    log_of_run = rng.normal(0.0, 0.01, (len(t), len(COLUMNS)))
    log_of_run[:, COLUMNS.index("t")] = t
    (run / "trajectory.csv").write_text(format_table(log_of_run, COLUMNS))
    reaction = np.column_stack([t, rng.normal(0.0, 1.0, (len(t), len(REACTION_COLUMNS)))])
    (run / "ground_reaction.csv").write_text(format_table(reaction, ("t", *REACTION_COLUMNS)))
    robot = load_robot()
    summary = {
        "outcome": "sway",
        "t_end_s": 0.05,
        "ankle_max_deg": 0.56,
        "sway_period_s": None,
        "robot": {"path": str(robot.path), "sha256": robot.sha256},
        "params": {},
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")

    hw = load_hardware(MAESTRO)
    cols = ["t", "q_ankle", "q_knee", "q_hip", "period_s"]
    cols += [f"pulse_{s.name}" for s in hw.servos] + ["t_sent_s"]
    n = 25
    log = np.zeros((n, len(cols)))
    log[:, 0] = log[:, -1] = np.arange(n) * 0.1
    log[:, 4] = 0.1
    log[:, 1:4] = rng.normal(0.0, 0.01, (n, 3))
    log[:, 5:-1] = 1500 + rng.integers(-50, 50, (n, len(hw.servos)))
    (root / "log").mkdir()
    (root / "log" / "trajectory.csv").write_text(format_table(log, cols))
    (root / "pq").mkdir()
    write_trajectory_parquet(
        root / "pq" / "trajectory.parquet",
        SimpleNamespace(log=log_of_run, columns=COLUMNS),
        summary,
    )
    (root / "pq" / "summary.json").write_text((run / "summary.json").read_text())
    _sweep_folder(root / "sweep")
    _interrupted_sweep(root / "resume")
    load_log(root / "log", hw)  # valid as they are
    _animation_run(run)
    _run_data(root / "pq")
    return root


SWEEP_SPEC = '[base]\nsimulation.duration_s = 0.02\n\n[grid]\n"plant.friction" = [0.5, 0.6]\n'


def _interrupted_sweep(folder: Path) -> None:
    """What an interrupted two-trial sweep leaves (``resume``: spec.toml beside the sweep's
    folder ``sw``, its sweep.json and two part files, no results.parquet yet)."""
    from biobalance.experiments.sweep import run_sweep

    folder.mkdir()
    (folder / "spec.toml").write_text(SWEEP_SPEC)
    robot = load_robot()
    spec = load_spec(folder / "spec.toml", load_params(), robot)  # as the command loads it
    run_sweep(spec, robot, folder / "sw", workers=1, chunk=1)
    (folder / "sw" / "results.parquet").unlink()
    for f in ("sw/summary.md", "sw/heatmap.png", ".sw.lock"):  # the lock: this process's
        (folder / f).unlink(missing_ok=True)


def _sweep_folder(folder: Path) -> None:
    """A finished sweep's folder: results.parquet (four trials) and sweep.json."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir()
    table = pa.table(
        {
            "trial_id": [f"{i:08x}" for i in range(4)],
            "trial_index": list(range(4)),
            "plant.friction": [0.4, 0.5, 0.6, 0.7],
            "outcome": ["sway", "fell", "settled", "sway"],
            "ankle_max_deg": [1.5, None, 0.2, 1.7],
        }
    )
    pq.write_table(table, folder / "results.parquet")
    (folder / "sweep.json").write_text(json.dumps({"n_trials": 4, "spec_hash": "ab"}, indent=2))


@dataclass(frozen=True)
class Reader:
    """A file reader: the file it reads (relative to a case's folder), how to make the valid
    one, the reader (or readers) in process, and the command that reads it (``{c}``: the
    case's folder; None: the Python API's reader only)."""

    file: str
    make: Callable[[Path, Path], None]
    read: Callable[[Path], Any] | tuple[Callable[[Path], Any], ...]  # each gets every case
    cli: tuple[str, ...] | None
    names: str = ""  # what a refusal names, if not the file: a folder it is part of


def _hw():
    return load_hardware(MAESTRO)


READERS = {
    "params": Reader(
        "params.toml",
        _copy(DATA / "params.toml", "params.toml"),
        lambda c: load_params(c / "params.toml"),
        ("params", "--params", "{c}/params.toml"),
    ),
    "robot": Reader(
        "robot.xml",
        _copy(DATA / "robot.xml", "robot.xml"),
        lambda c: load_robot(c / "robot.xml"),
        ("simulate", "--robot", "{c}/robot.xml", "--duration", "0.05", "--out", "{c}/out"),
    ),
    "robot (URDF)": Reader(
        "robot.urdf",
        lambda case, runs: (case / "robot.urdf").write_text(URDF),
        lambda c: load_robot(c / "robot.urdf"),
        ("simulate", "--robot", "{c}/robot.urdf", "--duration", "0.05", "--out", "{c}/out"),
    ),
    "hardware": Reader(
        "hw.toml",
        _copy(MAESTRO, "hw.toml"),
        lambda c: load_hardware(c / "hw.toml"),
        ("pipeline", "--hardware", "{c}/hw.toml", "--torque", "0.1,0,0"),
    ),
    "sweep spec": Reader(
        "spec.toml",
        _copy(ROOT / "examples" / "sweeps" / "gains.toml", "spec.toml"),
        lambda c: load_spec(c / "spec.toml", load_params()),
        ("sweep", "--spec", "{c}/spec.toml", "--out", "{c}/out"),
    ),
    "robot sweep spec": Reader(
        "spec.toml",
        _twin_spec,
        lambda c: load_spec(c / "spec.toml", load_params()),
        ("sweep", "--spec", "{c}/spec.toml", "--out", "{c}/out"),
    ),
    "tune spec": Reader(
        "spec.toml",
        _twin_spec,
        lambda c: load_twin_spec(c / "spec.toml", load_params()),
        ("tune", "--spec", "{c}/spec.toml", "--budget", "2", "--out", "{c}/out"),
    ),
    "deviation": Reader(
        "dev.toml",
        _copy(ROOT / "examples" / "deviations" / "ankle-bias.toml", "dev.toml"),
        (lambda c: read_deviation(c / "dev.toml"), lambda c: load_physical(c / "dev.toml", _hw())),
        (
            "simulate",
            "--actuators",
            "servo",
            "--hardware",
            str(MAESTRO),
            "--physical",
            "{c}/dev.toml",
            "--duration",
            "0.05",
            "--out",
            "{c}/out",
        ),
    ),
    "deviation (JSON)": Reader(
        "truth.json",
        _truth_json,
        (
            lambda c: read_deviation(c / "truth.json"),
            lambda c: load_physical(c / "truth.json", _hw()),
        ),
        (
            "simulate",
            "--actuators",
            "servo",
            "--hardware",
            str(MAESTRO),
            "--physical",
            "{c}/truth.json",
            "--duration",
            "0.05",
            "--out",
            "{c}/out",
        ),
    ),
    "tune checkpoint": Reader(
        ".out.tune-checkpoint.jsonl",
        _checkpoint,
        lambda c: Checkpoint(checkpoint_path(c / "out"), resume=True),
        ("tune", "--resume", "--budget", "2", "--duration", "0.05", "--out", "{c}/out"),
    ),
    "trajectory.csv": Reader(
        "run/trajectory.csv",
        _folder("run"),
        (
            lambda c: read_trajectory_csv(c / "run"),
            lambda c: _animation_run(c / "run"),
            lambda c: _run_data(c / "run"),
        ),
        ("animate", "{c}/run", "--out", "{c}/out.gif"),
    ),
    "summary.json": Reader(
        "run/summary.json",
        _folder("run"),
        (lambda c: _animation_run(c / "run"), lambda c: _run_data(c / "run")),
        ("view", "{c}/run", "--save", "{c}/out.rrd"),
    ),
    "ground_reaction.csv": Reader(
        "run/ground_reaction.csv",
        _folder("run"),
        lambda c: _recording(c / "run", c / "out.rrd"),
        ("view", "{c}/run", "--save", "{c}/out.rrd"),
    ),
    "run log": Reader(
        "log/trajectory.csv",
        _folder("log"),
        lambda c: load_log(c / "log", _hw()),
        ("identify", "--log", "{c}/log", "--hardware", str(MAESTRO), "--out", "{c}/out.toml"),
    ),
    "sweep part": Reader(
        "resume/sw/parts/part-000000000-000000000.parquet",
        _folder("resume"),
        (lambda c: finished_ids(c / "resume" / "sw"), lambda c: _sweep_data(c / "resume" / "sw")),
        ("sweep", "--spec", "{c}/resume/spec.toml", "--out", "{c}/resume/sw"),
    ),
    "sweep.json (resume)": Reader(
        "resume/sw/sweep.json",
        _folder("resume"),
        lambda c: _prepare_resume(c / "resume"),
        ("sweep", "--spec", "{c}/resume/spec.toml", "--out", "{c}/resume/sw"),
        names="resume/sw",  # a hash changed is another sweep's folder: the folder is named
    ),
    # read by the Python API only (biobalance.load_run, load_sweep, read_trajectory_parquet)
    "trajectory.parquet": Reader(
        "pq/trajectory.parquet",
        _folder("pq"),
        (
            lambda c: read_trajectory_parquet(c / "pq"),
            lambda c: parquet_metadata(c / "pq" / "trajectory.parquet"),
            lambda c: _run_data(c / "pq"),
        ),
        None,
    ),
    "results.parquet": Reader(
        "sweep/results.parquet", _folder("sweep"), lambda c: _sweep_data(c / "sweep"), None
    ),
    "sweep.json": Reader(
        "sweep/sweep.json", _folder("sweep"), lambda c: _sweep_data(c / "sweep"), None
    ),
}


def _animation_run(folder: Path) -> Any:
    from biobalance.report.animation.run_folder import load_run

    return load_run(folder)


def _run_data(folder: Path) -> Any:
    from biobalance.io.run_data import load_run

    return load_run(folder)


def _sweep_data(folder: Path) -> Any:
    from biobalance.io.run_data import load_sweep

    return load_sweep(folder)


def _prepare_resume(folder: Path) -> None:
    """What a resumed sweep checks of its folder (its sweep.json: the spec's hash)."""
    from biobalance.experiments.sweep.store import prepare_folder

    prepare_folder(folder / "sw", load_spec(folder / "spec.toml", load_params(), load_robot()))


def _recording(folder: Path, save: Path) -> Any:
    pytest.importorskip("rerun")
    from biobalance.report.rerun import record_run_folder

    return record_run_folder(folder, save=save)


def _cases(what: str, tmp_path: Path, runs: Path) -> Iterator[tuple[int, Path, bytes]]:
    """Each case's folder, the file mutated in it (case index, folder, its bytes)."""
    reader = READERS[what]
    valid_dir = tmp_path / "valid"
    valid_dir.mkdir()
    reader.make(valid_dir, runs)
    valid = (valid_dir / reader.file).read_bytes()
    rng = np.random.default_rng(sum(map(ord, what)))
    for k, data in enumerate(_mutations(valid, rng, N_MUTATIONS)):
        case = tmp_path / f"case{k}"
        shutil.copytree(valid_dir, case)
        (case / reader.file).write_bytes(data)
        yield k, case, data


def _named(reader: Reader) -> str:
    return reader.names or Path(reader.file).name


def _refused(what: str, case: Path, data: bytes) -> bool:
    """Whether a reader refused the case (in one line naming the file); a pytest failure for
    anything else one raised."""
    reader = READERS[what]
    reads = reader.read if isinstance(reader.read, tuple) else (reader.read,)
    refused = False
    for i, read in enumerate(reads):
        try:
            read(case)
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg.strip(), (what, i, msg)
            assert _named(reader) in msg, (what, i, msg)  # names the file
            refused = True
        except Exception as exc:  # anything else is a traceback for the user
            pytest.fail(f"{what} [{i}]: {type(exc).__name__}: {exc}\n{data[:200]!r}")
    return refused


@pytest.mark.parametrize("what", list(READERS))
def test_every_reader_gives_one_line_naming_the_file_for_bad_bytes(tmp_path, runs, what):
    refused = [k for k, case, data in _cases(what, tmp_path, runs) if _refused(what, case, data)]
    assert len(refused) >= 5, (what, refused)  # the random, binary and empty files at least


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize(
    "what",
    [w for w, r in READERS.items() if r.cli is not None],
)
def test_the_command_that_reads_it_exits_2_with_one_line(tmp_path, runs, what):
    """A case the reader refused, drawn at random, through the command: exit 2, one
    ``error:`` line naming the file, no traceback, nothing written."""
    reader = READERS[what]
    refused = [(k, c) for k, c, d in _cases(what, tmp_path, runs) if _refused(what, c, d)]
    rng = np.random.default_rng(sum(map(ord, what)))
    for i in rng.choice(len(refused), N_CLI, replace=False):
        k, case = refused[i]
        before = _files(case)
        argv = [a.replace("{c}", str(case)) for a in reader.cli]
        r = cli_process.run([*CLI, *argv], capture_output=True, text=True, timeout=120, cwd=case)
        err = r.stderr.strip()
        assert r.returncode == 2, (what, k, r.returncode, err)
        assert "\n" not in err and err.startswith("error: "), (what, k, err)
        assert "Traceback" not in err and _named(reader) in err, (what, k, err)
        assert _files(case) == before, (what, k)  # nothing written, nothing changed


def test_a_trajectory_csv_with_only_its_header_is_one_line_from_animate(tmp_path, runs):
    """No rows: numpy's warning ("loadtxt: input contained no data") stays off stderr, which
    holds the one refusal."""
    shutil.copytree(runs / "run", tmp_path / "run")
    csv = tmp_path / "run" / "trajectory.csv"
    csv.write_text(csv.read_text().splitlines()[0] + "\n")
    argv = ["animate", str(tmp_path / "run"), "--out", str(tmp_path / "out.gif")]
    r = cli_process.run([*CLI, *argv], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr == f"error: {csv}: no samples after the header\n"
    assert not (tmp_path / "out.gif").exists()
