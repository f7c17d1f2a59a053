"""The variants' figures: ``variants_effort.png`` (effort by variant) and
``variants_ankle.png`` (their ankle angles)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from biobalance.experiments.reproduce.claims import EFFORT_METRICS
from biobalance.experiments.reproduce.runs import COMPARED_VARIANTS, FAILED, VariantRun, by_ic
from biobalance.report.figures import pyplot, save_png

__all__ = ["VARIANT_COLOURS", "plot_variants_ankle", "plot_variants_effort"]

VARIANT_COLOURS = {"scheduled": "tab:blue", "constant": "tab:orange", "pid": "tab:purple"}


def plot_variants_effort(runs: list[VariantRun], path: Path) -> None:
    """Both effort metrics, grouped bars per initial condition, one bar per variant.

    A run that did not sway is hatched and labelled with its outcome; an axis whose values
    span more than 50x is logarithmic.

    Parameters
    ----------
    runs : list of VariantRun
        :func:`~.runs.run_variants`' runs.
    path : Path
        The PNG to write (``variants_effort.png``).
    """
    plt = pyplot()
    table = by_ic(runs)
    ics = list(table)
    x = np.arange(len(ics))
    width = 0.8 / len(COMPARED_VARIANTS)
    fig, axes = plt.subplots(1, len(EFFORT_METRICS), figsize=(11, 4), squeeze=False)
    for ax, (key, (words, unit)) in zip(axes[0], EFFORT_METRICS.items(), strict=True):
        values = []
        for k, variant in enumerate(COMPARED_VARIANTS):
            ys = [table[ic][variant].get(key) for ic in ics]
            ys = [np.nan if y is None else y for y in ys]
            values += [y for y in ys if np.isfinite(y) and y > 0]
            offset = (k - (len(COMPARED_VARIANTS) - 1) / 2) * width
            bars = ax.bar(x + offset, ys, width, color=VARIANT_COLOURS[variant], label=variant)
            for bar, ic in zip(bars, ics, strict=True):
                outcome = table[ic][variant]["outcome"]
                if outcome != "sway":
                    bar.set_hatch("//")
                    top = (bar.get_x() + bar.get_width() / 2, bar.get_height())
                    ax.annotate(outcome, top, ha="center", va="bottom", fontsize=7, rotation=90)
        if values and max(values) > 50 * min(values):
            ax.set_yscale("log")
        ax.set_xticks(x, [f"{ic:+.2f}" for ic in ics])
        ax.set_xlabel("initial ankle angle [rad]")
        ax.set_ylabel(f"{words} [{unit}]")
        ax.set_title(f"{words} over the metric window", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Effort by controller variant, same gains (hatched: did not sway)")
    save_png(fig, path)


def plot_variants_ankle(runs: list[VariantRun], path: Path) -> None:
    """Ankle angle [deg] against time [s], the three variants, one panel per initial condition.

    The y range is set by the runs that stayed up, so a fall (to the fall angle) does not
    flatten the sway; a fallen run's line leaves the panel and its legend entry says so.

    Parameters
    ----------
    runs, path
        As :func:`plot_variants_effort`; ``path`` is ``variants_ankle.png``.
    """
    plt = pyplot()
    ics = list(dict.fromkeys(r.ic for r in runs))
    fig, axes = plt.subplots(
        len(ics), 1, figsize=(8, 1.9 * len(ics) + 0.6), sharex=True, squeeze=False
    )
    t_max = max(float(r.t[-1]) for r in runs if r.t.size)
    for ax, ic in zip(axes[:, 0], ics, strict=True):
        up = [r.ankle_deg for r in runs if r.ic == ic and r.summary["outcome"] not in FAILED]
        for r in (r for r in runs if r.ic == ic):
            label = r.variant
            if r.summary["outcome"] in FAILED:
                label += f" ({r.summary['outcome']} at {r.summary['t_end_s']:.2f} s)"
            ax.plot(r.t, r.ankle_deg, color=VARIANT_COLOURS[r.variant], lw=0.8, label=label)
        if up:
            lo = min(float(a.min()) for a in up)
            hi = max(float(a.max()) for a in up)
            pad = 0.1 * max(hi - lo, 0.1)
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_xlim(0.0, t_max)
        ax.set_ylabel("ankle [deg]")
        ax.set_title(f"initial ankle {ic:+.2f} rad", fontsize=9, loc="left")
        ax.legend(loc="upper right", ncols=3, fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Ankle angle by controller variant, same gains")
    save_png(fig, path)
