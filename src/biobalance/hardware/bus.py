"""The servo bus: the one interface every vendor's servo-controller driver implements.

A *servo bus* is one serial line and the servo controllers on it. Each vendor module
(:mod:`biobalance.hardware.pololu.maestro`, :mod:`biobalance.hardware.pololu.ssc`) subclasses
:class:`ServoBus`; the hardware loop (:mod:`biobalance.hardware.link`) and the serial budget
(:mod:`biobalance.hardware.budget`) use only this interface, and
:mod:`biobalance.hardware.boards` picks the driver a hardware file's boards need. Another
controller means one new vendor module and one branch in :mod:`~biobalance.hardware.boards`.

The contract every driver keeps (tested per vendor in tests/hardware/test_pololu.py):

* a servo is addressed by a *key*, an integer the vendor defines (a Maestro channel, an
  8-servo controller's servo number);
* only keys given pulse limits can be commanded; a key without limits, or a NaN target, is
  refused (ValueError naming it) before anything is sent;
* a target outside its limits is clamped to the limit and counted in ``clamped``; the limits
  are checked against the wire's resolution, so the value *sent*, not only the value asked
  for, lies inside them;
* switching a servo off (no pulses) is the one command outside the limits, and exists only
  where the protocol has it (:meth:`ServoBus.can_switch_off`).

Also here: the functions the drivers share to keep that contract (:class:`GridLimits`,
:func:`target_pulses`, ...) and the UART arithmetic (:func:`serial_load`).
"""

from __future__ import annotations

import abc
import math
import operator
from collections.abc import Iterable, Mapping, Sequence
from typing import ClassVar, Protocol

import numpy as np

__all__ = [
    "BITS_PER_BYTE",
    "DEVICE_CHECK_S",
    "BusError",
    "BusTimeoutError",
    "GridLimits",
    "NullPort",
    "SerialPort",
    "ServoBus",
    "UnsupportedCommandError",
    "check_limits",
    "checked_int",
    "nearest_units",
    "pulse_units",
    "serial_load",
    "target_pulses",
    "write_all",
]

BITS_PER_BYTE = 10  # a UART byte at 8N1: start bit, 8 data bits, stop bit
#: [estimate] How often a run reads the servo controller's error register [s]
#: (:meth:`ServoBus.device_errors`; "check errors continuously", Pololu's Maestro guide,
#: 5.e "Get Errors"): a fifth of the ~0.5 s a fall of the robot takes, for a few bytes each.
DEVICE_CHECK_S = 0.1


class BusError(Exception):
    """A servo controller did not do what was asked (bad reply, short write...)."""


class BusTimeoutError(BusError, TimeoutError):
    """No reply, or a short one, within the port's read timeout."""


class UnsupportedCommandError(BusError):
    """The bus's protocol has no such command (e.g. switching a servo off in Mini SSC)."""


class SerialPort(Protocol):
    """What the drivers use of a ``serial.Serial``: ``write``, ``read``, ``read_until``,
    ``reset_input_buffer`` and ``timeout`` [s] (None: reads wait forever).

    pyserial's ports have them all; a port of another kind derives from this class and gets
    :meth:`read_until` and :meth:`reset_input_buffer` from :meth:`read` and a port without an
    input buffer.
    """

    timeout: float | None = None

    def write(self, data: bytes) -> int | None:
        """Send bytes.

        Parameters
        ----------
        data : bytes
            What to send.

        Returns
        -------
        int or None
            How many went out (None: all, for ports that do not say).
        """
        ...

    def read(self, size: int = 1) -> bytes:
        """Receive bytes.

        Parameters
        ----------
        size : int
            How many to wait for.

        Returns
        -------
        bytes
            Up to ``size`` bytes, fewer once the read timeout passes.
        """
        ...

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes:
        """Receive bytes up to and including ``expected``, as pyserial's ``read_until``.

        Parameters
        ----------
        expected : bytes
            The terminator.
        size : int, optional
            The most bytes to take [B] (None: no limit).

        Returns
        -------
        bytes
            What came, ending in ``expected`` unless ``size`` bytes came first or a read
            timed out (by default one :meth:`read` of a byte at a time).
        """
        out = bytearray()
        while not out.endswith(expected) and (size is None or len(out) < size):
            b = self.read(1)
            if not b:
                break
            out += b
        return bytes(out)

    def reset_input_buffer(self) -> None:
        """Drop what was received and not read yet (by default: a port with no buffer)."""


