"""Shared fixtures: the SPEC's constants written out by hand, and the default robot.

Every number here is copied from shared/SPEC.md (sections 2-3), not read from the package, so
that a test comparing the package against them can fail.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from biobalance.config.robot import load_robot


@pytest.fixture(scope="session")
def spec_moment_arms() -> np.ndarray:
    """R (6x3) [m] of SPEC 2, knee row 2 read as +0.049; rows hip_pos ... ankle_neg."""
    return np.array(
        [
            [0.0, 0.0, 0.132],
            [0.0, 0.0, -0.132],
            [0.0, 0.049, 0.0],
            [0.0, -0.049, 0.0],
            [0.036, 0.0, 0.0],
            [-0.036, 0.0, 0.0],
        ]
    )


@pytest.fixture(scope="session")
def spec_muscle_gains() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(K_pass, B_pass, K_act, B_act) of SPEC 2 in N/m and N s/m."""
    k_pass = np.array([2.1378, 2.1378, 2.1097, 2.1097, 0.4079, 0.4079]) * 1000.0
    k_act = 3.0 * k_pass
    return k_pass, k_pass / 10.0, k_act, k_act / 10.0


@pytest.fixture(scope="session")
def robot():
    return load_robot()


# The test files that take longest (``pytest --durations``, this machine), longest first. On
# two processes (``make test``: ``-n 2 --dist loadfile``, each file on one process) they are
# handed out first, so that the two finish together instead of one waiting out the last big
# file. A file missing here only runs in its usual place; nothing depends on the order.
LONGEST_FILES = (
    "tests/experiments/test_identify.py",
    "tests/docs/test_readme.py",
    "tests/golden/test_golden.py",
    "tests/experiments/test_reproduce.py",
    "tests/experiments/test_dask_cluster.py",
    "tests/docs/test_notebook.py",
    "tests/cli/test_cli_edges.py",
    "tests/studies/test_inverse.py",
    "tests/docs/test_examples.py",
    "tests/test_cli_process.py",
    "tests/hardware/test_runner_limits.py",
    "tests/docs/test_studies.py",
    "tests/experiments/test_sweep.py",
    "tests/sim/test_energy_claim.py",
    "tests/hardware/test_emulator_fuzz.py",
)


def pytest_collection_modifyitems(config, items):
    """In a mutant's run of ``make mutate`` (mutmut sets MUTANT_UNDER_TEST to the mutant's
    name): the tests that call the mutated function in order of their duration in mutmut's
    stats run, fastest first, so a mutant that one fast test kills stops there (mutmut runs
    with -x). On several processes (pytest-xdist): :data:`LONGEST_FILES` first, each file's
    tests in their order. Any other run keeps pytest's order."""
    if "__mutmut_" not in os.environ.get("MUTANT_UNDER_TEST", ""):
        if os.environ.get("PYTEST_XDIST_WORKER"):
            rank = {f: i for i, f in enumerate(LONGEST_FILES)}
            root = Path(str(config.rootpath))

            def place(item) -> int:
                return rank.get(Path(str(item.path)).relative_to(root).as_posix(), len(rank))

            items.sort(key=place)  # stable: a file's tests keep their order
        return
    stats = Path("mutmut-stats.json")  # mutmut runs the tests inside its mutants/ folder
    if not stats.is_file():
        return
    duration = json.loads(stats.read_text()).get("duration_by_test", {})
    items.sort(key=lambda item: duration.get(item.nodeid, 0.0))
