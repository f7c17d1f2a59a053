"""A sweep's store holds one row per trial id, whatever the chunks its parts were run in."""

from __future__ import annotations

import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from biobalance.config.errors import InputError  # noqa: E402
from biobalance.experiments.sweep.store import merge_parts, part_name  # noqa: E402
from biobalance.io.out_path import lock_out_dir  # noqa: E402


def _part(out, first, last):
    idx = list(range(first, last + 1))
    t = pa.table({"trial_id": [f"id{i}" for i in idx], "trial_index": idx, "x": idx})
    pq.write_table(t, out / "parts" / part_name(idx))


def test_overlapping_chunks_give_one_row_per_trial(tmp_path):
    """Two runs on one folder with different chunks: 0-9 and 10-19, then 0-19 and 20-39."""
    (tmp_path / "parts").mkdir()
    for first, last in ((0, 9), (10, 19), (0, 19), (20, 39)):
        _part(tmp_path, first, last)
    t = pq.read_table(merge_parts(tmp_path, "hash"))
    assert t.num_rows == 40
    assert t["trial_index"].to_pylist() == list(range(40))  # in trial order, each once
    assert len(set(t["trial_id"].to_pylist())) == 40


def test_a_second_sweep_on_one_folder_is_refused(tmp_path):
    import fcntl
    import os

    from biobalance.io.lock_file import LOCK_MARKER
    from biobalance.io.out_path import lock_path

    fd = os.open(lock_path(tmp_path / "sweep"), os.O_RDWR | os.O_CREAT)  # another sweep's
    os.write(fd, f"{LOCK_MARKER}\n".encode())
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    try:
        with pytest.raises(InputError, match="another biobalance process is writing"):
            lock_out_dir(tmp_path / "sweep")
    finally:
        os.close(fd)
