"""The Plant protocol: every plant says everything the loop asks, and fills every column.

The loop (``sim.loop.run_python``) calls each member of :class:`~biobalance.sim.plant.Plant`
on every plant; it does not ask a plant what it can do. So each plant derives from the
protocol, and each writes every column of the log: the mean applied torque (``tau_mean_*``) of
every row included, which a plant that could not tell used to leave NaN.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware.config import example_path, load_hardware
from biobalance.sim import compiled, loop
from biobalance.sim.factory import build_plant, resolve_engine
from biobalance.sim.plant import Plant
from biobalance.sim.twin import ServoTwinPlant
from biobalance.trajectory import SLICES
from studies.realisations import Case, build_case_plant, case_params

ROBOT = load_robot()
SHORT = {"simulation.duration_s": 0.05}


def _plants():
    fixed = load_params().with_updates(SHORT)
    contact = fixed.with_updates({"plant.feet": "contact"})
    hw = load_hardware(example_path("maestro"))
    discrete = Case(realisation="torque_discrete", duration_s=0.05)
    return {  # (parameters, plant) per kind
        "fixed feet": (fixed, build_plant(fixed, ROBOT)),
        "contact feet": (contact, build_plant(contact, ROBOT)),
        "servo twin": (contact, build_plant(contact, ROBOT, hw)),
        "discrete-damping twin": (
            case_params(discrete),
            build_case_plant(discrete, case_params(discrete)),
        ),
    }


PLANTS = _plants()


@pytest.mark.parametrize("name", list(PLANTS))
def test_every_plant_derives_from_the_protocol(name):
    _, plant = PLANTS[name]
    assert isinstance(plant, Plant) and Plant in type(plant).__mro__
    assert isinstance(plant.sensing, bool)
    # advance says the torque it applied: the one argument of the protocol's signature
    assert list(inspect.signature(plant.advance).parameters) == ["tau_mean"]


@pytest.mark.parametrize("name", list(PLANTS))
def test_every_plant_fills_the_mean_applied_torque(name):
    p, plant = PLANTS[name]
    traj = loop.simulate(p, plant, engine="python")
    mean = traj.log[:, SLICES["tau_mean"]]
    assert len(traj.log) > 10 and np.isfinite(mean).all(), name
    assert np.abs(mean).max() > 0.0  # a torque was applied: not a column left at zero


def test_the_discrete_damping_twin_reports_its_springs_torque():
    # It wraps the servo twin: the torque on the joints is the springs', as for the plain twin.
    case = Case(realisation="torque_discrete", duration_s=0.05)
    p = case_params(case)
    plant = build_case_plant(case, p)
    plant.reset(np.array(p.initial.q_rad), np.array(p.initial.qd_rad_s))
    tau_mean = np.full(3, np.nan)
    plant.advance(tau_mean)
    assert np.isfinite(tau_mean).all()
    assert np.array_equal(tau_mean, plant.twin.emu.springs_mean_N_m)


def test_a_plant_without_a_sensor_model_passes_the_joints_through():
    _, plant = PLANTS["fixed feet"]
    q, qd = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.2, 0.3])
    assert plant.sensing is False
    got = plant.digitise(q, qd)
    assert got[0] is q and got[1] is qd


def test_the_loop_asks_no_plant_what_it_can_do():
    # No probing for optional members, no special case for one kind of plant, in either loop.
    for engine in (loop, compiled):
        source = inspect.getsource(engine)
        assert "getattr(plant" not in source, engine
        for kind in ("MujocoPlant", "ServoTwinPlant", "Plant)"):
            assert f"isinstance(plant, {kind}" not in source, (engine, kind)


@pytest.mark.parametrize("name", list(PLANTS))
def test_a_plant_says_whether_the_compiled_engine_runs_it(name):
    # The package's plants have a compiled stage; the study's own plant (a Plant of its own,
    # as a user's would be) has the protocol's default: the Python loop runs it, on auto too,
    # and asking for the compiled engine is refused before anything runs.
    _, plant = _plants()[name]  # not run yet: a twin run once has its servos powered
    assert plant.compiled is (name != "discrete-damping twin")
    if plant.compiled:
        assert resolve_engine(plant, "auto") == "compiled"
        return
    assert resolve_engine(plant, "auto") == "python"
    with pytest.raises(InputError, match="compiled engine"):
        resolve_engine(plant, "compiled")
    with pytest.raises(TypeError, match="DiscreteDampingTwin has no compiled stage"):
        plant.compiled_stage()


def test_a_twin_driven_by_a_pulse_schedule_runs_on_the_python_loop():
    # simulate --excite: the pulses come from a reference, not the controller.
    p, plant = _plants()["servo twin"]
    hw = load_hardware(example_path("maestro"))
    pulses = np.full(len(hw.servos), 1500.0)
    excited = ServoTwinPlant.build(ROBOT, p, hw, reference=lambda t: pulses)
    assert plant.compiled and not excited.compiled
    assert resolve_engine(excited, "auto") == "python"


@pytest.mark.parametrize("name", list(PLANTS))
def test_every_plant_scales_its_bodies_and_weighs_the_scaled_robot(name):
    # A fresh plant of the kind: scaling changes its model in place.
    _, plant = _plants()[name]
    model = plant.model
    trunk = model.body("trunk").id
    g = -model.opt.gravity[2]
    expected = (model.body_mass.sum() + 0.5 * model.body_mass[trunk]) * g  # trunk 1.5 x heavier
    weight = plant.scale_bodies({"mass_scale.trunk": 1.5})
    assert weight == pytest.approx(expected, rel=1e-12)
    assert plant.meta["weight_N"] == weight
    inner = getattr(plant, "twin", plant)  # the study's wrapper holds a twin
    inner = getattr(inner, "plant", inner)  # a twin holds its robot plant
    assert inner.meta["weight_N"] == weight  # the robot plant says it too (emulate's truth)


@pytest.mark.parametrize("name", list(PLANTS))
def test_every_plant_shows_the_state_it_integrates(name):
    _, plant = PLANTS[name]
    q = np.array([0.02, -0.01, 0.015])
    plant.reset(q, np.zeros(3))
    assert plant.data.qpos.shape == (plant.model.nq,)
    assert np.allclose(plant.sense()[0], q, atol=1e-3)  # the feet may settle a little
    joints = [plant.model.joint(j).qposadr[0] for j in ("ankle", "knee", "hip")]
    assert np.array_equal(plant.data.qpos[joints], plant.sense()[0])
