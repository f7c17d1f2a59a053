"""The MuJoCo plant against an independent closed-form planar three-link chain, and the loader.

The chain (SPEC 1, 4): hinges about +y at the origins of bodies "shanks", "thighs", "trunk";
joint angles relative, absolute pitch phi_i = q_1 + ... + q_i; a body rotated by phi about +y
maps a body-frame offset (x, z) to world (x cos phi + z sin phi, -x sin phi + z cos phi), so a
positive angle tips the limb above forward (+x). Only masses, COM offsets, pitch inertias and
body offsets are read from the compiled model; the dynamics are written out here.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest
from stand_ins import URDF

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import MujocoWarning, default_robot_path, load_robot
from biobalance.sim.loop import simulate
from biobalance.sim.mujoco_plant import MujocoPlant, build_model

GRAVITY = 9.81
LINKS = ("shanks", "thighs", "trunk")


class Chain:
    """Closed-form planar model built from the compiled model's body parameters."""

    def __init__(self, model: mujoco.MjModel) -> None:
        ids = [model.body(n).id for n in LINKS]
        feet = model.body("feet").id
        # Preconditions of the closed form: a serial chain feet -> shanks -> thighs -> trunk,
        # no body rotations, diagonal inertia in the body frame, hinges at the body origins.
        assert model.body_parentid[feet] == 0 and model.body_jntnum[feet] == 0
        assert [model.body_parentid[b] for b in ids] == [feet, *ids[:2]]
        for b in (feet, *ids):
            np.testing.assert_array_equal(model.body_quat[b], [1, 0, 0, 0])
            np.testing.assert_array_equal(model.body_iquat[b], [1, 0, 0, 0])
        for b, name in zip(ids, ("ankle", "knee", "hip"), strict=True):
            j = model.joint(name).id
            assert model.jnt_bodyid[j] == b and model.body_jntnum[b] == 1
            np.testing.assert_array_equal(model.jnt_pos[j], 0.0)
            np.testing.assert_array_equal(model.jnt_axis[j], [0, 1, 0])
        assert model.nv == 3
        np.testing.assert_array_equal(model.opt.gravity, [0, 0, -GRAVITY])
        assert model.dof_armature.max() == 0.0 and model.dof_damping.max() == 0.0
        assert model.body_pos[feet, 1] == 0.0
        self.base = model.body_pos[feet, [0, 2]].copy()  # feet origin (x, z) in the world
        self.offset = model.body_pos[ids][:, [0, 2]].copy()  # joint i in its parent's frame
        self.com = model.body_ipos[ids][:, [0, 2]].copy()  # COM in the link's own frame
        self.mass = model.body_mass[ids].copy()
        self.iyy = model.body_inertia[ids, 1].copy()

    @staticmethod
    def _rot(phi: float, v: np.ndarray) -> np.ndarray:
        c, s = np.cos(phi), np.sin(phi)
        return np.array([v[0] * c + v[1] * s, -v[0] * s + v[1] * c])

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, z) of the three joints and the three COMs."""
        phi = np.cumsum(q)
        joints, coms = np.zeros((3, 2)), np.zeros((3, 2))
        origin, parent_phi = self.base, 0.0
        for i in range(3):
            origin = origin + self._rot(parent_phi, self.offset[i])
            joints[i] = origin
            coms[i] = origin + self._rot(phi[i], self.com[i])
            parent_phi = phi[i]
        return joints, coms

    def jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """COM linear Jacobians (3 links, rows x and z, 3 joints) and angular ones (3, 3).

        omega = qd_j e_y about joint j moves a point p by e_y x (p - o_j) = (r_z, -r_x).
        """
        joints, coms = self.points(q)
        jv = np.zeros((3, 2, 3))
        jw = np.tril(np.ones((3, 3)))  # phi_i = sum_{j <= i} q_j
        for i in range(3):
            for j in range(i + 1):
                r = coms[i] - joints[j]
                jv[i, :, j] = (r[1], -r[0])
        return jv, jw

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        jv, jw = self.jacobians(q)
        return sum(
            self.mass[i] * jv[i].T @ jv[i] + self.iyy[i] * np.outer(jw[i], jw[i]) for i in range(3)
        )

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Generalised gravity force as it appears in M qdd + bias = applied (MuJoCo's sign)."""
        jv, _ = self.jacobians(q)
        # Force on link i is m_i (0, -g); bias = -sum J^T f.
        return -sum(self.mass[i] * jv[i].T @ np.array([0.0, -GRAVITY]) for i in range(3))

    def energy(self, q: np.ndarray, qd: np.ndarray) -> tuple[float, float]:
        _, coms = self.points(q)
        kinetic = 0.5 * qd @ self.mass_matrix(q) @ qd
        potential = GRAVITY * float(self.mass @ coms[:, 1])
        return float(kinetic), potential


