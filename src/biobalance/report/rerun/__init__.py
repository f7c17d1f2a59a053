"""A run as a Rerun recording: every logged signal as a time series, the robot in 3-D.

`Rerun <https://rerun.io>`_ (``rerun-sdk``, the ``viz`` extra) is the viewer LeRobot and many
MuJoCo users record with; a recording can be scrubbed, zoomed and compared, live or from an
``.rrd`` file. This module turns a run's log (any ``columns`` + ``rows`` table: a
:class:`~biobalance.trajectory.Trajectory`, a run folder's ``trajectory.csv``, the hardware
runner's log) into one, following Rerun's conventions:

- one *explicit entity path* per signal (:func:`entity_path`): ``/angles/measured/ankle``,
  ``/torques/controller/hip``, ``/muscles/force/active/hip_pos``, ``/servos/pulse/<servo>``,
  ``/ground/force/z``, ... (values in the log's SI units, the unit in the series' name);
- high-rate series sent in one call per entity with ``send_columns`` on the ``time`` timeline
  (a duration [s] = the log's ``t``), never logged sample by sample;
- the robot's 3-D pose from the robot file's own geometry: each geom of the file drawn once
  (static) under its body's entity, each body's world pose per sample as a ``Transform3D``,
  computed with MuJoCo's forward kinematics of the logged joint angles (the same
  :class:`~biobalance.report.animation.kinematics.Kinematics` the animation uses, so a contact
  run's logged foot pose moves the whole robot);
- a blueprint (:func:`blueprint`) with the panels a balance researcher watches: the 3-D view
  with the ground reaction arrow at the centre of pressure, joint angles, torques, muscle
  forces, the ground reaction, gains and neural input, stretch commands, servo pulses.

``rerun`` is imported through :func:`biobalance.config.extras.require`, so a missing extra
ends a command with one line.

Modules: :mod:`~biobalance.report.rerun.entities` (column -> entity path, the blueprint),
:mod:`~biobalance.report.rerun.robot_3d` (the robot's geometry and poses),
:mod:`~biobalance.report.rerun.robot_file` (the robot drawn by Rerun's own MJCF/URDF loader),
:mod:`~biobalance.report.rerun.viewer` (where a recording goes: a viewer here or elsewhere, a
served web viewer), :mod:`~biobalance.report.rerun.recording` (open, send, close; a run or a
run folder in one call), :mod:`~biobalance.report.rerun.follow` (a log streamed as it is
written: ``run --rerun``) and :mod:`~biobalance.report.rerun.emulator_stream`
(``emulate --rerun``). Every name
in ``__all__`` is importable from ``biobalance.report.rerun`` itself.
"""

from __future__ import annotations

from biobalance.report.rerun.emulator_stream import (
    EMULATOR_BLOCK_S,
    EmulatorStream,
    emulator_columns,
)
from biobalance.report.rerun.entities import APPLICATION_ID, RULES, TIMELINE, blueprint, entity_path
from biobalance.report.rerun.recording import (
    Recorder,
    open_recording,
    record_run,
    record_run_folder,
    send_log,
)
from biobalance.report.rerun.robot_3d import ARROW_M_PER_WEIGHT

__all__ = [
    "APPLICATION_ID",
    "ARROW_M_PER_WEIGHT",
    "EMULATOR_BLOCK_S",
    "RULES",
    "TIMELINE",
    "EmulatorStream",
    "Recorder",
    "blueprint",
    "emulator_columns",
    "entity_path",
    "open_recording",
    "record_run",
    "record_run_folder",
    "send_log",
]
