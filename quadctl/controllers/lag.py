"""LQR designed with the motors in the model: the lag-augmented design and its motor-state observer.

A rigid-body LQR treats the commanded wrench as applied. A real vehicle's rotors lag the command
(the Crazyflie 2.1's by about 72 ms, ``quadctl identify``), which costs the rigid-body design most of
its phase margin. The lag-augmented design puts the lag in the design model, per input channel
``w' = (u - w) / T_m`` (identical first-order motors commute with the mixer, so the lagged wrench is
the mixer of the lagged thrusts), discretised by zero-order hold at ``rate_hz``, with the study's
computation delay as ``d`` samples of commands in flight. The discrete LQR on that model is

    ``u[k] = -Kx dx[k] - Kw w[k] - sum_j Kq_j u[k-d+j]``.

The commands in flight are the controller's own and known exactly. The motor state ``w`` is not
measured (the Crazyflie has no rotor-speed sensing): a reduced-order observer estimates it from the
measured state, whose change over a sample is driven by ``w``,

    ``w^[k+1] = a w^[k] + (1 - a) u_a[k] + L (x[k+1] - Ad x[k] - Aw w^[k] - Bx u_a[k])``,

``a = exp(-dt / T_m)``, ``u_a`` the applied command, and ``L = (a - p) Aw^+`` over the states that
drive it (roll, pitch, velocities, body rates; not position or yaw): the estimation error
obeys ``e[k+1] = p e[k]`` with ``p = exp(-2 pi f_o dt)``, ``f_o`` the observer bandwidth. As ``f_o``
grows the loop at the plant input recovers the full-information loop (loop-transfer recovery); the
price is gyro noise through ``L``. The law feeds the observer the command the rotors can give
(saturated), so a saturated sample does not corrupt the estimate.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from quadctl.controllers.base import LinearController, StateFeedback
from quadctl.controllers.compiled import CompiledLaw
from quadctl.controllers.lqr import design_lqr
from quadctl.controllers.spec import LQRSpec, cross_weight, input_weight, state_weight
from quadctl.errors import ConfigError
from quadctl.linearize import linearize, zoh
from quadctl.plant import Equilibrium, Quadrotor

__all__ = ["LagAugmentedLQR", "LagDesign", "lag_design", "DEFAULT_OBSERVER_HZ"]

# States the observer reads: roll, pitch, the velocities and the body rates.
_OBSERVED = [3, 4, 6, 7, 8, 9, 10, 11]

#: Observer bandwidth when the study gives none [Hz]: on the Crazyflie at 500 Hz it keeps the
#: input phase margins within 3 deg of the full-information design (55 deg against 57 deg).
DEFAULT_OBSERVER_HZ = 50.0


@dataclasses.dataclass(frozen=True, eq=False)
class LagDesign:
    """The discrete lag-augmented design: gains, observer and the model they came from.

    Attributes
    ----------
    dt : float
        Sample period [s].
    delay : int
        Commands in flight (computation delay) [samples].
    Kx : ndarray, shape (m, 12)
    Kw : ndarray, shape (m, m)
        Gain on the motor state (lagged input) estimate.
    Kq : ndarray, shape (m, m * delay)
        Gain on the commands in flight, oldest first.
    L : ndarray, shape (m, 12)
        Observer gain.
    a : float
        One-sample decay of the motor lag, ``exp(-dt / T_m)``.
    pole : float
        Observer error pole, ``exp(-2 pi f_o dt)``.
    Ad, Aw, Bx : ndarray
        The zero-order-hold model's rows for the 12-state: ``x[k+1] = Ad x + Aw w + Bx u_a``.
    """

    dt: float
    delay: int
    Kx: np.ndarray
    Kw: np.ndarray
    Kq: np.ndarray
    L: np.ndarray
    a: float
    pole: float
    Ad: np.ndarray
    Aw: np.ndarray
    Bx: np.ndarray

    @property
    def m(self) -> int:
        return self.Kx.shape[0]

    def linear_controller(self, input: Any) -> LinearController:
        """The law with its observer as a :class:`LinearController` over ``[z, u in flight]``.

        ``z = w^ - L dx`` is the observer's reduced state: ``z[k+1] = F w^ + G u_a - L Ad dx``, with
        ``F = a I - L Aw`` and ``G = (1 - a) I - L Bx``; its poles are the observer's, ``p``.
        """
        m, d = self.m, self.delay
        eye = np.eye(m)
        F = self.a * eye - self.L @ self.Aw
        G = (1.0 - self.a) * eye - self.L @ self.Bx
        Cc = np.hstack([-self.Kw, -self.Kq])
        Dc = -self.Kx - self.Kw @ self.L
        q = m * (1 + d)
        Ac = np.zeros((q, q))
        Bc = np.zeros((q, 12))
        Ac[:m, :m] = F
        Bc[:m] = F @ self.L - self.L @ self.Ad
        if d == 0:
            # The applied command is this sample's own.
            Ac[:m] += G @ Cc
            Bc[:m] += G @ Dc
        else:
            Ac[:m, m : 2 * m] = G
            for j in range(d - 1):
                Ac[m * (1 + j) : m * (2 + j), m * (2 + j) : m * (3 + j)] = eye
            Ac[m * d :, :] = Cc
            Bc[m * d :] = Dc
        # Named so the modes table groups them as actuator (the estimates) and delay (the commands).
        names = tuple(f"motor_estimate{i + 1}" for i in range(m)) + tuple(
            f"delay_command{j + 1}_{i + 1}" for j in range(d) for i in range(m)
        )
        return LinearController(Ac, Bc, Cc, Dc, self.dt, input, names)


def lag_design(
    plant: Quadrotor,
    equilibrium: Equilibrium,
    spec: LQRSpec,
    *,
    delay_steps: int = 0,
    path: str = "controller",
) -> LagDesign:
    """Design the discrete LQR on the lag- and delay-augmented hover model, and its motor observer.

    Raises
    ------
    ConfigError
        When the vehicle has ideal motors (nothing to augment) or the spec has no rate.
    DesignError
        When the Riccati equation has no stabilising solution.
    """
    tau = plant.vehicle.motor_time_constant
    if tau <= 0:
        raise ConfigError(
            f"{path}.design_model",
            "lag_augmented needs a vehicle with a motor lag (vehicle.motor_time_constant > 0)",
            tau,
        )
    if spec.rate_hz is None:  # pragma: no cover - the schema refuses it
        raise ConfigError(f"{path}.rate_hz", "a lag_augmented design is discrete: give rate_hz", None)
    dt = 1.0 / spec.rate_hz
    lin = linearize(plant, equilibrium, inputs=spec.input)
    m = lin.B.shape[1]
    Q = state_weight(spec, path)
    R = input_weight(spec, m, path)
    N = cross_weight(spec, m, path)
    # Continuous model over [dx, w]: the rigid body driven by the lagged input w.
    Ac = np.zeros((12 + m, 12 + m))
    Ac[:12, :12] = lin.A
    Ac[:12, 12:] = lin.B
    Ac[12:, 12:] = -np.eye(m) / tau
    Bc = np.zeros((12 + m, m))
    Bc[12:] = np.eye(m) / tau
    Ad, Bd = zoh(Ac, Bc, dt)
    d = int(delay_steps)
    # The commands in flight: state [dx, w, u[k-d], ..., u[k-1]], the oldest applied now.
    n = 12 + m + d * m
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    A[: 12 + m, : 12 + m] = Ad
    if d == 0:
        B[: 12 + m] = Bd
    else:
        A[: 12 + m, 12 + m : 12 + 2 * m] = Bd
        for j in range(d - 1):
            A[12 + m * (1 + j) : 12 + m * (2 + j), 12 + m * (2 + j) : 12 + m * (3 + j)] = np.eye(m)
        B[12 + m * d :] = np.eye(m)
    Qa = np.zeros((n, n))
    Qa[:12, :12] = Q
    Na = None
    if N is not None:
        Na = np.zeros((n, m))
        Na[:12] = N
    K = design_lqr(A, B, Qa, R, Na, dt)
    a = math.exp(-dt / tau)
    f_o = DEFAULT_OBSERVER_HZ if spec.observer_bandwidth_hz is None else spec.observer_bandwidth_hz
    pole = math.exp(-2.0 * math.pi * f_o * dt)
    Aw = Ad[:12, 12:]
    # The observer reads every state but position and yaw: those do not move the hover dynamics, so
    # a moved set-point never enters the estimate, in the flown law and in its linearisation alike.
    L = np.zeros((m, 12))
    L[:, _OBSERVED] = (a - pole) * np.linalg.pinv(Aw[_OBSERVED])
    return LagDesign(
        dt=dt,
        delay=d,
        Kx=K[:, :12],
        Kw=K[:, 12 : 12 + m],
        Kq=K[:, 12 + m :],
        L=L,
        a=a,
        pole=pole,
        Ad=Ad[:12, :12],
        Aw=Aw,
        Bx=Bd[:12],
    )


def _rows(a: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``a @ M`` over the last axis of ``a`` (..., k) with ``M`` (k, j), summed in the same order for every
    row whatever the batch: a matrix product's blocking depends on the batch size, and a sweep's
    results must not depend on how its samples were chunked."""
    return (a[..., :, None] * M).sum(axis=-2)


