"""Why the robot kicked: the paper's experiment under each modelling change (Section 5).

The paper's simulation assumed welded feet and ideal joint torques; on the robot the feet
lifted and kicked, even with the gains divided by 100. Its Discussion names three suspects:
ground contact (the torques may be too high for feet that are only standing), the suspended
spine (relieving weight makes slipping easier), and the torque-to-servo operations. Here the
four initial conditions run with the gains x1, x0.1, x0.01 under:

- ``fixed``: welded feet, muscles as in the paper's simulation; the weld's reaction says
  whether a standing robot could have supplied it (ground.py);
- ``contact``: the feet stand on the floor (friction, soft contact);
- ``contact+suspended``: and the spine hangs from the test rig's cable;
- ``contact+sampled``: the muscle model computed once per 1 kHz sample and its torque held,
  as the robot's controller must (ideal torque actuators): separates the loop from the servos;
- ``contact+twin``: and the torques go through the servos and springs (twin.py) with the
  paper's hardware (3 daisy-chained Pololu 8-servo controllers: 32 commands/s fit the line).

``diagnose(out)`` writes every run (trajectory.csv, summary.json), ``diagnose.csv`` (one row
per run), figures, and ``report.md`` stating, with the numbers, which of the paper's
explanations the model supports; it ends with the section "On the robot"
(:mod:`biobalance.experiments.reproduce.on_robot`: the paper's torque realisation against the
equilibrium one in the twin, ``on_robot.png``, ``on_robot.csv``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.analysis.ground import sole_extent
from biobalance.analysis.outcome import OUTCOMES, STANDING
from biobalance.config.params import Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_ICS_RAD, ic_label, ic_updates
from biobalance.experiments.reproduce.on_robot import (
    KICK_S,
    n_robot_runs,
    on_robot_section,
    robot_duration,
    run_on_robot,
    write_on_robot,
)
from biobalance.experiments.reproduce.runs import per_run
from biobalance.experiments.trials import Trial, run_trials
from biobalance.hardware.config import HardwareConfig, with_realisation
from biobalance.io.atomic import atomic_write
from biobalance.io.run_folder import write_run
from biobalance.io.trajectory_csv import read_trajectory_csv
from biobalance.report.figures import pyplot, save_png
from biobalance.report.format import csv_text, fmt
from biobalance.trajectory import Trajectory

__all__ = ["GAIN_SCALES", "KICK_S", "MODES", "Mode", "diagnose", "n_runs"]

GAIN_SCALES = (1.0, 0.1, 0.01)  # the paper tried x1 and /100 on the robot (Section 4)
# KICK_S [s]: the paper's robot kicked as soon as the controller ran (one definition, shared
# with the section "On the robot").


@dataclass(frozen=True)
class Mode:
    """One modelling change.

    Attributes
    ----------
    name : str
        Its name in the tables and the run folders.
    updates : dict
        Dotted parameter updates (:meth:`Params.with_updates`).
    twin : bool
        The torques go through the actuator twin (servos and springs of the hardware).
    """

    name: str
    updates: dict[str, Any] = field(default_factory=dict)
    twin: bool = False


MODES = (
    Mode("fixed", {}),
    Mode("contact", {"plant.feet": "contact"}),
    Mode("contact+suspended", {"plant.feet": "contact", "suspension.enabled": True}),
    Mode("contact+sampled", {"plant.feet": "contact", "simulation.muscles": "sampled"}),
    Mode("contact+twin", {"plant.feet": "contact", "simulation.muscles": "sampled"}, twin=True),
)


def n_runs(on_robot: bool = True) -> int:
    """How many runs :func:`diagnose` makes (and reports to its progress callback).

    Parameters
    ----------
    on_robot : bool
        Count the twin runs of the section "On the robot".

    Returns
    -------
    int
        Modes x gain scales x initial conditions, plus the section's runs.
    """
    return len(MODES) * len(GAIN_SCALES) * len(PAPER_ICS_RAD) + (n_robot_runs() if on_robot else 0)


def _scaled_updates(p: Params, scale: float) -> dict[str, list[float]]:
    """The proportional gains of ``p`` times ``scale`` (Kd follows through kd_over_kp)."""
    return {"controller.kp": [k * scale for k in p.controller.kp]}


def _broke(s: dict, contact: str, weld: str) -> bool:
    """The feet lifted (slipped) on the floor, ``s[contact]``, or would have with fixed feet,
    ``s[weld]`` set: the weld had to pull or hold the centre of pressure beyond the sole
    (out-grip friction)."""
    return bool(s.get(contact)) if s.get("feet") == "contact" else s.get(weld) is not None


def _row(s: dict[str, Any], mode: Mode, scale: float, ic: float, folder: str) -> dict[str, Any]:
    """A run's row of ``diagnose.csv`` from its summary ``s``."""
    return {
        "mode": mode.name,
        "gain_scale": scale,
        "ic_rad": ic,
        "outcome": s["outcome"],
        "t_end_s": s["t_end_s"],
        "lifted": _broke(s, "feet_lifted", "weld_would_lift_at_s"),
        "slipped": _broke(s, "feet_slipped", "weld_would_slip_at_s"),
        "lift_at_s": s.get("feet_lifted_at_s", s.get("weld_would_lift_at_s")),
        "lift_how": s.get("feet_lifted_how"),
        "slip_at_s": s.get("feet_slipped_at_s", s.get("weld_would_slip_at_s")),
        "cop_margin_min_mm": _mm(s.get("cop_margin_min_m", s.get("weld_cop_margin_min_m"))),
        "friction_ratio_max": s.get("friction_ratio_max", s.get("weld_friction_ratio_max")),
        "peak_abs_tau_ankle": s.get("peak_abs_tau_ankle"),
        "suspension_tension_mean_N": s.get("suspension_tension_mean_N"),
        "folder": folder,
    }


