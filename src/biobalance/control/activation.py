"""The activation filter of the paper's Eq. 5: F(s) = rho^2 / (s + rho)^2, rho = 30 rad/s.

It models the low-pass dynamics by which neural input activates muscle force [paper 2.1.2,
citing Fuglevand and Winter 1993]. Each of the six stretch commands has its own filter, with
state x = (y, y_dot):

    x_dot = A x + B s,   A = [[0, 1], [-rho^2, -2 rho]],   B = [0, rho^2],   y = x[0]

The command is held between controller samples, so the filter is discretised exactly for a
zero-order-hold input: x[k+1] = Ad x[k] + Bd s[k] with Ad = exp(A T), Bd = int_0^T exp(A t) B dt,
both in closed form (A's double pole at -rho).
Its step response at the samples is exactly 1 - exp(-rho t)(1 + rho t). The filter is strictly
proper: the output at sample k depends on commands up to k-1 only.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

__all__ = ["discretize", "filter_output", "filter_update"]


def discretize(rho_rad_s: float, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 5's filter, discretised exactly for a zero-order-hold input.

    Parameters
    ----------
    rho_rad_s : float
        The filter's corner rho [rad/s] (30, paper Eq. 5).
    period_s : float
        The controller sample period T [s].

    Returns
    -------
    ad : numpy.ndarray, shape (2, 2)
        Ad = exp(A T), the state transition over one sample.
    bd : numpy.ndarray, shape (2,)
        Bd = int_0^T exp(A t) B dt, the input column: the change of (y, y_dot) per
        unit of held command (dimensionless, [1/s]).

    Notes
    -----
    Memoised on ``(rho_rad_s, period_s)``; each call returns fresh arrays, so a caller may
    write into its copy.
    """
    ad, bd = _discretize(float(rho_rad_s), float(period_s))
    return np.array(ad), np.array(bd)


@functools.lru_cache(maxsize=64)
def _discretize(rho_rad_s: float, period_s: float) -> tuple[tuple, tuple]:
    # Memoised: a sweep configures thousands of controllers with a handful of (rho, T).
    # A has the double eigenvalue -rho (critically damped), so exp(A t) has the closed form
    #     exp(A t) = e^(-rho t) [[1 + rho t, t], [-rho^2 t, 1 - rho t]]
    # and integrating exp(A t) B over [0, T] gives
    #     Bd = [1 - e^(-rho T) (1 + rho T),  rho^2 T e^(-rho T)]
    # (the first is the step response of the module docstring), exact without a matrix
    # exponential (tests/sim/test_batch.py checks it against scipy's expm of Van Loan's matrix).
    r, t = rho_rad_s, period_s
    e = np.exp(-r * t)
    ad = ((e * (1.0 + r * t), e * t), (-(r**2) * t * e, e * (1.0 - r * t)))
    bd = (1.0 - e * (1.0 + r * t), r**2 * t * e)
    return ad, bd


@njit(cache=True)
def filter_output(state: np.ndarray, out: np.ndarray) -> None:
    """Write the filters' outputs, the filtered stretch commands s_f (Eq. 5).

    Parameters
    ----------
    state : numpy.ndarray, shape (n, 2)
        Each filter's state (y [m], y_dot [m/s]).
    out : numpy.ndarray, shape (n,)
        Receives y = ``state[:, 0]`` [m].
    """
    for i in range(state.shape[0]):
        out[i] = state[i, 0]


@njit(cache=True)
def filter_update(state: np.ndarray, command: np.ndarray, ad: np.ndarray, bd: np.ndarray) -> None:
    """Advance each filter one sample, the command held over it (Eq. 5, zero-order hold).

    Parameters
    ----------
    state : numpy.ndarray, shape (n, 2)
        Each filter's state (y [m], y_dot [m/s]), updated in place: x <- Ad x + Bd s.
    command : numpy.ndarray, shape (n,)
        The stretch commands s [m] of this sample.
    ad : numpy.ndarray, shape (2, 2)
        Ad of :func:`discretize`.
    bd : numpy.ndarray, shape (2,)
        Bd of :func:`discretize`.
    """
    for i in range(state.shape[0]):
        y, yd = state[i, 0], state[i, 1]
        state[i, 0] = ad[0, 0] * y + ad[0, 1] * yd + bd[0] * command[i]
        state[i, 1] = ad[1, 0] * y + ad[1, 1] * yd + bd[1] * command[i]
