"""Vehicle parameters: a validated YAML schema and the immutable :class:`Vehicle` record.

Conventions (DESIGN.md): body frame b3 along the total thrust, rotor *i* at
``r_i`` (body frame, m) with yaw sign ``s_i`` (+1: its drag moment on the body
is ``+k_moment w_i^2`` about b3). The mixer maps rotor thrusts to the wrench
``[u1, Mx, My, Mz] = M @ F`` with columns ``[1, r_iy, -r_ix, s_i * gamma]``,
``gamma = k_moment / k_thrust``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from quadctl.errors import ConfigError
from quadctl.validation import StrictModel, load_yaml, parse_yaml, validate

__all__ = [
    "VehicleSpec",
    "UncertaintySpec",
    "UNCERTAIN_PARAMETERS",
    "Vehicle",
    "load_vehicle",
    "build_vehicle",
    "vehicle_from_spec",
    "preset_names",
    "mixer_matrix",
]


class RotorSpeedSpec(StrictModel):
    """Rotor speed limits [rad/s]."""

    min: float = Field(ge=0.0, description="minimum rotor speed [rad/s]")
    max: float = Field(gt=0.0, le=1e5, description="maximum rotor speed [rad/s], at most 1e5")

    @model_validator(mode="after")
    def _ordered(self) -> RotorSpeedSpec:
        if self.max <= self.min:
            raise ValueError(f"max must be > min = {self.min} rad/s, got max = {self.max}")
        return self


class RotorsSpec(StrictModel):
    """Rotor geometry: ``plus`` and ``x`` from ``arm_length``; ``custom`` from positions and signs."""

    layout: Literal["plus", "x", "custom"]
    arm_length: float | None = Field(default=None, gt=0.0, le=100.0, description="[m], plus and x layouts, at most 100")
    positions: list[tuple[float, float, float]] | None = Field(
        default=None, description="[m] body-frame rotor positions, custom layout"
    )
    yaw_signs: list[Literal[-1, 1]] | None = Field(default=None, description="+1 or -1 per rotor, custom layout")

    @model_validator(mode="after")
    def _consistent(self) -> RotorsSpec:
        if self.layout in ("plus", "x"):
            if self.arm_length is None:
                raise ValueError(f"arm_length is required for layout '{self.layout}'")
            if self.positions is not None or self.yaw_signs is not None:
                raise ValueError(f"positions/yaw_signs are only allowed with layout 'custom', not '{self.layout}'")
        else:
            if self.positions is None or self.yaw_signs is None:
                raise ValueError("layout 'custom' needs both positions and yaw_signs")
            if self.arm_length is not None:
                raise ValueError("arm_length is not used with layout 'custom'; give positions")
            if len(self.positions) < 4:
                raise ValueError(f"custom layout needs at least 4 rotors, got {len(self.positions)}")
            if len(self.positions) != len(self.yaw_signs):
                raise ValueError(f"positions has {len(self.positions)} rotors but yaw_signs has {len(self.yaw_signs)}")
        return self


#: The identified parameters a vehicle's ``uncertainty`` block may bound, in the order of their replicates.
UNCERTAIN_PARAMETERS = ("motor_time_constant", "inertia_xx", "inertia_yy", "inertia_zz", "yaw_moment_per_thrust")


class UncertaintySpec(StrictModel):
    """What identification did not pin down: each identified parameter's interval and the bootstrap's joint
    replicates (the ``uncertainty`` block ``quadctl identify -o`` writes; a study's ``uncertainty`` reads it).

    Attributes
    ----------
    source : str, optional
    confidence : float
        Of the intervals, in (0, 1).
    intervals : dict
        ``[low, high]`` per parameter of :data:`UNCERTAIN_PARAMETERS` (each optional): the motor time constant
        [s], the principal inertias [kg m^2], the yaw moment per thrust (k_moment / k_thrust) [m].
    replicates : dict, optional
        The same parameters' bootstrap replicates, equal in number (replicate ``r`` of each from one draw
        of the flights): what the fit knows about their correlation.
    """

    source: str | None = None
    confidence: float = Field(default=0.95, gt=0.0, lt=1.0)
    intervals: dict[Literal[UNCERTAIN_PARAMETERS], tuple[float, float]]  # type: ignore[valid-type]
    replicates: dict[Literal[UNCERTAIN_PARAMETERS], list[float]] | None = None  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _consistent(self) -> UncertaintySpec:
        if not self.intervals:
            raise ValueError(f"intervals: give at least one of {', '.join(UNCERTAIN_PARAMETERS)}")
        for name, (lo, hi) in self.intervals.items():
            if not (0 < lo <= hi):
                raise ValueError(f"intervals.{name}: must be [low, high] with 0 < low <= high, got [{lo}, {hi}]")
        if self.replicates:
            sizes = {len(v) for v in self.replicates.values()}
            if len(sizes) != 1 or min(sizes) < 2:
                raise ValueError("replicates: each parameter needs the same number (>= 2) of replicates")
            missing = set(self.intervals) - set(self.replicates)
            if missing:
                raise ValueError(f"replicates: none for {', '.join(sorted(missing))}")
            for name, v in self.replicates.items():
                if not all(math.isfinite(x) and x > 0 for x in v):
                    raise ValueError(f"replicates.{name}: every replicate must be finite and > 0")
        return self


class VehicleSpec(StrictModel):
    """The YAML schema of a vehicle (SI units)."""

    name: str = Field(min_length=1)
    source: str | None = Field(default=None, description="where the numbers come from")
    # The ranges span every rotorcraft from a 1 g micro to a 1 t cargo lifter; beyond them the hover
    # linearisation's entries overflow in products (1e300 kg) or underflow to zero (1e-300 kg m^2).
    mass: float = Field(gt=0.0, le=1e4, description="[kg], in [1e-4, 1e4]")
    inertia: list[float] | list[list[float]] = Field(
        description="[kg m^2] principal values [Ixx, Iyy, Izz] or a full symmetric 3x3 tensor"
    )
    gravity: float = Field(default=9.81, gt=0.0, description="[m/s^2]")
    k_thrust: float = Field(gt=0.0, le=1.0, description="[N/(rad/s)^2], F_i = k_thrust w_i^2, in (0, 1]")
    k_moment: float = Field(ge=0.0, le=1.0, description="[N m/(rad/s)^2], M_i = k_moment w_i^2, in [0, 1]")
    rotor_speed: RotorSpeedSpec
    motor_time_constant: float = Field(default=0.0, ge=0.0, le=10.0, description="[s], 0 = ideal motors")
    rotors: RotorsSpec
    thrust_curve: list[float] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="[N] thrust per motor F(c) = c0 + c1 c + c2 c^2 of the normalised motor command c in [0, 1] "
        "(PWM duty), as identified; read by laws that command motors in firmware units (controller type crazyflie)",
    )
    uncertainty: UncertaintySpec | None = Field(
        default=None, description="what identification did not pin down (quadctl identify -o writes it)"
    )

    @field_validator("mass")
    @classmethod
    def _mass_range(cls, v: float) -> float:
        if v < 1e-4:
            raise ValueError(f"must be >= 1e-4 kg (0.1 g), got {v}")
        return v

    def identified_values(self) -> dict[str, float]:
        """The nominal value of each parameter an ``uncertainty`` block may bound (:data:`UNCERTAIN_PARAMETERS`)."""
        arr = np.asarray(self.inertia, dtype=float)
        diag = arr if arr.shape == (3,) else np.diag(arr)
        values = (self.motor_time_constant, *map(float, diag), self.k_moment / self.k_thrust)
        return dict(zip(UNCERTAIN_PARAMETERS, values, strict=True))

    @field_validator("inertia")
    @classmethod
    def _inertia_pd(cls, v: list[float] | list[list[float]]) -> list[float] | list[list[float]]:
        if isinstance(v, list) and v and isinstance(v[0], list) and any(len(row) != 3 for row in v):
            raise ValueError("must be 3 principal values or a 3x3 matrix (three rows of three numbers)")
        arr = np.asarray(v, dtype=float)
        if arr.shape == (3,):
            if np.any(arr <= 0):
                raise ValueError(f"principal moments must all be > 0, got {arr.tolist()}")
            if np.any(arr < 1e-10) or np.any(arr > 1e5):
                raise ValueError(f"principal moments must lie in [1e-10, 1e5] kg m^2, got {arr.tolist()}")
            return v
        if arr.shape != (3, 3):
            raise ValueError(f"must be 3 principal values or a 3x3 matrix, got shape {arr.shape}")
        if np.any(np.abs(arr - arr.T) > 1e-9 * np.abs(arr.T)):  # np.allclose(rtol=1e-9, atol=0), finite values
            raise ValueError("3x3 inertia tensor must be symmetric")
        eig = np.linalg.eigvalsh(arr)
        if eig[0] <= 0:
            raise ValueError(f"inertia tensor must be positive definite, eigenvalues {np.round(eig, 12).tolist()}")
        if eig[0] < 1e-10 or eig[-1] > 1e5:
            raise ValueError(f"inertia tensor's principal moments must lie in [1e-10, 1e5] kg m^2, got {eig.tolist()}")
        return v


def mixer_matrix(positions: np.ndarray, yaw_signs: np.ndarray, gamma: float) -> np.ndarray:
    """Mixer mapping rotor thrusts to the body wrench.

    Parameters
    ----------
    positions : ndarray, shape (n, 3)
        Rotor positions in the body frame [m].
    yaw_signs : ndarray, shape (n,)
        +1 / -1 per rotor.
    gamma : float
        k_moment / k_thrust [m].

    Returns
    -------
    ndarray, shape (4, n)
        ``[u1, Mx, My, Mz] = M @ F`` (from ``r_i x (F_i b3) + s_i gamma F_i b3``).
    """
    pos = np.asarray(positions, dtype=float)
    return np.vstack([np.ones(len(pos)), pos[:, 1], -pos[:, 0], gamma * np.asarray(yaw_signs, dtype=float)])


def _pinv(u: np.ndarray, sv: np.ndarray, vt: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse from a thin SVD ``A = u diag(sv) vt``, cut off as numpy's ``pinv``
    (singular values below 1e-15 of the largest count as zero), so the two agree bit for bit."""
    large = sv > 1e-15 * sv.max()
    inv = np.zeros_like(sv)
    np.divide(1.0, sv, out=inv, where=large)
    return vt.T @ (inv[:, None] * u.T)