def _mm(x: float | None) -> float | None:
    return None if x is None else 1e3 * x


def _folder(mode: Mode, scale: float, ic: float) -> Path:
    """Where a run is written, relative to the output folder."""
    return Path("runs") / mode.name / f"gain_x{scale:g}" / ic_label(ic)


def diagnose(
    p: Params,
    robot: Robot,
    hw: HardwareConfig,
    out: Path,
    progress: Callable[[], None] | None = None,
    on_robot: bool = True,
    hardware_name: str = "the hardware file",
) -> list[dict[str, Any]]:
    """Run every mode x gain scale x initial condition and write the files listed in the
    module docstring.

    Parameters
    ----------
    p : Params
        The paper's parameters; each run scales its proportional gains.
    robot : Robot
        The robot file.
    hw : HardwareConfig
        The hardware of the ``contact+twin`` mode.
    out : Path
        Gets ``runs/<mode>/gain_x<scale>/ic_<+0.01>/`` (each run folder), ``diagnose.csv``,
        ``outcomes.png``, ``ground_x1.png`` and ``report.md``.
    progress : callable, optional
        Called once per finished run (:func:`n_runs` in all).
    on_robot : bool
        Also run and write the section "On the robot" (the report's run length kept within
        5-20 s, :func:`~biobalance.experiments.reproduce.on_robot.robot_duration`), with
        ``hw`` as it is: the torque and the equilibrium realisation, each named explicitly.
    hardware_name : str
        ``hw``'s file name, for that section's prose.

    Returns
    -------
    list of dict
        One row per run, as in ``diagnose.csv``: ``mode``, ``gain_scale``, ``ic_rad`` [rad],
        ``outcome``, ``t_end_s``, ``lifted``, ``slipped``, ``lift_at_s``, ``lift_how``,
        ``slip_at_s`` [s], ``cop_margin_min_mm`` [mm], ``friction_ratio_max``,
        ``peak_abs_tau_ankle`` [N m], ``suspension_tension_mean_N`` [N], ``folder`` (relative
        to ``out``).
    """
    # diagnose studies why the paper's robot kicked: the paper's Fig. 5 torque chain, whatever
    # realisation the hardware file defaults to (the equilibrium one, docs/realisations.md).
    file_hw = hw  # as the file has it: the section "On the robot" runs both realisations
    hw = with_realisation(hw, "torque")
    out.mkdir(parents=True, exist_ok=True)
    cases = [(mode, scale, ic) for mode in MODES for scale in GAIN_SCALES for ic in PAPER_ICS_RAD]
    trials = [
        Trial(
            {**mode.updates, **_scaled_updates(p, scale), **ic_updates(ic)},
            hardware=hw if mode.twin else None,
        )
        for mode, scale, ic in cases
    ]

    def row(k: int, traj: Trajectory, pp: Params) -> dict[str, Any]:
        folder = _folder(*cases[k])
        s = write_run(out / folder, traj, pp, robot, "auto")
        return _row(s, *cases[k], str(folder))

    rows = run_trials(p, robot, trials, row, progress=per_run(progress))
    atomic_write(out / "diagnose.csv", csv_text(rows))
    _plot_matrix(rows, out / "outcomes.png")
    _plot_traces(p, robot, out, out / "ground_x1.png")
    text = _report(p, robot, rows)
    if on_robot:
        robot_runs = run_on_robot(
            p, robot, file_hw, hardware_name, robot_duration(p.simulation.duration_s), progress
        )
        write_on_robot(robot_runs, out)
        text += "\n" + "\n".join(on_robot_section(robot_runs, p, robot))
    atomic_write(out / "report.md", text)
    return rows


