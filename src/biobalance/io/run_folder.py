"""A run folder: ``trajectory.csv`` (or ``.parquet``), ``ground_reaction.csv`` (fixed feet),
``summary.json``.

Every file is written atomically (:mod:`biobalance.io.atomic`); figures are the report
layer's (:mod:`biobalance.report.figures`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from biobalance import __version__
from biobalance.analysis.outcome import summarize
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.io.atomic import atomic_write
from biobalance.io.out_path import holds_run, write_marker
from biobalance.io.trajectory_csv import table_chunks
from biobalance.trajectory import Trajectory

__all__ = ["ground", "summary_dict", "write_run"]


def summary_dict(traj: Trajectory, p: Params, robot: Robot, engine: str) -> dict[str, Any]:
    """What ``summary.json`` records of any run.

    Parameters
    ----------
    traj : Trajectory
        The run.
    p : Params
        Its parameters (recorded whole).
    robot : Robot
        Its robot (path and sha256 recorded).
    engine : str
        The engine that ran it.

    Returns
    -------
    dict
        :func:`~biobalance.analysis.outcome.summarize`'s keys, then ``stop``, ``engine``,
        ``biobalance_version``, ``robot`` and ``params``.
    """
    return {
        **summarize(traj, p),
        "stop": traj.stop,
        "engine": engine,
        "biobalance_version": __version__,
        "robot": {"path": str(robot.path), "sha256": robot.sha256},
        "params": p.model_dump(),
    }


def ground(traj: Trajectory, p: Params, robot: Robot) -> tuple[np.ndarray | None, dict]:
    """What the floor did (contact) or had to do (fixed feet), and its summary.

    Parameters
    ----------
    traj : Trajectory
        The run.
    p : Params
        Its parameters (``plant.friction``).
    robot : Robot
        Its robot.

    Returns
    -------
    reaction : numpy.ndarray or None
        Fixed feet: the weld's reaction per sample, F_x [N], F_z [N], x_cop [m]
        (:func:`~biobalance.analysis.ground.fixed_feet_reaction`); None with contact (the
        log has the foot forces) or an empty log.
    summary : dict
        :func:`~biobalance.analysis.ground.contact_summary` or
        :func:`~biobalance.analysis.ground.reaction_summary` (empty for an empty log).
    """
    from biobalance.analysis import ground as g

    if traj.meta.get("feet", "fixed") == "contact":
        return None, g.contact_summary(traj, p.plant.friction)
    if traj.log.shape[0] == 0:
        return None, {}
    reaction = g.fixed_feet_reaction(traj, robot, p)
    return reaction, g.reaction_summary(reaction, traj.t, g.sole_extent(robot), p.plant.friction)


def write_run(
    out: Path,
    traj: Trajectory,
    p: Params,
    robot: Robot,
    engine: str = "compiled",
    fmt: str = "csv",
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write a run folder: ``trajectory.csv``, ``summary.json`` and the ground reaction.

    With contact the CSV also carries the feet's forces (plant columns); with fixed feet the
    reaction the weld had to supply goes to ``ground_reaction.csv`` (t, F_x, F_z, x_cop),
    so that trajectory.csv keeps exactly the controller's columns. Every file is written
    atomically.

    Parameters
    ----------
    out : pathlib.Path
        The folder (created if needed).
    traj : Trajectory
        The run.
    p : Params
        Its parameters.
    robot : Robot
        Its robot.
    engine : str, optional
        The engine that ran it, recorded in the summary (default "compiled").
    fmt : {"csv", "parquet"}, optional
        The log as ``trajectory.csv`` (default) or ``trajectory.parquet`` (same columns,
        :mod:`biobalance.io.trajectory_parquet`).
    extra : mapping, optional
        More keys for ``summary.json`` (JSON-serialisable), added last: e.g. the emulator's
        verdict on what its robot did.

    Returns
    -------
    dict
        The summary written to ``summary.json``: :func:`summary_dict`, then ``feet``,
        ``actuators``, the twin's servo options and command rate [Hz], the cable's maximum
        and mean tension [N], and the ground summary (:func:`ground`).
    """
    from biobalance.analysis.ground import REACTION_COLUMNS

    reaction, floor = ground(traj, p, robot)
    summary = summary_dict(traj, p, robot, engine)
    summary["feet"] = traj.meta.get("feet", "fixed")
    summary["actuators"] = traj.meta.get("actuators", "muscles")
    if "servo_options" in traj.meta:
        summary["servo_options"] = traj.meta["servo_options"]
        summary["command_rate_hz"] = traj.meta["command_rate_hz"]
    if traj.has("suspension_tension_N"):
        tension = traj["suspension_tension_N"]
        summary["suspension_tension_max_N"] = float(tension.max())
        summary["suspension_tension_mean_N"] = float(tension.mean())
    summary.update(floor)
    summary.update(extra or {})
    if not holds_run(out):  # a folder biobalance wrote: --overwrite may replace it later
        write_marker(out, "biobalance")
    if fmt == "parquet":
        from biobalance.io.trajectory_parquet import write_trajectory_parquet

        write_trajectory_parquet(out / "trajectory.parquet", traj, summary)
    elif fmt == "csv":
        atomic_write(out / "trajectory.csv", table_chunks(traj.log, traj.columns))
    else:
        raise ValueError(f"unknown log format {fmt!r}")
    if reaction is not None:
        table = table_chunks(np.column_stack([traj.t, reaction]), ("t", *REACTION_COLUMNS))
        atomic_write(out / "ground_reaction.csv", table)
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
