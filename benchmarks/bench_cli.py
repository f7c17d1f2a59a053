"""Speed of ``biobalance simulate`` as a user feels it: the command typed, files written
(targets: fixed feet >= 300x real time including writing its files, aim ~1000x;
``biobalance --help`` < 0.6 s; a 1 s ``simulate`` < 1.5 s wall on this machine).

    .venv/bin/python benchmarks/bench_cli.py [--repeats N] [--json FILE]

Each case is the ``biobalance`` executable in a subprocess, timed wall-clock (and its CPU
time, user + system over all its threads, from ``wait4``: what other load on the machine
disturbs least). Start-up (imports, numba's cache, MuJoCo's compile of the robot) is
subtracted as (t(101 s) - t(1 s)) / 100 s: the time per simulated second, whose inverse is the
real-time factor of the work that grows with the run (100 s, not less: the batch engine's
20 s cost less than the start-up's own scatter, and their difference came out negative).
The 1 s and 101 s runs alternate, best of ``repeats`` each after one warm-up, so a burst of
load elsewhere hits both alike; a difference that is still not positive is reported as n/a,
never as a factor. The load
average is printed beside the results: on a shared machine the wall times mean little without
it.

The command as typed (``--engine auto``: the closed-form batch engine for these fixed-feet
runs) against baselines in the same run: the same command with ``--engine compiled`` (the
MuJoCo loop, auto's choice before) and ``--engine batch`` explicitly; ``np.savetxt``
writing the same CSV in-process (the writer io.fast_format replaced); MuJoCo's own inverse
dynamics of the fixed-feet ground reaction (``mj_rnePostConstraint`` sample by sample, which
analysis.ground's closed form replaced) on the same 20 s log. So the ratios hold on any
machine.

Results (``benchmarks/machine.py``: "Intel(R) Xeon(R) Processor", 2 cores, shared with
other engineers' test suites; a source snapshot on PYTHONPATH so that nobody's edit
invalidated numba's cache mid-run; ``--repeats 5``). Wall x; CPU x per run:

    load     --help  1 s sim   compiled    batch       batch+parquet  CSV vs savetxt  GRF vs RNE
    3.6-4.6  0.51 s  2.99 s    136x; 124x  333x; 201x  118x; 212x     5.9x            22x
    4.3-4.9  0.62 s  3.44 s     83x;  70x  212x; 181x  222x; 345x     8.7x            27x
    (before: compiled 17x, batch 19x wall at load ~1.2, --repeats 1; first reported: 49-67x)

On the 2-core AMD EPYC VM (load 0.9-1.4, ``--repeats 3``, the 100 s difference), this tree
and the tree before the robot side's consolidation (6b87223) in one session:

    tree     --help  1 s sim   auto        compiled    batch       batch+parquet  CSV    GRF
    now      0.26 s  1.50 s    210x; 158x  100x;  85x  304x; 213x  228x; 181x     10.8x  36x
    6b87223  0.33 s  1.83 s    368x; 237x  123x; 104x  300x; 219x  350x; 252x      9.3x  42x

``auto`` runs the batch engine here, so its column and ``batch``'s time the same work: their
spread (210-368x) is this machine's, and the other columns' differences lie within it.

In-process, best of 7, ms per simulated second (same machine, load 4-7): batch engine
1.1-1.4; trajectory.csv formatting 1.7-2.2 (2 threads); ground reaction 0.33-0.6 in closed
form against 9-14 by MuJoCo's mj_rnePostConstraint; summary 0.1; trajectory.parquet 1.0-1.3;
write_run with its CSV and disk writes 3.1-5.0. On this loaded machine the wall-clock
targets are not reproducible: 300x was reached once (batch, 333x) and the 1 s run took
2.3-3.4 s, of which ~1.7 s is CPU time of start-up (imports, ~0.3 s of them scipy.linalg's
for one expm in control.activation; numba's cached kernels; MuJoCo's compile).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name

EXE = str(Path(sys.executable).parent / "biobalance")
EXTRA_S = 100.0  # the longer run's extra simulated seconds [s]


def once(args: list[str]) -> tuple[float, float]:
    """Wall and CPU time [s] of one ``biobalance args`` (in a fresh temporary folder)."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [EXE, *(a.replace("{out}", f"{d}/run") for a in args)]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode:
            raise RuntimeError(f"{cmd}: exit {proc.returncode}: {proc.stderr.read()[-500:]}")
        proc.stderr.close()
        return wall, usage.ru_utime + usage.ru_stime


def best(cases: dict[str, list[str]], repeats: int) -> dict[str, dict[str, float]]:
    """Best wall and CPU time [s] of each case over ``repeats`` rounds (cases alternate
    within a round), after one warm-up round."""
    out = {name: {"wall_s": float("inf"), "cpu_s": float("inf")} for name in cases}
    for k in range(repeats + 1):
        for name, args in cases.items():
            wall, cpu = once(args)
            if k:
                out[name]["wall_s"] = min(out[name]["wall_s"], wall)
                out[name]["cpu_s"] = min(out[name]["cpu_s"], cpu)
    return out


