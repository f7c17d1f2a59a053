"""``biobalance sweep`` and ``biobalance tune`` (see
biobalance.experiments.sweep, biobalance.experiments.tune and
docs/sweep.md).

Bad input (a malformed spec, an unknown key, a bad value, an unreachable scheduler, a folder
holding another sweep) raises InputError before anything runs: the CLI prints one line
``error: ...`` and exits 2. Ctrl-C during a sweep keeps every finished chunk; the same
command again resumes (exit code 130 when interrupted).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from biobalance.cli.options import (
    DurationOpt,
    FeetOpt,
    LazyProgress,
    OverwriteOpt,
    ParamsOpt,
    PhysicalOpt,
    RealisationOpt,
    RobotOpt,
    TwinHardwareOpt,
    check_memory,
    duration_update,
    err,
    load_inputs,
    numbers,
    out,
    with_options,
)
from biobalance.config.errors import InputError

if TYPE_CHECKING:
    from biobalance.io.out_path import OutDir

__all__ = ["register", "sweep", "tune"]


SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"  # Dask's own variable for the scheduler's address
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        metavar="ADDRESS",
        help="Run the trials on an existing Dask cluster, its scheduler's address "
        "(tcp://HOST:8786); default: DASK_SCHEDULER_ADDRESS if set, else this machine "
        "('local' for this machine even with it set).",
    ),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        help="Workers on this machine: the sweep's processes, the robot tune's threads "
        "(default: the cores here).",
    ),
]
ConnectTimeoutOpt = Annotated[
    float,
    typer.Option("--connect-timeout", help="How long to wait for the scheduler to answer [s]."),
]


def _scheduler(option: str | None) -> tuple[str | None, str]:
    """The scheduler asked for (None: this machine) and who asked: ``--scheduler`` or
    DASK_SCHEDULER_ADDRESS (the variable Dask itself reads)."""
    if option is not None:
        value = option.strip()
        return (None if value.lower() == "local" else value), "--scheduler"
    env = os.environ.get(SCHEDULER_ENV, "").strip()
    return (env or None), SCHEDULER_ENV


def _connect(address: str, source: str, timeout: float) -> Any:
    """A client of the scheduler; one line naming the option or the variable if none
    answers."""
    from biobalance.config.extras import require
    from biobalance.experiments import sweep as sw

    require("distributed", "sweep", f"{source} {address}")
    try:
        return sw.connect(address, timeout)
    except InputError as exc:
        if source == "--scheduler":
            raise
        raise InputError(str(exc).replace("--scheduler ", f"{SCHEDULER_ENV}=", 1)) from None


def register(app: typer.Typer) -> None:
    """Add the ``sweep`` and ``tune`` commands to ``app`` (``cli.main.app``)."""
    app.command("sweep")(sweep)
    app.command("tune")(tune)


def sweep(
    spec: Annotated[Path, typer.Option("--spec", help="Sweep spec (TOML; docs/sweep.md).")],
    out_dir: Annotated[
        Path,
        typer.Option(
            "--out", help="Folder for results.parquet, heatmap.png, summary.md (resumable)."
        ),
    ],
    scheduler: SchedulerOpt = None,
    workers: WorkersOpt = None,
    chunk: Annotated[
        int | None,
        typer.Option("--chunk", help="Trials per chunk (default: sized to the workers, <= 32)."),
    ] = None,
    connect_timeout: ConnectTimeoutOpt = 10.0,
    physical: PhysicalOpt = None,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
) -> None:
    """Run a parameter sweep (grid or random) into a Parquet table, heat map and summary.

    \f
    Parameters
    ----------
    spec : Path
        The sweep spec (:func:`biobalance.experiments.sweep.load_spec`).
    out_dir : Path
        The sweep folder; the same command again resumes.
    scheduler : str, optional
        A Dask scheduler's address (default: DASK_SCHEDULER_ADDRESS, else a local process
        pool; ``local``: the pool whatever the variable says).
    workers : int, optional
        Local worker processes (default: the cores here).
    chunk : int, optional
        Trials per chunk.
    connect_timeout : float
        Seconds to wait for the scheduler [s].
    physical : Path, optional
        A deviation file: the twin's physical robot (the spec's ``physical`` key replaced;
        :mod:`biobalance.experiments.sweep.twin`).
    params, robot : Path, optional
        The parameter and robot files.

    Prints the trials per outcome, the sway fraction with its 95 % Wilson interval and the
    files written (:func:`biobalance.experiments.sweep.run_sweep`); exit code 130 when
    interrupted.
    """
    from biobalance.config.extras import require
    from biobalance.experiments import sweep as sw
    from biobalance.io.out_path import check_out_dir

    require("pyarrow", "sweep", "sweep")  # results.parquet
    scheduler, source = _scheduler(scheduler)
    if scheduler is not None:
        require("distributed", "sweep", f"sweep ({source})")
    p, rob = load_inputs(params, robot, {})
    overrides = {} if physical is None else {"physical": str(physical)}
    spec_obj = sw.load_spec(spec, p, rob, overrides)
    # Before anything is written: a run too long for memory (a duration of 1e9 s) is one line.
    check_memory(spec_obj.base, option=f"{spec}: simulation.duration_s")
    # The sweep manages its folder itself (resume, "holds another sweep"); here only what
    # would fail after the first chunk: a file in the way, no permission, no space.
    check_out_dir(out_dir, reuse=True)
    if scheduler is not None and workers is not None:
        raise InputError(
            f"--workers is for the local pool; a scheduler's workers are its own ({source} "
            "names one; --scheduler local for the pool)"
        )
    client = _connect(scheduler, source, connect_timeout) if scheduler is not None else None
    n = workers or sw.default_workers()
    where = f"scheduler {scheduler}" if scheduler else f"{n} worker{'s' if n > 1 else ''}"
    bar = LazyProgress(f"sweep ({where})", "trials")

    def saved() -> str:
        done = len(sw.finished_ids(out_dir)) if (out_dir / "parts").is_dir() else 0
        return (
            f"{done} of {len(spec_obj.trials)} trials are saved in {out_dir}; run the same "
            "command again to resume"
        )

    with _until_interrupted(bar, client, saved):
        result = sw.run_sweep(
            spec_obj,
            rob,
            out_dir,
            workers=workers,
            chunk=chunk,
            client=client,
            progress=lambda done, total: bar.update(done, total),
        )
    _print_result(result)


@contextlib.contextmanager
def _until_interrupted(
    bar: LazyProgress, client: Any, interrupted: Callable[[], str]
) -> Iterator[None]:
    """A search under its progress bar: Ctrl-C ends it with one line, ``interrupted: ...``
    (what is kept), and exit code 130; the cluster's client is closed on every way out."""
    try:
        yield
    except KeyboardInterrupt:
        bar.stop()
        err.print(f"interrupted: {interrupted()}", markup=False, highlight=False)
        raise typer.Exit(130) from None
    finally:
        bar.stop()
        if client is not None:
            client.close()


