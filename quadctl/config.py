"""Studies: one YAML = vehicle + hover + controller + simulation + steps + requirements.

:func:`load_study` validates a study (pydantic, unknown keys rejected with a
did-you-mean hint, every error a :class:`~quadctl.errors.ConfigError` naming the
field) and returns a :class:`Study` whose methods build the plant, the
controller, fly it and produce the :class:`~quadctl.analysis.report.StabilityReport`.
Relative file paths resolve against the study file's folder.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import Field, model_validator

from quadctl.controllers.spec import ControllerSpec, StateGroups
from quadctl.errors import ConfigError
from quadctl.validation import StrictModel, load_yaml, validate
from quadctl.vehicle import VehicleSpec, load_vehicle

__all__ = ["StudySpec", "Study", "load_study", "default_study_path", "apply_overrides", "study_json_schema"]

NonNeg3 = tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]]
Vec3 = tuple[float, float, float]


class HoverSpec(StrictModel):
    """Hover equilibrium: position [m] and yaw [rad] (or ``yaw_deg``)."""

    position: Vec3 = (0.0, 0.0, 1.0)
    yaw: float | None = None
    yaw_deg: float | None = None

    @model_validator(mode="after")
    def _one_yaw(self) -> HoverSpec:
        if self.yaw is not None and self.yaw_deg is not None:
            raise ValueError("give yaw or yaw_deg, not both")
        return self

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg) if self.yaw_deg is not None else (self.yaw or 0.0)


class NoiseSpec(StrictModel):
    """White sensor noise on the state the controller sees; ``std`` per group [m, rad, m/s, rad/s]."""

    std: StateGroups
    seed: int = Field(default=0, ge=0)


class MismatchSpec(StrictModel):
    """The flown vehicle differs from the design model by these factors."""

    mass_scale: float = Field(default=1.0, gt=0)
    inertia_scale: float | tuple[float, float, float] = 1.0
    k_thrust_scale: float = Field(default=1.0, gt=0)
    k_moment_scale: float = Field(default=1.0, gt=0)
    motor_time_constant: float | None = Field(default=None, ge=0, le=10)

    @model_validator(mode="after")
    def _positive(self) -> MismatchSpec:
        if np.any(np.asarray(self.inertia_scale) <= 0):
            raise ValueError("inertia_scale must be > 0")
        return self


class DisturbanceSpec(StrictModel):
    """External force [N] or torque [N m]: constant, ramp, sine or (1 - cos) gust pulse."""

    kind: Literal["constant", "ramp", "sine", "pulse"]
    target: Literal["force", "torque"] = "force"
    frame: Literal["world", "body"] = "world"
    vector: Vec3
    start: float = Field(default=0.0, ge=0)
    end: float | None = Field(default=None, gt=0, description="[s]; omit for 'until the end'")
    freq_hz: float = Field(default=0.0, ge=0)
    phase: float = 0.0


class BoundsSpec(StrictModel):
    position: float = Field(default=100.0, gt=0)
    velocity: float = Field(default=100.0, gt=0)
    rate: float = Field(default=200.0, gt=0)
    ground_z: float | None = None


class OffsetSpec(StrictModel):
    """Initial offset from hover (the kick of ``quadctl simulate``)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    attitude_deg: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    rates: Vec3 = (0.0, 0.0, 0.0)


class SimulationSpec(StrictModel):
    duration: float = Field(default=5.0, gt=0, le=3600)
    physics_rate_hz: float = Field(default=1000.0, gt=0, le=1e6)
    method: Literal["rk4", "rk45", "dop853"] = "rk4"
    output_rate_hz: float | None = Field(default=None, gt=0)
    delay_steps: int = Field(default=0, ge=0, le=100, description="computation delay [controller samples]")
    noise: NoiseSpec | None = None
    mismatch: MismatchSpec | None = None
    disturbances: list[DisturbanceSpec] = Field(default_factory=list)
    bounds: BoundsSpec = BoundsSpec()
    initial_offset: OffsetSpec = OffsetSpec()


