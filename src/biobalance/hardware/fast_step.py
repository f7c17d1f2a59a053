"""The hardware loop's step, compiled: one numba call per sample, nothing allocated.

One call of :func:`sample_step` does what the runner's Python path does with many small numpy
operations and a dict per command (target: step p99 <= 100 us,
benchmarks/bench_hardware_loop.py):

    joint-limit check -> controller_step (the simulator's own, control/controller.py)
      -> every command: the realisation's pipeline (hardware/pipeline/: "torque" = Fig. 5,
         "equilibrium" = s_f sets each spring's rest length) -> the runner's clamp count
         -> bumpless-start ramp and per-command step limit (hardware/safety.CommandShaper)
         -> the bytes of the servo controllers' frame (the vendor drivers' encoder)
      -> the log row (trajectory.log_row + pulses + counts)

Its stages are the ones every loop calls, not copies: the pulses are
:mod:`biobalance.hardware.pipeline.pulses` (what ``pipeline.command_pulses`` calls), the ramp
and step limit :func:`~biobalance.hardware.safety.shape_command` (what ``CommandShaper``
calls), the frame's bytes the vendor's encoder (what the driver's ``frame`` calls:
:func:`~biobalance.hardware.pololu.maestro.maestro_encode`,
:func:`~biobalance.hardware.pololu.ssc.ssc_encode`) following the driver's public
``frame_plan``.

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
from biobalance.hardware.pololu.maestro import Maestro, maestro_encode
from biobalance.hardware.pololu.ssc import SscChain, ssc_encode
from biobalance.hardware.pololu.wire import FRAME_ROW_BYTES
from biobalance.hardware.safety import shape_command
from biobalance.trajectory import COLUMNS, log_row

__all__ = [
    "NONFINITE",
    "CompiledStep",
    "compiled_pulses",
    "sample_step",
]

#: :func:`sample_step`'s return for a non-finite pipeline input (the reference path raises).
NONFINITE = -100

TORQUE, EQUILIBRIUM = 0, 1  # realisation codes, pipeline.REALISATIONS order
#: The vendor encoder of each driver that has one (``sample_step``'s ``encoder``).
MAESTRO, SSC = 0, 1
_ENCODERS = ((Maestro, MAESTRO), (SscChain, SSC))
# Shaper scalars: the step limit [us] (NaN: none), the ramp's commands.
_MAX_STEP, _N_RAMP = range(2)
# Counters: commands so far, step-limited (total, last), clamped (total, last), driver clamps.
_K, _HELD_ALL, _HELD_LAST, _CLAMP_ALL, _CLAMP_LAST, _DRIVER = range(6)


# --- the kernels ----------------------------------------------------------------------------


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
def _encode(encoder, pulses, plan, frame, counts) -> int:
    # The driver's frame(): its vendor's encoder (a NaN refused first), its clamps counted.
    for i in range(pulses.shape[0]):
        if math.isnan(pulses[i]):
            return NONFINITE
    if encoder == MAESTRO:
        nb, clamped = maestro_encode(pulses, plan, frame)
    else:
        nb, clamped = ssc_encode(pulses, plan, frame)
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
    encoder,
    plan,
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
    encoder, plan : int, numpy.ndarray
        :data:`MAESTRO` or :data:`SSC`, and the driver's ``frame_plan``.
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
        nb = _encode(encoder, pulses, plan, frame, counts)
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
        encoder = next((e for cls, e in _ENCODERS if isinstance(driver, cls)), None)
        if encoder is None:
            raise TypeError(f"no compiled encoding for {type(driver).__name__}")
        plan = driver.frame_plan(keys)  # a running frame: no 8-servo Set Parameters "on"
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
        self.frame = np.zeros(FRAME_ROW_BYTES * n, dtype=np.uint8)
        self.row = np.zeros(n_columns)
        # sample_step's arguments after the sample's own, in its order
        self._run = (
            self.realisation, self.table, self.spring, self.arms, self.bounds, self.start,
            self.last, self.shaper, self.counts, self.target, self.pulses, encoder, plan,
            self.frame, self.row,
        )  # fmt: skip
        self._warm()

    def _warm(self) -> None:
        """Compile (or load from numba's cache) the kernel now, not at the first sample: one
        call on scratch copies, with the argument types the runner passes."""
        z = np.zeros(3)
        written = (self.last, self.counts, self.target, self.pulses, self.frame, self.row)
        scratch = [a.copy() if any(a is w for w in written) else a for a in self._run]
        sample_step(self.cfg, initial_state(), z, z, new_signals(), 0.5, True, 0.0, *scratch)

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
        return sample_step(self.cfg, state, q, qd, sig, limit_rad, command, t_s, *self._run)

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
