"""The hardware loop's step, compiled: one numba call per sample, nothing allocated.

One call of :func:`sample_step` does what the runner's Python path does with many small numpy
operations and a dict per command (target: step p99 <= 100 us,
benchmarks/bench_hardware_loop.py):

    joint-limit check -> controller_step (the simulator's own, control/controller.py)
      -> every command: the realisation's pipeline (hardware/pipeline/: "torque" = Fig. 5,
         "equilibrium" = s_f sets each spring's rest length) -> the runner's clamp count
         -> bumpless-start ramp and per-command step limit (hardware/safety.CommandShaper)
         -> the bytes of the servo controllers' frame (the vendor drivers' encoding)
      -> the log row (trajectory.log_row + pulses + counts)

Its stages are the ones every loop calls, not copies: the pulses are
:mod:`biobalance.hardware.pipeline.pulses` (what ``pipeline.command_pulses`` calls), the ramp
and step limit :func:`~biobalance.hardware.safety.shape_command` (what ``CommandShaper``
calls). What it adds is the vendor frame's bytes (:func:`frame_plan`, :func:`_encode`), which
tests/hardware/test_fast_step.py checks byte for byte against the drivers' own ``frame`` for the
Maestro (compact and Pololu protocol, single and multiple targets) and the 8-servo
controller (Pololu and Mini SSC mode).

What stays in Python (rare, and where the reference code must speak): a non-finite input to
the pipeline (the kernel returns :data:`NONFINITE` and the runner calls the reference path,
which raises its own error), and the 8-servo controller's first command, whose Set
Parameters "on" prefix the driver keeps track of (:attr:`CompiledStep.steady`).

Device side: no port, nothing of the loop is imported; the loop (hardware/runner.py) calls it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from biobalance.control.controller import (
    ControllerConfig,
    controller_step,
    initial_state,
    new_signals,
)
from biobalance.hardware import pipeline
from biobalance.hardware.bus import ServoBus
from biobalance.hardware.config import HardwareConfig
from biobalance.hardware.pipeline.pulses import equilibrium_pulses, torque_pulses
from biobalance.hardware.pololu import maestro as mae
from biobalance.hardware.pololu import ssc
from biobalance.hardware.pololu.maestro import Maestro
from biobalance.hardware.pololu.maestro.driver import consecutive_runs
from biobalance.hardware.pololu.minissc import MINI_SSC_SYNC
from biobalance.hardware.pololu.ssc import SscChain
from biobalance.hardware.safety import shape_command
from biobalance.trajectory import COLUMNS, log_row

__all__ = [
    "NONFINITE",
    "CompiledStep",
    "compiled_pulses",
    "frame_plan",
    "sample_step",
]

#: :func:`sample_step`'s return for a non-finite pipeline input (the reference path raises).
NONFINITE = -100

TORQUE, EQUILIBRIUM = 0, 1  # realisation codes, pipeline.REALISATIONS order
# Columns of a frame slot (frame_plan): servo index, first byte, byte layout, value rule,
# lowest and highest value.
_S_SERVO, _S_POS, _S_BYTES, _S_RULE, _S_VLO, _S_VHI = range(6)
LO7_HI7, HI7_LO7, ONE_BYTE = 0, 1, 2  # byte layouts (pololu.wire.lo7_hi7, hi_lo7; Mini SSC)
GRID, MINISSC = 0, 1  # value rules (bus.nearest_units; minissc.minissc_nearest)
# Columns of a slot's floats: the limits [us], units per us, Mini SSC neutral and range [us].
_F_LO, _F_HI, _F_PER_US, _F_NEUTRAL, _F_RANGE = range(5)
# Shaper scalars: the step limit [us] (NaN: none), the ramp's commands.
_MAX_STEP, _N_RAMP = range(2)
# Counters: commands so far, step-limited (total, last), clamped (total, last), driver clamps.
_K, _HELD_ALL, _HELD_LAST, _CLAMP_ALL, _CLAMP_LAST, _DRIVER = range(6)


def frame_plan(driver: ServoBus, keys: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame the driver's ``frame`` writes for every servo, as a template and value slots.

    For a given set of servos the frame's layout is fixed (commands, channels, runs of Set
    Multiple Targets); only each servo's value changes. Built from the driver's own settings
    (device number, multiple targets, per-servo limits on the wire's grid).

    Parameters
    ----------
    driver : ServoBus
        A :class:`~biobalance.hardware.pololu.maestro.Maestro` or
        :class:`~biobalance.hardware.pololu.ssc.SscChain`.
    keys : list of int
        Each servo's key on the bus, in the hardware file's servo order.

    Returns
    -------
    template : numpy.ndarray of uint8
        The frame with every value byte 0.
    slots : numpy.ndarray of int64, shape (n, 6)
        Per servo in frame order: servo index, first value byte, byte layout, value rule,
        lowest and highest value.
    slot_f : numpy.ndarray, shape (n, 5)
        Per slot: limits [us], units per us, Mini SSC neutral and range [us].

    Raises
    ------
    TypeError
        For a driver without a compiled encoding.
    """
    index = {k: i for i, k in enumerate(keys)}
    out: list[int] = []
    slots: list[list[int]] = []
    slot_f: list[list[float]] = []

    def slot(key, layout, rule, vlo, vhi, per_us=0.0, neutral=0.0, range_us=1.0):
        lo, hi = driver.limits[key]
        slots.append([index[key], len(out), layout, rule, vlo, vhi])
        slot_f.append([lo, hi, per_us, neutral, range_us])
        out.extend([0] * (1 if layout == ONE_BYTE else 2))

    if isinstance(driver, Maestro):
        dev = driver.device_number
        per_us = mae.TARGET_UNITS_PER_US

        def head(cmd):  # the compact command byte, or the Pololu protocol's three bytes
            return [cmd] if dev is None else [mae.POLOLU_PROTOCOL_START, dev, cmd & 0x7F]

        for run in consecutive_runs(sorted(keys)):  # as the driver groups them
            if driver.multiple_targets and len(run) > 1:  # one Set Multiple Targets
                out.extend([*head(mae.MAESTRO_SET_MULTIPLE_TARGETS), len(run), run[0]])
                heads = [[] for _ in run]
            else:  # one Set Target per channel
                heads = [[*head(mae.MAESTRO_SET_TARGET), c] for c in run]
            for c, h in zip(run, heads, strict=True):
                out.extend(h)
                lo, hi = driver.limits[c]
                # bus.GridLimits: the limits as whole units of the wire's grid
                slot(c, LO7_HI7, GRID, math.ceil(lo * per_us), math.floor(hi * per_us), per_us)
        return _arrays(out, slots, slot_f)
    if isinstance(driver, SscChain):
        for key in sorted(keys):
            b, ch, (vlo, vhi) = driver.wire_of(key)  # its board, output and wire values
            wire_servo = b.wire_servo(ch)
            if b.protocol == "pololu":
                out.extend(
                    [ssc.SSC_POLOLU_START, b.device_number, ssc.SSC_CMD_SET_POSITION_ABSOLUTE]
                )
                out.append(wire_servo)
                slot(key, HI7_LO7, GRID, vlo, vhi, float(ssc.ABSOLUTE_UNITS_PER_US))
            else:
                out.extend([MINI_SSC_SYNC, wire_servo])
                slot(key, ONE_BYTE, MINISSC, vlo, vhi, 0.0, b.neutral_us, b.minissc_range_us)
        return _arrays(out, slots, slot_f)
    raise TypeError(f"no compiled encoding for {type(driver).__name__}")


