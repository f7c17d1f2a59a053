"""The integral's anti-windup clamp holds on both sides: +limit and -limit, reached from either
sign of the error, for the compiled kernel, its Python source and the whole controller step."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.control.controller import configure, controller_step, initial_state, new_signals
from biobalance.control.pd import integrate_error, neural_input

LIMIT = 0.02  # [rad s] controller.integral_limit_rad_s of the defaults


@pytest.mark.parametrize("kernel", ["compiled", "python"])
@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["upper", "lower"])
def test_the_integral_stops_at_the_clamp_on_either_side(kernel, sign):
    f = integrate_error if kernel == "compiled" else integrate_error.py_func
    acc = np.zeros(3)
    e = sign * np.array([0.5, 0.05, 0.001])  # [rad]: ankle clamps at once, knee in 400 samples
    for _ in range(1000):
        f(acc, e, 1e-3, LIMIT)
    assert acc[0] == sign * LIMIT and acc[1] == sign * LIMIT  # exactly the clamp, not past it
    assert acc[2] == pytest.approx(sign * 1e-3, rel=1e-9)  # hip: 1000 x 1e-6, inside
    # Back off: an error of the other sign unwinds from the clamp at once (no stored excess).
    f(acc, -e, 1e-3, LIMIT)
    np.testing.assert_allclose(acc[:2], sign * (LIMIT - np.array([0.5, 0.05]) * 1e-3))


@pytest.mark.parametrize("kernel", ["compiled", "python"])
def test_a_value_inside_the_clamp_is_untouched(kernel):
    f = integrate_error if kernel == "compiled" else integrate_error.py_func
    acc = np.array([0.019, -0.019, 0.0])
    f(acc, np.array([0.5, -0.5, 0.0]), 1e-3, LIMIT)  # +-0.0005: 0.0195, -0.0195, 0
    np.testing.assert_allclose(acc, [0.0195, -0.0195, 0.0], rtol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["upper", "lower"])
def test_the_pid_controller_clamps_its_integral_on_either_side(sign):
    """A held posture error of either sign: the ankle's integral ends at +-limit exactly and
    its share of u is ki x (+-limit)."""
    p = load_params().with_updates({"controller.variant": "pid"})
    assert p.controller.integral_limit_rad_s == LIMIT
    ki = np.array(p.controller.ki)
    cfg = configure(p)
    state, sig = initial_state(), new_signals()
    q = -sign * np.radians([3.0, 0.0, 0.0])  # error = reference - q = +-3 deg at the ankle
    for _ in range(8000):  # 0.0524 rad x 1 ms per sample: the clamp after ~382 samples
        controller_step(cfg, state, q, np.zeros(3), sig)
    assert state.error_integral[0] == sign * LIMIT
    # u = G Kp e + Ki int(e): remove the PD part with the same kernel and integral zero.
    pd_only = np.zeros(3)
    neural_input(sig.error, sig.error_rate, sig.gain, cfg.kp, cfg.kd, cfg.ki, np.zeros(3), pd_only)
    assert sig.u[0] - pd_only[0] == pytest.approx(ki[0] * sign * LIMIT, rel=1e-12)
