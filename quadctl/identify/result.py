"""What an identification gives: its estimates with their intervals, the windows and rotor geometry it
used, and what the fit saw (for plots); :mod:`quadctl.identify.fit` computes them."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadctl.errors import ConfigError

if TYPE_CHECKING:
    from quadctl.vehicle import Vehicle

__all__ = ["CRAZYFLIE_GEOMETRY", "Diagnostics", "Estimate", "Geometry", "Identification", "Window"]


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Rotor positions (n, 2) [m] in the log's body frame (x forward, y left, z up) and yaw signs (n,)
    (+1: the rotor's drag moment on the body is along +z)."""

    positions: tuple[tuple[float, float], ...]
    yaw_signs: tuple[float, ...]

    @staticmethod
    def of_vehicle(vehicle: Vehicle) -> Geometry:
        """The rotor layout of a vehicle (its body frame is the logs': x forward, y left, z up)."""
        return Geometry(
            tuple((float(p[0]), float(p[1])) for p in vehicle.rotor_positions),
            tuple(float(s) for s in vehicle.yaw_signs),
        )

    def torque_maps(self) -> np.ndarray:
        """(3, n): body torque [roll, pitch, yaw-per-kappa] from the rotor thrusts."""
        P = np.asarray(self.positions, dtype=float)
        return np.vstack([P[:, 1], -P[:, 0], np.asarray(self.yaw_signs, dtype=float)])


