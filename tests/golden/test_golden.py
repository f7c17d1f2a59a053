"""Refactors change no output: every file a user's command writes, byte for byte.

``tests/golden/baseline.json`` was first recorded by ``tests/golden/record.py`` on commit
284afc4, before the package's modules were moved, and the restructured package passed it
unchanged. It was re-recorded once after intended changes of the outputs: summary.json
gained the engine that ran (not ``auto``), ``amplitude_rate_per_s`` and
``peak_abs_muscle_strain``, and the sustained-sway labels; reproduce's and diagnose's prose is
computed; the twin models the servos' stall torque (twin_ssc_fixed's trajectory). Every
trajectory.csv of the other cases kept its bytes through that change. It was re-recorded
again when the environment became locked (requirements.lock, MuJoCo 4.2.0): the contact cases'
trajectories moved with MuJoCo's contact solver (4.0.1 -> 4.2.0; the feet's columns, now read
from contact sensors, kept their bytes on 4.0.1), and three fixed-feet summaries by round-off
of numpy's sums on another processor. The cases now run on numpy's and OpenBLAS's AVX2 code
(cases.PINNED_CPU_ENV). reproduce's report.md was re-recorded when the inverse reproduction
became a study (studies/inverse): the report lost its four lines that said it was not run,
and nothing else changed. Re-record only for an intended change, and say which cases and why in
the commit.

What varies with the environment is kept out of the hashes: paths and wall-clock times are
dropped, JSON numbers are hashed to the trajectories' ten significant digits (a summary's
statistics differ in their last bits between numpy, OpenBLAS and MuJoCo releases). The
contact cases' bytes are compared on the locked MuJoCo only (its contact solver moves them
between releases; cases.byte_mismatches); elsewhere their test still runs the case and checks
its physics, and says why the bytes were not compared.

Every case's output must also pass physics.check_case: independent properties (the robot's
weight carried by the ground, the initial posture asked for, tau = R^T F, a fall past the fall
angle, the PID law, the sensors' delay, bias and noise, the sweep's counts), so a baseline
re-recorded over a wrong result still fails.

Each case is a CLI command a user types (default ``reproduce`` at 3 s, each simulate mode,
``diagnose``, the example sweep); every file it writes must hash the same. Nothing is compared
with a tolerance: a refactor reorders no computation, so any difference is a behaviour change.
Figures are not compared (their PNG bytes carry metadata).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from cases import CASES, byte_mismatches, run_case
from physics import check_case

BASELINE = json.loads((Path(__file__).parent / "baseline.json").read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_same_bytes_as_before_the_restructuring(name, tmp_path):
    got = run_case(name, tmp_path / name)
    check_case(name, tmp_path / name, CASES[name])
    off = byte_mismatches(name)
    if off:
        pytest.skip(f"{name}: physics checked; bytes hold on the locked " + "; ".join(off))
    want = BASELINE[name]
    assert sorted(got) == sorted(want), f"{name}: files differ"
    changed = [f for f in want if got[f] != want[f]]
    assert not changed, f"{name}: content changed in {changed}"
