"""Newton-Euler quadrotor plant and the seeds' planar model.

Model (DESIGN.md, seeds):

* translation, world frame: ``m r_ddot = -m g a3 + R [0, 0, sum F_i] + f_ext``
* rotation, body frame: ``I w_dot + w x I w = M_C + tau_ext`` with
  ``M_C = sum r_i x F_i b3 + sum s_i k_M w_i^2 b3`` (the mixer rows 2-4).

Two state forms share these equations:

* the 12-state ``[x, y, z, phi, theta, psi, vx, vy, vz, p, q, r]`` with Z-X-Y
  angles (analysis; singular at ``phi = +-90 deg``), and
* the 13-state ``[x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]`` with a unit
  quaternion (what the simulator integrates; no singularity).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from typing import Literal, cast

import numpy as np

from quadctl.errors import ConfigError
from quadctl.rotations import (
    cross3,
    euler_rate_matrix_inv,
    euler_to_quat,
    euler_to_rotmat,
    quat_multiply,
    quat_to_euler,
    quat_to_rotmat,
)
from quadctl.states import STATE_NAMES, WRENCH_NAMES
from quadctl.vehicle import Vehicle

__all__ = [
    "STATE_NAMES",
    "WRENCH_NAMES",
    "InputKind",
    "input_kind",
    "PLANAR_STATE_NAMES",
    "PLANAR_INPUT_NAMES",
    "Equilibrium",
    "Quadrotor",
    "PlanarQuadrotor",
    "state_to_quat_state",
    "quat_state_to_state",
]

#: Input channels: rotor thrusts F_i [N] or the body wrench [u1 N, Mx, My, Mz N m].
InputKind = Literal["thrusts", "wrench"]
PLANAR_STATE_NAMES: tuple[str, ...] = ("y", "z", "phi", "vy", "vz", "phi_dot")
PLANAR_INPUT_NAMES: tuple[str, ...] = ("u1", "u2")


def input_kind(kind: str, path: str = "inputs") -> InputKind:
    """``kind`` checked to be ``"thrusts"`` or ``"wrench"`` (a typo is an error, never a default branch)."""
    if kind not in ("thrusts", "wrench"):
        raise ConfigError(path, "must be 'thrusts' or 'wrench'", kind)
    return cast(InputKind, kind)


@dataclasses.dataclass(frozen=True, eq=False)
class Equilibrium:
    """A hover equilibrium ``(x_e, u_e)``.

    Attributes
    ----------
    x : ndarray, shape (n_states,)
        Equilibrium state [m, rad, m/s, rad/s].
    thrusts : ndarray, shape (n_rotors,)
        Rotor thrusts [N] (planar: the virtual inputs ``[u1, u2]``).
    wrench : ndarray, shape (4,) or (2,)
        ``[u1 N, Mx, My, Mz N m]`` (planar ``[u1, u2]``).
    position : tuple of float
        Hover position [m].
    yaw : float
        Hover yaw psi_0 [rad] (0 for the planar model).
    """

    x: np.ndarray
    thrusts: np.ndarray
    wrench: np.ndarray
    position: tuple[float, ...]
    yaw: float

    def inputs(self, kind: InputKind) -> np.ndarray:
        """Equilibrium input vector for ``kind`` = ``"thrusts"`` or ``"wrench"``."""
        return self.thrusts if input_kind(kind) == "thrusts" else self.wrench


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross is slow for small batched arrays and awkward with complex steps.
    return cross3(a, b)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def state_to_quat_state(x: np.ndarray) -> np.ndarray:
    """12-state (Z-X-Y angles) to 13-state (unit quaternion), shape (..., 12) -> (..., 13)."""
    x = np.asarray(x, dtype=float)
    q = euler_to_quat(x[..., 3], x[..., 4], x[..., 5])
    return np.concatenate([x[..., 0:3], q, x[..., 6:12]], axis=-1)


def quat_state_to_state(s: np.ndarray) -> np.ndarray:
    """13-state (unit quaternion) to 12-state (Z-X-Y angles), shape (..., 13) -> (..., 12)."""
    s = np.asarray(s, dtype=float)
    return np.concatenate([s[..., 0:3], quat_to_euler(s[..., 3:7]), s[..., 7:13]], axis=-1)


def _as_vehicle(vehicle: object, model: str) -> Vehicle:
    """The vehicle a physics model is given; the older forms (a preset name, a file, a mapping) loaded,
    with a deprecation warning: loading a vehicle is :mod:`quadctl.vehicle`'s job, not the model's."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    warnings.warn(
        f"{model}(<preset, file or mapping>) is deprecated and will be removed: pass a Vehicle, "
        f"{model}(quadctl.load_vehicle(...))",
        DeprecationWarning,
        stacklevel=3,
    )
    from quadctl.vehicle import load_vehicle

    return load_vehicle(vehicle)  # type: ignore[arg-type]


