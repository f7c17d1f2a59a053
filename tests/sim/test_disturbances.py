"""Disturbances (disturbances.py): pushes, floor translation, sensor errors, feedback delay.

Every expected value is worked out here by hand from the parameters, from Newton's laws or from
MuJoCo's own kinematics (positions, Jacobians, masses), never taken from a run of the code
under test. Conventions (SPEC 1, 3): x forward, z up, positive joint angle = the limb above
pitches forward; the controller samples at 1000 Hz and holds its output, so the disturbances
are evaluated at t = k T (T = 1 ms) and held over [t, t + T).

Magnitudes. With the paper's gains the default robot is fragile: the gain multiplier G is ~0
near upright and ~1 beyond 1 deg, and at G ~ 1 the knee loop chatters and the robot falls.
It falls (``fell`` at 0.598 s) under the 5 N, 0.1 s trunk push of the parameter file's
example, and (at 0.47 s) under a 2 m/s^2, 0.2 s floor pulse. The behavioural checks below use
forces it survives (1 N push, 0.5 m/s^2 floor) so that the whole window is logged; the 5 N
push is exercised on the welded feet, where it cannot move the robot.
"""

from __future__ import annotations

import math
import subprocess
import sys

import cli_process
import mujoco
import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.io.run_folder import write_run
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.loop import simulate
from biobalance.sim.mujoco_plant import MujocoPlant

T = 1e-3  # controller period [s]: 1000 Hz (SPEC 3)
CLI = [sys.executable, "-m", "biobalance.cli"]
UPRIGHT = [0.0, 0.0, 0.0]


@pytest.fixture(scope="module")
def base():
    return load_params()


def params(base, **updates):
    """The defaults with dotted keys given as keyword arguments (dots written as '__')."""
    return base.with_updates({k.replace("__", "."): v for k, v in updates.items()})


def push(body, fx, fz, start, duration):
    return {"body": body, "force_N": [fx, fz], "start_s": start, "duration_s": duration}


def q_true(traj) -> np.ndarray:
    return np.column_stack([traj[f"q_true_{j}"] for j in ("ankle", "knee", "hip")])


def samples(t0: float, t1: float) -> np.ndarray:
    """Indices k of the samples t = k T in [t0, t1), worked out in integers."""
    return np.arange(math.ceil(round(t0 / T, 9)), math.ceil(round(t1 / T, 9)))


def ground_reaction(tmp_path, traj, p, robot) -> np.ndarray:
    """(n, 4): t, F_x, F_z, x_cop from the fixed-feet run's ground_reaction.csv."""
    write_run(tmp_path, traj, p, robot, "python")
    path = tmp_path / "ground_reaction.csv"
    assert path.read_text().splitlines()[0] == "t,grf_x_N,grf_z_N,grf_cop_x_m"
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def com_x_accel(robot, q: np.ndarray) -> tuple[float, np.ndarray]:
    """(total mass M, x acceleration of the centre of mass at each sample) by hand: the mass-
    weighted body positions at the logged true angles, differentiated twice (central)."""
    m = robot.model
    d = mujoco.MjData(m)
    total = float(m.body_mass.sum())
    x = np.empty(len(q))
    for k, qk in enumerate(q):
        d.qpos[robot.qpos_index] = qk
        mujoco.mj_kinematics(m, d)
        x[k] = m.body_mass @ d.xipos[:, 0] / total
    return total, np.gradient(np.gradient(x, T), T)


def away_from_switches(f: np.ndarray) -> np.ndarray:
    """Samples whose +-2 neighbours see the same external force (differences are smooth)."""
    ok = np.ones(len(f), dtype=bool)
    for k in np.flatnonzero(np.diff(f)):  # the force changes between k and k + 1
        ok[max(0, k - 2) : k + 4] = False
    ok[:2] = ok[-2:] = False
    return ok


# --- 1. pushes: timing, magnitude, frame ------------------------------------------------------


