"""An emulated robot behind a pseudo-terminal: ``biobalance run`` can be tried with no hardware.

The emulator opens a pty pair and makes ``link`` a symlink to its slave end, so a client opens
``link`` exactly as it would open /dev/ttyACM0. It then runs in real time, every millisecond:

1. reads the bytes that arrived and decodes them with the configured protocol's decoder,
2. obeys them as the board would: a Maestro is :class:`MaestroState`, as its User's Guide
   [MAESTRO = Pololu Maestro Servo Controller User's Guide] defines it (the commands and
   sections: :mod:`~biobalance.hardware.emulator.maestro_board`),
3. queues the replies and writes them when the line can take them (:class:`OutputFifo`):
   a client that does not read its replies can never crash the emulator,
4. advances the robot's physics by one tick: any object with the
   :class:`~biobalance.sim.servo_robot.EmulatedRobot` interface (``command``, ``advance``,
   ``q``, ``powered``), given by the caller, so that this module needs no simulator.

Potentiometers read by "other A/D hardware" (``source = "adc"``, the paper's UEI board) are
served on a second pty, ``<link>.adc`` (:func:`adc_link_path`), in the line protocol of
:class:`AdcHandler`.

Closing the emulator (duration over, Ctrl-C, SIGTERM) closes the master end: the client then
sees its port fail, which is how the runner's lost-port handling is tested.

Settings read from the hardware file: board ``serial_timeout_s`` (not declared: 0, off, the
Maestro's factory default [MAESTRO 3 "Default Settings"]), servo ``home_us`` (0: off) and
potentiometer ``counts_max`` (the converter's largest reading). The hardware file has no speed
or acceleration limits: every channel starts unlimited, the factory default, until the host sets
them over the line.

Modules: :mod:`~biobalance.hardware.emulator.maestro_board` (the emulated Maestro),
:mod:`~biobalance.hardware.emulator.handler` (the servo line's bytes -> board and robot),
:mod:`~biobalance.hardware.emulator.adc` (the A/D line),
:mod:`~biobalance.hardware.emulator.pot_noise` (noise and bias on the readings) and
:mod:`~biobalance.hardware.emulator.server` (the pty loop, :func:`serve`). Every name in
``__all__`` is importable from ``biobalance.hardware.emulator`` itself.
"""

from __future__ import annotations

from biobalance.hardware.emulator import maestro_board
from biobalance.hardware.emulator.adc import (
    ADC_LINE_MAX_BYTES,
    AdcHandler,
    adc_link_path,
)
from biobalance.hardware.emulator.handler import LineHandler
from biobalance.hardware.emulator.maestro_board import *  # noqa: F403
from biobalance.hardware.emulator.pot_noise import PotNoise
from biobalance.hardware.emulator.server import OUTPUT_FIFO_BYTES, OutputFifo, open_link, serve

__all__ = [
    "ADC_LINE_MAX_BYTES",
    *maestro_board.__all__,
    "OUTPUT_FIFO_BYTES",
    "AdcHandler",
    "LineHandler",
    "OutputFifo",
    "PotNoise",
    "adc_link_path",
    "open_link",
    "serve",
]
