"""The command shaper alone (safety.CommandShaper: the start ramp, then the step limit), by
hand arithmetic, both directions of the limit, and what it counts."""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.hardware.safety import CommandShaper


def test_the_ramp_goes_from_the_start_to_the_target_in_n_commands():
    shaper = CommandShaper(np.array([1500.0, 1500.0]), None, 25)
    sent = np.array([shaper(np.array([1900.0, 1100.0])) for _ in range(30)])
    k = np.arange(1, 31)
    want_up = 1500.0 + 400.0 * np.minimum(k / 25.0, 1.0)
    np.testing.assert_allclose(sent[:, 0], want_up, rtol=1e-12)
    np.testing.assert_allclose(sent[:, 1], 3000.0 - want_up, rtol=1e-12)
    assert shaper.step_limited == 0 and shaper.last_step_limited == 0


@pytest.mark.parametrize("ramp", [0, 1])
def test_without_a_ramp_the_first_command_is_the_target(ramp):
    shaper = CommandShaper(np.array([1500.0]), None, ramp)
    assert shaper(np.array([1800.0]))[0] == 1800.0


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["up", "down"])
def test_the_step_limit_holds_each_command_within_max_step_either_way(sign):
    shaper = CommandShaper(np.array([1500.0, 1500.0]), 50.0, 0)
    target = np.array([1500.0 + sign * 500.0, 1500.0 + sign * 20.0])
    first = shaper(target)
    assert first.tolist() == [1500.0 + sign * 50.0, 1500.0 + sign * 20.0]
    assert (shaper.last_step_limited, shaper.step_limited) == (1, 1)
    sent = [first] + [shaper(target) for _ in range(11)]
    a = np.array([s[0] for s in sent])
    np.testing.assert_allclose(a[:10], 1500.0 + sign * 50.0 * np.arange(1, 11))
    assert a[-1] == 1500.0 + sign * 500.0  # reached after 10 steps, then held there
    assert shaper.step_limited == 9 and shaper.last_step_limited == 0


def test_a_step_of_exactly_max_step_is_not_held():
    shaper = CommandShaper(np.array([1500.0]), 50.0, 0)
    assert shaper(np.array([1550.0]))[0] == 1550.0
    assert shaper.last_step_limited == 0
    assert shaper(np.array([1500.0]))[0] == 1500.0
    assert shaper.step_limited == 0


def test_the_ramp_and_the_limit_together():
    """Ramp of 4 to +400 us (100 us a command) under a 60 us limit: the limit wins."""
    shaper = CommandShaper(np.array([1000.0]), 60.0, 4)
    sent = [float(shaper(np.array([1400.0]))[0]) for _ in range(8)]
    assert sent == [1060.0, 1120.0, 1180.0, 1240.0, 1300.0, 1360.0, 1400.0, 1400.0]
    assert shaper.step_limited == 6


def test_integer_start_pulses_keep_fractions_of_a_microsecond():
    """Start given as integers: the shaper still works in floats (the last command is not
    truncated to whole microseconds before the next step is limited)."""
    shaper = CommandShaper([1500, 1500], 0.3, 0)
    first = shaper(np.array([1500.5, 1499.5]))
    second = shaper(np.array([1500.5, 1499.5]))
    np.testing.assert_allclose(first, [1500.3, 1499.7], rtol=1e-12)
    np.testing.assert_allclose(second, [1500.5, 1499.5], rtol=1e-12)


@pytest.mark.parametrize("name", ["maestro", "pololu-ssc"])
def test_the_slack_pulses_leave_every_wire_just_taut(name):
    """At its slack pulse, with its joint at 0, each wire's tension is zero, and a quarter
    degree more winding makes it pull (the pulse is the taut point, not somewhere slack)."""
    from biobalance.hardware.config import example_path, load_hardware
    from biobalance.hardware.pipeline import pulse_to_servo_angle, spring_tension
    from biobalance.hardware.safety import slack_pulses

    hw = load_hardware(example_path(name))
    pulses = slack_pulses(hw)
    assert pulses.shape == (len(hw.servos),) and pulses.dtype == float
    for s, p in zip(hw.servos, pulses, strict=True):
        assert s.min_us <= p <= s.max_us
        angle = float(pulse_to_servo_angle(s, p))
        assert spring_tension(hw, s, angle, 0.0) == pytest.approx(0.0, abs=1e-9), s.name
        assert spring_tension(hw, s, angle + 0.25, 0.0) > 0.0, s.name


def test_a_posture_is_three_joint_angles():
    """The start posture is the ankle, knee and hip: any other number of angles is refused
    before a pulse is made (the stages would read only the first three)."""
    from biobalance.hardware.config import example_path, load_hardware
    from biobalance.hardware.safety import posture_pulses

    hw = load_hardware(example_path("maestro"))
    assert posture_pulses(hw, np.zeros(3)).shape == (len(hw.servos),)
    for q in (np.zeros(2), np.zeros(4), np.zeros((1, 3))):
        with pytest.raises(ValueError, match="three joint angles"):
            posture_pulses(hw, q)
