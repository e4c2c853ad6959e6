"""The simulator's settings as frozen records: :class:`SimOptions`, :class:`Bounds`, :class:`Mismatch`.

These are also the sections of a study's ``simulation:`` block (one definition
of each concept): a study validates straight into them, and building them
directly validates the same way, raising :class:`~quadctl.errors.ConfigError`
with the ``simulation.*`` path of the bad field.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator

from quadctl.errors import ConfigError
from quadctl.plant import Quadrotor
from quadctl.sim.disturbances import Disturbance
from quadctl.validation import Record
from quadctl.vehicle import Vehicle

__all__ = ["SimOptions", "Bounds", "Mismatch", "Method", "substeps"]

Method = Literal["rk4", "rk45", "dop853"]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Mismatch(Record):
    """Parameter mismatch: the simulator flies the vehicle scaled by these factors.

    The controller keeps the nominal design; this is how robustness to a
    heavier payload or a worn propeller is studied.

    Attributes
    ----------
    mass_scale, k_thrust_scale, k_moment_scale : float
        Multipliers (> 0).
    inertia_scale : float or 3 floats
        Multiplier of the whole tensor or per body axis (> 0).
    motor_time_constant : float or None
        Replacement motor time constant [s].
    """

    _path = "simulation.mismatch"

    mass_scale: float = Field(default=1.0, gt=0)
    inertia_scale: Positive | tuple[Positive, Positive, Positive] = 1.0
    k_thrust_scale: float = Field(default=1.0, gt=0)
    k_moment_scale: float = Field(default=1.0, gt=0)
    motor_time_constant: float | None = Field(default=None, ge=0, le=10, description="[s]")

    def apply(self, vehicle: Vehicle) -> Vehicle:
        """The perturbed vehicle.

        Raises
        ------
        ConfigError
            Naming the factor (``simulation.mismatch.mass_scale`` ...) when the flown vehicle cannot hover.
        """
        try:
            return vehicle.perturbed(
                mass_scale=self.mass_scale,
                inertia_scale=self.inertia_scale,
                k_thrust_scale=self.k_thrust_scale,
                k_moment_scale=self.k_moment_scale,
                motor_time_constant=self.motor_time_constant,
            )
        except ConfigError as exc:
            factor = "mass_scale" if self.mass_scale != 1.0 else "k_thrust_scale"
            value = getattr(self, factor)
            what = f"{value:g}x mass" if factor == "mass_scale" else f"{value:g}x rotor thrust constant"
            raise ConfigError(
                f"{self._path}.{factor}", f"the flown vehicle cannot hover at {what} ({exc.message})", value
            ) from None


def flown_plant(plant: Quadrotor, mismatch: Mismatch | None) -> Quadrotor:
    """The vehicle the simulator flies: ``plant`` itself, or its copy perturbed by ``mismatch`` (the one
    place every path builds it)."""
    return plant if mismatch is None else Quadrotor(mismatch.apply(plant.vehicle))


class Bounds(Record):
    """Limits beyond which a run is declared ``diverged``; optional ground plane for ``crashed``.

    Attributes
    ----------
    position : float
        How far the position error may grow beyond its start [m]: a run diverges when
        ``|p - p_ref| > |p0 - p_ref| + position``, with ``p_ref`` the run's reference (the set-point;
        the start position when none is given). A vehicle flying home from far away is not diverging.
    velocity : float
        Max speed [m/s].
    rate : float
        Max body-rate norm [rad/s].
    ground_z : float or None
        Ground height [m]; ``None`` = no ground.
    max_saturation : float
        A run that spends more than this fraction of its samples with a rotor at a thrust limit ends
        ``saturated``, not ``ok`` (the controller is fighting its actuators, not flying).
    """

    _path = "simulation.bounds"

    position: float = Field(default=100.0, gt=0, description="[m]")
    velocity: float = Field(default=100.0, gt=0, description="[m/s]")
    rate: float = Field(default=200.0, gt=0, description="[rad/s]")
    ground_z: float | None = Field(default=None, description="[m]; omit for no ground")
    max_saturation: float = Field(default=0.5, gt=0, le=1, description="time fraction with a rotor at a limit")


class SimOptions(Record):
    """How a run is flown: integrator, rates, actuators' delay, sensor noise, disturbances, bounds.

    Attributes
    ----------
    physics_rate_hz : float
        Integration rate [Hz]; controller and output rates must divide it.
    method : {"rk4", "rk45", "dop853"}
        Fixed-step compiled RK4, or scipy's adaptive integrators for reference runs.
    rtol, atol : float
        Tolerances of the adaptive integrators.
    output_rate_hz : float or None
        Recording rate [Hz] (must divide the physics rate); None = every physics step up to 1 kHz,
        every k-th step above (at most 1 kHz).
    disturbances : tuple of Disturbance
    delay_steps : int
        Computation delay [controller samples].
    noise_std : float, 12 floats or None
        Standard deviation of white noise on the measured state [m, rad, m/s, rad/s].
    seed : int or None
        Required with noise. Run ``i`` of a batch draws from ``numpy.random.default_rng([seed, i])``;
        a single run draws from ``[seed, run_index]``, so it can repeat any run of a batch exactly.
    run_index : int
        The noise stream of a single run (0 by default).
    bounds : Bounds
    initial_rotor_thrusts : tuple of float or None
        Motor and delay-FIFO state at t = 0 [N per rotor]; None = the flown vehicle's hover thrusts
        (the trim that held it at hover before the run).
    compiled : bool
        Run a controller that offers a compiled law (LQR, LQI, PD cascade, PX4's and the Crazyflie's
        cascades) inside the compiled loop; False calls its Python ``compute()`` at every sample (same
        trajectory to round-off, slower).
    """

    _path = "simulation"

    physics_rate_hz: float = Field(default=1000.0, gt=0, le=1e6, description="[Hz]")
    method: Method = "rk4"
    rtol: float = Field(default=1e-10, gt=0)
    atol: float = Field(default=1e-12, gt=0)
    output_rate_hz: float | None = Field(default=None, gt=0, description="[Hz]")
    disturbances: tuple[Disturbance, ...] = ()
    delay_steps: int = Field(default=0, ge=0, le=100, description="computation delay [controller samples]")
    noise_std: NonNegative | tuple[NonNegative, ...] | None = None
    seed: int | None = Field(default=None, ge=0)
    run_index: int = Field(default=0, ge=0, description="noise stream of a single run (batch run i uses i)")
    bounds: Bounds = Bounds()
    initial_rotor_thrusts: tuple[NonNegative, ...] | None = Field(
        default=None, description="[N] per rotor at t = 0; omit for the flown vehicle's hover thrusts"
    )
    compiled: bool = True

    @field_validator("noise_std")
    @classmethod
    def _twelve(cls, v: float | tuple[float, ...] | None) -> float | tuple[float, ...] | None:
        if isinstance(v, tuple) and len(v) != 12:
            raise ValueError(f"needs one number or 12 (one per state), got {len(v)}")
        return v

    @property
    def noise_vector(self) -> np.ndarray:
        """Noise level per state, shape (12,) (zeros without noise)."""
        if self.noise_std is None:
            return np.zeros(12)
        return np.broadcast_to(np.asarray(self.noise_std, dtype=float), (12,)).copy()

    @property
    def noisy(self) -> bool:
        return bool(self.noise_vector.any())

    def check(self) -> None:
        """Checks that need more than one field: noise needs a seed; the output rate divides the physics rate."""
        if self.noisy and self.seed is None:
            raise ConfigError("simulation.seed", "sensor noise needs an explicit seed (an int >= 0)")
        if self.output_rate_hz is not None:
            substeps(self.physics_rate_hz, self.output_rate_hz, "simulation.output_rate_hz")


def substeps(physics_rate_hz: float, rate_hz: float | None, what: str = "controller.rate_hz") -> int:
    """Physics steps per sample of a process at ``rate_hz`` (1 for None: every physics step).

    Raises
    ------
    ConfigError
        Naming ``what`` when the rate exceeds the physics rate or does not divide it.
    """
    if rate_hz is None:
        return 1
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= physics_rate_hz):
        raise ConfigError(what, f"must be in (0, physics_rate_hz = {physics_rate_hz:g}]", rate_hz)
    ratio = physics_rate_hz / rate_hz
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(what, f"physics_rate_hz = {physics_rate_hz:g} must be a whole multiple of this rate", rate_hz)
    return round(ratio)
