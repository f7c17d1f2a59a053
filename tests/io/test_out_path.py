"""Output folders: the marker that makes a folder a run, the lock (one writer), and the
replacement of an old run by a swap that leaves the old run or the new one, never neither."""

from __future__ import annotations

import pytest

from biobalance.config.errors import InputError
from biobalance.io.out_path import (
    check_out_dir,
    claim_out_dir,
    holds_run,
    write_marker,
)


def test_common_file_names_do_not_make_a_run(tmp_path):
    (tmp_path / "report.md").write_text("x")
    (tmp_path / "summary.json").write_text("{}")
    assert not holds_run(tmp_path)
    with pytest.raises(InputError, match="holds no biobalance run"):
        check_out_dir(tmp_path, overwrite=True)
    assert (tmp_path / "report.md").exists() and (tmp_path / "summary.json").exists()


def _old_run(out):
    out.mkdir()
    write_marker(out, "simulate")
    (out / "summary.json").write_text("old")


def test_commit_swaps_the_new_run_in(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    claim = claim_out_dir(out, command="simulate", overwrite=True)
    with claim.writing() as folder:
        assert folder != out and (out / "summary.json").read_text() == "old"
        (folder / "summary.json").write_text("new")
    assert (out / "summary.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_interrupt_before_the_swap_keeps_the_old_run(tmp_path):
    out = tmp_path / "run"
    _old_run(out)
    claim = claim_out_dir(out, command="simulate", overwrite=True)
    with pytest.raises(KeyboardInterrupt), claim.writing() as folder:
        (folder / "summary.json").write_text("half")
        raise KeyboardInterrupt
    assert (out / "summary.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def held_elsewhere(out):
    """The folder's lock as another process holds it (an open file of its own, locked)."""
    import fcntl
    import os

    from biobalance.io.lock_file import LOCK_MARKER
    from biobalance.io.out_path import lock_path

    fd = os.open(lock_path(out), os.O_RDWR | os.O_CREAT)
    os.write(fd, f"{LOCK_MARKER}\n".encode())  # biobalance's, as every lock file it makes
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def test_one_writer_per_folder(tmp_path):
    import os

    fd = held_elsewhere(tmp_path / "o")
    with pytest.raises(InputError, match="another biobalance process is writing"):
        claim_out_dir(tmp_path / "o", command="simulate")
    os.close(fd)
    claim_out_dir(tmp_path / "o", command="simulate").release()  # free again


def test_this_process_may_write_a_folder_again(tmp_path):
    claim_out_dir(tmp_path / "o", command="simulate")  # never released: a finished command
    claim_out_dir(tmp_path / "o", command="simulate").release()


def test_every_run_folder_written_is_marked(tmp_path):
    """write_run (simulate, reproduce's and diagnose's runs, emulate --record-truth) marks its
    folder: what it wrote can be replaced with --overwrite later, nothing else."""
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.io.run_folder import write_run
    from biobalance.sim.loop import simulate

    p = load_params().with_updates({"simulation.duration_s": 0.05})
    robot = load_robot()
    write_run(tmp_path / "run", simulate(p, robot), p, robot)
    assert holds_run(tmp_path / "run")


def test_a_path_that_is_not_utf8_is_refused_before_anything_is_made(tmp_path):
    import os
    from pathlib import Path

    from biobalance.io.out_path import check_out_file

    odd = Path(os.fsdecode(os.path.join(os.fsencode(tmp_path), b"r\xe9sultats")))  # latin-1
    for check in (check_out_dir, check_out_file):
        with pytest.raises(InputError, match=r"--out .*r\\xe9sultats: the path is not UTF-8"):
            check(odd)
        check(tmp_path / "résultats")  # a UTF-8 name is fine
    assert list(tmp_path.iterdir()) == []


def test_an_existing_output_file_is_replaced_only_when_asked(tmp_path):
    from biobalance.io.out_path import check_out_file

    out, report = tmp_path / "id.toml", tmp_path / "id_report.md"
    check_out_file(out, overwrite=False, beside=[report])  # neither exists: nothing to refuse
    report.write_text("an old report\n")
    with pytest.raises(InputError, match=f"--out {out}: {report} exists; give --overwrite"):
        check_out_file(out, overwrite=False, beside=[report])  # the file beside it counts
    out.symlink_to(tmp_path / "nowhere")  # a dangling link is a file that exists too
    with pytest.raises(InputError, match=f"--truth {out}: exists; give --overwrite"):
        check_out_file(out, option="--truth", overwrite=False)
    check_out_file(out, overwrite=True, beside=[report])  # --overwrite: both may be replaced
    assert report.read_text() == "an old report\n"  # a check writes nothing
