"""``biobalance identify``: fit the robot's deviations to excitation logs (docs/sim-to-real.md).

Exit codes: 0 written; 2 bad input (missing columns, too short a log, unknown parameters, a
diverging fit, or a fit whose residual stays above the log's noise floor: the model does not
explain the log, ``experiments.identify.fit``), nothing written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from biobalance.cli.options import ParamsOpt

__all__ = ["identify", "register"]

err = Console(stderr=True, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("identify")(identify)


def identify(
    log: Annotated[
        list[Path],
        typer.Option(
            "--log", metavar="FOLDER", help="A run folder of `run --excite` (repeatable)."
        ),
    ],
    hardware: Annotated[Path, typer.Option("--hardware", help="The hardware file the runs used.")],
    out: Annotated[Path, typer.Option("--out", help="The deviation file to write (TOML).")],
    fit: Annotated[
        str | None,
        typer.Option("--fit", help="Comma-separated parameters to fit (default: the held set)."),
    ] = None,
    feet: Annotated[
        str, typer.Option("--feet", help="How the robot was held: fixed (clamped) or contact.")
    ] = "fixed",
    joints: Annotated[
        str,
        typer.Option(
            "--joints",
            help="Joints whose angles the fit compares (default knee,hip: the ankle's lightly "
            "damped mode rings with timing the log cannot pin down).",
        ),
    ] = "knee,hip",
    robot: Annotated[Path | None, typer.Option("--robot", help="Robot MJCF/URDF.")] = None,
    params: ParamsOpt = None,
) -> None:
    """Identify the robot's masses, springs, servo speed and offsets from its logs."""
    from biobalance.config.errors import InputError
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.experiments.identify.fit import DEFAULT_FIT
    from biobalance.experiments.identify.fit import identify as run_fit
    from biobalance.experiments.identify.replay import load_log
    from biobalance.experiments.identify.report import write_outputs
    from biobalance.hardware.config import load_hardware

    if feet not in ("fixed", "contact"):
        raise InputError(f"identify: --feet '{feet}' must be fixed or contact")
    hw = load_hardware(hardware)
    names = DEFAULT_FIT if fit is None else tuple(n.strip() for n in fit.split(",") if n.strip())
    logs = [load_log(p, hw) for p in log]
    say = lambda msg: err.print(msg, highlight=False, markup=False)  # noqa: E731
    use = tuple(j.strip() for j in joints.split(",") if j.strip())
    res = run_fit(
        logs, hw, load_params(params), load_robot(robot), names, feet=feet, joints=use, progress=say
    )
    for e in res.estimates:
        tag = "" if e.identifiable else "  (not identifiable: interval wider than the prior)"
        say(f"{e.name} = {e.value:.4g} +- {e.half_width_95:.2g}{tag}")
    for path in write_outputs(res, out, list(log)):
        say(f"wrote {path}")
