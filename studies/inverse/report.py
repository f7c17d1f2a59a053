"""The inverse reproduction's report, ``inverse.md`` (Markdown).

:func:`report` states the search, how many candidates meet each criterion, the best
candidates, the verdict, and the adaptive solver against the fixed step, from
:func:`~studies.inverse.inverse`'s result (or ``inverse.json``'s).
"""

from __future__ import annotations

import math
from typing import Any

from biobalance.experiments.paper import PAPER_FIGURE, PAPER_ICS_RAD
from studies.inverse.candidates import (
    PLAUSIBLE_MASS_KG,
    SCALE_RANGES,
    TRUNK_COM_HEIGHT_SCALES,
    TRUNK_COM_X_M,
)
from studies.inverse.criteria import (
    BAND_TOLERANCE_DEG,
    CRITERIA,
    DISTINCT_EQUILIBRIA_DEG,
    TALLER_RATIO,
)
from studies.inverse.solver import SOLVER_DURATION_S

__all__ = ["report"]


# --- report ---------------------------------------------------------------------------------


def _cell(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def report(result: dict[str, Any]) -> str:
    """The report of the inverse reproduction, from its result.

    Parameters
    ----------
    result : dict
        :func:`~studies.inverse.inverse`'s result (or ``inverse.json``'s).

    Returns
    -------
    str
        The Markdown text, ending in a newline.
    """
    head = ["# Inverse reproduction: a robot for the paper's own gains", ""]
    counts = result["counts"]
    n = result["n_candidates"]
    lines = [
        *head,
        f"{n} candidate robots (trunk COM height x "
        + ", ".join(f"{v:g}" for v in TRUNK_COM_HEIGHT_SCALES)
        + "; forward offset "
        + ", ".join(f"{v:g}" for v in TRUNK_COM_X_M)
        + " m; link masses and trunk inertia from a Latin hypercube over "
        + ", ".join(f"{k} {a:g}-{b:g}" for k, (a, b) in SCALE_RANGES.items())
        + f"; moving mass kept within {PLAUSIBLE_MASS_KG[0]:g}-{PLAUSIBLE_MASS_KG[1]:g} kg, "
        "what 20 hobby servos and a light frame weigh), each run from the paper's four "
        "initial angles with the paper's gains on the batch engine.",
        "",
        "| criterion (paper's description) | candidates meeting it |",
        "|---|---|",
        f"| all four sway, sustained [3.3, 5] | {counts['all_sway']}/{n} |",
        f"| about a positive equilibrium [5] | {counts['positive_equilibrium']}/{n} |",
        f"| from about 0.25 to 1 deg (band cost <= {BAND_TOLERANCE_DEG:g} deg) [5] | "
        f"{counts['band_0.25_1_deg']}/{n} |",
        f"| taller bumps for +0.01 and -0.02 rad (> {TALLER_RATIO:g}x) [4, 5] | "
        f"{counts['taller_pair']}/{n} |",
        f"| a distinct equilibrium per initial angle (>= {DISTINCT_EQUILIBRIA_DEG:g} deg apart) "
        f"[5] | {counts['distinct_equilibria']}/{n} |",
        "",
        "Outcomes of all the candidates' runs: "
        + ", ".join(f"{o} {k}" for o, k in result.get("outcome_counts", {}).items())
        + ".",
        "",
        "Best candidates (most criteria met, then most runs swaying, then standing, then "
        "closest to the 0.25-1 deg band):",
        "",
        "| trunk COM height x | trunk COM x [m] | shanks mass x | thighs mass x | trunk mass x "
        "| trunk inertia x | moving mass [kg] | outcomes | criteria met | band cost [deg] "
        "| taller ratio | min equilibrium gap [deg] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["best"]:
        outcomes = ", ".join(str(r.get(f"outcome_{ic:+.2f}")) for ic in PAPER_ICS_RAD)
        lines.append(
            f"| {r['trunk_com_height_scale']:g} | {r['trunk_com_x_m']:g} "
            f"| {_cell(r['mass_scale.shanks'])} | {_cell(r['mass_scale.thighs'])} "
            f"| {_cell(r['mass_scale.trunk'])} | {_cell(r['inertia_scale.trunk'])} "
            f"| {_cell(r['moving_mass_kg'])} | {outcomes} | {r['n_met']}/{len(CRITERIA)} "
            f"| {_cell(r['band_cost'], 3)} | {_cell(r['taller_ratio'])} "
            f"| {_cell(r['min_equilibrium_gap_deg'], 4)} |"
        )
    found = result["verdict"] == "found"
    lines += [
        "",
        "**Verdict: "
        + (
            "a plausible robot reproduces every described feature of Figs. 10-13 with the "
            "paper's gains**"
            if found
            else "no searched robot reproduces all of Figs. 10-13 with the paper's gains** "
            f"(the best meets {result['best'][0]['n_met'] if result['best'] else 0} of "
            f"{len(CRITERIA)} criteria); within this search the paper's figures are not "
            "explained by the unknown masses alone"
        )
        + ". Figure: `inverse_candidates.png`.",
        "",
    ]
    if result.get("solver"):
        lines += [
            "## The solver: Simulink's variable-step ode45 against the fixed step",
            "",
            f"The best candidate again, over the first {SOLVER_DURATION_S:g} s, with the whole "
            "loop continuous (no 1 kHz sampling) and "
            "integrated by scipy's `solve_ivp(method='RK45')`, the Dormand-Prince pair of "
            "ode45, at Simulink's default relative tolerance 1e-3 "
            "(`studies.inverse.continuous_run`), against the project's fixed-step sampled loop. "
            "Figure: `inverse_solver.png`.",
            "",
            "| initial ankle [rad] | paper fig. | fixed step: outcome | ankle min / max / mean "
            "[deg] | RK45: outcome | ankle min / max / mean [deg] |",
            "|---|---|---|---|---|---|",
        ]
        for s in result["solver"]:
            f, c = s["fixed"], s["rk45"]
            lines.append(
                f"| {s['ic']:+.2f} | {PAPER_FIGURE.get(s['ic'], '-')} | {f['outcome']} | "
                f"{_cell(f.get('ankle_min_deg'))} / {_cell(f.get('ankle_max_deg'))} / "
                f"{_cell(f.get('ankle_mean_deg'))} | {c['outcome']} | "
                f"{_cell(c.get('ankle_min_deg'))} / {_cell(c.get('ankle_max_deg'))} / "
                f"{_cell(c.get('ankle_mean_deg'))} |"
            )
        same = all(s["fixed"]["outcome"] == s["rk45"]["outcome"] for s in result["solver"])
        lines += [
            "",
            "**Solver verdict: "
            + (
                "the adaptive solver gives the same outcomes as the fixed step**: the solver "
                "does not explain the paper's figures."
                if same
                else "the adaptive solver changes the outcome at "
                + ", ".join(
                    f"{s['ic']:+.2f} rad ({s['fixed']['outcome']} -> {s['rk45']['outcome']})"
                    for s in result["solver"]
                    if s["fixed"]["outcome"] != s["rk45"]["outcome"]
                )
                + "**: the solver (or the sampling it removes) matters for these figures."
            ),
            "",
        ]
    return "\n".join(lines)
