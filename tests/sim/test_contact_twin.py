"""Foot contact, the weld's reaction, the suspension cable and the actuator twin."""

from __future__ import annotations

import csv
import dataclasses
import math

import mujoco
import numpy as np
import pytest

from biobalance.analysis.ground import contact_summary, fixed_feet_reaction, sole_extent
from biobalance.config.params import JOINTS, load_params
from biobalance.config.robot import load_robot
from biobalance.control.controller import new_signals
from biobalance.hardware import pipeline
from biobalance.hardware.config import (
    example_path,
    load_hardware,
    moment_arm,
    servos_on,
    with_realisation,
)
from biobalance.sim.factory import build_plant
from biobalance.sim.loop import simulate
from biobalance.sim.mujoco_plant import GRAVITY, MujocoPlant
from biobalance.sim.twin import ServoOptions, ServoTwinPlant
from biobalance.trajectory import COLUMNS, Trajectory


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def hw():
    # the paper's Fig. 5 chain: these tests are about the torque realisation and its
    # imperfections, whatever the profile's default (equilibrium, docs/realisations.md)
    return with_realisation(load_hardware(example_path("maestro")), "torque")


def statics_cop_x(model: mujoco.MjModel) -> float:
    """Where statics puts the centre of pressure of the upright robot: under its centre of
    mass. At q = 0 every body frame is aligned with the world, so a body's COM x is the sum
    of its and its ancestors' body_pos x plus its body_ipos x (the MJCF's own numbers)."""
    total, moment = 0.0, 0.0
    for b in range(1, model.nbody):
        x, a = model.body_ipos[b, 0], b
        while a != 0:
            x += model.body_pos[a, 0]
            a = model.body_parentid[a]
        total += model.body_mass[b]
        moment += model.body_mass[b] * x
    return moment / total


def rigid_stance(plant: MujocoPlant) -> None:
    """Lock the three joints at upright (joint limits of zero width; no controller)."""
    m = plant.model
    for j in JOINTS:
        jid = m.joint(j).id
        m.jnt_limited[jid] = 1
        m.jnt_range[jid] = (-1e-9, 1e-9)
        m.jnt_solref[jid] = (0.001, 1.0)  # a stiff lock: sags < 1e-5 rad under gravity


def test_standing_rigid_robot_keeps_feet_down_with_cop_from_statics(robot):
    p = load_params().with_updates({"plant.feet": "contact", "simulation.muscles": "sampled"})
    plant = MujocoPlant.build(robot, p)
    rigid_stance(plant)
    plant.reset(np.zeros(3), np.zeros(3))
    out = np.zeros(len(plant.extra_columns))
    col = {c: i for i, c in enumerate(plant.extra_columns)}
    for _ in range(1000):  # 1 s
        plant.advance()
    plant.measure(out)
    normals = [out[col[f"foot_{n}_normal_N"]] for n in plant.foot_names]
    cops = [out[col[f"foot_{n}_cop_x_m"]] for n in plant.foot_names]
    weight = robot.model.body_mass.sum() * GRAVITY
    assert sum(normals) == pytest.approx(weight, rel=1e-3)
    cop = np.average(cops, weights=normals)
    assert cop == pytest.approx(statics_cop_x(robot.model), abs=2e-4)  # 0.2 mm
    assert all(out[col[f"foot_{n}_contact"]] == 1.0 for n in plant.foot_names)
    assert abs(out[col["foot_pitch_rad"]]) < math.radians(0.01)


