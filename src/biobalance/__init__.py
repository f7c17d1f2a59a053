"""biobalance: the gain-scheduled PD muscle controller of Fig. 4 of the paper, on a MuJoCo robot.

The subpackages follow the paper's block diagram and the data flow of a run
(docs/architecture.md):

- :mod:`biobalance.config`       parameters, the robot file, TOML reading, the input error
- :mod:`biobalance.control`      the blocks of Fig. 4: gain schedule (Eq. 4), PD, joint-to-muscle
  map, activation filter (Eq. 5), muscle model (Eqs. 1-3), composed in ``controller``
- :mod:`biobalance.trajectory`   a run's log, the result type every engine returns
- :mod:`biobalance.sim`          the ``Plant`` protocol, MuJoCo, disturbances, the twin, the loops
- :mod:`biobalance.analysis`     outcome, sway metrics, ground reaction
- :mod:`biobalance.io`           atomic files, trajectory.csv, run folders
- :mod:`biobalance.hardware`     the robot side: hardware file, Fig. 5 pipeline, vendor drivers
- :mod:`biobalance.experiments`  the paper's experiment, gain search, diagnosis, sweeps, tuning
- :mod:`biobalance.report`       figures and animation
- :mod:`biobalance.cli`          the ``biobalance`` command

The names below are the public API; they are imported on first use, so ``import biobalance``
stays cheap (no numba, no MuJoCo) until one is needed::

    from biobalance import load_params, load_robot, simulate, summarize, write_run

    p = load_params().with_updates({"initial.q_rad": [-0.01, 0.0, 0.0]})
    traj = simulate(p, load_robot())
    print(summarize(traj, p)["outcome"])
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from biobalance.config.extras import attach as _attach

__version__ = "0.1.0"


def _numba_cache_dir() -> None:
    """Key numba's on-disk cache by this package's source.

    numba checks a cached function against its own file only, so after an edit to a block
    module (say gain_schedule.py) a cached caller (controller_step) would silently run the old
    code. A cache folder named after a hash of every module here makes any edit start fresh.
    A user's NUMBA_CACHE_DIR wins. numba reads the variable when it is first imported, so
    setting it here keeps ``import biobalance`` free of numba; if numba is already loaded,
    its configuration is set directly.
    """
    import hashlib
    import os
    import sys
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(here.rglob("*.py")):
        digest.update(path.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = root / "biobalance" / f"numba-{digest.hexdigest()[:16]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # no writable cache folder: numba's default (next to the sources) applies
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = str(folder)


_numba_cache_dir()


# public name -> the module that defines it, relative to this package
_API = {
    "InputError": "config.errors",
    "Params": "config.params",
    "load_params": "config.params",
    "JOINTS": "config.params",
    "MUSCLES": "config.params",
    "Robot": "config.robot",
    "load_robot": "config.robot",
    "controller_step": "control.controller",
    "configure": "control.controller",
    "Trajectory": "trajectory",
    "COLUMNS": "trajectory",
    "Plant": "sim.plant",
    "MujocoPlant": "sim.mujoco_plant",
    "ServoTwinPlant": "sim.twin",
    "ServoOptions": "sim.twin",
    "build_plant": "sim.factory",
    "simulate": "sim.loop",
    "run_trials": "experiments.trials",
    "summarize": "analysis.outcome",
    "write_run": "io.run_folder",
    "read_trajectory_csv": "io.trajectory_csv",
    "load_run": "io.run_data",
    "load_sweep": "io.run_data",
    "load_hardware": "hardware.config",
}

# PEP 562: each name imported from its module on first use. __all__ is written out (the same
# names, and __version__) because linters and type checkers read only a literal one: it is what
# makes the imports below re-exports.
__getattr__, __dir__ = _attach(__name__, _API)[:2]
__all__ = [
    "COLUMNS",
    "JOINTS",
    "MUSCLES",
    "InputError",
    "MujocoPlant",
    "Params",
    "Plant",
    "Robot",
    "ServoOptions",
    "ServoTwinPlant",
    "Trajectory",
    "__version__",
    "build_plant",
    "configure",
    "controller_step",
    "load_hardware",
    "load_params",
    "load_robot",
    "load_run",
    "load_sweep",
    "read_trajectory_csv",
    "run_trials",
    "simulate",
    "summarize",
    "write_run",
]

if TYPE_CHECKING:
    from biobalance.analysis.outcome import summarize
    from biobalance.config.errors import InputError
    from biobalance.config.params import JOINTS, MUSCLES, Params, load_params
    from biobalance.config.robot import Robot, load_robot
    from biobalance.control.controller import configure, controller_step
    from biobalance.hardware.config import load_hardware
    from biobalance.io.run_data import load_run, load_sweep
    from biobalance.io.run_folder import write_run
    from biobalance.io.trajectory_csv import read_trajectory_csv
    from biobalance.sim.factory import build_plant
    from biobalance.sim.loop import simulate
    from biobalance.sim.mujoco_plant import MujocoPlant
    from biobalance.sim.plant import Plant
    from biobalance.sim.twin import ServoOptions, ServoTwinPlant
    from biobalance.trajectory import COLUMNS, Trajectory
