"""The inverse search itself: :func:`inverse` runs every candidate and writes its files.

For each trunk-COM variant a Latin hypercube of link-mass and trunk-inertia scales
(:mod:`~studies.inverse.candidates`) runs from the paper's four initial angles on the batch
engine, each candidate judged by :mod:`~studies.inverse.criteria`; the best one is rerun with
the adaptive solver (:mod:`~studies.inverse.solver`).
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.gains import gain_updates
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_FIGURE, PAPER_ICS_RAD, ic_updates
from biobalance.experiments.trials import run_trials
from biobalance.io.atomic import atomic_write
from biobalance.report.figures import pyplot, save_png
from biobalance.report.format import csv_text
from studies.inverse.candidates import (
    PLAUSIBLE_MASS_KG,
    SCALE_RANGES,
    TRUNK_COM_HEIGHT_SCALES,
    TRUNK_COM_X_M,
    _moving_mass,
    robot_variant,
)
from studies.inverse.criteria import CRITERIA, judge
from studies.inverse.solver import SOLVER_DURATION_S, _summaries_of, continuous_run

__all__ = ["inverse"]


# [estimate] Candidates per trunk-COM variant: 9 variants x 24 = 216 robots x 4 runs, enough to
# cover the four scale axes coarsely; with the batch engine the whole study takes under a
# minute on two cores.
SAMPLES_PER_VARIANT = 24


# --- the search ---------------------------------------------------------------------------------


def inverse(
    p: Params,
    robot: Robot,
    out: Path,
    progress: Callable[[], None] | None = None,
    samples_per_variant: int = SAMPLES_PER_VARIANT,
    seed: int = 0,
    solver_ics: Sequence[float] = PAPER_ICS_RAD,
) -> dict[str, Any]:
    """Search plausible robots for the paper's Figs. 10-13 with the paper's gains.

    Parameters
    ----------
    p : Params
        Everything but the gains, which become the paper's [paper App. A].
    robot : Robot
        The robot whose unknowns are varied (an MJCF file).
    out : Path
        The folder for the files of the module docstring; created.
    progress : callable, optional
        Called once per trunk-COM variant searched and once per solver run.
    samples_per_variant : int
        Latin-hypercube samples of :data:`SCALE_RANGES` per trunk-COM variant.
    seed : int
        The sampler's seed.
    solver_ics : sequence of float
        Initial ankle angles [rad] of the solver comparison.

    Returns
    -------
    dict
        ``n_candidates`` (within the mass range), ``n_plausible_range_kg``, ``counts`` (per
        criterion, how many candidates meet it), ``outcome_counts`` (over every run),
        ``best`` (up to five rows, most criteria met, then least band cost), ``verdict``
        (``"found"`` or ``"not found"``), ``solver`` (per initial angle: the fixed-step and
        the RK45 summary of the best candidate), and ``robot`` (its path).
    """
    from scipy.stats import qmc

    out.mkdir(parents=True, exist_ok=True)
    base = p.with_updates(gain_updates("paper"))
    sampler = qmc.LatinHypercube(d=len(SCALE_RANGES), seed=seed)
    lo = np.array([r[0] for r in SCALE_RANGES.values()])
    hi = np.array([r[1] for r in SCALE_RANGES.values()])
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for zs in TRUNK_COM_HEIGHT_SCALES:
            for xo in TRUNK_COM_X_M:
                variant = robot_variant(robot, zs, xo, Path(tmp))
                unit = sampler.random(samples_per_variant)
                # log-uniform: a scale of 0.5 is as likely as 2
                scales = np.exp(np.log(lo) + unit * (np.log(hi) - np.log(lo)))
                cands = [dict(zip(SCALE_RANGES, map(float, sc), strict=True)) for sc in scales]
                cands = [
                    c
                    for c in cands
                    if PLAUSIBLE_MASS_KG[0] <= _moving_mass(variant, c) <= PLAUSIBLE_MASS_KG[1]
                ]
                trials = [{**c, **ic_updates(ic)} for c in cands for ic in PAPER_ICS_RAD]
                summ = run_trials(base, variant, trials, engine="batch") if trials else []
                n = len(PAPER_ICS_RAD)
                for k, c in enumerate(cands):
                    ss = summ[k * n : (k + 1) * n]
                    rows.append(
                        {
                            "trunk_com_height_scale": zs,
                            "trunk_com_x_m": xo,
                            **c,
                            "moving_mass_kg": _moving_mass(variant, c),
                            **{
                                f"outcome_{ic:+.2f}": s["outcome"]
                                for ic, s in zip(PAPER_ICS_RAD, ss, strict=True)
                            },
                            **{
                                f"ankle_mean_{ic:+.2f}_deg": s.get("ankle_mean_deg")
                                for ic, s in zip(PAPER_ICS_RAD, ss, strict=True)
                            },
                            **judge(ss),
                        }
                    )
                if progress is not None:
                    progress()
        atomic_write(out / "inverse.csv", csv_text(rows))
        ranked = sorted(
            rows, key=lambda r: (-r["n_met"], -r["n_sway"], -r["n_standing"], r["band_cost"])
        )
        best = ranked[:5]
        counts = {c: sum(bool(r[c]) for r in rows) for c in CRITERIA}
        top = best[0] if best else None
        solver = []
        if top is not None:
            variant = robot_variant(
                robot, top["trunk_com_height_scale"], top["trunk_com_x_m"], Path(tmp)
            )
            sc = {k: top[k] for k in SCALE_RANGES}
            short = base.with_updates({"simulation.duration_s": SOLVER_DURATION_S})
            fixed = run_trials(
                short, variant, [{**sc, **ic_updates(ic)} for ic in solver_ics], engine="batch"
            )
            for ic, fs in zip(solver_ics, fixed, strict=True):
                t, q, stop = continuous_run(short, variant, ic, sc)
                solver.append(
                    {
                        "ic": ic,
                        "fixed": fs,
                        "rk45": _summaries_of(t, q, stop, short),
                        "t": t,
                        "q": q,
                    }
                )
                if progress is not None:
                    progress()
    result = {
        "robot": str(robot.path),
        "n_candidates": len(rows),
        "n_plausible_range_kg": list(PLAUSIBLE_MASS_KG),
        "counts": counts,
        "outcome_counts": {
            o: sum(r[f"outcome_{ic:+.2f}"] == o for r in rows for ic in PAPER_ICS_RAD)
            for o in sorted({r[f"outcome_{ic:+.2f}"] for r in rows for ic in PAPER_ICS_RAD})
        },
        "best": best,
        "verdict": "found" if best and best[0]["n_met"] == len(CRITERIA) else "not found",
        "solver": [{k: v for k, v in s.items() if k not in ("t", "q")} for s in solver],
    }
    atomic_write(out / "inverse.json", json.dumps(_jsonable(result), indent=2) + "\n")
    _plot_candidates(rows, out / "inverse_candidates.png")
    if solver:
        _plot_solver(solver, out / "inverse_solver.png")
    return result


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.generic):
        return x.item()
    return x


# --- figures --------------------------------------------------------------------------------


def _plot_candidates(rows: list[dict[str, Any]], path: Path) -> None:
    """Criteria met against moving mass, one dot per candidate, coloured by trunk COM."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for zs in TRUNK_COM_HEIGHT_SCALES:
        sel = [r for r in rows if r["trunk_com_height_scale"] == zs]
        jitter = np.linspace(-0.15, 0.15, len(sel))
        ax.scatter(
            [r["moving_mass_kg"] for r in sel],
            [r["n_met"] + j for r, j in zip(sel, jitter, strict=True)],
            s=10,
            label=f"trunk COM height x{zs:g}",
        )
    ax.set_yticks(range(len(CRITERIA) + 1))
    ax.set_xlabel("moving mass [kg]")
    ax.set_ylabel(f"criteria met (of {len(CRITERIA)})")
    ax.set_title("Inverse reproduction: the paper's gains on plausible robots", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_png(fig, path)


def _plot_solver(solver: list[dict[str, Any]], path: Path) -> None:
    """The best candidate's ankle angle: adaptive RK45 continuous loop (paper: ode45)."""
    plt = pyplot()
    fig, axes = plt.subplots(
        len(solver), 1, figsize=(8, 1.9 * len(solver) + 0.6), sharex=True, squeeze=False
    )
    for ax, s in zip(axes[:, 0], solver, strict=True):
        ax.plot(
            s["t"], s["q"][:, 0], lw=0.8, color="tab:blue", label="ankle, RK45 (ode45) continuous"
        )
        ax.set_title(
            f"initial ankle {s['ic']:+.2f} rad (cf. paper Fig. {PAPER_FIGURE[s['ic']]}); "
            f"fixed step: {s['fixed']['outcome']}, RK45: {s['rk45']['outcome']}",
            fontsize=8,
            loc="left",
        )
        ax.set_ylabel("ankle [deg]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    save_png(fig, path)