# --- figures --------------------------------------------------------------------------------


# One letter per outcome (analysis.outcome.OUTCOMES) in the matrix figure.
_LETTER = {
    "sway": "S",
    "decaying": "d",
    "growing": "g",
    "settled": "s",
    "too_short": "?",
    "fell": "F",
    "diverged": "D",
}
assert set(_LETTER) == set(OUTCOMES)


def _plot_matrix(rows: list[dict], path: Path) -> None:
    """Modes x gain scales: how many of the four initial conditions kept feet down and
    robot up (text: outcomes)."""
    modes = [m.name for m in MODES]
    grid = np.zeros((len(modes), len(GAIN_SCALES)))
    marks: list[list[list[str]]] = [[[] for _ in GAIN_SCALES] for _ in modes]
    for r in rows:
        i, j = modes.index(r["mode"]), GAIN_SCALES.index(r["gain_scale"])
        ok = r["outcome"] in STANDING and not r["lifted"] and not r["slipped"]
        grid[i, j] += ok
        marks[i][j].append(
            _LETTER[r["outcome"]] + ("L" if r["lifted"] else "") + ("P" if r["slipped"] else "")
        )
    # Wide cells (aspect "auto") and two initial conditions per line: the marks of the four
    # never run into each other or into the next cell.
    fig, ax = pyplot().subplots(figsize=(9, 0.9 * len(modes) + 1.6))
    im = ax.imshow(grid, vmin=0, vmax=len(PAPER_ICS_RAD), cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(len(GAIN_SCALES)), [f"x{g:g}" for g in GAIN_SCALES])
    ax.set_xlabel("gain scale (Kp and Kd times)")
    ax.set_yticks(range(len(modes)), modes)
    for i in range(len(modes)):
        for j in range(len(GAIN_SCALES)):
            m = marks[i][j]
            cell = "\n".join(" ".join(m[k : k + 2]) for k in range(0, len(m), 2))
            ax.text(j, i, cell, ha="center", va="center", fontsize=8, family="monospace")
    fig.colorbar(im, ax=ax, label="ICs with feet down and robot up")
    ax.set_title(
        "Outcome per initial condition (+0.01 -0.01 / +0.02 -0.02 rad)\n"
        "S sway, d decaying, g growing, s settled, ? too short, F fell, D diverged; "
        "L feet lifted, P slipped",
        fontsize=9,
    )
    save_png(fig, path, dpi=110)


