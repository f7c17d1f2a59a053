"""The compiled engines on whatever libraries are installed: the start-up check, the fallback to
the reference engine, and the contact sensors both engines read the feet through.

The foot columns are read from MuJoCo's contact sensors; here they are checked against the
contact array itself, walked through the Python bindings (``MjData.contact`` and
``mj_contactForce``), an independent route to the same forces.
"""

from __future__ import annotations

import json
import os
import sys
import warnings

import cli_process
import mujoco
import numpy as np
import pytest

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware.config import load_hardware
from biobalance.sim import loop
from biobalance.sim.factory import build_plant
from biobalance.sim.mujoco_plant import MujocoPlant

MAESTRO = "examples/hardware/maestro.toml"


def test_the_compiled_engines_pass_their_start_up_check_on_the_installed_libraries():
    loop.compiled_engine_problem.cache_clear()
    assert loop.compiled_engine_problem() is None


def _contact_params(**plant):
    p = load_params()
    return p.model_copy(update={"plant": p.plant.model_copy(update={"feet": "contact", **plant})})


def _columns_from_the_contact_array(plant: MujocoPlant) -> np.ndarray:
    """Per foot geom normal, tangential, COP x and flag, from MjData.contact (bindings)."""
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    per = {int(g): [0.0, 0.0, 0.0] for g in plant.foot_geoms}
    force6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = int(c.geom1) if int(c.geom1) in per else int(c.geom2) if int(c.geom2) in per else None
        if g is None:
            continue
        mujoco.mj_contactForce(m, d, i, force6)
        world = c.frame.reshape(3, 3).T @ force6[:3]  # the force on geom2
        if g == int(c.geom1):
            world = -world
        per[g][0] += world[2]
        per[g][1] += world[0]
        per[g][2] += c.pos[0] * world[2]
    out = []
    for g in plant.foot_geoms:
        n, t, mx = per[int(g)]
        out += [n, t, mx / n if n > 0 else np.nan, float(n > 0)]
    return np.array(out)


def test_the_contact_sensors_give_the_contact_arrays_forces_as_the_feet_rock_and_lift():
    p = _contact_params()
    plant = build_plant(p, load_robot())
    plant.reset(np.array([0.05, 0.0, 0.0]), np.zeros(3))
    out = np.zeros(len(plant.extra_columns))
    n_feet = 4 * plant.foot_geoms.size
    lifted = loaded = 0
    # An ankle torque well past what the weight can hold tips the body forward: the heels
    # unload, the soles pivot on their toes, then the feet leave the floor.
    plant.data.qfrc_applied[plant.dof_index[0]] = 1.5
    for k in range(400):
        plant.measure(out)
        want = _columns_from_the_contact_array(plant)
        # the same operations on the same doubles: the same bytes
        assert np.array_equal(out[:n_feet], want, equal_nan=True), (k, out[:n_feet] - want)
        lifted += int(out[3] == 0.0)
        loaded += int(out[0] > 1.0)
        for _ in range(5):
            mujoco.mj_step(plant.model, plant.data)
        if k > 0 and not np.isfinite(plant.data.qpos).all():
            break
    assert loaded > 10 and lifted > 0, (loaded, lifted)  # both regimes were compared


def test_more_contacts_than_a_sensor_reports_is_an_error_not_a_silent_undercount():
    from biobalance.sim.mujoco_plant import CONTACT_FOUND, foot_forces

    data = np.zeros(40)
    data[CONTACT_FOUND] = 3.0
    with pytest.raises(RuntimeError, match="more contacts"):
        foot_forces(data, 0, 2, np.zeros(4))


def _twin_case():
    p = _contact_params()
    p = p.model_copy(update={"simulation": p.simulation.model_copy(update={"duration_s": 0.05})})
    return p, build_plant(p, load_robot(), load_hardware(MAESTRO))


def test_auto_runs_the_reference_engine_when_the_compiled_one_differs(monkeypatch):
    """The start-up check fails when the compiled twin's bytes differ from the reference's."""
    import biobalance.sim.compiled as compiled

    real = compiled.run_compiled

    def off_by_one_ulp(plant, cfg, log, fall_rad, dist=None):
        rows, code = real(plant, cfg, log, fall_rad, dist)
        log[rows - 1, 1] = np.nextafter(log[rows - 1, 1], np.inf)
        return rows, code

    monkeypatch.setattr(compiled, "run_compiled", off_by_one_ulp)
    loop.compiled_engine_problem.cache_clear()
    try:
        p, plant = _twin_case()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ran, why = loop.choose_engine(plant, p, "auto")
        assert ran == "python"
        assert why is not None and "differs from the reference engine" in why
        assert [w.category for w in caught] == [loop.EngineFallbackWarning]
        with pytest.raises(InputError, match="--engine compiled"):
            loop.choose_engine(plant, p, "compiled")
        assert loop.choose_engine(plant, p, "python") == ("python", None)
        with pytest.warns(loop.EngineFallbackWarning):
            traj = loop.simulate(p, plant)  # runs, on the reference engine
        assert traj.stop == "completed"
    finally:
        monkeypatch.undo()
        loop.compiled_engine_problem.cache_clear()
    p, plant = _twin_case()
    assert loop.choose_engine(plant, p, "auto") == ("compiled", None)


def _cli(tmp_path, *args):
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}  # the kernels cannot run: no machine code
    return cli_process.run(
        [sys.executable, "-m", "biobalance.cli", "simulate", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=tmp_path,
    )


TWIN = ["--feet", "contact", "--actuators", "servo", "--hardware", os.path.abspath(MAESTRO)]


def test_simulate_says_in_one_line_that_it_runs_the_reference_engine(tmp_path):
    r = _cli(tmp_path, *TWIN, "--duration", "0.05", "--out", "run")
    assert r.returncode == 0, r.stderr
    notes = [line for line in r.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "running the reference engine" in notes[0], r.stderr
    assert "Traceback" not in r.stderr
    engine = json.loads((tmp_path / "run" / "summary.json").read_text())["engine"]
    assert engine.startswith("python (the compiled engine does not run"), engine


def test_engine_compiled_is_refused_in_one_line_when_it_cannot_run(tmp_path):
    r = _cli(tmp_path, *TWIN, "--duration", "0.05", "--out", "run", "--engine", "compiled")
    assert r.returncode == 2
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "--engine compiled" in errors[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()
