"""The compiled engine: the whole closed loop in one numba function.

The loop of :func:`biobalance.sim.loop.run_python`, for a fixed-feet
:class:`~biobalance.sim.mujoco_plant.MujocoPlant` without disturbances, with MuJoCo's C
``mj_step`` called directly on the plant's own ``MjData``: no Python per step.
It must give the same bytes as the Python loop (tests/test_engines.py).
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import binding as llvm_binding
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from biobalance.control.controller import (
    ControllerConfig,
    ControllerState,
    Signals,
    controller_step,
    initial_state,
    new_signals,
)
from biobalance.sim.mujoco_plant import MujocoPlant
from biobalance.trajectory import COMPLETED, DIVERGED, FELL, SLICES, log_row, stop_code

# MJ_STEP and void_pointer are shared with sim.twin_engine (both kernels call MuJoCo), not API.
__all__ = ["mujoco_library", "run_compiled"]


def mujoco_library() -> ctypes.CDLL:
    """The libmujoco the Python bindings already loaded (same file, so the same instance).

    Returns
    -------
    ctypes.CDLL
        The shared library.
    """
    folder = Path(mujoco.__file__).parent
    patterns = {"linux": "libmujoco.so*", "darwin": "libmujoco*.dylib", "win32": "mujoco*.dll"}
    for candidate in sorted(folder.glob(patterns.get(sys.platform, "libmujoco*"))):
        return ctypes.CDLL(str(candidate))
    raise RuntimeError(f"no MuJoCo shared library found in {folder}")


# MuJoCo's C functions as external symbols, resolved when the machine code is loaded (not a
# ctypes address baked into it, which changes per process): so the kernels that call them can
# be cached on disk, and a new process (every `biobalance simulate`) does not recompile them.
llvm_binding.load_library_permanently(mujoco_library()._name)
MJ_STEP = types.ExternalFunction("mj_step", types.void(types.voidptr, types.voidptr))
_MEAN = SLICES["tau_mean"].start  # the row's tau_mean_* columns


@intrinsic
def void_pointer(typingctx, address):
    """An integer address as a ``void*`` (for MuJoCo's functions and ``numba.carray``)."""
    sig = types.voidptr(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


@njit(cache=True)
def _loop(
    model_ptr: int,
    data_ptr: int,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qfrc_applied: np.ndarray,
    qfrc_actuator: np.ndarray,
    ctrl: np.ndarray,
    qpos_index: np.ndarray,
    dof_index: np.ndarray,
    ctrl_index: np.ndarray,
    substeps: int,
    cfg: ControllerConfig,
    state: ControllerState,
    sig: Signals,
    log: np.ndarray,
    fall_rad: float,
) -> tuple[int, int]:
    q = np.empty(3)
    qd = np.empty(3)
    total = np.empty(3)  # the applied torque summed over the period's steps
    for k in range(log.shape[0]):
        for j in range(3):
            q[j] = qpos[qpos_index[j]]
            qd[j] = qvel[dof_index[j]]
        code = stop_code(q, qd, fall_rad)
        if code == DIVERGED:
            return k, code
        controller_step(cfg, state, q, qd, sig)
        log_row(log[k], k * cfg.period, q, qd, sig)
        # Hold the output (see MujocoPlant.apply): s_f for continuous muscles,
        # the torque for sampled ones.
        if ctrl_index.size > 0:
            for i in range(ctrl_index.size):
                ctrl[ctrl_index[i]] = sig.stretch_filt[i]
        else:
            for j in range(3):
                qfrc_applied[dof_index[j]] = sig.tau[j]
        # Plant.advance: every row's period (the last one's too) and its mean torque
        for j in range(3):
            total[j] = 0.0
        for _ in range(substeps):
            MJ_STEP(void_pointer(model_ptr), void_pointer(data_ptr))
            for j in range(3):
                total[j] += qfrc_actuator[dof_index[j]] + qfrc_applied[dof_index[j]]
        for j in range(3):
            log[k, _MEAN + j] = total[j] / substeps
        if code == FELL:
            return k + 1, code
    return log.shape[0], COMPLETED


def run_compiled(
    plant: MujocoPlant, cfg: ControllerConfig, log: np.ndarray, fall_rad: float
) -> tuple[int, int]:
    """The closed loop in one compiled function, on the plant's own ``MjData``.

    Parameters
    ----------
    plant : MujocoPlant
        Feet fixed, nothing extra logged (:func:`~biobalance.sim.factory.can_compile`),
        reset to the initial state already.
    cfg : ControllerConfig
        From :func:`~biobalance.control.controller.configure`.
    log : numpy.ndarray, shape (n_samples, len(COLUMNS))
        Filled row by row (:func:`~biobalance.trajectory.log_row`).
    fall_rad : float
        Fall angle [rad].

    Returns
    -------
    tuple of int
        The rows filled and the stop code, as :func:`~biobalance.sim.loop.run_python`
        returns them (the same bytes, tests/test_engines.py).
    """
    m, d = plant.model, plant.data
    # qpos/qvel/qfrc_applied/ctrl are views of MjData's own memory, so the kernel's writes
    # are what mj_step reads.
    return _loop(
        m._address,
        d._address,
        d.qpos,
        d.qvel,
        d.qfrc_applied,
        d.qfrc_actuator,
        d.ctrl,
        plant.qpos_index,
        plant.dof_index,
        plant.ctrl_index,
        plant.substeps,
        cfg,
        initial_state(),
        new_signals(),
        log,
        fall_rad,
    )
