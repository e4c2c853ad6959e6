"""The MPC's quadratic program: condensed over the input sequence, rewritten in the closed-loop
paradigm, and its unconstrained optimum in closed form (its exact solution on an active set:
:mod:`quadctl.controllers.active_set`).

Pure functions of the hover model and the weights (numpy only); :mod:`quadctl.controllers.mpc` sets
OSQP up on them and runs the law.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

__all__ = [
    "AffineOptimum", "CondensedQP", "ClosedLoopQP", "affine_optimum", "build_qp", "closed_loop_form",
    "prediction_matrices",
]  # fmt: skip


@dataclasses.dataclass(frozen=True, eq=False)
class CondensedQP:
    """``min 1/2 z' H z + (G dx0 + h)' z`` s.t. ``l0 + L dx0 <= A z <= u0 + L dx0``, z = [U, slacks].

    Attributes
    ----------
    H : ndarray, shape (nz, nz)
    G : ndarray, shape (nz, n)
    h : ndarray, shape (nz,)
    A : ndarray, shape (nc, nz)
    l0, u0 : ndarray, shape (nc,)
    L : ndarray, shape (nc, n)
    n_inputs, horizon, n_slack : int
    earlier : ndarray of int, shape (nc,)
        Each row's constraint one prediction stage earlier (the row it becomes when the horizon moves on by
        one sample), -1 on the first stage's rows and on the slacks' own bounds.
    """

    H: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    l0: np.ndarray
    u0: np.ndarray
    L: np.ndarray
    n_inputs: int
    horizon: int
    n_slack: int
    earlier: np.ndarray

    def bounds(self, dx0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shift = self.L @ dx0
        return self.l0 + shift, self.u0 + shift

    def unconstrained_gain(self) -> np.ndarray:
        """K with ``du_0 = -K dx0`` when no constraint is active (m x n)."""
        m, nu = self.n_inputs, self.n_inputs * self.horizon
        return np.linalg.solve(self.H[:nu, :nu], self.G[:nu])[:m]


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``X = Phi dx0 + Gamma U`` with ``X = [dx_1 .. dx_N]``: Phi (N n, n), Gamma (N n, N m)."""
    n, m = Bd.shape
    Phi = np.zeros((N * n, n))
    Gam = np.zeros((N * n, N * m))
    Ak = np.eye(n)
    powers = [np.eye(n)]
    for k in range(N):
        Ak = Ad @ Ak
        Phi[k * n : (k + 1) * n] = Ak
        powers.append(Ak)
    for k in range(N):
        for j in range(k + 1):
            Gam[k * n : (k + 1) * n, j * m : (j + 1) * m] = powers[k - j] @ Bd
    return Phi, Gam


