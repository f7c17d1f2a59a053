"""``biobalance reproduce`` and ``biobalance diagnose``: the paper's experiment and the
diagnosis of why its robot kicked, each into a folder with report.md."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import Progress

from biobalance.cli.options import (
    DurationOpt,
    OverwriteOpt,
    ParamsOpt,
    RobotOpt,
    TwinHardwareOpt,
    check_memory,
    duration_update,
    err,
    load_inputs,
    out,
    progress_columns,
)

__all__ = ["diagnose", "register", "reproduce"]


RobotSectionOpt = Annotated[
    bool,
    typer.Option(
        "--on-robot/--no-on-robot",
        help="End report.md with the section 'On the robot': the paper's torque realisation "
        "against the equilibrium one in the actuator twin with contact (8 twin runs of 5-20 s, "
        "on every core; on_robot.png, on_robot.csv).",
    ),
]
ReportDirOpt = Annotated[
    Path, typer.Option("--out", help="Folder for the runs, figures and report.md.")
]


def reproduce(
    out_dir: ReportDirOpt = Path("results/paper"),
    duration: DurationOpt = None,
    hardware: TwinHardwareOpt = None,
    robot_section: RobotSectionOpt = True,
    overwrite: OverwriteOpt = False,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
) -> None:
    """Reproduce the paper's experiment (four initial ankle angles) with report.md."""
    from biobalance.experiments.reproduce import n_tasks
    from biobalance.experiments.reproduce import reproduce as run
    from biobalance.hardware.config import load_hardware

    p, rob = load_inputs(params, robot, duration_update(duration))
    if hardware is not None and robot_section:
        load_hardware(hardware)  # a bad file's one line before anything runs
    total = n_tasks(robot_section)
    with _writing(out_dir, overwrite, p, "paper experiment + gain search", total) as (f, step):
        result = run(p, rob, f, progress=step, hardware=hardware, on_robot=robot_section)
    outcomes = ", ".join(s["outcome"] for s in result["paper"])
    out.print(f"paper's gains: {outcomes}")
    if result["best"] is not None:
        found = ", ".join(s["outcome"] for s in result["found"])
        out.print(f"searched gains {result['best']}: {found}")
    out.print(f"wrote {out_dir}/report.md")


def diagnose(
    out_dir: ReportDirOpt = Path("results/diagnose"),
    hardware: TwinHardwareOpt = None,
    duration: DurationOpt = None,
    robot_section: RobotSectionOpt = True,
    overwrite: OverwriteOpt = False,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
) -> None:
    """Why the robot kicked: the paper's experiment under contact, suspension and servos."""
    from biobalance.experiments.diagnose import diagnose as run
    from biobalance.experiments.diagnose import n_runs
    from biobalance.hardware.config import example_path, load_hardware

    hw_path = hardware or example_path("pololu-ssc")
    hw = load_hardware(hw_path)
    p, rob = load_inputs(params, robot, duration_update(duration))
    with _writing(out_dir, overwrite, p, "diagnose", n_runs(robot_section)) as (folder, step):
        rows = run(
            p, rob, hw, folder, progress=step, on_robot=robot_section, hardware_name=hw_path.name
        )
    kicked = sum(bool(r["lifted"] or r["slipped"]) for r in rows)
    out.print(f"{len(rows)} runs, {kicked} with feet lifted or slipped; wrote {out_dir}/report.md")


@contextlib.contextmanager
def _writing(
    out_dir: Path, overwrite: bool, p, what: str, total: int
) -> Iterator[tuple[Path, Callable[[], None]]]:
    """The folder to write the runs in and the step of their progress bar (``what``, ``total``
    steps), once everything that would fail later is refused: memory, the output folder, a
    folder another process is writing (its lock is taken). The runs are written in the claim's
    folder: beside an old run that ``--overwrite`` replaces (only a folder biobalance marked as
    its own), swapped in once all is written, so that an interrupt leaves the old run or the
    new one, never neither (io/out_path.py)."""
    import os

    from biobalance.io.out_path import claim_out_dir

    # The runs in memory at once: one per worker thread of the trial runner.
    check_memory(p, runs=max(1, os.cpu_count() or 1))
    claim = claim_out_dir(out_dir, command="experiment", overwrite=overwrite)
    with claim.writing() as folder, Progress(*progress_columns(), console=err) as bar:
        task = bar.add_task(what, total=total)
        yield folder, lambda: bar.advance(task)


def register(app: typer.Typer) -> None:
    """Add ``reproduce`` and ``diagnose`` to ``app``."""
    app.command()(reproduce)
    app.command()(diagnose)
