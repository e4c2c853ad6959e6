"""Modal analysis: natural frequency, damping, time constant, and what each mode is made of.

For a sampled loop the eigenvalue z maps to ``s = ln(z) / dt`` before
``wn = |s|``, ``zeta = -Re(s) / |s|`` and ``tau = -1 / Re(s)``.

What a mode is made of comes from its *participation factors*
``p_ik = |v_ik w_ki|`` (right eigenvector times left eigenvector, normalised to
sum 1 over the states; Perez-Arriaga, Verghese and Schweppe 1982). They do not
depend on the units of the states, so metres, radians, newtons in a
computation-delay register and integrator states compare fairly. States are
grouped by physical axis (``quadctl.states.axis_of``: x, y, z, roll, pitch,
yaw), motor-lag states as ``actuator``, a lag-aware law's motor estimates as ``observer`` and delay
registers as ``delay``. A group of
repeated eigenvalues (the x and y chains of a symmetric vehicle) shares one
invariant subspace, whose basis the eigen-solver picks arbitrarily: those modes
are labelled by the subspace (``x/y``) from their summed participation.

Verdict (both domains alike): the decay rate ``-max Re s`` [1/s] (sampled:
``-max ln|z| / dt``) is positive when the loop is stable; ``marginal`` when it
is within ``MARGINAL_BAND`` of zero relative to the loop's fastest finite mode
(``max(1 rad/s, max |s|)``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadctl.states import axis_of

__all__ = [
    "NOT_PHYSICAL",
    "Mode",
    "modes",
    "min_damping",
    "verdict",
    "decay_rate",
    "marginal_band",
    "group_of",
    "MARGINAL_BAND",
    "DEADBEAT",
]

#: A sampled loop's pole with |z| below this is deadbeat: its state shrinks 1000-fold in one sample (a
#: filter's or a hold's register, not a motion mode); the report groups such poles.
DEADBEAT = 1e-3

#: Width of the marginal band, relative to the fastest finite mode's natural frequency.
MARGINAL_BAND = 1e-7
#: Participation groups that are not a motion of the vehicle.
NOT_PHYSICAL = ("delay", "actuator", "observer")
# Eigenvalues (in s) this close, relative to their size, count as repeated.
_REPEATED = 1e-6


def group_of(state: str) -> str:
    """The participation group of a closed-loop state: a physical axis, ``actuator`` (the motors' lag),
    ``observer`` (a law's estimate of the motor state) or ``delay``."""
    if state.startswith("delay"):
        return "delay"
    if state.startswith("motor_estimate"):
        return "observer"
    return axis_of(state)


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
        What the mode is: the dominant participation group (x, y, z, roll, pitch, yaw, actuator,
        delay), or the groups of an invariant subspace of repeated modes joined by ``/``.
    participation : tuple of (str, float)
        The two largest participation groups and their fractions (sum of the mode's factors = 1).
    """

    eigenvalue: complex
    natural_frequency: float
    damping: float
    time_constant: float
    axis: str
    participation: tuple[tuple[str, float], ...] = ()


def _s_all(eigenvalues: np.ndarray, dt: float | None) -> np.ndarray:
    """The continuous-time s of every eigenvalue, (n,) complex: ``ln(z) / dt`` for a sampled loop
    (``-inf`` for z = 0), the eigenvalue itself otherwise."""
    ev = np.asarray(eigenvalues, dtype=complex)
    if dt is None:
        return ev.copy()
    out = np.full(ev.shape, complex(-math.inf, 0.0))
    nz = ev != 0
    out[nz] = np.log(ev[nz]) / dt
    return out


def _participation(vectors: np.ndarray) -> np.ndarray:
    """Participation factors (n_states, n_modes), each column summing to 1."""
    n = vectors.shape[0]
    try:
        left = np.linalg.inv(vectors)
        P = np.abs(vectors * left.T)
        if not np.all(np.isfinite(P)) or np.linalg.cond(vectors) > 1e12:
            raise np.linalg.LinAlgError("nearly defective")
    except np.linalg.LinAlgError:
        # A defective loop (a Jordan chain) has no left eigenvectors to pair: fall back to the
        # right eigenvectors' energy, which is unit-dependent but defined.
        P = np.abs(vectors) ** 2
    total = P.sum(axis=0)
    return P / np.where(total > 0, total, 1.0) if n else P


def _kept(eigenvalues: np.ndarray) -> np.ndarray:
    """Indices of the eigenvalues that stand for a mode: one of each conjugate pair (Im >= 0)."""
    ev = np.asarray(eigenvalues)
    return np.flatnonzero(~(ev.imag < -1e-12 * np.maximum(1.0, np.abs(ev))))


def _figures(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Natural frequency [rad/s], damping [-] and time constant [s] of each continuous-time ``s``
    (a deadbeat ``s = -inf``: inf, 1 and 0)."""
    wn = np.hypot(s.real, s.imag)  # libm hypot, as Python's abs(complex) (numpy's SIMD abs differs in the last bit)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(wn > 0, -s.real / wn, np.where(s.real < 0, 1.0, 0.0))
        tau = np.where(s.real != 0, -1.0 / s.real, math.inf)
    deadbeat = np.isinf(s.real)
    wn[deadbeat], zeta[deadbeat], tau[deadbeat] = math.inf, 1.0, 0.0
    return wn, zeta, tau


def min_damping(eigenvalues: np.ndarray, dt: float | None) -> float | None:
    """The least damping over the modes [-]: ``min(m.damping for m in modes(...))`` without the
    eigenvectors and participation a sweep's requirements do not need (None for an empty loop)."""
    zeta = _figures(_s_all(eigenvalues, dt)[_kept(eigenvalues)])[1]
    return float(zeta.min()) if zeta.size else None


def modes(eigenvalues: np.ndarray, vectors: np.ndarray, state_names: tuple[str, ...], dt: float | None) -> list[Mode]:
    """Modes of the eigenvalues (one per conjugate pair), each labelled by its participation.

    Parameters
    ----------
    eigenvalues : ndarray, shape (n,)
    vectors : ndarray, shape (n, n)
        Right eigenvectors (columns).
    state_names : tuple of str
        The loop's state names (plant, ``F*_lag``, ``int_*``, ``delay*``).
    dt : float or None
        Sample period [s] of a sampled loop.
    """
    P = _participation(vectors)
    groups = [group_of(n) for n in state_names]
    names = sorted(set(groups))
    G = np.array([[g == name for g in groups] for name in names], dtype=float)  # (n_groups, n_states)
    by_group = G @ P  # (n_groups, n_modes)
    s_all = _s_all(eigenvalues, dt)
    # Repeated eigenvalues: clusters of upper-half-plane modes with (nearly) the same s.
    keep = _kept(eigenvalues)
    sk = s_all[keep]
    finite = np.isfinite(sk.real)
    with np.errstate(invalid="ignore"):
        # Pair (a, b), a < b, is measured against |s_a|; the relation is symmetric, and a mode is in its own.
        near = np.abs(sk[:, None] - sk[None, :]) <= _REPEATED * np.maximum(1.0, np.abs(sk))[:, None]
    near = np.triu(near & finite[:, None] & finite[None, :], 1)
    near |= near.T
    np.fill_diagonal(near, True)
    size = near.sum(axis=1)
    # A mode's share of each group: the mean over its cluster, (n_groups, n_kept).
    share = (by_group[:, keep] @ near.T) / size
    order = np.argsort(-share, axis=0, kind="stable")
    wn, zeta, tau = _figures(sk)
    physical_groups = [i for i, name in enumerate(names) if name not in NOT_PHYSICAL]
    out = []
    for a, k in enumerate(keep.tolist()):
        col = order[:, a].tolist()
        top = tuple((names[i], float(share[i, a])) for i in col[:2] if share[i, a] > 0)
        first = names[col[0]] if names else "actuator"
        if size[a] > 1 and first not in NOT_PHYSICAL:
            # One invariant subspace: as many physical groups as it has modes.
            physical = [names[i] for i in col if i in physical_groups]
            label = "/".join(sorted(physical[: int(size[a])]))
        else:
            label = first
        out.append(Mode(complex(eigenvalues[k]), float(wn[a]), float(zeta[a]), float(tau[a]), label, top))
    return out


def decay_rate(eigenvalues: np.ndarray, dt: float | None) -> float:
    """``-max Re s`` [1/s] (sampled: ``-max ln|z| / dt``); positive when every mode decays."""
    if dt is None:
        return float(-eigenvalues.real.max())
    r = float(np.abs(eigenvalues).max())
    return math.inf if r == 0 else -math.log(r) / dt


def marginal_band(eigenvalues: np.ndarray, dt: float | None, band: float = MARGINAL_BAND) -> float:
    """Half-width of the marginal band [1/s]: ``band * max(1 rad/s, fastest finite |s|)``."""
    s = _s_all(eigenvalues, dt)
    finite = np.abs(s[np.isfinite(s.real)])
    return band * max(1.0, float(finite.max()) if finite.size else 1.0)


def verdict(eigenvalues: np.ndarray, dt: float | None, band: float = MARGINAL_BAND) -> tuple[str, float]:
    """``("stable" | "marginal" | "unstable", decay rate [1/s])``, the same rule in both domains.

    Marginal: ``|decay rate| <= marginal_band(...)`` [1/s].
    """
    rate = decay_rate(eigenvalues, dt)
    width = marginal_band(eigenvalues, dt, band)
    if rate > width:
        return "stable", rate
    return ("marginal" if rate >= -width else "unstable"), rate
