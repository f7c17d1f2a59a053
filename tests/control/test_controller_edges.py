"""The controller's set-up, field by field, against SPEC 2-3 written out by hand (conftest)
and Eq. 5's filter discretised by scipy's matrix exponential (Van Loan), not by the package:
what configure builds for each variant, the zero state, and the signal arrays' shapes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from biobalance.config.params import load_params
from biobalance.control.activation import discretize
from biobalance.control.controller import configure, initial_state, new_signals

P = load_params()


def van_loan(rho: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Ad, Bd of y'' + 2 rho y' + rho^2 y = rho^2 s, zero-order hold over ``period``."""
    a = np.array([[0.0, 1.0], [-(rho**2), -2.0 * rho]])
    b = np.array([0.0, rho**2])
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a, b
    e = expm(m * period)
    return e[:2, :2], e[:2, 2]


@pytest.mark.parametrize(("rho", "period"), [(30.0, 1e-3), (7.0, 0.02), (100.0, 4e-3)])
def test_the_filter_is_eq_5_held_for_a_period(rho, period):
    ad, bd = discretize(rho, period)
    want_ad, want_bd = van_loan(rho, period)
    np.testing.assert_allclose(ad, want_ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(bd, want_bd, rtol=1e-12, atol=1e-15)
    ad[0, 0] = 99.0  # a caller's copy: the next call is unchanged
    assert discretize(rho, period)[0][0, 0] == pytest.approx(want_ad[0, 0], rel=1e-12)


def test_configure_builds_the_spec_arrays(spec_moment_arms, spec_muscle_gains):
    c = P.controller
    cfg = configure(P)
    assert cfg.variant == ("scheduled", "constant", "pid", "off").index(c.variant)
    np.testing.assert_allclose(cfg.moment_arms, spec_moment_arms, rtol=1e-12)
    for got, want in zip(
        (cfg.k_pass, cfg.b_pass, cfg.k_act, cfg.b_act), spec_muscle_gains, strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_array_equal(cfg.kp, np.array(c.kp, dtype=float))
    np.testing.assert_allclose(cfg.kd, c.kd_over_kp * np.array(c.kp), rtol=1e-15)
    np.testing.assert_array_equal(cfg.ki, np.zeros(3))  # not the PID variant
    assert cfg.integral_limit == c.integral_limit_rad_s
    assert cfg.schedule_slope_per_deg == c.schedule_slope_per_deg
    assert cfg.schedule_half_width_deg == c.schedule_half_width_deg
    np.testing.assert_array_equal(cfg.reference, np.array(c.reference_rad, dtype=float))
    assert cfg.period == 1.0 / c.rate_hz
    want_ad, want_bd = van_loan(c.rho_rad_s, 1.0 / c.rate_hz)
    np.testing.assert_allclose(cfg.filter_ad, want_ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cfg.filter_bd, want_bd, rtol=1e-12, atol=1e-15)
    for a in (cfg.kp, cfg.kd, cfg.ki, cfg.reference):
        assert a.dtype == np.float64 and a.shape == (3,)


@pytest.mark.parametrize("variant", ["scheduled", "constant", "pid", "off"])
def test_each_variant_and_its_integral_gains(variant):
    p = P.with_updates(
        {
            "controller.variant": variant,
            "controller.ki": [1, 2, 3],
            "controller.kp": [4, 5, 6],
            "controller.reference_rad": [0, 1, -1],
            "controller.rate_hz": 500.0,
        }
    )
    cfg = configure(p)
    assert cfg.variant == ("scheduled", "constant", "pid", "off").index(variant)
    want_ki = [1.0, 2.0, 3.0] if variant == "pid" else [0.0, 0.0, 0.0]
    assert cfg.ki.tolist() == want_ki and cfg.ki.dtype == np.float64
    assert cfg.kp.tolist() == [4.0, 5.0, 6.0] and cfg.kp.dtype == np.float64
    assert cfg.reference.tolist() == [0.0, 1.0, -1.0] and cfg.reference.dtype == np.float64
    assert cfg.period == 0.002


def test_the_start_state_is_zero():
    s = initial_state()
    assert s.filter.shape == (6, 2) and s.error_integral.shape == (3,)
    assert not s.filter.any() and not s.error_integral.any()
    assert s.filter.dtype == np.float64 and s.error_integral.dtype == np.float64
    assert initial_state().filter is not s.filter  # a fresh state each run


def test_the_signals_have_the_documented_shapes():
    sig = new_signals()
    shapes = [a.shape for a in sig]
    assert shapes == [(3,)] * 4 + [(6,)] * 7 + [(3,)]
    assert all(a.dtype == np.float64 and not a.any() for a in sig)
    assert new_signals().tau is not sig.tau
