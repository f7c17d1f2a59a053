"""The folder writers through their commands, in-process: an interrupted ``--overwrite``
keeps the old run whole, and a folder another process is writing is refused in one line.
The experiments themselves are replaced by stand-ins that write one file (the commands'
handling of their folder is what is tried here, not the runs)."""

from __future__ import annotations

import os
import stat

import pytest
from typer.testing import CliRunner

from biobalance.cli.main import app
from biobalance.io.out_path import MARKER, write_marker

SHORT = ["--duration", "0.05", "--no-on-robot"]


def _old_run(out):
    out.mkdir()
    write_marker(out, "experiment")
    (out / "report.md").write_text("old\n")


def _stand_in(monkeypatch, command, then=None):
    """Replace ``command``'s experiment by one that writes report.md, then calls ``then``."""
    if command == "reproduce":
        import biobalance.experiments.reproduce as mod
    else:
        import biobalance.experiments.diagnose as mod

    def fake(p, rob, *rest, **kw):
        folder = rest[-1]
        (folder / "report.md").write_text("new\n")
        if then is not None:
            then()
        return {"paper": [], "best": None} if command == "reproduce" else []

    monkeypatch.setattr(mod, command, fake)


def _interrupt():
    raise KeyboardInterrupt


@pytest.mark.parametrize("command", ["reproduce", "diagnose"])
def test_ctrl_c_during_an_overwrite_keeps_the_old_experiment(tmp_path, monkeypatch, command):
    out = tmp_path / "r"
    _old_run(out)
    _stand_in(monkeypatch, command, then=_interrupt)
    r = CliRunner().invoke(app, [command, "--out", str(out), "--overwrite", *SHORT])
    assert r.exit_code != 0
    assert (out / "report.md").read_text() == "old\n"
    assert sorted(x.name for x in out.iterdir()) == [MARKER, "report.md"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]  # no new folder, no lock left


@pytest.mark.parametrize("command", ["reproduce", "diagnose"])
def test_an_overwrite_of_an_experiment_replaces_it_whole(tmp_path, monkeypatch, command):
    out = tmp_path / "r"
    _old_run(out)
    (out / "stale.csv").write_text("old\n")
    _stand_in(monkeypatch, command)
    r = CliRunner().invoke(app, [command, "--out", str(out), "--overwrite", *SHORT])
    assert r.exit_code == 0, r.output
    assert (out / "report.md").read_text() == "new\n"
    assert sorted(x.name for x in out.iterdir()) == [MARKER, "report.md"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]


def _replace(out):
    from biobalance.io.out_path import claim_out_dir

    with claim_out_dir(out, command="simulate", overwrite=True).writing() as folder:
        (folder / "summary.json").write_text("new")


def test_an_overwrite_through_a_symlink_keeps_the_link_and_replaces_its_folder(tmp_path):
    real = tmp_path / "disk" / "run"
    real.mkdir(parents=True)
    write_marker(real, "simulate")
    (real / "summary.json").write_text("old")
    link = tmp_path / "lnk"
    link.symlink_to(real)
    _replace(link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert (real / "summary.json").read_text() == "new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["disk", "lnk"]  # nothing stray
    assert sorted(x.name for x in real.parent.iterdir()) == ["run"]


def test_an_overwritten_folder_keeps_its_permissions(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    write_marker(out, "simulate")
    out.chmod(0o755)
    _replace(out)
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert (out / "summary.json").read_text() == "new"
