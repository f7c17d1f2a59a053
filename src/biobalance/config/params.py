"""Validated parameters: the TOML file shipped as default, overridden by a user's file.

Every number's source is written beside it in ``data/params.toml``. This module only reads,
merges and validates; the arrays the blocks use are built by :func:`moment_arms`,
:func:`muscle_gains` and :func:`cross_section_cm2`, so that unit conversions (N/mm -> N/m)
happen in exactly one place.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
    field_validator,
    model_validator,
)

from biobalance.config.errors import InputError, read_toml

__all__ = [
    "JOINTS",
    "MUSCLES",
    "ControllerParams",
    "DisturbanceParams",
    "InitialParams",
    "MuscleParams",
    "Params",
    "PlantParams",
    "Push",
    "SimulationParams",
    "SuspensionParams",
    "cross_section_cm2",
    "default_text",
    "is_finite_number",
    "load_params",
    "moment_arms",
    "muscle_gains",
]

JOINTS = ("ankle", "knee", "hip")
MUSCLES = ("hip_pos", "hip_neg", "knee_pos", "knee_neg", "ankle_pos", "ankle_neg")


def is_finite_number(v: Any) -> bool:
    """Whether a value read from a file is a finite real number (a TOML integer or float, not
    a bool, which Python counts as an int).

    Parameters
    ----------
    v : Any
        The value.

    Returns
    -------
    bool
    """
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _number(v: Any) -> Any:
    """Refuse what pydantic's lax mode would coerce to a number: ``true`` (-> 1.0) and
    strings (``"185"`` -> 185.0) are typing mistakes in a parameter file, not numbers. TOML
    integers (and numpy numbers from sweeps) stay accepted for float fields."""
    if isinstance(v, bool | np.bool_ | str | bytes):
        raise ValueError(f"must be a number, not {type(v).__name__} {v!r}")
    return v


def _integer(v: Any) -> Any:
    """As :func:`_number`, and a float is refused too (``noise_seed = 1.5``)."""
    _number(v)
    if isinstance(v, float | np.floating):
        raise ValueError(f"must be a whole number, not {v!r}")
    return v


Number = BeforeValidator(_number)
Finite = Annotated[float, Number, Field(allow_inf_nan=False)]
NonNeg = Annotated[float, Number, Field(ge=0, allow_inf_nan=False)]
Positive = Annotated[float, Number, Field(gt=0, allow_inf_nan=False)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vec3NonNeg = Annotated[list[NonNeg], Field(min_length=3, max_length=3)]
Vec6NonNeg = Annotated[list[NonNeg], Field(min_length=6, max_length=6)]
Vec6Positive = Annotated[list[Positive], Field(min_length=6, max_length=6)]
#: [estimate] A sensor error beyond +-90 deg (a hobby servo's whole travel, the widest joint
#: limit ``run`` takes) is no measurement of a joint: a typing slip, refused.
SENSOR_ERROR_MAX_DEG = 90.0
SensorNoise = Annotated[float, Number, Field(ge=0, le=SENSOR_ERROR_MAX_DEG, allow_inf_nan=False)]
SensorBias = Annotated[
    float, Number, Field(ge=-SENSOR_ERROR_MAX_DEG, le=SENSOR_ERROR_MAX_DEG, allow_inf_nan=False)
]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MuscleParams(_Section):
    """The ``[muscles]`` table: the six muscles of Eqs. 1-3 [paper 2.1.1, App. A; SPEC 2].

    Attributes
    ----------
    moment_arms_m : list of 6 lists of 3 float
        Moment-arm matrix R [m], rows :data:`MUSCLES`, columns :data:`JOINTS`.
    passive_stiffness_N_per_mm : list of 6 float
        K_pass [N/mm] (x1000 for N/m, SPEC 2).
    stiffness_per_area_N_per_m_per_cm2 : float
        K per cross-sectional area [N/m per cm^2] (703.2) [paper 2.1.1]; the paper prints no
        area, so :func:`cross_section_cm2` back-solves them from K_pass.
    active_to_passive_stiffness : float
        K_act / K_pass (3).
    damping_to_stiffness_s : float
        B / K [s] (0.1), for both components.
    effective_length_m : list of 6 float
        Effective muscle lengths [m] [paper App. A], for the strain dl / L of each run's
        summary (:func:`biobalance.analysis.outcome.muscle_strain`).
    passive : bool
        Passive forces on (False: K_pass = B_pass = 0, CLI ``--no-passive``).
    """

    moment_arms_m: Annotated[list[Vec3], Field(min_length=6, max_length=6)]
    passive_stiffness_N_per_mm: Vec6NonNeg  # noqa: N815 (unit in the name, as in the TOML)
    stiffness_per_area_N_per_m_per_cm2: Positive  # noqa: N815
    active_to_passive_stiffness: NonNeg
    damping_to_stiffness_s: NonNeg
    effective_length_m: Vec6Positive
    passive: StrictBool


class ControllerParams(_Section):
    """The ``[controller]`` table: the neural input and its filter [paper 2.1.2; SPEC 3].

    Attributes
    ----------
    variant : {"scheduled", "constant", "pid", "off"}
        The paper's gain schedule (Eq. 4), G = 1, scheduled PD plus an unscheduled integral
        term, or no neural input.
    kp : list of 3 float
        Diagonal of Kp [rad of command per rad of error].
    kd_over_kp : float
        Kd / Kp [s].
    ki : list of 3 float
        Integral gains [1/s] (variant "pid" only).
    integral_limit_rad_s : float
        Anti-windup clamp on |integral of error| [rad s].
    schedule_slope_per_deg : float
        Eq. 4's slope a [1/deg] (2 pi).
    schedule_half_width_deg : float
        Eq. 4's half width c [deg] (0.5).
    rho_rad_s : float
        Eq. 5's filter corner rho [rad/s] (30).
    rate_hz : float
        Controller sample rate [Hz]; the output is held between samples [paper 3.1].
    reference_rad : list of 3 float
        Reference posture [rad].
    """

    variant: Literal["scheduled", "constant", "pid", "off"]
    kp: Vec3NonNeg
    kd_over_kp: NonNeg
    ki: Vec3NonNeg
    integral_limit_rad_s: NonNeg
    schedule_slope_per_deg: Positive
    schedule_half_width_deg: NonNeg
    rho_rad_s: Positive
    rate_hz: Positive
    reference_rad: Vec3


class SimulationParams(_Section):
    """The ``[simulation]`` table: how the plant is integrated and a run is judged.

    Attributes
    ----------
    muscles : {"continuous", "sampled"}
        Where the muscle model runs: in the plant at every integrator step, or in the
        controller with the joint torque held (docs/model.md).
    plant_timestep_s : float
        MuJoCo's step [s], at most 1 ms; it must divide the controller period.
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
        MuJoCo's integrator.
    duration_s : float
        Run length [s].
    fall_angle_deg : float
        A joint beyond this [deg] means the robot fell; the run stops.
    transient_fraction : float
        Metrics are taken over ``t >= transient_fraction * t_end``.
    settled_band_deg : float
        Outcome "settled" below this peak-to-peak [deg] (:mod:`biobalance.analysis.outcome`,
        which defines every outcome).
    """

    muscles: Literal["continuous", "sampled"]
    plant_timestep_s: Positive
    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"]
    duration_s: Positive
    fall_angle_deg: Annotated[float, Number, Field(gt=0, le=180, allow_inf_nan=False)]
    transient_fraction: Annotated[float, Number, Field(ge=0, lt=1, allow_inf_nan=False)]
    settled_band_deg: Positive

    @field_validator("plant_timestep_s")
    @classmethod
    def _step_at_most_1ms(cls, v: float) -> float:
        # The plant is integrated with a step of at most 1 ms.
        if v > 1e-3:
            raise ValueError("must be at most 0.001 s")
        return v


class PlantParams(_Section):
    """The ``[plant]`` table: how the feet meet the floor [paper 2.1.1].

    Attributes
    ----------
    feet : {"fixed", "contact"}
        Welded to the floor (the paper's assumption) or standing on it with MuJoCo contact.
    friction : float
        Foot-floor friction coefficient.
    contact_timeconst_s : float
        Contact softness, MuJoCo solref time constant [s].
    contact_dampratio : float
        Contact damping ratio (solref).
    """

    feet: Literal["fixed", "contact"]
    friction: Positive
    contact_timeconst_s: Positive
    contact_dampratio: Positive


class SuspensionParams(_Section):
    """The ``[suspension]`` table: the test rig's cable from above the spine [paper 3.1, 5].

    Attributes
    ----------
    enabled : bool
        Hang the robot from the cable.
    attach_height_m : float
        Where the cable is tied, above the hip axis along the trunk [m].
    slack_m : float
        Extra slack [m] before the cable pulls.
    stiffness_N_per_m : float
        Cable stiffness [N/m].
    damping_N_s_per_m : float
        Cable damping [N s/m].
    weight_fraction : float
        Fraction of the robot's weight the cable carries at the initial posture.
    """

    enabled: StrictBool
    attach_height_m: Finite
    slack_m: NonNeg
    stiffness_N_per_m: NonNeg  # noqa: N815
    damping_N_s_per_m: NonNeg  # noqa: N815
    weight_fraction: Annotated[float, Number, Field(ge=0, le=1, allow_inf_nan=False)]


class Push(_Section):
    """One push of ``disturbances.pushes``: a force on a body's centre of mass.

    Attributes
    ----------
    body : str
        The body's name in the robot file.
    force_N : list of 2 float
        (x, z) force [N], x forward, z up.
    start_s : float
        When it starts [s].
    duration_s : float
        How long it lasts [s]; at least one controller sample.
    """

    body: str
    force_N: Annotated[list[Finite], Field(min_length=2, max_length=2)]  # noqa: N815
    start_s: NonNeg
    duration_s: Positive


class DisturbanceParams(_Section):
    """The ``[disturbances]`` table (:mod:`biobalance.sim.disturbances`).

    Attributes
    ----------
    pushes : list of Push
        Forces on bodies over time windows.
    floor_accel : list of [start_s, duration_s, accel_m_s2]
        Rectangular pulses of floor acceleration along x [s, s, m/s^2].
    sensor_noise_deg : list of 3 float
        Standard deviation of the Gaussian noise on each measured angle [deg], 0 to
        :data:`SENSOR_ERROR_MAX_DEG`.
    sensor_bias_deg : list of 3 float
        Constant bias on each measured angle [deg], within +-:data:`SENSOR_ERROR_MAX_DEG`.
    noise_seed : int
        Seed of the noise generator.
    feedback_delay_s : float
        Transmission delay in the feedback path [s], a whole number of samples.
    """

    pushes: list[Push]
    floor_accel: list[Annotated[list[Finite], Field(min_length=3, max_length=3)]]
    sensor_noise_deg: Annotated[list[SensorNoise], Field(min_length=3, max_length=3)]
    sensor_bias_deg: Annotated[list[SensorBias], Field(min_length=3, max_length=3)]
    noise_seed: Annotated[int, BeforeValidator(_integer), Field(ge=0)]
    feedback_delay_s: NonNeg

    @field_validator("floor_accel")
    @classmethod
    def _pulses(cls, v: list[list[float]]) -> list[list[float]]:
        for start, duration, _ in v:
            if start < 0 or duration <= 0:
                raise ValueError("each pulse is [start_s >= 0, duration_s > 0, accel_m_s2]")
        return v

    def active(self) -> bool:
        """Whether any disturbance acts on the loop.

        Returns
        -------
        bool
            True when there is a push, a floor pulse, sensor noise or bias, or a delay.
        """
        return bool(
            self.pushes
            or self.floor_accel
            or any(self.sensor_noise_deg)
            or any(self.sensor_bias_deg)
            or self.feedback_delay_s > 0
        )


class InitialParams(_Section):
    """The ``[initial]`` table: the state a run starts from [paper 3.3; SPEC 5].

    Attributes
    ----------
    q_rad : list of 3 float
        Joint angles [rad], :data:`JOINTS` order.
    qd_rad_s : list of 3 float
        Joint velocities [rad/s].
    """

    q_rad: Vec3
    qd_rad_s: Vec3


def _substeps(rate_hz: float, plant_timestep_s: float) -> int:
    """Plant steps per controller sample; InputError unless the step divides the period."""
    ratio = 1.0 / (rate_hz * plant_timestep_s)
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise InputError(
            f"simulation.plant_timestep_s={plant_timestep_s} does not divide "
            f"the controller period 1/{rate_hz} s"
        )
    return n


class Params(_Section):
    """All parameters of a run, validated (``data/params.toml`` documents every key).

    Frozen: derive a variant with :meth:`with_updates`. Read one with :func:`load_params`.

    Attributes
    ----------
    muscles : MuscleParams
    controller : ControllerParams
    simulation : SimulationParams
    initial : InitialParams
    plant : PlantParams
    suspension : SuspensionParams
    disturbances : DisturbanceParams
    """

    muscles: MuscleParams
    controller: ControllerParams
    simulation: SimulationParams
    initial: InitialParams
    plant: PlantParams
    suspension: SuspensionParams
    disturbances: DisturbanceParams

    @model_validator(mode="after")
    def _plant_step_divides_the_sample_period(self) -> Params:
        # Raises InputError itself (pydantic passes it through): its message names both keys.
        _substeps(self.controller.rate_hz, self.simulation.plant_timestep_s)
        return self

    def substeps(self) -> int:
        """Plant steps per controller sample.

        Returns
        -------
        int
            ``1 / (controller.rate_hz * simulation.plant_timestep_s)``, a whole number >= 1
            (validation refuses parameters where the step does not divide the period).
        """
        return _substeps(self.controller.rate_hz, self.simulation.plant_timestep_s)

    def with_updates(self, updates: dict[str, Any]) -> Params:
        """A validated copy with some keys replaced.

        Parameters
        ----------
        updates : dict
            Dotted ``section.key`` -> new value, e.g. ``{"controller.kp": [1, 2, 0]}``.

        Returns
        -------
        Params
            The copy.

        Raises
        ------
        InputError
            For an unknown key or a value that does not validate.
        """
        data = self.model_dump()
        for dotted, value in updates.items():
            section, _, key = dotted.partition(".")
            if section not in data or key not in data[section]:
                raise InputError(f"unknown parameter '{dotted}'")
            data[section][key] = value
        return _validate(data, "<override>")


def default_text() -> str:
    """The shipped default parameter file.

    Returns
    -------
    str
        ``data/params.toml``, comments included (``biobalance params --show``).
    """
    return resources.files("biobalance").joinpath("data/params.toml").read_text()


def _deep_merge(base: dict[str, Any], over: dict[str, Any], where: str, prefix: str = "") -> None:
    for key, value in over.items():
        dotted = f"{prefix}{key}"
        if key not in base:
            raise InputError(f"{where}: unknown key '{dotted}'")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise InputError(f"{where}: '{dotted}' must be a table")
            _deep_merge(base[key], value, where, dotted + ".")
        else:
            base[key] = value


def _validate(data: dict[str, Any], where: str) -> Params:
    try:
        return Params.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"])
        raise InputError(f"{where}: '{key}': {err['msg']}") from None


def load_params(path: str | Path | None = None) -> Params:
    """The default parameters, with any subset of keys overridden by a TOML file.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        A file of the shape of ``data/params.toml`` (any subset of its keys). None: the
        defaults.

    Returns
    -------
    Params
        Validated.

    Raises
    ------
    InputError
        Naming the file, the key and the reason, for an unreadable file, an unknown key or a
        bad value.
    """
    data = tomllib.loads(default_text())
    if path is not None:
        path = Path(path)
        _deep_merge(data, read_toml(path, "parameter file"), str(path))
    return _validate(data, str(path) if path else "default parameters")


# --- arrays for the blocks, units converted once -------------------------------------------


def _k_pass_n_per_m(p: Params) -> np.ndarray:
    """K_pass [N/m] of each muscle, from the file's N/mm: the one N/mm -> N/m conversion."""
    return np.array(p.muscles.passive_stiffness_N_per_mm) * 1000.0


def moment_arms(p: Params) -> np.ndarray:
    """The moment-arm matrix R [paper App. A; SPEC 2].

    Parameters
    ----------
    p : Params
        ``muscles.moment_arms_m``.

    Returns
    -------
    numpy.ndarray, shape (6, 3)
        R [m]; rows :data:`MUSCLES`, columns :data:`JOINTS`.
    """
    return np.array(p.muscles.moment_arms_m, dtype=float)


def muscle_gains(p: Params) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stiffness and damping of Eqs. 2-3 in SI units [paper 2.1.1; SPEC 2].

    Parameters
    ----------
    p : Params
        The ``[muscles]`` table.

    Returns
    -------
    k_pass, b_pass, k_act, b_act : numpy.ndarray, shape (6,)
        K_pass [N/m] (K_pass [N/mm] x 1000; zero without passive forces), B_pass [N s/m],
        K_act = ``active_to_passive_stiffness`` x K_pass [N/m] and B_act [N s/m], with
        B = ``damping_to_stiffness_s`` x K.
    """
    k_pass = _k_pass_n_per_m(p)
    k_act = p.muscles.active_to_passive_stiffness * k_pass
    c = p.muscles.damping_to_stiffness_s
    if not p.muscles.passive:
        k_pass = np.zeros(6)
    return k_pass, c * k_pass, k_act, c * k_act


def cross_section_cm2(p: Params) -> np.ndarray:
    """The scaled cross-sectional areas back-solved from K_pass = 703.2 x area [paper 2.1.1].

    The paper prints K_pass (App. A) and the constant 703.2 but no area: these are what its
    derivation implies, not numbers from the paper.

    Parameters
    ----------
    p : Params
        ``muscles.passive_stiffness_N_per_mm`` and ``stiffness_per_area_N_per_m_per_cm2``.

    Returns
    -------
    numpy.ndarray, shape (6,)
        Area [cm^2] of each muscle.
    """
    return _k_pass_n_per_m(p) / p.muscles.stiffness_per_area_N_per_m_per_cm2