def _layout_geometry(rotors: RotorsSpec) -> tuple[np.ndarray, np.ndarray]:
    if rotors.layout == "custom":
        return np.asarray(rotors.positions, dtype=float), np.asarray(rotors.yaw_signs, dtype=float)
    L = float(rotors.arm_length)  # type: ignore[arg-type]
    offset = 0.0 if rotors.layout == "plus" else math.pi / 4
    # Rotor 1 on +x (plus) or at +45 deg (x), then counter-clockwise seen from above.
    ang = offset + np.arange(4) * math.pi / 2
    pos = np.column_stack([L * np.cos(ang), L * np.sin(ang), np.zeros(4)])
    pos[np.abs(pos) < 1e-15] = 0.0
    return pos, np.array([1.0, -1.0, 1.0, -1.0])


@dataclasses.dataclass(frozen=True, eq=False)
class Vehicle:
    """Immutable, validated vehicle with its derived quantities.

    Attributes
    ----------
    spec : VehicleSpec
        The validated configuration it was built from.
    mass : float
        [kg].
    inertia : ndarray, shape (3, 3)
        [kg m^2], symmetric positive definite.
    inertia_inv : ndarray, shape (3, 3)
        [1/(kg m^2)].
    gravity : float
        [m/s^2].
    rotor_positions : ndarray, shape (n, 3)
        [m], body frame.
    yaw_signs : ndarray, shape (n,)
    mixer : ndarray, shape (4, n)
        ``wrench = mixer @ thrusts``.
    mixer_inv : ndarray, shape (n, 4)
        Inverse (n = 4) or Moore-Penrose pseudo-inverse (n > 4).
    thrust_min, thrust_max : ndarray, shape (n,)
        [N], from the rotor speed limits.
    hover_thrusts : ndarray, shape (n,)
        [N], solving ``mixer @ F = [m g, 0, 0, 0]`` (minimum norm).
    hover_speeds : ndarray, shape (n,)
        [rad/s].
    """

    spec: VehicleSpec
    name: str
    mass: float
    inertia: np.ndarray
    inertia_inv: np.ndarray
    gravity: float
    k_thrust: float
    k_moment: float
    rotor_speed_min: float
    rotor_speed_max: float
    motor_time_constant: float
    rotor_positions: np.ndarray
    yaw_signs: np.ndarray
    mixer: np.ndarray
    mixer_inv: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    hover_thrusts: np.ndarray
    hover_speeds: np.ndarray

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.yaw_signs)

    @property
    def gamma(self) -> float:
        """Drag-to-thrust ratio k_moment / k_thrust [m]."""
        return self.k_moment / self.k_thrust

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * self.gravity

    @property
    def thrust_to_weight(self) -> float:
        """Total maximum thrust over weight [-]."""
        return float(self.thrust_max.sum() / self.weight)

    @property
    def arm_length(self) -> float:
        """Largest horizontal rotor distance from the centre of mass [m]."""
        return float(np.max(np.hypot(self.rotor_positions[:, 0], self.rotor_positions[:, 1])))

    @property
    def command_curve(self) -> np.ndarray:
        """Thrust per motor ``F(c) = c0 + c1 c + c2 c^2`` [N] of the normalised motor command ``c`` in [0, 1],
        shape (3,): the identified curve (``thrust_curve``), or, without one, an ESC linear in rotor speed
        from ``rotor_speed.min`` to ``.max`` (``F = k_thrust (w_min + c (w_max - w_min))^2``)."""
        if self.spec.thrust_curve is not None:
            return np.asarray(self.spec.thrust_curve, dtype=float)
        w0, span = self.rotor_speed_min, self.rotor_speed_max - self.rotor_speed_min
        return self.k_thrust * np.array([w0 * w0, 2 * w0 * span, span * span])

    def thrust_from_speed(self, speed: np.ndarray) -> np.ndarray:
        """F = k_thrust w^2 [N] from rotor speed w [rad/s] (any shape)."""
        return self.k_thrust * np.square(speed)

    def speed_from_thrust(self, thrust: np.ndarray) -> np.ndarray:
        """w = sqrt(F / k_thrust) [rad/s]; negative thrusts map to 0."""
        return np.sqrt(np.maximum(thrust, 0.0) / self.k_thrust)

    def to_dict(self) -> dict[str, Any]:
        """The vehicle's configuration as plain data (round-trips through :func:`load_vehicle`)."""
        return self.spec.model_dump(mode="json", exclude_none=True)

    def perturbed(
        self,
        *,
        mass_scale: float = 1.0,
        inertia_scale: float | tuple[float, float, float] = 1.0,
        k_thrust_scale: float = 1.0,
        k_moment_scale: float = 1.0,
        motor_time_constant: float | None = None,
    ) -> Vehicle:
        """A copy with scaled parameters, for model-mismatch studies.

        Parameters
        ----------
        mass_scale, k_thrust_scale, k_moment_scale : float
            Multipliers (> 0).
        inertia_scale : float or (3,) floats
            Multiplier of the whole tensor, or per body axis (``S I S`` with
            ``S = diag(sqrt(s))``, which keeps the tensor positive definite).
        motor_time_constant : float, optional
            Replacement motor time constant [s].
        """
        s = np.broadcast_to(np.asarray(inertia_scale, dtype=float), (3,))
        for name, value in (("mass_scale", mass_scale), ("k_thrust_scale", k_thrust_scale),
                            ("k_moment_scale", k_moment_scale), *(("inertia_scale", float(v)) for v in s)):  # fmt: skip
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"mismatch.{name}", "must be > 0 and finite", value)
        if motor_time_constant is not None and not 0 <= motor_time_constant <= 10:
            raise ConfigError("mismatch.motor_time_constant", "must be in [0, 10] s", motor_time_constant)
        # Positive scales keep every field of the validated spec valid (S I S with S = diag(sqrt(s)) is
        # congruent to I, so positive definite): the copy is not validated again, only its physics
        # (hover within the rotor limits) by vehicle_from_spec.
        update: dict[str, Any] = {
            "name": f"{self.name} (perturbed)",
            "mass": self.mass * mass_scale,
            "inertia": (self.inertia * np.sqrt(np.outer(s, s))).tolist(),
            "k_thrust": self.k_thrust * k_thrust_scale,
            "k_moment": self.k_moment * k_moment_scale,
            "thrust_curve": None
            if self.spec.thrust_curve is None
            else [c * k_thrust_scale for c in self.spec.thrust_curve],
            # What identification did not pin down is about the nominal vehicle, not this one.
            "uncertainty": None,
        }
        if motor_time_constant is not None:
            update["motor_time_constant"] = float(motor_time_constant)
        return vehicle_from_spec(self.spec.model_copy(update=update), path="mismatch", like=self)


