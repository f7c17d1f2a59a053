"""One servo-bus interface: the hardware file's boards -> the vendor's bus, numbering and
resolution (biobalance.hardware.bus, .boards), and the device side kept apart from the loop.

Expected resolutions are worked out from the vendors' manuals, not taken from the code:
Maestro targets are in quarter-microseconds [MAESTRO 5.e]; Pololu-mode absolute positions in
half-microseconds [SSC "Command 4"]; a Mini SSC position is one byte 0-254 over the board's
pulse span [SSC "Mini SSC II mode"], 1000-2000 us (90 degrees) or 500-2500 us (180 degrees).
"""

from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest
from stand_ins import on_grid

from biobalance.hardware import boards
from biobalance.hardware.budget import budget
from biobalance.hardware.bus import NullPort, ServoBus
from biobalance.hardware.config import example_path, load_hardware, validate_hardware
from biobalance.hardware.link import ServoLink
from biobalance.hardware.pololu import (
    SscDecoder,
    maestro_target_units,
    minissc_pulse,
    minissc_value,
    ssc_absolute_units,
)


class Recorder(NullPort):
    def __init__(self) -> None:
        self.out = bytearray()

    def write(self, data: bytes) -> int:
        self.out += data
        return len(data)


@pytest.fixture(scope="module")
def ssc():
    return load_hardware(example_path("pololu-ssc"))


@pytest.fixture(scope="module")
def maestro():
    return load_hardware(example_path("maestro"))


@pytest.fixture(scope="module")
def mixed():
    """The paper's three boards: Pololu mode, Mini SSC 90 degrees, Mini SSC 180 degrees."""
    data = tomllib.loads(example_path("pololu-ssc").read_text())
    data["boards"][1].update(protocol="minissc", minissc_range_deg=90)
    data["boards"][2].update(protocol="minissc", minissc_range_deg=180)
    return validate_hardware(data)


def test_pulse_resolution_per_protocol(maestro, mixed):
    assert boards.pulse_step_us(maestro.boards[0]) == 0.25
    pololu, mini90, mini180 = mixed.boards
    assert boards.pulse_step_us(pololu) == 0.5
    assert boards.pulse_step_us(mini90) == pytest.approx(1000 / 254)  # ~3.94 us
    assert boards.pulse_step_us(mini180) == pytest.approx(2000 / 254)  # ~7.87 us


def test_the_pulse_grid_is_what_the_wire_carries(maestro, mixed):
    rng = np.random.default_rng(3)
    p = rng.uniform(1000, 2000, len(maestro.servos))
    np.testing.assert_array_equal(on_grid(maestro, p), [maestro_target_units(x) / 4 for x in p])
    for _ in range(50):
        p = rng.uniform(1000, 2000, len(mixed.servos))
        want = []
        for s, x in zip(mixed.servos, p, strict=True):
            b = mixed.board(s.board)
            if b.protocol == "pololu":
                want.append(ssc_absolute_units(x) / 2)
            else:
                r = 1000.0 if b.minissc_range == 180 else 500.0
                want.append(minissc_pulse(minissc_value(x, range_us=r), range_us=r))
        np.testing.assert_allclose(on_grid(mixed, p), want, rtol=0, atol=1e-9)


def test_make_bus_gives_the_vendor_driver_behind_one_interface(ssc, maestro, mixed):
    for hw in (ssc, maestro, mixed):
        bus = boards.make_bus(hw, NullPort())
        assert isinstance(bus, ServoBus)
        keys = [boards.line_key(hw.board(s.board), s.channel) for s in hw.servos]
        assert sorted(bus.limits) == sorted(keys)
        assert bus.bytes_per_update() == budget(hw).bytes_out
    assert boards.make_bus(maestro, NullPort()).can_read_position
    bus = boards.make_bus(mixed, NullPort())
    assert not bus.can_read_position
    switchable = {k for k in bus.limits if bus.can_switch_off(k)}
    assert switchable == set(range(8))  # only the Pololu-mode board can switch servos off
    # 8 servos in Pololu mode (6 B each), 12 in Mini SSC (3 B each) [SSC]
    assert budget(mixed).bytes_out == 8 * 6 + 12 * 3


