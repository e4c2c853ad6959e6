"""LQR and LQI about hover.

Continuous designs solve the continuous algebraic Riccati equation on the
linearised plant; with ``rate_hz`` the design is discrete, the discrete Riccati
equation on the zero-order-hold model, and the controller runs at that rate.
Both come straight from ``scipy.linalg.solve_continuous_are`` /
``solve_discrete_are`` (the same numbers as ``control.lqr`` / ``control.dlqr``,
which call the same solvers; ``tests/test_controllers.py`` shows the equality),
so a design does not pay python-control's import time. LQI augments the plant with the integrals of the
x, y, z and yaw errors and freezes them while a rotor saturates (conditional
integration anti-windup).
"""

from __future__ import annotations

import numpy as np

from quadctl.controllers.base import Integrator, LinearController, StateFeedback
from quadctl.controllers.compiled import CompiledLaw
from quadctl.controllers.info import IntegratorInfo
from quadctl.controllers.spec import LQISpec, LQRSpec, cross_weight, input_weight, integral_weights, state_weight
from quadctl.errors import DesignError
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Equilibrium, InputKind, Quadrotor

__all__ = ["LQR", "LQI", "design_lqr", "INTEGRATED", "INTEGRAL_NAMES"]

#: States whose errors LQI integrates: x, y, z, yaw.
INTEGRATED = (0, 1, 2, 5)
#: Their integrals' names, as the law's states and the design model's.
INTEGRAL_NAMES = ("int_x", "int_y", "int_z", "int_psi")


def design_lqr(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, N: np.ndarray | None = None, dt: float | None = None
) -> np.ndarray:
    """Optimal gain K for ``u = -K x`` (continuous for ``dt`` None, else discrete).

    ``K = R^-1 (B' P + N')`` (continuous) or ``K = (R + B' P B)^-1 (B' P A + N')`` (discrete), with P
    the stabilising solution of the algebraic Riccati equation.

    Raises
    ------
    DesignError
        When the Riccati equation has no stabilising solution (e.g. (A, B) not
        stabilisable, or an unweighted mode on the imaginary axis), with the
        cause chained; or when the closed loop is not asymptotically stable.
    """
    import scipy.linalg

    Ncross = np.zeros(B.shape) if N is None else np.asarray(N, dtype=float)
    try:
        if dt is None:
            P = scipy.linalg.solve_continuous_are(A, B, Q, R, s=Ncross)
            K = np.linalg.solve(R, B.T @ P + Ncross.T)
        else:
            P = scipy.linalg.solve_discrete_are(A, B, Q, R, s=Ncross)
            K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + Ncross.T)
    except (np.linalg.LinAlgError, ValueError) as exc:  # scipy's ways of saying "no stabilising solution"
        raise DesignError(
            "riccati",
            f"LQR design failed: {exc}. Check that every mode is weighted in Q (the hover plant is 12 "
            "integrators, so a zero weight on a position or yaw leaves a mode on the imaginary axis)",
        ) from exc
    K = np.asarray(K, dtype=float)
    if not np.all(np.isfinite(K)):
        raise DesignError("riccati", "LQR design returned a non-finite gain")
    # An unweighted (undetectable) mode is left where it was: on the stability boundary for hover.
    ev = np.linalg.eigvals(A - B @ K)
    margin = float(ev.real.max()) if dt is None else float(np.abs(ev).max()) - 1.0
    if margin > -1e-9:
        raise DesignError(
            "closed_loop",
            f"LQR closed loop is not asymptotically stable (max {'Re' if dt is None else '|z| - 1'} = {margin:.3g}): "
            "some mode is not weighted in Q (every hover state is an integrator, so each needs a weight, "
            "directly or through the states it drives)",
        )
    return K


def _design_model(plant: Quadrotor, eq: Equilibrium, input: InputKind, rate_hz: float | None) -> LinearModel:
    lin = linearize(plant, eq, inputs=input)
    return lin if rate_hz is None else lin.discretize(rate_hz)


class LQR(StateFeedback):
    """Linear-quadratic regulator about hover, saturated at the rotor limits.

    Parameters
    ----------
    plant : Quadrotor
        Design model.
    equilibrium : Equilibrium
    spec : LQRSpec
        Weights, rate and input channel.
    """

    def __init__(self, plant: Quadrotor, equilibrium: Equilibrium, spec: LQRSpec, *, path: str = "controller") -> None:
        m = 4 if spec.input == "wrench" else plant.n_inputs
        self.Q = state_weight(spec, path)
        self.R = input_weight(spec, m, path)
        self.N = cross_weight(spec, m, path)
        self.model = _design_model(plant, equilibrium, spec.input, spec.rate_hz)
        K = design_lqr(self.model.A, self.model.B, self.Q, self.R, self.N, self.model.dt)
        super().__init__(plant, K, equilibrium, input=spec.input, rate_hz=spec.rate_hz)
        self.spec = spec

    def design_model(self) -> LinearModel:
        """The hover model in the study's input channel (ZOH at ``rate_hz`` for a discrete design)."""
        return self.model


