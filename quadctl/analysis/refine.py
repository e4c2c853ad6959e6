"""Scalar refinement on a bracket, compiled: a root of a sign change, the maximum of a peak.

The margin sweep brackets every crossing and the disk-margin peak on a dense
grid; these two refine them. They run compiled, inside the loop that evaluates
the loop transfer: called from Python, each evaluation's call overhead is many
times its arithmetic, and the refinement became a large share of a sweep
sample's time. (They are also why ``scipy.optimize`` is not imported: its
import alone costs more than the whole analysis of a study.)

Both use *reverse communication*, as ARPACK or MINPACK's ``hybrd`` do: the
caller owns the objective and evaluates it where the solver asks, so the
solver needs no function argument (numba cannot cache a compiled function that
takes or names another as a value). The state is a float array of
:data:`STATE` entries; :func:`bracketed_root` and :func:`bracketed_max` drive
them for a Python callable. ``tests/test_pipeline.py`` checks both against
``scipy.optimize.brentq`` and ``minimize_scalar``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from quadctl._numba import leaf

__all__ = [
    "STATE",
    "root_start",
    "root_update",
    "peak_start",
    "peak_update",
    "root_point",
    "peak_probes",
    "peak_asked",
    "peak_value",
    "peak_best",
    "bracketed_root",
    "bracketed_max",
    "MAX_ITER",
]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: Length of a solver's state array.
STATE = 8
#: Evaluations a driver allows beyond the first ones (the bracket shrinks long before).
MAX_ITER = 200
# State layout. Root: a, b, f(a), f(b), side, x (the point asked for, then the root), xtol, rtol.
# Peak: a, b, c, d, f(c), f(d), the point asked for, xtol.
_A, _B, _FA, _FB, _SIDE, _X, _XTOL, _RTOL = range(8)
_C, _D, _FC, _FD, _ASK, _PTOL = 2, 3, 4, 5, 6, 7


@leaf
def _falsi(st: np.ndarray) -> None:
    """The next regula falsi point of the bracket, or its midpoint when that falls outside."""
    a, b, fa, fb = st[_A], st[_B], st[_FA], st[_FB]
    x = (a * fb - b * fa) / (fb - fa)
    if not (min(a, b) < x < max(a, b)):
        x = 0.5 * (a + b)
    st[_X] = x


@leaf
def root_start(st: np.ndarray, a: float, fa: float, b: float, fb: float, xtol: float, rtol: float) -> bool:
    """Start the search for a root in ``[a, b]`` from ``f(a)``, ``f(b)`` (Illinois regula falsi).

    Returns True when the answer is already known (an end is a root, or the signs agree: NaN), in
    :func:`root_point`; else the caller evaluates ``f`` at :func:`root_point` and calls :func:`root_update`.
    Stops when the bracket is below ``xtol + rtol |x|`` or ``f`` is exactly zero.
    """
    st[_A], st[_B], st[_FA], st[_FB], st[_SIDE], st[_XTOL], st[_RTOL] = a, b, fa, fb, 0.0, xtol, rtol
    if fa == 0.0:
        st[_X] = a
        return True
    if fb == 0.0:
        st[_X] = b
        return True
    if (fa > 0) == (fb > 0):
        st[_X] = math.nan
        return True
    _falsi(st)
    return False


@leaf
def root_update(st: np.ndarray, fx: float) -> bool:
    """Take ``fx``, the objective at :func:`root_point`; True when that point is the root, else it is the next one.

    The Illinois modification halves the weight of an end that is kept twice in a row, which gives
    superlinear convergence without regula falsi's stalling; the root stays bracketed throughout.
    """
    x = st[_X]
    tol = st[_XTOL] + st[_RTOL] * abs(x)
    if fx == 0.0 or abs(st[_B] - st[_A]) <= tol:
        return True
    if (fx > 0) == (st[_FB] > 0):
        st[_B], st[_FB] = x, fx
        if st[_SIDE] == -1.0:
            st[_FA] *= 0.5
        st[_SIDE] = -1.0
    else:
        st[_A], st[_FA] = x, fx
        if st[_SIDE] == 1.0:
            st[_FB] *= 0.5
        st[_SIDE] = 1.0
    if abs(st[_B] - st[_A]) <= tol:
        return True
    _falsi(st)
    return False


@leaf
def peak_start(st: np.ndarray, a: float, b: float, xtol: float) -> None:
    """Start a golden-section search for the maximum of a unimodal ``f`` on ``[a, b]``.

    The caller evaluates ``f`` at the two interior points :func:`peak_probes` and passes the values to
    :func:`peak_update`, once.
    """
    st[_A], st[_B], st[_PTOL], st[_ASK] = a, b, xtol, math.nan
    st[_C] = b - _GOLDEN * (b - a)
    st[_D] = a + _GOLDEN * (b - a)


@leaf
def peak_update(st: np.ndarray, fc: float, fd: float) -> bool:
    """Take the objective at the points asked for; True when the bracket is below ``xtol (1 + |x|)``
    (the maximum is then :func:`peak_value`), else the caller evaluates ``f`` at :func:`peak_asked` and
    calls again with that value as both arguments.

    The bracket shrinks by the golden ratio each step.
    """
    if math.isnan(st[_ASK]):
        st[_FC], st[_FD] = fc, fd
    elif st[_ASK] == st[_C]:
        st[_FC] = fc
    else:
        st[_FD] = fd
    a, b, c, d = st[_A], st[_B], st[_C], st[_D]
    if abs(b - a) <= st[_PTOL] * (1.0 + abs(c)):
        return True
    if st[_FC] >= st[_FD]:
        st[_B], st[_D], st[_FD] = d, c, st[_FC]
        st[_C] = st[_B] - _GOLDEN * (st[_B] - a)
        st[_ASK] = st[_C]
    else:
        st[_A], st[_C], st[_FC] = c, d, st[_FD]
        st[_D] = st[_A] + _GOLDEN * (b - st[_A])
        st[_ASK] = st[_D]
    return False


@leaf
def root_point(st: np.ndarray) -> float:
    """Where a root search asks for the objective next; once done, the root (NaN: no sign change)."""
    return st[_X]


@leaf
def peak_probes(st: np.ndarray) -> tuple[float, float]:
    """The two interior points a peak search asks for first (after :func:`peak_start`)."""
    return st[_C], st[_D]


@leaf
def peak_asked(st: np.ndarray) -> float:
    """Where a peak search asks for the objective next."""
    return st[_ASK]


@leaf
def peak_value(st: np.ndarray) -> float:
    """The largest objective value a peak search has seen at its interior points."""
    return max(st[_FC], st[_FD])


@leaf
def peak_best(st: np.ndarray) -> tuple[float, float]:
    """``(x, f(x))`` of the larger of a peak search's interior points (once done: the maximum)."""
    return (st[_C], st[_FC]) if st[_FC] >= st[_FD] else (st[_D], st[_FD])


