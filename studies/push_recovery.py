"""The largest push on the trunk the robot recovers from: compliant profile against stiff.

Both shipped Maestro profiles (examples/hardware/maestro.toml, ankle springs 4.95 m g h, held
by the springs; maestro-compliant.toml, 0.80 m g h, balanced by the controller), each with its
own ``[control]`` (realisation, gains, velocity estimate), in the twin with contact feet, every
imperfection (the servos' stall included), the Maestro's 10-bit pots and 0.1 deg rms noise;
the nominal robot, from two of the paper's angles (+0.01 and -0.02 rad, SPEC 5); a push
forward (+) or backward (-) on the trunk's centre of mass for 0.1 s at 5 s of a 10 s run.
"Recovers" = stands over the whole run (not fallen, feet down, |ankle| <= 5 deg:
``experiments.trials.robot_summary``); the largest push recovered, each way, is the largest
|F| of the grid for which every push up to it recovers from both angles.

    nice -n 15 .venv/bin/python -m studies.push_recovery \
        [--out docs/figures/push_recovery_compliant_vs_stiff.png]

prints the table of docs/compliant-robot.md ("Pushes"), each push's verdict with the largest
|ankle| of its two runs [deg], and draws the figure: the largest |ankle| over the run against
the push, a cross where the robot did not recover. ``--no-stall`` runs the same with servos
that never stall (the twin's ``stall`` off), to see how much of the limit is the servos'
stall torque.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.trials import Trial, robot_output, run_trials
from biobalance.hardware.config import load_hardware
from biobalance.report.figures import pyplot, save_png
from biobalance.sim.twin import ServoOptions

ROOT = Path(__file__).resolve().parents[1]
PROFILES = {
    "stiff (maestro.toml)": ROOT / "examples" / "hardware" / "maestro.toml",
    "compliant (maestro-compliant.toml)": ROOT / "examples" / "hardware" / "maestro-compliant.toml",
}
ICS = (0.01, -0.02)  # two of the paper's angles [SPEC 5], as examples/sweeps/*-push.toml
FORCES_N = tuple(float(f) for f in np.arange(0.5, 6.01, 0.5))  # [estimate] up to gravity's 6.7
PUSH_AT_S, PUSH_S, RUN_S = 5.0, 0.1, 10.0
NOISE_DEG = 0.1  # [estimate] the twin studies' sensor noise


def push_trials(path: Path, signed: list[float], stall: bool = True) -> list[Trial]:
    """One trial per (push, initial angle) on the profile at ``path``."""
    hw = load_hardware(path)
    out = []
    for f in signed:
        for ic in ICS:
            u: dict[str, Any] = {
                "initial.q_rad": [ic, 0.0, 0.0],
                "simulation.duration_s": RUN_S,
                "plant.feet": "contact",
                "disturbances.sensor_noise_deg": [NOISE_DEG] * 3,
                "disturbances.pushes": [
                    {
                        "body": "trunk",
                        "force_N": [f, 0.0],
                        "start_s": PUSH_AT_S,
                        "duration_s": PUSH_S,
                    }
                ],
                **hw.control.gain_updates(),
            }
            out.append(Trial(u, hw, ServoOptions(stall=stall), sensing=True))
    return out


def largest_recovered(forces: list[float], ok: dict[float, bool]) -> float:
    """The largest |F| [N] such that every push of that sign up to it recovered (0: none)."""
    best = 0.0
    for f in sorted(forces, key=abs):
        if not ok[f]:
            break
        best = abs(f)
    return best


def measure(stall: bool = True) -> dict[str, dict[str, Any]]:
    """Every profile's runs: per signed push, recovered from both angles and the max |ankle|."""
    p, robot = load_params(), load_robot()
    signed = [-f for f in reversed(FORCES_N)] + list(FORCES_N)
    out = {}
    for name, path in PROFILES.items():
        res = run_trials(p, robot, push_trials(path, signed, stall), robot_output(), threads=1)
        ok, peak = {}, {}
        for k, f in enumerate(signed):
            pair = res[len(ICS) * k : len(ICS) * (k + 1)]
            ok[f] = all(s["stands"] for s in pair)
            peak[f] = max(s["ankle_abs_max_deg"] or 45.0 for s in pair)
        out[name] = {
            "signed": signed,
            "ok": ok,
            "peak": peak,
            "forward": largest_recovered([f for f in signed if f > 0], ok),
            "backward": largest_recovered([f for f in signed if f < 0], ok),
        }
    return out


def figure(results: dict[str, dict[str, Any]], path: Path) -> None:
    """Max |ankle| against the push per profile; crosses where it did not recover."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    for (name, r), colour in zip(results.items(), ("tab:grey", "tab:blue"), strict=True):
        f = np.array(r["signed"])
        peak = np.minimum([r["peak"][x] for x in f], 8.0)
        good = np.array([r["ok"][x] for x in f])
        ax.plot(f, peak, "-", color=colour, alpha=0.5)
        ax.plot(f[good], peak[good], "o", color=colour,
                label=f"{name}: recovers -{r['backward']:g}..+{r['forward']:g} N")  # fmt: skip
        ax.plot(f[~good], peak[~good], "x", color=colour, markersize=9)
    ax.axhline(5.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel(f"push on the trunk for {PUSH_S:g} s [N] (+ forward)")
    ax.set_ylabel("largest |ankle| of the run [deg] (8 = fell)")
    ax.set_title("Push recovery in the twin, contact feet: o recovers, x falls or lifts its feet")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8)
    ax.set_ylim(0, 8.5)
    save_png(fig, path)


def main(argv: list[str] | None = None) -> int:
    """Print the table and draw the figure (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=ROOT / "docs" / "figures" / "push_recovery_compliant_vs_stiff.png",
    )
    ap.add_argument("--no-stall", action="store_true", help="servos that never stall")
    args = ap.parse_args(argv)
    results = measure(stall=not args.no_stall)
    for name, r in results.items():
        cells = " ".join(
            f"{f:+g}:{'ok' if r['ok'][f] else 'x'}({r['peak'][f]:.1f})" for f in r["signed"]
        )
        print(f"{name}: recovers up to {r['backward']:g} N backward, {r['forward']:g} N forward")
        print(f"    {cells}")
    figure(results, args.out)
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
