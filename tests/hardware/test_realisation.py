"""The equilibrium-point realisation beside the paper's torque realisation
(docs/realisations.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params, moment_arms
from biobalance.control.controller import new_signals
from biobalance.hardware import link, pipeline
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import (
    example_path,
    load_hardware,
    moment_arm,
    servos_on,
    validate_hardware,
    with_realisation,
)

R = moment_arms(load_params())


def _hw(profile: str = "maestro", **control):
    hw = load_hardware(example_path(profile))
    return hw.model_copy(update={"control": hw.control.model_copy(update=control)})


def test_default_realisation_is_equilibrium_and_bad_values_are_one_line(tmp_path):
    """The realisation shown to stand is the default (SPEC 6), in the shipped profiles and
    for a file without [control]; the paper's torque chain stays selectable."""
    import tomllib

    for profile in ("maestro", "pololu-ssc"):
        hw = load_hardware(example_path(profile))
        assert hw.control.realisation == "equilibrium"
        # the gains the study chose (docs/realisations.md section 3c), carried by the file
        assert hw.control.gain_updates() == {
            "controller.kp": [0.02, 0.0, 0.0],
            "controller.kd_over_kp": 1.0,
        }
        torque = with_realisation(hw, "torque")
        assert torque.control.realisation == "torque" and torque.control.gain_updates() == {}
    bare = tomllib.loads(example_path("maestro").read_text())
    del bare["control"]
    plain = validate_hardware(bare, "hw.toml").control
    assert plain.realisation == "equilibrium" and plain.gain_updates() == {}

    data = tomllib.loads(example_path("maestro").read_text())
    data["control"] = {"realisation": "springs"}
    with pytest.raises(InputError) as err:
        validate_hardware(data, "hw.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("hw.toml: 'control.realisation':")
    data["control"] = {"realisation": "equilibrium", "pretension_m": -0.001}
    with pytest.raises(InputError, match=r"'control\.pretension_m'"):
        validate_hardware(data, "hw.toml")
    data["control"] = {"realisation": "equilibrium", "stiffness": 1.0}
    with pytest.raises(InputError, match=r"'control\.stiffness': unknown key"):
        validate_hardware(data, "hw.toml")


def _spring_torque(hw, pulses, q):
    tensions = [
        pipeline.spring_tension(hw, s, pipeline.pulse_to_servo_angle(s, p), q[i])
        for s, p, i in zip(hw.servos, pulses, pipeline.ServoArrays.of(hw).joint_index, strict=True)
    ]
    return pipeline.joint_torques(hw, np.array(tensions))


@pytest.mark.parametrize("profile", ["maestro", "pololu-ssc"])
def test_equilibrium_pulses_make_the_springs_the_muscles(profile):
    hw = _hw(profile, realisation="equilibrium", pretension_m=0.001)
    sp = hw.spring
    # At rest (s_f = 0) every wire sits pretension into its stiff spring: equal and opposite.
    rest = pipeline.equilibrium_pulses(hw, np.zeros(6), R)
    tau0 = _spring_torque(hw, rest, np.zeros(3))
    np.testing.assert_allclose(tau0, 0.0, atol=1e-9)
    # A command u_f (joint space) = s_f / |R|: tau = k_joint (u_f - q), k_joint = 2 n a^2 k.
    u = np.array([0.01, -0.005, 0.004])
    q = np.array([0.003, 0.001, -0.002])
    s_f = R @ u
    tau = _spring_torque(hw, pipeline.equilibrium_pulses(hw, s_f, R), q)
    for j, joint in enumerate(("ankle", "knee", "hip")):
        n = len(servos_on(hw, joint, "pos"))
        k_joint = 2 * n * moment_arm(hw, joint) ** 2 * sp.stiff_N_per_m
        assert tau[j] == pytest.approx(k_joint * (u[j] - q[j]), rel=1e-6)


def test_command_pulses_dispatch_and_runner_path():
    sig = new_signals()
    sig.tau[:] = (0.1, -0.2, 0.05)
    sig.stretch_filt[:] = R @ np.array([0.01, 0.0, -0.01])
    torque = _hw(realisation="torque")
    eq = _hw(realisation="equilibrium")
    np.testing.assert_array_equal(
        pipeline.command_pulses(torque, "torque", sig, R), pipeline.servo_pulses(torque, sig.tau)
    )
    np.testing.assert_array_equal(
        pipeline.command_pulses(eq, "equilibrium", sig, R),
        pipeline.equilibrium_pulses(eq, sig.stretch_filt, R),
    )
    # The hardware runner's function is the same one.
    expected = pipeline.command_pulses(eq, "equilibrium", sig, R, None, eq.control.pretension_m)
    eq_link, torque_link = link.ServoLink(eq, NullPort()), link.ServoLink(torque, NullPort())
    np.testing.assert_array_equal(eq_link.realisation_pulses(sig, R), expected)
    assert not np.array_equal(
        eq_link.realisation_pulses(sig, R), torque_link.realisation_pulses(sig, R)
    )


def test_twin_sensing_quantises_like_the_pots():
    from biobalance.config.robot import load_robot
    from biobalance.sim.twin import ServoTwinPlant

    hw = _hw("maestro")
    p = load_params().with_updates({"plant.feet": "contact"})
    twin = ServoTwinPlant.build(load_robot(), p, hw, sensing=True)
    step = math.radians(hw.potentiometers[0].deg_per_count)
    q, _ = twin.digitise(np.array([0.3 * step, 1.2 * step, -2.6 * step]), np.zeros(3))
    # counts_at_zero = 511.5: readings fall half a count either side of zero
    np.testing.assert_allclose(q / step, [0.5, 1.5, -2.5])


# --- `biobalance pipeline` shows the equilibrium chain ---------------------------------------


def _cli_json(args):
    import json

    from typer.testing import CliRunner

    from biobalance.cli.main import app

    out = CliRunner().invoke(app, ["pipeline", *args, "--json"])
    assert out.exit_code == 0, out.output
    return json.loads(out.output)


def test_pipeline_cli_equilibrium_chain_by_hand(tmp_path):
    """docs/servo-pipeline.md, "The equilibrium realisation", worked out by hand on
    test_hardware_config's round-number file: ankle arm a = 0.05 sin 30 = 0.025 m, soft travel
    5 mm, stiff 5000 N/m, soft 200 N/m (F_s = 1 N), horn r = 10 mm, slack angles 30 (pos) and
    31 (neg) deg, 1500 us + direction x 10 us/deg; pretension 2 mm."""
    from test_hardware_config import base, write

    data = base()
    data["control"] = {"realisation": "equilibrium", "pretension_m": 0.002}
    f = write(tmp_path, data)
    doc = _cli_json(["--hardware", str(f), "--command", "0.01,0,0"])
    assert doc["realisation"] == "equilibrium"
    rows = {r["name"]: r for r in doc["servos"]}
    taut_soft_deg = math.degrees(0.005 / 0.01)  # the soft travel's horn rotation
    for name, slack, u, direction in (("ankle_pos", 30.0, 0.01, 1), ("ankle_neg", 31.0, -0.01, -1)):
        c = 0.005 + 0.002 + 0.025 * u  # c_i = travel + pretension + a u_f,i
        horn = slack - taut_soft_deg + math.degrees(c / 0.01)  # theta_taut + degrees(c / r)
        r = rows[name]
        assert r["command_rad"] == pytest.approx(u)
        assert r["contraction_m"] == pytest.approx(c)
        assert r["horn_angle_deg"] == pytest.approx(horn)
        assert r["pulse_us"] == pytest.approx(1500.0 + direction * 10.0 * horn)
        # at q = 0 the stiff spring is stretched c - travel past F_s
        assert r["tension_N"] == pytest.approx(1.0 + 5000.0 * (c - 0.005))
    # tau = k (u_f - q), k = 2 n a^2 k_stiff (n = 1 servo per side at this ankle)
    assert doc["joint_stiffness_N_m_per_rad"]["ankle"] == pytest.approx(2 * 0.025**2 * 5000.0)
    assert doc["torque_at_upright_N_m"]["ankle"] == pytest.approx(2 * 0.025**2 * 5000.0 * 0.01)
    assert doc["torque_at_upright_N_m"]["knee"] == pytest.approx(0.0, abs=1e-12)
    # The muscle command s_f = R u_f gives the same servos; the rest command is u_f = 0.
    s_f = R @ np.array([0.01, 0.0, 0.0])
    same = _cli_json(
        ["--hardware", str(f), "--muscle-command", ",".join(repr(float(x)) for x in s_f)]
    )
    assert [r["pulse_us"] for r in same["servos"]] == [r["pulse_us"] for r in doc["servos"]]
    rest = _cli_json(["--hardware", str(f)])  # no input: the file's realisation, at rest
    assert rest["realisation"] == "equilibrium"
    assert rest["servos"][0]["contraction_m"] == pytest.approx(0.007)


def test_pipeline_cli_chooses_the_chain(tmp_path, capsys):
    from test_hardware_config import base, write

    from biobalance.cli.main import run_cli

    data = base()
    data["control"] = {"realisation": "equilibrium"}
    f = write(tmp_path, data)
    # a torque is the torque chain's input, whatever the file's default
    assert _cli_json(["--hardware", str(f), "--torque", "0.025,0,0"])["realisation"] == "torque"
    rest = _cli_json(["--hardware", str(f), "--realisation", "torque"])
    assert rest["realisation"] == "torque" and rest["torque_N_m"]["ankle"] == 0.0
    capsys.readouterr()
    assert (
        run_cli(["pipeline", "--hardware", str(f), "--torque", "0,0,0", "--command", "0,0,0"]) == 2
    )
    assert run_cli(["pipeline", "--hardware", str(f), "--command", "1,2", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "--command: expected three finite numbers" in err
    rc = run_cli(
        ["pipeline", "--hardware", str(f), "--realisation", "torque", "--command", "0,0,0"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err == (
        "error: --command: not an input of the torque realisation (it takes --torque)\n"
    )
    assert run_cli(["pipeline", "--hardware", str(f), "--realisation", "springs"]) == 2
