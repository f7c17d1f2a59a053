"""What a sweep reports: the heat map (``heatmap.png``) and ``summary.md``.

The heat map shows, per cell of the two map axes, the fraction of trials with one outcome
(or a metric's mean), all other axes aggregated; the paper's gains are marked where the map
axes are gains. The summary gives the trials per outcome and the sway fraction with its 95 %
Wilson interval, overall and per grid level or per quartile of a random axis. A sweep of the
actuator twin adds the fraction that stands (not fallen, feet down, |ankle| within the
criterion) with its Wilson interval, the failure modes, the failure rate per quartile of
each unknown, a logistic fit of failure on all of them (:mod:`~biobalance.experiments.sweep.
failures`) and ``stands.png`` over the two most telling unknowns.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biobalance.experiments.paper import PAPER_GAINS
from biobalance.experiments.sweep.columns import arrow
from biobalance.experiments.sweep.failures import (
    MIN_FAILURES,
    RIDGE,
    binned_rates,
    logistic_fit,
    plot_stands,
    telling_axes,
)
from biobalance.experiments.sweep.spec import Range
from biobalance.experiments.sweep.stats import wilson_interval
from biobalance.experiments.sweep.store import read_table
from biobalance.report.figures import pyplot, save_png
from biobalance.report.format import fmt

if TYPE_CHECKING:
    from biobalance.config.robot import Robot
    from biobalance.experiments.sweep.result import SweepResult
    from biobalance.experiments.sweep.spec import Sweep

__all__ = ["map_grid", "plot_heatmap", "robot_markdown", "summary_markdown"]

HEATMAP_DPI = 110
HEATMAP_NAMED_AXES = 4  # [estimate] more names than this make the title wider than the map


def _floats(column: Any) -> np.ndarray:
    """An Arrow column as floats, a null as NaN."""
    return np.array([np.nan if v is None else v for v in column.to_pylist()], dtype=float)


def _cells(sweep: Sweep, t: Any, key: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """(cell index per trial, cell edges or values, categorical?) for one map axis of ``t``."""
    values = np.asarray(t[key].to_numpy(zero_copy_only=False), dtype=float)
    if sweep.trials.grid is not None:
        levels = np.array(sorted(sweep.trials.grid[key]), dtype=float)
        return np.searchsorted(levels, values), levels, True
    bins = sweep.map.bins
    lo, hi = float(np.min(values)), float(np.max(values))
    spec_range = sweep.spec.random.axes.get(key) if sweep.spec.random else None
    if isinstance(spec_range, Range):  # not a Choice
        lo, hi = spec_range.low, spec_range.high
    if key in sweep.trials.log_axes:
        edges = np.geomspace(lo, hi, bins + 1)
    else:
        edges = np.linspace(lo, hi, bins + 1) if hi > lo else np.array([lo - 0.5, lo + 0.5])
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
    return index, edges, False


def map_grid(sweep: Sweep, results: Path) -> dict[str, Any]:
    """The heat map's numbers.

    Parameters
    ----------
    sweep : Sweep
        The spec (its ``map`` set).
    results : Path
        Its ``results.parquet``.

    Returns
    -------
    dict
        ``value`` (ny, nx): per cell the fraction with the map's outcome, or the metric's
        mean (NaN for an empty cell); ``count`` (ny, nx): the trials per cell; ``x``, ``y``:
        a grid's levels or a random axis's bin edges; ``categorical``: True for a grid.
    """
    m = sweep.map
    col = m.metric or ("stands" if m.outcome == "stands" else "outcome")
    t = read_table(results, dict.fromkeys([m.x, m.y, col]))
    if m.metric is None and col == "stands":
        z = np.array([bool(v) for v in t[col].to_pylist()], dtype=float)
    elif m.metric is None:
        z = np.array([o == m.outcome for o in t[col].to_pylist()], dtype=float)
    else:
        z = _floats(t[col])
    ix, xe, categorical = _cells(sweep, t, m.x)
    iy, ye, _ = _cells(sweep, t, m.y)
    shape = (len(ye), len(xe)) if categorical else (len(ye) - 1, len(xe) - 1)
    total = np.zeros(shape)
    count = np.zeros(shape)
    ok = np.isfinite(z)
    np.add.at(total, (iy[ok], ix[ok]), z[ok])
    np.add.at(count, (iy[ok], ix[ok]), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return {"value": value, "count": count, "x": xe, "y": ye, "categorical": categorical}


def _paper_position(levels: np.ndarray, value: float, categorical: bool) -> float | None:
    """Where the paper's value sits on an axis (cell index for a grid), None if outside."""
    lo, hi = float(levels.min()), float(levels.max())
    if not lo - 1e-9 * abs(lo) <= value <= hi + 1e-9 * abs(hi):
        return None
    if not categorical:
        return value
    return float(np.interp(value, levels, np.arange(len(levels))))


