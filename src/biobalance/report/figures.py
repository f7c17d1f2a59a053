"""Figures: what every one shares (the joints' colours of the paper's plots, pyplot, the PNG
writer), and the ones in the paper's style: angles in degrees against seconds, ankle blue, knee
red, hip green (Figs. 10-13); the gain multiplier (Fig. 3); the ankle torque watched in
Section 3.3."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.params import JOINTS, Params
from biobalance.control.gain_schedule import gain_multiplier_deg
from biobalance.io.atomic import atomic_write
from biobalance.trajectory import Trajectory

__all__ = [
    "JOINT_COLOURS",
    "plot_ankle_torque",
    "plot_gain_multiplier",
    "plot_trajectory",
    "pyplot",
    "save_png",
]

# The paper's Figs. 10-13: ankle blue, knee red, hip green.
JOINT_COLOURS = {"ankle": "tab:blue", "knee": "tab:red", "hip": "tab:green"}


def pyplot() -> Any:
    """``matplotlib.pyplot``, on the Agg backend unless pyplot was already imported, imported
    on first use so that commands which draw nothing do not pay for it.

    Returns
    -------
    module
        ``matplotlib.pyplot``.
    """
    import sys

    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        # Files only, no display needed; but a user (a notebook) who already chose a backend
        # by importing pyplot keeps it, so their own plt.show() still draws.
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: Path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` as PNG (atomically, tight bounding box) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        A pyplot figure (:func:`pyplot`); closed afterwards.
    path : Path
        The file to write.
    dpi : int
        Dots per inch (a figure's size is in inches).
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    atomic_write(path, buf.getvalue())


def plot_trajectory(traj: Trajectory, path: Path, title: str) -> None:
    """``trajectory.png``: joint angles [deg] and ankle torque [N m] against time [s].

    Parameters
    ----------
    traj : Trajectory
        The run.
    path : Path
        The PNG to write.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, (ax, axt) = plt.subplots(
        2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    q = np.degrees(traj["q"])
    for j, name in enumerate(JOINTS):
        ax.plot(traj.t, q[:, j], color=JOINT_COLOURS[name], lw=0.9, label=name)
    ax.set_ylabel("joint angle [deg]")
    ax.set_title(title)
    ax.legend(loc="upper right", ncols=3, fontsize=8)
    ax.grid(alpha=0.3)
    axt.plot(traj.t, traj["tau"][:, 0], color=JOINT_COLOURS["ankle"], lw=0.8)
    axt.set_ylabel("ankle torque [N m]")
    axt.set_xlabel("time [s]")
    axt.grid(alpha=0.3)
    save_png(fig, path)


def plot_gain_multiplier(p: Params, path: Path) -> None:
    """Eq. 4's gain multiplier G over joint angle errors of +-2 deg (the paper's Fig. 3).

    Parameters
    ----------
    p : Params
        Its ``controller.schedule_slope_per_deg`` and ``schedule_half_width_deg``.
    path : Path
        The PNG to write.
    """
    plt = pyplot()
    c = p.controller
    x = np.linspace(-2.0, 2.0, 801)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(
        x, gain_multiplier_deg(x, c.schedule_slope_per_deg, c.schedule_half_width_deg), color="k"
    )
    ax.set_xlabel("joint angle error [deg]")
    ax.set_ylabel("gain multiplier G")
    ax.set_title("Gain multiplication factor, Eq. 4 (paper Fig. 3)")
    ax.grid(alpha=0.3)
    save_png(fig, path)


def plot_ankle_torque(runs: Sequence[tuple[str, Trajectory]], path: Path, title: str) -> None:
    """The ankle torque [N m] of several runs against time [s], one panel each.

    Parameters
    ----------
    runs : sequence of (str, Trajectory)
        Each panel's label and run.
    path : Path
        The PNG to write.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, axes = plt.subplots(
        len(runs), 1, figsize=(8, 1.8 * len(runs) + 0.6), sharex=True, squeeze=False
    )
    for ax, (label, traj) in zip(axes[:, 0], runs, strict=True):
        ax.plot(traj.t, traj["tau"][:, 0], color=JOINT_COLOURS["ankle"], lw=0.7)
        ax.set_ylabel("N m")
        ax.set_title(label, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title)
    save_png(fig, path)
