"""The energy claim: ``reproduce`` compares the controller variants with the same gains.

The paper says the scheduled gains (Eq. 4) save energy against constant gains (abstract,
Sections 2.1.2, 5) and that an integral term would move the sway's equilibrium to zero
(Section 5). ``reproduce`` writes ``variants.csv``, two figures and a report section generated
from the numbers; these tests check the files, that the report's numbers are the CSV's, and
that its verdicts say what the numbers show.
"""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.gain_search import GRID, grid_points
from biobalance.experiments.reproduce import VariantRun, n_tasks, reproduce
from biobalance.experiments.reproduce.claims import energy_claims

ICS = ("+0.01", "-0.01", "+0.02", "-0.02")
VARIANTS = ("scheduled", "constant", "pid")
COLUMNS = [
    "ic",
    "variant",
    "outcome",
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_deg",
    "sway_period_s",
    "peak_abs_tau_ankle",
    "rms_tau_ankle",
    "active_positive_work_J",
    "active_tension_time_Ns",
]
# Sways from all four initial conditions on the default robot (tests/sim/test_variants.py); as a
# one-point grid it becomes reproduce's searched set, so the variants run with it.
SWAYING_GRID = {"kp_ankle": (12.5,), "kp_knee": (185.0,), "kd_over_kp": (0.2,)}
# (25, 185, 0.75) settles on the default robot (tests/experiments/test_reproduce.py): no searched
# set.
NO_SET_GRID = {"kp_ankle": (25.0,), "kp_knee": (185.0,), "kd_over_kp": (0.75,)}


def _reproduce(out, grid):
    calls = []
    p = load_params().with_updates({"simulation.duration_s": 8.0})
    # the section "On the robot" has its own tests (tests/experiments/test_on_robot.py): off here
    result = reproduce(
        p, load_robot(), out, progress=lambda: calls.append(1), grid=grid, on_robot=False
    )
    rows = list(csv.DictReader((out / "variants.csv").open()))
    return result, rows, (out / "report.md").read_text(), len(calls)


@pytest.fixture(scope="module")
def swaying(tmp_path_factory):
    out = tmp_path_factory.mktemp("swaying")
    return (out, *_reproduce(out, SWAYING_GRID))


@pytest.fixture(scope="module")
def no_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("no_set")
    return (out, *_reproduce(out, NO_SET_GRID))


def _row(rows, ic, variant):
    (r,) = [r for r in rows if r["ic"] == ic and r["variant"] == variant]
    return r


def _section(report: str, heading: str) -> str:
    start = report.index(heading)
    end = report.find("\n#", start + len(heading))
    return report[start : end if end >= 0 else None]


