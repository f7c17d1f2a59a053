"""The hardware loop against the emulator (targets: the runner's period p99 over a
bare fixed-rate loop's p99, same machine, same run, <= 1.1; one controller step, controller +
pipeline + encode, p99 <= 100 us).

    .venv/bin/python benchmarks/bench_hardware_loop.py [--seconds 10] [--repeats 3]
        [--hardware FILE] [--realtime] [--json FILE]

``--realtime`` applies ``biobalance run --realtime``'s settings (SCHED_FIFO, mlockall, one
CPU; hardware/realtime.py) to this process first, for both loops alike, and the runner's
GC-off option.

Measured in one run, on this machine:
1. one controller step in isolation, both realisations (the file's, and "torque"), both forms:
   the Python reference path (controller_step + pipeline.command_pulses + CommandShaper +
   the driver's frame) and the compiled one the runner uses (hardware/fast_step.py),
2. ``--repeats`` pairs of: a bare fixed-rate loop that does nothing (the scheduler's own
   jitter: the floor), then ``biobalance run`` logic (in this process, built as the CLI builds
   it) against ``biobalance emulate`` (a subprocess) over a pseudo-terminal, commands at
   50 Hz, then on the same emulator the same loop doing nothing but the sensor read (the
   emulator's round trip: the floor of any runner with a synchronous read).

Numbers (``--seconds 5 --repeats 3``, examples/hardware/maestro.toml, equilibrium; Intel Xeon,
2 cores shared with other engineers' work, load average measured by ``uptime``):

- load ~6.5: step p99 compiled 25.2 us (equilibrium) / 26.0 us (torque), Python path
  4300 / 4335 us (p50 66 / 81 us, compiled 12.6 / 12.4 us). Ratios 1.035, 1.221, 3.085
  (bare loop p99 7.97, 6.02, 1.62 ms; runner 8.25, 7.35, 5.01 ms).
- load ~12: step p99 compiled 81.8 / 69.8 us, Python path 8427 / 8364 us. Ratios 1.384,
  1.119, 1.688; the loop with only the sensor read: p99 8.90, 5.51, 10.73 ms (runner over
  it 1.26, 1.63, 1.18); the emulator was late on most of its ticks and the robot fell
  (joint limit) in two of the three runs.
- before this work (as first reported): ratio 1.61 (1.71 with --realtime), step p99 176 us.

The step target is met; the period ratio is met in one pair of six, on this loaded machine,
where the emulator's round trip, not the runner's work, sets the p99. No quiet machine was
available to show it.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import cpu_name

from biobalance.config.params import load_params
from biobalance.control.controller import configure, controller_step, initial_state, new_signals
from biobalance.hardware import link as hwlink
from biobalance.hardware import safety
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import load_hardware, with_realisation
from biobalance.hardware.runner import Runner, RunOptions, wait_until
from biobalance.hardware.safety import CommandShaper
from biobalance.trajectory import COLUMNS

REALTIME = False  # --realtime: the runner's RunOptions.realtime too (GC off in the loop)

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "examples" / "hardware" / "maestro.toml"


def bare_loop(seconds: float, period: float = 1e-3, work=None) -> dict:
    """The runner's timing logic (sleep + spin, re-anchor after a miss) with no work at all,
    or with only ``work()`` each sample (the sensor read: the emulator's round trip)."""
    t0 = t_prev = time.perf_counter()
    periods, overruns = [], 0
    for k in range(round(seconds / period)):
        deadline = t0 + k * period
        wait_until(deadline)
        t_now = time.perf_counter()
        if work is not None:
            try:
                work()
            except TimeoutError:  # a fallen robot's pot at a rail: the round trip happened
                pass
        if t_now - deadline > period:
            overruns += 1
            t0 += t_now - deadline
        if k:
            periods.append(t_now - t_prev)
        t_prev = t_now
    ms = np.array(periods) * 1e3
    return {
        "period_p50_ms": float(np.percentile(ms, 50)),
        "period_p99_ms": float(np.percentile(ms, 99)),
        "period_max_ms": float(ms.max()),
        "overruns": overruns,
    }


def _params(hw):
    """params.toml with the hardware file's [control] gains, as ``biobalance run`` does."""
    p = load_params()
    updates = hw.control.gain_updates() if hasattr(hw.control, "gain_updates") else {}
    return p.with_updates(updates) if updates else p


def controller_step_time(hw, n: int = 20000) -> dict:
    """One command sample, n times, both forms of the runner's step on random postures.

    ``python``: controller_step + ``ServoLink.realisation_pulses`` (pipeline.command_pulses) +
    CommandShaper + the driver's frame (ServoLink.send to a NullPort): the reference path.
    ``compiled``: hardware/fast_step.py's one call (the same plus the log row), what the
    runner uses; tests/hardware/test_fast_step.py checks the two agree to the bit.
    """
    p = _params(hw)
    arms = np.array(p.muscles.moment_arms_m, dtype=float)
    rng = np.random.default_rng(0)
    qs = np.radians(rng.uniform(-1, 1, (n, 3)))
    out = {}
    for form in ("python", "compiled"):
        cfg, state, sig = configure(p), initial_state(), new_signals()
        bus = hwlink.ServoLink(hw, NullPort())
        start = safety.slack_pulses(hw)
        shaper = CommandShaper(start, hw.safety.max_step_us, 25)
        n_cols = len(COLUMNS) + len(hw.servos) + 4
        fast = bus.compiled_step(cfg, arms, start, hw.safety.max_step_us, 25, None, n_cols)
        limit = np.radians(30.0)
        times = np.zeros(n)
        for k in range(n):
            t = time.perf_counter()
            if form == "python":
                controller_step(cfg, state, qs[k], qs[k] * 0.1, sig)
                bus.send(shaper(bus.realisation_pulses(sig, arms)))
            else:
                nb = fast.step(state, qs[k], qs[k] * 0.1, sig, limit, True, 0.0)
                bus.write_frame(fast.frame[:nb])
            times[k] = time.perf_counter() - t
        us = times[100:] * 1e6
        out[form] = {
            "step_p50_us": float(np.percentile(us, 50)),
            "step_p99_us": float(np.percentile(us, 99)),
        }
    return out


def against_emulator(hw, hw_path: Path, seconds: float) -> dict:
    p = _params(hw)
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "robot.tty"
        emu = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "biobalance.cli",
                "emulate",
                "--hardware",
                str(hw_path),
                "--link",
                str(link),
            ],
            stderr=subprocess.PIPE,
            text=True,
        )
        while not link.is_symlink():
            if emu.poll() is not None:
                raise RuntimeError(emu.communicate())
            time.sleep(0.05)
        emu.stderr.readline()  # "emulating on ...": its loop is serving
        line = hwlink.open_serial(str(link), hw)
        # As `biobalance run` builds it (cli/hardware.py): 50 Hz commands, the file's step
        # limit and ramp, the bumpless start, the clamp count.
        opts = RunOptions(
            duration_s=seconds,
            command_rate_hz=50.0,
            watchdog_s=0.5,  # the most RunOptions takes
            max_step_us=hw.safety.max_step_us,
            start_ramp_s=hw.safety.start_ramp_s,
            realtime=REALTIME,
        )
        try:
            runner = Runner(
                p,
                [s.name for s in hw.servos],
                hwlink.angle_reader(hw, hwlink.MaestroPots(hw, line), 1e-3),
                None,  # the hardware file's realisation: the compiled step
                hwlink.ServoLink(hw, line),
                Path(tmp) / "log",
                opts,
                posture_pulses=lambda q: safety.posture_pulses(hw, q),
                pulse_limits_us=(
                    np.array([s.min_us for s in hw.servos]),
                    np.array([s.max_us for s in hw.servos]),
                ),
            )
            report = runner.run()
            # The same loop doing nothing but the sensor read, on the same emulator (its
            # servos now off): the floor any runner with a synchronous read sits on.
            pots = hwlink.MaestroPots(hw, line)
            read_only = bare_loop(seconds, work=pots.read_counts)
        finally:
            line.close()
            emu.terminate()
        emu_err = " ".join(emu.communicate()[1].split())
    out = {k: v for k, v in report.__dict__.items() if k != "extra"}
    out["step_path"] = report.extra.get("step_path")
    out["read_only_loop"] = read_only
    out["emulator"] = emu_err
    return out


