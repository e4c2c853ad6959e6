"""What a controller reports about its run: small frozen records, one kind per controller that has any.

A controller's ``info()`` returns one of these (or None when it has nothing to
say); the simulator keeps the one after each sample and the one at the end of
the run (:class:`~quadctl.sim.result.SimResult`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

__all__ = ["ControllerInfo", "IntegratorInfo", "MPCInfo", "MPCFallback"]

#: How an MPC step that found no plan moved the vehicle: ``none`` (it found one), the last plan shifted by
#: the samples since it was found, or the LQR with the same weights.
MPCFallback = Literal["none", "shifted_plan", "lqr"]


@dataclasses.dataclass(frozen=True)
class ControllerInfo:
    """Base of the records a controller's ``info()`` returns."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class IntegratorInfo(ControllerInfo):
    """An integrating law (LQI): ``integrator_held``, the samples its anti-windup held the integrator."""

    integrator_held: int


@dataclasses.dataclass(frozen=True)
class MPCInfo(ControllerInfo):
    """The MPC's last step and its counts since ``reset()``.

    Attributes
    ----------
    status : str
        OSQP's status of the last solve (``"unconstrained optimum feasible (no QP solved)"`` when its
        unconstrained optimum met every constraint, :data:`quadctl.controllers.mpc.CARRIED` when the
        last step's active set, carried one sample on, solved it).
    iterations : int
        OSQP iterations of the last solve (0 when none was solved).
    solve_time, step_time : float
        The last solve's time and the whole step's [s].
    fallback : {"none", "shifted_plan", "lqr"}
        What moved the vehicle in the last step when its QP found no plan.
    solves, fallbacks, fallbacks_shifted_plan, fallbacks_lqr, infeasible, unconstrained, carried : int
        Steps, steps that fell back (and by kind), primal/dual infeasible QPs, steps whose unconstrained
        optimum was feasible, and steps solved on the last step's active set (no OSQP iterations).
    max_solve_time : float
        The worst solve time [s].
    """

    status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    step_time: float = 0.0
    fallback: MPCFallback = "none"
    solves: int = 0
    fallbacks: int = 0
    fallbacks_shifted_plan: int = 0
    fallbacks_lqr: int = 0
    infeasible: int = 0
    max_solve_time: float = 0.0
    unconstrained: int = 0
    carried: int = 0

    def counts(self) -> dict[str, Any]:
        """The deterministic counts (no times), and the fraction of steps that fell back: the JSON's ``mpc``."""
        return {
            "solves": self.solves,
            "fallbacks": self.fallbacks,
            "fallbacks_shifted_plan": self.fallbacks_shifted_plan,
            "fallbacks_lqr": self.fallbacks_lqr,
            "infeasible": self.infeasible,
            "fallback_fraction": self.fallbacks / self.solves if self.solves else 0.0,
        }