def _table_rows(text: str) -> list[list[str]]:
    """Body rows of the first markdown table in ``text``, cells stripped."""
    rows = []
    for line in text.splitlines():
        if line.startswith("| +") or line.startswith("| -"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows and not line.startswith("|"):
            break
    return rows


def _same_number(cell: str, value: str) -> bool:
    """The report's rounded ``cell`` is the CSV's ``value`` (to half its last digit)."""
    if cell == "-" or value == "":
        return cell == "-" and value == ""
    decimals = len(cell.split(".")[1]) if "." in cell else 0
    return abs(float(cell) - float(value)) <= 0.5 * 10.0**-decimals + 1e-12


# --- files and progress ------------------------------------------------------------------------


def test_variants_csv_and_figures(swaying):
    out, result, rows, _, calls = swaying
    assert list(rows[0]) == COLUMNS
    assert len(rows) == 12
    assert sorted((r["ic"], r["variant"]) for r in rows) == sorted(
        (ic, v) for ic in ICS for v in VARIANTS
    )
    for name in ("variants_effort.png", "variants_ankle.png"):
        data = (out / name).read_bytes()
        assert data[:4] == b"\x89PNG" and len(data) > 10_000, name
    assert len(result["variants"]) == 12
    # Progress: 4 paper runs, 1 grid point, 4 searched-gain runs, 2 sampled runs (controller
    # on and off), 12 variants.
    assert calls == 4 + len(grid_points(SWAYING_GRID)) + 4 + 2 + 12


def test_n_tasks_counts_the_twelve_variant_runs():
    # and the section "On the robot": 2 realisations x the paper's 4 initial angles, and the
    # equilibrium ones again with the controller off (its runs are counted in test_on_robot.py)
    assert n_tasks(on_robot=False) == 2 * 4 + len(grid_points(GRID)) + 2 + 12
    assert n_tasks() == n_tasks(on_robot=False) + 3 * 4


def test_variants_use_the_searched_gains(swaying):
    out, result, rows, report, _ = swaying
    assert (result["best"].kp_ankle, result["best"].kd_over_kp) == (12.5, 0.2)
    section = _section(report, "## Controller variants")
    assert "the searched gain set: Kp = diag(12.5, 185, 0), Kd = 0.2 Kp" in section
    # The scheduled variant is the searched-gain run: identical numbers.
    for ic in ICS:
        on_disk = json.loads((out / "found_gains" / f"ic_{ic}" / "summary.json").read_text())
        r = _row(rows, ic, "scheduled")
        for key in ("outcome", "ankle_mean_deg", "active_tension_time_Ns"):
            assert r[key] == str(on_disk[key]), (ic, key)


def test_without_a_searched_set_the_variants_use_the_papers_gains(no_set):
    out, result, rows, report, _ = no_set
    assert result["best"] is None
    section = _section(report, "## Controller variants")
    assert "the paper's gains (no searched set): Kp = diag(185, 185, 0), Kd = 0.75 Kp" in section
    for ic in ICS:
        on_disk = json.loads((out / "paper_gains" / f"ic_{ic}" / "summary.json").read_text())
        r = _row(rows, ic, "scheduled")
        assert r["outcome"] == on_disk["outcome"]
        assert float(r["active_tension_time_Ns"]) == on_disk["active_tension_time_Ns"]


# --- the report's numbers are the CSV's -------------------------------------------------------


@pytest.mark.parametrize("which", ["swaying", "no_set"])
def test_report_tables_equal_the_csv(which, request):
    _, _, rows, report, _ = request.getfixturevalue(which)
    table = _table_rows(_section(report, "## Controller variants"))
    assert len(table) == 12
    for cells in table:
        assert len(cells) == len(COLUMNS)
        r = _row(rows, cells[0], cells[1])
        assert cells[2] == r["outcome"]
        for cell, key in zip(cells[3:], COLUMNS[3:], strict=True):
            assert _same_number(cell, r[key]), (cells[:2], key, cell, r[key])
    pid_table = _table_rows(_section(report, "### The integral term"))
    assert [c[0] for c in pid_table] == list(ICS)
    for ic, s_out, s_mean, p_out, p_mean, ratio, _ in pid_table:
        s, p = _row(rows, ic, "scheduled"), _row(rows, ic, "pid")
        assert (s_out, p_out) == (s["outcome"], p["outcome"])
        assert _same_number(s_mean, s["ankle_mean_deg"])
        assert _same_number(p_mean, p["ankle_mean_deg"])
        if ratio != "-":
            expected = abs(float(p["ankle_mean_deg"])) / abs(float(s["ankle_mean_deg"]))
            assert _same_number(ratio, repr(expected))


# --- what the report concludes ----------------------------------------------------------------


def test_energy_claim_with_constant_gain_falling_is_not_like_for_like(swaying):
    """Observed on the default robot with Kp = (12.5, 185, 0), Kd = 0.2 Kp: the scheduled runs
    sway, the constant-gain runs fall within 0.1 s (the knee loop at G = 1). Their raw
    tension-time is higher, but over a fall: the report must say it is not comparable."""
    _, _, rows, report, _ = swaying
    energy = _section(report, "### Energy")
    for ic in ICS:
        sched, const = _row(rows, ic, "scheduled"), _row(rows, ic, "constant")
        assert sched["outcome"] == "sway"
        assert const["outcome"] == "fell"
        assert float(const["active_tension_time_Ns"]) > float(sched["active_tension_time_Ns"])
        (line,) = [ln for ln in energy.splitlines() if ln.startswith(f"- {ic} rad:")]
        assert "not comparable, not like for like" in line
        assert "constant-gain run fell" in line
        assert "lower with scheduling" not in line
    assert "**cannot be tested with these gains**" in energy
    assert "the schedule is what keeps the robot up" in energy


def test_energy_claim_with_the_papers_gains_names_the_failed_runs(no_set):
    _, _, rows, report, _ = no_set
    energy = _section(report, "### Energy")
    for ic in ICS:
        (line,) = [ln for ln in energy.splitlines() if ln.startswith(f"- {ic} rad:")]
        for variant, name in (("scheduled", "scheduled"), ("constant", "constant-gain")):
            failed = _row(rows, ic, variant)["outcome"] in ("fell", "diverged")
            assert (f"the {name} run fell" in line or f"the {name} run diverged" in line) == (
                failed
            ), (ic, variant, line)
    pid_section = _section(report, "### The integral term")
    for ic, s_out, _, p_out, _, _, moved in _table_rows(pid_section):
        failed = {s_out, p_out} & {"fell", "diverged"}
        assert (moved == "cannot be judged") == bool(failed), (ic, moved)
    n_judged = sum(
        not {_row(rows, ic, v)["outcome"] for v in ("scheduled", "pid")} & {"fell", "diverged"}
        for ic in ICS
    )
    assert f"({n_judged} judged)" in pid_section


def test_integral_term_moves_the_offset_toward_zero(swaying):
    _, _, rows, report, _ = swaying
    for ic in ICS:
        sched, pid = _row(rows, ic, "scheduled"), _row(rows, ic, "pid")
        assert pid["outcome"] == "sway"
        assert abs(float(pid["ankle_mean_deg"])) < abs(float(sched["ankle_mean_deg"]))
    pid_section = _section(report, "### The integral term")
    assert all(cells[-1] == "yes" for cells in _table_rows(pid_section))
    assert "**reproduced**" in pid_section and "at 4 of 4 initial conditions" in pid_section
    assert "abs(mean_pid) < 0.25 x abs(mean_scheduled)" in pid_section


# --- the generated claim, on made-up numbers that cover the other cases -----------------------


def _run(ic, variant, outcome, tension, work):
    summary = {
        "outcome": outcome,
        "t_end_s": 8.0 if outcome not in ("fell", "diverged") else 0.5,
        "window_start_s": 4.0,
        "ankle_mean_deg": 0.5,
        "active_tension_time_Ns": tension,
        "active_positive_work_J": work,
    }
    return VariantRun(ic, variant, summary, np.zeros(1), np.zeros(1))


def _claims(const_outcome, const_tension, const_work):
    runs = [
        _run(0.01, "scheduled", "sway", 20.0, 0.01),
        _run(0.01, "constant", const_outcome, const_tension, const_work),
        _run(0.01, "pid", "sway", 25.0, 0.02),
    ]
    return "\n".join(energy_claims(runs))


def test_claim_says_lower_with_the_ratio_when_both_sway_and_scheduling_is_cheaper():
    text = _claims("sway", 40.0, 0.04)
    assert "**lower with scheduling** in both metrics" in text
    assert "scheduled/constant = 0.50" in text and "scheduled/constant = 0.25" in text
    assert "at 1 of 1 comparable initial conditions" in text
    assert "different behaviours" not in text


def test_claim_says_higher_when_constant_gain_is_cheaper():
    text = _claims("sway", 10.0, 0.005)
    assert "**higher with scheduling** in both metrics" in text
    assert "scheduled/constant = 2.00" in text
    assert "at 0 of 1 comparable initial conditions" in text


def test_claim_says_mixed_when_the_metrics_disagree():
    assert "**mixed**" in _claims("sway", 40.0, 0.005)


def test_claim_flags_a_settled_constant_gain_run_as_a_different_behaviour():
    text = _claims("settled", 15.0, 0.001)
    assert "**higher with scheduling**" in text
    assert "different behaviours" in text and "standing still" in text


def test_claim_refuses_to_compare_with_a_fallen_run():
    text = _claims("fell", 100.0, 10.0)
    assert "not comparable, not like for like" in text
    assert re.search(r"\*\*cannot be tested with these gains\*\*", text)
    assert "lower with scheduling" not in text
