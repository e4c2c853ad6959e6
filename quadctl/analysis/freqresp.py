"""The loop transfer's frequency response, compiled: the Hessenberg solve and the closed loop's modal form.

``L = C (sI - A)^-1 B + D`` at ``s = jw`` (or ``e^{jw dt}``) is evaluated from the state-space form:
``A`` is reduced once to upper Hessenberg form ``A = Z H Z'`` and each frequency is one O(n^2) solve;
where it reproduces that solve (:func:`closed_agrees`), the closed loop's partial fractions give every
channel in O(n) per frequency (:func:`modal_grid`). :mod:`quadctl.analysis.margins` searches these
responses for the margins.
"""

from __future__ import annotations

import cmath
import dataclasses
import functools
import math
from typing import Any

import numpy as np

from quadctl._numba import compiled, leaf
from quadctl.resolvent import dense_solve, direct_responses

__all__ = [
    "LoopResponse",
    "direct_response",
    "frequency_response",
    "closed_eigen",
    "closed_agrees",
    "modal_grid",
    "response_at",
    "response_many",
    "scratch_space",
    "frequency_grid",
    "agrees",
    "reproduces",
    "FAST_RTOL",
    "CHECK_RTOL",
    "BAND",
]

# How closely the modal form must reproduce the Hessenberg solve, relative to |L| + 1, to be used.
FAST_RTOL = 1e-11
# What the check asks on its grid (24 log-spaced points from 1e-4 rad/s to the Nyquist frequency, or 1e4
# rad/s): between the points the error grows, by up to 2.3x measured (the lag-aware MPC's My loop: 8.1e-12
# on the grid, 1.9e-11 on 20 000 points a decade).
CHECK_RTOL = FAST_RTOL / 4
# |L| up to which that agreement is required (see LoopResponse.of).
BAND = 1e2


