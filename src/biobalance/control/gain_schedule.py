"""The gain multiplier of the paper's Eq. 4 (Section 2.1.2, Fig. 3).

    G(x) = 0.5 * |tanh(a (x + c)) + tanh(a (x - c))|

with ``x`` the joint's error in **degrees**, ``a = 2 pi`` per degree and ``c = 0.5`` degree. G is
0 at zero error, 0.5 at +-c and ~1 beyond +-1 degree: low gain near upright lets the muscles
go slack so the robot sways instead of freezing [paper 2.1.2].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["gain_multiplier", "gain_multiplier_deg"]


@njit(cache=True)
def gain_multiplier(
    error_rad: np.ndarray, slope_per_deg: float, half_width_deg: float, out: np.ndarray
) -> None:
    """Write the gain multiplier G of each joint (paper Eq. 4, SPEC 3).

    G(x) = 0.5 |tanh(a (x + c)) + tanh(a (x - c))| with x the error in degrees.

    Parameters
    ----------
    error_rad : numpy.ndarray, shape (n,)
        Each joint's error e [rad] (converted to degrees here).
    slope_per_deg : float
        The slope a [1/deg] (2 pi).
    half_width_deg : float
        The half width c [deg] (0.5).
    out : numpy.ndarray, shape (n,)
        Receives G, dimensionless in [0, 1].
    """
    for j in range(error_rad.shape[0]):
        x = math.degrees(error_rad[j])
        out[j] = 0.5 * abs(
            math.tanh(slope_per_deg * (x + half_width_deg))
            + math.tanh(slope_per_deg * (x - half_width_deg))
        )


def gain_multiplier_deg(
    x_deg: np.ndarray | float, slope_per_deg: float = 2 * math.pi, half_width_deg: float = 0.5
) -> np.ndarray:
    """The gain multiplier of Eq. 4 on errors in degrees (for plots and checks):
    :func:`gain_multiplier`, the controller's own, on ``radians(x_deg)``.

    Parameters
    ----------
    x_deg : float or numpy.ndarray
        Errors x [deg].
    slope_per_deg : float, optional
        The slope a [1/deg] (default 2 pi, the paper's).
    half_width_deg : float, optional
        The half width c [deg] (default 0.5, the paper's).

    Returns
    -------
    numpy.ndarray
        G(x), dimensionless, the shape of ``x_deg``.
    """
    x = np.asarray(x_deg, dtype=float)
    out = np.empty(x.size)
    gain_multiplier(np.radians(x).ravel(), slope_per_deg, half_width_deg, out)
    return out.reshape(x.shape)[()]
