"""The study pipeline: YAML → :class:`~quadctl.config.StudySpec` (validated once) → :func:`resolve` →
:class:`~quadctl.analysis.setup.Setup` → :func:`~quadctl.analysis.stability.analyze` → report.

:func:`load_study` reads and validates a study and returns a :class:`Study`,
which resolves itself once (vehicle, plant, equilibrium, linearisation, the
controller designed once) and analyses or flies that setup. Relative file
paths resolve against the study file's folder.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadctl.analysis.cascade import CascadeLaw
from quadctl.analysis.setup import DesignedController, Setup
from quadctl.config import StudySpec, apply_overrides, default_study_path
from quadctl.controllers import build_controller
from quadctl.controllers.base import ControllerBase, SetPointController
from quadctl.controllers.crazyflie import CrazyflieCascade
from quadctl.controllers.pd_cascade import PDCascade
from quadctl.controllers.px4 import PX4Cascade
from quadctl.controllers.spec import MPCSpec
from quadctl.controllers.static import StaticLaw
from quadctl.errors import ConfigError
from quadctl.linearize import linearize
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.sim.options import flown_plant
from quadctl.validation import load_yaml, validate
from quadctl.vehicle import Vehicle, load_vehicle, vehicle_mapping

if TYPE_CHECKING:
    from quadctl.analysis.stability import StabilityReport
    from quadctl.controllers.base import Controller
    from quadctl.sim.result import SimResult

__all__ = ["Study", "load_study", "resolve", "design", "absolute_paths", "resolved_document"]

_NOTES = {
    "mpc": (
        "linear analysis of the unconstrained MPC gain; the constraints (rotor thrust, tilt, ...) "
        "are covered by the nonlinear simulation"
    ),
    "pd_cascade": (
        "inner/outer bandwidth ratio = roll/pitch natural frequency over x/y natural frequency; "
        "the cascade analysis is valid when it is well above 1 (time-scale separation)"
    ),
}


def design(
    spec: StudySpec, plant: Quadrotor, equilibrium: Equilibrium, base_dir: Path | None = None
) -> DesignedController:
    """Design the study's controller on ``plant`` at ``equilibrium`` (once) and describe it for the analysis."""
    ctrl = build_controller(
        spec.controller, plant, equilibrium, base_dir=base_dir, delay_steps=spec.simulation.delay_steps
    )
    if not isinstance(ctrl, SetPointController):  # pragma: no cover - every built-in controller is one
        raise TypeError(f"{type(ctrl).__name__} cannot fly set-point steps")
    kind = spec.controller.type
    note = _NOTES.get(kind)
    details: dict[str, Any] = {}
    if isinstance(ctrl, (PX4Cascade, CrazyflieCascade)):
        note = ctrl.analysis_note
        details = ctrl.details()
    if isinstance(ctrl, PDCascade):
        details = ctrl.details()
    if isinstance(ctrl, StaticLaw):
        g = ctrl.gains
        note = "; ".join(
            [
                f"frozen {g.controller} design of study '{g.study}' (quadctl {g.quadctl_version}), not redesigned",
                *ctrl.notes,
            ]
        )
    if isinstance(spec.controller, MPCSpec) and spec.controller.time_limit_s is not None:
        note = (
            f"{note}; controller.time_limit_s = {spec.controller.time_limit_s:g} s makes the MPC's results "
            "depend on this machine's speed (runs are not byte-identical across machines)"
        )
    return DesignedController(
        kind=kind,
        controller=ctrl,
        linear=ctrl.linear_controller(),
        gain=ctrl.linear_gain(),
        bandwidth_ratio=ctrl.bandwidth_ratio if isinstance(ctrl, PDCascade) else None,
        note=note,
        details=details,
        model=ctrl.design_model() if isinstance(ctrl, ControllerBase) else None,
    )


#: The physics rate a study gets when it sets none [Hz] (SimulationSpec's default).
_PHYSICS_HZ = 1000.0