def main() -> None:
    global REALTIME
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3, help="bare loop + run pairs")
    ap.add_argument("--hardware", type=Path, default=HW)
    ap.add_argument("--json")
    ap.add_argument("--realtime", action="store_true")
    args = ap.parse_args()
    if args.realtime:
        from biobalance.hardware.realtime import enter_realtime

        print(enter_realtime())
        REALTIME = True
    hw = load_hardware(args.hardware)
    result = {
        "machine": cpu_name(),
        "python": platform.python_version(),
        "hardware": args.hardware.name,
        "controller_step": {},
        "pairs": [],
    }
    for real in ("equilibrium", "torque"):
        c = controller_step_time(with_realisation(hw, real))
        result["controller_step"][real] = c
        print(
            f"one controller step, {real} (controller + pipeline + encode, no I/O): "
            f"python path p50 {c['python']['step_p50_us']:.1f} us, p99 "
            f"{c['python']['step_p99_us']:.1f} us; compiled (the runner's) p50 "
            f"{c['compiled']['step_p50_us']:.1f} us, p99 {c['compiled']['step_p99_us']:.1f} us"
        )
    for i in range(args.repeats):
        b = bare_loop(args.seconds)
        r = against_emulator(hw, args.hardware, args.seconds)
        ratio = r["period_p99_ms"] / b["period_p99_ms"]
        result["pairs"].append({"bare_loop": b, "run_vs_emulator": r, "ratio_p99": ratio})
        print(
            f"[{i + 1}/{args.repeats}] bare 1 kHz loop (no work), {args.seconds:g} s: period "
            f"p50 {b['period_p50_ms']:.3f} ms, p99 {b['period_p99_ms']:.3f} ms, max "
            f"{b['period_max_ms']:.1f} ms, overruns {b['overruns']}"
        )
        print(
            f"[{i + 1}/{args.repeats}] run vs emulator ({hw.control.realisation}, step "
            f"{r['step_path']}), {args.seconds:g} s: {r['reason']}; period p50 "
            f"{r['period_p50_ms']:.3f} ms, p99 {r['period_p99_ms']:.3f} ms, max "
            f"{r['period_max_ms']:.1f} ms, overruns {r['overruns']}; step p50 "
            f"{r['step_p50_us']:.1f} us, p99 {r['step_p99_us']:.1f} us; ratio {ratio:.3f}"
        )
        ro = r["read_only_loop"]
        print(
            f"    the same loop with only the sensor read (emulator round trip): period p99 "
            f"{ro['period_p99_ms']:.3f} ms, overruns {ro['overruns']}; runner / it = "
            f"{r['period_p99_ms'] / ro['period_p99_ms']:.3f}"
        )
        print(f"    emulator: {r['emulator']}")
    ratios = [x["ratio_p99"] for x in result["pairs"]]
    steps = [c["compiled"]["step_p99_us"] for c in result["controller_step"].values()]
    result["ratio_p99"] = {
        "min": min(ratios),
        "median": float(np.median(ratios)),
        "max": max(ratios),
    }
    print(
        f"runner p99 period / bare loop p99 period over {len(ratios)} pairs: min "
        f"{min(ratios):.3f}, median {np.median(ratios):.3f}, max {max(ratios):.3f} (target <= "
        f"1.1); compiled step p99 {max(steps):.1f} us, worse realisation (target <= 100 us)"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
