"""identify's least duration: n logged samples of one period each are n periods, so a run of
2 s at 1 kHz (2000 samples, however their measured periods' sum rounds) is 2 s, and one
sample fewer is refused with its duration to the millisecond."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS
from biobalance.experiments.identify.replay import MIN_MOVING_S, load_log
from biobalance.hardware.config import example_path, load_hardware


def _write_log(folder, periods: np.ndarray, hw) -> None:
    n = periods.size
    names = ["t", *(f"q_{j}" for j in JOINTS), "period_s", *(f"pulse_{s.name}" for s in hw.servos)]
    data = np.zeros((n, len(names)))
    data[:, 0] = np.cumsum(periods) - periods[0]
    data[:, 1] = 0.5 * np.sin(np.arange(n) / 50.0)  # [rad] something moves
    data[:, names.index("period_s")] = periods
    data[:, names.index("period_s") + 1 :] = 1500.0 + 100.0 * np.sin(np.arange(n) / 80.0)[:, None]
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / "trajectory.csv", data, delimiter=",", header=",".join(names), comments="")


@pytest.mark.parametrize("jitter", [0.0, 1e-9, -1e-9, -2e-7])
def test_2000_samples_of_a_millisecond_are_two_seconds(tmp_path, jitter):
    """The periods as a loop measures them: 1 ms give or take a nanosecond (a sum of
    1.999998 s or 2.000002 s), or 0.2 us short each (1.9996 s); 0.001 summed 2000 times is
    not 2.0 either."""
    hw = load_hardware(example_path("maestro"))
    periods = np.full(2000, 1e-3 + jitter)
    _write_log(tmp_path / "run", periods, hw)
    log = load_log(tmp_path / "run", hw)
    assert log.t_s.size == 2000
    assert MIN_MOVING_S == 2.0


def test_one_sample_short_of_two_seconds_is_refused_and_says_how_long(tmp_path):
    hw = load_hardware(example_path("maestro"))
    _write_log(tmp_path / "run", np.full(1999, 1e-3), hw)
    with pytest.raises(InputError, match=r": 1\.999 s of commanded samples; at least 2 s needed"):
        load_log(tmp_path / "run", hw)


def test_a_slower_loop_needs_fewer_samples_for_the_same_time(tmp_path):
    """500 Hz: 1000 samples of 2 ms are 2 s."""
    hw = load_hardware(example_path("maestro"))
    _write_log(tmp_path / "run", np.full(1000, 2e-3), hw)
    assert load_log(tmp_path / "run", hw).t_s.size == 1000
    _write_log(tmp_path / "short", np.full(999, 2e-3), hw)
    with pytest.raises(InputError, match=r"1\.998 s of commanded samples"):
        load_log(tmp_path / "short", hw)
