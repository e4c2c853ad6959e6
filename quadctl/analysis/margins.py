"""Loop-at-a-time margins at each plant input channel.

The loop transfer ``L`` at a channel is evaluated from its state-space form,
``C (sI - A)^-1 B`` (``s = jw`` or ``e^{jw dt}``): converting a 30-state loop
with many cancelling modes to polynomials, as ``control.stability_margins``
does by default, loses all accuracy. ``A`` is reduced once to upper Hessenberg
form ``A = Z H Z'``; every frequency of the grid is then one O(n^2) Hessenberg
solve (compiled, O(n^2) memory), or, where A's eigenvectors are well
conditioned, the partial-fraction sum over its poles (vectorised, in chunks
that bound the memory to :data:`CHUNK_BYTES`). Crossovers are bracketed on the grid and refined by
:mod:`~quadctl.analysis.refine`; the reported gain and phase margins follow python-control's
conventions (the gain margin closest to 0 dB either side, the phase margin
smallest in magnitude), so a well-conditioned SISO loop gives the same numbers
as ``control.stability_margins`` (tested). The delay margin is the smallest
``PM_k / w_gc,k`` over all gain crossovers. The balanced disk margin is
``1 / max_w |(1 - L) / (2 (1 + L))|`` (Seiler, Packard, Gahinet 2020, skew 0),
the peak bracketed on the grid and refined by a golden-section search.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from quadctl._numba import njit
from quadctl.analysis.closed_loop import ClosedLoop, broken_loop
from quadctl.analysis.refine import bracketed_max, bracketed_root

__all__ = [
    "ChannelMargins",
    "channel_margins",
    "loop_transfer",
    "frequency_response",
    "ss_margins",
    "disk_margin",
    "LoopResponse",
    "Margins",
]


@dataclasses.dataclass(frozen=True)
class Margins:
    """Classical margins of one SISO loop (negative-feedback convention)."""

    gain_margin: float  # factor; inf when the phase never crosses -180 deg
    phase_margin_deg: float  # inf when |L| never crosses 1
    phase_crossover: float  # rad/s, nan when none
    gain_crossover: float  # rad/s, nan when none
    delay_margin: float  # s; inf when there is no gain crossover
    all_phase_margins: np.ndarray
    all_gain_crossovers: np.ndarray


@dataclasses.dataclass(frozen=True)
class ChannelMargins:
    """Margins with the loop broken at one plant input channel (others closed).

    ``None`` where a margin does not exist; ``reasons`` says why.
    """

    channel: str
    gain_margin_db: float | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    disk_margin: float | None
    gain_crossover_rad_s: float | None
    phase_crossover_rad_s: float | None
    reasons: dict[str, str]


#: Memory budget of one vectorised chunk of the frequency sweep [bytes].
CHUNK_BYTES = 32 * 2**20
# Eigenvector condition number up to which the partial-fraction form is trusted (error ~ cond * eps).
_MAX_EIGVEC_COND = 1e6


@dataclasses.dataclass(frozen=True, eq=False)
class LoopResponse:
    """A SISO transfer ``C (sI - A)^-1 B + D`` prepared for fast evaluation at many frequencies.

    Attributes
    ----------
    H : ndarray, shape (n, n)
        Upper Hessenberg form of A (``A = Z H Z'``).
    b, c : ndarray, shape (n,)
        ``Z' B`` and ``C Z``.
    d : float
    dt : float or None
        Sample period [s] of a sampled loop (then ``s = e^{jw dt}``).
    """

    H: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: float
    dt: float | None
    poles: np.ndarray | None = None
    residues: np.ndarray | None = None

    @staticmethod
    def of(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None) -> LoopResponse:
        """Reduce ``(A, B, C, D)`` (first input, first output) to Hessenberg form once."""
        import scipy.linalg

        A = np.asarray(A, dtype=float)
        b = np.asarray(B, dtype=float)[:, 0]
        c = np.asarray(C, dtype=float)[0]
        H, Z = scipy.linalg.hessenberg(A, calc_q=True)
        poles = residues = None
        if A.shape[0]:
            # Well-conditioned eigenvectors give the grid in partial fractions, O(n) per frequency; a
            # defective or nearly defective A (delay chains: repeated z = 0) keeps the Hessenberg solve.
            lam, V = np.linalg.eig(A)
            if np.linalg.cond(V) < _MAX_EIGVEC_COND:
                poles, residues = lam, (c @ V) * np.linalg.solve(V, b.astype(complex))
        return LoopResponse(
            H=H,
            b=Z.T @ b,
            c=c @ Z,
            d=float(np.asarray(D, dtype=float).ravel()[0]),
            dt=dt,
            poles=poles,
            residues=residues,
        )

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """Response at the frequencies ``w`` [rad/s], shape (len(w),) complex."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        n = self.H.shape[0]
        if n == 0:
            return np.full(len(w), self.d, dtype=complex)
        s = 1j * w if self.dt is None else np.exp(1j * w * self.dt)
        if self.poles is not None and self.residues is not None:
            out = np.empty(len(s), dtype=complex)
            chunk = max(1, CHUNK_BYTES // (16 * n))
            for k in range(0, len(s), chunk):
                sk = s[k : k + chunk, None]
                out[k : k + chunk] = (self.residues / (sk - self.poles)).sum(axis=1) + self.d
            return out
        return self._solve(s)

    def _solve(self, s: np.ndarray) -> np.ndarray:
        """``c (sI - H)^-1 b + d`` at each point of ``s`` (complex)."""
        return _hessenberg_response(self.H, self.b, self.c, np.ascontiguousarray(s, dtype=complex)) + self.d


@njit(cache=True)
def _hessenberg_response(H: np.ndarray, b: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``c (s_k I - H)^-1 b`` for upper Hessenberg H: Gaussian elimination with adjacent-row pivoting,
    O(n^2) per point, in O(n^2) memory whatever the number of points."""
    n = H.shape[0]
    out = np.empty(s.shape[0], dtype=np.complex128)
    M = np.empty((n, n), dtype=np.complex128)
    r = np.empty(n, dtype=np.complex128)
    y = np.empty(n, dtype=np.complex128)
    for f in range(s.shape[0]):
        for i in range(n):
            r[i] = b[i]
            for k in range(n):
                M[i, k] = -H[i, k]
            M[i, i] += s[f]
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
            y[i] = acc / M[i, i]
            acc_out += c[i] * y[i]
        out[f] = acc_out
    return out


def frequency_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray
) -> np.ndarray:
    """SISO frequency response at ``w`` [rad/s], shape (len(w),) (see :class:`LoopResponse`)."""
    return LoopResponse.of(A, B, C, D, dt)(w)


def ss_margins(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray | None = None
) -> Margins:
    """Gain, phase and delay margins of the SISO loop ``L = C (sI - A)^-1 B + D``."""
    return _margins(LoopResponse.of(A, B, C, D, dt), w)


def _grid(dt: float | None, n: int = 2000) -> np.ndarray:
    hi = 1e4 if dt is None else 0.9999 * math.pi / dt
    return np.logspace(-4, math.log10(hi), n)


def _margins(L: LoopResponse, w: np.ndarray | None = None) -> Margins:
    w = _grid(L.dt) if w is None else w

    def H(x: float) -> complex:
        return complex(L(np.array([x]))[0])

    resp = L(w)
    mag = np.abs(resp) - 1.0
    idx = np.nonzero(np.diff(np.sign(mag)) != 0)[0]
    wc = np.array([bracketed_root(lambda x: abs(H(x)) - 1.0, w[i], w[i + 1]) for i in idx])
    im = resp.imag
    idx = np.nonzero((np.diff(np.sign(im)) != 0) & (resp.real[:-1] + resp.real[1:] < 0))[0]
    w180 = np.array([bracketed_root(lambda x: H(x).imag, w[i], w[i + 1]) for i in idx])
    w180 = np.array([x for x in w180 if H(x).real <= 0])
    with np.errstate(divide="ignore"):
        GM = np.array([1.0 / abs(H(x)) for x in w180])
    PM = np.array([np.remainder(np.degrees(np.angle(H(x))), 360.0) - 180.0 for x in wc])
    if len(GM) and not np.all(np.isinf(GM)):
        k = int(np.argmin(np.abs(np.log(GM))))
        gm, wpc = float(GM[k]), float(w180[k])
    else:
        gm, wpc = math.inf, math.nan
    if len(PM):
        k = int(np.argmin(np.abs(PM)))
        pm, wgc = float(PM[k]), float(wc[k])
        dm = float(np.min(np.where(PM >= 0, np.radians(PM), np.radians(PM) + 2 * math.pi) / wc))
        if pm < 0:
            dm = 0.0
    else:
        pm, wgc, dm = math.inf, math.nan, math.inf
    return Margins(gm, pm, wpc, wgc, dm, PM, wc)


def loop_transfer(loop: ClosedLoop, channel: int) -> Any:
    """Loop transfer ``L`` at plant input ``channel`` as a python-control system (negative feedback)."""
    import control

    A, B, C = broken_loop(loop, channel)
    return control.ss(A, B, -C, np.zeros((1, 1)), dt=0 if loop.dt is None else loop.dt)


def disk_margin(L: LoopResponse, w: np.ndarray | None = None) -> float:
    """Balanced disk margin ``alpha = 1 / max_w |(1 - L) / (2 (1 + L))|`` of a negative-feedback loop.

    The peak of ``|S - T| / 2`` is found on the grid ``w`` and refined with a bounded scalar
    golden-section search between the neighbouring grid points (Seiler, Packard and Gahinet 2020, eq. 12 at skew 0).
    Returns 0 where ``1 + L`` vanishes on the grid (the loop is on the stability boundary).
    """
    w = np.logspace(-3, math.log10(1e4 if L.dt is None else 0.999 * math.pi / L.dt), 400) if w is None else w

    def half_st(x: np.ndarray) -> np.ndarray:
        Lw = L(x)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs((1 - Lw) / (2 * (1 + Lw)))

    vals = half_st(w)
    if not np.all(np.isfinite(vals)):
        return 0.0
    k = int(np.argmax(vals))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    best = float(vals[k])
    if hi > lo:
        _, peak = bracketed_max(lambda x: float(half_st(np.array([x]))[0]), lo, hi, xtol=1e-10)
        if math.isfinite(peak):
            best = max(best, peak)
    return 1.0 / best if best > 0 else math.inf


def channel_margins(loop: ClosedLoop, channel: int) -> ChannelMargins:
    """Margins at ``channel`` (index into ``loop.channel_names``)."""
    A, B, C = broken_loop(loop, channel)
    L = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
    mg = _margins(L)
    reasons: dict[str, str] = {}
    gm_db = None
    if math.isinf(mg.gain_margin):
        reasons["gain_margin_db"] = "infinite: the loop phase never crosses -180 deg"
    else:
        gm_db = 20 * math.log10(mg.gain_margin)
    pm = None if math.isinf(mg.phase_margin_deg) else mg.phase_margin_deg
    if pm is None:
        reasons["phase_margin_deg"] = "infinite: the loop gain never crosses 1"
    delay = None if math.isinf(mg.delay_margin) else mg.delay_margin
    if delay is None:
        reasons["delay_margin_s"] = "no gain crossover: any delay is tolerated"
    elif pm is not None and pm < 0:
        reasons["delay_margin_s"] = "negative phase margin: no delay is tolerated"
    dm_val = disk_margin(L)
    dm: float | None = dm_val if math.isfinite(dm_val) else None
    if dm is None:
        reasons["disk_margin"] = "infinite: |S - T| vanishes at every frequency"
    return ChannelMargins(
        channel=loop.channel_names[channel],
        gain_margin_db=gm_db,
        phase_margin_deg=pm,
        delay_margin_s=delay,
        disk_margin=dm,
        gain_crossover_rad_s=None if math.isnan(mg.gain_crossover) else mg.gain_crossover,
        phase_crossover_rad_s=None if math.isnan(mg.phase_crossover) else mg.phase_crossover,
        reasons=reasons,
    )
