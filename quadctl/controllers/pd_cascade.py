"""Near-hover PD cascade (DESIGN.md): position PD(+I) -> desired roll, pitch, thrust -> attitude PD.

Outer loop, world frame, gains in acceleration units (vehicle-independent):
``a_des = kp (r_ref - r) - kd v + ki int(r_ref - r)``; then
``phi_des = (a1 s_psi - a2 c_psi) / g``, ``theta_des = (a1 c_psi + a2 s_psi) / g``,
``u1 = m (g + a3)`` (divided by ``c_phi c_theta`` with ``tilt_compensation``).

Inner loop: ``u2 = I (kp (angle_des - angle) - kd w)`` (+ ``w x I w`` with
``gyroscopic_compensation``), or in ``split`` mode the PX4/Crazyflie form
``w_des = kp (angle_des - angle)``,
``u2 = I (rate_p (w_des - y) + rate_i int(w_des - y) - rate_d (y[k] - y[k-1]) rate_hz)``, with ``y`` the
gyro (``w``) through the 2nd-order Butterworth ``gyro_cutoff_hz`` when set: the rate D acts on the
measured rate, as flight stacks run it, so a set-point change does not kick the motors.

A ``design:`` spec places the gains for per-loop targets (:mod:`quadctl.controllers.cascade_design`).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from quadctl.controllers.base import (
    ControllerBase,
    Integrator,
    LawMaps,
    LinearController,
    Loops,
    PositionYawSetPoint,
)
from quadctl.controllers.cascade_design import CascadePlacement, place_cascade
from quadctl.controllers.compiled import LAW_CASCADE, CompiledLaw, integrator_mode
from quadctl.controllers.filters import lowpass2, lowpass2_coefficients
from quadctl.controllers.spec import PDCascadeSpec
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor

__all__ = ["PDCascade", "RateLoopCascade", "build_cascade"]


class PDCascade(PositionYawSetPoint, ControllerBase):
    """The cascade as a controller (single state or a batch of states).

    Parameters
    ----------
    plant : Quadrotor
        Design model (mass, inertia, mixer).
    equilibrium : Equilibrium
        Hover point; its position and yaw are the initial set-point.
    spec : PDCascadeSpec
        With its gains (a ``design`` is resolved by :func:`build_cascade`).
    placement : CascadePlacement, optional
        The loop placement the gains came from (:attr:`design`; the report shows it).
    """

    input: Literal["wrench"] = "wrench"

    def __init__(
        self,
        plant: Quadrotor,
        equilibrium: Equilibrium,
        spec: PDCascadeSpec,
        *,
        path: str = "controller",
        placement: CascadePlacement | None = None,
    ) -> None:
        if spec.position is None or spec.attitude is None:
            raise ConfigError(f"{path}.design", "a designed cascade is built by build_controller (it needs the delay)")
        self.design = placement
        self.plant, self.spec, self.equilibrium = plant, spec, equilibrium
        self.rate_hz = spec.rate_hz
        self.kp_pos, self.kd_pos = spec.position.pd()
        self.ki_pos = np.asarray(spec.position.ki, dtype=float)
        self.kp_att, self.kd_att = spec.attitude.pd()
        self.split = spec.attitude.mode == "split"
        self.rate_p = np.asarray(spec.attitude.rate_p if self.split else (0.0, 0.0, 0.0), dtype=float)
        self.rate_i = np.asarray(spec.attitude.rate_i, dtype=float)
        self.rate_d = np.asarray(spec.attitude.rate_d, dtype=float)
        self._lp = (
            None if spec.gyro_cutoff_hz is None else lowpass2_coefficients(self.rate_hz or 0.0, spec.gyro_cutoff_hz)
        )
        self._rate_memory: np.ndarray | None = None  # gyro filter delays (6) and the last filtered rate (3)
        if not self.split and np.any(self.rate_i > 0):
            raise ConfigError(f"{path}.attitude.rate_i", "only used with mode: split")
        v = plant.vehicle
        self._m, self._g, self._I = v.mass, v.gravity, v.inertia
        self._Minv, self._fmin, self._fmax = v.mixer_inv, v.thrust_min, v.thrust_max
        self._max_tilt = None if spec.max_tilt_deg is None else math.radians(spec.max_tilt_deg)
        self._max_acc = spec.max_acceleration
        self._init_reference(equilibrium)
        #: Rate-loop samples per position-loop sample (``position_hz``; 1: every loop at ``rate_hz``).
        self.decimation = 1 if spec.position_hz is None else round((spec.rate_hz or 0.0) / spec.position_hz)
        self._fresh()

    def _fresh(self) -> None:
        # The copy's integrators are new objects: resetting shared ones would reset the original's too.
        slow = None if self.rate_hz is None else self.rate_hz / self.decimation
        self._int_pos = Integrator(slow)
        self._int_rate = Integrator(self.rate_hz)
        self._rate_memory = None
        self._phase, self._a_held = 0, np.zeros(3)

    def reset(self) -> None:
        self._int_pos.reset()
        self._int_rate.reset()
        self._rate_memory = None
        self._phase, self._a_held = 0, np.zeros(3)

    def _position_loop(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The acceleration set-point [m/s^2] and the position error to integrate (None between the position
        loop's samples, where the last set-point is held, as a flight stack's slower outer loop does)."""
        if self._phase != 0:
            return np.broadcast_to(self._a_held, (*x.shape[:-1], 3)), None
        e_pos = self._ref[0:3] - x[..., 0:3]
        xi = self._int_pos.before(t, e_pos.shape)
        a = self.kp_pos * e_pos - self.kd_pos * x[..., 6:9] + self.ki_pos * xi
        if self._max_acc is not None:
            h = np.hypot(a[..., 0], a[..., 1])
            scale = np.minimum(1.0, self._max_acc / np.maximum(h, 1e-300))
            a = np.concatenate([a[..., 0:2] * scale[..., None], a[..., 2:3]], axis=-1)
        self._a_held = a
        return a, e_pos

    def _measured_rate(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rate loop's measurement ``y`` (the gyro through the low-pass) and ``(y[k] - y[k-1]) rate_hz``.

        One call is one sample; the memory starts at hover (zero rates), as the linearisation's states do.
        """
        mem = self._rate_memory
        if mem is None or mem.shape[:-1] != w.shape[:-1]:
            mem = np.zeros((*w.shape[:-1], 9))
        new = mem.copy()
        y = lowpass2(self._lp, w, mem, new, slice(0, 3), slice(3, 6))
        new[..., 6:9] = y
        self._rate_memory = new
        return y, (y - mem[..., 6:9]) * (self.rate_hz or 0.0)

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
        lp = [0.0] * 6 if self._lp is None else [1.0, *self._lp]
        tail = [*lp, *self.rate_d, float(self.decimation)]
        params = np.concatenate(
            [head, self._ref, *gains, self._I.ravel(), self._Minv.ravel(), self._fmin, self._fmax, tail]
        ).astype(float)
        return CompiledLaw(LAW_CASCADE, params)

    @property
    def bandwidth_ratio(self) -> float:
        """Inner (roll/pitch) over outer (x/y) natural frequency: the time-scale separation."""
        inner = np.sqrt(self.rate_p[:2] * self.kp_att[:2]) if self.split else np.sqrt(self.kp_att[:2])
        return float(inner.min() / np.sqrt(self.kp_pos[:2]).max())

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        a, e_pos = self._position_loop(t, x)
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
            y, dy = self._measured_rate(w)
            e_rate = self.kp_att * e_ang - y
            xr = self._int_rate.before(t, e_rate.shape)
            alpha = self.rate_p * e_rate + self.rate_i * xr - self.rate_d * dy
        else:
            alpha = self.kp_att * e_ang - self.kd_att * w
        u2 = alpha @ self._I.T
        if self.spec.gyroscopic_compensation:
            u2 = u2 + np.cross(w, w @ self._I.T)
        wrench = np.concatenate([u1[..., None], u2], axis=-1)
        f = wrench @ self._Minv.T
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        active = ~np.any(sat != f, axis=-1)  # anti-windup: hold integrators while saturated
        if e_pos is not None:
            self._int_pos.after(t, e_pos, active)
        self._phase = (self._phase + 1) % self.decimation
        if self.split:
            self._int_rate.after(t, e_rate, active)
        return sat

    def _linear_law(
        self,
        S: np.ndarray,
        X: np.ndarray,
        W: np.ndarray,
        loops: Loops,
        inject: tuple[str, int] | None,
        phase: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law at hover, linear in probes of its states ``S`` (k, 18), the deviation ``X`` (k, 12) and an
        injection ``W`` (k,): ``(sdot_or_next, wrench, tap)`` and the integrators' errors.

        States ``[xi_pos, xi_rate, gyro filter d1, d2, last filtered rate, held a_des]`` (3 each). Returns
        the next filter and hold states (columns 6:18 of the first array; its integrator columns are left
        0), the wrench deviation (k, 4), the tap (k,) of the injected signal (zeros without one) and the
        integrators' errors (k, 6): ``[r_ref - r, e_rate]``. Outer loops ``loops`` leaves open give zero
        set-points. At rate-loop sample ``phase`` of the position loop's period the set-point is computed
        (phase 0) or held; ``phase`` None: every loop at ``rate_hz``.
        """
        k = X.shape[0]
        tap = np.zeros(k)

        def cut(name: str, value: np.ndarray) -> np.ndarray:
            nonlocal tap
            if inject is not None and inject[0] == name:
                tap = value[:, inject[1]].copy()
                value = value.copy()
                value[:, inject[1]] = W
            return value

        e_pos = -X[:, 0:3]
        if phase is None or phase % self.decimation == 0:
            a = self.kp_pos * e_pos - self.kd_pos * X[:, 6:9] + self.ki_pos * S[:, 0:3]
        else:
            a = S[:, 15:18]
        a = cut("acc_sp", a if loops == "all" else np.zeros_like(a))
        c, s_, g = math.cos(self.equilibrium.yaw), math.sin(self.equilibrium.yaw), self._g
        ang_d = np.stack([(a[:, 0] * s_ - a[:, 1] * c) / g, (a[:, 0] * c + a[:, 1] * s_) / g, 0 * a[:, 0]], axis=1)
        e_ang = ang_d - X[:, 3:6]
        nxt = np.zeros((k, 18))
        nxt[:, 15:18] = a
        w = X[:, 9:12]
        if self.split:
            w_des = cut("rate_sp", self.kp_att * e_ang if loops != "rate" else np.zeros_like(e_ang))
            y = w
            if self._lp is not None:
                b0, b1, b2, a1, a2 = self._lp
                d0 = w - S[:, 6:9] * a1 - S[:, 9:12] * a2
                nxt[:, 6:9], nxt[:, 9:12] = d0, S[:, 6:9]
                y = d0 * b0 + S[:, 6:9] * b1 + S[:, 9:12] * b2
            nxt[:, 12:15] = y
            e_rate = w_des - y
            alpha = (
                self.rate_p * e_rate + self.rate_i * S[:, 3:6] - self.rate_d * (y - S[:, 12:15]) * (self.rate_hz or 0.0)
            )
        else:
            e_rate = np.zeros_like(e_ang)
            alpha = self.kp_att * e_ang - self.kd_att * w
        torque = cut("torque", alpha @ self._I.T)
        wrench = np.concatenate([self._m * a[:, 2:3], torque], axis=1)
        return nxt, wrench, tap, np.concatenate([e_pos, e_rate], axis=1)

    def _probe(
        self, loops: Loops = "all", inject: tuple[str, int] | None = None, phase: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The law's matrices over all 18 states (wrench channel), by unit probes of the linear law:
        ``(A, B, Bw, C, D, Dw, Cy, Dy)``; ``A`` is sampled (``dt`` set) or the integrators' derivative."""
        ns = 18
        P = np.eye(ns + 12 + 1)
        nxt, wrench, tap, err = self._linear_law(P[:, :ns], P[:, ns : ns + 12], P[:, -1], loops, inject, phase)
        dt = None if self.rate_hz is None else 1.0 / self.rate_hz
        if dt is None:
            nxt[:, 0:6] = err
        else:
            # The position integrator adds its error once per position-loop sample, over that period.
            slow = dt if phase is None else (dt * self.decimation if phase % self.decimation == 0 else 0.0)
            nxt[:, 0:3] = P[:, 0:3] + slow * err[:, 0:3]
            nxt[:, 3:6] = P[:, 3:6] + dt * err[:, 3:6]
        M, F = nxt.T, wrench.T
        x0, w0 = ns, ns + 12
        return (M[:, :x0], M[:, x0:w0], M[:, w0:], F[:, :x0], F[:, x0:w0], F[:, w0:], tap[None, :x0], tap[None, x0:w0])

    def live_states(
        self, loops: Loops = "all", inject: tuple[str, int] | None = None, phase: int | str | None = None
    ) -> np.ndarray:
        """Indices (of the 18) of the states the law has: integrators of the axes with an integral gain (the
        position ones only with every loop closed), the gyro filter's delays, the last filtered rate, and the
        held set-point of a slower position loop (in a multi-rate ``phase`` only)."""
        keep = np.zeros(18, dtype=bool)
        keep[0:3] = (self.ki_pos > 0) & (loops == "all")
        if self.split:
            keep[3:6] = self.rate_i > 0
            keep[6:12] = self._lp is not None
            keep[12:15] = bool(np.any(self.rate_d > 0))
        keep[15:18] = phase is not None and self.decimation > 1 and loops == "all"
        return np.nonzero(keep)[0]

    def linear_controller(self) -> LinearController:
        """Exact linearisation at hover: ``du = Cc s + Dc dx``, ``s' = Ac s + Bc dx`` (wrench channel; s the
        law's states, :meth:`live_states`)."""
        A, B, _, C, D, _, _, _ = self._probe()
        k = self.live_states()
        pqr = ("p", "q", "r")
        all_names = (
            *(f"int_{a}" for a in "xyz"),
            *(f"int_{a}" for a in pqr),
            *(f"gyro_lp{j}_{a}" for j in (1, 2) for a in pqr),
            *(f"rate_last_{a}" for a in pqr),
            *(f"acc_held_{a}" for a in "xyz"),
        )
        dt = None if self.rate_hz is None else 1.0 / self.rate_hz
        names = tuple(all_names[i] for i in k)
        return LinearController(A[np.ix_(k, k)], B[k], C[:, k], D, dt, "wrench", names)

    def linear_gain(self) -> np.ndarray:
        """The cascade's static gain at hover, K (4 x 12) with ``du = -K dx`` (integrators excluded)."""
        return -self.linear_controller().Dc

    def details(self) -> dict[str, Any]:
        """The loop placement, for the report's ``controller`` section (empty for given gains)."""
        return {} if self.design is None else {"placement": self.design.to_dict()}

    def params_line(self) -> str | None:
        """One line on the placed loops (None for given gains)."""
        return None if self.design is None else self.design.line()


class RateLoopCascade(PDCascade):
    """The sampled split-mode cascade: a rate loop inside the attitude loop, each loop breakable for its own
    margins (:class:`~quadctl.analysis.cascade.CascadeLaw`)."""

    @property
    def phases(self) -> int:
        """Rate-loop samples per position-loop sample (1: every loop at one rate)."""
        return self.decimation

    def linear_maps(
        self, loops: Loops = "all", inject: tuple[str, int] | None = None, phase: int | None = None
    ) -> LawMaps:
        """The law's linearisation at hover in the rotor-thrust channel (:class:`LawMaps`, the cascade
        analysis's form), with the loops outside ``loops`` open and ``inject`` replaced by an input; at
        rate-loop sample ``phase`` of the position loop's period, or every loop at ``rate_hz`` (None)."""
        A, B, Bw, C, D, Dw, Cy, Dy = self._probe(loops, inject, phase)
        Mi = self._Minv
        if inject is None:
            n = A.shape[0]
            Bw, Dw, Cy, Dy = np.zeros((n, 0)), np.zeros((4, 0)), np.zeros((0, n)), np.zeros((0, 12))
        return LawMaps(A, B, Mi @ C, Mi @ D, Bw, Mi @ Dw, Cy, Dy)


def build_cascade(
    plant: Quadrotor, equilibrium: Equilibrium, spec: PDCascadeSpec, *, path: str = "controller", delay_steps: int = 0
) -> PDCascade:
    """The cascade of ``spec``: its loops placed first when it gives a ``design`` (with ``delay_steps``)."""
    placement = None
    if spec.design is not None:
        placement = place_cascade(plant, spec, delay_steps, path=f"{path}.design")
        spec = placement.spec
    assert spec.attitude is not None  # the spec's validator
    split = spec.attitude.mode == "split" and spec.rate_hz is not None
    return (RateLoopCascade if split else PDCascade)(plant, equilibrium, spec, path=path, placement=placement)
