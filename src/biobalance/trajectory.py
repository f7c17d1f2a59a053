"""A run's log: the result type every engine, the hardware loop and the files share.

One row per controller sample (SI units). The first columns are always :data:`COLUMNS`, the
controller's view of the sample, in the order the paper's Fig. 4 computes them, then the
torque the plant applied over the sample; plants and disturbances may append more (foot
forces, cable tension, servo pulses, pushes). Row k, t_k = k T, means exactly:

- ``t``, ``q_<joint>``, ``qd_<joint>``: the sample time and the angles and velocities the
  controller was given at t_k (after any sensor model; the true ones are ``q_true_*``);
- ``gain_<joint>`` ... ``force_active_<muscle>``, ``tau_<joint>``: what
  :func:`~biobalance.control.controller.controller_step` computed at t_k from them: values at
  the sample instant (snapshots). ``tau_<joint>`` = R^T (F_pass + F_act) of the muscle model
  at t_k. What the plant then does with it depends on the plant: sampled muscles hold it
  for the period; continuous muscles (the default) hold s_f and MuJoCo evaluates Eqs. 2-3
  again at every plant step, so the torque moves during the period; the actuator twin
  turns it (or s_f) into servo pulses and the springs deliver their own torque
  (``tau_springs_<joint>``, also at t_k);
- ``tau_mean_<joint>`` [N m]: the mean, over the plant steps from t_k to t_k + T, of the
  torque the actuators applied to the joint, each step's value taken at the state the step
  starts from (MuJoCo's ``qfrc_actuator``, and ``qfrc_applied`` where the plant applies a
  held torque): the muscles' R^T F (continuous), the held ``tau`` (sampled: equal to it),
  the springs' torque without the joint friction (actuator twin). The run integrates one
  period past its last row, so the last row has its mean too. On the robot
  (``hardware.runner``) the commanded torque is held for the period, so the column equals
  ``tau_<joint>``; what the springs deliver there is not measured.

This module is
a leaf of the package (it imports only numpy, numba and the joint and muscle names), so that
simulators, the hardware runner, analysis and the files can all use it without importing one
another (python-control keeps its result types apart from its simulators the same way).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from biobalance.config.params import JOINTS, MUSCLES

if TYPE_CHECKING:
    from biobalance.control.controller import Signals

__all__ = [
    "COLUMNS",
    "COMPLETED",
    "DIVERGED",
    "FELL",
    "RUNNING",
    "SLICES",
    "STOP_NAMES",
    "Trajectory",
    "log_row",
    "stop_code",
]

COLUMNS: tuple[str, ...] = (
    "t",
    *(f"q_{j}" for j in JOINTS),
    *(f"qd_{j}" for j in JOINTS),
    *(f"gain_{j}" for j in JOINTS),
    *(f"u_{j}" for j in JOINTS),
    *(f"stretch_cmd_{m}" for m in MUSCLES),
    *(f"stretch_filt_{m}" for m in MUSCLES),
    *(f"force_passive_{m}" for m in MUSCLES),
    *(f"force_active_{m}" for m in MUSCLES),
    *(f"tau_{j}" for j in JOINTS),
    *(f"tau_mean_{j}" for j in JOINTS),
)
# Column slices, so code reads log["q"] rather than magic numbers.
_SPANS = {
    "t": 1,
    "q": 3,
    "qd": 3,
    "gain": 3,
    "u": 3,
    "stretch_cmd": 6,
    "stretch_filt": 6,
    "force_passive": 6,
    "force_active": 6,
    "tau": 3,
    "tau_mean": 3,  # log_row: the held tau; simulators: the period's mean (docstring)
}
SLICES: dict[str, slice] = {}
_start = 0
for _name, _n in _SPANS.items():
    SLICES[_name] = slice(_start, _start + _n)
    _start += _n
assert _start == len(COLUMNS)

# Stop codes of a run.
RUNNING, COMPLETED, FELL, DIVERGED = 0, 1, 2, 3
STOP_NAMES = {COMPLETED: "completed", FELL: "fell", DIVERGED: "diverged"}


@dataclass
class Trajectory:
    """A run's log: one row per controller sample, SI units.

    The first columns are always :data:`COLUMNS`; plants and disturbances may add more
    (foot forces, cable tension, servo pulses, pushes), named in ``columns``.

    Attributes
    ----------
    log : numpy.ndarray, shape (n_samples, len(columns))
        Row k is sample t = k T.
    stop : str
        Why the run ended: "completed", "fell" or "diverged" (:data:`STOP_NAMES`).
    period : float
        Controller sample period T [s].
    duration : float
        Requested duration [s] (the log is shorter if the run stopped early).
    columns : tuple of str
        The log's column names, :data:`COLUMNS` first.
    meta : dict
        What the plant knows that analysis needs (feet, sole, weight [N], ...).
    """

    log: np.ndarray  # (n_samples, len(columns))
    stop: str  # "completed", "fell" or "diverged"
    period: float  # controller sample period [s]
    duration: float  # requested duration [s]
    columns: tuple[str, ...] = COLUMNS
    meta: dict = field(default_factory=dict)  # what the plant knows (feet, sole, weight)

    def __getitem__(self, name: str) -> np.ndarray:
        """A column, or a group of columns (:data:`SLICES`, e.g. ``traj["q"]``, (n, 3))."""
        if name in SLICES:
            return self.log[:, SLICES[name]]
        return self.log[:, self.columns.index(name)]

    def has(self, name: str) -> bool:
        """Whether the log has a column.

        Parameters
        ----------
        name : str
            A column name, e.g. ``"suspension_tension_N"``.

        Returns
        -------
        bool
        """
        return name in self.columns

    def true_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's own motion.

        ``q``, ``qd`` are what the controller measured; when sensor errors or a delay made
        them differ, the log also has the true ones (``q_true_*``, ``qd_true_*``).

        Returns
        -------
        q : numpy.ndarray, shape (n, 3)
            True joint angles [rad].
        qd : numpy.ndarray, shape (n, 3)
            True joint velocities [rad/s].
        """
        if self.has("q_true_ankle"):
            return (
                np.column_stack([self[f"q_true_{j}"] for j in JOINTS]),
                np.column_stack([self[f"qd_true_{j}"] for j in JOINTS]),
            )
        return self["q"], self["qd"]

    @property
    def t(self) -> np.ndarray:
        """Sample times [s], shape (n,)."""
        return self.log[:, 0]


