"""``biobalance simulate``: one closed-loop run into a run folder."""

from __future__ import annotations

import dataclasses
import math
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from biobalance.cli.options import (
    DurationOpt,
    ExciteOpt,
    GainsOpt,
    OverwriteOpt,
    ParamsOpt,
    PhysicalOpt,
    RerunConnectOpt,
    RerunOpt,
    RerunSaveOpt,
    RerunServeWebOpt,
    RobotOpt,
    SensorNoiseOpt,
    TwinHardwareOpt,
    check_memory,
    duration_update,
    err,
    hold_until_interrupted,
    load_inputs,
    log_bytes,
    numbers,
    out,
    rerun_viewer,
)
from biobalance.config.errors import InputError

if TYPE_CHECKING:
    from biobalance.experiments.identify.deviation import Deviation
    from biobalance.hardware.config import HardwareConfig
    from biobalance.hardware.excite import Excitation
    from biobalance.sim.twin import ServoOptions

__all__ = ["print_summary", "register", "simulate"]


# The choices of the options (each value its own name).
Variant = StrEnum("Variant", "scheduled constant pid off")
Muscles = StrEnum("Muscles", "continuous sampled")
Engine = StrEnum("Engine", "auto compiled python batch")
Format = StrEnum("Format", "csv parquet")
Feet = StrEnum("Feet", "fixed contact")
Actuators = StrEnum("Actuators", "muscles servo")


def _push(text: str) -> dict[str, Any]:
    body, _, rest = text.partition(",")
    fx, fz, start, dur = numbers(rest, "--push BODY,FX,FZ,START,DURATION", 4)
    return {"body": body, "force_N": [fx, fz], "start_s": start, "duration_s": dur}


def _servo_twin(
    actuators: Actuators,
    hardware: Path | None,
    ideal_servos: bool,
    names: list[str],
    updates: dict[str, Any],
    named_gains: bool = False,
) -> tuple[HardwareConfig | None, ServoOptions | None]:
    """The hardware and imperfections of ``--actuators servo`` (None, None for the muscle
    model); the twin runs the muscle model inside the controller (``updates`` gains
    ``simulation.muscles = sampled``)."""
    hw, servo_options = None, None
    if actuators == Actuators.servo:
        from biobalance.hardware.config import load_hardware
        from biobalance.sim.twin import ServoOptions

        if hardware is None:
            raise InputError("--actuators servo needs --hardware FILE")
        hw = load_hardware(hardware)
        updates["simulation.muscles"] = "sampled"  # the muscle model runs in the controller
        if not named_gains:
            # the gains its realisation was tuned with (docs/formats.md, "The hardware file")
            updates |= hw.control.gain_updates()
        unknown = [n for n in names if n not in ServoOptions.names()]
        if unknown:
            raise InputError(
                f"--servo-imperfection: unknown '{unknown[0]}' (one of: "
                f"{', '.join(ServoOptions.names())})"
            )
        if ideal_servos:
            servo_options = ServoOptions.ideal()
            for n in names:
                servo_options = dataclasses.replace(servo_options, **{n: True})
        elif names:
            raise InputError("--servo-imperfection goes with --ideal-servos")
    elif hardware is not None or ideal_servos or names:
        raise InputError(
            "--hardware, --ideal-servos and --servo-imperfection need --actuators servo"
        )
    return hw, servo_options


