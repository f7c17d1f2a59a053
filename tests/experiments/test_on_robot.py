"""The reports' section "On the robot" is computed from its runs, the robot and the hardware
file actually used (experiments.reproduce.on_robot)."""

from __future__ import annotations

import math
import tomllib

import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.experiments.reproduce.on_robot import (
    EQUILIBRIUM_PROFILE,
    ROBOT_MAX_S,
    ROBOT_MIN_S,
    equilibrium_gains,
    n_robot_runs,
    on_robot_section,
    robot_duration,
    run_on_robot,
    write_on_robot,
)
from biobalance.hardware.config import example_path, load_hardware, with_realisation

SHORT_S = 2.0  # [s] long enough for the paper's gains to fall through Fig. 5 (0.9-1.5 s)


def _ankle_by_hand(profile: str) -> tuple[float, int, float]:
    """(arm a [m], ankle servos n, k = n a^2 k_stiff [N m/rad]) from the TOML text itself."""
    doc = tomllib.loads(example_path(profile).read_text())
    g = doc["joints"]["ankle"]
    a = g["attach_distance_m"] * math.sin(math.radians(g["wire_angle_deg"]))
    n = sum(s["joint"] == "ankle" for s in doc["servos"])
    return a, n, n * a**2 * doc["spring"]["stiff_N_per_m"]


@pytest.fixture(scope="module")
def nominal():
    p = load_params().with_updates({"simulation.duration_s": SHORT_S})
    robot = load_robot()
    hw = load_hardware(example_path("pololu-ssc"))
    ticks: list[int] = []
    runs = run_on_robot(p, robot, hw, "pololu-ssc.toml", SHORT_S, lambda: ticks.append(1))
    # the progress bar's total: one tick per twin run, the controller-off ones included
    assert len(ticks) == n_robot_runs()
    return p, robot, runs, "\n".join(on_robot_section(runs, p, robot))


def test_duration_is_the_reports_within_limits():
    assert robot_duration(0.6) == ROBOT_MIN_S
    assert robot_duration(3.0) == ROBOT_MIN_S
    assert robot_duration(12.0) == 12.0
    assert robot_duration(60.0) == ROBOT_MAX_S


def test_equilibrium_gains_from_the_file_else_the_shipped_profile():
    hw = load_hardware(example_path("pololu-ssc"))
    kp, kdr, source = equilibrium_gains(hw)
    assert (kp, kdr) == (list(hw.control.kp), hw.control.kd_over_kp)
    assert "hardware file" in source
    # without gains in [control] (the torque file's are dropped): the shipped profile's, read
    # here from its TOML text
    bare = with_realisation(with_realisation(hw, "torque"), "equilibrium")
    assert bare.control.kp is None
    want = tomllib.loads(example_path(EQUILIBRIUM_PROFILE).read_text())["control"]
    kp, kdr, source = equilibrium_gains(bare)
    assert kp == want["kp"] and kdr == want["kd_over_kp"]
    assert source == f"the shipped {EQUILIBRIUM_PROFILE}.toml's [control]"


def test_section_prose_is_the_runs(nominal, tmp_path):
    p, _robot, runs, text = nominal
    assert text.startswith("## On the robot")
    tq, eq = runs.of("torque"), runs.of("equilibrium")
    assert [r["q0"] for r in tq] == list(PAPER_ICS_RAD) == [r["q0"] for r in eq]
    # the realisations are passed explicitly, each with its own gains
    assert all(r["kp_used"] == list(p.controller.kp) for r in tq)
    assert all(r["kp_used"] == list(runs.hardware.control.kp) for r in eq)
    assert "Kp = diag(185, 185, 0), Kd = 0.75 Kp" in text  # the report's own (paper's) gains
    # one table row per run, its cells from the run's own numbers
    for r in runs.rows:
        stands = "yes" if r["outcome"] not in ("fell", "diverged") else "no"
        down = "yes" if not (r["feet_lifted"] or r["feet_slipped"]) else "no"
        row = f"| {r['realisation']} | {r['q0']:+.2f} | {stands} | {down} |"
        assert row in text, row
        assert f"{r['ankle_min_deg']:+.2f}..{r['ankle_max_deg']:+.2f}" in text
    # the command interval is the run's (the serial budget of the file), in the prose
    rate = tq[0]["command_rate_hz"]
    assert f"every {1e3 / rate:.3g} ms" in text and f"T_h = {1e3 / rate:.3g} ms" in text
    fell = [r["t_end_s"] for r in tq if r["outcome"] == "fell"]
    if fell:
        span = f"{min(fell):.3f}-{max(fell):.3f} s" if min(fell) != max(fell) else ""
        assert f"fell in {len(fell)}/4 runs, at t = {span}" in text
    # the springs' ankle stiffness, by hand from the TOML text
    a, n, k = _ankle_by_hand("pololu-ssc")
    assert f"= {n} x {a:.4g}^2 x 6355 = {k:.3g} N m/rad" in text
    # figure and table written
    write_on_robot(runs, tmp_path)
    assert (tmp_path / "on_robot.png").read_bytes()[:4] == b"\x89PNG"
    lines = (tmp_path / "on_robot.csv").read_text().splitlines()
    assert len(lines) == 1 + len(runs.rows)


def test_section_follows_the_hardware_and_the_robot(nominal, tmp_path):
    """Another pretension changes the equilibrium runs and the prose's numbers; a heavier
    robot changes gravity's stiffness and the hip's inertia in the prose."""
    from test_reproduce import _scaled_robot

    p, _robot, runs0, text0 = nominal
    hw = load_hardware(example_path("pololu-ssc"))
    hw2 = hw.model_copy(update={"control": hw.control.model_copy(update={"pretension_m": 0.002})})
    path, mass, com_z = _scaled_robot(tmp_path, 1.5)
    heavy = load_robot(path)
    runs = run_on_robot(p, heavy, hw2, "pre2.toml", SHORT_S)
    text = "\n".join(on_robot_section(runs, p, heavy))
    a, _n, _k = _ankle_by_hand("pololu-ssc")
    assert "pretension 2 mm" in text and "pretension 1 mm" in text0
    assert f"+-{math.degrees(0.002 / a):.3g} deg" in text
    rms0 = [r["ankle_rms_late_deg"] for r in runs0.of("equilibrium")]
    rms = [r["ankle_rms_late_deg"] for r in runs.of("equilibrium")]
    assert rms != rms0
    k_gravity = mass * 9.81 * (com_z - 0.05)  # robot.xml: the ankle axis 0.05 m above the feet
    assert f"m g h = {k_gravity:.3g} N m/rad" in text
    assert "m g h = 6.65 N m/rad" in text0 and "6.65 N m/rad" not in text
    assert "with pre2.toml" in text


def test_the_section_flag_does_not_shadow_the_robot_file_option():
    """``--robot FILE`` is the robot file in every command; the section's switch is
    ``--on-robot/--no-on-robot`` (a ``--robot/--no-robot`` flag took ``--robot``)."""
    import typer.main

    from biobalance.cli.main import app

    commands = typer.main.get_command(app).commands
    for name in ("reproduce", "diagnose"):
        opts = {o: p.name for p in commands[name].params for o in (*p.opts, *p.secondary_opts)}
        assert opts["--robot"] == "robot" and opts["--no-on-robot"] == opts["--on-robot"]
        assert opts["--on-robot"] != "robot"
