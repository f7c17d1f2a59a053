"""Closing the loop over a pty (docs/identification.md, "The second robot, end to end over the
pty"): gain sets run by ``biobalance run`` on the emulated robot, judged from the emulator's
own truth.

    .venv/bin/python studies/closing_the_loop_pty.py \
        --physical examples/deviations/ankle-bias.toml --friction 0.7616 \
        --set "shipped=0.02,1.0" --set "default twin=0.02962,0.2158" \
        --set "identified twin=0.04785,0.6834" \
        [--ic 0.01,-0.01,0.02,-0.02] [--noise-seeds 1] [--duration 20] \
        --out results/closing-the-loop-ankle-bias/pty [--figure docs/figures/pty_loop.png]

For every set, initial ankle angle and noise seed, one run as a user types it:

    biobalance emulate --hardware HW --link L --physical TRUTH --params P --feet contact \
        --ic-ankle IC --sensor-noise-deg 0.1,0.1,0.1 --noise-seed S --record-truth DIR/truth &
    biobalance run --hardware RUN_HW --port L --duration D --watchdog-ms 500 \
        --max-overruns-pct 100 --log DIR/run

The emulator's ``HW`` is ``--hardware`` (examples/hardware/maestro.toml), what the deviation
``TRUTH`` deviates from; ``run``'s ``RUN_HW`` is ``--run-hardware`` (default the same; a
calibrated copy, studies/calibrate_over_pty.py) with its ``[control]`` gains replaced by
the set's (``run`` takes its gains from there). ``P`` sets the foot friction. ``run`` sees
only the Maestro's pots (10 bits, the emulator's 0.1 deg rms noise on every reading); the
verdict is the emulator's truth judged by the twin's own summary
(``experiments.trials.robot_summary``: stands = not fallen, feet down, |ankle| <= 5 deg). It
prints a markdown row per set, writes ``runs.json`` and, with ``--figure``, the stands per
set and the true ankle of each set from the first initial angle. Every run is real time: a
20 s run takes ~30 s with start-up. """

from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "biobalance.cli"]
HARDWARE = ROOT / "examples" / "hardware" / "maestro.toml"


def hardware_with_gains(text: str, kp: float, kd_over_kp: float) -> str:
    """The hardware file's text with its ``[control]`` ankle Kp and Kd/Kp replaced."""
    text, n1 = re.subn(r"(?m)^kp = \[[^\]]*\]", f"kp = [{kp!r}, 0.0, 0.0]", text, count=1)
    text, n2 = re.subn(r"(?m)^kd_over_kp = .*$", f"kd_over_kp = {kd_over_kp!r}", text, count=1)
    if n1 != 1 or n2 != 1:
        raise SystemExit("closing_the_loop_pty: no [control] kp / kd_over_kp in the hardware file")
    return text