class NullPort(SerialPort):
    """A port that accepts every byte and answers nothing: for counting what a driver sends.

    Attributes
    ----------
    timeout : float
        Read timeout [s], 0.1 (never waited on: :meth:`read` answers at once).
    """

    timeout = 0.1

    def write(self, data: bytes) -> int:
        return len(data)  # every byte "went out", and is dropped

    def read(self, size: int = 1) -> bytes:
        return b""  # nothing ever answers


def serial_load(bytes_per_update: int, rate_hz: float, baud: int) -> float:
    """Fraction of a line's capacity that periodic updates use.

    Parameters
    ----------
    bytes_per_update : int
        Bytes sent per update.
    rate_hz : float
        Updates per second [Hz].
    baud : int
        Line speed [bit/s]; 10 bits a byte (8N1).

    Returns
    -------
    float
        ``bytes_per_update * rate_hz * 10 / baud``; above 1 the line cannot keep up.
    """
    if baud <= 0:
        raise ValueError(f"baud must be > 0, got {baud}")
    return bytes_per_update * rate_hz * BITS_PER_BYTE / baud


def write_all(port: SerialPort, data: bytes, error: type[BusError] = BusError) -> bytes:
    """Write ``data`` to ``port`` (nothing for empty data).

    Parameters
    ----------
    port : SerialPort
        The line.
    data : bytes
        What to send.
    error : type[BusError]
        Raised on a short write (the vendor's error class).

    Returns
    -------
    bytes
        ``data``.
    """
    if data:
        n = port.write(data)
        if n is not None and n != len(data):
            raise error(f"short write: {n} of {len(data)} bytes went out")
    return data


