"""Scalar pieces the compiled flight-stack cascades share (:mod:`~quadctl.controllers.compiled_px4`,
:mod:`~quadctl.controllers.compiled_crazyflie`): the second-order low-pass, the tick counter within the
multi-rate schedule's period, and the Z-X-Y rotation matrix.

Each is the scalar form of the numpy code the Python laws run (:func:`quadctl.controllers.filters.lowpass2`,
:class:`~quadctl.controllers.cascade_law.CascadeMaps` ``compute``, :func:`quadctl.rotations.euler_to_rotmat`),
operation for operation, so the compiled laws agree with the Python ones to round-off.
"""

from __future__ import annotations

import math

import numpy as np

from quadctl._numba import leaf

__all__ = ["lowpass2", "tick", "rotmat_into"]


@leaf
def lowpass2(p: np.ndarray, o: int, st: np.ndarray, r1: int, r2: int, sample: float) -> float:
    """One ``LowPassFilter2p::apply`` / ``lpf2pApply`` (direct form II) on ``sample``: on when ``p[o]`` is
    nonzero, coefficients ``b0, b1, b2, a1, a2`` at ``p[o + 1 : o + 6]``, delays at ``st[r1]``, ``st[r2]``."""
    if p[o] == 0.0:
        return sample
    z1, z2 = st[r1], st[r2]
    d0 = sample - z1 * p[o + 4] - z2 * p[o + 5]
    st[r2] = z1
    st[r1] = d0
    return d0 * p[o + 1] + z1 * p[o + 2] + z2 * p[o + 3]


@leaf
def tick(st: np.ndarray, at: int, period: int) -> int:
    """This sample's place in the schedule's period (the counter at ``st[at]``), the counter advanced."""
    phase = int(st[at])
    st[at] = float((phase + 1) % period)
    return phase


@leaf
def rotmat_into(phi: float, theta: float, psi: float, out: np.ndarray, o: int) -> None:
    """``Rz(psi) Rx(phi) Ry(theta)`` (body to world) row-major into ``out[o : o + 9]``."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, s_t = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    out[o], out[o + 1], out[o + 2] = cp * ct - sf * sp * s_t, -cf * sp, cp * s_t + ct * sf * sp
    out[o + 3], out[o + 4], out[o + 5] = sp * ct + cp * sf * s_t, cf * cp, sp * s_t - cp * ct * sf
    out[o + 6], out[o + 7], out[o + 8] = -cf * s_t, sf, cf * ct