def _print_result(r) -> None:
    from rich.table import Table

    table = Table(title=f"{r.n_trials} trials ({r.n_run} run now, {r.n_resumed} resumed)")
    table.add_column("outcome")
    table.add_column("trials", justify="right")
    table.add_column("fraction", justify="right")
    for o, c in r.outcomes.items():
        table.add_row(o, str(c), f"{c / r.n_trials:.3f}" if r.n_trials else "-")
    out.print(table)
    lo, hi = r.interval
    frac = r.sway / r.n_trials if r.n_trials else math.nan
    out.print(
        f"sway: {frac:.3f} ({r.sway} of {r.n_trials}), 95 % Wilson interval [{lo:.3f}, {hi:.3f}]",
        highlight=False,
    )
    if r.stands is not None:
        lo, hi = r.stands_interval
        out.print(
            f"stands: {r.stands / r.n_trials:.3f} ({r.stands} of {r.n_trials}), 95 % Wilson "
            f"interval [{lo:.3f}, {hi:.3f}]",
            highlight=False,
        )
    files = ["results.parquet", "summary.md"] + (["heatmap.png"] if r.heatmap else [])
    files += ["stands.png"] if (r.out / "stands.png").exists() and r.stands is not None else []
    out.print(f"wrote {r.out}/{', '.join(files)}", highlight=False)


