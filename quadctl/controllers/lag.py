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
from quadctl.controllers.compiled import LAW_OBSERVER, OBSERVER_STATES, CompiledLaw, observer_rows
from quadctl.controllers.info import IntegratorInfo
from quadctl.controllers.lqr import INTEGRAL_NAMES, INTEGRATED, design_lqr
from quadctl.controllers.spec import (
    LQISpec,
    LQRSpec,
    MPCSpec,
    cross_weight,
    input_weight,
    integral_weights,
    state_weight,
)
from quadctl.errors import ConfigError
from quadctl.linearize import LinearModel, linearize, zoh
from quadctl.plant import Equilibrium, Quadrotor

__all__ = ["LagAugmentedLQI", "LagAugmentedLQR", "LagDesign", "lag_design", "DEFAULT_OBSERVER_HZ"]

# States the observer reads: roll, pitch, the velocities and the body rates.
_OBSERVED = [3, 4, 6, 7, 8, 9, 10, 11]

#: Observer bandwidth when the study gives none [Hz]. On the measured Crazyflie at 500 Hz the worst input
#: phase margin is 44.8 deg at 10 Hz, 54.5 deg at 50 Hz and 56.3 deg at 100 Hz (README): past 50 Hz little
#: is recovered for the gyro noise a faster observer lets through.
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
    Ki : ndarray, shape (m, 4), optional
        Gain on the integrals of the x, y, z and yaw errors (the lag-aware LQI), ``xi[k+1] = xi[k] + dt
        C dx[k]``; None for the LQR.
    model : LinearModel, optional
        The discrete model the gains were solved on, over ``[dx, w, u in flight (oldest first), xi]``.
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
    Ki: np.ndarray | None = None
    model: LinearModel | None = None

    @property
    def m(self) -> int:
        return self.Kx.shape[0]

    @property
    def n_integrals(self) -> int:
        """Error integrators at the end of the law's state (4 for the LQI, 0 for the LQR)."""
        return 0 if self.Ki is None else self.Ki.shape[1]

    def law_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(As, Bs, Es, Cc, Dc)`` of the flown law over its states ``s = [z, xi, u in flight]``.

        ``du = Cc s + Dc dx``; after the rotors' limits, ``s <- As s + Bs dx + Es g`` with ``g`` the
        command the rotors were given. ``z = w^ - L dx`` is the observer's reduced state:
        ``z[k+1] = F w^ + G u_a - L Ad dx``, ``F = a I - L Aw``, ``G = (1 - a) I - L Bx``, ``u_a`` the
        applied command (the oldest in flight, or ``g`` itself without delay); ``xi`` the LQI's error
        integrals (``xi[k+1] = xi[k] + dt C dx[k]``, none for the LQR), at :attr:`integral_slice`. The
        commands in flight are last, oldest first. The state starts at 0.
        """
        m, d, h = self.m, self.delay, self.n_integrals
        eye = np.eye(m)
        F = self.a * eye - self.L @ self.Aw
        G = (1.0 - self.a) * eye - self.L @ self.Bx
        q = m * (1 + d) + h
        o = m + h  # the first command in flight
        As = np.zeros((q, q))
        Bs = np.zeros((q, 12))
        Es = np.zeros((q, m))
        As[:m, :m] = F
        Bs[:m] = F @ self.L - self.L @ self.Ad
        if d == 0:
            Es[:m] = G
        else:
            As[:m, o : o + m] = G
            for j in range(d - 1):
                As[o + m * j : o + m * (j + 1), o + m * (j + 1) : o + m * (j + 2)] = eye
            Es[o + m * (d - 1) :] = eye
        Cc = np.zeros((m, q))
        Cc[:, :m] = -self.Kw
        Cc[:, o:] = -self.Kq
        if self.Ki is not None:
            As[m:o, m:o] = np.eye(h)
            Bs[m:o, list(INTEGRATED)] = self.dt * np.eye(h)
            Cc[:, m:o] = -self.Ki
        Dc = -self.Kx - self.Kw @ self.L
        return As, Bs, Es, Cc, Dc

    @property
    def integral_slice(self) -> slice:
        """Where the error integrals sit in the law's state (empty for the LQR)."""
        return slice(self.m, self.m + self.n_integrals)

    def linear_controller(self, input: Any) -> LinearController:
        """The law with its observer as a :class:`LinearController` over ``[z, xi, u in flight]`` (the
        flown law with the rotors inside their limits: ``g = du``)."""
        As, Bs, Es, Cc, Dc = self.law_matrices()
        m, d = self.m, self.delay
        # Named so the modes table groups them as actuator (the estimates) and delay (the commands).
        names = (
            tuple(f"motor_estimate{i + 1}" for i in range(m))
            + ("int_x", "int_y", "int_z", "int_psi")[: self.n_integrals]
            + tuple(f"delay_command{j + 1}_{i + 1}" for j in range(d) for i in range(m))
        )
        return LinearController(As + Es @ Cc, Bs + Es @ Dc, Cc, Dc, self.dt, input, names, in_flight=d)


