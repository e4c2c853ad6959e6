"""The linear view shared by the flight-stack cascades (PX4's, the Crazyflie's): one law, probed.

A flight stack's cascade is written once, as the firmware runs it: ``_step`` takes one sample of the
fastest loop (its registers ``z`` and the state ``x``) and returns the next registers and the rotor
thrusts. In its linear mode the same code is affine in ``(z, dx, w)``, so probing it with unit vectors
gives the exact linearisation (:class:`~quadctl.controllers.base.LawMaps`), at any sample of the
multi-rate schedule and with any loop broken. This module holds that probing and the pruning of
registers that do not matter, and the run-time loop that steps the law tick by tick, so each stack maps
only its own parameters and units onto the law.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from quadctl.controllers.base import LawMaps, Loops
from quadctl.controllers.schedule import Schedule

__all__ = ["CascadeMaps"]


class _Stepper(Protocol):
    schedule: Schedule

    def _step(
        self,
        z: np.ndarray,
        x: np.ndarray,
        *,
        lin: bool,
        phase: int | None,
        loops: Loops,
        inject: tuple[str, int] | None = None,
        w: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]: ...


class CascadeMaps:
    """Mixin: :meth:`linear_maps`, :meth:`live_states` and :attr:`phases` of a law with a ``_step``, and the
    run-time loop (:meth:`compute`, :meth:`reset`).

    The class sets ``_state_size`` (registers in ``z``) and ``schedule``, and gives
    ``_initial_registers(x)`` (the registers at the first sample); ``_step(z, x, lin=True, ...)`` must be
    affine in ``(z, x, w)`` (see the step method of :class:`~quadctl.controllers.px4.PX4Cascade`).
    """

    _state_size: int
    schedule: Schedule
    _z: np.ndarray | None = None
    _k_sample: int = 0

    def _initial_registers(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        self._z = None
        self._k_sample = 0

    def _fresh(self) -> None:
        self.reset()

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        """One fastest-loop sample of the flown law: the rotor thrusts [N] (single state or a batch)."""
        x = np.asarray(x, dtype=float)
        if self._z is None or self._z.shape[:-1] != x.shape[:-1]:
            self._z = self._initial_registers(x)
            self._k_sample = 0
        stepper: _Stepper = self  # type: ignore[assignment]
        k = self._k_sample
        self._z, f, _ = stepper._step(self._z, x, lin=False, phase=k % self.schedule.period, loops="all")
        self._k_sample = k + 1
        return f

    @property
    def phases(self) -> int:
        """Fastest-loop samples in one period of the multi-rate schedule (1 when every loop runs at one rate)."""
        return self.schedule.period

    def linear_maps(
        self, loops: Loops = "all", inject: tuple[str, int] | None = None, phase: int | None = None
    ) -> LawMaps:
        """The law's linearisation at trim (:class:`LawMaps`): the single-rate model (``phase`` None), or the
        multi-rate law's map at sample ``phase`` of its period (outer loops run or hold, as the firmware).
        The injection ``w`` and tap ``y`` are zero-width when ``inject`` is None, or when the broken signal
        is not computed at that sample (its loop holds).
        """
        nz = self._state_size
        n_in = nz + 12 + 1
        Z = np.zeros((n_in, nz))
        X = np.zeros((n_in, 12))
        W = np.zeros(n_in)
        Z[:nz] = np.eye(nz)
        X[nz : nz + 12] = np.eye(12)
        W[-1] = 1.0
        stepper: _Stepper = self  # type: ignore[assignment]
        zn, f, tap = stepper._step(
            Z,
            X,
            lin=True,
            phase=None if phase is None else phase % self.schedule.period,
            loops=loops,
            inject=inject,
            w=W,
        )
        Ac, Bc, Bw = zn[:nz].T, zn[nz : nz + 12].T, zn[-1:].T
        Cc, Dc, Dw = f[:nz].T, f[nz : nz + 12].T, f[-1:].T
        if tap is None:
            Cy, Dy = np.zeros((0, nz)), np.zeros((0, 12))
        else:
            Cy, Dy = tap[None, :nz], tap[None, nz : nz + 12]
        return LawMaps(Ac, Bc, Cc, Dc, Bw, Dw, Cy, Dy)

    def live_states(
        self, loops: Loops = "all", inject: tuple[str, int] | None = None, phase: int | str | None = None
    ) -> np.ndarray:
        """Indices of the controller states that matter: those that move and reach the output or the tap.

        States that never change (a trim held by an integrator with zero gain) and states that feed
        nothing (a filter whose output is multiplied by a zero gain, a hold register overwritten before
        it is read) are dropped, repeatedly, so the analysis sees no spurious modes at 1 or 0. With
        ``phase="period"`` the test runs over every sample of the multi-rate period at once: a hold
        register that is constant at some samples and written at others is kept.
        """
        if isinstance(phase, str) and phase != "period":
            raise ValueError(f"phase must be a sample index, None or 'period', got {phase!r}")
        phases: list[int | None] = list(range(self.phases)) if isinstance(phase, str) else [phase]
        maps = [self.linear_maps(loops, inject, k) for k in phases]
        nz = maps[0].Ac.shape[0]
        eye = np.eye(nz)
        keep = np.ones(nz, dtype=bool)
        changed = True
        while changed:
            changed = False
            for i in np.nonzero(keep)[0]:
                others = keep.copy()
                others[i] = False
                constant, feeds, moved = True, False, False
                for m in maps:
                    Ac, Bc, Cc, Bw, Cy = m.Ac, m.Bc, m.Cc, m.Bw, m.Cy
                    constant &= bool(np.all(Ac[i, keep] == eye[i, keep]) and not np.any(Bc[i]) and not np.any(Bw[i]))
                    feeds |= bool(np.any(Cc[:, i]) or np.any(Cy[:, i]) or np.any(Ac[others, i]))
                    moved |= bool(np.any(Ac[i, others]) or np.any(Bc[i]) or np.any(Bw[i]) or Ac[i, i] != 0)
                if constant or not feeds or not moved:
                    keep[i] = False
                    changed = True
        return np.nonzero(keep & _reaches_output(maps))[0]


def _reaches_output(maps: list[LawMaps]) -> np.ndarray:
    """Registers from which some path through the registers reaches the output or the tap (a filter whose
    output nothing reads stays invisible even though its two registers feed each other)."""
    nz = maps[0].Ac.shape[0]
    reach = np.zeros(nz, dtype=bool)
    for m in maps:
        reach |= np.any(m.Cc != 0, axis=0) | np.any(m.Cy != 0, axis=0)
    links = np.any([m.Ac != 0 for m in maps], axis=0)  # links[i, j]: register j feeds register i
    while True:
        grown = reach | np.any(links[reach], axis=0)
        if np.array_equal(grown, reach):
            return reach
        reach = grown
