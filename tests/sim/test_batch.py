"""The batched engine (sim/batch/) against MuJoCo (sim.loop.simulate + analysis.summarize).

What is compared and how closely. The batched engine integrates the same discrete equations
as MuJoCo's ``implicitfast`` on this model: every force at the current state, the pulling
muscle components' damping implicit, (M + h D) a = f, v += h a, q += h v, 2 steps of 0.5 ms
per 1 ms controller sample. What differs is only how the numbers are formed: MuJoCo's
composite-rigid-body M and recursive Newton-Euler bias against the closed-form chain, an
LDL against a Cholesky solve. So the two agree to round-off, amplified by the loop over a
run. Found on this machine over CASES (20 s runs): sway and settled runs agree to
<= 1.2e-15 deg in every ankle metric and <= 1e-15 N m in the ankle torques; the falls, where
the loop amplifies most, to <= 8e-12 deg, 1.1e-11 N m and 7.8e-10 J of 738 J (1e-12
relative) in the 2.6 s fall at Ki = 92.5 1/s. Whole logs agree to < 1e-9 of each column's
scale; outcomes, sway periods (counted in samples) and fall times (in samples) are identical.

Tolerances set: every metric within ``RTOL * |value| + ATOL`` with RTOL = ATOL = 1e-8 (in the
metric's units: deg, N m, s, J, N s), i.e. ~1000x the worst difference seen, to leave room
for another CPU's libm and MuJoCo build; the fall time within one controller sample (1 ms).
That is strict enough to catch modelling slips that a looser tolerance (say 1 % or
0.005 deg) would let through: ``test_comparison_detects_a_1_percent_trunk_error`` shows that
the trunk's mass 1 % off moves the ankle metrics by up to 7e-3 deg (~1e6 times the
tolerance), its pitch inertia 1 % off by ~2e-5 deg (~4e3 times); and
``test_one_plant_step_matches_mujoco`` checks a single step from random states (Coriolis,
gravity, slack and pulling muscles) to 1e-12.
"""

from __future__ import annotations

import tracemalloc

import mujoco
import numpy as np
import pytest

from biobalance.analysis.outcome import summarize
from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import default_robot_path, load_robot
from biobalance.control.controller import configure
from biobalance.experiments.trials import run_trials
from biobalance.sim import batch
from biobalance.sim.loop import n_samples, run_python, simulate
from biobalance.sim.mujoco_plant import MujocoPlant
from biobalance.trajectory import COLUMNS, STOP_NAMES, Trajectory


def run_batch(base, robot, trials, **kw):
    """The batch engine through the one trial runner (summaries)."""
    return run_trials(base, robot, trials, engine="batch", **kw)


RTOL = 1e-8
ATOL = 1e-8  # in the metric's own units (deg, N m, s, J, N s)
T = 1e-3  # controller period [s]
SWAYING = {"controller.kp": [12.5, 185.0, 0.0], "controller.kd_over_kp": 0.2}
COMPARED = (
    "t_end_s",
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_deg",
    "ankle_peak_to_peak_last_quarter_deg",
    "sway_period_s",
    "peak_abs_tau_ankle",
    "rms_tau_ankle",
    "knee_min_deg",
    "knee_max_deg",
    "hip_min_deg",
    "hip_max_deg",
    "active_positive_work_J",
    "active_tension_time_Ns",
)


def ic(ankle: float) -> dict:
    return {"initial.q_rad": [ankle, 0.0, 0.0]}


# The handful of cases (20 s, the paper's rates) and the outcome each must have.
CASES = {
    "paper_+0.01": ({**ic(0.01)}, "settled"),
    "paper_-0.01": ({**ic(-0.01)}, "settled"),
    **{f"swaying_{a:+.2f}": ({**SWAYING, **ic(a)}, "sway") for a in (0.01, -0.01, 0.02, -0.02)},
    "constant_paper": ({"controller.variant": "constant", **ic(0.01)}, "fell"),
    "constant_swaying": ({**SWAYING, "controller.variant": "constant", **ic(0.02)}, "fell"),
    "pid_swaying": ({**SWAYING, "controller.variant": "pid", **ic(0.01)}, "sway"),
    "pid_too_much_ki": (
        {**SWAYING, "controller.variant": "pid", "controller.ki": [92.5, 92.5, 0.0], **ic(0.01)},
        "fell",
    ),
    "trunk_mass_x1.5": ({**SWAYING, "mass_scale.trunk": 1.5, **ic(0.01)}, "settled"),
    "trunk_mass_x0.7": ({**SWAYING, "mass_scale.trunk": 0.7, **ic(-0.02)}, "sway"),
    "inertias": (
        {**SWAYING, "inertia_scale.trunk": 2.0, "mass_scale.shanks": 1.2, **ic(0.01)},
        "sway",
    ),
}