def _with_physics_rate(spec: StudySpec, designed: DesignedController) -> StudySpec:
    """``spec`` with a physics rate its sampled controller runs on.

    A study that sets no ``simulation.physics_rate_hz`` gets the smallest whole multiple of the
    controller's rate that is at least 1 kHz (1600 Hz for PX4's 800 Hz rate loop). One that sets a
    rate the controller's does not divide is refused, naming where the controller's rate comes from.
    """
    dt = designed.linear.dt
    if dt is None:
        return spec
    rate = 1.0 / dt
    law = designed.controller
    source = (
        "IMU_GYRO_RATEMAX in controller.params"
        if isinstance(law, PX4Cascade) and getattr(spec.controller, "rate_hz", None) is None
        else "controller.rate_hz"
    )
    multiple = rate * max(1, math.ceil(_PHYSICS_HZ / rate - 1e-9))
    sim = spec.simulation
    if "physics_rate_hz" not in sim.model_fields_set:
        if sim.physics_rate_hz == multiple:
            return spec
        return spec.model_copy(update={"simulation": sim.model_copy(update={"physics_rate_hz": multiple})})
    ratio = sim.physics_rate_hz / rate
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(
            "simulation.physics_rate_hz",
            f"must be a whole multiple of the controller's {rate:g} Hz ({source}): set it to {multiple:g}, "
            "or leave it out to have it chosen",
            sim.physics_rate_hz,
        )
    return spec


def resolve(spec: StudySpec, base_dir: Path | None = None) -> Setup:
    """Everything the study means, as a typed record; the controller is designed here, once.

    Parameters
    ----------
    spec : StudySpec
        A validated study.
    base_dir : Path, optional
        Folder that a relative vehicle path is resolved against.

    Raises
    ------
    ConfigError
        For settings that only fail together (a delay without a controller rate, a flown vehicle that
        cannot hover).
    DesignError
        For a design that cannot work.
    """
    vehicle: Vehicle = load_vehicle(spec.vehicle, base_dir=base_dir, path="vehicle")
    plant = Quadrotor(vehicle)
    eq = plant.hover(spec.hover.position, spec.hover.yaw_rad)
    designed = design(spec, plant, eq, base_dir)
    spec = _with_physics_rate(spec, designed)
    if spec.requirements.cascade is not None and not isinstance(designed.controller, CascadeLaw):
        raise ConfigError(
            "requirements.cascade",
            f"a {spec.controller.type} controller has no cascade loops to gate (a px4 or crazyflie controller has)",
        )
    sim = spec.simulation
    _check_uncertainty(spec, vehicle)
    flown = flown_plant(plant, sim.mismatch)
    study = resolved_document(spec, vehicle)
    if sim.delay_steps and designed.linear.dt is None:
        raise ConfigError(
            "simulation.delay_steps",
            "a computation delay needs a sampled controller (set controller.rate_hz)",
            sim.delay_steps,
        )
    return Setup(
        name=spec.name,
        vehicle=vehicle,
        plant=plant,
        equilibrium=eq,
        thrust_model=linearize(plant, eq, inputs="thrusts"),
        flown_plant=flown,
        design=designed,
        options=sim.options(),
        duration=sim.duration,
        initial_state=eq.x + sim.initial_offset.vector(),
        steps=tuple(spec.steps),
        requirements=spec.requirements,
        study=study,
        uncertainty=spec.uncertainty,
    )


def _check_uncertainty(spec: StudySpec, vehicle: Vehicle) -> None:
    """``uncertainty: {from: identification}`` needs a vehicle that carries its identified uncertainty, and is
    about that vehicle: not with a ``simulation.mismatch`` that flies another one."""
    if spec.uncertainty is None:
        return
    if vehicle.spec.uncertainty is None:
        raise ConfigError(
            "uncertainty.from",
            f"the study's vehicle {vehicle.name!r} carries no uncertainty block (quadctl identify -o writes one)",
        )
    if spec.simulation.mismatch is not None:
        raise ConfigError(
            "uncertainty",
            "judges the identified vehicle over its own uncertainty; with simulation.mismatch it would fly another "
            "vehicle: drop one of the two",
        )


