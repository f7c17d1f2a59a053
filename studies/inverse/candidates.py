"""The inverse search's candidate robots: the unknowns varied and how a variant is made.

The paper gives no masses, centres of mass or inertias (they came from its CAD model [paper
2.1.1]). The candidates vary the link masses and the trunk's inertia
(:data:`SCALE_RANGES`, as the batch engine's ``mass_scale.<link>`` / ``inertia_scale.<link>``),
and the trunk's centre of mass (:data:`TRUNK_COM_HEIGHT_SCALES` x :data:`TRUNK_COM_X_M`, a
copy of the robot file each: :func:`robot_variant`), kept within :data:`PLAUSIBLE_MASS_KG`;
every candidate runs with the paper's own gains [paper App. A].
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from biobalance.config.errors import InputError
from biobalance.config.robot import Robot, load_robot
from biobalance.sim.mujoco_plant import link_bodies

__all__ = [
    "LINKS",
    "PLAUSIBLE_MASS_KG",
    "SCALE_RANGES",
    "TRUNK_COM_HEIGHT_SCALES",
    "TRUNK_COM_X_M",
    "robot_variant",
]


LINKS = ("shanks", "thighs", "trunk")
# [estimate] 20 hobby servos of 37-60 g (Futaba S3003 37 g to a metal-gear standard servo
# ~60 g: 0.74-1.2 kg) plus springs, wires and an aluminium frame of 0.3-1.4 kg: the moving
# mass (everything above the feet) lies between 1.0 and 2.6 kg.
PLAUSIBLE_MASS_KG = (1.0, 2.6)
# [estimate] Each link's mass from half to twice the default robot's estimate (robot.xml's
# header), the trunk's inertia (beyond its mass's share) from half to three times: wide enough
# to span the servo and frame range above, narrow enough to stay a humanoid of this size.
SCALE_RANGES = {
    "mass_scale.shanks": (0.5, 2.0),
    "mass_scale.thighs": (0.5, 2.0),
    "mass_scale.trunk": (0.5, 2.0),
    "inertia_scale.trunk": (0.5, 3.0),
}
# [estimate] The trunk's COM height above the hip axis as a multiple of the default's 0.0617 m
# (a trunk whose hip servos sit lower or whose spine carries more), and its forward offset
# [m] (the default's 0.010 m, none, twice): the asymmetry the paper names [paper 5].
TRUNK_COM_HEIGHT_SCALES = (0.5, 1.0, 2.0)
TRUNK_COM_X_M = (0.0, 0.01, 0.02)


def robot_variant(robot: Robot, com_height_scale: float, com_x_m: float, folder: Path) -> Robot:
    """A copy of the robot file with the trunk's centre of mass moved, compiled.

    Parameters
    ----------
    robot : Robot
        An MJCF robot whose hip joint's body has an ``<inertial pos="x y z">``.
    com_height_scale : float
        The trunk COM's height above the hip axis, times the file's.
    com_x_m : float
        The trunk COM's forward offset [m].
    folder : Path
        Where the copy is written.

    Returns
    -------
    Robot

    Raises
    ------
    InputError
        For a robot file that is not MJCF or whose trunk has no ``<inertial pos>``.
    """
    try:
        tree = ET.parse(robot.path)
    except ET.ParseError as exc:
        raise InputError(f"{robot.path}: the inverse search needs an MJCF file ({exc})") from None
    trunk = next((b for b in tree.iter("body") if b.find("joint[@name='hip']") is not None), None)
    inertial = trunk.find("inertial") if trunk is not None else None
    if inertial is None or "pos" not in inertial.attrib:
        raise InputError(f"{robot.path}: the hip joint's body has no <inertial pos=...>")
    _x, y, z = (float(v) for v in inertial.attrib["pos"].split())
    inertial.set("pos", f"{com_x_m:.6g} {y:.6g} {z * com_height_scale:.6g}")
    path = folder / f"robot_com_z{com_height_scale:g}_x{com_x_m:g}.xml"
    tree.write(path)
    return load_robot(path)


def _moving_mass(robot: Robot, scales: dict[str, float]) -> float:
    """The mass above the feet [kg] once the candidate's ``mass_scale.<link>`` apply."""
    bodies = link_bodies(robot.model)  # the bodies the ankle, knee and hip move
    mass = robot.model.body_mass
    return float(
        sum(mass[b] * scales[f"mass_scale.{n}"] for b, n in zip(bodies, LINKS, strict=True))
    )