class StepSpec(StrictModel):
    """A set-point step: ``axis`` x | y | z [m] or yaw [rad] (``size_deg`` for yaw in degrees)."""

    axis: Literal["x", "y", "z", "yaw"]
    size: float | None = None
    size_deg: float | None = None

    @model_validator(mode="after")
    def _size(self) -> StepSpec:
        if (self.size is None) == (self.size_deg is None):
            raise ValueError("give exactly one of size or size_deg")
        if self.size_deg is not None and self.axis != "yaw":
            raise ValueError("size_deg is only for the yaw axis")
        if self.value == 0 or not math.isfinite(self.value):
            raise ValueError("step size must be non-zero and finite")
        return self

    @property
    def value(self) -> float:
        return math.radians(self.size_deg) if self.size_deg is not None else float(self.size)  # type: ignore[arg-type]


class RequirementsSpec(StrictModel):
    """Pass/fail limits. Each is optional; the report lists every one that is set."""

    min_damping: float | None = Field(default=None, ge=0, le=1)
    min_phase_margin_deg: float | None = Field(default=None, ge=0, le=180)
    min_gain_margin_db: float | None = Field(default=None, ge=0)
    min_delay_margin_s: float | None = Field(default=None, ge=0)
    min_disk_margin: float | None = Field(default=None, ge=0)
    max_settling_time_s: float | None = Field(default=None, gt=0)
    max_overshoot: float | None = Field(default=None, ge=0, description="[%]")
    max_steady_state_error: float | None = Field(default=None, ge=0)
    max_tilt_deg: float | None = Field(default=None, gt=0, le=180)
    max_rotor_saturation: float | None = Field(default=None, ge=0, le=1, description="time fraction")


class StudySpec(StrictModel):
    """The whole study file."""

    name: str = "study"
    description: str | None = None
    vehicle: str | VehicleSpec
    hover: HoverSpec = HoverSpec()
    controller: ControllerSpec
    simulation: SimulationSpec = SimulationSpec()
    steps: list[StepSpec] = Field(default_factory=list)
    requirements: RequirementsSpec = RequirementsSpec()


def study_json_schema() -> dict[str, Any]:
    """JSON Schema of study files (for editors' YAML language servers)."""
    schema = StudySpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "quadctl study"
    return schema


def default_study_path() -> Path:
    """The bundled default study (Crazyflie, discrete LQR)."""
    return Path(str(resources.files("quadctl").joinpath("studies").joinpath("default.yaml")))