def test_push_is_logged_exactly_in_its_window_and_leans_the_robot_forward(base, robot):
    p = params(
        base,
        disturbances__pushes=[push("trunk", 1.0, 0.0, 0.5, 0.1)],
        simulation__duration_s=1.0,
    )
    traj = simulate(p, robot)  # auto: disturbances need the python engine
    assert traj.stop == "completed"
    t, fx, fz = traj.t, traj["push_fx_N"], traj["push_fz_N"]
    window = samples(0.5, 0.6)  # k = 500 .. 599
    assert window[0] == 500 and window[-1] == 599 and len(window) == 100
    np.testing.assert_array_equal(np.flatnonzero(fx), window)
    assert t[window[0]] == pytest.approx(0.5, abs=1e-12)
    assert t[window[-1]] == pytest.approx(0.6 - T, abs=1e-12)  # 0.6 itself is outside
    assert np.all(fx[window] == 1.0)
    assert np.all(fz == 0.0)
    assert np.all(traj["floor_accel_m_s2"] == 0.0)

    # The same run without the push (the python engine, so the same arithmetic).
    calm = simulate(params(base, simulation__duration_s=1.0), robot, engine="python")
    dq = traj["q"][:, 0] - calm["q"][:, 0]
    # Causal: the force held from the sample at 0.5 s first shows in the state at 0.501 s.
    np.testing.assert_array_equal(traj["q"][:501], calm["q"][:501])
    assert np.all(traj["q"][501:] != calm["q"][501:])
    # The first instants: a forward force on the trunk's centre of mass buckles the knee
    # forward and, by reaction, swings the shanks back. Sign of M^-1 J^T F at the posture of
    # 0.5 s (MuJoCo's mass matrix and Jacobian): ankle < 0, knee > 0.
    m = robot.model
    d = mujoco.MjData(m)
    d.qpos[robot.qpos_index] = q_true(traj)[500]
    mujoco.mj_forward(m, d)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jacp, None, m.body("trunk").id)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    qacc = np.linalg.solve(mass, jacp.T @ [1.0, 0.0, 0.0])[robot.dof_index]
    assert qacc[0] < 0.0 < qacc[1]
    dq_first = traj["q"][502] - calm["q"][502]
    assert np.sign(dq_first[:2]).tolist() == np.sign(qacc[:2]).tolist()
    # Then the forward push leans the robot forward: ankle angle larger (SPEC 1), from
    # 0.508 s to past the end of the push (the controller then swings it back).
    assert np.all(dq[508:620] > 0.0)
    assert dq[550] > np.radians(0.05)


def test_a_push_on_the_welded_feet_moves_nothing_and_the_weld_takes_it(base, robot, tmp_path):
    """5 N forward and 3 N down on the feet (no joint, welded to the floor): the log shows the
    force exactly in its window, the motion is that of the calm run, and the weld's reaction
    changes by exactly -F (the force the floor must add to cancel it) during the window."""
    p = params(
        base,
        disturbances__pushes=[push("feet", 5.0, -3.0, 0.5, 0.1)],
        simulation__duration_s=1.0,
    )
    traj = simulate(p, robot)
    calm_p = params(base, simulation__duration_s=1.0)
    calm = simulate(calm_p, robot, engine="python")
    assert traj.stop == calm.stop == "completed"
    window = samples(0.5, 0.6)
    expect_fx = np.zeros(len(traj.t))
    expect_fx[window] = 5.0
    np.testing.assert_array_equal(traj["push_fx_N"], expect_fx)
    np.testing.assert_array_equal(traj["push_fz_N"], -0.6 * expect_fx)
    np.testing.assert_array_equal(traj["q"], calm["q"])
    np.testing.assert_array_equal(q_true(traj), calm["q"])
    g = ground_reaction(tmp_path / "push", traj, p, robot)
    g0 = ground_reaction(tmp_path / "calm", calm, calm_p, robot)
    np.testing.assert_allclose(g[:, 1] - g0[:, 1], -expect_fx, atol=1e-6)
    np.testing.assert_allclose(g[:, 2] - g0[:, 2], 0.6 * expect_fx, atol=1e-6)


