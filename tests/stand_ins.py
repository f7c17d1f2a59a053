"""Stand-ins the tests share: a fake Mini Maestro on USB, a three-link URDF robot, and the
pulses a hardware file's wire carries (:func:`on_grid`).

The fake Maestro follows the request table Pololu documents (pololu-usb-sdk Maestro/protocol.h,
the Maestro User's Guide 4.b/4.d), not the driver: a vendor IN request 0x81 reads ``wLength``
bytes of the settings memory at offset ``wIndex``; a vendor OUT request 0x82 writes ``wValue``
as ``wIndex >> 8`` little-endian bytes at offset ``wIndex & 0xFF``; 0x90 reinitializes.
Offsets: serial mode 3, fixed baud (SPBRG) 4-5, serial timeout 6-7 (10 ms units), channel c's
home at 30 + 9c (2 bytes, quarter-us, 0 = off), min at 32 + 9c and max at 33 + 9c (1 byte,
16 us units)."""

from __future__ import annotations

import numpy as np

from biobalance.hardware import boards
from biobalance.hardware.pipeline import ServoArrays
from biobalance.hardware.pipeline.pulses import grid_pulses


class FakeMaestro:
    """A Mini Maestro 24's settings memory behind pyusb's ctrl_transfer."""

    idProduct = 0x008C  # noqa: N815 (pyusb's attribute name)

    def __init__(self) -> None:
        self.mem = bytearray(256)
        self.mem[3] = 2  # factory: UART, detect baud rate
        for c in range(24):  # factory channel limits 992-2000 us: 62 and 125 x 16 us
            self.mem[32 + 9 * c], self.mem[33 + 9 * c] = 62, 125
        self.requests: list[int] = []

    def ctrl_transfer(self, bm_request_type, b_request, w_value=0, w_index=0, data=None):
        self.requests.append(b_request)
        if bm_request_type == 0xC0 and b_request == 0x81:
            return bytes(self.mem[w_index : w_index + data])
        if bm_request_type == 0x40 and b_request == 0x82:
            size, offset = w_index >> 8, w_index & 0xFF
            self.mem[offset : offset + size] = w_value.to_bytes(size, "little")
            return 0
        if bm_request_type == 0x40 and b_request == 0x90:
            return 0
        raise AssertionError(f"unexpected request {bm_request_type:#x} {b_request:#x}")


# A three-link robot with hinges ankle, knee, hip.
URDF = """<?xml version="1.0"?>
<robot name="three_link">
  <link name="foot">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="shank">
    <inertial><origin xyz="0 0 0.12"/><mass value="0.4"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="thigh">
    <inertial><origin xyz="0 0 0.12"/><mass value="0.6"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="torso">
    <inertial><origin xyz="0.01 0 0.1"/><mass value="0.7"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="ankle" type="revolute">
    <parent link="foot"/><child link="shank"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="10" velocity="10"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="shank"/><child link="thigh"/><origin xyz="0 0 0.24"/>
    <axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="10" velocity="10"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="thigh"/><child link="torso"/><origin xyz="0 0 0.24"/>
    <axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="10" velocity="10"/>
  </joint>
</robot>
"""


def on_grid(hw, pulses_us) -> np.ndarray:
    """The pulses the wire carries: the pulse stages' rounding to each protocol's grid."""
    res = boards.pulse_resolution(hw)
    c = ServoArrays.of(hw).table(step_us=res.step_us, origin_us=res.origin_us)
    out = np.empty(len(hw.servos))
    grid_pulses(c, np.asarray(pulses_us, dtype=float), out)
    return out
