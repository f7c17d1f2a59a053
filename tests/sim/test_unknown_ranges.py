"""The robot's unknowns hold physical values only (sim/unknowns.py): every scale a number in
SCALE_RANGE (> 0, a factor of 10 of the files at most), every offset within +-90 deg, no bool
or non-finite value; with the hardware file, a servo's slack inside its pulse range and a
potentiometer's zero inside its reading range."""

from __future__ import annotations

import math
import re

import pytest

from biobalance.config.errors import InputError
from biobalance.experiments.identify.deviation import PRIORS
from biobalance.experiments.identify.fit import BOUND_FACTOR
from biobalance.hardware.config import example_path, load_hardware
from biobalance.sim.unknowns import (
    OFFSET_LIMIT_DEG,
    SCALE_RANGE,
    Deviation,
    physical_hardware,
    value_problem,
)

SCALES = ["mass_scale.trunk", "inertia_scale.trunk", "com_scale.shanks", "spring_scale",
          "spring_scale.soft", "servo_speed_scale"]  # fmt: skip
OFFSETS = ["sensor_offset_deg.knee", "slack_offset_deg.hip", "slack_error_deg.ankle_pos_l"]


@pytest.mark.parametrize("key", SCALES)
def test_a_scale_is_a_number_within_a_factor_of_ten(key):
    lo, hi = SCALE_RANGE
    for ok in (lo, 0.5, 1, 1.2, hi):
        assert value_problem(key, ok) is None, ok
    assert value_problem(key, 0.0) == value_problem(key, -1.0) == "a scale must be > 0"
    for bad in (lo * 0.99, hi * 1.01, 1e9):
        assert "is not in [0.1, 10]" in value_problem(key, bad)


@pytest.mark.parametrize("key", OFFSETS)
def test_an_offset_is_within_ninety_degrees(key):
    for ok in (0, -1.5, 89.9, -89.9):
        assert value_problem(key, ok) is None, ok
    for bad in (OFFSET_LIMIT_DEG, -OFFSET_LIMIT_DEG, 500.0):
        assert "is not within +-90 deg" in value_problem(key, bad)


@pytest.mark.parametrize("key", [*SCALES, *OFFSETS])
def test_bools_strings_and_non_finite_values_are_refused(key):
    assert value_problem(key, True) == "True is not a number"  # TOML true is not 1
    assert value_problem(key, False) == "False is not a number"
    assert value_problem(key, "1.0") == "'1.0' is not a number"
    for v in (math.nan, math.inf, -math.inf):
        assert "is not a finite number" in value_problem(key, v)


def test_identify_can_only_write_values_inside_the_ranges():
    """Every value identify's search box allows (nominal +- BOUND_FACTOR x the prior) reads
    back: the ranges never refuse a robot identify can report."""
    for name, pr in PRIORS.items():
        for x in (-BOUND_FACTOR, BOUND_FACTOR):
            assert value_problem(name, pr.nominal + x * pr.half_range) is None, name


def test_a_slack_outside_its_servos_travel_is_refused_naming_the_key():
    hw = load_hardware(example_path("maestro"))
    s = hw.servos[0]  # ankle pos: slack 30.2 deg, pulses 1000-2000 us at 10 us/deg
    room = (s.max_us - s.neutral_us) / s.us_per_deg - s.slack_angle_deg  # to its limit [deg]
    assert room > 0
    physical_hardware(hw, Deviation({f"slack_error_deg.{s.name}": s.direction * room * 0.99}))
    for dev, key in (
        (Deviation({f"slack_error_deg.{s.name}": 2 * room * s.direction}), f".{s.name}"),
        (Deviation({}, (2 * room * s.direction,) + (0.0,) * (len(hw.servos) - 1)), "[0]"),
    ):
        with pytest.raises(
            InputError, match=re.escape(f"'slack_error_deg{key}': servo '{s.name}'")
        ):
            physical_hardware(hw, dev)
    with pytest.raises(InputError, match=r"'slack_offset_deg\.ankle': servo"):
        physical_hardware(hw, Deviation({"slack_offset_deg.ankle": 80.0}))


def test_a_sensor_offset_past_its_potentiometers_rail_is_refused_naming_the_key(tmp_path):
    text = (
        example_path("maestro").read_text().replace("deg_per_count = 0.264", "deg_per_count = 0.1")
    )
    (tmp_path / "fine.toml").write_text(text)  # pots that read +-51 deg only
    hw = load_hardware(tmp_path / "fine.toml")
    physical_hardware(hw, Deviation({"sensor_offset_deg.knee": 50.0}))
    with pytest.raises(InputError, match=r"'sensor_offset_deg\.knee' = 52 deg: the knee pot"):
        physical_hardware(hw, Deviation({"sensor_offset_deg.knee": 52.0}))
