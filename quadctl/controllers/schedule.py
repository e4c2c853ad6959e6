"""When a multi-rate cascade's outer loops run, on its fastest loop's samples (PX4's asynchronous loops, the Crazyflie's
fixed 1 kHz / 500 Hz / 100 Hz ticks)."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

__all__ = ["MAX_PERIOD", "Schedule"]


#: The longest common period of the loop rates the exact periodic model is built over [rate-loop samples].
MAX_PERIOD = 4000


@dataclasses.dataclass(frozen=True)
class Schedule:
    """When PX4's outer loops run on the rate loop's samples, over one common period.

    PX4 runs its loops asynchronously: the attitude loop on each attitude estimate (``IMU_INTEG_RATE``),
    the position loop on each estimator output (``EKF2_PREDICT_US``), the rate loop on each gyro sample
    (``IMU_GYRO_RATEMAX``). An outer loop's output is used by the rate loop from its next sample on, so
    on the rate loop's grid an outer loop with ticks at ``j / r`` runs at the first rate-loop sample at
    or after each tick and holds its output in between. With rates that do not divide (800/250 Hz)
    the runs are unevenly spaced (every 3 or 4 samples) and the pattern repeats over the common period
    (16 samples, 20 ms for 800/250/100 Hz).

    Attributes
    ----------
    period : int
        Rate-loop samples per common period.
    att_run, pos_run : tuple of bool
        Whether the attitude / position loop runs at each sample of the period.
    pos_steps : tuple of int
        Rate-loop samples since the position loop's previous run (its ``dt`` in samples), per sample.
    """

    period: int
    att_run: tuple[bool, ...]
    pos_run: tuple[bool, ...]
    pos_steps: tuple[int, ...]

    @staticmethod
    def build(gyro_hz: float, att_hz: float, pos_hz: float) -> Schedule:
        """The schedule of loops at ``att_hz`` and ``pos_hz`` (each at most ``gyro_hz``) on ``gyro_hz``.

        Raises
        ------
        ValueError
            When the common period exceeds :data:`MAX_PERIOD` samples.
        """
        g = Fraction(gyro_hz).limit_denominator(10**6)
        ratios = [Fraction(r).limit_denominator(10**6) / g for r in (att_hz, pos_hz)]
        period = math.lcm(*(r.denominator for r in ratios))
        if period > MAX_PERIOD:
            raise ValueError(period)
        runs = []
        for r in ratios:
            ticks = [math.floor(k * r) for k in range(-1, period)]  # ticks in (.., k / g], exactly
            runs.append(tuple(k == 0 or ticks[k + 1] > ticks[k] for k in range(period)))
        last = max(k for k in range(period) if runs[1][k]) - period
        steps = []
        for k in range(period):
            steps.append(k - last)
            if runs[1][k]:
                last = k
        return Schedule(period, runs[0], runs[1], tuple(steps))