class Study:
    """A validated study; resolves itself once and analyses or flies the result.

    Attributes
    ----------
    spec : StudySpec
    path : Path or None
        The file it came from (relative paths resolve against its folder).
    """

    def __init__(
        self,
        spec: StudySpec,
        path: Path | None = None,
        data: dict[str, Any] | None = None,
        inputs: tuple[Path, ...] = (),
        overridden: tuple[str, ...] = (),
    ) -> None:
        self.spec = spec
        #: The ``key.path`` of each override the study was loaded with (``--set``).
        self.overridden = overridden
        self.path = path
        #: Every file the study reads (itself, a vehicle file, a PX4 parameter file or ULog, a gain file),
        #: absolute: what no output of a command on it may replace.
        self.inputs = tuple(dict.fromkeys([*((path.resolve(),) if path else ()), *inputs]))
        #: The study as read (overrides applied), before validation: what a tuned copy is written from.
        self.data = data if data is not None else spec.model_dump(mode="json", exclude_none=True)

    @property
    def base_dir(self) -> Path | None:
        return None if self.path is None else self.path.parent

    @cached_property
    def setup(self) -> Setup:
        """The resolved study (:func:`resolve`), built on first use."""
        setup = resolve(self.spec, self.base_dir)
        changed = [k for k in self.overridden if k == "vehicle" or k.startswith("vehicle.")]
        if changed and isinstance(setup.design.controller, PX4Cascade):
            # PX4's gains are normalised by the vehicle's thrust and torque: the same parameters are other
            # physical gains on another vehicle, which the header must say.
            v = setup.vehicle
            said = (
                f"--set {', '.join(changed)} changes the vehicle under PX4 gains that are normalised by its thrust "
                f"and torque: the same parameters are other physical gains on '{v.name}' "
                f"(max thrust {v.thrust_max.max():.4g} N per rotor)"
            )
            note = said if setup.design.note is None else f"{setup.design.note}; {said}"
            setup = dataclasses.replace(setup, design=dataclasses.replace(setup.design, note=note))
        return setup

    @property
    def vehicle(self) -> Vehicle:
        return self.setup.vehicle

    @property
    def plant(self) -> Quadrotor:
        return self.setup.plant

    @property
    def equilibrium(self) -> Equilibrium:
        return self.setup.equilibrium

    @property
    def flown_plant(self) -> Quadrotor:
        """The vehicle the simulator flies (the design model with the study's mismatch)."""
        return self.setup.flown_plant

    @property
    def controller(self) -> SetPointController:
        """The study's designed controller (shared; fly it through :meth:`simulate`)."""
        return self.setup.design.controller

    def document(self) -> dict[str, Any]:
        """The resolved study as a fresh JSON document (:func:`resolved_document`) whose file references are
        absolute, so it means the same from any folder (a sweep's workers, a tuning candidate)."""
        return absolute_paths(resolved_document(self.spec, self.vehicle), self.base_dir)

    def build_controller(self) -> SetPointController:
        """A fresh, independent design of the study's controller."""
        return build_controller(
            self.spec.controller,
            self.plant,
            self.equilibrium,
            base_dir=self.base_dir,
            delay_steps=self.spec.simulation.delay_steps,
        )

    def initial_state(self) -> np.ndarray:
        """Hover plus the configured initial offset, shape (12,)."""
        return self.setup.initial_state.copy()

    def simulate(
        self, controller: Controller | None = None, x0: np.ndarray | None = None, duration: float | None = None
    ) -> SimResult:
        """Fly the study's controller (or ``controller``) on the flown vehicle from the initial offset."""
        from quadctl.sim import simulate

        s = self.setup
        ctrl = (
            s.design.with_reference(np.array(s.equilibrium.position), s.equilibrium.yaw)
            if controller is None
            else controller
        )
        return simulate(
            s.flown_plant,
            ctrl,
            s.initial_state if x0 is None else x0,
            s.duration if duration is None else duration,
            s.options,
            reference=s.equilibrium.position,
        )

    def report(self) -> StabilityReport:
        """The full stability report (analysis, margins, nonlinear verification, requirements)."""
        from quadctl.analysis.stability import analyze

        return analyze(self.setup)


def resolved_document(spec: StudySpec, vehicle: Vehicle) -> dict[str, Any]:
    """The study as JSON with every default filled in and the vehicle as its resolved keys (not a preset
    name or file): the report's ``study`` section, and what a sweep sample or a tuning candidate is
    derived from. A fresh document each call."""
    doc = spec.model_dump(mode="json", exclude_none=True)
    doc["vehicle"] = vehicle.to_dict()
    return doc


