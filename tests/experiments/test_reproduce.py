"""``reproduce`` end to end: every promised file, a report that reflects the runs."""

from __future__ import annotations

import csv
import json
import sys

import cli_process

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.reproduce import reproduce

ICS = ("ic_+0.01", "ic_-0.01", "ic_+0.02", "ic_-0.02")


def test_reproduce_small_grid(tmp_path):
    grid = {"kp_ankle": (25.0,), "kp_knee": (185.0,), "kd_over_kp": (0.3, 0.75)}
    p = load_params().with_updates({"simulation.duration_s": 8.0})
    result = reproduce(p, load_robot(), tmp_path, grid=grid, on_robot=False)
    assert (tmp_path / "fig03_gain_multiplier.png").read_bytes()[:4] == b"\x89PNG"
    # on_robot=False skips the section "On the robot" and its files
    assert result["on_robot"] is None and not (tmp_path / "on_robot.csv").exists()
    for folder in ("paper_gains", "found_gains"):
        assert (tmp_path / folder / "ankle_torque.png").exists()
        for ic in ICS:
            for name in ("trajectory.csv", "summary.json", "trajectory.png"):
                assert (tmp_path / folder / ic / name).exists(), (folder, ic, name)
    rows = list(csv.DictReader((tmp_path / "gain_search.csv").open()))
    assert len(rows) == 2
    # (25, 185, 0.3) sways from all four on the default robot, (25, 185, 0.75) settles: the
    # search must pick the one that qualifies.
    by_kd = {float(r["kd_over_kp"]): r for r in rows}
    assert by_kd[0.3]["all_sway"] == "True" and by_kd[0.75]["all_sway"] == "False"
    assert result["best"].kd_over_kp == 0.3
    report = (tmp_path / "report.md").read_text()
    assert "Kp = diag(25, 185, 0), Kd = 0.3 Kp" in report
    for ic, s in zip(ICS, result["paper"], strict=True):
        on_disk = json.loads((tmp_path / "paper_gains" / ic / "summary.json").read_text())
        assert on_disk["outcome"] == s["outcome"]
        assert f"| {s['outcome']} |" in report
    assert (tmp_path / "sampled_muscles" / "summary.json").exists()


