"""Speed of one 20 s trial of the paper's experiment (target: >= 100x real time on
one core of the 2-core CI machine, aim 300x), compiled engine beside the plain per-step
Python loop, both measured in this run on this machine.

    .venv/bin/python benchmarks/bench_trial.py [--repeats N] [--json FILE]

The process is pinned to one core. Each engine runs once to warm up (numba compiles), then
``repeats`` times; the best and median wall times are reported.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

from machine import cpu_name

from biobalance import load_params, load_robot, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    p = load_params().with_updates({"initial.q_rad": [0.01, 0.0, 0.0]})
    robot = load_robot()
    duration = p.simulation.duration_s
    results = {}
    for engine in ("compiled", "python"):
        simulate(p, robot, engine)  # warm-up: numba compilation, caches
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            traj = simulate(p, robot, engine)
            times.append(time.perf_counter() - t0)
        assert traj.stop == "completed", traj.stop
        best, median = min(times), statistics.median(times)
        results[engine] = {
            "best_s": best,
            "median_s": median,
            "realtime_factor_best": duration / best,
            "realtime_factor_median": duration / median,
            "controller_steps_per_s": len(traj.log) / median,
        }
    info = {
        "machine": cpu_name(),
        "cores_visible": os.cpu_count(),
        "pinned_to_one_core": True,
        "python": platform.python_version(),
        "trial_s": duration,
        "controller_hz": p.controller.rate_hz,
        "plant_step_s": p.simulation.plant_timestep_s,
        "results": results,
    }
    print(f"machine: {info['machine']} ({info['cores_visible']} cores visible, pinned to 1)")
    print(
        f"one {duration:g} s trial, controller {p.controller.rate_hz:g} Hz, plant step "
        f"{p.simulation.plant_timestep_s * 1e3:g} ms, {args.repeats} repeats"
    )
    for engine, r in results.items():
        print(
            f"  {engine:9s} best {r['best_s'] * 1e3:7.1f} ms  median {r['median_s'] * 1e3:7.1f}"
            f" ms  -> {r['realtime_factor_median']:6.0f}x real time (median)"
        )
    ratio = results["python"]["median_s"] / results["compiled"]["median_s"]
    print(f"  compiled / plain loop speed-up: {ratio:.1f}x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(info, f, indent=2)


if __name__ == "__main__":
    main()