def files_read(data: Mapping[str, Any], base_dir: Path | None) -> tuple[Path, ...]:
    """The files a study document names and reading it opens: a vehicle YAML, the controller's PX4
    parameter file (or ULog) and gain file, absolute (relative ones against ``base_dir``)."""
    folder = Path.cwd() if base_dir is None else base_dir
    names: list[Any] = []
    vehicle = data.get("vehicle")
    if isinstance(vehicle, str) and (Path(vehicle).suffix.lower() in (".yaml", ".yml") or (folder / vehicle).exists()):
        names.append(vehicle)
    ctrl = data.get("controller")
    if isinstance(ctrl, Mapping):
        names += [ctrl[k] for k in ("params", "gain_file") if isinstance(ctrl.get(k), str)]
    return tuple((folder / n).resolve() for n in names)


def absolute_paths(data: dict[str, Any], base_dir: Path | None) -> dict[str, Any]:
    """A copy of study ``data`` whose file references (a vehicle YAML, a PX4 parameter file, a gain
    file) are absolute, so it means the same from any folder (sweep workers, tuning candidates)."""
    if base_dir is None:
        return data
    out = dict(data)

    def fix(value: Any) -> Any:
        if isinstance(value, str) and not Path(value).is_absolute() and (base_dir / value).exists():
            return str((base_dir / value).resolve())
        return value

    if isinstance(out.get("vehicle"), str) and Path(out["vehicle"]).suffix in (".yaml", ".yml"):
        out["vehicle"] = fix(out["vehicle"])
    ctrl = out.get("controller")
    if isinstance(ctrl, Mapping):
        ctrl = dict(ctrl)
        for key in ("params", "gain_file"):
            if key in ctrl:
                ctrl[key] = fix(ctrl[key])
        out["controller"] = ctrl
    return out


def _check_top(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ConfigError(
            where, "a study must be a mapping with the keys vehicle, controller, ...", type(data).__name__
        )
    return dict(data)


def load_study(source: str | Path | Mapping[str, Any] | None = None, *, overrides: Sequence[str] = ()) -> Study:
    """Load and validate a study (one validation pass).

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
    base_dir = None if path is None else path.parent
    read = files_read(data, base_dir)
    if isinstance(data.get("vehicle"), str) and any(o.strip().startswith("vehicle.") for o in overrides):
        # An override of one vehicle field applies to the preset or file the study names.
        data["vehicle"] = vehicle_mapping(data["vehicle"], None if path is None else path.parent)
    data = apply_overrides(data, overrides)
    ctrl = data.get("controller")
    if "vehicle" not in data and isinstance(ctrl, Mapping) and ctrl.get("type") == "px4" and "params" in ctrl:
        # A PX4 tune with PX4's SIH simulation parameters describes its vehicle: fly that one; without
        # them, PX4's SIH default vehicle (the px4-quadx preset), as PX4's own simulation would.
        from quadctl.controllers.px4.airframe import vehicle_from_params
        from quadctl.controllers.px4.params import read_params

        params = read_params(ctrl["params"], None if path is None else path.parent)
        data["vehicle"] = vehicle_from_params(params) if params.given("SIH_MASS") else "px4-quadx"
    if "vehicle" not in data:
        raise ConfigError(
            "vehicle", "required field is missing (a preset name, a YAML path or a mapping)", kind="missing"
        )
    if "controller" not in data:
        raise ConfigError("controller", "required field is missing (a mapping with a 'type')", kind="missing")
    read += files_read(data, base_dir)
    keys = tuple(dict.fromkeys(o.split("=", 1)[0].strip() for o in overrides))
    return Study(validate(StudySpec, data), path, data, read, keys)


def loops(source: StabilityReport | Study | str | Path | Mapping[str, Any] | None) -> tuple[dict[str, Any], Any]:
    """Per plant input channel, the broken loop and its sensitivities as python-control systems, and the
    closed loop (:func:`quadctl.analysis.interop.loops`).

    Parameters
    ----------
    source : StabilityReport, Study, path, mapping or None
        A report, a study (analysed first), or what :func:`load_study` takes (a YAML path, the study's
        keys, None for the bundled default).
    """
    from quadctl.analysis.interop import loops as _loops
    from quadctl.analysis.stability import StabilityReport

    if not isinstance(source, (StabilityReport, Study)):
        source = load_study(source)
    return _loops(source)
