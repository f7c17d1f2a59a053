"""Refused in one line, exit 2, before anything is written, in process: a sweep too large to
hold, files and lock files that biobalance did not write, limits beyond the hardware's."""

from __future__ import annotations

import os
import sys

import pytest
from one_line_refusal import refused as _refused

from biobalance.cli.main import main


def test_a_grid_over_the_trial_limit_is_refused_before_anything_is_written(
    tmp_path, capsys, monkeypatch
):
    spec = tmp_path / "huge.toml"
    axis = ", ".join(str(1.0 + i) for i in range(1000))
    spec.write_text(
        f"[grid]\nkp_ankle = [{axis}]\nkp_knee = [{axis}]\nkp_hip = [{axis}]\n"
        '[map]\nx = "kp_ankle"\ny = "kp_knee"\n'
    )
    out = tmp_path / "out"
    _refused(
        ["sweep", "--spec", str(spec), "--out", str(out)],
        capsys,
        monkeypatch,
        str(spec),
        "1000000000 trials (1000 x 1000 x 1000)",
        "at most 10000000",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.toml"]


# --- lock files: only biobalance's own are reused or removed --------------------------------


def _user_lock(kind, path):
    if kind == "file":
        path.write_text("my notes\n")
    elif kind == "folder":
        path.mkdir()
        (path / "keep").write_text("mine\n")
    else:
        path.symlink_to(path.parent / "elsewhere")


def _untouched(kind, path):
    if kind == "file":
        assert path.read_text() == "my notes\n"
    elif kind == "folder":
        assert (path / "keep").read_text() == "mine\n"
    else:
        assert os.readlink(path) == str(path.parent / "elsewhere")


@pytest.mark.parametrize("kind", ["file", "folder", "symlink"])
def test_a_folder_lock_name_taken_by_a_user_file_is_refused_and_kept(
    tmp_path, capsys, monkeypatch, kind
):
    lock = tmp_path / ".uu.lock"
    _user_lock(kind, lock)
    out = tmp_path / "uu"
    _refused(
        ["simulate", "--out", str(out), "--duration", "0.05"],
        capsys,
        monkeypatch,
        str(lock),
        "not one of biobalance's",
    )
    _untouched(kind, lock)
    assert not out.exists()


@pytest.mark.parametrize("kind", ["file", "folder", "symlink"])
def test_a_link_lock_name_taken_by_a_user_file_is_refused_and_kept(tmp_path, kind):
    from biobalance.config.errors import InputError
    from biobalance.hardware.emulator import server

    lock = tmp_path / ".zz.tty.lock"
    _user_lock(kind, lock)
    link = tmp_path / "zz.tty"
    with pytest.raises(InputError, match="not one of biobalance's"):
        server.open_link(link)
    _untouched(kind, lock)
    assert not link.is_symlink() and not link.exists()


def test_a_lock_file_of_biobalance_is_reused_then_removed(tmp_path):
    from biobalance.io.lock_file import LOCK_MARKER
    from biobalance.io.out_path import claim_out_dir

    lock = tmp_path / ".o.lock"
    lock.write_text(f"{LOCK_MARKER}\n")  # left by a killed writer
    claim_out_dir(tmp_path / "o", command="simulate").release()
    assert not lock.exists()


# --- emulate's files: an existing one only with --overwrite -----------------------------------


@pytest.mark.parametrize("option", ["--truth", "--rerun-save"])
def test_emulate_refuses_an_existing_file_without_overwrite(tmp_path, capsys, monkeypatch, option):
    from biobalance.hardware.config import example_path

    f = tmp_path / "mine.out"
    f.write_text("keep me\n")
    link = tmp_path / "robot.tty"
    argv = ["emulate", "--hardware", str(example_path("maestro")), "--link", str(link)]
    _refused(
        [*argv, "--duration", "0.01", "--perturb", "1", option, str(f)],
        capsys,
        monkeypatch,
        f"{option} {f}: exists; give --overwrite",
    )
    assert f.read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.out"]


def test_emulate_truth_replaces_an_existing_file_with_overwrite(tmp_path, monkeypatch):
    """With --overwrite the check lets it through (the emulator itself is not started here)."""
    from biobalance.hardware.config import example_path
    from biobalance.sim.servo_robot import EmulatedRobot

    f = tmp_path / "dev.json"
    f.write_text("old\n")

    def not_built(*a, **k):  # the deviations are written before the robot is built
        raise KeyboardInterrupt

    monkeypatch.setattr(EmulatedRobot, "build", not_built)
    argv = ["emulate", "--hardware", str(example_path("maestro")), "--link", str(tmp_path / "l")]
    monkeypatch.setattr(sys, "argv", ["biobalance", *argv, "--perturb", "1", "--truth", str(f),
                                      "--overwrite"])  # fmt: skip
    with pytest.raises((KeyboardInterrupt, SystemExit)):
        main()
    assert f.read_text() != "old\n" and "{" in f.read_text()


# --- limits beyond the hardware's, and one writer per output -----------------------------------


def test_run_refuses_a_joint_limit_past_what_the_potentiometers_read(tmp_path, capsys, monkeypatch):
    from biobalance.hardware.config import example_path

    text = example_path("maestro").read_text()
    assert text.count("deg_per_count = 0.264") == 3
    hw = tmp_path / "narrow.toml"  # 511.5 counts x 0.05 deg: the pots read +-25.6 deg
    hw.write_text(text.replace("deg_per_count = 0.264", "deg_per_count = 0.05"))
    log = tmp_path / "log"
    argv = ["run", "--hardware", str(hw), "--dry-run", "--log", str(log), "--duration", "0.02"]
    _refused(
        [*argv, "--joint-limit-deg", "30"],
        capsys,
        monkeypatch,
        "run: --joint-limit-deg 30 is not in (0, 25.6] deg",
        "narrow.toml read +-25.6 deg",
    )
    assert not log.exists()


def _held_elsewhere(out):
    """The lock of ``out`` as another biobalance process holds it."""
    import fcntl

    from biobalance.io.lock_file import LOCK_MARKER
    from biobalance.io.out_path import lock_path

    fd = os.open(lock_path(out), os.O_RDWR | os.O_CREAT)
    os.write(fd, f"{LOCK_MARKER}\n".encode())
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["reproduce", "--duration", "0.05", "--no-on-robot"], "r"),
        (["diagnose", "--duration", "0.05", "--no-on-robot"], "r"),
        (["tune", "--budget", "2"], "r"),
        (["identify", "--hardware", "{maestro}", "--log", "{tmp}/log"], "dev.toml"),
    ],
    ids=["reproduce", "diagnose", "tune", "identify"],
)
def test_a_second_writer_of_an_output_is_refused(tmp_path, capsys, monkeypatch, args, name):
    import biobalance.config.extras as extras
    from biobalance.hardware.config import example_path

    # cma is not needed to be refused (importing it takes seconds)
    monkeypatch.setattr(extras, "require", lambda *a, **k: None)
    out = tmp_path / name
    argv = [a.format(maestro=example_path("maestro"), tmp=tmp_path) for a in args]
    fd = _held_elsewhere(out)
    try:
        _refused([*argv, "--out", str(out)], capsys, monkeypatch, "another biobalance process")
    finally:
        os.close(fd)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".{name}.lock"]  # nothing written


