"""Scalar refinement on a bracket: a root of a sign change, the maximum of a peak.

The margin sweep brackets every crossing and the disk-margin peak on a dense
grid; these two refine them. They are small on purpose: importing
``scipy.optimize`` for ``brentq`` costs about 0.2 s, more than the whole
analysis of a study. ``tests/test_report.py`` checks them against
``scipy.optimize.brentq`` and ``minimize_scalar``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["bracketed_root", "bracketed_max"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def bracketed_root(
    f: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-14, rtol: float = 1e-13
) -> float:
    """A root of ``f`` in ``[a, b]``, where ``f(a)`` and ``f(b)`` differ in sign (Illinois regula falsi).

    Each step keeps the root bracketed; the Illinois modification halves the weight of an end that
    is kept twice in a row, which gives superlinear convergence without regula falsi's stalling.
    Stops when the bracket is below ``xtol + rtol |x|`` or ``f`` is exactly zero.

    Raises
    ------
    ValueError
        When ``f(a)`` and ``f(b)`` have the same sign.
    """
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0) == (fb > 0):
        raise ValueError("f(a) and f(b) must differ in sign")
    side = 0
    x = a
    for _ in range(200):
        x = (a * fb - b * fa) / (fb - fa)
        if not (min(a, b) < x < max(a, b)):
            x = 0.5 * (a + b)
        fx = f(x)
        if fx == 0.0 or abs(b - a) <= xtol + rtol * abs(x):
            return x
        if (fx > 0) == (fb > 0):
            b, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(b - a) <= xtol + rtol * abs(x):
            return x
    return x


def bracketed_max(f: Callable[[float], float], a: float, b: float, *, xtol: float = 1e-12) -> tuple[float, float]:
    """``(x, f(x))`` at the maximum of a unimodal ``f`` on ``[a, b]`` (golden-section search).

    The bracket shrinks by the golden ratio each step until it is below ``xtol (1 + |x|)``.
    """
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    while abs(b - a) > xtol * (1.0 + abs(c)):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = f(d)
    return (c, fc) if fc >= fd else (d, fd)
