"""Step-response metrics shared by the simulator and the linear predictions.

Definitions follow python-control's ``step_info`` (10-90 % rise time, 2 %
settling band, overshoot in percent of the step), measured from the initial
value toward the commanded ``reference``, so a run that never reaches the
target reports ``None`` instead of a misleading number.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["StepMetrics", "at_rotor_limit", "step_metrics"]


@dataclasses.dataclass(frozen=True)
class StepMetrics:
    """Step-response figures of one signal.

    Attributes
    ----------
    rise_time : float or None
        10 % to 90 % of the step [s]; None if 90 % is never reached.
    settling_time : float or None
        Time after which the signal stays within 2 % of the step around the
        reference [s]; None if it does not settle within the record.
    overshoot : float
        Peak excursion beyond the reference, percent of the step (>= 0).
    peak : float
        Largest deviation from the initial value, in the signal's unit.
    peak_time : float
        [s].
    steady_state_error : float
        ``reference - final value``, in the signal's unit.
    step : float
        ``reference - initial value``.
    """

    rise_time: float | None
    settling_time: float | None
    overshoot: float
    peak: float
    peak_time: float
    steady_state_error: float
    step: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    reference: float,
    *,
    settling_band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepMetrics:
    """Metrics of a response ``y(t)`` moving from ``y[0]`` toward ``reference``.

    Parameters
    ----------
    t : ndarray, shape (k,)
        [s].
    y : ndarray, shape (k,)
    reference : float
        Commanded final value.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    dy = y - y[0]
    step = float(reference - y[0])
    if step == 0.0 or not np.isfinite(step):
        raise ValueError("step_metrics needs a non-zero finite step (reference != initial value)")
    s = np.sign(step)
    lo = np.nonzero(s * (dy - rise_limits[0] * step) >= 0)[0]
    hi = np.nonzero(s * (dy - rise_limits[1] * step) >= 0)[0]
    rise = float(t[hi[0]] - t[lo[0]]) if hi.size and lo.size else None
    outside = np.nonzero(np.abs(dy / step - 1.0) >= settling_band)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    settling = float(t[settled]) if settled < len(t) else None
    y_os = float((s * dy).max())
    overshoot = max(0.0, 100.0 * (y_os - abs(step)) / abs(step))
    k = int(np.abs(dy).argmax())
    return StepMetrics(
        rise_time=rise,
        settling_time=settling,
        overshoot=overshoot,
        peak=float(abs(dy[k])),
        peak_time=float(t[k]),
        steady_state_error=float(reference - y[-1]),
        step=step,
    )


def at_rotor_limit(thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> np.ndarray:
    """Per sample: is any rotor at (within 1e-9 of) or beyond its thrust limits?

    Parameters
    ----------
    thrust : ndarray, shape (k, n)
        [N].
    fmin, fmax : ndarray, shape (n,)
        [N].

    Returns
    -------
    ndarray of bool, shape (k,)
    """
    tol = 1e-9 * fmax
    return np.any((thrust >= fmax - tol) | (thrust <= fmin + tol), axis=1)
