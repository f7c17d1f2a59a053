"""What several commands share, written once: the consoles they print on, their option types
(one definition, one help text), the checks and loading behind them, the Rerun destinations,
the progress bar and the value names ``--help`` shows."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, get_args, get_origin

import click
import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from biobalance.config.errors import InputError

if TYPE_CHECKING:
    from biobalance.config.params import Params
    from biobalance.config.robot import Robot
    from biobalance.report.rerun.viewer import Viewer

__all__ = [
    "BYTES_PER_SAMPLE",
    "CONNECT_HELP",
    "CSV_BYTES_PER_VALUE",
    "SERVE_WEB_HELP",
    "TYPE_NAMES",
    "DurationOpt",
    "ExciteOpt",
    "FeetOpt",
    "GainsOpt",
    "HardwareOpt",
    "LazyProgress",
    "OverwriteOpt",
    "ParamsOpt",
    "PhysicalOpt",
    "RealisationOpt",
    "RerunConnectOpt",
    "RerunOpt",
    "RerunSaveOpt",
    "RerunServeWebOpt",
    "RobotOpt",
    "SensorNoiseOpt",
    "TwinHardwareOpt",
    "check_feet",
    "check_memory",
    "duration_update",
    "err",
    "hold_until_interrupted",
    "load_inputs",
    "log_bytes",
    "numbers",
    "out",
    "progress_columns",
    "readable_metavars",
    "rerun_viewer",
    "viewer_of",
    "with_options",
]

# What the commands print: results on stdout, notes and refusals on stderr, each a whole line
# (a narrow terminal wraps it, not the program).
err = Console(stderr=True, soft_wrap=True)
out = Console()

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

# --- the options of several commands ---------------------------------------------------------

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
TwinHardwareOpt = Annotated[
    Path | None,
    typer.Option(
        "--hardware",
        help="Hardware description (TOML) of the actuator twin (reproduce, diagnose: default "
        "the paper's, 3 Pololu 8-servo controllers).",
    ),
]
RealisationOpt = Annotated[
    str | None,
    typer.Option(
        "--realisation",
        help="torque or equilibrium (default: the hardware file's [control] realisation; "
        "pipeline: the input's first).",
    ),
]
RobotOpt = Annotated[
    Path | None,
    typer.Option(
        "--robot",
        help="MJCF (.xml) or URDF (.urdf) robot with hinge joints ankle, knee, hip (default: "
        "the shipped robot).",
    ),
]
DurationOpt = Annotated[
    float | None,
    typer.Option("--duration", help="Length of each run [s] (default: the parameters', 20 s)."),
]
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
FeetOpt = Annotated[
    str,
    typer.Option(
        "--feet", help="How the robot stands: fixed (clamped, held) or contact (on the floor)."
    ),
]
PhysicalOpt = Annotated[
    Path | None,
    typer.Option(
        "--physical",
        help="The physical robot: a deviation file (identify's output, emulate --truth) that "
        "says how it deviates from the model (simulate: with --actuators servo; sweep, tune: "
        "in place of the spec's physical key).",
    ),
]
SensorNoiseOpt = Annotated[
    str | None,
    typer.Option(
        "--sensor-noise-deg",
        metavar="ANKLE,KNEE,HIP",
        help="Sensor noise std per joint [deg] (default: the parameters', none).",
    ),
]
ExciteOpt = Annotated[
    str | None,
    typer.Option(
        "--excite",
        metavar="steps|chirp|both",
        help="The servos follow the identification excitation instead of the controller: "
        "steps, chirp or both (docs/identification.md).",
    ),
]
# The help of a remote viewer's options, here (on simulate, emulate, run) and on view.
CONNECT_HELP = (
    "Send the run to a Rerun viewer already listening elsewhere (start one with `rerun` on "
    "your laptop): rerun+http://HOST:9876/proxy, HOST:PORT or PORT."
)
SERVE_WEB_HELP = (
    "Serve the run to browsers on other machines: a web viewer at http://THIS-HOST:9090 (and "
    "Rerun's gRPC on 9876), kept up after the run until Ctrl-C."
)
RerunOpt = Annotated[
    bool,
    typer.Option(
        "--rerun",
        help="Show the run in a Rerun viewer on this machine (run, emulate: while it runs; "
        "needs [viz]).",
    ),
]
RerunSaveOpt = Annotated[
    Path | None,
    typer.Option(
        "--rerun-save",
        metavar="FILE.rrd",
        help="Also write the run as a Rerun recording (needs [viz]).",
    ),
]
RerunConnectOpt = Annotated[
    str | None,
    typer.Option("--rerun-connect", metavar="URL", help=f"{CONNECT_HELP} Needs [viz]."),
]
RerunServeWebOpt = Annotated[
    bool, typer.Option("--rerun-serve-web", help=f"{SERVE_WEB_HELP} Needs [viz].")
]


def check_feet(command: str, feet: str, default: str) -> None:
    """Refuse a ``--feet`` that is neither ``fixed`` nor ``contact`` (one line naming the
    command, its default first)."""
    if feet not in ("fixed", "contact"):
        other = "fixed" if default == "contact" else "contact"
        raise InputError(f"{command}: --feet '{feet}' must be {default} or {other}")


def numbers(text: str, what: str, n: int | None = None) -> list[float]:
    """The finite numbers of a comma-separated option value (``n`` of them, where given).

    Raises
    ------
    InputError
        ``{what}: '{text}' must be [n] comma-separated numbers``.
    """
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or (n is not None and len(values) != n) or not all(map(math.isfinite, values)):
        count = "" if n is None else f"{n} "
        raise InputError(f"{what}: '{text}' must be {count}comma-separated numbers")
    return values


def load_inputs(
    params: Path | None, robot: Path | None, updates: dict[str, Any]
) -> tuple[Params, Robot]:
    """The parameters (defaults, then the ``--params`` file, then the options' ``updates``,
    validated) and the robot file; InputError naming the file and key on bad input."""
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot

    return with_options(load_params(params), updates), load_robot(robot)


def duration_update(duration: float | None) -> dict[str, float]:
    """``--duration``'s parameter update (none without it)."""
    return {} if duration is None else {"simulation.duration_s": duration}