#: The Crazyflie 2.1 of the published logs (its README): m1 (+, -), m2 (-, -), m3 (-, +), m4 (+, +) at
#: 0.028 m; drag moment signs m1 -, m2 +, m3 -, m4 +.
CRAZYFLIE_GEOMETRY = Geometry(
    ((0.028, -0.028), (-0.028, -0.028), (-0.028, 0.028), (0.028, 0.028)), (-1.0, 1.0, -1.0, 1.0)
)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A point estimate and its 95 % interval."""

    value: float
    ci95: tuple[float, float]


@dataclasses.dataclass(frozen=True)
class Window:
    """A stretch of one log used for the fit [s]."""

    log: str
    start: float
    end: float

    @staticmethod
    def parse(text: str, option: str = "--window") -> Window:
        """``LOG:START:END`` [s] (the log's path may itself hold colons).

        Raises
        ------
        ConfigError
            Naming ``option`` when START and END are not numbers with ``0 <= START < END``.
        """
        log, _, end = text.rpartition(":")
        log, _, start = log.rpartition(":")
        try:
            a, b = float(start), float(end)
        except ValueError:
            raise ConfigError(option, "expected LOG:START:END with START and END in seconds", text) from None
        if not (math.isfinite(a) and math.isfinite(b) and b > a >= 0):
            raise ConfigError(option, "needs 0 <= START < END [s]", text)
        return Window(str(Path(log)), a, b)


@dataclasses.dataclass(frozen=True, eq=False)
class Diagnostics:
    """What the fit saw, for plots (decimated to at most ``_PLOT_POINTS`` samples per series).

    Attributes
    ----------
    lag_grid, lag_sse : ndarray, shape (g,)
        Motor time constants tried [s] and the thrust fit's squared error at each [N^2].
    thrust_measured, thrust_fitted : ndarray, shape (k,)
        Vertical force m a_z and the fitted rotor thrust sum [N], fit data.
    torque, angular_acceleration : tuple of 3 ndarray
        Per axis (roll, pitch, yaw): modelled torque [N m, yaw per kappa] and angular acceleration
        [rad/s^2] on the excited fit data.
    replay_t, replay_logged, replay_model : ndarray, shapes (r,), (r, 3), (r, 3)
        One held-out stretch: time from its start [s], logged rates and the model's open-loop replay
        [rad/s] (empty when nothing was held out).
    """

    lag_grid: np.ndarray
    lag_sse: np.ndarray
    thrust_measured: np.ndarray
    thrust_fitted: np.ndarray
    torque: tuple[np.ndarray, np.ndarray, np.ndarray]
    angular_acceleration: tuple[np.ndarray, np.ndarray, np.ndarray]
    replay_t: np.ndarray
    replay_logged: np.ndarray
    replay_model: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`~quadctl.identify.fit.identify` found (that module's docstring gives the method).

    Attributes
    ----------
    mass : float
        [kg], given.
    motor_time_constant : Estimate
        [s], first-order lag on the normalised command.
    thrust_curve : tuple of Estimate
        ``c0`` [N], ``c1`` [N], ``c2`` [N] of ``F(c) = c0 + c1 c + c2 c^2`` per motor.
    inertia : tuple of Estimate
        Ixx, Iyy, Izz [kg m^2] (Izz given or from the stated ratio: ``izz_source``).
    izz_source : str
    yaw_moment_per_thrust : Estimate or None
        kappa [m]; None when no flight excites yaw.
    hover_command : Estimate
        Measured normalised command in level hover.
    validation : dict
        NRMSE on held-out data (see :mod:`quadctl.identify.fit`).
    windows : tuple of Window
    warnings : tuple of str
    geometry : Geometry
    motor_scale : tuple of Estimate
        Each motor's thrust relative to the common curve, ``F_i(c) = s_i F(c)`` (see
        how the fit scales each motor in ``quadctl.identify.fit``).
    rotor_reaction : Estimate or None
        ``J_r dw/dc`` [N m s]: each rotor's inertia times its speed per unit command, from the yaw torque
        ``s_i J_r w_i'`` of the rotors speeding up (None without a yaw fit).
    diagnostics : Diagnostics or None
        What the fit saw, for ``quadctl identify --plots``.
    replicates : dict of str to ndarray
        Each parameter's bootstrap replicates (R,), replicate ``r`` of every parameter from the same draw
        where they share one (the lag and the curve; the inertias and the yaw ratio pair replicate ``r`` of
        the curve with their own draw of the flights that excite their axis).
    """

    mass: float
    motor_time_constant: Estimate
    thrust_curve: tuple[Estimate, Estimate, Estimate]
    inertia: tuple[Estimate, Estimate, Estimate]
    izz_source: str
    yaw_moment_per_thrust: Estimate | None
    hover_command: Estimate
    validation: dict[str, Any]
    windows: tuple[Window, ...]
    warnings: tuple[str, ...]
    geometry: Geometry
    logs: tuple[str, ...]
    motor_scale: tuple[Estimate, ...] = ()
    rotor_reaction: Estimate | None = None
    diagnostics: Diagnostics | None = None
    replicates: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def thrust(self, c: np.ndarray | float) -> np.ndarray:
        """Per-motor thrust [N] at normalised command ``c``."""
        c0, c1, c2 = (e.value for e in self.thrust_curve)
        return np.asarray(c0 + c1 * np.asarray(c) + c2 * np.asarray(c) ** 2)

    def to_dict(self) -> dict[str, Any]:
        """The JSON contract of ``quadctl identify --format json``."""

        def ci(e: Estimate | None) -> list[float] | None:
            return None if e is None else [e.ci95[0], e.ci95[1]]

        return {
            "mass": self.mass,
            "motor_time_constant": self.motor_time_constant.value,
            "motor_time_constant_ci95": ci(self.motor_time_constant),
            "thrust_curve": {
                "coefficients": [e.value for e in self.thrust_curve],
                "coefficients_ci95": [ci(e) for e in self.thrust_curve],
                "input": "normalised command",
                "unit": "N per motor",
            },
            "inertia": [e.value for e in self.inertia],
            "inertia_ci95": [ci(e) for e in self.inertia],
            "izz_source": self.izz_source,
            "yaw_moment_per_thrust": None if self.yaw_moment_per_thrust is None else self.yaw_moment_per_thrust.value,
            "yaw_moment_per_thrust_ci95": ci(self.yaw_moment_per_thrust),
            "rotor_reaction": None if self.rotor_reaction is None else self.rotor_reaction.value,
            "rotor_reaction_ci95": ci(self.rotor_reaction),
            "rotor_reaction_unit": "N m s (rotor inertia x rotor speed per unit command)",
            "hover_command": self.hover_command.value,
            "hover_command_ci95": ci(self.hover_command),
            "thrust_curves_per_motor": {
                "model": "F_i(c) = scale_i x the common thrust_curve",
                "scale": [e.value for e in self.motor_scale],
                "scale_ci95": [ci(e) for e in self.motor_scale],
                "coefficients": [[e.value * c.value for c in self.thrust_curve] for e in self.motor_scale],
            },
            "validation": self.validation,
            "windows": [dataclasses.asdict(w) for w in self.windows],
            "warnings": list(self.warnings),
            "logs": list(self.logs),
        }