def _check_curve(spec: VehicleSpec, where: str) -> None:
    """The identified curve and the rotor's speed range describe one motor: F(0), F(1) are its thrust limits."""
    if spec.thrust_curve is None:
        return
    c0, c1, c2 = spec.thrust_curve
    if c1 < 0 or c1 + 2 * c2 <= 0:
        raise ConfigError(where, "must rise over the command range [0, 1]", spec.thrust_curve)
    lo, hi = spec.k_thrust * spec.rotor_speed.min**2, spec.k_thrust * spec.rotor_speed.max**2
    for at, f, want in ((0, max(c0, 0.0), lo), (1, c0 + c1 + c2, hi)):
        if abs(f - want) > 1e-6 * hi:
            raise ConfigError(
                where,
                f"F({at}) = {f:.6g} N, but k_thrust and rotor_speed give {want:.6g} N there: the curve must span "
                "the rotor's thrust range (change both, or drop thrust_curve)",
                spec.thrust_curve,
            )


def build_vehicle(data: Mapping[str, Any], *, path: str = "vehicle") -> Vehicle:
    """Validate a vehicle mapping and derive mixer, limits and hover point.

    Raises
    ------
    ConfigError
        For every invalid or physically impossible value, naming the field.
    """
    prefix: tuple[str | int, ...] = tuple(path.split(".")) if path else ()
    spec = validate(VehicleSpec, dict(data) if isinstance(data, Mapping) else data, prefix=prefix)
    return vehicle_from_spec(spec, path=path)