def test_default_robot_parameters_are_read(robot) -> None:
    """The estimate of data/robot.xml, as documented there."""
    chain = Chain(robot.model)
    np.testing.assert_allclose(chain.mass, [0.42, 0.68, 0.69])
    np.testing.assert_allclose(chain.iyy, [0.00127, 0.00174, 0.00296])
    np.testing.assert_allclose(chain.offset, [[0, 0.05], [0, 0.24], [0, 0.24]])
    np.testing.assert_allclose(chain.com, [[0, 0.141], [0, 0.12], [0.010, 0.0617]])


def test_mass_matrix_and_gravity_match_mujoco(robot) -> None:
    model = robot.model
    data = mujoco.MjData(model)
    chain = Chain(model)
    dof, qadr = robot.dof_index, robot.qpos_index
    rng = np.random.default_rng(1)
    full = np.zeros((model.nv, model.nv))
    for _ in range(20):
        q = rng.uniform(-0.5, 0.5, size=3)
        data.qpos[:] = model.qpos0
        data.qvel[:] = 0.0
        data.qpos[qadr] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        m_hand = chain.mass_matrix(q)
        np.testing.assert_allclose(
            full[np.ix_(dof, dof)], m_hand, rtol=1e-9, atol=1e-9 * np.abs(m_hand).max()
        )
        g_hand = chain.gravity(q)
        np.testing.assert_allclose(
            data.qfrc_bias[dof], g_hand, rtol=1e-9, atol=1e-9 * np.abs(g_hand).max()
        )


def test_gravity_sign_upright(robot) -> None:
    """At q = 0 only the trunk's 10 mm forward COM offset loads the joints: it pulls every
    joint forward, so the bias (which the joint torque must cancel) is -m_trunk g 0.010."""
    g = Chain(robot.model).gravity(np.zeros(3))
    np.testing.assert_allclose(g, -0.69 * GRAVITY * 0.010 * np.ones(3), rtol=1e-12)


def _energy_error(robot, timestep: float, q0: np.ndarray) -> tuple[float, float]:
    p = load_params().with_updates(
        {
            "simulation.muscles": "sampled",
            "simulation.integrator": "RK4",
            "simulation.plant_timestep_s": timestep,
        }
    )
    model = build_model(robot, p)
    assert model.nu == 0 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    chain = Chain(model)
    data.qpos[robot.qpos_index] = q0
    mujoco.mj_forward(model, data)
    assert np.all(data.qfrc_applied == 0.0)
    kin0, pot0 = chain.energy(q0, np.zeros(3))
    e0 = kin0 + pot0
    worst, pot_min = 0.0, pot0
    for _ in range(round(2.0 / timestep)):
        mujoco.mj_step(model, data)
        kin, pot = chain.energy(data.qpos[robot.qpos_index], data.qvel[robot.dof_index])
        worst = max(worst, abs(kin + pot - e0))
        pot_min = min(pot_min, pot)
    return worst, pot0 - pot_min


def test_passive_skeleton_conserves_energy(robot) -> None:
    """Muscles absent, no applied force: a frictionless triple pendulum that falls and swings.

    Bound: the total energy (our own formulas, evaluated on MuJoCo's state after every step)
    may drift by at most 1e-5 of the potential energy released in the fall (~13 J), i.e.
    ~0.1 mJ. A mismatch between our closed form and MuJoCo's dynamics (a misplaced COM, a
    missing inertia, a wrong gravity) does not shrink with the step and is far larger: a 1 mm
    COM error on the trunk alone is 0.69 * 9.81 * 1e-3 = 7 mJ = 5e-4 of the swing. RK4 is not
    symplectic; in this fall the joints reach ~80 rad/s, so omega h ~ 0.04 at h = 0.5 ms and
    its (omega h)^4 ~ 3e-6 truncation per fast swing fits under the bound. To tell the two
    apart, halving the step must shrink the drift at least 4x (any >= 2nd-order method; RK4
    is 4th order, 16x), which a step-independent mismatch could not do.
    """
    q0 = np.array([0.05, -0.1, 0.2])
    err, swing = _energy_error(robot, 0.0005, q0)
    assert swing > 5.0  # it really fell: > 5 J released
    assert err <= 1e-5 * swing
    err_half, _ = _energy_error(robot, 0.00025, q0)
    assert err_half <= err / 4.0


# --- continuous muscles: MuJoCo's actuators are Eqs. 1-3 ---------------------------------------