# Which of the paper's four gains (Kp ankle, knee, hip; Kd/Kp) a map axis is.
_GAIN_OF = {
    "kp_ankle": "kp0",
    "controller.kp[0]": "kp0",
    "kp_knee": "kp1",
    "controller.kp[1]": "kp1",
    "kp_hip": "kp2",
    "controller.kp[2]": "kp2",
    "controller.kd_over_kp": "kd",
}


def _paper_label(sweep: Sweep) -> str:
    """The marker's legend: the whole paper gain set where the gains off the map are the
    paper's too, else only the paper's values of the two map axes."""
    m = sweep.map
    c = sweep.base.controller
    fixed = {"kp0": c.kp[0], "kp1": c.kp[1], "kp2": c.kp[2], "kd": c.kd_over_kp}
    paper = {_GAIN_OF[k]: v for k, v in PAPER_GAINS.items()}
    on_map = {_GAIN_OF.get(m.x), _GAIN_OF.get(m.y)}
    varied = {_GAIN_OF.get(k) for k in sweep.trials.columns if k not in (m.x, m.y)}
    varied |= {"kp0", "kp1", "kp2"} if "controller.kp" in sweep.trials.columns else set()
    others_paper = all(
        g in on_map or (g not in varied and math.isclose(fixed[g], paper[g])) for g in paper
    )
    if others_paper:
        return (
            f"paper's gains (Kp {paper['kp0']:g}, {paper['kp1']:g}, {paper['kp2']:g}; "
            f"Kd/Kp {paper['kd']:g})"
        )
    return f"paper's value of {' and '.join(k for k in (m.x, m.y) if k in PAPER_GAINS)}"


def _label_cells(ax: Any, value: np.ndarray, dark_text: bool) -> None:
    """Each grid cell's value written on it (white on dark cells)."""
    for (r, c), v in np.ndenumerate(value):
        if np.isfinite(v):
            colour = "white" if (dark_text or v < 0.6) else "black"
            ax.text(c, r, f"{v:.2f}", ha="center", va="center", fontsize=7, color=colour)


def _hardware_gains(sweep: Sweep) -> dict[str, float] | None:
    """A twin sweep's hardware-file gains by map key (its ``[control]`` kp, kd_over_kp), the
    ones its realisation runs with; None without a twin or where the file carries none."""
    twin = sweep.twin
    if twin is None or not twin.hardware.control.gain_updates():
        return None
    c = twin.hardware.control
    keys = {"kp0": c.kp[0], "kp1": c.kp[1], "kp2": c.kp[2], "kd": c.kd_over_kp}
    return {k: keys[g] for k, g in _GAIN_OF.items()}


def _mark_paper(ax: Any, sweep: Sweep, g: dict[str, Any]) -> None:
    """The reference gains on the map: a star where both axes are gains, a line where one is.

    The paper's gains (Fig. 4's muscle model), or on a twin sweep whose hardware file carries
    its realisation's gains those (the paper's mean something else in the equilibrium
    realisation, docs/formats.md, "The hardware file").
    """
    m = sweep.map
    shipped = _hardware_gains(sweep)
    ref = PAPER_GAINS if shipped is None else shipped
    px, py = ref.get(m.x), ref.get(m.y)
    pos_x = _paper_position(g["x"], px, g["categorical"]) if px is not None else None
    pos_y = _paper_position(g["y"], py, g["categorical"]) if py is not None else None
    if shipped is None:
        label = _paper_label(sweep)
    else:
        name = sweep.twin.hardware_path.name
        values = ", ".join(f"{k} {ref[k]:g}" for k in (m.x, m.y) if k in ref)
        label = f"{name}'s [control] gains ({values})"
    if pos_x is not None and pos_y is not None:
        ax.plot([pos_x], [pos_y], marker="*", ms=18, mfc="red", mec="white", ls="", label=label)
    elif pos_x is not None:
        ax.axvline(pos_x, color="red", ls="--", label=label)
    elif pos_y is not None:
        ax.axhline(pos_y, color="red", ls="--", label=label)
    else:
        return
    # Below the axes, not on them: inside, the legend covered the map's top row of cells.
    # (save_png's tight bounding box keeps it in the figure.)
    ax.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16 if g["categorical"] else -0.11),
        fontsize=8,
        frameon=False,
    )