def vehicle_from_spec(spec: VehicleSpec, *, path: str = "vehicle", like: Vehicle | None = None) -> Vehicle:
    """The :class:`Vehicle` of an already validated spec: mixer, limits, hover point and their checks.

    ``like``: a vehicle this one is a variant of (a perturbed copy); when both have the same rotors and
    drag-to-thrust ratio, its mixer and pseudo-inverse are this one's too and are not computed again.

    Raises
    ------
    ConfigError
        For a physically impossible vehicle (singular mixer, cannot hover), naming the field.
    """

    def where(field: str) -> str:
        return f"{path}.{field}" if path else field

    inertia = np.asarray(spec.inertia, dtype=float)
    if inertia.shape == (3,):
        inertia = np.diag(inertia)
    inertia = 0.5 * (inertia + inertia.T)
    gamma = spec.k_moment / spec.k_thrust
    if like is not None and like.gamma == gamma and like.spec.rotors == spec.rotors:
        # The same geometry and ratio make the same mixer, whose rank test ``like`` passed.
        pos, signs = like.rotor_positions.copy(), like.yaw_signs.copy()
        mixer, mixer_inv = like.mixer.copy(), like.mixer_inv.copy()
    else:
        pos, signs = _layout_geometry(spec.rotors)
        mixer = mixer_matrix(pos, signs, gamma)
        # One SVD serves the rank test and the pseudo-inverse (numpy's matrix_rank and pinv would take one each).
        u, sv, vt = np.linalg.svd(mixer, full_matrices=False)
        rank = int(np.count_nonzero(sv > 1e-9 * max(1.0, np.abs(mixer).max())))
        if rank < 4:
            raise ConfigError(
                where("rotors"),
                f"mixer is singular (rank {rank} < 4): these rotor positions/yaw signs cannot produce "
                "independent thrust, roll, pitch and yaw (a zero k_moment also makes yaw uncontrollable)",
            )
        mixer_inv = _pinv(u, sv, vt)
    hover = mixer_inv @ np.array([spec.mass * spec.gravity, 0.0, 0.0, 0.0])
    if (hover < 0).any():
        # Not a speed limit but the geometry: no rotor can pull downward.
        raise ConfigError(
            where("rotors.positions"),
            "the mixer cannot produce pure thrust with non-negative rotor thrusts (hover would need "
            f"{hover.min():.4g} N on rotor {int(np.argmin(hover)) + 1}): put the centre of mass inside the rotors' "
            "footprint and balance the yaw signs",
        )
    t_min = np.full(len(signs), spec.k_thrust * spec.rotor_speed.min**2)
    t_max = np.full(len(signs), spec.k_thrust * spec.rotor_speed.max**2)
    if (hover > t_max).any():
        raise ConfigError(
            where("rotor_speed.max"),
            f"too low to hover: hover needs {hover.max():.4g} N per rotor but the maximum thrust is "
            f"{t_max[0]:.4g} N (rotor speed >= {math.sqrt(hover.max() / spec.k_thrust):.4g} rad/s needed)",
            spec.rotor_speed.max,
        )
    if (hover < t_min).any():
        raise ConfigError(
            where("rotor_speed.min"),
            f"too high to hover: hover needs {hover.min():.4g} N per rotor but the minimum thrust is {t_min[0]:.4g} N",
            spec.rotor_speed.min,
        )
    _check_uncertainty(spec, where)
    _check_curve(spec, where("thrust_curve"))
    return Vehicle(
        spec=spec,
        name=spec.name,
        mass=spec.mass,
        inertia=inertia,
        inertia_inv=np.linalg.inv(inertia),
        gravity=spec.gravity,
        k_thrust=spec.k_thrust,
        k_moment=spec.k_moment,
        rotor_speed_min=spec.rotor_speed.min,
        rotor_speed_max=spec.rotor_speed.max,
        motor_time_constant=spec.motor_time_constant,
        rotor_positions=pos,
        yaw_signs=signs,
        mixer=mixer,
        mixer_inv=mixer_inv,
        thrust_min=t_min,
        thrust_max=t_max,
        hover_thrusts=hover,
        hover_speeds=np.sqrt(hover / spec.k_thrust),
    )