def bracketed_root(
    f: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-14, rtol: float = 1e-13
) -> float:
    """A root of the Python callable ``f`` in ``[a, b]`` where ``f(a)`` and ``f(b)`` differ in sign
    (:func:`root_start`).

    Raises
    ------
    ValueError
        When ``f(a)`` and ``f(b)`` have the same sign.
    """
    st = np.zeros(STATE)
    fa, fb = f(a), f(b)
    done = root_start(st, a, fa, b, fb, xtol, rtol)
    if done and math.isnan(root_point(st)):
        raise ValueError("f(a) and f(b) must differ in sign")
    for _ in range(MAX_ITER):
        if done:
            break
        done = root_update(st, f(float(root_point(st))))
    return float(root_point(st))


def bracketed_max(f: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-12) -> tuple[float, float]:
    """``(x, f(x))`` at the maximum of a unimodal Python callable ``f`` on ``[a, b]`` (:func:`peak_start`)."""
    st = np.zeros(STATE)
    peak_start(st, a, b, xtol)
    c, d = peak_probes(st)
    done = peak_update(st, f(float(c)), f(float(d)))
    while not done:
        fx = f(float(peak_asked(st)))
        done = peak_update(st, fx, fx)
    x, fx = peak_best(st)
    return float(x), float(fx)
