"""Search plausible robots for one on which the paper's own gains give its Figs. 10-13.

``python -m studies.inverse --out results/inverse`` (under a minute on two cores) writes the files
of :func:`~studies.inverse.inverse` and ``inverse.md``, and prints the verdict.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from biobalance.config.errors import InputError
from biobalance.config.params import load_params
from biobalance.config.robot import load_robot
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.io.atomic import atomic_write
from studies.inverse.candidates import TRUNK_COM_HEIGHT_SCALES, TRUNK_COM_X_M
from studies.inverse.report import report
from studies.inverse.search import SAMPLES_PER_VARIANT, inverse


def main(argv: list[str] | None = None) -> int:
    """Run the search (module docstring); 2 on bad input, with one line naming it."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/inverse"), help="output folder")
    ap.add_argument("--params", type=Path, help="parameter file (default: the paper's)")
    ap.add_argument("--robot", type=Path, help="robot MJCF file (default: the shipped estimate)")
    ap.add_argument(
        "--samples",
        type=int,
        default=SAMPLES_PER_VARIANT,
        help=f"candidates per trunk-COM variant ({SAMPLES_PER_VARIANT})",
    )
    ap.add_argument("--duration", type=float, help="each run's length [s] (default: the params')")
    ap.add_argument("--seed", type=int, default=0, help="the Latin hypercube's seed (0)")
    args = ap.parse_args(argv)
    try:
        if args.samples < 1:
            raise InputError(f"--samples {args.samples}: at least one candidate per variant")
        p = load_params(args.params)
        if args.duration is not None:
            p = p.with_updates({"simulation.duration_s": args.duration})
        robot = load_robot(args.robot)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    # one step per trunk-COM variant searched, then one per solver run of the best candidate
    total = len(TRUNK_COM_HEIGHT_SCALES) * len(TRUNK_COM_X_M) + len(PAPER_ICS_RAD)
    done = 0

    def step() -> None:
        nonlocal done
        done += 1
        print(f"step {done} of {total}", file=sys.stderr, flush=True)

    result = inverse(
        p, robot, args.out, progress=step, samples_per_variant=args.samples, seed=args.seed
    )
    atomic_write(args.out / "inverse.md", report(result))
    best = result["best"][0]["n_met"] if result["best"] else 0
    print(
        f"{result['n_candidates']} plausible candidates; verdict: {result['verdict']} "
        f"(the best meets {best} criteria); wrote {args.out}/inverse.md"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