def lag_design(
    plant: Quadrotor,
    equilibrium: Equilibrium,
    spec: LQRSpec | LQISpec | MPCSpec,
    *,
    delay_steps: int = 0,
    path: str = "controller",
) -> LagDesign:
    """Design the discrete LQR (or, for an :class:`LQISpec`, the LQI) on the lag- and delay-augmented
    hover model, and its motor observer.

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
    qi = integral_weights(spec, path) if isinstance(spec, LQISpec) else None
    h = 0 if qi is None else len(qi)
    A, B, Ad, Bd = _augmented_model(lin.A, lin.B, tau, dt, int(delay_steps), h)
    K = _delayed_lqr(spec, A, B, int(delay_steps), dt, qi, path)
    a = math.exp(-dt / tau)
    f_o = DEFAULT_OBSERVER_HZ if spec.observer_bandwidth_hz is None else spec.observer_bandwidth_hz
    pole = math.exp(-2.0 * math.pi * f_o * dt)
    Aw = Ad[:12, 12:]
    # The observer reads every state but position and yaw: those do not move the hover dynamics, so
    # a moved set-point never enters the estimate, in the flown law and in its linearisation alike.
    L = np.zeros((m, 12))
    L[:, _OBSERVED] = (a - pole) * np.linalg.pinv(Aw[_OBSERVED])
    d = int(delay_steps)
    end = 12 + m + m * d
    names = (
        tuple(f"lagged_{u}" for u in lin.input_names)
        + tuple(f"in_flight{j + 1}_{u}" for j in range(d) for u in lin.input_names)
        + INTEGRAL_NAMES[: 0 if qi is None else len(qi)]
    )
    return LagDesign(
        dt=dt,
        delay=d,
        Kx=K[:, :12],
        Kw=K[:, 12 : 12 + m],
        Kq=K[:, 12 + m : end],
        L=L,
        a=a,
        pole=pole,
        Ad=Ad[:12, :12],
        Aw=Aw,
        Bx=Bd[:12],
        Ki=None if qi is None else K[:, end:],
        model=dataclasses.replace(lin, dt=dt).augmented(A, B, names),
    )


def _augmented_model(
    A: np.ndarray, B: np.ndarray, tau: float, dt: float, d: int, h: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The design model over ``[dx, w, u[k-d], ..., u[k-1], xi]`` and the ZOH model ``(Ad, Bd)`` over
    ``[dx, w]``: the rigid body ``(A, B)`` driven by the lagged input ``w`` (``w' = (u - w) / tau``), the
    oldest of ``d`` commands in flight applied now, and ``h`` error integrators ``xi[k+1] = xi[k] + dt
    C dx[k]`` (x, y, z, yaw) for the LQI."""
    m = B.shape[1]
    Ac = np.zeros((12 + m, 12 + m))
    Ac[:12, :12] = A
    Ac[:12, 12:] = B
    Ac[12:, 12:] = -np.eye(m) / tau
    Bc = np.zeros((12 + m, m))
    Bc[12:] = np.eye(m) / tau
    Ad, Bd = zoh(Ac, Bc, dt)
    n = 12 + m + d * m + h
    Aa = np.zeros((n, n))
    Ba = np.zeros((n, m))
    Aa[: 12 + m, : 12 + m] = Ad
    if d == 0:
        Ba[: 12 + m] = Bd
    else:
        Aa[: 12 + m, 12 + m : 12 + 2 * m] = Bd
        for j in range(d - 1):
            Aa[12 + m * (1 + j) : 12 + m * (2 + j), 12 + m * (2 + j) : 12 + m * (3 + j)] = np.eye(m)
        Ba[12 + m * d : 12 + m * (d + 1)] = np.eye(m)
    if h:
        Aa[n - h :, n - h :] = np.eye(h)
        Aa[n - h :, list(INTEGRATED)] = dt * np.eye(h)
    return Aa, Ba, Ad, Bd


