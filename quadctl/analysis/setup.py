"""What an analysis needs, fully resolved: :class:`Setup`, and the :class:`Step` and :class:`Requirements` records.

``Step`` and ``Requirements`` are also the ``steps[i]`` and ``requirements``
sections of a study (one definition each). A :class:`Setup` is built by
:func:`quadctl.study.resolve` from a validated study; nothing here knows
about study files.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import AliasChoices, Field, model_validator

from quadctl.controllers.base import Controller, LinearController, SetPointController
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.sim.options import SimOptions
from quadctl.states import StepAxis, state_index
from quadctl.validation import Record
from quadctl.vehicle import Vehicle

__all__ = ["Step", "Requirements", "Setup", "DesignedController"]


class Step(Record):
    """A set-point step: ``axis`` x | y | z [m] or yaw [rad] (``size_deg`` for yaw in degrees)."""

    _path = "steps"

    axis: StepAxis
    size: float | None = None
    size_deg: float | None = None

    @model_validator(mode="after")
    def _size(self) -> Step:
        if (self.size is None) == (self.size_deg is None):
            raise ValueError("give exactly one of size or size_deg")
        if self.size_deg is not None and self.axis != "yaw":
            raise ValueError("size_deg is only for the yaw axis")
        if self.value == 0 or not math.isfinite(self.value):
            raise ValueError("step size must be non-zero and finite")
        if self.axis == "yaw" and abs(math.remainder(self.value, 2 * math.pi)) < 1e-9:
            # The yaw set-point is flown wrapped to [-pi, pi): a whole turn puts it back where it was.
            raise ValueError("a yaw step of whole turns returns the set-point to the start: nothing to measure")
        return self

    @property
    def value(self) -> float:
        """Step size in SI units [m or rad]."""
        return math.radians(self.size_deg) if self.size_deg is not None else float(self.size or 0.0)

    @property
    def index(self) -> int:
        """Index of the stepped state in the 12-state."""
        return state_index(self.axis)


#: The axes of each cascade loop, as the report names them (the components of the signal it is broken at).
CASCADE_AXES = {"rate": ("roll", "pitch", "yaw"), "attitude": ("roll", "pitch", "yaw"), "velocity": ("x", "y", "z")}


class LoopRequirement(Record):
    """Limits on one loop of a cascade (broken at its output, its outer loops open), on chosen axes."""

    _path = "requirements.cascade"

    min_phase_margin_deg: float | None = Field(default=None, ge=0, le=180)
    min_gain_margin_db: float | None = Field(default=None, ge=0, description="both sides: the smallest |dB|")
    min_delay_margin_s: float | None = Field(default=None, ge=0, description="[s]")
    axes: list[Literal["roll", "pitch", "yaw", "x", "y", "z"]] | None = Field(
        default=None, description="default: every axis of the loop"
    )


class CascadeRequirements(Record):
    """``requirements.cascade``: limits on the cascade's own loops (a PX4 or Crazyflie tune), checked in report,
    sweep and tune."""

    _path = "requirements.cascade"

    rate: LoopRequirement | None = None
    attitude: LoopRequirement | None = None
    velocity: LoopRequirement | None = None

    @model_validator(mode="after")
    def _axes(self) -> CascadeRequirements:
        for loop, axes in CASCADE_AXES.items():
            req = getattr(self, loop)
            if req is not None and req.axes is not None:
                bad = [a for a in req.axes if a not in axes]
                if bad:
                    raise ValueError(f"{loop}.axes: the {loop} loop's axes are {', '.join(axes)}, not {', '.join(bad)}")
        return self


class UncertaintyRequest(Record):
    """A study's ``uncertainty``: judge the design over what identification did not pin down.

    ``{from: identification}`` reads the ``uncertainty`` block of the study's vehicle (``quadctl identify -o``
    writes it). The report then adds the worst case over the box of its intervals of each margin and of the
    damping (:mod:`quadctl.analysis.uncertainty`), judged by the study's requirements, and the pass fraction
    over ``samples`` uniform draws from the box with what it guarantees.

    Attributes
    ----------
    source : {"identification"}
        Written ``from`` in a study (``source`` is accepted too, as the resolved study writes it).
    samples : int
        Random draws for the pass fraction (59 all passing: at least 95 % of the box passes, with 95 %
        confidence).
    seed : int
    confidence : float
        Of the pass-fraction statement, in (0, 1).
    """

    _path = "uncertainty"

    source: Literal["identification"] = Field(
        validation_alias=AliasChoices("from", "source"), description="where the box comes from"
    )
    samples: int = Field(default=59, ge=1, le=100_000, description="random draws from the box")
    seed: int = Field(default=0, ge=0)
    confidence: float = Field(default=0.95, gt=0, lt=1)


# Written `from` in a study: the strict key check lists field names, so it is told the alias.
UncertaintyRequest._allowed = frozenset({"from", *UncertaintyRequest.model_fields})


class Requirements(Record):
    """Pass/fail limits. Each is optional; the report lists every one that is set."""

    _path = "requirements"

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
    max_mpc_fallback_fraction: float | None = Field(
        default=0.01, ge=0, le=1, description="MPC only: fallback solves over all solves, worst step"
    )
    max_sensitivity_peak: float | None = Field(
        default=None, ge=1, description="Ms = max |1 / (1 + L)| at every plant input (worst channel)"
    )
    cascade: CascadeRequirements | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class DesignedController:
    """A controller designed once, with what the analysis reads of it.

    Attributes
    ----------
    kind : str
        The study's ``controller.type`` (lqr, lqi, pd_cascade, mpc).
    controller : SetPointController
        The designed controller at the hover set-point (steps fly copies with a moved reference).
    linear : LinearController
        Its exact linearisation at hover.
    gain : ndarray, shape (m, 12 + q)
        The gain over ``[dx, integrator states]`` in its input channel.
    bandwidth_ratio : float or None
        Inner over outer natural frequency (cascades only).
    note : str or None
        What the linear analysis covers for this controller.
    details : dict
        Controller-specific plain data for the report's ``controller`` section (a PX4 tune's
        parameters as used and their sources).
    model : LinearModel or None
        The model the gain was computed on: the study's input channel, rate and the states the design
        adds (error integrators, motor states, commands in flight); None for a tuned cascade.
    """

    kind: str
    controller: SetPointController
    linear: LinearController
    gain: np.ndarray
    bandwidth_ratio: float | None = None
    note: str | None = None
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    model: LinearModel | None = None

    def with_reference(self, position: np.ndarray, yaw: float) -> Controller:
        """A run-ready copy flying to ``position`` [m] and ``yaw`` [rad], without redesigning."""
        return self.controller.with_reference(position=position, yaw=yaw)


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """Everything a study means, resolved and typed (built by :func:`quadctl.study.resolve`).

    Attributes
    ----------
    name : str
    vehicle : Vehicle
        The design model's vehicle.
    plant : Quadrotor
        The design model.
    equilibrium : Equilibrium
        The hover point the design is made at.
    thrust_model : LinearModel
        Continuous hover linearisation with rotor-thrust inputs ``F_i`` [N], whatever the study's input.
    flown_plant : Quadrotor
        What the simulator flies (the design model with the study's mismatch).
    design : DesignedController
        The controller, designed once.
    options : SimOptions
        How every nonlinear run is flown.
    duration : float
        Length of each nonlinear run [s].
    initial_state : ndarray, shape (12,)
        Hover plus the study's initial offset (``quadctl simulate``).
    steps : tuple of Step
    requirements : Requirements
    study : dict
        The study as plain data with every default filled in (the report's ``study`` section).
    uncertainty : UncertaintyRequest or None
        Judge the design over the vehicle's identified uncertainty too.
    """

    name: str
    vehicle: Vehicle
    plant: Quadrotor
    equilibrium: Equilibrium
    thrust_model: LinearModel
    flown_plant: Quadrotor
    design: DesignedController
    options: SimOptions
    duration: float
    initial_state: np.ndarray
    steps: tuple[Step, ...]
    requirements: Requirements
    study: dict[str, Any]
    uncertainty: UncertaintyRequest | None = None

    @property
    def input_model(self) -> LinearModel:
        """Continuous hover linearisation in the study's input channel (``[u1, Mx, My, Mz]`` for
        ``input: wrench``, the rotor thrusts otherwise)."""
        return linearize(self.plant, self.equilibrium, inputs=self.design.linear.input)

    @property
    def design_model(self) -> LinearModel | None:
        """The model the controller's gain was computed on (see :attr:`DesignedController.model`):
        ``control.dlqr`` on it with the study's weights gives the study's LQR gain."""
        return self.design.model

    @property
    def linear_model(self) -> LinearModel:
        """Deprecated name of :attr:`thrust_model` (rotor-thrust inputs whatever the study's input)."""
        warnings.warn(
            "Setup.linear_model is Setup.thrust_model (rotor-thrust inputs); the study's own input model is "
            "Setup.input_model and the model its gain was computed on Setup.design_model",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.thrust_model