@pytest.fixture(scope="module")
def base():
    return load_params()


def reference(base, robot, trial: dict) -> tuple[dict, Trajectory]:
    """MuJoCo's summary of a trial, written out independently of sim.batch: ``simulate``, or,
    for scaled links, the compiled model's body_mass / body_inertia scaled in a plant built
    here and run with sim.loop.run_python."""
    trial = dict(trial)
    scales = {k: trial.pop(k) for k in list(trial) if k.startswith(("mass_", "inertia_"))}
    p = base.with_updates(trial)
    if not scales:
        traj = simulate(p, robot)
        return summarize(traj, p), traj
    plant = MujocoPlant.build(robot, p)
    for key, s in scales.items():
        kind, _, body = key.partition(".")
        b = plant.model.body(body).id
        if kind == "mass_scale":
            plant.model.body_mass[b] *= s
        plant.model.body_inertia[b] *= s
    # the derived constants follow the scaled bodies, as for a model compiled with them
    mujoco.mj_setConst(plant.model, mujoco.MjData(plant.model))
    cfg = configure(p)
    plant.reset(np.array(p.initial.q_rad), np.array(p.initial.qd_rad_s))
    log = np.zeros((n_samples(p), len(COLUMNS)))
    rows, code = run_python(plant, cfg, log, np.radians(p.simulation.fall_angle_deg))
    traj = Trajectory(log[:rows], STOP_NAMES[code], cfg.period, p.simulation.duration_s)
    return summarize(traj, p), traj


def assert_same_summary(got: dict, want: dict, name: str = "") -> None:
    assert got["outcome"] == want["outcome"], name
    assert set(got) == set(want), name
    for key in COMPARED:
        g, w = got[key], want[key]
        if w is None:
            assert g is None, (name, key)
            continue
        tol = T if key == "t_end_s" else RTOL * abs(w) + ATOL
        assert abs(g - w) <= tol, (name, key, g, w)


@pytest.fixture(scope="module")
def batch_results(base, robot):
    return run_batch(base, robot, [trial for trial, _ in CASES.values()], threads=2)


@pytest.mark.parametrize("name", list(CASES))
def test_matches_mujoco(base, robot, batch_results, name) -> None:
    trial, outcome = CASES[name]
    got = batch_results[list(CASES).index(name)]
    want, _ = reference(base, robot, trial)
    assert want["outcome"] == outcome  # the case exercises what it is named for
    assert_same_summary(got, want, name)


@pytest.mark.parametrize("name", ["swaying_+0.01", "pid_too_much_ki", "trunk_mass_x0.7"])
def test_whole_log_matches_mujoco(base, robot, name) -> None:
    """Every logged column, every sample (stop at the same sample too)."""
    trial, _ = CASES[name]
    got = batch.simulate_fixed(base, robot, trial)
    _, want = reference(base, robot, trial)
    assert got.stop == want.stop and got.log.shape == want.log.shape
    assert got.columns == COLUMNS
    scale = np.maximum(np.abs(want.log).max(axis=0), 1e-12)
    assert np.all(np.abs(got.log - want.log) <= 1e-9 * scale)


def test_sensor_noise_and_bias_match_mujoco(base, robot) -> None:
    """Sensor errors: the same seeded noise stream as Disturbances, the metrics from the true
    motion (the log's true-state columns), as simulate's python loop does."""
    trials = [
        {**SWAYING, **ic(0.01), "sensor_noise_deg": 0.05, "simulation.duration_s": 5.0},
        {
            **SWAYING,
            **ic(-0.02),
            "disturbances.sensor_noise_deg": [0.02, 0.01, 0.0],
            "disturbances.noise_seed": 7,
            "disturbances.sensor_bias_deg": [0.1, 0.0, 0.0],
            "simulation.duration_s": 5.0,
        },
    ]
    got = run_batch(base, robot, trials)
    for g, trial in zip(got, trials, strict=True):
        mapped = {k: v for k, v in trial.items() if k != "sensor_noise_deg"}
        if "sensor_noise_deg" in trial:
            mapped["disturbances.sensor_noise_deg"] = [trial["sensor_noise_deg"]] * 3
        want, traj = reference(base, robot, mapped)
        assert traj.has("q_true_ankle")  # simulate really ran the noisy python loop
        assert_same_summary(g, want)
    # The noise matters: without it the summary is different.
    quiet = run_batch(base, robot, [{**SWAYING, **ic(0.01), "simulation.duration_s": 5.0}])
    assert abs(quiet[0]["ankle_min_deg"] - got[0]["ankle_min_deg"]) > 1e-4