@pytest.mark.parametrize(
    "twin", [[], ["--actuators", "servo", "--hardware", "{maestro}"]], ids=["muscles", "twin"]
)
def test_tune_refuses_a_duration_in_the_words_typed(tmp_path, capsys, monkeypatch, twin):
    """``tune --duration -1`` names the option, as ``simulate`` and the experiments do, not the
    parameter key it sets."""
    from biobalance.hardware.config import example_path

    argv = [a.format(maestro=example_path("maestro")) for a in twin]
    out = tmp_path / "t"
    line = _refused(["tune", *argv, "--duration", "-1", "--out", str(out)], capsys, monkeypatch, "")
    assert line.startswith("error: --duration -1: ") and "simulation.duration_s" not in line
    assert not out.exists()


def test_tune_refuses_an_empty_item_in_extra_ics(tmp_path, capsys, monkeypatch):
    """``--extra-ics 0.01,,0.02`` is a typo, refused as ``simulate``'s number lists are (it
    was read as two angles)."""
    out = tmp_path / "t"
    _refused(
        ["tune", "--extra-ics", "0.01,,0.02", "--out", str(out)],
        capsys,
        monkeypatch,
        "--extra-ics: '0.01,,0.02' must be comma-separated numbers",
    )
    assert not out.exists()
