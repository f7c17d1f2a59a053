"""``biobalance emulate``: the robot behind a pseudo-terminal that speaks the hardware's
protocol, with the options that make it a test bench: a physical robot that deviates from the
files (``--perturb``, ``--physical``), noisy potentiometers (``--sensor-noise-deg``), a
calibration jig (``--jig``) and the robot's truth with the twin's verdict (``--record-truth``).

Exit codes: 0 stopped (duration over, Ctrl-C, SIGTERM); 2 bad input, before the pty is made.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

import biobalance.cli.options as options
from biobalance.config.errors import InputError

__all__ = ["emulate"]

err = options.err


def emulate(
    hardware: options.HardwareOpt,
    link: Annotated[
        Path,
        typer.Option(
            "--link", help="Path to create as a symlink to the emulator's pseudo-terminal."
        ),
    ],
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Stop after this long [s] (default: until Ctrl-C)."),
    ] = None,
    ic_ankle: Annotated[float, typer.Option("--ic-ankle", help="Initial ankle angle [rad].")] = 0.0,
    joint_damping: Annotated[
        float, typer.Option("--joint-damping", help="Joint friction [N m s/rad] (estimate).")
    ] = 0.05,
    params: options.ParamsOpt = None,
    robot: options.RobotOpt = None,
    perturb: Annotated[
        int | None,
        typer.Option(
            "--perturb",
            help="Hidden deviations drawn with this seed within the Monte Carlo ranges of "
            "examples/sweeps/robot-robust.toml.",
        ),
    ] = None,
    perturb_only: Annotated[
        str | None,
        typer.Option("--perturb-only", help="With --perturb: draw only these (comma list)."),
    ] = None,
    physical: options.PhysicalOpt = None,
    truth: Annotated[
        Path | None, typer.Option("--truth", help="Write the robot's deviations here (JSON).")
    ] = None,
    feet: options.FeetOpt = "contact",
    rerun: options.RerunOpt = False,
    rerun_save: options.RerunSaveOpt = None,
    rerun_connect: options.RerunConnectOpt = None,
    rerun_serve_web: options.RerunServeWebOpt = False,
    sensor_noise: options.SensorNoiseOpt = None,
    noise_seed: Annotated[
        int | None,
        typer.Option("--noise-seed", help="Seed of that noise (default: disturbances.noise_seed)."),
    ] = None,
    jig: Annotated[
        bool,
        typer.Option(
            "--jig",
            help="Hold the robot for good, as a calibration jig does, at the postures read "
            "from standard input, one line each: ANKLE,KNEE,HIP [deg] (for `calibrate`).",
        ),
    ] = False,
    record_truth: Annotated[
        Path | None,
        typer.Option(
            "--record-truth",
            help="Write what the robot really did while every servo was on (true angles, "
            "feet) as a run folder, with the twin's verdict (stands, feet lifted).",
        ),
    ] = None,
    lose_adc_replies_after: Annotated[
        int | None,
        typer.Option(
            "--lose-adc-replies-after",
            help="A flaky A/D line: after this many replies, every other one is lost.",
        ),
    ] = None,
    overwrite: Annotated[
        bool,
        typer.Option("--overwrite", help="Replace an existing --truth or --rerun-save file."),
    ] = False,
) -> None:
    """Emulate the robot behind a pseudo-terminal that speaks the hardware's protocol.

    --sensor-noise-deg is the noise on every potentiometer reading; --rerun and --rerun-save
    show the emulated robot: its true angles [rad], the pulses received [us], spring tensions
    [N] and foot forces [N].
    """
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.hardware.config import load_hardware
    from biobalance.hardware.emulator import adc_link_path, serve
    from biobalance.io.out_path import check_out_dir, check_out_file
    from biobalance.sim.servo_robot import EmulatedRobot

    hw = load_hardware(hardware)
    p = load_params(params)
    rob = load_robot(robot)
    options.check_feet("emulate", feet, "contact")
    if duration is not None and not (math.isfinite(duration) and 0 < duration <= 86400):
        raise InputError(f"emulate: --duration {duration:g} s is not in (0, 86400] s")
    if not (math.isfinite(joint_damping) and 0 <= joint_damping <= 100):
        raise InputError(f"emulate: --joint-damping {joint_damping:g} is not in [0, 100] N m s/rad")
    if not math.isfinite(ic_ankle) or abs(ic_ankle) > math.pi / 2:
        raise InputError(f"emulate: --ic-ankle {ic_ankle:g} rad is not in [-pi/2, pi/2]")
    if lose_adc_replies_after is not None and lose_adc_replies_after < 0:
        raise InputError("emulate: --lose-adc-replies-after must be 0 or more")
    # Refused before the emulator starts: a file that exists, without --overwrite (as
    # identify --out does), and one that cannot be written.
    for path, option in ((truth, "--truth"), (rerun_save, "--rerun-save")):
        if path is not None:
            check_out_file(path, option=option, overwrite=overwrite)
    viewer = options.rerun_viewer("emulate", rerun, rerun_save, rerun_connect, rerun_serve_web)
    if record_truth is not None:
        check_out_dir(record_truth, option="--record-truth")
    pot_noise = _pot_noise(p, sensor_noise, noise_seed)
    if perturb is not None or physical is not None:
        hw, dev = _physical_robot(hw, perturb, perturb_only, physical, truth)
    emu = EmulatedRobot.build(hw, p, rob, np.array([ic_ankle, 0.0, 0.0]), joint_damping, feet=feet)
    if perturb is not None or physical is not None:
        from biobalance.sim.unknowns import scale_bodies

        scale_bodies(emu.plant.model, dev.body_scales())
    emu.jig = jig
    recorder = None
    if record_truth is not None:
        from biobalance.sim.emulator_truth import EmulatorTruth

        recorder = EmulatorTruth(emu, p.with_updates({"plant.feet": feet}))
    where = str(link)
    if any(pot.source == "adc" for pot in hw.potentiometers):
        where += f", the A/D line on {adc_link_path(link)}"
    stream = None
    if viewer is not None or rerun_save is not None:
        from biobalance.report.rerun import EmulatorStream

        # a served web viewer is up while the emulator runs, and stops with it
        stream = EmulatorStream(emu, rob, save=rerun_save, viewer=viewer)
    ticks = [f.sample for f in (stream, recorder) if f is not None]
    if jig:
        ticks.insert(0, _Jig(emu).apply)
    try:
        result = serve(
            hw,
            emu,
            link,
            duration,
            on_ready=lambda: err.print(f"emulating on {where}", highlight=False),
            # each in turn; serve drops what on_tick returns
            on_tick=(lambda: [tick() for tick in ticks]) if ticks else None,
            pot_noise=pot_noise,
            adc_lose_after=lose_adc_replies_after,
        )
    except BaseException:
        if stream is not None:
            stream.recorder.abort()
        raise
    with _stop_requests_ignored():
        if stream is not None:
            written = stream.close()
            if written is not None:
                err.print(f"wrote {written}", highlight=False)
        err.print(
            f"emulator stopped after {result['seconds']:.2f} s: {result['bytes_received']} "
            f"bytes received, {result['errors']} malformed or unknown, {result['late_ticks']} "
            f"ticks late (worst {result['late_max_ms']:.1f} ms), {result['powered']} servos "
            f"powered at the end, final q = {np.round(result['q_deg'], 3).tolist()} deg"
            + (f", {result['adc_lost']} A/D replies lost" if result.get("adc_lost") else "")
            + _fault_times(result),
            highlight=False,
        )
        if recorder is not None:
            _write_truth(recorder, record_truth, rob)


def _fault_times(result: dict) -> str:
    """The summary's times of a flaky A/D line, the slack command and the servos' off, on the
    emulator's clock."""
    lost = result.get("adc_first_lost_s")
    if lost is None:
        return ""
    text = f"; first A/D reply lost at {lost:.3f} s"
    for key, what in (
        ("slack_command_s", "the slack command in"),
        ("servos_off_s", "the last servo off"),
    ):
        t = result.get(key)
        if t is not None and t >= lost:
            text += f", {what} at {t:.3f} s ({1e3 * (t - lost):.0f} ms after)"
    return text + " (emulator time)"