def _parse_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError("--set", f"cannot parse value {text!r} ({exc.__class__.__name__})") from exc


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.path=value`` overrides (value parsed as YAML; integer parts index lists)."""
    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError("--set", "expected key.path=value", item)
        key, raw = item.split("=", 1)
        parts = [p for p in key.strip().split(".") if p]
        if not parts:
            raise ConfigError("--set", "empty key", item)
        node: Any = out
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(f"--set {key}", f"'{part}' is not an index of a list of {len(node)}")
                idx: Any = int(part)
            elif isinstance(node, dict):
                idx = part
            else:
                raise ConfigError(f"--set {key}", f"cannot descend into a {type(node).__name__} at '{part}'")
            if last:
                node[idx] = _parse_value(raw)
            else:
                if isinstance(node, dict) and not isinstance(node.get(idx), dict | list):
                    node[idx] = {}
                node = node[idx]
    return out


class Study:
    """A validated study with lazily built plant, controller and analyses.

    Attributes
    ----------
    spec : StudySpec
    path : Path or None
        The file it came from (relative paths resolve against its folder).
    """

    def __init__(self, spec: StudySpec, raw: dict[str, Any], path: Path | None = None) -> None:
        self.spec = spec
        self.raw = raw
        self.path = path

    @property
    def base_dir(self) -> Path | None:
        return None if self.path is None else self.path.parent

    @cached_property
    def vehicle(self):
        return load_vehicle(self.raw["vehicle"], base_dir=self.base_dir, path="vehicle")

    @cached_property
    def plant(self):
        from quadctl.plant import Quadrotor

        return Quadrotor(self.vehicle)

    @cached_property
    def equilibrium(self):
        return self.plant.hover(self.spec.hover.position, self.spec.hover.yaw_rad)

    @cached_property
    def linear_model(self):
        """Continuous hover linearisation with rotor-thrust inputs."""
        from quadctl.linearize import linearize

        return linearize(self.plant, self.equilibrium, inputs="thrusts")

    @property
    def flown_plant(self):
        """The vehicle the simulator flies (the design model with the study's mismatch)."""
        from quadctl.plant import Quadrotor
        from quadctl.sim import Mismatch

        mm = self.spec.simulation.mismatch
        if mm is None:
            return self.plant
        return Quadrotor(Mismatch(**mm.model_dump()).apply(self.vehicle))

    def build_controller(self) -> Any:
        """Design a fresh controller for the study (each call returns a new one)."""
        from quadctl.controllers import build_controller

        return build_controller(self.spec.controller, self.plant, self.equilibrium)

    def sim_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`quadctl.simulate` for this study's simulation section."""
        from quadctl.sim import Bounds, Disturbance

        s = self.spec.simulation
        dist = [
            Disturbance(
                d.kind, d.target, d.vector, d.frame, d.start, math.inf if d.end is None else d.end, d.freq_hz, d.phase
            )
            for d in s.disturbances
        ]
        return {
            "physics_rate_hz": s.physics_rate_hz,
            "method": s.method,
            "output_rate_hz": s.output_rate_hz,
            "disturbances": dist,
            "delay_steps": s.delay_steps,
            "noise_std": None if s.noise is None else s.noise.std.vector(),
            "seed": None if s.noise is None else s.noise.seed,
            "bounds": Bounds(s.bounds.position, s.bounds.velocity, s.bounds.rate, s.bounds.ground_z),
        }

    def initial_state(self) -> np.ndarray:
        """Hover plus the configured initial offset."""
        from quadctl.sim import initial_state

        o = self.spec.simulation.initial_offset
        return initial_state(
            self.equilibrium,
            position=o.position,
            attitude=np.radians(o.attitude_deg),
            velocity=o.velocity,
            rates=o.rates,
        )

    def simulate(self, controller: Any = None, x0: np.ndarray | None = None, duration: float | None = None):
        """Fly the study's controller on the (mismatched) vehicle from the initial offset."""
        from quadctl.sim import simulate

        ctrl = self.build_controller() if controller is None else controller
        return simulate(
            self.flown_plant,
            ctrl,
            self.initial_state() if x0 is None else x0,
            self.spec.simulation.duration if duration is None else duration,
            **self.sim_kwargs(),
        )

    def report(self):
        """The full stability report (analysis, margins, nonlinear verification, requirements)."""
        from quadctl.analysis.stability import build_report

        return build_report(self)

    def resolved(self) -> dict[str, Any]:
        """The study as plain data with every default filled in (the report's ``study`` section)."""
        data = self.spec.model_dump(mode="json", exclude_none=True)
        data["vehicle"] = self.vehicle.to_dict()
        return data


def _check_top(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(
            where, "a study must be a mapping with the keys vehicle, controller, ...", type(data).__name__
        )
    return dict(data)


def load_study(source: str | Path | Mapping[str, Any] | None = None, *, overrides: Sequence[str] = ()) -> Study:
    """Load and validate a study.

    Parameters
    ----------
    source : path, mapping or None
        A YAML file, the study's keys directly, or None for the bundled default.
    overrides : sequence of str
        ``key.path=value`` settings applied before validation (the CLI's ``--set``).

    Raises
    ------
    ConfigError
        Naming the first bad field.
    """
    path: Path | None = None
    if source is None:
        source = default_study_path()
    if isinstance(source, Mapping):
        data = _check_top(source, "<study>")
    else:
        path = Path(source)
        data = _check_top(load_yaml(path), str(path))
    data = apply_overrides(data, overrides)
    from quadctl.controllers import parse_controller_spec

    if "vehicle" not in data:
        raise ConfigError("vehicle", "required field is missing (a preset name, a YAML path or a mapping)")
    if "controller" not in data:
        raise ConfigError("controller", "required field is missing (a mapping with a 'type')")
    # Vehicle and controller first: their own loaders give the most precise messages.
    load_vehicle(data["vehicle"], base_dir=None if path is None else path.parent, path="vehicle")
    parse_controller_spec(data["controller"], "controller")
    spec = validate(StudySpec, data)
    study = Study(spec, data, path)
    if spec.simulation.delay_steps and spec.controller.rate_hz is None:
        raise ConfigError(
            "simulation.delay_steps",
            "a computation delay needs a sampled controller (set controller.rate_hz)",
            spec.simulation.delay_steps,
        )
    return study