def _arrays(out, slots, slot_f):
    return (
        np.array(out, dtype=np.uint8),
        np.array(slots, dtype=np.int64).reshape(-1, 6),
        np.array(slot_f, dtype=float).reshape(-1, 5),
    )


# --- the kernels ----------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _round_half_even(x: float) -> float:
    # Python's round() and numpy's rint(): the nearest integer, ties to even.
    r = math.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and r % 2.0 == 1.0):
        r += 1.0
    return r


@njit(cache=True, nogil=True)
def compiled_pulses(realisation, c, spring, arms, tau, stretch_filt, out) -> bool:
    """The realisation's pulses for one sample: ``pipeline.command_pulses`` (q = None).

    Parameters
    ----------
    realisation : int
        :data:`TORQUE` or :data:`EQUILIBRIUM`.
    c, spring : numpy.ndarray
        The servo table and ``pipeline.spring_row`` (its pretension).
    arms : numpy.ndarray, shape (6, 3)
        R [m] (equilibrium realisation).
    tau : numpy.ndarray, shape (3,)
        Joint torques [N m] (torque realisation).
    stretch_filt : numpy.ndarray, shape (6,)
        s_f [m] (equilibrium realisation).
    out : numpy.ndarray, shape (n_servos,)
        Receives the clamped pulses [us], servo order.

    Returns
    -------
    bool
        False where the input is not finite (the reference path raises; ``out`` is not
        meaningful).
    """
    if realisation == EQUILIBRIUM:
        for m in range(6):
            if not math.isfinite(stretch_filt[m]):
                return False
        equilibrium_pulses(c, spring, stretch_filt, arms, out)
        return True
    for j in range(3):
        if not math.isfinite(tau[j]):
            return False
    torque_pulses(c, spring, tau, tau, False, out)  # q unread without the correction
    return True