@contextlib.contextmanager
def _stop_requests_ignored():
    """Ctrl-C and SIGTERM are ignored while the served run's files are written.

    The run is over (its ``--duration`` ran out, or a stop request ended it); a stop request
    now, the usual way to end an emulator, would cut the recording or the truth short. It is
    dropped instead: the process ends as soon as they are written, with exit code 0. The
    handlers are restored afterwards (the command may run inside another program).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


class _Jig:
    """``emulate --jig``: postures typed on standard input, ``ANKLE,KNEE,HIP`` [deg], read by a
    thread and applied at the next tick (the real-time loop never waits on the terminal)."""

    def __init__(self, emu) -> None:
        from biobalance.sim.servo_robot import apply_joint_limits

        # The ranges in force (the robot file's, else JOINT_LIMITS_DEG); already applied by
        # EmulatedRobot.build, so this only reads them.
        self.emu, self.limits_rad = emu, apply_joint_limits(emu.plant.model, emu.plant)
        self._pending: list[float] | None = None
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for n, line in enumerate(sys.stdin, start=1):
            text = line.strip()
            if not text:
                continue
            try:
                deg = [float(v) for v in text.split(",")]
            except ValueError:
                deg = []
            lo, hi = self.limits_rad.T
            inside = len(deg) == 3 and bool(
                np.all((lo <= np.radians(deg)) & (np.radians(deg) <= hi))
            )
            if not inside:
                within = np.round(np.degrees(self.limits_rad), 3).tolist()
                err.print(
                    f"emulate --jig: stdin line {n}: '{text}' is not ANKLE,KNEE,HIP in degrees "
                    f"within {within}; ignored",
                    highlight=False, markup=False,
                )  # fmt: skip
                continue
            with self._lock:
                self._pending = deg

    def apply(self) -> None:
        """Move the held robot to the latest posture typed (``serve``'s ``on_tick``), and only
        then say so: a calibration must not read the posture before it (``calibrate`` waits
        for the word)."""
        with self._lock:
            deg, self._pending = self._pending, None
        if deg is not None:
            self.emu.hold_at(np.radians(deg))
            err.print(f"jig: holding the robot at {deg} deg", highlight=False)


def _pot_noise(p, text: str | None, seed: int | None):
    """The emulator's potentiometer errors: ``--sensor-noise-deg``/``--noise-seed`` over the
    parameters' ``[disturbances]`` (None when they add nothing)."""
    from biobalance.hardware.emulator import PotNoise

    d = p.disturbances
    noise = d.sensor_noise_deg
    if text is not None:
        noise = options.numbers(text, "emulate --sensor-noise-deg", 3)
        if min(noise) < 0:
            raise InputError(
                f"emulate --sensor-noise-deg: '{text}' must be 3 comma-separated numbers >= 0"
            )
    pots = PotNoise(noise, d.sensor_bias_deg, d.noise_seed if seed is None else seed)
    return pots if pots.active else None


def _write_truth(recorder, out: Path, rob) -> None:
    """``--record-truth``: the robot's true run as a run folder, judged as the twin's trials
    are (``experiments.trials.robot_summary``), and its verdict in one line."""
    from biobalance.experiments.trials import STAND_ANKLE_DEG, robot_summary
    from biobalance.io.out_path import write_marker
    from biobalance.io.run_folder import write_run

    traj = recorder.trajectory()
    if traj.log.shape[0] == 0:
        err.print(
            f"--record-truth {out}: no servo command drove the robot with every servo on; "
            "nothing written",
            highlight=False,
        )
        return
    s = robot_summary(traj, recorder.p, STAND_ANKLE_DEG)
    keys = ("stands", "failure", "fell", "feet_lifted", "feet_lifted_at_s", "feet_slipped")
    verdict = {k: s.get(k) for k in keys}
    verdict |= {
        "ankle_abs_max_deg": s["ankle_abs_max_deg"],
        "ankle_rms_late_deg": s["ankle_rms_late_deg"],
        "controlled_s": recorder.controlled_s,
        "truncated": recorder.truncated,
        "stand_ankle_deg": STAND_ANKLE_DEG,
    }
    write_marker(out, "emulate")  # biobalance's run folder: --overwrite may replace it later
    write_run(out, traj, recorder.p, rob, engine="emulator truth", extra={"verdict": verdict})
    how = (
        f"stands (not fallen, feet down, |ankle| <= {s['ankle_abs_max_deg']:.2f} deg)"
        if s["stands"]
        else f"does not stand: {s['failure']}"
        + (f" at {s['feet_lifted_at_s']:.2f} s" if s.get("feet_lifted_at_s") is not None else "")
    )
    err.print(
        f"the robot over the {recorder.controlled_s:.2f} s it was driven: {how}, outcome "
        f"{s['outcome']}; wrote {out}",
        highlight=False,
    )


def _physical_robot(hw, seed, only, path, truth):
    """The emulated robot's hidden hardware and deviations (``--perturb``/``--physical``),
    the deviations written to ``truth`` (JSON) and nowhere else."""
    import json

    from biobalance.experiments.identify import deviation as dv
    from biobalance.io.atomic import atomic_write

    if (seed is None) == (path is None):
        raise InputError("emulate: give one of --perturb and --physical")
    if path is not None:
        dev = dv.load_physical(path, hw, "emulate --physical")
    else:
        names = None if only is None else tuple(dv.canonical(n.strip()) for n in only.split(","))
        bad = [n for n in names or () if n not in dv.PRIORS and n != "slack_error_deg"]
        if bad:
            raise InputError(f"emulate: --perturb-only: unknown {', '.join(bad)}")
        dev = dv.draw(seed, len(hw.servos), names)
    physical = dv.physical_hardware(hw, dev)
    if truth is not None:
        data = {
            "deviation": {**dev.values, "slack_error_deg": list(dev.slack_error_deg)},
            "equivalent": dv.equivalent_slack_offsets(hw, dev),
            "seed": seed,
        }
        atomic_write(truth, json.dumps(data, indent=1) + "\n")
    return physical, dev
