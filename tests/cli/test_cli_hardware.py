"""``run`` and ``calibrate`` close the serial port on every way out (cli/hardware.py)."""

from __future__ import annotations

import cli_process
import pytest

from biobalance.cli import hardware as cli
from biobalance.config.errors import InputError
from biobalance.hardware import link
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import example_path


class Line(NullPort):
    """A port that records whether it was closed."""

    closed = False

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def line(monkeypatch):
    port = Line()
    monkeypatch.setattr(link, "open_serial", lambda *_a: port)
    return port


def _fail(*_a, **_k):
    raise InputError("hardware: no potentiometer for ankle")


def test_run_closes_the_port_when_setup_fails_after_opening_it(line, monkeypatch, tmp_path):
    monkeypatch.setattr(link, "MaestroPots", _fail)
    with pytest.raises(InputError, match="no potentiometer"):
        cli.run(
            example_path("maestro"),
            duration=0.1,
            log=tmp_path / "log",
            port="/dev/robot",
            command_rate=50.0,
        )
    assert line.closed


def test_calibrate_closes_the_port_when_reading_fails(line, monkeypatch):
    monkeypatch.setattr(link, "raw_counts_reader", _fail)
    with pytest.raises(InputError, match="no potentiometer"):
        cli.calibrate(example_path("maestro"), port="/dev/robot")
    assert line.closed


def test_calibrate_closes_the_port_on_ctrl_c(line, monkeypatch):
    def interrupted(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "calibration_toml", interrupted)
    with pytest.raises(KeyboardInterrupt):
        cli.calibrate(example_path("maestro"), port="/dev/robot")
    assert line.closed


def test_dry_run_at_a_rate_the_plant_step_does_not_divide(tmp_path):
    """The robot runs at any rate: 300 Hz (not a divisor of the simulation's 2 kHz plant
    step) must not be refused by the simulation's step check."""
    import sys

    out = tmp_path / "dry"
    r = cli_process.run(
        [
            sys.executable,
            "-m",
            "biobalance.cli",
            "run",
            "--hardware",
            str(example_path("maestro")),
            "--dry-run",
            "--duration",
            "0.05",
            "--rate",
            "300",
            "--command-rate",
            "50",
            "--log",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert (out / "trajectory.csv").exists()


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--watchdog-ms", "inf", "--watchdog-ms: watchdog inf ms is not in 1-500 ms"),
        ("--watchdog-ms", "0", "--watchdog-ms: watchdog 0 ms is not in 1-500 ms"),
        ("--watchdog-ms", "501", "--watchdog-ms: watchdog 501 ms is not in 1-500 ms"),
        ("--joint-limit-deg", "1e9", "--joint-limit-deg 1e+09 is not in (0, 90] deg"),
        ("--joint-limit-deg", "-5", "--joint-limit-deg -5 is not in (0, 90] deg"),
        ("--joint-limit-deg", "nan", "--joint-limit-deg nan is not in (0, 90] deg"),
        ("--duration", "nan", "--duration: duration nan s is not in (0, 3600] s"),
        ("--duration", "1e9", "--duration: duration 1e+09 s is not in (0, 3600] s"),
        ("--rate", "inf", "--rate: rate inf Hz is not in (0, 10000] Hz"),
        ("--gain-scale", "nan", "--gain-scale nan is not a finite number >= 0"),
    ],
)
def test_run_refuses_safety_options_outside_their_range(tmp_path, option, value, says):
    import sys

    args = {"--duration": "0.1", option: value}
    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "run", "--hardware",
         str(example_path("maestro")), "--dry-run", "--log", str(tmp_path / "log"),
         *[x for kv in args.items() for x in kv]],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: run: {says}"), line
    assert not (tmp_path / "log").exists()


def test_run_says_the_effective_watchdog(tmp_path):
    import sys

    r = cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "run", "--hardware",
         str(example_path("maestro")), "--dry-run", "--log", str(tmp_path / "log"),
         "--duration", "0.02", "--watchdog-ms", "20", "--joint-limit-deg", "25"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "sensor watchdog 20 ms on the wall clock; joint limit 25 deg" in r.stderr


def _dry_run(log, *extra):
    import sys

    return cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "run", "--hardware",
         str(example_path("maestro")), "--dry-run", "--log", str(log), "--duration", "0.02",
         *extra],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_run_log_refuses_an_existing_run_and_overwrite_replaces_it_whole(tmp_path):
    from biobalance.io.out_path import MARKER, write_marker

    log = tmp_path / "l"
    log.mkdir()
    write_marker(log, "simulate")  # a simulate folder: its summary must not stay beside
    (log / "summary.json").write_text('{"stale": true}')
    r = _dry_run(log)
    assert r.returncode == 2 and "holds another run; give --overwrite" in r.stderr
    assert (log / "summary.json").exists()
    r = _dry_run(log, "--overwrite")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in log.iterdir()) == [MARKER, "timing.json", "trajectory.csv"]


def test_run_log_refuses_a_folder_another_writer_holds(tmp_path):
    from biobalance.io.out_path import claim_out_dir

    held = claim_out_dir(tmp_path / "l", command="run", option="--log")
    try:
        r = _dry_run(tmp_path / "l")
    finally:
        held.release()
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error: --log ") and "another biobalance process" in r.stderr
    assert not (tmp_path / "l").exists()


def test_run_refuses_a_rerun_save_it_cannot_write_before_the_robot_runs(tmp_path):
    (tmp_path / "afile").write_text("")
    r = _dry_run(tmp_path / "l", "--rerun-save", str(tmp_path / "afile" / "x.rrd"))
    assert r.returncode == 2 and r.stderr.startswith("error: --rerun-save"), r.stderr
    assert not (tmp_path / "l").exists()  # nothing ran