def build_qp(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P: np.ndarray,
    N: int,
    *,
    input_map: np.ndarray,
    input_lower: np.ndarray,
    input_upper: np.ndarray,
    state_groups: Sequence[tuple[np.ndarray, float]] = (),
    soft_weight: float | None = None,
    output_bounds: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]] = (),
) -> CondensedQP:
    """Condensed MPC QP (pure function).

    Parameters
    ----------
    Ad, Bd : ndarray
        Discrete model (n x n, n x m) in deviation coordinates.
    Q, R, P : ndarray
        Stage state, stage input and terminal weights.
    N : int
        Horizon.
    input_map : ndarray, shape (r, m)
        Rotor-thrust deviations ``dF = input_map @ du`` (mixer inverse for the wrench).
    input_lower, input_upper : ndarray, shape (r,)
        Bounds on ``dF`` (rotor limits minus hover thrusts) [N].
    state_groups : list of (indices, limit)
        ``|dx_k[i]| <= limit`` for k = 1..N and each i in indices.
    soft_weight : float, optional
        Soften the state bounds: one slack per group, cost ``w (s^2 + s)``.
    output_bounds : list of (C, lower, upper)
        Hard bounds ``lower <= C x_k <= upper`` for k = 1..N, ``C`` (r, n): e.g. the predicted motor
        thrusts of a model that carries the motor lag.
    """
    n, m = Bd.shape
    Phi, Gam = prediction_matrices(Ad, Bd, N)
    Qbar = np.kron(np.eye(N), Q)
    Qbar[-n:, -n:] = P
    Rbar = np.kron(np.eye(N), R)
    nu = N * m
    ns = len(state_groups) if soft_weight is not None else 0
    weight = 0.0 if soft_weight is None else soft_weight
    H = np.zeros((nu + ns, nu + ns))
    H[:nu, :nu] = 2.0 * (Gam.T @ Qbar @ Gam + Rbar)
    H = 0.5 * (H + H.T)
    G = np.zeros((nu + ns, n))
    G[:nu] = 2.0 * Gam.T @ Qbar @ Phi
    h = np.zeros(nu + ns)
    if ns:
        H[nu:, nu:] = 2.0 * weight * np.eye(ns)
        h[nu:] = weight
    rows, lo, up, Lrows = [], [], [], []
    staged: list[int] = []  # rows per stage of each block stacked over the N stages, in order
    r = input_map.shape[0]
    staged.append(r)
    for k in range(N):
        blk = np.zeros((r, nu + ns))
        blk[:, k * m : (k + 1) * m] = input_map
        rows.append(blk)
        lo.append(input_lower)
        up.append(input_upper)
        Lrows.append(np.zeros((r, n)))
    for gi, (idx, lim) in enumerate(state_groups):
        idx = np.asarray(idx)
        sel = np.concatenate([k * n + idx for k in range(N)])
        SG, SP = Gam[sel], Phi[sel]
        blk = np.zeros((len(sel), nu + ns))
        blk[:, :nu] = SG
        staged += [len(idx)] * (2 if ns else 1)
        if ns:
            # dx - s <= lim and dx + s >= -lim, each one-sided.
            up_blk, lo_blk = blk.copy(), blk.copy()
            up_blk[:, nu + gi] = -1.0
            lo_blk[:, nu + gi] = 1.0
            rows += [up_blk, lo_blk]
            lo += [np.full(len(sel), -np.inf), np.full(len(sel), -lim)]
            up += [np.full(len(sel), lim), np.full(len(sel), np.inf)]
            Lrows += [-SP, -SP]
        else:
            rows.append(blk)
            lo.append(np.full(len(sel), -lim))
            up.append(np.full(len(sel), lim))
            Lrows.append(-SP)
    for C, lo_c, up_c in output_bounds:
        C = np.asarray(C, dtype=float)
        staged.append(C.shape[0])
        for k in range(N):
            rows_k = slice(k * n, (k + 1) * n)
            blk = np.zeros((C.shape[0], nu + ns))
            blk[:, :nu] = C @ Gam[rows_k]
            rows.append(blk)
            lo.append(np.asarray(lo_c, dtype=float))
            up.append(np.asarray(up_c, dtype=float))
            Lrows.append(-C @ Phi[rows_k])
    if ns:
        blk = np.zeros((ns, nu + ns))
        blk[:, nu:] = np.eye(ns)
        rows.append(blk)
        lo.append(np.zeros(ns))
        up.append(np.full(ns, np.inf))
        Lrows.append(np.zeros((ns, n)))
    return CondensedQP(
        H=H,
        G=G,
        h=h,
        A=np.vstack(rows),
        l0=np.concatenate(lo),
        u0=np.concatenate(up),
        L=np.vstack(Lrows),
        n_inputs=m,
        horizon=N,
        n_slack=ns,
        earlier=_earlier_rows(staged, N, ns),
    )


def _earlier_rows(staged: Sequence[int], N: int, ns: int) -> np.ndarray:
    """:attr:`CondensedQP.earlier` for blocks of ``staged[b]`` rows per stage over ``N`` stages, then ``ns``
    stage-less rows."""
    out = []
    at = 0
    for per in staged:
        block = np.arange(N * per) + at
        out.append(np.where(block - at >= per, block - per, -1))
        at += N * per
    out.append(np.full(ns, -1))
    return np.concatenate(out).astype(np.int64)


@dataclasses.dataclass(frozen=True, eq=False)
class ClosedLoopQP:
    """The condensed QP in the closed-loop paradigm: ``U = T (S w) + F dx0`` with ``w`` what OSQP solves for.

    The inputs are written ``u_k = -K x_k + c_k`` along the prediction (K a stabilising LQR gain),
    so ``c = 0`` is the LQR law. With K the gain of the DARE terminal cost the unconstrained optimum
    is exactly ``c = 0`` and the Hessian is block-diagonal (Rossiter, *Model-Based Predictive
    Control*, 2003, ch. 4; Kouvaritakis and Cannon 2016): near hover, where no constraint is active,
    the first move is the exact LQR move whatever the solver tolerance, because OSQP only has to
    return (close to) zero. ``S`` is a diagonal Jacobi scaling (unit Hessian diagonal).

    Attributes
    ----------
    qp : CondensedQP
        The QP in ``w`` (same constraint rows as the input-space QP).
    T : ndarray, shape (nz, nz)
        Block lower-triangular map of ``c`` (and slacks) to ``U`` (and slacks).
    F : ndarray, shape (nz, n)
        Map of ``dx0`` to ``U`` (zero on the slacks).
    S : ndarray, shape (nz,)
        Variable scaling, ``c = S w``.
    """

    qp: CondensedQP
    T: np.ndarray
    F: np.ndarray
    S: np.ndarray

    def to_input_space(self, w: np.ndarray, dx0: np.ndarray) -> np.ndarray:
        """The input-space solution ``z = [U, slacks]`` of a solution ``w``."""
        return self.T @ (self.S * w) + self.F @ dx0


