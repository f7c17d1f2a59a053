"""The Maestro's settings over its native USB interface (pyusb): the device-side watchdog.

A Maestro keeps its settings (serial mode, baud rate, serial timeout, each channel's home,
min and max) in its own memory; the Maestro Control Center and ``UscCmd`` set them over USB
with vendor control requests. This module does the same for what the robot's safety needs
(``biobalance maestro-settings``): with a serial timeout on and every channel's home "off",
the Maestro itself switches the servos off if the host stops talking (killed, cable pulled).

The requests and parameters, from Pololu's USB SDK (``Maestro/protocol.h``, ``Usc.cs``) and
the Maestro User's Guide [MAESTRO 4.b "Channel Settings", 4.d "Serial Settings"]:

* vendor request GET_PARAMETER (0x81), device-to-host (bmRequestType 0xC0), wValue 0,
  wIndex = parameter id, wLength = its size (1 or 2 bytes, little-endian);
* vendor request SET_PARAMETER (0x82), host-to-device (0x40), wValue = the value,
  wIndex = parameter id + 256 x its size in bytes, no data;
* REINITIALIZE (0x90), host-to-device: the new settings take effect;
* parameters: SERIAL_MODE 3 (1 byte: 0 USB dual port, 1 USB chained, 2 UART detect baud,
  3 UART fixed baud), SERIAL_FIXED_BAUD_RATE 4 (2 bytes, the UART's SPBRG: 12 MHz / baud - 1),
  SERIAL_TIMEOUT 6 (2 bytes, units of 10 ms, 0 = off), and per channel c, 9 bytes apart from
  SERVO0_HOME 30 (2 bytes, quarter-us; 0 = off, 1 = ignore), SERVO0_MIN 32 and SERVO0_MAX 33
  (1 byte each, units of 64 quarter-us = 16 us);
* USB vendor id 0x1FFB, product ids 0x0089/0x008A/0x008B/0x008C for the Micro Maestro 6 and
  the Mini Maestro 12/18/24.

The device is anything with pyusb's ``ctrl_transfer(bmRequestType, bRequest, wValue, wIndex,
data_or_wLength)``, so tests drive a fake one built from the same table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from biobalance.config.errors import InputError
from biobalance.config.extras import require

__all__ = [
    "BAUD_CLOCK_HZ",
    "CHANNEL_PARAMETER_STRIDE",
    "HOME_IGNORE",
    "HOME_OFF",
    "LIMIT_UNIT_US",
    "PARAMETER_SERIAL_FIXED_BAUD_RATE",
    "PARAMETER_SERIAL_MODE",
    "PARAMETER_SERIAL_TIMEOUT",
    "PARAMETER_SERVO0_HOME",
    "PARAMETER_SERVO0_MAX",
    "PARAMETER_SERVO0_MIN",
    "PRODUCT_CHANNELS",
    "REQUEST_GET_PARAMETER",
    "REQUEST_REINITIALIZE",
    "REQUEST_SET_PARAMETER",
    "SERIAL_MODES",
    "TIMEOUT_UNIT_S",
    "VENDOR_ID",
    "ChannelSettings",
    "MaestroSettings",
    "MaestroUsb",
    "baud_from_spbrg",
    "spbrg_from_baud",
]

VENDOR_ID = 0x1FFB  # Pololu
PRODUCT_CHANNELS = {0x0089: 6, 0x008A: 12, 0x008B: 18, 0x008C: 24}

REQUEST_GET_PARAMETER = 0x81
REQUEST_SET_PARAMETER = 0x82
REQUEST_REINITIALIZE = 0x90
_VENDOR_IN, _VENDOR_OUT = 0xC0, 0x40  # bmRequestType: vendor, device; IN / OUT

PARAMETER_SERIAL_MODE = 3  # 1 byte
PARAMETER_SERIAL_FIXED_BAUD_RATE = 4  # 2 bytes
PARAMETER_SERIAL_TIMEOUT = 6  # 2 bytes
PARAMETER_SERVO0_HOME = 30  # 2 bytes
PARAMETER_SERVO0_MIN = 32  # 1 byte
PARAMETER_SERVO0_MAX = 33  # 1 byte
CHANNEL_PARAMETER_STRIDE = 9  # bytes of settings per channel

SERIAL_MODES = {0: "usb-dual-port", 1: "usb-chained", 2: "uart-detect-baud", 3: "uart-fixed-baud"}
TIMEOUT_UNIT_S = 0.01
LIMIT_UNIT_US = 16.0  # 64 quarter-microseconds
HOME_OFF, HOME_IGNORE = 0, 1
BAUD_CLOCK_HZ = 12_000_000  # the UART's clock: SPBRG = clock / baud - 1


def spbrg_from_baud(baud: int) -> int:
    """The SERIAL_FIXED_BAUD_RATE value for a baud rate (nearest divider).

    Parameters
    ----------
    baud : int
        [bit/s], > 0.

    Returns
    -------
    int
        ``round(12 MHz / baud) - 1``.
    """
    return round(BAUD_CLOCK_HZ / baud) - 1


def baud_from_spbrg(spbrg: int) -> int:
    """The baud rate a SERIAL_FIXED_BAUD_RATE value gives (0: none set).

    Parameters
    ----------
    spbrg : int
        The stored divider.

    Returns
    -------
    int
        ``round(12 MHz / (spbrg + 1))`` [bit/s], 0 for 0.
    """
    return 0 if spbrg == 0 else round(BAUD_CLOCK_HZ / (spbrg + 1))


@dataclass(frozen=True)
class ChannelSettings:
    """One channel's safety settings.

    Parameters
    ----------
    home_us : float or None
        Where an error or the serial timeout sends it [us]; 0: off (no pulses); None: ignore
        (it keeps its pulse).
    min_us, max_us : float
        The Maestro's own target limits [us] (16 us steps).
    """

    home_us: float | None
    min_us: float
    max_us: float


@dataclass(frozen=True)
class MaestroSettings:
    """The settings ``maestro-settings`` reads and writes.

    Parameters
    ----------
    serial_mode : str
        One of :data:`SERIAL_MODES`' names.
    baud : int
        The fixed baud rate [bit/s] (0: none set).
    serial_timeout_s : float
        0: off.
    channels : dict
        ``{channel: ChannelSettings}``.
    """

    serial_mode: str
    baud: int
    serial_timeout_s: float
    channels: dict[int, ChannelSettings] = field(default_factory=dict)


class MaestroUsb:
    """A Maestro's settings over USB.

    Parameters
    ----------
    device : object
        A pyusb device (``usb.core.Device``) or anything with its ``ctrl_transfer``.
    channels : int
        6, 12, 18 or 24.
    """

    def __init__(self, device, channels: int) -> None:
        self.device = device
        self.channels = channels

    @classmethod
    def find(cls, serial_number: str | None = None) -> MaestroUsb:
        """The Maestro on USB (the only one, or the one with that serial number).

        Parameters
        ----------
        serial_number : str, optional
            Its USB serial number (``lsusb -v``, or the Control Center).

        Returns
        -------
        MaestroUsb
            InputError (one line) if pyusb is missing, has no backend, or finds none or many.
        """
        core = require("usb.core", "hardware", "maestro-settings")
        try:
            found = list(core.find(find_all=True, idVendor=VENDOR_ID))
        except core.NoBackendError:
            raise InputError(
                "maestro-settings: pyusb has no USB backend (install libusb-1.0)"
            ) from None
        found = [d for d in found if d.idProduct in PRODUCT_CHANNELS]
        if serial_number is not None:
            found = [d for d in found if _serial(d) == serial_number]
        if len(found) != 1:
            which = f" with serial number {serial_number}" if serial_number else ""
            raise InputError(
                f"maestro-settings: {len(found)} Maestros found on USB{which}; need exactly one"
                + (" (give --serial-number)" if len(found) > 1 else "")
            )
        return cls(found[0], PRODUCT_CHANNELS[found[0].idProduct])

    # --- raw parameters ---------------------------------------------------------------------

    def get_raw(self, parameter: int, size: int) -> int:
        """GET_PARAMETER.

        Parameters
        ----------
        parameter : int
            The parameter id.
        size : int
            Its size, 1 or 2 bytes.

        Returns
        -------
        int
            The value (little-endian).
        """
        data = bytes(
            self.device.ctrl_transfer(_VENDOR_IN, REQUEST_GET_PARAMETER, 0, parameter, size)
        )
        if len(data) != size:
            raise InputError(
                f"maestro-settings: parameter {parameter}: {len(data)} of {size} bytes came back"
            )
        return int.from_bytes(data, "little")

    def set_raw(self, parameter: int, size: int, value: int) -> None:
        """SET_PARAMETER.

        Parameters
        ----------
        parameter, size, value : int
            The parameter and its size, as for :meth:`get_raw`; the value, 0 .. 256**size - 1.
        """
        if not 0 <= value < 256**size:
            raise ValueError(f"parameter {parameter}: {value} does not fit {size} byte(s)")
        self.device.ctrl_transfer(
            _VENDOR_OUT, REQUEST_SET_PARAMETER, value, parameter + (size << 8), None
        )

    def reinitialize(self) -> None:
        """REINITIALIZE: the written settings take effect."""
        self.device.ctrl_transfer(_VENDOR_OUT, REQUEST_REINITIALIZE, 0, 0, None)

    # --- settings ---------------------------------------------------------------------------

    def _channel_parameter(self, base: int, channel: int) -> int:
        if not 0 <= channel < self.channels:
            raise InputError(
                f"maestro-settings: channel {channel} is outside this {self.channels}-channel "
                "Maestro"
            )
        return base + CHANNEL_PARAMETER_STRIDE * channel

    def read(self, channels=None) -> MaestroSettings:
        """Read the settings.

        Parameters
        ----------
        channels : iterable of int, optional
            Which channels (default all).

        Returns
        -------
        MaestroSettings
            As the device holds them.
        """
        mode = self.get_raw(PARAMETER_SERIAL_MODE, 1)
        chans = {}
        for c in range(self.channels) if channels is None else channels:
            home = self.get_raw(self._channel_parameter(PARAMETER_SERVO0_HOME, c), 2)
            chans[c] = ChannelSettings(
                home_us=None if home == HOME_IGNORE else home / 4.0,
                min_us=LIMIT_UNIT_US
                * self.get_raw(self._channel_parameter(PARAMETER_SERVO0_MIN, c), 1),
                max_us=LIMIT_UNIT_US
                * self.get_raw(self._channel_parameter(PARAMETER_SERVO0_MAX, c), 1),
            )
        return MaestroSettings(
            serial_mode=SERIAL_MODES.get(mode, f"unknown ({mode})"),
            baud=baud_from_spbrg(self.get_raw(PARAMETER_SERIAL_FIXED_BAUD_RATE, 2)),
            serial_timeout_s=TIMEOUT_UNIT_S * self.get_raw(PARAMETER_SERIAL_TIMEOUT, 2),
            channels=chans,
        )

    def serial_timeout_s(self) -> float:
        """The serial timeout now [s] (0: off).

        Returns
        -------
        float
            SERIAL_TIMEOUT x 10 ms.
        """
        return TIMEOUT_UNIT_S * self.get_raw(PARAMETER_SERIAL_TIMEOUT, 2)

    def write(
        self,
        *,
        serial_mode: str | None = None,
        baud: int | None = None,
        serial_timeout_s: float | None = None,
        channels: dict[int, ChannelSettings] | None = None,
    ) -> None:
        """Write the settings given (None: leave as is), then reinitialize.

        Limits are widened to the 16 us grid (min rounded down, max up), so the Maestro never
        clips a pulse the hardware file allows.

        Parameters
        ----------
        serial_mode : str, optional
            A name of :data:`SERIAL_MODES`.
        baud : int, optional
            Fixed baud rate [bit/s].
        serial_timeout_s : float, optional
            0 (off) to 655.35 s, in 10 ms steps.
        channels : dict, optional
            ``{channel: ChannelSettings}``.
        """
        if serial_mode is not None:
            codes = {v: k for k, v in SERIAL_MODES.items()}
            if serial_mode not in codes:
                raise InputError(
                    f"maestro-settings: serial mode '{serial_mode}' is not one of "
                    f"{', '.join(codes)}"
                )
            self.set_raw(PARAMETER_SERIAL_MODE, 1, codes[serial_mode])
        if baud is not None:
            if not 200 <= baud <= 250_000:  # the UscCmd/Control Center range
                raise InputError(f"maestro-settings: baud {baud} is outside 200-250000")
            self.set_raw(PARAMETER_SERIAL_FIXED_BAUD_RATE, 2, spbrg_from_baud(baud))
        if serial_timeout_s is not None:
            units = round(serial_timeout_s / TIMEOUT_UNIT_S)
            if not 0 <= units <= 0xFFFF:
                raise InputError(
                    f"maestro-settings: serial timeout {serial_timeout_s:g} s is outside 0-655.35 s"
                )
            self.set_raw(PARAMETER_SERIAL_TIMEOUT, 2, units)
        for c, ch in (channels or {}).items():
            if ch.home_us is None:
                home = HOME_IGNORE
            else:
                home = round(4 * ch.home_us)
                if home in (HOME_IGNORE,) or not 0 <= home <= 0xFFFF:
                    raise InputError(f"maestro-settings: channel {c}: home {ch.home_us:g} us")
            lo = math.floor(ch.min_us / LIMIT_UNIT_US)
            hi = math.ceil(ch.max_us / LIMIT_UNIT_US)
            if not 0 <= lo <= hi <= 255:
                raise InputError(
                    f"maestro-settings: channel {c}: limits {ch.min_us:g}-{ch.max_us:g} us "
                    "are outside 0-4080 us"
                )
            self.set_raw(self._channel_parameter(PARAMETER_SERVO0_HOME, c), 2, home)
            self.set_raw(self._channel_parameter(PARAMETER_SERVO0_MIN, c), 1, lo)
            self.set_raw(self._channel_parameter(PARAMETER_SERVO0_MAX, c), 1, hi)
        self.reinitialize()


def _serial(device) -> str | None:
    try:
        return device.serial_number
    except (ValueError, OSError):  # no permission to read the string descriptor
        return None
