"""A robot configuration (``configs/robots/*.yaml``; DESIGN section 2, "Robot model").

``load_robot`` parses a robot file into a validated ``RobotConfig``: its model (``models``), radius,
quantization ``eta``, state bounds and periodic dimensions, input grid, disturbance bound, sampling time,
reach method and lidar (``SensorConfig``). Errors name the file and the key. ``first_step_inputs`` is the
restriction every plan honours at its first step from a target (the speed bound of SFTD's safety window)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import check_bool, check_keys, check_mapping, number_at, vector_at
from ..errors import InputError
from ..fileio import read_yaml
from .models import MODELS, Model

REACH_METHODS = ("interval", "growth_bound")
# ------------------------------------------------------------------------------------------------------ configs
NOISE_MODELS = ("uniform", "gaussian")


@dataclass(frozen=True)
class SensorConfig:
    """A 2D lidar (``sim.sensing``): ``range`` (m), ``beams`` per scan, and its range noise.

    ``noise`` is the *bound* (m) on the range error: every measured hit range lies within ``noise`` of the
    true one, which is what lets the map update stay sound (``sim.sensing.update_map``). ``noise_model`` says how
    the error is drawn in simulation: ``uniform`` in ``[-noise, noise]``, or ``gaussian`` with standard
    deviation ``noise_std`` truncated (redrawn) at the bound. In the robot file ``sensor.noise`` is either a
    number (the bound, uniform) or ``{model: uniform, bound: B}`` / ``{model: gaussian, std: S, bound: B}``.
    ``people_noise`` (m, default 0): the bound, per component, on the error of the position the people
    tracker reports for a person the scan hits (uniform within it in simulation; ``sim.world``).
    """

    range: float = 8.0
    beams: int = 360
    noise: float = 0.0
    noise_model: str = "uniform"
    noise_std: float = 0.0
    people_noise: float = 0.0


@dataclass(frozen=True)
class RobotConfig:
    """A validated robot configuration (DESIGN section 2, robot model).

    ``eta``, ``disturbance``, ``lower``, ``upper`` have one entry per state dimension; position bounds are
    ``nan`` (the map decides them). ``inputs`` is the full input grid, one row per input. ``localization``:
    the bound ``[ex, ey, etheta]`` (m, m, rad) on the error of the pose estimate the robot acts on, per pose
    component (the heading too for an omni robot: its scans are registered with it); 0 is an exact pose.
    ``localization_rate`` (optional, m/s, m/s, rad/s): a bound on how fast that error changes (a smooth
    localizer); None: the error may jump anywhere within its bound from one sample to the next.
    """

    model: Model
    radius: float
    eta: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    periodic: tuple[bool, ...]
    input_axes: tuple[np.ndarray, ...]
    disturbance: np.ndarray
    sampling_time: float
    reach: str
    sensor: SensorConfig
    source: dict = field(default_factory=dict, compare=False)
    path: str | None = None
    localization: np.ndarray = field(default_factory=lambda: np.zeros(3))
    localization_rate: np.ndarray | None = None

    @property
    def localization_error(self) -> np.ndarray:
        """The bound on ``|estimate - true|`` per state dimension of the model (``localization[:n]``)."""
        return np.asarray(self.localization, dtype=float)[: self.model.n]

    @property
    def localization_step(self) -> np.ndarray:
        """The largest change of the estimate's error between two sampling instants, per state dimension:
        ``localization_rate * sampling_time``, never more than ``2 * localization_error`` (what the error
        bound alone allows; the default when the robot file gives no rate)."""
        twice = 2.0 * self.localization_error
        if self.localization_rate is None:
            return twice
        return np.minimum(np.asarray(self.localization_rate, dtype=float)[: self.model.n] * self.sampling_time, twice)

    @property
    def inputs(self) -> np.ndarray:
        """All inputs, ``(n_inputs, m)``: the Cartesian product of the input axes, last axis fastest."""
        mesh = np.meshgrid(*self.input_axes, indexing="ij")
        return np.stack([g.ravel() for g in mesh], axis=1)

    def to_json(self) -> str:
        """The configuration as JSON (what controller files store as ``model``)."""
        return json.dumps(self.source, sort_keys=True)

    def with_overrides(self, **changes) -> "RobotConfig":
        """A copy with some fields replaced (used by the CLI's ``--eta``/``--reach`` options and by tests)."""

        source = dict(self.source)
        if "eta" in changes:
            source["eta"] = [float(e) for e in changes["eta"]]
            changes["eta"] = np.asarray(changes["eta"], dtype=float)
        if "reach" in changes:
            source["reach"] = changes["reach"]
        if "disturbance" in changes:
            changes["disturbance"] = np.asarray(changes["disturbance"], dtype=float)
            source["disturbance"] = [float(w) for w in changes["disturbance"]]
        for key in ("localization", "localization_rate"):
            if key in changes and changes[key] is not None:
                changes[key] = np.asarray(changes[key], dtype=float)
                source[key] = [float(e) for e in changes[key]]
        return dataclasses.replace(self, source=source, **changes)


# Sanity bounds of a robot file (config.check_number): beyond them a value is a typo, not a robot.
ROBOT_KEYS = ("model", "radius", "eta", "states", "inputs", "disturbance", "sampling_time", "reach", "sensor",
              "localization", "localization_rate")
MAX_LENGTH_M = 1000.0       # radius, eta, disturbance, sensor range
MAX_SAMPLING_TIME_S = 3600.0
MAX_INPUT_MAGNITUDE = 100.0  # m/s or rad/s
MAX_INPUTS = 100_000         # inputs in all (the product of the axes)
MAX_BEAMS = 100_000


def robot_config_from_dict(data: dict, path=None) -> RobotConfig:
    """Validate a robot configuration mapping (the contents of a ``configs/robots/*.yaml``); unknown keys
    are refused (a model class may accept more through its ``config_keys``)."""

    check_mapping(data, None, path, "a mapping of robot settings")
    name = data.get("model")
    if not isinstance(name, str) or name not in MODELS:
        raise InputError(f"unknown model {name!r}; expected one of {sorted(MODELS)}", path, "model")
    model = MODELS[name]()
    check_keys(data, ROBOT_KEYS + tuple(getattr(model, "config_keys", ())), path)
    n = model.n
    radius = number_at(data, "radius", path, positive=True, maximum=MAX_LENGTH_M)
    tau = number_at(data, "sampling_time", path, positive=True, maximum=MAX_SAMPLING_TIME_S)
    eta = np.asarray(vector_at(data, "eta", n, path, positive=True, maximum=MAX_LENGTH_M), dtype=float)
    disturbance = np.asarray(vector_at(data, "disturbance", n, path, nonnegative=True, default=[0.0] * n,
                                       maximum=MAX_LENGTH_M), dtype=float)
    localization = np.asarray(vector_at(data, "localization", 3, path, nonnegative=True, default=[0.0] * 3,
                                        maximum=MAX_LENGTH_M), dtype=float)
    if localization[2] >= math.pi / 4:
        raise InputError(f"the heading error bound must be below pi/4 rad, got {localization[2]:g}", path,
                         "localization")
    rate = data.get("localization_rate")
    if rate is not None:
        rate = np.asarray(vector_at(data, "localization_rate", 3, path, nonnegative=True, maximum=MAX_LENGTH_M),
                          dtype=float)

    lower = np.full(n, np.nan)
    upper = np.full(n, np.nan)
    periodic = list(model.periodic)
    states = data.get("states") or {}
    if not isinstance(states, dict):
        raise InputError("expected a mapping of state name to bounds", path, "states")
    for q, sname in enumerate(model.state_names[2:], start=2):
        spec = states.get(sname)
        if spec is None:
            if model.periodic[q]:
                spec = {"min": -math.pi, "max": math.pi, "periodic": True}
            else:
                raise InputError("missing bounds for a non-position state", path, f"states.{sname}")
        if not isinstance(spec, dict):
            raise InputError("expected {min, max, periodic}", path, f"states.{sname}")
        check_keys(spec, ("min", "max", "periodic"), path, f"states.{sname}")
        lo = number_at(spec, "min", path, prefix=f"states.{sname}.")
        hi = number_at(spec, "max", path, prefix=f"states.{sname}.")
        if hi <= lo:
            raise InputError("max must be greater than min", path, f"states.{sname}")
        periodic[q] = check_bool(spec.get("periodic", model.periodic[q]), f"states.{sname}.periodic", path)
        lower[q], upper[q] = lo, hi
        if periodic[q]:
            cells = (hi - lo) / eta[q]
            if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
                raise InputError(
                    f"eta for the periodic state {sname} must divide its period {hi - lo:g} into whole cells "
                    f"(got {cells:.6f} cells)", path, "eta")
            eta[q] = (hi - lo) / round(cells)
    unknown_states = set(states) - set(model.state_names[2:])
    if unknown_states:
        raise InputError(f"unknown state(s) {sorted(unknown_states)} for model {name}", path, "states")

    spec_inputs = data.get("inputs")
    if not isinstance(spec_inputs, dict):
        raise InputError("expected a mapping of input name to {min, max, step}", path, "inputs")
    axes = []
    for iname in model.input_names:
        spec = spec_inputs.get(iname)
        key = f"inputs.{iname}"
        if not isinstance(spec, dict):
            raise InputError("missing or not a mapping {min, max, step}", path, key)
        check_keys(spec, ("min", "max", "step"), path, key)
        lo = number_at(spec, "min", path, prefix=key + ".", maximum=MAX_INPUT_MAGNITUDE)
        hi = number_at(spec, "max", path, prefix=key + ".", maximum=MAX_INPUT_MAGNITUDE)
        if lo < -MAX_INPUT_MAGNITUDE:
            raise InputError(f"must be >= {-MAX_INPUT_MAGNITUDE:g}, got {lo!r}", path, key + ".min")
        step = number_at(spec, "step", path, positive=True, prefix=key + ".")
        if hi < lo:
            raise InputError("max must be >= min", path, key)
        count = (hi - lo) / step
        total = math.prod(len(a) for a in axes) * (count + 1)
        if total > MAX_INPUTS:
            raise InputError(f"step {step} gives {count + 1:.3g} values, {total:.3g} inputs in all (at most "
                             f"{MAX_INPUTS}); use a coarser step", path, key + ".step")
        if abs(count - round(count)) > 1e-6:
            raise InputError(f"step {step} does not divide [{lo}, {hi}] evenly", path, key)
        axis = lo + step * np.arange(round(count) + 1)
        axis[np.abs(axis) < 1e-12] = 0.0
        axes.append(axis)
    unknown_inputs = set(spec_inputs) - set(model.input_names)
    if unknown_inputs:
        raise InputError(f"unknown input(s) {sorted(unknown_inputs)} for model {name}", path, "inputs")

    reach = data.get("reach", "interval")
    if not isinstance(reach, str) or reach not in REACH_METHODS:
        raise InputError(f"unknown reach method {reach!r}; expected one of {list(REACH_METHODS)}", path, "reach")
    sensor_spec = data.get("sensor") or {}
    if not isinstance(sensor_spec, dict):
        raise InputError("expected a mapping {range, beams, noise}", path, "sensor")
    check_keys(sensor_spec, ("range", "beams", "noise", "people_noise"), path, "sensor")
    sensor_spec = {"range": 8.0, "beams": 360, "noise": 0.0, "people_noise": 0.0, **sensor_spec}
    noise = sensor_spec["noise"]
    if isinstance(noise, dict):
        noise_model = noise.get("model", "uniform")
        if noise_model not in NOISE_MODELS:
            raise InputError(f"unknown noise model {noise_model!r}; expected one of {list(NOISE_MODELS)}", path,
                             "sensor.noise.model")
        unknown = set(noise) - {"model", "bound", "std"}
        if unknown:
            raise InputError(f"unknown key(s) {sorted(unknown)}", path, "sensor.noise")
        bound = number_at(noise, "bound", path, nonnegative=True, prefix="sensor.noise.", maximum=MAX_LENGTH_M)
        std = 0.0
        if noise_model == "gaussian":
            std = number_at(noise, "std", path, positive=True, prefix="sensor.noise.", maximum=MAX_LENGTH_M)
            if bound <= 0:
                raise InputError("a gaussian noise needs a bound > 0 (it is truncated there)", path,
                                 "sensor.noise.bound")
        elif "std" in noise:
            raise InputError("std only applies to the gaussian noise model", path, "sensor.noise.std")
    else:
        noise_model, std = "uniform", 0.0
        bound = number_at(sensor_spec, "noise", path, nonnegative=True, prefix="sensor.", maximum=MAX_LENGTH_M)
    beams = number_at(sensor_spec, "beams", path, positive=True, prefix="sensor.", maximum=MAX_BEAMS)
    if beams != int(beams):
        raise InputError(f"expected a whole number, got {sensor_spec['beams']!r}", path, "sensor.beams")
    sensor = SensorConfig(
        range=number_at(sensor_spec, "range", path, positive=True, prefix="sensor.", maximum=MAX_LENGTH_M),
        beams=int(beams),
        noise=bound, noise_model=noise_model, noise_std=std,
        people_noise=number_at(sensor_spec, "people_noise", path, nonnegative=True, prefix="sensor.",
                               maximum=MAX_LENGTH_M),
    )
    if sensor.noise >= sensor.range:
        raise InputError("the noise bound must be smaller than the range", path, "sensor.noise")
    source = json.loads(json.dumps(data, default=str))
    return RobotConfig(model=model, radius=radius, eta=eta, lower=lower, upper=upper, periodic=tuple(periodic),
                       input_axes=tuple(axes), disturbance=disturbance, sampling_time=tau, reach=reach,
                       sensor=sensor, source=source, path=None if path is None else str(path),
                       localization=localization, localization_rate=rate)


def load_robot(path) -> RobotConfig:
    """Read and validate ``configs/robots/*.yaml``; errors name the file and the key."""

    return robot_config_from_dict(read_yaml(path), Path(path))


def first_step_inputs(robot, inputs: np.ndarray, speed: float | None) -> np.ndarray | None:
    """Which inputs a robot may apply at the first step of a plan: every speed component (``v``, ``vx``,
    ``vy``; turn rates are free) at most ``speed`` m/s. None: no restriction."""
    if speed is None:
        return None
    names = robot.model.input_names
    ok = np.ones(len(inputs), dtype=bool)
    for q, name in enumerate(names):
        if name.startswith("v"):
            ok &= np.abs(inputs[:, q]) <= speed + 1e-12
    return ok