def test_reproduce_cli_short(tmp_path):
    out = tmp_path / "paper"
    r = cli_process.run(
        [
            sys.executable,
            "-m",
            "biobalance.cli",
            "reproduce",
            "--out",
            str(out),
            "--duration",
            "3",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert (out / "report.md").exists()
    assert "wrote" in r.stdout
    # the section "On the robot": its figure, its table, prose from its runs
    report = (out / "report.md").read_text()
    assert "## On the robot" in report and (out / "on_robot.png").exists()
    rows = list(csv.DictReader((out / "on_robot.csv").open()))
    assert [r["realisation"] for r in rows] == ["torque"] * 4 + ["equilibrium"] * 4
    assert {float(r["duration_s"]) for r in rows} == {5.0}  # 3 s raised to the 5 s floor
    for r in rows:
        assert f"{float(r['ankle_min_deg']):+.2f}..{float(r['ankle_max_deg']):+.2f}" in report
    assert f"commands at the serial budget ({float(rows[0]['command_rate_hz']):.4g} Hz" in report


def test_like_for_like_energy_comparison(tmp_path):
    """With the searched gains constant gain falls (its knee loop at G = 1); reproduce then
    lowers the knee gain until both variants stand, and compares effort there."""
    from biobalance.experiments.reproduce import like_for_like_gains
    from biobalance.sim.loop import simulate

    p = load_params().with_updates(
        {
            "controller.kp": [12.5, 185.0, 0.0],
            "controller.kd_over_kp": 0.2,
            "simulation.duration_s": 8.0,
        }
    )
    fair = like_for_like_gains(p, load_robot())
    assert fair is not None and fair.controller.kp[1] < 185.0
    for variant in ("scheduled", "constant"):
        pv = fair.with_updates({"controller.variant": variant, "initial.q_rad": [0.02, 0, 0]})
        from biobalance.analysis.outcome import summarize

        assert summarize(simulate(pv, load_robot()), pv)["outcome"] not in ("fell", "diverged")
    grid = {"kp_ankle": (12.5,), "kp_knee": (185.0,), "kd_over_kp": (0.2,)}
    result = reproduce(p, load_robot(), tmp_path, grid=grid, on_robot=False)
    assert "## On the robot" not in (tmp_path / "report.md").read_text()
    report = (tmp_path / "report.md").read_text()
    assert "### Energy, like for like" in report
    rows = {(r["ic"], r["variant"]): r for r in result["like_for_like"]}
    for ic in (0.01, -0.01, 0.02, -0.02):
        s, c = rows[(ic, "scheduled")], rows[(ic, "constant")]
        word = "lower" if s["active_tension_time_Ns"] < c["active_tension_time_Ns"] else "higher"
        assert f"{ic:+.2f} rad: **{word} with scheduling**" in report or "mixed" in report


def _scaled_robot(tmp_path, factor):
    """data/robot.xml with every moving link's mass (and inertia) times ``factor``; its moving
    mass and centre-of-mass height computed here from the file's own numbers (body positions
    and <inertial> elements), independently of biobalance."""
    import xml.etree.ElementTree as ET

    from biobalance.config.robot import default_robot_path

    tree = ET.parse(default_robot_path())
    mass = moment = 0.0

    def walk(body, z0):
        nonlocal mass, moment
        z = z0 + float(body.get("pos", "0 0 0").split()[2])
        inertial = body.find("inertial")
        if body.find("joint") is not None and inertial is not None:
            m = float(inertial.get("mass")) * factor
            inertial.set("mass", f"{m:.6g}")
            d = [float(v) * factor for v in inertial.get("diaginertia").split()]
            inertial.set("diaginertia", " ".join(f"{v:.6g}" for v in d))
            mass += m
            moment += m * (z + float(inertial.get("pos").split()[2]))
        for child in body.findall("body"):
            walk(child, z)

    for body in tree.getroot().find("worldbody").findall("body"):
        walk(body, 0.0)
    path = tmp_path / "scaled.xml"
    tree.write(path)
    return path, mass, moment / mass


def test_report_numbers_come_from_the_robot_used(tmp_path):
    """With 1.5x the masses, report.md quotes the new mass and gravity
    stiffness, none of the default robot's."""
    from biobalance.config.robot import load_robot as load

    path, mass, com_z = _scaled_robot(tmp_path, 1.5)
    ankle_z = 0.05  # robot.xml: the shank body (ankle axis) sits 0.05 m above the feet
    k_gravity = mass * 9.81 * (com_z - ankle_z)
    p = load_params().with_updates({"simulation.duration_s": 3.0})
    grid = {"kp_ankle": (12.5,), "kp_knee": (10.0,), "kd_over_kp": (0.15,)}
    reproduce(p, load(path), tmp_path / "out", grid=grid)
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"moving mass {mass:.3g} kg" in report
    assert f"{com_z:.3f} m above the floor" in report
    assert f"= {k_gravity:.2f} N m/rad" in report
    assert "1.79 kg" not in report and "6.65 N m/rad" not in report
    assert "a user's robot file" in report
    # the section "On the robot" ran this robot too
    section = report[report.index("## On the robot") :]
    assert f"m g h = {k_gravity:.3g} N m/rad" in section


def test_a_gain_set_reads_as_the_paper_writes_one():
    # what reproduce prints after "searched gains" and report.md's heading say
    from biobalance.experiments.tune.gains import Gains

    assert str(Gains(12.5, 185.0, 0.2)) == "Kp = diag(12.5, 185, 0), Kd = 0.2 Kp"
