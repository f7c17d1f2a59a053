"""Which hardware balances a compliant robot: a stand-probability map over the ankle's
stiffness ratio and the servos' update rate.

The robots of examples/sweeps/compliant-robust.toml (its first ``--draws`` draws of the
unknowns: masses, COM heights, inertia, springs, servo speed, slack angles, sensor bias,
friction, the initial angle; same seed), in the twin with contact feet, every imperfection
(the servos' stall included), the Maestro's 10-bit pots and 0.1 deg rms noise, 20 s, the
compliant profile's controller and estimate (maestro-compliant.toml ``[control]``), each run
paired with the controller off (same draw and noise seed). Two hardware axes:

- the ankle's stiffness ratio k / (m g h): the physical springs scaled by ratio / 0.80 on top
  of the draw's ``spring_scale`` (the pipeline keeps the file's springs, as
  examples/sweeps/compliant-stiffness.toml does);
- the servos' update rate ``[servo_model] update_rate_hz``: 50 Hz (an analog hobby servo, the
  paper's), 100, 333 Hz (a digital hobby servo) and 1000 Hz (a smart bus servo's position
  loop); the commands stay at the Maestro's serial budget (125 Hz).

Each cell gives the fraction *balanced by the controller* (stands, and falls with the
controller off) and the fraction standing with the controller off::

    nice -n 15 .venv/bin/python -m studies.compliant_design --draws 20 \
        [--out docs/figures/compliant_design_stand_map.png]

prints the table of docs/compliant-robot.md ("Which hardware") and draws the map.

``--sensors`` instead asks what a better angle sensor buys: the nominal robot from the four
angles, 20 s, the sensor's noise (0-0.3 deg rms) and resolution (the Maestro's 10-bit pots,
0.264 deg/count, or a 14-bit encoder, 0.0165 deg/count) against the two velocity estimates;
the Kalman filter is told each sensor's error (noise and rounding in quadrature)::

    nice -n 15 .venv/bin/python -m studies.compliant_design --sensors
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.sweep.spec import load_spec
from biobalance.experiments.sweep.stats import wilson_interval
from biobalance.experiments.trials import Trial, robot_output, run_trials
from biobalance.report.figures import pyplot, save_png

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "sweeps" / "compliant-robust.toml"
PROFILE_RATIO = 0.80  # maestro-compliant.toml's ankle ratio (`biobalance pipeline`)
RATIOS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.2)
UPDATE_HZ = (50.0, 100.0, 333.0, 1000.0)


def cell_trials(base: list[Trial], ratio: float, update_hz: float, off: bool) -> list[Trial]:
    """The draws at one cell: springs scaled to ``ratio``, servos at ``update_hz``."""
    out = []
    for t in base:
        hw = t.hardware
        hw = hw.model_copy(
            update={"servo_model": hw.servo_model.model_copy(update={"update_rate_hz": update_hz})}
        )
        u: dict[str, Any] = dict(t.updates)
        u["spring_scale"] = u.get("spring_scale", 1.0) * ratio / PROFILE_RATIO
        if off:
            u["controller.variant"] = "off"
        out.append(dataclasses.replace(t, updates=u, hardware=hw))
    return out


def measure(draws: int) -> dict[tuple[float, float], dict[str, int]]:
    """Every cell's counts: trials, balanced by the controller, standing with it off."""
    p, robot = load_params(), load_robot()
    sweep = load_spec(SPEC, p, robot)
    base = [sweep.runner_trial(i) for i in range(draws)]
    out = {}
    for hz in UPDATE_HZ:
        for ratio in RATIOS:
            on = run_trials(
                sweep.base, robot, cell_trials(base, ratio, hz, False), robot_output(), threads=1
            )
            off = run_trials(
                sweep.base, robot, cell_trials(base, ratio, hz, True), robot_output(), threads=1
            )
            out[(ratio, hz)] = {
                "n": draws,
                "stands": sum(a["stands"] for a in on),
                "balanced": sum(
                    a["stands"] and not b["stands"] for a, b in zip(on, off, strict=True)
                ),
                "off_stands": sum(b["stands"] for b in off),
            }
            c = out[(ratio, hz)]
            print(f"ratio {ratio:.2f}, servo {hz:g} Hz: {c}", file=sys.stderr, flush=True)
    return out


