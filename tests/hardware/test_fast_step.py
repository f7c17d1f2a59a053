"""The compiled step (hardware/fast_step.py) is the reference path, to the bit, and its
frames are what the vendors' manuals say.

The reference is the Python path the runner takes with any ``to_pulses``: controller_step,
``pipeline.command_pulses`` (the realisation), ``safety.CommandShaper`` (ramp, step limit).
Both realisations ("torque" = Fig. 5, "equilibrium"), the Maestro (compact and Pololu
protocol, Set Multiple Targets and Set Target) and the 8-servo controller (Pololu mode, Mini
SSC mode) are driven through the same random postures; pulses must be bit-identical
(``assert_array_equal``, not a tolerance) and every count the same.

The frame's bytes come from the vendor's encoder, the one the driver's ``frame`` calls, so
they are checked against the manuals instead: every frame decodes (the vendor's decoder) to
each servo's pulse on the wire's grid as the manual defines it, in as many bytes as the
manual's commands take, and the first frame of a long ramp (every servo at 1500 us) is
written out by hand [MAESTRO 5.e "Set Target", "Set Multiple Targets"; SSC "Command 4",
"Mini SSC II mode"].
"""

from __future__ import annotations

import math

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


def _wire_value(hw, edit, servo, pulse):
    """What the manual puts on the wire for a pulse [us], the nearest value inside the servo's
    limits: a Maestro target in quarter-us [MAESTRO 5.e "Set Target"], an 8-servo controller's
    absolute position in half-us [SSC "Command 4"], or a Mini SSC position, 127 + 127 (p -
    1500) / 500 over the 90-degree range [SSC "Mini SSC II mode"; pololu/wire.py]."""
    lo, hi = servo.min_us, servo.max_us
    if edit.get("minissc"):
        us = [1500 + (v - 127) * 500 / 127 for v in range(255)]
        inside = [v for v in range(255) if lo <= us[v] <= hi]
        return min(inside[-1], max(inside[0], round(127 + 127 * (pulse - 1500) / 500)))
    per_us = 4 if hw.boards[0].kind == "maestro" else 2
    return min(math.floor(hi * per_us), max(math.ceil(lo * per_us), round(pulse * per_us)))


def _check_frame(hw, edit, bus, keys, frame, pulses):
    """The frame sets every servo, in key order, to its pulse's wire value, and nothing else."""
    cmds = boards.make_decoder(hw).feed(frame)
    assert [c.kind for c in cmds] == ["set_target"] * len(keys)
    assert [c.channel for c in cmds] == sorted(keys)
    by_key = dict(zip(keys, zip(hw.servos, pulses, strict=True), strict=True))
    assert [c.raw for c in cmds] == [_wire_value(hw, edit, *by_key[c.channel]) for c in cmds]
    device = 12 if edit.get("pololu_protocol") else None
    if hw.boards[0].kind == "maestro":
        assert {(c.protocol, c.device) for c in cmds} == {
            ("compact" if device is None else "pololu", device)
        }
    assert len(frame) == bus.bytes_per_update()  # as many bytes as the manual's commands take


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
    bus = _bus(hw, edit)
    n_cols = len(COLUMNS) + n + 4
    fast = fast_step.CompiledStep(hw, bus, keys, cfg, arms, start, max_step, ramp, (lo, hi), n_cols)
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
        nb = fast.step(st_fast, q, qd, sig_fast, limit, command, 1e-3 * k)
        log_row(row_ref, 1e-3 * k, q, qd, sig_ref)
        row_ref[len(COLUMNS) : len(COLUMNS) + n] = pulses_ref
        row_ref[-4], row_ref[-3] = n_clamped, n_held
        for a, b in zip(sig_ref, sig_fast, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(fast.row[:-2], row_ref[:-2])
        if command:
            np.testing.assert_array_equal(fast.pulses, pulses_ref)
            _check_frame(hw, edit, bus, keys, bytes(fast.frame[:nb]), pulses_ref)
            seen_clamp += n_clamped
            seen_held += n_held
        else:
            assert nb == 0
    assert fast.clamped == clamped_ref and fast.step_limited == shaper.step_limited
    assert seen_clamp > 0 and seen_held > 0  # both safety layers were exercised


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


H = bytes.fromhex
AT_1500 = [
    # channels 3-22: one Set Multiple Targets of 20, 6000 quarter-us = 0x70, 0x2E [MAESTRO 5.e]
    ("maestro", {}, H("9f 14 03") + H("70 2e") * 20),
    # Pololu protocol, device 12: 0xAA, 12, 0x1F ...; channels 3-21, then 23 alone (Set Target)
    ("maestro", {"pololu_protocol": True, "gap": True},
     H("aa 0c 1f 13 03") + H("70 2e") * 19 + H("aa 0c 04 17 70 2e")),
    # a Micro Maestro's way: 0x84, channel, 0x70, 0x2E per channel
    ("maestro", {"single_targets": True},
     b"".join(bytes([0x84, c, 0x70, 0x2E]) for c in range(3, 23))),
    # Pololu mode, Command 4: 0x80, 0x01, 0x04, servo, 3000 = 0x17, 0x38 [SSC "Command 4"]
    ("pololu-ssc", {}, b"".join(bytes([0x80, 1, 4, s, 0x17, 0x38]) for s in range(20))),
    # Mini SSC II: 0xFF, servo number (16 N + output), 127 = neutral [SSC "Mini SSC II mode"]
    ("pololu-ssc", {"minissc": True},
     b"".join(bytes([0xFF, s, 0x7F]) for s in [*range(8), *range(16, 24), *range(32, 36)])),
]  # fmt: skip


@pytest.mark.parametrize(("name", "edit", "want"), AT_1500)
def test_the_first_frame_of_a_long_ramp_is_the_manuals_bytes_for_1500_us(name, edit, want):
    """A ramp of a billion commands from 1500 us: the first command is within a micro-us of
    1500 us for every servo, so its frame is known byte for byte."""
    hw = _variant(name, "equilibrium", **edit)
    p = load_params()
    keys = [boards.line_key(hw.board(s.board), s.channel) for s in hw.servos]
    n = len(keys)
    fast = fast_step.CompiledStep(
        hw, _bus(hw, edit), keys, configure(p), np.array(p.muscles.moment_arms_m, dtype=float),
        np.full(n, 1500.0), None, 10**9, None, len(COLUMNS) + n + 4,
    )  # fmt: skip
    compiled = len(fast_step.sample_step.signatures)
    nb = fast.step(initial_state(), np.zeros(3), np.zeros(3), new_signals(), 0.5, True, 0.0)
    assert len(fast_step.sample_step.signatures) == compiled  # warmed with the step's types
    assert np.all(np.abs(fast.pulses - 1500.0) < 1e-6)
    assert bytes(fast.frame[:nb]) == want