def _excitation(
    excite: str | None,
    actuators: Actuators,
    engine: Engine,
    ic: tuple[float | None, float | None, float | None],
    duration: float | None,
    feet: Feet | None,
    updates: dict[str, Any],
) -> Excitation | None:
    """``--excite``'s schedule (None without it), its defaults put in ``updates``: feet fixed
    (the excitation is for a held robot; ``--feet contact`` is honoured), the robot upright
    (unless ``--ic-*``), the run as long as the schedule (unless ``--duration``)."""
    if excite is None:
        return None
    if actuators != Actuators.servo:
        raise InputError("--excite drives the servos: it needs --actuators servo --hardware FILE")
    if engine == Engine.compiled:
        raise InputError(
            "--excite runs on the Python twin (the compiled twin takes the controller's "
            "pulses): use --engine auto or python"
        )
    from biobalance.hardware.excite import Excitation

    excitation = Excitation(excite)
    if feet is None:
        updates["plant.feet"] = "fixed"
    if all(v is None for v in ic):
        updates["initial.q_rad"] = [0.0, 0.0, 0.0]  # held upright, as the emulator starts
        updates["initial.qd_rad_s"] = [0.0, 0.0, 0.0]
    if duration is None:
        updates["simulation.duration_s"] = excitation.duration_s
    return excitation


def _physical(path: Path | None, hw: HardwareConfig | None) -> Deviation | None:
    """``--physical``'s deviation (None without it); it needs the servo twin."""
    if path is None:
        return None
    if hw is None:
        raise InputError("--physical needs --actuators servo --hardware FILE")
    from biobalance.experiments.identify.deviation import load_physical

    return load_physical(path, hw, "--physical")


