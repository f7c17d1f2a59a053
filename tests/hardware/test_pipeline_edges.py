"""The pipelines' edges: what each refuses and why, a muscle without a moment arm, the
pretension, a geared servo, and the torque chain's joint-angle correction, each against the
hardware file's own numbers."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.params import load_params, moment_arms
from biobalance.hardware.config import example_path, load_hardware, moment_arm
from biobalance.hardware.pipeline import (
    PRETENSION_M,
    equilibrium_contraction,
    equilibrium_pulses,
    joint_torques,
    servo_angle,
    servo_pulses,
)
from biobalance.hardware.pipeline.pulses import STAGES, torque_stages

JOINTS = ("ankle", "knee", "hip")
MESSAGE = r"^equilibrium: need s_f \(6,\) finite and R \(6, 3\)$"


@pytest.fixture(scope="module")
def hw():
    return load_hardware(example_path("maestro"))


@pytest.fixture(scope="module")
def arms() -> np.ndarray:
    return moment_arms(load_params())


@pytest.mark.parametrize("f", [equilibrium_contraction, equilibrium_pulses])
def test_the_equilibrium_chain_refuses_each_bad_input_alone(hw, arms, f):
    good = np.full(6, 1e-3)
    f(hw, good, arms)  # fine
    with pytest.raises(ValueError, match=MESSAGE):
        f(hw, good[:5], arms)  # s_f of 5
    with pytest.raises(ValueError, match=MESSAGE):
        f(hw, good, arms[:, :2])  # R of (6, 2)
    bad = good.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match=MESSAGE):
        f(hw, bad, arms)  # s_f not finite


def test_a_muscle_without_a_moment_arm_winds_only_the_travel_and_pretension(hw, arms):
    """A zero arm in R: that muscle's s_f / |R| is taken as 0, not divided by zero."""
    s_f = np.full(6, 2e-3)
    base = equilibrium_contraction(hw, s_f, arms)
    flat = arms.copy()
    flat[4, 0] = 0.0  # ankle_pos has no arm
    c = equilibrium_contraction(hw, s_f, flat)
    assert np.all(np.isfinite(c))
    ankle_pos = [i for i, s in enumerate(hw.servos) if (s.joint, s.side) == ("ankle", "pos")]
    assert ankle_pos
    np.testing.assert_allclose(c[ankle_pos], hw.spring.soft_travel_m + PRETENSION_M, rtol=1e-12)
    others = [i for i in range(len(hw.servos)) if i not in ankle_pos]
    np.testing.assert_array_equal(c[others], base[others])


def test_the_pretension_adds_to_every_winding(hw, arms):
    s_f = np.zeros(6)
    c0 = equilibrium_contraction(hw, s_f, arms)
    c1 = equilibrium_contraction(hw, s_f, arms, pretension_m=PRETENSION_M + 1e-3)
    np.testing.assert_allclose(c1 - c0, 1e-3, rtol=1e-9)
    np.testing.assert_allclose(c0, hw.spring.soft_travel_m + PRETENSION_M, rtol=1e-12)


def test_the_pretension_reaches_the_pulses(hw, arms):
    """The pulses wind each servo 1 mm further: its horn turns 1 mm / r further, in its own
    direction, where no limit clamps it."""
    s_f = np.zeros(6)
    p0 = equilibrium_pulses(hw, s_f, arms)
    p1 = equilibrium_pulses(hw, s_f, arms, pretension_m=PRETENSION_M + 1e-3)
    for i, s in enumerate(hw.servos):
        step = np.degrees(1e-3 / s.horn_radius_m) * s.us_per_deg * s.direction
        if s.min_us < p0[i] + step < s.max_us and s.min_us < p0[i] < s.max_us:
            assert p1[i] - p0[i] == pytest.approx(step, rel=1e-9), s.name


def test_a_geared_servo_turns_its_shaft_by_the_ratio():
    assert servo_angle(10.0, 2.0) == pytest.approx(20.0)
    np.testing.assert_allclose(servo_angle(np.array([1.0, -3.0]), 0.5), [0.5, -1.5])
    assert servo_angle(7.0) == 7.0  # GEAR_RATIO 1: the horn is on the shaft


def test_joint_torques_refuses_the_wrong_number_of_tensions(hw):
    n = len(hw.servos)
    with pytest.raises(ValueError, match=rf"^joint_torques: need {n} tensions, got \({n - 1},\)$"):
        joint_torques(hw, np.ones(n - 1))


def test_joint_torques_sums_each_joints_wires(hw):
    """A 10 N pull on every wire: each joint's pos and neg wires cancel; one pos wire alone
    gives its joint +a x 10 N."""
    n = len(hw.servos)
    np.testing.assert_allclose(joint_torques(hw, np.full(n, 10.0)), 0.0, atol=1e-12)
    for i, s in enumerate(hw.servos):
        t = np.zeros(n)
        t[i] = 10.0
        want = np.zeros(3)
        want[JOINTS.index(s.joint)] = (1 if s.side == "pos" else -1) * moment_arm(hw, s.joint) * 10
        np.testing.assert_allclose(joint_torques(hw, t), want, rtol=1e-12, atol=1e-15)


