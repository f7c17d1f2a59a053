"""``tune`` on the actuator twin (docs/sweep.md, "On the robot"): the robot cost's grading, a
tiny search from the shipped gains, the report, and the command's flags and bad input.

Runs are 0.3 s of simulated time with a budget of 2 gain sets, so each test takes seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cli_process
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.experiments import tune as tn
from biobalance.experiments.sweep.twin import load_twin_spec, twin_setup
from biobalance.hardware.config import load_hardware

pytest.importorskip("cma")

ROOT = Path(__file__).resolve().parents[2]
MAESTRO = ROOT / "examples" / "hardware" / "maestro.toml"
CLI = [sys.executable, "-m", "biobalance.cli"]


def _ok(amax: float, rms: float = 0.5) -> dict:
    return {
        "fell": False,
        "ankle_abs_max_deg": amax,
        "ankle_rms_late_deg": rms,
        "feet_lifted_at_s": None,
        "feet_slipped_at_s": None,
        "t_end_s": 60.0,
    }


def test_robot_cost_grades_failures_so_the_search_sees_a_slope():
    T = 60.0  # the run's duration [s]
    ok = tn.robot_ic_cost(_ok(1.0), T)
    assert ok == pytest.approx(((1.0 + 0.5) / 2.0, True, True))  # (max + rms) / 2 deg
    over = tn.robot_ic_cost(_ok(3.0), T)
    assert over[1] and not over[2] and over[0] > ok[0]  # feet down, ankle past 2 deg
    early, late = ({**_ok(1.0), "feet_lifted_at_s": t} for t in (6.0, 54.0))
    c_early, c_late = tn.robot_ic_cost(early, T)[0], tn.robot_ic_cost(late, T)[0]
    assert c_early == pytest.approx(tn.LIFT_MISS + 10 * (1 - 6 / 60))
    assert c_late == pytest.approx(tn.LIFT_MISS + 10 * (1 - 54 / 60))
    slid = tn.robot_ic_cost({**_ok(1.0), "feet_slipped_at_s": 30.0}, T)[0]
    assert slid == pytest.approx(tn.LIFT_MISS + 5)
    fell_early = tn.robot_ic_cost({**_ok(30.0), "fell": True, "t_end_s": 1.0}, T)[0]
    fell_late = tn.robot_ic_cost({**_ok(30.0), "fell": True, "t_end_s": 50.0}, T)[0]
    assert fell_early > fell_late >= tn.FALL_MISS > c_early > c_late > over[0]
    cost, met = tn.robot_cost([_ok(1.0), _ok(3.0), early], T)
    assert met == 1
    assert cost == pytest.approx(c_early + (ok[0] + over[0]) / 2)


def test_a_tiny_robot_tune_starts_at_the_shipped_gains(robot, tmp_path):
    twin, feet = twin_setup(
        {
            "actuators": "servo",
            "hardware": str(MAESTRO),
            "realisation": "equilibrium",
            "feet": "contact",
        },
        "test",
    )
    p = load_params().with_updates(
        {
            "plant.feet": feet,
            "simulation.duration_s": 0.3,
            "controller.kp": [0.05, 0.0, 0.0],
            "controller.kd_over_kp": 1.0,
        }
    )
    r = tn.tune_robot(p, robot, twin, budget=2, popsize=2, seed=1, workers=2)
    assert r["start"]["kp_ankle"] == 0.05 and r["start"]["kd_over_kp"] == 1.0
    assert r["evaluations"] == 2 and len(r["history"]) == 2
    assert r["best"]["cost"] <= r["start"]["cost"]
    assert r["best"]["cost"] == min([r["start"]["cost"], *(h["cost"] for h in r["history"])])
    for h in r["history"]:  # inside the search box
        assert 0.005 <= h["kp_ankle"] <= 1.0 and 0.05 <= h["kd_over_kp"] <= 10.0
    assert [row["ic_rad"] for row in r["runs"]["start"]] == [0.01, -0.01, 0.02, -0.02]
    tn.write_tune(tmp_path, r)
    md = (tmp_path / "report.md").read_text()
    assert "start (shipped)" in md and "meets target" in md


def test_the_start_must_lie_in_the_search_box(robot):
    twin, _ = twin_setup({"actuators": "servo", "hardware": str(MAESTRO)}, "test")
    p = load_params().with_updates({"controller.kp": [50.0, 0.0, 0.0]})
    with pytest.raises(InputError, match="outside the search box"):
        tn.tune_robot(p, robot, twin, budget=2)


def test_tune_spec_reads_the_twin_and_base(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        f'feet = "contact"\nactuators = "servo"\nhardware = "{MAESTRO}"\nsensing = true\n'
        "[base]\nsimulation.duration_s = 0.5\n[random]\nn = 3\nseed = 0\nfriction = [0.4, 0.8]\n"
    )
    p, twin = load_twin_spec(spec, load_params())
    assert p.plant.feet == "contact" and p.simulation.duration_s == 0.5
    assert twin.sensing and twin.hardware_path == MAESTRO
    _, off = load_twin_spec(spec, load_params(), {"sensing": False})
    assert not off.sensing


def test_cli_tune_missing_hardware_exits_2_with_one_line(tmp_path):
    r = cli_process.run(
        [
            *CLI,
            "tune",
            "--actuators",
            "servo",
            "--hardware",
            str(tmp_path / "gone.toml"),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "gone.toml" in lines[0]
    assert not (tmp_path / "o").exists()


# --- tune on an identified twin ----------------------------------------------------------------


def test_cli_tune_physical_runs_on_the_deviated_twin_and_names_the_file(tmp_path):
    """``tune --spec S --physical F``: the twin's physical robot is F (replacing the spec's own
    ``physical``), its report and record say so; the search starts at the file's gains."""
    import json

    spec = tmp_path / "s.toml"
    spec.write_text(
        f'feet = "contact"\nactuators = "servo"\nhardware = "{MAESTRO}"\n'
        'realisation = "equilibrium"\nphysical = "in_spec.toml"\n'
        "[base]\nsimulation.duration_s = 0.3\n"
    )
    (tmp_path / "in_spec.toml").write_text("[deviation]\nspring_scale.stiff = 0.9\n")
    dev = tmp_path / "identified.toml"
    dev.write_text("[deviation]\nspring_scale.stiff = 1.15\nmass_scale.trunk = 0.85\n")
    r = cli_process.run(
        [*CLI, "tune", "--spec", str(spec), "--physical", str(dev), "--budget", "2",
         "--popsize", "2", "--workers", "2", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"physical robot: {dev}" in r.stdout
    rec = json.loads((tmp_path / "o" / "tune.json").read_text())
    assert rec["twin"]["physical"] == str(dev)
    assert rec["twin"]["deviation"] == {
        "spring_scale.stiff": 1.15,
        "mass_scale.trunk": 0.85,
        "slack_error_deg": [],
    }
    md = (tmp_path / "o" / "report.md").read_text()
    assert f"Physical robot: {dev} (spring_scale.stiff = 1.15, mass_scale.trunk = 0.85)" in md
    assert rec["start"]["kp_ankle"] == load_hardware(MAESTRO).control.kp[0]  # its [control]


def test_tune_physical_spec_key_changes_the_runs(tmp_path, robot):
    """The same gains on the deviated twin and on the files' robot give different runs."""
    spec = tmp_path / "s.toml"
    (tmp_path / "d.toml").write_text(
        "[deviation]\nspring_scale.stiff = 1.2\nspring_scale.soft = 1.2\nmass_scale.trunk = 0.8\n"
    )
    spec.write_text(
        f'feet = "contact"\nactuators = "servo"\nhardware = "{MAESTRO}"\n'
        'realisation = "equilibrium"\nphysical = "d.toml"\n[base]\nsimulation.duration_s = 0.3\n'
    )
    p, twin = load_twin_spec(spec, load_params())
    _, files_robot = load_twin_spec(spec, load_params(), {"physical": None})
    assert twin.physical_path == tmp_path / "d.toml" and files_robot.deviation is None
    g = tn.RobotGains(0.05, 1.0)
    (dev_runs,), (nom_runs,) = (
        tn.evaluate_robot(p, robot, t, [g], [0.02], workers=1) for t in (twin, files_robot)
    )
    assert dev_runs[0]["ankle_mean_deg"] != pytest.approx(nom_runs[0]["ankle_mean_deg"], abs=1e-6)


def test_cli_tune_physical_without_the_twin_or_with_a_bad_file_exits_2(tmp_path):
    dev = tmp_path / "d.toml"
    dev.write_text("[deviation]\nservo_speed_scale = nan\n")
    for extra, needle in (
        ([], "needs actuators"),
        (["--actuators", "servo", "--hardware", str(MAESTRO)], str(dev)),
    ):
        r = cli_process.run(
            [*CLI, "tune", "--physical", str(dev), *extra, "--out", str(tmp_path / "o")],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], lines
        assert not (tmp_path / "o").exists()
