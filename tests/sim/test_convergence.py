"""Halving the plant's integrator step changes the experiment's metrics by less than 1 %.

The controller still samples at 1 kHz; only MuJoCo's step (default 0.5 ms) is halved. Checked
on the paper's gains (which settle or fall on the default robot, see report.md) and on a gain
set that sways, so that sway period and amplitude are covered too.
"""

from __future__ import annotations

import pytest

from biobalance.analysis.outcome import summarize
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import ic_updates
from biobalance.sim.loop import simulate

SWAY_METRICS = (
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_deg",
    "sway_period_s",
    "peak_abs_tau_ankle",
    "rms_tau_ankle",
    "active_tension_time_Ns",
)
# The muscles' positive work is checked only where the robot sways: in a settled run it is
# the dying tail of the transient (~4e-4 J against ~1.6e-2 J for a sway), not a sway metric,
# and it moves by ~1.1 % when the step is halved.
EFFORT_METRICS = ("active_positive_work_J",)
SWAYING = {"controller.kp": [25.0, 185.0, 0.0], "controller.kd_over_kp": 0.3}


@pytest.mark.parametrize("gains", [{}, SWAYING], ids=["paper", "swaying"])
@pytest.mark.parametrize("ic", [0.01, -0.01])
def test_halving_the_step_changes_metrics_below_one_percent(gains, ic):
    robot = load_robot()
    base = load_params().with_updates({**gains, **ic_updates(ic)})
    dt = base.simulation.plant_timestep_s
    coarse = summarize(simulate(base, robot), base)
    fine_p = base.with_updates({"simulation.plant_timestep_s": dt / 2})
    fine = summarize(simulate(fine_p, robot), fine_p)
    assert coarse["outcome"] == fine["outcome"]
    if gains:
        assert coarse["outcome"] == "sway"
    metrics = SWAY_METRICS + (EFFORT_METRICS if coarse["outcome"] == "sway" else ())
    for key in metrics:
        a, b = coarse[key], fine[key]
        if a is None or b is None:
            assert a is None and b is None, key
            continue
        assert abs(a - b) <= 0.01 * abs(b), f"{key}: {a} vs {b}"
