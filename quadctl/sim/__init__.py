"""Nonlinear closed-loop simulation: :func:`simulate` and :func:`simulate_batch`.

The plant is integrated at ``physics_rate_hz`` (fixed-step RK4 in compiled
code, or scipy's adaptive RK45/DOP853 for reference runs) on a unit quaternion,
so no attitude is singular; the controller is sampled at its own ``rate_hz``
with a zero-order hold. Actuators live here, not in the controller: rotor
thrust saturation from the speed limits, first-order motor lag on rotor speed,
a computation delay of whole controller samples and seeded sensor noise.

Every run ends with a status: ``ok``, ``diverged`` (non-finite or beyond the
configured bounds), ``crashed`` (below the ground plane) or
``controller_error`` (the controller returned non-finite thrusts; the rotors
never saw them).

Modules: :mod:`~quadctl.sim.options` (the settings records),
:mod:`~quadctl.sim.loop` (the fixed-step loop), :mod:`~quadctl.sim.kernel`
(its compiled core), :mod:`~quadctl.sim.adaptive` (the reference integrator),
:mod:`~quadctl.sim.simulate` (the public functions), :mod:`~quadctl.sim.result`.
"""

from __future__ import annotations

from quadctl.sim.disturbances import Disturbance
from quadctl.sim.options import Bounds, Mismatch, SimOptions
from quadctl.sim.result import BatchFigures, BatchResult, SimResult
from quadctl.sim.simulate import initial_state, simulate, simulate_batch, simulate_batch_figures

__all__ = [
    "simulate",
    "simulate_batch",
    "simulate_batch_figures",
    "initial_state",
    "SimOptions",
    "Mismatch",
    "Bounds",
    "Disturbance",
    "SimResult",
    "BatchResult",
    "BatchFigures",
]