def simulate(
    out_dir: Annotated[
        Path,
        typer.Option("--out", help="Folder for trajectory.csv, summary.json (and trajectory.png)."),
    ],
    ic_ankle: Annotated[
        float | None,
        typer.Option(
            "--ic-ankle",
            help="Initial ankle angle [rad]; unset joints and all velocities start at 0 "
            "(default: the parameters' initial state, ankle 0.01 rad).",
        ),
    ] = None,
    ic_knee: Annotated[float | None, typer.Option("--ic-knee", help="Initial knee [rad].")] = None,
    ic_hip: Annotated[float | None, typer.Option("--ic-hip", help="Initial hip [rad].")] = None,
    duration: DurationOpt = None,
    controller: Annotated[
        Variant | None,
        typer.Option(
            "--controller",
            help="Controller variant: scheduled (the paper's, Eq. 4), constant (G = 1, no "
            "schedule), pid (scheduled PD and an integral), off (default: the parameters', "
            "scheduled).",
        ),
    ] = None,
    no_passive: Annotated[
        bool, typer.Option("--no-passive", help="Remove the passive muscle forces.")
    ] = False,
    muscles: Annotated[
        Muscles | None,
        typer.Option(
            "--muscles",
            help="Where the muscle model runs: between controller samples or in them (see "
            "docs/model.md; default: the parameters', continuous).",
        ),
    ] = None,
    feet: Annotated[
        Feet | None,
        typer.Option(
            "--feet",
            help="Feet welded (the paper's) or on the floor (default: the parameters', fixed).",
        ),
    ] = None,
    suspend: Annotated[
        bool, typer.Option("--suspend", help="Hang the spine from the test rig's cable.")
    ] = False,
    actuators: Annotated[
        Actuators,
        typer.Option(
            "--actuators",
            help="Joint torques from the muscle model, or "
            "through servos and springs (needs --hardware).",
        ),
    ] = Actuators.muscles,
    hardware: TwinHardwareOpt = None,
    ideal_servos: Annotated[
        bool, typer.Option("--ideal-servos", help="Switch every servo imperfection off.")
    ] = False,
    servo_imperfection: Annotated[
        list[str] | None,
        typer.Option(
            "--servo-imperfection",
            metavar="NAME",
            help="With --ideal-servos: switch this one back on (repeatable).",
        ),
    ] = None,
    push: Annotated[
        list[str] | None,
        typer.Option(
            "--push",
            metavar="BODY,FX,FZ,START,DURATION",
            help="A force on a body [N] from START for DURATION [s], e.g. trunk,5,0,1,0.1 "
            "(repeatable).",
        ),
    ] = None,
    floor_accel: Annotated[
        list[str] | None,
        typer.Option(
            "--floor-accel",
            metavar="START,DURATION,ACCEL",
            help="A floor acceleration pulse along x [s, s, m/s^2] (repeatable).",
        ),
    ] = None,
    sensor_noise: SensorNoiseOpt = None,
    sensor_bias: Annotated[
        str | None,
        typer.Option(
            "--sensor-bias-deg",
            metavar="ANKLE,KNEE,HIP",
            help="Sensor bias per joint [deg] (default: the parameters', none).",
        ),
    ] = None,
    delay_ms: Annotated[
        float | None,
        typer.Option("--delay-ms", help="Feedback delay [ms] (default: the parameters', 0)."),
    ] = None,
    engine: Annotated[
        Engine,
        typer.Option(
            "--engine",
            help="auto (batch where it can, else compiled, else python), batch (closed-form "
            "fixed-feet chain, the fastest; equal to MuJoCo to round-off, not to the bit), "
            "compiled (MuJoCo in one compiled loop: the muscles or the actuator twin, any feet "
            "and disturbances), or "
            "python (anything; the reference).",
        ),
    ] = Engine.auto,
    log_format: Annotated[
        Format,
        typer.Option(
            "--format",
            help="The log as trajectory.csv or trajectory.parquet (same columns; "
            "Parquet needs [sweep]).",
        ),
    ] = Format.csv,
    gains: GainsOpt = None,
    overwrite: OverwriteOpt = False,
    plot: Annotated[bool, typer.Option("--plot", help="Also write trajectory.png.")] = False,
    rerun: RerunOpt = False,
    rerun_save: RerunSaveOpt = None,
    rerun_connect: RerunConnectOpt = None,
    rerun_serve_web: RerunServeWebOpt = False,
    excite: ExciteOpt = None,
    physical: PhysicalOpt = None,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
) -> None:
    """Run one closed-loop simulation (feet fixed unless --feet contact).

    With --actuators servo --excite KIND the servos follow the identification excitation
    instead of the controller, on the Python twin: feet fixed (held) unless --feet, upright
    unless --ic-ankle, --ic-knee or --ic-hip, as long as the schedule unless --duration (a log
    for `biobalance identify --log`); --physical FILE gives the twin a known deviation from the
    model.
    """
    from biobalance.config.extras import require
    from biobalance.config.gains import gain_updates
    from biobalance.io.out_path import claim_out_dir
    from biobalance.io.run_folder import write_run

    ic = (ic_ankle, ic_knee, ic_hip)
    # The parameter updates (dotted keys, SI units) the options ask for.
    updates = gain_updates(gains) if gains is not None else {}
    if any(v is not None for v in ic):
        updates["initial.q_rad"] = [v or 0.0 for v in ic]
        updates["initial.qd_rad_s"] = [0.0, 0.0, 0.0]
    updates |= duration_update(duration)
    if controller is not None:
        updates["controller.variant"] = controller.value
    if no_passive:
        updates["muscles.passive"] = False
    if muscles is not None:
        updates["simulation.muscles"] = muscles.value
    if feet is not None:
        updates["plant.feet"] = feet.value
    if suspend:
        updates["suspension.enabled"] = True
    if push:
        updates["disturbances.pushes"] = [_push(x) for x in push]
    if floor_accel:
        updates["disturbances.floor_accel"] = [
            numbers(x, "--floor-accel START,DURATION,ACCEL", 3) for x in floor_accel
        ]
    if sensor_noise is not None:
        updates["disturbances.sensor_noise_deg"] = numbers(sensor_noise, "--sensor-noise-deg", 3)
    if sensor_bias is not None:
        updates["disturbances.sensor_bias_deg"] = numbers(sensor_bias, "--sensor-bias-deg", 3)
    if delay_ms is not None:
        updates["disturbances.feedback_delay_s"] = delay_ms / 1e3
    excitation = _excitation(excite, actuators, engine, ic, duration, feet, updates)
    hw, servo_options = _servo_twin(
        actuators, hardware, ideal_servos, servo_imperfection or [], updates, gains is not None
    )
    dev = _physical(physical, hw)
    p, rob = load_inputs(params, robot, updates)
    if dev is not None:  # the real sensors read q + offset: a bias the controller sees
        from biobalance.experiments.identify.deviation import with_sensor_offsets

        p = with_sensor_offsets(p, dev)
    _check_initial(p, ic)
    # Everything that can refuse the run does so before it runs (tests/cli/test_cli_edges.py).
    check_memory(p)
    # One writer per folder (a second one is refused now); an old run is replaced whole, by
    # a swap once the new one is written (io/out_path.py).
    claim = claim_out_dir(out_dir, command="simulate", overwrite=overwrite, need_bytes=log_bytes(p))
    viewer = rerun_viewer("simulate", rerun, rerun_save, rerun_connect, rerun_serve_web)
    if log_format == Format.parquet:
        require("pyarrow", "sweep", "simulate --format parquet")
    if hw is not None and gains is None and hardware is not None and hw.control.gain_updates():
        # said once the run is sure to start: bad input gets its one line only
        line = hw.control.gains_line(hardware.name) + " (--gains NAME for another set)"
        err.print(line, highlight=False, markup=False)
    if excitation is not None:
        err.print(excitation.describe(), highlight=False, markup=False)
    with err.status(f"simulating {p.simulation.duration_s:g} s ..."):
        traj, ran = _run(p, rob, hw, servo_options, engine, excitation, dev)
    folder = claim.start()
    extra = None
    if hw is not None:
        from biobalance.hardware.stiffness import stiffness_budget, verdict

        # SPEC 7: whether the springs alone would hold this robot up, beside every twin run
        budget = stiffness_budget(hw, rob)
        extra = {"stiffness_budget": budget.as_dict()}
        err.print(verdict(budget.ratio["ankle"]), highlight=False, markup=False)
    summary = write_run(folder, traj, p, rob, ran, log_format.value, extra=extra)
    if plot:
        from biobalance.report.figures import plot_trajectory

        plot_trajectory(
            traj,
            folder / "trajectory.png",
            f"initial q = {p.initial.q_rad} rad; outcome: {summary['outcome']}",
        )
    claim.commit()  # the run is in place before a viewer holds the process
    if viewer is not None or rerun_save is not None:
        from biobalance.report.rerun import record_run

        record_run(traj, p, rob, save=rerun_save, viewer=viewer, hold=hold_until_interrupted)
    print_summary(summary)
    out.print(
        f"wrote {out_dir}/trajectory.{log_format.value}, summary.json"
        + (", trajectory.png" if plot else "")
    )


