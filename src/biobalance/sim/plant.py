"""The plant interface: what a closed loop needs from the thing it controls.

A plant is the robot's physics at the controller's sample rate. The loop (``sim.loop``) senses
it, runs one controller sample (paper Fig. 4), applies the result, pushes it (disturbances) and
advances it by one sample period, holding the controller's output (zero-order hold, paper 3.1).
Every plant in the package derives from :class:`Plant`:
:class:`~biobalance.sim.mujoco_plant.MujocoPlant` (feet fixed or on the floor, optional rig
cable) and :class:`~biobalance.sim.twin.ServoTwinPlant` (servos and springs). Every member is
explicit (a plant without a sensor model inherits :meth:`Plant.digitise`, which passes the
joints through), so the loop calls each of them on every plant and never asks what a plant
can do; each plant fills every column of the log, the mean applied torque included. The hardware
loop has the same shape, with the robot itself behind a serial line. dm_control separates
``Physics`` from ``Task`` the same way: a run is ``simulate(params, plant)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import mujoco

    from biobalance.control.controller import Signals

__all__ = ["CONTINUOUS_MUSCLES", "SAMPLED_MUSCLES", "SERVOS", "CompiledStage", "Plant"]

# The compiled loop's actuator stages (sim.compiled): the twin's servos and springs, MuJoCo's
# muscle actuators driven by s_f, or the muscles' torque held on the joints.
SERVOS, CONTINUOUS_MUSCLES, SAMPLED_MUSCLES = 0, 1, 2


@dataclass(frozen=True)
class CompiledStage:
    """What the compiled engine (:mod:`biobalance.sim.compiled`) runs of a plant.

    Attributes
    ----------
    physics : MujocoPlant
        The MuJoCo plant whose ``MjData`` the loop steps (the plant itself, or the twin's
        robot).
    actuator : int
        :data:`SERVOS`, :data:`CONTINUOUS_MUSCLES` or :data:`SAMPLED_MUSCLES`.
    servos : ServoStage, optional
        The servo stage's arrays, the plant's own, advanced in place (the twin's); None for
        the muscles.
    finish : callable, optional
        Called with the number of rows the loop filled: what the plant keeps of a run beyond
        its arrays (the twin's command count and shaper); None where it keeps nothing more.
    """

    physics: Any
    actuator: int
    servos: Any = None
    finish: Callable[[int], None] | None = None


@runtime_checkable
class Plant(Protocol):
    """The robot's physics at the controller's rate (SI units; joints ankle, knee, hip).

    Attributes
    ----------
    model : mujoco.MjModel
        The model the plant integrates (disturbances use its bodies).
    data : mujoco.MjData
        Its state (a viewer draws it).
    extra_columns : tuple of str
        Names of the quantities :meth:`measure` logs after :data:`~biobalance.trajectory.COLUMNS`
        (foot forces, cable tension, servo pulses); empty when there are none.
    meta : dict
        What analysis needs to know about the plant (feet, sole, weight [N], ...).
    sensing : bool
        The plant models its sensors (:meth:`digitise` changes the readings): the loop then
        logs the true joints beside the sensed ones. False unless a plant says otherwise.
    compiled : bool
        The compiled engine runs the plant as it is now (:meth:`compiled_stage`). False unless
        a plant says otherwise: the Python loop runs every plant.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    extra_columns: tuple[str, ...]
    meta: dict[str, Any]
    sensing: bool = False

    @property
    def compiled(self) -> bool:
        """The compiled engine runs the plant as it is now (by default: no)."""
        return False

    def compiled_stage(self) -> CompiledStage:
        """The plant's stages for the compiled engine, on its own arrays, after :meth:`reset`.

        Returns
        -------
        CompiledStage

        Raises
        ------
        TypeError
            By default, and wherever :attr:`compiled` is False: the Python loop runs it.
        """
        raise TypeError(f"{type(self).__name__} has no compiled stage: the Python loop runs it")

    def scale_bodies(self, scales: Mapping[str, float]) -> float:
        """Scale the robot's bodies in the model, before the first :meth:`reset` (the contact
        feet settle on the scaled robot); ``meta["weight_N"]`` follows.

        Parameters
        ----------
        scales : mapping of str to float
            ``mass_scale.<body>``, ``inertia_scale.<body>``, ``com_scale.<body>``
            (:func:`~biobalance.sim.mujoco_plant.scale_bodies`).

        Returns
        -------
        float
            The robot's weight after scaling [N].
        """
        raise NotImplementedError

    def reset(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Start a run at a state.

        Parameters
        ----------
        q : numpy.ndarray, shape (3,)
            Joint angles [rad].
        qd : numpy.ndarray, shape (3,)
            Joint velocities [rad/s].
        """

    def sense(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's joints now.

        Returns
        -------
        q : numpy.ndarray, shape (3,)
            True joint angles [rad] (a copy).
        qd : numpy.ndarray, shape (3,)
            True joint velocities [rad/s] (a copy).
        """

    def digitise(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the controller reads from the joints (after sensor errors): by default the
        joints themselves.

        Parameters
        ----------
        q : numpy.ndarray, shape (3,)
            Joint angles [rad].
        qd : numpy.ndarray, shape (3,)
            Joint velocities [rad/s].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            The readings [rad], [rad/s]; a plant that models its sensors (``sensing``)
            overrides this.
        """
        return q, qd

    def apply(self, sig: Signals) -> None:
        """Take one controller sample's output; it is held until the next :meth:`apply`.

        Parameters
        ----------
        sig : Signals
            The sample's signals; ``sig.tau`` [N m] the joint torques, ``sig.stretch_filt``
            [m] the filtered stretch commands.
        """

    def push(self, xfrc: np.ndarray) -> None:
        """Apply external forces for this sample.

        Parameters
        ----------
        xfrc : numpy.ndarray, shape (nbody, 6)
            Force [N] and torque [N m] on each body's centre of mass, world frame.
        """

    def advance(self, tau_mean: np.ndarray) -> None:
        """Integrate one controller period with the held output.

        Parameters
        ----------
        tau_mean : numpy.ndarray, shape (3,)
            Receives the torque the actuators applied to each joint [N m], averaged over the
            period's plant steps (the log's ``tau_mean_*``).
        """

    def measure(self, out: np.ndarray) -> None:
        """Write the :attr:`extra_columns` quantities of this instant.

        Parameters
        ----------
        out : numpy.ndarray, shape (len(extra_columns),)
            Receives them, in the order of :attr:`extra_columns`.
        """