def with_options(p: Params, updates: dict[str, Any]) -> Params:
    """``p`` with the options' ``updates``; a bad value refused in the words the user typed."""
    if not updates:
        return p
    try:
        return p.with_updates(updates)
    except InputError as exc:
        raise InputError(_as_option(str(exc), updates)) from None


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


def log_bytes(p: Params) -> int:
    """The size of a run's ``trajectory.csv`` [bytes], for the disk check.

    Parameters
    ----------
    p : Params
        ``simulation.duration_s`` and ``controller.rate_hz``.

    Returns
    -------
    int
        Samples x 64 columns (the most a log has: contact, cable and disturbances) x
        :data:`CSV_BYTES_PER_VALUE`.
    """
    return int(_samples(p) * 64 * CSV_BYTES_PER_VALUE)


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
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # the largest unit, however large n still is


# --- the Rerun destinations of simulate, emulate, run and view ---------------------------------


def viewer_of(
    spawn: bool, connect: str | None, serve_web: bool, option: str = "--rerun-connect"
) -> Viewer | None:
    """The live destinations the options ask for, checked at once (one line if they cannot
    work here).

    Parameters
    ----------
    spawn : bool
        ``--rerun``: a viewer on this machine.
    connect : str or None
        ``--rerun-connect``'s value.
    serve_web : bool
        ``--rerun-serve-web``.
    option : str
        The connect option's name, for the message.

    Returns
    -------
    Viewer or None
        None when no live destination is asked for.

    Raises
    ------
    InputError
        A malformed URL, no rerun-sdk, no display for ``--rerun``.
    """
    if not (spawn or connect is not None or serve_web):
        return None
    from biobalance.report.rerun.viewer import Viewer, connect_url

    url = None if connect is None else connect_url(connect, option)
    viewer = Viewer(spawn=spawn, connect=url, serve_web=serve_web)
    save = "--save" if option == "--connect" else "--rerun-save"
    viewer.check(save_option=save)
    return viewer


