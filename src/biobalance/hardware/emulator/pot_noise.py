"""The potentiometers' errors in the emulator: noise and bias on every reading it serves.

A real potentiometer's reading wanders by a fraction of a degree from conversion to
conversion (wiper contact, supply ripple, the converter's own noise), and the twin models that
as ``[disturbances]`` ``sensor_noise_deg`` (Gaussian, fresh each sample, seeded) and
``sensor_bias_deg`` (constant). The emulator adds the same errors to the true angle before the
board's converter rounds it (:meth:`biobalance.hardware.sensors.Calibration.counts`), once per
reading served: the runner reads each potentiometer once per sample, so this is the twin's
"fresh each sample" over a serial line. A sensor offset of the physical robot (``emulate
--physical``) is in the hardware file's calibration instead (``physical_hardware``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from biobalance.hardware.sensors import Calibration

__all__ = [
    "PotNoise",
]


class PotNoise:
    """Gaussian noise and a constant bias per joint, added to each reading.

    Parameters
    ----------
    noise_deg : sequence of 3 float
        Standard deviation per joint (ankle, knee, hip) [deg]; 0 adds none.
    bias_deg : sequence of 3 float, optional
        Constant error per joint [deg].
    seed : int, optional
        Seed of the noise's generator (``numpy.random.default_rng``).

    Raises
    ------
    ValueError
        A negative or non-finite standard deviation, or not three of either.
    """

    def __init__(
        self, noise_deg: Sequence[float], bias_deg: Sequence[float] = (0.0, 0.0, 0.0), seed: int = 0
    ) -> None:
        self.noise_deg = np.asarray(noise_deg, dtype=float)
        self.bias_deg = np.asarray(bias_deg, dtype=float)
        if self.noise_deg.shape != (3,) or self.bias_deg.shape != (3,):
            raise ValueError("pot noise: give three values (ankle, knee, hip)")
        if not np.all(np.isfinite(self.noise_deg)) or np.any(self.noise_deg < 0):
            raise ValueError("pot noise: standard deviations must be finite and >= 0")
        if not np.all(np.isfinite(self.bias_deg)):
            raise ValueError("pot noise: biases must be finite")
        self._rng = np.random.default_rng(seed)

    @property
    def active(self) -> bool:
        """Whether it changes any reading."""
        return bool(np.any(self.noise_deg > 0) or np.any(self.bias_deg != 0))

    def counts(self, joint: int, q_rad: float, cal: Calibration, top: int) -> int:
        """What one reading of a joint's potentiometer gives: its converter's counts.

        Parameters
        ----------
        joint : int
            0 ankle, 1 knee, 2 hip.
        q_rad : float
            The joint's true angle [rad].
        cal : Calibration
            The potentiometer's calibration (degrees -> counts).
        top : int
            The converter's largest count.

        Returns
        -------
        int
            ``cal.counts(degrees(q) + bias + noise * N(0, 1))``, a fresh draw per call,
            rounded and clamped to 0..top.
        """
        sigma = self.noise_deg[joint]
        noise = sigma * self._rng.standard_normal() if sigma > 0 else 0.0
        counts = cal.counts(math.degrees(q_rad) + float(self.bias_deg[joint]) + float(noise))
        return int(min(top, max(0, round(float(counts)))))
