"""What a tune writes: ``tune.json`` and ``report.md`` (:func:`write_tune`), the report of
the muscle model's search (:func:`report_markdown`) and of the twin's
(:func:`robot_report_markdown`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from biobalance.experiments.tune.gains import GAIN_NAMES
from biobalance.io.atomic import atomic_write
from biobalance.report.format import fmt

__all__ = ["report_markdown", "robot_report_markdown", "write_tune"]


def _which(evaluation: int) -> str:
    """Where the tuned gains came from: an evaluation, or the start (none did better)."""
    return f"evaluation {evaluation}" if evaluation else "the start: no evaluation did better"


def _f(v: Any) -> str:
    return fmt(v, 3, spec="g")


def _margin_factor(d: dict) -> str:
    return f">= {d['factor']:.3g}" if d["at_limit"] else f"{d['factor']:.3g}"


def _first_failure(d: dict) -> str:
    if d["at_limit"]:
        return "none up to the limit"
    return f"{d['first_failing_ic']} at {d['fails_at_factor']:.3g}"


def report_markdown(r: dict[str, Any]) -> str:
    """The text of ``report.md``.

    Parameters
    ----------
    r : dict
        The record of :func:`tune`.

    Returns
    -------
    str
        Markdown: the paper's and the tuned gains with their costs, the runs at each initial
        condition, the tuned gains' robustness margins.
    """
    b, p = r["best"], r["paper"]
    lines = [
        "# Gain tuning (CMA-ES)",
        "",
        f"Search: CMA-ES over (ln Kp_ankle, ln Kp_knee, Kd/Kp), hip gain 0; {r['evaluations']} "
        f"gain sets evaluated (budget {r['budget']}, population {r['popsize']}, seed "
        f"{r['seed']}), each at {len(r['ics_rad'])} initial conditions of {r['duration_s']:g} s.",
        "",
        f"Cost: {r['cost_definition']}; F_ref = {r['reference_tension_N']:.4g} N.",
        "",
        "## Gains",
        "",
        "| | Kp ankle | Kp knee | Kp hip | Kd/Kp | cost | ICs that sway |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| paper [App. A] | {p['kp_ankle']:.4g} | {p['kp_knee']:.4g} | 0 | "
        f"{p['kd_over_kp']:.3g} | {p['cost']:.4g} | {p['n_sway']} of {len(r['ics_rad'])} |",
        f"| tuned ({_which(r['best_evaluation'])}) | {b['kp_ankle']:.4g} | "
        f"{b['kp_knee']:.4g} | 0 | {b['kd_over_kp']:.3g} | {b['cost']:.4g} | "
        f"{sum(x['outcome'] == 'sway' for x in r['runs']['tuned'])} of {len(r['ics_rad'])} |",
        "",
    ]
    if not r["all_sway"]:
        lines += [
            "**No gain set within the budget sways from every initial condition**; the best "
            "found is listed. Raise --budget.",
            "",
        ]
    lines += [
        "## Runs at each initial condition",
        "",
        "| IC ankle [rad] | gains | outcome | ankle min [deg] | ankle max [deg] | "
        "mean active tension [N] | tension-time [N s] | peak ankle torque [N m] |",
        "|---:|---|---|---:|---:|---:|---:|---:|",
    ]
    for which in ("paper", "tuned"):
        for row in r["runs"][which]:
            lines.append(
                f"| {row['ic_rad']:+.3f} | {which} | {row['outcome']} | "
                f"{_f(row['ankle_min_deg'])} | {_f(row['ankle_max_deg'])} | "
                f"{_f(row['mean_active_tension_N'])} | {_f(row['active_tension_time_Ns'])} | "
                f"{_f(row['peak_abs_tau_ankle'])} |"
            )
    lines += ["", "## Robustness margin of the tuned gains", ""]
    if r["margins"] is None:
        lines += ["Not computed: the tuned gains do not sway from every initial condition.", ""]
    else:
        fmax = r["margin_search"]["factor_max"]
        lines += [
            "Each gain alone multiplied (up) or divided (down) by a factor; the largest factor "
            f"found with every IC still swaying (bisection of ln factor in [1, {fmax:g}], "
            f"{r['margin_search']['bisection_steps']} steps), and the IC that failed first.",
            "",
            "| gain | tuned value | up: x factor | first failure up | down: / factor | "
            "first failure down |",
            "|---|---:|---:|---|---:|---|",
        ]
        for name in GAIN_NAMES:
            up, down = r["margins"][name]["up"], r["margins"][name]["down"]
            lines.append(
                f"| {name} | {b[name]:.4g} | {_margin_factor(up)} | {_first_failure(up)} | "
                f"{_margin_factor(down)} | {_first_failure(down)} |"
            )
        lines.append("")
    return "\n".join(lines)


def write_tune(out: str | Path, result: dict[str, Any]) -> None:
    """Write ``tune.json`` and ``report.md`` (atomically).

    Parameters
    ----------
    out : str or Path
        The folder.
    result : dict
        The record of :func:`tune`.
    """
    out = Path(out)
    atomic_write(out / "tune.json", json.dumps(result, indent=2) + "\n")
    text = (
        robot_report_markdown(result) if result.get("mode") == "robot" else report_markdown(result)
    )
    atomic_write(out / "report.md", text)


def robot_report_markdown(r: dict[str, Any]) -> str:
    """The text of ``report.md`` of a robot tune (:func:`tune_robot`).

    Parameters
    ----------
    r : dict
        Its record.

    Returns
    -------
    str
        Markdown: the search, the start's (shipped) and the best gains, the runs at each
        initial condition with their outcome labels, and whether each set meets the target.
    """
    s, b, tw = r["start"], r["best"], r["twin"]
    n = len(r["ics_rad"])
    lines = [
        "# Gain tuning on the actuator twin (CMA-ES)",
        "",
        f"Twin: {tw['hardware']}, realisation `{tw['realisation']}`, sensing "
        f"{'on' if tw['sensing'] else 'off'}, stall torque {'on' if tw['stall'] else 'off'}; "
        f"sensor noise {r['noise_deg']} deg rms; {r['duration_s']:g} s per run from "
        f"{n} initial ankle angles.",
        "",
        *_physical_lines(tw),
        f"Search: CMA-ES over (ln Kp_ankle, ln Kd/Kp), knee and hip Kp 0; {r['evaluations']} gain "
        f"sets (budget {r['budget']}, population {r['popsize']}, seed {r['seed']}).",
        "",
        f"Target: stays up for the whole run, feet never lift or slip, |ankle| <= "
        f"{r['limit_ankle_deg']:g} deg. Cost: {r['cost_definition']}.",
        "",
        "| gains | Kp ankle | Kd/Kp [s] | Kd ankle [s] | cost | ICs meeting the target |",
        "|---|---:|---:|---:|---:|---:|",
        f"| start (shipped) | {s['kp_ankle']:.4g} | {s['kd_over_kp']:.4g} | "
        f"{s['kp_ankle'] * s['kd_over_kp']:.4g} | {s['cost']:.4g} | {s['n_met']} of {n} |",
        f"| best (evaluation {b['evaluation']}) | {b['kp_ankle']:.4g} | {b['kd_over_kp']:.4g} | "
        f"{b['kp_ankle'] * b['kd_over_kp']:.4g} | {b['cost']:.4g} | {b['n_met']} of {n} |",
        "",
        "## Runs at each initial condition",
        "",
        "| IC [rad] | gains | outcome | max abs ankle [deg] | late rms [deg] | feet | "
        "meets target |",
        "|---:|---|---|---:|---:|---|---|",
    ]
    off = {f"{row['ic_rad']:+.3f}": row for row in r.get("controller_off", [])}
    if off:
        lines[-2] += " with the controller off |"
        lines[-1] += "---|"
    for which in ("start", "best"):
        for row in r["runs"][which]:
            feet = (
                row["failure"] if row["failure"] in ("feet lifted", "feet slid", "fell") else "down"
            )
            met = "yes" if row["meets_target"] else "no"
            line = (
                f"| {row['ic_rad']:+.3f} | {which} | {row['outcome']} | "
                f"{_f(row['ankle_abs_max_deg'])} | {_f(row['ankle_rms_late_deg'])} | {feet} | "
                f"{met} |"
            )
            o = off.get(f"{row['ic_rad']:+.3f}")
            if o is not None:
                line += f" {_off_cell(row, o)} |"
            lines.append(line)
    lines += _budget_lines(r)
    lines += [
        "",
        "Outcome labels (analysis/outcome.py): `sway` = sustained oscillation, `decaying` = "
        "its amplitude dies out, `settled` = froze, `growing`, `fell`.",
        "",
    ]
    return "\n".join(lines)


def _off_cell(row: dict[str, Any], off: dict[str, Any]) -> str:
    """What the run at an IC means beside the same run with the controller off (SPEC 7)."""
    if off["stands"]:
        return "stands: " + ("held by the springs" if row["failure"] == "" else "-")
    when = (
        f"{off['failure']} at {off['t_end_s']:.2f} s"
        if off["failure"] == "fell"
        else off["failure"]
    )
    return when + (": balanced by the controller" if row["failure"] == "" else "")


def _budget_lines(r: dict[str, Any]) -> list[str]:
    """The stiffness budget and the controller-off count, where the record has them."""
    doc = r.get("stiffness_budget")
    if doc is None:
        return []
    from biobalance.hardware.stiffness import budget_lines

    off = r.get("controller_off", [])
    n_up = sum(bool(o["stands"]) for o in off)
    lines = ["", "## Stiffness budget (SPEC 7)", "", *budget_lines(doc)]
    lines[-1] += f" With the controller off, {n_up} of {len(off)} initial angles stand."
    return lines


def _physical_lines(tw: dict[str, Any]) -> list[str]:
    """The report's line on the twin's physical robot (``physical``: a deviation file)."""
    if "physical" not in tw:
        return []
    dev = {k: v for k, v in tw["deviation"].items() if k != "slack_error_deg"}
    named = ", ".join(f"{k} = {v:.4g}" for k, v in dev.items()) or "none named"
    slack = " and per-servo slack errors" if tw["deviation"].get("slack_error_deg") else ""
    return [
        f"Physical robot: {tw['physical']} ({named}{slack}); the pipeline believes "
        f"{tw['hardware']}.",
        "",
    ]
