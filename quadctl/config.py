"""The study file's schema: one YAML = vehicle + hover + controller + simulation + steps + requirements.

:class:`StudySpec` is validated once (pydantic; unknown keys rejected with a
did-you-mean hint; every error a :class:`~quadctl.errors.ConfigError` naming
the field). Its sections are the records the rest of quadctl uses: the
simulator's :class:`~quadctl.sim.Disturbance`, :class:`~quadctl.sim.Mismatch`
and :class:`~quadctl.sim.Bounds`, the analysis' :class:`~quadctl.analysis.setup.Step`
and :class:`~quadctl.analysis.setup.Requirements`. :func:`quadctl.study.resolve`
turns a spec into a :class:`~quadctl.analysis.setup.Setup`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, Field, model_validator

from quadctl.analysis.setup import Requirements, Step, UncertaintyRequest
from quadctl.controllers.spec import ControllerSpec
from quadctl.distributions import SweepSpec
from quadctl.errors import ConfigError
from quadctl.sim.disturbances import Disturbance
from quadctl.sim.options import Bounds, Method, Mismatch, SimOptions
from quadctl.states import StateGroups
from quadctl.validation import StrictModel, parse_yaml
from quadctl.vehicle import VehicleSpec

__all__ = [
    "StudySpec",
    "SimulationSpec",
    "HoverSpec",
    "default_study_path",
    "apply_overrides",
    "parse_path",
    "set_path",
    "study_json_schema",
]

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
    seed: int = Field(ge=0, description="required: the noise is drawn from default_rng([seed, run])")


class OffsetSpec(StrictModel):
    """Initial offset from hover (the kick of ``quadctl simulate``)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    attitude_deg: Vec3 = (0.0, 0.0, 0.0)
    velocity: Vec3 = (0.0, 0.0, 0.0)
    rates: Vec3 = (0.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        """The offset as a 12-state deviation [m, rad, m/s, rad/s]."""
        return np.concatenate([self.position, np.radians(self.attitude_deg), self.velocity, self.rates])


class SimulationSpec(StrictModel):
    """The ``simulation:`` section: how every nonlinear run of the study is flown."""

    duration: float = Field(default=5.0, gt=0, le=3600, description="[s] per run")
    physics_rate_hz: float = Field(default=1000.0, gt=0, le=1e6)
    method: Method = "rk4"
    output_rate_hz: float | None = Field(default=None, gt=0)
    delay_steps: int = Field(default=0, ge=0, le=100, description="computation delay [controller samples]")
    noise: NoiseSpec | None = None
    mismatch: Mismatch | None = None
    disturbances: list[Disturbance] = Field(default_factory=list)
    bounds: Bounds = Bounds()
    initial_offset: OffsetSpec = OffsetSpec()
    initial_rotor_thrusts: list[Annotated[float, Field(ge=0)]] | None = Field(
        default=None, description="[N] per rotor at t = 0; omit for the flown vehicle's hover thrusts (trim)"
    )

    def options(self) -> SimOptions:
        """The simulator's options record for this section."""
        return SimOptions(
            physics_rate_hz=self.physics_rate_hz,
            method=self.method,
            output_rate_hz=self.output_rate_hz,
            disturbances=tuple(self.disturbances),
            delay_steps=self.delay_steps,
            noise_std=None if self.noise is None else tuple(self.noise.std.vector().tolist()),
            seed=None if self.noise is None else self.noise.seed,
            bounds=self.bounds,
            initial_rotor_thrusts=None if self.initial_rotor_thrusts is None else tuple(self.initial_rotor_thrusts),
        )


class StudySpec(StrictModel):
    """The whole study file."""

    name: str = "study"
    description: str | None = None
    vehicle: str | VehicleSpec = Field(description="a preset name, a YAML path or a mapping")
    hover: HoverSpec = HoverSpec()
    controller: ControllerSpec
    simulation: SimulationSpec = SimulationSpec()
    steps: list[Step] = Field(default_factory=list)
    requirements: Requirements = Requirements()
    sweep: SweepSpec | None = None
    uncertainty: UncertaintyRequest | None = Field(
        default=None, description="{from: identification}: judge the design over the vehicle's identified uncertainty"
    )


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
        return parse_yaml(text, "--set")
    except ConfigError as exc:
        raise ConfigError("--set", f"cannot parse value {text!r} ({exc.message})") from None


def parse_path(key: str, where: str = "--set") -> list[str | int]:
    """A study path ``a.b[2].c`` (or ``a.b.2.c``) as its parts: keys (str) and list indices (int).

    Raises
    ------
    ConfigError
        For an empty path or a malformed index, naming ``where``.
    """
    parts: list[str | int] = []
    for piece in key.strip().split("."):
        if not piece:
            raise ConfigError(where, "empty part in the path", key)
        name, *rest = piece.split("[")
        if name:
            parts.append(int(name) if name.isdigit() else name)
        for r in rest:
            if not r.endswith("]") or not r[:-1].isdigit():
                raise ConfigError(where, "a list index is written [n] with n >= 0", key)
            parts.append(int(r[:-1]))
    if not parts:
        raise ConfigError(where, "empty key", key)
    return parts


def dotted_keys(data: Any, parts: list[str | int]) -> list[str | int]:
    """``parts`` with the tail joined back where ``data`` holds it as one key with dots in it (a firmware
    parameter, ``controller.params.pid_rate.roll_kp`` -> ``[controller, params, "pid_rate.roll_kp"]``)."""
    node = data
    for i, part in enumerate(parts):
        tail = parts[i:]
        if isinstance(node, dict) and len(tail) > 1 and all(isinstance(p, str) for p in tail):
            joined = ".".join(str(p) for p in tail)
            if joined in node:
                return [*parts[:i], joined]
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return parts
    return parts


def set_path(
    data: dict[str, Any], key: str, value: Any, where: str = "--set", defaults: dict[str, Any] | None = None
) -> None:
    """Set ``value`` at the study path ``key`` inside ``data`` (in place); missing mappings are created.

    ``defaults``: a document of the schema's defaults; a missing list the path indexes is filled from it
    first (``simulation.initial_offset.position[0]`` on a study without ``initial_offset`` sets the first
    of its default ``[0, 0, 0]``).
    """
    parts = parse_path(key, where)
    node: Any = data
    fallback: Any = defaults
    parts = dotted_keys(data, parts)
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        try:
            fallback = None if fallback is None else fallback[part]
        except (KeyError, IndexError, TypeError):
            fallback = None
        if isinstance(node, list):
            if not isinstance(part, int) or part >= len(node):
                raise ConfigError(f"{where} {key}", f"'{part}' is not an index of a list of {len(node)}")
        elif isinstance(node, dict):
            if isinstance(part, int):
                raise ConfigError(f"{where} {key}", f"[{part}] indexes a list, but this is a mapping")
        else:
            raise ConfigError(f"{where} {key}", f"cannot descend into a {type(node).__name__} at '{part}'")
        if last:
            node[part] = value
        else:
            nxt = parts[i + 1]
            if isinstance(node, dict) and not isinstance(node.get(part), dict | list):
                # Only a list is taken from the defaults (an index needs its other entries); a mapping
                # starts empty, so the study still sets only what it says (defaults stay defaults).
                if isinstance(fallback, list) and isinstance(nxt, int):
                    node[part] = copy.deepcopy(fallback)
                else:
                    node[part] = [] if isinstance(nxt, int) else {}
            node = node[part]


def schema_defaults() -> dict[str, Any]:
    """The study schema's defaulted sections as plain data (``simulation``, ``hover``, ``requirements``)."""
    out: dict[str, Any] = {}
    for name, field in StudySpec.model_fields.items():
        default = field.get_default(call_default_factory=True)
        if isinstance(default, BaseModel):
            out[name] = default.model_dump(mode="json", exclude_none=True)
        elif isinstance(default, list | dict):
            out[name] = copy.deepcopy(default)
    return out


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.path=value`` overrides (value parsed as YAML; ``[n]`` or a number part indexes a list;
    a path into a section the study leaves to its defaults starts from those defaults)."""
    out = copy.deepcopy(data)
    defaults = schema_defaults() if overrides else None
    for item in overrides:
        if "=" not in item:
            raise ConfigError("--set", "expected key.path=value", item)
        key, raw = item.split("=", 1)
        set_path(out, key, _parse_value(raw), defaults=defaults)
    return out