def _check_initial(p: Any, ic: tuple[float | None, float | None, float | None]) -> None:
    """Refuse an initial angle at or beyond the fall angle: the run would stop as fallen at
    t = 0, which is never what ``--ic-*`` meant."""
    fall_rad = math.radians(p.simulation.fall_angle_deg)
    for name, value in zip(("ankle", "knee", "hip"), ic, strict=True):
        if value is not None and abs(value) >= fall_rad:
            raise InputError(
                f"--ic-{name} {value:g} rad: beyond the fall angle "
                f"{p.simulation.fall_angle_deg:g} deg = {fall_rad:.4g} rad "
                "(simulation.fall_angle_deg); the run would end at once"
            )


def _run(
    p: Any,
    rob: Any,
    hw: HardwareConfig | None,
    servo_options: ServoOptions | None,
    engine: Engine,
    excitation: Excitation | None = None,
    dev: Deviation | None = None,
) -> tuple[Any, str]:
    """The run and the engine that ran it (``auto`` resolved, for summary.json).

    With ``excitation`` the twin's pulses come from its schedule (``ServoTwinPlant``'s
    ``reference``), which only the Python twin takes: the engine reads
    "python (--excite: ...)". ``dev`` deviates the twin's robot: its hardware
    (``identify.deviation.physical_hardware``) and its masses, COM heights and inertia
    (``sim.unknowns.scale_bodies``); its sensor offsets are already in the parameters' sensor bias.

    ``auto`` takes the closed-form batch engine where it can run the case (fixed feet, the
    muscle model, a plain chain robot: :func:`biobalance.sim.batch.unsupported`), the fastest
    (`simulate` as fast as its engine; it agrees with the MuJoCo engines to round-off,
    tests/sim/test_batch.py), else :func:`~biobalance.sim.loop.choose_engine`'s
    choice (the compiled MuJoCo loop or the twin, else the Python loop; the Python loop, with
    the reason in the label, where the compiled engine failed its start-up check)."""
    if engine == Engine.batch:
        from biobalance.sim.batch import unsupported

        why = unsupported(p) + (["--actuators servo"] if hw is not None else [])
        if why:
            raise InputError(f"--engine batch cannot run this: {'; '.join(why)}")
    if engine == Engine.batch or (engine == Engine.auto and hw is None and _batch_can_run(p, rob)):
        from biobalance.sim.batch import simulate_fixed

        return simulate_fixed(p, rob), "batch"
    from biobalance.sim.factory import build_plant
    from biobalance.sim.loop import choose_engine
    from biobalance.sim.loop import simulate as run

    if hw is not None and (excitation is not None or dev is not None):
        plant = _deviated_twin(p, rob, hw, servo_options, excitation, dev)
    else:
        plant = build_plant(p, rob, hw, servo_options)
    ran, why = choose_engine(plant, p, engine.value)  # the same rule simulate() applies
    traj = run(p, plant, ran)
    if why is not None:
        ran += f" ({why})"
    if excitation is not None:
        ran += " (--excite: the compiled twin takes the controller's pulses)"
    return traj, ran


