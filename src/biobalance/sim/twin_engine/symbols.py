"""What the compiled twin's kernels share: MuJoCo's C functions beyond ``mj_step``, the
first step's shortcut (:data:`_FINISH`), and the columns of the per-servo constant table
(one row per servo, built by :func:`~biobalance.sim.twin_engine.driver._table`).
"""

from __future__ import annotations

import mujoco
from numba import types

from biobalance.trajectory import SLICES

__all__: list[str] = []


# More of MuJoCo's C functions as external symbols (sim.compiled loads the library and
# declares mj_step): the kernel is cached, not recompiled per process.
_MJ_FORWARD = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))
# mj_step is mj_forward then the integrator (after checks that, with autoreset off, only
# warn). After the contact columns' mj_forward at the sample instant, the first step of the
# period starts from the same qpos and qvel, so its position and velocity stages (kinematics,
# collision, constraint rows: about half of a step) would recompute the same numbers:
# mj_forwardSkip(mjSTAGE_VEL) and the integrator alone give the same bytes for less
# (tests/test_twin_engine.py checks them against the Python twin's plain mj_step).
_MJ_FORWARD_SKIP = types.ExternalFunction(
    "mj_forwardSkip", types.void(types.voidptr, types.voidptr, types.intc, types.intc)
)
_MJ_EULER = types.ExternalFunction("mj_Euler", types.void(types.voidptr, types.voidptr))
_MJ_IMPLICIT = types.ExternalFunction("mj_implicit", types.void(types.voidptr, types.voidptr))
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)  # forward from the start: a full step
_MEAN = SLICES["tau_mean"].start  # the row's tau_mean_* columns
# The integrator the first step may finish with: 0 none (RK4 re-evaluates: plain mj_step).
_FINISH = {
    int(mujoco.mjtIntegrator.mjINT_EULER): 1,
    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): 2,
    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): 2,
}

# Columns of the per-servo constant table the kernel reads (ServoArrays, one row per servo).
_C_JOINT, _C_MUSCLE, _C_SIDE, _C_N, _C_ARM, _C_R, _C_TAUT = 0, 1, 2, 3, 4, 5, 6
_C_NEUTRAL, _C_USPD, _C_DIR, _C_MIN, _C_MAX = 7, 8, 9, 10, 11
_C_STEP, _C_ORIGIN, _C_STALL = 12, 13, 14
_NC = 15
