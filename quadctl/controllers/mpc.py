"""Linear MPC about hover, solved with OSQP.

Formulation (chosen by measurement, see ``benchmarks/bench_mpc.py``): the
*condensed* QP over the input sequence ``U = [du_0 .. du_{N-1}]`` (plus one
slack per softened state group), with the predictions ``X = Phi dx0 + Gamma U``
eliminated. ``min 1/2 U' H U + (G dx0)' U`` subject to rotor-thrust bounds
through the mixer and tilt / velocity / body-rate bounds on the predicted
states. The QP is built once by the pure :func:`build_qp`; OSQP is set up once
and each step only updates the linear term and the bounds, warm-started from
the shifted previous plan.

Every solve's status is checked. **Fallback** when OSQP does not return
``solved`` (infeasible, iteration or time limit): apply the next input of the
last good plan (shifted plan) while one is left, otherwise the saturated LQR law
with the same weights. Each fallback is counted and reported by :meth:`MPC.info`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from quadctl.controllers.active_set import ActiveSet, KKTSystem, polish_active_set, solve_on_active_set
from quadctl.controllers.base import LinearController, StateFeedback
from quadctl.controllers.compiled import CompiledLaw
from quadctl.controllers.info import MPCInfo
from quadctl.controllers.lqr import design_lqr
from quadctl.controllers.mpc_qp import (
    ClosedLoopQP,
    CondensedQP,
    affine_optimum,
    build_qp,
    closed_loop_form,
    prediction_matrices,
)
from quadctl.controllers.spec import MPCSpec, TerminalP, _square, cross_weight, input_weight, state_weight
from quadctl.errors import ConfigError, DesignError, QuadctlError
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Equilibrium, Quadrotor

# The QP's names are re-exported: they were this module's before the QP got its own (mpc_qp).
__all__ = [
    "MPC", "CARRIED", "UNCONSTRAINED", "CondensedQP", "ClosedLoopQP", "build_qp", "closed_loop_form",
    "prediction_matrices", "reference_solution",
]  # fmt: skip


def reference_solution(qp: CondensedQP, dx0: np.ndarray, eps: float = 1e-12) -> np.ndarray | None:
    """This QP solved by OSQP to ``eps`` from scratch (no warm start, no transformation): the
    reference the MPC's accuracy is measured against. None when OSQP does not report it solved."""
    import osqp
    import scipy.sparse as sp

    lo, hi = qp.bounds(dx0)
    prob = osqp.OSQP()
    prob.setup(
        sp.triu(sp.csc_matrix(qp.H), format="csc"),
        qp.G @ dx0 + qp.h,
        sp.csc_matrix(qp.A),
        lo,
        hi,
        verbose=False,
        eps_abs=eps,
        eps_rel=eps,
        max_iter=1_000_000,
        polishing=False,
    )
    res = prob.solve(raise_error=False)
    return np.asarray(res.x) if res.info.status == "solved" else None


#: The status of a step whose unconstrained optimum met every constraint (no QP solved).
UNCONSTRAINED = "unconstrained optimum feasible (no QP solved)"


@dataclasses.dataclass(frozen=True)
class _Info:
    status: str = UNCONSTRAINED
    status_val: int = 0
    iter: int = 0
    solve_time: float = 0.0


#: The status of a step whose QP was solved on the last step's active set, carried one sample on.
CARRIED = "solved on the last step's active set (no OSQP iterations)"


@dataclasses.dataclass(frozen=True)
class _NoQP:
    """What :meth:`MPC.solve` returns in place of OSQP's result when OSQP did not run."""

    info: _Info = _Info()
    x: None = None
    y: None = None


_NO_QP = _NoQP()
_CARRIED = _NoQP(_Info(status=CARRIED))


