"""Near-hover PD cascade (DESIGN.md): position PD(+I) -> desired roll, pitch, thrust -> attitude PD.

Outer loop, world frame, gains in acceleration units (vehicle-independent):
``a_des = kp (r_ref - r) - kd v + ki int(r_ref - r)``; then
``phi_des = (a1 s_psi - a2 c_psi) / g``, ``theta_des = (a1 c_psi + a2 s_psi) / g``,
``u1 = m (g + a3)`` (divided by ``c_phi c_theta`` with ``tilt_compensation``).

Inner loop: ``u2 = I (kp (angle_des - angle) - kd w)`` (+ ``w x I w`` with
``gyroscopic_compensation``), or in ``split`` mode the PX4/Crazyflie form
``w_des = kp (angle_des - angle)``, ``u2 = I (rate_p (w_des - w) + rate_i int(w_des - w))``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from quadctl.controllers.base import ControllerBase, Integrator, LinearController, PositionYawSetPoint
from quadctl.controllers.compiled import LAW_CASCADE, CompiledLaw, integrator_mode
from quadctl.controllers.spec import PDCascadeSpec
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor

__all__ = ["PDCascade"]


class PDCascade(PositionYawSetPoint, ControllerBase):
    """The cascade as a controller (single state or a batch of states).

    Parameters
    ----------
    plant : Quadrotor
        Design model (mass, inertia, mixer).
    equilibrium : Equilibrium
        Hover point; its position and yaw are the initial set-point.
    spec : PDCascadeSpec
    """

    input: Literal["wrench"] = "wrench"

    def __init__(
        self, plant: Quadrotor, equilibrium: Equilibrium, spec: PDCascadeSpec, *, path: str = "controller"
    ) -> None:
        self.plant, self.spec, self.equilibrium = plant, spec, equilibrium
        self.rate_hz = spec.rate_hz
        self.kp_pos, self.kd_pos = spec.position.pd()
        self.ki_pos = np.asarray(spec.position.ki, dtype=float)
        self.kp_att, self.kd_att = spec.attitude.pd()
        self.split = spec.attitude.mode == "split"
        self.rate_p = np.asarray(spec.attitude.rate_p if self.split else (0.0, 0.0, 0.0), dtype=float)
        self.rate_i = np.asarray(spec.attitude.rate_i, dtype=float)
        if not self.split and np.any(self.rate_i > 0):
            raise ConfigError(f"{path}.attitude.rate_i", "only used with mode: split")
        v = plant.vehicle
        self._m, self._g, self._I = v.mass, v.gravity, v.inertia
        self._Minv, self._fmin, self._fmax = v.mixer_inv, v.thrust_min, v.thrust_max
        self._max_tilt = None if spec.max_tilt_deg is None else math.radians(spec.max_tilt_deg)
        self._max_acc = spec.max_acceleration
        self._init_reference(equilibrium)
        self._int_pos = Integrator(self.rate_hz)
        self._int_rate = Integrator(self.rate_hz)

    def _fresh(self) -> None:
        # The copy's integrators are new objects: resetting shared ones would reset the original's too.
        self._int_pos = Integrator(self.rate_hz)
        self._int_rate = Integrator(self.rate_hz)

    def reset(self) -> None:
        self._int_pos.reset()
        self._int_rate.reset()

    def compiled_law(self) -> CompiledLaw | None:
        """The cascade as data for the compiled loop (see :mod:`quadctl.controllers.compiled`)."""
        n = self._Minv.shape[0]
        head = [
            n,
            integrator_mode(self.rate_hz),
            self.rate_hz or 0.0,
            float(self.split),
            float(self.spec.tilt_compensation),
            float(self.spec.gyroscopic_compensation),
            -1.0 if self._max_tilt is None else self._max_tilt,
            -1.0 if self._max_acc is None else self._max_acc,
            self._m,
            self._g,
        ]
        gains = [self.kp_pos, self.kd_pos, self.ki_pos, self.kp_att, self.kd_att, self.rate_p, self.rate_i]
        params = np.concatenate(
            [head, self._ref, *gains, self._I.ravel(), self._Minv.ravel(), self._fmin, self._fmax]
        ).astype(float)
        return CompiledLaw(LAW_CASCADE, params)

    @property
    def bandwidth_ratio(self) -> float:
        """Inner (roll/pitch) over outer (x/y) natural frequency: the time-scale separation."""
        inner = np.sqrt(self.rate_p[:2] * self.kp_att[:2]) if self.split else np.sqrt(self.kp_att[:2])
        return float(inner.min() / np.sqrt(self.kp_pos[:2]).max())

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        e_pos = self._ref[0:3] - x[..., 0:3]
        xi = self._int_pos.before(t, e_pos.shape)
        a = self.kp_pos * e_pos - self.kd_pos * x[..., 6:9] + self.ki_pos * xi
        if self._max_acc is not None:
            h = np.hypot(a[..., 0], a[..., 1])
            scale = np.minimum(1.0, self._max_acc / np.maximum(h, 1e-300))
            a = np.concatenate([a[..., 0:2] * scale[..., None], a[..., 2:3]], axis=-1)
        psi = x[..., 5]
        c, s = np.cos(psi), np.sin(psi)
        phi_d = (a[..., 0] * s - a[..., 1] * c) / self._g
        theta_d = (a[..., 0] * c + a[..., 1] * s) / self._g
        if self._max_tilt is not None:
            phi_d = np.clip(phi_d, -self._max_tilt, self._max_tilt)
            theta_d = np.clip(theta_d, -self._max_tilt, self._max_tilt)
        u1 = self._m * (self._g + a[..., 2])
        if self.spec.tilt_compensation:
            u1 = u1 / np.maximum(np.cos(x[..., 3]) * np.cos(x[..., 4]), 0.2)
        e_yaw = (self._ref[3] - psi + np.pi) % (2 * np.pi) - np.pi
        e_ang = np.stack([phi_d - x[..., 3], theta_d - x[..., 4], e_yaw], axis=-1)
        w = x[..., 9:12]
        if self.split:
            e_rate = self.kp_att * e_ang - w
            xr = self._int_rate.before(t, e_rate.shape)
            alpha = self.rate_p * e_rate + self.rate_i * xr
        else:
            alpha = self.kp_att * e_ang - self.kd_att * w
        u2 = alpha @ self._I.T
        if self.spec.gyroscopic_compensation:
            u2 = u2 + np.cross(w, w @ self._I.T)
        wrench = np.concatenate([u1[..., None], u2], axis=-1)
        f = wrench @ self._Minv.T
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        active = ~np.any(sat != f, axis=-1)  # anti-windup: hold integrators while saturated
        self._int_pos.after(t, e_pos, active)
        if self.split:
            self._int_rate.after(t, e_rate, active)
        return sat

    def _maps(self) -> tuple[np.ndarray, ...]:
        """Linear maps of the cascade at hover (see :meth:`linear_controller`)."""
        psi0 = self.equilibrium.yaw
        c, s, g = math.cos(psi0), math.sin(psi0), self._g
        Ma = np.zeros((3, 12))  # d a_des / d dx
        Ma[:, 0:3] = -np.diag(self.kp_pos)
        Ma[:, 6:9] = -np.diag(self.kd_pos)
        T = np.array([[s / g, -c / g, 0.0], [c / g, s / g, 0.0], [0.0, 0.0, 0.0]])  # a -> (phi_d, theta_d, 0)
        S_ang = np.zeros((3, 12))
        S_ang[:, 3:6] = np.eye(3)
        S_w = np.zeros((3, 12))
        S_w[:, 9:12] = np.eye(3)
        return Ma, T, S_ang, S_w

    def linear_controller(self) -> LinearController:
        """Exact linearisation at hover: ``du = Cc xi + Dc dx`` (only axes with integral gain get a state)."""
        Ma, T, S_ang, S_w = self._maps()
        ip = np.nonzero(self.ki_pos > 0)[0]
        ir = np.nonzero(self.rate_i > 0)[0] if self.split else np.zeros(0, dtype=int)
        q = len(ip) + len(ir)
        # Integrator states z = [xi_pos[ip], xi_rate[ir]]; a_des = Ma dx + Ka z.
        Ka = np.zeros((3, q))
        Ka[ip, np.arange(len(ip))] = self.ki_pos[ip]
        # Angle error e_ang = T a_des - S_ang dx  (the yaw set-point is fixed).
        Eang_x, Eang_z = T @ Ma - S_ang, T @ Ka
        if self.split:
            Erate_x, Erate_z = np.diag(self.kp_att) @ Eang_x - S_w, np.diag(self.kp_att) @ Eang_z
            Kr = np.zeros((3, q))
            Kr[ir, len(ip) + np.arange(len(ir))] = self.rate_i[ir]
            alpha_x, alpha_z = np.diag(self.rate_p) @ Erate_x, np.diag(self.rate_p) @ Erate_z + Kr
        else:
            alpha_x = np.diag(self.kp_att) @ Eang_x - np.diag(self.kd_att) @ S_w
            alpha_z = np.diag(self.kp_att) @ Eang_z
        Dc = np.vstack([self._m * Ma[2:3], self._I @ alpha_x])
        Cc = np.vstack([self._m * Ka[2:3], self._I @ alpha_z])
        # Integrator inputs: xi_pos' = r_ref - r = -dx[ip]; xi_rate' = e_rate.
        Bz = np.zeros((q, 12))
        Az = np.zeros((q, q))
        Bz[np.arange(len(ip)), ip] = -1.0
        if self.split and len(ir):
            Bz[len(ip) :] = Erate_x[ir]
            Az[len(ip) :] = Erate_z[ir]
        dt = None if self.rate_hz is None else 1.0 / self.rate_hz
        if dt is not None:  # forward-Euler accumulation, as in compute()
            Az, Bz = np.eye(q) + dt * Az, dt * Bz
        names = tuple(f"int_{'xyz'[i]}" for i in ip) + tuple(f"int_{('p', 'q', 'r')[i]}" for i in ir)
        return LinearController(Az, Bz, Cc, Dc, dt, "wrench", names)

    def linear_gain(self) -> np.ndarray:
        """The cascade's static gain at hover, K (4 x 12) with ``du = -K dx`` (integrators excluded)."""
        return -self.linear_controller().Dc
