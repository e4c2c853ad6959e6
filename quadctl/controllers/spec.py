"""The ``controller:`` section of a study: validated schemas and weight matrices.

Weights (LQR, LQI, MPC) come in three forms:

* full diagonals ``Q: [12 numbers]``, ``R: [m numbers]`` (or full symmetric matrices),
* named groups ``Q: {position: [3], attitude: [3], velocity: [3], body_rates: [3]}``,
* Bryson's rule ``bryson: {max_state: {...groups...}, max_input: [m numbers]}``
  giving ``Q_ii = 1 / max_i^2`` (a group left out gets zero weight).

Rates are in Hz, angles in radians unless the key ends in ``_deg``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from quadctl.errors import ConfigError
from quadctl.states import GROUPS, StateGroups
from quadctl.validation import Matrix, StrictModel

__all__ = [
    "WeightsBase",
    "LagOption",
    "StateGroups",
    "BrysonSpec",
    "LQRSpec",
    "LQISpec",
    "PDCascadeSpec",
    "CascadeDesign",
    "LoopTarget",
    "MPCSpec",
    "PX4Spec",
    "CrazyflieSpec",
    "StaticSpec",
    "ControllerSpec",
    "state_weight",
    "input_weight",
    "GROUPS",
]

Vec3 = tuple[float, float, float]
NonNeg3 = tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]]
Pos3 = tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]


class BrysonMaxState(StrictModel):
    """Largest acceptable excursion per state group [m, rad, m/s, rad/s] (``*_deg``: degrees)."""

    position: Pos3 | None = None
    attitude: Pos3 | None = None
    attitude_deg: Pos3 | None = None
    velocity: Pos3 | None = None
    body_rates: Pos3 | None = None
    body_rates_deg: Pos3 | None = None

    @model_validator(mode="after")
    def _one_unit(self) -> BrysonMaxState:
        for g in ("attitude", "body_rates"):
            if getattr(self, g) is not None and getattr(self, g + "_deg") is not None:
                raise ValueError(f"give {g} or {g}_deg, not both")
        return self


class BrysonSpec(StrictModel):
    """Bryson's rule: ``Q_ii = 1 / max_state_i^2``, ``R_jj = 1 / max_input_j^2``."""

    max_state: BrysonMaxState
    max_input: list[Annotated[float, Field(gt=0)]]
    max_integral: list[Annotated[float, Field(gt=0)]] | None = None


#: Longest MPC horizon the schema admits [samples] (see MPCSpec.horizon).
MAX_HORIZON = 100


class WeightsBase(StrictModel):
    """What the weight-based designs (LQR, LQI, MPC) share: the rate, the input channel and the weights
    (``Q`` and ``R``, optionally ``N``, or Bryson's rule)."""

    rate_hz: float | None = Field(default=None, gt=0, description="[Hz]; omit for a continuous-time design")
    input: Literal["wrench", "thrusts"] = "wrench"
    Q: list[float] | Matrix | StateGroups | None = None
    R: list[float] | Matrix | None = None
    N: Matrix | None = Field(default=None, description="cross weight, 12 x m")
    bryson: BrysonSpec | None = None

    @model_validator(mode="after")
    def _weights_given(self) -> WeightsBase:
        if self.bryson is not None and (self.Q is not None or self.R is not None):
            raise ValueError("give either Q and R, or bryson, not both")
        if self.bryson is None and (self.Q is None or self.R is None):
            raise ValueError("weights missing: give Q and R, or bryson")
        return self


class LagOption(WeightsBase):
    """``design_model: lag_augmented`` designs on the hover model with the vehicle's first-order motor
    lag and the study's computation delay in it, and flies the law with an observer of the motor
    state (:mod:`quadctl.controllers.lag`); ``observer_bandwidth_hz`` places that observer's poles."""

    design_model: Literal["rigid_body", "lag_augmented"] = "rigid_body"
    observer_bandwidth_hz: float | None = Field(
        default=None, gt=0, description="[Hz] motor-state observer (lag_augmented); default 50 Hz"
    )

    @model_validator(mode="after")
    def _lag_needs(self) -> LagOption:
        if self.design_model == "lag_augmented":
            if self.rate_hz is None:
                raise ValueError("design_model lag_augmented is a discrete design: give rate_hz")
            if self.observer_bandwidth_hz is not None and self.observer_bandwidth_hz >= self.rate_hz / 2:
                raise ValueError(
                    f"observer_bandwidth_hz must be below half the rate ({self.rate_hz / 2:g} Hz), "
                    f"got {self.observer_bandwidth_hz:g}"
                )
        elif self.observer_bandwidth_hz is not None:
            raise ValueError("observer_bandwidth_hz belongs to design_model lag_augmented")
        return self


