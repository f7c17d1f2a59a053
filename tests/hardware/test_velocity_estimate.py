"""The potentiometers' angle and velocity estimate: the filtered difference (the paper's form)
and the steady-state Kalman filter (alpha-beta tracker), with and without a prediction."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from biobalance.hardware.config import load_hardware
from biobalance.hardware.sensors import VelocityFilter, alpha_beta

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "hardware"
T = 1e-3


def test_alpha_beta_is_kalatas_closed_form():
    # lambda = sigma_a T^2 / sigma_m; the steady-state gains satisfy Kalata's two relations:
    # beta^2 / (1 - alpha) = lambda^2 and beta = 2 (2 - alpha) - 4 sqrt(1 - alpha)
    for noise, accel in ((math.radians(0.13), 10.0), (1e-3, 1.0), (1e-4, 300.0)):
        alpha, beta = alpha_beta(T, noise, accel)
        lam = accel * T**2 / noise
        assert 0.0 < alpha < 1.0 and 0.0 < beta < 2.0  # the stable region of the tracker
        assert beta**2 / (1.0 - alpha) == pytest.approx(lam**2, rel=1e-9)
        assert beta == pytest.approx(2 * (2 - alpha) - 4 * math.sqrt(1 - alpha), rel=1e-12)
    # more assumed acceleration (or less noise): the filter trusts the reading more
    assert alpha_beta(T, 1e-3, 100.0)[0] > alpha_beta(T, 1e-3, 1.0)[0]


def test_the_difference_filter_leaves_the_reading_alone_bit_for_bit():
    f = VelocityFilter(T, 0.005)
    rng = np.random.default_rng(3)
    a = math.exp(-T / 0.005)
    last, v = None, np.zeros(3)
    for _ in range(50):
        q = rng.normal(size=3) * 1e-2
        qc, qd = f.estimate(q)
        assert np.array_equal(qc, q)  # the paper's form: the controller's angle is the reading
        if last is not None:
            v = a * v + (1 - a) * (q - last) / T
        last = q
        assert np.array_equal(qd, v)


@pytest.mark.parametrize("kind", ["difference", "kalman"])
def test_each_estimate_tracks_a_ramp_and_predicts_ahead(kind):
    rate = np.array([0.2, -0.1, 0.05])
    alpha, beta = alpha_beta(T, math.radians(0.13), 10.0) if kind == "kalman" else (1.0, None)
    plain = VelocityFilter(T, 0.005, alpha, beta)
    ahead = VelocityFilter(T, 0.005, alpha, beta, ahead_s=0.05)
    for k in range(4000):
        q = rate * k * T
        qc, qd = plain.estimate(q)
        qa, _ = ahead.estimate(q)
    np.testing.assert_allclose(qd, rate, rtol=1e-6)
    np.testing.assert_allclose(qc, q, atol=1e-9)  # a ramp is tracked without lag
    np.testing.assert_allclose(qa, q + 0.05 * rate, atol=1e-8)


def test_the_kalman_filter_cuts_the_velocity_noise_the_difference_lets_through():
    rng = np.random.default_rng(7)
    noise = math.radians(0.1)
    alpha, beta = alpha_beta(T, math.radians(0.13), 10.0)
    diff, kal = VelocityFilter(T, 0.005), VelocityFilter(T, 0.005, alpha, beta)
    vd, vk, pk = [], [], []
    for k in range(5000):
        truth = 0.01 * math.sin(2 * math.pi * k * T)  # a 0.57 deg, 1 Hz sway
        q = np.full(3, truth) + rng.normal(size=3) * noise
        vd.append(diff.estimate(q)[1][0] - 0.02 * math.pi * math.cos(2 * math.pi * k * T))
        qc, qd = kal.estimate(q)
        vk.append(qd[0] - 0.02 * math.pi * math.cos(2 * math.pi * k * T))
        pk.append(qc[0] - truth)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x[1000:]))))  # noqa: E731
    assert rms(vk) < 0.1 * rms(vd)  # the velocity error the derivative term sees
    assert rms(pk) < noise  # and its angle is closer to the truth than one reading


def test_the_hardware_file_selects_the_estimate():
    hw = load_hardware(EXAMPLES / "maestro.toml")
    assert hw.control.velocity_estimate == "difference" and hw.control.predict_s == 0.0
    f = VelocityFilter.of(T, hw.control)
    assert f.alpha == 1.0 and f.a == pytest.approx(math.exp(-T / hw.control.velocity_filter_s))
    compliant = load_hardware(EXAMPLES / "maestro-compliant.toml").control
    g = VelocityFilter.of(T, compliant)
    want = alpha_beta(
        T, math.radians(compliant.estimate_noise_deg), compliant.estimate_accel_rad_s2
    )
    assert compliant.velocity_estimate == "kalman"
    assert (g.alpha, 1.0 - g.a) == pytest.approx(want)
    h = VelocityFilter.of(T, compliant.model_copy(update={"predict_s": 0.03}))
    assert h.state[2, 2] == 0.03