def per_second(extra: list[str], repeats: int) -> dict[str, float | None]:
    """t(1 s), t(1 s + EXTRA_S) [s] and the real-time factor of the marginal cost (wall and
    CPU); a factor is None where the difference is lost in the machine's noise."""
    long = f"{1 + EXTRA_S:g}"
    r = best(
        {
            "1": ["simulate", "--out", "{out}", "--duration", "1", *extra],
            long: ["simulate", "--out", "{out}", "--duration", long, *extra],
        },
        repeats,
    )
    t1, tl = r["1"], r[long]

    def factor(dt: float) -> float | None:
        return EXTRA_S / dt if dt > 0 else None

    return {
        "t_1s_s": t1["wall_s"],
        "t_long_s": tl["wall_s"],
        "long_duration_s": 1 + EXTRA_S,
        "realtime_x": factor(tl["wall_s"] - t1["wall_s"]),
        "cpu_1s_s": t1["cpu_s"],
        "cpu_long_s": tl["cpu_s"],
        "realtime_cpu_x": factor(tl["cpu_s"] - t1["cpu_s"]),
    }


def _x(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.0f}x"


def in_process_baselines(repeats: int) -> dict[str, dict[str, float]]:
    """np.savetxt against the CSV writer now used, and MuJoCo's inverse dynamics against the
    closed-form ground reaction, on one 20 s fixed-feet log (in-process, same machine)."""
    import numpy as np

    from biobalance import load_params, load_robot, simulate
    from biobalance.analysis import ground
    from biobalance.io.trajectory_csv import format_table

    p = load_params().with_updates({"simulation.duration_s": 20.0})
    robot = load_robot()
    traj = simulate(p, robot)
    q, qd = traj.true_state()
    qdd = np.gradient(qd, traj.period, axis=0)

    def timed(f) -> float:
        f()  # warm-up
        t = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            f()
            t = min(t, time.perf_counter() - t0)
        return t

    def savetxt() -> None:
        np.savetxt(io.StringIO(), traj.log, delimiter=",", fmt="%.10g", header="")

    csv = {
        "savetxt_s": timed(savetxt),
        "writer_s": timed(lambda: format_table(traj.log, traj.columns)),
    }
    csv["speedup_x"] = csv["savetxt_s"] / csv["writer_s"]
    grf = {
        "mujoco_rne_s": timed(lambda: ground._by_mujoco(q, qd, qdd, traj, robot, p)),
        "closed_form_s": timed(lambda: ground.fixed_feet_reaction(traj, robot, p)),
    }
    grf["speedup_x"] = grf["mujoco_rne_s"] / grf["closed_form_s"]
    return {"csv_writer": csv, "ground_reaction": grf}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    r: dict[str, object] = {
        "cpu": cpu_name(),
        "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "load_average_before": os.getloadavg(),
    }
    r["help"] = best({"help": ["--help"]}, args.repeats)["help"]
    r["default"] = per_second([], args.repeats)  # the command as typed: --engine auto
    r["compiled"] = per_second(["--engine", "compiled"], args.repeats)
    r["batch"] = per_second(["--engine", "batch"], args.repeats)
    r["batch_parquet"] = per_second(["--engine", "batch", "--format", "parquet"], args.repeats)
    r |= in_process_baselines(args.repeats)
    r["load_average_after"] = os.getloadavg()
    print(json.dumps(r, indent=2))
    d, c, b, bp = r["default"], r["compiled"], r["batch"], r["batch_parquet"]
    factors = [x[k] for x in (d, c, b, bp) for k in ("realtime_x", "realtime_cpu_x")]
    noise = " (n/a: the difference within the noise)" if None in factors else ""
    print(
        f"{r['cpu']}, {r['cores']} cores, load {r['load_average_before'][0]:.1f} -> "
        f"{r['load_average_after'][0]:.1f}\n"
        f"--help {r['help']['wall_s']:.2f} s (target < 0.6); 1 s simulate "
        f"{d['t_1s_s']:.2f} s (target < 1.5)\n"
        f"real time, files included (wall; CPU): simulate as typed (auto) "
        f"{_x(d['realtime_x'])}; {_x(d['realtime_cpu_x'])} (target >= 300x); baselines: "
        f"compiled {_x(c['realtime_x'])}; {_x(c['realtime_cpu_x'])}, batch "
        f"{_x(b['realtime_x'])}; {_x(b['realtime_cpu_x'])}, batch+parquet "
        f"{_x(bp['realtime_x'])}; {_x(bp['realtime_cpu_x'])}{noise}\n"
        f"CSV writer {r['csv_writer']['speedup_x']:.1f}x np.savetxt; ground reaction "
        f"{r['ground_reaction']['speedup_x']:.0f}x MuJoCo's inverse dynamics"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")


if __name__ == "__main__":
    main()