class LQRSpec(LagOption):
    """Linear-quadratic regulator (``control.lqr`` or ``control.dlqr`` at ``rate_hz``); ``design_model:
    lag_augmented`` puts the motors and the computation delay in the design (:class:`LagOption`)."""

    type: Literal["lqr"]


class LQISpec(LagOption):
    """LQR with integral action on the x, y, z and yaw errors (16-state augmented design); ``design_model:
    lag_augmented`` puts the motors and the computation delay in the design too (:class:`LagOption`)."""

    type: Literal["lqi"]
    Qi: (
        tuple[
            Annotated[float, Field(ge=0)],
            Annotated[float, Field(ge=0)],
            Annotated[float, Field(ge=0)],
            Annotated[float, Field(ge=0)],
        ]
        | None
    ) = Field(default=None, description="weights on the integrals of the x, y, z, yaw errors")
    anti_windup: bool = True

    @model_validator(mode="after")
    def _qi(self) -> LQISpec:
        if self.bryson is None and self.Qi is None:
            raise ValueError("lqi needs Qi (4 weights on the x, y, z, yaw error integrals)")
        if self.bryson is not None and self.bryson.max_integral is None:
            raise ValueError("lqi with bryson needs bryson.max_integral (4 numbers)")
        return self


class LoopGains(StrictModel):
    """One PD(+I) loop per axis: ``kp`` [1/s^2], ``kd`` [1/s], ``ki`` [1/s^3], or ``wn`` [rad/s] and ``zeta``.

    ``kp`` (and ``wn``) must be > 0: a zero proportional gain leaves the axis uncontrolled.
    ``kd`` and ``zeta`` may be zero or negative, so that what-if studies of lost or
    inverted damping can be analysed (the report then says marginal or unstable).
    """

    kp: Pos3 | None = None
    kd: Vec3 | None = None
    ki: NonNeg3 = (0.0, 0.0, 0.0)
    wn: Pos3 | None = None
    zeta: Vec3 | None = None

    @model_validator(mode="after")
    def _one_form(self) -> LoopGains:
        gains = self.kp is not None or self.kd is not None
        modal = self.wn is not None or self.zeta is not None
        if gains and modal:
            raise ValueError("give kp and kd, or wn and zeta, not both")
        if modal and (self.wn is None or self.zeta is None):
            raise ValueError("wn and zeta go together")
        if not modal and (self.kp is None or self.kd is None):
            raise ValueError("give kp and kd (or wn and zeta)")
        return self

    def pd(self) -> tuple[np.ndarray, np.ndarray]:
        """``(kp, kd)``; from ``s^2 + kd s + kp = s^2 + 2 zeta wn s + wn^2`` when modal."""
        if self.wn is not None and self.zeta is not None:
            wn, z = np.asarray(self.wn), np.asarray(self.zeta)
            return wn**2, 2 * z * wn
        return np.asarray(self.kp, dtype=float), np.asarray(self.kd, dtype=float)


class AttitudeGains(LoopGains):
    """Inner loop; ``mode: split`` is the PX4/Crazyflie form (attitude P -> body-rate PI)."""

    mode: Literal["pd", "split"] = "pd"
    rate_p: Pos3 | None = Field(default=None, description="[1/s] body-rate P (split mode)")
    rate_i: NonNeg3 = (0.0, 0.0, 0.0)
    rate_d: NonNeg3 = Field(default=(0.0, 0.0, 0.0), description="[-] D on the measured rate (split, sampled)")

    @model_validator(mode="before")
    @classmethod
    def _split_needs(cls, data: object) -> object:
        if isinstance(data, dict) and data.get("mode") == "split":
            if "kd" in data or "wn" in data or "zeta" in data:
                raise ValueError("split mode takes kp (attitude P, 1/s) and rate_p, rate_i, rate_d; not kd, wn or zeta")
            data = {**data, "kd": (0.0, 0.0, 0.0)}
            if "rate_p" not in data:
                raise ValueError("split mode needs rate_p (body-rate P gains, 1/s)")
        return data


