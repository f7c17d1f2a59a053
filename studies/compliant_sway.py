"""What sets the compliant robot's sway, and which option brings it into the paper's band.

The compliant profile (examples/hardware/maestro-compliant.toml) in the twin with contact
feet, every imperfection (the servos' stall included), the Maestro's 10-bit pots and 0.1 deg
rms sensor noise, from the paper's four initial ankle angles [SPEC 5], each run also with the
controller off (same noise seed). Each row changes one thing: a diagnostic (no noise, the true
state, an ideal servo) to find what sets the amplitude, or a switchable option of the hardware
file's ``[control]`` section (the velocity estimate, the prediction, the co-contraction of the
equilibrium realisation, the ankle/hip split, the gains). docs/compliant-robot.md shows the
table this prints::

    nice -n 15 .venv/bin/python -m studies.compliant_sway            # 60 s runs, ~20 min
    nice -n 15 .venv/bin/python -m studies.compliant_sway --duration 20

Amplitude = half the ankle's peak-to-peak over the last quarter of the metric window
(``summarize``'s ``ankle_peak_to_peak_last_quarter_deg`` / 2), the paper's C1 band being
0.25-1 deg; range = the ankle's min..max over the metric window (the second half); period =
``sway_period_s`` (sway only). "stands" = not fallen, feet down, |ankle| <= 5 deg over the run
(``experiments.trials.robot_summary``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.trials import Trial, robot_output, run_trials
from biobalance.hardware.config import HardwareConfig, load_hardware
from biobalance.sim.twin import ServoOptions

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "examples" / "hardware" / "maestro-compliant.toml"
ICS = (0.01, -0.01, 0.02, -0.02)  # [SPEC 5]
NOISE_DEG = 0.1  # [estimate] the twin studies' sensor noise, every joint
PAPER = "difference"  # the paper's form: the filtered difference of the pots


@dataclass(frozen=True)
class Row:
    """One line of the comparison: what changes from the profile."""

    label: str
    control: dict[str, Any] = field(default_factory=dict)  # [control] changes
    updates: dict[str, Any] = field(default_factory=dict)  # parameter changes
    sensing: bool = True
    servo: dict[str, bool] = field(default_factory=dict)  # ServoOptions switched off
    noise_deg: float = NOISE_DEG


ROWS = (
    Row("paper's form: filtered difference (5 ms)", {"velocity_estimate": PAPER}),
    Row("diagnostic: no sensor noise", {"velocity_estimate": PAPER}, noise_deg=0.0),
    Row(
        "diagnostic: true angle and velocity (no pots)", {"velocity_estimate": PAPER}, sensing=False
    ),
    Row(
        "diagnostic: servos take every pulse (no 50 Hz latch)",
        {"velocity_estimate": PAPER},
        servo={"update_rate": False},
    ),
    Row("diagnostic: no servo dead band", {"velocity_estimate": PAPER}, servo={"deadband": False}),
    Row(
        "diagnostic: a command every sample (no serial budget)",
        {"velocity_estimate": PAPER},
        servo={"command_rate": False},
    ),
    Row("difference filtered over 20 ms", {"velocity_estimate": PAPER, "velocity_filter_s": 0.02}),
    Row("difference filtered over 40 ms", {"velocity_estimate": PAPER, "velocity_filter_s": 0.04}),
    Row("difference + prediction 50 ms", {"velocity_estimate": PAPER, "predict_s": 0.05}),
    Row("Kalman, sigma_a 1 rad/s^2", {"estimate_accel_rad_s2": 1.0}),
    Row("Kalman, sigma_a 3 rad/s^2", {"estimate_accel_rad_s2": 3.0}),
    Row("**Kalman, sigma_a 10 rad/s^2 (the profile)**", {}),
    Row("Kalman, sigma_a 30 rad/s^2", {"estimate_accel_rad_s2": 30.0}),
    Row("Kalman, sigma_a 100 rad/s^2", {"estimate_accel_rad_s2": 100.0}),
    Row("Kalman + prediction 30 ms", {"predict_s": 0.03}),
    Row("Kalman + co-contraction (pretension 2 mm)", {"pretension_m": 0.002}),
    Row("Kalman + hip Kp 0.5 (ankle/hip split)", {"kp": (2.5, 0.0, 0.5)}),
    Row("Kalman, ankle Kp 1.5", {"kp": (1.5, 0.0, 0.0)}),
    Row("Kalman, ankle Kp 4", {"kp": (4.0, 0.0, 0.0)}),
    Row("Kalman, Kd/Kp 0.2 s", {"kd_over_kp": 0.2}),
    Row("Kalman, Kd/Kp 0.8 s", {"kd_over_kp": 0.8}),
    Row("Kalman, the loop at 500 Hz (run --rate 500)", {}, {"controller.rate_hz": 500.0}),
    # `biobalance tune --spec examples/sweeps/compliant-long.toml --duration 60 --budget 28`'s
    # best gains (its cost: the smallest max |ankle| + late rms sway that stands)
    Row(
        "Kalman, tune's gains: ankle Kp 1.938, Kd/Kp 0.6424 s",
        {"kp": (1.938, 0.0, 0.0), "kd_over_kp": 0.6424},
    ),
)


def hardware(row: Row, hw: HardwareConfig) -> HardwareConfig:
    """The profile with the row's ``[control]`` changes."""
    return hw.model_copy(update={"control": hw.control.model_copy(update=row.control)})


