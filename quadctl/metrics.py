"""Step-response metrics shared by the simulator and the linear predictions.

Rise time (10-90 %), settling time (2 % band) and overshoot follow
python-control's ``step_info`` on the response relative to its initial value,
measured against the loop's *true steady state*: the final value of the
closed loop (its DC gain, as ``step_info`` takes it from a system), which is
the set-point for a loop that tracks it, and the rest point under a constant
bias for one that does not (no integral action under a payload). A run that
is still outside the band at its end has not settled: its settling time is
``None`` with the reason. Nor has one whose last samples are inside the band
while the loop will still swing out of it (a lightly damped loop passing the
band mid-swing as the run ends): the caller passes the loop's own prediction
of the response after the run (``tail``), and a response that leaves the band
there is not settled either. A response that never reached its final value has
no overshoot to measure (``None``), unless it settled below it. How far the last sample is from the commanded
set-point is the ``steady_state_error``, reported next to them. A figure that
does not exist is ``None`` with its reason.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from quadctl._numba import leaf

__all__ = [
    "StepMetrics",
    "at_rotor_limit",
    "limit_fraction",
    "rotor_limit_fraction",
    "saturated_fraction",
    "step_metrics",
]


@dataclasses.dataclass(frozen=True)
class StepMetrics:
    """Step-response figures of one signal.

    Attributes
    ----------
    rise_time : float or None
        10 % to 90 % of the final value (the loop's steady state) [s].
    settling_time : float or None
        Time after which the signal stays within 2 % of its final value [s]; None when it is outside
        the band at the end of the run.
    overshoot : float or None
        Peak excursion beyond the final value, percent of the final value (>= 0).
    final_value : float
        The steady state measured against, relative to the initial value (the step for a loop that
        tracks its set-point).
    peak : float
        Largest deviation from the initial value, in the signal's unit.
    peak_time : float
        [s].
    steady_state_error : float
        ``reference - final value``: the tracking error left at the end, in the signal's unit.
    step : float
        ``reference - initial value``: the commanded step.
    reasons : dict of str
        Why a figure is None (``rise_time``, ``settling_time``, ``overshoot``).
    """

    rise_time: float | None
    settling_time: float | None
    overshoot: float | None
    peak: float
    peak_time: float
    steady_state_error: float
    step: float
    final_value: float
    reasons: dict[str, str] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in dataclasses.asdict(self).items() if k != "reasons"}
        d.update({f"{k}_reason": v for k, v in self.reasons.items()})
        return d


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    reference: float,
    *,
    settling_band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    final: float | None = None,
    tail: np.ndarray | None = None,
) -> StepMetrics:
    """Metrics of a response ``y(t)`` that started at ``y[0]`` and was commanded to ``reference``.

    Parameters
    ----------
    t : ndarray, shape (k,)
        [s].
    y : ndarray, shape (k,)
    reference : float
        Commanded final value.
    final : float, optional
        The loop's true steady state of ``y`` (same unit, absolute), when it is not ``reference``
        (a loop without integral action under a constant bias).
    tail : ndarray, shape (j,), optional
        ``y - final`` as the linear loop predicts it after the run's last sample, until its slowest mode
        has died out (:func:`quadctl.analysis.verification.linear_tail`): the run has settled only if
        that stays in the band too.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    dy = y - y[0]
    step = float(reference - y[0])
    if step == 0.0 or not np.isfinite(step):
        raise ValueError("step_metrics needs a non-zero finite step (reference != initial value)")
    final = float((reference if final is None else final) - y[0])
    k = int(np.abs(dy).argmax())
    reasons: dict[str, str] = {}
    rise = settling = overshoot = None
    if not np.isfinite(final) or final == 0.0 or np.sign(final) != np.sign(step):
        why = "the loop's steady state is at or behind its start (no final value to measure against)"
        reasons = {"rise_time": why, "settling_time": why, "overshoot": why}
    else:
        s = np.sign(final)
        lo = np.nonzero(s * (dy - rise_limits[0] * final) >= 0)[0]
        hi = np.nonzero(s * (dy - rise_limits[1] * final) >= 0)[0]
        if hi.size:
            rise = float(t[hi[0]] - t[lo[0]])
        else:
            reasons["rise_time"] = (
                f"never reached {100 * rise_limits[1]:g} % of its final value within the run (t = {t[-1]:.4g} s)"
            )
        outside = np.nonzero(np.abs(dy / final - 1.0) >= settling_band)[0]
        settled = 0 if outside.size == 0 else outside[-1] + 1
        later = None if tail is None else np.nonzero(np.abs(np.asarray(tail) / final) >= settling_band)[0]
        if settled >= len(t):
            reasons["settling_time"] = (
                f"not settled within the run: {100 * abs(float(dy[-1]) / final - 1.0):.3g} % from its final value "
                f"at the end (t = {t[-1]:.4g} s), outside the {100 * settling_band:g} % band"
            )
        elif later is not None and later.size:
            assert tail is not None
            swing = 100 * float(np.abs(tail).max() / abs(final))
            reasons["settling_time"] = (
                f"not settled: inside the {100 * settling_band:g} % band at the end of the run (t = {t[-1]:.4g} s) "
                f"only in passing: the loop swings out of it again, up to {swing:.3g} % of the step after the run "
                "(lengthen the run, or damp the slow mode)"
            )
        else:
            settling = float(t[settled])
        peak = float((s * dy).max())
        if peak < abs(final) and settling is None:
            reasons["overshoot"] = (
                f"never reached its final value within the run (at most {100 * peak / abs(final):.3g} % of it) "
                "and did not settle: its overshoot is not known"
            )
        else:
            overshoot = max(0.0, 100.0 * (peak - abs(final)) / abs(final))
    return StepMetrics(
        rise_time=rise,
        settling_time=settling,
        overshoot=overshoot,
        peak=float(abs(dy[k])),
        peak_time=float(t[k]),
        steady_state_error=float(reference - y[-1]),
        step=step,
        final_value=final,
        reasons=reasons,
    )


def at_rotor_limit(thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> np.ndarray:
    """Per sample: is any rotor at (within 1e-9 of) or beyond its thrust limits?

    Parameters
    ----------
    thrust : ndarray, shape (..., k, n)
        [N].
    fmin, fmax : ndarray, shape (n,), or (..., 1, n) for a batch of runs
        [N].

    Returns
    -------
    ndarray of bool, shape (..., k)
    """
    tol = 1e-9 * fmax
    return _any_rotor((thrust >= fmax - tol) | (thrust <= fmin + tol))


def limit_fraction(thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> float:
    """Fraction of the samples of one run where a rotor is at a thrust limit: ``at_rotor_limit(...).mean()``
    in one compiled pass (a sweep of a law flown in Python takes it for every run; the array form made 13 ns
    per sample of temporaries).

    Parameters
    ----------
    thrust : ndarray, shape (k, n)
        [N]; k >= 1.
    fmin, fmax : ndarray, shape (n,)
        [N].
    """
    t = np.ascontiguousarray(thrust, dtype=float)
    return rotor_limit_fraction(t, np.ascontiguousarray(fmin, dtype=float), np.ascontiguousarray(fmax, dtype=float))


@leaf
def rotor_limit_fraction(thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> float:
    """:func:`limit_fraction`'s compiled pass (float arrays, ``thrust`` (k, n) with k >= 1). The compiled
    flight applies the same test sample by sample as it records (:func:`quadctl.sim.kernel.reduce_sample`)."""
    hits = 0
    for k in range(thrust.shape[0]):
        for i in range(thrust.shape[1]):
            tol = 1e-9 * fmax[i]
            if thrust[k, i] >= fmax[i] - tol or thrust[k, i] <= fmin[i] + tol:
                hits += 1
                break
    return hits / thrust.shape[0]


def _any_rotor(mask: np.ndarray) -> np.ndarray:
    """``mask.any(axis=-1)`` for a short last axis (the rotors): one vectorised OR per rotor, where
    ``np.any`` over an axis of 4 runs its inner loop once per sample (2.3x slower here)."""
    if mask.shape[-1] == 0:
        return np.zeros(mask.shape[:-1], dtype=bool)
    out = mask[..., 0].copy()
    for i in range(1, mask.shape[-1]):
        out |= mask[..., i]
    return out


def saturated_fraction(thrust: np.ndarray, command: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> np.ndarray:
    """Fraction of samples where at least one rotor is at a thrust limit (:func:`at_rotor_limit`) or
    was asked for it or beyond (within 1e-9 of the upper limit): a lagging motor never reaches a
    limit its controller holds it at, and a law that clips itself never asks beyond one.

    Parameters
    ----------
    thrust, command : ndarray, shape (..., k, n)
        Applied and commanded rotor thrusts [N].
    fmin, fmax : ndarray, shape (n,), or (..., 1, n) for a batch of runs
        [N].

    Returns
    -------
    ndarray, shape (...)
    """
    tol = 1e-9 * fmax
    beyond = _any_rotor((command >= fmax - tol) | (command <= fmin + tol))
    return np.asarray((at_rotor_limit(thrust, fmin, fmax) | beyond).mean(axis=-1))
