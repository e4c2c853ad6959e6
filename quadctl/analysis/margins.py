"""Loop-at-a-time margins at each plant input channel.

The loop transfer ``L`` at a channel is evaluated from its state-space form by
direct solves ``C (sI - A)^-1 B`` (``s = jw`` or ``e^{jw dt}``): converting a
30-state loop with many cancelling modes to polynomials, as
``control.stability_margins`` does by default, loses all accuracy. Crossovers
are bracketed on a dense grid and refined with ``brentq``; the reported gain and
phase margins follow python-control's conventions (the gain margin closest to
0 dB either side, the phase margin smallest in magnitude), so a well-conditioned
SISO loop gives the same numbers as ``control.stability_margins`` (tested). The
delay margin is the smallest ``PM_k / w_gc,k`` over all gain crossovers. The
balanced disk margin comes from ``control.disk_margins``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq

from quadctl.analysis.closed_loop import ClosedLoop, broken_loop

__all__ = ["ChannelMargins", "channel_margins", "loop_transfer", "frequency_response", "ss_margins", "Margins"]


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


def frequency_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray
) -> np.ndarray:
    """SISO frequency response at ``w`` [rad/s] by batched linear solves, shape (len(w),)."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    s = 1j * w if dt is None else np.exp(1j * w * dt)
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    rhs = np.broadcast_to(B[None, :, :1].astype(complex), (len(w), n, 1))
    x = np.linalg.solve(M, rhs)[..., 0]
    return x @ C[0] + D[0, 0]


def ss_margins(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, w: np.ndarray | None = None
) -> Margins:
    """Gain, phase and delay margins of the SISO loop ``L = C (sI - A)^-1 B + D``."""
    if w is None:
        hi = 1e4 if dt is None else 0.9999 * math.pi / dt
        w = np.logspace(-4, math.log10(hi), 2000)

    def H(x: float) -> complex:
        return complex(frequency_response(A, B, C, D, dt, np.array([x]))[0])

    resp = frequency_response(A, B, C, D, dt, w)
    mag = np.abs(resp) - 1.0
    idx = np.nonzero(np.diff(np.sign(mag)) != 0)[0]
    wc = np.array([brentq(lambda x: abs(H(x)) - 1.0, w[i], w[i + 1], xtol=1e-14, rtol=1e-13) for i in idx])
    im = resp.imag
    idx = np.nonzero((np.diff(np.sign(im)) != 0) & (resp.real[:-1] + resp.real[1:] < 0))[0]
    w180 = np.array([brentq(lambda x: H(x).imag, w[i], w[i + 1], xtol=1e-14, rtol=1e-13) for i in idx])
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


def loop_transfer(loop: ClosedLoop, channel: int):
    """Loop transfer ``L`` at plant input ``channel`` as a python-control system (negative feedback)."""
    import control

    A, B, C = broken_loop(loop, channel)
    return control.ss(A, B, -C, np.zeros((1, 1)), dt=0 if loop.dt is None else loop.dt)


def channel_margins(loop: ClosedLoop, channel: int) -> ChannelMargins:
    """Margins at ``channel`` (index into ``loop.channel_names``)."""
    import control

    A, B, C = broken_loop(loop, channel)
    C = -C
    D = np.zeros((1, 1))
    mg = ss_margins(A, B, C, D, loop.dt)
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
    hi = 1e4 if loop.dt is None else 0.999 * math.pi / loop.dt
    dm: float | None
    try:
        L = control.ss(A, B, C, D, dt=0 if loop.dt is None else loop.dt)
        dm_val, _, _ = control.disk_margins(L, np.logspace(-3, math.log10(hi), 400))
        dm = float(dm_val) if np.isfinite(dm_val) else None
        if dm is None:
            reasons["disk_margin"] = "not finite"
    except Exception as exc:  # disk_margins needs a well-posed loop; report rather than abort
        dm = None
        reasons["disk_margin"] = f"not computed: {exc}"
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