def one_run(args, hw: Path, folder: Path, ic: float, seed: int) -> dict:
    """One emulator (the robot: the emulator's hardware file and the deviation) + ``run``
    pair (``hw``: the run's hardware file with the set's gains); the emulator's verdict and
    the run's timing."""
    link = folder / "robot.tty"
    emu = subprocess.Popen(
        [*CLI, "emulate", "--hardware", str(args.hardware), "--link", str(link), "--physical",
         str(args.physical), "--params", str(args.out / "plant.toml"), "--feet",
         "contact", "--ic-ankle", repr(ic), "--sensor-noise-deg", args.noise, "--noise-seed",
         str(seed), "--record-truth", str(folder / "truth")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    t_end = time.monotonic() + 60
    while not link.is_symlink():
        if emu.poll() is not None or time.monotonic() > t_end:
            emu.kill()
            raise SystemExit(f"emulator did not start: {emu.communicate()[1]}")
        time.sleep(0.05)
    try:
        r = subprocess.run(
            [*CLI, "run", "--hardware", str(hw), "--port", str(link), "--duration",
             repr(args.duration), "--watchdog-ms", "500", "--max-overruns-pct", "100",
             "--log", str(folder / "run")],
            capture_output=True, text=True, timeout=args.duration + 120,
        )  # fmt: skip
    finally:
        emu.send_signal(signal.SIGTERM)
        _, emu_err = emu.communicate(timeout=120)
    summary = json.loads((folder / "truth" / "summary.json").read_text())
    timing = json.loads((folder / "run" / "timing.json").read_text())
    return {
        "ic": ic,
        "noise_seed": seed,
        "run_rc": r.returncode,
        "run_reason": timing.get("reason"),
        "overruns": timing.get("overruns"),
        **summary["verdict"],
        "emulator": emu_err.strip().splitlines()[-2:],
    }


def table(rows: list[dict], sets: dict[str, tuple[float, float]]) -> str:
    """One markdown row per set."""
    out = [
        "| gains | Kp ankle | Kd/Kp [s] | stands | feet lifted (at [s]) | max abs ankle [deg] "
        "| late rms [deg] | run overruns |",
        "|---|---:|---:|---:|---|---|---|---|",
    ]
    for name, (kp, kdr) in sets.items():
        rs = [r for r in rows if r["set"] == name]
        lifted = [r["feet_lifted_at_s"] for r in rs if r["feet_lifted"]]
        amax = [r["ankle_abs_max_deg"] for r in rs]
        rms = [r["ankle_rms_late_deg"] for r in rs]
        at = f" ({min(lifted):.1f}-{max(lifted):.1f})" if lifted else ""
        out.append(
            f"| {name} | {kp:g} | {kdr:g} | {sum(r['stands'] for r in rs)} / {len(rs)} | "
            f"{len(lifted)}{at} | {min(amax):.2f}-{max(amax):.2f} | "
            f"{min(rms):.2f}-{max(rms):.2f} | {min(r['overruns'] for r in rs)}-"
            f"{max(r['overruns'] for r in rs)} |"
        )
    return "\n".join(out)


def figure(rows: list[dict], sets: dict, out: Path, root: Path, ic: float, seed: int) -> None:
    """Stands per set, and each set's true ankle angle from one initial angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.8), width_ratios=(1, 2.2))
    names = list(sets)
    stands = [sum(r["stands"] for r in rows if r["set"] == n) for n in names]
    totals = [sum(1 for r in rows if r["set"] == n) for n in names]
    ax0.barh(range(len(names)), totals, color="0.85", label="runs")
    ax0.barh(range(len(names)), stands, color="tab:green", label="stands")
    ax0.set_yticks(range(len(names)), names)
    ax0.invert_yaxis()
    ax0.set_xlabel("runs over the pty")
    ax0.legend(loc="lower right", fontsize=8)
    for name in names:
        folder = root / _slug(name) / f"ic{ic:+.3f}-seed{seed}" / "truth"
        path = folder / "trajectory.csv"
        header = path.read_text().split("\n", 1)[0].split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(0, header.index("q_ankle")))
        ax1.plot(data[:, 0], np.degrees(data[:, 1]), lw=0.8, label=name)
    ax1.set_xlabel("time since the first command [s]")
    ax1.set_ylabel("true ankle [deg]")
    ax1.set_title(f"the emulator's truth, ankle from {ic:+g} rad, noise seed {seed}", fontsize=9)
    ax1.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--physical", type=Path, required=True)
    ap.add_argument("--friction", type=float, default=None)
    ap.add_argument("--set", action="append", required=True, help="NAME=KP,KD_OVER_KP")
    ap.add_argument("--ic", default="0.01,-0.01,0.02,-0.02")
    ap.add_argument("--noise-seeds", default="1")
    ap.add_argument("--noise", default="0.1,0.1,0.1")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--hardware", type=Path, default=HARDWARE, help="what --physical deviates from")
    ap.add_argument(
        "--run-hardware", type=Path, default=None,
        help="the hardware file `run` uses, gains replaced (default --hardware; e.g. calibrated)",
    )  # fmt: skip
    args = ap.parse_args()
    sets = {}
    for s in args.set:
        name, _, values = s.partition("=")
        kp, kdr = (float(v) for v in values.split(","))
        sets[name] = (kp, kdr)
    ics = [float(v) for v in args.ic.split(",")]
    seeds = [int(v) for v in args.noise_seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    plant = f"plant.friction = {args.friction!r}\n" if args.friction is not None else ""
    (args.out / "plant.toml").write_text(plant)
    base = (args.run_hardware or args.hardware).read_text()
    rows = []
    t0 = time.perf_counter()
    for name, (kp, kdr) in sets.items():
        hw = args.out / f"{_slug(name)}.toml"
        hw.write_text(hardware_with_gains(base, kp, kdr))
        for ic in ics:
            for seed in seeds:
                folder = args.out / _slug(name) / f"ic{ic:+.3f}-seed{seed}"
                folder.mkdir(parents=True, exist_ok=True)
                row = {
                    "set": name,
                    "kp": kp,
                    "kd_over_kp": kdr,
                    **one_run(args, hw, folder, ic, seed),
                }
                rows.append(row)
                print(
                    f"[{time.perf_counter() - t0:6.0f} s] {name}, ic {ic:+g}, seed {seed}: "
                    f"{'stands' if row['stands'] else row['failure']}, max |ankle| "
                    f"{row['ankle_abs_max_deg']:.2f} deg, {row['overruns']} overruns",
                    flush=True,
                )
    (args.out / "runs.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(table(rows, sets))
    if args.figure is not None:
        figure(rows, sets, args.figure, args.out, ics[0], seeds[0])
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