@dataclasses.dataclass(frozen=True, eq=False)
class PredictionModel:
    """What the MPC predicts with: ``x[k+1] = Ad x[k] + Bd du[k]`` over its state (the 12-state first),
    the stage weight ``Q`` on that state, the 12-state linearisation, and for a model that carries the
    motors the map from its state to the motor thrusts' deviations, given the input map (None: none)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Q: np.ndarray
    lin: Any
    motors: Callable[[np.ndarray], np.ndarray] | None = None


def _terminal_cost(
    spec: MPCSpec, Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray, path: str
) -> np.ndarray:
    """The terminal weight: the DARE's solution (``dare``: then the unconstrained MPC is the DLQR), none,
    or the study's matrix."""
    import scipy.linalg

    n = Ad.shape[0]
    if spec.terminal == "dare":
        try:
            return np.asarray(scipy.linalg.solve_discrete_are(Ad, Bd, Q, R))
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError("mpc_terminal_cost", f"DARE for the MPC terminal cost failed: {exc}") from exc
    if spec.terminal == "none":
        return np.zeros((n, n))
    if isinstance(spec.terminal, TerminalP):
        if n != 12:
            raise ConfigError(f"{path}.terminal", "a given P is 12 x 12: a lag_augmented MPC takes 'dare' or 'none'")
        return _square(f"{path}.terminal.P", spec.terminal.P, 12, psd=True, pd=False)
    raise ConfigError(f"{path}.terminal", "must be 'dare', 'none' or {P: matrix}", spec.terminal)  # pragma: no cover


def _thrust_bounds(
    spec: MPCSpec, vmin: np.ndarray, vmax: np.ndarray, hover: np.ndarray, path: str
) -> tuple[np.ndarray, np.ndarray]:
    """The rotor-thrust bounds the MPC plans within [N]: the vehicle's, or the study's inside them."""
    fmin, fmax = vmin.copy(), vmax.copy()
    if spec.thrust_limits is not None:
        lo, hi = spec.thrust_limits
        if not (vmin[0] <= lo < hi <= vmax[0]):
            raise ConfigError(
                f"{path}.thrust_limits",
                f"must satisfy {vmin[0]:.4g} <= min < max <= {vmax[0]:.4g} N (the rotor limits)",
                list(spec.thrust_limits),
            )
        fmin, fmax = np.full_like(fmin, lo), np.full_like(fmax, hi)
    if np.any(hover <= fmin) or np.any(hover >= fmax):
        raise ConfigError(
            f"{path}.thrust_limits",
            f"exclude the hover thrust {hover.max():.4g} N: hover would be infeasible",
            list(spec.thrust_limits or ()),
        )
    return fmin, fmax


