"""``biobalance pipeline``: show every stage of one realisation's chain for one command.

    biobalance pipeline --hardware FILE --torque ANKLE,KNEE,HIP [--json]
    biobalance pipeline --hardware FILE --command ANKLE,KNEE,HIP [--json]
    biobalance pipeline --hardware FILE --muscle-command S1,...,S6 [--json]
    biobalance pipeline --hardware FILE [--realisation torque|equilibrium] [--robot FILE]

The torque realisation (the paper's Fig. 5) takes a joint torque [N m] and prints a table
(grouped by joint) of every servo's role, forces, contraction, angles, pulse and protocol
value. The equilibrium realisation (docs/servo-pipeline.md, "The equilibrium realisation") takes the
filtered command in joint space, u_f [rad] (``--command``; s_f = R u_f), or the filtered muscle
command s_f [m] itself (``--muscle-command``, the six muscles in SPEC 2 order), and prints each
servo's command, wound contraction, angles, pulse, protocol value and its wire's tension at
upright, with the joint torques the springs give there. The chain is the one ``--realisation``
names, else the one the input belongs to, else (no input: the rest command, all zeros) the
hardware file's ``[control] realisation``. Below the table, the stiffness budget of that
realisation on the robot file (``--robot``, else the default robot; SPEC 7,
:mod:`biobalance.hardware.stiffness`): per joint the springs' passive stiffness at rest,
gravity's toppling stiffness m g h and their ratio, and whether the springs hold the robot up
alone. ``--json`` prints the same on stdout as JSON (the budget as ``stiffness_budget``). Bad
input (an unreadable or invalid hardware file, a command that is not finite numbers, an input
of the other realisation) raises InputError, which the main CLI prints as one line
``error: ...`` with exit code 2.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich import box
from rich.console import Console
from rich.table import Table

from biobalance.cli.options import HardwareOpt, ParamsOpt, RealisationOpt, RobotOpt, numbers
from biobalance.config.errors import InputError

__all__ = ["register"]

JOINT_ORDER = ("ankle", "knee", "hip")
TABLE_WIDTH = 160  # characters the table needs without truncating a cell


def parse_torque(text: str) -> list[float]:
    """'ANKLE,KNEE,HIP' [N m] -> three finite floats; InputError otherwise."""
    return _parse_numbers(text, "--torque", 3, "ANKLE,KNEE,HIP [N m]")


def _parse_numbers(text: str, option: str, n: int, shape: str) -> list[float]:
    """``n`` comma-separated finite floats; InputError naming ``option`` otherwise."""
    try:
        return numbers(text, option, n)
    except InputError:
        words = {3: "three", 6: "six"}.get(n, str(n))
        raise InputError(
            f"{option}: expected {words} finite numbers {shape}, got '{text}'"
        ) from None


def choose_realisation(
    file_realisation: str,
    realisation: str | None,
    torque: str | None,
    command: str | None,
    muscle_command: str | None,
) -> str:
    """Which chain to show: ``--realisation``, else the input's, else the hardware file's.

    Parameters
    ----------
    file_realisation : str
        The hardware file's ``[control] realisation``.
    realisation : str or None
        ``--realisation``.
    torque, command, muscle_command : str or None
        The inputs given (at most one).

    Returns
    -------
    str
        ``"torque"`` or ``"equilibrium"``.

    Raises
    ------
    InputError
        For more than one input, an unknown realisation, or an input of the other one.
    """
    from biobalance.hardware.pipeline import check_realisation

    inputs = {"--torque": torque, "--command": command, "--muscle-command": muscle_command}
    given = [name for name, v in inputs.items() if v is not None]
    if len(given) > 1:
        raise InputError(f"{' and '.join(given)}: give one input (the chain takes one command)")
    of_input = {"--torque": "torque", "--command": "equilibrium", "--muscle-command": "equilibrium"}
    if realisation is not None:
        check_realisation(realisation, "--realisation")
        if given and of_input[given[0]] != realisation:
            takes = "--torque" if realisation == "torque" else "--command or --muscle-command"
            raise InputError(
                f"{given[0]}: not an input of the {realisation} realisation (it takes {takes})"
            )
        return realisation
    if given:
        return of_input[given[0]]
    return file_realisation


def _by_joint(values: Any) -> dict[str, float]:
    """Three numbers (ankle, knee, hip) keyed by joint, as JSON floats."""
    return dict(zip(JOINT_ORDER, (float(v) for v in values), strict=True))


def pipeline_report(hardware: Path, torque: list[float]) -> dict[str, Any]:
    """The JSON document ``--json`` prints."""
    from biobalance.hardware.config import load_hardware
    from biobalance.hardware.pipeline import torque_to_servos

    cfg = load_hardware(hardware)
    result = torque_to_servos(cfg, torque)
    return {
        "hardware": str(hardware),
        "realisation": "torque",
        "torque_N_m": _by_joint(result.tau_N_m),
        "slack_force_N": result.slack_force_N,
        "spring": cfg.spring.model_dump(),
        "servos": result.rows(),
    }


def equilibrium_report(
    hardware: Path,
    moment_arms_m: Any,
    command_rad: list[float] | None = None,
    stretch_filt_m: list[float] | None = None,
) -> dict[str, Any]:
    """The JSON document of the equilibrium chain (docs/servo-pipeline.md, "The equilibrium
    realisation"): every stage per servo for one filtered command.

    Parameters
    ----------
    hardware : Path
        The hardware file (its ``[control] pretension_m``).
    moment_arms_m : array_like, shape (6, 3)
        The muscle model's R [m] that s_f is made with.
    command_rad : list of float, optional
        u_f in joint space (ankle, knee, hip) [rad]; s_f = R u_f.
    stretch_filt_m : list of float, optional
        s_f [m], the six muscles in SPEC 2 order (used when ``command_rad`` is None; both
        None: zeros, the rest command).

    Returns
    -------
    dict
        ``hardware``, ``realisation``, ``command_rad`` (or None), ``stretch_filt_m`` by muscle,
        ``pretension_m``, ``spring``, ``joint_stiffness_N_m_per_rad`` (2 n a^2 k_stiff, both
        sides in the stiff spring), ``torque_at_upright_N_m`` (the springs' joint torques at
        q = 0), ``servos`` (one dict per servo: ``command_rad`` u_f,i, ``contraction_m``,
        ``taut_angle_deg``, ``horn_angle_deg``, ``servo_angle_deg``, ``pulse_unclamped_us``,
        ``pulse_us``, ``clamped``, ``protocol_address``, ``protocol_value``, ``tension_N``
        at q = 0, ...).
    """
    import numpy as np

    from biobalance.config.params import MUSCLES
    from biobalance.hardware import pipeline as pl
    from biobalance.hardware.config import load_hardware, moment_arm, servos_on
    from biobalance.hardware.pipeline.pulses import contraction_stages

    cfg = load_hardware(hardware)
    r_m = np.asarray(moment_arms_m, dtype=float)
    if command_rad is not None:
        s_f = r_m @ np.asarray(command_rad, dtype=float)
    else:
        s_f = np.asarray(stretch_filt_m if stretch_filt_m is not None else [0.0] * 6, dtype=float)
    pre = cfg.control.pretension_m
    a = pl.ServoArrays.of(cfg)
    arm = np.abs(r_m[a.muscle_index, a.joint_index])
    u_i = np.divide(s_f[a.muscle_index], arm, out=np.zeros(arm.shape), where=arm > 0)
    c = pl.equilibrium_contraction(cfg, s_f, r_m, pre)
    # stages 6-8 of each winding, as the pulse stages compute them: horn, shaft, raw pulse
    horn, shaft, raw = np.array(
        [contraction_stages(a.pipeline_table, i, c[i])[:3] for i in range(c.size)]
    ).T
    pulse = pl.equilibrium_pulses(cfg, s_f, r_m, pre)  # the call the twin and the robot make
    tension = np.array(
        [
            float(pl.spring_tension(cfg, s, pl.pulse_to_servo_angle(s, x), 0.0))
            for s, x in zip(cfg.servos, pulse, strict=True)
        ]
    )
    tau = pl.joint_torques(cfg, tension)
    boards = [cfg.board(s.board) for s in cfg.servos]
    rows = [
        {
            "name": s.name,
            "joint": s.joint,
            "side": s.side,
            "leg": s.leg,
            "board": s.board,
            "channel": s.channel,
            "moment_arm_m": float(a.moment_arm_m[i]),
            "command_rad": float(u_i[i]),
            "contraction_m": float(c[i]),
            "taut_angle_deg": float(a.taut_angle_deg[i]),
            "horn_angle_deg": float(horn[i]),
            "servo_angle_deg": float(shaft[i]),
            "pulse_unclamped_us": float(raw[i]),
            "pulse_us": float(pulse[i]),
            "clamped": bool(pulse[i] != raw[i]),
            "protocol_address": int(pl.protocol_address(boards[i], s.channel)),
            "protocol_value": int(pl.protocol_value(boards[i], float(pulse[i]))),
            "tension_N": float(tension[i]),
        }
        for i, s in enumerate(cfg.servos)
    ]
    stiffness = {
        j: (len(servos_on(cfg, j, "pos")) + len(servos_on(cfg, j, "neg")))
        * moment_arm(cfg, j) ** 2
        * cfg.spring.stiff_N_per_m
        for j in JOINT_ORDER
    }
    return {
        "hardware": str(hardware),
        "realisation": "equilibrium",
        "command_rad": _by_joint(command_rad) if command_rad is not None else None,
        "stretch_filt_m": dict(zip(MUSCLES, (float(x) for x in s_f), strict=True)),
        "pretension_m": pre,
        "spring": cfg.spring.model_dump(),
        "joint_stiffness_N_m_per_rad": stiffness,
        "torque_at_upright_N_m": _by_joint(tau),
        "servos": rows,
    }


Column = tuple[str, str, Callable[[dict[str, Any]], str]]  # heading, justify, cell of a row
# The servo's own columns, before a chain's (after its name and side), and its stages after it
_STAGES: list[Column] = [
    ("contr.\nmm", "right", lambda r: f"{1e3 * r['contraction_m']:.4f}"),
    ("horn\ndeg", "right", lambda r: f"{r['horn_angle_deg']:.3f}"),
    ("servo\ndeg", "right", lambda r: f"{r['servo_angle_deg']:.3f}"),
    ("pulse\nus", "right", lambda r: f"{r['pulse_us']:.2f}"),
    ("clamp", "left", lambda r: "yes" if r["clamped"] else ""),
]
_WIRE: list[Column] = [
    ("board:ch", "left", lambda r: f"{r['board']}:{r['channel']}"),
    ("address", "right", lambda r: str(r["protocol_address"])),
    ("value", "right", lambda r: str(r["protocol_value"])),
]
_ARM: Column = ("arm\nmm", "right", lambda r: f"{1e3 * r['moment_arm_m']:.2f}")


def _servo_table(
    title: str, rows: list[dict[str, Any]], before: list[Column], after: list[Column]
) -> Table:
    """A table of the servos grouped by joint, a section per joint and the joint named once:
    joint, servo, side, the chain's columns ``before`` the stages (contraction, horn and servo
    angle, pulse, clamp), those ``after`` them, then the protocol (board:channel, address,
    value)."""
    columns: list[Column] = [
        ("servo", "left", lambda r: r["name"]),
        ("side", "left", lambda r: r["side"]),
        *before,
        *_STAGES,
        *after,
        *_WIRE,
    ]
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    for name, justify, _ in [("joint", "left", None), *columns]:
        table.add_column(name, justify=justify, no_wrap=True)
    for n, joint in enumerate(j for j in JOINT_ORDER if any(r["joint"] == j for r in rows)):
        if n:
            table.add_section()
        group = [r for r in rows if r["joint"] == joint]
        for k, r in enumerate(group):
            table.add_row(joint if k == 0 else "", *(cell(r) for _, _, cell in columns))
    return table


def _equilibrium_table(report: dict[str, Any]) -> Table:
    u = report["command_rad"]
    what = (
        f"u_f ankle {u['ankle']:g}, knee {u['knee']:g}, hip {u['hip']:g} rad"
        if u is not None
        else "s_f " + ", ".join(f"{v:g}" for v in report["stretch_filt_m"].values()) + " m"
    )
    tau, k = report["torque_at_upright_N_m"], report["joint_stiffness_N_m_per_rad"]
    title = (
        f"equilibrium realisation: {what}; pretension {1e3 * report['pretension_m']:g} mm; "
        "springs' joint stiffness "
        + ", ".join(f"{j} {k[j]:.4g}" for j in JOINT_ORDER)
        + " N m/rad; torque at upright "
        + ", ".join(f"{j} {tau[j]:.4g}" for j in JOINT_ORDER)
        + " N m"
    )
    before: list[Column] = [_ARM, ("u_f\nrad", "right", lambda r: f"{r['command_rad']:+.4g}")]
    after: list[Column] = [("tension\nN", "right", lambda r: f"{r['tension_N']:.4g}")]
    return _servo_table(title, report["servos"], before, after)


def _table(report: dict[str, Any]) -> Table:
    tau = report["torque_N_m"]
    title = (
        f"torque ankle {tau['ankle']:g}, knee {tau['knee']:g}, hip {tau['hip']:g} N m; "
        f"slack force F_s = {report['slack_force_N']:.4g} N"
    )
    before: list[Column] = [
        ("role", "left", lambda r: r["role"]),
        _ARM,
        ("F muscle\nN", "right", lambda r: f"{r['muscle_force_N']:.4g}"),
        ("F motor\nN", "right", lambda r: f"{r['force_per_motor_N']:.4g}"),
        ("F - F_s\nN", "right", lambda r: f"{r['force_after_slack_N']:+.4g}"),
    ]
    return _servo_table(title, report["servos"], before, [])


def pipeline(
    hardware: HardwareOpt,
    torque: Annotated[
        str | None,
        typer.Option(
            "--torque",
            help="Torque realisation (paper Fig. 5): joint torques ANKLE,KNEE,HIP [N m], both "
            "legs summed; negative first value: --torque=-0.1,0,0.",
        ),
    ] = None,
    command: Annotated[
        str | None,
        typer.Option(
            "--command",
            help="Equilibrium realisation: the filtered command in joint space u_f "
            "ANKLE,KNEE,HIP [rad] (s_f = R u_f).",
        ),
    ] = None,
    muscle_command: Annotated[
        str | None,
        typer.Option(
            "--muscle-command",
            help="Equilibrium realisation: the filtered muscle command s_f [m] of the six "
            "muscles hip_pos,hip_neg,knee_pos,knee_neg,ankle_pos,ankle_neg.",
        ),
    ] = None,
    realisation: RealisationOpt = None,
    params: ParamsOpt = None,
    robot: RobotOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON on stdout.")] = False,
) -> None:
    """Show every stage of the chain from the controller's output to servo commands.

    Without an input the chain shows the rest command. The parameters' moment arms R map u_f
    to s_f; the stiffness budget below the table is that of the robot file.
    """
    from biobalance.config.params import load_params, moment_arms
    from biobalance.hardware.config import load_hardware

    file_realisation = load_hardware(hardware).control.realisation
    chain = choose_realisation(file_realisation, realisation, torque, command, muscle_command)
    if chain == "torque":
        tau = parse_torque(torque) if torque is not None else [0.0, 0.0, 0.0]  # rest: zeros
        report = pipeline_report(hardware, tau)
    else:
        u = s_f = None
        if command is not None:
            u = _parse_numbers(command, "--command", 3, "ANKLE,KNEE,HIP [rad]")
        if muscle_command is not None:
            s_f = _parse_numbers(muscle_command, "--muscle-command", 6, "S1,...,S6 [m]")
        if u is None and s_f is None:
            u = [0.0, 0.0, 0.0]  # the rest command
        report = equilibrium_report(hardware, moment_arms(load_params(params)), u, s_f)
    report["stiffness_budget"] = budget_report(hardware, robot, chain)
    if as_json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
        return
    table = _table(report) if chain == "torque" else _equilibrium_table(report)
    # Never truncate cells: a narrower terminal wraps the lines instead.
    console = Console(width=max(Console().width, TABLE_WIDTH))
    console.print(table)
    budget, sentence = _budget_table(report["stiffness_budget"])
    console.print(budget)
    console.print(sentence)


def budget_report(hardware: Path, robot: Path | None, realisation: str) -> dict[str, Any]:
    """The stiffness budget of a hardware file's realisation on a robot file, as JSON.

    Parameters
    ----------
    hardware : Path
        The hardware file.
    robot : Path or None
        The robot file (None: the default robot).
    realisation : str
        The realisation whose rest command is the budget's.

    Returns
    -------
    dict
        :meth:`biobalance.hardware.stiffness.StiffnessBudget.as_dict` plus ``robot``.
    """
    from biobalance.config.robot import load_robot
    from biobalance.hardware.config import load_hardware
    from biobalance.hardware.stiffness import stiffness_budget

    r = load_robot(robot)
    b = stiffness_budget(load_hardware(hardware), r, realisation)
    return {"robot": str(r.path), **b.as_dict()}


def _budget_table(budget: dict[str, Any]) -> tuple[Table, str]:
    """The budget's table and its sentence (both computed from its numbers)."""
    from biobalance.hardware.stiffness import verdict

    table = Table(
        title=f"stiffness budget at rest: {budget['realisation']}, {Path(budget['robot']).name}",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
    )
    for name in ("joint", "springs\nN m/rad", "m g h\nN m/rad", "ratio"):
        table.add_column(name, justify="left" if name == "joint" else "right", no_wrap=True)
    for j in JOINT_ORDER:
        row = budget["joints"][j]
        ratio = row["ratio"]
        table.add_row(
            j,
            f"{row['passive_N_m_per_rad']:.4g}",
            f"{row['toppling_N_m_per_rad']:.4g}",
            f"{ratio:.3g}" if ratio is not None else "inf",
        )
    ankle = budget["joints"]["ankle"]["ratio"]
    return table, verdict(ankle if ankle is not None else math.inf)


def register(app: typer.Typer) -> None:
    """Add the ``pipeline`` command to ``app``."""
    app.command("pipeline")(pipeline)