def tune(
    out_dir: Annotated[Path, typer.Option("--out", help="Folder for tune.json and report.md.")],
    extra_ics: Annotated[
        str | None,
        typer.Option(
            "--extra-ics",
            help="More initial ankle angles [rad], comma-separated, beside the paper's four.",
        ),
    ] = None,
    budget: Annotated[
        int, typer.Option("--budget", help="Gain sets CMA-ES may evaluate (at most).")
    ] = 120,
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed, same result).")] = 0,
    popsize: Annotated[
        int | None, typer.Option("--popsize", help="CMA-ES population (default 7).")
    ] = None,
    spec: Annotated[
        Path | None,
        typer.Option(
            "--spec",
            help="Take the twin and [base] from a spec file (docs/sweep.md): tune on the robot.",
        ),
    ] = None,
    actuators: Annotated[
        str | None, typer.Option("--actuators", help="muscles or servo (the actuator twin).")
    ] = None,
    hardware: TwinHardwareOpt = None,
    feet: FeetOpt = None,
    sensing: Annotated[
        bool | None,
        typer.Option("--sensing/--no-sensing", help="The twin's controller sees the pots."),
    ] = None,
    realisation: RealisationOpt = None,
    physical: PhysicalOpt = None,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    connect_timeout: ConnectTimeoutOpt = 10.0,
    duration: DurationOpt = None,
    overwrite: OverwriteOpt = False,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume",
            help="Go on from an interrupted tune's kept evaluations (the same options).",
        ),
    ] = False,
) -> None:
    """Tune the gains with CMA-ES: the paper's model to sway from every initial condition, or
    (with the twin: --spec or --actuators servo --hardware) the robot to stand.

    \f
    Parameters
    ----------
    out_dir : Path
        The folder for ``tune.json`` and ``report.md``.
    extra_ics : str, optional
        More initial ankle angles [rad], comma-separated.
    budget : int
        Gain sets CMA-ES may evaluate, at least 2.
    seed : int
        The random seed, >= 0.
    popsize : int, optional
        The CMA-ES population, at least 2.
    spec : Path, optional
        A spec file whose twin keys and ``[base]`` the runs use
        (:func:`biobalance.experiments.sweep.twin.load_twin_spec`); then, or with
        ``--actuators servo``, the robot tune (:func:`biobalance.experiments.tune.tune_robot`).
    actuators, hardware, feet, sensing, realisation, physical : optional
        The twin keys, replacing the spec's (``physical``: a deviation file, the twin's
        physical robot).
    workers : int, optional
        Threads of the robot tune.
    scheduler : str, optional
        A Dask scheduler's address: every evaluation's trials run on its workers (default:
        DASK_SCHEDULER_ADDRESS, else this machine).
    connect_timeout : float
        Seconds to wait for the scheduler [s].
    duration : float, optional
        ``simulation.duration_s`` of each run [s].
    params, robot : Path, optional
        The parameter and robot files.

    Prints the tuned gains, their cost and outcomes and the paper's (or the shipped) gains'
    outcomes (:func:`biobalance.experiments.tune.tune`).
    """
    from biobalance.experiments import tune as tn

    keys = {
        k: v
        for k, v in (
            ("actuators", actuators),
            # paths given here are the working folder's, not the spec's
            ("hardware", None if hardware is None else str(hardware.absolute())),
            ("physical", None if physical is None else str(physical.absolute())),
            ("feet", feet),
            ("sensing", sensing),
            ("realisation", realisation),
        )
        if v is not None
    }
    scheduler, source = _scheduler(scheduler)
    if scheduler is not None and workers is not None:
        raise InputError(
            f"--workers is for this machine; a scheduler's workers are its own ({source} "
            "names one; --scheduler local for this machine)"
        )
    cluster = (scheduler, source, connect_timeout)
    ics = _search_sizes(extra_ics, budget, seed, popsize)
    if spec is not None or keys:
        # the actuator twin (tn.tune_robot), its runs kept as they are made (--resume, the
        # same checkpoint as the muscle tune's)
        from biobalance.experiments.sweep.twin import load_twin_spec, twin_setup

        if workers is not None and workers < 1:
            raise InputError("--workers must be at least 1")
        p, rob = load_inputs(params, robot, {})
        if spec is not None:
            p, twin = load_twin_spec(spec, p, keys)
        else:
            twin, twin_feet = twin_setup(keys, "tune")
            if twin_feet is not None:
                p = p.with_updates({"plant.feet": twin_feet})
            if twin is not None:  # the hardware file's own gains (the search starts there)
                p = p.with_updates(twin.gain_updates())
        if twin is None:
            raise InputError('tune: the robot tune needs the twin (actuators = "servo", hardware)')
        p = with_options(p, duration_update(duration))
        claim = _claim(p, ics, out_dir, overwrite)
        bar = LazyProgress("tune on the twin (CMA-ES)", "gain sets")
        pop = max(2, min(popsize or 6, budget))
        bar.set_total(1 + pop * (budget // pop))

        def search_twin() -> dict[str, Any]:
            return tn.tune_robot(
                p, rob, twin, budget, seed, popsize, ics, workers=workers, progress=bar.advance
            )

        result = _tune_into(out_dir, bar, search_twin, cluster, claim, resume)
        if twin.physical_path is not None:
            out.print(f"physical robot: {twin.physical_path}", highlight=False, soft_wrap=True)
        for which in ("start", "best"):
            g = result[which]
            outcomes = ", ".join(
                f"{r['outcome']}"
                f"{'' if r['meets_target'] else ' (' + (r['failure'] or 'ankle') + ')'}"
                for r in result["runs"][which]
            )
            out.print(
                f"{which}: Kp ankle {g['kp_ankle']:.4g}, Kd/Kp {g['kd_over_kp']:.4g}, cost "
                f"{g['cost']:.4g}, meets the target at {g['n_met']} of {len(result['ics_rad'])} "
                f"ICs; outcomes: {outcomes}",
                highlight=False,
            )
        out.print(f"wrote {out_dir}/tune.json, report.md", highlight=False)
        return
    p, rob = load_inputs(params, robot, duration_update(duration))
    claim = _claim(p, ics, out_dir, overwrite)
    bar = LazyProgress("tune (CMA-ES)", "gain sets")
    totals = [tn.n_evaluations(budget, popsize)]
    bar.set_total(totals[0])  # drawn at the first trial, after the checkpoint is read

    def new_total(n: int) -> None:  # tune re-announces it when margins are skipped
        totals[0] = n
        bar.update(bar.bar.tasks[0].completed, n)

    def search() -> dict[str, Any]:
        result = tn.tune(p, rob, ics, budget, seed, popsize, progress=bar.advance, total=new_total)
        bar.update(totals[0], totals[0])
        return result

    result = _tune_into(out_dir, bar, search, cluster, claim, resume)
    b = result["best"]
    outcomes = ", ".join(r["outcome"] for r in result["runs"]["tuned"])
    out.print(
        f"tuned gains: Kp = ({b['kp_ankle']:.4g}, {b['kp_knee']:.4g}, 0), "
        f"Kd/Kp = {b['kd_over_kp']:.3g}, cost {b['cost']:.4g}; outcomes: {outcomes}",
        highlight=False,
    )
    paper = ", ".join(r["outcome"] for r in result["runs"]["paper"])
    out.print(f"paper's gains: {paper}", highlight=False)
    out.print(f"wrote {out_dir}/tune.json, report.md", highlight=False)


def _search_sizes(
    extra_ics: str | None, budget: int, seed: int, popsize: int | None
) -> list[float]:
    """``--extra-ics`` as numbers, and the search's sizes in their ranges (one line each)."""
    ics = numbers(extra_ics, "--extra-ics") if extra_ics else []
    if budget < 2:
        raise InputError("--budget must be at least 2")
    if seed < 0:
        raise InputError("--seed must be >= 0")
    if popsize is not None and popsize < 2:
        raise InputError("--popsize must be at least 2")
    return ics


def _claim(p: Any, ics: list[float], out_dir: Path, overwrite: bool) -> OutDir:
    """Before CMA-ES spends minutes: a --duration too long for memory and an initial angle the
    parameters refuse, the [sweep] extra, and the folder tune.json and report.md will go to,
    locked for this tune (another writer is refused now, not after the search)."""
    from biobalance.config.extras import require
    from biobalance.io.out_path import claim_out_dir

    check_memory(p)
    for ic in ics:
        p.with_updates({"initial.q_rad": [ic, 0.0, 0.0]})
    require("cma", "sweep", "tune")
    return claim_out_dir(out_dir, command="tune", overwrite=overwrite)


def _best_so_far(searching: list, saved: Path) -> str:
    """The line an interrupted tune ends with: its best gain set so far, and how to go on."""
    cp = searching[-1] if searching else None
    if cp is None or cp.best is None:
        return ""
    b = cp.best
    gains = (
        f"Kp = ({b['kp_ankle']:.4g}, {b['kp_knee']:.4g}, 0)"
        if "kp_knee" in b
        else f"Kp ankle {b['kp_ankle']:.4g}"  # the robot tune's gains (knee, hip 0)
    )
    return (
        f"; best so far after {b['evaluations']} gain sets: {gains}, Kd/Kp = "
        f"{b['kd_over_kp']:.3g}, cost {b['cost']:.4g}; "
        f"{len(cp.done)} trials kept in {saved}: the same command with --resume goes on"
    )


def _tune_into(
    out_dir: Path,
    bar: LazyProgress,
    search: Callable[[], dict[str, Any]],
    cluster: tuple[str | None, str, float],
    claim: OutDir,
    resume: bool,
) -> dict:
    """Run a tune search under its progress bar (its trials on the cluster, if one is named;
    each kept as it is made, ``--resume`` going on from them), then write its folder
    (tune.json, report.md): beside an old run and swapped in whole (io/out_path.py).

    Ctrl-C: one line with the best gain set so far, nothing written, exit 130.
    """
    from biobalance.experiments import tune as tn
    from biobalance.experiments.trials import on_cluster
    from biobalance.experiments.tune.checkpoint import checkpoint_path, checkpointing

    saved = checkpoint_path(out_dir)
    searching: list = []
    address, source, timeout = cluster
    client = _connect(address, source, timeout) if address is not None else None
    kept = lambda: f"nothing written to {out_dir}{_best_so_far(searching, saved)}"  # noqa: E731
    with (
        _until_interrupted(bar, client, kept),
        on_cluster(client),
        checkpointing(saved, resume) as cp,
    ):
        searching.append(cp)
        if cp.resumed:
            err.print(f"resuming: {cp.resumed} trials from {saved}", highlight=False)
        result = search()
    with claim.writing() as folder:
        tn.write_tune(folder, result)
    saved.unlink(missing_ok=True)  # the tune is written: its evaluations are in tune.json
    return result