class LagAugmentedLQR(StateFeedback):
    """The lag-augmented LQR with its motor-state observer (module docstring), saturated at the rotors.

    Works on a single state (12,) or a batch (N, 12); runs from Python (the observer has no
    compiled form). ``linear_controller`` is its exact linearisation, observer and commands in
    flight included, so the report's loop is the loop that is flown.

    Parameters
    ----------
    plant : Quadrotor
        Design model; its ``motor_time_constant`` is the lag designed for.
    equilibrium : Equilibrium
    spec : LQRSpec
        ``design_model: lag_augmented`` with a ``rate_hz``.
    delay_steps : int
        Computation delay the design expects [samples] (the study's ``simulation.delay_steps``).
    """

    def __init__(
        self,
        plant: Quadrotor,
        equilibrium: Equilibrium,
        spec: LQRSpec,
        *,
        delay_steps: int = 0,
        path: str = "controller",
    ) -> None:
        self.design = lag_design(plant, equilibrium, spec, delay_steps=delay_steps, path=path)
        super().__init__(plant, self.design.Kx, equilibrium, input=spec.input, rate_hz=spec.rate_hz)
        self.spec = spec
        v = plant.vehicle
        # Back from rotor thrusts to the input channel, for the command the rotors were given.
        self._from_thrusts = v.mixer if spec.input == "wrench" else np.eye(v.n_rotors)
        D = self.design
        self._Kx_T = D.Kx.T.copy()
        self._Kw_T = D.Kw.T.copy()
        self._Kq_T = D.Kq.T.copy()
        self._L_T = D.L.T.copy()
        self._Ad_T = D.Ad.T.copy()
        self._Aw_T = D.Aw.T.copy()
        self._Bx_T = D.Bx.T.copy()
        self.reset()

    def reset(self) -> None:
        self._w: np.ndarray | None = None
        self._queue: np.ndarray | None = None
        self._prev: np.ndarray | None = None

    def compiled_law(self) -> CompiledLaw | None:
        return None

    def linear_controller(self) -> LinearController:
        return self.design.linear_controller(self.input)

    def linear_gain(self) -> np.ndarray:
        """The gain over ``[dx, z, u in flight]`` (see :meth:`LagDesign.linear_controller`)."""
        return self.linear_controller().gain

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        D = self.design
        x = np.asarray(x, dtype=float)
        e = self.error(x)
        m = D.m
        if self._w is None or self._w.shape[:-1] != x.shape[:-1]:
            # The observer starts from its reduced state z = 0 (w^ = L dx), as the linearisation does, so
            # the flown law and its frozen linear form agree from the first sample.
            self._w = _rows(e, self._L_T)
            self._queue = np.zeros((*x.shape[:-1], D.delay * m))
        else:
            assert self._prev is not None and self._queue is not None
            # Correct with what the sample's change says about the motors. L has no position or yaw
            # columns, so a moved set-point (a jump of the error there) does not enter the estimate.
            e_prev, u_a = self._prev[..., :12], self._prev[..., 12:]
            innovation = e - _rows(e_prev, self._Ad_T) - _rows(self._w, self._Aw_T) - _rows(u_a, self._Bx_T)
            self._w = D.a * self._w + (1.0 - D.a) * u_a + _rows(innovation, self._L_T)
        assert self._queue is not None
        du = -_rows(e, self._Kx_T) - _rows(self._w, self._Kw_T) - _rows(self._queue, self._Kq_T)
        f = self._f_ref + _rows(du, self._to_thrusts.T)
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        given = _rows(sat - self._f_ref, self._from_thrusts.T)
        if D.delay == 0:
            applied = given
        else:
            applied = self._queue[..., :m].copy()
            self._queue = np.concatenate([self._queue[..., m:], given], axis=-1)
        self._prev = np.concatenate([e, applied], axis=-1)
        return sat