def _closed_loop_modes(
    A: np.ndarray, b: np.ndarray, c: np.ndarray, closed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Poles and residues of the *closed* loop ``T = c (sI - A + b c)^-1 b = L / (1 + L)``, from which
    ``L = T / (1 - T)``; None when its eigenvectors cannot be inverted.

    The loop broken at one rotor keeps the double integrators the three closed rotors cannot hold, a
    Jordan block whose parallel eigenvectors make partial fractions of L itself useless near it. A
    stabilised closed loop has no such block on the shipped studies (where one has, the check in
    :meth:`LoopResponse.of` refuses the form), so its partial fractions are O(n) per frequency where
    the Hessenberg solve is O(n^2). Near a pole of L,
    ``1 - T`` is small and L carries a relative error of about eps |L| cond(V): harmless where the
    margins live, and :meth:`LoopResponse.of` checks it there. ``closed`` is the closed loop's
    ``(eigenvalues, eigenvectors, inverse eigenvectors)`` when the caller has them (every channel of a
    loop shares them).
    """
    if closed is None:
        lam, V = np.linalg.eig(A - np.outer(b, c))
        try:
            Vi = np.linalg.inv(V)
        except np.linalg.LinAlgError:
            return None
    else:
        lam, V, Vi = closed
    return lam, (c @ V) * (Vi @ b)


@dataclasses.dataclass(frozen=True, eq=False)
class LoopResponse:
    """A SISO transfer ``C (sI - A)^-1 B + D`` prepared for fast evaluation at many frequencies.

    Attributes
    ----------
    H : ndarray, shape (n, n)
        Upper Hessenberg form of A (``A = Z H Z'``); shape (0, 0) for a modal form that was checked
        against a direct solve instead (:func:`all_channel_margins`).
    b, c : ndarray, shape (n,)
        ``Z' B`` and ``C Z`` (B and C themselves with an empty H).
    d : float
    dt : float or None
        Sample period [s] of a sampled loop (then ``s = e^{jw dt}``).
    poles, residues : ndarray or None
        The closed loop's poles and residues, where its modal form is used instead of the Hessenberg
        solve (:func:`_closed_loop_modes`).
    """

    H: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: float
    dt: float | None
    poles: np.ndarray | None = None
    residues: np.ndarray | None = None

    @staticmethod
    def of(
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        D: np.ndarray,
        dt: float | None,
        closed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> LoopResponse:
        """Reduce ``(A, B, C, D)`` (first input, first output) to Hessenberg form once, and to the closed
        loop's modal form where that reproduces it (:func:`_closed_loop_modes`, which ``closed`` is
        passed to)."""
        import scipy.linalg

        A = np.asarray(A, dtype=float)
        b = np.asarray(B, dtype=float)[:, 0]
        c = np.asarray(C, dtype=float)[0]
        H, Z = scipy.linalg.hessenberg(A, calc_q=True)
        exact = LoopResponse(H=H, b=Z.T @ b, c=c @ Z, d=float(np.asarray(D, dtype=float).ravel()[0]), dt=dt)
        if A.shape[0] == 0 or exact.d != 0.0:
            return exact
        # A near-singular eigenvector matrix can overflow; the check below then refuses the form.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            modal = _closed_loop_modes(A, b, c, closed)
        if modal is None:
            return exact
        fast = dataclasses.replace(exact, poles=modal[0], residues=modal[1])
        # The modal form is used only where it reproduces the Hessenberg solve to FAST_RTOL across the
        # band |L| <= BAND (checked to CHECK_RTOL on a grid). Beyond it neither is accurate next to a
        # multiple integrator: at 1e-4 rad/s the shipped study's loops reach |L| = 1e9 to 1e19, and at
        # |L| = 2.5e9 the Hessenberg solve itself is 3e-5 off a 50-digit solve. No margin is decided
        # there: a gain crossover has |L| = 1, a phase crossing beyond the band is a gain margin below
        # -40 dB, and |S - T| / 2 is 1/2 to 1e-2. Out there the modal form must only stay out of the band.
        return fast if agrees(exact.data, fast.data, frequency_grid(dt, 24), BAND, CHECK_RTOL) else exact

    @property
    def data(self) -> tuple[Any, ...]:
        """The transfer as the compiled evaluators take it: ``(H, b, c, d, poles, residues, modal form?,
        dt or 0 for a continuous loop)``, the poles and residues as (2, n) real and imaginary parts (so
        the partial-fraction sum vectorises)."""
        none = np.zeros((2, 0))
        modal = self.poles is not None and self.residues is not None
        return (
            np.ascontiguousarray(self.H),
            np.ascontiguousarray(self.b),
            np.ascontiguousarray(self.c),
            self.d,
            none if self.poles is None else np.ascontiguousarray([self.poles.real, self.poles.imag]),
            none if self.residues is None else np.ascontiguousarray([self.residues.real, self.residues.imag]),
            modal,
            0.0 if self.dt is None else float(self.dt),
        )

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """Response at the frequencies ``w`` [rad/s], shape (len(w),) complex."""
        w = np.ascontiguousarray(np.atleast_1d(np.asarray(w, dtype=float)))
        return response_many(self.data, w)


@leaf
def _hessenberg_solve(
    H: np.ndarray, b: np.ndarray, c: np.ndarray, s: complex, M: np.ndarray, r: np.ndarray, y: np.ndarray
) -> complex:
    """``c (s I - H)^-1 b`` for upper Hessenberg H: Gaussian elimination with adjacent-row pivoting,
    O(n^2), in the scratch ``M`` (n, n), ``r`` and ``y`` (n,) (complex)."""
    n = H.shape[0]
    for i in range(n):
        r[i] = b[i]
        for k in range(n):
            M[i, k] = -H[i, k]
        M[i, i] += s
    for j in range(n - 1):
        # Hessenberg: only row j + 1 has an entry below the diagonal in column j.
        if abs(M[j + 1, j]) > abs(M[j, j]):
            for k in range(j, n):
                tmp = M[j, k]
                M[j, k] = M[j + 1, k]
                M[j + 1, k] = tmp
            tmp = r[j]
            r[j] = r[j + 1]
            r[j + 1] = tmp
        piv = M[j, j]
        if piv == 0:
            piv = 1e-300
        lk = M[j + 1, j] / piv
        for k in range(j, n):
            M[j + 1, k] -= lk * M[j, k]
        r[j + 1] -= lk * r[j]
    acc_out = 0.0 + 0.0j
    for i in range(n - 1, -1, -1):
        acc = r[i]
        for k in range(i + 1, n):
            acc -= M[i, k] * y[k]
        d = M[i, i]
        if d == 0:  # a pole exactly on the evaluation point (an integrator at s = 0): L is infinite
            d = 1e-300
        y[i] = acc / d
        acc_out += c[i] * y[i]
    return acc_out


@leaf
def response_at(x: float, args: Any) -> complex:
    """L at the frequency x [rad/s]; ``args`` is ``(LoopResponse.data, (M, r, y))`` (scratch)."""
    (H, b, c, d, poles, residues, modal, dt), (M, r, y) = args
    s = complex(0.0, x) if dt == 0.0 else cmath.exp(complex(0.0, x * dt))
    if not modal:
        return _hessenberg_solve(H, b, c, s, M, r, y) + d
    # The closed loop T = L / (1 + L) in partial fractions, then L = T / (1 - T). (numba raises on a
    # complex division by zero whatever the error model, hence the explicit tests.)
    tr = ti = 0.0
    sr, si = s.real, s.imag
    hit = False
    for k in range(poles.shape[1]):
        gr, gi = sr - poles[0, k], si - poles[1, k]
        den = gr * gr + gi * gi
        hit |= den == 0.0
        # r / g = r conj(g) / |g|^2: one real division instead of complex division's scaled branches
        # (|g|^2 underflows only within 1e-154 of a pole; an exact hit is caught below).
        inv = 1.0 / den
        tr += (residues[0, k] * gr + residues[1, k] * gi) * inv
        ti += (residues[1, k] * gr - residues[0, k] * gi) * inv
    if hit:  # a closed-loop pole on the point: 1 + L = 0
        return complex(-1.0, 0.0)
    T = complex(tr, ti)
    if T == 1.0:  # an open-loop pole on the point (an integrator at w = 0): L is infinite
        return complex(math.inf, 0.0)
    return T / (1.0 - T) + d


@compiled
def modal_grid(poles: np.ndarray, res: np.ndarray, d: float, w: np.ndarray, dt: float) -> np.ndarray:
    """L of every channel at every frequency of ``w`` [rad/s], (m, len(w)) complex, from the closed
    loop's partial fractions: ``poles`` (2, n) and the channels' residues ``res`` (n, 2, m) (real and
    imaginary parts).

    The arithmetic of :func:`response_at`'s modal form, operation for operation and with each sum
    over the poles in the same order (so bit for bit), with what depends only on the frequency and
    the pole (the point on the unit circle, ``1 / |g|^2``) computed once for all channels. The inner
    loops run over the frequencies, which are independent, so they compile to vector instructions,
    which a loop over the channels inside a loop over the frequencies does not.
    """
    n, m, nw = poles.shape[1], res.shape[2], w.shape[0]
    sr, si = np.empty(nw), np.empty(nw)
    for k in range(nw):
        s = complex(0.0, w[k]) if dt == 0.0 else cmath.exp(complex(0.0, w[k] * dt))
        sr[k], si[k] = s.real, s.imag
    tr, ti = np.zeros((m, nw)), np.zeros((m, nw))
    gr, gi, inv = np.empty(nw), np.empty(nw), np.empty(nw)
    hit = np.zeros(nw, dtype=np.bool_)
    for q in range(n):
        pr, pi = poles[0, q], poles[1, q]
        for k in range(nw):
            a, b = sr[k] - pr, si[k] - pi
            den = a * a + b * b
            hit[k] |= den == 0.0
            gr[k], gi[k], inv[k] = a, b, 1.0 / den
        for c in range(m):
            x, y = res[q, 0, c], res[q, 1, c]
            rr, ri = tr[c], ti[c]
            for k in range(nw):
                rr[k] += (x * gr[k] + y * gi[k]) * inv[k]
                ri[k] += (y * gr[k] - x * gi[k]) * inv[k]
    out = np.empty((m, nw), dtype=np.complex128)
    for c in range(m):
        for k in range(nw):
            if hit[k]:
                out[c, k] = complex(-1.0, 0.0)
                continue
            T = complex(tr[c, k], ti[c, k])
            out[c, k] = complex(math.inf, 0.0) if T == 1.0 else T / (1.0 - T) + d
    return out


@compiled
def scratch_space(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.empty((n, n), dtype=np.complex128), np.empty(n, dtype=np.complex128), np.empty(n, dtype=np.complex128)


@compiled
def response_many(data: Any, w: np.ndarray) -> np.ndarray:
    """L at each frequency of ``w`` [rad/s] (``data``: :attr:`LoopResponse.data`), in O(n^2) memory."""
    args = (data, scratch_space(data[0].shape[0]))
    out = np.empty(w.shape[0], dtype=np.complex128)
    for k in range(w.shape[0]):
        out[k] = response_at(w[k], args)
    return out


@compiled
def agrees(exact: Any, fast: Any, w: np.ndarray, band: float, rtol: float) -> bool:
    """Does ``fast`` reproduce ``exact`` at the frequencies ``w`` (see :meth:`LoopResponse.of`)?"""
    a = (exact, scratch_space(exact[1].shape[0]))
    b = (fast, scratch_space(0))
    for k in range(w.shape[0]):
        if not reproduces(response_at(w[k], a), response_at(w[k], b), band, rtol):
            return False
    return True


@leaf
def reproduces(ref: complex, got: complex, band: float, rtol: float) -> bool:
    """Is ``got`` the reference value ``ref`` of L to ``rtol`` (relative, plus as much absolute, times the
    condition of ``L = T / (1 - T)``) where ``|ref| <= band``, and beyond the band does ``got`` stay out of
    it (above ``band / 10``)?

    The modal form computes T and then L; ``dL = (1 + L)^2 dT``, so an error of ``rtol`` in T is one of
    ``rtol |1 + L|`` relative to ``|L| + 1`` in L. That factor is the problem's, not the form's: it is
    at most 2 at a gain crossover (``|1 + L| = 2 sin(PM / 2)``, where the phase margin is decided), and
    grows only where ``|L|`` is large, where a phase crossing is a gain margin far below 0 dB. Asking
    ``rtol`` of L itself there refused the lag-aware designs' 24-state loops (1.3e-11 against 2.5e-12
    at ``|L|`` near 100, 2.4 rad/s), whose T the form reproduces to 8e-13."""
    if abs(ref) <= band:
        return abs(got - ref) <= rtol * (abs(ref) + 1.0) * max(1.0, abs(1.0 + ref))
    return abs(got) > band / 10


def frequency_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray
) -> np.ndarray:
    """SISO frequency response at ``w`` [rad/s], shape (len(w),) (see :class:`LoopResponse`)."""
    return LoopResponse.of(A, B, C, D, dt)(w)


def direct_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float | None, w: np.ndarray) -> np.ndarray:
    """``L = -C (sI - A)^-1 B`` of a broken loop at the frequencies ``w`` [rad/s] (or in z), by an LU solve
    in the loop's own coordinates, shape (len(w),) complex: :func:`quadctl.resolvent.direct_responses` of
    its one output.

    Slower than the modal and Hessenberg forms, and more accurate next to a multiple integrator: the
    integrators' exact entries of ``A`` are kept (a similarity transform smears them, and a Jordan
    block at s = 0 or z = 1 turns that round-off into its square root), and a sampled loop's ``z - 1``
    on the unit circle is formed as ``expm1`` rather than as a difference of two numbers near 1. Used to
    confirm the few phase crossings the fast forms find (by the margins module, :mod:`quadctl.analysis.margins`).
    """
    return direct_responses(A, B, np.asarray(C, dtype=float)[:1], dt, w)[0]


def frequency_grid(dt: float | None, n: int = 2000) -> np.ndarray:
    """The margins' ``n`` log-spaced frequencies [rad/s] from 1e-4 rad/s to just below the Nyquist frequency
    (to 1e4 rad/s for a continuous loop), shape (n,): a fresh copy of the grid made once per rate and size
    (``np.logspace`` took 25-60 us a call, and a sweep sample asks for two grids per loop)."""
    return _grid(None if dt is None else float(dt), int(n)).copy()


@functools.lru_cache(maxsize=32)
def _grid(dt: float | None, n: int) -> np.ndarray:
    hi = 1e4 if dt is None else 0.9999 * math.pi / dt
    return np.logspace(-4, math.log10(hi), n)


@compiled
def closed_agrees(
    A: np.ndarray, bs: np.ndarray, cs: np.ndarray, poles: np.ndarray, res: np.ndarray, w: np.ndarray, dt: float
) -> np.ndarray:
    """Per channel: does the closed loop's modal form give L (through ``L = T / (1 - T)``) as a direct
    solve of the closed loop does, at the frequencies ``w``? The tolerances of :meth:`LoopResponse.of`."""
    n, m = A.shape[0], bs.shape[0]
    M = np.empty((n, n), dtype=np.complex128)
    X = np.empty((n, m), dtype=np.complex128)
    ok = np.ones(m, dtype=np.bool_)
    none2 = np.zeros((0, 0))
    none1 = np.zeros(0)
    work = scratch_space(0)
    for k in range(w.shape[0]):
        s = complex(0.0, w[k]) if dt == 0.0 else cmath.exp(complex(0.0, w[k] * dt))
        dense_solve(A, s, bs, M, X)
        for i in range(m):
            T = 0.0 + 0.0j
            for q in range(n):
                T += cs[i, q] * X[q, i]
            ref = math.inf + 0.0j if T == 1.0 else T / (1.0 - T)
            data = (none2, none1, none1, 0.0, poles, res[i], True, dt)
            if not reproduces(ref, response_at(w[k], (data, work)), BAND, CHECK_RTOL):
                ok[i] = False
    return ok


def closed_eigen(ev: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(ev, V, V^-1)`` of a closed loop from :meth:`ClosedLoop.eigen`, for :func:`channel_margins`;
    None when V cannot be inverted (each channel then falls back to its own)."""
    try:
        return ev, V, np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return None