class MPC(StateFeedback):
    """Linear MPC at ``rate_hz`` on the ZOH hover model (single state only; no batch).

    ``linear_gain()`` is the unconstrained MPC gain (the dlqr gain when the
    terminal cost is the DARE solution); constraints are covered by simulation.
    """

    def __init__(self, plant: Quadrotor, equilibrium: Equilibrium, spec: MPCSpec, *, path: str = "controller") -> None:
        import osqp

        v = plant.vehicle
        m = 4 if spec.input == "wrench" else plant.n_inputs
        R = input_weight(spec, m, path)
        if cross_weight(spec, m, path) is not None:
            raise ConfigError(f"{path}.N", "cross weights are not supported by the MPC (use lqr)")
        model = self._prediction_model(plant, equilibrium, spec, path)
        Ad, Bd, Q = model.Ad, model.Bd, model.Q
        P = _terminal_cost(spec, Ad, Bd, Q, R, path)
        to_thrusts = v.mixer_inv if spec.input == "wrench" else np.eye(v.n_rotors)
        fmin, fmax = _thrust_bounds(spec, v.thrust_min, v.thrust_max, equilibrium.thrusts, path)
        Fe = equilibrium.thrusts
        groups: list[tuple[np.ndarray, float]] = []
        if spec.max_tilt_deg is not None:
            groups.append((np.array([3, 4]), math.radians(spec.max_tilt_deg)))
        if spec.max_velocity is not None:
            groups.append((np.array([6, 7, 8]), spec.max_velocity))
        if spec.max_body_rate is not None:
            groups.append((np.array([9, 10, 11]), spec.max_body_rate))
        outputs = [(model.motors(to_thrusts), fmin - Fe, fmax - Fe)] if model.motors is not None else []
        self.qp = build_qp(
            Ad,
            Bd,
            Q,
            R,
            P,
            spec.horizon,
            input_map=to_thrusts,
            input_lower=fmin - Fe,
            input_upper=fmax - Fe,
            state_groups=groups,
            soft_weight=None if spec.soft is None else spec.soft.weight,
            output_bounds=outputs,
        )
        K_mpc = self.qp.unconstrained_gain()
        super().__init__(plant, K_mpc[:, :12], equilibrium, input=spec.input, rate_hz=spec.rate_hz)
        self.K_full = K_mpc
        self.spec, self.Q, self.R, self.P, self.model = spec, Q, R, P, model.lin
        #: The model the MPC predicts with (the 12-state ZOH model, or one that carries the motors).
        self.prediction = model
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._fmin, self._fmax = fmin, fmax
        # LQR fallback with the same weights (its gain equals K_mpc when P is the DARE solution); it is
        # also the gain of the closed-loop paradigm OSQP solves in.
        self.K_lqr = design_lqr(Ad, Bd, Q, R, None, 1.0 / spec.rate_hz)
        self._lqr_Kt_T = (to_thrusts @ self.K_lqr).T.copy()
        self.cqp = closed_loop_form(self.qp, Ad, Bd, self.K_lqr)
        self._Hinv = np.linalg.inv(self.cqp.qp.H)
        self._kkt = KKTSystem.build(self._Hinv, self.cqp.qp.A)
        self._free = affine_optimum(self.cqp, self._Hinv)
        l, u = self.qp.bounds(np.zeros(Ad.shape[0]))
        if np.any(l > 1e-12) or np.any(u < -1e-12):
            raise DesignError(
                "mpc_feasibility", "the MPC constraints exclude the equilibrium itself (infeasible at x_e)"
            )
        self._new_solver()
        self.reset()

    def _prediction_model(
        self, plant: Quadrotor, equilibrium: Equilibrium, spec: MPCSpec, path: str
    ) -> PredictionModel:
        """The model the MPC predicts with: the rigid-body ZOH hover model (a subclass adds the motors)."""
        lin = linearize(plant, equilibrium, inputs=spec.input).discretize(spec.rate_hz)
        return PredictionModel(lin.A, lin.B, state_weight(spec, path), lin)

    def design_model(self) -> LinearModel | None:
        """The ZOH hover model the MPC predicts with, in the study's input channel."""
        return self.prediction.lin

    def _prediction_state(self, e: np.ndarray) -> np.ndarray:
        """The predicted model's initial state from the 12-state error ``e`` (here ``e`` itself)."""
        return e

    def _given(self, e: np.ndarray, thrusts: np.ndarray) -> None:
        """What the law keeps of the rotor thrusts it gave [N] (nothing here; an observer's update)."""

    def _new_solver(self) -> None:
        """Set OSQP up once for this QP (each step only updates it)."""
        import osqp
        import scipy.sparse as sp

        spec = self.spec
        qp = self.cqp.qp
        l, u = qp.bounds(np.zeros(qp.G.shape[1]))
        self._osqp = osqp.OSQP()
        self._osqp.setup(
            sp.triu(sp.csc_matrix(qp.H), format="csc"),
            qp.h.copy(),
            sp.csc_matrix(qp.A),
            l,
            u,
            verbose=False,
            eps_abs=spec.eps_abs,
            eps_rel=spec.eps_rel,
            max_iter=spec.max_iter,
            warm_starting=True,
            # OSQP 1.x's own polish prints to stdout whatever ``verbose`` says, which would corrupt
            # ``quadctl report --format json``; quadctl polishes the solution itself (polish_active_set).
            polishing=False,
            check_termination=spec.check_termination,
            **({} if spec.time_limit_s is None else {"time_limit": spec.time_limit_s}),
        )

    def _fresh(self) -> None:
        self._new_solver()
        self.reset()

    def compiled_law(self) -> CompiledLaw | None:
        """None: each MPC step is a QP solve, called from Python."""
        return None

    def reset(self) -> None:
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self._last: dict[str, Any] = {}  # the last step, for info()
        self.fallbacks = 0
        self.solves = 0
        self._by_kind = {"shifted_plan": 0, "lqr": 0}
        self._infeasible = 0
        self._max_solve_time = 0.0
        self.unconstrained = 0
        self.carried = 0
        self._active: ActiveSet | None = None
        nz = self.qp.H.shape[0]
        self._w = np.zeros(nz)
        self._warm: np.ndarray | None = None
        self._osqp.warm_start(x=self._w)

    def solve(self, dx0: np.ndarray) -> tuple[np.ndarray | None, Any]:
        """One QP solve for the deviation ``dx0``.

        Returns
        -------
        z : ndarray or None
            The input-space solution ``[U, slacks]`` of :attr:`qp` (None when OSQP did not solve).
        result : OSQP result
            Its ``x`` is in the closed-loop variables of :attr:`cqp`.
        """
        qp = self.cqp.qp
        # Where no constraint binds, the unconstrained optimum (the LQR move, c = 0, plus any slack
        # penalty's pull) is the QP's solution exactly, by convexity: check it and skip the solver.
        # Everything is affine in dx0, so the check is one product (precomputed: affine_optimum).
        free = self._free
        g = free.D @ dx0 + free.d1  # A w0 - L dx0: compared with the bounds' constant parts
        tol = 1e-9 * (1.0 + np.abs(g))
        if np.all(g >= qp.l0 - tol) and np.all(g <= qp.u0 + tol):
            self._w = free.W @ dx0 + free.w1
            self.unconstrained += 1
            self._active = None
            return free.Z @ dx0 + free.z1, _NO_QP
        l, u = qp.bounds(dx0)
        q = qp.G @ dx0 + qp.h
        # Where a constraint binds over several samples its active set mostly moves one stage on per
        # sample: that set, solved exactly and checked against the KKT conditions, is the QP's optimum
        # whenever it passes (by convexity), with no OSQP iteration. Else OSQP solves as before.
        if self._active is not None:
            found = solve_on_active_set(self._kkt, q, l, u, self._active.shifted(qp.earlier))
            if found is not None:
                self._w, self._active = found
                self.carried += 1
                return self.cqp.to_input_space(self._w, dx0), _CARRIED
            self._active = None  # OSQP's polished answer gives the next guess, or none if it fails
        self._osqp.update(q=q, l=l, u=u)
        if self._warm is not None:
            self._osqp.warm_start(x=self._warm)
            self._warm = None
        res = self._osqp.solve(raise_error=False)
        ok = res.info.status_val == self._solved and res.x is not None and np.all(np.isfinite(res.x))
        if not ok:
            return None, res
        w, self._active = res.x, None
        if self.spec.polishing:
            w, self._active = polish_active_set(self._kkt, q, qp.A, l, u, res.x, res.y)
        self._w = w
        return self.cqp.to_input_space(w, dx0), res

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            raise QuadctlError("the MPC runs one vehicle at a time: use simulate(), not simulate_batch()")
        t0 = time.perf_counter()
        e = self.error(x)
        dx0 = self._prediction_state(e)
        z, res = self.solve(dx0)
        m, N = self.qp.n_inputs, self.qp.horizon
        self.solves += 1
        if z is not None:
            U = z[: m * N].reshape(N, m)
            self._plan, self._plan_age = U, 0
            du = U[0]
            fallback = "none"
            # Warm start the next solve from the plan shifted by one sample (c = 0 appended: the
            # closed-loop paradigm's natural tail).
            nxt = self._w.copy()
            nxt[: m * (N - 1)] = self._w[m : m * N]
            nxt[m * (N - 1) : m * N] = 0.0
            self._warm = nxt  # given to OSQP before its next solve (none is needed while no constraint binds)
            f = self._f_ref + du @ self._to_thrusts.T
        else:
            self.fallbacks += 1
            self._plan_age += 1
            if "infeasible" in str(res.info.status):
                self._infeasible += 1
            if self._plan is not None and self._plan_age < N:
                fallback = "shifted_plan"
                f = self._f_ref + self._plan[self._plan_age] @ self._to_thrusts.T
            else:
                fallback = "lqr"
                f = self._f_ref - dx0 @ self._lqr_Kt_T
        out = np.minimum(np.maximum(f, self._fmin), self._fmax)
        self._given(e, out)
        if fallback != "none":
            self._by_kind[fallback] += 1
        self._max_solve_time = max(self._max_solve_time, float(res.info.solve_time))
        self._last = {
            "status": res.info.status,
            "iterations": int(res.info.iter),
            "solve_time": float(res.info.solve_time),
            "step_time": time.perf_counter() - t0,
            "fallback": fallback,
        }
        return out

    def info(self) -> MPCInfo:
        """The last step (OSQP status, iterations, solve and step time [s], fallback used) and the counts
        since :meth:`reset` (see :class:`~quadctl.controllers.info.MPCInfo`)."""
        return MPCInfo(
            **self._last,
            solves=self.solves,
            fallbacks=self.fallbacks,
            fallbacks_shifted_plan=self._by_kind["shifted_plan"],
            fallbacks_lqr=self._by_kind["lqr"],
            infeasible=self._infeasible,
            max_solve_time=self._max_solve_time,
            unconstrained=self.unconstrained,
            carried=self.carried,
        )

    def linear_controller(self) -> LinearController:
        return LinearController.static(self.K, 1.0 / self.spec.rate_hz, self.input)
