"""The command line at its edges, tried as a new user would: output paths, reused folders,
values that must be refused, missing extras, what summary.json and the reports say. Each case
runs the command in a subprocess and checks the exit code, the one line on stderr and that
nothing was written."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import cli_process
import numpy as np
import pytest

from biobalance.config.errors import InputError

CLI = [sys.executable, "-m", "biobalance.cli"]
SHORT = ["--duration", "0.05"]


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return cli_process.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def one_error_line(r: subprocess.CompletedProcess, needle: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ") and needle in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    return lines[0]


# --- output paths, checked before computing --------------------------------------------------


def test_out_is_an_existing_file(tmp_path):
    f = tmp_path / "run"
    f.write_text("mine")
    one_error_line(run("simulate", "--out", str(f), *SHORT), "is a file, not a folder")
    assert f.read_text() == "mine"


def test_out_below_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    one_error_line(run("simulate", "--out", str(f / "run"), *SHORT), "is a file, not a folder")


def test_out_in_a_folder_that_cannot_be_written(tmp_path):
    # /proc takes no new folders, even for root (a chmod 0555 folder does not stop root).
    one_error_line(run("simulate", "--out", "/proc/biobalance-test/run", *SHORT), "cannot write")
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            one_error_line(run("simulate", "--out", str(ro / "run"), *SHORT), "cannot write")
        finally:
            ro.chmod(0o755)


@pytest.mark.parametrize(
    "args",
    [
        ["tune", "--budget", "2"],
        ["reproduce", "--duration", "0.05"],
        ["diagnose", "--duration", "0.05"],
        ["sweep", "--spec", str(Path(__file__).parents[2] / "examples/sweeps/gains.toml")],
    ],
    ids=["tune", "reproduce", "diagnose", "sweep"],
)
def test_every_folder_command_checks_out_first(tmp_path, args):
    f = tmp_path / "out"
    f.write_text("")
    start = time.perf_counter()
    one_error_line(run(*args, "--out", str(f)), "is a file, not a folder")
    assert time.perf_counter() - start < 60  # refused before the work, not after it


def test_animate_checks_its_file_first(tmp_path):
    one_error_line(run("animate", str(tmp_path), "--out", "/proc/nope/a.gif"), "cannot write")


def test_no_room_on_disk_is_refused_before_the_run(tmp_path):
    from biobalance.io.out_path import check_out_dir

    with pytest.raises(InputError, match="MiB free"):
        check_out_dir(tmp_path / "run", need_bytes=2**62)
    assert not (tmp_path / "run").exists()


def test_sigterm_while_writing_leaves_no_temporary_file(tmp_path):
    """A writer stopped by SIGTERM mid-file: neither the file nor its hidden .tmp stays."""
    script = textwrap.dedent(
        f"""
        import os, time
        from pathlib import Path
        import biobalance.io.atomic as atomic
        real = os.fdopen
        class Slow:
            def __init__(self, f): self.f = f
            def __enter__(self): return self
            def __exit__(self, *a): self.f.close()
            def write(self, data):
                self.f.write(data[:10]); self.f.flush()
                print("writing", flush=True)
                time.sleep(30)
        os.fdopen = lambda fd, mode: Slow(real(fd, mode))
        atomic.atomic_write(Path({str(tmp_path / "trajectory.csv")!r}), "x" * 1000)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    assert any(p.name.startswith(".trajectory.csv.") for p in tmp_path.iterdir())
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


# --- reused run folders ------------------------------------------------------------------------


def test_a_folder_with_another_run_needs_overwrite_then_is_replaced_whole(tmp_path):
    from biobalance.io.out_path import MARKER, write_marker

    out = tmp_path / "c"
    out.mkdir()
    write_marker(out, "simulate")  # what makes it a run
    (out / "summary.json").write_text("{}")
    (out / "trajectory.png").write_bytes(b"old")
    (out / "ground_reaction.csv").write_text("old")
    one_error_line(run("simulate", "--out", str(out), *SHORT), "--overwrite")
    assert (out / "trajectory.png").read_bytes() == b"old"
    r = run("simulate", "--out", str(out), *SHORT, "--feet", "contact", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "summary.json", "trajectory.csv"]
    # nothing left beside it: no new or old folder, no lock file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]


