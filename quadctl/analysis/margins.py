"""Loop-at-a-time margins at each plant input channel.

The loop transfer ``L`` at a channel is evaluated from its state-space form,
``C (sI - A)^-1 B`` (``s = jw`` or ``e^{jw dt}``): converting a 30-state loop
with many cancelling modes to polynomials, as ``control.stability_margins``
does by default, loses all accuracy. ``A`` is reduced once to upper Hessenberg
form ``A = Z H Z'``; every frequency of the grid is then one O(n^2) Hessenberg
solve, or, where it reproduces that, the closed loop's partial fractions,
O(n) (:func:`_closed_loop_modes`); both compiled, in O(n^2) memory
whatever the number of frequencies. Crossovers are bracketed on the grid and
refined by :mod:`~quadctl.analysis.refine` inside the same compiled code; the
reported gain and phase margins follow python-control's conventions (the gain
margin closest to 0 dB either side, the phase margin smallest in magnitude), so
a well-conditioned SISO loop gives the same numbers as
``control.stability_margins`` (tested). The delay margin is the smallest
``PM_k / w_gc,k`` over all gain crossovers. The balanced disk margin is
``1 / max_w |(1 - L) / (2 (1 + L))|`` (Seiler, Packard, Gahinet 2020, skew 0),
the peak bracketed on the grid and refined by a golden-section search.
"""

from __future__ import annotations

import cmath
import dataclasses
import functools
import math
from collections.abc import Callable, Collection, Sequence
from typing import Any

import numpy as np

from quadctl._numba import compiled, leaf
from quadctl.analysis.closed_loop import ClosedLoop, broken_loop, channel_ports
from quadctl.analysis.freqresp import (
    BAND,
    FAST_RTOL,
    LoopResponse,
    closed_agrees,
    closed_eigen,
    direct_response,
    frequency_grid,
    frequency_response,
    modal_grid,
    response_at,
    scratch_space,
)
from quadctl.analysis.refine import (
    MAX_ITER,
    STATE,
    peak_asked,
    peak_best,
    peak_probes,
    peak_start,
    peak_update,
    peak_value,
    root_point,
    root_start,
    root_update,
)

__all__ = [
    "worst_margin",
    "ChannelMargins",
    "Crossing",
    "disk_intervals",
    "channel_margins",
    "all_channel_margins",
    "closed_eigen",
    "loop_margins",
    "frequency_response",
    "ss_margins",
    "disk_margin",
    "LoopResponse",
    "Margins",
]


@dataclasses.dataclass(frozen=True)
class Margins:
    """Classical margins of one SISO loop (negative-feedback convention).

    Attributes
    ----------
    gain_margin : float
        The binding gain-margin factor (closest to 1 either side; inf when the phase never crosses
        -180 deg).
    phase_margin_deg : float
        Smallest in magnitude over the gain crossovers [deg] (inf when |L| never crosses 1).
    phase_crossover, gain_crossover : float
        Their frequencies [rad/s] (nan when none).
    delay_margin : float
        [s]; inf when there is no gain crossover.
    all_phase_margins, all_gain_crossovers : ndarray
        Every gain crossover [rad/s] and its phase margin [deg].
    all_gain_margins, all_phase_crossovers : ndarray
        Every phase crossover [rad/s] (where L is real and negative, the Nyquist frequency and 0
        included) and its gain-margin factor ``-1 / L``.
    """

    gain_margin: float
    phase_margin_deg: float
    phase_crossover: float
    gain_crossover: float
    delay_margin: float
    all_phase_margins: np.ndarray
    all_gain_crossovers: np.ndarray
    all_gain_margins: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    all_phase_crossovers: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))


@dataclasses.dataclass(frozen=True)
class Crossing:
    """One phase crossing: at ``frequency_rad_s`` the loop gain may change by ``gain_margin_db`` before
    the Nyquist plot passes through -1 there (negative: a gain reduction)."""

    frequency_rad_s: float
    gain_margin_db: float


