"""Sampled filters as flight stacks run them: PX4's ``LowPassFilter2p`` (a 2nd-order Butterworth in direct
form II, also the PD cascade's gyro low-pass) and ``AlphaFilter`` (PX4 ``src/lib/mathlib/math/filter``)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["lowpass2_coefficients", "lowpass2", "alpha"]


def lowpass2_coefficients(sample_hz: float, cutoff_hz: float) -> tuple[float, float, float, float, float] | None:
    """PX4's ``LowPassFilter2p`` coefficients (b0, b1, b2, a1, a2), or None when PX4 disables it."""
    if cutoff_hz <= 0 or cutoff_hz >= sample_hz / 2:
        return None
    ohm = math.tan(math.pi / (sample_hz / cutoff_hz))
    c = 1.0 + 2.0 * math.cos(math.pi / 4) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    return b0, 2 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4) * ohm + ohm * ohm) / c


def lowpass2(
    coeffs: tuple[float, float, float, float, float] | None,
    sample: np.ndarray,
    z: np.ndarray,
    zn: np.ndarray,
    r1: slice,
    r2: slice,
) -> np.ndarray:
    """One ``LowPassFilter2p::apply`` (direct form II) on ``sample``, delay elements ``z[r1], z[r2]`` written
    to ``zn``; the sample itself when PX4 disables the filter (``coeffs`` None)."""
    if coeffs is None:
        return sample
    b0, b1, b2, a1, a2 = coeffs
    d0 = sample - z[..., r1] * a1 - z[..., r2] * a2
    zn[..., r2] = z[..., r1]
    zn[..., r1] = d0
    return d0 * b0 + z[..., r1] * b1 + z[..., r2] * b2


def alpha(sample_hz: float, cutoff_hz: float) -> float | None:
    """PX4's ``AlphaFilter`` gain ``dt / (dt + 1 / (2 pi fc))``, or None when off."""
    if cutoff_hz <= 0:
        return None
    dt = 1.0 / sample_hz
    return dt / (dt + 1.0 / (2 * math.pi * cutoff_hz))