def test_push_acts_at_the_trunk_centre_of_mass_in_the_world_frame(base, robot):
    """Through Disturbances.forces and MujocoPlant.push, at a bent posture (trunk pitched
    0.3 rad): the generalized force MuJoCo adds is J_com^T F for the trunk's centre of mass,
    and by hand tau_j = ((c - a_j) x F)_y = (c_z - a_z) F_x - (c_x - a_x) F_z per joint."""
    F = np.array([5.0, 0.0, -3.0])
    p = params(
        base,
        simulation__muscles="sampled",  # torque is whatever the loop applies: here none
        disturbances__pushes=[push("trunk", F[0], F[2], 0.5, 0.1)],
    )
    plant = MujocoPlant.build(robot, p)
    m, d = plant.model, plant.data
    plant.reset(np.array([0.2, -0.3, 0.4]), np.zeros(3))
    mujoco.mj_forward(m, d)
    without = d.qfrc_smooth.copy()

    dist = Disturbances(m, p, T)
    xfrc = np.full((m.nbody, 6), np.nan)  # forces must overwrite everything
    assert dist.forces(0.55, xfrc) == (5.0, -3.0, 0.0)
    trunk = m.body("trunk").id
    expect = np.zeros((m.nbody, 6))
    expect[trunk, :3] = F
    np.testing.assert_array_equal(xfrc, expect)
    plant.push(xfrc)
    np.testing.assert_array_equal(d.xfrc_applied, expect)
    mujoco.mj_forward(m, d)
    applied = d.qfrc_smooth - without

    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jacp, None, trunk)
    np.testing.assert_allclose(applied, jacp.T @ F, rtol=1e-10, atol=1e-12)
    c = d.xipos[trunk]
    for name in ("ankle", "knee", "hip"):
        j = m.joint(name).id
        r = c - d.xanchor[j]
        hand = r[2] * F[0] - r[0] * F[2]
        assert applied[m.jnt_dofadr[j]] == pytest.approx(hand, rel=1e-10)
    # A forward push above every joint turns every joint forward.
    assert np.all(applied[plant.dof_index] > 0.0)

    # Outside the window (0.6 is past it) nothing is applied.
    assert dist.forces(0.6, xfrc) == (0.0, 0.0, 0.0)
    assert not xfrc.any()
    assert dist.forces(0.5 - T, xfrc) == (0.0, 0.0, 0.0)


def test_push_between_samples_is_held_from_the_first_sample_inside_it(base, robot):
    """Forces are sampled at t = k T: a push over [0.5004, 0.5024) acts at 0.501 and 0.502."""
    p = params(base, disturbances__pushes=[push("trunk", 2.0, 1.0, 0.5004, 0.002)])
    dist = Disturbances(robot.model, p, T)
    xfrc = np.zeros((robot.model.nbody, 6))
    on = [k for k in range(495, 510) if dist.forces(k * T, xfrc)[0] != 0.0]
    assert on == [501, 502]


def test_unknown_push_body_is_an_input_error_naming_it(base, robot):
    p = params(base, disturbances__pushes=[push("nobody", 1.0, 0.0, 0.1, 0.1)])
    with pytest.raises(InputError, match="'nobody'"):
        simulate(p, robot)


# --- 2. floor translation ---------------------------------------------------------------------


