"""Issue 11: identify a perturbed emulated robot from an excitation run over a pty.

The emulator's robot has hidden deviations (``emulate --perturb``), recorded only in its own
``--truth`` file; ``run --excite both`` drives it through the runner (safety layers on), and
``identify`` must recover each parameter it calls identifiable within 5 % (scales) or within
its own 95 % interval, that interval narrower than the prior range. The intervals are the HAC
ones (``identify.fit.hac_covariance``), checked here against the closed form.
"""

from __future__ import annotations

import json
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from test_run_emulate import CLI, MAESTRO, start_emulator, stop_emulator

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.identify.deviation import PRIORS, draw
from biobalance.experiments.identify.fit import hac_covariance, identify, rounding_covariance
from biobalance.experiments.identify.replay import RunLog, load_log, replay
from biobalance.hardware.config import load_hardware
from biobalance.hardware.excite import Excitation

FIT = ("stiff_scale", "servo_speed_scale", "mass_scale_trunk", "sensor_offset_deg_knee")


def test_identify_recovers_a_perturbed_emulated_robot(tmp_path):
    link = tmp_path / "robot.tty"
    truth_path = tmp_path / "truth.json"
    emu = start_emulator(
        link,
        "--perturb",
        "7",
        "--perturb-only",
        ",".join(FIT),
        "--truth",
        str(truth_path),
        "--feet",
        "fixed",
    )
    try:
        ex = Excitation("both")
        r = subprocess.run(
            [*CLI, "run", "--hardware", str(MAESTRO), "--port", str(link), "--log",
             str(tmp_path / "log"), "--command-rate", "50", "--watchdog-ms", "1000",
             "--excite", "both", "--duration", f"{ex.duration_s + 0.5:g}"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        stop_emulator(emu)
    assert r.returncode == 0, r.stderr
    assert "excitation both" in r.stderr
    out = tmp_path / "identified.toml"
    r = subprocess.run(
        [*CLI, "identify", "--log", str(tmp_path / "log"), "--hardware", str(MAESTRO),
         "--out", str(out), "--fit", ",".join(FIT)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    truth = json.loads(truth_path.read_text())["deviation"]
    found = tomllib.loads(out.read_text())["deviation"]
    report = (tmp_path / "identified_report.md").read_text()
    assert (tmp_path / "identified_overlay.png").stat().st_size > 1000
    for name in FIT:
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| {name} |"))
        if name not in found:
            assert line.endswith("| no |")  # reported as such, not guessed
            continue
        half = float(line.split("|")[3])
        assert half < PRIORS[name].half_range
        err = abs(found[name] - truth[name])
        ok_rel = PRIORS[name].unit == "" and err < 0.05 * truth[name]
        assert ok_rel or err < half, (name, found[name], truth[name], half)
    assert "stiff_scale" in found and "servo_speed_scale" in found
    # the replay placed each command at its measured send time
    header = (tmp_path / "log" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert "t_sent_s" in header


def test_identify_recovers_a_deviated_twin_from_a_noisy_log():
    """The twin's own physics (``EmulatedRobot``, the Python reference, not the fit's compiled
    kernel) logs the excitation with 0.1 deg rms sensor noise; the fit must find every
    parameter within its 95 % interval or 5 %. (``simulate`` has no ``--excite``: its servo
    twin computes pulses from the controller inside the compiled engine.)"""
    hw, p, rob = load_hardware(MAESTRO), load_params(), load_robot()
    ex = Excitation("steps", settle_s=0.5)
    t = np.arange(0, ex.duration_s, 1e-3)
    pulses = np.array([ex.pulses(hw, (k // 20) * 0.02) for k in range(t.size)])
    truth = draw(11, len(hw.servos), FIT)
    log = RunLog(Path("x"), t, np.zeros((t.size, 3)), pulses, (t // 0.02) * 0.02 + 2e-4)
    q = replay(log, hw, p, rob, truth, 0.009, compiled=False)
    noisy = q + np.random.default_rng(5).normal(0.0, 0.1, q.shape)
    log = RunLog(Path("x"), t, noisy, pulses, log.t_sent_s)
    res = identify([log], hw, p, rob, FIT, max_nfev=20)
    for e in res.estimates:
        err = abs(e.value - truth.get(e.name))
        assert e.identifiable, e
        assert err < e.half_width_95 or (
            PRIORS[e.name].unit == "" and err < 0.05 * truth.get(e.name)
        ), e
    assert 0.09 < res.rms_deg < 0.11  # the noise, no more


def test_hac_intervals_match_the_closed_form_for_correlated_residuals():
    """Least squares with AR(1) residuals: the HAC covariance against the exact one,
    (X^T X)^-1 X^T Sigma X (X^T X)^-1 with Sigma_ij = s^2 rho^|i-j| / (1 - rho^2)."""
    rng = np.random.default_rng(1)
    n, rho = 4000, 0.95
    t = np.arange(n) / n
    x = np.column_stack([np.ones(n), np.sin(2 * np.pi * 3 * t)])
    lag = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    sigma = rho**lag / (1 - rho**2)
    a = np.linalg.inv(x.T @ x)
    exact = np.sqrt(np.diag(a @ x.T @ sigma @ x @ a))
    ratios = []
    for _ in range(20):
        e = np.zeros(n)
        w = rng.normal(size=n)
        e[0] = w[0] / np.sqrt(1 - rho**2)
        for i in range(1, n):
            e[i] = rho * e[i - 1] + w[i]
        beta = np.linalg.lstsq(x, e, rcond=None)[0]
        cov, _, n_eff = hac_covariance(x, e - x @ beta, [n], n_out=1)
        ratios.append(np.sqrt(np.diag(cov)) / exact)
        naive = np.sqrt(np.diag(np.var(e - x @ beta) * a))
        assert np.all(naive < 0.2 * exact)  # independent-residual intervals: far too narrow
    assert 0.7 < np.median(ratios) < 1.3
    assert n_eff < n / 10


def test_rounding_covariance_of_an_offset_is_a_count_squared_over_twelve():
    """A held reading's rounding error is one uniform draw over a count (variance step^2/12);
    an offset fitted to K equal stretches of distinct readings averages K of them."""
    step = 0.264
    jac = np.ones((3000, 1))
    held = np.full((3000, 1), 1.0 * step)
    cov = rounding_covariance(jac, [held], np.array([step]))
    assert cov[0, 0] == pytest.approx(step**2 / 12, rel=1e-9)
    stairs = (np.arange(3000)[:, None] // 500) * step  # six stretches
    cov = rounding_covariance(jac, [stairs], np.array([step]))
    assert cov[0, 0] == pytest.approx(step**2 / 12 / 6, rel=1e-9)


def test_a_parameter_the_residuals_do_not_see_is_not_identifiable():
    rng = np.random.default_rng(2)
    jac = np.column_stack([rng.normal(size=600), np.zeros(600)])
    cov, _, _ = hac_covariance(jac, rng.normal(size=600), [200], n_out=3)
    assert np.isfinite(cov[0, 0]) and cov[1, 1] == np.inf


def test_replay_kernel_matches_the_emulated_robot():
    """The compiled replay against the Python EmulatedRobot, the emulator's own physics."""
    hw, p, rob = load_hardware(MAESTRO), load_params(), load_robot()
    ex = Excitation("steps", settle_s=0.2, hold_s=0.3)
    t = np.arange(0, 2.2, 1e-3)
    pulses = np.array([ex.pulses(hw, (k // 20) * 0.02) for k in range(t.size)])
    log = RunLog(Path("x"), t, np.zeros((t.size, 3)), pulses)
    dev = draw(3, len(hw.servos))
    a = replay(log, hw, p, rob, dev, 0.007, compiled=True)
    b = replay(log, hw, p, rob, dev, 0.007, compiled=False)
    np.testing.assert_allclose(a, b, atol=1e-9)
    assert np.ptp(a[:, 1]) > 1.0  # the knee step moved the robot


def test_excitation_stays_within_limits_and_step():
    hw = load_hardware(MAESTRO)
    ex = Excitation("both")
    pulses = np.array([ex.pulses(hw, t) for t in np.arange(0, ex.duration_s, 0.02)])
    lo = np.array([s.min_us for s in hw.servos])
    hi = np.array([s.max_us for s in hw.servos])
    assert np.all((pulses > lo) & (pulses < hi))
    # 7.2 deg of horn (1.5 mm on a 12 mm horn) x 10 us/deg, twice for +A -> -A
    assert np.abs(np.diff(pulses, axis=0)).max() <= 2 * 1.5e-3 / 0.012 * 180 / np.pi * 10 + 1
    assert np.abs(np.diff(pulses, axis=0)).max() < hw.safety.max_step_us


def test_bad_logs_are_refused(tmp_path):
    hw = load_hardware(MAESTRO)
    with pytest.raises(InputError, match=r"no trajectory\.csv"):
        load_log(tmp_path, hw)
    (tmp_path / "trajectory.csv").write_text("t,q_ankle,q_knee,q_hip\n0,0,0,0\n")
    with pytest.raises(InputError, match="missing column"):
        load_log(tmp_path, hw)
    r = subprocess.run(
        [*CLI, "identify", "--log", str(tmp_path), "--hardware", str(MAESTRO), "--out",
         str(tmp_path / "id.toml")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and "missing column" in r.stderr
    assert not (tmp_path / "id.toml").exists()
