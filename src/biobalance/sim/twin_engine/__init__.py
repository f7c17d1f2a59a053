"""The compiled actuator twin: contact, servos, springs and the controller in one numba function.

The loop :func:`biobalance.sim.loop.run_python` runs over a
:class:`~biobalance.sim.twin.ServoTwinPlant`, with MuJoCo's C ``mj_step`` (and ``mj_forward``
for the contact columns) called on the plant's own ``MjData``, as :mod:`biobalance.sim.compiled`
does for fixed feet. Every stage is the Python twin's, written again with the same operations
in the same order so that the bytes agree (tests/test_twin_engine.py):

- controller output -> pulses, one small function per realisation
  (:data:`~biobalance.hardware.pipeline.REALISATIONS`): :func:`_torque_pulses` (the paper's
  Fig. 5, ``pipeline.servo_pulses``), :func:`_equilibrium_pulses`
  (``pipeline.equilibrium_pulses``); then the protocol's pulse grid
  (``boards.pulse_resolution``);
- the servos (``servo_robot.EmulatedRobot.advance``): latch at the update rate, dead band,
  speed limit;
- the springs (``EmulatedRobot.tensions``: Fig. 6 with its slack zone, saturated at the stall
  force), joint torques (``pipeline.joint_torques``), joint friction;
- sensor bias, noise (drawn beforehand from the same generator, in the same order) and delay;
  pushes and floor motion (evaluated beforehand per sample);
- with ``sensing`` (``ServoTwinPlant.digitise``): each reading rounded to its
  potentiometer's counts (ties to even, as ``np.round``) and back to radians, and the
  velocity from :class:`~biobalance.hardware.sensors.VelocityFilter`'s recursion, whose
  coefficient ``exp(-T / tau)`` is computed once outside the kernel by the same expression
  (so libm's ``exp`` gives it, not LLVM's); the filter's state comes from the plant's filter
  and goes back to it after the run;
- the contact columns (``MujocoPlant.measure``: foot forces, centre of pressure, contact
  flags, foot pose) and the cable's tension;
- the springs' torque averaged over the period's plant steps (``tau_mean_*``,
  ``EmulatedRobot.springs_mean_N_m``), the last row's period included.

Where the time goes (a 20 s trial with contact, benchmarks/bench_twin.py): MuJoCo, almost
all of it. Each sample needs the contact columns' ``mj_forward`` at the sample instant and two
0.5 ms plant steps; the first of those starts from the state that ``mj_forward`` has just
processed, so it runs ``mj_forwardSkip`` past the position and velocity stages and then the
integrator alone (``_FINISH``): the same numbers as ``mj_step`` for about a third less
of a step. The kernel's own arithmetic (controller, pipeline, servos, springs, the row) is a
few per cent; writing ``trajectory.csv`` is the CLI's next largest share.

The servo state lives in the :class:`~biobalance.sim.servo_robot.EmulatedRobot`'s own arrays,
which the kernel updates in place, so after a run the plant is where the Python loop leaves it.

The kernel is cached (numba ``cache=True``): MuJoCo's functions are external symbols of the
loaded libmujoco, not addresses.

The feet's forces come from MuJoCo's contact sensors (``mjSENS_CONTACT``, added to the model
by :func:`~biobalance.sim.mujoco_plant.build_model`), read from ``mjData.sensordata`` by the
same numba function the Python plant uses (:func:`~biobalance.sim.mujoco_plant.foot_forces`):
the kernel reads no MuJoCo struct by offset, only the bindings' arrays. What it cannot prove,
that the installed MuJoCo behaves as the tested one,
:func:`biobalance.sim.loop.compiled_engine_problem` checks at start-up.

Modules: :mod:`~biobalance.sim.twin_engine.symbols` (MuJoCo's C functions and the servo
table's columns), :mod:`~biobalance.sim.twin_engine.stages` (the pulses, the springs, the
contact columns: small numba functions), :mod:`~biobalance.sim.twin_engine.kernel` (the
loop) and :mod:`~biobalance.sim.twin_engine.driver` (:func:`can_run`,
:func:`run_twin_compiled`, the tables and the contact sensors' addresses). Every name in ``__all__``
is importable from ``biobalance.sim.twin_engine`` itself.
"""

from __future__ import annotations

from biobalance.sim.twin_engine.driver import can_run, run_twin_compiled

__all__ = ["can_run", "run_twin_compiled"]
