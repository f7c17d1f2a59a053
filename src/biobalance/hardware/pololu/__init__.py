"""Pololu servo controllers: byte-exact encoders, incremental decoders and drivers.

- :mod:`.maestro`  the Pololu Maestro (Micro 6 / Mini 12, 18, 24): compact and Pololu
  protocols, Set Multiple Targets, Get Position (analog inputs), Get Errors; :class:`Maestro`
- :mod:`.ssc`      the Pololu Serial 8-Servo Controller, Mini SSC II mode and Pololu mode,
  several boards on one line; :class:`SscChain`, :class:`SscBoard`
- :mod:`.wire`     what the two share: 7-bit data, the Mini SSC II command both speak, 2-byte
  replies, errors, the decoder base, the frame plan their compiled encoders follow

The drivers implement :class:`biobalance.hardware.bus.ServoBus` over a pyserial port
(``serial.Serial`` or alike); the decoders are what the emulator uses to understand a client.
Everything public in the submodules is also importable from here.

Sources, cited per command as:

[MAESTRO] *Pololu Maestro Servo Controller User's Guide*, Pololu Corporation (pololu.com/docs/0J40):
    5.c "Command Protocols" (compact, Pololu and Mini SSC protocols; the 0xAA start byte, the
    device number, default 12), 5.e "Serial Servo Commands", 5.f "Serial Script Commands",
    4.b/4.e "Errors" (the bits of the error register).
[SSC] *Pololu Serial 8-Servo Controller User's Guide* (the same command set as the
    *Pololu Micro Serial Servo Controller User's Guide*): "Mini SSC II mode" and "Pololu mode",
    with its "Command 0: Set Parameters" ... "Command 5: Set Neutral", and the servo-number
    setting that lets several boards share one line.
[FORUM] Pololu staff answers on forum.pololu.com that restate [SSC] with numbers:
    "Pololu protocol - 8 servo serial controller" and "Pololu mode for servo controller" (what
    commands 2-5 do; 8-bit step = range x 0.5 us), "Understanding Pololu Mode" (absolute range
    500-5500), "Setting Servo Numbers" (servo-number blocks), "New user, just need a few pointers"
    (the Set Parameters data byte 0x4F), "Micro servo controller" (Mini SSC cannot switch servos
    off; servo number + 8 gives the 180-degree range), "Pololu Micro Serial Servo Controller - 180
    degrees" (Mini SSC pulses span 500-2500 us).
"""

from __future__ import annotations

from biobalance.hardware.bus import serial_load
from biobalance.hardware.pololu import maestro, ssc, wire
from biobalance.hardware.pololu.maestro import *  # noqa: F403
from biobalance.hardware.pololu.ssc import *  # noqa: F403
from biobalance.hardware.pololu.wire import *  # noqa: F403

__all__ = [*maestro.__all__, *ssc.__all__, *wire.__all__, "serial_load", "wire"]
