"""The stiffness budget (``hardware.stiffness``, SPEC 7): the springs' passive stiffness against
a closed form and against a finite difference of the emulated robot's spring torques, and
gravity's toppling stiffness against a finite difference of MuJoCo's gravity torques."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from biobalance.config.params import load_params, moment_arms
from biobalance.config.robot import load_robot
from biobalance.hardware import pipeline
from biobalance.hardware.config import load_hardware
from biobalance.hardware.stiffness import (
    budget_lines,
    passive_stiffness,
    stiffness_budget,
    toppling_stiffness,
)
from biobalance.sim.servo_robot import EmulatedRobot

ROOT = Path(__file__).resolve().parents[2]
PROFILES = sorted((ROOT / "src" / "biobalance" / "data" / "hardware").glob("*.toml"))
JOINTS = ("ankle", "knee", "hip")


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _closed_form(hw, realisation: str) -> dict[str, float]:
    """Each joint's n wires, arm a = d sin(angle): both sides wound into the stiff spring at
    rest (equilibrium, pretension > 0): n a^2 k_stiff; at the soft spring's bottom (pretension
    0): n a^2 (soft + stiff) / 2; just taut (torque): n a^2 soft / 2 (one side slackens, the
    other stretches its soft spring)."""
    sp = hw.spring
    if realisation == "torque":
        k = sp.soft_N_per_m / 2
    elif hw.control.pretension_m > 0:
        k = sp.stiff_N_per_m
    else:
        k = (sp.soft_N_per_m + sp.stiff_N_per_m) / 2
    out = {}
    for j in JOINTS:
        g = getattr(hw.joints, j)
        n = len([s for s in hw.servos if s.joint == j])
        out[j] = n * (g.attach_distance_m * math.sin(math.radians(g.wire_angle_deg))) ** 2 * k
    return out


def _twin_stiffness(hw, robot, realisation: str, h: float = 1e-4) -> np.ndarray:
    """-d tau / dq of the emulated robot's springs (the twin's physics), its servos at the
    realisation's zero command, by a central difference of +-h rad about upright."""
    p = load_params()
    emu = EmulatedRobot.build(hw, p, robot, np.zeros(3), feet="fixed")
    if realisation == "equilibrium":
        pulses = pipeline.equilibrium_pulses(
            hw, np.zeros(6), moment_arms(p), hw.control.pretension_m
        )
    else:
        pulses = pipeline.servo_pulses(hw, np.zeros(3))
    for i, pulse in enumerate(pulses):
        emu.command(i, float(pulse))
    emu.wind_to_commands()
    k = np.zeros(3)
    for j in range(3):
        tau = []
        for dq in (-h, h):
            q = np.zeros(3)
            q[j] = dq
            emu.hold_at(q)
            tau.append(pipeline.joint_torques(hw, emu.tensions())[j])
        k[j] = -(tau[1] - tau[0]) / (2 * h)
    return k


@pytest.mark.parametrize("path", PROFILES, ids=lambda p: p.stem)
@pytest.mark.parametrize("realisation", ["equilibrium", "torque"])
def test_passive_stiffness_is_the_closed_form_and_the_twins_springs(path, realisation, robot):
    hw = load_hardware(path)
    k = passive_stiffness(hw, realisation)
    want = _closed_form(hw, realisation)
    for j in JOINTS:
        assert k[j] == pytest.approx(want[j], rel=1e-12)
    # The twin's springs at its servos' quantised rest pulses: the same to 1 %.
    np.testing.assert_allclose(
        _twin_stiffness(hw, robot, realisation), [k[j] for j in JOINTS], rtol=0.01
    )


def test_toppling_stiffness_is_the_diagonal_of_gravitys_stiffness(robot):
    """m g h of the subtree above each joint = -d(gravity torque_j)/dq_j at upright, the
    gravity torque read from MuJoCo's bias force at zero velocity."""
    g = toppling_stiffness(robot)
    m = robot.model
    d = mujoco.MjData(m)
    h = 1e-6
    for k, j in enumerate(JOINTS):
        adr = int(m.jnt_qposadr[m.joint(j).id])
        dof = int(m.jnt_dofadr[m.joint(j).id])
        tau = []
        for dq in (-h, h):
            d.qpos[:] = m.qpos0
            d.qpos[adr] = dq
            d.qvel[:] = 0
            mujoco.mj_forward(m, d)
            tau.append(-d.qfrc_bias[dof])  # gravity's generalised force on the joint
        assert g[j] == pytest.approx((tau[1] - tau[0]) / (2 * h), rel=1e-5), (k, j)
    # The default robot's ankle: its whole moving body, 1.79 kg x g x 0.379 m.
    assert g["ankle"] == pytest.approx(1.79 * 9.81 * 0.37866, rel=1e-3)


def test_maestro_is_held_by_its_springs(robot):
    hw = load_hardware(ROOT / "examples" / "hardware" / "maestro.toml")
    b = stiffness_budget(hw, robot)
    assert b.realisation == "equilibrium"
    assert b.ratio["ankle"] > 1 and b.held_by_springs
    text = "\n".join(budget_lines(b.as_dict()))
    assert f"{b.ratio['ankle']:.2f} times" in text and "held by the springs" in text
    d = b.as_dict()
    assert d["joints"]["ankle"]["ratio"] == pytest.approx(b.ratio["ankle"])


def test_pipeline_prints_the_budget_and_its_json_holds_it(robot):
    from typer.testing import CliRunner

    from biobalance.cli.main import app

    f = str(ROOT / "examples" / "hardware" / "maestro.toml")
    b = stiffness_budget(load_hardware(f), robot)
    out = CliRunner().invoke(app, ["pipeline", "--hardware", f])
    assert out.exit_code == 0, out.output
    assert "stiffness budget" in out.output and f"{b.ratio['ankle']:.3g}" in out.output
    out = CliRunner().invoke(app, ["pipeline", "--hardware", f, "--json"])
    doc = json.loads(out.output)["stiffness_budget"]
    assert doc["joints"]["ankle"]["ratio"] == pytest.approx(b.ratio["ankle"])
    torque = json.loads(
        CliRunner().invoke(app, ["pipeline", "--hardware", f, "--torque", "0,0,0", "--json"]).output
    )["stiffness_budget"]
    assert torque["realisation"] == "torque" and torque["joints"]["ankle"]["ratio"] < 1


def test_a_twin_runs_summary_holds_the_budget(tmp_path, robot):
    from typer.testing import CliRunner

    from biobalance.cli.main import app

    f = ROOT / "examples" / "hardware" / "maestro-compliant.toml"
    out = tmp_path / "run"
    args = ["simulate", "--out", str(out), "--duration", "0.1", "--actuators", "servo"]
    r = CliRunner().invoke(app, [*args, "--hardware", str(f)])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "summary.json").read_text())["stiffness_budget"]
    want = stiffness_budget(load_hardware(f), robot)
    assert doc == json.loads(json.dumps(want.as_dict()))
    assert doc["joints"]["ankle"]["ratio"] <= 0.9  # the compliant profile: below m g h
