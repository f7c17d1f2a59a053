"""The Markdown report of the paper's experiment (``report.md``): the runs' metrics in tables
beside the paper's claims (:mod:`.claims`), section by section.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

from biobalance.config.params import Params
from biobalance.config.robot import Robot, default_robot_path
from biobalance.experiments.paper import PAPER_FIGURE, PAPER_ICS_RAD
from biobalance.experiments.reproduce.claims import (
    energy_claims,
    paper_claims,
    pid_claim,
    pid_offset,
)
from biobalance.experiments.reproduce.physics import loop_numbers, robot_numbers
from biobalance.experiments.reproduce.runs import (
    FAILED,
    LIKE_FOR_LIKE_KNEE,
    MATCH_ANKLE_KP,
    MATCH_TOLERANCE_DEG,
    ExperimentRuns,
    MatchedRun,
    PaperRun,
    VariantRun,
    by_ic,
)
from biobalance.experiments.tune.gains import Gains
from biobalance.report.format import fmt, sig

__all__ = ["report"]

_METRIC_HEADER = (
    "outcome | ankle min [deg] | ankle max [deg] | ankle mean [deg] | sway period [s] | "
    "peak abs ankle torque [N m] | RMS ankle torque [N m] | active positive work [J] | "
    "active tension-time [N s] |"
)


def _runs_table(
    label: str, rows: Iterable[tuple[float, Any, dict]], effort: Callable[[dict], str]
) -> list[str]:
    """One row per run: initial ankle, ``label``'s column, outcome, the sway and torque
    metrics, the two effort metrics as ``effort(summary)`` writes them."""
    lines = [
        f"| initial ankle [rad] | {label} | {_METRIC_HEADER}",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ic, second, s in rows:
        lines.append(
            f"| {ic:+.2f} | {second} | {s['outcome']} | {fmt(s.get('ankle_min_deg'))} "
            f"| {fmt(s.get('ankle_max_deg'))} | {fmt(s.get('ankle_mean_deg'))} "
            f"| {fmt(s.get('sway_period_s'), 2)} | {fmt(s.get('peak_abs_tau_ankle'))} "
            f"| {fmt(s.get('rms_tau_ankle'))} | {effort(s)} |"
        )
    return lines


def _paper_table(runs: list[PaperRun]) -> list[str]:
    return _runs_table(
        "paper fig.",
        ((ic, PAPER_FIGURE[ic], s) for ic, _, s in runs),
        lambda s: (
            f"{fmt(s.get('active_positive_work_J'), 4)} | {fmt(s.get('active_tension_time_Ns'), 1)}"
        ),
    )


def _variants_table(runs: list[VariantRun]) -> list[str]:
    return _runs_table(
        "variant",
        ((r.ic, r.variant, r.summary) for r in runs),
        lambda s: (
            f"{sig(s.get('active_positive_work_J'))} | {sig(s.get('active_tension_time_Ns'))}"
        ),
    )


def _experiment(p: Params, robot: Robot, runs: ExperimentRuns) -> list[str]:
    """The paper's gains, the gain search, why, and the sampled muscle model."""
    best = runs.best
    c = p.controller
    rn = robot_numbers(robot)
    n_ok = sum(r["all_sway"] for r in runs.search_rows)
    lines = [
        "# Reproducing the paper's balance experiment",
        "",
        "Paper: *Design and Implementation of Balance Control in a Humanoid Robot*, "
        "Sections 3.3 and 4 (Figs. 3, 10-13). Conventions: shared/SPEC.md. Robot: "
        f"`{robot.path.name}` (sha256 `{robot.sha256[:16]}...`)"
        + (
            ", the default estimate documented in the file itself"
            if _is_default(robot)
            else ", a user's robot file"
        )
        + f": moving mass {rn.moving_mass_kg:.3g} kg, its centre of mass "
        f"{rn.com_height_floor_m:.3f} m above the floor ({rn.com_height_ankle_m:.3f} m above "
        f"the ankle) at the upright posture (MuJoCo). Each run: {p.simulation.duration_s:g} s, "
        "controller at "
        f"{c.rate_hz:g} Hz, muscles evaluated {p.simulation.muscles}ly by MuJoCo "
        f"({p.simulation.integrator}, step {p.simulation.plant_timestep_s * 1e3:g} ms); metrics "
        f"over t >= {p.simulation.transient_fraction:g} x run length. Figures: "
        "`fig03_gain_multiplier.png`, `*/ic_*/trajectory.png`, `*/ankle_torque.png`.",
        "",
        f"## The paper's gains (Kp = diag({c.kp[0]:g}, {c.kp[1]:g}, {c.kp[2]:g}), "
        f"Kd = {c.kd_over_kp:g} Kp)",
        "",
        *_paper_table(runs.paper),
        "",
        "What the paper reports (SPEC 5): the ankle sways about a positive equilibrium, "
        "roughly 0.25 to 1 deg, uniformly for -0.01 and +0.02 rad; +0.01 and -0.02 rad give "
        "taller, asymmetric bumps; high-frequency chatter rides on the curves; the ankle "
        "torque stayed realistic.",
        "",
        "### Claim by claim",
        "",
        *paper_claims(runs.paper),
        "",
    ]
    if runs.best is None:
        lines += [
            "## Gain search",
            "",
            f"No point of the grid ({len(runs.search_rows)} gain sets, `gain_search.csv`) "
            "gives a sustained sway for all four initial conditions on this robot.",
            "",
        ]
    else:
        lines += [
            f"## A gain set that does: {best}",
            "",
            "Found by the grid search of `biobalance.experiments.gain_search` "
            f"({len(runs.search_rows)} gain sets x 4 "
            f"initial conditions; {n_ok} sets sway for all four; every row in "
            "`gain_search.csv`). A set qualifies when all four runs end in `sway` (a sustained "
            "oscillation: `biobalance.analysis.outcome`); among those the cost is the mean "
            "distance of the sway's range to the paper's 0.25-1 deg, ties broken by closeness "
            "to the paper's gains.",
            "",
            _edge_sentence(best, runs.search_rows, runs.grid),
            "",
            *_paper_table(runs.found or []),
            "",
            "### Claim by claim, searched gains",
            "",
            *paper_claims(runs.found or []),
            "",
        ]
    lines += _why(p, robot, runs)
    lines += _sampled(p, robot, runs)
    return lines