class LoopTarget(StrictModel):
    """What one loop of a designed cascade is placed for, per axis (roll, pitch, yaw or x, y, z).

    ``crossover`` [rad/s] is where the loop gain crosses 1; ``phase_margin_deg`` the phase margin there.
    ``integral`` puts the integral corner at that fraction of the crossover (0: no integrator).
    """

    crossover: Pos3
    phase_margin_deg: float = Field(gt=0, lt=90)
    integral: Annotated[float, Field(ge=0, lt=1)] = 0.0


class CascadeDesign(StrictModel):
    """Targets of :mod:`quadctl.controllers.cascade_design`: each loop placed on the design vehicle with its
    motor lag, the study's computation delay, the zero-order hold and the gyro filter in the loop."""

    rate: LoopTarget
    attitude: LoopTarget
    position: LoopTarget
    min_gain_margin_db: float = Field(default=6.0, gt=0, description="[dB] each loop's, both sides")


class PDCascadeSpec(StrictModel):
    """Near-hover PD cascade: position PD(+I) -> desired accelerations -> roll/pitch/thrust; attitude PD.

    ``design`` replaces ``position`` and ``attitude``: the gains (split mode, rate D on the measured
    rate) are placed for per-loop crossovers and phase margins (:mod:`quadctl.controllers.cascade_design`).
    ``gyro_cutoff_hz`` runs the rate loop on the gyro through a 2nd-order Butterworth low-pass at ``rate_hz``;
    ``position_hz`` runs the position loop slower (holding its set-point between samples), as flight stacks do.
    """

    type: Literal["pd_cascade"]
    rate_hz: float | None = Field(default=None, gt=0)
    input: Literal["wrench"] = "wrench"
    position: LoopGains | None = None
    attitude: AttitudeGains | None = None
    design: CascadeDesign | None = None
    gyro_cutoff_hz: float | None = Field(default=None, gt=0, description="[Hz] below rate_hz / 2")
    position_hz: float | None = Field(default=None, gt=0, description="[Hz] the position loop's; divides rate_hz")
    gyroscopic_compensation: bool = False
    tilt_compensation: bool = False
    max_tilt_deg: float | None = Field(default=None, gt=0, lt=90)
    max_acceleration: float | None = Field(default=None, gt=0, description="[m/s^2] horizontal")

    @model_validator(mode="after")
    def _gains_or_design(self) -> PDCascadeSpec:
        if self.design is None and (self.position is None or self.attitude is None):
            raise ValueError("give position and attitude gains, or design (loop targets)")
        if self.design is not None and (self.position is not None or self.attitude is not None):
            raise ValueError("design places the position and attitude gains: give design or the gains, not both")
        sampled = self.design is not None or self.gyro_cutoff_hz is not None or self.position_hz is not None
        if self.attitude is not None and any(d > 0 for d in self.attitude.rate_d):
            if self.attitude.mode != "split":
                raise ValueError("attitude.rate_d is the split mode's rate D")
            sampled = True
        if sampled and self.rate_hz is None:
            raise ValueError("rate_hz is needed: the rate D, the gyro filter and a design are sampled")
        if self.gyro_cutoff_hz is not None and self.rate_hz is not None and self.gyro_cutoff_hz >= self.rate_hz / 2:
            raise ValueError(f"gyro_cutoff_hz must be below rate_hz / 2 = {self.rate_hz / 2:g} Hz")
        if self.position_hz is not None and self.rate_hz is not None:
            ratio = self.rate_hz / self.position_hz
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"position_hz must divide rate_hz ({self.rate_hz:g} Hz) a whole number of times, got "
                    f"{self.position_hz:g} Hz"
                )
        return self


class MPCSoft(StrictModel):
    """Soft state constraints: slack penalised by ``weight * (s^2 + s)`` per constrained group."""

    weight: float = Field(gt=0)


class TerminalP(StrictModel):
    """An explicit terminal weight P (12 x 12, symmetric PSD)."""

    P: Matrix


