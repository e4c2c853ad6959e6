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
    x = x0.copy()
    y = np.empty(n)
    for i in range(k):
        if i > 0:
            for r in range(n):
                acc = 0.0
                for c in range(n):
                    acc += E[r, c] * x[c]
                y[r] = acc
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
