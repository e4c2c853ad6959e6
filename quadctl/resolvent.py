"""A linear model's transfer at many points by a direct LU solve: ``-C (sI - A)^-1 B``, or in z.

The margins confirm the crossings their fast forms find with it (:mod:`quadctl.analysis.freqresp`), and a
cascade's design places each loop's crossover with it (:mod:`quadctl.controllers.cascade_design`): one
solve, in the model's own coordinates, for both. It sits under the controllers, beside the linearisation,
since a design reads it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadctl._numba import compiled, leaf

__all__ = ["direct_responses", "dense_solve", "SPARSE_FROM"]

#: States from which :func:`direct_responses` solves sparse where ``A`` is (a long delay's shift register).
SPARSE_FROM = 64


def direct_responses(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float | None, w: np.ndarray) -> np.ndarray:
    """``-C (sI - A)^-1 b`` at the frequencies ``w`` [rad/s] (``s = jw``, or ``z = e^{jw dt}`` for a sampled
    model), ``b`` the first column of ``B`` (N, k), for each row of ``C`` (p, N): shape (p, len(w)) complex.

    The model is solved in its own coordinates, and a sampled model's ``z I - A`` is formed as
    ``(z - 1) I + (I - A)`` with ``z - 1 = expm1(j w dt)`` to full relative accuracy: next to an integrator
    (z = 1) that keeps what a difference of two numbers near 1 loses.

    From ``SPARSE_FROM`` states, an ``A`` with at most a tenth of its entries nonzero is factored sparse
    (SuperLU, partial pivoting: the same coordinates and entries): a 100-sample delay's 420-state loop has
    1393 nonzeros, and its solves took a sixth of the dense ones' time, to 1.5e-14 of L (2026-12-21).
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    b = np.asarray(B, dtype=float)[:, 0]
    C = np.ascontiguousarray(np.asarray(C, dtype=float).reshape(-1, n))
    base = -A if dt is None else np.eye(n) - A
    w = np.asarray(w, dtype=float).ravel()
    # Elementwise as the scalar expressions 1j * x and expm1(1j * x * dt) compute it, to the last bit.
    shifts = 1j * w if dt is None else np.expm1(1j * w * dt)
    if n >= SPARSE_FROM and np.count_nonzero(A) <= 0.1 * n * n:
        solve, rhs = _sparse_solver(base), b.astype(complex)
        xs = [solve(shift, rhs) for shift in shifts.tolist()]
        return np.array([[-(row @ x) for x in xs] for row in C], dtype=complex).reshape(len(C), len(xs))
    # Compiled LU with partial pivoting of shift I + base, as LAPACK's: the few solves that confirm a
    # channel's crossings cost 0.25 ms in numpy's stacked call on the default's 24-state loops, most of
    # it the call and its arrays (2026-12-21). dense_solve factors s I - M, hence M = -base.
    return _direct_many(np.ascontiguousarray(-base), b[None, :].copy(), C, np.ascontiguousarray(shifts))


@compiled
def _direct_many(M0: np.ndarray, B: np.ndarray, C: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """``-C (shift I - M0)^-1 b`` (p, len(shifts)) at each of ``shifts``, ``B`` (1, n) holding b."""
    n, p = M0.shape[0], C.shape[0]
    M = np.empty((n, n), dtype=np.complex128)
    X = np.empty((n, 1), dtype=np.complex128)
    out = np.empty((p, shifts.shape[0]), dtype=np.complex128)
    for k in range(shifts.shape[0]):
        dense_solve(M0, shifts[k], B, M, X)
        for r in range(p):
            acc = 0.0 + 0.0j
            for i in range(n):
                acc += C[r, i] * X[i, 0]
            out[r, k] = -acc
    return out


def _sparse_solver(base: np.ndarray) -> Any:
    """``(shift, b) -> (shift I + base)^-1 b`` by SuperLU (``base`` as :func:`direct_responses` forms it)."""
    import scipy.sparse as sparse
    from scipy.sparse.linalg import splu

    eye = sparse.identity(base.shape[0], dtype=complex, format="csc")
    M0 = sparse.csc_matrix(base, dtype=complex)

    def solve(shift: complex, b: np.ndarray) -> np.ndarray:
        return np.asarray(splu((shift * eye + M0).tocsc()).solve(b))

    return solve


@leaf
def dense_solve(A: np.ndarray, s: complex, B: np.ndarray, M: np.ndarray, X: np.ndarray) -> None:
    """``X = (s I - A)^-1 B^T`` for the rows of ``B`` (m, n), by Gaussian elimination with partial
    pivoting in the scratch ``M`` (n, n) complex; ``X`` (n, m) complex."""
    n, m = A.shape[0], B.shape[0]
    for i in range(n):
        for k in range(n):
            M[i, k] = -A[i, k]
        M[i, i] += s
        for j in range(m):
            X[i, j] = B[j, i]
    for col in range(n):
        piv, best = col, abs(M[col, col])
        for i in range(col + 1, n):
            if abs(M[i, col]) > best:
                piv, best = i, abs(M[i, col])
        if piv != col:
            for k in range(n):
                M[col, k], M[piv, k] = M[piv, k], M[col, k]
            for j in range(m):
                X[col, j], X[piv, j] = X[piv, j], X[col, j]
        d = M[col, col]
        if d == 0:
            d = 1e-300
        for i in range(col + 1, n):
            f = M[i, col] / d
            if f != 0:
                for k in range(col + 1, n):
                    M[i, k] -= f * M[col, k]
                for j in range(m):
                    X[i, j] -= f * X[col, j]
    for i in range(n - 1, -1, -1):
        d = M[i, i]
        if d == 0:
            d = 1e-300
        for j in range(m):
            acc = X[i, j]
            for k in range(i + 1, n):
                acc -= M[i, k] * X[k, j]
            X[i, j] = acc / d
