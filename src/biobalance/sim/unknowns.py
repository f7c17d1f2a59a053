"""The robot's unknowns: what the physical robot may have other than its files say.

``mass_scale.<body>``, ``inertia_scale.<body>`` and ``com_scale.<body>`` scale a body of the
MuJoCo model (:func:`scale_bodies`); ``spring_scale``, ``servo_speed_scale`` and
``slack_error_deg`` make the hardware the actuator twin's robot really has
(:func:`physical_hardware`), while its pipeline keeps the file's. Trials
(:mod:`biobalance.experiments.trials`) and the Gymnasium environments' per-episode
randomisation (:mod:`biobalance.envs.stand`) use them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from biobalance.config.errors import InputError
from biobalance.sim.mujoco_plant import link_bodies

if TYPE_CHECKING:
    import mujoco

    from biobalance.hardware.config import HardwareConfig

__all__ = [
    "BODY_SCALES",
    "HARDWARE_SCALES",
    "MODEL_BODIES",
    "SLACK_KEY",
    "physical_hardware",
    "scale_bodies",
]

BODY_SCALES = ("mass_scale", "inertia_scale", "com_scale")
MODEL_BODIES = ("feet", "shanks", "thighs", "trunk")  # the robot's four bodies (robot.xml)
HARDWARE_SCALES = ("spring_scale", "servo_speed_scale")
SLACK_KEY = "slack_error_deg"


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
    import mujoco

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


def physical_hardware(
    belief: HardwareConfig,
    spring_scale: float = 1.0,
    servo_speed_scale: float = 1.0,
    slack_error_deg: Mapping[str, float] | Sequence[float] = (),
) -> HardwareConfig:
    """The hardware the robot really has, where it differs from the file the pipeline uses.

    Parameters
    ----------
    belief : HardwareConfig
        The hardware file (what the pipeline believes).
    spring_scale : float
        Multiplies both springs' stiffness (the soft spring closes after the same travel).
    servo_speed_scale : float
        Multiplies the servos' speed.
    slack_error_deg : mapping of str to float, or sequence of float
        Per servo (by name, or one per servo in the file's order): its real slack angle minus
        the file's [deg].

    Returns
    -------
    HardwareConfig
        The physical robot's hardware.

    Raises
    ------
    InputError
        For a servo name the file does not have, or a sequence of the wrong length.
    """
    servos = belief.servos
    if isinstance(slack_error_deg, Mapping):
        names = [s.name for s in servos]
        unknown = [n for n in slack_error_deg if n not in names]
        if unknown:
            raise InputError(
                f"unknown servo '{unknown[0]}' in {SLACK_KEY}.<servo> (the hardware file has: "
                f"{', '.join(names)})"
            )
        errors = [slack_error_deg.get(n, 0.0) for n in names]
    else:
        errors = list(slack_error_deg) or [0.0] * len(servos)
        if len(errors) != len(servos):
            raise InputError(f"{SLACK_KEY}: {len(errors)} values for {len(servos)} servos")
    servos = tuple(
        s.model_copy(update={"slack_angle_deg": s.slack_angle_deg + e}) if e else s
        for s, e in zip(servos, errors, strict=True)
    )
    spring, sm = belief.spring, belief.servo_model
    return belief.model_copy(
        update={
            "spring": spring.model_copy(
                update={
                    "soft_N_per_m": spring.soft_N_per_m * spring_scale,
                    "stiff_N_per_m": spring.stiff_N_per_m * spring_scale,
                }
            ),
            "servo_model": sm.model_copy(
                update={"speed_deg_per_s": sm.speed_deg_per_s * servo_speed_scale}
            ),
            "servos": servos,
        }
    )