def plot_heatmap(results: Path, sweep: Sweep, path: Path) -> None:
    """Draw the heat map of :func:`map_grid`.

    Parameters
    ----------
    results : Path
        The sweep's ``results.parquet``.
    sweep : Sweep
        The spec (its ``map`` set).
    path : Path
        The PNG to write (110 dpi, atomically).
    """
    plt = pyplot()
    from matplotlib.ticker import NullFormatter

    m = sweep.map
    g = map_grid(sweep, results)
    value = g["value"]
    fig, ax = plt.subplots(figsize=(7.5, 5.8))
    label = f"fraction '{m.outcome}'" if m.metric is None else f"mean {m.metric}"
    vmin, vmax = (0.0, 1.0) if m.metric is None else (None, None)
    if g["categorical"]:
        im = ax.imshow(value, origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(g["x"])), [f"{v:g}" for v in g["x"]], rotation=45)
        ax.set_yticks(range(len(g["y"])), [f"{v:g}" for v in g["y"]])
        if value.size <= 400:
            _label_cells(ax, value, dark_text=m.metric is not None)
    else:
        im = ax.pcolormesh(g["x"], g["y"], value, cmap="viridis", vmin=vmin, vmax=vmax)
        ax.set_facecolor("0.85")  # cells without trials
        if m.x in sweep.trials.log_axes:
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
        if m.y in sweep.trials.log_axes:
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(NullFormatter())
    fig.colorbar(im, ax=ax, label=label)
    _mark_paper(ax, sweep, g)
    ax.set_xlabel(m.x)
    ax.set_ylabel(m.y)
    others = [k for k in sweep.trials.columns if k not in (m.x, m.y)]
    title = f"{label} over {len(sweep.trials)} trials"
    if len(others) > HEATMAP_NAMED_AXES:  # a Monte Carlo's dozens of unknowns: count them
        title += f"\n(aggregated over the {len(others)} other axes, listed in summary.md)"
    elif others:
        title += f"\n(aggregated over {', '.join(others)})"
    ax.set_title(title, fontsize=10)
    save_png(fig, path, dpi=HEATMAP_DPI)


def _groups(sweep: Sweep, key: str, values: list[Any]) -> list[tuple[str, list[int]]]:
    """(label, trial rows) per grid level of an axis, or per quartile of a random one."""
    if sweep.trials.grid is not None:
        return [
            (fmt(level, 4, spec="g"), [i for i, v in enumerate(values) if v == level])
            for level in sweep.trials.grid[key]
        ]
    arr = np.array(values, dtype=float)
    edges = np.quantile(arr, [0, 0.25, 0.5, 0.75, 1.0])
    groups = []
    for q in range(4):
        sel = (arr >= edges[q]) & ((arr < edges[q + 1]) if q < 3 else (arr <= edges[4]))
        label = f"[{edges[q]:.4g}, {edges[q + 1]:.4g}{')' if q < 3 else ']'}"
        groups.append((label, list(np.flatnonzero(sel))))
    return groups