def test_fixed_feet_reaction_of_a_still_robot_is_its_weight_under_its_com(robot):
    p = load_params()
    n = 50
    log = np.zeros((n, len(COLUMNS)))
    log[:, 0] = np.arange(n) * 1e-3
    traj = Trajectory(log, "completed", 1e-3, 0.049)
    reaction = fixed_feet_reaction(traj, robot, p)
    weight = robot.model.body_mass.sum() * GRAVITY
    np.testing.assert_allclose(reaction[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(reaction[:, 1], weight, rtol=1e-9)
    np.testing.assert_allclose(reaction[:, 2], statics_cop_x(robot.model), atol=1e-9)


def test_fixed_feet_reaction_matches_contact_forces_while_the_feet_stay_down(robot):
    """The weld's reaction (inverse dynamics of the logged motion) against the contact
    forces of the same motion on a floor, over the first 0.3 s of a calm run."""
    p = load_params().with_updates(
        {"plant.feet": "contact", "simulation.duration_s": 0.3, "initial.q_rad": [-0.01, 0.0, 0.0]}
    )
    traj = simulate(p, robot)
    s = contact_summary(traj, p.plant.friction)
    assert not s["feet_lifted"] and not s["feet_slipped"]
    reaction = fixed_feet_reaction(traj, robot, p.with_updates({"plant.feet": "fixed"}))
    fz = sum(traj[f"foot_{n}_normal_N"] for n in ("left", "right"))
    # On a floor the 0.2 kg feet ring on the soft contact (~1 kHz), which adds m_foot a_foot
    # to the contact force, a term the fixed-feet inverse dynamics does not have and whose
    # mean is zero: compare 50 ms means (after the first 20 ms, which the finite differences
    # need).
    means = [(reaction[k : k + 50, 1].mean(), fz[k : k + 50].mean()) for k in range(20, 270, 50)]
    np.testing.assert_allclose(*zip(*means, strict=True), rtol=0.02)


@pytest.mark.parametrize(("force", "how"), [(10.0, "heel"), (-10.0, "toes")])
def test_a_large_push_lifts_heels_or_toes_and_the_summary_says_when(robot, force, how):
    p = load_params().with_updates(
        {
            "plant.feet": "contact",
            "simulation.duration_s": 1.5,
            "initial.q_rad": [-0.01, 0, 0],
            "disturbances.pushes": [
                {"body": "trunk", "force_N": [force, 0.0], "start_s": 0.5, "duration_s": 0.1}
            ],
        }
    )
    traj = simulate(p, robot)
    s = contact_summary(traj, p.plant.friction)
    assert s["feet_lifted"] and s["feet_lifted_how"] == how
    assert 0.5 < s["feet_lifted_at_s"] < 0.7  # after the push starts, not before
    quiet = contact_summary(
        simulate(p.with_updates({"disturbances.pushes": []}), robot), p.plant.friction
    )
    assert not quiet["feet_lifted"]


def test_suspension_carries_its_share_of_the_weight(robot):
    p = load_params().with_updates(
        {"plant.feet": "contact", "suspension.enabled": True, "simulation.muscles": "sampled"}
    )
    plant = MujocoPlant.build(robot, p)
    rigid_stance(plant)
    plant.reset(np.zeros(3), np.zeros(3))
    for _ in range(600):
        plant.advance()
    out = np.zeros(len(plant.extra_columns))
    plant.measure(out)
    col = {c: i for i, c in enumerate(plant.extra_columns)}
    weight = robot.model.body_mass.sum() * GRAVITY
    tension = out[col["suspension_tension_N"]]
    # The cable was set to carry 30 % at upright; the robot sinks ~0.1 mm into the floor, so
    # the cable stretches by that much more: 500 N/m x 1e-4 m = 0.05 N.
    assert tension == pytest.approx(0.3 * weight, abs=0.1)
    normals = sum(out[col[f"foot_{n}_normal_N"]] for n in plant.foot_names)
    assert normals + tension == pytest.approx(weight, rel=1e-3)


# --- the actuator twin ----------------------------------------------------------------------


def twin_torque_now(twin: ServoTwinPlant, tau: np.ndarray) -> np.ndarray:
    """Command ``tau`` and let the servos get there with the robot held still."""
    sig = new_signals()
    sig.tau[:] = tau
    twin.apply(sig)
    twin.emu.held = True
    tau_mean = np.zeros(3)
    for _ in range(400):
        twin.advance(tau_mean)
    return pipeline.joint_torques(twin.hw, twin.emu.tensions())


def test_ideal_servos_deliver_the_commanded_torque_at_any_posture(robot, hw):
    q0 = np.radians([1.0, -2.0, 1.5])
    p = load_params().with_updates({"simulation.muscles": "sampled", "initial.q_rad": list(q0)})
    twin = ServoTwinPlant.build(robot, p, hw, ServoOptions.ideal())
    twin.reset(q0, np.zeros(3))
    tau = np.array([0.05, -0.3, 2.0])  # inside and beyond the slack zone; no limits here
    np.testing.assert_allclose(twin_torque_now(twin, tau), tau, rtol=1e-9, atol=1e-12)


def test_paper_pipeline_ignores_joint_rotation_by_the_springs_stiffness(robot, hw):
    """With only `joint_angle_error` on (Fig. 5 as printed), a joint at q loses
    n a^2 (k_stiff + k_soft) q of torque: its agonists' wires slacken by a q each (stiff
    zone) and its antagonists' stretch by a q (soft zone), computed by hand here."""
    q0 = np.radians([0.5, 0.0, 0.0])
    p = load_params().with_updates({"simulation.muscles": "sampled", "initial.q_rad": list(q0)})
    opts = dataclasses.replace(ServoOptions.ideal(), joint_angle_error=True, slack=True)
    twin = ServoTwinPlant.build(robot, p, hw, opts)
    twin.reset(q0, np.zeros(3))
    tau = np.array([1.0, 0.0, 0.0])
    got = twin_torque_now(twin, tau)
    a = moment_arm(hw, "ankle")
    n = len(servos_on(hw, "ankle", "pos"))
    sp = hw.spring
    assert a * q0[0] < sp.soft_travel_m  # the antagonists stay in their soft zone
    expected = tau[0] - n * a * a * (sp.stiff_N_per_m + sp.soft_N_per_m) * q0[0]
    assert got[0] == pytest.approx(expected, rel=1e-9)


STABLE_SAMPLED = {  # a case where the plain torque loop is stable, to compare against
    "simulation.muscles": "sampled",
    "muscles.damping_to_stiffness_s": 0.01,
    "controller.kp": [12.5, 5.0, 0.0],
    "controller.kd_over_kp": 0.2,
    "simulation.duration_s": 5.0,
}


def test_ideal_twin_follows_the_torque_driven_robot(robot, hw):
    """Tolerance: within 0.03 deg over the first 0.25 s, and sway mean, max and period within
    5 %. What remains is physics, not error: an ideal servo holds its commanded position over
    the sample, so its spring's force moves with the joint inside the sample, while the
    torque-driven plant holds the torque."""
    from biobalance.analysis.outcome import summarize

    p = load_params().with_updates(STABLE_SAMPLED)
    torque = simulate(p, robot)
    twin = simulate(p, build_plant(p, robot, hw, ServoOptions.ideal()))
    assert torque.stop == twin.stop == "completed"
    early = np.degrees(np.abs(torque["q"][:250] - twin["q"][:250])).max()
    assert early < 0.03
    a, b = summarize(torque, p), summarize(twin, p)
    assert a["outcome"] == b["outcome"] == "sway"
    for key in ("ankle_mean_deg", "ankle_max_deg", "sway_period_s"):
        assert b[key] == pytest.approx(a[key], rel=0.05), key


@pytest.mark.parametrize(
    "name", [n for n in ServoOptions.names() if n != "command_rate"] + ["command_rate"]
)
def test_each_imperfection_can_be_switched_on_alone(robot, hw, name):
    opts = ServoOptions.only(name)
    assert [getattr(opts, n) for n in ServoOptions.names()] == [
        n == name for n in ServoOptions.names()
    ]
    # A posture far enough from upright that the commands reach the pulse limits.
    p = load_params().with_updates(
        {**STABLE_SAMPLED, "simulation.duration_s": 0.6, "initial.q_rad": [0.3, 0.0, 0.0]}
    )
    ideal = simulate(p, build_plant(p, robot, hw, ServoOptions.ideal()))
    one = simulate(p, build_plant(p, robot, hw, opts))
    assert one.meta["servo_options"][name] is True
    n = min(len(ideal.log), len(one.log))
    assert np.abs(ideal["q"][:n] - one["q"][:n]).max() > 1e-7, f"{name} changed nothing"


def test_twin_command_rate_comes_from_the_serial_budget(robot):
    ssc = load_hardware(example_path("pololu-ssc"))
    p = load_params().with_updates({"simulation.muscles": "sampled"})
    twin = ServoTwinPlant.build(robot, p, ssc)
    # 20 servos x 6 bytes at 38400 baud: 32 updates/s -> a command every 32nd sample.
    assert twin.command_every == 32


def test_diagnose_writes_a_consistent_report(robot, tmp_path):
    from biobalance.experiments.diagnose import MODES, diagnose, n_runs

    p = load_params().with_updates({"simulation.duration_s": 0.5})
    rows = diagnose(p, robot, load_hardware(example_path("pololu-ssc")), tmp_path)
    # one row per mode x gain scale x IC; n_runs also counts "On the robot"'s 3 x 4 twin runs
    assert len(rows) == n_runs(on_robot=False) == len(MODES) * 3 * 4
    assert n_runs() == n_runs(on_robot=False) + 3 * 4  # the twin runs, controller off too
    assert "## On the robot" in (tmp_path / "report.md").read_text()
    on_disk = list(csv.DictReader((tmp_path / "diagnose.csv").open()))
    assert len(on_disk) == len(rows)
    for name in ("outcomes.png", "ground_x1.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 0
    report = (tmp_path / "report.md").read_text()
    for r in on_disk:
        assert (
            f"| {r['mode']} | x{float(r['gain_scale']):g} | {float(r['ic_rad']):+.2f} | "
            f"{r['outcome']} |" in report
        )
    assert "## The paper's explanations, against the model" in report
    assert (tmp_path / rows[0]["folder"] / "ground_reaction.csv").exists()
    assert sole_extent(robot) == pytest.approx((-0.05, 0.13))


@pytest.mark.parametrize("realisation", ["equilibrium", "torque"])
def test_the_twin_starts_and_steps_as_run_does(robot, hw, realisation):
    """The runner's shaping (hardware.safety.CommandShaper) in the twin: no command moves a
    servo by more than ``max_step_us`` (one protocol step of rounding aside), and the start
    ramps from the measured posture, so at the first sample the springs push back far less
    than with the pipeline's upright command sent at once (command_shaping off)."""
    p = load_params().with_updates(
        {"plant.feet": "contact", "initial.q_rad": [0.02, 0.0, 0.0], "simulation.duration_s": 1.0}
    )
    first = {}
    for shaping in (True, False):
        opts = dataclasses.replace(ServoOptions(), command_shaping=shaping)
        twin = ServoTwinPlant.build(robot, p, hw, opts, realisation=realisation)
        traj = simulate(p, twin)
        pulses = np.column_stack([traj[f"pulse_{s.name}"] for s in hw.servos])
        sent = pulses[:: twin.command_every]
        if shaping:
            step = np.abs(np.diff(sent, axis=0)).max()
            assert step <= hw.safety.max_step_us + 0.5, step
        first[shaping] = abs(traj["tau_springs_ankle"][0])
    if realisation == "equilibrium":  # the torque realisation's start is just taut either way
        assert first[True] < 0.1 * first[False], first
