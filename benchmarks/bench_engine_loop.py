"""The engines' loop alone, in one process: the twin with contact feet, 20 s, both engines.

    .venv/bin/python benchmarks/bench_engine_loop.py [--duration 20] [--repeat 5]

``bench_twin.py`` times the command a user types; its loop time is a subprocess's time less a
start-up's, two numbers of ~2.5 s each whose noise on a shared machine (~0.2 s) is most of a
20 s trial's compiled loop (~0.3 s). This script times what that subtraction estimates:
:func:`biobalance.sim.loop.simulate` on the shipped robot with the Maestro profile (its gains,
every imperfection, contact feet), as ``time.thread_time`` of the calling thread, best of
``--repeat``, after a short warm-up run that loads the compiled kernels and runs the compiled
engines' start-up check. Run it from each environment to compare (for example a checkout of
an older commit with its own virtual environment): the script uses only ``simulate``,
``build_plant``, ``load_params``, ``load_robot`` and ``load_hardware``, which every version has.
"""

from __future__ import annotations

import argparse
import platform
import time

import mujoco

from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.hardware.config import example_path, load_hardware
from biobalance.sim import loop
from biobalance.sim.factory import build_plant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=5, help="runs per engine (the best is kept)")
    args = ap.parse_args()
    hw = load_hardware(example_path("maestro"))
    p = load_params().with_updates(
        {"plant.feet": "contact", "simulation.duration_s": args.duration}
        | hw.control.gain_updates()
    )
    robot = load_robot()
    warm = p.with_updates({"simulation.duration_s": 0.1})
    loop.simulate(warm, build_plant(warm, robot, hw), "compiled")
    best: dict[str, float] = {}
    stops: dict[str, str] = {}
    for _ in range(args.repeat):
        for engine in ("compiled", "python"):
            plant = build_plant(p, robot, hw)
            t0 = time.thread_time()
            traj = loop.simulate(p, plant, engine)
            best[engine] = min(best.get(engine, float("inf")), time.thread_time() - t0)
            stops[engine] = traj.stop
    print(f"machine: {platform.processor() or platform.machine()}, MuJoCo {mujoco.__version__}")
    for engine, seconds in best.items():
        print(
            f"{engine:9s} stop={stops[engine]} {args.duration:.0f} s simulated: loop "
            f"{seconds:.3f} s CPU -> {args.duration / seconds:.1f}x real time"
        )
    print(f"compiled / python: {best['python'] / best['compiled']:.2f}x faster")


if __name__ == "__main__":
    main()
