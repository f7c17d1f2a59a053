"""Identify a perturbed emulated robot from an excitation run over a pty.

The emulator's robot has hidden deviations (``emulate --perturb``), recorded only in its own
``--truth`` file; ``run --excite both`` drives it through the runner (safety layers on), and
``identify`` must recover each parameter it calls identifiable within 5 % (scales) or within
its own 95 % interval, that interval narrower than the prior range. The intervals are the HAC
ones (``identify.fit.hac_covariance``), checked here against the closed form.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import cli_process
import numpy as np
import pytest
from emulator_process import CLI, MAESTRO, start_emulator, stop_emulator
from stand_ins import on_grid

from biobalance.config.errors import InputError
from biobalance.config.params import JOINTS, load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.identify.deviation import (
    PRIORS,
    deviation_toml,
    draw,
    read_deviation,
)
from biobalance.experiments.identify.fit import (
    hac_covariance,
    identify,
    noise_floor,
    rounding_covariance,
)
from biobalance.experiments.identify.replay import RunLog, load_log, replay
from biobalance.hardware.config import load_hardware
from biobalance.hardware.excite import Excitation
from biobalance.io.trajectory_csv import read_trajectory_csv

FIT = ("spring_scale.stiff", "servo_speed_scale", "mass_scale.trunk", "sensor_offset_deg.knee")


def _identify_over_the_pty(tmp_path: Path) -> tuple[list[tuple], str]:
    """One excitation run of the perturbed emulator over the pty, and its identification.

    Returns the parameters the fit missed (name, found, truth, interval), or identify's
    refusal of the log, and the emulator's closing line (bytes, ticks late)."""
    tmp_path.mkdir(parents=True)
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
        r = cli_process.run(
            [*CLI, "run", "--hardware", str(MAESTRO), "--port", str(link), "--log",
             str(tmp_path / "log"), "--command-rate", "50", "--watchdog-ms", "500",
             "--max-overruns-pct", "100",
             "--excite", "both", "--duration", f"{ex.duration_s + 0.5:g}"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        emu_err = " ".join(stop_emulator(emu).split())
    assert r.returncode == 0, r.stderr
    assert "excitation both" in r.stderr
    out = tmp_path / "identified.toml"
    r = cli_process.run(
        [*CLI, "identify", "--log", str(tmp_path / "log"), "--hardware", str(MAESTRO),
         "--out", str(out), "--fit", ",".join(FIT)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    if r.returncode == 2 and "did not converge to the noise floor" in r.stderr:
        # identify refused the log (its model cannot explain it): the same symptom of missed
        # ticks as a biased estimate, and said as such
        return [("refused", r.stderr.strip().splitlines()[-1])], emu_err
    assert r.returncode == 0, r.stderr
    truth = json.loads(truth_path.read_text())["deviation"]
    found = read_deviation(out).values
    report = (tmp_path / "identified_report.md").read_text()
    assert (tmp_path / "identified_overlay.png").stat().st_size > 1000
    missed = []
    for name in FIT:
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| {name} |"))
        if name not in found:
            assert line.endswith("| no |")  # reported as such, not guessed
            continue
        half = float(line.split("|")[3])
        assert half < PRIORS[name].half_range
        err = abs(found[name] - truth[name])
        ok_rel = PRIORS[name].unit == "" and err < 0.05 * truth[name]
        if not (ok_rel or err < half):
            missed.append((name, found[name], truth[name], half))
    assert "spring_scale.stiff" in found and "servo_speed_scale" in found
    # the replay placed each command at its measured send time
    header = (tmp_path / "log" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert "t_sent_s" in header
    return missed, emu_err[emu_err.find("emulator stopped") :]


@pytest.mark.realtime  # a wall-clock loop over a pseudo-terminal
def test_identify_recovers_a_perturbed_emulated_robot(tmp_path):
    # The emulator keeps its 1 ms ticks in wall-clock time, and on a shared 2-core machine it
    # misses some by up to ~70 ms (its closing line counts them), which the replay cannot
    # know of: a run can then bias one estimate past its interval, or leave a log identify
    # refuses as unexplained. So a miss earns one more run; both must miss for the test to
    # fail, and the message shows both.
    missed, emu = _identify_over_the_pty(tmp_path / "first")
    if missed:
        again, emu_again = _identify_over_the_pty(tmp_path / "second")
        assert not again, (missed, emu, again, emu_again)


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
    r = cli_process.run(
        [*CLI, "identify", "--log", str(tmp_path), "--hardware", str(MAESTRO), "--out",
         str(tmp_path / "id.toml")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and "missing column" in r.stderr
    assert not (tmp_path / "id.toml").exists()


def test_identify_recovers_a_deviated_twin_from_simulate_excite(tmp_path):
    """``simulate --excite both`` on the actuator twin with a
    known deviation (``--physical``, drawn from a seed within the priors: independent of the
    fit) and 0.1 deg rms sensor noise, then ``identify`` on its run folder: every parameter
    identifiable, within 5 % (scales) or its own 95 % interval, that interval narrower than
    the prior range. On the way, the folder is checked as a log: its pulses are the
    schedule's (``hardware.excite``, on the pulse grid) at its ``t_sent_s``, and its true
    angles are what the emulator's physics (identify's compiled replay) gives for those
    pulses at those times with the truth."""
    hw, p, rob = load_hardware(MAESTRO), load_params(), load_robot()
    truth_file = tmp_path / "truth.toml"
    # seed 7: the pty test's robot (emulate --perturb 7). Seeds 12 and 13 (spring_scale.stiff 1.14,
    # 1.19), where the fit from the nominal model stops in a local minimum:
    # test_identify_recovers_a_far_twin_past_the_local_minimum.
    truth_file.write_text(deviation_toml(draw(7, len(hw.servos), FIT).values))
    truth = read_deviation(truth_file)  # what the twin has (the file's 6 digits)
    run_dir = tmp_path / "sim"
    r = cli_process.run(
        [*CLI, "simulate", "--actuators", "servo", "--hardware", str(MAESTRO), "--excite",
         "both", "--physical", str(truth_file), "--sensor-noise-deg", "0.1,0.1,0.1",
         "--out", str(run_dir)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "excitation both" in r.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["engine"].startswith("python (--excite")
    assert summary["feet"] == "fixed" and summary["stop"] == "completed"
    ex = Excitation("both")
    assert summary["params"]["simulation"]["duration_s"] == pytest.approx(ex.duration_s)

    log = load_log(run_dir, hw)
    columns, data = read_trajectory_csv(run_dir / "trajectory.csv")
    sent = data[:, columns.index("t_sent_s")]
    expect = np.array([on_grid(hw, ex.pulses(hw, t)) for t in sent])
    np.testing.assert_array_equal(log.pulses_us, expect)
    np.testing.assert_allclose(log.t_s, data[:, columns.index("t")], atol=1e-9)
    q_true = np.degrees(data[:, [columns.index(f"q_true_{j}") for j in JOINTS]])
    noise = log.q_deg - q_true - [0.0, truth.get("sensor_offset_deg.knee"), 0.0]
    assert np.all(0.09 < noise.std(axis=0)) and np.all(noise.std(axis=0) < 0.11)
    exact = RunLog(log.path, log.t_s, q_true, log.pulses_us, log.t_sent_s)
    physics = truth.with_values({f"sensor_offset_deg.{j}": 0.0 for j in JOINTS})
    np.testing.assert_allclose(replay(exact, hw, p, rob, physics), q_true, atol=1e-6)

    out = tmp_path / "id" / "identified.toml"
    r = cli_process.run(
        [*CLI, "identify", "--log", str(run_dir), "--hardware", str(MAESTRO), "--out",
         str(out), "--fit", ",".join(FIT)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    found = read_deviation(out).values
    report = (out.parent / "identified_report.md").read_text()
    for name in FIT:
        assert name in found, (name, report)  # every one identifiable from this log
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| {name} |"))
        half = float(line.split("|")[3])
        assert half < PRIORS[name].half_range
        err = abs(found[name] - truth.get(name))
        ok_rel = PRIORS[name].unit == "" and err < 0.05 * truth.get(name)
        assert ok_rel or err < half, (name, found[name], truth.get(name), half)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--excite", "both"], "--excite drives the servos"),
        (["--excite", "wobble", "--actuators", "servo", "--hardware", str(MAESTRO)],
         "unknown kind 'wobble'"),
        (["--excite", "both", "--actuators", "servo", "--hardware", str(MAESTRO), "--engine",
          "compiled"], "--excite runs on the Python twin"),
        (["--physical", "x.toml"], "--physical needs --actuators servo"),
    ],
)  # fmt: skip
def test_simulate_excite_bad_input_is_one_line_exit_2(tmp_path, args, needle):
    out = tmp_path / "out"
    r = cli_process.run(
        [*CLI, "simulate", "--out", str(out), *args], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not out.exists()


def test_simulate_physical_deviates_the_twin_the_same_on_both_engines(tmp_path):
    """``simulate --physical`` (closed loop, no excitation) on the Python and the compiled twin:
    the same bytes (tests/sim/test_twin_engine.py's rule), and not the nominal robot's."""
    dev = tmp_path / "dev.toml"
    dev.write_text(deviation_toml({"spring_scale.stiff": 1.1, "mass_scale.trunk": 0.9}))
    base = [*CLI, "simulate", "--actuators", "servo", "--hardware", str(MAESTRO), "--duration",
            "0.5"]  # fmt: skip
    logs = {}
    for name, extra in (("python", ["--physical", str(dev), "--engine", "python"]),
                        ("compiled", ["--physical", str(dev), "--engine", "compiled"]),
                        ("nominal", ["--engine", "compiled"])):  # fmt: skip
        r = cli_process.run(
            [*base, *extra, "--out", str(tmp_path / name)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        logs[name] = (tmp_path / name / "trajectory.csv").read_bytes()
    assert logs["python"] == logs["compiled"]
    assert logs["compiled"] != logs["nominal"]


def _simulate_excite(tmp_path: Path, values: dict[str, float], *extra: str) -> Path:
    """``simulate --excite both`` on the actuator twin with the deviation ``values`` (written
    as a deviation file, ``--physical``) and 0.1 deg rms sensor noise; returns its run folder."""
    truth_file = tmp_path / "truth.toml"
    truth_file.write_text(deviation_toml(values))
    run_dir = tmp_path / "sim"
    r = cli_process.run(
        [*CLI, "simulate", "--actuators", "servo", "--hardware", str(MAESTRO), "--excite",
         "both", "--physical", str(truth_file), "--sensor-noise-deg", "0.1,0.1,0.1", *extra,
         "--out", str(run_dir)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return run_dir


def _identify_cli(run_dir: Path, out: Path) -> subprocess.CompletedProcess:
    return cli_process.run(
        [*CLI, "identify", "--log", str(run_dir), "--hardware", str(MAESTRO), "--out",
         str(out), "--fit", ",".join(FIT)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip


@pytest.mark.parametrize("seed", [12, 13])
def test_identify_recovers_a_far_twin_past_the_local_minimum(tmp_path, seed):
    """Seeds 12 and 13 of ``draw(SEED, 20, FIT)``: springs 14 % and 19 % stiffer than the file.
    The fit from the nominal model alone stopped in a local minimum there (rms 0.21 deg against
    the noise's 0.10, spring_scale.stiff 0.79, the trunk mass at its bound 0.70, and seed 12's
    stiffness called identifiable, 0.79 +- 0.17). With the search past it (multi-start, line
    scans: ``identify.fit``) every parameter must come within 5 % (scales) or its own 95 %
    interval, that interval narrower than the prior range, and the residual at the noise."""
    hw = load_hardware(MAESTRO)
    values = draw(seed, len(hw.servos), FIT).values
    assert values["spring_scale.stiff"] > 1.14  # the far robots this test is about
    run_dir = _simulate_excite(tmp_path, values)
    truth = read_deviation(tmp_path / "truth.toml")  # what the twin has (the file's 6 digits)
    out = tmp_path / "id" / "identified.toml"
    r = _identify_cli(run_dir, out)
    assert r.returncode == 0, r.stderr
    found = read_deviation(out).values
    report = (out.parent / "identified_report.md").read_text()
    for name in FIT:
        assert name in found, (name, report)
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| {name} |"))
        half = float(line.split("|")[3])
        assert half < PRIORS[name].half_range
        err = abs(found[name] - truth.get(name))
        ok_rel = PRIORS[name].unit == "" and err < 0.05 * truth.get(name)
        assert ok_rel or err < half, (name, found[name], truth.get(name), half)
    # the residual against the log's own noise (independent of the fit: noisy minus true angles)
    columns, data = read_trajectory_csv(run_dir / "trajectory.csv")
    q = np.degrees(data[:, [columns.index(f"q_{j}") for j in ("knee", "hip")]])
    q_true = np.degrees(data[:, [columns.index(f"q_true_{j}") for j in ("knee", "hip")]])
    noise_rms = float(
        np.sqrt(np.mean((q - q_true - [truth.get("sensor_offset_deg.knee"), 0]) ** 2))
    )
    rms = float(report.split("Residual rms ")[1].split(" deg")[0])
    assert rms < 1.05 * noise_rms, (rms, noise_rms)


def test_identify_refuses_a_log_its_model_cannot_explain(tmp_path):
    """The goodness-of-fit check. Seed 7's robot (which the fit recovers from its clean log:
    ``test_identify_recovers_a_deviated_twin_from_simulate_excite``), but its hip potentiometer
    reads 1.5 deg off (``simulate --sensor-bias-deg``), an offset ``--fit`` leaves out: none
    of the fitted parameters (spring and servo speed scales, trunk mass, the knee's offset) can
    move the hip's reading by a constant, so no fit reaches the noise floor. ``identify`` must
    not report parameters: one line naming the log and its residual, exit 2, nothing written."""
    hw = load_hardware(MAESTRO)
    run_dir = _simulate_excite(
        tmp_path, draw(7, len(hw.servos), FIT).values, "--sensor-bias-deg", "0,0,1.5"
    )
    out = tmp_path / "id" / "identified.toml"
    r = _identify_cli(run_dir, out)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: identify:") and "did not converge to the noise floor" in last
    assert str(run_dir) in last
    rms = float(last.split("rms ")[1].split(" deg")[0])
    assert rms > 0.5  # the 1.5 deg hip offset over the knee and hip: ~1 deg rms
    for name in ("identified.toml", "identified_report.md", "identified_overlay.png",
                 "identified_residuals.csv"):  # fmt: skip
        assert not (out.parent / name).exists()


def test_noise_floor_is_white_noise_or_a_count_over_sqrt_12():
    """``noise_floor`` against textbook variances: white noise of s.d. s on a smooth motion
    gives s (second differences: variance 6 s^2); a noiseless reading rounded to counts of
    step q gives q / sqrt(12) (uniform rounding); noise larger than a count dithers the
    rounding, and the two add: sqrt(s^2 + q^2 / 12)."""
    rng = np.random.default_rng(3)
    t = np.arange(0, 10, 1e-3)
    smooth = 5.0 * np.sin(2 * np.pi * 0.7 * t)[:, None] * np.ones(3)  # [deg]

    def log(q):
        return RunLog(Path("x"), t, q, np.zeros((t.size, 1)))

    knee = ("knee",)
    noisy = smooth + rng.normal(0.0, 0.1, smooth.shape)
    assert noise_floor([log(noisy)], knee, np.array([0.0])) == pytest.approx(0.1, rel=0.03)
    step = 0.264
    rounded = np.round(smooth / step) * step
    assert noise_floor([log(rounded)], knee, np.array([step])) == pytest.approx(
        step / np.sqrt(12), rel=1e-9
    )
    dithered = np.round((smooth + rng.normal(0.0, 0.3, smooth.shape)) / step) * step
    expect = np.sqrt(0.3**2 + step**2 / 12)
    assert noise_floor([log(dithered)], knee, np.array([step])) == pytest.approx(expect, rel=0.03)


def test_identify_gives_the_same_answer_on_one_thread_and_on_several():
    """The replays ``identify`` runs at once (``workers``: the Jacobian's columns, the phase
    grids, the multi-start's screening, the line scans) are independent: one thread and three
    must give the same fit, to the bit. A 2 s excitation of a robot with deviated springs and
    servo speed. (The far-twin tests above run the multi-start and the line scans on the
    default, one thread per CPU.)"""
    hw, p, rob = load_hardware(MAESTRO), load_params(), load_robot()
    ex = Excitation("steps", settle_s=0.5)
    t = np.arange(0, 2.0, 1e-3)
    pulses = np.array([ex.pulses(hw, (k // 20) * 0.02) for k in range(t.size)])
    fit = ("spring_scale.stiff", "servo_speed_scale")
    log = RunLog(Path("x"), t, np.zeros((t.size, 3)), pulses, (t // 0.02) * 0.02 + 2e-4)
    q = replay(log, hw, p, rob, draw(11, len(hw.servos), fit), 0.009)
    q = q + np.random.default_rng(5).normal(0.0, 0.1, q.shape)
    clean = RunLog(Path("x"), t, q, pulses, log.t_sent_s)
    one, three = (identify([clean], hw, p, rob, fit, max_nfev=8, workers=w) for w in (1, 3))
    assert one.estimates == three.estimates and one.latch_phase_s == three.latch_phase_s
    assert one.rms_deg == three.rms_deg and one.evaluations == three.evaluations
    assert np.array_equal(one.fitted_deg[0], three.fitted_deg[0])
    with pytest.raises(InputError, match="workers must be at least 1"):
        identify([clean], hw, p, rob, fit, workers=0)


def test_mujoco_sysid_is_still_empty_in_the_installed_release():
    """identify/fit.py and docs/identification.md say ``mujoco.sysid`` imports as an empty
    module in the locked MuJoCo, one of the two reasons the fit uses scipy; when a release
    makes it usable, this fails and the choice (and the prose) is to be looked at again."""
    import mujoco
    import mujoco.sysid

    public = [n for n in dir(mujoco.sysid) if not n.startswith("_")]
    assert public == [], f"mujoco {mujoco.__version__}: mujoco.sysid now exports {public[:5]}"
    lock = Path(__file__).parents[2] / "requirements.lock"
    locked = next(
        ln.split("==")[1] for ln in lock.read_text().splitlines() if ln.startswith("mujoco==")
    )
    for doc in ("src/biobalance/experiments/identify/fit.py", "docs/identification.md"):
        text = (Path(__file__).parents[2] / doc).read_text()
        assert re.search(rf"\b{re.escape(locked)}\W+the locked release", text), doc
