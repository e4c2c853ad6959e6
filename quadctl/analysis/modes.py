"""Modal analysis: natural frequency, damping, time constant and dominant axis of each eigenvalue.

For a sampled loop the eigenvalue z maps to ``s = ln(z) / dt`` before
``wn = |s|``, ``zeta = -Re(s) / |s|`` and ``tau = -1 / Re(s)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadctl.states import CONFIGURATION_STATES, axis_of

__all__ = ["Mode", "modes", "verdict", "axis_of"]


@dataclasses.dataclass(frozen=True)
class Mode:
    """One closed-loop mode (one per complex-conjugate pair).

    Attributes
    ----------
    eigenvalue : complex
        s (continuous) or z (sampled).
    natural_frequency : float
        [rad/s] (``inf`` for a deadbeat z = 0).
    damping : float
        [-], negative for a growing mode.
    time_constant : float
        [s], ``inf`` for a mode on the stability boundary, negative when growing.
    axis : str
        Axis that dominates the eigenvector.
    """

    eigenvalue: complex
    natural_frequency: float
    damping: float
    time_constant: float
    axis: str


def _s_of(ev: complex, dt: float | None) -> complex:
    if dt is None:
        return complex(ev)
    if ev == 0:
        return complex(-math.inf, 0.0)
    return complex(np.log(complex(ev))) / dt


def modes(eigenvalues: np.ndarray, vectors: np.ndarray, state_names: tuple[str, ...], dt: float | None) -> list[Mode]:
    """Modes of the eigenvalues (one per conjugate pair), each with its dominant axis."""
    out = []
    for k, ev in enumerate(eigenvalues):
        if ev.imag < -1e-12 * max(1.0, abs(ev)):
            continue
        s = _s_of(ev, dt)
        if math.isinf(s.real):
            wn, zeta, tau = math.inf, 1.0, 0.0
        else:
            wn = abs(s)
            zeta = -s.real / wn if wn > 0 else (1.0 if s.real < 0 else 0.0)
            tau = -1.0 / s.real if s.real != 0 else math.inf
        # Dominant axis from the configuration part of the eigenvector (positions, angles,
        # integrators): velocities are lambda times those and would only repeat them.
        weight: dict[str, float] = {}
        for name, comp in zip(state_names, vectors[:, k], strict=True):
            if name in CONFIGURATION_STATES:
                a = axis_of(name)
                weight[a] = weight.get(a, 0.0) + abs(comp) ** 2
        total = float(np.sum(np.abs(vectors[:, k]) ** 2))
        axis = max(weight, key=lambda a: weight[a]) if weight else "actuator"
        if not weight or weight[axis] < 1e-9 * total:
            axis = "actuator"
        out.append(Mode(complex(ev), float(wn), float(zeta), float(tau), axis))
    return out


def verdict(eigenvalues: np.ndarray, dt: float | None, tol: float = 1e-7) -> tuple[str, float]:
    """``("stable" | "marginal" | "unstable", margin)`` with margin = max Re(s) or max |z|.

    Eigenvalues within ``tol`` (relative to the fastest) of the boundary are marginal.
    """
    if dt is None:
        margin = float(eigenvalues.real.max())
        scale = max(1.0, float(np.abs(eigenvalues).max()))
        if margin < -tol * scale:
            return "stable", margin
        return ("marginal" if margin <= tol * scale else "unstable"), margin
    margin = float(np.abs(eigenvalues).max())
    if margin < 1.0 - tol:
        return "stable", margin
    return ("marginal" if margin <= 1.0 + tol else "unstable"), margin