def _plot_traces(p: Params, robot: Robot, out: Path, path: Path) -> None:
    """IC +0.01 rad, gains x1: ankle angle, centre-of-pressure margin, friction ratio."""
    fig, axes = pyplot().subplots(3, 1, figsize=(9, 7), sharex=True)
    heel, toe = sole_extent(robot)
    for mode in MODES:
        folder = out / _folder(mode, 1.0, PAPER_ICS_RAD[0])
        header, data = read_trajectory_csv(folder / "trajectory.csv")
        col = {c: i for i, c in enumerate(header)}
        t = data[:, 0]
        axes[0].plot(t, np.degrees(data[:, col["q_ankle"]]), lw=0.8, label=mode.name)
        if "foot_x_m" not in col:  # fixed feet: the weld's reaction, in its own file
            gh, gd = read_trajectory_csv(folder / "ground_reaction.csv")
            fz, fx, cop = (gd[:, gh.index(c)] for c in ("grf_z_N", "grf_x_N", "grf_cop_x_m"))
            x0 = 0.0
        else:
            names = [c for c in header if c.startswith("foot_") and c.endswith("_normal_N")]
            n = names[0].removesuffix("_normal_N")
            fz, fx = data[:, col[f"{n}_normal_N"]], data[:, col[f"{n}_tangential_N"]]
            cop, x0 = data[:, col[f"{n}_cop_x_m"]], data[:, col["foot_x_m"]]
        rel = cop - x0
        axes[1].plot(t, 1e3 * np.minimum(rel - heel, toe - rel), lw=0.8)
        with np.errstate(invalid="ignore", divide="ignore"):
            axes[2].plot(t, np.abs(fx) / np.where(fz > 0, fz, np.nan), lw=0.8)
    axes[0].set_ylabel("ankle [deg]")
    axes[0].legend(fontsize=7, ncols=2)
    axes[1].set_ylabel("COP margin to sole edge [mm]")
    axes[1].axhline(0, color="k", lw=0.6)
    axes[2].set_ylabel("|F_x| / F_z")
    axes[2].axhline(p.plant.friction, color="k", lw=0.6, ls="--")
    axes[2].set_xlabel("time [s]")
    axes[2].set_yscale("log")
    fig.suptitle("Initial ankle +0.01 rad, paper's gains: where the feet's footing breaks")
    save_png(fig, path, dpi=110)


# --- report ---------------------------------------------------------------------------------


def _damping_note(p: Params, robot: Robot, kicked: dict, toppled: dict, lo: float) -> str:
    """What the model shows beyond the paper's guesses: the held muscle damping, with this
    robot's and these parameters' numbers and the sampled runs' outcome at the lowest gains."""
    from biobalance.experiments.reproduce.physics import loop_numbers, robot_numbers

    rn, ln = robot_numbers(robot), loop_numbers(p)
    b, i_eff, t_s = ln.damping_Nm_s_per_rad[2], rn.hip_effective_inertia_kg_m2, ln.sample_period_s
    hold_s = ln.hold_limit_s(i_eff, 2)
    unstable = t_s > hold_s
    n_ic = len(PAPER_ICS_RAD)
    failed_low = kicked[("contact+sampled", lo)] + toppled[("contact+sampled", lo)]
    return (
        "Beyond the paper's guesses: the muscle model's own damping held over a sample. At the "
        f"hip B = R^2 (B_pass + B_act) = {b:.1f} N m s/rad against this robot's effective hip "
        f"inertia {i_eff:.2e} kg m^2, so T = {t_s * 1e3:g} ms is "
        + ("above" if unstable else "below")
        + f" 2 I / B = {1e3 * hold_s:.3f} ms: a torque computed once "
        "per sample and held is predicted "
        + ("unstable whatever the gains (which do not scale B)" if unstable else "stable")
        + f". In the model, contact+sampled at gains x{lo:g} kicked or toppled in "
        f"{failed_low}/{n_ic} runs"
        + (
            ", as predicted."
            if (failed_low > 0) == unstable
            else ", against the prediction: the cause lies elsewhere."
        )
        + " The servo path's slack zone and servo update rate add dynamics of their own "
        "(docs/servo-pipeline.md)."
    )


