"""The closed loop: both engines agree, the log has its documented columns and is self-consistent,
and runs that must stop early do."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.sim.loop import simulate
from biobalance.trajectory import COLUMNS

MUSCLE_NAMES = ("hip_pos", "hip_neg", "knee_pos", "knee_neg", "ankle_pos", "ankle_neg")
JOINT_NAMES = ("ankle", "knee", "hip")

EXPECTED_COLUMNS = (
    [
        "t",
        "q_ankle",
        "q_knee",
        "q_hip",
        "qd_ankle",
        "qd_knee",
        "qd_hip",
        "gain_ankle",
        "gain_knee",
        "gain_hip",
        "u_ankle",
        "u_knee",
        "u_hip",
    ]
    + [f"stretch_cmd_{m}" for m in MUSCLE_NAMES]
    + [f"stretch_filt_{m}" for m in MUSCLE_NAMES]
    + [f"force_passive_{m}" for m in MUSCLE_NAMES]
    + [f"force_active_{m}" for m in MUSCLE_NAMES]
    + ["tau_ankle", "tau_knee", "tau_hip"]
    + ["tau_mean_ankle", "tau_mean_knee", "tau_mean_hip"]  # tests/sim/test_torque_average.py
)


def _cols(prefix: str, names) -> list[int]:
    return [EXPECTED_COLUMNS.index(f"{prefix}_{n}") for n in names]


@pytest.fixture(scope="module")
def default_run(robot):
    return simulate(load_params().with_updates({"simulation.duration_s": 2.0}), robot, "compiled")


def test_columns_are_the_issues_list() -> None:
    assert list(COLUMNS) == EXPECTED_COLUMNS
    assert len(COLUMNS) == 43


@pytest.mark.parametrize("variant", ["scheduled", "pid"])
def test_compiled_and_python_engines_agree(robot, default_run, variant: str) -> None:
    p = load_params().with_updates({"simulation.duration_s": 2.0, "controller.variant": variant})
    compiled = default_run if variant == "scheduled" else simulate(p, robot, "compiled")
    python = simulate(p, robot, "python")
    assert compiled.stop == python.stop
    assert compiled.log.shape == python.log.shape
    if variant == "scheduled":  # the paper's controller balances (SPEC 5)
        assert compiled.stop == "completed"
        assert compiled.log.shape == (2001, len(EXPECTED_COLUMNS))
    # The same bytes (architecture.md: the engines agree to the bit), tau_mean_* included.
    assert np.array_equal(compiled.log, python.log)
    # (With the default Ki = 92.5 1/s, unscheduled, the "pid" variant falls before 1 s; the
    # engines must still agree on every logged sample up to the fall.)
    assert compiled.log.shape[0] > 500
    np.testing.assert_allclose(compiled.log, python.log, rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(compiled.log))


# The muscle plant's cases beyond fixed feet: contact feet, sampled muscles, the rig's cable,
# and every disturbance (bias, noise, delay, a push, floor motion): the compiled engine runs
# them in the same kernel as the twin, with the muscles as its actuator stage.
MUSCLE_CASES = {
    "contact": {"plant.feet": "contact"},
    "contact_disturbed": {
        "plant.feet": "contact",
        "disturbances.sensor_noise_deg": [0.2, 0.1, 0.1],
        "disturbances.sensor_bias_deg": [0.1, -0.05, 0.0],
        "disturbances.pushes": [
            {"body": "trunk", "start_s": 0.15, "duration_s": 0.05, "force_N": [0.5, 0.0]}
        ],
        "disturbances.floor_accel": [[0.1, 0.05, 0.2]],
    },
    "sampled_fixed_noisy": {
        "simulation.muscles": "sampled",
        "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],
    },
    "cable": {"plant.feet": "contact", "suspension.enabled": True},
    "fixed_delayed": {"disturbances.feedback_delay_s": 0.003},
}


@pytest.mark.parametrize("case", sorted(MUSCLE_CASES))
def test_compiled_muscle_plant_gives_the_python_engines_bytes(robot, case: str) -> None:
    from biobalance.sim.factory import build_plant, resolve_engine

    p = load_params().with_updates({"simulation.duration_s": 1.0, **MUSCLE_CASES[case]})
    assert resolve_engine(build_plant(p, robot)) == "compiled"
    compiled = simulate(p, robot, "compiled")
    python = simulate(p, robot, "python")
    assert compiled.stop == python.stop
    assert compiled.columns == python.columns and len(compiled.columns) > len(COLUMNS)
    # Sampled muscles fall within a few samples (test_sampled_muscles_are_unstable), and a
    # 3 ms feedback delay topples the paper's controller within 0.3 s: both engines must
    # still agree on every sample up to the fall.
    assert compiled.log.shape == python.log.shape
    shortest = {"sampled_fixed_noisy": 5, "fixed_delayed": 200}.get(case, 900)
    assert compiled.log.shape[0] > shortest
    assert np.array_equal(compiled.log, python.log, equal_nan=True), case


def test_log_is_self_consistent(default_run, spec_moment_arms, spec_muscle_gains) -> None:
    log = default_run.log
    R = spec_moment_arms
    k = np.arange(log.shape[0])
    np.testing.assert_allclose(log[:, 0], k / 1000.0, rtol=0, atol=1e-12)
    fp = log[:, _cols("force_passive", MUSCLE_NAMES)]
    fa = log[:, _cols("force_active", MUSCLE_NAMES)]
    tau = log[:, _cols("tau", JOINT_NAMES)]
    np.testing.assert_allclose(tau, (fp + fa) @ R, rtol=1e-12, atol=1e-12)  # rows: R^T F
    u = log[:, _cols("u", JOINT_NAMES)]
    s = log[:, _cols("stretch_cmd", MUSCLE_NAMES)]
    np.testing.assert_allclose(s, u @ R.T, rtol=1e-12, atol=1e-15)  # rows: R u
    # Passive tension from the logged state by Eq. 2 (SPEC 2).
    k_pass, b_pass, _, _ = spec_muscle_gains
    q = log[:, _cols("q", JOINT_NAMES)]
    qd = log[:, _cols("qd", JOINT_NAMES)]
    dl, dl_dot = -q @ R.T, -qd @ R.T
    np.testing.assert_allclose(
        fp, np.maximum(0.0, k_pass * dl + b_pass * dl_dot), rtol=1e-12, atol=1e-9
    )
    # Initial state from the parameters: ankle 0.01 rad, the rest 0; filter starts at zero.
    np.testing.assert_allclose(q[0], [0.01, 0.0, 0.0], rtol=0, atol=0)
    np.testing.assert_array_equal(log[0, _cols("stretch_filt", MUSCLE_NAMES)], 0.0)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_sampled_muscles_are_unstable(robot, engine: str) -> None:
    """Expected physics (plant.py docstring): hip damping R^2 B = 14.9 N m s/rad against the
    light trunk makes the 1 kHz torque-hold loop unstable."""
    p = load_params().with_updates({"simulation.muscles": "sampled"})
    run = simulate(p, robot, engine)
    assert run.stop in ("fell", "diverged")
    assert 0 < run.log.shape[0] < round(p.simulation.duration_s * 1000) + 1


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_start_beyond_fall_angle(robot, engine: str) -> None:
    p = load_params().with_updates({"initial.q_rad": [0.9, 0.0, 0.0]})  # 51.6 deg > 45 deg
    run = simulate(p, robot, engine)
    assert run.stop == "fell"
    assert run.log.shape == (1, len(EXPECTED_COLUMNS))
    assert run.log[0, 0] == 0.0
    assert run.log[0, EXPECTED_COLUMNS.index("q_ankle")] == 0.9
