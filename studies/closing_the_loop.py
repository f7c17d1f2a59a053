"""Closing the loop (docs/identification.md): the gain sets on the stand-in robot, as a table and
a figure.

    .venv/bin/python studies/closing_the_loop.py \
        [--results results/closing-the-loop/check-on-truth] \
        [--spec examples/sweeps/robot-identified.toml] [--ic -0.02] [--noise-seed 1] \
        [--out docs/figures/closing_the_loop.png]

It reads the folder of

    biobalance sweep --spec examples/sweeps/robot-identified.toml \
        --physical examples/deviations/stand-in.toml --out results/closing-the-loop/check-on-truth

(docs/identification.md, "Closing the loop, measured"), whose [grid] is the product of the gain
sets' Kp and Kd/Kp values, and keeps the *pure* sets (both values of one set, :data:`GAIN_SETS`).
It prints one markdown row per set over its 12 runs (4 initial angles x 3 noise seeds):
stands, feet lifted (and when), max |ankle|, late rms, and ``tune``'s cost of the set on
this robot per noise seed (its four initial angles: what ``tune`` minimised on its twin,
here on the robot). The figure: (left) stands of 12 per
set; (right) the true ankle angle of the shipped, default-twin-tuned and identified-twin-tuned
gains on the stand-in robot from one initial angle and noise seed, rerun through the sweep's
own trial (``Sweep.runner_trial`` of ``--spec``, whose hash must be the folder's, and the
deviation file its ``sweep.json`` names), with a check that the rerun's max |ankle| is the table's.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

#: The gain sets compared (kp_ankle, kd_over_kp), as examples/sweeps/robot-identified.toml
#: lists them (4 digits of each tune.json's best; docs/sim-to-real.md "Closing the loop").
GAIN_SETS: dict[str, tuple[float, float]] = {
    "shipped": (0.02, 1.0),
    "tuned on the default twin (20 s)": (0.02475, 0.2288),
    "tuned on the default twin (60 s, robot-robust)": (0.02962, 0.2158),
    "tuned on the identified twin (simulate log)": (0.02303, 0.3473),
    "tuned on the identified twin (pty log)": (0.01536, 0.5848),
    "tuned on the truth (bound)": (0.02121, 0.3208),
}
#: The sets whose ankle traces are drawn.
TRACED = (
    "shipped",
    "tuned on the default twin (20 s)",
    "tuned on the identified twin (simulate log)",
)
KD = "controller.kd_over_kp"


def _rows(results: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(results / "results.parquet").to_pylist()


def _span(values: list[float], fmt: str = "{:.2f}") -> str:
    lo, hi = min(values), max(values)
    return fmt.format(lo) if math.isclose(lo, hi) else f"{fmt.format(lo)}-{fmt.format(hi)}"


def seed_costs(runs: list[dict], duration: float = 20.0) -> list[float]:
    """``tune``'s robot cost on these runs, one per noise seed over its initial angles.

    Parameters
    ----------
    runs : list of dict
        One gain set's rows (``results.parquet``; the keys of ``robot_summary``).
    duration : float
        The runs' length [s] (the spec's 20 s).

    Returns
    -------
    list of float
        :func:`biobalance.experiments.tune.robot_cost`, by ascending noise seed.
    """
    from biobalance.experiments.tune import robot_cost

    seeds = sorted({r["disturbances.noise_seed"] for r in runs})
    return [
        robot_cost([r for r in runs if r["disturbances.noise_seed"] == s], duration)[0]
        for s in seeds
    ]


def table(rows: list[dict]) -> tuple[list[str], dict[str, list[dict]]]:
    """The pure sets' rows and a markdown line per set.

    Parameters
    ----------
    rows : list of dict
        ``results.parquet`` rows.

    Returns
    -------
    (list of str, dict)
        The markdown lines; the runs of each set.
    """
    lines = [
        "| gains | Kp ankle | Kd/Kp [s] | stands | feet lifted | lifted at [s] "
        "| max abs ankle [deg] | late rms [deg] | tune cost (seeds 1, 2, 3) |",
        "|---|---:|---:|---:|---:|---|---|---|---|",
    ]
    runs: dict[str, list[dict]] = {}
    for name, (kp, kd) in GAIN_SETS.items():
        sel = [r for r in rows if math.isclose(r["kp_ankle"], kp) and math.isclose(r[KD], kd)]
        if not sel:
            raise SystemExit(f"no runs of {name} ({kp}, {kd}) in the table")
        runs[name] = sel
        lifted = [r["feet_lifted_at_s"] for r in sel if r["feet_lifted"]]
        lines.append(
            f"| {name} | {kp:g} | {kd:g} | {sum(r['stands'] for r in sel)} / {len(sel)} "
            f"| {len(lifted)} | {_span(lifted, '{:.1f}') if lifted else '-'} "
            f"| {_span([r['ankle_abs_max_deg'] for r in sel])} "
            f"| {_span([r['ankle_rms_late_deg'] for r in sel])} "
            f"| {', '.join(f'{c:.3g}' for c in seed_costs(sel))} |"
        )
    return lines, runs


def _ankle(k: int, traj, p) -> tuple[np.ndarray, np.ndarray, dict]:
    from biobalance.experiments.trials import robot_summary

    # the true angle (q_ankle is the potentiometer's reading, in 0.264 deg counts, with noise)
    return traj["t"], np.degrees(traj["q_true_ankle"]), robot_summary(traj, p)


def traces(results: Path, spec: Path, rows: list[dict], ic: float, seed: int) -> dict[str, tuple]:
    """Rerun the traced sets' trial at ``ic``, ``seed`` as the sweep ran it.

    Parameters
    ----------
    results : Path
        The sweep folder (its ``sweep.json``: the physical robot and the spec's hash).
    spec : Path
        The spec it ran (its hash must be the folder's).
    rows : list of dict
        Its ``results.parquet`` rows.
    ic : float
        Initial ankle angle [rad], one of the grid's.
    seed : int
        Noise seed, one of the grid's.

    Returns
    -------
    dict
        Set name -> (t [s], ankle [deg], the run's summary).
    """
    from biobalance.config.params import load_params
    from biobalance.config.robot import load_robot
    from biobalance.experiments.sweep.spec import load_spec
    from biobalance.experiments.trials import run_trials

    record = json.loads((results / "sweep.json").read_text())
    physical = (record.get("twin") or {}).get("physical")
    if physical is None:
        raise SystemExit(f"{results}: sweep.json names no physical robot: not a --physical sweep")
    robot = load_robot(None)
    sweep = load_spec(spec, load_params(), robot, {"physical": physical})
    if sweep.spec_hash != record["spec_hash"]:
        raise SystemExit(f"{spec} (or {physical}) is not what {results} ran: its hash differs")
    index = {r["trial_index"]: r for r in rows}
    out: dict[str, tuple] = {}
    for name in TRACED:
        kp, kd = GAIN_SETS[name]
        (i,) = [
            k
            for k, r in index.items()
            if math.isclose(r["kp_ankle"], kp)
            and math.isclose(r[KD], kd)
            and math.isclose(r["ic"], ic)
            and r["disturbances.noise_seed"] == seed
        ]
        (res,) = run_trials(sweep.base, robot, [sweep.runner_trial(i)], _ankle)
        want = index[i]["ankle_abs_max_deg"]
        if not math.isclose(res[2]["ankle_abs_max_deg"], want, rel_tol=1e-9):
            raise SystemExit(f"{name}: rerun max |ankle| {res[2]['ankle_abs_max_deg']} != {want}")
        out[name] = res
    return out


def figure(runs: dict, tr: dict, ic: float, seed: int, out: Path) -> None:
    """Stands per set (bars) and the traced sets' ankle angle.

    Parameters
    ----------
    runs : dict
        Set name -> its runs (:func:`table`).
    tr : dict
        :func:`traces`' result.
    ic, seed : float, int
        The traces' initial ankle angle [rad] and noise seed.
    out : Path
        The PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
    names = list(runs)
    stands = [sum(r["stands"] for r in runs[n]) for n in names]
    a.barh(range(len(names)), stands, color="tab:blue")
    for y, s in enumerate(stands):
        a.text(s + 0.2, y, f"{s}/{len(runs[names[y]])}", va="center")
    labels = [f"{n}\nKp {GAIN_SETS[n][0]:g}, Kd/Kp {GAIN_SETS[n][1]:g} s" for n in names]
    a.set_yticks(range(len(names)), labels, fontsize=8)
    a.invert_yaxis()
    a.set_xlim(0, 13.5)
    a.set_xlabel("runs that stand (feet down, |ankle| <= 5 deg, 20 s) of 12")
    a.set_title("on the stand-in robot (4 angles x 3 noise seeds)", fontsize=10)
    for name, (t, q, summ) in tr.items():
        lifted = summ.get("feet_lifted_at_s")
        note = f", feet lift at {lifted:.1f} s" if summ.get("feet_lifted") else ", feet down"
        b.plot(t, q, lw=0.6, alpha=0.85, label=f"{name}{note}")
    b.set_xlabel("t [s]")
    b.set_ylabel("ankle [deg] (true)")
    b.set_title(
        f"ankle on the stand-in robot, initial angle {ic:+g} rad, noise seed {seed}", fontsize=10
    )
    b.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results/closing-the-loop/check-on-truth"))
    ap.add_argument("--spec", type=Path, default=Path("examples/sweeps/robot-identified.toml"))
    ap.add_argument("--ic", type=float, default=-0.02, help="traces' initial ankle angle [rad]")
    ap.add_argument("--noise-seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/closing_the_loop.png"))
    args = ap.parse_args()
    rows = _rows(args.results)
    lines, runs = table(rows)
    print("\n".join(lines))
    tr = traces(args.results, args.spec, rows, args.ic, args.noise_seed)
    figure(runs, tr, args.ic, args.noise_seed, args.out)


if __name__ == "__main__":
    main()