def _fmt(x: Any, digits: int = 2) -> str:
    """A cell of this report: ``digits`` decimals, None and NaN as ``-``, booleans yes/no."""
    return fmt(x, digits, nan="-", yes_no=True)


def _report(p: Params, robot: Robot, rows: list[dict]) -> str:
    n_ic = len(PAPER_ICS_RAD)
    lines = [
        "# Why the robot kicked: the paper's experiment under each modelling change",
        "",
        "Paper Section 5 suspects ground contact, the suspended spine and the torque-to-servo "
        "operations. Each mode runs the four initial conditions (+0.01, -0.01, +0.02, -0.02 "
        f"rad) for {p.simulation.duration_s:g} s with the gains x1, x0.1, x0.01. Lifted: a "
        "heel or toe rose more than 1 mm (contact), or the weld had to pull or hold the "
        "centre of pressure (COP) beyond the sole (fixed). Slipped: the feet slid more than "
        f"1 mm, or needed a friction ratio above {p.plant.friction:g} (fixed). Figures: "
        "`outcomes.png`, `ground_x1.png`; every run under `runs/`; all rows in "
        "`diagnose.csv`.",
        "",
        "| mode | gains | IC [rad] | outcome | lifted | lift at [s] | how | slipped | "
        "slip at [s] | min COP margin [mm] | max friction ratio | peak ankle torque [N m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['mode']} | x{r['gain_scale']:g} | {r['ic_rad']:+.2f} | {r['outcome']} | "
            f"{_fmt(r['lifted'])} | {_fmt(r['lift_at_s'], 3)} | {_fmt(r['lift_how'])} | "
            f"{_fmt(r['slipped'])} | {_fmt(r['slip_at_s'], 3)} | "
            f"{_fmt(r['cop_margin_min_mm'], 1)} | {_fmt(r['friction_ratio_max'])} | "
            f"{_fmt(r['peak_abs_tau_ankle'])} |"
        )

    def kicked(r: dict) -> bool:
        """Feet lifted or slipped within the first KICK_S: the paper's immediate kicking."""
        times = [t for t in (r["lift_at_s"], r["slip_at_s"]) if t is not None]
        return bool(times) and min(times) < KICK_S

    def count(mode: str, scale: float, test) -> int:
        return sum(test(r) for r in rows if r["mode"] == mode and r["gain_scale"] == scale)

    def toppled(r: dict) -> bool:
        return r["outcome"] == "fell" and not kicked(r)

    k = {(m.name, g): count(m.name, g, kicked) for m in MODES for g in GAIN_SCALES}
    top = {(m.name, g): count(m.name, g, toppled) for m in MODES for g in GAIN_SCALES}
    ratio = {
        m.name: max(
            (r["friction_ratio_max"] or 0.0)
            for r in rows
            if r["mode"] == m.name and r["gain_scale"] == 1.0
        )
        for m in MODES
    }
    slip = {m.name: count(m.name, 1.0, lambda r: r["slipped"]) for m in MODES}
    lo = GAIN_SCALES[-1]

    def verdict(yes: bool, partly: bool) -> str:
        return (
            "**supported**" if yes else "**partly supported**" if partly else ("**not supported**")
        )

    lines += [
        "",
        f"Kicked: the feet lifted or slipped within the first {KICK_S:g} s, as the paper's "
        "robot did at once. Toppled: fell later without kicking (too little stiffness).",
        "",
        "| mode | " + " | ".join(f"kicked x{g:g} | toppled x{g:g}" for g in GAIN_SCALES) + " |",
        "|---|" + "---|---|" * len(GAIN_SCALES),
        *(
            f"| {m.name} | "
            + " | ".join(
                f"{k[(m.name, g)]}/{n_ic} | {top[(m.name, g)]}/{n_ic}" for g in GAIN_SCALES
            )
            + " |"
            for m in MODES
        ),
        "",
        "## The paper's explanations, against the model",
        "",
        f"1. *The feet-fixed assumption holds for the small perturbations tested* [paper "
        f"2.1.1]. With the paper's gains the weld had to pull, tip or out-grip friction early "
        f"in {k[('fixed', 1.0)]} of {n_ic} runs; on a real floor {k[('contact', 1.0)]} of "
        f"{n_ic} kicked: "
        + verdict(k[("fixed", 1.0)] == 0 and k[("contact", 1.0)] == 0, k[("contact", 1.0)] < n_ic)
        + ".",
        f"2. *Unnaturally high torques lifted the feet, even with the gains / 100* [paper 4, "
        f"5]. On a real floor with the muscle model's torques: kicked {k[('contact', 1.0)]}/"
        f"{n_ic} at x1, {k[('contact', lo)]}/{n_ic} at x{lo:g} (toppled "
        f"{top[('contact', lo)]}/{n_ic}): "
        + verdict(k[("contact", 1.0)] > 0 and k[("contact", lo)] > 0, k[("contact", 1.0)] > 0)
        + (
            ": high gains kick, but dividing them stops the kicking in the model, unlike on the "
            "robot."
            if k[("contact", 1.0)] > 0 and k[("contact", lo)] == 0
            else "."
        ),
        f"3. *The suspended spine relieved weight and made the feet slip* [paper 5]. With the "
        f"paper's gains, runs that slipped: {slip['contact']}/{n_ic} without the cable, "
        f"{slip['contact+suspended']}/{n_ic} with it; the largest friction ratio used: "
        f"{_fmt(ratio['contact'])} without, {_fmt(ratio['contact+suspended'])} with "
        f"(friction {p.plant.friction:g}): "
        + verdict(
            slip["contact+suspended"] > slip["contact"],
            ratio["contact+suspended"] > ratio["contact"],
        )
        + ".",
        f"4. *Errors in the torque-to-servo operations* [paper 5]. Through the servos and "
        f"springs (the paper's hardware; 32 commands/s fit its serial line): kicked "
        f"{k[('contact+twin', 1.0)]}/{n_ic} at x1 and {k[('contact+twin', lo)]}/{n_ic} at "
        f"x{lo:g}: "
        + verdict(
            k[("contact+twin", 1.0)] > 0 and k[("contact+twin", lo)] > 0,
            k[("contact+twin", 1.0)] > 0,
        )
        + (
            ": the actuator path reproduces what the paper saw, kicking at every gain."
            if k[("contact+twin", 1.0)] > 0 and k[("contact+twin", lo)] > 0
            else "."
        )
        + " With ideal torque actuators but the muscle model inside the 1 kHz loop "
        f"(contact+sampled) the robot kicked {k[('contact+sampled', 1.0)]}/{n_ic} at x1 and "
        f"{k[('contact+sampled', lo)]}/{n_ic} at x{lo:g}"
        + (
            ": the sampled loop alone already kicks, so the servos are not the only cause; "
            "the muscle model's own damping, which the gains do not scale, is the common "
            "factor (docs/model.md)."
            if k[("contact+sampled", lo)] > 0
            else ": the kicking at low gains comes from the servo path."
        ),
        "",
        _damping_note(p, robot, k, top, lo),
        "",
    ]
    return "\n".join(lines)