@njit(cache=True, nogil=True)
def _encode(pulses, template, slots, slot_f, frame, counts) -> int:
    # The drivers' frame(): each value clamped into its limits (bus.clamp_target), onto the
    # wire's grid (bus.nearest_units / minissc.minissc_nearest, clamped), laid out as bytes.
    nb = template.shape[0]
    for b in range(nb):
        frame[b] = template[b]
    clamped = 0
    for s in range(slots.shape[0]):
        x = pulses[slots[s, _S_SERVO]]
        if math.isnan(x):
            return NONFINITE
        lo, hi = slot_f[s, _F_LO], slot_f[s, _F_HI]
        if x < lo:
            x = lo
            clamped += 1
        elif x > hi:
            x = hi
            clamped += 1
        if slots[s, _S_RULE] == GRID:
            v = _round_half_even(x * slot_f[s, _F_PER_US])
        else:
            v = _round_half_even(127 + 127 * (x - slot_f[s, _F_NEUTRAL]) / slot_f[s, _F_RANGE])
        u = int(min(float(slots[s, _S_VHI]), max(float(slots[s, _S_VLO]), v)))
        pos = slots[s, _S_POS]
        layout = slots[s, _S_BYTES]
        if layout == LO7_HI7:
            frame[pos] = u & 0x7F
            frame[pos + 1] = (u >> 7) & 0x7F
        elif layout == HI7_LO7:
            frame[pos] = (u >> 7) & 0x7F
            frame[pos + 1] = u & 0x7F
        else:
            frame[pos] = u
    counts[_DRIVER] += clamped
    return nb