def test_continuous_muscles_match_hand_model(robot, spec_moment_arms, spec_muscle_gains) -> None:
    plant = MujocoPlant.build(robot, load_params())
    assert plant.ctrl_index.size == 6
    R = spec_moment_arms
    k_pass, b_pass, k_act, b_act = spec_muscle_gains
    rng = np.random.default_rng(7)
    seen_slack = seen_pull = False
    for _ in range(10):
        q = rng.uniform(-0.05, 0.05, size=3)
        qd = rng.uniform(-0.5, 0.5, size=3)
        s_f = rng.uniform(-0.003, 0.003, size=6)
        plant.reset(q, qd)
        plant.data.ctrl[plant.ctrl_index] = s_f
        mujoco.mj_forward(plant.model, plant.data)
        dl, dl_dot = -R @ q, -R @ qd
        fp = np.maximum(0.0, k_pass * dl + b_pass * dl_dot)
        fa = np.maximum(0.0, k_act * (dl + s_f) + b_act * dl_dot)
        tension = plant.muscle_tension()
        np.testing.assert_allclose(tension[0], fp, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(tension[1], fa, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(
            plant.data.qfrc_actuator[plant.dof_index], R.T @ (fp + fa), rtol=1e-10, atol=1e-9
        )
        seen_slack |= bool(np.any(fp == 0) and np.any(fa == 0))
        seen_pull |= bool(np.any(fp > 0) and np.any(fa > 0))
    assert seen_slack and seen_pull  # both branches of the clip were exercised


def test_sampled_muscles_add_no_actuators(robot) -> None:
    p = load_params().with_updates({"simulation.muscles": "sampled"})
    plant = MujocoPlant.build(robot, p)
    assert plant.model.nu == 0 and plant.ctrl_index.size == 0


# --- the robot loader --------------------------------------------------------------------------


def _default_xml() -> str:
    return default_robot_path().read_text()


def _refused(path) -> str:
    with pytest.raises(InputError) as info:
        load_robot(path)
    msg = str(info.value)
    assert str(path) in msg
    return msg


def test_loader_refuses_missing_joint(tmp_path) -> None:
    text = _default_xml()
    assert '<joint name="knee"/>' in text
    path = tmp_path / "no_knee.xml"
    path.write_text(text.replace('<joint name="knee"/>', '<joint name="kneecap"/>'))
    msg = _refused(path)
    assert "knee" in msg and "missing" in msg.lower()


def test_loader_refuses_wrong_axis(tmp_path) -> None:
    path = tmp_path / "roll_knee.xml"
    path.write_text(
        _default_xml().replace('<joint name="knee"/>', '<joint name="knee" axis="1 0 0"/>')
    )
    msg = _refused(path)
    assert "knee" in msg and "+y" in msg


def test_loader_refuses_missing_file(tmp_path) -> None:
    msg = _refused(tmp_path / "does_not_exist.xml")
    assert "cannot read" in msg.lower() or "no such file" in msg.lower()


def test_loader_refuses_garbage(tmp_path) -> None:
    path = tmp_path / "garbage.xml"
    path.write_text("<mujoco><worldbody><body name='a'><geom size='0.1'</worldbody>")
    msg = _refused(path)
    assert "cannot load" in msg.lower() or "xml" in msg.lower()


def test_loader_accepts_urdf(tmp_path) -> None:
    path = tmp_path / "three_link.urdf"
    path.write_text(URDF)
    rob = load_robot(path)
    model = rob.model
    names = [model.joint(int(j)).name for j in range(model.njnt)]
    assert {"ankle", "knee", "hip"} <= set(names)
    ids = [model.joint(n).id for n in ("ankle", "knee", "hip")]
    np.testing.assert_array_equal(rob.qpos_index, [model.jnt_qposadr[j] for j in ids])
    np.testing.assert_array_equal(rob.dof_index, [model.jnt_dofadr[j] for j in ids])
    assert model.body("torso").mass[0] == pytest.approx(0.7)
    assert model.body("shank").mass[0] == pytest.approx(0.4)


# --- MuJoCo's warnings -------------------------------------------------------------------------

# An ankle speed beyond MuJoCo's mjMAXVAL (1e10): its first step warns "Nan, Inf or huge value
# in QVEL ... The simulation is unstable", and the next sample is past the fall angle.
UNSTABLE = {"initial.qd_rad_s": [1e11, 0.0, 0.0], "simulation.duration_s": 0.01}


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_mujoco_warnings_are_python_warnings_not_a_log_file(robot, engine, tmp_path, monkeypatch):
    """MuJoCo's warnings reach Python's warnings (attributed to the line that stepped
    MuJoCo), and MuJoCo writes no MUJOCO_LOG.TXT into the working directory, whichever
    engine stepped it (the compiled one calls mj_step from numba)."""
    monkeypatch.chdir(tmp_path)
    p = load_params().with_updates(UNSTABLE)
    with pytest.warns(MujocoWarning, match="simulation is unstable") as record:
        run = simulate(p, robot, engine)
    assert run.stop == "fell"
    assert any(w.filename.endswith(("mujoco_plant.py", "compiled.py")) for w in record)
    assert list(tmp_path.iterdir()) == []


def test_a_warning_filter_that_raises_does_not_abort_mujoco(tmp_path):
    """A fresh process, with MujocoWarning turned into an error: an exception must not cross
    MuJoCo's C stack (it would abort the process), so the warning is printed instead; still
    no log file."""
    script = textwrap.dedent(
        f"""
        import warnings
        from biobalance.config.params import load_params
        from biobalance.config.robot import MujocoWarning, load_robot
        from biobalance.sim.loop import simulate

        warnings.simplefilter("error", MujocoWarning)
        p = load_params().with_updates({UNSTABLE!r})
        print(simulate(p, load_robot(), "python").stop)
        """
    )
    r = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "fell"
    assert "MujocoWarning: Nan, Inf or huge value in QVEL" in r.stderr
    assert list(tmp_path.iterdir()) == []