def _is_default(robot: Robot) -> bool:
    try:
        return robot.path.resolve() == default_robot_path().resolve()
    except OSError:
        return False


def _edge_sentence(best: Gains, rows: list[dict[str, Any]], grid: dict | None) -> str:
    """Whether the searched set sits on its grid's edge, and how the cost moves towards it."""
    names = ("kp_ankle", "kp_knee", "kd_over_kp")
    axes = grid or {k: sorted({r[k] for r in rows}) for k in names}
    cost = {tuple(r[k] for k in names): r["cost"] for r in rows}
    here = tuple(getattr(best, k) for k in names)
    notes = []
    for k, name in enumerate(names):
        values = sorted(axes[name])
        if len(values) < 2 or here[k] not in (values[0], values[-1]):
            continue
        side = "lowest" if here[k] == values[0] else "highest"
        inner = values[1] if side == "lowest" else values[-2]
        nb = list(here)
        nb[k] = inner
        c_in, c_here = cost.get(tuple(nb), math.inf), cost.get(here, math.inf)
        why = (
            f"the next value inward ({inner:g}) does not sway from all four"
            if not math.isfinite(c_in)
            else f"the next value inward ({inner:g}) costs {c_in:.4f} deg against "
            f"{c_here:.4f} deg here ({100 * (c_in - c_here) / max(c_here, 1e-12):+.1f} %)"
        )
        notes.append(f"{name} = {here[k]:g} is the {side} value of its axis: {why}")
    if not notes:
        return "The searched set lies inside its grid on every axis."
    return (
        "**On the grid's edge**: "
        + "; ".join(notes)
        + ". A better set may lie beyond that edge; the cost's change towards it says how "
        "much is at stake."
    )


