"""The compiled actuator twin against today's Python loop (target: >= 50x real time on one core
for a 20 s trial of the twin with contact).

    .venv/bin/python benchmarks/bench_twin.py [--duration 20] [--repeat 3] [--parquet] [--json FILE]
                                             [--sweep-trials N] [--figure PNG]

Both engines are timed through the command a user types, in the same run, on the same
machine, one core each (``taskset``-free: the loop is single-threaded):

    biobalance simulate --feet contact --actuators servo --hardware examples/hardware/maestro.toml
                        --duration 20 --engine compiled|python [--format parquet]

The shipped profile uses the equilibrium realisation and carries its gains
(docs/realisations.md), so both engines simulate the whole run (its summary's ``stop`` is
printed to show it). Each engine is timed as typed (the trial of ``--duration``, start-up
and files included) and by its loop alone: the trial alternates with one :data:`LONG` times
as long (5x compiled, 4x python), and the cost of the extra simulated seconds is their
difference (start-up, imports, loading the numba cache cancel), the median over ``--repeat``
such pairs, their range beside it. Subtracting a separately timed 1 ms run instead gave
negative factors on a shared VM, where the start-up's scatter exceeded a compiled 20 s loop.
It is measured as CPU time (user + system of the subprocess), which other processes on a
shared machine inflate far less than wall time; the wall-time factor is printed beside it. A
warm-up run comes first (after an edit of the package it compiles the kernels).
``--parquet`` times the compiled run again writing ``trajectory.parquet``, which shows the
CSV formatting's share.

``--sweep-trials N`` also times ``biobalance sweep --workers 1`` over the first N trials of
``examples/sweeps/robot-robust.toml`` (the robustness Monte Carlo: 38 unknowns drawn, 10-bit pots,
stall torque, 0.1 deg noise, 20 s each), as typed: start-up, the Parquet table, the report and
its figures included; the simulated seconds over its wall and CPU seconds. ``--figure PNG``
draws the factors (docs/figures/twin_speed.png).

Measured on the 2-core Intel Xeon development VM, load 1-2 (other sessions),
``--duration 20 --repeat 3 --sweep-trials 150``, when a compiled run was timed less a 1 ms
run's start-up:

- ``sweep``, 150 trials of 20 s on one worker, as typed: 3000 s simulated in 54.0 s wall,
  54.4 s CPU: **55x real time** (the target: 50x on one core for a 20 s trial); the
  whole 1000-trial spec on two workers: 20 000 s in 383 s of CPU, 52x (docs/realisations.md
  3a). A sweep pays Python's start-up (~1-3 s) once per worker, not per trial.
- ``simulate --engine compiled``, one 20 s trial: the loop and its 77-column CSV 0.42 s CPU
  (48x real time) after 1.0-1.2 s of start-up (imports, numba's cache): as typed, a single
  20 s run takes ~1.4 s wall (~15x). No single ``simulate`` can reach 50x as typed: the
  start-up alone is 2.5x the 0.4 s a 20 s trial may take.
- ``simulate --engine python``: 3.1 s CPU (6.4x); the compiled twin 7.5x faster.

On the 2-core AMD EPYC VM (load 0.3-1.4), ``--duration 20 --repeat 3``, the trees run in
turn in one session (each tree's package on PYTHONPATH, this script for all): this tree, the
session's start before it (8b52119), and the tree before the robot side's consolidation
(6b87223). Per run, the loop alone in ms CPU per simulated second (the median of 3 pairs),
and as typed the 20 s trial's s CPU:

    tree      compiled loop        compiled, as typed    python loop (4x pairs)
    now       22.2, 27.6, 20.9     1.99, 2.29, 2.06      56.5, 54.6
    8b52119   22.2, 23.2           2.25, 2.09
    6b87223   26.9, 23.5, 20.4     2.57, 2.46, 1.98      102.8

The Python loop's pairs agree within a tree at 4x (43.8-67.4 ms on this one); at 2x, a 1 s
difference against the start-up's +-0.5 s, they scattered over 20-220 ms. The compiled loop
is 2.6x the Python one per simulated second, the CSV's share included.

Where a compiled trial's time goes (``time.thread_time``, in one process): MuJoCo is ~90 % of
the kernel (per sample the contact columns' ``mj_forward`` at the sample instant and two 0.5 ms
plant steps; the first reuses that forward's position and velocity stages, and MuJoCo's island
and midphase stages are off: both leave every number as it was, tests/sim/test_twin_engine.py);
the kernel's own arithmetic (controller, pipeline every 8th sample, 20 servos, springs, the
run's command shaping, the row) a few per cent. Per sweep trial, building the plant (~8 ms) and
its summary (~9 ms) add ~5 %.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "examples" / "hardware" / "maestro.toml"
EXE = Path(sys.executable).parent / "biobalance"
LONG = {"compiled": 5, "python": 4}  # the longer run's multiple of --duration, per engine


def run(
    engine: str, duration: float, out: Path, hw: Path, fmt: str = "csv"
) -> tuple[float, float, dict]:
    """One CLI run; its wall and CPU (user + system) seconds and its summary."""
    cmd = [
        str(EXE),
        "simulate",
        "--out",
        str(out),
        "--duration",
        str(duration),
        "--feet",
        "contact",
        "--actuators",
        "servo",
        "--hardware",
        str(hw),
        "--engine",
        engine,
        "--format",
        fmt,
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    summary = json.loads((out / "summary.json").read_text())
    return wall, cpu, summary


def run_sweep(n: int, duration: float, out: Path) -> tuple[float, float, float]:
    """``biobalance sweep`` of the robustness Monte Carlo spec, cut to ``n`` trials of
    ``duration`` [s], on one worker process: its wall and CPU seconds (start-up, the report,
    the figures and the Parquet table included) and the seconds it simulated."""
    spec = (ROOT / "examples" / "sweeps" / "robot-robust.toml").read_text()
    spec = spec.replace('hardware = "../hardware/maestro.toml"', f'hardware = "{HW}"')
    spec = spec.replace("n = 1000", f"n = {n}")
    spec = spec.replace("simulation.duration_s = 20.0", f"simulation.duration_s = {duration}")
    path = out.parent / f"{out.name}.toml"
    path.write_text(spec)
    cmd = [str(EXE), "sweep", "--spec", str(path), "--out", str(out), "--workers", "1"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    import pyarrow.parquet as pq

    simulated = float(
        sum(pq.read_table(out / "results.parquet", columns=["t_end_s"])[0].to_pylist())
    )
    return wall, cpu, simulated


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--parquet", action="store_true", help="also time the compiled run with --format parquet"
    )
    ap.add_argument(
        "--sweep-trials",
        type=int,
        default=0,
        help="also time `biobalance sweep --workers 1` over this many Monte Carlo trials",
    )
    ap.add_argument("--figure", type=Path, help="write a bar chart of the factors (PNG)")
    a = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        hw = HW
        variants = {"compiled": ("compiled", "csv"), "python": ("python", "csv")}
        if a.parquet:  # the same loop, the log written by pyarrow: the CSV formatting's share
            variants["compiled-parquet"] = ("compiled", "parquet")
        for name, (engine, fmt) in variants.items():
            # A warm-up run: after an edit of the package it compiles the kernels.
            run(engine, 0.001, Path(tmp) / f"z{name}", hw, fmt)
            k = LONG[engine]
            typed, per_cpu, per_wall, summary = [], [], [], None
            # Alternate the trial and one k times as long, so that a burst of load elsewhere
            # hits both alike; the difference is the cost of the simulated seconds alone.
            for i in range(a.repeat):
                wall, cpu, summary = run(engine, a.duration, Path(tmp) / f"{name}{i}", hw, fmt)
                w_long, c_long, s_long = run(
                    engine, k * a.duration, Path(tmp) / f"{name}{i}long", hw, fmt
                )
                sim_s = float(summary.get("t_end_s", a.duration))
                extra_s = float(s_long.get("t_end_s", k * a.duration)) - sim_s
                if extra_s <= 0:
                    raise SystemExit(f"{name}: the longer run simulated no longer (it fell?)")
                typed.append((wall, cpu))
                per_cpu.append((c_long - cpu) / extra_s)
                per_wall.append((w_long - wall) / extra_s)
            cpu_per_s, wall_per_s = statistics.median(per_cpu), statistics.median(per_wall)
            rows[name] = {
                "wall_s": min(t[0] for t in typed),
                "cpu_s": min(t[1] for t in typed),
                "stop": summary.get("stop"),
                "simulated_s": sim_s,
                "long_run_x": k,
                "cpu_s_per_simulated_s": cpu_per_s,
                "cpu_s_per_simulated_s_range": [min(per_cpu), max(per_cpu)],
                "wall_s_per_simulated_s": wall_per_s,
                # the loop alone: None where the difference is lost in the machine's noise
                "x_real_time_cpu": 1.0 / cpu_per_s if cpu_per_s > 0 else None,
                "x_real_time_wall": 1.0 / wall_per_s if wall_per_s > 0 else None,
                "startup_cpu_s": min(t[1] for t in typed) - cpu_per_s * sim_s,
            }
        if a.sweep_trials:
            wall, cpu, simulated = run_sweep(a.sweep_trials, a.duration, Path(tmp) / "sweep")
            rows["sweep"] = {
                "trials": a.sweep_trials,
                "wall_s": wall,
                "cpu_s": cpu,
                "simulated_s": simulated,
                "x_real_time_cpu": simulated / cpu,
                "x_real_time_wall": simulated / wall,
            }
    per = {k: r["cpu_s_per_simulated_s"] for k, r in rows.items() if k in variants}
    rows["speedup_cpu"] = (
        per["python"] / per["compiled"] if per["python"] > 0 and per["compiled"] > 0 else None
    )
    rows["cpu"] = cpu_name()
    print(f"machine: {rows['cpu']}")
    for name in variants:
        r = rows[name]
        lo, hi = r["cpu_s_per_simulated_s_range"]
        print(
            f"{name:16s} stop={r['stop']}: as typed, {r['simulated_s']:.0f} s simulated in "
            f"{r['cpu_s']:.2f} s CPU, {r['wall_s']:.2f} s wall "
            f"({r['simulated_s'] / r['cpu_s']:.1f}x real time); the loop alone "
            f"{1e3 * r['cpu_s_per_simulated_s']:.1f} ms CPU per simulated s "
            f"({1e3 * lo:.1f}-{1e3 * hi:.1f} over {a.repeat} pairs with a {r['long_run_x']}x "
            f"longer run): {_factor(r['x_real_time_cpu'])} "
            f"(wall {_factor(r['x_real_time_wall'])}); start-up and files "
            f"~{r['startup_cpu_s']:.2f} s CPU"
        )
    speedup = rows["speedup_cpu"]
    print(
        "compiled / python: "
        + ("n/a" if speedup is None else f"{speedup:.1f}x faster")
        + " per simulated second (CPU)"
    )
    if "sweep" in rows:
        r = rows["sweep"]
        print(
            f"sweep, {r['trials']} Monte Carlo trials on one worker, as typed (start-up, "
            f"report and figures included): {r['simulated_s']:.0f} s simulated in "
            f"{r['wall_s']:.1f} s wall ({r['x_real_time_wall']:.1f}x real time), "
            f"{r['cpu_s']:.1f} s CPU ({r['x_real_time_cpu']:.1f}x)"
        )
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))
    if a.figure:
        figure(rows, a.figure)


def _factor(x: float | None) -> str:
    return "n/a (within the machine's noise)" if x is None else f"{x:.1f}x real time"


def figure(rows: dict, path: Path) -> None:
    """Bars of real-time factor per engine, as typed and less start-up (CPU seconds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels, typed, loop = [], [], []
    for name in ("python", "compiled", "compiled-parquet"):
        if name in rows:
            r = rows[name]
            labels.append(
                f"simulate\n--engine {name.split('-')[0]}"
                + ("\nparquet" if "parquet" in name else "")
            )
            typed.append(r["simulated_s"] / r["cpu_s"])
            loop.append(r["x_real_time_cpu"] or float("nan"))
    if "sweep" in rows:
        r = rows["sweep"]
        labels.append(f"sweep --workers 1\n{r['trials']} trials")
        typed.append(r["x_real_time_cpu"])
        loop.append(float("nan"))
    fig, ax = plt.subplots(figsize=(7, 4))
    x = range(len(labels))
    ax.bar([i - 0.2 for i in x], typed, 0.4, label="as typed (start-up and files included)")
    ax.bar([i + 0.2 for i in x], loop, 0.4, label="less start-up (simulate only)")
    ax.axhline(50, color="k", ls="--", lw=1, label="target, 50x on one core")
    ax.set_xticks(list(x), labels, fontsize=8)
    ax.set_ylabel("simulated s per CPU s (x real time)")
    ax.set_title(
        f"20 s trials of the twin with contact feet, Maestro profile\n{rows['cpu']}", fontsize=9
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