def _check_uncertainty(spec: VehicleSpec, where: Callable[[str], str]) -> None:
    """An ``uncertainty`` block bounds this vehicle: each interval holds the vehicle's own value (after the
    physics checks, which name the more basic fault of an edited vehicle first)."""
    if spec.uncertainty is None:
        return
    nominal = spec.identified_values()
    for name, (lo, hi) in spec.uncertainty.intervals.items():
        v = nominal[name]
        if not lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9):
            raise ConfigError(
                where(f"uncertainty.intervals.{name}"),
                f"[{lo:.6g}, {hi:.6g}] does not contain the vehicle's value {v:.6g}: an edited vehicle needs its own "
                "identification, or drop the block",
            )


def preset_names() -> list[str]:
    """Names of the vehicle presets shipped with the package."""
    files = resources.files("quadctl").joinpath("presets").iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".yaml"))


@functools.cache
def _preset_mapping(name: str) -> Any:
    """A preset's parsed file, once per process: presets are package data, and a tuner builds a vehicle per
    candidate. Parsing the Crazyflie's (its identified covariances, ~1100 nodes) each time made the
    200-evaluation global-search tune test 17.6 s where it takes 15.8 s now (run alone, 2026-12-21)."""
    text = resources.files("quadctl").joinpath("presets").joinpath(f"{name}.yaml").read_text(encoding="utf-8")
    return parse_yaml(text, f"preset {name}")