class MPCSpec(LagOption):
    """Linear MPC on OSQP (condensed QP, warm-started); ``design_model: lag_augmented`` predicts with the
    motors and the commands in flight in the model and takes the motor state from the LQR's observer
    (:class:`LagOption`, :mod:`quadctl.controllers.mpc_lag`)."""

    @field_validator("horizon")
    @classmethod
    def _horizon_bounded(cls, n: int) -> int:
        if n > MAX_HORIZON:
            raise ValueError(
                f"must be <= {MAX_HORIZON}: each controller sample solves a dense QP of 4 x horizon inputs, "
                f"whose solve time grows faster than the horizon (benchmarks/bench_mpc.py), got {n}"
            )
        return n

    type: Literal["mpc"]
    rate_hz: float = Field(gt=0)
    horizon: int = Field(ge=1, description="[samples], at most 100")
    terminal: Literal["dare", "none"] | TerminalP = "dare"
    max_tilt_deg: float | None = Field(default=None, gt=0, lt=90)
    max_velocity: float | None = Field(default=None, gt=0, description="[m/s] per axis")
    max_body_rate: float | None = Field(default=None, gt=0, description="[rad/s] per axis")
    thrust_limits: tuple[float, float] | None = Field(default=None, description="[N] per rotor, inside the vehicle's")
    soft: MPCSoft | None = None
    eps_abs: float = Field(default=1e-4, gt=0)
    eps_rel: float = Field(default=1e-4, gt=0)
    max_iter: int = Field(default=4000, ge=1)
    # OSQP checks convergence every 25 iterations by default; near-converged warm starts need ~5.
    check_termination: int = Field(default=5, ge=1)
    time_limit_s: float | None = Field(default=None, gt=0, description="per-solve OSQP time limit [s]")
    # Polishing turns the ADMM iterate into the exact solution of the active set it found: with active
    # constraints at eps 1e-4 it takes the first move's error from ~8 % to < 0.5 % (benchmarks/bench_mpc.py).
    # The polished active set is also what the next step tries first (carried one sample on): off, every
    # constrained step is OSQP's answer as it stands.
    polishing: bool = True


class PX4Spec(StrictModel):
    """``controller: {type: px4, params: FILE | {NAME: VALUE}}``; ``rate_hz`` runs every loop at one rate."""

    type: Literal["px4"]
    params: str | dict[str, float | int | str] = Field(description="a PX4 parameter file or a NAME: VALUE mapping")
    rate_hz: float | None = Field(default=None, gt=0, description="one rate for every loop [Hz]; omit for PX4's")
    input: Literal["thrusts"] = "thrusts"

    @field_validator("params", mode="before")
    @classmethod
    def _no_booleans(cls, value: Any) -> Any:
        return _no_booleans(value)


def _no_booleans(value: Any) -> Any:
    # The schema's number types would take ``true`` as 1 (a gain of 1.0): a boolean is not a gain.
    if isinstance(value, dict):
        for name, v in value.items():
            if isinstance(v, bool):
                raise ValueError(f"{name}: must be a number, not a boolean (got {v})")
    return value


class CrazyflieSpec(StrictModel):
    """``controller: {type: crazyflie, params: {group.name: value}}``: the Crazyflie firmware's PID cascade.

    ``params`` takes the firmware's names (``pid_rate.roll_kp``, ``velCtlPid.vzKi``, ...); each one left out
    is the firmware's stock value. ``motor_command`` is what a motor command means: a thrust fraction with
    battery compensation (the firmware's default since 2025) or the PWM duty (older firmware, or
    compensation off); ``thrust_max_n`` is the build's ``THRUST_MAX`` (0.12 N for the 2.1 and 2.1+
    propellers, 0.18 N for the thrust upgrade kit).
    """

    type: Literal["crazyflie"]
    params: dict[str, float | int | str] = Field(default_factory=dict, description="firmware name: value")
    motor_command: Literal["thrust_fraction", "pwm"] = "thrust_fraction"
    thrust_max_n: float = Field(default=0.12, gt=0.0, le=10.0, description="THRUST_MAX [N per motor], in (0, 10]")
    input: Literal["thrusts"] = "thrusts"

    @field_validator("params", mode="before")
    @classmethod
    def _flat_names(cls, value: Any) -> Any:
        # ``{pid_rate: {roll_kp: 250}}`` (or --set controller.params.pid_rate.roll_kp=250 on a study without
        # it) is the same parameter as ``pid_rate.roll_kp: 250``; the nested form, set last, wins.
        if isinstance(value, dict):
            flat = {k: v for k, v in value.items() if not isinstance(v, dict)}
            for group, names in value.items():
                if isinstance(names, dict):
                    flat.update({f"{group}.{n}": v for n, v in names.items()})
            value = flat
        return _no_booleans(value)


