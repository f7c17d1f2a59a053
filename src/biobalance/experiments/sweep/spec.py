"""The sweep spec: its schema, reading it (:func:`load_spec`), its trials and its hash.

A spec file has ``[base]`` (dotted parameter overrides for every trial), exactly one of
``[grid]`` (axes: key -> list of values; the trials are their product, the last axis
fastest) or ``[random]`` (``n``, ``seed`` and per key a ``[low, high]`` range, uniform, or
``{low, high, scale = "log"}``, or ``{choices = [...]}``, one of the values with equal
probability), and optionally ``[map]`` (the heat map's ``x``, ``y`` axes and what it shows).
What an axis key means: :mod:`biobalance.experiments.sweep.axes`. The top level or ``[base]``
may name the actuator twin the trials run (:mod:`biobalance.experiments.sweep.twin`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)

from biobalance.config.errors import InputError, dotted_keys, read_toml
from biobalance.config.params import JOINTS, Params
from biobalance.config.robot import Robot
from biobalance.experiments.sweep.axes import (
    BIAS_KEY,
    Axis,
    AxisContext,
    check_value,
    overlap,
    resolve_axis,
    trial_updates,
    writes,
)
from biobalance.experiments.sweep.columns import METRIC_COLUMNS, ROBOT_COLUMNS, param_types
from biobalance.experiments.sweep.twin import TwinSetup, pop_twin_keys, twin_setup
from biobalance.experiments.trials import SLACK_KEY, Trial

__all__ = [
    "Choice",
    "MapSpec",
    "RandomSpec",
    "Range",
    "Sweep",
    "SweepSpec",
    "TrialSet",
    "load_spec",
]


# --- the schema -------------------------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# strict: a TOML bool (true) is not the number 1
FiniteFloat = Annotated[float, Field(allow_inf_nan=False, strict=True)]


class Range(_Strict):
    """A ``[random]`` axis: uniform in [low, high], or log-uniform (``scale = "log"``)."""

    low: FiniteFloat
    high: FiniteFloat
    scale: Literal["uniform", "log"] = "uniform"

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if not self.low < self.high:
            raise ValueError(f"low ({self.low}) must be below high ({self.high})")
        if self.scale == "log" and self.low <= 0:
            raise ValueError("a log-uniform range needs low > 0")
        return self


class Choice(_Strict):
    """A ``[random]`` axis: one of ``choices``, each with the same probability."""

    choices: Annotated[list[FiniteFloat], Field(min_length=1)]

    @model_validator(mode="after")
    def _distinct(self) -> Choice:
        if len(set(self.choices)) != len(self.choices):
            raise ValueError("choices repeat")
        return self


def _axis_kind(value: Any) -> str:
    if isinstance(value, Choice) or (isinstance(value, dict) and "choices" in value):
        return "choice"
    return "range"


RandomAxis = Annotated[
    Annotated[Range, Tag("range")] | Annotated[Choice, Tag("choice")], Discriminator(_axis_kind)
]


#: The most trials one sweep may have (``[random]``'s ``n``, the product of ``[grid]``'s axes).
MAX_TRIALS = 10_000_000


class RandomSpec(_Strict):
    """``[random]``: ``n`` trials drawn with ``seed``, one :class:`Range` or :class:`Choice`
    per axis."""

    n: Annotated[int, Field(ge=1, le=MAX_TRIALS, strict=True)]
    seed: Annotated[int, Field(ge=0, strict=True)]
    # Each trial draws its own disturbances.noise_seed, so that sensor noise differs between
    # trials (set false to keep the base's seed).
    vary_noise_seed: bool = True
    axes: dict[str, RandomAxis]


class MapSpec(_Strict):
    """``[map]``: the heat map's axes and what its cells show."""

    x: str
    y: str
    # "stands": the robot criterion of a twin sweep (experiments.trials.robot_summary)
    outcome: Literal[
        "sway", "decaying", "growing", "settled", "too_short", "fell", "diverged", "stands"
    ] = "sway"
    metric: str | None = None  # if set: the mean of this metric instead of a fraction
    bins: Annotated[int, Field(ge=1, le=200, strict=True)] = 10  # per axis, for [random] sweeps


class SweepSpec(_Strict):
    """A spec file as parsed: ``[base]``, one of ``[grid]`` and ``[random]``, ``[map]``."""

    base: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] | None = None
    random: RandomSpec | None = None
    map: MapSpec | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> SweepSpec:
        if (self.grid is None) == (self.random is None):
            raise ValueError("give exactly one of [grid] and [random]")
        return self

    def axes(self) -> list[str]:
        """The axis keys in the file's order.

        Returns
        -------
        list of str
            The keys of ``[grid]`` or of ``[random]``'s ranges.
        """
        return list(self.grid) if self.grid is not None else list(self.random.axes)