#: Delays [samples] up to which the lag-aware LQR solves the delay-augmented Riccati equation (:func:`_delayed_lqr`).
PREDICTOR_DELAY = 8


def _delayed_lqr(
    spec: LQRSpec | LQISpec | MPCSpec,
    A: np.ndarray,
    B: np.ndarray,
    d: int,
    dt: float,
    qi: np.ndarray | None,
    path: str,
) -> np.ndarray:
    """The discrete LQR gain (period ``dt`` [s]) over :func:`_augmented_model`'s state ``(A, B)`` with ``d``
    commands in flight, by the predictor where it is exact.

    Nothing weighs the commands in flight, so with no cross weight the optimal law is the delay-free
    problem's ``u[k] = -K0 z[k+d]``, ``z`` = ``[dx, w, xi]`` predicted ``d`` samples on from the commands
    in flight: ``z[k+d] = A0^d z[k] + sum_j A0^(d-1-j) B0 u[k-d+j]`` (the cost before ``k + d`` is
    already decided, and after it the problem is the delay-free one from ``z[k+d]``). One Riccati equation
    on ``12 + m + h`` states then serves any delay, where the augmented one grows with it: 414 ms against
    8 ms at 20 samples, 13 s of a 100-sample delay's report (2026-12-21, here).

    Up to ``PREDICTOR_DELAY`` samples the augmented equation is solved instead: it is what
    ``control.dlqr`` solves on the study's design model, and the two differ by the Riccati solutions'
    round-off (3e-8 of the gain at one sample, tests/test_public_api.py asks 1e-9). A cross weight
    couples ``u[k]`` with ``dx[k]``, not with the prediction: that design solves the augmented equation.
    """
    m = B.shape[1]
    n0 = 12 + m
    weights = _augmented_weights(spec, m, A.shape[0], qi, path)
    if d <= PREDICTOR_DELAY or weights[2] is not None:
        return design_lqr(A, B, *weights, dt)
    # The delay-free model is the augmented one without its delay line: the oldest command's column is B0.
    keep = np.r_[0:n0, n0 + d * m : A.shape[0]]
    A0 = A[np.ix_(keep, keep)]
    B0 = np.zeros((len(keep), m))
    B0[:n0] = A[:n0, n0 : n0 + m]
    K0 = design_lqr(A0, B0, *_augmented_weights(spec, m, len(keep), qi, path), dt)
    K = np.zeros((m, A.shape[0]))
    G = K0.copy()  # K0 A0^i, from i = 0
    for j in range(d - 1, -1, -1):  # the slot of u[k-d+j] gets K0 A0^(d-1-j) B0
        K[:, n0 + j * m : n0 + (j + 1) * m] = G @ B0
        G = G @ A0
    K[:, :n0] = G[:, :n0]
    K[:, n0 + d * m :] = G[:, n0:]
    return K


def _augmented_weights(
    spec: LQRSpec | LQISpec | MPCSpec, m: int, n: int, qi: np.ndarray | None, path: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(Q, R, N)`` over the augmented state: the study's weights on ``dx`` (and ``qi`` on the
    integrals, last), nothing on the motor state or the commands in flight."""
    Q = np.zeros((n, n))
    Q[:12, :12] = state_weight(spec, path)
    if qi is not None:
        Q[n - len(qi) :, n - len(qi) :] = np.diag(qi)
    N = cross_weight(spec, m, path)
    Na = None
    if N is not None:
        Na = np.zeros((n, m))
        Na[:12] = N
    return Q, input_weight(spec, m, path), Na


def _rows(a: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``a @ M`` over the last axis of ``a`` (..., k) with ``M`` (k, j), summed in the same order for every
    row whatever the batch: a matrix product's blocking depends on the batch size, and a sweep's
    results must not depend on how its samples were chunked."""
    return (a[..., :, None] * M).sum(axis=-2)


