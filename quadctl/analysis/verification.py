"""Nonlinear verification: each configured step flown in the simulator next to the linear prediction."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.linalg

from quadctl.analysis.closed_loop import ClosedLoop
from quadctl.metrics import at_rotor_limit, step_metrics
from quadctl.sim.result import AXES, SimResult

__all__ = ["StepResult", "linear_step", "run_step"]


@dataclasses.dataclass(frozen=True, eq=False)
class StepResult:
    """One set-point step: nonlinear run and linear prediction.

    ``nonlinear`` and ``linear`` hold the step metrics plus ``peak_tilt_deg``,
    ``peak_thrust`` [N] and ``saturation`` (time fraction).
    """

    axis: str
    size: float
    status: str
    message: str
    nonlinear: dict[str, Any]
    linear: dict[str, Any]
    sim: SimResult
    linear_t: np.ndarray
    linear_y: np.ndarray
    linear_thrust: np.ndarray


def linear_step(
    loop: ClosedLoop, axis: str, size: float, duration: float, dt_out: float
) -> tuple[np.ndarray, np.ndarray]:
    """Linear response to a set-point step: the loop started at ``-size`` on ``axis`` (error coordinates).

    Every quadctl law acts on ``x - x_ref``, so a set-point step is an initial error.

    Returns
    -------
    t : ndarray, shape (k,)
        [s], at ``dt_out`` (continuous loop) or the controller period (sampled loop).
    X : ndarray, shape (k, N)
        Closed-loop states relative to the new set-point.
    """
    X0 = np.zeros(loop.A.shape[0])
    X0[AXES[axis]] = -size
    step = dt_out if loop.dt is None else loop.dt
    k = math.floor(duration / step + 1e-9) + 1
    E = scipy.linalg.expm(loop.A * step) if loop.dt is None else loop.A
    X = np.empty((k, len(X0)))
    X[0] = X0
    for i in range(1, k):
        X[i] = E @ X[i - 1]
    return np.arange(k) * step, X


def _metrics(
    t: np.ndarray, y: np.ndarray, size: float, tilt: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray
) -> dict[str, Any]:
    m = step_metrics(t, y, size).to_dict()
    m.pop("step")
    saturation = float(at_rotor_limit(thrust, fmin, fmax).mean())
    m.update(peak_tilt_deg=float(np.degrees(tilt.max())), peak_thrust=float(thrust.max()), saturation=saturation)
    return m


def run_step(study: Any, loop: ClosedLoop, axis: str, size: float) -> StepResult:
    """Fly one set-point step of ``size`` on ``axis`` with the study's actuators and disturbances."""
    eq = study.equilibrium
    ctrl = study.build_controller()
    pos = np.array(eq.position, dtype=float)
    yaw = eq.yaw
    if axis == "yaw":
        yaw += size
    else:
        pos[AXES[axis]] += size
    ctrl.set_reference(position=pos, yaw=yaw)
    sim = study.simulate(controller=ctrl, x0=eq.x.copy())
    idx = AXES[axis]
    v = study.vehicle
    y = sim.signal(idx) - eq.x[idx]
    nonlinear = _metrics(sim.t, y, size, sim.tilt, sim.thrust, sim.thrust_min, sim.thrust_max) if len(sim.t) > 1 else {}
    lt, X = linear_step(loop, axis, size, study.spec.simulation.duration, 1.0 / study.spec.simulation.physics_rate_hz)
    ly = size + X[:, idx]
    lthrust = eq.thrusts + loop.applied(X) @ loop.T.T
    tilt_lin = np.hypot(X[:, 3], X[:, 4])  # small-angle tilt of the linear model
    linear = _metrics(lt, ly, size, tilt_lin, lthrust, v.thrust_min, v.thrust_max)
    return StepResult(
        axis=axis,
        size=size,
        status=sim.status,
        message=sim.message,
        nonlinear=nonlinear,
        linear=linear,
        sim=sim,
        linear_t=lt,
        linear_y=ly,
        linear_thrust=lthrust,
    )
