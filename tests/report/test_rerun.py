"""Rerun recordings (``simulate --rerun-save``, ``biobalance view``), read back with Rerun's own
chunk reader (``rerun.chunk.RrdReader``) and checked against the run folder's CSV files and
against the robot file's geometry by hand. No viewer is ever spawned (no display here)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import cli_process
import numpy as np
import pytest

from biobalance.io.trajectory_csv import read_trajectory_csv

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

CLI = [sys.executable, "-m", "biobalance.cli"]
ROBOT_XML = Path(__file__).parents[2] / "src" / "biobalance" / "data" / "robot.xml"
MAESTRO = Path(__file__).parents[2] / "src" / "biobalance" / "data" / "hardware" / "maestro.toml"


def run(*args: str) -> subprocess.CompletedProcess:
    return cli_process.run([*CLI, *args], capture_output=True, text=True, timeout=300)


def read_rrd(path: Path) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, list[str]]]:
    """Every temporal entity's columns (``time`` [s] and each component, one row per sample)
    and every static entity's component names, from the recording store of an .rrd file."""
    store = RrdReader(path).stream().collect()
    temporal: dict[str, dict[str, list]] = {}
    static: dict[str, list[str]] = {}
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if not n.startswith("rerun.controls")]
        if chunk.is_static:
            static.setdefault(chunk.entity_path, []).extend(names)
            continue
        cols = temporal.setdefault(chunk.entity_path, {})
        for name in names:
            values = batch.column(batch.schema.names.index(name)).to_pylist()
            cols.setdefault(name, []).extend(values)
    out = {}
    for entity, cols in temporal.items():
        t = np.array([v.total_seconds() for v in cols.pop("time")])
        order = np.argsort(t, kind="stable")
        out[entity] = {"time": t[order]}
        for name, values in cols.items():
            out[entity][name] = np.array(values, dtype=float)[order]
    return out, static


def view_names(path: Path) -> list[str]:
    """The display names of the blueprint's views."""
    reader = RrdReader(path)
    store = reader.stream(store=reader.blueprints()[0]).collect()
    names = []
    for chunk in store.stream():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            col = batch.column(batch.schema.names.index("ViewBlueprint:display_name"))
            names += [v[0] for v in col.to_pylist() if v]
    return names


