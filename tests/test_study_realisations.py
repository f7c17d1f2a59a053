"""The realisation study (studies/realisations.py, docs/realisations.md): its closed loop, and
the table of section 4 that the page quotes."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.realisations import ANGLES, Case, long_cases, long_table, run_case, run_cases

DOC = Path(__file__).resolve().parents[1] / "docs" / "realisations.md"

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