def rerun_viewer(
    command: str, spawn: bool, save: Path | None, connect: str | None, serve_web: bool
) -> Viewer | None:
    """``--rerun-save``'s file and extra checked, then :func:`viewer_of`'s live viewer: all
    that the Rerun options of ``command`` can refuse, refused before it runs."""
    if save is not None:
        from biobalance.config.extras import require
        from biobalance.io.out_path import check_out_file

        check_out_file(save, option="--rerun-save")
        require("rerun", "viz", f"{command} --rerun-save")
    return viewer_of(spawn, connect, serve_web)


def hold_until_interrupted(url: str) -> None:
    """Keep serving a sent run until Ctrl-C (``Recorder.close``'s ``hold``).

    Parameters
    ----------
    url : str
        Where a browser opens the web viewer.
    """
    err.print(f"serving the run at {url} (Ctrl-C to stop)", markup=False, highlight=False)
    while True:
        time.sleep(3600)


# --- progress ------------------------------------------------------------------------------------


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


class LazyProgress:
    """A progress bar that appears with the first progress report, i.e. after every check
    passed, so that bad input prints exactly one line on stderr."""

    def __init__(self, description: str, unit: str) -> None:
        self.bar = Progress(*progress_columns(unit), console=err)
        self.task = self.bar.add_task(description, total=None)
        self.started = False

    def _start(self) -> None:
        if not self.started:
            self.bar.start()
            self.started = True

    def update(self, completed: int, total: int | None = None) -> None:
        self._start()
        self.bar.update(self.task, completed=completed, total=total)

    def set_total(self, total: int) -> None:
        """The total, said before any progress without drawing the bar."""
        self.bar.update(self.task, total=total)

    def advance(self, n: int) -> None:
        self._start()
        self.bar.advance(self.task, n)

    def stop(self) -> None:
        if self.started:
            self.bar.stop()
            self.started = False


# --- value names in --help ---------------------------------------------------------------------

# A value's Python type -> what --help shows for it: ``--duration NUMBER``, ``--out PATH``, not
# the types typer would print (``<float>``, ``<list[str]>``).
TYPE_NAMES = {float: "NUMBER", int: "INTEGER", str: "TEXT", Path: "PATH"}
_CLICK_NAMES = {"float": "NUMBER", "integer": "INTEGER", "text": "TEXT", "path": "PATH"}


def _type_name(param: click.Parameter) -> str | None:
    """The readable name of a parameter's value type; None for a choice (shown as its
    choices) or a type without one."""
    desc = getattr(param, "type_descriptor", None)
    if desc is None:  # typer before 0.21: click's own types
        if isinstance(param.type, click.Choice):
            return None
        return _CLICK_NAMES.get(param.type.name)
    if desc.is_choice:
        return None
    if desc.is_path:
        return "PATH"
    annotation = desc.annotation
    if get_origin(annotation) is list:
        (annotation,) = get_args(annotation)
    return TYPE_NAMES.get(annotation)


def readable_metavars(command: click.Command) -> click.Command:
    """Give every option of ``command`` (and its subcommands) a readable metavar where it
    has none; one that names its own (``--push BODY,FX,FZ,START,DURATION``) keeps it, and a
    choice keeps its choices.

    Parameters
    ----------
    command : click.Command
        The command line (``typer.main.get_command(app)``).

    Returns
    -------
    click.Command
        The same command, changed in place.
    """
    for param in command.params:
        if param.metavar is not None or getattr(param, "is_flag", False):
            continue
        if param.param_type_name == "argument":
            continue  # typer shows an argument as its name and what it is
        name = _type_name(param)
        if name is not None:
            param.metavar = name
    sub: Any = getattr(command, "commands", {})
    for child in sub.values():
        readable_metavars(child)
    return command
