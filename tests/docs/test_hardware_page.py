"""docs/hardware.md's runner on a converter of the user's own runs as the page writes it:
against the emulated SSC robot over a pseudo-terminal, with the substitutions a reader makes
(the port, the converter's reading, a short run), each of which must still be on the page."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from emulator_process import SSC, start_emulator, stop_emulator

from biobalance.io.trajectory_csv import read_trajectory_csv

ROOT = Path(__file__).resolve().parents[2]
PAGE = (ROOT / "docs" / "hardware.md").read_text()


def _example() -> str:
    blocks = re.findall(r"```python\n(.*?)```", PAGE, re.S)
    found = [b for b in blocks if "class MyAdc(AngleSource)" in b]
    assert len(found) == 1, "docs/hardware.md: the own-converter example"
    return found[0]


@pytest.mark.realtime  # a runner keeping its 1 kHz samples, an emulator on the wall clock
def test_the_pages_own_converter_example_runs_on_the_emulated_robot(tmp_path, monkeypatch, capsys):
    link = tmp_path / "robot.tty"
    code = _example()
    upright = "np.array([p.counts_at_zero for p in hw.potentiometers], dtype=float)"
    for old, new in (
        ('"/dev/ttyUSB0"', repr(str(link))),
        ("    def read_counts(self): ...", f"    def read_counts(self):\n        return {upright}"),
        ("duration_s=10", "duration_s=0.5"),
    ):
        assert code.count(old) == 1, f"docs/hardware.md's example has no {old!r}"
        code = code.replace(old, new)
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)  # the example's relative paths: examples/..., runs/ssc
    emu = start_emulator(link, hardware=SSC)
    try:
        exec(compile(code, "docs/hardware.md", "exec"), {"__name__": "example"})
    finally:
        emu_err = stop_emulator(emu)
    said = capsys.readouterr().out
    assert "reason='completed'" in said, said
    columns, data = read_trajectory_csv(tmp_path / "runs" / "ssc" / "trajectory.csv")
    assert data.shape[0] >= 250, data.shape  # of 500: 0.5 s at 1 kHz, less the machine's stalls
    assert not data[:, columns.index("q_ankle")].any()  # the converter's upright counts
    assert "0 servos powered at the end" in emu_err, emu_err
