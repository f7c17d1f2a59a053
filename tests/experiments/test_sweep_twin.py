"""Sweeps of the actuator twin: the spec's twin keys, the robot's unknowns as axes, the
physical-vs-belief split, the robot summary and the standing report (docs/sweep.md).

Runs are 0.2-0.4 s of simulated time on a handful of trials, so each test takes seconds.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cli_process
import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.experiments import sweep as sw
from biobalance.experiments import trials as runner
from biobalance.hardware.config import load_hardware, with_realisation
from biobalance.sim.unknowns import Deviation

pq = pytest.importorskip("pyarrow.parquet")

ROOT = Path(__file__).resolve().parents[2]
MAESTRO = ROOT / "examples" / "hardware" / "maestro.toml"
G = 9.81  # robot.xml's gravity [m/s^2]

TWIN_TOP = """
feet = "contact"
actuators = "servo"
hardware = "hw/maestro.toml"
sensing = false
realisation = "equilibrium"

[base]
simulation.duration_s = {duration}
controller.kp = [0.05, 0.0, 0.0]
controller.kd_over_kp = 1.0
"""


@pytest.fixture(scope="module")
def base():
    return load_params()


@pytest.fixture
def spec_dir(tmp_path):
    """A folder with the spec beside a copy of the hardware file in hw/ (relative path)."""
    (tmp_path / "hw").mkdir()
    (tmp_path / "hw" / "maestro.toml").write_text(MAESTRO.read_text())
    return tmp_path


def write(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


# --- physical hardware and body scales, against the file's numbers --------------------------


def test_physical_hardware_scales_springs_speed_and_slack_and_keeps_the_belief():
    hw = load_hardware(MAESTRO)
    names = [s.name for s in hw.servos]
    unknowns = {"spring_scale": 1.1, "servo_speed_scale": 0.7}
    slack = {f"slack_error_deg.{names[0]}": 0.5, f"slack_error_deg.{names[3]}": -0.8}
    phys = runner.physical_hardware(hw, Deviation({**unknowns, **slack}))
    assert phys.spring.soft_N_per_m == pytest.approx(191.0 * 1.1)  # maestro.toml [paper 2.2]
    assert phys.spring.stiff_N_per_m == pytest.approx(6355.0 * 1.1)
    assert phys.spring.soft_travel_m == hw.spring.soft_travel_m
    assert phys.servo_model.speed_deg_per_s == pytest.approx(316.0 * 0.7)
    assert phys.servos[0].slack_angle_deg == pytest.approx(30.2 + 0.5)  # r_ankle_pos
    assert phys.servos[3].slack_angle_deg == pytest.approx(30.8 - 0.8)  # r_knee_pos_2
    assert phys.servos[1].slack_angle_deg == hw.servos[1].slack_angle_deg
    assert hw.spring.stiff_N_per_m == 6355.0 and hw.servos[0].slack_angle_deg == 30.2


def test_physical_hardware_unknown_servo_is_one_line_input_error():
    with pytest.raises(InputError, match="unknown servo 'r_elbow'") as exc:
        runner.physical_hardware(
            load_hardware(MAESTRO), Deviation({"slack_error_deg.r_elbow": 1.0})
        )
    assert "\n" not in str(exc.value)


def test_scale_bodies_mass_inertia_com_and_weight(robot):
    m = _model_copy(robot)
    trunk, feet = m.body("trunk").id, m.body("feet").id
    mass0, inertia0, ipos0 = m.body_mass.copy(), m.body_inertia.copy(), m.body_ipos.copy()
    weight = runner.scale_bodies(
        m,
        {
            "mass_scale.trunk": 1.2,
            "inertia_scale.trunk": 0.7,
            "com_scale.trunk": 0.9,
            "mass_scale.feet": 0.8,
        },
    )
    assert m.body_mass[trunk] == pytest.approx(mass0[trunk] * 1.2)
    np.testing.assert_allclose(m.body_inertia[trunk], inertia0[trunk] * 1.2 * 0.7)
    np.testing.assert_allclose(m.body_ipos[trunk], ipos0[trunk] * 0.9)
    assert m.body_mass[feet] == pytest.approx(mass0[feet] * 0.8)
    expected = (mass0.sum() + mass0[trunk] * 0.2 - mass0[feet] * 0.2) * G
    assert weight == pytest.approx(expected)


def _model_copy(robot):
    import copy

    return copy.deepcopy(robot.model)


def test_scale_bodies_unknown_body(robot):
    with pytest.raises(InputError, match="unknown body 'arm'"):
        runner.scale_bodies(_model_copy(robot), {"mass_scale.arm": 1.1})


def test_trial_plant_gets_the_physical_robot_and_the_pipeline_the_file(base, robot):
    hw = load_hardware(MAESTRO)
    p = base.with_updates({"plant.feet": "contact"})
    trial = runner.Trial(
        {"spring_scale": 1.2, "servo_speed_scale": 0.8, "slack_error_deg.r_ankle_neg": 0.6},
        hw,
    )
    plant = runner.build_trial_plant(p, robot, trial)
    assert plant.emu.hw.spring.stiff_N_per_m == pytest.approx(6355.0 * 1.2)
    assert plant.emu.hw.servo_model.speed_deg_per_s == pytest.approx(316.0 * 0.8)
    assert plant.emu.hw.servos[1].slack_angle_deg == pytest.approx(31.0 + 0.6)
    assert plant.hw.spring.stiff_N_per_m == 6355.0  # the pipeline keeps the file's values
    assert plant.hw.servos[1].slack_angle_deg == 31.0


def test_hardware_unknown_without_twin_is_input_error(base, robot):
    with pytest.raises(InputError, match="needs the actuator twin"):
        runner.build_trial_plant(base, robot, runner.Trial({"spring_scale": 1.1}))


# --- the robot summary ------------------------------------------------------------------------


def _short_equilibrium_case(base):
    """The Maestro profile's equilibrium chain and 0.3 s with contact feet from +0.02 rad, at
    ankle Kp 0.05, Kd/Kp 1.0 s: a run short enough for the tests that need one."""
    hw = with_realisation(load_hardware(MAESTRO), "equilibrium")
    p = base.with_updates(
        {
            "plant.feet": "contact",
            "simulation.duration_s": 0.3,
            "controller.kp": [0.05, 0.0, 0.0],
            "controller.kd_over_kp": 1.0,
            "initial.q_rad": [0.02, 0.0, 0.0],
        }
    )
    return hw, p


def test_robot_summary_criterion_and_ankle_from_the_log(base, robot):
    from biobalance.sim.loop import simulate

    hw, p = _short_equilibrium_case(base)
    traj = simulate(p, runner.build_trial_plant(p, robot, runner.Trial({}, hw)))
    ankle = np.degrees(traj.true_state()[0][:, 0])
    s = runner.robot_summary(traj, p, stand_ankle_deg=5.0)
    assert s["ankle_abs_max_deg"] == pytest.approx(np.abs(ankle).max())
    late = ankle[len(ankle) // 2 :]
    assert s["ankle_rms_late_deg"] == pytest.approx(np.std(late))
    assert s["ankle_abs_max_deg"] >= math.degrees(0.02) - 1e-9  # it starts at 0.02 rad
    assert s["stands"] and s["failure"] == "" and not s["fell"]
    tight = runner.robot_summary(traj, p, stand_ankle_deg=0.5)  # below the 1.15 deg start
    assert not tight["stands"] and tight["failure"] == "|ankle| > 0.5 deg"


# --- the spec: twin keys, axes, bad input -----------------------------------------------------


def test_twin_keys_top_level_and_base_hardware_relative_to_the_spec(spec_dir, base, robot):
    text = TWIN_TOP.format(duration=0.2) + "[grid]\nspring_scale = [0.9, 1.1]\n"
    sweep = sw.load_spec(write(spec_dir, text), base, robot)
    assert sweep.engine == "mujoco" and sweep.base.plant.feet == "contact"
    assert sweep.twin.hardware_path == spec_dir / "hw" / "maestro.toml"
    assert sweep.twin.realisation == "equilibrium"  # the file says "torque"
    in_base = (
        '[base]\nfeet = "contact"\nactuators = "servo"\nhardware = "hw/maestro.toml"\n'
        'realisation = "equilibrium"\nsimulation.duration_s = 0.2\n'
        "[grid]\nspring_scale = [0.9, 1.1]\n"
    )
    other = sw.load_spec(write(spec_dir, in_base, "b.toml"), base, robot)
    assert other.twin.hardware_sha256 == sweep.twin.hardware_sha256
    assert other.base.plant.feet == "contact"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('actuators = "servo"\nhardware = "nope.toml"\n', "'hardware': no such file"),
        ('actuators = "servo"\n', "needs a hardware file"),
        ('hardware = "hw/maestro.toml"\n', "'hardware': needs actuators"),
        ('actuators = "robot"\n', "'actuators'"),
        (
            'actuators = "servo"\nhardware = "hw/maestro.toml"\n[base]\nactuators = "servo"\n',
            "both at the top level and in",
        ),
    ],
)
def test_bad_twin_keys_are_one_line_errors(spec_dir, base, text, message):
    spec = write(spec_dir, text + "[grid]\nkp_ankle = [0.05]\n")
    with pytest.raises(InputError, match=message) as exc:
        sw.load_spec(spec, base)
    assert "\n" not in str(exc.value) and str(spec) in str(exc.value)


@pytest.mark.parametrize(
    ("axis", "message"),
    [
        ('"mass_scale.arm" = [0.9, 1.1]', "unknown body 'arm'"),
        ('"com_scale.pelvis" = [0.9, 1.1]', "unknown body 'pelvis'"),
        ('"slack_error_deg.r_elbow" = [-1.0, 1.0]', "unknown servo 'r_elbow'"),
        ('"sensor_bias_deg.wrist" = [-0.5, 0.5]', "unknown joint 'wrist'"),
        ("spring_scale = [-1.0, 1.1]", "a scale must be a number > 0"),
    ],
)
def test_bad_twin_axes_are_one_line_errors(spec_dir, base, axis, message):
    text = TWIN_TOP.format(duration=0.2) + f"[random]\nn = 2\nseed = 0\n{axis}\n"
    with pytest.raises(InputError, match=message) as exc:
        sw.load_spec(write(spec_dir, text), base)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "axis", ["spring_scale", "servo_speed_scale", "com_scale.trunk", "slack_error_deg"]
)
def test_twin_axes_without_the_twin_are_refused(tmp_path, base, axis):
    spec = write(tmp_path, f'[random]\nn = 2\nseed = 0\n"{axis}" = [0.9, 1.1]\n')
    with pytest.raises(InputError, match="needs the actuator twin"):
        sw.load_spec(spec, base)


def test_one_draw_per_servo_and_joint_and_ic_choices(spec_dir, base, robot):
    text = TWIN_TOP.format(duration=0.2) + (
        "[random]\nn = 200\nseed = 3\nic = {choices = [0.01, -0.01, 0.02, -0.02]}\n"
        "slack_error_deg = [-1.0, 1.0]\nsensor_bias_deg = [-0.5, 0.5]\nfriction = [0.4, 0.8]\n"
    )
    sweep = sw.load_spec(write(spec_dir, text), base, robot)
    servos = [s.name for s in load_hardware(MAESTRO).servos]
    slack = [f"slack_error_deg.{s}" for s in servos]
    bias = [f"sensor_bias_deg.{j}" for j in ("ankle", "knee", "hip")]
    assert sweep.trials.columns == ["ic", *slack, *bias, "friction", "disturbances.noise_seed"]
    draws = np.array([[t[k] for k in slack] for t in sweep.trials])
    assert draws.min() >= -1.0 and draws.max() <= 1.0
    # independent draws: the servos' columns are not the same numbers
    assert np.abs(np.corrcoef(draws.T) - np.eye(len(slack))).max() < 0.35
    assert {t["ic"] for t in sweep.trials} == {0.01, -0.01, 0.02, -0.02}
    u = sweep.runner_trial(0)
    t0 = sweep.trials[0]
    assert u.updates["initial.q_rad"] == [t0["ic"], 0.0, 0.0]
    assert u.updates["plant.friction"] == t0["friction"]
    assert u.updates["disturbances.sensor_bias_deg"] == [t0[k] for k in bias]
    assert u.updates[slack[5]] == t0[slack[5]] and u.hardware is sweep.twin.hardware


def test_grid_slack_error_sets_every_servo(spec_dir, base, robot):
    text = TWIN_TOP.format(duration=0.2) + "[grid]\nslack_error_deg = [0.5]\n"
    sweep = sw.load_spec(write(spec_dir, text), base, robot)
    updates = sweep.runner_trial(0).updates
    names = [s.name for s in load_hardware(MAESTRO).servos]
    assert {k: v for k, v in updates.items() if k.startswith("slack")} == {
        f"slack_error_deg.{n}": 0.5 for n in names
    }


def test_spec_hash_follows_the_hardware_file(spec_dir, base, robot):
    text = TWIN_TOP.format(duration=0.2) + "[grid]\nspring_scale = [0.9, 1.1]\n"
    spec = write(spec_dir, text)
    h0 = sw.load_spec(spec, base, robot).spec_hash
    hw = spec_dir / "hw" / "maestro.toml"
    hw.write_text(hw.read_text().replace("deadband_us = 4.0", "deadband_us = 5.0"))
    assert sw.load_spec(spec, base, robot).spec_hash != h0


# --- running: the runner's pools and a whole sweep ---------------------------------------------


def test_threads_and_processes_give_the_serial_results(base, robot):
    hw = load_hardware(MAESTRO)
    p = base.with_updates({"plant.feet": "contact", "simulation.duration_s": 0.2})
    trials = [
        runner.Trial({"spring_scale": s, "initial.q_rad": [q, 0.0, 0.0]}, hw)
        for s, q in ((0.9, 0.01), (1.1, -0.02), (1.0, 0.02))
    ]
    out = runner.robot_output()
    serial = runner.run_trials(p, robot, trials, out)
    threaded = runner.run_trials(p, robot, trials, out, threads=2)
    assert [s["ankle_abs_max_deg"] for s in threaded] == [s["ankle_abs_max_deg"] for s in serial]
    sensing = [runner.Trial(t.updates, hw, sensing=True) for t in trials[:2]]
    one = runner.run_trials(p, robot, sensing, out)
    two = runner.run_trials(p, robot, sensing, out, processes=2)
    assert [s["ankle_rms_late_deg"] for s in two] == [s["ankle_rms_late_deg"] for s in one]


def test_a_twin_sweep_reports_the_standing_fraction_with_wilson(spec_dir, base, robot):
    # stand_ankle_deg = 1 deg: the 0.02 rad (1.15 deg) starts fail it; a top-level key
    text = (
        "stand_ankle_deg = 1.0\n"
        + TWIN_TOP.format(duration=0.3)
        + "[random]\nn = 6\nseed = 2\nic = {choices = [0.01, 0.02]}\n"
        + 'spring_scale = [0.9, 1.1]\n"mass_scale.trunk" = [0.9, 1.1]\n'
    )
    sweep = sw.load_spec(write(spec_dir, text), base, robot)
    r = sw.run_sweep(sweep, robot, spec_dir / "out", workers=1)
    t = pq.read_table(spec_dir / "out" / "results.parquet").to_pydict()
    stands = t["stands"]
    for ic, a, ok in zip(t["ic"], t["ankle_abs_max_deg"], stands, strict=True):
        assert ok == (a <= 1.0)
        assert a >= math.degrees(ic) - 1e-9
    k, n = sum(stands), len(stands)
    assert r.stands == k and r.n_trials == n == 6
    # the Wilson interval by its closed form (docs/sweep.md)
    z = 1.959963984540054
    ph = k / n
    centre = (ph + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n))
    assert r.stands_interval == pytest.approx((max(0, centre - half), min(1, centre + half)))
    md = (spec_dir / "out" / "summary.md").read_text()
    assert f"Fraction that stands: {k / n:.3f} ({k} of {n})" in md
    assert "Failure rate per quartile" in md
    assert (spec_dir / "out" / "stands.png").exists()


CLI = [sys.executable, "-m", "biobalance.cli"]


def test_cli_missing_hardware_exits_2_with_one_line(tmp_path):
    spec = write(
        tmp_path, 'actuators = "servo"\nhardware = "gone.toml"\n[grid]\nkp_ankle = [0.05]\n'
    )
    r = cli_process.run(
        [*CLI, "sweep", "--spec", str(spec), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "gone.toml" in lines[0]
    assert not (tmp_path / "o").exists()


# --- the identified robot as the twin's physical robot ----------------------------------------

DEVIATION = """# a stand-in identified robot
[deviation]
spring_scale.stiff = 1.1
spring_scale.soft = 0.9
servo_speed_scale = 0.8
mass_scale.trunk = 0.85
com_scale.trunk = 1.1
inertia_scale.trunk = 1.2
sensor_offset_deg.ankle = -0.3
slack_offset_deg.knee = 0.4
"""


def test_a_deviation_is_the_physical_robot_and_the_unknowns_compose_on_top(spec_dir, base, robot):
    """Scales multiply, offsets add, the pipeline keeps the file: checked against maestro.toml's
    own numbers and the unscaled MuJoCo model."""
    from biobalance.experiments.identify.deviation import read_deviation

    dev = read_deviation(write(spec_dir, DEVIATION, "identified.toml"))
    hw = load_hardware(MAESTRO)
    p = base.with_updates({"plant.feet": "contact"})
    trial = runner.Trial(
        {
            "spring_scale": 1.1,
            "servo_speed_scale": 1.2,
            "mass_scale.trunk": 1.1,
            "slack_error_deg.r_ankle_neg": 0.6,
            "disturbances.sensor_bias_deg": [0.1, 0.0, 0.2],
        },
        hw,
        deviation=dev,
    )
    tp = runner.trial_params(p, trial)
    assert tp.disturbances.sensor_bias_deg == pytest.approx([0.1 - 0.3, 0.0, 0.2])
    plant = runner.build_trial_plant(tp, robot, trial)
    phys = plant.emu.hw
    assert phys.spring.stiff_N_per_m == pytest.approx(6355.0 * 1.1 * 1.1)
    assert phys.spring.soft_N_per_m == pytest.approx(191.0 * 0.9 * 1.1)
    assert phys.servo_model.speed_deg_per_s == pytest.approx(316.0 * 0.8 * 1.2)
    slack = {s.name: s.slack_angle_deg for s in phys.servos}
    assert slack["r_ankle_neg"] == pytest.approx(31.0 + 0.6)  # the axis' error only
    assert slack["r_knee_pos_2"] == pytest.approx(30.8 + 0.4)  # pos: + the knee's offset
    assert slack["r_knee_neg_1"] == pytest.approx(32.1 - 0.4)  # neg: - it
    assert slack["r_hip_pos_1"] == pytest.approx(31.5)
    # the pipeline believes the file
    assert plant.hw.spring.stiff_N_per_m == 6355.0 and plant.hw.servos[3].slack_angle_deg == 30.8
    m0, m = robot.model, plant.model
    i = m0.body("trunk").id
    assert m.body_mass[i] == pytest.approx(m0.body_mass[i] * 0.85 * 1.1)
    np.testing.assert_allclose(m.body_inertia[i], m0.body_inertia[i] * 0.85 * 1.1 * 1.2)
    np.testing.assert_allclose(m.body_ipos[i], m0.body_ipos[i] * 1.1)
    shanks = m0.body("shanks").id
    assert m.body_mass[shanks] == m0.body_mass[shanks]


def test_a_deviation_as_a_file_as_axes_and_to_the_emulator_is_the_same_trial(spec_dir, base, robot):
    """One vocabulary, one robot: the same deviation given as a deviation file, as a sweep's
    axes and to the emulator (``simulate``/``emulate --physical``) gives the same trial, bit
    for bit: the same physical hardware, the same scaled model, the same log."""
    from biobalance.cli.emulate import _physical_robot
    from biobalance.cli.simulate import _deviated_twin
    from biobalance.experiments.identify.deviation import load_physical, with_sensor_offsets
    from biobalance.sim.loop import simulate

    keys = {
        "spring_scale.stiff": 1.15,
        "spring_scale.soft": 0.9,
        "servo_speed_scale": 0.8,
        "mass_scale.trunk": 0.85,
        "inertia_scale.trunk": 1.2,
        "com_scale.thighs": 1.1,
        "mass_scale.feet": 1.05,
        "slack_offset_deg.knee": 0.4,
        "slack_error_deg.r_ankle_pos": 0.6,
        "sensor_offset_deg.ankle": -0.3,
    }
    path = write(spec_dir, "[deviation]\n" + "".join(f"{k} = {v!r}\n" for k, v in keys.items()))
    grid = "".join(f'"{k}" = [{v!r}]\n' for k, v in keys.items())
    sweep = sw.load_spec(write(spec_dir, TWIN_TOP.format(duration=0.3) + "[grid]\n" + grid,
                               "axes.toml"), base, robot)  # fmt: skip
    as_axes = sweep.runner_trial(0)
    hw = as_axes.hardware
    p = sweep.base.with_updates({"initial.q_rad": [0.02, 0.0, 0.0]})
    dev = load_physical(path, hw)
    as_file = runner.Trial({}, hw, deviation=dev)
    plants, logs = [], []
    for trial in (as_file, as_axes):
        tp = runner.trial_params(p, trial)
        plants.append(runner.build_trial_plant(tp, robot, trial))
        logs.append(simulate(tp, plants[-1]).log)
    # simulate --physical's twin, and the robot emulate --physical serves
    tp = with_sensor_offsets(p, dev)
    plants.append(_deviated_twin(tp, robot, hw, None, None, dev))
    logs.append(simulate(tp, plants[-1]).log)
    physical, _ = _physical_robot(hw, None, None, path, None)
    for plant in plants:
        assert plant.emu.hw == physical  # the same hardware, to the bit
        for field in ("body_mass", "body_inertia", "body_ipos", "dof_invweight0"):
            assert np.array_equal(getattr(plant.model, field), getattr(plants[0].model, field))
    assert plants[0].hw == hw and plants[0].emu.hw != hw  # the pipeline believes the file
    assert np.array_equal(logs[0], logs[1]) and np.array_equal(logs[0], logs[2])
    nominal = simulate(p, runner.build_trial_plant(p, robot, runner.Trial({}, hw))).log
    assert not np.array_equal(logs[0][-1], nominal[-1])


def test_a_deviation_file_in_the_earlier_spelling_reads_as_the_same_keys(spec_dir):
    from biobalance.experiments.identify.deviation import read_deviation

    earlier = (
        "[deviation]\nmass_scale_trunk = 0.9\ntrunk_inertia_scale = 1.2\nsoft_scale = 1.1\n"
        "stiff_scale = 0.95\nsensor_offset_deg_knee = -0.3\nslack_offset_deg_hip = 0.2\n"
    )
    now = (
        "[deviation]\nmass_scale.trunk = 0.9\ninertia_scale.trunk = 1.2\n"
        "spring_scale.soft = 1.1\nspring_scale.stiff = 0.95\nsensor_offset_deg.knee = -0.3\n"
        "slack_offset_deg.hip = 0.2\n"
    )
    old = read_deviation(write(spec_dir, earlier, "earlier.toml"))
    assert old == read_deviation(write(spec_dir, now, "now.toml"))
    assert old.get("spring_scale.stiff") == 0.95 and old.get("mass_scale.feet") == 1.0


def test_spec_physical_key_relative_to_the_spec_and_the_cli_override(spec_dir, base, robot):
    write(spec_dir, DEVIATION, "identified.toml")
    other = write(spec_dir, "[deviation]\nspring_scale.stiff = 1.2\n", "other.toml")
    text = (
        'physical = "identified.toml"\n'
        + TWIN_TOP.format(duration=0.2)
        + "[random]\nn = 3\nseed = 0\nspring_scale = [0.9, 1.1]\n"
    )
    spec = write(spec_dir, text)
    sweep = sw.load_spec(spec, base, robot)
    assert sweep.twin.physical_path == spec_dir / "identified.toml"
    assert sweep.twin.deviation.get("spring_scale.stiff") == 1.1
    t = sweep.runner_trial(0)
    assert t.deviation is sweep.twin.deviation and "spring_scale" in t.updates
    rec = sweep.twin.record()
    assert rec["physical"] == str(spec_dir / "identified.toml")
    assert rec["deviation"]["mass_scale.trunk"] == 0.85
    over = sw.load_spec(spec, base, robot, {"physical": str(other)})
    assert over.twin.physical_path == other and over.twin.deviation.values == {
        "spring_scale.stiff": 1.2
    }
    assert over.spec_hash != sweep.spec_hash
    plain = sw.load_spec(write(spec_dir, text.split("\n", 1)[1], "plain.toml"), base, robot)
    assert plain.twin.deviation is None and "physical" not in plain.twin.record()
    # the hash follows the deviation file's bytes, not its place
    h0 = sweep.spec_hash
    (spec_dir / "identified.toml").write_text(DEVIATION.replace("1.1\n", "1.12\n", 1))
    assert sw.load_spec(spec, base, robot).spec_hash != h0


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "'physical': no such file"),
        ("[deviation]\nstiff = 1.1\n", "'deviation.stiff': unknown parameter"),
        (
            "[deviation]\nstiff_scale = -1.0\n",
            r"'deviation.stiff_scale' \(spring_scale.stiff\): a scale must be > 0",
        ),
        ("[deviation]\nslack_error_deg = [0.1, 0.2]\n", "2 slack errors for 20 servos"),
        ("spring_scale.stiff = 1.1\n", "no \\[deviation\\] table"),
        ("[deviation\n", "cannot read a deviation file"),
    ],
)
def test_bad_physical_file_is_a_one_line_error_naming_it(spec_dir, base, content, message):
    dev = spec_dir / "bad.toml"
    if content is not None:
        dev.write_text(content)
    spec = write(
        spec_dir,
        'physical = "bad.toml"\n' + TWIN_TOP.format(duration=0.2) + "[grid]\nkp_ankle = [0.05]\n",
    )
    with pytest.raises(InputError, match=message) as exc:
        sw.load_spec(spec, base)
    assert "\n" not in str(exc.value) and str(dev) in str(exc.value)


def test_physical_needs_the_twin(tmp_path, base):
    (tmp_path / "d.toml").write_text(DEVIATION)
    spec = write(tmp_path, 'physical = "d.toml"\n[grid]\nkp_ankle = [0.05]\n')
    with pytest.raises(InputError, match="'physical': needs actuators"):
        sw.load_spec(spec, base)


def test_cli_sweep_physical_bad_file_exits_2_with_one_line(spec_dir):
    spec = write(spec_dir, TWIN_TOP.format(duration=0.2) + "[grid]\nkp_ankle = [0.05]\n")
    bad = write(spec_dir, "[deviation]\nmass_scale_arm = 1.0\n", "bad.toml")
    r = cli_process.run(
        [*CLI, "sweep", "--spec", str(spec), "--out", str(spec_dir / "o"), "--physical", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and str(bad) in lines[0]
    assert not (spec_dir / "o").exists()


def test_a_twin_sweeps_map_marks_its_hardware_files_gains_not_the_papers():
    """The paper's gains are the muscle model's; on a twin sweep whose hardware file carries
    its realisation's gains ([control]), the heat map marks those (robot-gains.toml)."""
    from biobalance.experiments.sweep import report
    from biobalance.hardware.config import example_path, load_hardware

    root = Path(__file__).resolve().parents[2] / "examples" / "sweeps"
    control = load_hardware(example_path("maestro")).control
    twin_sweep = sw.load_spec(root / "robot-gains.toml", load_params())
    marks = report._hardware_gains(twin_sweep)
    assert marks["kp_ankle"] == control.kp[0]
    assert marks["controller.kd_over_kp"] == control.kd_over_kp
    assert report._hardware_gains(sw.load_spec(root / "robust.toml", load_params())) is None
