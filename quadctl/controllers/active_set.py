"""The MPC's QP solved exactly on an active set: a solver's guess polished, or the last step's set carried on.

For ``min 1/2 z'Hz + q'z`` s.t. ``l <= Az <= u`` with ``H`` and ``A`` fixed (the MPC's condensed QP, only
``q``, ``l``, ``u`` move with the state), the equality-constrained QP on a set of rows held at their
bounds has the closed form ``(A_a H^-1 A_a') nu = -A_a H^-1 q - b``, ``z = -H^-1 (q + A_a' nu)``. With
``A H^-1`` and ``A H^-1 A'`` computed once per QP (:class:`KKTSystem`), a set costs a Cholesky
factorisation of its rows' block and two products, compiled (:func:`_kkt`): where a constraint binds, the
median MPC step took 0.33 ms against sparse OSQP's 5.2 ms on the rigid-body problem of
``benchmarks/bench_mpc.py`` (docs/benchmarks.md). A point that meets the KKT conditions (feasible, every
multiplier of its side's sign) is the QP's optimum, by convexity, exactly to the linear solve's round-off, whoever
guessed the set; one that does not is corrected as a primal-dual active-set step does (Hintermüller, Ito
and Kunisch, SIAM J. Optim. 13, 2002) a bounded number of times, then given up (None), and the MPC asks
OSQP.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadctl._numba import compiled

__all__ = [
    "ACTIVE_SET_CHANGES",
    "ActiveSet",
    "KKTSystem",
    "guess_active_set",
    "polish_active_set",
    "solve_on_active_set",
]

#: Corrections of a guessed set tried before giving up on it (:func:`solve_on_active_set`).
ACTIVE_SET_CHANGES = 16
_LOWER, _UPPER = 1, 2


@dataclasses.dataclass(frozen=True, eq=False)
class ActiveSet:
    """Constraint rows held at a bound: ``rows`` (k,) and, per row, whether at its upper bound."""

    rows: np.ndarray
    upper: np.ndarray

    @staticmethod
    def empty() -> ActiveSet:
        return ActiveSet(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))

    def shifted(self, earlier: np.ndarray) -> ActiveSet:
        """The same constraints one sample on: each row's constraint a stage earlier (``earlier``, see
        :attr:`quadctl.controllers.mpc_qp.CondensedQP.earlier`); the first stage's rows leave the set."""
        to = earlier[self.rows]
        keep = to >= 0
        return ActiveSet(to[keep], self.upper[keep])


@dataclasses.dataclass(frozen=True, eq=False)
class KKTSystem:
    """The fixed part of a QP's KKT systems: ``Hinv`` = H^-1 (nz, nz), ``AH`` = A H^-1 (nc, nz) and
    ``M`` = A H^-1 A' (nc, nc)."""

    Hinv: np.ndarray
    AH: np.ndarray
    M: np.ndarray

    @staticmethod
    def build(Hinv: np.ndarray, A: np.ndarray) -> KKTSystem:
        AH = np.ascontiguousarray(A @ Hinv)
        M = AH @ A.T
        return KKTSystem(np.ascontiguousarray(Hinv), AH, np.ascontiguousarray(0.5 * (M + M.T)))


def solve_on_active_set(
    kkt: KKTSystem,
    q: np.ndarray,
    l: np.ndarray,
    u: np.ndarray,
    start: ActiveSet,
    changes: int = ACTIVE_SET_CHANGES,
) -> tuple[np.ndarray, ActiveSet] | None:
    """The solution ``z`` (nz,) of ``min 1/2 z'Hz + q'z, l <= Az <= u`` and its active set, from a guess
    ``start``; None when no set within ``changes`` corrections of it meets the KKT conditions (module
    docstring). Feasibility is judged to 1e-9 of each bound's scale, a multiplier's sign to 1e-12."""
    state = np.zeros(len(l), dtype=np.int8)
    state[start.rows] = np.where(start.upper, _UPPER, _LOWER)
    w = np.empty(kkt.Hinv.shape[0])
    if not _kkt(kkt.Hinv, kkt.AH, kkt.M, q, l, u, state, changes, w):
        return None
    rows = np.nonzero(state)[0]
    return w, ActiveSet(rows, state[rows] == _UPPER)


def guess_active_set(A: np.ndarray, l: np.ndarray, u: np.ndarray, z: np.ndarray, y: np.ndarray) -> ActiveSet:
    """The active set of an ADMM solution ``(z, y)`` as OSQP's polish guesses it (Stellato et al., *OSQP*,
    Math. Prog. Comp. 2020, sec. 5.2): row i is lower-active when ``A_i z - l_i < -y_i``, upper-active
    when ``u_i - A_i z < y_i``."""
    Az = A @ z
    lower = (Az - l) < -y
    upper = (u - Az) < y
    rows = np.nonzero(lower | upper)[0]
    return ActiveSet(rows, ~lower[rows])