def _correction(hw, q):
    """s a q_j per servo [m], by hand: what the corrected chain winds beyond Fig. 5's."""
    return np.array(
        [
            (1.0 if s.side == "pos" else -1.0) * moment_arm(hw, s.joint) * q[JOINTS.index(s.joint)]
            for s in hw.servos
        ]
    )


def test_the_joint_angle_correction_is_side_times_arm_times_angle(hw):
    """The pulse stages' winding with the correction less the element's own contraction."""
    tau = np.array([0.02, -0.01, 0.0])
    table, spring = ServoArrays.of(hw).pipeline_table, spring_row(hw)
    for q in (np.array([0.02, -0.03, 0.05]), np.zeros(3)):
        out = np.empty((len(hw.servos), len(STAGES)))
        torque_stages(table, spring, tau, q, True, out)
        corr = out[:, STAGES.index("wound_m")] - out[:, STAGES.index("contraction_m")]
        np.testing.assert_allclose(corr, _correction(hw, q), rtol=1e-12, atol=1e-18)


def test_the_corrected_torque_pulses_wind_the_correction_more(hw):
    """servo_pulses with q: each unclamped servo's horn turns by the correction / r more."""
    tau = np.array([0.02, 0.0, 0.0])
    q = np.array([0.01, 0.0, -0.01])
    p0 = servo_pulses(hw, tau)
    p1 = servo_pulses(hw, tau, q)
    corr = _correction(hw, q)
    moved = 0
    for i, s in enumerate(hw.servos):
        step = np.degrees(corr[i] / s.horn_radius_m) * s.us_per_deg * s.direction
        if s.min_us < p0[i] < s.max_us and s.min_us < p1[i] < s.max_us:
            assert p1[i] - p0[i] == pytest.approx(step, rel=1e-6, abs=1e-9), s.name
            moved += step != 0.0
    assert moved > 0


# --- each servo's constants as the stages' table ---------------------------------------------

from biobalance.hardware.config import taut_angle_deg  # noqa: E402
from biobalance.hardware.pipeline import servo_arrays as sa  # noqa: E402
from biobalance.hardware.pipeline.servo_arrays import ServoArrays, spring_row  # noqa: E402

MUSCLE_ORDER = ("hip_pos", "hip_neg", "knee_pos", "knee_neg", "ankle_pos", "ankle_neg")  # SPEC 2


@pytest.mark.parametrize("example", ["maestro", "pololu-ssc", "maestro-compliant"])
def test_the_servo_table_holds_each_servos_file_values_in_file_order(example):
    hw = load_hardware(example_path(example))
    t = ServoArrays.of(hw).table()
    assert t.shape == (len(hw.servos), 15)
    for row, s in zip(t, hw.servos, strict=True):
        same_side = [x for x in hw.servos if (x.joint, x.side) == (s.joint, s.side)]
        assert row[sa.C_JOINT] == JOINTS.index(s.joint)
        assert row[sa.C_MUSCLE] == MUSCLE_ORDER.index(f"{s.joint}_{s.side}")
        assert row[sa.C_SIDE] == (1.0 if s.side == "pos" else -1.0)
        assert row[sa.C_N_MOTORS] == len(same_side)
        assert row[sa.C_ARM] == moment_arm(hw, s.joint)
        assert row[sa.C_HORN] == s.horn_radius_m
        assert row[sa.C_TAUT] == taut_angle_deg(hw, s)
        assert row[sa.C_NEUTRAL] == s.neutral_us
        assert row[sa.C_US_PER_DEG] == s.us_per_deg
        assert row[sa.C_DIRECTION] == s.direction
        assert (row[sa.C_MIN], row[sa.C_MAX]) == (s.min_us, s.max_us)
        assert (row[sa.C_STEP], row[sa.C_ORIGIN], row[sa.C_STALL]) == (0.0, 0.0, np.inf)
    a = ServoArrays.of(hw)
    for name in ("side_sign", "n_motors", "direction", "moment_arm_m"):
        assert getattr(a, name).dtype == np.float64, name


def test_the_table_takes_each_servos_grid_and_stall_force():
    hw = load_hardware(example_path("maestro"))
    n = len(hw.servos)
    t = ServoArrays.of(hw).table(np.arange(n) + 10.0, 0.25, np.full(n, 1500.0))
    np.testing.assert_array_equal(t[:, sa.C_STALL], np.arange(n) + 10.0)
    assert np.all(t[:, sa.C_STEP] == 0.25) and np.all(t[:, sa.C_ORIGIN] == 1500.0)
    shared = ServoArrays.of(hw).pipeline_table
    assert not shared.flags.writeable
    np.testing.assert_array_equal(shared, ServoArrays.of(hw).table())
    assert ServoArrays.of(hw).pipeline_table is shared


