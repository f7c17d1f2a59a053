"""Controller variants on the default robot: the paper's prediction for an integral term."""

from __future__ import annotations

import pytest

from biobalance.analysis.outcome import summarize
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import ic_updates
from biobalance.sim.loop import simulate

# A gain set that sways from all four initial conditions on the default robot (report.md).
SWAYING = {"controller.kp": [12.5, 185.0, 0.0], "controller.kd_over_kp": 0.2}


@pytest.mark.parametrize("ic", [0.01, -0.02])
def test_integral_term_moves_the_sway_equilibrium_to_zero(ic):
    """Paper Section 5: 'If integral control were to be added ... this equilibrium point would
    be shifted to zero'."""
    robot = load_robot()
    pd = load_params().with_updates({**SWAYING, **ic_updates(ic)})
    pid = pd.with_updates({"controller.variant": "pid"})
    s_pd, s_pid = (summarize(simulate(p, robot), p) for p in (pd, pid))
    assert s_pd["outcome"] == "sway" and s_pid["outcome"] == "sway"
    assert s_pd["ankle_mean_deg"] > 0.25  # PD: a positive equilibrium, as the paper reports
    assert abs(s_pid["ankle_mean_deg"]) < 0.1 * s_pd["ankle_mean_deg"]


def test_too_much_integral_gain_falls():
    robot = load_robot()
    p = load_params().with_updates(
        {
            **SWAYING,
            "controller.variant": "pid",
            "controller.ki": [92.5, 92.5, 0.0],
            **ic_updates(0.01),
        }
    )
    assert summarize(simulate(p, robot), p)["outcome"] == "fell"