def trials(row: Row, hw: HardwareConfig, duration_s: float, off: bool) -> list[Trial]:
    """The row's runs from the four angles (with the controller off where ``off``)."""
    h = hardware(row, hw)
    opts = ServoOptions(stall=True, **{k: False for k in row.servo})
    out = []
    for ic in ICS:
        u: dict[str, Any] = {
            "initial.q_rad": [ic, 0.0, 0.0],
            "simulation.duration_s": duration_s,
            "plant.feet": "contact",
            "disturbances.sensor_noise_deg": [row.noise_deg] * 3,
            **h.control.gain_updates(),
            **row.updates,
        }
        if off:
            u["controller.variant"] = "off"
        out.append(Trial(u, h, opts, row.sensing))
    return out


def measure(row: Row, hw: HardwareConfig, duration_s: float) -> dict[str, Any]:
    """The row's four runs and their controller-off pairs, summarised."""
    p, robot = load_params(), load_robot()
    on = run_trials(p, robot, trials(row, hw, duration_s, False), robot_output(), threads=1)
    off = run_trials(p, robot, trials(row, hw, duration_s, True), robot_output(), threads=1)
    amp = [0.5 * s["ankle_peak_to_peak_last_quarter_deg"] for s in on if s["stands"]]
    periods = [s["sway_period_s"] for s in on if s["sway_period_s"]]
    return {
        "row": row.label,
        "stands": sum(s["stands"] for s in on),
        "balanced": sum(a["stands"] and not b["stands"] for a, b in zip(on, off, strict=True)),
        "sway": sum(s["outcome"] == "sway" for s in on),
        "amp": (min(amp), max(amp)) if amp else None,
        "lo": min(s["ankle_min_deg"] for s in on),
        "hi": max(s["ankle_max_deg"] for s in on),
        "period": (min(periods), max(periods)) if periods else None,
    }


def line(r: dict[str, Any]) -> str:
    """One Markdown row of the table."""
    span = lambda v, f: "-" if v is None else f"{v[0]:{f}}-{v[1]:{f}}"  # noqa: E731
    return (
        f"| {r['row']} | {r['stands']}/4 | {r['balanced']}/4 | {r['sway']}/4 | "
        f"{span(r['amp'], '.2f')} | {r['lo']:+.2f}..{r['hi']:+.2f} | {span(r['period'], '.2f')} |"
    )


def main(argv: list[str] | None = None) -> int:
    """Print the comparison table (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s] (60)")
    ap.add_argument("--only", type=int, nargs="*", help="row numbers (0-based) to run")
    args = ap.parse_args(argv)
    hw = load_hardware(PROFILE)
    print(
        f"twin, contact feet, every imperfection, the Maestro's pots, {NOISE_DEG} deg rms noise, "
        f"{args.duration:g} s from {', '.join(f'{ic:+g}' for ic in ICS)} rad"
    )
    print(
        "| option | stands | balanced by the controller | sway (sustained) "
        "| amplitude [deg] | ankle range [deg] | period [s] |"
    )
    print("|---|---|---|---|---|---|---|")
    for k, row in enumerate(ROWS):
        if args.only is None or k in args.only:
            print(line(measure(row, hw, args.duration)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
