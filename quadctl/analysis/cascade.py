"""Margins inside a cascade: each loop broken at the signal it hands to the next loop in.

The plant-input margins (:mod:`~quadctl.analysis.margins`) say how much the rotors may be off; a
cascade's user also wants each loop's own margins, as they tune loop by loop: the rate loop with
the attitude loop open, the attitude loop with the position loop open (rate loop closed), and the
velocity loop with everything closed. At hover the body-rate dynamics do not depend on the
attitude or position, and the attitude dynamics not on the position, so a loop with its outer
loops open is analysed on the plant states it moves (checked: the plant must decouple there).

A controller takes part by being a :class:`CascadeLaw`: it lists its break points and gives the
linearised law with the loop opened at one of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from quadctl.analysis.closed_loop import assemble_loop, plant_with_lag
from quadctl.analysis.margins import ChannelMargins, loop_margins
from quadctl.analysis.modes import verdict
from quadctl.errors import DesignError
from quadctl.linearize import LinearModel, zoh

if TYPE_CHECKING:
    from quadctl.controllers.base import LawMaps

__all__ = [
    "CascadeBreak",
    "CascadeLaw",
    "CascadeLoop",
    "MultiRateLoop",
    "cascade_loops",
    "loop_matrices",
    "multirate_loop",
]

_RATES = (9, 10, 11)
_ATTITUDE = (3, 4, 5, 9, 10, 11)
_ALL = tuple(range(12))


@dataclasses.dataclass(frozen=True)
class CascadeBreak:
    """One loop of a cascade and where it is broken.

    Attributes
    ----------
    name : str
        ``rate loop``, ``attitude loop``, ``velocity loop``.
    loops : str
        Which loops are closed (the law's ``loops`` argument: ``rate``, ``attitude``, ``all``).
    signal : str
        The law's signal the loop is broken at.
    axes : tuple of str
        Names of the signal's components (one margin each).
    states : tuple of int
        Plant states the loop moves (the rest are left out; they must not feed back).
    """

    name: str
    loops: str
    signal: str
    axes: tuple[str, ...]
    states: tuple[int, ...]


#: The breaks of a rate -> attitude -> velocity/position cascade.
STANDARD_BREAKS = (
    CascadeBreak("rate loop", "rate", "torque", ("roll", "pitch", "yaw"), _RATES),
    CascadeBreak("attitude loop", "attitude", "rate_sp", ("roll", "pitch", "yaw"), _ATTITUDE),
    CascadeBreak("velocity loop", "all", "acc_sp", ("x", "y", "z"), _ALL),
)


@runtime_checkable
class CascadeLaw(Protocol):
    """A sampled controller whose law can be linearised with a loop opened inside it."""

    rate_hz: float | None

    def linear_maps(
        self, loops: Any = "all", inject: tuple[str, int] | None = None, phase: int | None = None
    ) -> LawMaps:
        """The law's linearisation with ``inject = (signal, axis)``
        replaced by an input ``w`` and tapped as an output ``y``; at sample ``phase`` of a multi-rate
        schedule, or single-rate (None)."""
        ...

    @property
    def phases(self) -> int:
        """Rate-loop samples per period of a multi-rate schedule (1: one rate)."""
        ...

    def live_states(
        self, loops: Any = "all", inject: tuple[str, int] | None = None, phase: int | str | None = None
    ) -> np.ndarray:
        """Indices of the controller states that matter for that configuration."""
        ...


@dataclasses.dataclass(frozen=True, eq=False)
class CascadeLoop:
    """One loop of the cascade: its closed-loop eigenvalues (outer loops open) and its margins per axis.

    Attributes
    ----------
    name : str
    closed : str
        Which loops are closed around it.
    eigenvalues : ndarray
        z-plane eigenvalues of this loop with its outer loops open.
    verdict : str
    margins : tuple of ChannelMargins
        One per axis, broken at the loop's output signal.
    broken : tuple of (A, B, C, dt)
        The broken loop of each axis (for Bode plots): ``L = -C (zI - A)^-1 B``.
    """

    name: str
    closed: str
    eigenvalues: np.ndarray
    verdict: str
    margins: tuple[ChannelMargins, ...]
    broken: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, float], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON view (the report's ``cascade_margins[name]``)."""
        return {
            "closed": self.closed,
            "verdict": self.verdict,
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "margins": {m.channel: m.to_dict() for m in self.margins},
        }


def _plant(lin: LinearModel, states: Sequence[int], tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    idx = np.asarray(states)
    rest = np.setdiff1d(np.arange(12), idx)
    coupling = lin.A[np.ix_(idx, rest)]
    if coupling.size and np.max(np.abs(coupling)) > 1e-9 * max(1.0, float(np.max(np.abs(lin.A)))):
        raise DesignError("cascade", "the plant does not decouple at this hover point; inner loops cannot be opened")
    names = tuple(lin.state_names[i] for i in idx)
    Ap, Bp, _ = plant_with_lag(lin.A[np.ix_(idx, idx)], lin.B[idx], names, tau)
    return zoh(Ap, Bp, dt)


def loop_matrices(
    law: CascadeLaw,
    lin: LinearModel,
    br: CascadeBreak,
    axis: int | None,
    *,
    motor_time_constant: float = 0.0,
    delay_steps: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(A, B, C, dt)`` of the loop ``br`` with the plant, closed at every other point; broken at
    component ``axis`` of its signal (``axis=None``: closed, ``B`` and ``C`` empty).

    State order: plant states of the loop (+ motor lag), live controller states, delay registers.
    """
    if law.rate_hz is None:
        raise DesignError("cascade", "a cascade's inner loops are analysed for sampled laws only")
    dt = 1.0 / law.rate_hz
    inject = None if axis is None else (br.signal, axis)
    period = getattr(law, "break_period", None)
    if callable(period):
        return _lifted(law, lin, br, inject, int(period(br.loops)), dt, motor_time_constant, delay_steps)
    maps = law.linear_maps(br.loops, inject)
    keep = law.live_states(br.loops, inject)
    Ap, Bp = _plant(lin, br.states, motor_time_constant, dt)
    A, B, C = _assemble(maps, keep, np.asarray(br.states), Ap, Bp, delay_steps, axis is not None)
    return A, B, C, dt


def _lifted(
    law: CascadeLaw,
    lin: LinearModel,
    br: CascadeBreak,
    inject: tuple[str, int] | None,
    period: int,
    dt: float,
    tau: float,
    delay_steps: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The loop of a multi-rate law lifted over the ``period`` fastest-loop samples between two runs of the
    loop it breaks: exact, since the broken signal is computed once per period (at sample 0) and held.

    ``A = A_{P-1} ... A_1 A_0`` with the injection at sample 0 (``B = A_{P-1} ... A_1 B_0``) and the tap
    computed there (``C = C_0``), at the period ``P dt``.
    """
    keep = law.live_states(br.loops, inject, "period")
    Ap, Bp = _plant(lin, br.states, tau, dt)
    idx = np.asarray(br.states)
    A, B, C = _assemble(law.linear_maps(br.loops, inject, 0), keep, idx, Ap, Bp, delay_steps, inject is not None)
    for k in range(1, period):
        Ak, _, _ = _assemble(law.linear_maps(br.loops, None, k), keep, idx, Ap, Bp, delay_steps, False)
        A, B = Ak @ A, Ak @ B
    return A, B, C, period * dt


def _assemble(
    maps: LawMaps,
    k: np.ndarray,
    idx: np.ndarray,
    Ap: np.ndarray,
    Bp: np.ndarray,
    delay_steps: int,
    broken: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sample of plant (states ``idx`` of the 12, + lag) x law (its states ``k``) x delay, as ``(A, B, C)``:
    the law's maps restricted to those states, assembled by :func:`~quadctl.analysis.closed_loop.assemble_loop`
    (rotor-thrust channel, broken inside the law when ``broken``)."""
    m = maps
    inject = (m.Bw[k], m.Dw, m.Cy[:, k], m.Dy[:, idx]) if broken else None
    n = Bp.shape[1]
    return assemble_loop(
        Ap,
        Bp,
        np.eye(n),
        m.Ac[np.ix_(k, k)],
        m.Bc[np.ix_(k, idx)],
        m.Cc[:, k],
        m.Dc[:, idx],
        delay_steps,
        inject=inject,
    )


@dataclasses.dataclass(frozen=True, eq=False)
class MultiRateLoop:
    """The multi-rate loop exactly: the product of its per-sample maps over one period of the schedule.

    A periodic sampled loop is stable iff its monodromy matrix (the map over one period) has every
    eigenvalue inside the unit circle.

    Attributes
    ----------
    period_s : float
        One period of the schedule [s] (e.g. 10 ms for 400/200/100 Hz).
    samples : int
        Rate-loop samples per period.
    eigenvalues : ndarray
        Of the monodromy matrix (z over one period).
    verdict : str
    decay_rate_1_s : float
    spectral_radius : float
    single_rate_radius : float
        The single-rate model's spectral radius raised to ``samples`` (comparable per period).
    """

    period_s: float
    samples: int
    eigenvalues: np.ndarray
    verdict: str
    decay_rate_1_s: float
    spectral_radius: float
    single_rate_radius: float

    def to_dict(self) -> dict[str, Any]:
        """JSON view (the report's ``multirate_loop``)."""
        return {
            "period_s": self.period_s,
            "samples": self.samples,
            "verdict": self.verdict,
            "decay_rate_1_s": self.decay_rate_1_s,
            "spectral_radius": self.spectral_radius,
            "single_rate_radius_per_period": self.single_rate_radius,
        }


def multirate_loop(
    law: CascadeLaw,
    lin: LinearModel,
    single_rate_radius: float,
    *,
    motor_time_constant: float = 0.0,
    delay_steps: int = 0,
    single_rate_dt: float | None = None,
) -> MultiRateLoop | None:
    """The loop with the outer loops at their own rates (None when every loop runs at one rate).

    ``single_rate_radius`` is the single-rate model's spectral radius per sample of ``single_rate_dt``
    [s] (the law's fastest-loop period when None), compared per period of the schedule.
    """
    P = law.phases
    if P <= 1 or law.rate_hz is None:
        return None
    dt = 1.0 / law.rate_hz
    keep = law.live_states("all", None, "period")
    Ap, Bp = _plant(lin, _ALL, motor_time_constant, dt)
    M = np.eye(Ap.shape[0] + len(keep) + delay_steps * Bp.shape[1])
    for k in range(P):
        A, _, _ = _assemble(law.linear_maps("all", None, k), keep, np.asarray(_ALL), Ap, Bp, delay_steps, False)
        M = A @ M
    ev = np.linalg.eigvals(M)
    v, rate = verdict(ev, P * dt)
    per_period = P if single_rate_dt is None else P * dt / single_rate_dt
    return MultiRateLoop(P * dt, P, ev, v, rate, float(np.abs(ev).max()), single_rate_radius**per_period)


def cascade_loops(
    law: CascadeLaw,
    lin: LinearModel,
    *,
    motor_time_constant: float = 0.0,
    delay_steps: int = 0,
    breaks: Sequence[CascadeBreak] = STANDARD_BREAKS,
) -> tuple[CascadeLoop, ...]:
    """Each loop of the cascade with its outer loops open: eigenvalues, verdict, margins per axis."""
    out = []
    for br in breaks:
        A, _, _, dt = loop_matrices(
            law, lin, br, None, motor_time_constant=motor_time_constant, delay_steps=delay_steps
        )
        ev = np.linalg.eigvals(A)
        ev = ev[np.lexsort((ev.imag, ev.real))]
        v, _ = verdict(ev, dt)
        margins, broken = [], []
        for i, axis in enumerate(br.axes):
            b = loop_matrices(law, lin, br, i, motor_time_constant=motor_time_constant, delay_steps=delay_steps)
            margins.append(loop_margins(axis, b, stable=v == "stable"))
            broken.append(b)
        closed = {"rate": "rate loop only", "attitude": "rate and attitude loops", "all": "every loop"}[br.loops]
        out.append(CascadeLoop(br.name, closed, ev, v, tuple(margins), tuple(broken)))
    return tuple(out)
