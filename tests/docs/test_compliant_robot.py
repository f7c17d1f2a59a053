"""docs/compliant-robot.md: the stiffness ratios it quotes are `biobalance pipeline`'s, its
comparison table has a row for every option the study runs, and its figures and commands
exist. (The tables' measurements come from studies that take minutes; the behaviour they
report is tested in tests/hardware/test_compliant_profile.py.)"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from biobalance.config.robot import load_robot
from biobalance.hardware.config import load_hardware
from biobalance.hardware.stiffness import stiffness_budget
from studies.compliant_sway import ROWS

ROOT = Path(__file__).resolve().parents[2]
DOC = (ROOT / "docs" / "compliant-robot.md").read_text()


@pytest.mark.parametrize("name", ["maestro", "maestro-compliant"])
def test_the_page_quotes_each_profiles_ankle_ratio(name):
    b = stiffness_budget(
        load_hardware(ROOT / "examples" / "hardware" / f"{name}.toml"), load_robot()
    )
    row = next(
        line for line in DOC.splitlines() if line.startswith(f"| `examples/hardware/{name}.toml`")
    )
    assert f"| {b.ratio['ankle']:.2f} |" in row, row


def test_the_comparison_table_has_every_option_the_study_runs():
    table = {line.split("|")[1].strip() for line in DOC.splitlines() if line.startswith("| ")}
    assert not [r.label for r in ROWS if r.label not in table]


def test_the_figures_and_study_commands_exist():
    for fig in re.findall(r"\]\((figures/[^)]+\.png)\)", DOC):
        assert (ROOT / "docs" / fig).is_file(), fig
    for module in set(re.findall(r"python -m (studies\.\w+)", DOC)):
        assert (ROOT / (module.replace(".", "/") + ".py")).is_file(), module


def test_the_page_quotes_how_soon_the_robot_falls_without_its_controller():
    """The pseudo-terminal check's counterfactual: the nominal compliant robot, the check's
    start and noise, the controller off, falls at the time the page gives."""
    from biobalance.config.params import load_params
    from biobalance.experiments.trials import Trial, robot_output, run_trials

    hw = load_hardware(ROOT / "examples" / "hardware" / "maestro-compliant.toml")
    off = Trial(
        {"initial.q_rad": [0.02, 0.0, 0.0], "simulation.duration_s": 10.0,
         "plant.feet": "contact", "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
         "controller.variant": "off", "controller.rate_hz": 500.0, **hw.control.gain_updates()},
        hw, sensing=True,
    )  # fmt: skip
    s = run_trials(load_params(), load_robot(), [off], robot_output(), threads=1)[0]
    assert s["fell"]
    quoted = re.search(r"the nominal robot falls at ([\d.]+) s without its controller", DOC)
    assert quoted and float(quoted[1]) == round(s["t_end_s"], 1), (quoted, s["t_end_s"])
    ratio = re.search(r"for about (\w+) times as long as it stands alone", DOC)
    words = {"eight": 8, "nine": 9, "seven": 7, "six": 6, "ten": 10}
    assert ratio and words[ratio[1]] == int(10.0 / s["t_end_s"]), (ratio, s["t_end_s"])
