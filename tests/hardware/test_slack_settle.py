"""The safe stop's wait between the slack pulses and the off (``safety.slack_settle_s``,
``ServoLink.slack_and_off``), against numbers worked out by hand from the hardware files.

maestro.toml (pololu-ssc.toml has the same servos): every servo 10 us/deg, pulses
1000-2000 us, neutral 1500 us, a 12 mm horn, soft springs of 6 mm travel (28.648 deg of
horn), ``servo_model`` 316 deg/s and 50 Hz. A servo's slack pulse is neutral + direction x 10 x
(slack_angle_deg - 28.648) us: r_ankle_pos (+1, 30.2 deg) 1515.52 us; l_hip_neg_2 (-1, 32.8
deg) 1458.48 us, the farthest from a pulse limit of all, 541.52 us from 2000 us. The wait is
1.25 x travel [deg] / 316 deg/s + 1 / 50 Hz (the margin 1.25, the stated estimate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biobalance.hardware import link as link_mod
from biobalance.hardware import safety
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import example_path, load_hardware, validate_hardware

FRAME_S = 1 / 50.0
SPEED = 316.0
SOFT_DEG = math.degrees(0.006 / 0.012)  # 28.648 deg


def wait_for(travel_deg: float) -> float:
    return 1.25 * travel_deg / SPEED + FRAME_S


@pytest.fixture(scope="module")
def hw():
    return load_hardware(example_path("maestro"))


def names(hw) -> list[str]:
    return [s.name for s in hw.servos]


def test_the_margin_is_the_stated_one():
    assert safety.SLACK_SPEED_MARGIN == 1.25


def test_the_slack_pulses_are_the_hand_numbers(hw):
    slack = dict(zip(names(hw), safety.slack_pulses(hw), strict=True))
    assert slack["r_ankle_pos"] == pytest.approx(1500 + 10 * (30.2 - SOFT_DEG), abs=1e-9)
    assert slack["l_hip_neg_2"] == pytest.approx(1500 - 10 * (32.8 - SOFT_DEG), abs=1e-9)
    assert slack["r_ankle_pos"] == pytest.approx(1515.52, abs=0.01)
    assert slack["l_hip_neg_2"] == pytest.approx(1458.48, abs=0.01)


def test_at_slack_the_wait_is_one_servo_frame(hw):
    assert safety.slack_settle_s(hw, safety.slack_pulses(hw)) == pytest.approx(FRAME_S, abs=1e-12)


def test_from_the_equilibrium_rest_the_wait_is_the_7_mm_of_wire_wound_in(hw):
    """The equilibrium realisation's rest winds every wire soft_travel + pretension = 7 mm past
    just taut: degrees(0.007 / 0.012) = 33.423 deg, 1.25 x 33.423 / 316 + 0.02 = 0.1522 s."""
    rest = safety.start_pulses(hw, np.zeros(3), "equilibrium")
    travel = math.degrees(0.007 / 0.012)
    assert safety.slack_settle_s(hw, rest) == pytest.approx(wait_for(travel), rel=1e-9)
    assert wait_for(travel) == pytest.approx(0.1522, abs=1e-4)


def test_the_slowest_of_the_servos_named_counts(hw):
    """r_ankle_pos at 2000 us: (2000 - 1515.52) / 10 = 48.448 deg; every other servo at its
    slack pulse; only r_ankle_pos named, or all: the same; none named but another, a frame."""
    slack = safety.slack_pulses(hw)
    last = slack.copy()
    last[0] = 2000.0
    travel = (2000 - (1500 + 10 * (30.2 - SOFT_DEG))) / 10
    assert travel == pytest.approx(48.448, abs=1e-3)
    only = np.zeros(len(slack), dtype=bool)
    only[0] = True
    assert safety.slack_settle_s(hw, last, only) == pytest.approx(wait_for(travel), rel=1e-9)
    assert safety.slack_settle_s(hw, last) == pytest.approx(wait_for(travel), rel=1e-9)
    assert safety.slack_settle_s(hw, last, ~only) == pytest.approx(FRAME_S, abs=1e-12)
    assert safety.slack_settle_s(hw, last, np.zeros(len(slack), dtype=bool)) == 0.0


def test_a_pulse_beyond_the_limits_counts_at_the_limit(hw):
    last = safety.slack_pulses(hw)
    last[0] = 2600.0  # the driver clamps it to 2000 us
    travel = (2000 - (1500 + 10 * (30.2 - SOFT_DEG))) / 10
    assert safety.slack_settle_s(hw, last) == pytest.approx(wait_for(travel), rel=1e-9)


def test_a_pulse_below_the_limits_counts_at_the_limit(hw):
    """r_ankle_pos sent 100 us, which the driver clamps to 1000 us: (1515.52 - 1000) / 10 =
    51.552 deg to its slack pulse, not the 141.552 deg from 100 us."""
    last = safety.slack_pulses(hw)
    last[0] = 100.0
    travel = ((1500 + 10 * (30.2 - SOFT_DEG)) - 1000) / 10
    assert travel == pytest.approx(51.552, abs=1e-3)
    assert safety.slack_settle_s(hw, last) == pytest.approx(wait_for(travel), rel=1e-9)


def test_the_servos_named_by_zeros_and_ones_are_a_mask_not_indices(hw):
    """``which`` as 0/1 numbers names the servos whose entry is 1 (here the sixth, far from
    slack), as the same mask of bools does; read as indices it would name servos 0 and 1."""
    last = safety.slack_pulses(hw)
    last[5] = last[5] + 300.0 * hw.servos[5].direction
    ones = [1 if i == 5 else 0 for i in range(len(last))]
    mask = np.array(ones, dtype=bool)
    expected = safety.slack_settle_s(hw, last, mask)
    assert expected == pytest.approx(wait_for(30.0), rel=1e-9)
    assert safety.slack_settle_s(hw, last, ones) == expected


def test_an_unknown_pulse_counts_at_the_worst_case_over_the_pulse_range(hw):
    """l_hip_neg_2's slack is 541.52 us below 2000 us (54.152 deg): 1.25 x 54.152 / 316 +
    0.02 = 0.2342 s, for any one servo unknown or all."""
    travel = (2000 - (1500 - 10 * (32.8 - SOFT_DEG))) / 10
    assert travel == pytest.approx(54.152, abs=1e-3)
    assert safety.slack_settle_s(hw) == pytest.approx(wait_for(travel), rel=1e-9)
    last = safety.slack_pulses(hw)
    last[names(hw).index("l_hip_neg_2")] = np.nan
    assert safety.slack_settle_s(hw, last) == pytest.approx(wait_for(travel), rel=1e-9)
    assert wait_for(travel) == pytest.approx(0.2342, abs=1e-4)


class Sleeps:
    def __init__(self) -> None:
        self.slept: list[float] = []

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)


@pytest.fixture
def sleeps(monkeypatch):
    s = Sleeps()
    monkeypatch.setattr(link_mod, "time", s)
    return s


def test_the_link_waits_from_the_pulses_it_last_sent_plus_the_line_time(hw, sleeps):
    """The equilibrium rest sent, then the stop: 0.1522 s, plus the slack command's bytes on
    the line: one Set Multiple Targets of 20 servos, 3 + 2 x 20 = 43 B at 115200 baud, 10 bits a
    byte: 3.73 ms."""
    out = link_mod.ServoLink(hw, NullPort())
    rest = safety.start_pulses(hw, np.zeros(3), "equilibrium")
    out.send(rest)
    np.testing.assert_array_equal(out.last_us, rest)
    assert out.slack_and_off() is None
    expected = wait_for(math.degrees(0.007 / 0.012)) + 43 * 10 / 115200
    assert sleeps.slept == [pytest.approx(expected, rel=1e-9)]
    assert out.waited_s == sleeps.slept[0]


def test_a_frame_whose_pulses_are_not_known_waits_the_worst_case(hw, sleeps):
    out = link_mod.ServoLink(hw, NullPort())
    out.write_frame(b"")  # a frame with no compiled step behind it: its pulses are unknown
    assert np.isnan(out.last_us).all()
    out.slack_and_off()
    worst = wait_for((2000 - (1500 - 10 * (32.8 - SOFT_DEG))) / 10)
    assert sleeps.slept == [pytest.approx(worst + 43 * 10 / 115200, rel=1e-9)]


def test_a_frame_of_the_compiled_step_leaves_its_pulses_as_the_last_sent(hw, sleeps):
    class Step:  # what write_frame reads of a CompiledStep: the frame's pulses
        pulses = safety.slack_pulses(hw) + 100.0 * np.array([s.direction for s in hw.servos])
        counts = np.zeros(8, dtype=np.int64)

    out = link_mod.ServoLink(hw, NullPort())
    out._compiled = Step()
    out.write_frame(b"\x00")
    Step.pulses[:] = 0.0  # the next step's pulses, never sent: not what the stop counts
    out.slack_and_off()
    assert sleeps.slept == [pytest.approx(wait_for(10.0) + 43 * 10 / 115200, rel=1e-9)]


def test_a_given_settle_is_used_as_is(hw, sleeps):
    out = link_mod.ServoLink(hw, NullPort(), settle_s=0.0)
    out.send(np.full(len(hw.servos), 1500.0))
    out.slack_and_off()
    assert sleeps.slept == [0.0]


def test_the_ssc_line_time_is_its_pololu_commands_at_38400_baud(sleeps):
    """20 servos x 6 B (Pololu-mode absolute position) = 120 B at 38400 baud: 31.25 ms."""
    ssc = load_hardware(example_path("pololu-ssc"))
    out = link_mod.ServoLink(ssc, NullPort())
    out.send(safety.slack_pulses(ssc))
    out.slack_and_off()
    assert sleeps.slept == [pytest.approx(FRAME_S + 120 * 10 / 38400, rel=1e-9)]


class WritesPort(NullPort):
    def __init__(self) -> None:
        self.writes: list[bytes] = []

    def write(self, data) -> int:
        self.writes.append(bytes(data))
        return len(data)


def with_timeout(hw, timeout_s):
    data = hw.model_dump()
    data["boards"][0]["serial_timeout_s"] = timeout_s
    return validate_hardware(data)


def test_a_wait_longer_than_half_the_serial_timeout_sends_the_slack_command_again(hw, sleeps):
    """A Maestro timeout of 0.1 s, shorter than the worst-case wait (0.2416 s): a Maestro
    that times out sends its servos home, not to slack [MAESTRO 4.e], so the wait is cut
    into ceil(0.2416 / 0.05) = 5 equal parts of at most half the timeout, the slack command
    sent before each; then the off commands."""
    short = with_timeout(hw, 0.1)
    port = WritesPort()
    out = link_mod.ServoLink(short, port)
    assert out.keepalive_s == pytest.approx(0.05)
    out.write_frame(b"\x01")  # pulses unknown: the worst case
    port.writes.clear()
    out.slack_and_off()
    worst = wait_for((2000 - (1500 - 10 * (32.8 - SOFT_DEG))) / 10) + 43 * 10 / 115200
    assert sleeps.slept == [pytest.approx(worst / 5, rel=1e-9)] * 5
    assert out.waited_s == pytest.approx(worst, rel=1e-9)
    slack = out.driver.frame(dict(zip(out.keys, out.slack, strict=True)))
    assert port.writes[:5] == [slack] * 5 and len(port.writes) == 5 + len(short.servos)
    # the file's own 0.5 s: one wait, one slack command (0.25 s is more than the wait)
    assert link_mod.ServoLink(hw, NullPort()).keepalive_s == pytest.approx(0.25)
    # a timeout the Maestro holds as 0 (off, 10 ms units) keeps nothing alive
    assert link_mod.ServoLink(with_timeout(hw, 0.004), NullPort()).keepalive_s is None


def test_a_keepalive_that_cannot_be_written_still_lets_the_off_commands_go(hw, sleeps):
    """The slack command's repeats are a keepalive only: a write of one that fails does not
    stop the wait or the off commands."""

    class FlakyPort(WritesPort):
        def write(self, data) -> int:
            self.writes.append(bytes(data))
            if len(self.writes) in (2, 3):  # the first two repeats
                raise OSError(5, "Input/output error")
            return len(data)

    port = FlakyPort()
    out = link_mod.ServoLink(with_timeout(hw, 0.1), port)
    out.write_frame(b"\x01")
    port.writes.clear()
    assert out.slack_and_off() is None
    assert len(sleeps.slept) == 5  # the whole wait
    assert len(port.writes) == 5 + len(hw.servos)  # every off command written