@dataclasses.dataclass(frozen=True)
class ChannelMargins:
    """Margins with the loop broken at one plant input channel (others closed).

    ``None`` where a margin does not exist; ``reasons`` says why.

    Attributes
    ----------
    gain_margin_db : float or None
        The binding gain margin: the one of the two sides smallest in magnitude, sign kept [dB].
    gain_margin_lower_db : float or None
        Gain reduction the loop tolerates (<= 0) [dB]; None when no reduction destabilises it.
    gain_margin_upper_db : float or None
        Gain increase the loop tolerates (>= 0) [dB]; None when no increase destabilises it.
    crossings : tuple of Crossing
        Every phase crossing, as MATLAB's ``allmargin`` lists them.
    disk_gain_margin_db : tuple of (float, float or None) or None
        The balanced disk's gain interval [dB] (upper end None when alpha >= 2: unbounded).
    disk_phase_margin_deg : float or None
        The balanced disk's phase margin, ``2 atan(alpha / 2)`` [deg].
    """

    channel: str
    gain_margin_db: float | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    disk_margin: float | None
    gain_crossover_rad_s: float | None
    phase_crossover_rad_s: float | None
    reasons: dict[str, str]
    gain_margin_lower_db: float | None = None
    gain_margin_upper_db: float | None = None
    crossings: tuple[Crossing, ...] = ()
    disk_gain_margin_db: tuple[float, float | None] | None = None
    disk_phase_margin_deg: float | None = None
    sensitivity_peak: float | None = None
    sensitivity_peak_rad_s: float | None = None
    complementary_peak: float | None = None
    complementary_peak_rad_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON view (the report's ``margins[channel]``)."""
        return {
            "gain_margin_db": self.gain_margin_db,
            "gain_margin_lower_db": self.gain_margin_lower_db,
            "gain_margin_upper_db": self.gain_margin_upper_db,
            "crossings": [
                {"frequency_rad_s": c.frequency_rad_s, "gain_margin_db": c.gain_margin_db} for c in self.crossings
            ],
            "phase_margin_deg": self.phase_margin_deg,
            "delay_margin_s": self.delay_margin_s,
            "disk_margin": self.disk_margin,
            "disk_gain_margin_db": None if self.disk_gain_margin_db is None else list(self.disk_gain_margin_db),
            "disk_phase_margin_deg": self.disk_phase_margin_deg,
            "gain_crossover_rad_s": self.gain_crossover_rad_s,
            "phase_crossover_rad_s": self.phase_crossover_rad_s,
            "sensitivity_peak": self.sensitivity_peak,
            "sensitivity_peak_rad_s": self.sensitivity_peak_rad_s,
            "complementary_peak": self.complementary_peak,
            "complementary_peak_rad_s": self.complementary_peak_rad_s,
            **{f"{k}_reason": v for k, v in self.reasons.items()},
        }


#: |L| beyond which the loop counts as infinite (a pole on the evaluation point: an integrator at 0);
#: below 1 / _FINITE it counts as zero.
_FINITE = 1e12
#: A phase crossing between grid points where |L| is beyond 10 _FINITE (or below 1 / (10 _FINITE)) at
#: both is not refined: it would be discarded (a pole or a zero on the point), and |L| does not
#: change tenfold within one grid step (1 to 2 % in frequency) there. Near a loop's integrators T = 1
#: to round-off, and the sign of Im L flips dozens of times (69 refinements for one channel of the
#: default study, more than half of that channel's margin time).
_SKIP_ABOVE, _SKIP_BELOW = 10.0 * _FINITE, 0.1 / _FINITE

#: What :func:`_objective` evaluates: |L| - 1 (zero at a gain crossover), Im L (zero at a phase
#: crossing), |S - T| / 2 (whose peak is the inverse balanced disk margin), |S| and |T| (whose peaks are
#: Ms and Mt).
_GAIN, _IMAG, _HALF_ST, _S_MAG, _T_MAG = 0, 1, 2, 3, 4


@leaf
def _objective(kind: int, x: float, args: Any) -> float:
    """The refined quantity ``kind`` at the frequency x [rad/s]."""
    Lw = response_at(x, args)
    if kind == _GAIN:
        return abs(Lw) - 1.0
    if kind == _IMAG:
        return Lw.imag
    return _exact(kind, Lw)


@leaf
def _s_mag(Lw: complex) -> float:
    """``|S| = 1 / |1 + L|``; 0 where L is infinite (an integrator's pole)."""
    if math.isinf(Lw.real) or math.isinf(Lw.imag):
        return 0.0
    return 1.0 / abs(1.0 + Lw)


@leaf
def _t_mag(Lw: complex) -> float:
    """``|T| = |L / (1 + L)|``; 1 where L is infinite, inf where ``L = -1`` (numba raises on that division)."""
    if math.isinf(Lw.real) or math.isinf(Lw.imag):
        return 1.0
    if Lw == -1.0:
        return math.inf
    return abs(Lw / (1.0 + Lw))


@compiled
def _grid_peaks(data: Any, pts: np.ndarray, Lw: np.ndarray) -> np.ndarray:
    """The peaks of |S| and |T| (rows) over L given at the frequencies ``pts`` [rad/s]: ``[peak, at,
    finite]`` each (:func:`_peaks_into`)."""
    out = np.empty((2, 3))
    _peaks_into((data, scratch_space(data[1].shape[0])), np.empty(STATE), pts, Lw, _order(pts), out)
    return out


@compiled
def _order(pts: np.ndarray) -> np.ndarray:
    """The indices that sort ``pts``: the report's points are ascending already (the grid, then the
    Nyquist frequency), and then no sort is paid for."""
    for j in range(pts.shape[0] - 1):
        if not pts[j] <= pts[j + 1]:
            return np.argsort(pts)
    return np.arange(pts.shape[0])


@leaf
def _peaks_into(args: Any, st: np.ndarray, pts: np.ndarray, Lw: np.ndarray, order: np.ndarray, out: np.ndarray) -> None:
    """Into ``out`` (2, 3): the peaks of |S| and |T| (rows) over L given at the frequencies ``pts``
    [rad/s], ``[peak, at, finite]`` each: the largest grid value (NaN counted as 0, the first of equal
    ones: :func:`_grid_max`) refined by golden section to 1e-12 between its neighbours in frequency
    (``order``: the indices that sort ``pts``); not finite: ``at`` is where it is infinite. ``args``:
    L's data and scratch (:func:`response_at`); ``st``: a solver state."""
    n = pts.shape[0]
    for row in range(2):
        kind = _S_MAG if row == 0 else _T_MAG
        best, k = _grid_max(kind, Lw)
        out[row, 0], out[row, 1], out[row, 2] = best, pts[k], 1.0
        if not math.isfinite(best):
            out[row, 2] = 0.0
            continue
        j = 0
        while order[j] != k:
            j += 1
        lo, hi = pts[order[max(j - 1, 0)]], pts[order[min(j + 1, n - 1)]]
        if hi > lo:
            x_at, f_at = _golden(kind, lo, hi, 1e-12, args, st)
            if f_at > best:
                out[row, 0], out[row, 1] = f_at, x_at


#: How far (relative) a squared magnitude from ``re^2 + im^2`` may be from the square of the same
#: magnitude by ``abs`` (a hypot) and a complex division: a few rounding errors, 4e-15 at most. Grid
#: values whose squares are within this of the largest are evaluated exactly (:func:`_grid_max`).
_NEAR = 1e-12
#: Below this a squared magnitude has lost relative accuracy to underflow: evaluated exactly.
_TINY = 1e-280


@leaf
def _exact(kind: int, Lw: complex) -> float:
    """|S|, |T| or |S - T| / 2 (``kind``) at L = ``Lw``."""
    if kind == _S_MAG:
        return _s_mag(Lw)
    if kind == _T_MAG:
        return _t_mag(Lw)
    return _half_s_minus_t(Lw)


@leaf
def _square(kind: int, Lw: complex) -> float:
    """The square of :func:`_exact` to within ``_NEAR`` (relative) from squared magnitudes, with no hypot
    and no complex division (a sixth of their time on the 801 points of a sweep's grid); NaN where only
    the exact value tells (L not finite, ``1 + L = 0``, an overflow, or a square below ``_TINY``)."""
    a, b = Lw.real, Lw.imag
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.nan
    p2 = (1.0 + a) * (1.0 + a) + b * b
    if kind == _S_MAG:
        num = 1.0
    elif kind == _T_MAG:
        num = a * a + b * b
    else:
        num = 0.25 * ((1.0 - a) * (1.0 - a) + b * b)
    v = num / p2
    if not (_TINY < v < math.inf):
        return math.nan
    return v


@leaf
def _grid_max(kind: int, Lw: np.ndarray) -> tuple[float, int]:
    """``(value, index)`` of the largest of :func:`_exact` ``kind`` over ``Lw``: NaN counted as 0, the first
    of equal ones. Exactly what a pass of :func:`_exact` over every point gives, with :func:`_exact`
    evaluated only where :func:`_square` is within ``_NEAR`` of the largest square or cannot tell: every
    point that can hold the largest value, so the same index and value to the last bit."""
    n = Lw.shape[0]
    top = 0.0
    for i in range(n):
        q = _square(kind, Lw[i])
        if q != q:
            v = _exact(kind, Lw[i])
            q = v * v if v == v else 0.0
        if q > top:
            top = q
    cut = top * (1.0 - _NEAR)
    best, k = -1.0, 0
    for i in range(n):
        q = _square(kind, Lw[i])
        if q != q or q >= cut:
            v = _exact(kind, Lw[i])
            if v != v:
                v = 0.0
            if v > best:
                best, k = v, i
    return best, k


@leaf
def _golden(kind: int, lo: float, hi: float, xtol: float, args: Any, st: np.ndarray) -> tuple[float, float]:
    """``(w, f(w))`` at the maximum of the objective ``kind`` on ``[lo, hi]`` [rad/s], by golden section to
    ``xtol`` (:func:`~quadctl.analysis.refine.bracketed_max`'s steps, run compiled; ``st``: its state)."""
    peak_start(st, lo, hi, xtol)
    c, d = peak_probes(st)
    done = peak_update(st, _objective(kind, c, args), _objective(kind, d, args))
    while not done:
        fx = _objective(kind, peak_asked(st), args)
        done = peak_update(st, fx, fx)
    return peak_best(st)


@leaf
def _half_s_minus_t(Lw: complex) -> float:
    """``|S - T| / 2 = |(1 - L) / (2 (1 + L))|`` at one frequency: inf on ``L = -1``, and its limit 1/2 where
    L is infinite (an integrator's pole, or the modal form's ``T = 1`` in round-off at a low frequency,
    where ``(1 - L) / (1 + L)`` would be inf / inf = NaN and the disk margin 0)."""
    if Lw == -1.0:
        return math.inf
    if math.isinf(Lw.real) or math.isinf(Lw.imag):
        return 0.5
    return abs((1.0 - Lw) / (2.0 * (1.0 + Lw)))


@leaf
def _gain_side(Lw: complex) -> float:
    """``_sign(|L| - 1)`` at L = ``Lw`` (NaN for NaN), from ``|L|^2`` where that is clearly away from 1
    (beyond ``_NEAR``), and from ``abs`` (a hypot, a sixth of a sweep's grid pass) only near it."""
    m2 = Lw.real * Lw.real + Lw.imag * Lw.imag
    if m2 > 1.0 + _NEAR:
        return 1.0
    if m2 < 1.0 - _NEAR:
        return -1.0
    return _sign(abs(Lw) - 1.0)


@leaf
def _sign(x: float) -> float:
    """``np.sign``: -1, 0 or 1, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return math.nan


@leaf
def _refine_root(kind: int, a: float, b: float, args: Any, st: np.ndarray) -> float:
    """The sign change of the objective ``kind`` in ``[a, b]`` [rad/s], to ``1e-14 + 1e-13 |w|``."""
    done = root_start(st, a, _objective(kind, a, args), b, _objective(kind, b, args), 1e-14, 1e-13)
    it = 0
    while not done and it < MAX_ITER:
        done = root_update(st, _objective(kind, root_point(st), args))
        it += 1
    return root_point(st)


@compiled
def _search(
    data: Any, w: np.ndarray, extra: np.ndarray, real: np.ndarray, pre: np.ndarray, checked: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """Everything the margins need from L, in one compiled pass over the grid ``w`` [rad/s].

    Returns the gain crossovers and L there; the phase crossings (sign changes of Im L with Re L < 0),
    L there, and whether each is certain (:func:`_sure` of L at its two grid points; only when
    ``checked``: ``pre`` is a modal form :func:`closed_agrees` accepted); L at the points ``real``
    (where L is real by symmetry); the peak of ``|S - T| / 2`` over ``w`` and the points ``extra``
    (the Nyquist frequency), refined by golden section between the grid neighbours of the largest
    value (inf when it is not finite somewhere: the loop is on the stability boundary); and the peaks
    of |S| and |T| over the same points (:func:`_peaks_into`). ``pre``: L already evaluated on ``w``
    then ``extra`` (by :func:`modal_grid`), or empty.
    """
    args = (data, scratch_space(data[1].shape[0]))
    st = np.empty(STATE)
    nw, ne = w.shape[0], extra.shape[0]
    wd = np.empty(nw + ne)
    resp = np.empty(nw + ne, dtype=np.complex128)
    given = pre.shape[0] == nw + ne
    for k in range(nw):
        wd[k] = w[k]
        resp[k] = pre[k] if given else response_at(w[k], args)
    for k in range(ne):
        wd[nw + k] = extra[k]
        resp[nw + k] = pre[nw + k] if given else response_at(extra[k], args)
    side = np.empty(nw)
    for k in range(nw):
        side[k] = _gain_side(resp[k])
    wc = np.empty(nw)
    Lc = np.empty(nw, dtype=np.complex128)
    wp = np.empty(nw)
    Lp = np.empty(nw, dtype=np.complex128)
    sure = np.zeros(nw, dtype=np.bool_)
    nc = npc = 0
    for k in range(nw - 1):
        if side[k] != side[k + 1]:
            wc[nc] = _refine_root(_GAIN, w[k], w[k + 1], args, st)
            Lc[nc] = response_at(wc[nc], args)
            nc += 1
        if _sign(resp[k].imag) != _sign(resp[k + 1].imag) and resp[k].real + resp[k + 1].real < 0:
            lo, hi = min(abs(resp[k]), abs(resp[k + 1])), max(abs(resp[k]), abs(resp[k + 1]))
            if lo > _SKIP_ABOVE or hi < _SKIP_BELOW:
                continue
            wp[npc] = _refine_root(_IMAG, w[k], w[k + 1], args, st)
            Lp[npc] = response_at(wp[npc], args)
            sure[npc] = checked and _sure(resp[k], resp[k + 1])
            npc += 1
    Lr = np.empty(real.shape[0], dtype=np.complex128)
    for k in range(real.shape[0]):
        Lr[k] = response_at(real[k], args)
    peaks = np.empty((2, 3))
    _peaks_into(args, st, wd, resp, _order(wd), peaks)
    # The disk margin's peak: inf where |S - T| is not finite anywhere (where the square cannot tell).
    for k in range(nw + ne):
        q = _square(_HALF_ST, resp[k])
        if q != q and not math.isfinite(_half_s_minus_t(resp[k])):
            return wc[:nc], Lc[:nc], wp[:npc], Lp[:npc], sure[:npc], Lr, math.inf, peaks
    best, kbest = _grid_max(_HALF_ST, resp)
    lo, hi = wd[max(kbest - 1, 0)], wd[min(kbest + 1, nw + ne - 1)]
    if hi > lo:
        # Near its peak |S - T| is quadratic in w: locating w to 1e-7 puts the sup within ~1e-14.
        _golden(_HALF_ST, lo, hi, 1e-7, args, st)
        peak = peak_value(st)
        if math.isfinite(peak):
            best = max(best, peak)
    return wc[:nc], Lc[:nc], wp[:npc], Lp[:npc], sure[:npc], Lr, best, peaks


#: How many times the checked modal form's error bound Im L and Re L must exceed for their signs to be
#: certain (:func:`_sure`).
_SURE = 1e3


@leaf
def _sure(a: complex, b: complex) -> bool:
    """Are the signs of Im L at ``a`` and ``b`` (the checked modal form's L at two grid points), and of
    their Re L's sum, beyond its round-off? Inside the band ``|L| <= BAND`` the form agrees with a
    direct solve to ``FAST_RTOL (|L| + 1) max(1, |1 + L|)`` (:func:`~quadctl.analysis.freqresp.reproduces`,
    checked to a quarter of it at 24 points from 1e-4 rad/s to the Nyquist frequency, and measured to grow
    at most 2.3x between them); outside it nothing is certain."""
    if not (abs(a) <= BAND and abs(b) <= BAND):
        return False
    bound_a = _SURE * FAST_RTOL * (abs(a) + 1.0) * max(1.0, abs(1.0 + a))
    bound_b = _SURE * FAST_RTOL * (abs(b) + 1.0) * max(1.0, abs(1.0 + b))
    return abs(a.imag) > bound_a and abs(b.imag) > bound_b and abs(a.real + b.real) > bound_a + bound_b


def ss_margins(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray | None = None
) -> Margins:
    """Gain, phase and delay margins of the SISO loop ``L = C (sI - A)^-1 B + D``."""
    return _margins(LoopResponse.of(A, B, C, D, dt), w)


def _margins(L: LoopResponse, w: np.ndarray | None = None) -> Margins:
    return _analyse(L, frequency_grid(L.dt) if w is None else w).margins


#: The peaks of |S| and |T|: ``((Ms, w_s), (Mt, w_t))`` [-, rad/s], a peak None where ``1 + L`` vanishes.
Peaks = tuple[tuple[float | None, float | None], tuple[float | None, float | None]]


@dataclasses.dataclass(frozen=True)
class _Found:
    """What one compiled pass over L on a grid finds (:func:`_search`).

    Attributes
    ----------
    margins : Margins
    disk_peak : float
        The peak of ``|S - T| / 2`` (inf on the stability boundary).
    peaks : Peaks
        |S| and |T| (:func:`sensitivity_peaks`).
    sure : frozenset of float
        The phase crossings [rad/s] a checked modal form is certain of (:func:`_confirmed`).
    """

    margins: Margins
    disk_peak: float
    peaks: Peaks
    sure: frozenset[float]


def _analyse(
    L: LoopResponse,
    w: np.ndarray,
    disk_extra: np.ndarray | None = None,
    pre: np.ndarray | None = None,
    checked: bool = False,
) -> _Found:
    """The classical margins on the grid ``w``, the disk margin's peak of ``|S - T| / 2`` and the peaks of
    |S| and |T| over ``w`` and the points ``disk_extra`` (see :func:`_search`; ``pre``: L there, when
    already evaluated, by a modal form :func:`closed_agrees` accepted when ``checked``)."""
    real = np.array(_real_points(L))
    extra = np.zeros(0) if disk_extra is None else disk_extra
    given = np.zeros(0, dtype=complex) if pre is None else np.ascontiguousarray(pre)
    wc_a, at_wc_a, cands_a, at_c_a, sure_a, at_real_a, peak, st_peaks = _search(
        L.data, np.ascontiguousarray(w, dtype=float), extra, real, given, checked
    )
    # A handful of crossings: plain floats are cheaper than numpy calls on arrays this small.
    wc, at_wc, cands, at_c = wc_a.tolist(), at_wc_a.tolist(), cands_a.tolist(), at_c_a.tolist()
    # L is real at w = 0 and, for a sampled loop, at the Nyquist frequency pi/T (z = 1 and z = -1):
    # a crossing can sit exactly there, where no sign change of Im L announces it. The checked modal
    # form is sure of its value there inside its checked band (|L| <= BAND), as of a crossing
    # :func:`_sure` accepts; anywhere else :func:`_confirmed` evaluates L there again.
    at_real = [(x, z) for x, z in zip(real.tolist(), at_real_a.tolist(), strict=True) if x not in cands]
    sure = frozenset(
        [x for x, y in zip(cands, sure_a.tolist(), strict=True) if y]
        + [x for x, z in at_real if checked and abs(z) <= BAND and _crossing_value(z)]
    )
    pairs = list(zip(cands, at_c, strict=True)) + at_real
    kept = sorted(((x, z) for x, z in pairs if _crossing_value(z)), key=lambda p: p[0])
    w180 = [x for x, _ in kept]
    GM = [1.0 / abs(z) for _, z in kept]
    PM = [math.degrees(cmath.phase(z)) % 360.0 - 180.0 for z in at_wc]
    if GM:
        k = min(range(len(GM)), key=lambda i: abs(math.log(GM[i])))
        gm, wpc = GM[k], w180[k]
    else:
        gm, wpc = math.inf, math.nan
    if PM:
        k = min(range(len(PM)), key=lambda i: abs(PM[i]))
        pm, wgc = PM[k], wc[k]
        dm = min(
            (math.radians(p) if p >= 0 else math.radians(p) + 2 * math.pi) / x for p, x in zip(PM, wc, strict=True)
        )
        if pm < 0:
            dm = 0.0
    else:
        pm, wgc, dm = math.inf, math.nan, math.inf
    margins = Margins(gm, pm, wpc, wgc, dm, np.array(PM), np.array(wc), np.array(GM), np.array(w180))
    return _Found(margins, float(peak), _peak_pairs(st_peaks), sure)


def _crossing_value(z: complex) -> bool:
    """Is L = ``z`` at a phase crossing one that counts: Re L < 0, and |L| neither beyond 1e12 (a pole on
    the point: infinite L) nor below 1e-12 (a zero of L, whose sign of Re L is round-off: a "crossing" at
    the Nyquist frequency with a gain margin of 330 dB)?"""
    return z.real < 0 and 1.0 / _FINITE < abs(z) < _FINITE


def _peak_pairs(peaks: np.ndarray) -> Peaks:
    """:data:`Peaks` from the compiled ``[peak, at, finite]`` rows of |S| and |T| (:func:`_peaks_into`)."""
    s, t = ((float(p), float(at)) if finite else (None, float(at)) for p, at, finite in peaks.tolist())
    return s, t


def _disk_alpha(peak: float) -> float:
    """The disk margin from the peak of ``|S - T| / 2`` (0 on the stability boundary, where it is inf)."""
    if not math.isfinite(peak):
        return 0.0
    return 1.0 / peak if peak > 0 else math.inf


def _nyquist(dt: float | None) -> np.ndarray | None:
    """The disk margin's extra point: the Nyquist frequency of a sampled loop [rad/s]."""
    return None if dt is None else np.array([math.pi / dt])


def _real_points(L: LoopResponse) -> list[float]:
    """Frequencies where L is real by symmetry: 0, and pi/T for a sampled loop [rad/s]."""
    return [0.0] if L.dt is None else [0.0, math.pi / L.dt]


def disk_margin(L: LoopResponse, w: np.ndarray | None = None) -> float:
    """Balanced disk margin ``alpha = 1 / max_w |(1 - L) / (2 (1 + L))|`` of a negative-feedback loop.

    The peak of ``|S - T| / 2`` is found on the grid ``w`` and refined with a bounded scalar
    golden-section search between the neighbouring grid points (Seiler, Packard and Gahinet 2020, eq. 12
    at skew 0). Returns 0 where ``1 + L`` vanishes on the grid (the loop is on the stability boundary).
    """
    # Up to the Nyquist frequency itself: a sampled loop's |S - T| often peaks there.
    w = np.logspace(-3, math.log10(1e4 if L.dt is None else math.pi / L.dt), 400) if w is None else w
    return _disk_alpha(_analyse(L, w).disk_peak)


def disk_intervals(alpha: float) -> tuple[tuple[float, float | None], float]:
    """The balanced disk's gain interval [dB] and phase margin [deg] for disk margin ``alpha``.

    ``gamma in [(2 - a) / (2 + a), (2 + a) / (2 - a)]`` and ``phi = 2 atan(a / 2)`` (Seiler, Packard and
    Gahinet 2020, sec. 3, skew 0); for ``a >= 2`` the gain increase is unbounded.
    """
    lo = 20 * math.log10((2 - alpha) / (2 + alpha)) if alpha < 2 else -math.inf
    hi = 20 * math.log10((2 + alpha) / (2 - alpha)) if alpha < 2 else None
    return (lo, hi), math.degrees(2 * math.atan(alpha / 2))


_UNSTABLE = "nominal loop not stable: a margin is the distance to instability of a stable loop"


def channel_margins(
    loop: ClosedLoop,
    channel: int,
    *,
    stable: bool = True,
    grid_points: int = 2000,
    eigen: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> ChannelMargins:
    """Margins at ``channel`` (index into ``loop.channel_names``).

    Parameters
    ----------
    stable : bool
        Whether the nominal closed loop is stable; when it is not, every margin is None with the reason.
    grid_points : int
        Log-spaced frequencies that bracket the crossings (each is then refined to round-off); a sweep
        uses fewer.
    eigen : tuple of ndarray, optional
        The closed loop's eigenvalues, eigenvectors and their inverse (:func:`closed_eigen`), shared by
        its channels; computed here when not given.
    """
    if not stable:
        return loop_margins(loop.channel_names[channel], None, stable=False)
    A, B, C = broken_loop(loop, channel)
    return loop_margins(loop.channel_names[channel], (A, B, C, loop.dt), grid_points=grid_points, closed=eigen)


def all_channel_margins(
    loop: ClosedLoop,
    *,
    stable: bool = True,
    grid_points: int = 2000,
    eigen: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[ChannelMargins, ...]:
    """:func:`channel_margins` of every channel of ``loop``, with one check of the closed loop's modal
    form for all of them.

    The channels share the closed loop, so its partial fractions (``eigen``: :func:`closed_eigen`) are
    checked once, against a direct LU solve of ``(sI - A) x = B`` for every channel's injection at the
    24 check points of :meth:`LoopResponse.of`, with the same tolerances on L. A channel that fails
    the check gets its own :meth:`LoopResponse.of` (and the Hessenberg solve where that fails too).
    """
    names = loop.channel_names
    if not stable:
        return tuple(loop_margins(n, None, stable=False) for n in names)
    if eigen is None or not names or loop.A.shape[0] == 0:
        return tuple(channel_margins(loop, i, grid_points=grid_points, eigen=eigen) for i in range(len(names)))
    lam, V, Vi = eigen
    # The channels' injections and outputs; a broken loop's A is assembled only for a channel whose
    # modal form fails its check.
    ports_b, ports_c = channel_ports(loop)
    bs = np.ascontiguousarray(ports_b, dtype=float)
    cs = np.ascontiguousarray(-ports_c, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        residues = (cs @ V) * (Vi @ bs.T).T
    dt = 0.0 if loop.dt is None else float(loop.dt)
    poles = np.ascontiguousarray([lam.real, lam.imag])
    res = np.ascontiguousarray(np.stack([residues.real, residues.imag], axis=1))
    ok = closed_agrees(np.ascontiguousarray(loop.A, dtype=float), bs, cs, poles, res, frequency_grid(loop.dt, 24), dt)
    out = []
    w = frequency_grid(loop.dt, grid_points)
    extra = _nyquist(loop.dt)
    by_pole = np.ascontiguousarray(res.transpose(2, 1, 0))
    pre = modal_grid(poles, by_pole, 0.0, w if extra is None else np.concatenate([w, extra]), dt)
    # Where the modal form gives an infinite L away from w = 0 (T = 1 in round-off), the compiled path has
    # lost its accuracy there: that channel is evaluated the robust way instead.
    finite = np.isfinite(pre).all(axis=1)
    for i, n in enumerate(names):
        if ok[i] and finite[i]:
            empty = np.zeros((0, 0))
            L = LoopResponse(H=empty, b=bs[i], c=cs[i], d=0.0, dt=loop.dt, poles=lam, residues=residues[i])
            direct = functools.partial(_direct_channel, loop, i)
            out.append(_response_margins(n, L, grid_points, w, pre[i], direct=direct, checked=True))
        else:
            out.append(channel_margins(loop, i, grid_points=grid_points, eigen=eigen))
    return tuple(out)


def loop_margins(
    name: str,
    broken: tuple[np.ndarray, np.ndarray, np.ndarray, float | None] | None,
    *,
    stable: bool = True,
    grid_points: int = 2000,
    closed: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> ChannelMargins:
    """Margins of a loop broken anywhere: ``broken = (A, B, C, dt)`` from the injection ``w`` to the
    signal ``y`` computed at the break (the loop transfer is ``L = -C (sI - A)^-1 B``, or in z).
    ``closed``: the eigen-decomposition of ``A + B C`` (see :func:`channel_margins`).

    Parameters
    ----------
    name : str
        What the break is called in the report.
    stable : bool
        Whether the closed loop is stable; when it is not (or ``broken`` is None), every margin is None
        with the reason.
    """
    if not stable or broken is None:
        keys = (
            "gain_margin_db",
            "gain_margin_lower_db",
            "gain_margin_upper_db",
            "phase_margin_deg",
            "delay_margin_s",
            "disk_margin",
            "disk_gain_margin_db",
            "disk_phase_margin_deg",
        )
        return ChannelMargins(name, None, None, None, None, None, None, dict.fromkeys(keys, _UNSTABLE))
    A, B, C, dt = broken
    L = LoopResponse.of(A, B, -C, np.zeros((1, 1)), dt, closed)
    return _response_margins(name, L, grid_points, direct=lambda w: direct_response(A, B, C, dt, w))


def _direct_channel(loop: ClosedLoop, channel: int, w: np.ndarray) -> np.ndarray:
    """:func:`direct_response` of ``loop`` broken at ``channel`` (assembled only when asked)."""
    A, B, C = broken_loop(loop, channel)
    return direct_response(A, B, C, loop.dt, w)


def _confirmed(
    mg: Margins,
    grid: np.ndarray,
    real: Sequence[float],
    direct: Callable[[np.ndarray], np.ndarray] | None,
    sure: Collection[float] = (),
) -> list[tuple[float, float]]:
    """The phase crossings ``(frequency, gain-margin factor)`` of ``mg`` that a direct evaluation confirms.

    Next to a loop's multiple integrators the phase of L hugs -180 deg (a double integrator is exactly
    -180 deg, and the rest of the loop adds a lead of 1e-5 rad or less at 1e-4 rad/s) while |L| reaches
    1e9. There the fast forms' round-off in L (the modal form's ``L = T / (1 - T)`` with T = 1 - 1e-9,
    or a Hessenberg transform that splits a Jordan block by the square root of its round-off) exceeds
    the lead and flips the sign of Im L: a phase crossing that does not exist, reported as a gain
    margin of -178 dB. Every crossing found between two grid points is therefore tested again with
    :func:`direct_response`, which keeps the integrators exact: it stands if Im L changes sign, with
    Re L < 0, between the grid points around it (or the next ones out, where it sits on a grid point).
    A genuine crossing has |Im L| / |L| of about the grid step (1e-2) there, far above any form's
    round-off; a round-off one has the sign the 50-digit solve gives, on both sides. At the points where
    L is real by symmetry (w = 0, the Nyquist frequency) there is no sign change to test: L is evaluated
    there again, and the crossing stands if the direct value still counts (Re L < 0, |L| < 1e12). A loop
    whose broken channel keeps a multiple integrator has a pole of L at w = 0, where a fast form's L is
    a round-off value of either sign: on ``configs/crazyflie/crazyflie_tuned.yaml`` two rotor
    channels reported a crossing there with gain margins of -222.7 and -218.0 dB, at |L| of about 1e11,
    where the direct solve gives 1e18 (2026-12-22).

    ``sure``: the crossings found on a modal form that :func:`closed_agrees` checked against a direct
    solve, where its values at both grid points around the crossing are in the checked band and their
    Im L and Re L exceed the checked error bound a thousandfold (:func:`_sure`): no round-off can have
    made that sign change, and the crossing stands untested. On the default study that is every
    crossing (|Im L| / |L| of 1.8e-3 to 2.7e-2 at the grid points, 2026-12-22), and 0.65 ms of a sweep
    sample's 2.5 ms analysis.
    """
    pairs = list(zip(mg.all_phase_crossovers.tolist(), mg.all_gain_margins.tolist(), strict=True))
    between = [x for x, _ in pairs if x not in real and x not in sure]
    on = [x for x, _ in pairs if x in real and x not in sure]
    if direct is None or not (between or on):
        return pairs
    # The four grid points around each crossing between them, and each real point itself, in one
    # direct evaluation.
    at = np.clip(np.searchsorted(grid, between) - 1, 1, len(grid) - 3)
    probes = direct(np.concatenate([grid[(at[:, None] + np.arange(-1, 3)).ravel()], on]))
    around = probes[: 4 * len(between)].reshape(len(between), 4)
    stands = {x: _sign_change(p[1], p[2]) or _sign_change(p[0], p[3]) for x, p in zip(between, around, strict=True)}
    stands.update((x, _crossing_value(complex(z))) for x, z in zip(on, probes[4 * len(between) :], strict=True))
    return [(x, g) for x, g in pairs if stands.get(x, True)]


def _sign_change(a: complex, b: complex) -> bool:
    """Does Im L change sign from ``a`` to ``b`` with Re L < 0 there (a phase crossing between them)?"""
    return bool(np.sign(a.imag) != np.sign(b.imag) and a.real + b.real < 0)


def _response_margins(
    name: str,
    L: LoopResponse,
    grid_points: int,
    w: np.ndarray | None = None,
    pre: np.ndarray | None = None,
    *,
    direct: Callable[[np.ndarray], np.ndarray] | None = None,
    checked: bool = False,
) -> ChannelMargins:
    """The :class:`ChannelMargins` of the loop transfer ``L`` (see :func:`loop_margins`); ``w``: the
    grid of ``grid_points`` frequencies, and ``pre``: L on it then at the Nyquist frequency, when the
    caller has them; ``direct``: L at given frequencies by :func:`direct_response`, which confirms each
    phase crossing (:func:`_confirmed`) that ``pre`` leaves in doubt when ``checked`` (``pre`` is the modal
    form :func:`closed_agrees` accepted)."""
    dt = L.dt
    grid = frequency_grid(dt, grid_points) if w is None else w
    nyquist = _nyquist(dt)
    if pre is None:
        # L on the grid once, for the margins' search and the sensitivity peaks alike: on the Hessenberg
        # path each point is an O(n^2) solve, and a 100-sample delay's 420-state report took 11.0-12.4 s
        # evaluating the grid twice, 7.2-7.3 s once (2026-12-21, with the batched confirmation below).
        pre = L(grid if nyquist is None else np.concatenate([grid, nyquist]))
    # One pass serves both searches: the margins' grid, and for the disk margin the same grid up to the
    # Nyquist frequency itself (a sampled loop's |S - T| often peaks there).
    found = _analyse(L, grid, nyquist, pre, checked)
    mg, peak, peaks = found.margins, found.disk_peak, found.peaks
    reasons: dict[str, str] = {}
    pairs = [(x, g) for x, g in _confirmed(mg, grid, _real_points(L), direct, found.sure) if math.isfinite(g) and g > 0]
    dbs = [20 * math.log10(g) for _, g in pairs]
    crossings = tuple(Crossing(float(x), d) for (x, _), d in zip(pairs, dbs, strict=True))
    lower = max((d for d in dbs if d < 0), default=None)
    upper = min((d for d in dbs if d >= 0), default=None)
    if lower is None:
        reasons["gain_margin_lower_db"] = "no gain reduction destabilises the loop (no crossing below 0 dB)"
    if upper is None:
        reasons["gain_margin_upper_db"] = "no gain increase destabilises the loop (no crossing above 0 dB)"
    sides = [d for d in (lower, upper) if d is not None]
    gm_db = min(sides, key=abs) if sides else None
    binding = next((c for c in crossings if c.gain_margin_db == gm_db), None)
    if gm_db is None:
        reasons["gain_margin_db"] = "infinite: the loop phase never crosses -180 deg"
    pm = None if math.isinf(mg.phase_margin_deg) else mg.phase_margin_deg
    if pm is None:
        reasons["phase_margin_deg"] = "infinite: the loop gain never crosses 1"
    delay = None if math.isinf(mg.delay_margin) else mg.delay_margin
    if delay is None:
        reasons["delay_margin_s"] = "no gain crossover: any delay is tolerated"
    elif pm is not None and pm < 0:
        reasons["delay_margin_s"] = "negative phase margin: no delay is tolerated"
    dm_val = _disk_alpha(peak)
    dm: float | None = dm_val if math.isfinite(dm_val) else None
    disk_gm: tuple[float, float | None] | None = None
    disk_pm: float | None = None
    if dm is None:
        reasons["disk_margin"] = "infinite: |S - T| vanishes at every frequency"
    else:
        disk_gm, disk_pm = disk_intervals(dm)
        if disk_gm[1] is None:
            reasons["disk_gain_margin_db"] = "upper end unbounded (disk margin >= 2)"
    return ChannelMargins(
        channel=name,
        gain_margin_db=gm_db,
        phase_margin_deg=pm,
        delay_margin_s=delay,
        disk_margin=dm,
        gain_crossover_rad_s=None if math.isnan(mg.gain_crossover) else mg.gain_crossover,
        phase_crossover_rad_s=None if binding is None else binding.frequency_rad_s,
        reasons=reasons,
        gain_margin_lower_db=lower,
        gain_margin_upper_db=upper,
        crossings=crossings,
        disk_gain_margin_db=disk_gm,
        disk_phase_margin_deg=disk_pm,
        sensitivity_peak=peaks[0][0],
        sensitivity_peak_rad_s=peaks[0][1],
        complementary_peak=peaks[1][0],
        complementary_peak_rad_s=peaks[1][1],
    )


def worst_margin(margins: Sequence[ChannelMargins], attr: str) -> float | None:
    """The worst channel's margin ``attr`` (``phase_margin_deg``, ``delay_margin_s``, ...; None when no
    channel has one). The gain margin binds on either side: the one nearest 0 dB, its sign kept."""
    vals = [getattr(m, attr) for m in margins if getattr(m, attr) is not None]
    if not vals:
        return None
    return min(vals, key=abs) if attr == "gain_margin_db" else min(vals)


def sensitivity_peaks(L: LoopResponse, w: np.ndarray, pre: np.ndarray | None = None) -> Peaks:
    """``((Ms, w_s), (Mt, w_t))``: the peaks of ``|S| = |1 / (1 + L)|`` and ``|T| = |L / (1 + L)|`` over
    ``w`` and, for a sampled loop, the Nyquist frequency [-, rad/s], each refined by a golden-section
    search (compiled, :func:`_grid_peaks`) between the grid points around the largest
    value. ``pre``: L on ``w`` then at the Nyquist frequency, when already evaluated. None where
    ``1 + L`` vanishes (the stability boundary).
    """
    pts = np.asarray(w, dtype=float)
    if L.dt is not None:
        pts = np.concatenate([pts, [math.pi / L.dt]])
    Lw = np.asarray(pre) if pre is not None and len(pre) == len(pts) else L(pts)
    # One compiled pass (0.2 ms a channel in numpy's masked arrays and the refinement's two calls).
    return _peak_pairs(_grid_peaks(L.data, np.ascontiguousarray(pts), np.ascontiguousarray(Lw, dtype=complex)))
