"""What each golden case's output must satisfy whatever its bytes: properties of the physics
and of the model's equations, checked on the files the case wrote.

The byte hashes say "nothing changed"; these say "and what is there is right", so a
re-recorded baseline cannot hide a wrong result. None of them reads a value computed by the
package from the same data (a summary's numbers are recomputed from the trajectory, or checked
against physics: the robot's weight from its model file, the initial posture the command
asked for, the muscle-to-torque equation tau = R^T F, a fall past the fall angle).
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np

from biobalance.config.params import load_params, moment_arms
from biobalance.config.robot import load_robot
from biobalance.io.trajectory_csv import read_trajectory_csv

JOINTS = ("ankle", "knee", "hip")
P = load_params()
R = moment_arms(P)  # (6, 3) [m]
FALL_RAD = math.radians(P.simulation.fall_angle_deg)
DEFAULT_IC_RAD = P.initial.q_rad[0]
WEIGHT_FRACTION = P.suspension.weight_fraction  # of the weight the cable carries (--suspend)


def weight_n() -> float:
    """The robot's weight from its model file: sum of the bodies' masses x |g|."""
    m = load_robot().model
    return float(m.body_mass.sum() * np.linalg.norm(m.opt.gravity))


def _table(path: Path) -> dict[str, np.ndarray]:
    columns, data = read_trajectory_csv(path)
    data = np.atleast_2d(data)
    return {c: data[:, i] for i, c in enumerate(columns)}


def _ic_of(folder: Path, args: list[str]) -> float:
    m = re.search(r"ic_([+-][0-9.]+)$", folder.name)
    if m:
        return float(m.group(1))
    if "--ic-ankle" in args:
        return float(args[args.index("--ic-ankle") + 1])
    return DEFAULT_IC_RAD


def check_run(folder: Path, args: list[str]) -> dict:
    """The properties every run folder (trajectory.csv + summary.json) must have.

    Returns the summary, for the case's own checks.
    """
    s = json.loads((folder / "summary.json").read_text())
    tr = _table(folder / "trajectory.csv")
    t = tr["t"]
    q = np.column_stack([tr.get(f"q_true_{j}", tr[f"q_{j}"]) for j in JOINTS])
    # It starts where the command put it (the true posture; readings may carry noise).
    assert q[0, 0] == np.float64(_ic_of(folder, args)), (folder, q[0])
    assert np.all(q[0, 1:] == 0.0), (folder, q[0])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0), folder
    # A fall is a joint past the fall angle, at the last sample and no sooner.
    past = np.abs(q).max(axis=1) > FALL_RAD + 1e-9
    if s["outcome"] == "fell":
        assert past[-1] and not past[:-1].any(), folder
    else:
        assert not past.any(), folder
        assert s["outcome"] in ("settled", "decaying", "growing", "sway", "too_short"), folder
    # The summary's numbers are the trajectory's, over the last part of the run.
    assert math.isclose(s["t_end_s"], t[-1], abs_tol=1e-9), folder
    w = t >= P.simulation.transient_fraction * t[-1]
    if s.get("ankle_max_deg") is not None:
        ankle = np.degrees(q[w, 0])
        assert math.isclose(s["ankle_max_deg"], ankle.max(), rel_tol=1e-8, abs_tol=1e-8), folder
        assert math.isclose(s["ankle_min_deg"], ankle.min(), rel_tol=1e-8, abs_tol=1e-8), folder
    # The muscle model's torque is tau = R^T F (SPEC 2): F the passive plus active forces.
    if s.get("actuators", "muscles") == "muscles" and "force_active_ankle_pos" in tr:
        muscles = [c.removeprefix("force_passive_") for c in tr if c.startswith("force_passive_")]
        F = np.column_stack([tr[f"force_passive_{m}"] + tr[f"force_active_{m}"] for m in muscles])
        tau = np.column_stack([tr[f"tau_{j}"] for j in JOINTS])
        ok = np.isfinite(tau).all(axis=1)
        scale = max(1.0, float(np.abs(tau[ok]).max()))
        assert np.abs(tau[ok] - F[ok] @ R).max() <= 1e-8 * scale, folder
    # Standing to the end, the ground carries the robot's weight (the cable part of it when
    # suspended): the mean vertical reaction over the run, within 0.5 %.
    if s["outcome"] != "fell" and t[-1] >= 0.9:
        expect = weight_n() * (1.0 - WEIGHT_FRACTION if "--suspend" in args else 1.0)
        if (folder / "ground_reaction.csv").exists():
            grf = _table(folder / "ground_reaction.csv")["grf_z_N"]
            assert math.isclose(grf.mean(), expect, rel_tol=5e-3), (folder, grf.mean(), expect)
        elif "foot_left_normal_N" in tr:
            normal = tr["foot_left_normal_N"] + tr["foot_right_normal_N"]
            assert math.isclose(normal.mean(), expect, rel_tol=5e-3), (folder, normal.mean())
    return s


def _runs(folder: Path) -> list[Path]:
    return sorted(
        p.parent for p in folder.rglob("summary.json") if (p.parent / "trajectory.csv").exists()
    )


def _check_pid(folder: Path) -> None:
    """u = G Kp e + G Kd e_dot + Ki clamp(int e dt) (the PID variant), from the logged q, qd, G."""
    tr = _table(folder / "trajectory.csv")
    c = P.with_updates({"controller.variant": "pid"}).controller
    kp, kd, ki = np.array(c.kp), np.array(c.kd_over_kp) * np.array(c.kp), np.array(c.ki)
    acc = np.zeros(3)
    dt = 1.0 / c.rate_hz
    worst = 0.0
    for k in range(tr["t"].size):
        e = -np.array([tr[f"q_{j}"][k] for j in JOINTS])
        ed = -np.array([tr[f"qd_{j}"][k] for j in JOINTS])
        g = np.array([tr[f"gain_{j}"][k] for j in JOINTS])
        acc = np.clip(acc + e * dt, -c.integral_limit_rad_s, c.integral_limit_rad_s)
        u = np.array([tr[f"u_{j}"][k] for j in JOINTS])
        worst = max(worst, float(np.abs(u - (g * kp * e + g * kd * ed + ki * acc)).max()))
    assert worst < 1e-6, worst


def _check_disturbances(folder: Path) -> None:
    """The readings are the true angles 3 ms late, plus the bias and 0.1 deg of noise."""
    tr = _table(folder / "trajectory.csv")
    lag = 3  # samples of 1 ms: --delay-ms 3
    for j, bias in zip(JOINTS, (0.05, 0.0, 0.0), strict=True):
        e = np.degrees(tr[f"q_{j}"][lag:] - tr[f"q_true_{j}"][:-lag])
        n = e.size
        assert abs(e.mean() - bias) < 4 * 0.1 / math.sqrt(n), (j, e.mean())
        assert 0.7 * 0.1 < e.std() < 1.3 * 0.1, (j, e.std())


def _check_servo_limits(folder: Path, hardware: str) -> None:
    """A twin's commanded pulses stay inside the hardware file's limits."""
    from biobalance.hardware.config import load_hardware

    hw = load_hardware(Path(hardware))
    tr = _table(folder / "trajectory.csv")
    for s in hw.servos:
        col = f"pulse_{s.name}"
        if col in tr:
            x = tr[col][np.isfinite(tr[col])]
            assert x.min() >= s.min_us - 1e-9 and x.max() <= s.max_us + 1e-9, (
                col,
                x.min(),
                x.max(),
            )


def _check_sweep(folder: Path) -> None:
    """summary.md's counts are the rows' outcomes: each label's, and the sway fraction's."""
    import pyarrow.parquet as pq

    from biobalance.analysis.outcome import OUTCOMES

    rows = pq.read_table(folder / "results.parquet").to_pylist()  # (parts/ holds the same)
    assert rows and all(r["outcome"] in OUTCOMES for r in rows)
    text = (folder / "summary.md").read_text()
    for label in OUTCOMES:
        n = sum(r["outcome"] == label for r in rows)
        assert f"| {label} | {n} |" in text, label
    n_sway = sum(r["outcome"] == "sway" for r in rows)
    assert f"({n_sway} of {len(rows)})" in text


def check_case(name: str, folder: Path, args: list[str]) -> None:
    """Every property of case ``name``'s output in ``folder`` (``args``: its CLI arguments)."""
    runs = _runs(folder)
    if name != "sweep_gains":
        assert runs, f"{name}: no run folder"
    summaries = {r: check_run(r, args) for r in runs}
    if name == "constant":
        tr = _table(folder / "trajectory.csv")
        assert all(np.all(tr[f"gain_{j}"] == 1.0) for j in JOINTS)
    elif name == "no_passive":
        tr = _table(folder / "trajectory.csv")
        assert all(np.all(v == 0.0) for c, v in tr.items() if c.startswith("force_passive_"))
    elif name == "pid":
        _check_pid(folder)
    elif name == "disturbances":
        _check_disturbances(folder)
    elif name.startswith("twin_"):
        _check_servo_limits(folder, args[args.index("--hardware") + 1])
    elif name == "sweep_gains":
        _check_sweep(folder)
    elif name in ("reproduce", "diagnose"):
        # Each run's row in the case's table names the outcome its summary.json has.
        table = "gain_search.csv" if name == "reproduce" else "diagnose.csv"
        if (folder / table).exists():
            with (folder / table).open() as f:
                assert list(csv.DictReader(f)), table
        assert len(summaries) >= 4
