"""Many fixed-feet trials at once: a compiled three-link plant, the paper's controller, threads.

:func:`run_batch` runs a sweep (gains, initial conditions, variants, body masses, sensor
noise) and returns one ``reduce(trajectory, params)`` per trial, in order (for example
:func:`biobalance.analysis.outcome.summarize`). It is the engine for gain searches and
robustness sweeps; :func:`biobalance.sim.loop.simulate` stays the reference (MuJoCo) and the
engine for everything else (contact, cable, pushes, the actuator twin).
``tests/sim/test_batch.py`` checks the two against each other.

The plant (feet fixed, SPEC 4) is the serial planar chain feet -> shanks -> thighs -> trunk,
written out in closed form from the robot model's own numbers as MuJoCo compiled them (body
masses ``body_mass``, COM offsets ``body_ipos``, pitch inertias ``body_inertia[:, 1]``, joint
offsets ``body_pos``; the derivation of ``tests/sim/test_plant.py``):

    M(q) qdd + C(q, qd) qd + g(q) = tau_muscles(q, qd, s_f)

with M = sum_i m_i J_i^T J_i + I_i w_i w_i^T, C qd = sum_i m_i J_i^T Jdot_i qd and
g = -sum_i m_i J_i^T g_vec, J_i the COM Jacobian of link i (column j: e_y x (c_i - o_j)).

The muscles are continuous, as in ``mujoco_plant.py``'s MuJoCo actuators: Eqs. 2-3 are evaluated at
every integrator step from the current state, with the controller's filtered stretch command
s_f held over the controller sample. The step mirrors MuJoCo's ``implicitfast``:

    (M + h D) a = f(q, qd),   qd <- qd + h a,   q <- q + h qd

where f is every force at the current state and D = sum over the muscle components that pull
(tension > 0) of b R_i R_i^T: their damping is treated implicitly (the hip's R^2 B =
14.9 N m s/rad against a trunk inertia of ~0.003 kg m^2 is stiff), slack components are left
out (MuJoCo skips clamped actuators). The step h is ``simulation.plant_timestep_s`` (0.5 ms,
2 steps per 1 ms sample). The controller is :func:`biobalance.control.controller.controller_step`
itself, called inside the compiled kernel, and the loop (sense, stop checks, log row, hold)
is that of :func:`biobalance.sim.loop.run_python`.

It agrees with MuJoCo to round-off (~1e-15 deg over a 20 s sway; tests/sim/test_batch.py
states the tolerances and what they catch), because it integrates the same discrete
equations; per core it runs ~10x as many controller steps per second as the compiled MuJoCo
loop (three links written out, no general-purpose engine).

Trials run on worker threads (:mod:`~biobalance.sim.batch.pool`). The log is ``simulate``'s
(COLUMNS, plus the disturbance columns with the true state when the sensors err, so
``summarize`` reads the robot's own motion, as it does for ``simulate``).

What it does not model (contact feet, the cable, sampled muscles, another integrator,
pushes, floor motion, feedback delay), and robots that are not a plain chain (see
:meth:`Chain.from_model`), run on MuJoCo in the same pool (:func:`mujoco_trial`), so any
trial ``simulate`` can run can be in a sweep; only slower.

The engine in four modules: :mod:`~biobalance.sim.batch.chain` (the robot file read as the
closed-form chain), :mod:`~biobalance.sim.batch.kernel` (the compiled plant step and trial
loop), :mod:`~biobalance.sim.batch.trial` (one trial from its parameters: what it can run,
the perturbations, :func:`simulate_fixed`, :func:`mujoco_trial`) and
:mod:`~biobalance.sim.batch.pool` (:func:`run_batch` on the worker threads). Every name
in ``__all__`` is importable from ``biobalance.sim.batch`` itself.
"""

from __future__ import annotations

from biobalance.sim.batch.chain import LINKS, Chain
from biobalance.sim.batch.kernel import SCRATCH_SIZE, WORK_SIZE, plant_step
from biobalance.sim.batch.pool import default_threads, run_batch
from biobalance.sim.batch.trial import (
    NOISE_KEY,
    PERTURBATIONS,
    WIDTH,
    mujoco_trial,
    simulate_fixed,
    split_trial,
    unsupported,
)

__all__ = [
    "LINKS",
    "NOISE_KEY",
    "PERTURBATIONS",
    "SCRATCH_SIZE",
    "WIDTH",
    "WORK_SIZE",
    "Chain",
    "default_threads",
    "mujoco_trial",
    "plant_step",
    "run_batch",
    "simulate_fixed",
    "split_trial",
    "unsupported",
]
