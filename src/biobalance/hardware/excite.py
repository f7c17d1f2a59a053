"""Identification excitations: small steps and chirps of each joint's servos around a
pretensioned slack pose, for a robot held upright (feet clamped to a board or a rig).

The pose: every wire wound ``pretension_m`` into its stiff spring beyond just taut (the
equilibrium realisation's rest, ``pipeline.equilibrium_contraction`` with s_f = 0). Both sides
of every joint then pull, and the joint's spring stiffness 2 n a^2 k_stiff (ankle ~33, knee
~77, hip ~81 N m/rad with the example files) exceeds the gravity stiffness (ankle ~6.7 N m/rad,
docs/servo-pipeline.md), so the robot holds itself open loop. The excitation moves the joint's
spring equilibrium u_j [rad]: servo i on joint j winds c_i = travel + pretension + s_i a_j u_j,
one joint at a time (ankle, knee, hip), the others at rest:

- ``steps``: +u, -u, 0, each held ``hold_s``;
- ``chirp``: u sin(2 pi phi(t)), the frequency rising linearly from ``f0_hz`` to ``f1_hz``,
  under a raised-cosine envelope (no jump at either end);
- ``both``: the steps, then the chirps.

Bounds (why it is safe): the amplitude in contraction |a_j u_j| is ``amplitude_m`` (default
0.4 mm at the ankle, 1.5 mm at knee and hip) < ``pretension_m`` (2 mm), so no wire goes slack
at the commanded pose, and the largest commanded stretch (pretension + amplitude = 3.5 mm,
22 N + the soft spring's 1.15 N) stays below the stall force (27 N on a 12 mm horn,
``sim.servo_robot.STALL_TORQUE_N_M``; measured in the twin with fixed feet over ``both``: the
ankle within +-4.3 deg, the largest tension 17 N); pulses are clamped to each
servo's limits; the runner still applies ``max_step_us``, joint limit, watchdog and safe stop.
A step moves a servo by a_j u / r = 7.2 deg (72 us at 10 us/deg), well inside the example
files' 200 us step limit.

The start: ``run --excite`` starts at this rest (``t = 0``'s pulses), not with the usual
bumpless ramp from "just taut". That ramp leaves the held robot on its soft springs for its
whole length, an inverted pendulum (gravity ~6.7 N m/rad at the ankle against the soft
springs' 2 n a^2 k_soft ~ 1 N m/rad), which falls away from its initial asymmetry: measured
over a pty, the ankle swung +-5 deg, its wires went slack each half cycle, and the run became
so sensitive to timing that moving every command by 1 ms moved the replayed
ankle by 5 deg. Starting at the rest, the servos wind the wires in at their speed (~0.1 s)
and the joints are stiff from then on; the tension the rest asks for (2 mm x 6355 N/m = 13 N)
is half the stall force, and the step limit still holds every later command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biobalance.config.errors import InputError
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pipeline import ServoArrays
from biobalance.hardware.pipeline.pulses import winding_pulses

__all__ = ["KINDS", "Excitation"]

KINDS = ("steps", "chirp", "both")


@dataclass(frozen=True)
class Excitation:
    """An excitation schedule: joint-space spring equilibria u(t) and the pulses for them.

    Attributes
    ----------
    kind : {"steps", "chirp", "both"}
        :data:`KINDS`.
    pretension_m : float
        Winding into the stiff spring at rest [m]. [estimate] 2 mm: half of the stall
        stretch (27 N / 6355 N/m = 4.2 mm), leaving room for the amplitude.
    amplitude_m : tuple of float
        Contraction amplitude a_j |u_j| per joint (ankle, knee, hip) [m], < pretension.
        [estimate] knee and hip 1.5 mm: 1.8-2.1 deg of spring equilibrium, ~7-8
        potentiometer counts of a Maestro (0.264 deg a count), no wire slack. The ankle
        0.4 mm: its mode (~1.6 Hz, the whole robot on 33 - 6.7 N m/rad) is damped only by
        the joint friction (damping ratio ~0.01), so a step rings at up to twice its size
        for seconds; 0.4 mm (0.64 deg) keeps the ringing's stretch below the pretension.
    chirp_scale : tuple of float
        The chirp's amplitude per joint as a fraction of ``amplitude_m``. [estimate] The
        ankle 0.25: the chirp crosses its lightly damped mode (measured in the twin: at full
        amplitude the robot falls).
    settle_s : float
        At rest before the first segment and after the last [s] (the runner's 0.5 s ramp
        comes first). [estimate] 1 s: the slowest mode (the ankle, ~1.6 Hz) rings down.
    hold_s : float
        Each step's hold [s]. [estimate] 0.6 s: one ankle period.
    chirp_s : float
        Each joint's chirp [s]. [estimate] 2 s: offline (the emulated robot's physics, a
        Maestro's 0.264 deg potentiometer counts) ``both`` with 2 s chirps put the stiff
        spring, servo speed and trunk mass within 1 %, where ``steps`` alone left the trunk
        mass 5 % off: held steps give the potentiometer's rounding a few long stretches to
        bias, chirps sweep the joints through the counts and excite the modes whose
        frequencies separate mass from stiffness. 4 s chirps were no better.
    f0_hz, f1_hz : float
        The chirp's start and end frequency [Hz]. [estimate] 0.3-4 Hz: around the ankle's
        mode, below the servos' 50 Hz update.
    """

    kind: str = "steps"
    pretension_m: float = 0.002
    amplitude_m: tuple[float, float, float] = (0.0004, 0.0015, 0.0015)
    chirp_scale: tuple[float, float, float] = (0.25, 1.0, 1.0)
    settle_s: float = 1.0
    hold_s: float = 0.6
    chirp_s: float = 2.0
    f0_hz: float = 0.3
    f1_hz: float = 4.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"excite: unknown kind '{self.kind}' (one of {', '.join(KINDS)})")
        if not all(0 < a < self.pretension_m for a in self.amplitude_m):
            raise InputError("excite: the amplitude must be positive and below the pretension")

    def segments(self) -> list[tuple[str, int, float]]:
        """The schedule: (what, joint index, length [s]) after the first settle.

        Returns
        -------
        list of tuple
            ``("steps"|"chirp", joint, seconds)``.
        """
        out = []
        if self.kind in ("steps", "both"):
            out += [("steps", j, 3 * self.hold_s) for j in range(3)]
        if self.kind in ("chirp", "both"):
            out += [("chirp", j, self.chirp_s) for j in range(3)]
        return out

    @property
    def duration_s(self) -> float:
        """The whole schedule's length [s] (settle, segments, settle)."""
        return 2 * self.settle_s + sum(s for _, _, s in self.segments())

    def contraction_offset(self, t_s: float) -> np.ndarray:
        """a_j u_j(t): each joint's spring equilibrium as a wire contraction [m].

        Parameters
        ----------
        t_s : float
            Time from the start of the schedule [s].

        Returns
        -------
        numpy.ndarray, shape (3,)
            Ankle, knee, hip [m]; 0 outside the segments.
        """
        out = np.zeros(3)
        t = t_s - self.settle_s
        if t < 0:
            return out
        for what, j, length in self.segments():
            if t < length:
                a = self.amplitude_m[j]
                if what == "steps":
                    out[j] = (a, -a, 0.0)[min(2, int(t // self.hold_s))]
                else:
                    rate = (self.f1_hz - self.f0_hz) / length
                    phase = self.f0_hz * t + 0.5 * rate * t * t  # cycles
                    envelope = math.sin(math.pi * t / length) ** 2
                    out[j] = a * self.chirp_scale[j] * envelope * math.sin(2 * math.pi * phase)
                return out
            t -= length
        return out

    def pulses(self, hw: HardwareConfig, t_s: float) -> np.ndarray:
        """The servo pulses of the schedule at a moment.

        Parameters
        ----------
        hw : HardwareConfig
            The servos (horn radius, taut angle, pulse mapping and limits), springs and
            joint geometry.
        t_s : float
            Time from the start [s].

        Returns
        -------
        numpy.ndarray
            One pulse per servo [us], ``hw.servos`` order, clamped to the servo's limits.
        """
        a = ServoArrays.of(hw)
        c = hw.spring.soft_travel_m + self.pretension_m
        c = c + a.side_sign * self.contraction_offset(t_s)[a.joint_index]
        out = np.empty(c.size)
        winding_pulses(a.pipeline_table, c, out)
        return out

    def describe(self) -> str:
        """One line for the user.

        Returns
        -------
        str
        """
        return (
            f"excitation {self.kind}: {self.duration_s:g} s, each joint in turn by "
            f"+-{'/'.join(f'{1e3 * a:g}' for a in self.amplitude_m)} mm of wire around a "
            f"{1e3 * self.pretension_m:g} mm "
            "pretension; the robot must be held upright (feet clamped)"
        )
