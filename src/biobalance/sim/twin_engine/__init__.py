"""The compiled actuator twin: contact, servos, springs and the controller in one numba function.

The loop :func:`biobalance.sim.loop.run_python` runs over a
:class:`~biobalance.sim.twin.ServoTwinPlant`; :func:`run_twin_compiled` runs the same
samples in one compiled function over the plant's own arrays, with MuJoCo's C ``mj_step``
(and ``mj_forward`` for the contact columns) on the plant's ``MjData``. It is a composition,
not a copy: every stage is the numba function the Python twin calls, on the same arrays.

- the potentiometers and the velocity estimate (with ``sensing``):
  :func:`~biobalance.hardware.sensors.pot_reading`,
  :func:`~biobalance.hardware.sensors.filter_velocity` (on the plant's
  :class:`~biobalance.hardware.sensors.VelocityFilter` state);
- the controller: :func:`~biobalance.control.controller.controller_step`;
- controller output -> pulses (:mod:`biobalance.hardware.pipeline.pulses`: the torque
  realisation, the paper's Fig. 5, or the equilibrium one; the start posture's pulses; the
  protocol's grid) and the runner's ramp and step limit
  (:func:`~biobalance.hardware.safety.shape_command`);
- the servos and springs (:mod:`biobalance.hardware.actuators`: latch at the update rate,
  dead band, speed limit; Fig. 6 with its slack zone, saturated at the stall force; joint
  torques), on the :class:`~biobalance.sim.servo_robot.EmulatedRobot`'s arrays, with the
  joint friction;
- sensor bias, noise (drawn beforehand from the same generator, in the same order,
  ``Disturbances.noise_draws``) and delay; pushes and floor motion (evaluated beforehand per
  sample);
- the contact columns (``MujocoPlant.measure``: foot forces, centre of pressure, contact
  flags, foot pose) and the cable's tension;
- the springs' torque averaged over the period's plant steps (``tau_mean_*``), the last
  row's period included.

tests/test_twin_engine.py checks that both loops give the same bytes, which now tests the
composition (the sample's order of stages, the disturbances, the contact columns, MuJoCo's
steps), the stages being shared.

Where the time goes (a 20 s trial with contact, benchmarks/bench_twin.py): MuJoCo, almost
all of it. Each sample needs the contact columns' ``mj_forward`` at the sample instant and two
0.5 ms plant steps; the first of those starts from the state that ``mj_forward`` has just
processed, so it runs ``mj_forwardSkip`` past the position and velocity stages and then the
integrator alone (``kernel.FINISH``): the same numbers as ``mj_step`` for about a third less
of a step.

The kernel is cached (numba ``cache=True``): MuJoCo's functions are external symbols of the
loaded libmujoco, not addresses. The feet's forces come from MuJoCo's contact sensors, read
from ``mjData.sensordata`` by :func:`~biobalance.sim.mujoco_plant.foot_forces`, the Python
plant's own function: the kernel reads no MuJoCo struct by offset. What it cannot prove,
that the installed MuJoCo behaves as the tested one,
:func:`biobalance.sim.loop.compiled_engine_problem` checks at start-up.

Modules: :mod:`~biobalance.sim.twin_engine.kernel` (the loop, MuJoCo's extra C functions,
the contact columns) and :mod:`~biobalance.sim.twin_engine.driver` (:func:`can_run`,
:func:`run_twin_compiled`).
"""

from __future__ import annotations

from biobalance.sim.twin_engine.driver import can_run, run_twin_compiled

__all__ = ["can_run", "run_twin_compiled"]