def summary_markdown(
    sweep: Sweep, r: SweepResult, results: Path, robot: Robot | None = None
) -> str:
    """The text of ``summary.md``.

    Parameters
    ----------
    sweep : Sweep
        The spec.
    r : SweepResult
        The sweep's counts and interval.
    results : Path
        Its ``results.parquet`` (for the per-axis breakdown).
    robot : Robot, optional
        The sweep's robot (a twin sweep's stiffness budget).

    Returns
    -------
    str
        Markdown: the trials per outcome, the sway fraction with its 95 % Wilson interval,
        the same per grid level or per quartile of each random axis (its noise seeds left
        out), and the heat map where there is one.
    """
    lo, hi = r.interval
    frac = r.sway / r.n_trials if r.n_trials else float("nan")
    lines = [
        f"# Sweep: {sweep.path.name}",
        "",
        f"- spec hash: `{sweep.spec_hash[:16]}`",
        f"- trials: {r.n_trials} ({'grid' if sweep.trials.grid is not None else 'random'}; "
        f"axes: {', '.join(sweep.trials.columns)})",
        f"- simulation: {sweep.base.simulation.duration_s:g} s per trial, "
        f"controller `{sweep.base.controller.variant}`",
        "",
        "## Outcomes",
        "",
        "| outcome | trials | fraction |",
        "|---|---:|---:|",
    ]
    for o, c in r.outcomes.items():
        lines.append(f"| {o} | {c} | {c / r.n_trials:.3f} |" if r.n_trials else f"| {o} | 0 | - |")
    lines += [
        "",
        f"**Fraction that sway: {frac:.3f} ({r.sway} of {r.n_trials}); "
        f"95 % Wilson interval [{lo:.3f}, {hi:.3f}].**",
        "",
        "The Wilson score interval: with p = k/n and z = 1.96, centre = (p + z^2/2n) / "
        "(1 + z^2/n), half-width = z / (1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2).",
        "",
    ]
    t = read_table(results, [*sweep.trials.columns, "outcome"])
    sway = np.array([o == "sway" for o in t["outcome"].to_pylist()])
    lines += ["## Sway fraction per axis", ""]
    for key in sweep.trials.columns:
        if key == "disturbances.noise_seed" and sweep.trials.grid is None:
            continue
        lines += [
            f"### {key}",
            "",
            "| value | trials | sway | 95 % interval |",
            "|---|---:|---:|---|",
        ]
        for name, members in _groups(sweep, key, t[key].to_pylist()):
            if not members:
                continue
            k = int(sway[members].sum())
            a, b = wilson_interval(k, len(members))
            lines.append(
                f"| {name} | {len(members)} | {k / len(members):.3f} | [{a:.3f}, {b:.3f}] |"
            )
        lines.append("")
    if sweep.twin is not None:
        lines += robot_markdown(sweep, results, results.parent / "stands.png", robot)
    if r.heatmap is not None:
        lines += ["## Heat map", "", f"![heat map]({r.heatmap.name})", ""]
    return "\n".join(lines)


def _paired_lines(results: Path, stands: np.ndarray) -> list[str]:
    """The controller-off pairing's counts with their Wilson intervals (SPEC 7), or, for a
    sweep run without it, a line saying that its stands are not labelled."""
    _, pq = arrow()
    if "stands_off" not in pq.read_schema(results).names:
        return [
            "",
            "Not paired with the controller off (twin key `controller_off = false`): these "
            "stands do not say whether the controller or the springs held the robot up.",
        ]
    t = read_table(results, ["stands_off", "balanced", "held"])
    n = len(stands)
    count = {c: sum(bool(v) for v in t[c].to_pylist()) for c in t.column_names}
    rows = [
        ("balanced by the controller (stands; falls with it off)", count["balanced"]),
        ("held by the springs (stands either way)", count["held"]),
        ("stands with the controller off", count["stands_off"]),
    ]
    lines = [
        "",
        "Every trial was run again with the controller off (the same draw and noise seed):",
        "",
        "| the same trials | trials | fraction | 95 % Wilson interval |",
        "|---|---:|---:|---|",
    ]
    for label, k in rows:
        a, b = wilson_interval(k, n) if n else (0.0, 1.0)
        lines.append(f"| {label} | {k} | {k / n if n else float('nan'):.3f} | [{a:.3f}, {b:.3f}] |")
    if count["held"] > count["balanced"]:
        what = (
            "Most of the trials that stand also stand with the controller off: the springs, "
            "not the controller, hold this robot up."
        )
    elif count["balanced"]:
        what = (
            "Most of the trials that stand fall with the controller off: the controller "
            "balances this robot."
        )
    else:
        what = "No trial is balanced by the controller."
    return [*lines, "", what]