def _why(p: Params, robot: Robot, runs: ExperimentRuns) -> list[str]:
    """The mechanism, with this robot's and these parameters' numbers."""
    rn, ln = robot_numbers(robot), loop_numbers(p)
    k_g = rn.gravity_stiffness_ankle_Nm_per_rad
    k_m = ln.passive_stiffness_Nm_per_rad[0] + ln.active_stiffness_Nm_per_rad[0]
    outcomes = {ic: s["outcome"] for ic, _, s in runs.paper}
    failed = [ic for ic, o in outcomes.items() if o in FAILED]
    big = [ic for ic in outcomes if abs(ic) >= 0.02]
    lines = [
        "## Why the paper's gains behave as they do here",
        "",
        f"- Gravity's toppling stiffness at the ankle is m g h = {rn.moving_mass_kg:.3g} x "
        f"{rn.gravity_m_s2:g} x {rn.com_height_ankle_m:.3f} = {k_g:.2f} N m/rad (moving mass "
        "and its centre of mass above the ankle, from MuJoCo), while the muscles' own "
        f"stiffness there is R^2 (K_pass + K_act) = {ln.arm_m[0]:g}^2 x "
        f"{ln.muscle_k_pass_plus_act_N_per_m[0]:.1f} = {k_m:.2f} N m/rad: "
        + (
            "near upright, where G ~ 0, gravity wins and the robot falls away until the "
            "scheduled gain catches it, which is the paper's mechanism for sway."
            if k_g > k_m
            else "the muscles alone hold the robot near upright, where G ~ 0, so the schedule "
            "is not needed to catch it there."
        ),
        f"- At G = 1 the ankle loop is R^2 K_act Kp = {ln.arm_m[0]:g}^2 x "
        f"{ln.muscle_k_act_N_per_m[0]:.1f} x {p.controller.kp[0]:g} = "
        f"{ln.loop_stiffness_Nm_per_rad[0]:.0f} N m/rad, with a derivative gain of "
        f"{p.controller.kd_over_kp:g} s x that, fed through the double pole at "
        f"{p.controller.rho_rad_s:g} rad/s (Eq. 5). With the paper's gains "
        + (
            "no run fell or diverged."
            if not failed
            else "the runs from "
            + ", ".join(f"{ic:+.2f}" for ic in failed)
            + " rad "
            + "/".join(sorted({outcomes[ic] for ic in failed}))
            + (
                ": those that start at +-0.02 rad, where G ~ 1 at once, so the loop's stiffness "
                "acts at its full value from the first sample; the smaller errors (G < 1) stay up."
                if sorted(failed) == sorted(big)
                else "."
            )
        )
        + " The searched set shows which lower gains move the loop away from that.",
        "",
    ]
    return lines


def _sampled(p: Params, robot: Robot, runs: ExperimentRuns) -> list[str]:
    """The muscle model inside the 1 kHz loop: outcome and, from a run with the controller
    off, whether the gains or the muscles' damping is the cause."""
    rn, ln = robot_numbers(robot), loop_numbers(p)
    s, off = runs.sampled, runs.sampled_off
    b_hip = ln.damping_Nm_s_per_rad[2]
    i_eff = rn.hip_effective_inertia_kg_m2
    t_s = ln.sample_period_s
    hold_s = ln.hold_limit_s(i_eff, 2)
    unstable_pred = t_s > hold_s
    lines = [
        "## The muscle model inside the 1 kHz loop",
        "",
        "On the robot the muscle model must run in the controller: the joint torque is computed "
        "from measured angles once per sample and held. Running the simulation that way "
        '(`simulation.muscles = "sampled"`, `sampled_muscles/`) with the paper\'s gains and '
        f"initial ankle {PAPER_ICS_RAD[0]:+.2f} rad gives outcome **{s['outcome']}** at "
        f"t = {s['t_end_s']:.3f} s"
        + (
            f'; with the controller off (`controller.variant = "off"`) it gives '
            f"**{off['outcome']}** at t = {off['t_end_s']:.3f} s."
            if off is not None
            else "."
        ),
        "",
        f"A damping torque held for T = {t_s * 1e3:g} ms over-corrects when T > 2 I / B. At the "
        f"hip B = R^2 (B_pass + B_act) = {ln.arm_m[2]:g}^2 x {ln.muscle_b_N_s_per_m[2]:.1f} = "
        f"{b_hip:.1f} N m s/rad and the effective inertia of the hip in this robot's chain is "
        f"I = 1/(M^-1)_hip = {i_eff:.2e} kg m^2 (MuJoCo's mass matrix at upright): 2 I / B = "
        f"{1e3 * hold_s:.3f} ms, so the held damping is predicted "
        + ("**unstable**" if unstable_pred else "**stable**")
        + f" (critical inertia B T / 2 = {ln.critical_inertia_kg_m2(2):.2e} kg m^2).",
        "",
    ]
    if s["outcome"] in FAILED and off is not None and off["outcome"] in FAILED and unstable_pred:
        verdict = (
            "**The cause is the muscle damping, not the gains**: the sampled loop fails with the "
            "controller off as well, as T > 2 I / B predicts. Dividing Kp and Kd by 100, as the "
            "paper did on the robot, leaves B untouched: one concrete, testable candidate for "
            "the kicking the paper saw on the robot (Section 5)."
        )
    elif s["outcome"] in FAILED and off is not None and off["outcome"] not in FAILED:
        verdict = (
            "**The cause is the gains in the sampled loop, not the muscle damping alone**: with "
            "the controller off the sampled robot stays up."
        )
    elif s["outcome"] in FAILED:
        verdict = (
            "**Cause not settled by these runs**: the sampled loop fails, but the stability "
            "estimate above does not predict it."
        )
    else:
        verdict = (
            "**The sampled loop stays up on this robot**: the 1 kHz sampling is harmless here."
        )
    return [*lines, verdict, ""]