def test_floor_acceleration_is_an_inertial_force_on_every_body(base, robot):
    a = 2.0
    p = params(base, disturbances__floor_accel=[[0.3, 0.2, a], [0.4, 0.05, -0.5]])
    plant = MujocoPlant.build(robot, p)
    m = plant.model
    dist = Disturbances(m, p, T)
    assert dist.forces(0.35, plant.data.xfrc_applied) == (0.0, 0.0, a)
    expect = np.zeros((m.nbody, 6))
    expect[:, 0] = -m.body_mass * a  # the floor's frame: -m_i a on each body, x only
    np.testing.assert_allclose(plant.data.xfrc_applied, expect, rtol=1e-15)
    assert m.body_mass[m.body("trunk").id] == pytest.approx(0.69)  # robot.xml: masses used
    # Overlapping pulses add: 2.0 - 0.5 = 1.5 m/s^2 at 0.42 s.
    assert dist.forces(0.42, plant.data.xfrc_applied)[2] == pytest.approx(1.5)
    np.testing.assert_allclose(plant.data.xfrc_applied[:, 0], -m.body_mass * 1.5)
    # Outside every pulse, and at the end of the first one (0.5 is outside), nothing.
    for t in (0.3 - T, 0.5, 0.8):
        assert dist.forces(t, plant.data.xfrc_applied) == (0.0, 0.0, 0.0)
        assert not plant.data.xfrc_applied.any()


def test_floor_pulse_logged_leans_back_and_the_weld_carries_the_robot(base, robot, tmp_path):
    a = 0.5  # m/s^2 over 0.2 s; 2.0 makes the default robot fall (module docstring)
    p = params(base, disturbances__floor_accel=[[0.3, 0.2, a]], simulation__duration_s=1.0)
    traj = simulate(p, robot)
    assert traj.stop == "completed"
    window = samples(0.3, 0.5)
    expect = np.zeros(len(traj.t))
    expect[window] = a
    np.testing.assert_array_equal(traj["floor_accel_m_s2"], expect)
    assert not traj["push_fx_N"].any() and not traj["push_fz_N"].any()

    # Floor accelerating forward: the robot, carried from its feet, lags behind and leans
    # backward (ankle angle smaller than in the calm run), starting at 0.301 s.
    calm = simulate(params(base, simulation__duration_s=1.0), robot, engine="python")
    np.testing.assert_array_equal(traj["q"][:301], calm["q"][:301])
    dq = traj["q"][:, 0] - calm["q"][:, 0]
    assert np.all(dq[302:450] < 0.0)

    # The weld pushes the robot forward to carry it along: F_x ~ +M a (M: all bodies,
    # the welded feet included), within 20% on average over the pulse's second half.
    g = ground_reaction(tmp_path, traj, p, robot)
    total, xdd = com_x_accel(robot, q_true(traj))
    assert total == pytest.approx(0.20 + 0.42 + 0.68 + 0.69)  # robot.xml's masses
    second_half = samples(0.4, 0.5)
    assert g[second_half, 1].mean() == pytest.approx(total * a, rel=0.20)
    # Exactly (Newton, floor frame): F_x = M (a + x_com''), away from the pulse's edges.
    ok = away_from_switches(traj["floor_accel_m_s2"])
    np.testing.assert_allclose(
        g[ok, 1], total * (traj["floor_accel_m_s2"] + xdd)[ok], rtol=0, atol=0.06
    )


# --- 3. sensor errors and delay ---------------------------------------------------------------