def vehicle_mapping(source: str, base_dir: Path | None = None, path: str = "vehicle") -> dict[str, Any]:
    """The raw mapping of a preset name or a vehicle YAML file (relative paths against ``base_dir``)."""
    if source in preset_names():
        data = copy.deepcopy(_preset_mapping(source))  # the caller may edit its copy
    else:
        p = Path(source)
        if base_dir is not None and not p.is_absolute():
            p = base_dir / p
        if not (p.suffix.lower() in (".yaml", ".yml") or p.exists()):
            raise ConfigError(path, f"unknown vehicle preset; presets: {', '.join(preset_names())}", source)
        data = load_yaml(p)
    if not isinstance(data, dict):
        raise ConfigError(path, "a vehicle file must hold a mapping of keys", type(data).__name__)
    return data


def load_vehicle(
    source: str | Path | Mapping[str, Any] | VehicleSpec | Vehicle,
    *,
    base_dir: Path | None = None,
    path: str = "vehicle",
) -> Vehicle:
    """Load a vehicle from a preset name, a YAML file path or a mapping.

    Parameters
    ----------
    source : str, Path, mapping or Vehicle
        A preset name (see :func:`preset_names`), a path to a YAML file, or the
        vehicle's keys directly.
    base_dir : Path, optional
        Folder that a relative file path is resolved against.
    path : str
        Field path used in error messages.

    Raises
    ------
    ConfigError
        Unknown preset, missing file, or any invalid value.
    """
    if isinstance(source, Vehicle):
        return source
    if isinstance(source, VehicleSpec):
        return vehicle_from_spec(source, path=path)
    if isinstance(source, Mapping):
        return build_vehicle(source, path=path)
    if isinstance(source, str) and source in preset_names():
        return build_vehicle(vehicle_mapping(source), path=path)
    if isinstance(source, str | Path):
        p = Path(source)
        if base_dir is not None and not p.is_absolute():
            p = base_dir / p
        if p.suffix.lower() in (".yaml", ".yml") or p.exists():
            data = load_yaml(p)
            if not isinstance(data, dict):
                raise ConfigError(str(p), "a vehicle file must hold a mapping of keys", type(data).__name__)
            return build_vehicle(data, path=path)
        import difflib

        close = difflib.get_close_matches(str(source), preset_names(), n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ConfigError(
            path,
            f"unknown vehicle preset; {hint}presets: {', '.join(preset_names())} (or give a .yaml path)",
            str(source),
        )
    raise ConfigError(path, "expected a preset name, a YAML path or a mapping", type(source).__name__)
