"""The reports' section "On the robot": the paper's realisation against the one that stands.

``reproduce`` and ``diagnose`` each end with it. Both realisations run in the
actuator twin (through the trial runner, :func:`biobalance.experiments.trials.run_trials`; the
study of docs/realisations.md compares more) with the robot, parameters and hardware the
report itself uses:

- ``"torque"``: the paper's Fig. 5 with the report's own gains (the paper's, unless a
  parameter file says otherwise);
- ``"equilibrium"``: the filtered muscle command sets each spring's rest length, with the
  gains it was tuned with (:func:`equilibrium_gains`).

Every run: contact feet (the report's friction), every imperfection of the twin
(``sim.twin.ServoOptions``), commands at the hardware's serial budget, the robot's sensing where
the hardware file has a potentiometer on every joint (its resolution, :data:`SENSOR_NOISE_DEG`
rms noise, the runner's velocity filter), from the paper's four initial ankle angles, for
:func:`robot_duration` of the report's run length. :func:`run_on_robot` runs them on every core
(:func:`run_row` is what it keeps of each); :func:`write_on_robot` writes ``on_robot.png`` and
``on_robot.csv``; :func:`on_robot_section` writes the Markdown, whose every number is computed
from the runs, the robot (MuJoCo), the parameters and the hardware file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biobalance.analysis.ground import contact_summary
from biobalance.analysis.outcome import summarize
from biobalance.config.params import JOINTS, Params
from biobalance.config.robot import Robot
from biobalance.experiments.paper import PAPER_ICS_RAD
from biobalance.experiments.reproduce.physics import loop_numbers, robot_numbers
from biobalance.experiments.reproduce.runs import FAILED, per_run
from biobalance.hardware.config import (
    REALISATIONS,
    HardwareConfig,
    example_path,
    load_hardware,
    moment_arm,
    servos_on,
)
from biobalance.io.atomic import atomic_write
from biobalance.report.figures import pyplot, save_png
from biobalance.report.format import csv_text, fmt
from biobalance.sim.twin import ServoOptions
from biobalance.trajectory import Trajectory

__all__ = [
    "EQUILIBRIUM_PROFILE",
    "KICK_S",
    "ROBOT_MAX_S",
    "ROBOT_MIN_S",
    "SENSOR_NOISE_DEG",
    "OnRobot",
    "equilibrium_gains",
    "n_robot_runs",
    "on_robot_section",
    "robot_duration",
    "run_on_robot",
    "run_row",
    "write_on_robot",
]

# The twin runs' length is the report's, kept inside [ROBOT_MIN_S, ROBOT_MAX_S]:
# - at least 5 s [estimate]: the torque realisation falls 0.9-3.3 s after release in the twin
#   (docs/realisations.md section 1; the paper's gains on the SSC profile: 0.9-1.5 s), so a
#   shorter report (`reproduce --duration 3`, `diagnose --duration 0.6`) would stop before
#   the fall it is meant to show; and the late-sway window (the second half) then holds
#   about four periods of the springs' 1.5 Hz ankle mode;
# - at most 20 s: the study's length; its 60 s runs changed no number of the verdict
#   (docs/realisations.md section 4), so a 60 s report would pay for nothing.
ROBOT_MIN_S = 5.0
ROBOT_MAX_S = 20.0
# Sensor noise on every angle [deg rms] (the realisations study's setting, docs/realisations.md).
SENSOR_NOISE_DEG = 0.1
# [estimate] The paper's robot kicked as soon as the controller ran (Section 4): feet that
# lift or slip within the first second count as the kick. diagnose uses the same.
KICK_S = 1.0
# The equilibrium realisation's tuned gains when the hardware file's [control] gives none:
# those of the shipped profile (docs/realisations.md section 2), which carries them.
EQUILIBRIUM_PROFILE = "maestro"
# What the section keeps of the feet (analysis.ground.contact_summary's keys).
_CONTACT_KEYS = (
    "feet_lifted",
    "feet_lifted_at_s",
    "feet_lifted_how",
    "feet_slipped",
    "feet_slipped_at_s",
    "friction_ratio_max",
)


def robot_duration(duration_s: float) -> float:
    """The twin runs' length for a report whose runs last ``duration_s``.

    Parameters
    ----------
    duration_s : float
        The report's run length [s].

    Returns
    -------
    float
        ``duration_s`` kept inside [:data:`ROBOT_MIN_S`, :data:`ROBOT_MAX_S`] [s].
    """
    return float(min(max(duration_s, ROBOT_MIN_S), ROBOT_MAX_S))


def n_robot_runs() -> int:
    """Runs of :func:`run_on_robot` (units of a report's progress).

    Returns
    -------
    int
        Two realisations x the paper's four initial angles, and the equilibrium ones again
        with the controller off (SPEC 7).
    """
    return (len(REALISATIONS) + 1) * len(PAPER_ICS_RAD)


def equilibrium_gains(hw: HardwareConfig) -> tuple[list[float], float, str]:
    """The gains the equilibrium realisation was tuned with, and where they were read.

    Parameters
    ----------
    hw : HardwareConfig
        The hardware file: its ``[control]`` ``kp`` and ``kd_over_kp`` where it gives them
        for the equilibrium realisation.

    Returns
    -------
    kp : list of float
        Kp diagonal (ankle, knee, hip) [rad of command per rad].
    kd_over_kp : float
        Kd / Kp [s].
    source : str
        ``"the hardware file's [control]"`` or ``"the shipped <profile>.toml's [control]"``.
    """
    ctl = hw.control
    if ctl.realisation == "equilibrium" and ctl.kp is not None and ctl.kd_over_kp is not None:
        return [float(k) for k in ctl.kp], float(ctl.kd_over_kp), "the hardware file's [control]"
    shipped = load_hardware(example_path(EQUILIBRIUM_PROFILE)).control
    # tests/hardware/test_realisation.py checks
    if shipped.kp is None or shipped.kd_over_kp is None:
        raise RuntimeError(f"the shipped {EQUILIBRIUM_PROFILE}.toml has no [control] gains")
    source = f"the shipped {EQUILIBRIUM_PROFILE}.toml's [control]"
    return [float(k) for k in shipped.kp], float(shipped.kd_over_kp), source


@dataclass(frozen=True)
class OnRobot:
    """The runs of the section and what they ran with.

    Attributes
    ----------
    hardware_name : str
        The hardware file's name, for the prose.
    hardware : HardwareConfig
        The hardware file (the pipeline's belief and the twin's robot).
    duration_s : float
        Every run's length [s].
    sensing : bool
        The robot's sensing was modelled (a potentiometer on every joint).
    noise_deg : float
        Sensor noise [deg rms].
    friction : float
        The feet's friction coefficient.
    gains : dict
        Per realisation: ``(Kp diagonal, Kd/Kp [s])``.
    equilibrium_source : str
        Where the equilibrium gains were read (:func:`equilibrium_gains`).
    rows : list of dict
        :func:`run_row` of each run (its trace ``t_s`` [s], ``ankle_deg`` [deg] too) with its
        ``realisation``, ``q0`` [rad], ``duration_s`` [s], ``kp_used`` and
        ``kd_over_kp_used`` [s]; torque first, each in :data:`PAPER_ICS_RAD` order.
    off_rows : list of dict
        The equilibrium runs again with the controller off (the same hardware, initial angle
        and noise seed; SPEC 7), the same keys, in :data:`PAPER_ICS_RAD` order.
    """

    hardware_name: str
    hardware: HardwareConfig
    duration_s: float
    sensing: bool
    noise_deg: float
    friction: float
    gains: dict[str, tuple[list[float], float]]
    equilibrium_source: str
    rows: list[dict[str, Any]]
    off_rows: list[dict[str, Any]] = field(default_factory=list)

    def of(self, realisation: str) -> list[dict[str, Any]]:
        """The runs of one realisation, in :data:`PAPER_ICS_RAD` order.

        Parameters
        ----------
        realisation : {"torque", "equilibrium"}
            Which.

        Returns
        -------
        list of dict
            Its rows.
        """
        return [r for r in self.rows if r["realisation"] == realisation]


def run_row(k: int, traj: Trajectory, p: Params) -> dict[str, Any]:
    """What the section keeps of one run (a :func:`~biobalance.experiments.trials.run_trials`
    output).

    Parameters
    ----------
    k : int
        The run's index.
    traj : Trajectory
        The run (true angles where it sensed through the pots).
    p : Params
        Its parameters (the feet's friction).

    Returns
    -------
    dict
        ``command_rate_hz``, ``outcome``, ``t_end_s`` [s]; the ankle's ``ankle_min_deg``,
        ``ankle_max_deg``, ``ankle_mean_late_deg`` and ``ankle_rms_late_deg`` (about its
        mean over the second half) [deg]; what the feet did
        (:func:`~biobalance.analysis.ground.contact_summary`'s ``feet_*`` and
        ``friction_ratio_max``); ``pulse_range_us`` (None without pulse columns) and the
        trace ``t_s`` [s], ``ankle_deg`` [deg].
    """
    s = summarize(traj, p)
    g = contact_summary(traj, p.plant.friction)
    ankle = np.degrees(traj.true_state()[0][:, 0])
    late = ankle[len(ankle) // 2 :]
    pulses = [traj.columns.index(c) for c in traj.columns if c.startswith("pulse_")]
    return {
        "command_rate_hz": traj.meta.get("command_rate_hz"),
        "outcome": s["outcome"],
        "t_end_s": s["t_end_s"],
        "ankle_min_deg": float(ankle.min()),
        "ankle_max_deg": float(ankle.max()),
        "ankle_mean_late_deg": s.get("ankle_mean_deg"),
        "ankle_rms_late_deg": float(np.sqrt(np.mean((late - late.mean()) ** 2))),
        **{k: g[k] for k in _CONTACT_KEYS},
        "pulse_range_us": float(np.ptp(traj.log[:, pulses])) if pulses else None,
        "t_s": traj.t.copy(),
        "ankle_deg": ankle,
    }


def run_on_robot(
    p: Params,
    robot: Robot,
    hw: HardwareConfig,
    hardware_name: str,
    duration_s: float,
    progress: Callable[[], None] | None = None,
) -> OnRobot:
    """Both realisations from the paper's four initial angles in the twin with contact.

    Parameters
    ----------
    p : Params
        The report's parameters: the torque realisation's gains (``controller.kp``,
        ``kd_over_kp``), the feet's friction, everything else.
    robot : Robot
        The report's robot file.
    hw : HardwareConfig
        The hardware; each run passes its realisation explicitly, whatever the file's default.
    hardware_name : str
        Its name in the prose.
    duration_s : float
        Every run's length [s] (:func:`robot_duration` of the report's).
    progress : callable, optional
        Called once per finished run.

    Returns
    -------
    OnRobot
        The runs and what they ran with.
    """
    from biobalance.experiments.trials import Trial, default_threads, run_trials
    from biobalance.hardware.config import with_realisation

    eq_kp, eq_kdr, source = equilibrium_gains(hw)
    gains = {
        "torque": ([float(k) for k in p.controller.kp], float(p.controller.kd_over_kp)),
        "equilibrium": (eq_kp, eq_kdr),
    }
    # a potentiometer on every joint: the twin can read the angles as the robot does
    sensing = {pot.joint for pot in hw.potentiometers} >= set(JOINTS)
    runs = [(real, ic) for real in REALISATIONS for ic in PAPER_ICS_RAD]
    trials = [
        Trial(
            {
                "controller.kp": gains[real][0],
                "controller.kd_over_kp": gains[real][1],
                "initial.q_rad": [ic, 0.0, 0.0],
                "plant.feet": "contact",
                "plant.friction": p.plant.friction,
                "simulation.duration_s": duration_s,
                "disturbances.sensor_noise_deg": [SENSOR_NOISE_DEG] * 3,
                "disturbances.sensor_bias_deg": [0.0, 0.0, 0.0],
                "disturbances.noise_seed": 0,
                "disturbances.pushes": [],
            },
            # each run's realisation explicitly; with_realisation drops a file's [control]
            # gains tuned for the other one (the run's gains are its updates')
            hardware=with_realisation(hw, real),
            sensing=sensing,
        )
        for real, ic in runs
    ]
    # SPEC 7: the equilibrium runs again with the controller off (same draw and noise seed)
    off = [
        dataclasses.replace(t, updates={**t.updates, "controller.variant": "off"})
        for (real, _), t in zip(runs, trials, strict=True)
        if real == "equilibrium"
    ]
    # the twin's compiled loop releases the GIL: the runs share the cores on threads
    results = run_trials(
        p, robot, [*trials, *off], run_row, progress=per_run(progress), threads=default_threads()
    )
    results, off_results = results[: len(trials)], results[len(trials) :]
    rows = [
        {
            "realisation": real,
            "q0": ic,
            "duration_s": duration_s,
            "kp_used": gains[real][0],
            "kd_over_kp_used": gains[real][1],
            **r,
        }
        for (real, ic), r in zip(runs, results, strict=True)
    ]
    return OnRobot(
        hardware_name,
        hw,
        duration_s,
        sensing,
        SENSOR_NOISE_DEG,
        p.plant.friction,
        gains,
        source,
        rows,
        [
            {"realisation": "equilibrium", "controller": "off", "q0": ic, **r}
            for ic, r in zip(PAPER_ICS_RAD, off_results, strict=True)
        ],
    )


# --- per-run facts ----------------------------------------------------------------------------


def _stood(r: dict) -> bool:
    return r["outcome"] not in FAILED


def _feet_down(r: dict) -> bool:
    """No heel or toe rose more than 1 mm and the feet did not slide more than 1 mm."""
    return not r["feet_lifted"] and not r["feet_slipped"]


def _up(r: dict) -> bool:
    """Stood with the feet down."""
    return _stood(r) and _feet_down(r)


def _kick_at(r: dict) -> float | None:
    """When the feet first lifted or slipped [s], None if never."""
    times = [t for t in (r["feet_lifted_at_s"], r["feet_slipped_at_s"]) if t is not None]
    return min(times) if times else None


def _kicked(r: dict) -> bool:
    t = _kick_at(r)
    return t is not None and t < KICK_S


def _rms(r: dict) -> float | None:
    """Late rms sway [deg], only for a run that stayed up (a fall's is not a sway)."""
    return r["ankle_rms_late_deg"] if _stood(r) else None


def _range(vals: list[float], digits: int = 2, unit: str = "") -> str:
    """``a-b`` (or ``a`` when equal) of ``vals``; ``-`` for none."""
    vals = [v for v in vals if v is not None]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    tail = f" {unit}" if unit else ""
    if f"{lo:.{digits}f}" == f"{hi:.{digits}f}":
        return f"{lo:.{digits}f}{tail}"
    return f"{lo:.{digits}f}-{hi:.{digits}f}{tail}"


# --- files ------------------------------------------------------------------------------------

_CSV_COLUMNS = (
    "realisation",
    "q0",
    "kp_used",
    "kd_over_kp_used",
    "duration_s",
    "command_rate_hz",
    "outcome",
    "t_end_s",
    "feet_lifted",
    "feet_lifted_at_s",
    "feet_lifted_how",
    "feet_slipped",
    "feet_slipped_at_s",
    "ankle_min_deg",
    "ankle_max_deg",
    "ankle_mean_late_deg",
    "ankle_rms_late_deg",
    "friction_ratio_max",
    "pulse_range_us",
)


def write_on_robot(runs: OnRobot, out: Path) -> None:
    """``out/on_robot.csv`` (one row per run) and ``out/on_robot.png`` (ankle angle vs time).

    Parameters
    ----------
    runs : OnRobot
        :func:`run_on_robot`'s result.
    out : Path
        The report's folder.
    """
    table = [{k: r.get(k) for k in _CSV_COLUMNS} for r in runs.rows]
    atomic_write(out / "on_robot.csv", csv_text(table, _CSV_COLUMNS))
    fig, axes = pyplot().subplots(2, 1, figsize=(9, 6.5), sharex=True)
    rate = runs.rows[0]["command_rate_hz"]
    for ax, real in zip(axes, REALISATIONS, strict=True):
        for r in runs.of(real):
            t, a = np.asarray(r["t_s"]), np.asarray(r["ankle_deg"])
            (line,) = ax.plot(t, a, lw=0.8, label=f"{r['q0']:+.2f} rad: {r['outcome']}")
            kick = _kick_at(r)
            if kick is not None:  # where the feet first lifted or slipped
                k = min(int(np.searchsorted(t, kick)), len(t) - 1)
                ax.plot(t[k], a[k], "x", color=line.get_color(), ms=9, mew=2)
            if not _stood(r):
                ax.plot(t[-1], a[-1], "v", color=line.get_color(), ms=8)
        ax.set_ylabel("ankle [deg]")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.legend(fontsize=7, ncols=2, loc="best")
        ax.set_title(
            f"{real} realisation: {_gains_text(runs.gains[real])}; feet down in "
            f"{sum(_feet_down(r) for r in runs.of(real))}/{len(runs.of(real))}",
            fontsize=9,
        )
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(
        f"On the robot: actuator twin ({runs.hardware_name}, commands at {rate:.4g} Hz), "
        "contact feet\nx: feet first lifted or slipped; v: fell",
        fontsize=10,
    )
    save_png(fig, out / "on_robot.png", dpi=110)


# --- the section --------------------------------------------------------------------------------


def _table(runs: OnRobot) -> list[str]:
    lines = [
        "| realisation | initial ankle [rad] | stands | feet down | feet lifted/slipped at [s] "
        "| ankle range [deg] | late rms sway [deg] | fall time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs.rows:
        lines.append(
            f"| {r['realisation']} | {r['q0']:+.2f} | {fmt(_stood(r), yes_no=True)} | "
            f"{fmt(_feet_down(r), yes_no=True)} | {fmt(_kick_at(r), 3)} | "
            f"{r['ankle_min_deg']:+.2f}..{r['ankle_max_deg']:+.2f} | {fmt(_rms(r), 2)} | "
            f"{fmt(None if _stood(r) else r['t_end_s'], 3)} |"
        )
    return lines


def _spring_stiffness(hw: HardwareConfig, joint: str) -> tuple[float, int, float]:
    """(k_j, servos on both sides, arm a_j): k_j = (n_pos + n_neg) a_j^2 k_stiff [N m/rad],
    the joint stiffness of its pretensioned wires while both sides stay in the stiff spring
    (docs/servo-pipeline.md, "The equilibrium realisation")."""
    n = len(servos_on(hw, joint, "pos")) + len(servos_on(hw, joint, "neg"))
    a = moment_arm(hw, joint)
    return n * a**2 * hw.spring.stiff_N_per_m, n, a


def _controller_off_lines(runs: OnRobot, robot: Robot, eq: list[dict[str, Any]]) -> list[str]:
    """The stiffness budget and the equilibrium runs with the controller off (SPEC 7)."""
    from biobalance.hardware.stiffness import budget_lines, stiffness_budget

    if not runs.off_rows:
        return []
    n = len(runs.off_rows)
    up_off = [r for r in runs.off_rows if _up(r)]
    fell_off = [r for r in runs.off_rows if not _stood(r)]
    pairs = list(zip(eq, runs.off_rows, strict=True))
    both = sum(_up(a) and _up(b) for a, b in pairs)
    balanced = sum(_up(a) and not _up(b) for a, b in pairs)
    off_text = f"stood with the feet down in {len(up_off)}/{n}" + (
        f" and fell in {len(fell_off)}/{n}, at t = "
        f"{_range([r['t_end_s'] for r in fell_off], 3, 's')}"
        if fell_off
        else ""
    )
    if both and both >= balanced:
        meaning = (
            f"{both}/{n} of the equilibrium realisation's stands are *held by the springs* "
            "(they stand with the controller off too): they do not show that the controller "
            "balances this robot"
        )
    elif balanced:
        meaning = (
            f"{balanced}/{n} of the equilibrium realisation's stands are *balanced by the "
            "controller* (they fall with it off)"
            + (f", {both}/{n} held by the springs" if both else "")
        )
    else:
        meaning = "no run of the equilibrium realisation both stands and is labelled"
    budget = stiffness_budget(runs.hardware, robot, "equilibrium")
    return [
        "**Balanced by the controller, or held by the springs.** The same equilibrium runs "
        f"with the controller off (same hardware, initial angles and noise seed) {off_text}: "
        f"{meaning}. The stiffness budget of {runs.hardware_name} on this robot "
        "(`biobalance pipeline --hardware FILE`; SPEC 7):",
        "",
        *budget_lines(budget.as_dict()),
        "",
    ]


def _gains_text(gains: tuple[list[float], float]) -> str:
    kp, kdr = gains
    return f"Kp = diag({', '.join(f'{k:g}' for k in kp)}), Kd = {kdr:g} Kp"


def on_robot_section(runs: OnRobot, p: Params, robot: Robot) -> list[str]:
    """The Markdown of the section, every number from the runs, robot, parameters, hardware.

    Parameters
    ----------
    runs : OnRobot
        :func:`run_on_robot`'s result.
    p : Params
        The report's parameters (the muscle model's damping and stiffness at the hip).
    robot : Robot
        The report's robot (gravity's toppling stiffness, the hip's effective inertia).

    Returns
    -------
    list of str
        Lines, the last one blank.
    """
    rn, ln = robot_numbers(robot), loop_numbers(p)
    hw = runs.hardware
    n = len(PAPER_ICS_RAD)
    tq, eq = runs.of("torque"), runs.of("equilibrium")
    rate = float(tq[0]["command_rate_hz"])
    t_h = 1.0 / rate  # the command interval [s]
    frame = 1.0 / hw.servo_model.update_rate_hz  # the servos' update frame [s]
    # The sample-and-hold limit of the hip's muscle damping (docs/model.md): a damping torque
    # held for T over-corrects when T > 2 I / B.
    b_hip, i_hip = ln.damping_Nm_s_per_rad[2], rn.hip_effective_inertia_kg_m2
    hold_limit = ln.hold_limit_s(i_hip, 2)
    # The hip stiffness the torque realisation computes from sampled angles: the muscles' own
    # plus the neural loop's at G = 1, on the same inertia.
    k_hip = float(
        ln.passive_stiffness_Nm_per_rad[2]
        + ln.active_stiffness_Nm_per_rad[2]
        + ln.loop_stiffness_Nm_per_rad[2]
    )
    period_hip = 2.0 * math.pi * math.sqrt(i_hip / k_hip) if k_hip > 0 else math.inf
    k_ankle, n_ankle, a_ankle = _spring_stiffness(hw, "ankle")
    k_g = rn.gravity_stiffness_ankle_Nm_per_rad
    pre = hw.control.pretension_m
    stiff_zone_deg = math.degrees(pre / a_ankle) if a_ankle > 0 else math.inf

    tq_fell = [r for r in tq if not _stood(r)]
    tq_kick = [r for r in tq if _kicked(r)]
    tq_lift = [r for r in tq if not _feet_down(r)]
    eq_up = [r for r in eq if _stood(r)]
    eq_down = [r for r in eq_up if _feet_down(r)]
    estimate = (
        "Kalman filter of the pots"
        if hw.control.velocity_estimate == "kalman"
        else f"{hw.control.velocity_filter_s * 1e3:g} ms velocity filter"
    )
    sensing = (
        f"the robot's sensing (each potentiometer's resolution from {runs.hardware_name}, "
        f"{runs.noise_deg:g} deg rms noise, the runner's {estimate})"
        if runs.sensing
        else f"ideal angles plus {runs.noise_deg:g} deg rms noise ({runs.hardware_name} has no "
        "potentiometer on every joint, so its sensing is not modelled)"
    )
    lines = [
        "## On the robot",
        "",
        "The paper's realisation of the controller against the one that stands, in the actuator "
        f"twin (the study of docs/realisations.md) with {runs.hardware_name}: "
        "contact feet (friction "
        f"{runs.friction:g}), all {len(ServoOptions.names())} imperfections of the twin "
        f"({', '.join(ServoOptions.names())}), commands at the serial "
        f"budget ({rate:.4g} Hz, every {t_h * 1e3:.3g} ms; servo frame {frame * 1e3:.3g} ms), "
        f"{sensing}, from the paper's four initial ankle angles, {runs.duration_s:g} s each "
        f"(this report's run length kept within {ROBOT_MIN_S:g}-{ROBOT_MAX_S:g} s). "
        "Torque: the paper's Fig. 5 with this report's gains, "
        f"{_gains_text(runs.gains['torque'])}. "
        "Equilibrium: each servo sets the rest length of its spring from the filtered muscle "
        f"command, {_gains_text(runs.gains['equilibrium'])} (from {runs.equilibrium_source}), "
        f"pretension {pre * 1e3:g} mm. Stands: did not fall; feet down: no heel or toe rose and "
        "the feet did not slide more than 1 mm; late rms: the ankle about its mean over the "
        "second half. Figure: `on_robot.png`; numbers: `on_robot.csv`.",
        "",
        *_table(runs),
        "",
    ]
    # Why the paper's robot kicked.
    kick_text = (
        f"the feet lifted or slipped in {len(tq_lift)}/{n} runs, within the first {KICK_S:g} s "
        f"in {len(tq_kick)}/{n} (first at {_range([_kick_at(r) for r in tq_lift], 3, 's')})"
        if tq_lift
        else "the feet stayed down"
    )
    fell_text = (
        f"fell in {len(tq_fell)}/{n} runs, at t = {_range([r['t_end_s'] for r in tq_fell], 3, 's')}"
        if tq_fell
        else f"stood in all {n} runs"
    )
    over = t_h / hold_limit
    lines += [
        f"**Why the paper's robot kicked.** With the torque realisation the twin {fell_text}; "
        f"{kick_text}. It computes the muscles' torque from sampled angles and holds it for a "
        f"command interval T_h = {t_h * 1e3:.3g} ms. At the hip the muscle damping it computes, "
        f"B = R^2 (B_pass + B_act) = {b_hip:.3g} N m s/rad, on the hip's effective inertia "
        f"I = {i_hip:.3g} kg m^2 (MuJoCo, this robot), is stable held only for less than "
        f"2 I / B = {hold_limit * 1e3:.3g} ms: T_h is {over:.3g}x that sample-and-hold limit"
        + (
            ", so the held damping over-corrects"
            if over > 1.0
            else ", inside it, so the held damping alone does not over-correct"
        )
        + f". The hip stiffness it computes, {k_hip:.3g} N m/rad on that inertia, is a mode of "
        f"period {period_hip * 1e3:.3g} ms, which the commands sample "
        f"{period_hip / t_h:.2g} times per period.",
        "",
    ]
    # What makes it stand.
    eq_text = f"stood in {len(eq_up)}/{n} runs, {len(eq_down)}/{n} with the feet down" + (
        f", the ankle within {min(r['ankle_min_deg'] for r in eq_up):+.2f}.."
        f"{max(r['ankle_max_deg'] for r in eq_up):+.2f} deg and a late rms sway of "
        f"{_range([r['ankle_rms_late_deg'] for r in eq_up], 2, 'deg')}"
        if eq_up
        else ""
    )
    lines += [
        f"**What makes it stand.** With the equilibrium realisation the twin {eq_text}. Nothing "
        "stiff is computed from sampled angles: the servos only set the springs' rest length, "
        "and the pretensioned springs react to the joint angle continuously. At the ankle "
        f"they give k = (n_pos + n_neg) a^2 k_stiff = {n_ankle} x {a_ankle:.4g}^2 x "
        f"{hw.spring.stiff_N_per_m:g} = {k_ankle:.3g} N m/rad, "
        f"{k_ankle / k_g:.3g}x gravity's toppling stiffness m g h = {k_g:.3g} N m/rad, "
        + (
            "so the springs alone hold the robot up and the controller only adds a little "
            "damping through the lagged servo path"
            if k_ankle > k_g
            else "so the springs alone cannot hold the robot up; the controller must add the rest "
            "through the lagged servo path"
        )
        + f"; both sides stay in the stiff spring while the ankle is within "
        f"+-{stiff_zone_deg:.3g} deg of the command (the {pre * 1e3:g} mm pretension).",
        "",
    ]
    lines += _controller_off_lines(runs, robot, eq)
    tq_ok = [r for r in tq if _up(r)]
    if not tq_ok and len(eq_down) == n:
        verdict = (
            f"**Verdict: the paper's torque realisation is what kicked (feet down and standing "
            f"in 0/{n}); the equilibrium realisation stands with the feet down from all {n} "
            f"angles in the twin of {runs.hardware_name}.**"
        )
    elif len(tq_ok) == n and len(eq_down) == n:
        verdict = (
            f"**Verdict: both realisations stand with the feet down from all {n} angles here**: "
            "the twin does not reproduce the paper's kick with this robot and hardware."
        )
    elif not tq_ok and not eq_down:
        verdict = (
            f"**Verdict: neither realisation stands with the feet down here** (torque 0/{n}, "
            f"equilibrium 0/{n}): this robot or hardware needs another change "
            "(docs/realisations.md)."
        )
    else:
        verdict = (
            f"**Verdict: mixed**: standing with the feet down in {len(tq_ok)}/{n} runs with the "
            f"torque realisation and {len(eq_down)}/{n} with the equilibrium one."
        )
    if runs.off_rows:
        held = sum(_up(r) for r in runs.off_rows)
        if held == n:
            verdict += (
                f" With the controller off all {n} runs stand as well: on this hardware the "
                "springs hold the robot up (held by the springs), not the controller."
            )
        elif held:
            verdict += (
                f" With the controller off {held}/{n} of the runs stand as well (held by the "
                f"springs) and {n - held}/{n} do not."
            )
        else:
            verdict += (
                f" With the controller off all {n} fall: standing is the controller's work "
                "(balanced by the controller)."
            )
    return [*lines, verdict, ""]