class LQI(StateFeedback):
    """LQR with integral action on the x, y, z and yaw errors.

    The 16-state design model is ``[dx; xi]`` with ``xi' = C dx`` (continuous)
    or ``xi[k+1] = xi[k] + dt C dx[k]`` (discrete), C selecting x, y, z, yaw.
    The law is ``du = -Kx dx - Ki xi``. While any rotor is saturated the
    integrators hold (conditional-integration anti-windup). Works on a batch of
    states: the integrator state then has shape (N, 4).
    """

    def __init__(self, plant: Quadrotor, equilibrium: Equilibrium, spec: LQISpec, *, path: str = "controller") -> None:
        m = 4 if spec.input == "wrench" else plant.n_inputs
        Q = state_weight(spec, path)
        qi = integral_weights(spec, path)
        self.Q = np.zeros((16, 16))
        self.Q[:12, :12] = Q
        self.Q[12:, 12:] = np.diag(qi)
        self.R = input_weight(spec, m, path)
        N = cross_weight(spec, m, path)
        self.N = None if N is None else np.vstack([N, np.zeros((4, m))])
        self.model = _design_model(plant, equilibrium, spec.input, spec.rate_hz)
        C = np.zeros((4, 12))
        C[np.arange(4), INTEGRATED] = 1.0
        self.C = C
        A = np.zeros((16, 16))
        A[:12, :12] = self.model.A
        B = np.zeros((16, m))
        B[:12] = self.model.B
        A[12:, 12:], A[12:, :12] = self._integrator_matrices()
        K = design_lqr(A, B, self.Q, self.R, self.N, self.model.dt)
        self._design_model = self.model.augmented(A, B, INTEGRAL_NAMES)
        super().__init__(plant, K[:, :12], equilibrium, input=spec.input, rate_hz=spec.rate_hz)
        self.Ki = K[:, 12:]
        self._Ki_T = (self._to_thrusts @ self.Ki).T.copy()
        self.anti_windup = spec.anti_windup
        self.spec = spec
        self._int = Integrator(spec.rate_hz)
        self._held = 0

    def reset(self) -> None:
        self._int.reset()
        self._held = 0

    def _fresh(self) -> None:
        self._int = Integrator(self.rate_hz)
        self.reset()

    def compiled_law(self) -> CompiledLaw | None:
        """The LQI law with its integrators and anti-windup (see :mod:`quadctl.controllers.compiled`)."""
        return self._feedback_law(self._Ki_T.T, self.anti_windup)

    @property
    def integrator(self) -> np.ndarray | None:
        """Current integrals of the x, y, z, yaw errors (x - x_ref) [m s, rad s]."""
        return None if self._int.value is None else self._int.value.copy()

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        e = self.error(np.asarray(x, dtype=float))
        ei = e[..., list(INTEGRATED)]
        xi = self._int.before(t, ei.shape)
        f = self._f_ref - e @ self._Kt_T - xi @ self._Ki_T
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        clipped = np.any(sat != f, axis=-1) if self.anti_windup else np.zeros(f.shape[:-1], dtype=bool)
        self._held += int(np.sum(clipped))
        self._int.after(t, ei, ~clipped)
        return sat

    def design_model(self) -> LinearModel:
        """The 16-state model ``[dx, xi]`` the gain was solved on, in the study's input channel."""
        return self._design_model

    def _integrator_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Ac, Bc)`` of the error integrators: ``xi' = C dx`` or ``xi[k+1] = xi[k] + dt C dx[k]``."""
        dt = self.model.dt
        if dt is None:
            return np.zeros((4, 4)), self.C
        return np.eye(4), dt * self.C

    def linear_controller(self) -> LinearController:
        Ac, Bc = self._integrator_matrices()
        return LinearController(Ac, Bc, -self.Ki, -self.K, self.model.dt, self.input, INTEGRAL_NAMES)

    def linear_gain(self) -> np.ndarray:
        """``[Kx, Ki]`` (m x 16) over ``[dx, xi]``."""
        return self.linear_controller().gain

    def info(self) -> IntegratorInfo:
        return IntegratorInfo(self._held)
