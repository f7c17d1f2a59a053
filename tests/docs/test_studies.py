"""The studies (studies/): the realisation study's closed loop and the table of
docs/realisations.md section 4 that the page quotes; the closing-the-loop scripts start."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from studies.realisations import ANGLES, Case, long_cases, long_table, run_case, run_cases

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "realisations.md"

# --- closed loop: contact feet, every imperfection, serial budget, sensing, noise ---------

SHORT = 10.0  # [s] the tests' runs; the study (docs/realisations.md) uses 20 s


@pytest.mark.parametrize("profile", ["maestro", "pololu-ssc"])
@pytest.mark.parametrize("q0", ANGLES)
def test_equilibrium_stands_with_feet_down(profile, q0):
    r = run_case(Case(realisation="equilibrium", profile=profile, q0=q0, duration_s=SHORT))
    # standing outcomes: at the shipped gains (docs/realisations.md section 3c) the sway is
    # sustained from most angles and dies out from some ("decaying"); never growing or fallen
    assert r["outcome"] in ("sway", "settled", "decaying"), r
    assert not r["feet_lifted"] and not r["feet_slipped"], r
    assert max(abs(r["ankle_min_deg"]), abs(r["ankle_max_deg"])) < 3.0, r


@pytest.mark.parametrize("profile", ["maestro", "pololu-ssc"])
def test_torque_realisation_falls_under_the_same_conditions(profile):
    r = run_case(Case(realisation="torque", profile=profile, q0=0.01, duration_s=SHORT))
    assert r["outcome"] == "fell" and r["feet_lifted"], r


def test_the_long_runs_give_the_table_the_page_quotes():
    """``python -m studies.realisations long`` (60 s runs, pushes, hardware changes): every
    row it prints is in docs/realisations.md section 4, digit for digit."""
    rows = run_cases(long_cases(20.0))
    table = long_table(rows).splitlines()
    assert len(table) == 2 + 7
    page = DOC.read_text()
    missing = [line for line in table if line not in page]
    assert not missing, "docs/realisations.md section 4 does not quote:\n" + "\n".join(missing)


@pytest.mark.parametrize(
    "script", ["closing_the_loop.py", "closing_the_loop_pty.py", "calibrate_over_pty.py"]
)
def test_the_closing_the_loop_scripts_start_and_find_what_they_import(script):
    """Their numbers need a sweep's results or a pseudo-terminal's minutes (docs/identification.md
    gives the commands; tests/hardware/test_calibrate_emulate.py runs calibrate_over_pty.py): here
    each script's options, and every name it imports from the package (inside its functions too),
    which the package's changes could break."""
    import ast
    import importlib

    path = ROOT / "studies" / script
    r = subprocess.run(
        [sys.executable, str(path), "--help"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and "usage:" in r.stdout, r.stderr
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("biobalance"):
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{script}: {node.module}.{alias.name}"
