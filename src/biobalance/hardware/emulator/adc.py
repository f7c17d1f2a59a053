"""The emulated "other A/D hardware": ``source = "adc"`` potentiometers on a line of their own.

The paper's potentiometers were read by a UEI board [paper 2.2]; the emulator serves such
readings on a second pty, ``<link>.adc`` (:func:`adc_link_path`), in the ASCII line protocol
of :class:`AdcHandler` (ours: the paper's board sits on a PCI bus, not a serial line).
"""

from __future__ import annotations

from pathlib import Path

from biobalance.config.params import JOINTS
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.emulator.handler import RobotPhysics
from biobalance.hardware.emulator.maestro_board import _calibration
from biobalance.hardware.emulator.pot_noise import PotNoise

__all__ = [
    "ADC_LINE_MAX_BYTES",
    "AdcHandler",
    "adc_link_path",
]


#: [estimate] A request line longer than this is discarded (a request is ~10 bytes).
ADC_LINE_MAX_BYTES = 64


class AdcHandler:
    """The "other A/D hardware" (``source = "adc"`` potentiometers) on a line of its own.

    Protocol (ASCII lines, ours: see the module's docstring):

    * request ``r`` followed by channel numbers, each after one space, ending in ``\\n``
      (a ``\\r`` before it is ignored): ``r 0 1 2\\n``. A bare ``r\\n`` names every channel
      from 0 to the highest configured one.
    * reply: the named channels' raw readings, decimal, separated by single spaces, ending
      in ``\\n``: ``11878 11902 11870\\n``. A channel with no potentiometer reads 0.
    * anything else (unknown request, bad number, a line over :data:`ADC_LINE_MAX_BYTES`):
      the reply ``?\\n``, counted in :attr:`errors`.

    Parameters
    ----------
    hw : HardwareConfig
        Its ``source = "adc"`` potentiometers: channel, calibration and ``counts_max`` (which
        the hardware file must give for an A/D input); readings are clamped to 0..counts_max.
    robot : RobotPhysics
        Gives the joint angles ``q`` [rad].
    pot_noise : PotNoise, optional
        Noise and bias added to each reading (default: exact readings).
    lose_after : int, optional
        A flaky line: after this many replies, every other reply is lost (never sent).
        None: every request is answered.

    Attributes
    ----------
    errors : int
        Malformed requests.
    lost : int
        Replies lost on purpose (``lose_after``).
    """

    def __init__(
        self,
        hw: HardwareConfig,
        robot: RobotPhysics,
        pot_noise: PotNoise | None = None,
        lose_after: int | None = None,
    ) -> None:
        self.lose_after = lose_after
        self.lost = 0
        self._answered = 0
        self.robot = robot
        self.pot_noise = pot_noise or PotNoise((0.0, 0.0, 0.0))  # exact readings
        self.pots = {
            p.channel: (
                JOINTS.index(p.joint),
                _calibration(p),
                p.full_scale,
            )
            for p in hw.potentiometers
            if p.source == "adc"
        }
        self.n_channels = max(self.pots, default=-1) + 1
        self.errors = 0
        self._line = bytearray()
        self._overlong = False

    def reading(self, channel: int) -> int:
        """The raw reading of one channel now.

        Parameters
        ----------
        channel : int
            The converter's channel.

        Returns
        -------
        int
            Counts, 0..counts_max (0 for a channel with no potentiometer).
        """
        if channel not in self.pots:
            return 0
        joint, cal, top = self.pots[channel]
        return self.pot_noise.counts(joint, self.robot.q[joint], cal, top)

    def feed_replies(self, data: bytes) -> list[bytes]:
        """Answer every complete request line.

        Parameters
        ----------
        data : bytes
            What the client sent.

        Returns
        -------
        list of bytes
            One reply line per request.
        """
        out: list[bytes] = []
        for b in data:
            if b != 0x0A:
                if len(self._line) >= ADC_LINE_MAX_BYTES:
                    self._overlong = True
                else:
                    self._line.append(b)
                continue
            line, overlong = bytes(self._line).rstrip(b"\r"), self._overlong
            self._line.clear()
            self._overlong = False
            reply = b"?\n" if overlong else self._answer(line)
            self._answered += 1
            if self.lose_after is not None and self._answered > self.lose_after:
                if (self._answered - self.lose_after) % 2:
                    self.lost += 1
                    continue
            out.append(reply)
        return out

    def _answer(self, line: bytes) -> bytes:
        parts = line.split(b" ")
        if parts[0] != b"r":
            self.errors += 1
            return b"?\n"
        if len(parts) == 1:
            channels = list(range(self.n_channels))
        else:
            if not all(p.isdigit() and len(p) <= 3 for p in parts[1:]):
                self.errors += 1
                return b"?\n"
            channels = [int(p) for p in parts[1:]]
        return (" ".join(str(self.reading(c)) for c in channels) + "\n").encode()


def adc_link_path(link: Path) -> Path:
    """Where the emulator serves the "adc" potentiometers, beside the servo line's link.

    Parameters
    ----------
    link : Path
        The servo line's symlink (``--link``).

    Returns
    -------
    Path
        ``<link>.adc`` (``/tmp/robot.tty`` -> ``/tmp/robot.tty.adc``).
    """
    return link.with_name(link.name + ".adc")