class Quadrotor:
    """Rigid-body quadrotor (any number of rotors >= 4) with rotor thrust inputs.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (:func:`~quadctl.vehicle.load_vehicle` makes one of a preset name, a file or a
        mapping; a name or mapping given here is still loaded, with a deprecation warning, for a release).
    """

    n_states = 12
    state_names = STATE_NAMES

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = _as_vehicle(vehicle, type(self).__name__)
        v = self.vehicle
        self._m, self._g = v.mass, v.gravity
        self._I, self._Iinv = v.inertia, v.inertia_inv
        self._mixer = v.mixer

    def __repr__(self) -> str:
        return f"Quadrotor({self.vehicle.name!r}, n_rotors={self.vehicle.n_rotors})"

    @property
    def n_inputs(self) -> int:
        """Number of rotors."""
        return self.vehicle.n_rotors

    def input_names(self, inputs: InputKind = "thrusts") -> tuple[str, ...]:
        """Input names for ``inputs`` = ``"thrusts"`` (``F1..Fn``) or ``"wrench"``."""
        if input_kind(inputs) == "thrusts":
            return tuple(f"F{i + 1}" for i in range(self.n_inputs))
        return WRENCH_NAMES

    # -- inputs ---------------------------------------------------------------
    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """Body wrench ``[u1, Mx, My, Mz]`` [N, N m] of rotor thrusts, shape (..., n) -> (..., 4)."""
        return np.asarray(thrusts, dtype=float) @ self._mixer.T

    def thrusts_from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """Rotor thrusts [N] realising a wrench (mixer inverse / pseudo-inverse), (..., 4) -> (..., n)."""
        return np.asarray(wrench, dtype=float) @ self.vehicle.mixer_inv.T

    # -- dynamics -------------------------------------------------------------
    def _accelerations(
        self, R: np.ndarray, omega: np.ndarray, wrench: np.ndarray, force: np.ndarray | None, torque: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        acc = R[..., :, 2] * (wrench[..., 0:1] / self._m)
        acc = acc + np.array([0.0, 0.0, -self._g])
        if force is not None:
            acc = acc + np.asarray(force) / self._m
        moment = wrench[..., 1:4] - _cross(omega, omega @ self._I.T)
        if torque is not None:
            moment = moment + np.asarray(torque)
        return acc, moment @ self._Iinv.T

    def dynamics_wrench(
        self, x: np.ndarray, wrench: np.ndarray, *, force: np.ndarray | None = None, torque: np.ndarray | None = None
    ) -> np.ndarray:
        """12-state derivative for a body wrench input.

        Parameters
        ----------
        x : ndarray, shape (..., 12)
            ``[x, y, z, phi, theta, psi, vx, vy, vz, p, q, r]`` [m, rad, m/s, rad/s].
        wrench : ndarray, shape (..., 4)
            ``[u1, Mx, My, Mz]`` [N, N m].
        force : ndarray, shape (..., 3), optional
            External force in the world frame [N].
        torque : ndarray, shape (..., 3), optional
            External torque in the body frame [N m].

        Returns
        -------
        ndarray, shape (..., 12)

        Raises
        ------
        SingularityError
            At ``cos(phi) = 0``; use :meth:`dynamics_quat` there.
        """
        x = np.asarray(x)
        wrench = np.asarray(wrench)
        R = euler_to_rotmat(x[..., 3], x[..., 4], x[..., 5])
        omega = x[..., 9:12]
        acc, alpha = self._accelerations(R, omega, wrench, force, torque)
        rates = np.einsum("...ij,...j->...i", euler_rate_matrix_inv(x[..., 3], x[..., 4]), omega)
        return np.concatenate([x[..., 6:9], rates, acc, alpha], axis=-1)

    def dynamics(
        self, x: np.ndarray, thrusts: np.ndarray, *, force: np.ndarray | None = None, torque: np.ndarray | None = None
    ) -> np.ndarray:
        """12-state derivative ``x_dot = f(x, F)`` for rotor thrusts ``F`` [N], shape (..., n).

        See :meth:`dynamics_wrench` for the state layout and the optional
        external force (world frame) and torque (body frame).
        """
        return self.dynamics_wrench(x, self.wrench(thrusts), force=force, torque=torque)

    def dynamics_quat(
        self,
        s: np.ndarray,
        thrusts: np.ndarray | None = None,
        *,
        wrench: np.ndarray | None = None,
        force: np.ndarray | None = None,
        torque: np.ndarray | None = None,
    ) -> np.ndarray:
        """Singularity-free 13-state derivative.

        Parameters
        ----------
        s : ndarray, shape (..., 13)
            ``[x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r]``; the quaternion
            need not be exactly unit (it is normalised here for R).
        thrusts : ndarray, shape (..., n), optional
            Rotor thrusts [N]; or give ``wrench`` (..., 4) instead.
        force, torque : ndarray, shape (..., 3), optional
            External force (world) [N] and torque (body) [N m].

        Returns
        -------
        ndarray, shape (..., 13)
            ``q_dot = q * [0, w] / 2``.
        """
        s = np.asarray(s, dtype=float)
        if wrench is None:
            if thrusts is None:
                raise ConfigError("thrusts", "give rotor thrusts or a wrench")
            w = self.wrench(thrusts)
        else:
            w = np.asarray(wrench, dtype=float)
        q = s[..., 3:7]
        qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
        omega = s[..., 10:13]
        acc, alpha = self._accelerations(quat_to_rotmat(qn), omega, w, force, torque)
        omega_q = np.concatenate([np.zeros_like(omega[..., :1]), omega], axis=-1)
        qdot = 0.5 * quat_multiply(q, omega_q)
        return np.concatenate([s[..., 7:10], qdot, acc, alpha], axis=-1)

    def jacobian(self, x: np.ndarray, u: np.ndarray, inputs: InputKind = "thrusts") -> tuple[np.ndarray, np.ndarray]:
        """Analytic Jacobians ``A = df/dx`` (12x12) and ``B = df/du`` of the 12-state model at any state.

        Parameters
        ----------
        x : ndarray, shape (12,)
        u : ndarray, shape (n,) thrusts or (4,) wrench
        inputs : {"thrusts", "wrench"}
        """
        x = np.asarray(x, dtype=float)
        wrench = self.wrench(u) if input_kind(inputs) == "thrusts" else np.asarray(u, dtype=float)
        phi, th, psi = x[3:6]
        omega = x[9:12]
        cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
        A = np.zeros((12, 12))
        A[0:3, 6:9] = np.eye(3)
        # Euler rates = W^-1(phi, theta) w and its partials (DESIGN.md W; inverse by hand).
        Winv = euler_rate_matrix_inv(phi, th)
        dW_dphi = np.array([[0, 0, 0], [st / cf**2, 0, -ct / cf**2], [-st * sf / cf**2, 0, ct * sf / cf**2]])
        dW_dth = np.array([[-st, 0, ct], [ct * sf / cf, 0, st * sf / cf], [-ct / cf, 0, -st / cf]])
        A[3:6, 3] = dW_dphi @ omega
        A[3:6, 4] = dW_dth @ omega
        A[3:6, 9:12] = Winv
        # Acceleration R e3 u1 / m: partials of the third column of Rz Rx Ry.
        u1m = wrench[0] / self._m
        A[6:9, 3] = u1m * np.array([ct * cf * sp, -cp * ct * cf, -sf * ct])
        A[6:9, 4] = u1m * np.array([cp * ct - st * sf * sp, sp * ct + cp * st * sf, -cf * st])
        A[6:9, 5] = u1m * np.array([-sp * st + ct * sf * cp, cp * st + sp * ct * sf, 0.0])
        # w_dot = I^-1 (M - w x I w): d/dw = I^-1 ([I w]x - [w]x I).
        A[9:12, 9:12] = self._Iinv @ (_skew(self._I @ omega) - _skew(omega) @ self._I)
        Bw = np.zeros((12, 4))
        Bw[6:9, 0] = np.array([cp * st + ct * sf * sp, sp * st - cp * ct * sf, cf * ct]) / self._m
        Bw[9:12, 1:4] = self._Iinv
        if inputs == "wrench":
            return A, Bw
        return A, Bw @ self._mixer

    def f(self, x: np.ndarray, u: np.ndarray, inputs: InputKind = "thrusts") -> np.ndarray:
        """``x_dot`` for an input of kind ``inputs`` (``"thrusts"`` or ``"wrench"``)."""
        return self.dynamics(x, u) if input_kind(inputs) == "thrusts" else self.dynamics_wrench(x, u)

    # -- equilibrium ----------------------------------------------------------
    def hover(self, position: Sequence[float] = (0.0, 0.0, 0.0), yaw: float = 0.0) -> Equilibrium:
        """Hover equilibrium at ``position`` [m] and yaw ``psi_0`` [rad].

        All velocities and rates are zero, ``phi = theta = 0`` and the thrusts
        solve ``mixer @ F = [m g, 0, 0, 0]``.
        """
        pos = np.asarray(position, dtype=float)
        if pos.shape != (3,) or not np.isfinite(pos).all():
            raise ConfigError("hover.position", "must be 3 finite numbers [m]", [float(v) for v in np.ravel(pos)])
        if not np.isfinite(yaw):
            raise ConfigError("hover.yaw", "must be a finite angle [rad]", float(yaw))
        x = np.zeros(12)
        x[0:3] = pos
        x[5] = yaw
        thrusts = self.vehicle.hover_thrusts.copy()
        return Equilibrium(
            x=x, thrusts=thrusts, wrench=self.wrench(thrusts), position=tuple(pos.tolist()), yaw=float(yaw)
        )


class PlanarQuadrotor:
    """The seeds' planar quadrotor in the y-z plane.

    ``y_ddot = -u1 sin(phi) / m``, ``z_ddot = u1 cos(phi) / m - g``,
    ``phi_ddot = u2 / Ixx``; state ``[y, z, phi, vy, vz, phi_dot]``, inputs
    ``[u1 N, u2 N m]``, from the vehicle's mass, gravity and Ixx.
    """

    n_states = 6
    n_inputs = 2
    state_names = PLANAR_STATE_NAMES

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = _as_vehicle(vehicle, type(self).__name__)
        self._m, self._g = self.vehicle.mass, self.vehicle.gravity
        self._Ixx = float(self.vehicle.inertia[0, 0])

    def input_names(self, inputs: InputKind = "wrench") -> tuple[str, ...]:
        """``("u1", "u2")`` (the planar model has only virtual inputs)."""
        return PLANAR_INPUT_NAMES

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State derivative, shapes (..., 6), (..., 2) -> (..., 6)."""
        x, u = np.asarray(x), np.asarray(u)
        phi = x[..., 2]
        return np.stack(
            [
                x[..., 3],
                x[..., 4],
                x[..., 5],
                -u[..., 0] * np.sin(phi) / self._m,
                u[..., 0] * np.cos(phi) / self._m - self._g,
                u[..., 1] / self._Ixx,
            ],
            axis=-1,
        )

    def f(self, x: np.ndarray, u: np.ndarray, inputs: InputKind = "wrench") -> np.ndarray:
        """Same as :meth:`dynamics` (one input kind)."""
        return self.dynamics(x, u)

    def jacobian(self, x: np.ndarray, u: np.ndarray, inputs: InputKind = "wrench") -> tuple[np.ndarray, np.ndarray]:
        """Analytic ``A`` (6x6) and ``B`` (6x2) at any state."""
        phi, u1 = float(x[2]), float(u[0])
        A = np.zeros((6, 6))
        A[0:3, 3:6] = np.eye(3)
        A[3, 2] = -u1 * np.cos(phi) / self._m
        A[4, 2] = -u1 * np.sin(phi) / self._m
        B = np.zeros((6, 2))
        B[3, 0] = -np.sin(phi) / self._m
        B[4, 0] = np.cos(phi) / self._m
        B[5, 1] = 1.0 / self._Ixx
        return A, B

    def hover(self, position: Sequence[float] = (0.0, 0.0), yaw: float = 0.0) -> Equilibrium:
        """Hover at ``position = (y0, z0)`` [m]: ``u = [m g, 0]``."""
        pos = np.asarray(position, dtype=float)
        if pos.shape != (2,) or not np.all(np.isfinite(pos)):
            raise ConfigError(
                "hover.position", "must be 2 finite numbers (y, z) [m] for the planar model", list(np.ravel(pos))
            )
        x = np.zeros(6)
        x[0:2] = pos
        u = np.array([self._m * self._g, 0.0])
        return Equilibrium(x=x, thrusts=u, wrench=u, position=tuple(pos.tolist()), yaw=0.0)
