"""The orbit of a linear recurrence ``x[i] = E x[i - 1]``, compiled: the linear predictions of a step
and the tail past a run (:mod:`quadctl.analysis.verification`) follow a 16- to 40-state loop for
thousands of samples, which one numpy product per sample made the report's largest cost (6 ms per
step on the default study's 24 states)."""

from __future__ import annotations

import numpy as np

from quadctl._numba import compiled

__all__ = ["orbit", "orbit_of"]


@compiled
def _orbit(E: np.ndarray, x0: np.ndarray, k: int, index: int) -> np.ndarray:
    n = x0.shape[0]
    width = n if index < 0 else 1
    out = np.empty((k, width))
    # E x as a sum of E's columns, each a contiguous row of E^T: the inner loop runs over the rows of
    # y, independent of each other, so it compiles to vector instructions, and each y[r] still adds its
    # terms in column order, so the sums are those of the row-by-row dot products, bit for bit. A
    # 4000-sample orbit of 24 states took 0.46 ms here against 3.4 ms as dot products (2026-12-21).
    Et = np.ascontiguousarray(E.T)
    x = x0.copy()
    y = np.empty(n)
    for i in range(k):
        if i > 0:
            y[:] = 0.0
            for c in range(n):
                xc = x[c]
                for r in range(n):
                    y[r] += Et[c, r] * xc
            x, y = y, x
        if index < 0:
            out[i] = x
        else:
            out[i, 0] = x[index]
    return out


def orbit(E: np.ndarray, x0: np.ndarray, k: int) -> np.ndarray:
    """``[x0, E x0, E^2 x0, ...]``, ``k`` rows of shape (n,): the (k, n) states."""
    return _orbit(np.ascontiguousarray(E, dtype=float), np.ascontiguousarray(x0, dtype=float), int(k), -1)


def orbit_of(E: np.ndarray, x0: np.ndarray, k: int, index: int) -> np.ndarray:
    """State ``index`` of ``E x0, E^2 x0, ..., E^k x0`` (k,): the orbit after ``x0``, one component."""
    E = np.ascontiguousarray(E, dtype=float)
    x1 = E @ np.asarray(x0, dtype=float)
    return _orbit(E, x1, int(k), int(index))[:, 0]
