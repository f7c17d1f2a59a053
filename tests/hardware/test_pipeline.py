"""Torque -> servo pipeline (paper Fig. 5, SPEC 6) and the series elastic element (Fig. 6).

Expected numbers are worked out here from the configuration's numbers (test_hardware_config's
``base()``: soft 200 N/m, stiff 5000 N/m, travel 5 mm -> F_s = 1 N; ankle arm
0.05 sin 30 = 0.025 m; horn 10 mm; slack angle 30 deg; 10 us/deg), never taken from a run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import typer
from test_hardware_config import EXAMPLES, base, write
from typer.testing import CliRunner

from biobalance.cli.main import run_cli
from biobalance.cli.pipeline import parse_torque, register
from biobalance.hardware import spring
from biobalance.hardware.config import load_hardware, moment_arm, servos_on
from biobalance.hardware.pipeline import (
    GEAR_RATIO,
    ServoArrays,
    joint_torques,
    protocol_address,
    protocol_value,
    pulse_from_servo_angle,
    pulse_to_servo_angle,
    servo_pulses,
    spring_tension,
    torque_to_servos,
)
from biobalance.hardware.pipeline.pulses import contraction_stages
from biobalance.hardware.pipeline.servo_arrays import C_TAUT

DEG_PER_RAD = 180.0 / math.pi


@pytest.fixture
def cfg(tmp_path):
    return load_hardware(write(tmp_path, base()))


@pytest.fixture(scope="module")
def examples():
    return [load_hardware(EXAMPLES / n) for n in ("pololu-ssc.toml", "maestro.toml")]


# --- the spring (Fig. 6) --------------------------------------------------------------------

K1, K2, D = 191.0, 6355.0, 0.006  # paper's springs, a 6 mm soft travel


@pytest.mark.parametrize(
    ("x", "f"),
    [
        (-0.002, 0.0),  # loose wire
        (0.0, 0.0),
        (0.003, 191.0 * 0.003),  # soft zone: 0.573 N
        (0.006, 191.0 * 0.006),  # bottomed out: F_s = 1.146 N
        (0.007, 1.146 + 6355.0 * 0.001),  # stiff zone: 7.501 N
        (0.010, 1.146 + 6355.0 * 0.004),
    ],
)
def test_spring_force_in_each_zone(x, f):
    assert spring.force(x, K1, K2, D) == pytest.approx(f, rel=1e-12, abs=1e-15)
    if f > 0:
        assert spring.contraction(f, K1, K2, D) == pytest.approx(x, rel=1e-12)


def test_spring_inverse_round_trip_continuous_monotonic():
    x = np.linspace(0.0, 0.02, 20001)
    f = np.array([spring.force(v, K1, K2, D) for v in x])
    back = [spring.contraction(v, K1, K2, D) for v in f]
    np.testing.assert_allclose(back, x, rtol=1e-12, atol=1e-15)
    df = np.diff(f)
    assert np.all(df > 0)  # strictly increasing once taut
    assert df.max() <= K2 * (x[1] - x[0]) * (1 + 1e-9)  # no jump beyond the stiff slope
    assert spring.slack_force(K1, D) == pytest.approx(1.146)
    assert [spring.stiffness(v, K1, K2, D) for v in (-1.0, 0.003, 0.01)] == [0, K1, K2]
    assert math.isnan(spring.contraction(-0.1, K1, K2, D))  # a wire can only pull
    assert math.isnan(spring.contraction(math.nan, K1, K2, D))


# --- single stages --------------------------------------------------------------------------


def test_protocol_values_for_known_pulses(cfg):
    ssc_pololu, ssc_minissc, maestro = cfg.boards
    assert protocol_value(maestro, 1500.0) == 6000  # quarter-microseconds
    assert protocol_value(maestro, 1000.25) == 4001
    assert protocol_value(ssc_pololu, 1500.0) == 3000  # half-microseconds
    assert protocol_value(ssc_pololu, 1000.0) == 2000
    assert protocol_value(ssc_pololu, 1234.75) == 2470  # 2469.5: ties to even
    assert protocol_value(ssc_pololu, 1235.25) == 2470  # 2470.5: ties to even
    # Mini SSC II, 180-degree mode: 0..254 over 500..2500 us, 127 = 1500 us
    assert protocol_value(ssc_minissc, 1500.0) == 127
    assert protocol_value(ssc_minissc, 500.0) == 0
    assert protocol_value(ssc_minissc, 2500.0) == 254
    assert protocol_value(ssc_minissc, 2000.0) == 190  # 127 + 127 * 500 / 1000 = 190.5
    assert protocol_value(ssc_minissc, 1000.0) == 64  # 127 - 63.5 = 63.5 -> 64 (even)
    ninety = ssc_minissc.model_copy(update={"minissc_range_deg": 90})
    assert protocol_value(ninety, 1000.0) == 0  # 90-degree mode: 1000..2000 us
    assert protocol_value(ninety, 2000.0) == 254
    assert protocol_value(ninety, 1500.0) == 127


def test_protocol_addresses(cfg):
    ssc_pololu, ssc_minissc, maestro = cfg.boards
    assert protocol_address(ssc_pololu, 3) == 3  # servo number first_servo + channel
    assert protocol_address(ssc_pololu.model_copy(update={"first_servo": 8}), 3) == 11
    assert protocol_address(ssc_minissc, 3) == 2 * 8 + 3 + 8  # Mini SSC byte, 180 deg: 27
    ninety = ssc_minissc.model_copy(update={"minissc_range_deg": 90})
    assert protocol_address(ninety, 3) == 2 * 8 + 3  # 19
    assert protocol_address(maestro, 5) == 5


# --- one servo through each zone, by hand ---------------------------------------------------

ARM = 0.05 * math.sin(math.radians(30.0))  # ankle, 0.025 m
FS = 200.0 * 0.005  # 1 N
R = 0.01
THETA_S = 30.0
THETA_TAUT = THETA_S - math.degrees(0.005 / R)  # 30 - 28.6479 = 1.3521 deg


def _row(cfg, tau, name):
    res = torque_to_servos(cfg, tau)
    return {k: v for k, v in res.rows()[res.name.index(name)].items()}


def test_agonist_inside_the_slack_zone(cfg):
    tau = 0.01  # F = 0.4 N < F_s: the soft spring alone
    r = _row(cfg, [tau, 0, 0], "ankle_pos")
    f = tau / ARM
    assert r["role"] == "agonist"
    assert r["muscle_force_N"] == pytest.approx(0.4)
    assert r["force_per_motor_N"] == pytest.approx(0.4)  # one ankle_pos servo
    assert r["force_after_slack_N"] == pytest.approx(0.4 - 1.0)
    assert r["contraction_m"] == pytest.approx(f / 200.0)  # 2 mm of the soft spring
    horn = THETA_TAUT + math.degrees(0.002 / R)  # 1.3521 + 11.4592 = 12.8113 deg
    assert r["horn_angle_deg"] == pytest.approx(horn)
    assert r["servo_angle_deg"] == pytest.approx(horn)
    assert r["pulse_us"] == pytest.approx(1500 + 10 * horn)  # direction +1
    assert not r["clamped"]
    assert r["protocol_value"] == round(2 * (1500 + 10 * horn))  # board A: half-us


def test_agonist_exactly_at_the_slack_force(cfg):
    r = _row(cfg, [FS * ARM, 0, 0], "ankle_pos")  # tau = 0.025 N m -> F = F_s
    assert r["force_after_slack_N"] == pytest.approx(0.0, abs=1e-12)
    assert r["contraction_m"] == pytest.approx(0.005)
    assert r["horn_angle_deg"] == pytest.approx(THETA_S)  # the paper's slack angle
    assert r["pulse_us"] == pytest.approx(1800.0)
    assert r["protocol_value"] == 3600


def test_agonist_beyond_the_slack_zone_is_the_papers_chain(cfg):
    tau = 0.05  # F = 2 N
    r = _row(cfg, [tau, 0, 0], "ankle_pos")
    # paper: (F - F_s) / k_stiff / r, plus the slack angle
    horn = THETA_S + math.degrees((2.0 - 1.0) / 5000.0 / R)  # 30 + 1.1459 deg
    assert r["horn_angle_deg"] == pytest.approx(horn)
    assert r["contraction_m"] == pytest.approx(0.005 + 1.0 / 5000.0)
    assert r["pulse_us"] == pytest.approx(1500 + 10 * horn)


def test_negative_torque_uses_the_neg_side_with_its_direction(cfg):
    r_neg = _row(cfg, [-0.05, 0, 0], "ankle_neg")
    r_pos = _row(cfg, [-0.05, 0, 0], "ankle_pos")
    horn = 31.0 + math.degrees(1.0 / 5000.0 / R)  # ankle_neg: slack 31 deg
    assert r_neg["role"] == "agonist" and r_pos["role"] == "antagonist"
    assert r_neg["pulse_us"] == pytest.approx(1500 - 10 * horn)  # direction -1
    assert r_pos["force_per_motor_N"] == 0.0
    assert r_pos["horn_angle_deg"] == pytest.approx(THETA_TAUT)  # antagonist: zero tension


def test_force_is_shared_by_the_servos_of_a_side(cfg):
    tau = 0.4  # knee: arm 0.04 -> F = 10 N, two knee_pos servos -> 5 N each
    res = torque_to_servos(cfg, [0, tau, 0])
    for name, slack in (("knee_pos_1", 29.0), ("knee_pos_2", 32.0)):
        i = res.name.index(name)
        assert res.muscle_force_N[i] == pytest.approx(10.0)
        assert res.force_per_motor_N[i] == pytest.approx(5.0)
        assert res.horn_angle_deg[i] == pytest.approx(slack + math.degrees(4.0 / 5000 / R))
    hip = res.name.index("hip_pos")  # hip: tau 0 -> nobody pulls, taut angle with r = 20 mm
    assert res.role[hip] == "antagonist"
    assert res.horn_angle_deg[hip] == pytest.approx(30.0 - math.degrees(0.005 / 0.02))


def test_clamping_at_the_pulse_limits(cfg, examples):
    res = torque_to_servos(cfg, [0.5, 0, 0])  # F = 20 N -> 30 + 21.77 deg -> 2017.7 us
    i = res.name.index("ankle_pos")
    assert res.pulse_unclamped_us[i] == pytest.approx(1500 + 10 * (30 + math.degrees(19 / 50)))
    assert res.pulse_us[i] == 2000.0 and res.clamped[i]
    assert res.protocol_value[i] == 4000
    for c in [cfg, *examples]:
        for tau in ([100.0, -100.0, 100.0], [-100.0, 100.0, -100.0]):
            res = torque_to_servos(c, tau)
            lo = np.array([s.min_us for s in c.servos])
            hi = np.array([s.max_us for s in c.servos])
            assert np.all(res.pulse_us >= lo) and np.all(res.pulse_us <= hi)
            agonist = np.array([r == "agonist" for r in res.role])
            assert np.all(res.clamped[agonist]) and not np.any(res.clamped[~agonist])


# --- continuity and monotonicity through tau = 0 --------------------------------------------


@pytest.mark.parametrize("which", [0, 1, 2])
def test_every_pulse_is_continuous_and_monotonic_through_zero(cfg, examples, which):
    c = [cfg, *examples][which]
    arms = np.array([moment_arm(c, s.joint) for s in c.servos])
    n = np.array([len(servos_on(c, s.joint, s.side)) for s in c.servos])
    r = np.array([s.horn_radius_m for s in c.servos])
    k = np.array([s.us_per_deg for s in c.servos])
    sign = np.array([(1 if s.side == "pos" else -1) * s.direction for s in c.servos])
    jidx = np.array([("ankle", "knee", "hip").index(s.joint) for s in c.servos])
    # sweep all three joints through the slack zones and beyond, in both directions
    fs = c.spring.soft_N_per_m * c.spring.soft_travel_m
    reach = 3 * fs * np.array([min(arms[jidx == j] * n[jidx == j]) for j in range(3)])
    t = np.linspace(-1.0, 1.0, 6001)
    taus = t[:, None] * reach[None, :] * np.array([1.0, -0.7, 0.4])
    pulses = np.array([servo_pulses(c, tau) for tau in taus])
    dtau = np.diff(taus[:, jidx], axis=0)  # each servo's own joint torque step
    dp = np.diff(pulses, axis=0)
    # steepest slope: the soft zone, dp/dtau = k * (180/pi) / (soft * r * n * arm)
    slope = k * DEG_PER_RAD / (c.spring.soft_N_per_m * r * n * arms)
    assert np.all(np.abs(dp) <= slope * np.abs(dtau) * (1 + 1e-9) + 1e-9)
    # a pos servo winds in as tau_j grows, a neg servo as it falls: sign * dp / dtau >= 0
    assert np.all(sign * dp * np.sign(dtau) >= -1e-9)
    # and every pulse actually moves over the sweep (each side is agonist somewhere)
    assert np.all(np.ptp(pulses, axis=0) > 1.0)


def test_at_zero_torque_every_servo_is_at_its_taut_angle(examples):
    for c in examples:
        res = torque_to_servos(c, [0.0, 0.0, 0.0])
        np.testing.assert_allclose(res.horn_angle_deg, res.taut_angle_deg)
        assert all(r == "antagonist" for r in res.role)
        eps = torque_to_servos(c, [1e-12, -1e-12, 1e-12])
        np.testing.assert_allclose(eps.pulse_us, res.pulse_us, atol=1e-6)


# --- round trip: pipeline -> springs -> joint torques ---------------------------------------


@pytest.mark.parametrize(
    "tau",
    [[0.2, -0.5, 0.3], [-0.15, 0.4, -0.25], [0.3, 0.9, 0.5]],
)
def test_round_trip_reproduces_the_torque_beyond_the_slack_zone(examples, tau):
    for c in examples:
        res = torque_to_servos(c, tau)
        agonist = np.array([r == "agonist" for r in res.role])
        assert np.all(res.force_per_motor_N[agonist] > res.slack_force_N)  # beyond slack
        assert not res.clamped.any()
        # through the pulses, as a servo reads them
        angles = [
            float(pulse_to_servo_angle(s, p)) for s, p in zip(c.servos, res.pulse_us, strict=True)
        ]
        tensions = [
            float(spring_tension(c, s, a, 0.0)) for s, a in zip(c.servos, angles, strict=True)
        ]
        back = joint_torques(c, tensions)
        np.testing.assert_allclose(back, tau, rtol=1e-9)
        np.testing.assert_allclose(tensions, res.force_per_motor_N, rtol=1e-9, atol=1e-12)


def test_round_trip_inside_the_slack_zone(cfg):
    tau = [0.01, -0.02, 0.03]  # per motor 0.4 N, 0.25 N, 0.6 N: all below F_s = 1 N
    res = torque_to_servos(cfg, tau)
    assert np.all(res.force_per_motor_N < 1.0)
    tensions = [
        float(spring_tension(cfg, s, a, 0.0))
        for s, a in zip(cfg.servos, res.servo_angle_deg, strict=True)
    ]
    np.testing.assert_allclose(joint_torques(cfg, tensions), tau, rtol=1e-9)


def test_spring_tension_with_joint_motion_by_hand(cfg):
    ankle_pos, ankle_neg = cfg.servos[0], cfg.servos[1]
    # pos servo at its slack angle (x = travel); the joint turning positive slackens it:
    # q with arm * q = 2 mm -> x = 3 mm -> 200 * 0.003 = 0.6 N
    q = 0.002 / ARM
    assert spring_tension(cfg, ankle_pos, THETA_S, q) == pytest.approx(0.6)
    assert spring_tension(cfg, ankle_pos, THETA_S, 0.0) == pytest.approx(1.0)
    # neg servo at its taut angle: the same positive q stretches it by 2 mm -> 0.4 N
    taut_neg = 31.0 - math.degrees(0.005 / R)
    assert spring_tension(cfg, ankle_neg, taut_neg, q) == pytest.approx(0.4)
    assert spring_tension(cfg, ankle_neg, taut_neg, -q) == 0.0  # slack: a wire cannot push
    # beyond the soft travel: pos servo 1 deg past its slack angle, q = 0
    x_extra = R * math.radians(1.0)
    assert spring_tension(cfg, ankle_pos, THETA_S + 1.0, 0.0) == pytest.approx(
        1.0 + 5000.0 * x_extra
    )
    # at its taut angle the wire is just taut
    assert spring_tension(cfg, ankle_pos, THETA_TAUT, 0.0) == pytest.approx(0.0, abs=1e-12)


def test_joint_torques_by_hand(cfg):
    t = np.zeros(len(cfg.servos))
    t[0] = 1.0  # ankle_pos, arm 0.025
    np.testing.assert_allclose(joint_torques(cfg, t), [0.025, 0, 0])
    t[:] = 0
    t[7] = 2.0  # hip_neg, arm 0.05
    np.testing.assert_allclose(joint_torques(cfg, t), [0, 0, -0.1])
    t[:] = 0
    t[2], t[3], t[4] = 1.0, 1.0, 3.0  # knee: +0.04 +0.04 -0.12
    np.testing.assert_allclose(joint_torques(cfg, t), [0, -0.04, 0], atol=1e-15)
    with pytest.raises(ValueError):
        joint_torques(cfg, [1.0, 2.0])


def test_pulse_inverse_and_clamp(cfg):
    s = cfg.servos[1]  # direction -1, 10 us/deg about 1500 us
    assert pulse_to_servo_angle(s, 1400.0) == pytest.approx(10.0)
    assert pulse_from_servo_angle(s, 10.0) == pytest.approx(1400.0)
    np.testing.assert_allclose(pulse_from_servo_angle(s, np.array([-5.0, 0.0])), [1550.0, 1500.0])
    # stage 8 clamps a winding's pulse into the servo's limits: 1000-2000 us
    table = ServoArrays.of(cfg).pipeline_table
    r, taut = cfg.servos[1].horn_radius_m, float(table[1, C_TAUT])
    for pulse_us, want in ((900.0, 1000.0), (1500.0, 1500.0), (2100.0, 2000.0)):
        shaft = -(pulse_us - 1500.0) / 10.0  # direction -1, 10 us/deg (the fixture's servo)
        x = r * math.radians(shaft / GEAR_RATIO - taut)
        *_, raw, clamped = contraction_stages(table, 1, x)
        assert raw == pytest.approx(pulse_us) and clamped == pytest.approx(want)


def test_bad_torque_is_refused(cfg):
    for bad in ([1.0, 2.0], [0.0, math.nan, 0.0], [math.inf, 0, 0]):
        with pytest.raises(ValueError):
            torque_to_servos(cfg, bad)


# --- the command ----------------------------------------------------------------------------


def _app() -> typer.Typer:
    app = typer.Typer(add_completion=False)

    @app.callback()
    def _root() -> None:
        pass

    register(app)
    return app


def test_cli_table(tmp_path):
    f = write(tmp_path, base())
    out = CliRunner().invoke(_app(), ["pipeline", "--hardware", str(f), "--torque", "0.025,0,0"])
    assert out.exit_code == 0, out.output
    for s in base()["servos"]:
        assert s["name"] in out.output
    assert "F_s = 1 N" in out.output
    assert "1800.00" in out.output  # ankle_pos at the slack force (hand: 1500 + 10 * 30)
    assert "…" not in out.output  # nothing truncated
    lines = out.output.splitlines()
    ankle = next(i for i, line in enumerate(lines) if "ankle_pos" in line)
    knee = next(i for i, line in enumerate(lines) if "knee_pos_1" in line)
    hip = next(i for i, line in enumerate(lines) if "hip_pos" in line)
    assert ankle < knee < hip  # grouped by joint


def test_cli_json(tmp_path):
    f = write(tmp_path, base())
    out = CliRunner().invoke(
        _app(), ["pipeline", "--hardware", str(f), "--torque=-0.05,0.4,0", "--json"]
    )
    assert out.exit_code == 0, out.output
    doc = json.loads(out.output)
    assert doc["torque_N_m"] == {"ankle": -0.05, "knee": 0.4, "hip": 0.0}
    assert doc["slack_force_N"] == pytest.approx(1.0)
    rows = {r["name"]: r for r in doc["servos"]}
    assert len(rows) == 8
    horn = 31.0 + math.degrees(1.0 / 5000.0 / R)
    assert rows["ankle_neg"]["pulse_us"] == pytest.approx(1500 - 10 * horn)
    assert rows["ankle_neg"]["role"] == "agonist"
    assert rows["knee_pos_1"]["force_per_motor_N"] == pytest.approx(5.0)
    assert rows["knee_neg_2"]["protocol_value"] == round(4 * rows["knee_neg_2"]["pulse_us"])
    assert isinstance(rows["hip_pos"]["clamped"], bool)


@pytest.mark.parametrize("torque", ["1,2", "a,b,c", "1,nan,0", "1,2,inf", "1,2,3,4", ""])
def test_cli_bad_torque_exit_2_one_line(tmp_path, capsys, torque):
    f = write(tmp_path, base())
    rc = run_cli(["pipeline", "--hardware", str(f), f"--torque={torque}"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: --torque: expected three finite numbers")
    assert err.count("\n") == 1


def test_cli_bad_file_exit_2_one_line(tmp_path, capsys):
    data = base()
    data["servos"][2]["board"] = "nowhere"
    f = write(tmp_path, data)
    rc = run_cli(["pipeline", "--hardware", str(f), "--torque", "0,0,0"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == f"error: {f}: 'servos.2.board': unknown board 'nowhere' (boards: A, B, M)\n"
    rc = run_cli(["pipeline", "--hardware", str(Path(tmp_path) / "none.toml"), "--torque", "0,0,0"])
    assert rc == 2
    assert "none.toml: cannot read hardware file" in capsys.readouterr().err


def test_run_cli_success_and_usage_error(tmp_path, capsys):
    f = write(tmp_path, base())
    assert run_cli(["pipeline", "--hardware", str(f), "--torque", "0,0,0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["servos"]
    assert run_cli(["pipeline", "--torque", "0,0,0"]) == 2  # missing --hardware


def test_parse_torque():
    assert parse_torque(" 0.1, -2e-3 ,3") == [0.1, -0.002, 3.0]