def polish_active_set(
    kkt: KKTSystem, q: np.ndarray, A: np.ndarray, l: np.ndarray, u: np.ndarray, z: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, ActiveSet | None]:
    """Refine an ADMM solution ``(z, y)`` to the exact solution of its active set (:func:`guess_active_set`,
    corrected by :func:`solve_on_active_set`): that solution and the set, or ``z`` unchanged and None when
    no set near the guess meets the KKT conditions."""
    found = solve_on_active_set(kkt, q, l, u, guess_active_set(A, l, u, z, y))
    return (z, None) if found is None else found


@compiled
def _cholesky_solve(S: np.ndarray, b: np.ndarray, k: int, x: np.ndarray) -> bool:
    """``x[:k] = S^-1 b[:k]`` for the SPD ``S[:k, :k]`` given by its lower triangle (overwritten by its
    Cholesky factor); False when a pivot is not positive beyond round-off (dependent rows)."""
    for j in range(k):
        d = S[j, j]
        s = d
        for p in range(j):
            s -= S[j, p] * S[j, p]
        if not s > 1e-12 * max(d, 1e-300):
            return False
        S[j, j] = math.sqrt(s)
        for i in range(j + 1, k):
            v = S[i, j]
            for p in range(j):
                v -= S[i, p] * S[j, p]
            S[i, j] = v / S[j, j]
    for i in range(k):
        v = b[i]
        for p in range(i):
            v -= S[i, p] * x[p]
        x[i] = v / S[i, i]
    for i in range(k - 1, -1, -1):
        v = x[i]
        for p in range(i + 1, k):
            v -= S[p, i] * x[p]
        x[i] = v / S[i, i]
    return True


@compiled
def _kkt(
    Hinv: np.ndarray, AH: np.ndarray, M: np.ndarray, q: np.ndarray, l: np.ndarray, u: np.ndarray,
    state: np.ndarray, changes: int, w: np.ndarray,
) -> bool:  # fmt: skip
    """The primal-dual active-set iteration from ``state`` (per row 0 free, 1 at its lower bound, 2 at its
    upper bound; updated to the set found): True with the solution in ``w`` when a set meets the KKT
    conditions within ``changes`` corrections."""
    nc, nz = M.shape[0], Hinv.shape[0]
    Hq, AHq, Ac = np.empty(nz), np.empty(nc), np.empty(nc)
    tol = np.empty(nc)
    rows, nu, rhs = np.empty(nc, np.int64), np.empty(nc), np.empty(nc)
    # More active rows than unknowns are dependent (rank A_a H^-1 A_a' <= nz): such a set is refused
    # before its factorisation, so the factor never needs more than nz x nz.
    S = np.empty((min(nc, nz), min(nc, nz)))
    for j in range(nz):
        acc = 0.0
        for i in range(nz):
            acc += Hinv[j, i] * q[i]
        Hq[j] = acc
    for r in range(nc):
        acc = 0.0
        for i in range(nz):
            acc += AH[r, i] * q[i]
        AHq[r] = acc
        scale = 1.0
        if math.isfinite(l[r]):
            scale = max(scale, abs(l[r]))
        if math.isfinite(u[r]):
            scale = max(scale, abs(u[r]))
        tol[r] = 1e-9 * scale
    for _ in range(changes + 1):
        k = 0
        for r in range(nc):
            if state[r] != 0:
                rows[k] = r
                k += 1
        if k > nz:
            return False
        for a in range(k):
            ra = rows[a]
            rhs[a] = -AHq[ra] - (u[ra] if state[ra] == _UPPER else l[ra])
            for c in range(a + 1):
                S[a, c] = M[ra, rows[c]]
        if not _cholesky_solve(S, rhs, k, nu):
            return False
        done = True
        for r in range(nc):  # A z = -(A H^-1 q + M_a nu)
            acc = AHq[r]
            for a in range(k):
                acc += M[r, rows[a]] * nu[a]
            Ac[r] = -acc
            if not math.isfinite(Ac[r]):
                return False
        # Multipliers: negative on a lower bound, positive on an upper bound (OSQP's sign convention).
        for a in range(k):
            r = rows[a]
            if (state[r] == _UPPER and nu[a] < -1e-12) or (state[r] == _LOWER and nu[a] > 1e-12):
                state[r] = 0
                done = False
        for r in range(nc):
            if Ac[r] < l[r] - tol[r]:
                state[r] = _LOWER
                done = False
            elif Ac[r] > u[r] + tol[r]:
                state[r] = _UPPER
                done = False
        if done:
            for j in range(nz):
                acc = Hq[j]
                for a in range(k):
                    acc += AH[rows[a], j] * nu[a]
                w[j] = -acc
            return True
    return False