@njit(cache=True, nogil=True)
def sample_step(
    cfg,
    state,
    q,
    qd,
    sig,
    limit_rad,
    command,
    t_s,
    realisation,
    c,
    spring,
    arms,
    bounds,
    start,
    last,
    shaper,
    counts,
    target,
    pulses,
    template,
    slots,
    slot_f,
    frame,
    row,
) -> int:
    """One sample of the runner: limit check, controller, and on a command sample the
    pipeline, clamp count, ramp and step limit, the frame's bytes; the log row.

    Parameters
    ----------
    cfg, state, q, qd, sig
        As for :func:`~biobalance.control.controller.controller_step` (q [rad], qd [rad/s]).
    limit_rad : float
        The joint limit [rad].
    command : bool
        Whether this sample sends a command.
    t_s : float
        Sample time [s], for the log.
    realisation, c, spring, arms
        As for :func:`compiled_pulses`.
    bounds : numpy.ndarray, shape (2, n_servos)
        The runner's clamp-count limits [us] (min, max); NaN: not counted.
    start, last : numpy.ndarray, shape (n_servos,)
        The shaper's start pulses and last command [us] (``last`` advanced).
    shaper : numpy.ndarray, shape (2,)
        Step limit [us] (NaN: none) and ramp commands.
    counts : numpy.ndarray of int64, shape (6,)
        Commands, step-limited pulses (total, last), clamped pulses (total, last), driver
        clamps; advanced.
    target, pulses : numpy.ndarray, shape (n_servos,)
        Receive the pipeline's pulses and the shaped ones [us].
    template, slots, slot_f : numpy.ndarray
        :func:`frame_plan`.
    frame : numpy.ndarray of uint8
        Receives the bytes.
    row : numpy.ndarray
        The log row: :data:`~biobalance.trajectory.COLUMNS`, pulses, clamped and
        step-limited counts (the last two entries, period and step time, are the caller's).

    Returns
    -------
    int
        Bytes in ``frame`` (0 on a sample without a command); ``-1 - j`` when joint j is
        past the limit (nothing else done); :data:`NONFINITE` when the pipeline's input is
        not finite (the controller has run; the caller takes the reference path).
    """
    for j in range(3):
        if abs(q[j]) > limit_rad:
            return -1 - j
    controller_step(cfg, state, q, qd, sig)
    nb = 0
    if command:
        if not compiled_pulses(realisation, c, spring, arms, sig.tau, sig.stretch_filt, target):
            return NONFINITE
        clamped = 0
        for i in range(target.shape[0]):
            if target[i] <= bounds[0, i] or target[i] >= bounds[1, i]:
                clamped += 1
        counts[_CLAMP_LAST] = clamped
        counts[_CLAMP_ALL] += clamped
        # the ramp and the step limit (CommandShaper's own function)
        n_ramp, max_step = int(shaper[_N_RAMP]), shaper[_MAX_STEP]
        held = shape_command(start, last, counts[_K], n_ramp, max_step, target, pulses)
        if not math.isnan(max_step):
            counts[_HELD_LAST] = held
            counts[_HELD_ALL] += held
        counts[_K] += 1
        nb = _encode(pulses, template, slots, slot_f, frame, counts)
        if nb < 0:
            return nb
    log_row(row, t_s, q, qd, sig)
    n_log = len(COLUMNS)
    n = pulses.shape[0]
    for i in range(n):
        row[n_log + i] = pulses[i]
    row[n_log + n] = counts[_CLAMP_LAST]
    row[n_log + n + 1] = counts[_HELD_LAST]
    return nb


