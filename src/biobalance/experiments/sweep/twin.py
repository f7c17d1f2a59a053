"""The actuator twin of a sweep or a tune: the keys that say which robot the trials run.

A spec file's top level, or its ``[base]``, may hold (docs/sweep.md):

``feet``             "fixed" or "contact" (the same as ``plant.feet``)
``actuators``        "muscles" (default: the muscle model) or "servo" (the actuator twin)
``hardware``         the hardware file (relative to the spec file), with ``actuators = "servo"``
``physical``         a deviation file (``identify``'s ``identified.toml``, or ``emulate --truth``'s
                     JSON; relative to the spec file): the physical robot the trials run is the
                     deviated one, the random axes' unknowns compose on top of it; the
                     pipeline keeps believing ``hardware`` (docs/identification.md)
``sensing``          true: the controller sees the file's potentiometers (resolution,
                     filtered-difference velocity), as on the robot (default false)
``realisation``      "torque" or "equilibrium": overrides the file's ``[control] realisation``
``stall``            the servos' stall torque modelled (default true)
``stand_ankle_deg``  the largest |ankle| [deg] of a run that still "stands" (default 5)
``controller_off``   true (default): every trial runs a second time with the controller off,
                     the same draw and noise seed, and its summary says whether it stood
                     *balanced by the controller* (stands, falls with it off) or *held by the
                     springs* (stands either way; SPEC 7); false skips the second run

With the twin every trial runs on MuJoCo through
:func:`biobalance.experiments.trials.run_trials` (its compiled twin engine where it applies),
each trial's summary is :func:`~biobalance.experiments.trials.robot_summary`; the pipeline
keeps the file's values, the emulated robot gets the drawn unknowns
(:func:`~biobalance.experiments.trials.physical_hardware`), on top of ``physical``'s
deviations where given (:func:`~biobalance.experiments.trials.build_trial_plant`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from biobalance.config.errors import InputError, dotted_keys
from biobalance.config.params import Params
from biobalance.experiments.identify.deviation import Deviation, load_physical
from biobalance.experiments.trials import STAND_ANKLE_DEG, Trial
from biobalance.hardware.config import HardwareConfig, load_hardware, with_realisation

__all__ = [
    "TWIN_KEYS",
    "TwinKeys",
    "TwinSetup",
    "load_twin_spec",
    "pop_twin_keys",
    "twin_setup",
]

TWIN_KEYS = (
    "feet",
    "actuators",
    "hardware",
    "physical",
    "sensing",
    "realisation",
    "stall",
    "stand_ankle_deg",
    "controller_off",
)


class TwinKeys(BaseModel):
    """The twin keys as written (module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    feet: Literal["fixed", "contact"] | None = None
    actuators: Literal["muscles", "servo"] = "muscles"
    hardware: str | None = None
    physical: str | None = None
    sensing: bool = False
    realisation: Literal["torque", "equilibrium"] | None = None
    stall: bool = True
    stand_ankle_deg: Annotated[float, Field(gt=0, allow_inf_nan=False, strict=True)] = (
        STAND_ANKLE_DEG  # strict: a TOML bool is not a number
    )
    controller_off: bool = True


@dataclass(frozen=True)
class TwinSetup:
    """The twin every trial runs, resolved.

    Attributes
    ----------
    hardware : HardwareConfig
        What the pipeline believes (the file, with ``realisation`` applied).
    hardware_path : Path
        The file.
    hardware_sha256 : str
        Its bytes' sha256 (part of the spec's hash).
    sensing : bool
        The controller sees the potentiometers.
    stall : bool
        The servos' stall torque is modelled.
    realisation : str
        The realisation the twin runs.
    stand_ankle_deg : float
        The "stands" criterion's largest |ankle| [deg].
    deviation : Deviation, optional
        The physical robot's deviations from the files (``physical``); None: the files' robot.
    physical_path : Path, optional
        The deviation file.
    physical_sha256 : str, optional
        Its bytes' sha256 (part of the spec's hash).
    controller_off : bool
        Every trial also runs with the controller off (same draw, same noise seed), so that
        each stand is labelled balanced by the controller or held by the springs (SPEC 7).
    """

    hardware: HardwareConfig
    hardware_path: Path
    hardware_sha256: str
    sensing: bool
    stall: bool
    realisation: str
    stand_ankle_deg: float
    deviation: Deviation | None = None
    physical_path: Path | None = None
    physical_sha256: str | None = None
    controller_off: bool = True

    @property
    def servos(self) -> tuple[str, ...]:
        """The hardware file's servo names, in order.

        Returns
        -------
        tuple of str
        """
        return tuple(s.name for s in self.hardware.servos)

    def gain_updates(self) -> dict[str, Any]:
        """The hardware file's ``[control]`` gains as parameter updates (the gains its
        realisation was tuned with; a spec's ``[base]`` and axes override them).

        Returns
        -------
        dict
            ``controller.kp`` / ``controller.kd_over_kp`` where the file gives them.
        """
        return self.hardware.control.gain_updates()

    def trial(self, updates: Mapping[str, Any]) -> Trial:
        """One trial of this twin.

        Parameters
        ----------
        updates : mapping
            The trial's parameter updates and unknowns.

        Returns
        -------
        Trial
            For :func:`biobalance.experiments.trials.run_trials` (engine ``"mujoco"``).
        """
        from biobalance.sim.twin import ServoOptions

        return Trial(
            dict(updates),
            self.hardware,
            ServoOptions(stall=self.stall),
            self.sensing,
            self.deviation,
        )

    def record(self) -> dict[str, Any]:
        """What decides the results, as JSON (the spec's hash, ``sweep.json``).

        Returns
        -------
        dict
        """
        rec: dict[str, Any] = {
            "hardware": str(self.hardware_path),
            "hardware_sha256": self.hardware_sha256,
            "sensing": self.sensing,
            "stall": self.stall,
            "realisation": self.realisation,
            "stand_ankle_deg": self.stand_ankle_deg,
            "controller_off": self.controller_off,
        }
        if self.deviation is not None:  # absent otherwise: earlier folders' hashes unchanged
            rec["physical"] = str(self.physical_path)
            rec["physical_sha256"] = self.physical_sha256
            rec["deviation"] = {
                **self.deviation.values,
                "slack_error_deg": list(self.deviation.slack_error_deg),
            }
        return rec


def pop_twin_keys(data: dict[str, Any], base: dict[str, Any], where: str) -> dict[str, Any]:
    """Take the twin keys out of a spec's top level and its ``[base]`` (both changed).

    Parameters
    ----------
    data : dict
        The spec's top-level table.
    base : dict
        Its ``[base]`` table.
    where : str
        The file, for messages.

    Returns
    -------
    dict
        The twin keys found.

    Raises
    ------
    InputError
        For a key given both at the top level and in ``[base]``.
    """
    found: dict[str, Any] = {}
    for key in TWIN_KEYS:
        if key in data and not isinstance(data[key], dict):
            found[key] = data.pop(key)
        if key in base and not isinstance(base[key], dict):
            if key in found:
                raise InputError(f"{where}: '{key}': given both at the top level and in [base]")
            found[key] = base.pop(key)
    return found


def twin_setup(
    keys: Mapping[str, Any], where: str, relative_to: Path | None = None
) -> tuple[TwinSetup | None, str | None]:
    """Check the twin keys and load the hardware file.

    Parameters
    ----------
    keys : mapping
        The keys (:func:`pop_twin_keys`, or the tune command's flags).
    where : str
        The spec file (or "tune"), for messages.
    relative_to : Path, optional
        The folder a relative ``hardware`` path is read from (the spec file's); None: as
        given.

    Returns
    -------
    twin : TwinSetup or None
        None with ``actuators = "muscles"``.
    feet : str or None
        ``plant.feet`` where ``feet`` was given.

    Raises
    ------
    InputError
        One line for a bad value, a missing or invalid hardware file, a hardware file
        without ``actuators = "servo"`` or the other way round.
    """
    try:
        k = TwinKeys.model_validate(dict(keys))
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"]) or "twin"
        raise InputError(f"{where}: '{key}': {err['msg'].removeprefix('Value error, ')}") from None
    if k.actuators == "muscles":
        extra = [n for n in ("hardware", "physical", "realisation") if getattr(k, n) is not None]
        extra += ["sensing"] if k.sensing else []
        if extra:
            raise InputError(f"{where}: '{extra[0]}': needs actuators = \"servo\"")
        return None, k.feet
    if k.hardware is None:
        raise InputError(f"{where}: 'hardware': actuators = \"servo\" needs a hardware file")
    path = Path(k.hardware).expanduser()
    if relative_to is not None and not path.is_absolute():
        path = relative_to / path
    if not path.is_file():
        raise InputError(f"{where}: 'hardware': no such file {path}")
    hw = load_hardware(path)
    if k.realisation is not None and k.realisation != hw.control.realisation:
        # with_realisation also drops the file's gains, which were tuned for its own realisation
        hw = with_realisation(hw, k.realisation)
    if k.sensing:
        joints = {pot.joint for pot in hw.potentiometers}
        missing = [j for j in ("ankle", "knee", "hip") if j not in joints]
        if missing:
            raise InputError(
                f"{where}: 'sensing': {path} has no potentiometer for {', '.join(missing)}"
            )
    dev, dev_path, dev_sha = None, None, None
    if k.physical is not None:
        dev_path = Path(k.physical).expanduser()
        if relative_to is not None and not dev_path.is_absolute():
            dev_path = relative_to / dev_path
        dev = load_physical(dev_path, hw, where)
        dev_sha = hashlib.sha256(dev_path.read_bytes()).hexdigest()
    twin = TwinSetup(
        hardware=hw,
        hardware_path=path,
        hardware_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
        sensing=k.sensing,
        stall=k.stall,
        realisation=hw.control.realisation,
        stand_ankle_deg=k.stand_ankle_deg,
        controller_off=k.controller_off,
        deviation=dev,
        physical_path=dev_path,
        physical_sha256=dev_sha,
    )
    return twin, k.feet


def load_twin_spec(
    path: str | Path, base: Params, overrides: Mapping[str, Any] | None = None
) -> tuple[Params, TwinSetup | None]:
    """The base parameters and the twin of a spec file, for a command that runs its own
    trials (``tune --spec``): the top-level twin keys and ``[base]``; other sections ignored.

    Parameters
    ----------
    path : str or Path
        The spec (TOML).
    base : Params
        The parameters before its ``[base]``.
    overrides : mapping, optional
        Twin keys given on the command line; they replace the file's.

    Returns
    -------
    (Params, TwinSetup or None)
        The resolved parameters (``feet`` as ``plant.feet``) and the twin.

    Raises
    ------
    InputError
        One line, naming the file and the key.
    """
    from biobalance.config.errors import read_toml

    path = Path(path)
    where = str(path)
    data = dict(read_toml(path, "spec"))
    raw_base = data.get("base", {})
    if not isinstance(raw_base, dict):
        raise InputError(f"{where}: 'base' must be a table")
    flat = dotted_keys(raw_base)
    keys = pop_twin_keys(data, flat, where)
    keys.update(overrides or {})
    twin, feet = twin_setup(keys, where, path.parent)
    if feet is not None:
        flat["plant.feet"] = feet
    if twin is not None:  # the hardware file's own gains, under the spec's [base]
        base = base.with_updates(twin.gain_updates())
    try:
        p = base.with_updates(flat) if flat else base
        p.substeps()
    except InputError as exc:
        raise InputError(f"{where}: [base] {str(exc).removeprefix('<override>: ')}") from None
    return p, twin
