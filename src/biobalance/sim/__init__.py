"""Simulation: the plants, the disturbances and the closed loops that run the controller.

- :mod:`~biobalance.sim.plant`          the :class:`Plant` protocol a closed loop needs
- :mod:`~biobalance.sim.mujoco_plant`   the robot in MuJoCo, feet fixed or on the floor,
  muscles continuous or sampled, optionally the rig's cable
- :mod:`~biobalance.sim.twin`           the actuator twin (servos and springs, Figs. 5-6);
  :mod:`~biobalance.sim.servo_robot` is its physics, shared with the pty emulator
- :mod:`~biobalance.sim.emulator_truth` what the emulated robot really did under a
  controller, as a run log (``emulate --record-truth``)
- :mod:`~biobalance.sim.disturbances`   pushes, floor motion, sensor errors, feedback delay
- :mod:`~biobalance.sim.factory`        parameters -> plant, and which engine can run it
- :mod:`~biobalance.sim.loop`           :func:`simulate`, the Python engine
- :mod:`~biobalance.sim.compiled`       the compiled engine: the whole loop in one numba
  function around ``mj_step``, for the muscle plant and the twin
- :mod:`~biobalance.sim.batch`          many fixed-feet trials at once (``run_batch``)

The names below are imported on first use, so ``import biobalance.sim`` loads neither MuJoCo
nor numba.
"""

from __future__ import annotations

from biobalance.config.extras import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "ENGINES": "loop",
        "n_samples": "loop",
        "run_python": "loop",
        "simulate": "loop",
        "Disturbances": "disturbances",
        "EmulatorTruth": "emulator_truth",
        "MujocoPlant": "mujoco_plant",
        "build_model": "mujoco_plant",
        "Plant": "plant",
        "ServoOptions": "twin",
        "ServoTwinPlant": "twin",
        "build_plant": "factory",
        "run_batch": "batch",
        "simulate_fixed": "batch",
    },
)
