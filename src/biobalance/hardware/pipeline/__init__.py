"""Joint torque -> servo commands: the operations of the paper's Fig. 5 (Section 2.2, SPEC 6).

The controller outputs the sagittal model's joint torques tau = (ankle, knee, hip) [N m],
each summed over both legs (SPEC 4). Per joint j and per servo i on it:

1. role: the *agonist* side is the one whose pull turns the joint toward sign(tau_j)
   ("pos" servos for tau_j > 0, "neg" for tau_j < 0); the other side is the *antagonist*.
   At tau_j = 0 exactly neither side pulls: both are antagonists (the numbers are the same as
   an agonist commanded to zero force).
2. muscle force        F = |tau_j| / a_j,  a_j = attach_distance * sin(wire_angle)
3. force per motor     F_m = F / n_j, n_j = servos on the agonist side of j, both legs
4. minus the slack     F_m - F_s,  F_s = soft * travel (the force that bottoms out the soft
                       spring, "the force required to eliminate slack")
5. contraction         x = spring.contraction(F_m): the element's shortening from just-taut;
                       for F_m >= F_s, x = travel + (F_m - F_s) / stiff
6. horn angle          theta = theta_taut + degrees(x / r),  r = horn radius
7. servo angle         = the horn angle (gear ratio 1; a separate stage so one can be added)
8. pulse               p = neutral_us + direction * us_per_deg * theta, clamped to
                       [min_us, max_us] (the result says which servos were clamped)
9. protocol value      the integer the board's protocol carries for p, and the servo
                       number it goes to (:func:`protocol_value`, :func:`protocol_address`:
                       the vendor modules' encoding, via :mod:`biobalance.hardware.boards`)

Antagonists are commanded F_m = 0, i.e. theta = theta_taut.

THE SLACK ZONE (a decision; docs/servo-pipeline.md explains it too). Each servo's
``slack_angle_deg`` theta_s is, as in the paper, the rotation from its rest position
(``neutral_us``) that eliminates that servo's slack: it bottoms out the soft spring, where the
tension is F_s. The soft spring's travel takes ``travel / r`` rad of horn rotation, so the wire
becomes taut (zero tension) at

    theta_taut = theta_s - degrees(travel / r).

For F_m >= F_s, stage 6 is exactly the paper's chain:
theta = theta_s + degrees((F_m - F_s) / (stiff * r)). Below F_s the paper's chain would give
an angle below theta_s for a *negative* stiff-spring force, which is not what the element does;
following the soft spring instead (theta = theta_taut + degrees(F_m / (soft * r))) makes the
map from F_m to theta continuous and strictly increasing through the slack zone.

SPEC 6 says "the antagonist side rests at its slack angle". Taken literally (theta_s, soft
spring bottomed) the antagonist would hold F_s against the agonist: the net torque would be
tau - n a F_s on one side of tau = 0 and tau + n a F_s on the other, a jump of 2 n a F_s at
tau = 0, and each servo's command would jump by the whole slack zone when the sign of tau
flips. SPEC 6 also requires the mapping to stay continuous through the slack zone, which rules
that out, so "slack angle" there is read as the zero-tension end of the slack zone: the
antagonist rests at theta_taut. Then every servo's command is continuous in tau (at tau = 0 all
servos are at theta_taut), and the torque the springs deliver is tau itself (checked by
:func:`joint_torques` of :func:`spring_tension` in the tests).

THE EQUILIBRIUM-POINT REALISATION (:data:`REALISATIONS`, selected by :func:`command_pulses`;
the torque realisation above stays the default). The servo angle sets the rest length of its
series elastic muscle, from the controller's *filtered stretch command* s_f (Eq. 5) instead of
its torque (docs/realisations.md):

    u_f,i   = s_f[m_i] / |R[m_i, j]|           the muscle's command in joint space [rad]
                                               (m_i = the model muscle "<joint>_<side>")
    c_i     = travel + pretension + a_j u_f,i   contraction wound into the element [m], >= 0
    theta_i = theta_taut,i + degrees(c_i / r)   horn angle [deg], then stages 7-8 as above

A wire's stiff-spring stretch is then pretension + s a_j (u_f,i - q_j), so while both sides
of a joint stay in the stiff spring the springs pull it with
tau_j = 2 n_j a_j^2 k_stiff (u_f - q_j): the muscle model's active term with the springs'
joint stiffness, continuously in time (only the rest length is sampled and held).

The inverse pieces (for the emulator and for checks): :func:`pulse_to_servo_angle`,
:func:`spring_tension`, :func:`joint_torques`.

Modules: :mod:`~biobalance.hardware.pipeline.stages` (stages 7-8 on their own, and the
springs' side: the inverse pieces),
:mod:`~biobalance.hardware.pipeline.servo_arrays` (per-servo constants as arrays and as the
numba stages' servo table), :mod:`~biobalance.hardware.pipeline.pulses` (the numba stages
every loop calls: torque, equilibrium and posture pulses, the protocol grid),
:mod:`~biobalance.hardware.pipeline.torque` (the whole Fig. 5 chain, every stage from the
same numba stages) and :mod:`~biobalance.hardware.pipeline.realisation` (the realisations, the
equilibrium one, :func:`command_pulses`).
Every name in ``__all__`` is importable from ``biobalance.hardware.pipeline`` itself.
"""

from __future__ import annotations

from biobalance.hardware.boards import protocol_address, protocol_value
from biobalance.hardware.pipeline.realisation import (
    PRETENSION_M,
    REALISATIONS,
    check_realisation,
    command_pulses,
    equilibrium_contraction,
    equilibrium_pulses,
)
from biobalance.hardware.pipeline.servo_arrays import ServoArrays, spring_row
from biobalance.hardware.pipeline.stages import (
    GEAR_RATIO,
    joint_torques,
    pulse_from_servo_angle,
    pulse_to_servo_angle,
    servo_angle,
    spring_tension,
)
from biobalance.hardware.pipeline.torque import (
    PipelineResult,
    servo_pulses,
    torque_to_servos,
)

__all__ = [
    "GEAR_RATIO",
    "PRETENSION_M",
    "REALISATIONS",
    "PipelineResult",
    "ServoArrays",
    "check_realisation",
    "command_pulses",
    "equilibrium_contraction",
    "equilibrium_pulses",
    "joint_torques",
    "protocol_address",
    "protocol_value",
    "pulse_from_servo_angle",
    "pulse_to_servo_angle",
    "servo_angle",
    "servo_pulses",
    "spring_row",
    "spring_tension",
    "torque_to_servos",
]
