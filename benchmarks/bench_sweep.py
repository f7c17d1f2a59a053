"""Throughput of a sweep: many 20 s fixed-feet trials through the one trial runner
(``biobalance.experiments.trials.run_trials``, engine ``"batch"``, the engine every sweep chunk
uses) beside the same trials one by one with ``biobalance.sim.loop.simulate``, both measured
in this run.

    .venv/bin/python benchmarks/bench_sweep.py [--trials N] [--sample M] [--threads K]
                                               [--duration S] [--json FILE]

The trials (seeded): gains drawn uniformly within +-20 % of the swaying set Kp = (12.5, 185,
0), Kd = 0.2 Kp (ankle Kp, knee Kp and Kd/Kp each), at the paper's four initial ankle angles
(+-0.01, +-0.02 rad) in turn; the paper's rates (1 kHz controller, 0.5 ms plant step). A
controller step is one logged sample (fell runs stop early and count what they ran).

Targets: >= 1 million controller steps per second in total and >= 10x the one-by-one
throughput, memory < 2 GB (peak resident set size of this process, which also holds the
one-by-one sample). The one-by-one rate is that of ``simulate`` alone on the first ``sample``
trials (the compiled MuJoCo loop, one core; its ``summarize`` is timed apart and not charged
to it), extrapolated to all trials. Both engines are warmed up (numba compilation) first,
and the two are measured interleaved (a share of the batch, then one sample trial, and
again), so that a machine shared with other jobs loads both alike; CPU seconds are reported
beside the wall clock.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from collections import Counter

import numpy as np
from machine import cpu_name

from biobalance.analysis.outcome import summarize
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.experiments.trials import run_trials
from biobalance.sim.batch import default_threads
from biobalance.sim.loop import simulate

SWAYING_KP = (12.5, 185.0, 0.0)
SWAYING_KD_OVER_KP = 0.2
TARGET_RATE = 1e6
TARGET_RATIO = 10.0
TARGET_RSS_GB = 2.0


def make_trials(n: int, duration: float, seed: int = 0) -> list[dict]:
    """``n`` seeded trials of ``duration`` [s] (the module docstring says which)."""
    rng = np.random.default_rng(seed)
    trials = []
    for k in range(n):
        f_ankle, f_knee, f_kd = rng.uniform(0.8, 1.2, 3)
        trials.append(
            {
                "controller.kp": [SWAYING_KP[0] * f_ankle, SWAYING_KP[1] * f_knee, 0.0],
                "controller.kd_over_kp": SWAYING_KD_OVER_KP * f_kd,
                "initial.q_rad": [PAPER_ICS_RAD[k % 4], 0.0, 0.0],
                "simulation.duration_s": duration,
            }
        )
    return trials


def steps_of(summary: dict, rate_hz: float) -> int:
    """Controller steps a run logged: samples t = 0, T, ..., t_end."""
    return round(summary["t_end_s"] * rate_hz) + 1


def peak_rss_gb() -> float:
    """Peak resident set size of this process [GB]."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kilobytes on Linux
    return kb * 1024 / 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1024)
    ap.add_argument("--sample", type=int, default=16, help="trials run one by one")
    ap.add_argument("--threads", type=int, default=None, help="default: the cores available")
    ap.add_argument("--duration", type=float, default=20.0, help="trial length [s]")
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()

    base = load_params()
    robot = load_robot()
    rate_hz = base.controller.rate_hz
    trials = make_trials(args.trials, args.duration)
    sample = trials[: max(1, min(args.sample, len(trials)))]
    threads = args.threads or default_threads()

    # Warm-up: numba compiles (or loads) the batch kernel and the compiled MuJoCo loop.
    warm = [{**trials[0], "simulation.duration_s": 0.05}]
    run_trials(base, robot, warm, engine="batch", threads=threads)
    simulate(base.with_updates({**sample[0], "simulation.duration_s": 0.05}), robot)

    # Interleaved, so that both see the same machine (the CI box may be shared): round k runs
    # its share of the trials with run_trials, then the k-th sample trial with simulate.
    rounds = len(sample)
    bounds = np.linspace(0, len(trials), rounds + 1).round().astype(int)
    summaries: list[dict] = []
    batch_s = one_s = summ_s = 0.0
    batch_cpu = one_cpu = 0.0
    one_steps = 0
    one_outcomes = []
    for k in range(rounds):
        c0, t0 = time.process_time(), time.perf_counter()
        share = trials[bounds[k] : bounds[k + 1]]
        summaries += run_trials(base, robot, share, engine="batch", threads=threads)
        batch_s += time.perf_counter() - t0
        batch_cpu += time.process_time() - c0
        p = base.with_updates(sample[k])
        c0, t0 = time.process_time(), time.perf_counter()
        traj = simulate(p, robot)
        t1 = time.perf_counter()
        one_cpu += time.process_time() - c0
        one_outcomes.append(summarize(traj, p)["outcome"])
        summ_s += time.perf_counter() - t1
        one_s += t1 - t0
        one_steps += len(traj.log)
    batch_steps = sum(steps_of(s, rate_hz) for s in summaries)
    batch_rate = batch_steps / batch_s
    mismatched = sum(o != s["outcome"] for o, s in zip(one_outcomes, summaries, strict=False))
    one_rate = one_steps / one_s
    one_rate_with_summary = one_steps / (one_s + summ_s)
    ratio = batch_rate / one_rate
    rss = peak_rss_gb()
    outcomes = dict(sorted(Counter(s["outcome"] for s in summaries).items()))

    info = {
        "machine": cpu_name(),
        "cores_visible": os.cpu_count(),
        "cores_usable": default_threads(),
        "threads": threads,
        "python": platform.python_version(),
        "trials": len(trials),
        "trial_s": args.duration,
        "controller_hz": rate_hz,
        "plant_step_s": base.simulation.plant_timestep_s,
        "outcomes": outcomes,
        "load_average_1min_end": os.getloadavg()[0],
        "batch": {
            "wall_s": batch_s,
            "cpu_s": batch_cpu,
            "steps": batch_steps,
            "steps_per_s": batch_rate,
            "steps_per_cpu_s": batch_steps / batch_cpu,
        },
        "one_by_one": {
            "sample": len(sample),
            "wall_s": one_s,
            "cpu_s": one_cpu,
            "summarize_s": summ_s,
            "steps": one_steps,
            "steps_per_s": one_rate,
            "steps_per_s_with_summarize": one_rate_with_summary,
            "extrapolated_wall_s": batch_steps / one_rate,
            "outcome_mismatches": mismatched,
        },
        "ratio": ratio,
        "peak_rss_gb": rss,
        "targets_met": {
            "rate": batch_rate >= TARGET_RATE,
            "ratio": ratio >= TARGET_RATIO,
            "memory": rss < TARGET_RSS_GB,
        },
    }
    print(
        f"machine: {info['machine']} ({info['cores_visible']} cores visible, "
        f"{info['cores_usable']} usable), Python {info['python']}"
    )
    print(
        f"{len(trials)} trials of {args.duration:g} s, controller {rate_hz:g} Hz, plant step "
        f"{base.simulation.plant_timestep_s * 1e3:g} ms; outcomes {outcomes}"
    )
    print(
        f"  run_trials ({threads} threads): {batch_steps:,} controller steps in "
        f"{batch_s:.2f} s = {batch_rate / 1e6:.2f} M steps/s"
    )
    print(
        f"  one by one (simulate, {len(sample)} trials): {one_steps:,} steps in {one_s:.2f} s "
        f"= {one_rate / 1e6:.3f} M steps/s ({one_rate_with_summary / 1e6:.3f} with summarize)"
        f"; all {len(trials)} would take {batch_steps / one_rate:.1f} s"
    )
    print(
        f"  ratio: {ratio:.1f}x   (outcome mismatches in the sample: {mismatched}); per CPU "
        f"second: {batch_steps / batch_cpu / 1e6:.2f} vs {one_steps / one_cpu / 1e6:.3f} M steps"
    )
    print(f"  load average (1 min) at the end: {info['load_average_1min_end']:.2f}")
    print(f"  peak RSS: {rss:.3f} GB")
    met = info["targets_met"]
    print(
        f"  targets: >= {TARGET_RATE / 1e6:g} M steps/s {'met' if met['rate'] else 'MISSED'}, "
        f">= {TARGET_RATIO:g}x {'met' if met['ratio'] else 'MISSED'}, "
        f"< {TARGET_RSS_GB:g} GB {'met' if met['memory'] else 'MISSED'}"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(info, f, indent=2)


if __name__ == "__main__":
    main()