def checked_int(name: str, value: object, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi] (a field of a packet, a count).

    Parameters
    ----------
    name : str
        What the value is, for the error message.
    value : object
        Anything ``operator.index`` accepts except a bool.
    lo, hi : int
        Inclusive bounds.

    Returns
    -------
    int
        The value.

    Raises
    ------
    TypeError
        Not an integer (or a bool).
    ValueError
        Outside [lo, hi].
    """
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, not {value!r}")
    try:
        v = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise TypeError(f"{name} must be an integer, not {value!r}") from None
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {v}")
    return v


def pulse_units(name: str, pulse_us: float, per_us: int, lo: int, hi: int) -> int:
    """A pulse width as the nearest count of ``1/per_us`` microseconds, refused outside [lo, hi].

    Parameters
    ----------
    name : str
        What the value is, for the error message.
    pulse_us : float
        Pulse width [us].
    per_us : int
        Units per microsecond of the wire's grid (4: quarter-us, 2: half-us).
    lo, hi : int
        The units the wire can carry, inclusive.

    Returns
    -------
    int
        ``round(pulse_us * per_us)`` (ties to even).

    Raises
    ------
    ValueError
        Not finite, or rounds outside [lo, hi].
    """
    p = float(pulse_us)
    if not math.isfinite(p):
        raise ValueError(f"{name} must be finite, got {pulse_us!r}")
    u = round(p * per_us)
    if not lo <= u <= hi:
        raise ValueError(
            f"{name} {p:g} us is outside {lo / per_us:g}..{hi / per_us:g} us "
            f"({u} units of 1/{per_us} us)"
        )
    return u


def nearest_units(pulse_us: float, per_us: int, lo: int, hi: int) -> int:
    """A pulse width as the nearest count of ``1/per_us`` microseconds, clamped into [lo, hi].

    Parameters
    ----------
    pulse_us : float
        Pulse width [us], finite.
    per_us : int
        Units per microsecond of the wire's grid.
    lo, hi : int
        The units allowed, inclusive.

    Returns
    -------
    int
        ``min(hi, max(lo, round(pulse_us * per_us)))`` (ties to even).
    """
    return min(hi, max(lo, round(pulse_us * per_us)))


def check_limits(key: int, lo: float, hi: float) -> tuple[float, float]:
    """One servo's pulse limits, as floats, refused unless finite with ``lo <= hi``.

    Parameters
    ----------
    key : int
        The servo's key on its bus, for the error message.
    lo, hi : float
        Lowest and highest pulse [us].

    Returns
    -------
    tuple of float
        ``(lo, hi)`` [us].
    """
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(
            f"channel {key}: pulse limits must be finite with min <= max, got ({lo!r}, {hi!r})"
        )
    return lo, hi


def target_pulses(targets: Mapping[int, float], keys: Sequence[int]) -> np.ndarray:
    """The targets of ``keys`` as an array for a driver's encoder, a NaN refused.

    Parameters
    ----------
    targets : Mapping[int, float]
        ``{key: pulse_us}`` [us].
    keys : sequence of int
        The keys, in the order wanted.

    Returns
    -------
    numpy.ndarray of float
        ``targets[k]`` for each key [us].

    Raises
    ------
    ValueError
        A target is NaN (naming its key).
    """
    pulses = np.array([float(targets[k]) for k in keys])
    for k, x in zip(keys, pulses, strict=True):
        if math.isnan(x):
            raise ValueError(f"channel {k}: target is NaN")
    return pulses


class GridLimits:
    """Per-servo pulse limits on a wire's grid of ``per_us`` units per microsecond.

    Each servo's limits [lo, hi] us become the units ``ceil(lo * per_us)..floor(hi * per_us)``,
    so a target rounded to the grid and clamped to those units never lies outside [lo, hi].

    Parameters
    ----------
    limits : Mapping[int, tuple[float, float]]
        ``{key: (min_us, max_us)}``.
    per_us : int
        Units per microsecond (4 for quarter-us, 2 for half-us).
    umin, umax : int
        The units the wire can carry, inclusive.
    what : str
        The wire's name for the error message ("a Maestro target").

    Attributes
    ----------
    us : dict[int, tuple[float, float]]
        The limits [us].
    units : dict[int, tuple[int, int]]
        The limits in grid units.
    """

    def __init__(
        self,
        limits: Mapping[int, tuple[float, float]],
        per_us: int,
        umin: int,
        umax: int,
        what: str,
    ) -> None:
        self.per_us = per_us
        self.us: dict[int, tuple[float, float]] = {}
        self.units: dict[int, tuple[int, int]] = {}
        for key, (lo, hi) in limits.items():
            lo, hi = check_limits(key, lo, hi)
            # exact: per_us is a power of two, so lo * per_us has no rounding error
            ulo, uhi = math.ceil(lo * per_us), math.floor(hi * per_us)
            if ulo < umin or uhi > umax:
                raise ValueError(
                    f"channel {key}: limits {lo:g}..{hi:g} us are outside what {what} can send "
                    f"({umin / per_us:g}..{umax / per_us:g} us)"
                )
            if ulo > uhi:
                raise ValueError(
                    f"channel {key}: no {1 / per_us:g} us step lies in {lo:g}..{hi:g} us"
                )
            self.us[key] = (lo, hi)
            self.units[key] = (ulo, uhi)


class ServoBus(abc.ABC):
    """One serial line of servo controllers, as every vendor driver presents it.

    Subclasses set :attr:`port`, :attr:`clamped` and ``_limits_us`` (``{key: (min_us,
    max_us)}``), and implement :meth:`frame`, :meth:`can_switch_off`, :meth:`off` and
    :meth:`bytes_per_update`; a bus that can read positions overrides
    :attr:`can_read_position` and :meth:`read_position`, one with an error register
    :meth:`device_errors`.

    Attributes
    ----------
    port : SerialPort
        The line.
    clamped : int
        Targets clamped into their limits so far.
    error : type[BusError]
        What this driver raises when the controller misbehaves.
    key_name : str
        The vendor's word for a key, in messages ("channel", "servo").
    """

    error: ClassVar[type[BusError]] = BusError
    key_name: ClassVar[str] = "servo"
    port: SerialPort
    clamped: int
    _limits_us: dict[int, tuple[float, float]]

    @property
    def limits(self) -> dict[int, tuple[float, float]]:
        """``{key: (min_us, max_us)}`` [us]: the servos this bus may command."""
        return dict(self._limits_us)

    @abc.abstractmethod
    def frame(self, targets: Mapping[int, float]) -> bytes:
        """The bytes that set ``targets``, limits applied (adds to :attr:`clamped`).

        Parameters
        ----------
        targets : Mapping[int, float]
            ``{key: pulse_us}`` [us].

        Returns
        -------
        bytes
            What :meth:`set_pulses` would send.
        """

    def frame_plan(self, keys: Sequence[int]) -> np.ndarray:
        """The plan the vendor's compiled encoder follows to write a running frame of these
        servos' targets (what :meth:`frame` calls; the runner's compiled step calls it too).

        Parameters
        ----------
        keys : sequence of int
            Servos with limits, in the order of the pulses to be encoded.

        Returns
        -------
        numpy.ndarray
            One row per servo in frame order (the columns: the vendor's encoder), shared: do
            not write to it. NotImplementedError for a bus without a compiled encoder.
        """
        raise NotImplementedError(f"{type(self).__name__} has no compiled encoder")

    def set_pulses(self, targets: Mapping[int, float]) -> bytes:
        """Send the targets, each clamped into its limits.

        Parameters
        ----------
        targets : Mapping[int, float]
            A pulse [us] per servo key, as for :meth:`frame`.

        Returns
        -------
        bytes
            The bytes written. ValueError (nothing sent) for a key without limits or a NaN.
        """
        return self._write(self.frame(targets))

    @abc.abstractmethod
    def can_switch_off(self, key: int) -> bool:
        """Whether :meth:`off` can stop the pulses of servo ``key``.

        Parameters
        ----------
        key : int
            A servo with limits.

        Returns
        -------
        bool
            False where the protocol has no such command.
        """

    @abc.abstractmethod
    def off(self, key: int) -> bytes:
        """Stop the pulses of servo ``key`` (it goes limp).

        Parameters
        ----------
        key : int
            The servo to switch off (one with limits).

        Returns
        -------
        bytes
            The bytes written. UnsupportedCommandError where :meth:`can_switch_off` is False.
        """

    @property
    def can_read_position(self) -> bool:
        """Whether :meth:`read_position` is available on this bus."""
        return False

    def read_position(self, channel: int) -> int:
        """A channel's position or analog reading, as the controller reports it.

        Parameters
        ----------
        channel : int
            The controller's channel.

        Returns
        -------
        int
            The raw reading (units per vendor). UnsupportedCommandError by default.
        """
        raise UnsupportedCommandError(f"{type(self).__name__} cannot read positions")

    def device_errors(self) -> list[str] | None:
        """The controller's own error register, read (and so cleared, where the vendor's
        controller clears it on a read).

        Returns
        -------
        list of str or None
            The names of the errors it holds (empty: none); None, the default, where the
            controller keeps no register to read.
        """
        return None

    @abc.abstractmethod
    def bytes_per_update(self, n_servos: int | None = None) -> int:
        """Bytes :meth:`set_pulses` sends to update the first servos, once running.

        Parameters
        ----------
        n_servos : int, optional
            How many of the servos with limits (in key order); all by default.

        Returns
        -------
        int
            Bytes per update [B].
        """

    def _first_keys(self, n_servos: int | None) -> list[int]:
        """The first ``n_servos`` keys with limits, in key order (all for None)."""
        keys = sorted(self._limits_us)
        n = len(keys) if n_servos is None else checked_int("n_servos", n_servos, 0, len(keys))
        return keys[:n]

    def _refuse_unknown(self, keys: Iterable[int]) -> None:
        """Refuse (ValueError naming it) the first key that is not an int or has no limits."""
        what = self.key_name
        for key in keys:
            if isinstance(key, bool) or not isinstance(key, int):
                raise ValueError(f"{what} {key!r}: not an integer {what} number")
            if key not in self._limits_us:
                raise ValueError(
                    f"{what} {key}: no pulse limits are configured for it; refusing to command it"
                )

    def _write(self, data: bytes) -> bytes:
        """Write ``data`` to :attr:`port`; :attr:`error` on a short write."""
        return write_all(self.port, data, self.error)