# --- from TOML to the schema ------------------------------------------------------------------


def _is_range_table(value: dict) -> bool:
    return "low" in value or "high" in value or "choices" in value


def _range(value: Any) -> Any:
    if isinstance(value, list):
        if len(value) != 2:
            raise ValueError("a range is [low, high] or {low, high, scale}")
        return {"low": value[0], "high": value[1]}
    return value


def _normalise_values(values: list[Any]) -> list[Any]:
    """Ints and floats mixed on one axis become floats, so a column has one type."""

    def numeric(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    if all(numeric(v) for v in values) and any(isinstance(v, float) for v in values):
        return [float(v) for v in values]
    if all(isinstance(v, list) for v in values):
        flat = [x for v in values for x in v]
        if all(numeric(x) for x in flat) and any(isinstance(x, float) for x in flat):
            return [[float(x) for x in v] for v in values]
    return values


def _raw_spec(data: dict[str, Any], where: str) -> tuple[SweepSpec, dict[str, Any]]:
    raw: dict[str, Any] = {}
    data = dict(data)
    base = dotted_keys(data["base"]) if isinstance(data.get("base"), dict) else {}
    twin_keys = pop_twin_keys(data, base, where)
    for section, value in data.items():
        if section not in ("base", "grid", "random", "map"):
            raise InputError(
                f"{where}: unknown section '[{section}]' (expected base, grid, random, map)"
            )
        if not isinstance(value, dict):
            raise InputError(f"{where}: '{section}' must be a table")
    if "base" in data:
        raw["base"] = base
    if "grid" in data:
        grid = dotted_keys(data["grid"])
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise InputError(f"{where}: 'grid.{key}': must be a non-empty list of values")
            grid[key] = _normalise_values(values)
        n = math.prod(len(v) for v in grid.values())
        if n > MAX_TRIALS:  # before anything is checked, held or written per trial
            sizes = " x ".join(str(len(v)) for v in grid.values())
            raise InputError(
                f"{where}: 'grid': {n} trials ({sizes}); at most {MAX_TRIALS} in one sweep"
            )
        raw["grid"] = grid
    if "random" in data:
        rnd = dict(data["random"])
        top = {k: rnd.pop(k) for k in ("n", "seed", "vary_noise_seed") if k in rnd}
        axes = dotted_keys(rnd, leaf=_is_range_table)
        top["axes"] = {}
        for k, v in axes.items():
            try:
                top["axes"][k] = _range(v)
            except ValueError as exc:
                raise InputError(f"{where}: 'random.{k}': {exc}") from None
        raw["random"] = top
    if "map" in data:
        raw["map"] = data["map"]
    try:
        spec = SweepSpec.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = [str(p) for p in err["loc"]]
        if loc[:2] == ["random", "axes"]:
            loc = ["random", *(p for p in loc[2:] if p not in ("range", "choice"))]
        key = ".".join(loc) or "spec"
        msg = err["msg"].removeprefix("Value error, ")
        raise InputError(f"{where}: '{key}': {msg}") from None
    return spec, twin_keys


def _strip_override(message: str) -> str:
    return message.removeprefix("<override>: ")


# --- the trials -------------------------------------------------------------------------------


@dataclass
class TrialSet:
    """The trials of a spec, by index (not all held as dicts: a grid is decoded on demand).

    Attributes
    ----------
    axes : dict of str to Axis
        What each column sets (a ``[random]`` spec's noise seeds included).
    columns : list of str
        The axis columns, in order.
    grid : dict, optional
        A grid's values per axis.
    samples : dict of str to ndarray, optional
        A random spec's draws per axis.
    n : int
        The number of trials.
    log_axes : frozenset of str
        The axes drawn log-uniform.
    choice_axes : dict of str to list
        The axes drawn from a list of values, with their values.
    servos : tuple of str
        The twin's servos (what ``slack_error_deg`` without a servo sets).
    """

    axes: dict[str, Axis]
    columns: list[str]
    grid: dict[str, list[Any]] | None = None
    samples: dict[str, np.ndarray] | None = None
    n: int = 0
    log_axes: frozenset[str] = field(default_factory=frozenset)
    choice_axes: dict[str, list[float]] = field(default_factory=dict)
    servos: tuple[str, ...] = ()

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not 0 <= i < self.n:
            raise IndexError(i)
        if self.grid is not None:
            trial = {}
            for key in reversed(self.columns):  # last axis varies fastest (itertools.product)
                values = self.grid[key]
                i, r = divmod(i, len(values))
                trial[key] = values[r]
            return {k: trial[k] for k in self.columns}
        return {k: self.samples[k][i].item() for k in self.columns}

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return (self[i] for i in range(self.n))

    def engine_trial(self, base: Params, i: int) -> dict[str, Any]:
        """Trial ``i`` as a trial of the one runner.

        Parameters
        ----------
        base : Params
            The sweep's base parameters.
        i : int
            The trial index.

        Returns
        -------
        dict
            Its parameter updates (:func:`~biobalance.experiments.sweep.axes.trial_updates`).
        """
        return trial_updates(base, self.axes, self[i], self.servos)


@dataclass
class Sweep:
    """A validated spec.

    Attributes
    ----------
    path : Path
        The spec file.
    spec : SweepSpec
        Its content.
    base : Params
        The parameters every trial starts from (``--params`` and ``[base]``).
    trials : TrialSet
        The trials.
    map : MapSpec, optional
        The heat map (``[map]``, else the first two numeric axes; None with fewer).
    spec_hash : str
        What decides the results (:func:`load_spec`).
    text : str
        The file's text, copied to the folder as ``spec.toml``.
    column_types : dict
        The Arrow type of each axis column.
    twin : TwinSetup, optional
        The actuator twin every trial runs (then on the ``"mujoco"`` engine).
    """

    path: Path
    spec: SweepSpec
    base: Params
    trials: TrialSet
    map: MapSpec | None
    spec_hash: str
    text: str
    column_types: dict[str, Any] = field(default_factory=dict)
    twin: TwinSetup | None = None

    @property
    def engine(self) -> str:
        """The engine of :func:`biobalance.experiments.trials.run_trials` the trials need.

        Returns
        -------
        str
            ``"mujoco"`` for a twin sweep, else ``"batch"``.
        """
        return "batch" if self.twin is None else "mujoco"

    def runner_trial(self, i: int) -> dict[str, Any] | Trial:
        """Trial ``i`` as the one runner takes it.

        Parameters
        ----------
        i : int
            The trial index.

        Returns
        -------
        dict or Trial
            The updates (batch engine), or a :class:`~biobalance.experiments.trials.Trial`
            of the twin.
        """
        updates = self.trials.engine_trial(self.base, i)
        return updates if self.twin is None else self.twin.trial(updates)


def _check_axes(
    spec: SweepSpec, p: Params, where: str, keys: list[str], ctx: AxisContext
) -> dict[str, Axis]:
    """Every axis key resolved; two axes that set the same parameter refused."""
    section = "grid" if spec.grid is not None else "random"
    axes: dict[str, Axis] = {}
    written: dict[str, str] = {}
    for key in keys:
        try:
            axis = resolve_axis(key, p, ctx)
        except InputError as exc:
            raise InputError(f"{where}: '{section}.{key}': {exc}") from None
        for w in writes(axis):
            clash = next((o for wk, o in written.items() if overlap(w, wk)), None)
            if clash is not None:
                raise InputError(
                    f"{where}: '{section}.{key}': sets the same parameter as '{section}.{clash}'"
                )
        for w in writes(axis):
            written[w] = key
        axes[key] = axis
    return axes


def _check_values(
    p: Params, axes: dict[str, Axis], key: str, values: Iterable[Any], where: str
) -> None:
    """Every value of one axis checked (:func:`check_value`); ``where`` names the axis."""
    for v in values:
        try:
            check_value(p, axes, key, v)
        except InputError as exc:
            raise InputError(f"{where} = {v!r}: {_strip_override(str(exc))}") from None


def _check_on_hardware(
    p: Params,
    axes: dict[str, Axis],
    checked: Mapping[str, Iterable[Any]],
    twin: TwinSetup,
    where: str,
    servos: tuple[str, ...],
) -> None:
    """Every checked value of a hardware unknown's axis (a range's ends: the checks are of
    intervals) applied to the twin's hardware, on its physical robot's deviation, as a
    trial applies it: a slack outside its servo's travel or a potentiometer's zero off its
    rails is refused before the sweep, not in its middle
    (:func:`~biobalance.sim.unknowns.physical_hardware`)."""
    from biobalance.experiments.trials import trial_deviation
    from biobalance.sim.unknowns import physical_hardware

    for key, values in checked.items():
        if axes[key].kind not in ("unknown", "slack_all"):
            continue
        for v in values:
            trial = twin.trial(trial_updates(p, axes, {key: v}, servos))
            try:
                physical_hardware(twin.hardware, trial_deviation(trial))
            except InputError as exc:
                raise InputError(f"{where}.{key}' = {v!r}: {exc}") from None


def _grid(spec: SweepSpec, p: Params, axes: dict[str, Axis], where: str) -> TrialSet:
    for key, values in spec.grid.items():
        if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            raise InputError(f"{where}: 'grid.{key}': values repeat")
        _check_values(p, axes, key, values, f"{where}: 'grid.{key}'")
    n = math.prod(len(v) for v in spec.grid.values())
    return TrialSet(axes, list(spec.grid), grid=dict(spec.grid), n=n)


def _expand(rnd: RandomSpec, servos: tuple[str, ...]) -> dict[str, Range | Choice]:
    """``[random]``'s axes, ``slack_error_deg`` (one draw per servo) and ``sensor_bias_deg``
    (one per joint) expanded into one axis each, in the spec's order."""
    out: dict[str, Range | Choice] = {}
    for key, r in rnd.axes.items():
        if key == SLACK_KEY and servos:
            out.update({f"{SLACK_KEY}.{s}": r for s in servos})
        elif key == BIAS_KEY:
            out.update({f"{BIAS_KEY}.{j}": r for j in JOINTS})
        else:
            out[key] = r
    return out


def _checked(r: Range | Choice) -> list[float]:
    """The values of a ``[random]`` axis that are checked: its choices, or a range's ends."""
    return r.choices if isinstance(r, Choice) else [r.low, r.high]


def _random(
    spec: SweepSpec,
    p: Params,
    axes: dict[str, Axis],
    where: str,
    ranges: dict[str, Range | Choice],
    servos: tuple[str, ...],
) -> TrialSet:
    """Every value of ``[random]``'s axes checked, then n trials, uniform or log-uniform per
    axis (or one of its choices), from numpy's PCG64 seeded with ``seed``; axes drawn in the
    spec's order, then the per-trial noise seeds."""
    data_p = p.model_dump()
    for key, range_ in ranges.items():
        axis = axes[key]
        if axis.kind == "param":
            section_name, _, name = axis.param.partition(".")
            now = data_p[section_name][name]
            if not all(isinstance(x, float) for x in (now if isinstance(now, list) else [now])):
                raise InputError(
                    f"{where}: 'random.{key}': a range needs a real-valued parameter "
                    f"(this one is {now!r})"
                )
        _check_values(p, axes, key, _checked(range_), f"{where}: 'random.{key}'")
    rnd = spec.random
    rng = np.random.default_rng(rnd.seed)
    samples: dict[str, np.ndarray] = {}
    logs = set()
    choices: dict[str, list[float]] = {}
    for key, r in ranges.items():
        if isinstance(r, Choice):
            samples[key] = np.asarray(r.choices, dtype=float)[
                rng.integers(0, len(r.choices), rnd.n)
            ]
            choices[key] = list(r.choices)
        elif r.scale == "log":
            samples[key] = np.exp(rng.uniform(math.log(r.low), math.log(r.high), rnd.n))
            logs.add(key)
        else:
            samples[key] = rng.uniform(r.low, r.high, rnd.n)
    columns = list(ranges)
    axes = dict(axes)
    if rnd.vary_noise_seed and "disturbances.noise_seed" not in axes:
        key = "disturbances.noise_seed"
        samples[key] = rng.integers(0, 2**31 - 1, rnd.n, dtype=np.int64)
        axes[key] = Axis(key, "param", key)
        columns.append(key)
    return TrialSet(
        axes,
        columns,
        samples=samples,
        n=rnd.n,
        log_axes=frozenset(logs),
        choice_axes=choices,
        servos=servos,
    )


def _scalar_axis(spec: SweepSpec, key: str) -> bool:
    if spec.grid is not None:
        return all(isinstance(v, int | float) and not isinstance(v, bool) for v in spec.grid[key])
    return True


def _check_map(
    m: MapSpec, spec: SweepSpec, where: str, columns: list[str], twin: TwinSetup | None
) -> None:
    for name in ("x", "y"):
        key = getattr(m, name)
        if key not in columns:
            raise InputError(
                f"{where}: 'map.{name}': '{key}' is not an axis (axes: {', '.join(columns)})"
            )
        if not _scalar_axis(spec, key):
            raise InputError(f"{where}: 'map.{name}': axis '{key}' must have numeric values")
    if m.x == m.y:
        raise InputError(f"{where}: 'map.y': must differ from map.x")
    if m.outcome == "stands" and twin is None:
        raise InputError(f"{where}: 'map.outcome': \"stands\" needs the twin (actuators)")
    metrics = [*METRIC_COLUMNS[1:], *(ROBOT_COLUMNS if twin is not None else ())]
    if m.metric is not None and m.metric not in metrics:
        raise InputError(
            f"{where}: 'map.metric': unknown metric '{m.metric}' (one of: {', '.join(metrics)})"
        )


def _default_map(spec: SweepSpec, columns: list[str], twin: TwinSetup | None) -> MapSpec | None:
    scalar = [k for k in columns if k in spec.axes() or spec.random is not None]
    scalar = [k for k in scalar if k not in spec.axes() or _scalar_axis(spec, k)]
    scalar = [k for k in scalar if k != "disturbances.noise_seed"]
    outcome = "stands" if twin is not None else "sway"
    return MapSpec(x=scalar[0], y=scalar[1], outcome=outcome) if len(scalar) >= 2 else None


def _hash_spec(
    spec: SweepSpec, base: Params, robot: Robot | None, twin: TwinSetup | None = None
) -> str:
    """What decides the trials' results: the spec less its [map], the resolved base
    parameters, the robot file, the twin (its hardware file's bytes). (The map may change
    between runs.)"""
    payload = {
        "spec": spec.model_dump(mode="json", exclude={"map"}),
        "base_params": base.model_dump(mode="json"),
        "robot_sha256": robot.sha256 if robot is not None else None,
    }
    if twin is not None:  # absent otherwise: the hash of a sweep without a twin is unchanged
        rec = twin.record()  # the files' bytes decide, not where they lie
        payload["twin"] = {
            **rec,
            "hardware": None,
            **({"physical": None} if "physical" in rec else {}),
        }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def load_spec(
    path: str | Path,
    base: Params,
    robot: Robot | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Sweep:
    """Read and check a sweep spec.

    Every value is checked as ``biobalance simulate --params`` would check it; two axes may
    not set the same parameter, and values on one grid axis may not repeat.

    Parameters
    ----------
    path : str or Path
        The spec file (TOML).
    base : Params
        The parameters before the spec's ``[base]``.
    robot : Robot, optional
        The robot file; its hash is part of the spec's hash (a folder of a sweep on another
        robot is refused).
    overrides : mapping, optional
        Twin keys given on the command line (``sweep --physical``); they replace the file's
        (a relative path in them is read from the working folder, not the spec's).

    Returns
    -------
    Sweep
        The validated spec, its trials and its hash (the spec less its ``[map]``, the
        resolved base parameters and the robot file's sha256).

    Raises
    ------
    InputError
        For every problem, naming the file, the key and the reason.
    """
    path = Path(path)
    data = read_toml(path, "sweep spec")
    text = path.read_text()  # verbatim, for the folder's spec.toml
    where = str(path)
    spec, twin_keys = _raw_spec(data, where)
    for key, value in (overrides or {}).items():
        # a path given here is the working folder's: made absolute before the spec's folder
        twin_keys[key] = str(Path(value).absolute()) if key in ("hardware", "physical") else value
    twin, feet = twin_setup(twin_keys, where, path.parent)
    if feet is not None:
        if "plant.feet" in spec.base and spec.base["plant.feet"] != feet:
            raise InputError(f"{where}: 'feet': differs from plant.feet in [base]")
        spec = spec.model_copy(update={"base": {**spec.base, "plant.feet": feet}})
    if twin is not None:  # the hardware file's own gains, under the spec's [base]
        base = base.with_updates(twin.gain_updates())
    try:
        p = base.with_updates(spec.base) if spec.base else base
        p.substeps()
    except InputError as exc:
        raise InputError(f"{where}: [base] {_strip_override(str(exc))}") from None
    servos = twin.servos if twin is not None else ()
    ctx = AxisContext(twin=twin is not None, servos=servos)
    if spec.grid is not None:
        axes = _check_axes(spec, p, where, spec.axes(), ctx)
        trials = _grid(spec, p, axes, where)
        trials.servos = servos
    else:
        ranges = _expand(spec.random, servos)
        axes = _check_axes(spec, p, where, list(ranges), ctx)
        trials = _random(spec, p, axes, where, ranges, servos)
    if twin is not None:
        if spec.grid is not None:
            section, checked = "grid", dict(spec.grid)
        else:
            section, checked = "random", {k: _checked(r) for k, r in ranges.items()}
        _check_on_hardware(p, axes, checked, twin, f"{where}: '{section}", servos)
    if spec.map is not None:
        _check_map(spec.map, spec, where, trials.columns, twin)
    spec_hash = _hash_spec(spec, p, robot, twin)
    types = param_types(trials.columns, trials.grid, where)
    map_ = spec.map or _default_map(spec, trials.columns, twin)
    return Sweep(path, spec, p, trials, map_, spec_hash, text, types, twin)