def closed_loop_form(qp: CondensedQP, Ad: np.ndarray, Bd: np.ndarray, K: np.ndarray) -> ClosedLoopQP:
    """Rewrite an input-space condensed QP in the variables ``c_k = u_k + K x_k`` (pure function).

    Along the prediction ``x_{k+1} = (A - B K) x_k + B c_k``, so ``u_k = -K Acl^k dx0 - K sum_{j<k}
    Acl^(k-1-j) B c_j + c_k``: ``U = T c + F dx0``. Cost and constraints follow by substitution:
    ``H_c = T' H T``, ``G_c = T' (H F + G)``, ``A_c = A T``, ``L_c = L - A F``.
    """
    n, m = Bd.shape
    N = qp.horizon
    nz = qp.H.shape[0]
    Acl = Ad - Bd @ K
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(Acl @ powers[-1])
    T = np.eye(nz)
    F = np.zeros((nz, n))
    for k in range(N):
        F[k * m : (k + 1) * m] = -K @ powers[k]
        for j in range(k):
            T[k * m : (k + 1) * m, j * m : (j + 1) * m] = -K @ powers[k - 1 - j] @ Bd
    Hc = T.T @ qp.H @ T
    Hc = 0.5 * (Hc + Hc.T)
    S = 1.0 / np.sqrt(np.maximum(np.diag(Hc), 1e-300))
    Hs = Hc * np.outer(S, S)
    Gs = S[:, None] * (T.T @ (qp.H @ F + qp.G))
    hs = S * (T.T @ qp.h)
    As = (qp.A @ T) * S[None, :]
    transformed = CondensedQP(
        H=0.5 * (Hs + Hs.T),
        G=Gs,
        h=hs,
        A=As,
        l0=qp.l0,
        u0=qp.u0,
        L=qp.L - qp.A @ F,
        n_inputs=m,
        horizon=N,
        n_slack=qp.n_slack,
        earlier=qp.earlier,
    )
    return ClosedLoopQP(qp=transformed, T=T, F=F, S=S)


@dataclasses.dataclass(frozen=True, eq=False)
class AffineOptimum:
    """The unconstrained optimum of a :class:`ClosedLoopQP` as affine maps of ``dx0`` (n states).

    Attributes
    ----------
    W, w1 : ndarray, shapes (nz, n), (nz,)
        The optimum ``w0 = W dx0 + w1`` in the QP's variables.
    D, d1 : ndarray, shapes (nc, n), (nc,)
        Its constraint rows less their bounds' ``dx0`` shift, ``A w0 - L dx0 = D dx0 + d1``: the
        optimum is feasible when they lie within ``[l0, u0]``.
    Z, z1 : ndarray, shapes (nz, n), (nz,)
        The input-space solution ``z0 = Z dx0 + z1``.
    """

    W: np.ndarray
    w1: np.ndarray
    D: np.ndarray
    d1: np.ndarray
    Z: np.ndarray
    z1: np.ndarray


def affine_optimum(cqp: ClosedLoopQP, Hinv: np.ndarray) -> AffineOptimum:
    """The unconstrained optimum of ``cqp`` (``Hinv``: the inverse of its Hessian) as affine maps of ``dx0``,
    with its slacks at 0.

    A soft constraint's slack costs ``w (s^2 + s)`` and is bounded ``s >= 0``; it is decoupled from the
    inputs in the Hessian (the closed-loop transform leaves the slacks alone). Its own minimum, s = -1/2,
    is infeasible, so the optimum over ``s >= 0`` is s = 0: with the slacks there, the inputs' free optimum
    is the QP's solution whenever it meets every constraint (before, a negative slack failed every check
    and a soft MPC always called the solver).
    """
    qp = cqp.qp
    W, w1 = -Hinv @ qp.G, -Hinv @ qp.h
    nu = qp.n_inputs * qp.horizon
    W[nu:], w1[nu:] = 0.0, 0.0
    D, d1 = qp.A @ W - qp.L, qp.A @ w1
    TS = cqp.T * cqp.S[None, :]
    return AffineOptimum(W, w1, D, d1, TS @ W + cqp.F, TS @ w1)