def figure(cells: dict[tuple[float, float], dict[str, int]], draws: int, path: Path) -> None:
    """The map: fraction balanced by the controller per cell, the count written in it."""
    plt = pyplot()
    grid = np.array([[cells[(r, hz)]["balanced"] / draws for r in RATIOS] for hz in UPDATE_HZ])
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    im = ax.imshow(grid, origin="lower", cmap="viridis", vmin=0, vmax=1, aspect="auto")
    for i, hz in enumerate(UPDATE_HZ):
        for j, r in enumerate(RATIOS):
            c = cells[(r, hz)]
            ax.text(
                j,
                i,
                f"{c['balanced']}/{draws}\noff {c['off_stands']}",
                ha="center",
                va="center",
                fontsize=7,
                color="w" if grid[i, j] < 0.6 else "k",
            )
    ax.set_xticks(range(len(RATIOS)), [f"{r:g}" for r in RATIOS])
    ax.set_yticks(range(len(UPDATE_HZ)), [f"{hz:g}" for hz in UPDATE_HZ])
    ax.set_xlabel("ankle springs / gravity's toppling stiffness m g h")
    ax.set_ylabel("servo update rate [Hz]")
    ax.set_title(
        f"Balanced by the controller, {draws} drawn robots per cell (off n: stand with it off)",
        fontsize=9,
    )
    fig.colorbar(im, ax=ax, label="fraction balanced by the controller")
    save_png(fig, path)


NOISE_DEG = (0.0, 0.05, 0.1, 0.2, 0.3)
RESOLUTION_DEG = {"10-bit pot": 0.264, "14-bit encoder": 270.0 / 16383}  # [estimate] 270 deg
ICS = (0.01, -0.01, 0.02, -0.02)  # [SPEC 5]


def sensor_row(noise_deg: float, step_deg: float, estimate: str) -> dict[str, Any]:
    """The nominal robot from the four angles with one sensor and one velocity estimate."""
    from biobalance.hardware.config import load_hardware
    from biobalance.sim.twin import ServoOptions

    hw = load_hardware(ROOT / "examples" / "hardware" / "maestro-compliant.toml")
    # the twin reads a pot through its counts at zero and its step (sensors.pot_reading): a
    # finer sensor is the same 270 deg over more counts, centred at upright
    pots = tuple(
        pot
        if step_deg == pot.deg_per_count
        else pot.model_copy(
            update={"deg_per_count": step_deg, "counts_at_zero": 135.0 / step_deg - 0.5}
        )
        for pot in hw.potentiometers
    )
    err = max(math.hypot(noise_deg, step_deg / math.sqrt(12.0)), 1e-3)
    control = hw.control.model_copy(
        update={"velocity_estimate": estimate, "estimate_noise_deg": err}
    )
    hw = hw.model_copy(update={"potentiometers": pots, "control": control})
    trials = [
        Trial(
            {
                "initial.q_rad": [ic, 0.0, 0.0],
                "simulation.duration_s": 20.0,
                "plant.feet": "contact",
                "disturbances.sensor_noise_deg": [noise_deg] * 3,
                **hw.control.gain_updates(),
            },
            hw,
            ServoOptions(stall=True),
            sensing=True,
        )
        for ic in ICS
    ]
    res = run_trials(load_params(), load_robot(), trials, robot_output(), threads=1)
    amp = [0.5 * s["ankle_peak_to_peak_last_quarter_deg"] for s in res if s["stands"]]
    return {
        "stands": sum(s["stands"] for s in res),
        "sway": sum(s["outcome"] == "sway" for s in res),
        "amp": (min(amp), max(amp)) if amp else None,
    }


def sensors_table() -> None:
    """Print the sensor table (module docstring, ``--sensors``)."""
    print("| sensor | noise [deg rms] | estimate | stands | sway (sustained) | amplitude [deg] |")
    print("|---|---:|---|---|---|---|")
    for name, step in RESOLUTION_DEG.items():
        for noise in NOISE_DEG:
            for estimate in ("difference", "kalman"):
                r = sensor_row(noise, step, estimate)
                amp = "-" if r["amp"] is None else f"{r['amp'][0]:.2f}-{r['amp'][1]:.2f}"
                print(
                    f"| {name} ({step:.4g} deg/count) | {noise:g} | {estimate} | "
                    f"{r['stands']}/4 | {r['sway']}/4 | {amp} |",
                    flush=True,
                )


def main(argv: list[str] | None = None) -> int:
    """Print the table and draw the map (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=20, help="drawn robots per cell (20)")
    ap.add_argument(
        "--out", type=Path, default=ROOT / "docs" / "figures" / "compliant_design_stand_map.png"
    )
    ap.add_argument("--sensors", action="store_true", help="the sensor table instead")
    args = ap.parse_args(argv)
    if args.sensors:
        sensors_table()
        return 0
    cells = measure(args.draws)
    n_runs = 2 * args.draws * len(cells)
    print(
        f"{len(cells)} cells x {args.draws} draws, each with and without the controller: "
        f"{n_runs} runs of 20 s"
    )
    print("| servo update [Hz] | " + " | ".join(f"ratio {r:g}" for r in RATIOS) + " |")
    print("|---|" + "---|" * len(RATIOS))
    for hz in UPDATE_HZ:
        row = []
        for r in RATIOS:
            c = cells[(r, hz)]
            lo, _ = wilson_interval(c["balanced"], c["n"])
            row.append(f"{c['balanced']}/{c['n']} (off {c['off_stands']}; >= {lo:.2f})")
        print(f"| {hz:g} | " + " | ".join(row) + " |")
    figure(cells, args.draws, args.out)
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