def _deviated_twin(
    p: Any,
    rob: Any,
    hw: HardwareConfig,
    servo_options: ServoOptions | None,
    excitation: Excitation | None,
    dev: Deviation | None,
) -> Any:
    """The actuator twin driven by an excitation and/or with a deviated robot."""
    from biobalance.sim.twin import ServoTwinPlant

    physical = None
    if dev is not None:
        from biobalance.experiments.identify.deviation import physical_hardware

        physical = physical_hardware(hw, dev)
    reference = None
    if excitation is not None:  # the schedule in the pulses of the hardware file (as run's)
        reference = lambda t: excitation.pulses(hw, t)  # noqa: E731
    plant = ServoTwinPlant.build(rob, p, hw, servo_options, physical=physical, reference=reference)
    if dev is not None:
        from biobalance.sim.unknowns import scale_bodies

        scale_bodies(plant.model, dev.body_scales())
    return plant


def _batch_can_run(p: Any, rob: Any) -> bool:
    """Whether the closed-form batch engine runs these parameters on this robot."""
    from biobalance.sim.batch import Chain, unsupported

    if unsupported(p):
        return False
    try:
        Chain.from_model(rob.model)
    except InputError:  # not a plain three-joint chain
        return False
    return True


def print_summary(summary: dict[str, Any]) -> None:
    table = Table(title=f"outcome: {summary['outcome']}", show_header=True)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, value in summary.items():
        if key in ("params", "robot", "outcome"):
            continue
        if key == "stiffness_budget":  # one row per joint: passive / toppling = ratio
            for j, b in value["joints"].items():
                ratio = "inf" if b["ratio"] is None else f"{b['ratio']:.3g}"
                table.add_row(
                    f"stiffness ratio {j}",
                    f"{b['passive_N_m_per_rad']:.4g} / {b['toppling_N_m_per_rad']:.4g} N m/rad"
                    f" = {ratio}",
                )
            continue
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    out.print(table)


def register(app: typer.Typer) -> None:
    """Add ``simulate`` to ``app``."""
    app.command()(simulate)