@njit(cache=True, nogil=True, inline="always")
def log_row(row: np.ndarray, t: float, q: np.ndarray, qd: np.ndarray, sig: Signals) -> None:
    """Fill one row's :data:`COLUMNS` from a sample.

    The one definition of the row layout, used by the simulators and the hardware runner.
    ``tau_mean_*`` gets ``tau``, the mean of a torque held over the period (the robot's
    commands, sampled muscles); a simulator overwrites it with the mean of what its plant
    applied once it has integrated the period (:meth:`biobalance.sim.plant.Plant.advance`).

    Parameters
    ----------
    row : numpy.ndarray, shape (>= len(COLUMNS),)
        The log row; its first ``len(COLUMNS)`` entries are written.
    t : float
        Sample time [s].
    q : numpy.ndarray, shape (3,)
        Measured joint angles [rad].
    qd : numpy.ndarray, shape (3,)
        Measured joint velocities [rad/s].
    sig : Signals
        The sample's signals (:func:`~biobalance.control.controller.controller_step`).
    """
    # Element by element: no temporary views in the compiled loops, which inline this.
    row[0] = t
    for j in range(3):
        row[1 + j] = q[j]
        row[4 + j] = qd[j]
        row[7 + j] = sig.gain[j]
        row[10 + j] = sig.u[j]
        row[37 + j] = sig.tau[j]
        row[40 + j] = sig.tau[j]
    for i in range(6):
        row[13 + i] = sig.stretch_cmd[i]
        row[19 + i] = sig.stretch_filt[i]
        row[25 + i] = sig.force_passive[i]
        row[31 + i] = sig.force_active[i]


@njit(cache=True)
def stop_code(q: np.ndarray, qd: np.ndarray, fall_rad: float) -> int:
    """Whether a run must stop at this state.

    Parameters
    ----------
    q : numpy.ndarray, shape (3,)
        Joint angles [rad].
    qd : numpy.ndarray, shape (3,)
        Joint velocities [rad/s].
    fall_rad : float
        The fall angle [rad] (``simulation.fall_angle_deg``).

    Returns
    -------
    int
        :data:`DIVERGED` if a state is not finite, :data:`FELL` if a joint is past
        ``fall_rad``, else :data:`RUNNING`.
    """
    for j in range(q.shape[0]):
        if not (np.isfinite(q[j]) and np.isfinite(qd[j])):
            return DIVERGED
    for j in range(q.shape[0]):
        if abs(q[j]) > fall_rad:
            return FELL
    return RUNNING