class StaticSpec(StrictModel):
    """``controller: {type: static, gain_file: FILE}``: a frozen design (``quadctl export --to yaml|json``),
    flown and analysed as written; its rate is the file's."""

    type: Literal["static"]
    gain_file: str = Field(description="a file written by quadctl export --to yaml or --to json")


ControllerSpec = Annotated[
    LQRSpec | LQISpec | PDCascadeSpec | MPCSpec | PX4Spec | CrazyflieSpec | StaticSpec, Field(discriminator="type")
]


def _square(path: str, value: list[float] | Matrix, n: int, *, psd: bool, pd: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        if arr.shape != (n,):
            raise ConfigError(path, f"needs {n} diagonal entries (or an {n} x {n} matrix), got {arr.shape[0]}")
        if np.any(arr < 0) or (pd and np.any(arr <= 0)):
            bad = int(np.argmax(arr <= 0 if pd else arr < 0))
            raise ConfigError(f"{path}[{bad}]", "must be > 0" if pd else "must be >= 0", float(arr[bad]))
        return np.diag(arr)
    if arr.shape != (n, n):
        raise ConfigError(path, f"must be {n} numbers or an {n} x {n} matrix", list(arr.shape))
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-14):
        raise ConfigError(path, "matrix must be symmetric")
    ev = np.linalg.eigvalsh(arr)
    tol = 1e-12 * max(1.0, float(np.abs(ev).max()))
    if pd and ev[0] <= tol:
        raise ConfigError(path, f"must be positive definite (smallest eigenvalue {ev[0]:.3g})")
    if psd and ev[0] < -tol:
        raise ConfigError(path, f"must be positive semidefinite (smallest eigenvalue {ev[0]:.3g})")
    return 0.5 * (arr + arr.T)


def integral_weights(spec: LQISpec, path: str = "controller") -> np.ndarray:
    """The LQI's weights on the x, y, z and yaw error integrals (4,): ``Qi``, or Bryson's ``1 /
    max_integral^2``."""
    if spec.bryson is not None:
        mi = np.asarray(spec.bryson.max_integral, dtype=float)
        if mi.shape != (4,):
            raise ConfigError(f"{path}.bryson.max_integral", "needs 4 numbers (x, y, z, yaw)", len(mi))
        return 1.0 / mi**2
    return np.asarray(spec.Qi, dtype=float)


def state_weight(spec: WeightsBase, path: str = "controller") -> np.ndarray:
    """Q (12 x 12) of a weights section."""
    if spec.bryson is not None:
        ms = spec.bryson.max_state
        q = np.zeros(12)
        for group, sl in GROUPS.items():
            val = getattr(ms, group, None)
            deg = getattr(ms, group + "_deg", None) if group in ("attitude", "body_rates") else None
            if deg is not None:
                val = tuple(math.radians(d) for d in deg)
            if val is not None:
                q[sl] = 1.0 / np.square(val)
        return np.diag(q)
    if isinstance(spec.Q, StateGroups):
        return np.diag(spec.Q.vector())
    return _square(f"{path}.Q", spec.Q, 12, psd=True, pd=False)  # type: ignore[arg-type]


def input_weight(spec: WeightsBase, m: int, path: str = "controller") -> np.ndarray:
    """R (m x m) of a weights section; m = 4 (wrench) or the rotor count (thrusts)."""
    if spec.bryson is not None:
        mi = np.asarray(spec.bryson.max_input, dtype=float)
        if mi.shape != (m,):
            raise ConfigError(f"{path}.bryson.max_input", f"needs {m} numbers for input '{spec.input}'", len(mi))
        return np.diag(1.0 / mi**2)
    return _square(f"{path}.R", spec.R, m, psd=True, pd=True)  # type: ignore[arg-type]


def cross_weight(spec: WeightsBase, m: int, path: str = "controller") -> np.ndarray | None:
    """N (12 x m) or None."""
    if spec.N is None:
        return None
    N = np.asarray(spec.N, dtype=float)
    if N.shape != (12, m):
        raise ConfigError(f"{path}.N", f"must be a 12 x {m} matrix", list(N.shape))
    return N