def test_overwrite_never_empties_a_folder_biobalance_did_not_write(tmp_path):
    """A repository with a report.md: common file names do not make it a run."""
    p = tmp_path / "p"
    (p / ".git").mkdir(parents=True)
    (p / "src").mkdir()
    (p / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (p / "report.md").write_text("x\n")
    one_error_line(run("simulate", "--out", str(p), *SHORT, "--overwrite"), "holds no")
    assert (p / ".git" / "HEAD").read_text() == "ref: refs/heads/main\n"
    assert sorted(x.name for x in p.iterdir()) == [".git", "report.md", "src"]


def test_ctrl_c_during_an_overwrite_keeps_the_old_run(tmp_path):
    """The new run is written beside the old one and swapped in at the end: interrupted
    before (here: while writing its summary), the old run is still there, whole."""
    import textwrap

    from biobalance.io.out_path import MARKER, write_marker

    out = tmp_path / "c"
    out.mkdir()
    write_marker(out, "simulate")
    (out / "summary.json").write_text('{"old": true}')
    script = textwrap.dedent(
        f"""
        import sys
        import biobalance.io.run_folder as rf
        real = rf.write_run
        def interrupted(folder, *a, **k):
            real(folder, *a, **k)
            raise KeyboardInterrupt
        rf.write_run = interrupted
        from biobalance.cli.main import main
        sys.argv = ["biobalance", "simulate", "--out", {str(out)!r}, "--overwrite",
                    *{list(SHORT)!r}]
        main()
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    assert (out / "summary.json").read_text() == '{"old": true}'
    assert sorted(x.name for x in out.iterdir()) == [MARKER, "summary.json"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c"]  # no new folder left


def test_a_second_writer_on_one_folder_is_refused(tmp_path):
    from biobalance.io.out_path import claim_out_dir

    out = tmp_path / "o"
    first = claim_out_dir(out, command="simulate")  # another process, as far as flock goes
    try:
        one_error_line(run("simulate", "--out", str(out), *SHORT), "another biobalance process")
    finally:
        first.release()
    assert not out.exists()


def test_a_non_empty_folder_without_a_run_is_refused(tmp_path):
    (tmp_path / "thesis.tex").write_text("keep me")
    one_error_line(run("simulate", "--out", str(tmp_path), *SHORT, "--overwrite"), "holds no")
    assert (tmp_path / "thesis.tex").read_text() == "keep me"


# --- values that must be refused ---------------------------------------------------------------


@pytest.mark.parametrize("kp", ["[true, 185.0, 0.0]", '["185", 185.0, 0.0]'])
def test_parameter_values_are_typed_strictly(tmp_path, kp):
    f = tmp_path / "p.toml"
    f.write_text(f"[controller]\nkp = {kp}\n")
    one_error_line(
        run("simulate", "--out", str(tmp_path / "o"), "--params", str(f)), "controller.kp"
    )
    assert not (tmp_path / "o").exists()


def test_toml_integers_still_count_as_floats():
    from biobalance.config.params import load_params

    p = load_params().with_updates({"controller.kp": [185, 185, 0], "suspension.slack_m": 0})
    assert p.controller.kp == [185.0, 185.0, 0.0]
    with pytest.raises(InputError, match=r"muscles\.passive"):
        load_params().with_updates({"muscles.passive": 1})
    with pytest.raises(InputError, match="noise_seed"):
        load_params().with_updates({"disturbances.noise_seed": 1.5})


def test_a_run_too_long_for_memory_is_refused_naming_the_limit(tmp_path):
    line = one_error_line(
        run("simulate", "--out", str(tmp_path / "o"), "--duration", "1e9"), "--duration 1e+09"
    )
    assert "memory" in line and "available" in line
    assert not (tmp_path / "o").exists()


def test_an_initial_angle_beyond_the_fall_angle_is_refused(tmp_path):
    line = one_error_line(
        run("simulate", "--out", str(tmp_path / "o"), "--ic-ankle", "100"), "--ic-ankle 100"
    )
    assert "fall angle 45 deg" in line  # simulation.fall_angle_deg of data/params.toml


def test_errors_name_the_option_typed(tmp_path):
    line = one_error_line(run("simulate", "--out", str(tmp_path / "o"), "--duration", "-1"), "")
    assert line.startswith("error: --duration -1: ") and "simulation.duration_s" not in line


@pytest.mark.parametrize(
    ("xml", "where"),
    [
        ('<mujoco><worldbody><body>\n<joint name="ankle"\n</worldbody></mujoco>', ":3:"),
        (
            '<mujoco>\n<worldbody><body><joint name="a" type="hing"/></body></worldbody></mujoco>',
            ":2:",
        ),
    ],
    ids=["not-well-formed", "bad-attribute"],
)
def test_robot_xml_errors_are_one_readable_line(tmp_path, xml, where):
    f = tmp_path / "r.xml"
    f.write_text(xml)
    line = one_error_line(run("simulate", "--out", str(tmp_path / "o"), "--robot", str(f)), where)
    assert "XML_ERROR" not in line and "ErrorID" not in line and str(f) in line


# --- first contact -------------------------------------------------------------------------------


def test_the_notes_on_stderr_are_one_line_each_at_any_terminal_width(tmp_path):
    """simulate's notes (the hardware file's gains, the stiffness verdict) are whole lines,
    as run's are: a narrow terminal wraps them, the program does not."""
    from biobalance.hardware.config import example_path

    r = cli_process.run(
        [*CLI, "simulate", "--out", str(tmp_path / "o"), *SHORT, "--actuators", "servo",
         "--hardware", str(example_path("maestro"))],
        capture_output=True, text=True, timeout=300, env={**os.environ, "COLUMNS": "60"},
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("gains from maestro.toml") and lines[0].endswith("another set)")
    assert lines[1].startswith("The ankle's springs") and lines[1].endswith(
        "(held by the springs)."
    )


def test_summary_records_the_engine_that_ran_and_gains_by_name(tmp_path):
    r = run("simulate", "--out", str(tmp_path / "a"), *SHORT, "--gains", "searched")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["engine"] == "batch"  # auto, resolved: fixed feet, the muscle model, a chain
    # the searched set as the README and config/gains.py state it: Kp = diag(12.5, 185, 0)
    assert s["params"]["controller"]["kp"] == [12.5, 185.0, 0.0]
    assert s["params"]["controller"]["kd_over_kp"] == 0.2
    r = run("simulate", "--out", str(tmp_path / "b"), *SHORT, "--feet", "contact")
    # contact: the compiled MuJoCo loop
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["engine"] == "compiled"
    # sampled muscles: not the batch engine's case; the compiled MuJoCo loop's
    r = run("simulate", "--out", str(tmp_path / "d"), *SHORT, "--muscles", "sampled")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "d" / "summary.json").read_text())["engine"] == "compiled"
    one_error_line(run("simulate", "--out", str(tmp_path / "c"), "--gains", "mine"), "paper")


