"""The series elastic element of the robot's artificial muscle (paper Section 2.2, Fig. 6).

Two springs in series between a servo horn and its joint: a compliant one (191 N/m) and a
stiff one (6355 N/m). Under a pull both compress, but the compliant spring takes almost all of
the contraction until it bottoms out (is fully compressed) after ``travel`` metres; from
there on only the stiff spring gives. With ``x`` the contraction of the whole element
(shortening of the wire path it spans, 0 = just taut) the tension is

    F(x) = 0                                   x <= 0        (a wire cannot push)
         = soft * x                            0 <= x <= travel
         = soft * travel + stiff * (x - travel)  x >= travel

This treats the soft zone as the soft spring alone (its 191 N/m in series with 6355 N/m would
be 185 N/m; the paper's curve, Fig. 6, is drawn as the two straight pieces, and the whole
``travel`` is then the soft spring's). The curve is continuous and strictly increasing for
x > 0, so it has an inverse on F >= 0, :func:`contraction`.

``slack_force = soft * travel`` is the paper's "force required to eliminate slack".

The curve, its inverse and its slope are numba functions of one value, written once: the
Fig. 5 pulse stages (:mod:`biobalance.hardware.pipeline.pulses`), the emulated servos'
springs (:mod:`biobalance.hardware.actuators`) and the Python-side stages call these. Each is
``inline="always"``, as the pulse stages are (that module says why); from Python it is an
ordinary compiled function of floats.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["contraction", "force", "slack_force", "stiffness"]


def slack_force(soft: float, travel: float) -> float:
    """F_s, the paper's "force required to eliminate slack".

    Parameters
    ----------
    soft : float
        The soft spring's stiffness [N/m].
    travel : float
        Its travel before it bottoms out [m].

    Returns
    -------
    float
        ``soft * travel`` [N]: the tension at which the soft spring bottoms out.
    """
    return soft * travel


@njit(cache=True, nogil=True, inline="always")
def force(x: float, soft: float, stiff: float, travel: float) -> float:
    """Tension of the element for a contraction (the module's two-piece curve).

    Parameters
    ----------
    x : float
        Contraction from just taut [m]; x <= 0 is a loose wire.
    soft, stiff : float
        The two springs' stiffnesses [N/m].
    travel : float
        The soft spring's travel [m].

    Returns
    -------
    float
        Tension [N], 0 for x <= 0.
    """
    return soft * min(max(x, 0.0), travel) + stiff * max(x - travel, 0.0)


@njit(cache=True, nogil=True, inline="always")
def contraction(f: float, soft: float, stiff: float, travel: float) -> float:
    """The inverse of :func:`force` on f >= 0: the element's shortening that carries a tension.

    Parameters
    ----------
    f : float
        Tension [N], >= 0.
    soft, stiff, travel : float
        As for :func:`force` [N/m, N/m, m].

    Returns
    -------
    float
        f / soft up to the slack force soft x travel, then travel + (f - soft x travel) /
        stiff [m]; NaN for a negative or NaN tension (a wire can only pull).
    """
    if f < 0.0:
        return math.nan
    fs = soft * travel  # the slack force: the soft spring bottomed out
    if f <= fs:
        return f / soft
    return travel + (f - fs) / stiff


@njit(cache=True, nogil=True, inline="always")
def stiffness(x: float, soft: float, stiff: float, travel: float) -> float:
    """The element's local stiffness, dF/dx.

    Parameters
    ----------
    x : float
        Contraction [m].
    soft, stiff, travel : float
        The springs and the soft travel [N/m, N/m, m].

    Returns
    -------
    float
        [N/m]: 0 when loose, ``soft`` in the slack zone, ``stiff`` beyond it.
    """
    if x <= 0.0:
        return 0.0
    return soft if x <= travel else stiff
