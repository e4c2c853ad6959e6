"""Nonlinear verification: each configured step flown in the simulator next to the linear prediction."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from quadctl.analysis.closed_loop import ClosedLoop, closed_loop
from quadctl.analysis.orbit import orbit, orbit_of
from quadctl.analysis.setup import Setup, Step
from quadctl.controllers.info import ControllerInfo, MPCInfo
from quadctl.metrics import StepMetrics, limit_fraction, step_metrics
from quadctl.sim import simulate
from quadctl.sim.loop import record_stride
from quadctl.sim.result import SimResult, tilt_angle
from quadctl.states import signal, wrap_angle

__all__ = [
    "StepFigures",
    "StepResult",
    "RecordedRun",
    "recorded_run",
    "linear_step",
    "linear_tail",
    "verify_step",
    "design_loop",
    "mpc_counts",
    "nonlinear_figures",
    "step_reference",
]


@dataclasses.dataclass(frozen=True)
class StepFigures:
    """Figures of one response (nonlinear run or linear prediction).

    Attributes
    ----------
    metrics : StepMetrics
        Rise, settling, overshoot, peak, steady-state error of the stepped axis.
    peak_tilt_deg : float
        Largest tilt [deg] (the linear prediction uses the small-angle tilt).
    peak_thrust : float
        Largest rotor thrust [N].
    saturation : float
        Fraction of samples with a rotor at a thrust limit.
    """

    metrics: StepMetrics
    peak_tilt_deg: float
    peak_thrust: float
    saturation: float

    @staticmethod
    def of(
        t: np.ndarray,
        y: np.ndarray,
        size: float,
        tilt: np.ndarray,
        thrust: np.ndarray,
        fmin: np.ndarray,
        fmax: np.ndarray,
        final: float | None = None,
        tail: np.ndarray | None = None,
    ) -> StepFigures:
        """Figures of the response ``y(t)`` to a step of ``size``, with its tilt [rad] and thrusts [N],
        measured against the loop's steady state ``final`` (``size`` by default); ``tail``: the linear
        loop's ``y - final`` after the run (:func:`linear_tail`), which a settled response stays within
        the band over."""
        return RecordedRun.of(t, y, tilt, thrust, fmin, fmax).figures(size, final, tail)

    def to_dict(self) -> dict[str, Any]:
        """JSON view: the metrics (without the step itself) and the peaks."""
        d = self.metrics.to_dict()
        d.pop("step")
        d.update(peak_tilt_deg=self.peak_tilt_deg, peak_thrust=self.peak_thrust, saturation=self.saturation)
        return d


@dataclasses.dataclass(frozen=True, eq=False)
class RecordedRun:
    """A response reduced to what its :class:`StepFigures` need besides the loop's rest point and tail:
    a sweep reduces each run of a batch while it flies (the batch's buffers are reused by the next),
    and measures it once the analysis of its sample is done.

    Attributes
    ----------
    t : ndarray, shape (k,)
        [s].
    y : ndarray, shape (k,)
        The stepped axis, relative to where the step started [m or rad].
    peak_tilt_deg, peak_thrust, saturation : float
        As in :class:`StepFigures`.
    """

    t: np.ndarray
    y: np.ndarray
    peak_tilt_deg: float
    peak_thrust: float
    saturation: float

    @staticmethod
    def of(
        t: np.ndarray, y: np.ndarray, tilt: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray
    ) -> RecordedRun:
        """The response ``y(t)`` with its tilt (k,) [rad], thrusts (k, n) [N] and rotor limits (n,) [N]."""
        return RecordedRun(t, y, float(np.degrees(tilt.max())), float(thrust.max()), limit_fraction(thrust, fmin, fmax))

    def figures(self, size: float, final: float | None = None, tail: np.ndarray | None = None) -> StepFigures:
        """:meth:`StepFigures.of` of this response to a step of ``size``."""
        return StepFigures(
            metrics=step_metrics(self.t, self.y, size, final=final, tail=tail),
            peak_tilt_deg=self.peak_tilt_deg,
            peak_thrust=self.peak_thrust,
            saturation=self.saturation,
        )


@dataclasses.dataclass(frozen=True, eq=False)
class StepResult:
    """One set-point step: nonlinear run and linear prediction.

    Attributes
    ----------
    step : Step
    flown_size : float
        The step as the controller flies it [m or rad]: a yaw step is an angle on the circle, flown
        the short way (``wrap(size)``: a 4 rad step is -2.28 rad), and its metrics are measured so.
    status, message : str
        How the nonlinear run ended.
    nonlinear : StepFigures or None
        None when the run ended before its second sample.
    linear : StepFigures or None
        None when the linear loop is not stable (its prediction grows without bound): see ``linear_reason``.
    linear_reason : str
    sim : SimResult
    nonlinear_y : ndarray, shape (k,)
        The stepped axis of the run relative to hover [m or rad] (yaw unwrapped).
    linear_t, linear_y : ndarray
        The linear prediction of the same [s], [m or rad].
    linear_thrust : ndarray, shape (k, n)
        Rotor thrusts of the linear prediction [N].
    """

    step: Step
    flown_size: float
    status: str
    message: str
    nonlinear: StepFigures | None
    linear: StepFigures | None
    linear_reason: str
    sim: SimResult
    nonlinear_y: np.ndarray
    linear_t: np.ndarray
    linear_y: np.ndarray
    linear_thrust: np.ndarray

    @property
    def axis(self) -> str:
        return self.step.axis

    @property
    def mpc(self) -> dict[str, Any] | None:
        """For an MPC run: solves, fallbacks (by kind), infeasible solves and the fallback fraction."""
        return mpc_counts(self.sim.controller_info)

    @property
    def size(self) -> float:
        """[m or rad]."""
        return self.step.value

    def to_dict(self) -> dict[str, Any]:
        """JSON view (the report's ``steps[i]``)."""
        out: dict[str, Any] = {
            "axis": self.axis,
            "size": self.size,
            "flown_size": self.flown_size,
            "status": self.status,
            "message": self.message,
            "nonlinear": {} if self.nonlinear is None else self.nonlinear.to_dict(),
            "linear": {} if self.linear is None else self.linear.to_dict(),
        }
        if self.linear is None:
            out["linear_reason"] = self.linear_reason
        counts = self.mpc
        if counts is not None:
            out["mpc"] = counts
            # Wall-clock figures depend on the machine: kept apart from everything byte-identical.
            info = self.sim.controller_info
            out["timing"] = {"max_solve_time_s": info.max_solve_time if isinstance(info, MPCInfo) else None}
        return out


def mpc_counts(info: ControllerInfo | None) -> dict[str, Any] | None:
    """The deterministic counts of an MPC run's ``info()`` (None for other controllers)."""
    return info.counts() if isinstance(info, MPCInfo) else None


def design_loop(setup: Setup) -> ClosedLoop:
    """The linear closed loop of the setup's design (plant, motor lag, controller, computation delay)."""
    return closed_loop(
        setup.thrust_model,
        setup.design.linear,
        motor_time_constant=setup.vehicle.motor_time_constant,
        delay_steps=setup.options.delay_steps,
    )


def linear_step(
    loop: ClosedLoop, index: int, size: float, duration: float, dt_out: float
) -> tuple[np.ndarray, np.ndarray]:
    """Linear response to a set-point step: the loop started at ``-size`` on state ``index`` (error coordinates).

    Every quadctl law acts on ``x - x_ref``, so a set-point step is an initial error.

    Returns
    -------
    t : ndarray, shape (k,)
        [s], at ``dt_out`` (continuous loop) or the controller period (sampled loop).
    X : ndarray, shape (k, N)
        Closed-loop states relative to the new set-point.
    """
    import scipy.linalg

    X0 = np.zeros(loop.A.shape[0])
    X0[index] = -size
    step = dt_out if loop.dt is None else loop.dt
    k = math.floor(duration / step + 1e-9) + 1
    E = scipy.linalg.expm(loop.A * step) if loop.dt is None else loop.A
    return np.arange(k) * step, orbit(E, X0, k)


#: How far past a run the linear loop is followed to see whether the response leaves the band again:
#: until its slowest mode has decayed by e^-TAIL_DECAYS (1e-3), at most TAIL_MAX_S and at least one more run.
TAIL_DECAYS, TAIL_MAX_S, TAIL_POINTS = 7.0, 600.0, 4000


def linear_tail(loop: ClosedLoop, index: int, size: float, duration: float) -> np.ndarray:
    """The linear loop's response on state ``index`` after a step of ``size`` started ``duration`` [s]
    ago: ``y - final`` (j,) from the end of the run until the slowest mode has died out.

    A lightly damped loop can pass through the settling band just as a run ends; the run's own samples
    cannot tell, the loop's modes can. Sampled every ``stride`` periods (at most ``TAIL_POINTS``
    points): a slow mode's swing is wider than a stride. Empty for a loop that is not stable.
    """
    import scipy.linalg

    ev = np.linalg.eigvals(loop.A)
    if loop.dt is None:
        rates = -ev.real
    else:
        with np.errstate(divide="ignore"):
            rates = -np.log(np.abs(ev)) / loop.dt
    slowest = float(rates.min()) if rates.size else math.inf
    if not slowest > 0.0:
        return np.zeros(0)
    horizon = min(max(TAIL_DECAYS / slowest, duration), TAIL_MAX_S)
    period = loop.dt if loop.dt is not None else duration / TAIL_POINTS
    stride = max(1, math.ceil(horizon / period / TAIL_POINTS))
    X = np.zeros(loop.A.shape[0])
    X[index] = -size
    if loop.dt is None:
        X = scipy.linalg.expm(loop.A * duration) @ X
        E = scipy.linalg.expm(loop.A * period * stride)
    else:
        X = np.linalg.matrix_power(loop.A, math.floor(duration / loop.dt + 1e-9)) @ X
        E = np.linalg.matrix_power(loop.A, stride)
    return orbit_of(E, X, math.ceil(horizon / (period * stride)), index)


def step_reference(setup: Setup, step: Step) -> tuple[np.ndarray, float, float]:
    """Where a step flies: ``(position [m], yaw [rad], flown size [m or rad])``; a yaw step is flown the
    short way (the laws act on the wrapped yaw error)."""
    eq = setup.equilibrium
    pos = np.array(eq.position, dtype=float)
    yaw = eq.yaw
    size = float(wrap_angle(step.value)) if step.axis == "yaw" else step.value
    if step.axis == "yaw":
        yaw += step.value
    else:
        pos[step.index] += size
    return pos, yaw, size


def nonlinear_figures(
    sim: SimResult,
    index: int,
    start: float,
    size: float,
    final: float | None = None,
    tail: np.ndarray | None = None,
) -> tuple[np.ndarray, StepFigures | None]:
    """The stepped signal of a run relative to ``start`` and its figures (None before a second sample),
    measured against the loop's steady state ``final`` (relative to ``start``; ``size`` by default), and
    ``tail`` (:func:`linear_tail`)."""
    run = recorded_run(sim, index, start)
    return run.y, run.figures(size, final, tail) if len(sim.t) >= 2 else None


def recorded_run(sim: SimResult, index: int, start: float) -> RecordedRun:
    """A run reduced to the :class:`RecordedRun` of its state ``index`` from ``start``."""
    y = signal(sim.x, index) - start
    return RecordedRun.of(sim.t, y, tilt_angle(sim.quat), sim.thrust, sim.thrust_min, sim.thrust_max)


def verify_step(
    setup: Setup,
    step: Step,
    loop: ClosedLoop | None = None,
    *,
    stable: bool = True,
    rest: np.ndarray | None = None,
) -> StepResult:
    """Fly one set-point step with the study's actuators and disturbances, next to the linear prediction.

    Parameters
    ----------
    setup : Setup
    step : Step
    loop : ClosedLoop, optional
        The flown linear loop (:func:`quadctl.analysis.summary.loop_summary`), when the caller has it;
        the design model's (:func:`design_loop`) otherwise.
    stable : bool
        Whether that loop is stable; an unstable loop's linear prediction gets no metrics.
    rest : ndarray, shape (12,), optional
        Where the flown loop comes to rest relative to its set-point (:meth:`LoopSummary.steady_state`
        of the world's bias): the run's settling, rise and overshoot are measured against it. Computed
        here when not given; the set-point itself when the loop has no rest point.
    """
    if loop is None or rest is None:
        from quadctl.analysis.summary import loop_summary

        summary = loop_summary(setup)
        loop = summary.loop if loop is None else loop
        if rest is None:
            rest = summary.rest_point(setup, setup.flown_plant, setup.options.disturbances)
    offset = float(rest[step.index])
    eq = setup.equilibrium
    idx = step.index
    pos, yaw, size = step_reference(setup, step)
    ctrl = setup.design.with_reference(pos, yaw)
    sim = simulate(setup.flown_plant, ctrl, eq.x.copy(), setup.duration, setup.options, reference=pos)
    tail = linear_tail(loop, idx, size, float(sim.t[-1])) if stable else None
    y, nonlinear = nonlinear_figures(sim, idx, float(eq.x[idx]), size, size + offset, tail)
    opts = setup.options
    dt_out = record_stride(opts.physics_rate_hz, opts.output_rate_hz) / opts.physics_rate_hz
    lt, X = linear_step(loop, idx, size, setup.duration, dt_out)
    ly = size + X[:, idx]
    lthrust = eq.thrusts + loop.applied(X) @ loop.T.T
    tilt_lin = np.hypot(X[:, 3], X[:, 4])  # small-angle tilt of the linear model
    v = setup.vehicle
    tail_lin = linear_tail(loop, idx, size, float(lt[-1])) if stable else None
    linear = (
        StepFigures.of(lt, ly, size, tilt_lin, lthrust, v.thrust_min, v.thrust_max, None, tail_lin) if stable else None
    )
    return StepResult(
        step=step,
        flown_size=size,
        linear_reason="" if stable else "linear prediction unstable: it grows without bound",
        status=sim.status,
        message=sim.message,
        nonlinear=nonlinear,
        linear=linear,
        sim=sim,
        nonlinear_y=y,
        linear_t=lt,
        linear_y=ly,
        linear_thrust=lthrust,
    )