def robot_markdown(
    sweep: Sweep, results: Path, figure: Path, robot: Robot | None = None
) -> list[str]:
    """The robot part of a twin sweep's ``summary.md``; draws ``figure`` (``stands.png``).

    Parameters
    ----------
    sweep : Sweep
        The spec (``twin`` set).
    results : Path
        Its ``results.parquet``.
    figure : Path
        The PNG to draw.
    robot : Robot, optional
        The sweep's robot: given, the stiffness budget of the twin's hardware on it.

    Returns
    -------
    list of str
        Markdown lines: the fraction standing with its 95 % Wilson interval, the failure
        modes, the same trials with the controller off (balanced by the controller, held by
        the springs, each with its interval) and the stiffness budget,
        the failure rate per quartile (or level) of each unknown, the logistic fit,
        the figure.
    """
    twin = sweep.twin
    cols = [k for k in sweep.trials.columns if k != "disturbances.noise_seed"]  # not an unknown
    t = read_table(results, [*cols, "stands", "failure", "ankle_abs_max_deg", "ankle_rms_late_deg"])
    stands = np.array([bool(v) for v in t["stands"].to_pylist()])
    failure = [f or "" for f in t["failure"].to_pylist()]
    n, k = len(stands), int(stands.sum())
    lo, hi = wilson_interval(k, n) if n else (0.0, 1.0)
    lines = [
        "## Standing (the robot's criterion)",
        "",
        f"Twin: {twin.hardware_path.name}, realisation `{twin.realisation}`, feet "
        f"{sweep.base.plant.feet}, sensing {'on' if twin.sensing else 'off'}, stall torque "
        f"{'on' if twin.stall else 'off'}. Stands = not fallen, no heel or toe lifted and no "
        f"slide over 1 mm, |ankle| <= {twin.stand_ankle_deg:g} deg over the whole run."
        + (
            ""
            if twin.physical_path is None
            else f" Physical robot: {twin.physical_path} (its deviations, the drawn unknowns "
            "on top); the pipeline believes the hardware file."
        ),
        "",
        f"**Fraction that stands: {k / n if n else float('nan'):.3f} ({k} of {n}); "
        f"95 % Wilson interval [{lo:.3f}, {hi:.3f}].**",
        "",
        "| failure | trials |",
        "|---|---:|",
    ]
    for label in sorted(set(failure) - {""}):
        lines.append(f"| {label} | {failure.count(label)} |")
    if k == n:
        lines.append("| (none) | 0 |")
    lines += _paired_lines(results, stands)
    if robot is not None:
        from biobalance.hardware.stiffness import budget_lines, stiffness_budget

        lines += [
            "",
            f"### Stiffness budget ({twin.hardware_path.name} on {robot.path.name}, nominal)",
            "",
            *budget_lines(stiffness_budget(twin.hardware, robot, twin.realisation).as_dict()),
        ]
    amax, rms = _floats(t["ankle_abs_max_deg"]), _floats(t["ankle_rms_late_deg"])
    up = stands
    if up.any():
        lines += [
            "",
            f"Trials that stand: max |ankle| median {np.nanmedian(amax[up]):.2f}, worst "
            f"{np.nanmax(amax[up]):.2f} deg; late rms sway median {np.nanmedian(rms[up]):.2f}, "
            f"worst {np.nanmax(rms[up]):.2f} deg.",
        ]
    failed = ~stands
    values = {c: np.asarray(t[c].to_pylist(), dtype=float) for c in cols}
    grid, choices = sweep.trials.grid, sweep.trials.choice_axes
    levels = {c: grid[c] if grid is not None else choices.get(c) for c in cols}
    rates = {c: binned_rates(values[c], failed, levels[c]) for c in cols}
    fit = logistic_fit(np.column_stack([values[c] for c in cols]), failed) if cols else None
    order = telling_axes(cols, fit, values, failed)
    lines += [
        "",
        "### Failure rate per quartile of each unknown",
        "",
        "Most telling first (by the logistic fit's |z| where there is one, else by "
        "|mean over the failures - mean over the rest| / sd). Cells: failure rate "
        "(failures / trials) per quartile of the draws, or per level.",
        "",
        "| unknown | bin 1 | bin 2 | bin 3 | bin 4 | logistic coef per SD | z |",
        "|---|---|---|---|---|---:|---:|",
    ]
    for c in order:
        cells = [f"{b['label']}: {b['rate']:.3f} ({b['failures']}/{b['n']})" for b in rates[c]]
        cells = (cells + [""] * 4)[: max(4, len(cells))]
        if fit is not None:
            i = cols.index(c)
            coef, z = f"{fit['coef'][i]:+.2f}", f"{fit['z'][i]:+.1f}"
        else:
            coef = z = "-"
        lines.append(f"| {c} | " + " | ".join(cells) + f" | {coef} | {z} |")
    lines.append("")
    if fit is None:
        lines += [
            f"No logistic fit: fewer failures (or successes) than {MIN_FAILURES} or than "
            f"the {len(cols)} unknowns.",
            "",
        ]
    else:
        lines += [
            "Logistic fit: log-odds of failing = intercept + sum coef_i (x_i - mean_i) / sd_i "
            f"over every unknown (weak ridge {RIDGE:g}); |z| > 2 marks an unknown "
            "that changes the failure rate beyond chance.",
            "",
        ]
    if len(order) >= 2:
        xk, yk = order[0], order[1]
        plot_stands(
            values[xk],
            values[yk],
            failure,
            (xk, yk),
            f"{k} of {n} stand ({k / n:.1%}, 95 % CI {lo:.1%}-{hi:.1%}) over the two most "
            "telling unknowns",
            figure,
        )
        lines += [f"![stands]({figure.name})", ""]
    return lines
