"""The weld's reaction in closed form against MuJoCo's own inverse dynamics.

The reference is written here, independently of ``analysis.ground``: at each sample MuJoCo
is given the logged true q, qd, qdd (central differences) and the disturbance forces,
``mj_rnePostConstraint`` fills ``cfrc_int`` (the force the world exerts on the feet, moment
about the subtree centre of mass ``subtree_com``) with ``cfrc_ext`` (the pushes) taken into
account, and the centre of pressure is where that moment vanishes on the floor. The closed
form must agree to round-off over real swaying runs: a sign, a missed inertia, a moment arm
measured from the wrong point or a push applied at the wrong place is off by far more.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from biobalance.analysis.ground import fixed_feet_reaction
from biobalance.config.params import load_params
from biobalance.config.robot import default_robot_path, load_robot
from biobalance.sim.disturbances import Disturbances
from biobalance.sim.loop import simulate


def mujoco_reaction(traj, robot, p) -> np.ndarray:
    """(n, 3): F_x [N], F_z [N], x_cop [m] from mj_rnePostConstraint, one sample at a time."""
    model = mujoco.MjModel.from_xml_path(str(robot.path))
    data = mujoco.MjData(model)
    joints = [model.joint(j) for j in ("ankle", "knee", "hip")]
    qadr = [int(j.qposadr[0]) for j in joints]
    vadr = [int(j.dofadr[0]) for j in joints]
    feet = int(model.body_parentid[model.jnt_bodyid[joints[0].id]])
    q, qd = traj.true_state()
    qdd = np.gradient(qd, traj.period, axis=0)
    dist = Disturbances(model, p, traj.period)
    out = np.empty((len(q), 3))
    for k in range(len(q)):
        data.qpos[qadr], data.qvel[vadr] = q[k], qd[k]
        dist.forces(traj.t[k], data.xfrc_applied)
        mujoco.mj_forward(model, data)
        data.qacc[vadr] = qdd[k]
        mujoco.mj_rnePostConstraint(model, data)
        moment, force = data.cfrc_int[feet, :3], data.cfrc_int[feet, 3:]
        c = data.subtree_com[model.body_rootid[feet]]
        # moment about the floor point (x, 0, 0): M_c + (c - x) x F; its y part vanishes at
        x = c[0] - (moment[1] + c[2] * force[0]) / force[2]
        out[k] = force[0], force[2], x if force[2] > 0 else np.nan
    return out


def variant(tmp_path, name: str, edits: list[tuple[str, str]]):
    """The shipped robot file with text replacements (each must apply)."""
    text = default_robot_path().read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.xml"
    path.write_text(text)
    return load_robot(path)


# Still a plain chain, but every number the closed form reads is off its default: the feet
# away from the origin with a ballast body on them, the ankle in front of the feet's origin,
# a rotated trunk inertia (the pitch inertia is then not a diagonal entry), COMs off the axis.
MOVED = [
    ('<body name="feet" pos="0 0 0">', '<body name="feet" pos="0.03 0 0.01">'),
    (
        '<body name="shanks" pos="0 0 0.05">',
        '<body name="ballast" pos="-0.02 0 0.01"><inertial pos="0.01 0 0.005" mass="0.15" '
        'diaginertia="1e-4 1e-4 1e-4"/></body>\n<body name="shanks" pos="0.02 0 0.05">',
    ),
    ('pos="0 0 0.141" mass="0.42"', 'pos="-0.008 0 0.141" mass="0.42"'),
    (
        '<inertial pos="0.010 0 0.0617" mass="0.69" diaginertia="0.00461 0.00296 0.00228"/>',
        '<inertial pos="0.010 0 0.0617" mass="0.69" diaginertia="0.00461 0.00296 0.00228" '
        'quat="0.96 0.1 0.2 0.15"/>',
    ),
]
# Not a plain chain (a head welded to the trunk): the sample-by-sample MuJoCo path.
HEAD = [
    (
        '<geom name="pelvis"',
        '<body name="head" pos="0 0 0.2"><inertial pos="0.005 0 0.02" mass="0.03" '
        'diaginertia="1e-4 1e-4 1e-4"/></body>\n<geom name="pelvis"',
    )
]

DISTURBED = {
    "disturbances.pushes": [
        {"body": "trunk", "force_N": [1.0, -0.5], "start_s": 0.3, "duration_s": 0.1},
        {"body": "feet", "force_N": [1.5, 3.0], "start_s": 0.2, "duration_s": 0.4},
        {"body": "thighs", "force_N": [-0.5, 0.3], "start_s": 0.5, "duration_s": 0.05},
    ],
    "disturbances.floor_accel": [[0.45, 0.1, 0.3], [0.5, 0.1, -0.2]],
    "disturbances.sensor_noise_deg": [0.1, 0.1, 0.1],  # the log gets the true state too
}


@pytest.mark.parametrize(
    ("robot_edits", "updates"),
    [
        ([], {}),
        ([], DISTURBED),
        (MOVED, {}),
        (MOVED, DISTURBED),
        (HEAD, DISTURBED),
    ],
    ids=["default", "disturbed", "moved", "moved-disturbed", "not-a-chain"],
)
def test_closed_form_reaction_is_mujocos_inverse_dynamics(tmp_path, robot_edits, updates):
    robot = variant(tmp_path, "robot", robot_edits) if robot_edits else load_robot()
    p = load_params().with_updates(
        {"simulation.duration_s": 1.0, "initial.q_rad": [-0.01, 0.0, 0.0], **updates}
    )
    traj = simulate(p, robot)
    assert traj.log.shape[0] == 1001 and traj.stop == "completed"  # a real 1 s sway
    q, qd = traj.true_state()
    assert np.ptp(q[:, 0]) > 1e-3 and np.abs(np.gradient(qd, axis=0)).max() > 1e-4  # it moves
    got = fixed_feet_reaction(traj, robot, p)
    want = mujoco_reaction(traj, robot, p)
    assert np.all(want[:, 1] > 0)  # the floor pushes throughout: every CoP is defined
    weight = robot.model.body_mass.sum() * 9.81
    # Round-off: sums of ~1e2 N terms (the qdd of noisy true motion is large) agree to ~1e-12.
    np.testing.assert_allclose(got[:, :2], want[:, :2], rtol=0, atol=1e-10 * weight)
    np.testing.assert_allclose(got[:, 2], want[:, 2], rtol=0, atol=1e-12)  # [m]