def test_comparison_detects_a_1_percent_trunk_error(base, robot) -> None:
    """The tolerance has teeth: the batch engine with the trunk's mass or inertia 1 % off,
    against MuJoCo with the true trunk, fails it by orders of magnitude."""
    trial = {**SWAYING, **ic(0.01)}
    want, _ = reference(base, robot, trial)
    wrong = run_batch(
        base, robot, [{**trial, "mass_scale.trunk": 1.01}, {**trial, "inertia_scale.trunk": 1.01}]
    )
    for got in wrong:
        worst = max(
            abs(got[k] - want[k]) / (RTOL * abs(want[k]) + ATOL)
            for k in COMPARED
            if want[k] is not None
        )
        assert worst > 1e3
        with pytest.raises(AssertionError):
            assert_same_summary(got, want)


def test_one_plant_step_matches_mujoco(base, robot) -> None:
    """One 0.5 ms step from random states, including fast ones (Coriolis), and random
    filtered commands (slack and pulling muscles), against one mj_step of the plant."""
    plant = MujocoPlant.build(robot, base)
    chain = batch.Chain.from_model(robot.model)
    cfg = configure(base)
    rng = np.random.default_rng(3)
    work = np.zeros(batch.WORK_SIZE)
    h = base.simulation.plant_timestep_s
    for _ in range(50):
        q = rng.uniform(-0.4, 0.4, 3)
        qd = rng.uniform(-5.0, 5.0, 3)
        sf = rng.uniform(-0.01, 0.01, 6)
        plant.reset(q, qd)
        plant.data.ctrl[plant.ctrl_index] = sf
        mujoco.mj_step(plant.model, plant.data)
        q_b, qd_b = q.copy(), qd.copy()
        batch.plant_step(
            q_b,
            qd_b,
            sf,
            chain.mass,
            chain.com,
            chain.offset,
            chain.iyy,
            chain.gravity,
            cfg.moment_arms,
            cfg.k_pass,
            cfg.b_pass,
            cfg.k_act,
            cfg.b_act,
            h,
            work,
        )
        q_m, qd_m = plant.sense()
        np.testing.assert_allclose(qd_b, qd_m, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(q_b, q_m, rtol=1e-12, atol=1e-15)


def test_chain_reads_the_robot(robot) -> None:
    """The numbers documented in data/robot.xml (as in test_plant.py)."""
    chain = batch.Chain.from_model(robot.model)
    np.testing.assert_allclose(chain.mass, [0.42, 0.68, 0.69])
    np.testing.assert_allclose(chain.iyy, [0.00127, 0.00174, 0.00296])
    np.testing.assert_allclose(chain.offset, [[0, 0.05], [0, 0.24], [0, 0.24]])
    np.testing.assert_allclose(chain.com, [[0, 0.141], [0, 0.12], [0.010, 0.0617]])
    np.testing.assert_allclose(chain.gravity, [0.0, -9.81])


@pytest.mark.parametrize(
    "updates",
    [
        {},
        {"controller.variant": "pid", "controller.rho_rad_s": 20.0},
        {"controller.variant": "constant", "muscles.active_to_passive_stiffness": 2.5},
        {"controller.kp": [25.0, 185.0, 0.0], "controller.kd_over_kp": 0.3},
        {"muscles.passive": False, "controller.rate_hz": 500.0},
    ],
)
def test_memoised_filter_discretisation_is_exact_and_not_shared(base, updates) -> None:
    """configure() (used by the batch engine) memoises Eq. 5's discretisation (a closed form);
    the result must agree with an independent matrix exponential (scipy's expm of Van Loan's
    block matrix, to round-off: a different algorithm), and no caller may share (and so
    corrupt) it."""
    from scipy.linalg import expm

    p = base.with_updates(updates)
    rho, period = p.controller.rho_rad_s, 1.0 / p.controller.rate_hz
    aug = np.zeros((3, 3))
    aug[:2, :2] = [[0.0, 1.0], [-(rho**2), -2.0 * rho]]
    aug[:2, 2] = [0.0, rho**2]
    e = expm(aug * period)
    first = configure(p)
    first.filter_ad[:] = 0.0  # a caller scribbling on its copy
    again = configure(p)
    np.testing.assert_allclose(again.filter_ad, e[:2, :2], rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(again.filter_bd, e[:2, 2], rtol=1e-13, atol=1e-16)
    assert not np.any(again.filter_ad == 0.0)  # untouched by the first caller's scribbling


def test_results_in_order_with_progress_and_threads(base, robot) -> None:
    trials = [
        {**SWAYING, **ic(a), "simulation.duration_s": 1.0, "controller.kd_over_kp": kd}
        for a in (0.01, -0.01, 0.02, -0.02)
        for kd in (0.2, 0.3)
    ]
    calls: list[int] = []
    two = run_batch(base, robot, trials, progress=calls.append, threads=2)
    one = run_batch(base, robot, trials, threads=1)
    assert calls == list(range(1, len(trials) + 1))
    assert two == one  # deterministic, whatever the threads
    for got, trial in zip(one, trials, strict=True):
        want = summarize(batch.simulate_fixed(base, robot, trial), base.with_updates(trial))
        assert got == want
    assert run_batch(base, robot, []) == []


def test_unsupported_trials_run_on_mujoco(base, robot, tmp_path) -> None:
    """A trial the compiled engine does not model (a push, a delay) runs as simulate does;
    so does every trial of a robot the closed form does not describe (joint armature)."""
    trials = [
        {
            **SWAYING,
            **ic(0.01),
            "simulation.duration_s": 1.0,
            "disturbances.pushes": [
                {"body": "trunk", "force_N": [1.0, 0.0], "start_s": 0.2, "duration_s": 0.1}
            ],
        },
        {
            **SWAYING,
            **ic(0.01),
            "simulation.duration_s": 1.0,
            "disturbances.feedback_delay_s": 0.002,
        },
    ]
    got = run_batch(base, robot, trials)
    for g, trial in zip(got, trials, strict=True):
        p = base.with_updates(trial)
        assert batch.unsupported(p)
        assert g == summarize(simulate(p, robot), p)
        with pytest.raises(InputError):
            batch.simulate_fixed(base, robot, trial)
    xml = (
        default_robot_path()
        .read_text()
        .replace('<joint name="knee"/>', '<joint name="knee" armature="0.001"/>')
    )
    path = tmp_path / "armature.xml"
    path.write_text(xml)
    odd = load_robot(path)
    with pytest.raises(InputError, match="armature"):
        batch.Chain.from_model(odd.model)
    trial = {**SWAYING, **ic(0.01), "simulation.duration_s": 1.0, "mass_scale.trunk": 1.2}
    got = run_batch(base, odd, [trial])[0]
    want, _ = reference(base, odd, trial)
    assert got == want  # the same MuJoCo run


@pytest.mark.parametrize(
    ("trial", "message"),
    [
        ({"mass_scale.head": 1.1}, "head"),
        ({"mass_scale.trunk": 0.0}, "positive"),
        ({"inertia_scale.trunk": "big"}, "positive"),
        ({"controller.gain": 1.0}, "controller.gain"),
        ({"controller.kd_over_kp": -1.0}, "kd_over_kp"),
    ],
)
def test_bad_trials_are_refused(base, robot, trial, message) -> None:
    with pytest.raises(InputError, match=message):
        run_batch(base, robot, [{**ic(0.01), **trial}])


def _peak_bytes(base, robot, n: int) -> int:
    trials = [{**SWAYING, **ic(0.01 * (1 + k % 2)), "simulation.duration_s": 1.0} for k in range(n)]
    tracemalloc.start()
    try:
        out = run_batch(base, robot, trials, threads=2)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(out) == n
    return peak


def test_memory_does_not_grow_with_trials(base, robot) -> None:
    """Logs are summarised and dropped as trials finish: 256 trials of 1 s peak no higher
    than 64 do, but for the results list (~2 kB a trial). Keeping the logs would add
    192 x 1001 x 40 x 8 B = 61 MB."""
    run_batch(base, robot, [{**ic(0.01), "simulation.duration_s": 0.01}])  # compiled
    peak_64 = _peak_bytes(base, robot, 64)
    peak_256 = _peak_bytes(base, robot, 256)
    one_log = 1001 * len(COLUMNS) * 8
    assert peak_256 < peak_64 + 192 * 4096 + 2 * one_log
    assert peak_256 < 16 * one_log + 256 * 4096