def test_the_arrays_are_cached_per_description_object():
    hw = load_hardware(example_path("maestro"))
    a = ServoArrays.of(hw)
    assert ServoArrays.of(hw) is a
    other = load_hardware(example_path("maestro"))
    assert ServoArrays.of(other) is not a  # an equal description, another object
    sa._CACHE.clear()
    assert ServoArrays.of(hw) is not a  # forgotten: built again
    many = [load_hardware(example_path("maestro")) for _ in range(17)]
    sa._CACHE.clear()
    for cfg in many[:16]:
        ServoArrays.of(cfg)
    assert len(sa._CACHE) == 16
    ServoArrays.of(many[16])
    assert len(sa._CACHE) == 1  # at 16 descriptions the cache starts again
    sa._CACHE[id(hw)] = (other, a)  # an id reused by another object is not a hit
    assert ServoArrays.of(hw) is not a


def test_the_spring_row_is_the_files_spring_and_pretension():
    hw = load_hardware(example_path("maestro"))
    sp = hw.spring
    assert spring_row(hw).tolist() == [
        sp.soft_N_per_m,
        sp.stiff_N_per_m,
        sp.soft_travel_m,
        hw.control.pretension_m,
    ]
    assert spring_row(hw, 0.004)[3] == 0.004 and spring_row(hw, 0.0)[3] == 0.0


def test_the_torque_report_counts_motors_as_whole_numbers():
    from biobalance.hardware.pipeline import torque_to_servos

    hw = load_hardware(example_path("maestro"))
    r = torque_to_servos(hw, [0.02, -0.01, 0.005])
    want = [sum((x.joint, x.side) == (s.joint, s.side) for x in hw.servos) for s in hw.servos]
    assert r.n_motors.dtype.kind == "i" and r.n_motors.tolist() == want


def test_the_torque_chain_refuses_anything_but_three_finite_torques_and_keeps_them_float():
    from biobalance.hardware.pipeline import torque_to_servos

    hw = load_hardware(example_path("maestro"))
    r = torque_to_servos(hw, [0, 0, 1])  # integers: newton-metres all the same
    assert r.tau_N_m.dtype == np.float64 and r.tau_N_m.tolist() == [0.0, 0.0, 1.0]
    for bad in ([1, 2], [0.0, np.inf, 0.0]):
        with pytest.raises(
            ValueError,
            match=r"^tau must be three finite numbers \(ankle, knee, hip\), got \[",
        ):
            servo_pulses(hw, bad)


def test_command_pulses_passes_the_joint_angles_to_the_torque_realisation(hw):
    from biobalance.control.controller import new_signals
    from biobalance.hardware.pipeline import command_pulses

    sig = new_signals()
    sig.tau[:] = [0.02, -0.01, 0.005]
    q = np.radians([3.0, -2.0, 1.0])
    np.testing.assert_array_equal(
        command_pulses(hw, "torque", sig, None, q), servo_pulses(hw, sig.tau, q)
    )
    np.testing.assert_array_equal(
        command_pulses(hw, "torque", sig, None), servo_pulses(hw, sig.tau)
    )
    assert not np.array_equal(servo_pulses(hw, sig.tau, q), servo_pulses(hw, sig.tau))


def test_command_pulses_passes_the_pretension_to_the_equilibrium_realisation(hw, arms):
    from biobalance.control.controller import new_signals
    from biobalance.hardware.pipeline import command_pulses

    sig = new_signals()
    sig.stretch_filt[:] = [1e-3, -1e-3, 2e-3, 0.0, -5e-4, 5e-4]
    wound = command_pulses(hw, "equilibrium", sig, arms, pretension_m=0.003)
    np.testing.assert_array_equal(wound, equilibrium_pulses(hw, sig.stretch_filt, arms, 0.003))
    default = command_pulses(hw, "equilibrium", sig, arms)
    np.testing.assert_array_equal(
        default, equilibrium_pulses(hw, sig.stretch_filt, arms, PRETENSION_M)
    )
    assert not np.array_equal(wound, default)


def test_an_unknown_realisation_is_refused_naming_where_and_the_known_ones():
    from biobalance.config.errors import InputError
    from biobalance.hardware.pipeline.realisation import check_realisation

    assert check_realisation("torque") == "torque"
    with pytest.raises(
        InputError,
        match=r"^realisation: unknown realisation 'springs' \(one of: torque, equilibrium\)$",
    ):
        check_realisation("springs")
    with pytest.raises(InputError, match=r"^--realisation: unknown realisation 'x' "):
        check_realisation("x", "--realisation")
