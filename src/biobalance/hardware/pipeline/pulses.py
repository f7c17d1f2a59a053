"""The controller's output -> every servo's pulse, as numba stages over the servo table.

One function per realisation, for all servos at once, written once: the pipeline's Python
calls (:func:`~biobalance.hardware.pipeline.servo_pulses`,
:func:`~biobalance.hardware.pipeline.equilibrium_pulses`,
:func:`~biobalance.hardware.safety.posture_pulses`), the compiled twin's loop and the
runner's compiled step all call these, so there is no second form of the arithmetic to keep
equal.

- :func:`torque_pulses`: the paper's Fig. 5 (Section 2.2, SPEC 6), stages 1-8 (the stages
  and the slack-zone decision are explained in :mod:`biobalance.hardware.pipeline`);
- :func:`equilibrium_pulses`: s_f (Eq. 5) sets each spring's rest length;
- :func:`posture_pulses`: every wire wound a given stretch around a measured posture (where
  a bumpless start ramps from);
- :func:`winding_pulses`: stages 6-8 of given windings (the identification's excitation);
- :func:`grid_pulses`: the pulses the protocol can carry (``boards.pulse_resolution``).

Each writes one pulse per servo [us] into ``out``, in the hardware file's servo order; the
table ``c`` is :meth:`~biobalance.hardware.pipeline.ServoArrays.table` and ``spring``
:func:`~biobalance.hardware.pipeline.spring_row`. IEEE double, no fast-math: the same
operations in the same order give the same bytes wherever they run.

Each is ``inline="always"``: numba copies it into the compiled loops that call it, so a loop
over the stages costs what one hand-written function did (without it the compiled twin's
loop is ~5 % slower, ``benchmarks/bench_engine_loop.py``); called from Python it is an
ordinary compiled function.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biobalance.hardware.pipeline.servo_arrays import (
    C_ARM,
    C_DIRECTION,
    C_HORN,
    C_JOINT,
    C_MAX,
    C_MIN,
    C_MUSCLE,
    C_N_MOTORS,
    C_NEUTRAL,
    C_ORIGIN,
    C_SIDE,
    C_STEP,
    C_TAUT,
    C_US_PER_DEG,
)
from biobalance.hardware.pipeline.stages import GEAR_RATIO
from biobalance.hardware.spring import contraction

__all__ = [
    "STAGES",
    "contraction_stages",
    "equilibrium_pulses",
    "equilibrium_windings",
    "grid_pulses",
    "posture_pulses",
    "torque_pulses",
    "torque_servo",
    "torque_stages",
    "winding_pulses",
]

_DEG_PER_RAD = 180.0 / np.pi  # numpy's degrees(): x * (180 / pi)


@njit(cache=True, nogil=True, inline="always")
def contraction_stages(c: np.ndarray, i: int, wound_m: float) -> tuple[float, float, float, float]:
    """Stages 6-8 for one servo, each kept: contraction -> horn angle -> servo angle -> pulse.

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    i : int
        The servo.
    wound_m : float
        The contraction x wound into its element [m].

    Returns
    -------
    horn_deg, shaft_deg, raw_us, pulse_us : float
        horn = theta_taut + degrees(x / r) [deg]; shaft = gear ratio x horn [deg];
        raw = neutral + direction x us_per_deg x shaft [us]; the pulse: raw clamped to
        [min_us, max_us] [us].
    """
    horn = c[i, C_TAUT] + (wound_m / c[i, C_HORN]) * _DEG_PER_RAD
    shaft = horn * GEAR_RATIO
    raw = c[i, C_NEUTRAL] + c[i, C_DIRECTION] * c[i, C_US_PER_DEG] * shaft
    return horn, shaft, raw, min(max(raw, c[i, C_MIN]), c[i, C_MAX])


@njit(cache=True, nogil=True, inline="always")
def torque_servo(
    c: np.ndarray, spring: np.ndarray, tau: np.ndarray, q: np.ndarray, correct: bool, i: int
) -> tuple[float, float, float, float]:
    """Stages 1-5 of Fig. 5 for one servo: joint torques -> the contraction it winds.

    On joint j the agonist side pulls F = |tau_j| / a_j (stages 1-2), shared by the n_j
    motors of that side (stage 3), which wind the contraction that carries it (stages 4-5,
    :func:`~biobalance.hardware.spring.contraction`); the antagonist is commanded F = 0 (just
    taut). With ``correct``, the joint's rotation is added to the winding
    (s a q_j; ``pipeline.servo_pulses`` with q).

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    spring : numpy.ndarray, shape (4,)
        :func:`~biobalance.hardware.pipeline.spring_row`.
    tau : numpy.ndarray, shape (3,)
        Joint torques (ankle, knee, hip) [N m], both legs summed.
    q : numpy.ndarray, shape (3,)
        Joint angles [rad] (read only with ``correct``).
    correct : bool
        Correct for the joints' rotation (not in the paper's Fig. 5).
    i : int
        The servo.

    Returns
    -------
    f_muscle_N, f_motor_N, contraction_m, wound_m : float
        The muscle's force (0 for the antagonist) [N], each motor's share [N], the element's
        contraction carrying it [m] and what the servo winds (with the correction) [m].
    """
    j = int(c[i, C_JOINT])
    t = tau[j]
    sign = 1.0 if t > 0 else (-1.0 if t < 0 else 0.0)
    f_muscle = abs(t) / c[i, C_ARM] if sign == c[i, C_SIDE] else 0.0  # stages 1-2
    f_motor = f_muscle / c[i, C_N_MOTORS]  # stage 3
    x = contraction(f_motor, spring[0], spring[1], spring[2])  # stages 4-5
    wound = x + c[i, C_SIDE] * c[i, C_ARM] * q[j] if correct else x
    return f_muscle, f_motor, x, wound


@njit(cache=True, nogil=True, inline="always")
def torque_pulses(
    c: np.ndarray,
    spring: np.ndarray,
    tau: np.ndarray,
    q: np.ndarray,
    correct: bool,
    out: np.ndarray,
) -> None:
    """Fig. 5 for every servo: joint torques [N m] -> pulses [us] (:func:`torque_servo`,
    then stages 6-8, :func:`contraction_stages`).

    Parameters
    ----------
    c, spring, tau, q, correct
        As for :func:`torque_servo`.
    out : numpy.ndarray, shape (n_servos,)
        Receives the clamped pulses [us].
    """
    for i in range(c.shape[0]):
        out[i] = contraction_stages(c, i, torque_servo(c, spring, tau, q, correct, i)[3])[3]


#: The columns of :func:`torque_stages`: Fig. 5's stages per servo.
STAGES = (
    "muscle_force_N",
    "force_per_motor_N",
    "contraction_m",
    "wound_m",
    "horn_angle_deg",
    "servo_angle_deg",
    "pulse_unclamped_us",
    "pulse_us",
)


@njit(cache=True, nogil=True)
def torque_stages(
    c: np.ndarray,
    spring: np.ndarray,
    tau: np.ndarray,
    q: np.ndarray,
    correct: bool,
    out: np.ndarray,
) -> None:
    """Fig. 5 for every servo with every stage kept (what ``biobalance pipeline`` shows): the
    same per-servo functions as :func:`torque_pulses`, so its pulses are the loop's.

    Parameters
    ----------
    c, spring, tau, q, correct
        As for :func:`torque_pulses`.
    out : numpy.ndarray, shape (n_servos, len(STAGES))
        Receives each servo's stages, columns :data:`STAGES`.
    """
    for i in range(c.shape[0]):
        f_muscle, f_motor, x, wound = torque_servo(c, spring, tau, q, correct, i)
        horn, shaft, raw, pulse = contraction_stages(c, i, wound)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = f_muscle, f_motor, x, wound
        out[i, 4], out[i, 5], out[i, 6], out[i, 7] = horn, shaft, raw, pulse


@njit(cache=True, nogil=True, inline="always")
def equilibrium_pulses(
    c: np.ndarray, spring: np.ndarray, s_f: np.ndarray, arms: np.ndarray, out: np.ndarray
) -> None:
    """The equilibrium realisation: filtered stretch commands s_f [m] -> pulses [us].

    Each servo's winding (:func:`equilibrium_windings`), then stages 6-8
    (:func:`winding_pulses`).

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    spring : numpy.ndarray, shape (4,)
        :func:`~biobalance.hardware.pipeline.spring_row` (its pretension).
    s_f : numpy.ndarray, shape (6,)
        The controller's filtered stretch commands [m], SPEC 2 muscle order.
    arms : numpy.ndarray, shape (6, 3)
        The muscle model's R [m] that s_f was made with.
    out : numpy.ndarray, shape (n_servos,)
        Receives the clamped pulses [us].
    """
    equilibrium_windings(c, spring, s_f, arms, out)
    winding_pulses(c, out, out)


@njit(cache=True, nogil=True, inline="always")
def equilibrium_windings(
    c: np.ndarray, spring: np.ndarray, s_f: np.ndarray, arms: np.ndarray, out: np.ndarray
) -> None:
    """The equilibrium realisation's winding of every servo, c_i [m] (>= 0): what
    :func:`equilibrium_pulses` turns into pulses, and what the pipeline's table and the safety
    checks show.

    u_f = s_f[m_i] / |R[m_i, j]| (the muscle's command in joint space, 0 where R is 0);
    c_i = max(travel + pretension + a_j u_f, 0) (unwinding past taut only loosens the wire).

    Parameters
    ----------
    c, spring, s_f, arms
        As for :func:`equilibrium_pulses`.
    out : numpy.ndarray, shape (n_servos,)
        Receives each servo's winding c_i [m].
    """
    for i in range(c.shape[0]):
        j = int(c[i, C_JOINT])
        m = int(c[i, C_MUSCLE])
        arm = abs(arms[m, j])
        u_f = s_f[m] / arm if arm > 0 else 0.0
        out[i] = max(spring[2] + spring[3] + c[i, C_ARM] * u_f, 0.0)


@njit(cache=True, nogil=True, inline="always")
def winding_pulses(c: np.ndarray, windings_m: np.ndarray, out: np.ndarray) -> None:
    """Stages 6-8 for every servo: each servo's winding -> its clamped pulse.

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    windings_m : numpy.ndarray, shape (n_servos,)
        The contraction each servo winds into its element [m].
    out : numpy.ndarray, shape (n_servos,)
        Receives the clamped pulses [us] (:func:`contraction_stages`); may be
        ``windings_m`` itself.
    """
    for i in range(c.shape[0]):
        out[i] = contraction_stages(c, i, windings_m[i])[3]


@njit(cache=True, nogil=True, inline="always")
def posture_pulses(c: np.ndarray, stretch_m: float, q: np.ndarray, out: np.ndarray) -> None:
    """The pulses that stretch every wire ``stretch_m`` beyond just taut at the posture q.

    From x = r (theta - theta_taut) - s a q: the winding is x + s a q_j (then stages 6-8).

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table.
    stretch_m : float
        Each wire's stretch beyond just taut [m] (0: zero tension).
    q : numpy.ndarray, shape (3,)
        Joint angles [rad].
    out : numpy.ndarray, shape (n_servos,)
        Receives the clamped pulses [us].
    """
    for i in range(c.shape[0]):
        j = int(c[i, C_JOINT])
        out[i] = contraction_stages(c, i, stretch_m + c[i, C_SIDE] * c[i, C_ARM] * q[j])[3]


@njit(cache=True, nogil=True, inline="always")
def grid_pulses(c: np.ndarray, pulses: np.ndarray, out: np.ndarray) -> None:
    """Each pulse rounded to its protocol's grid (``boards.pulse_resolution``).

    Parameters
    ----------
    c : numpy.ndarray, shape (n_servos, 15)
        The servo table (its grid's step and origin).
    pulses : numpy.ndarray, shape (n_servos,)
        Pulses [us].
    out : numpy.ndarray, shape (n_servos,)
        Receives origin + round((p - origin) / step) x step [us] (ties to even, as
        ``np.round``); may be ``pulses`` itself.
    """
    for i in range(c.shape[0]):
        o = c[i, C_ORIGIN]
        out[i] = o + np.rint((pulses[i] - o) / c[i, C_STEP]) * c[i, C_STEP]
