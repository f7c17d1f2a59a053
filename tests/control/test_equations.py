"""The paper's equations, block by block, against values worked out by hand from SPEC 2-3.

Expected values are computed in the tests themselves with ``math``/plain numpy from the
written equations, never taken from a run of the package.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from biobalance.config.params import cross_section_cm2, load_params, moment_arms, muscle_gains
from biobalance.control.activation import discretize, filter_output, filter_update
from biobalance.control.controller import configure, controller_step, initial_state, new_signals
from biobalance.control.gain_schedule import gain_multiplier, gain_multiplier_deg
from biobalance.control.muscle import muscle_forces
from biobalance.control.muscle_map import joint_to_muscle, muscle_to_joint

TWO_PI = 2.0 * math.pi


def g_hand(x_deg: float) -> float:
    """Eq. 4 written out: G(x) = 0.5 |tanh(2 pi (x + 0.5)) + tanh(2 pi (x - 0.5))|, x in deg."""
    return 0.5 * abs(math.tanh(TWO_PI * (x_deg + 0.5)) + math.tanh(TWO_PI * (x_deg - 0.5)))


# --- Eq. 4: the gain multiplier ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("x", "expected"),
    [
        (0.0, 0.5 * abs(math.tanh(math.pi) + math.tanh(-math.pi))),  # = 0
        (0.5, 0.5 * abs(math.tanh(TWO_PI) + math.tanh(0.0))),
        (-0.5, 0.5 * abs(math.tanh(0.0) + math.tanh(-TWO_PI))),
        (1.0, 0.5 * abs(math.tanh(3 * math.pi) + math.tanh(math.pi))),
        (-1.0, 0.5 * abs(math.tanh(-math.pi) + math.tanh(-3 * math.pi))),
    ],
)
def test_gain_multiplier_deg_hand_values(x: float, expected: float) -> None:
    assert float(gain_multiplier_deg(x)) == pytest.approx(expected, rel=1e-14, abs=1e-15)


def test_gain_multiplier_shape() -> None:
    assert float(gain_multiplier_deg(0.0)) == pytest.approx(0.0, abs=1e-15)
    # 0.5 at the half width: 0.5 tanh(2 pi) = 0.4999965...
    assert float(gain_multiplier_deg(0.5)) == pytest.approx(0.5, abs=1e-5)
    assert float(gain_multiplier_deg(1.0)) > 0.99
    assert float(gain_multiplier_deg(-1.0)) > 0.99
    x = np.linspace(-3.0, 3.0, 601)
    np.testing.assert_allclose(gain_multiplier_deg(-x), gain_multiplier_deg(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        gain_multiplier_deg(x), [g_hand(v) for v in x], rtol=1e-13, atol=1e-15
    )
    # Non-decreasing in |x| and bounded by 1.
    g = gain_multiplier_deg(x[300:])
    assert np.all(np.diff(g) >= -1e-15)
    assert np.all(g <= 1.0)


def test_gain_multiplier_compiled_takes_radians() -> None:
    x_deg = np.array([0.0, 0.5, -0.5, 1.0, -1.0, 0.25, -0.3, 2.0, 0.1])
    out = np.full(x_deg.shape, np.nan)
    gain_multiplier(np.radians(x_deg), TWO_PI, 0.5, out)
    np.testing.assert_allclose(out, [g_hand(v) for v in x_deg], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(out, gain_multiplier_deg(x_deg), rtol=1e-12, atol=1e-14)
    # 1 deg of error given in radians must already be near full gain (not 1 rad).
    gain_multiplier(np.array([math.pi / 180.0]), TWO_PI, 0.5, out[:1])
    assert out[0] > 0.99


# --- Eq. 5: the activation filter --------------------------------------------------------------


def test_discretize_matches_closed_form() -> None:
    """Double pole at -rho: exp(A T) and the ZOH input vector have a closed form."""
    rho, T = 30.0, 1e-3
    ad, bd = discretize(rho, T)
    e = math.exp(-rho * T)
    ad_hand = e * np.array([[1.0 + rho * T, T], [-(rho**2) * T, 1.0 - rho * T]])
    bd_hand = np.array([1.0 - e * (1.0 + rho * T), rho**2 * T * e])
    np.testing.assert_allclose(ad, ad_hand, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bd, bd_hand, rtol=1e-12, atol=1e-15)


def test_filter_unit_step_response() -> None:
    rho, T = 30.0, 1e-3
    ad, bd = discretize(rho, T)
    state = np.zeros((6, 2))
    command = np.ones(6)
    out = np.full(6, np.nan)
    for k in range(501):
        filter_output(state, out)  # output at sample k: commands up to k-1 only
        t = k * T
        expected = 1.0 - math.exp(-rho * t) * (1.0 + rho * t)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12, err_msg=f"k={k}")
        filter_update(state, command, ad, bd)


def test_filter_dc_gain_is_one() -> None:
    ad, bd = discretize(30.0, 1e-3)
    state = np.zeros((6, 2))
    command = np.array([1.0, -2.0, 0.5, 3e-3, -1e-4, 0.0])
    out = np.empty(6)
    for _ in range(5000):  # 5 s = 150 time constants
        filter_update(state, command, ad, bd)
    filter_output(state, out)
    np.testing.assert_allclose(out, command, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(state[:, 1], 0.0, atol=1e-10)


def test_filters_are_independent() -> None:
    ad, bd = discretize(30.0, 1e-3)
    state = np.zeros((6, 2))
    command = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    out = np.empty(6)
    for _ in range(10):
        filter_update(state, command, ad, bd)
    filter_output(state, out)
    assert out[1] == pytest.approx(1.0 - math.exp(-0.3) * 1.3, abs=1e-12)
    assert np.all(np.delete(out, 1) == 0.0)


# --- Eqs. 1-3: the muscle model ----------------------------------------------------------------

finite6 = arrays(np.float64, 6, elements=st.floats(-1e6, 1e6, allow_nan=False))
gain6 = arrays(np.float64, 6, elements=st.floats(0.0, 1e6, allow_nan=False))


@settings(max_examples=200, deadline=None)
@given(finite6, finite6, finite6, gain6, gain6, gain6, gain6)
def test_muscle_forces_never_negative(dl, dl_dot, s_f, k_pass, b_pass, k_act, b_act) -> None:
    fp = np.full(6, np.nan)
    fa = np.full(6, np.nan)
    muscle_forces(dl, dl_dot, s_f, k_pass, b_pass, k_act, b_act, fp, fa)
    assert np.all(fp >= 0.0) and np.all(fa >= 0.0)
    np.testing.assert_allclose(fp, np.maximum(0.0, k_pass * dl + b_pass * dl_dot), rtol=1e-12)
    np.testing.assert_allclose(fa, np.maximum(0.0, k_act * (dl + s_f) + b_act * dl_dot), rtol=1e-12)


def test_muscle_forces_hand_cases() -> None:
    # K_pass = 1000 N/m, B_pass = 100 N s/m, K_act = 3000 N/m, B_act = 300 N s/m for all six.
    k_pass, b_pass = np.full(6, 1000.0), np.full(6, 100.0)
    k_act, b_act = np.full(6, 3000.0), np.full(6, 300.0)
    dl = np.array([0.01, -0.01, 0.01, 0.001, -0.02, 0.0])
    dl_dot = np.array([0.0, 0.0, 0.0, -0.1, -0.01, 0.05])
    s_f = np.array([0.0, 0.02, -0.03, 0.02, 0.01, 0.0])
    # 0: stretched:           Fp = 1000*0.01 = 10          Fa = 3000*0.01 = 30
    # 1: passive clipped:     Fp = max(0, -10) = 0         Fa = 3000*(-0.01+0.02) = 30
    # 2: active clipped:      Fp = 10                      Fa = max(0, 3000*(-0.02)) = 0
    # 3: damping clips pass.: Fp = max(0, 1 - 10) = 0      Fa = 3000*0.021 - 300*0.1 = 33
    # 4: both clipped:        Fp = max(0, -20 - 1) = 0     Fa = max(0, -30 - 3) = 0
    # 5: rate only:           Fp = 100*0.05 = 5            Fa = 300*0.05 = 15
    fp_hand = np.array([10.0, 0.0, 10.0, 0.0, 0.0, 5.0])
    fa_hand = np.array([30.0, 30.0, 0.0, 33.0, 0.0, 15.0])
    fp, fa = np.full(6, np.nan), np.full(6, np.nan)
    muscle_forces(dl, dl_dot, s_f, k_pass, b_pass, k_act, b_act, fp, fa)
    np.testing.assert_allclose(fp, fp_hand, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fa, fa_hand, rtol=1e-12, atol=1e-12)


# --- joint <-> muscle maps ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_maps_random(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = rng.normal(size=(6, 3))
    F = rng.normal(size=6)
    v = rng.normal(size=3)
    tau = np.full(3, np.nan)
    muscle_to_joint(R, F, tau)
    np.testing.assert_allclose(tau, R.T @ F, rtol=1e-12, atol=1e-14)
    for sign in (1.0, -1.0):
        s = np.full(6, np.nan)
        joint_to_muscle(R, v, sign, s)
        np.testing.assert_allclose(s, sign * (R @ v), rtol=1e-12, atol=1e-14)


# --- one controller sample, the whole chain by hand -----------------------------------------

Q = np.radians([0.3, -0.2, 0.1])  # ankle, knee, hip [rad]
QD = np.array([0.02, -0.05, 0.1])  # [rad/s]
KP = np.array([185.0, 185.0, 0.0])
KD = 0.75 * KP


def _hand_chain(R, gains, q, qd, gain, s_f):
    """SPEC 2-3 by hand: returns the dict of signals for given gain G and filtered stretch."""
    k_pass, b_pass, k_act, b_act = gains
    e, e_dot = -q, -qd
    u = gain * (KP * e) + gain * (KD * e_dot)
    s = R @ u
    dl, dl_dot = -R @ q, -R @ qd
    fp = np.maximum(0.0, k_pass * dl + b_pass * dl_dot)
    fa = np.maximum(0.0, k_act * (dl + s_f) + b_act * dl_dot)
    return {
        "error": e,
        "error_rate": e_dot,
        "gain": gain,
        "u": u,
        "stretch_cmd": s,
        "stretch_filt": s_f,
        "stretch": dl,
        "stretch_rate": dl_dot,
        "force_passive": fp,
        "force_active": fa,
        "force": fp + fa,
        "tau": R.T @ (fp + fa),
    }


def _check(sig, expected) -> None:
    for name, value in expected.items():
        np.testing.assert_allclose(getattr(sig, name), value, rtol=1e-12, atol=1e-15, err_msg=name)


def test_controller_step_scheduled(spec_moment_arms, spec_muscle_gains) -> None:
    cfg = configure(load_params())
    state, sig = initial_state(), new_signals()
    x_deg = np.degrees(-Q)  # [-0.3, 0.2, -0.1] deg
    gain = np.array([g_hand(v) for v in x_deg])
    controller_step(cfg, state, Q, QD, sig)
    expected = _hand_chain(spec_moment_arms, spec_muscle_gains, Q, QD, gain, np.zeros(6))
    _check(sig, expected)
    # The hand chain is not trivial: some muscles pull, some are slack.
    assert np.any(expected["force"] > 0) and np.any(expected["force_passive"] == 0)
    # Second sample, same measurement: the filter has seen s once, so s_f = Bd[0] s with
    # Bd[0] = 1 - exp(-rho T)(1 + rho T), rho = 30 rad/s, T = 1 ms.
    controller_step(cfg, state, Q, QD, sig)
    s_f = (1.0 - math.exp(-0.03) * 1.03) * expected["stretch_cmd"]
    _check(sig, _hand_chain(spec_moment_arms, spec_muscle_gains, Q, QD, gain, s_f))
    np.testing.assert_array_equal(state.error_integral, 0.0)


def test_controller_step_constant_gain(spec_moment_arms, spec_muscle_gains) -> None:
    cfg = configure(load_params().with_updates({"controller.variant": "constant"}))
    state, sig = initial_state(), new_signals()
    controller_step(cfg, state, Q, QD, sig)
    np.testing.assert_array_equal(sig.gain, 1.0)
    _check(sig, _hand_chain(spec_moment_arms, spec_muscle_gains, Q, QD, np.ones(3), np.zeros(6)))


def test_controller_step_off(spec_moment_arms, spec_muscle_gains) -> None:
    cfg = configure(load_params().with_updates({"controller.variant": "off"}))
    state, sig = initial_state(), new_signals()
    for _ in range(3):
        controller_step(cfg, state, Q, QD, sig)
    np.testing.assert_array_equal(sig.u, 0.0)
    np.testing.assert_array_equal(sig.stretch_cmd, 0.0)
    np.testing.assert_array_equal(sig.stretch_filt, 0.0)
    # Muscles still act: passive and active at rest (s_f = 0).
    _check(sig, _hand_chain(spec_moment_arms, spec_muscle_gains, Q, QD, np.zeros(3), np.zeros(6)))


@pytest.mark.parametrize("n", [1, 100, 5000])
def test_controller_step_pid_integral(n: int) -> None:
    p = load_params().with_updates({"controller.variant": "pid"})
    ki = np.array(p.controller.ki)
    limit = p.controller.integral_limit_rad_s
    assert ki.tolist() == [5.0, 5.0, 0.0] and limit == 0.02
    cfg = configure(p)
    state, sig = initial_state(), new_signals()
    qd = np.zeros(3)
    for _ in range(n):
        controller_step(cfg, state, Q, qd, sig)
    e = -Q
    # Rectangle rule, T = 1 ms, clamped to +-0.02 rad s. For the ankle |e| = 5.236e-3 rad
    # reaches the clamp after 0.02 / 5.236e-6 = 3820 samples; hip |e| = 1.745e-3 rad does not.
    integral = np.clip(n * e * 1e-3, -0.02, 0.02)
    np.testing.assert_allclose(state.error_integral, integral, rtol=1e-12, atol=1e-18)
    gain = np.array([g_hand(v) for v in np.degrees(e)])
    np.testing.assert_allclose(sig.u, gain * KP * e + ki * integral, rtol=1e-12, atol=1e-15)
    if n == 5000:
        assert state.error_integral[0] == pytest.approx(-0.02, abs=0)  # ankle clamped
        assert abs(state.error_integral[2]) < 0.02  # hip not clamped


# --- parameters ----------------------------------------------------------------------------


def _sig4(x: float) -> float:
    return float(f"{x:.4g}")


def test_passive_stiffness_is_the_appendix_and_active_is_three_times() -> None:
    """App. A prints K_pass; 2.1.1: K_act = 3 K_pass, B = K / 10. The areas behind K_pass are
    not printed (tests/config/test_params.py checks they are only back-solved)."""
    p = load_params()
    k_pass, b_pass, k_act, b_act = muscle_gains(p)
    np.testing.assert_allclose(b_pass, 0.1 * k_pass, rtol=1e-15)
    printed = np.array([2.1378, 2.1378, 2.1097, 2.1097, 0.4079, 0.4079]) * 1000.0  # App. A
    np.testing.assert_array_equal(k_pass, printed)
    np.testing.assert_allclose(k_act, 3.0 * printed, rtol=1e-15)
    np.testing.assert_allclose(b_act, 0.3 * printed, rtol=1e-15)
    assert _sig4(cross_section_cm2(p)[4]) == _sig4(407.9 / 703.2)


def test_moment_arms_and_muscle_gains_in_si_units(spec_moment_arms, spec_muscle_gains) -> None:
    p = load_params()
    np.testing.assert_array_equal(moment_arms(p), spec_moment_arms)
    for got, want in zip(muscle_gains(p), spec_muscle_gains, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-14)
