"""One place that turns parameters into a plant, and says which engine runs it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.sim.mujoco_plant import MujocoPlant
from biobalance.sim.plant import Plant

if TYPE_CHECKING:
    from biobalance.hardware.config import HardwareConfig
    from biobalance.sim.twin import ServoOptions

__all__ = ["build_plant", "resolve_engine"]


def build_plant(
    p: Params,
    robot: Robot,
    hardware: HardwareConfig | None = None,
    servo_options: ServoOptions | None = None,
) -> Plant:
    """The plant the parameters ask for.

    Parameters
    ----------
    p : Params
        ``plant.feet`` (fixed or contact), ``suspension``, ``simulation.muscles``.
    robot : Robot
        The robot file (MJCF or URDF).
    hardware : HardwareConfig, optional
        Given, the joint torques come from the actuator twin (servos and springs,
        :mod:`biobalance.sim.twin`) instead of the muscle model.
    servo_options : ServoOptions, optional
        Which of the twin's imperfections are on (default: all).

    Returns
    -------
    Plant
        A :class:`~biobalance.sim.mujoco_plant.MujocoPlant`, or with ``hardware`` a
        :class:`~biobalance.sim.twin.ServoTwinPlant`; not yet reset.
    """
    if hardware is not None:
        from biobalance.sim.twin import ServoTwinPlant

        return ServoTwinPlant.build(robot, p, hardware, servo_options)
    return MujocoPlant.build(robot, p)


def resolve_engine(plant: Plant, engine: str = "auto") -> str:
    """The engine that runs this case: ``auto`` resolved, the one rule for every caller.

    Parameters
    ----------
    plant : Plant
        The plant to run.
    engine : {"auto", "compiled", "python"}
        What was asked for.

    Returns
    -------
    str
        ``"compiled"`` where the plant's :attr:`~biobalance.sim.plant.Plant.compiled` allows
        it (the muscle plant with any feet and disturbances, and the actuator twin ready to
        run from the controller's pulses) and ``engine`` is ``auto`` or ``compiled``; else
        ``"python"``.

    Raises
    ------
    InputError
        ``compiled`` asked for a case it cannot run.
    ValueError
        An unknown engine.
    """
    if engine not in ("auto", "compiled", "python"):
        raise ValueError(f"unknown engine {engine!r}")
    if engine == "python":
        return engine
    able = plant.compiled
    if engine == "compiled" and not able:
        from biobalance.config.errors import InputError

        raise InputError(
            "the compiled engine runs the muscle plant and the actuator twin driven by the "
            "controller; use --engine python (or auto)"
        )
    return "compiled" if able else "python"