class CompiledStep:
    """The buffers and plans of :func:`sample_step` for one run.

    Parameters
    ----------
    hw : HardwareConfig
        The description (read here once; never in the loop).
    driver : ServoBus
        The servos' bus (its limits and wire settings give the frame).
    keys : list of int
        Each servo's key on the bus, servo order.
    cfg : ControllerConfig
        The controller (:func:`~biobalance.control.controller.configure`).
    moment_arms : numpy.ndarray, shape (6, 3)
        R [m] for the equilibrium realisation.
    start_us : numpy.ndarray
        Where the bumpless start ramps from [us].
    max_step_us : float or None
        The per-command step limit [us].
    ramp_commands : int
        Commands of the ramp (0 or 1: none).
    bounds_us : tuple of numpy.ndarray, optional
        (min, max) per servo: targets at or past them are counted as clamped.
    n_columns : int
        The log row's length.

    Attributes
    ----------
    pulses : numpy.ndarray
        The last command [us] (NaN before the first).
    row : numpy.ndarray
        The sample's log row.
    frame : numpy.ndarray of uint8
        The last command's bytes (``frame[:n]``).
    """

    def __init__(
        self,
        hw: HardwareConfig,
        driver: ServoBus,
        keys: list[int],
        cfg: ControllerConfig,
        moment_arms: np.ndarray,
        start_us: np.ndarray,
        max_step_us: float | None,
        ramp_commands: int,
        bounds_us: tuple[np.ndarray, np.ndarray] | None,
        n_columns: int,
    ) -> None:
        n = len(keys)
        self.driver = driver
        self.cfg = cfg
        self.realisation = pipeline.REALISATIONS.index(
            pipeline.check_realisation(hw.control.realisation)
        )
        self.table = pipeline.ServoArrays.of(hw).pipeline_table
        self.spring = pipeline.spring_row(hw)
        self.arms = np.ascontiguousarray(moment_arms, dtype=float)
        if self.arms.shape != (6, 3):
            raise ValueError("compiled step: need R (6, 3)")
        self.template, self.slots, self.slot_f = frame_plan(driver, keys)
        self.bounds = np.full((2, n), np.nan)
        if bounds_us is not None:
            self.bounds[0], self.bounds[1] = bounds_us
        self.start = np.array(start_us, dtype=float)
        self.last = self.start.copy()
        self.shaper = np.array(
            [np.nan if max_step_us is None else float(max_step_us), max(1, int(ramp_commands))]
        )
        self.counts = np.zeros(6, dtype=np.int64)
        self.target = np.zeros(n)
        self.pulses = np.full(n, np.nan)
        self.frame = np.zeros(self.template.size, dtype=np.uint8)
        self.row = np.zeros(n_columns)
        self._warm()

    def _warm(self) -> None:
        """Compile (or load from numba's cache) the kernel now, not at the first sample: one
        call on scratch copies, with the argument types the runner passes."""
        z = np.zeros(3)
        sample_step(
            self.cfg, initial_state(), z, z, new_signals(), 0.5, True, 0.0, self.realisation,
            self.table, self.spring, self.arms, self.bounds, self.start.copy(), self.last.copy(),
            self.shaper, self.counts.copy(), self.target.copy(), self.pulses.copy(), self.template,
            self.slots, self.slot_f, self.frame.copy(), self.row.copy(),
        )  # fmt: skip

    def step(self, state, q, qd, sig, limit_rad: float, command: bool, t_s: float) -> int:
        """:func:`sample_step` with this run's buffers.

        Parameters
        ----------
        state, q, qd, sig
            The controller's state, measured q [rad] and qd [rad/s], the signals.
        limit_rad : float
            Joint limit [rad].
        command : bool
            Whether this sample sends a command.
        t_s : float
            Sample time [s].

        Returns
        -------
        int
            As :func:`sample_step`.
        """
        return sample_step(
            self.cfg,
            state,
            q,
            qd,
            sig,
            limit_rad,
            command,
            t_s,
            self.realisation,
            self.table,
            self.spring,
            self.arms,
            self.bounds,
            self.start,
            self.last,
            self.shaper,
            self.counts,
            self.target,
            self.pulses,
            self.template,
            self.slots,
            self.slot_f,
            self.frame,
            self.row,
        )

    @property
    def step_limited(self) -> int:
        """Pulses the step limit held back so far."""
        return int(self.counts[_HELD_ALL])

    @property
    def clamped(self) -> int:
        """Targets at or past the clamp-count limits so far."""
        return int(self.counts[_CLAMP_ALL])

    @property
    def steady(self) -> bool:
        """Whether the compiled frame is what the driver would send now (False while an
        8-servo controller still owes its servos a Set Parameters "on")."""
        return not (isinstance(self.driver, SscChain) and self.driver.owes_on)
