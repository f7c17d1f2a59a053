"""The compiled step (hardware/fast_step.py) is the reference path, to the bit.

The reference is the Python path the runner takes with any ``to_pulses``: controller_step,
``pipeline.command_pulses`` (the realisation), ``safety.CommandShaper`` (ramp, step limit),
and the vendor driver's own ``frame`` (bytes). Both realisations ("torque" = Fig. 5,
"equilibrium"), the Maestro (compact and Pololu protocol, Set Multiple Targets and Set Target)
and the 8-servo controller (Pololu mode, Mini SSC mode) are driven through the same random
postures; pulses must be bit-identical (``assert_array_equal``, not a tolerance), the bytes
equal, and every count the same.
"""

from __future__ import annotations

import numpy as np
import pytest

from biobalance.config.params import load_params
from biobalance.control.controller import configure, controller_step, initial_state, new_signals
from biobalance.hardware import boards, fast_step, pipeline
from biobalance.hardware.bus import NullPort
from biobalance.hardware.config import example_path, load_hardware, validate_hardware
from biobalance.hardware.safety import CommandShaper
from biobalance.trajectory import COLUMNS, log_row


def _variant(name: str, realisation: str, **edit) -> object:
    data = load_hardware(example_path(name)).model_dump()
    data["control"]["realisation"] = realisation
    if edit.get("pololu_protocol"):
        data["boards"][0]["protocol"] = "pololu"
    if edit.get("gap"):  # the last servo on channel 23: a run of 19 and a lone channel
        data["servos"][-1]["channel"] = 23
    if edit.get("minissc"):
        for b in data["boards"]:
            b["protocol"], b["minissc_range_deg"] = "minissc", 90
    return validate_hardware(data)


CASES = [
    ("maestro", {}),
    ("maestro", {"pololu_protocol": True, "gap": True}),
    ("maestro", {"single_targets": True}),
    ("pololu-ssc", {}),
    ("pololu-ssc", {"minissc": True}),
]


def _bus(hw, edit):
    bus = boards.make_bus(hw, NullPort())
    if edit.get("single_targets"):  # a Micro Maestro's way: one Set Target per channel
        bus.multiple_targets = False
    return bus


@pytest.mark.parametrize("realisation", ["torque", "equilibrium"])
@pytest.mark.parametrize(("name", "edit"), CASES)
def test_compiled_step_is_the_reference_path_to_the_bit(name, edit, realisation):
    hw = _variant(name, realisation, **edit)
    assert hw.control.realisation == realisation
    p = load_params()
    cfg = configure(p)
    arms = np.array(p.muscles.moment_arms_m, dtype=float)
    keys = [boards.line_key(hw.board(s.board), s.channel) for s in hw.servos]
    n = len(keys)
    lo = np.array([s.min_us for s in hw.servos])
    hi = np.array([s.max_us for s in hw.servos])
    start = np.full(n, 1500.0)
    max_step, ramp = 40.0, 7  # small enough that both the ramp and the limit act
    ref_bus, fast_bus = _bus(hw, edit), _bus(hw, edit)
    for bus in (ref_bus, fast_bus):  # the 8-servo controller's one-off "on" prefix, sent
        bus.set_pulses(dict.fromkeys(keys, 1500.0))
    n_cols = len(COLUMNS) + n + 4
    fast = fast_step.CompiledStep(
        hw, fast_bus, keys, cfg, arms, start, max_step, ramp, (lo, hi), n_cols
    )
    shaper = CommandShaper(start, max_step, ramp)
    st_ref, sig_ref = initial_state(), new_signals()
    st_fast, sig_fast = initial_state(), new_signals()
    rng = np.random.default_rng(7)
    # A wandering posture (a random walk, +-12 deg) and its rate: far enough from upright
    # that pulses hit their limits and the step limit holds some back.
    q_path = np.radians(np.clip(np.cumsum(rng.normal(0, 0.8, (400, 3)), axis=0), -12, 12))
    row_ref = np.zeros(n_cols)
    clamped_ref = 0
    n_clamped = n_held = 0
    pulses_ref = np.full(n, np.nan)
    limit = np.radians(30.0)
    seen_clamp = seen_held = 0
    for k in range(len(q_path)):
        q = q_path[k]
        qd = (q - q_path[k - 1]) * 1000.0 if k else np.zeros(3)
        command = k % 3 == 0
        controller_step(cfg, st_ref, q, qd, sig_ref)
        if command:
            target = pipeline.command_pulses(
                hw, realisation, sig_ref, arms, None, hw.control.pretension_m
            )
            n_clamped = int(np.count_nonzero((target <= lo) | (target >= hi)))
            clamped_ref += n_clamped
            pulses_ref = shaper(target)
            n_held = shaper.last_step_limited
            want = ref_bus.frame(dict(zip(keys, (float(v) for v in pulses_ref), strict=True)))
        nb = fast.step(st_fast, q, qd, sig_fast, limit, command, 1e-3 * k)
        log_row(row_ref, 1e-3 * k, q, qd, sig_ref)
        row_ref[len(COLUMNS) : len(COLUMNS) + n] = pulses_ref
        row_ref[-4], row_ref[-3] = n_clamped, n_held
        for a, b in zip(sig_ref, sig_fast, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(fast.row[:-2], row_ref[:-2])
        if command:
            np.testing.assert_array_equal(fast.pulses, pulses_ref)
            assert bytes(fast.frame[:nb]) == want
            seen_clamp += n_clamped
            seen_held += n_held
        else:
            assert nb == 0
    assert fast.clamped == clamped_ref and fast.step_limited == shaper.step_limited
    assert seen_clamp > 0 and seen_held > 0  # both safety layers were exercised
    assert fast_bus.clamped == ref_bus.clamped


def test_joint_limit_and_nonfinite_input_are_reported_not_hidden():
    hw = _variant("maestro", "equilibrium")
    p = load_params()
    cfg = configure(p)
    keys = [boards.line_key(hw.board(s.board), s.channel) for s in hw.servos]
    n = len(keys)
    arms = np.array(p.muscles.moment_arms_m, dtype=float)
    fast = fast_step.CompiledStep(
        hw, boards.make_bus(hw, NullPort()), keys, cfg, arms, np.full(n, 1500.0), None, 0, None,
        len(COLUMNS) + n + 4,
    )  # fmt: skip
    st, sig = initial_state(), new_signals()
    limit = np.radians(30.0)
    q = np.radians([0.0, -31.0, 0.0])
    assert fast.step(st, q, np.zeros(3), sig, limit, True, 0.0) == -2  # knee (j = 1)
    assert fast.counts[0] == 0  # nothing was commanded
    # A NaN reading passes the limit check (as in the runner) and reaches s_f one sample
    # later (Eq. 5's output is the previous samples' state): then the kernel says so, and the
    # reference path, which the runner takes for it, raises its own error.
    q = np.array([0.0, np.nan, 0.0])
    assert fast.step(st, q, np.zeros(3), sig, limit, True, 0.0) > 0
    assert fast.step(st, q, np.zeros(3), sig, limit, True, 0.0) == fast_step.NONFINITE
    with pytest.raises(ValueError):
        pipeline.command_pulses(hw, "equilibrium", sig, arms)
