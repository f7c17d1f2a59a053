"""The plant: the robot's rigid bodies (and, by default, its muscles), integrated by MuJoCo.

:class:`MujocoPlant` is a :class:`~biobalance.sim.plant.Plant` (the interface every plant
has): feet fixed or on the floor with contact, optionally hung from the rig's cable.

Where the muscle model runs (``simulation.muscles``):

``"continuous"`` (default)
    The six muscles are MuJoCo actuators on fixed tendons, built here from the same
    parameters: tendon length = dl = -R theta, and each muscle's Eq. 2 and Eq. 3 become affine
    actuators ``f = -(K dl + K s_f + B dl_dot)`` clamped to ``f <= 0`` (a muscle only pulls;
    actuator force -F along a tendon whose moment is -R gives tau = R^T F). MuJoCo evaluates
    them at every integrator step and, with the ``implicitfast`` integrator, treats their
    damping implicitly. The controller's held output is the filtered stretch command s_f.
    This is the paper's simulation: in Simulink/SimMechanics the muscle model is continuous.

``"sampled"``
    The whole chain including the muscle model runs once per controller sample and the joint
    torque tau = R^T F is held (``qfrc_applied``), as it must be on the real robot. With the
    paper's muscle damping (B = K/10) the hip's damping is ~15 N m s/rad; on a light trunk its
    time constant I/B is far shorter than the 1 ms sample, and this loop is unstable whatever
    the gains (docs/model.md works the numbers).

MuJoCo settings that are simulation choices, not robot properties (step, integrator, no contact
while the feet are fixed), are set here from the parameters, so a user's robot file needs none.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import accumulate

import mujoco
import numpy as np
from numba import njit

from biobalance.config import params
from biobalance.config.errors import InputError
from biobalance.config.robot import Robot
from biobalance.control.controller import Signals
from biobalance.sim.plant import CONTINUOUS_MUSCLES, SAMPLED_MUSCLES, CompiledStage, Plant

__all__ = [
    "BODY_SCALES",
    "CONTACT_FORCE",
    "CONTACT_FOUND",
    "CONTACT_NORMAL",
    "CONTACT_POS",
    "CONTACT_RECORD",
    "CONTACT_TANGENT",
    "FOOT_JOINTS",
    "GRAVITY",
    "INTEGRATORS",
    "MODEL_BODIES",
    "PREFIX",
    "SETTLE_S",
    "MujocoPlant",
    "build_model",
    "colliding_foot_geoms",
    "foot_and_trunk_bodies",
    "foot_forces",
    "link_bodies",
    "scale_bodies",
    "sole_x",
]

#: The robot's four bodies (robot.xml), as a deviation names them
MODEL_BODIES = ("feet", "shanks", "thighs", "trunk")
#: How a deviation scales a body (:func:`scale_bodies`)
BODY_SCALES = ("mass_scale", "inertia_scale", "com_scale")

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}

# Stages that cannot matter with welded feet; disabling them only saves time. Autoreset is
# off so that a blow-up stays visible (non-finite state) instead of being silently reset.
_DISABLED = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT,
    mujoco.mjtDisableBit.mjDSBL_CONSTRAINT,
    mujoco.mjtDisableBit.mjDSBL_MIDPHASE,
    mujoco.mjtDisableBit.mjDSBL_AUTORESET,
    mujoco.mjtDisableBit.mjDSBL_WARMSTART,
    mujoco.mjtDisableBit.mjDSBL_SENSOR,
)

# With contact the solver is needed, and the sensors: the foot columns are MuJoCo's contact
# sensors (below). Only autoreset stays off.
_DISABLED_CONTACT = (mujoco.mjtDisableBit.mjDSBL_AUTORESET,)

PREFIX = "biobalance_"  # names of the tendons and actuators added here


def _add_muscles(spec: mujoco.MjSpec, p: params.Params) -> None:
    """Add the six muscles (Eqs. 2-3) as tendons with a passive and an active actuator each."""
    R = params.moment_arms(p)
    k_pass, b_pass, k_act, b_act = params.muscle_gains(p)
    for i, muscle in enumerate(params.MUSCLES):
        tendon = spec.add_tendon(name=PREFIX + muscle)
        for j, joint in enumerate(params.JOINTS):
            if R[i, j] != 0.0:
                tendon.wrap_joint(joint, -R[i, j])  # tendon length = dl = -R theta
    for kind, k, b in (("passive", k_pass, b_pass), ("active", k_act, b_act)):
        for i, muscle in enumerate(params.MUSCLES):
            act = spec.add_actuator(
                name=f"{PREFIX}{muscle}_{kind}",
                target=PREFIX + muscle,
                trntype=mujoco.mjtTrn.mjTRN_TENDON,
            )
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            gain = np.zeros(10)
            gain[0] = -k[i] if kind == "active" else 0.0  # ctrl = s_f, the active part only
            bias = np.zeros(10)
            bias[1], bias[2] = -k[i], -b[i]
            act.gainprm, act.biasprm = gain, bias
            act.forcelimited = True
            act.forcerange = [-np.inf, 0.0]  # tension F = -f >= 0: a muscle can only pull


FOOT_JOINTS = ("foot_x", "foot_z", "foot_pitch")  # planar freedom of the feet (contact)

# The foot columns come from MuJoCo's contact sensor (``<sensor><contact>``), one per colliding
# foot geom: for each contact of that geom (with anything), the contact force in the contact
# frame, the contact's position and the frame's normal and tangent, in ``MjData.sensordata``.
# It is the documented way to read contacts into an array, which the compiled engines read as
# the Python one does; nothing walks mjData's contact array by address.
# The sensor orients the frame from the sensor's geom (the foot) to the other geom and gives the
# force on the other geom (MuJoCo's convention: on geom2), so the force on the foot is minus
# normal * f[0] + tangent * f[1] + (normal x tangent) * f[2].
_CONTACT_DATA = (  # the fields asked for, in MuJoCo's order within each contact's record
    (mujoco.mjtConDataField.mjCONDATA_FOUND, 1),
    (mujoco.mjtConDataField.mjCONDATA_FORCE, 3),
    (mujoco.mjtConDataField.mjCONDATA_POS, 3),
    (mujoco.mjtConDataField.mjCONDATA_NORMAL, 3),
    (mujoco.mjtConDataField.mjCONDATA_TANGENT, 3),
)
CONTACT_RECORD = sum(n for _, n in _CONTACT_DATA)  # sensordata values per contact
# Offsets within a record, from the sizes above: the matching contacts' count, force (3),
# position (3), normal (3), tangent (3).
CONTACT_FOUND, CONTACT_FORCE, CONTACT_POS, CONTACT_NORMAL, CONTACT_TANGENT = accumulate(
    (n for _, n in _CONTACT_DATA[:-1]), initial=0
)
# Contacts reported per foot geom: MuJoCo's primitive-on-plane colliders make at most 4 (a box's
# corners), so 8 leaves room for a second partner; a mesh can make up to mjMAXCONPAIR.
_PRIMITIVE_SLOTS = 8
_PRIMITIVES = (
    mujoco.mjtGeom.mjGEOM_SPHERE,
    mujoco.mjtGeom.mjGEOM_CAPSULE,
    mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    mujoco.mjtGeom.mjGEOM_CYLINDER,
    mujoco.mjtGeom.mjGEOM_BOX,
)
GRAVITY = 9.81  # [m/s^2], as in robot.xml
SETTLE_S = 0.3  # [estimate] 60 contact time constants: the soles come to rest


def link_bodies(model: mujoco.MjModel) -> list[int]:
    """The body ids of the three moving links, shanks, thighs and trunk.

    Parameters
    ----------
    model : mujoco.MjModel
        A robot with joints ankle, knee and hip (:func:`~biobalance.config.robot.load_robot`).

    Returns
    -------
    list of int
        The bodies the ankle, knee and hip joints move, in that order.
    """
    return [int(model.jnt_bodyid[model.joint(n).id]) for n in params.JOINTS]


def foot_and_trunk_bodies(model: mujoco.MjModel) -> tuple[int, int]:
    """The body ids of the feet and the trunk, the two ends of the chain.

    Parameters
    ----------
    model : mujoco.MjModel
        A robot with joints ankle, knee and hip.

    Returns
    -------
    foot : int
        The ankle's parent body (the feet).
    trunk : int
        The hip's body (pelvis and spine).
    """
    shanks, _, trunk = link_bodies(model)
    return int(model.body_parentid[shanks]), trunk


def _free_feet(spec: mujoco.MjSpec, foot: str) -> None:
    """Let the feet slide along x and z and pitch about y (sagittal plane) on the floor."""
    body = spec.body(foot)
    for name, kind, axis in (
        ("foot_x", mujoco.mjtJoint.mjJNT_SLIDE, [1, 0, 0]),
        ("foot_z", mujoco.mjtJoint.mjJNT_SLIDE, [0, 0, 1]),
        ("foot_pitch", mujoco.mjtJoint.mjJNT_HINGE, [0, 1, 0]),
    ):
        body.add_joint(name=PREFIX + name, type=kind, axis=axis)
    if not any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms):
        spec.worldbody.add_geom(
            name=PREFIX + "floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.01]
        )


def colliding_foot_geoms(model: mujoco.MjModel) -> list[int]:
    """The feet's colliding geoms, in model order.

    Parameters
    ----------
    model : mujoco.MjModel
        A model of the robot (with or without the simulation's additions).

    Returns
    -------
    list of int
        The ids of the geoms of the feet's body that take part in collisions (``contype`` or
        ``conaffinity`` set).
    """
    foot, _ = foot_and_trunk_bodies(model)
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == foot and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def _foot_geom_name(model: mujoco.MjModel, g: int) -> str:
    """The name a foot geom has in the model; an unnamed one is given ``PREFIX + geom<id>``."""
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"{PREFIX}geom{g}"


def _add_contact_sensors(spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
    """One contact sensor per colliding foot geom of ``model`` (``spec`` compiled as it is).

    A sensor needs its geom's name: an unnamed foot geom is named here (see
    :func:`_foot_geom_name`); the ids do not change, names only label.
    """
    foot, _ = foot_and_trunk_bodies(model)
    body = spec.body(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, foot))
    mask = sum(1 << int(field) for field, _ in _CONTACT_DATA)
    for g in colliding_foot_geoms(model):
        name = _foot_geom_name(model, g)
        body.geoms[g - model.body_geomadr[foot]].name = name
        slots = _PRIMITIVE_SLOTS if model.geom_type[g] in _PRIMITIVES else mujoco.mjMAXCONPAIR
        spec.add_sensor(
            name=f"{PREFIX}contact_{name}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=name,
            intprm=[mask, 0, slots],  # fields, no reduction (every contact), contacts reported
        )


def _add_suspension(
    spec: mujoco.MjSpec, trunk: str, p: params.Params, total_mass: float, top_upright: np.ndarray
) -> None:
    """A vertical cable from a ceiling anchor 1 m above the spine top, a spring with slack.

    MuJoCo's tendon spring with a dead band [0, L0] pulls only when the cable is longer than
    L0, which is what a cable does. L0 is set so that at the upright posture it carries
    weight_fraction of the robot's weight, less the extra slack.
    """
    s = p.suspension
    spec.body(trunk).add_site(name=PREFIX + "spine_top", pos=[0, 0, s.attach_height_m])
    spec.worldbody.add_site(name=PREFIX + "ceiling", pos=top_upright + np.array([0.0, 0.0, 1.0]))
    stretch = (
        s.weight_fraction * total_mass * GRAVITY / s.stiffness_N_per_m
        if (s.stiffness_N_per_m > 0)
        else 0.0
    )
    rest = 1.0 - stretch + s.slack_m
    cable = spec.add_tendon(
        name=PREFIX + "suspension",
        stiffness=s.stiffness_N_per_m,
        damping=s.damping_N_s_per_m,
        springlength=[0.0, rest],
    )
    cable.wrap_site(PREFIX + "ceiling")
    cable.wrap_site(PREFIX + "spine_top")


def build_model(robot: Robot, p: params.Params) -> mujoco.MjModel:
    """The robot's model with the simulation's muscles, feet, suspension, step and flags.

    Parameters
    ----------
    robot : Robot
        The robot file, recompiled here with the additions.
    p : Params
        ``simulation.muscles`` ("continuous": six muscles as tendon actuators, Eqs. 2-3),
        ``plant`` (feet fixed or free on a floor, friction, contact softness), ``suspension``
        (the rig's cable), ``simulation.plant_timestep_s`` and ``integrator``.

    Returns
    -------
    mujoco.MjModel
        The model to integrate. Stages that cannot matter are disabled (contact, with fixed
        feet), and so is autoreset, always (a blow-up stays visible).
    """
    spec = mujoco.MjSpec.from_file(str(robot.path))
    foot, trunk = (
        mujoco.mj_id2name(robot.model, mujoco.mjtObj.mjOBJ_BODY, b)
        for b in foot_and_trunk_bodies(robot.model)
    )
    if p.simulation.muscles == "continuous":
        _add_muscles(spec, p)
    if p.plant.feet == "contact":
        _free_feet(spec, foot)
        _add_contact_sensors(spec, spec.compile())
    if p.suspension.enabled:
        data = mujoco.MjData(robot.model)
        mujoco.mj_kinematics(robot.model, data)
        tb = robot.model.body(trunk).id
        top = data.xpos[tb] + data.xmat[tb].reshape(3, 3) @ [0, 0, p.suspension.attach_height_m]
        _add_suspension(spec, trunk, p, float(robot.model.body_mass.sum()), top)
    model = spec.compile()
    model.opt.timestep = p.simulation.plant_timestep_s
    model.opt.integrator = INTEGRATORS[p.simulation.integrator]
    disabled = _DISABLED if p.plant.feet == "fixed" else _DISABLED_CONTACT
    for bit in disabled:
        model.opt.disableflags |= int(bit)
    if p.plant.feet == "contact":
        model.geom_friction[:, 0] = p.plant.friction
        model.geom_solref[:] = (p.plant.contact_timeconst_s, p.plant.contact_dampratio)
    return model


def _index(model: mujoco.MjModel, names: tuple[str, ...], attr: str) -> np.ndarray:
    return np.array([getattr(model, attr)[model.joint(n).id] for n in names], dtype=np.int64)


def _body_id(model: mujoco.MjModel, name: str) -> int:
    links = link_bodies(model)  # the bodies the ankle, knee and hip move
    if name == "feet":
        return int(model.body_parentid[links[0]])  # the ankle joint's parent
    if name in MODEL_BODIES:
        return links[MODEL_BODIES.index(name) - 1]
    raise InputError(f"unknown body '{name}' (one of: {', '.join(MODEL_BODIES)})")


def scale_bodies(model: mujoco.MjModel, scales: Mapping[str, float]) -> float:
    """Scale the robot's bodies in a MuJoCo model, in place.

    ``mass_scale.<body>`` multiplies the body's mass and its inertia (a body of the same
    shape, denser or lighter, as the batch engine reads it), ``inertia_scale.<body>`` its
    inertia only, ``com_scale.<body>`` its centre-of-mass offset from the body's frame
    (``body_ipos``: for the shanks, thighs and trunk, the COM height above the joint).
    The model's derived constants are recomputed (``mj_setConst``).

    Parameters
    ----------
    model : mujoco.MjModel
        The model (of a plant not yet reset: the contact feet settle on the scaled robot).
    scales : mapping of str to float
        Keys as above, body one of :data:`MODEL_BODIES`.

    Returns
    -------
    float
        The robot's weight after scaling [N].

    Raises
    ------
    InputError
        For an unknown body or kind.
    """
    for key, value in scales.items():
        kind, _, name = key.partition(".")
        b = _body_id(model, name)
        if kind == "mass_scale":
            model.body_mass[b] *= value
            model.body_inertia[b] *= value
        elif kind == "inertia_scale":
            model.body_inertia[b] *= value
        elif kind == "com_scale":
            model.body_ipos[b] *= value
        else:
            raise InputError(f"unknown body scale '{key}' (one of: {', '.join(BODY_SCALES)})")
    if scales:
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return float(model.body_mass.sum() * -model.opt.gravity[2])


@dataclass
class MujocoPlant(Plant):
    """The robot in MuJoCo, a :class:`~biobalance.sim.plant.Plant`.

    Feet fixed (the paper's assumption, Section 2.1.1) or on the floor with contact,
    optionally hung from the test rig's cable (Section 3.1); the muscles continuous (MuJoCo
    actuators, the held output is s_f) or sampled (the held output is tau). Build one with
    :meth:`build`.

    Attributes
    ----------
    model : mujoco.MjModel
        From :func:`build_model`.
    data : mujoco.MjData
        The state it integrates.
    qpos_index, dof_index : numpy.ndarray, shape (3,)
        ``qpos`` and DOF addresses of ankle, knee, hip.
    ctrl_index : numpy.ndarray, shape (6,) or (0,)
        The active muscle actuators (continuous muscles); empty when muscles are sampled.
    substeps : int
        Plant steps per controller sample.
    feet : {"fixed", "contact"}
    foot_geoms : numpy.ndarray
        The feet's colliding geoms (contact).
    foot_names : tuple of str
        Their names, as in the foot columns (contact).
    contact_sensors : numpy.ndarray of int, shape (n_foot_geoms, 2)
        Per foot geom, its contact sensor's address in ``sensordata`` and the contacts it
        reports (:data:`CONTACT_RECORD` values each; contact).
    extra_columns : tuple of str
        What :meth:`measure` logs: per foot geom ``foot_<name>_normal_N``,
        ``_tangential_N``, ``_cop_x_m``, ``_contact``, then ``foot_x_m``, ``foot_z_m``,
        ``foot_pitch_rad`` (contact); ``suspension_tension_N`` (cable).
    meta : dict
        ``foot_body``, ``trunk_body``, ``weight_N`` [N], ``feet``; with contact the sole's
        ``heel_x_m``, ``toe_x_m`` [m]; with the cable its (tendon id, stiffness, rest length).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    qpos_index: np.ndarray  # (3,) ankle, knee, hip
    dof_index: np.ndarray  # (3,)
    ctrl_index: np.ndarray  # (6,) active muscle actuators; empty when muscles are sampled
    substeps: int
    feet: str = "fixed"
    foot_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    foot_names: tuple[str, ...] = ()
    contact_sensors: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    extra_columns: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    @classmethod
    def build(cls, robot: Robot, p: params.Params) -> MujocoPlant:
        """The plant the parameters describe.

        Parameters
        ----------
        robot : Robot
            The robot file.
        p : Params
            As for :func:`build_model`; ``controller.rate_hz`` sets the substeps.

        Returns
        -------
        MujocoPlant
            Not yet reset (call :meth:`reset`).
        """
        model = build_model(robot, p)
        ctrl = (
            [model.actuator(f"{PREFIX}{m}_active").id for m in params.MUSCLES]
            if p.simulation.muscles == "continuous"
            else []
        )
        plant = cls(
            model,
            mujoco.MjData(model),
            _index(model, params.JOINTS, "jnt_qposadr"),
            _index(model, params.JOINTS, "jnt_dofadr"),
            np.array(ctrl, dtype=np.int64),
            p.substeps(),
            p.plant.feet,
        )
        plant._describe(p)
        return plant

    def _describe(self, p: params.Params) -> None:
        """Which extra quantities this plant logs, and the foot's geometry for analysis."""
        m = self.model
        foot, trunk = foot_and_trunk_bodies(m)
        self.meta = {
            "foot_body": foot,
            "trunk_body": trunk,
            "weight_N": float(m.body_mass.sum() * GRAVITY),
            "feet": self.feet,
        }
        cols: list[str] = []
        if self.feet == "contact":
            geoms = colliding_foot_geoms(m)
            self.foot_geoms = np.array(geoms, dtype=np.int64)
            names, sensors = [], []
            for g in geoms:
                name = _foot_geom_name(m, g)
                sensors.append(m.sensor(f"{PREFIX}contact_{name}").id)
                names.append(name.removeprefix(PREFIX).removeprefix("foot_"))
            self.foot_names = tuple(names)
            self.contact_sensors = np.array(
                [[m.sensor_adr[i], m.sensor_intprm[i, 2]] for i in sensors], dtype=np.int64
            ).reshape(-1, 2)
            # Load the compiled reader now: its first call in a process costs ~1 s (numba's
            # start), which must not fall inside a run (the emulator's robot serves a line
            # whose watchdog is shorter than that).
            foot_forces(np.zeros(CONTACT_RECORD), 0, 0, np.zeros(4))
            for n in names:
                cols += [
                    f"foot_{n}_normal_N",
                    f"foot_{n}_tangential_N",
                    f"foot_{n}_cop_x_m",
                    f"foot_{n}_contact",
                ]
            cols += ["foot_x_m", "foot_z_m", "foot_pitch_rad"]
            self.meta["foot_qpos"] = _index(
                m, tuple(PREFIX + j for j in FOOT_JOINTS), "jnt_qposadr"
            ).tolist()
            if geoms:  # the sole, for the lift and the centre of pressure's margin
                self.meta["heel_x_m"], self.meta["toe_x_m"] = sole_x(m)
        if p.suspension.enabled:
            cols.append("suspension_tension_N")
            t = m.tendon(PREFIX + "suspension")
            self.meta["cable"] = (
                t.id,
                float(m.tendon_stiffness[t.id]),
                float(m.tendon_lengthspring[t.id, 1]),
            )
        self.extra_columns = tuple(cols)

    @property
    def continuous_muscles(self) -> bool:
        """True when the muscles are MuJoCo actuators (``simulation.muscles = "continuous"``)."""
        return self.ctrl_index.size > 0

    @property
    def compiled(self) -> bool:
        """:attr:`~biobalance.sim.plant.Plant.compiled`: always (any feet, muscles, cable,
        disturbances)."""
        return True

    def compiled_stage(self) -> CompiledStage:
        """:meth:`~biobalance.sim.plant.Plant.compiled_stage`: its muscles, continuous or
        sampled."""
        muscles = CONTINUOUS_MUSCLES if self.continuous_muscles else SAMPLED_MUSCLES
        return CompiledStage(self, muscles)

    def scale_bodies(self, scales: Mapping[str, float]) -> float:
        """:meth:`~biobalance.sim.plant.Plant.scale_bodies`, by :func:`scale_bodies`."""
        self.meta["weight_N"] = weight = scale_bodies(self.model, scales)
        return weight

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.reset`; with contact the feet first settle
        onto the floor while the joints are held at ``q`` (:data:`SETTLE_S`)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_index] = q
        self.data.qvel[self.dof_index] = qd
        if self.feet == "contact":
            self._settle(q)
        mujoco.mj_forward(self.model, self.data)

    def _settle(self, q: np.ndarray, seconds: float = SETTLE_S) -> None:
        """Let the feet settle into the floor while the joints are held at ``q``, as the
        paper's experimenters held the robot until the controller ran (Section 3.3); the
        clock then starts at 0 with the soles at rest on the floor."""
        d = self.data
        for _ in range(round(seconds / self.model.opt.timestep)):
            d.qpos[self.qpos_index] = q
            d.qvel[self.dof_index] = 0.0
            mujoco.mj_step(self.model, d)
        d.qpos[self.qpos_index] = q
        d.qvel[:] = 0.0
        d.time = 0.0
        d.qacc_warmstart[:] = 0.0

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`~biobalance.sim.plant.Plant.sense`: copies of the joints' ``qpos``, ``qvel``."""
        return self.data.qpos[self.qpos_index].copy(), self.data.qvel[self.dof_index].copy()

    def apply(self, sig: Signals) -> None:
        """Hold one controller sample's output until the next.

        Parameters
        ----------
        sig : Signals
            ``sig.stretch_filt`` [m] drives the muscle actuators (continuous muscles);
            otherwise ``sig.tau`` [N m] is applied to the joints.
        """
        if self.continuous_muscles:
            self.data.ctrl[self.ctrl_index] = sig.stretch_filt
        else:
            self.data.qfrc_applied[self.dof_index] = sig.tau

    def push(self, xfrc: np.ndarray) -> None:
        """:meth:`~biobalance.sim.plant.Plant.push`: ``MjData.xfrc_applied``, held until the
        next push."""
        self.data.xfrc_applied[:] = xfrc

    def advance(self, tau_mean: np.ndarray | None = None) -> None:
        """Integrate one controller period (:attr:`substeps` MuJoCo steps).

        Parameters
        ----------
        tau_mean : numpy.ndarray, shape (3,), optional
            Receives the mean over the period's steps of the torque applied to each joint
            [N m]: ``qfrc_actuator + qfrc_applied`` after each step, the value that step
            applied (the muscles' R^T F at the state it started from, or the held torque of
            sampled muscles). The compiled loops sum in this order too.
        """
        m, d, dof = self.model, self.data, self.dof_index
        total = np.zeros(3)
        for _ in range(self.substeps):
            mujoco.mj_step(m, d)
            total += d.qfrc_actuator[dof] + d.qfrc_applied[dof]
        if tau_mean is not None:
            tau_mean[:] = total / self.substeps

    def measure(self, out: np.ndarray) -> None:
        """Write the foot and cable quantities of this instant.

        Parameters
        ----------
        out : numpy.ndarray, shape (len(extra_columns),)
            Receives, per foot geom, normal force [N], tangential force [N], centre of
            pressure x [m] (nan without contact) and contact (1 or 0); the feet's x, z [m] and
            pitch [rad]; the cable's tension [N] (see :attr:`extra_columns`).
        """
        m, d = self.model, self.data
        k = 0
        if self.feet == "contact":
            mujoco.mj_forward(m, d)  # contacts, their forces and the sensors at this very state
            for adr, slots in self.contact_sensors:
                foot_forces(d.sensordata, adr, slots, out[k : k + 4])
                k += 4
            # The foot body's origin in the world (x, z) and its pitch about +y.
            foot = self.meta["foot_body"]
            out[k : k + 3] = d.xpos[foot, 0], d.xpos[foot, 2], d.qpos[self.meta["foot_qpos"][2]]
            k += 3
        if "cable" in self.meta:
            tid, stiffness, rest = self.meta["cable"]
            out[k] = stiffness * max(0.0, d.ten_length[tid] - rest)
            k += 1

    def muscle_tension(self) -> np.ndarray:
        """Each muscle's tension now, as MuJoCo computes it (continuous muscles).

        Returns
        -------
        numpy.ndarray, shape (2, 6)
            Passive (row 0) and active (row 1) tension [N] of each muscle, Eqs. 2-3.
        """
        force = -self.data.actuator_force
        ids = [
            [self.model.actuator(f"{PREFIX}{m}_{k}").id for m in params.MUSCLES]
            for k in ("passive", "active")
        ]
        return np.array([force[i] for i in ids])


@njit(cache=True, nogil=True)
def foot_forces(sensordata: np.ndarray, adr: int, slots: int, out: np.ndarray) -> None:
    """One foot geom's four columns from its contact sensor's records (both engines).

    Parameters
    ----------
    sensordata : numpy.ndarray
        ``MjData.sensordata`` after ``mj_forward``.
    adr : int
        The sensor's address in it.
    slots : int
        The contacts it reports.
    out : numpy.ndarray, shape (4,)
        Receives the normal force [N] (world z, on the foot), the tangential force [N] (world
        x), the centre of pressure x [m] (sum of x_i N_i over sum of N_i; nan without load)
        and contact (1 if the normal force is positive, else 0).

    Raises
    ------
    RuntimeError
        More contacts than the sensor reports (a foot geom touching several things).
    """
    found = int(sensordata[adr + CONTACT_FOUND])
    if found > slots:
        raise RuntimeError("more contacts on a foot geom than its contact sensor reports")
    n = 0.0
    t = 0.0
    mx = 0.0
    for i in range(found):
        r = adr + i * CONTACT_RECORD
        f0 = sensordata[r + CONTACT_FORCE]
        f1 = sensordata[r + CONTACT_FORCE + 1]
        f2 = sensordata[r + CONTACT_FORCE + 2]
        n0 = sensordata[r + CONTACT_NORMAL]
        n1 = sensordata[r + CONTACT_NORMAL + 1]
        n2 = sensordata[r + CONTACT_NORMAL + 2]
        t0 = sensordata[r + CONTACT_TANGENT]
        t1 = sensordata[r + CONTACT_TANGENT + 1]
        t2 = sensordata[r + CONTACT_TANGENT + 2]
        # the frame's third axis (normal x tangent), and minus the force on the other geom
        bx = n1 * t2 - n2 * t1
        bz = n0 * t1 - n1 * t0
        wx = -(n0 * f0 + t0 * f1 + bx * f2)
        wz = -(n2 * f0 + t2 * f1 + bz * f2)
        n += wz
        t += wx
        mx += sensordata[r + CONTACT_POS] * wz
    out[0] = n
    out[1] = t
    out[2] = mx / n if n > 0 else np.nan
    out[3] = 1.0 if n > 0 else 0.0


def sole_x(model: mujoco.MjModel) -> tuple[float, float]:
    """Where the sole ends, from the foot body's colliding geoms.

    Parameters
    ----------
    model : mujoco.MjModel
        A model of the robot (with or without the simulation's additions).

    Returns
    -------
    heel_x, toe_x : float
        Heel and toe x in the foot frame [m] (a box's half length, another geom's bounding
        radius, about its centre); nan without colliding geoms.
    """
    xs = []
    for g in colliding_foot_geoms(model):
        cx = model.geom_pos[g, 0]
        box = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        half = model.geom_size[g, 0] if box else model.geom_rbound[g]
        xs += [cx - half, cx + half]
    return (float(min(xs)), float(max(xs))) if xs else (np.nan, np.nan)