def test_sensor_bias_is_added_to_the_measured_angle_and_the_controller_follows_it(base, robot):
    common = {"initial__q_rad": UPRIGHT, "simulation__duration_s": 1.0}
    p = params(base, disturbances__sensor_bias_deg=[0.5, 0.0, 0.0], **common)
    traj = simulate(p, robot)
    assert traj.stop == "completed"
    truth = q_true(traj)
    bias = 0.5 * math.pi / 180.0
    np.testing.assert_allclose(traj["q"][:, 0] - truth[:, 0], bias, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(traj["q"][:, 1:], truth[:, 1:])
    # The controller regulates what it sees: the true sway's mean moves by about -bias.
    calm = simulate(params(base, **common), robot, engine="python")
    shift = np.degrees(truth[500:, 0].mean() - calm["q"][500:, 0].mean())
    assert shift == pytest.approx(-0.5, abs=0.15)


def test_sensor_noise_is_white_gaussian_of_the_given_std_and_seeded(base, robot):
    sigma_deg = [0.1, 0.1, 0.1]
    p = params(base, disturbances__sensor_noise_deg=sigma_deg, simulation__duration_s=2.0)
    traj = simulate(p, robot)
    assert traj.stop == "completed" and len(traj.t) == 2001
    e = traj["q"] - q_true(traj)
    sigma = 0.1 * math.pi / 180.0
    np.testing.assert_allclose(e.std(axis=0), sigma, rtol=0.10)
    assert np.all(np.abs(e.mean(axis=0)) < 0.1 * sigma)  # std of the mean: 0.022 sigma
    for j in range(3):  # fresh each sample, independent per joint
        assert abs(np.corrcoef(e[1:, j], e[:-1, j])[0, 1]) < 0.1
        assert abs(np.corrcoef(e[:, j], e[:, (j + 1) % 3])[0, 1]) < 0.1
    again = simulate(p, robot)
    np.testing.assert_array_equal(again.log, traj.log)
    other = simulate(p.with_updates({"disturbances.noise_seed": 1}), robot)
    assert not np.array_equal(other["q"] - q_true(other), e)


@pytest.mark.parametrize("delay_s, n", [(0.005, 5), (0.003, 3)])  # 0.003 / 0.001 != 3.0
def test_feedback_delay_shifts_the_measurement_by_whole_samples(base, robot, delay_s, n):
    p = params(
        base,
        disturbances__feedback_delay_s=delay_s,
        initial__q_rad=[0.0, 0.0, 0.01],
        simulation__duration_s=1.0,
    )
    traj = simulate(p, robot)
    assert traj.stop == "completed"
    q, truth = traj["q"], q_true(traj)
    np.testing.assert_array_equal(q[n:], truth[:-n])  # q[k] = q_true[k - n]
    # Before n samples have passed there is nothing older: the first reading is held.
    np.testing.assert_array_equal(q[:n], np.repeat(truth[:1], n, axis=0))
    assert truth[0].tolist() == [0.0, 0.0, 0.01]
    # The velocity travels with the angle: qd[k] ~ d/dt q_true at k - n, not at k.
    rate = np.gradient(truth, T, axis=0)
    inner = slice(n + 2, len(q) - 2)
    late = np.abs(traj["qd"][inner] - rate[2 : len(q) - n - 2]).max()
    now = np.abs(traj["qd"][inner] - rate[inner]).max()
    assert late < 0.2 * now


def test_delay_that_is_not_a_whole_number_of_samples_is_an_input_error(base, robot):
    p = params(base, disturbances__feedback_delay_s=0.0015, simulation__duration_s=0.1)
    with pytest.raises(InputError, match="feedback_delay_s"):
        simulate(p, robot)


def test_ground_reaction_of_a_delayed_run_is_that_of_its_true_motion(base, robot, tmp_path):
    """No external horizontal force: F_x = M x_com'' from the true motion, whatever the
    sensors reported (the delay is in the feedback path, not in the robot)."""
    p = params(
        base,
        disturbances__feedback_delay_s=0.005,
        initial__q_rad=UPRIGHT,
        simulation__duration_s=1.0,
    )
    traj = simulate(p, robot)
    assert traj.stop == "completed"
    g = ground_reaction(tmp_path, traj, p, robot)
    total, xdd = com_x_accel(robot, q_true(traj))
    inner = slice(2, len(g) - 2)
    np.testing.assert_allclose(g[inner, 1], total * xdd[inner], rtol=0, atol=0.03)


# --- 4. the command line ----------------------------------------------------------------------


def cli(*args: str) -> subprocess.CompletedProcess:
    return cli_process.run([*CLI, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "args",
    [
        ["--push", "trunk,5,0,0.5"],
        ["--floor-accel", "soon,0.2,2"],
        ["--sensor-noise-deg", "0.1,0.1"],
        ["--push", "nobody,5,0,0.5,0.1"],
    ],
    ids=["push-3-numbers", "floor-text", "noise-2-numbers", "push-body"],
)
def test_cli_bad_disturbance_input_exits_2_with_one_error_line(tmp_path, args):
    out = tmp_path / "run"
    r = cli("simulate", "--out", str(out), "--duration", "0.05", *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert not out.exists()


def test_cli_push_writes_the_disturbance_columns(tmp_path):
    out = tmp_path / "push"
    r = cli("simulate", "--out", str(out), "--push", "trunk,1,0,0.5,0.1", "--duration", "1")
    assert r.returncode == 0, r.stderr
    path = out / "trajectory.csv"
    header = path.read_text().splitlines()[0].split(",")
    for name in ("push_fx_N", "push_fz_N", "floor_accel_m_s2", "q_true_ankle", "q_true_hip"):
        assert name in header
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape[0] == 1001
    fx = data[:, header.index("push_fx_N")]
    np.testing.assert_array_equal(np.flatnonzero(fx), samples(0.5, 0.6))
    assert np.all(fx[samples(0.5, 0.6)] == 1.0)


def test_cli_initial_knee_and_hip(tmp_path):
    out = tmp_path / "ic"
    r = cli(
        "simulate",
        "--out",
        str(out),
        "--ic-knee",
        "0.02",
        "--ic-hip",
        "-0.01",
        "--duration",
        "0.05",
    )
    assert r.returncode == 0, r.stderr
    path = out / "trajectory.csv"
    header = path.read_text().splitlines()[0].split(",")
    first = np.loadtxt(path, delimiter=",", skiprows=1, max_rows=1)
    # Unset joints start at 0 (the CLI's rule), not at the parameter file's 0.01 rad.
    assert first[header.index("q_ankle")] == 0.0
    assert first[header.index("q_knee")] == 0.02
    assert first[header.index("q_hip")] == -0.01


# --- 5. composability -------------------------------------------------------------------------


def test_push_floor_and_bias_together_each_show_their_own_contribution(base, robot, tmp_path):
    a, f = 0.5, 1.0
    p = params(
        base,
        initial__q_rad=UPRIGHT,
        simulation__duration_s=1.0,
        disturbances__sensor_bias_deg=[0.5, 0.0, 0.0],
        disturbances__pushes=[push("trunk", f, 0.0, 0.5, 0.1)],
        disturbances__floor_accel=[[0.55, 0.1, a]],  # overlaps the push over [0.55, 0.6)
    )
    traj = simulate(p, robot)
    assert traj.stop == "completed"
    n = len(traj.t)
    expect_push, expect_floor = np.zeros(n), np.zeros(n)
    expect_push[samples(0.5, 0.6)] = f
    expect_floor[samples(0.55, 0.65)] = a
    np.testing.assert_array_equal(traj["push_fx_N"], expect_push)
    np.testing.assert_array_equal(traj["floor_accel_m_s2"], expect_floor)
    assert not traj["push_fz_N"].any()
    truth = q_true(traj)
    np.testing.assert_allclose(traj["q"][:, 0] - truth[:, 0], math.radians(0.5), atol=1e-15)
    np.testing.assert_array_equal(traj["q"][:, 1:], truth[:, 1:])

    # Where both act, the trunk gets the push and its own inertial force; the rest only theirs.
    m = robot.model
    xfrc = np.zeros((m.nbody, 6))
    Disturbances(m, p, T).forces(0.57, xfrc)
    expect = -m.body_mass * a
    expect[m.body("trunk").id] += f
    np.testing.assert_allclose(xfrc[:, 0], expect, rtol=1e-15)
    assert not xfrc[:, 1:].any()

    # And the weld's reaction balances all of it: F_x = M (a + x_com'') - F_push.
    g = ground_reaction(tmp_path, traj, p, robot)
    total, xdd = com_x_accel(robot, truth)
    forcing = total * expect_floor - expect_push
    ok = away_from_switches(forcing)
    np.testing.assert_allclose(g[ok, 1], (forcing + total * xdd)[ok], rtol=0, atol=0.06)
