"""The paper's experiment (Sections 3.3 and 4): four initial ankle angles, one gain set.

``reproduce(out)`` writes, under ``out``:

- ``fig03_gain_multiplier.png``                 Eq. 4 (paper Fig. 3)
- ``paper_gains/ic_<+0.01>/``                   each run with the paper's gains: trajectory.csv,
                                                summary.json, trajectory.png (Figs. 10-13 style)
- ``paper_gains/ankle_torque.png``              the ankle torque of the four runs
- ``gain_search.csv``                           every grid point of :mod:`gain_search`
- ``found_gains/...``                           the same for the searched gain set, if any
- ``sampled_muscles/``                          one run with the muscle model inside the 1 kHz
                                                loop (as on the robot), for the report
- ``variants.csv``                              the controller variants ``scheduled``,
                                                ``constant`` and ``pid`` at the four initial
                                                conditions, all with the same gains (the
                                                searched set, else the paper's): the energy
                                                claim and the integral term's effect
- ``variants_effort.png``, ``variants_ankle.png`` their effort and ankle angles
- ``variants_like_for_like.csv``                the same at lower knee gains, when constant gain
                                                falls at every initial condition and
                                                :func:`like_for_like_gains` finds some
- ``variants_matched.csv``                       the energy claim at matched mean lean: each
                                                scheduled run beside the constant-gain run
                                                that leans the same (docs/model.md)
- ``on_robot.png``, ``on_robot.csv``             the section "On the robot": the paper's
                                                torque realisation against the equilibrium
                                                one in the actuator twin with contact
                                                (:mod:`.on_robot`; skipped with
                                                ``on_robot=False``)
- ``report.md``                                 the runs' metrics beside the paper's claims,
                                                every number computed from the robot, the
                                                parameters and the runs

The modules, in the order :func:`reproduce` uses them:

- :mod:`.runs`       running the runs, each through ``experiments.trials.run_trials``
- :mod:`.claims`     judging the paper's claims against them
- :mod:`.markdown`   ``report.md``
- :mod:`.tables`     ``variants.csv``
- :mod:`.plots`      ``variants_effort.png``, ``variants_ankle.png``
- :mod:`.on_robot`   the section "On the robot", ``on_robot.png``, ``on_robot.csv``
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.gain_search import GRID, grid_points, search
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.experiments.reproduce.claims import like_for_like_possible
from biobalance.experiments.reproduce.markdown import report
from biobalance.experiments.reproduce.on_robot import (
    n_robot_runs,
    robot_duration,
    run_on_robot,
    write_on_robot,
)
from biobalance.experiments.reproduce.plots import plot_variants_ankle, plot_variants_effort
from biobalance.experiments.reproduce.runs import (
    COMPARED_VARIANTS,
    ExperimentRuns,
    VariantRun,
    like_for_like_gains,
    matched_lean,
    run_sampled,
    run_sampled_off,
    run_set,
    run_variants,
)
from biobalance.experiments.reproduce.tables import matched_csv, variants_csv
from biobalance.io.atomic import atomic_write
from biobalance.report.figures import plot_gain_multiplier
from biobalance.report.format import csv_text

__all__ = ["VariantRun", "like_for_like_gains", "n_tasks", "reproduce"]


def n_tasks(on_robot: bool = True) -> int:
    """Units of work :func:`reproduce` reports to its progress callback.

    Parameters
    ----------
    on_robot : bool
        Count the section "On the robot"'s runs.

    Returns
    -------
    int
        Runs with the paper's gains, grid points of the default search, runs with the searched
        gains, the two sampled-muscles runs, the variants' runs and the twin runs of "On the
        robot".
    """
    return (
        2 * len(PAPER_ICS_RAD)
        + len(grid_points(GRID))
        + 2
        + len(COMPARED_VARIANTS) * len(PAPER_ICS_RAD)
        + (n_robot_runs() if on_robot else 0)
    )


def reproduce(
    p: Params,
    robot: Robot,
    out: Path,
    progress: Callable[[], None] | None = None,
    grid: dict | None = None,
    hardware: Path | None = None,
    on_robot: bool = True,
) -> dict[str, Any]:
    """Run the experiment and write everything listed in the module docstring.

    Parameters
    ----------
    p : Params
        The paper's parameters (its gains; ``simulation.duration_s`` sets every run's length).
    robot : Robot
        The robot file.
    out : Path
        The folder to write; created.
    progress : callable, optional
        Called once per unit of :func:`n_tasks` (a run, or a grid point of the search).
    grid : dict, optional
        The search grid (default: :data:`~biobalance.experiments.gain_search.GRID`).
    hardware : Path, optional
        The hardware file of the section "On the robot" (default: the paper's, three Pololu
        8-servo controllers, ``pololu-ssc``).
    on_robot : bool
        Run and write the section "On the robot" (:mod:`.on_robot`).

    Returns
    -------
    dict
        ``paper``: the four summaries with the paper's gains; ``best``: the searched
        ``Gains`` or None; ``found``: the four summaries with it or None; ``variants``:
        one dict per variant run (``ic`` [rad], ``variant``, the summary); ``like_for_like``:
        the same at the like-for-like gains, or None; ``matched``: the matched-lean
        comparison (list of ``MatchedRun``); ``on_robot``: the section's ``OnRobot`` or None.
    """
    from biobalance.hardware.config import example_path, load_hardware

    hw_path = hardware or example_path("pololu-ssc")
    hw = load_hardware(hw_path) if on_robot else None  # bad input before any run
    out.mkdir(parents=True, exist_ok=True)
    grid = grid or GRID
    plot_gain_multiplier(p, out / "fig03_gain_multiplier.png")
    paper_runs = run_set(p, robot, out / "paper_gains", "paper's gains", progress)
    best, rows = search(p, robot, grid, progress)
    atomic_write(out / "gain_search.csv", csv_text(rows))
    found_runs = None
    if best is not None:
        found_runs = run_set(
            p.with_updates(best.updates()), robot, out / "found_gains", "searched gains", progress
        )
    sampled = run_sampled(p, robot, out / "sampled_muscles", progress)
    sampled_off = run_sampled_off(p, robot, progress)
    variant_p = p.with_updates(best.updates()) if best is not None else p
    variants = run_variants(variant_p, robot, progress)
    atomic_write(out / "variants.csv", variants_csv(variants))
    plot_variants_effort(variants, out / "variants_effort.png")
    plot_variants_ankle(variants, out / "variants_ankle.png")
    fair_p = fair = None
    if not like_for_like_possible(variants):  # constant gain fell: compare where it can stand
        fair_p = like_for_like_gains(variant_p, robot)
        if fair_p is not None:
            fair = run_variants(fair_p, robot)
            atomic_write(out / "variants_like_for_like.csv", variants_csv(fair))
    # The energy claim at matched behaviour: the constant-gain robot needs a knee gain at
    # which it stands (the like-for-like one when the compared one falls).
    knee = (fair_p or variant_p).controller.kp[1]
    matched = matched_lean(variant_p, robot, variants, knee)
    atomic_write(out / "variants_matched.csv", matched_csv(matched))
    robot_runs = None
    if hw is not None:
        robot_runs = run_on_robot(
            p, robot, hw, hw_path.name, robot_duration(p.simulation.duration_s), progress
        )
        write_on_robot(robot_runs, out)
    runs = ExperimentRuns(
        paper_runs,
        best,
        rows,
        found_runs,
        sampled,
        variant_p,
        variants,
        fair_p,
        fair,
        sampled_off,
        matched,
        dict(grid),
        robot_runs,
    )
    atomic_write(out / "report.md", report(p, robot, runs))
    return {
        "paper": [s for _, _, s in paper_runs],
        "best": best,
        "found": [s for _, _, s in found_runs] if found_runs else None,
        "variants": [{"ic": r.ic, "variant": r.variant, **r.summary} for r in variants],
        "like_for_like": (
            [{"ic": r.ic, "variant": r.variant, **r.summary} for r in fair] if fair else None
        ),
        "matched": matched,
        "on_robot": robot_runs,
    }
