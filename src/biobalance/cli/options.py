"""Command-line options shared by several commands (one definition, one help text)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.progress import BarColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn

if TYPE_CHECKING:
    from biobalance.config.params import Params
    from biobalance.config.robot import Robot

__all__ = [
    "BYTES_PER_SAMPLE",
    "CSV_BYTES_PER_VALUE",
    "DurationOpt",
    "GainsOpt",
    "HardwareOpt",
    "OverwriteOpt",
    "ParamsOpt",
    "RobotOpt",
    "check_memory",
    "load_inputs",
    "log_bytes",
    "progress_columns",
]

# What a run holds in memory per controller sample [estimate]: the log (<= 64 float64
# columns, 512 B), its CSV text (~18 B a value, 1.2 kB), the ground reaction and the copies
# numpy makes on the way (x2): about 4 kB, measured ~3.1 kB for a 61 s run's peak RSS.
BYTES_PER_SAMPLE = 4096
CSV_BYTES_PER_VALUE = 18  # "%.10g" with sign, point, exponent and the comma [estimate]
# The option a user typed for each parameter key the options set, for error messages.
OPTION_KEYS = {
    "simulation.duration_s": "--duration",
    "initial.q_rad": "--ic-ankle/--ic-knee/--ic-hip",
    "disturbances.feedback_delay_s": "--delay-ms",
    "disturbances.sensor_noise_deg": "--sensor-noise-deg",
    "disturbances.sensor_bias_deg": "--sensor-bias-deg",
    "disturbances.pushes": "--push",
    "disturbances.floor_accel": "--floor-accel",
}

ParamsOpt = Annotated[
    Path | None,
    typer.Option("--params", help="TOML file overriding any subset of the default parameters."),
]
HardwareOpt = Annotated[
    Path,
    typer.Option(
        "--hardware", help="Hardware description (TOML), e.g. examples/hardware/maestro.toml."
    ),
]
RobotOpt = Annotated[
    Path | None,
    typer.Option(
        "--robot", help="MJCF (.xml) or URDF (.urdf) robot with hinge joints ankle, knee, hip."
    ),
]
DurationOpt = Annotated[float | None, typer.Option("--duration", help="Length of every run [s].")]
GainsOpt = Annotated[
    str | None,
    typer.Option(
        "--gains",
        metavar="paper|searched",
        help="Named gain set: paper (Kp = diag(185, 185, 0), Kd = 0.75 Kp) or searched "
        "(Kp = diag(12.5, 185, 0), Kd = 0.2 Kp, sways on the default robot) (default: the "
        "parameter file's, the paper's unless --params sets others).",
    ),
]
OverwriteOpt = Annotated[
    bool,
    typer.Option("--overwrite", help="Replace the folder whole if it holds another run."),
]


def progress_columns(unit: str = "") -> tuple:
    """A rich progress bar's columns: what, bar, done/total [unit], elapsed, time left."""
    return (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}" + (f" {unit}" if unit else "")),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
    )


def load_inputs(
    params: Path | None, robot: Path | None, updates: dict[str, Any]
) -> tuple[Params, Robot]:
    """The parameters (defaults, then the ``--params`` file, then the options' ``updates``,
    validated) and the robot file; InputError naming the file and key on bad input."""
    from biobalance.config.errors import InputError
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot

    p = load_params(params)
    if updates:
        try:
            p = p.with_updates(updates)
        except InputError as exc:
            raise InputError(_as_option(str(exc), updates)) from None
    return p, load_robot(robot)


def _as_option(message: str, updates: dict[str, Any]) -> str:
    """An override's error in the words the user typed: ``--duration -1: ...`` rather than
    ``<override>: 'simulation.duration_s': ...``."""
    for key, option in OPTION_KEYS.items():
        prefix = f"<override>: '{key}"
        if key in updates and message.startswith(prefix):
            rest = message[len(prefix) :].partition("': ")[2] or message
            value = updates[key]
            shown = f"{value:g}" if isinstance(value, float) else str(value)
            return f"{option} {shown}: {rest}"
    return message


def log_bytes(p: Params, columns: int = 64) -> int:
    """The size of a run's ``trajectory.csv`` [bytes], for the disk check.

    Parameters
    ----------
    p : Params
        ``simulation.duration_s`` and ``controller.rate_hz``.
    columns : int
        Log columns (at most 64 with contact, cable and disturbances).

    Returns
    -------
    int
        Samples x columns x :data:`CSV_BYTES_PER_VALUE`.
    """
    return int(_samples(p) * columns * CSV_BYTES_PER_VALUE)


def _samples(p: Params) -> float:
    return p.simulation.duration_s * p.controller.rate_hz + 1


def _available_memory() -> int:
    """Memory a new allocation can get [bytes]: MemAvailable (Linux), else physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import os

    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(p: Params, runs: int = 1, option: str = "--duration") -> None:
    """Refuse a run too long for this machine's memory, before it starts.

    Parameters
    ----------
    p : Params
        ``simulation.duration_s`` [s] and ``controller.rate_hz`` [Hz].
    runs : int
        Runs held in memory at once.
    option : str
        The option that set the duration, for the message.

    Raises
    ------
    InputError
        Naming the duration, the memory it needs (:data:`BYTES_PER_SAMPLE` per sample) and the
        memory available, with the longest duration that fits.
    """
    from biobalance.config.errors import InputError

    need = _samples(p) * BYTES_PER_SAMPLE * runs
    have = _available_memory()
    if need > have:
        longest = (have / (BYTES_PER_SAMPLE * runs) - 1) / p.controller.rate_hz
        raise InputError(
            f"{option} {p.simulation.duration_s:g} s: needs about {_size(need)} of memory "
            f"({BYTES_PER_SAMPLE // 1024} kB per {1e3 / p.controller.rate_hz:g} ms sample), "
            f"{_size(have)} available: at most about {longest:.0f} s here"
        )


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"