def _matched(runs: list[MatchedRun]) -> list[str]:
    """The energy claim at matched mean lean (docs/model.md)."""
    lines = [
        "### Energy at matched behaviour: the same mean lean",
        "",
        "The fair comparison (docs/model.md, 'The energy claim at matched behaviour'): each "
        "scheduled run beside the constant-gain (G = 1) robot that leans the same, its ankle "
        f"gain chosen among {len(MATCH_ANKLE_KP)} values from {MATCH_ANKLE_KP[0]:g} to "
        f"{MATCH_ANKLE_KP[-1]:g} (batch engine) so that its mean ankle angle over the metric "
        f"window is closest to the scheduled run's; matched when within "
        f"{MATCH_TOLERANCE_DEG:g} deg and both stay up. Numbers: `variants_matched.csv`.",
        "",
        "| initial ankle [rad] | matched | constant Kp (ankle, knee) | scheduled outcome | "
        "constant outcome | mean lean sched. / const. [deg] | tension-time sched. / const. "
        "[N s] | positive work sched. / const. [J] | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    verdicts = []
    for r in runs:
        c = r.constant or {}
        ts, tc = r.scheduled.get("active_tension_time_Ns"), c.get("active_tension_time_Ns")
        if not r.matched or ts is None or tc is None:
            v = "no match"
        else:
            v = "lower with scheduling" if ts < tc else "higher with scheduling"
        verdicts.append(v)
        kp = f"{r.constant_kp[0]:.3g}, {r.constant_kp[1]:g}" if r.constant_kp else "-"
        lines.append(
            f"| {r.ic:+.2f} | {'yes' if r.matched else 'no'} | {kp} | {r.scheduled['outcome']} | "
            f"{c.get('outcome', '-')} | {fmt(r.scheduled.get('ankle_mean_deg'), 3)} / "
            f"{fmt(c.get('ankle_mean_deg'), 3)} | {sig(ts)} / {sig(tc)} | "
            f"{sig(r.scheduled.get('active_positive_work_J'))} / "
            f"{sig(c.get('active_positive_work_J'))} | {v} |"
        )
    n_m = sum(v != "no match" for v in verdicts)
    n_low = sum(v == "lower with scheduling" for v in verdicts)
    overall = (
        "**cannot be judged at matched lean**: no constant-gain robot that stays up leans as "
        "the scheduled one does"
        if n_m == 0
        else f"**{'lower' if n_low == n_m else 'higher' if n_low == 0 else 'mixed'} with "
        f"scheduling** in active tension-time at {n_low} of {n_m} matched initial conditions"
    )
    return [
        *lines,
        "",
        "*Scheduled gains make standing cheaper than constant gains*, at the same mean lean: "
        + overall
        + ". Tension-time is the metric that counts here: a constant-gain robot that stands "
        "still does almost no positive work, so that metric compares a sway with a freeze.",
        "",
    ]


def _pid_table(runs: list[VariantRun]) -> list[str]:
    lines = [
        "| initial ankle [rad] | scheduled outcome | scheduled ankle mean [deg] | pid outcome "
        "| pid ankle mean [deg] | abs(pid mean) / abs(scheduled mean) | moved toward zero |",
        "|---|---|---|---|---|---|---|",
    ]
    for ic, v in by_ic(runs).items():
        s, q = v["scheduled"], v["pid"]
        moved, ratio = pid_offset(s, q)
        lines.append(
            f"| {ic:+.2f} | {s['outcome']} | {fmt(s.get('ankle_mean_deg'))} | {q['outcome']} "
            f"| {fmt(q.get('ankle_mean_deg'))} | {fmt(ratio, 3)} "
            f"| {'cannot be judged' if moved is None else 'yes' if moved else 'no'} |"
        )
    return lines


def _variants(p: Params, best: Gains | None, runs: list[VariantRun]) -> list[str]:
    c = p.controller
    which = "the searched gain set" if best is not None else "the paper's gains (no searched set)"
    return [
        "## Controller variants with the same gains: energy and the integral term",
        "",
        f"All twelve runs use {which}: Kp = diag({c.kp[0]:g}, {c.kp[1]:g}, {c.kp[2]:g}), "
        f"Kd = {c.kd_over_kp:g} Kp. Variants (`controller.variant`): `scheduled` (the "
        "paper's, Eq. 4), `constant` (G = 1), `pid` (scheduled PD plus an unscheduled "
        f"integral term, Ki = diag({c.ki[0]:g}, {c.ki[1]:g}, {c.ki[2]:g}) 1/s, "
        f"|integral| <= {c.integral_limit_rad_s:g} rad s). Effort over the metric window "
        "(`biobalance.analysis.outcome.effort`): active tension-time sum_i int F_act,i dt "
        "and active "
        "positive work sum_i int max(0, F_act,i v_i) dt. Numbers: `variants.csv`; figures: "
        "`variants_effort.png`, `variants_ankle.png`.",
        "",
        *_variants_table(runs),
        "",
        "### Energy: scheduled against constant gains, claim by claim",
        "",
        *energy_claims(runs),
        "",
        "### The integral term and the sway's equilibrium",
        "",
        *_pid_table(runs),
        "",
        pid_claim(runs),
        "",
    ]


def _like_for_like(p: Params, runs: list[VariantRun]) -> list[str]:
    c = p.controller
    return [
        "### Energy, like for like",
        "",
        f"The same comparison with the knee gain lowered to {c.kp[1]:g} (the first of "
        f"{', '.join(f'{k:g}' for k in LIKE_FOR_LIKE_KNEE)} at which both variants stay up at "
        f"all four initial conditions; `reproduce.like_for_like_gains`): Kp = diag("
        f"{c.kp[0]:g}, {c.kp[1]:g}, 0), Kd = {c.kd_over_kp:g} Kp. Numbers: "
        "`variants_like_for_like.csv`.",
        "",
        *_variants_table(runs),
        "",
        *energy_claims(runs),
        "",
    ]


def report(p: Params, robot: Robot, runs: ExperimentRuns) -> str:
    """``report.md``: every run's metrics beside the paper's claims.

    Parameters
    ----------
    p : Params
        The paper's parameters the experiment started from.
    robot : Robot
        The robot file (its name and sha256 are quoted).
    runs : ExperimentRuns
        What was run.

    Returns
    -------
    str
        The Markdown text, ending in a newline.
    """
    text = "\n".join(_experiment(p, robot, runs))
    text += "\n".join(_variants(runs.variant_params, runs.best, runs.variants))
    if runs.fair is not None and runs.fair_params is not None:
        text += "\n" + "\n".join(_like_for_like(runs.fair_params, runs.fair))
    if runs.matched is not None:
        text += "\n" + "\n".join(_matched(runs.matched))
    if runs.on_robot is not None:
        from biobalance.experiments.reproduce.on_robot import on_robot_section

        text += "\n" + "\n".join(on_robot_section(runs.on_robot, p, robot))
    return text