def test_slack_and_off_switches_off_what_the_protocol_can(mixed):
    port = Recorder()
    link = ServoLink(mixed, port, settle_s=0.0)
    link.send(np.full(len(mixed.servos), 1500.0))  # every servo commanded once
    port.out.clear()
    note = link.slack_and_off()
    cmds = SscDecoder().feed(bytes(port.out))
    targets = [c for c in cmds if c.kind == "set_target"]
    assert len(targets) == len(mixed.servos)  # every commanded servo to slack first
    # The slack pulse, worked out by hand: zero tension at q = 0, the horn at
    # theta_taut = theta_s - degrees(travel / r) from neutral.
    by_key = {c.servo: c.pulse_us for c in targets}
    travel = mixed.spring.soft_travel_m
    for s, key in zip(mixed.servos, link.keys, strict=True):
        want = s.neutral_us + s.direction * s.us_per_deg * (
            s.slack_angle_deg - np.degrees(travel / s.horn_radius_m)
        )
        step = boards.pulse_step_us(mixed.board(s.board))
        assert abs(by_key[key] - want) <= (step / 2 + 1e-9), s.name
    offs = [c.servo for c in cmds if c.kind == "set_parameters" and c.on is False]
    assert sorted(offs) == sorted(k for k in link.keys if k < 8)
    # 12 servos are in Mini SSC mode, which has no off: the stop says so.
    assert note is not None and note.startswith("12 servos cannot be switched off")


def test_slack_and_off_touches_no_servo_that_was_never_commanded(mixed):
    port = Recorder()
    link = ServoLink(mixed, port, settle_s=0.0)
    assert link.slack_and_off() is None
    assert bytes(port.out) == b""  # nothing powered, nothing moved


def test_numbering(mixed):
    pololu, mini90, mini180 = mixed.boards  # first_servo 0, 8, 16 (Pololu numbering)
    assert boards.line_key(pololu, 3) == boards.protocol_address(pololu, 3) == 3
    assert boards.line_key(mini90, 3) == boards.protocol_address(mini90, 3) == 16 + 3
    assert boards.line_key(mini180, 3) == 32 + 3
    assert boards.protocol_address(mini180, 3) == 32 + 8 + 3  # the 180-degree servo number


def test_device_side_does_not_import_the_loop_side():
    code = (
        "import sys\n"
        "import biobalance.sim.twin, biobalance.hardware.budget, biobalance.hardware.boards\n"
        "loop = [m for m in ('link', 'runner', 'emulator')\n"
        "        if 'biobalance.hardware.' + m in sys.modules]\n"
        "assert not loop, loop\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_budget_counts_the_get_position_request_of_the_boards_protocol():
    """Maestro User's Guide, serial command table: Get Position is ``0x90, channel`` in the
    compact protocol and ``0xAA, device, 0x10, channel`` in the Pololu protocol (4 bytes)."""
    from biobalance.hardware.budget import budget
    from biobalance.hardware.config import example_path, load_hardware

    hw = load_hardware(example_path("maestro"))
    n_pots = sum(p.source == "maestro" for p in hw.potentiometers)
    assert n_pots == 3
    compact = hw.model_copy(
        update={"boards": [b.model_copy(update={"protocol": "compact"}) for b in hw.boards]}
    )
    pololu = hw.model_copy(
        update={"boards": [b.model_copy(update={"protocol": "pololu"}) for b in hw.boards]}
    )
    assert budget(compact).sample_bytes_out == 2 * n_pots
    assert budget(pololu).sample_bytes_out == 4 * n_pots
    assert budget(pololu).sample_bytes_in == 2 * n_pots  # the reply: 2 bytes either way
    # Get Errors, every 0.1 s of a run: 0xA1, or 0xAA, device, 0x21; a 2-byte reply [5.e]
    assert (budget(compact).check_bytes_out, budget(compact).check_bytes_in) == (1, 2)
    assert (budget(pololu).check_bytes_out, budget(pololu).check_bytes_in) == (3, 2)
