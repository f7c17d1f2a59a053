"""``biobalance run``, ``calibrate`` and ``maestro-settings``: the controller on a (real or
emulated) robot, and the Maestro's own safety settings; ``emulate`` is in
:mod:`biobalance.cli.emulate`.

Exit codes: 0 completed; 1 the run stopped early (joint limit, watchdog, Ctrl-C, SIGTERM,
serial error, lost port, disk full, an error the Maestro flagged during the run: the one-line
reason is printed); 2 bad input (file,
option, an unreachable port, an infeasible command rate, no device-side watchdog), before
anything is sent or written.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer
from rich.table import Table

from biobalance.cli.options import (
    ExciteOpt,
    HardwareOpt,
    OverwriteOpt,
    ParamsOpt,
    RerunConnectOpt,
    RerunOpt,
    RerunSaveOpt,
    RerunServeWebOpt,
    err,
    out,
    rerun_viewer,
)
from biobalance.config.errors import InputError

if TYPE_CHECKING:
    from biobalance.config.params import Params
    from biobalance.report.rerun.viewer import Viewer

__all__ = ["register"]


PortOpt = Annotated[
    str | None, typer.Option("--port", help="Serial device (default: the hardware file's).")
]


def _rate_updates(p: Params, rate: float) -> dict[str, float]:
    """``controller.rate_hz = rate``. The robot runs at any rate; the simulation's plant step
    (unused on the robot, but validated with the rate) must divide the period, so where the
    configured one does not, the largest step <= it that does is taken."""
    step = p.simulation.plant_timestep_s
    ratio = 1.0 / (rate * step)
    if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) and round(ratio) >= 1:
        return {"controller.rate_hz": rate}
    return {
        "controller.rate_hz": rate,
        "simulation.plant_timestep_s": 1.0 / (rate * math.ceil(ratio)),
    }


def _record_log(log: Path, save: Path) -> None:
    """The run's log (``log/trajectory.csv``) as a Rerun recording, the robot drawn from the
    default robot file (the hardware loop has no robot file of its own)."""
    from biobalance.config.robot import load_robot
    from biobalance.io.trajectory_csv import read_trajectory_csv
    from biobalance.report.rerun import open_recording

    path = log / "trajectory.csv"
    if not path.is_file():
        return  # the run stopped before it logged a sample
    columns, rows = read_trajectory_csv(path)
    recording = open_recording(columns, robot=load_robot(), save=save)
    recording.send(rows)
    written = recording.close()
    if written is not None:
        out.print(f"wrote {written}")


def _follow_log(log: Path, viewer: Viewer) -> subprocess.Popen:
    """Stream the run's log to the viewer while it is written: a child process at low
    priority (:mod:`biobalance.report.rerun.follow`), which ends once its stdin closes."""
    from biobalance.report.rerun.follow import follow_command

    cmd = follow_command(log / "trajectory.csv", viewer, time.time_ns())
    return subprocess.Popen(cmd, stdin=subprocess.PIPE)


def _end_follow(proc: subprocess.Popen) -> None:
    """Tell the follower the run has ended; wait for its last rows (and, serving a web
    viewer, for Ctrl-C)."""
    proc.stdin.close()
    try:
        proc.wait()
    except KeyboardInterrupt:  # the follower got it too and is closing its recording
        proc.wait()


def register(app: typer.Typer) -> None:
    from biobalance.cli.emulate import emulate

    app.command("run")(run)
    app.command("emulate")(emulate)
    app.command("calibrate")(calibrate)
    app.command("maestro-settings")(maestro_settings)


def _command_rate(budget, rate: float, command_rate: float | None) -> tuple[float, str | None]:
    """The command rate to run at, and the line that says how it was chosen (None: given).

    Without ``--command-rate``: every N-th sample, N the smallest whole number that fits the
    serial budget (the runner commands every N-th sample, so the rate is ``rate / N``)."""
    if command_rate is not None:
        if budget.load(rate, command_rate) > 1.0:
            best = budget.max_command_hz(rate)
            raise InputError(
                f"run: {command_rate:g} Hz of servo commands does not fit the serial line "
                f"({budget.describe(rate, command_rate)}); use --command-rate "
                f"{math.floor(best)} or lower"
            )
        return command_rate, None
    best = budget.max_command_hz(rate)
    if best < 1.0:
        raise InputError(
            f"run: the sensor reads alone fill the serial line at {rate:g} Hz "
            f"({budget.describe(rate, 1.0)}); lower --rate"
        )
    every = max(1, math.ceil(rate / min(best, rate) - 1e-9))
    chosen = rate / every
    return chosen, (
        f"command rate {chosen:g} Hz (every {every} samples at {rate:g} Hz): the highest that "
        f"fits the serial line ({math.floor(best)} Hz); --command-rate to choose"
    )


def _check_run_options(
    hw, hardware: Path, duration, rate, command_rate, watchdog_ms, limit, gain_scale, overruns_pct
):
    """``run``'s timing and safety options inside their ranges (InputError, one line):
    finite durations and rates, the watchdog in 1-500 ms, the joint limit inside what every
    potentiometer of the hardware file can read (and at most 90 deg), a finite gain scale >= 0
    and a share of late samples in 0-100 %."""
    from biobalance.hardware.link import readable_angle_deg
    from biobalance.hardware.run_options import option_problems

    # a problem's first word names its option; the others are the watchdog's
    option_of = {"duration": "--duration", "rate": "--rate", "command": "--command-rate"}
    for problem in option_problems(duration, rate, command_rate, watchdog_ms / 1e3):
        option = option_of.get(problem.split(" ", 1)[0], "--watchdog-ms")
        raise InputError(f"run: {option}: {problem}")
    top = min(90.0, readable_angle_deg(hw))
    if not (math.isfinite(limit) and 0 < limit <= top):
        raise InputError(
            f"run: --joint-limit-deg {limit:g} is not in (0, {top:.3g}] deg (the "
            f"potentiometers of {hardware.name} read +-{readable_angle_deg(hw):.3g} deg)"
        )
    if not (math.isfinite(gain_scale) and gain_scale >= 0):
        raise InputError(f"run: --gain-scale {gain_scale:g} is not a finite number >= 0")
    if not 0 <= overruns_pct <= 100:  # (nan fails too)
        raise InputError(f"run: --max-overruns-pct {overruns_pct:g} is not in 0-100")


def run(
    hardware: HardwareOpt,
    duration: Annotated[float, typer.Option("--duration", help="Run length [s].")],
    log: Annotated[Path, typer.Option("--log", help="Folder for trajectory.csv and timing.json.")],
    port: PortOpt = None,
    rate: Annotated[float, typer.Option("--rate", help="Sample rate [Hz].")] = 1000.0,
    command_rate: Annotated[
        float | None,
        typer.Option("--command-rate", help="Send servo commands at this lower rate [Hz]."),
    ] = None,
    joint_limit: Annotated[
        float, typer.Option("--joint-limit-deg", help="Stop if a joint passes this angle [deg].")
    ] = 30.0,
    watchdog_ms: Annotated[
        float,
        typer.Option("--watchdog-ms", help="Stop after this long [ms] without a sensor reading."),
    ] = 50.0,
    max_overruns_pct: Annotated[
        float,
        typer.Option(
            "--max-overruns-pct",
            help="Stop (a fault) once more than this share [%] of the wall time is lost to "
            "late samples (the time they moved the loop's schedule on), from the first second.",
        ),
    ] = 10.0,
    gain_scale: Annotated[
        float,
        typer.Option("--gain-scale", help="Multiply Kp (and so Kd) by this; the paper tried 0.01."),
    ] = 1.0,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Open no port; print the bytes that would be sent (robot assumed upright).",
        ),
    ] = False,
    rerun: RerunOpt = False,
    rerun_save: RerunSaveOpt = None,
    rerun_connect: RerunConnectOpt = None,
    rerun_serve_web: RerunServeWebOpt = False,
    adc_port: Annotated[
        str | None,
        typer.Option("--adc-port", help="The A/D line, for potentiometers not on a Maestro."),
    ] = None,
    no_device_watchdog: Annotated[
        bool,
        typer.Option(
            "--no-device-watchdog",
            help="Run although the Maestro's serial timeout is off or unknown (warns).",
        ),
    ] = False,
    realtime: Annotated[
        bool,
        typer.Option("--realtime", help="SCHED_FIFO, locked memory, one CPU, no GC in the loop."),
    ] = False,
    params: ParamsOpt = None,
    overwrite: OverwriteOpt = False,
    excite: ExciteOpt = None,
) -> None:
    """Run the controller on the robot through its servo controllers.

    With --excite the servos follow the identification excitation instead: hold the robot
    upright, feet clamped. --rerun-save records the run's log when it ends.
    """
    from biobalance.config.params import load_params
    from biobalance.hardware import link as hwlink
    from biobalance.hardware import safety
    from biobalance.hardware.budget import budget as line_budget
    from biobalance.hardware.config import load_hardware
    from biobalance.hardware.runner import Runner, RunOptions
    from biobalance.io.out_path import claim_out_dir

    hw = load_hardware(hardware)
    _check_run_options(
        hw, hardware, duration, rate, command_rate, watchdog_ms, joint_limit, gain_scale,
        max_overruns_pct,
    )  # fmt: skip
    p = load_params(params)
    # The gains the hardware file's realisation was tuned with (its [control] section)
    # replace the parameter file's: they mean something else in each realisation.
    hw_gains = hw.control.gain_updates()
    if hw_gains:
        p = p.with_updates(hw_gains)
    if gain_scale != 1.0:
        p = p.with_updates({"controller.kp": [g * gain_scale for g in p.controller.kp]})
    # refused before the robot runs, not after (the recording is made after the run)
    viewer = rerun_viewer("run", rerun, rerun_save, rerun_connect, rerun_serve_web)
    p = p.with_updates(_rate_updates(p, rate))
    budget = line_budget(hw)
    cmd_rate, chosen = _command_rate(budget, rate, command_rate)
    # The device-side watchdog: refuse a Maestro whose serial timeout is off or unknown
    # (docs/servo-pipeline.md, "Device-side watchdog"); a dry run powers nothing, so it only warns.
    held_s: list[float] = []  # what the devices hold, where read over USB

    def read_timeout(board) -> float | None:  # any board: USB finds the one Maestro attached
        try:
            from biobalance.hardware.pololu.maestro_usb import MaestroUsb

            t = MaestroUsb.find().serial_timeout_s()
        except Exception:  # no pyusb, no backend, no device, no permission: unknown
            return None
        held_s.append(t)
        return t

    dog = safety.device_watchdog(hw, None if dry_run else read_timeout)
    if not dog.ok and dog.can_have and not (dry_run or no_device_watchdog):
        raise InputError(
            f"run: {dog.line}; set it (biobalance maestro-settings --set --hardware FILE, and "
            "boards.*.serial_timeout_s in the file) or pass --no-device-watchdog"
        )
    excitation = None
    if excite is not None:
        from biobalance.hardware.excite import Excitation

        excitation = Excitation(excite)
    opts = RunOptions(
        duration_s=duration,
        rate_hz=rate,
        command_rate_hz=cmd_rate,
        joint_limit_deg=joint_limit,
        watchdog_s=watchdog_ms / 1e3,
        max_step_us=hw.safety.max_step_us,
        start_ramp_s=hw.safety.start_ramp_s,
        realtime=realtime,
        max_overrun_fraction=max_overruns_pct / 100,
    )
    # One writer per log folder, refused now; an old run only with --overwrite, replaced by
    # a swap once the new log is complete (the new one is written beside it meanwhile).
    claim = claim_out_dir(log, command="run", option="--log", overwrite=overwrite)
    if dry_run:
        line = hwlink.DryRunLine(sys.stdout)
    else:
        line = hwlink.open_serial(port or hw.serial.port, hw)
    adc_line = None
    try:  # the ports are closed on every way out, bad input found after opening them included
        if not dry_run and adc_port is not None:
            adc_line = hwlink.open_serial(adc_port, hw)
        # The safe stop keeps alive the timeout the devices hold (the file may not say it).
        bus = hwlink.ServoLink(hw, line, held_timeout_s=min(held_s) if held_s else None)
        source = hwlink.angle_source(hw, None if dry_run else line, adc_line)
        angles = hwlink.angle_reader(hw, source, 1.0 / rate)
        runner = Runner(
            p,
            [s.name for s in hw.servos],
            angles,
            None,  # the hardware file's realisation (bus.realisation_pulses)
            bus,
            claim.start(),
            opts,
            # The bumpless start ramps from the measured posture (safety.start_pulses: just
            # taut for the torque realisation, wound into the stiff springs for the
            # equilibrium one). An excitation starts at its own pretensioned rest
            # (hardware/excite.py): a ramp from just taut leaves the held robot on its soft
            # springs, an inverted pendulum.
            posture_pulses=(lambda q: safety.start_pulses(hw, q, hw.control.realisation))
            if excitation is None
            else (lambda q: excitation.pulses(hw, 0.0)),
            pulse_limits_us=(
                np.array([s.min_us for s in hw.servos]),
                np.array([s.max_us for s in hw.servos]),
            ),
            reference=None if excitation is None else (lambda t: excitation.pulses(hw, t)),
        )
        say = lambda msg: err.print(msg, highlight=False, markup=False)  # noqa: E731
        if chosen:
            say(chosen)
        if hw_gains:  # said once the run is sure to start: bad input gets one line only
            say(hw.control.gains_line(hardware.name))
        if excitation is not None:
            say(excitation.describe())
        say(budget.describe(rate, cmd_rate))
        say(
            f"sensor watchdog {watchdog_ms:g} ms on the wall clock; joint limit "
            f"{joint_limit:g} deg; {duration:g} s of wall time"
        )
        say(dog.line)
        # the follower starts before the loop takes its CPU (--realtime): it inherits neither
        live = _follow_log(claim.path, viewer) if viewer is not None else None
        try:
            if realtime:
                from biobalance.hardware.realtime import enter_realtime

                say(enter_realtime())
            report = runner.run()
        finally:
            if live is not None:
                _end_follow(live)
    finally:
        line.close()
        if adc_line is not None:
            adc_line.close()
    claim.commit()  # the log is closed: it replaces the old run now (--overwrite)
    table = Table(title="loop timing")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for key in (
        "samples period_p50_ms period_p99_ms period_max_ms overruns step_p50_us step_p99_us "
        "clamped_pulses step_limited_pulses"
    ).split():
        v = getattr(report, key)
        table.add_row(key, f"{v:.3f}" if isinstance(v, float) else str(v))
    err.print(table)
    if rerun_save is not None:
        _record_log(log, rerun_save)
    if not report.ok:
        err.print(f"stopped: {report.reason}", markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(1)


def calibrate(
    hardware: HardwareOpt,
    port: PortOpt = None,
    angles_deg: Annotated[
        str,
        typer.Option(
            "--angles", help="Comma-separated joint angles [deg] to hold each joint at, in turn."
        ),
    ] = "0,10",
    samples: Annotated[int, typer.Option("--samples", help="Readings averaged per posture.")] = 50,
    out_file: Annotated[
        Path | None, typer.Option("--out", help="Write the [[potentiometers]] tables here (TOML).")
    ] = None,
) -> None:
    """Guide a potentiometer calibration at the terminal (two-point or least squares)."""
    from biobalance.hardware import link as hwlink
    from biobalance.hardware.config import load_hardware
    from biobalance.io.atomic import atomic_write

    hw = load_hardware(hardware)
    try:
        targets = [float(a) for a in angles_deg.split(",")]
    except ValueError:
        raise InputError(f"calibrate: --angles '{angles_deg}' is not a list of numbers") from None
    if len(set(targets)) < 2:
        raise InputError("calibrate: --angles needs at least two different angles")

    def ask(joint: str, angle: float) -> None:
        typer.prompt(
            f"Hold the {joint} at {angle:+g} deg (others upright), then press Enter",
            default="",
            show_default=False,
            err=True,
        )

    line = hwlink.open_serial(port or hw.serial.port, hw)
    try:  # closed on every way out: bad potentiometers, Ctrl-C at a prompt, a lost reply
        read = hwlink.raw_counts_reader(hw, line)
        text = calibration_toml(
            hw, read, targets, samples, ask, lambda msg: err.print(msg, highlight=False)
        )
    finally:
        line.close()
    if out_file is not None:
        atomic_write(out_file, text)
        err.print(f"wrote {out_file}")
    else:
        sys.stdout.write(text)


def calibration_toml(hw, read, targets_deg: list[float], samples: int, ask, say) -> str:
    """Calibrate every potentiometer: for each joint and target angle, ``ask`` the user to
    hold the joint there, average ``samples`` readings of ``read()[joint]``, fit counts ->
    degrees by least squares (two targets: the two-point line), ``say`` the result; return
    ``[[potentiometers]]`` tables to paste into the hardware file."""
    from biobalance.hardware.sensors import least_squares

    tables = []
    for pot in hw.potentiometers:
        counts = []
        for a in targets_deg:
            ask(pot.joint, a)
            counts.append(float(np.mean([read()[pot.joint] for _ in range(samples)])))
        cal, rms = least_squares(np.array(counts), np.array(targets_deg))
        say(
            f"{pot.joint}: {cal.deg_per_count:.5f} deg/count, zero at {cal.counts_at_zero:.1f} "
            f"counts, sign {cal.sign:+d}, fit RMS {rms:.3f} deg"
        )
        tables.append(
            "[[potentiometers]]\n"
            f'joint = "{pot.joint}"\nsource = "{pot.source}"\n'
            + (f'board = "{pot.board}"\n' if pot.board else "")
            + f"channel = {pot.channel}\ncounts_at_zero = {cal.counts_at_zero:.3f}\n"
            f"deg_per_count = {cal.deg_per_count:.6f}\nsign = {cal.sign}\n"
        )
    return "\n".join(tables)


def maestro_settings(
    show: Annotated[bool, typer.Option("--show", help="Print the Maestro's settings.")] = False,
    set_: Annotated[
        bool, typer.Option("--set", help="Write the settings given (and the hardware file's).")
    ] = False,
    hardware: Annotated[
        Path | None,
        typer.Option(
            "--hardware",
            help="With --set: its servos' min/max and home (off), its serial timeout and baud.",
        ),
    ] = None,
    serial_mode: Annotated[
        str | None,
        typer.Option(
            "--serial-mode",
            help="usb-dual-port, usb-chained, uart-detect-baud or uart-fixed-baud.",
        ),
    ] = None,
    baud: Annotated[int | None, typer.Option("--baud", help="Fixed baud rate [bit/s].")] = None,
    timeout_s: Annotated[
        float | None, typer.Option("--timeout-s", help="Serial timeout [s], 0 = off.")
    ] = None,
    serial_number: Annotated[
        str | None, typer.Option("--serial-number", help="Which Maestro, if several.")
    ] = None,
) -> None:
    """Read or set the Maestro's own settings over USB (serial mode, baud, serial timeout,
    channel home and limits): the device-side watchdog."""
    from biobalance.hardware.pololu.maestro_usb import ChannelSettings, MaestroUsb

    if not (show or set_):
        raise InputError("maestro-settings: give --show, --set, or both")
    dev = MaestroUsb.find(serial_number)
    if set_:
        channels = None
        if hardware is not None:
            from biobalance.hardware.config import load_hardware

            hw = load_hardware(hardware)
            boards = [b for b in hw.boards if b.kind == "maestro"]
            if len(boards) != 1:
                raise InputError(f"maestro-settings: {hardware} has {len(boards)} Maestros, not 1")
            board = boards[0]
            channels = {
                s.channel: ChannelSettings(s.home_us, s.min_us, s.max_us)
                for s in hw.servos
                if s.board == board.name
            }
            if timeout_s is None:
                timeout_s = board.serial_timeout_s
            if baud is None and serial_mode == "uart-fixed-baud":
                baud = hw.serial.baud
        if channels is None and serial_mode is None and baud is None and timeout_s is None:
            raise InputError("maestro-settings: --set needs --hardware or a setting to write")
        dev.write(serial_mode=serial_mode, baud=baud, serial_timeout_s=timeout_s, channels=channels)
        err.print("maestro-settings: written; the Maestro reinitialized", highlight=False)
    if show:
        st = dev.read()
        out.print(
            f"serial mode {st.serial_mode}, fixed baud {st.baud}, serial timeout "
            f"{st.serial_timeout_s:g} s" + (" (off)" if st.serial_timeout_s == 0 else ""),
            highlight=False,
        )
        table = Table(title="channels")
        for col in ("channel", "home", "min_us", "max_us"):
            table.add_column(col, justify="right")
        for c, ch in st.channels.items():
            home = (
                "ignore"
                if ch.home_us is None
                else ("off" if ch.home_us == 0 else f"{ch.home_us:g}")
            )
            table.add_row(str(c), home, f"{ch.min_us:g}", f"{ch.max_us:g}")
        out.print(table)
