"""The Pololu Maestro (Micro 6, Mini 12/18/24): constants, encoders, decoder and driver.

Wire facts relied on [MAESTRO 5.c "Command Protocols", 5.e "Serial Servo Commands"]:

* A command byte has its most significant bit set, data bytes have it clear (7 bits each);
  the only exception is the Mini SSC command (0xFF), whose two data bytes may be 0-254
  (:mod:`biobalance.hardware.pololu.minissc`).
* Compact protocol: ``cmd, data...``. Pololu protocol: ``0xAA, device number, cmd & 0x7F,
  data...``; only the Maestro whose device number matches obeys, the other Pololu devices
  ignore it. With "detect baud rate" a lone 0xAA is the baud-rate indication byte.
* 14-bit quantities (targets, speeds) go **low 7 bits first, then bits 7-13**; targets are in
  quarter-microseconds and a target of 0 stops the pulses ("off").
* Replies (Get Position, Get Errors) are two full 8-bit bytes, **low byte first**. Get
  Position of an input channel answers its 10-bit reading, 0-1023 over 0-5 V; only channels
  0-11 of a Mini Maestro can be analog inputs [MAESTRO 5.e "Get Position"; 4.b "Channel
  Settings"].

Modules: :mod:`~biobalance.hardware.pololu.maestro.commands` (command bytes, constants,
encoders), :mod:`~biobalance.hardware.pololu.maestro.decoder` (:class:`MaestroDecoder`) and
:mod:`~biobalance.hardware.pololu.maestro.driver` (:class:`Maestro`). Every name in
``__all__`` is importable from ``biobalance.hardware.pololu.maestro`` itself.
"""

from __future__ import annotations

from biobalance.hardware.pololu.maestro.commands import (
    ADC_MAX,
    ANALOG_CHANNELS,
    GET_POSITION_BYTES,
    MAESTRO_DATA_BYTES,
    MAESTRO_DEFAULT_DEVICE,
    MAESTRO_GET_ERRORS,
    MAESTRO_GET_MOVING_STATE,
    MAESTRO_GET_POSITION,
    MAESTRO_GET_SCRIPT_STATUS,
    MAESTRO_GO_HOME,
    MAESTRO_MINISSC_NEUTRAL_US,
    MAESTRO_MINISSC_RANGE_US,
    MAESTRO_RESTART_SCRIPT,
    MAESTRO_RESTART_SCRIPT_PARAM,
    MAESTRO_SET_ACCELERATION,
    MAESTRO_SET_MULTIPLE_TARGETS,
    MAESTRO_SET_PWM,
    MAESTRO_SET_SPEED,
    MAESTRO_SET_TARGET,
    MAESTRO_STOP_SCRIPT,
    MAESTRO_TARGET_MAX,
    REPLY_BYTES,
    TARGET_STEP_US,
    TARGET_UNITS_PER_US,
    MaestroErrorBits,
    maestro_decode_errors,
    maestro_decode_position,
    maestro_error_names,
    maestro_get_errors,
    maestro_get_position,
    maestro_off,
    maestro_reply,
    maestro_set_multiple_targets,
    maestro_set_speed,
    maestro_set_target,
    maestro_target_units,
)
from biobalance.hardware.pololu.maestro.decoder import MaestroDecoder
from biobalance.hardware.pololu.maestro.driver import Maestro

# Not in __all__ (it is wire's), but read as maestro.POLOLU_PROTOCOL_START (hardware/fast_step.py).
from biobalance.hardware.pololu.wire import POLOLU_PROTOCOL_START

__all__ = [
    "ADC_MAX",
    "ANALOG_CHANNELS",
    "GET_POSITION_BYTES",
    "MAESTRO_DATA_BYTES",
    "MAESTRO_DEFAULT_DEVICE",
    "MAESTRO_GET_ERRORS",
    "MAESTRO_GET_MOVING_STATE",
    "MAESTRO_GET_POSITION",
    "MAESTRO_GET_SCRIPT_STATUS",
    "MAESTRO_GO_HOME",
    "MAESTRO_MINISSC_NEUTRAL_US",
    "MAESTRO_MINISSC_RANGE_US",
    "MAESTRO_RESTART_SCRIPT",
    "MAESTRO_RESTART_SCRIPT_PARAM",
    "MAESTRO_SET_ACCELERATION",
    "MAESTRO_SET_MULTIPLE_TARGETS",
    "MAESTRO_SET_PWM",
    "MAESTRO_SET_SPEED",
    "MAESTRO_SET_TARGET",
    "MAESTRO_STOP_SCRIPT",
    "MAESTRO_TARGET_MAX",
    "POLOLU_PROTOCOL_START",
    "REPLY_BYTES",
    "TARGET_STEP_US",
    "TARGET_UNITS_PER_US",
    "Maestro",
    "MaestroDecoder",
    "MaestroErrorBits",
    "maestro_decode_errors",
    "maestro_decode_position",
    "maestro_error_names",
    "maestro_get_errors",
    "maestro_get_position",
    "maestro_off",
    "maestro_reply",
    "maestro_set_multiple_targets",
    "maestro_set_speed",
    "maestro_set_target",
    "maestro_target_units",
]
