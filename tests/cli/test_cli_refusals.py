"""Refused in one line, exit 2, before anything is written, in process: a sweep too large to
hold, files and lock files that biobalance did not write, limits beyond the hardware's."""

from __future__ import annotations

import sys

import pytest

from biobalance.cli.main import main


def _refused(argv, capsys, monkeypatch, *needles):
    monkeypatch.setattr(sys, "argv", ["biobalance", *argv])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2, err
    assert "\n" not in err and err.startswith("error: "), err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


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
