"""A sweep on a full disk: one line and a non-zero exit, every part in the store whole or
absent (no half-written file a resume could misread), and the resume once space is freed
ends with the uninterrupted sweep's results. The disk fills in process: the Parquet writer
writes half a file, then fails as a full disk does (OSError ENOSPC)."""

from __future__ import annotations

import errno
import sys

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from biobalance.cli.main import main  # noqa: E402
from biobalance.experiments import trials as runner  # noqa: E402

SPEC = """
[base]
simulation.duration_s = 1.0

[grid]
kp_ankle = [50.0, 185.0]
"controller.kd_over_kp" = [0.3, 0.75]
ic = [0.01, -0.02]
"""


def _sweep(monkeypatch, capsys, spec, out):
    argv = ["biobalance", "sweep", "--spec", str(spec), "--out", str(out), "--workers", "1",
            "--chunk", "3"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize("fails", ["part", "results"])
def test_a_sweep_on_a_full_disk_stops_in_one_line_and_resumes_to_the_same_results(
    tmp_path, monkeypatch, capsys, fails
):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    code, err = _sweep(monkeypatch, capsys, spec, tmp_path / "whole")
    assert code == 0, err
    whole = pq.read_table(tmp_path / "whole" / "results.parquet").to_pylist()

    out = tmp_path / "out"
    real_table, real_writer = pq.write_table, pq.ParquetWriter
    written: list[str] = []

    def full_disk(path):
        with open(path, "wb") as f:  # half a file reaches the disk, then it is full
            f.write(b"PAR1" + b"\0" * 100)
        raise OSError(errno.ENOSPC, "No space left on device")

    def part_writer(table, where, *args, **kwargs):
        if written:  # the first chunk's part is written; the second meets a full disk
            full_disk(where)
        written.append(str(where))
        return real_table(table, where, *args, **kwargs)

    class ResultsWriter(real_writer):
        def write_table(self, *args, **kwargs):
            full_disk(self.where)

    if fails == "part":
        monkeypatch.setattr(pq, "write_table", part_writer)
    else:
        monkeypatch.setattr(pq, "ParquetWriter", ResultsWriter)
    code, err = _sweep(monkeypatch, capsys, spec, out)
    assert code == 2, err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert errors == err.splitlines()[-1:]  # one line, after the progress bar's last state
    err = errors[0]
    assert "No space left on device" in err and "run the same command again to resume" in err
    saved = 3 if fails == "part" else 8
    assert f"{saved} of 8 trials are saved in {out}" in err
    left = sorted(p.name for p in (out / "parts").iterdir())
    assert left == (
        ["part-000000000-000000002.parquet"]
        if fails == "part"
        else [f"part-{a:09d}-{b:09d}.parquet" for a, b in ((0, 2), (3, 5), (6, 7))]
    )  # whole parts only: no temporary file, no part cut short
    for name in left:
        assert pq.read_table(out / "parts" / name).num_rows in (2, 3)
    assert not (out / "results.parquet").exists() and not list(out.glob(".*.tmp"))

    monkeypatch.undo()  # the space is freed
    ran: list[int] = []
    real_run = runner.run_trials

    def counting(base, robot, trials, output=None, **kwargs):
        ran.append(len(trials))
        return real_run(base, robot, trials, output, **kwargs)

    monkeypatch.setattr(runner, "run_trials", counting)
    code, err = _sweep(monkeypatch, capsys, spec, out)
    assert code == 0, err
    assert sum(ran) == 8 - saved  # each trial run once in all
    assert pq.read_table(out / "results.parquet").to_pylist() == whole