def test_the_paper_gains_are_those_of_its_appendix_a():
    """Paper App. A: Kp = diag(185, 185, 0), Kd = 0.75 Kp, wherever the package names them."""
    from biobalance.config.gains import gain_updates
    from biobalance.config.params import load_params
    from biobalance.experiments.paper import PAPER_GAINS
    from biobalance.experiments.tune import Gains

    app_a = {"controller.kp": [185.0, 185.0, 0.0], "controller.kd_over_kp": 0.75}
    assert gain_updates("paper") == app_a
    assert Gains.paper().updates() == app_a
    assert PAPER_GAINS == {
        "kp_ankle": 185.0,
        "kp_knee": 185.0,
        "kp_hip": 0.0,
        "controller.kp[0]": 185.0,
        "controller.kp[1]": 185.0,
        "controller.kp[2]": 0.0,
        "controller.kd_over_kp": 0.75,
    }
    c = load_params().controller  # the defaults are the paper's
    assert (list(c.kp), c.kd_over_kp) == (app_a["controller.kp"], 0.75)


def test_parquet_log_has_the_csv_columns(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    for fmt in ("csv", "parquet"):
        r = run("simulate", "--out", str(tmp_path / fmt), *SHORT, "--format", fmt)
        assert r.returncode == 0, r.stderr
    header = (tmp_path / "csv" / "trajectory.csv").read_text().splitlines()[0].split(",")
    table = pq.read_table(tmp_path / "parquet" / "trajectory.parquet")
    assert table.column_names == header
    csv = np.loadtxt(tmp_path / "csv" / "trajectory.csv", delimiter=",", skiprows=1)
    data = np.column_stack([table.column(c).to_numpy() for c in header])
    np.testing.assert_allclose(data, csv, rtol=1e-9, atol=1e-300)  # CSV keeps 10 digits
    assert not (tmp_path / "parquet" / "trajectory.csv").exists()


def test_params_file_prints_as_toml_with_its_keys_marked(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text("[controller]\nkp = [12.5, 185, 0]\n[simulation]\nduration_s = 3\n")
    r = run("params", "--params", str(f))
    assert r.returncode == 0, r.stderr
    doc = tomllib.loads(r.stdout)
    assert doc["controller"]["kp"] == [12.5, 185.0, 0.0] and doc["simulation"]["duration_s"] == 3
    marked = [ln.split("=")[0].strip() for ln in r.stdout.splitlines() if "set by mine.toml" in ln]
    assert marked == ["kp", "duration_s"]


def test_report_cells_are_readable():
    from biobalance.report.format import fmt, sig

    assert fmt(math.nan, 3, unit="deg") == "-"
    assert fmt(1.5, 2, unit="deg") == "1.50 deg"
    assert sig(8.684e-17) == "8.684e-17"
    assert sig(0.012345) == "0.01235" and sig(1234.5) == "1234"


# --- a missing optional package is one line, exit 2 ----------------------------------------------

BLOCK = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == {module!r}:
            raise ImportError("hidden by the test")
sys.meta_path.insert(0, Block())
from biobalance.cli.main import main
sys.argv = ["biobalance", *{args!r}]
main()
"""


@pytest.mark.parametrize(
    ("module", "args"),
    [
        ("pyarrow", ["simulate", "--format", "parquet", "--duration", "0.05"]),
        ("cma", ["tune", "--budget", "2"]),
        (
            "pyarrow",
            ["sweep", "--spec", str(Path(__file__).parents[2] / "examples/sweeps/gains.toml")],
        ),
    ],
    ids=["simulate-parquet", "tune", "sweep"],
)
def test_missing_extra_names_the_pip_install(tmp_path, module, args):
    out = tmp_path / "o"
    code = BLOCK.format(module=module, args=[*args, "--out", str(out)])
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    line = one_error_line(r, "pip install 'biobalance[sweep]'")
    assert module in line
    assert not out.exists()


README = (Path(__file__).parents[2] / "README.md").read_text()


def _readme_command(start: str) -> list[str]:
    line = next(ln for ln in README.splitlines() if ln.startswith(start))
    return line.split("#")[0].split()[1:]


def test_readme_first_example_sways(tmp_path):
    """The README's first command, as written (in a fresh folder), shows the sway."""
    args = _readme_command("biobalance simulate --gains searched")
    r = run(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = Path(tmp_path, args[args.index("--out") + 1])
    assert json.loads((out / "summary.json").read_text())["outcome"] == "sway"
    assert (out / "trajectory.png").exists()


def test_readme_batch_parquet_example_runs(tmp_path):
    pytest.importorskip("pyarrow")
    args = _readme_command("biobalance simulate --out runs/e")
    r = run(*args, "--duration", "0.5", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "runs/e/summary.json").read_text())
    assert s["engine"] == "batch" and (tmp_path / "runs/e/trajectory.parquet").exists()


def test_identify_never_writes_over_an_input_or_an_existing_file(tmp_path):
    import shutil

    from biobalance.hardware.config import example_path

    hw = tmp_path / "maestro.toml"
    shutil.copy(example_path("maestro"), hw)
    before = hw.read_bytes()
    log = tmp_path / "log"
    log.mkdir()
    one_error_line(
        run("identify", "--log", str(log), "--hardware", str(hw), "--out", str(hw)),
        "is one of the inputs",
    )
    one_error_line(
        run("identify", "--log", str(log), "--hardware", str(hw), "--out",
            str(log / "trajectory.csv")),
        "is one of the inputs",
    )  # fmt: skip
    assert hw.read_bytes() == before
    (tmp_path / "id.toml").write_text("keep = 1\n")
    one_error_line(
        run("identify", "--log", str(log), "--hardware", str(hw), "--out",
            str(tmp_path / "id.toml")),
        "exists; give --overwrite",
    )  # fmt: skip
    assert (tmp_path / "id.toml").read_text() == "keep = 1\n"


def test_sizes_are_checked_before_anything_is_allocated_or_written(tmp_path):
    """A duration of 1e9 s in a sweep spec or to tune, and animate --fps 1e9: one line each,
    exit 2, and the sweep leaves no sweep.json or parts/ behind."""
    spec = (Path(__file__).resolve().parents[2] / "examples/sweeps/gains.toml").read_text()
    assert "simulation.duration_s = 20.0" in spec
    big = tmp_path / "big.toml"
    big.write_text(spec.replace("simulation.duration_s = 20.0", "simulation.duration_s = 1e9"))
    one_error_line(run("sweep", "--spec", str(big), "--out", str(tmp_path / "s")), "memory")
    assert not (tmp_path / "s").exists()
    one_error_line(run("tune", "--duration", "1e9", "--out", str(tmp_path / "t")), "memory")
    assert not (tmp_path / "t").exists()
    one_error_line(
        run("animate", str(tmp_path), "--fps", "1e9", "--out", str(tmp_path / "a.gif")), "--fps"
    )
    assert not (tmp_path / "a.gif").exists()
