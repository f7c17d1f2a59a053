"""The torque realisation: the whole Fig. 5 chain for every servo (paper Section 2.2, SPEC 6).

:func:`servo_pulses` gives just the clamped pulses for a torque (the loop's path);
:func:`torque_to_servos` keeps every stage for every servo, with the protocol's address and
value (:class:`PipelineResult`, what ``biobalance pipeline`` prints).
With joint angles given, :func:`servo_pulses` corrects for the joints' rotation, which the
paper's Fig. 5 leaves out: a wire's element is also stretched by its joint's rotation,
x = r theta - s a q (``spring_tension``), so at q != 0 the springs pull with more or less than
commanded by stiffness x a x q; winding s a q more into every servo (agonists and
antagonists) removes that error, and the actuator twin can switch it on to show what it costs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from biobalance.hardware.boards import protocol_address, protocol_value
from biobalance.hardware.config import HardwareConfig, slack_force
from biobalance.hardware.pipeline.pulses import STAGES, torque_pulses, torque_stages
from biobalance.hardware.pipeline.servo_arrays import ServoArrays, spring_row

__all__ = [
    "PipelineResult",
    "servo_pulses",
    "torque_to_servos",
]


def _check_tau(tau: ArrayLike) -> np.ndarray:
    t = np.asarray(tau, dtype=float)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"tau must be three finite numbers (ankle, knee, hip), got {tau!r}")
    return t


# --- the whole chain ------------------------------------------------------------------------


@dataclass(frozen=True)
class PipelineResult:
    """Every stage for every servo (arrays in ``cfg.servos`` order) for one torque."""

    tau_N_m: np.ndarray  # (3,) ankle, knee, hip  # noqa: N815
    slack_force_N: float  # noqa: N815
    name: tuple[str, ...]
    joint: tuple[str, ...]
    side: tuple[str, ...]
    leg: tuple[str, ...]
    board: tuple[str, ...]
    channel: np.ndarray
    role: tuple[str, ...]  # "agonist" / "antagonist"
    moment_arm_m: np.ndarray
    n_motors: np.ndarray
    muscle_force_N: np.ndarray  # noqa: N815
    force_per_motor_N: np.ndarray  # noqa: N815
    force_after_slack_N: np.ndarray  # noqa: N815
    contraction_m: np.ndarray
    taut_angle_deg: np.ndarray
    horn_angle_deg: np.ndarray
    servo_angle_deg: np.ndarray
    pulse_unclamped_us: np.ndarray
    pulse_us: np.ndarray
    clamped: np.ndarray  # bool
    protocol_address: np.ndarray  # int
    protocol_value: np.ndarray  # int

    def rows(self) -> list[dict[str, Any]]:
        """Every stage per servo, as plain values.

        Returns
        -------
        list of dict
            One JSON-ready dict per servo, keys the per-servo fields.
        """
        per_servo = [f.name for f in fields(self) if f.name not in ("tau_N_m", "slack_force_N")]
        out = []
        for i in range(len(self.name)):
            row: dict[str, Any] = {}
            for k in per_servo:
                v = getattr(self, k)[i]
                row[k] = v.item() if isinstance(v, np.generic) else v
            out.append(row)
        return out


def servo_pulses(cfg: HardwareConfig, tau: ArrayLike, q: ArrayLike | None = None) -> np.ndarray:
    """Just the clamped pulses for a torque (the loop's path: :func:`~biobalance.hardware.
    pipeline.pulses.torque_pulses`, which the compiled twin and the runner's step call too).

    Parameters
    ----------
    cfg : HardwareConfig
        The description.
    tau : array_like
        Joint torques (ankle, knee, hip) [N m], both legs summed.
    q : array_like, optional
        Joint angles [rad]; when given, every servo winds s a q_j more, the correction for
        the joints' rotation (module docstring). Without it, the paper's Fig. 5 exactly.

    Returns
    -------
    numpy.ndarray
        One pulse per servo [us], ``cfg.servos`` order.
    """
    t = _check_tau(tau)
    a = ServoArrays.of(cfg)
    out = np.empty(a.joint_index.size)
    correct = q is not None
    qq = np.asarray(q, dtype=float) if correct else np.zeros(3)
    torque_pulses(a.pipeline_table, spring_row(cfg), t, qq, correct, out)
    return out


def _chain(cfg: HardwareConfig, tau: np.ndarray) -> dict:
    """Every stage of every servo from the loop's own kernel (``pulses.torque_stages``)."""
    a = ServoArrays.of(cfg)
    st = np.empty((a.joint_index.size, len(STAGES)))
    torque_stages(a.pipeline_table, spring_row(cfg), tau, np.zeros(3), False, st)
    c = dict(zip(STAGES, st.T, strict=True))
    c["agonist"] = np.sign(tau[a.joint_index]) == a.side_sign  # False for 0: nobody pulls
    c["force_after_slack_N"] = c["force_per_motor_N"] - slack_force(cfg)  # stage 4
    c["clamped"] = c["pulse_us"] != c["pulse_unclamped_us"]
    return c


def torque_to_servos(cfg: HardwareConfig, tau: ArrayLike) -> PipelineResult:
    """Run Fig. 5 for one torque, keeping every stage.

    Parameters
    ----------
    cfg : HardwareConfig
        The description.
    tau : array_like
        Joint torques (ankle, knee, hip) [N m], both legs summed; ValueError unless three
        finite numbers.

    Returns
    -------
    PipelineResult
        Every stage for every servo, with the protocol's address and value.
    """
    t = _check_tau(tau)
    a = ServoArrays.of(cfg)
    c = _chain(cfg, t)
    boards = [cfg.board(s.board) for s in cfg.servos]
    return PipelineResult(
        tau_N_m=t,
        slack_force_N=slack_force(cfg),
        name=tuple(s.name for s in cfg.servos),
        joint=tuple(s.joint for s in cfg.servos),
        side=tuple(s.side for s in cfg.servos),
        leg=tuple(s.leg for s in cfg.servos),
        board=tuple(s.board for s in cfg.servos),
        channel=np.array([s.channel for s in cfg.servos]),
        role=tuple("agonist" if g else "antagonist" for g in c["agonist"]),
        moment_arm_m=a.moment_arm_m,
        n_motors=a.n_motors.astype(int),
        muscle_force_N=c["muscle_force_N"],
        force_per_motor_N=c["force_per_motor_N"],
        force_after_slack_N=c["force_after_slack_N"],
        contraction_m=c["contraction_m"],
        taut_angle_deg=a.taut_angle_deg,
        horn_angle_deg=c["horn_angle_deg"],
        servo_angle_deg=c["servo_angle_deg"],
        pulse_unclamped_us=c["pulse_unclamped_us"],
        pulse_us=c["pulse_us"],
        clamped=c["clamped"],
        protocol_address=np.array(
            [protocol_address(b, s.channel) for b, s in zip(boards, cfg.servos, strict=True)]
        ),
        protocol_value=np.array(
            [protocol_value(b, float(p)) for b, p in zip(boards, c["pulse_us"], strict=True)]
        ),
    )