class LagAugmentedLQR(StateFeedback):
    """The lag-augmented LQR (or LQI) with its motor-state observer (module docstring), saturated at the rotors.

    Works on a single state (12,) or a batch (N, 12), and runs in the simulator's compiled loop
    (``LAW_OBSERVER``, the same matrices: :meth:`LagDesign.law_matrices`) while its states fit there.
    ``linear_controller`` is its exact linearisation, observer and commands in flight included, so the
    report's loop is the loop that is flown. An LQI's integrators hold while a rotor saturates
    (conditional integration, ``anti_windup``), as the rigid-body LQI's do.

    Parameters
    ----------
    plant : Quadrotor
        Design model; its ``motor_time_constant`` is the lag designed for.
    equilibrium : Equilibrium
    spec : LQRSpec or LQISpec
        ``design_model: lag_augmented`` with a ``rate_hz``.
    delay_steps : int
        Computation delay the design expects [samples] (the study's ``simulation.delay_steps``).
    """

    def __init__(
        self,
        plant: Quadrotor,
        equilibrium: Equilibrium,
        spec: LQRSpec | LQISpec,
        *,
        delay_steps: int = 0,
        path: str = "controller",
    ) -> None:
        self.design = lag_design(plant, equilibrium, spec, delay_steps=delay_steps, path=path)
        super().__init__(plant, self.design.Kx, equilibrium, input=spec.input, rate_hz=spec.rate_hz)
        self.spec = spec
        self.anti_windup = isinstance(spec, LQISpec) and spec.anti_windup
        v = plant.vehicle
        # Back from rotor thrusts to the input channel, for the command the rotors were given.
        self._from_thrusts = v.mixer if spec.input == "wrench" else np.eye(v.n_rotors)
        As, Bs, Es, Cc, Dc = self.design.law_matrices()
        self._law = (As, Bs, Es, Cc, Dc)
        self._As_T, self._Bs_T, self._Es_T = As.T.copy(), Bs.T.copy(), Es.T.copy()
        self._Cc_T, self._Dc_T = Cc.T.copy(), Dc.T.copy()
        self.reset()

    def reset(self) -> None:
        self._s: np.ndarray | None = None
        self._held = 0

    def info(self) -> IntegratorInfo | None:
        """How many samples the LQI's integrators were held (None for the LQR)."""
        return IntegratorInfo(self._held) if self.design.Ki is not None else None

    def compiled_law(self) -> CompiledLaw | None:
        """The law for the simulator's compiled loop (``LAW_OBSERVER``), when its states fit there."""
        As, Bs, Es, Cc, Dc = self._law
        q = As.shape[0]
        if q > OBSERVER_STATES:
            return None
        n, m = self._to_thrusts.shape
        held = self.design.integral_slice
        h = held.stop - held.start if self.anti_windup else 0
        head = [n, m, q, held.start, h]
        # The law's products taken once (the layout in quadctl.controllers.compiled): the thrusts and the
        # state update from one product over [s, e] each sample, and the given command's part of the
        # update (E) applied only when a rotor was clipped.
        T, E = self._to_thrusts, Es @ self._from_thrusts
        thrusts = T @ np.hstack([Cc, Dc])
        G = np.zeros((observer_rows(n, q), q + 12))
        G[:n], G[n : n + q] = thrusts, np.hstack([As, Bs]) + E @ thrusts
        parts = [head, self._x_ref, self._f_ref, self._fmin, self._fmax, G.T, E]
        params = np.concatenate([np.asarray(a, dtype=float).ravel() for a in parts])
        return CompiledLaw(LAW_OBSERVER, params, counts_held=self.design.Ki is not None)

    def linear_controller(self) -> LinearController:
        return self.design.linear_controller(self.input)

    def design_model(self) -> LinearModel | None:
        """The discrete model over ``[dx, w, u in flight, xi]`` the gains were solved on."""
        return self.design.model

    def linear_gain(self) -> np.ndarray:
        """The gain over ``[dx, z, xi, u in flight]`` (see :meth:`LagDesign.linear_controller`)."""
        return self.linear_controller().gain

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        e = self.error(np.asarray(x, dtype=float))
        if self._s is None or self._s.shape[:-1] != e.shape[:-1]:
            self._s = np.zeros((*e.shape[:-1], self._As_T.shape[0]))
        du = _rows(self._s, self._Cc_T) + _rows(e, self._Dc_T)
        f = self._f_ref + _rows(du, self._to_thrusts.T)
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        given = _rows(sat - self._f_ref, self._from_thrusts.T)
        new = _rows(self._s, self._As_T) + _rows(e, self._Bs_T) + _rows(given, self._Es_T)
        if self.anti_windup:
            clipped = np.any(sat != f, axis=-1)
            held = self.design.integral_slice
            new[..., held] = np.where(clipped[..., None], self._s[..., held], new[..., held])
            self._held += int(np.sum(clipped))
        self._s = new
        return sat


#: The lag-aware LQI is the same law with the error integrators in its design (``type: lqi``).
LagAugmentedLQI = LagAugmentedLQR