@pytest.fixture(scope="module")
def fixed_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fixed") / "run"
    r = run("simulate", "--duration", "0.3", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def scalars(series: dict, entity: str) -> tuple[np.ndarray, np.ndarray]:
    cols = series[entity]
    return cols["time"], cols["Scalars:scalars"].reshape(-1)


def test_view_saves_every_csv_column_as_a_series(fixed_run, tmp_path):
    rrd = tmp_path / "run.rrd"
    r = run("view", str(fixed_run), "--save", str(rrd))
    assert r.returncode == 0, r.stderr
    assert rrd.is_file() and not list(tmp_path.glob(".*.tmp"))
    series, static = read_rrd(rrd)
    header, data = read_trajectory_csv(fixed_run / "trajectory.csv")
    # The entity paths are explicit and named here by hand, one per column.
    expected = {
        "q_ankle": "/angles/measured/ankle",
        "qd_hip": "/velocities/measured/hip",
        "gain_knee": "/gains/knee",
        "u_ankle": "/neural_input/ankle",
        "stretch_cmd_ankle_pos": "/muscles/stretch/command/ankle_pos",
        "stretch_filt_hip_neg": "/muscles/stretch/filtered/hip_neg",
        "force_passive_knee_pos": "/muscles/force/passive/knee_pos",
        "force_active_ankle_neg": "/muscles/force/active/ankle_neg",
        "tau_ankle": "/torques/controller/ankle",
    }
    for column, entity in expected.items():
        t, v = scalars(series, entity)
        np.testing.assert_array_equal(t, data[:, 0])  # exact to the nanosecond timeline
        np.testing.assert_array_equal(v, data[:, header.index(column)])
    # Every column has its series (t is the timeline itself).
    n_series = sum(1 for e in series if "Scalars:scalars" in series[e])
    assert n_series >= len(header) - 1 + 3 + 6  # + ground reaction (3) + total forces (6)
    # The total muscle force is F = F_pass + F_act (Eq. 1).
    _, total = scalars(series, "/muscles/force/total/ankle_pos")
    f = (
        data[:, header.index("force_passive_ankle_pos")]
        + data[:, header.index("force_active_ankle_pos")]
    )
    np.testing.assert_allclose(total, f, rtol=0, atol=1e-12)
    # Fixed feet: ground_reaction.csv becomes the ground force and centre of pressure.
    gh, gd = read_trajectory_csv(fixed_run / "ground_reaction.csv")
    np.testing.assert_array_equal(scalars(series, "/ground/force/z")[1], gd[:, gh.index("grf_z_N")])
    np.testing.assert_array_equal(
        scalars(series, "/ground/cop/x")[1], gd[:, gh.index("grf_cop_x_m")]
    )
    assert "SeriesLines:names" in static["/angles/measured/ankle"]
    views = view_names(rrd)
    for name in ("Robot (3-D)", "Joint angles [rad]", "Joint torques [N m]", "Muscle forces [N]"):
        assert name in views
    assert "Ground reaction force [N]" in views


def _body_offsets() -> dict[str, np.ndarray]:
    """Each body's position in its parent [m], read from robot.xml by hand (no MuJoCo)."""
    root = ET.parse(ROBOT_XML).getroot()
    return {
        b.get("name"): np.array([float(x) for x in b.get("pos", "0 0 0").split()])
        for b in root.iter("body")
    }


def test_the_robot_pose_is_the_planar_chain_of_the_logged_angles(fixed_run, tmp_path):
    rrd = tmp_path / "pose.rrd"
    assert run("view", str(fixed_run), "--save", str(rrd)).returncode == 0
    series, static = read_rrd(rrd)
    header, data = read_trajectory_csv(fixed_run / "trajectory.csv")
    qa, qk = data[:, header.index("q_ankle")], data[:, header.index("q_knee")]
    off = _body_offsets()
    ankle = off["feet"] + off["shanks"]  # the ankle joint sits at the shanks' origin
    shank, thigh = off["thighs"][2], off["trunk"][2]  # link lengths along z [m]
    # SPEC 1: positive angles pitch the upper link forward, a rotation about +y.
    knee = ankle + np.column_stack([shank * np.sin(qa), 0 * qa, shank * np.cos(qa)])
    hip = knee + np.column_stack([thigh * np.sin(qa + qk), 0 * qa, thigh * np.cos(qa + qk)])
    for body, expected in (("thighs", knee), ("trunk", hip)):
        cols = series[f"/robot/{body}"]
        np.testing.assert_array_equal(cols["time"], data[:, 0])
        got = cols["Transform3D:translation"].reshape(-1, 3)
        np.testing.assert_allclose(got, expected, atol=1e-9)
        # The trunk's rotation: about +y by the sum of the angles below it.
        angle = qa + qk + (data[:, header.index("q_hip")] if body == "trunk" else 0.0)
        quat = cols["Transform3D:quaternion"].reshape(-1, 4)  # x, y, z, w
        np.testing.assert_allclose(quat[:, 1], np.sin(angle / 2), atol=1e-9)
        np.testing.assert_allclose(quat[:, 3], np.cos(angle / 2), atol=1e-9)
    # The robot file's own geometry, once, under its bodies.
    assert "Capsules3D:radii" in static["/robot/shanks/shank_left"]
    assert "Boxes3D:half_sizes" in static["/robot/feet/foot_left"]


@pytest.mark.parametrize("mode", ["contact", "twin"])
def test_simulate_rerun_save_records_foot_forces_and_servo_pulses(mode, tmp_path):
    out, rrd = tmp_path / "run", tmp_path / "sim.rrd"
    extra = (
        ["--feet", "contact"]
        if mode == "contact"
        else ["--actuators", "servo", "--hardware", str(MAESTRO)]
    )
    r = run("simulate", "--duration", "0.2", "--out", str(out), "--rerun-save", str(rrd), *extra)
    assert r.returncode == 0, r.stderr
    series, _ = read_rrd(rrd)
    header, data = read_trajectory_csv(out / "trajectory.csv")
    if mode == "contact":
        pairs = {c: "/ground/force/" + c[5:-2] for c in header if c.endswith("_normal_N")}
        pairs |= {c: "/ground/cop/" + c[5:-8] for c in header if c.endswith("_cop_x_m")}
        pairs["foot_pitch_rad"] = "/feet/pitch"
        assert len(pairs) == 5  # two foot geoms in robot.xml: normal and cop each, and pitch
        assert "/robot/ground_reaction" in series
    else:
        pairs = {c: "/servos/pulse/" + c[6:] for c in header if c.startswith("pulse_")}
        pairs |= {f"tau_springs_{j}": f"/torques/springs/{j}" for j in ("ankle", "knee", "hip")}
        assert len(pairs) > 3
    for column, entity in pairs.items():
        t, v = scalars(series, entity)
        # The recording has the run's full precision, the CSV 10 significant digits.
        np.testing.assert_allclose(t, data[:, 0], atol=1e-9)
        np.testing.assert_allclose(v, data[:, header.index(column)], rtol=1e-9, atol=1e-12)


def test_a_recording_sent_in_blocks_equals_one_sent_whole(fixed_run, tmp_path):
    """The live path (``run``/``emulate`` send their log in blocks as it grows)."""
    from biobalance.report.animation.run_folder import load_run
    from biobalance.report.rerun import open_recording

    r = load_run(fixed_run)
    rec = open_recording(r.header, robot=r.robot, save=tmp_path / "blocks.rrd")
    for block in np.array_split(r.data, 7):
        rec.send(block)
    assert rec.close() == tmp_path / "blocks.rrd"
    series, _ = read_rrd(tmp_path / "blocks.rrd")
    t, v = scalars(series, "/angles/measured/ankle")
    np.testing.assert_array_equal(t, r.t)
    np.testing.assert_array_equal(v, r.col("q_ankle"))
    assert series["/robot/trunk"]["Transform3D:translation"].size == 3 * r.data.shape[0]


def test_view_errors_are_one_line_and_write_nothing(fixed_run, tmp_path):
    r = run("view", str(tmp_path / "nope"), "--save", str(tmp_path / "x.rrd"))
    assert r.returncode == 2 and r.stderr.startswith("error:") and len(r.stderr.splitlines()) == 1
    r = run("view", str(fixed_run), "--save", str(tmp_path / "missing" / "x.rrd"))
    assert r.returncode == 2 and "does not exist" in r.stderr
    r = run("view", str(fixed_run), "--save", str(tmp_path))
    assert r.returncode == 2 and "is a folder" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_entity_paths_cover_every_logged_column():
    from biobalance.report.rerun import entity_path
    from biobalance.sim.disturbances import COLUMNS as DIST
    from biobalance.trajectory import COLUMNS

    paths = [entity_path(c)[0] for c in (*COLUMNS[1:], *DIST, "grf_x_N", "foot_x_m")]
    assert len(set(paths)) == len(paths)  # no two columns share a series
    assert not [p for p in paths if p.startswith("other/")]
    assert entity_path("pulse_ankle left")[0] == "servos/pulse/ankle\\ left"


def test_run_rerun_save_records_the_hardware_log(tmp_path):
    """``run --rerun-save`` records the hardware loop's own log: the servo pulses it sent and
    the angles it read, sample for sample (a dry run: no port)."""
    log, rrd = tmp_path / "dry", tmp_path / "dry.rrd"
    r = run(
        "run", "--hardware", str(MAESTRO), "--dry-run", "--duration", "0.05",
        "--log", str(log), "--rerun-save", str(rrd),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    series, _ = read_rrd(rrd)
    header, data = read_trajectory_csv(log / "trajectory.csv")
    pulses = [c for c in header if c.startswith("pulse_")]
    assert pulses
    for column in [*pulses, "q_ankle"]:
        entity = "/servos/pulse/" + column[6:] if column in pulses else "/angles/measured/ankle"
        t, v = scalars(series, entity)
        np.testing.assert_allclose(t, data[:, 0], atol=1e-9)
        np.testing.assert_allclose(v, data[:, header.index(column)], rtol=1e-9, atol=1e-12)


@pytest.mark.realtime  # a wall-clock loop over a pseudo-terminal
def test_emulate_rerun_save_streams_the_emulated_robot(tmp_path):
    """``emulate --rerun-save``: the robot behind the pty, tick by tick. A client sets two
    servos' targets over the line (Maestro compact protocol, written here by hand); the
    recording must show the pulses received, the robot held at --ic-ankle until the first
    command, slack wires on the servos never switched on, and its weight on the floor."""
    import os
    import time
    import tomllib
    import tty

    hw = tomllib.loads(MAESTRO.read_text())
    servos = hw["servos"]
    pulses = {servos[0]["name"]: 1600.0, servos[1]["name"]: 1450.0}  # [us]
    link, rrd = tmp_path / "pty", tmp_path / "emulate.rrd"
    args = ["emulate", "--hardware", str(MAESTRO), "--link", str(link), "--duration", "1.0"]
    proc = cli_process.Popen(
        [*CLI, *args, "--ic-ankle", "0.01", "--rerun-save", str(rrd)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 60
    while not link.is_symlink():
        assert proc.poll() is None and time.monotonic() < t_end, proc.communicate()
        time.sleep(0.02)
    fd = os.open(link, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    # Set Target [Pololu Maestro user's guide 5.e]: 0x84, channel, target in quarter-us as
    # two 7-bit bytes. Resent every 20 ms: the board's 0.5 s serial timeout stays quiet.
    by_channel = {s["channel"]: pulses[s["name"]] for s in servos[:2]}
    message = b"".join(
        bytes([0x84, ch, int(4 * us) & 0x7F, (int(4 * us) >> 7) & 0x7F])
        for ch, us in by_channel.items()
    )
    try:
        time.sleep(0.2)
        while proc.poll() is None:
            try:
                os.write(fd, message)
            except OSError:  # the emulator closed the line: it is done
                break
            time.sleep(0.02)
    finally:
        os.close(fd)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "wrote" in stderr and rrd.is_file()

    series, static = read_rrd(rrd)
    t, ankle = scalars(series, "/angles/true/ankle")
    np.testing.assert_allclose(t, np.arange(len(t)) * 1e-3, atol=1e-9)  # every 1 ms tick
    assert t[-1] == pytest.approx(1.0)
    first = {}
    for name, us in pulses.items():
        tp, pulse = scalars(series, f"/servos/pulse/{name}")
        np.testing.assert_array_equal(tp, t)
        received = np.flatnonzero(np.isfinite(pulse))
        assert received.size and np.isnan(pulse[: received[0]]).all()
        assert pulse[-1] == us  # what the client sent
        first[name] = received[0]
    k0 = min(first.values())
    assert 5 <= k0 and t[k0] < 0.9  # (the emulated clock may lag the client's under load)
    # Held by hand at the initial posture until the first command (Section 3.3).
    np.testing.assert_array_equal(ankle[:k0], 0.01)
    for j in ("knee", "hip"):
        np.testing.assert_array_equal(scalars(series, f"/angles/true/{j}")[1][:k0], 0.0)
    stall_N = 0.324 / 0.012  # HS-422 stall torque over the 12 mm horn (sim.servo_robot)
    for s in servos:
        _, tension = scalars(series, f"/springs/tension/{s['name']}")
        assert np.all((tension >= 0) & (tension <= stall_N + 1e-9))
        if s["name"] not in pulses:  # never switched on: its wire is slack
            np.testing.assert_array_equal(tension, 0.0)
            assert np.isnan(scalars(series, f"/servos/pulse/{s['name']}")[1]).all()
    # On the floor (emulate's default): the feet carry the robot's weight while it is held.
    mass_kg = 0.20 + 0.42 + 0.68 + 0.69  # robot.xml's four bodies
    normal = sum(scalars(series, f"/ground/force/{f}_normal")[1] for f in ("left", "right"))
    np.testing.assert_allclose(normal[1:k0].mean(), mass_kg * 9.81, rtol=0.02)
    assert series["/robot/trunk"]["Transform3D:translation"].size == 3 * len(t)
    assert "Boxes3D:half_sizes" in static["/robot/feet/foot_left"]
    assert {"Spring tensions [N]", "Servo pulses [us]", "Joint angles [rad]"} <= set(
        view_names(rrd)
    )
