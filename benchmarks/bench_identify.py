"""Wall time of one identification, through the command a user types (docs/sim-to-real.md).

A synthetic excitation log (the Excitation's pulses replayed through a deviated robot, the
angles rounded to a Maestro's 0.264 deg potentiometer counts) is identified with
``biobalance identify``; the baseline in the same run is one replay of that log by the Python
``EmulatedRobot`` (the reference the compiled replay replaces), so the ratio says how many
Python replays one identification costs. Two robots: seed 7's deviation (near the model: the
fit from the nominal model reaches the noise floor) and seed 12's (springs 14 % stiffer, servos
30 % slower: the fit from the nominal model stops in a local minimum, and the multi-start and
line scans of ``identify.fit`` run).

    .venv/bin/python benchmarks/bench_identify.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import cpu_name

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.identify.deviation import draw
from biobalance.experiments.identify.replay import RunLog, replay
from biobalance.hardware.config import example_path, load_hardware
from biobalance.hardware.excite import Excitation
from biobalance.trajectory import COLUMNS

FIT = "spring_scale.stiff,servo_speed_scale,mass_scale.trunk,sensor_offset_deg.knee"
SEEDS = (7, 12)  # draw(SEED, 20, FIT): near the model, and far from it


def main() -> None:
    hw, p, rob = load_hardware(example_path("maestro")), load_params(), load_robot()
    # what tests/experiments/test_identify.py excites the emulated robot with
    ex = Excitation("both")
    t = np.arange(0, ex.duration_s, 1e-3)
    pulses = np.array([ex.pulses(hw, (k // 20) * 0.02) for k in range(t.size)])
    log = RunLog(Path("bench"), t, np.zeros((t.size, 3)), pulses)
    t0 = time.perf_counter()
    replay(log, hw, p, rob, draw(7, len(hw.servos), tuple(FIT.split(","))), 0.007, compiled=False)
    base = time.perf_counter() - t0
    walls = {}
    for seed in SEEDS:
        q = replay(log, hw, p, rob, draw(seed, len(hw.servos), tuple(FIT.split(","))), 0.007)
        q = np.round(q / 0.264) * 0.264
        with tempfile.TemporaryDirectory() as tmp:
            run = Path(tmp) / "log"
            run.mkdir()
            cols = [*COLUMNS, *(f"pulse_{s.name}" for s in hw.servos), "period_s"]
            data = np.zeros((t.size, len(cols)))
            data[:, 0] = t
            data[:, 1:4] = np.radians(q)
            data[:, len(COLUMNS) : len(COLUMNS) + pulses.shape[1]] = pulses
            data[1:, -1] = 1e-3
            np.savetxt(run / "trajectory.csv", data, delimiter=",", header=",".join(cols),
                       comments="", fmt="%.10g")  # fmt: skip
            cmd = [sys.executable, "-m", "biobalance.cli", "identify", "--log", str(run),
                   "--hardware", str(example_path("maestro")), "--out", f"{tmp}/id.toml",
                   "--fit", FIT]  # fmt: skip
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            walls[seed] = time.perf_counter() - t0
            if r.returncode != 0:
                print(r.stderr.strip().splitlines()[-1])
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    print(f"one Python replay of {t[-1]:.1f} s: {base:.2f} s")
    for seed, wall in walls.items():
        print(
            f"identify ({FIT}), seed {seed}: {wall:.1f} s wall = {wall / base:.0f} Python replays"
        )


if __name__ == "__main__":
    main()
