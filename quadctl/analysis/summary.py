"""The one linear analysis of a designed law on a vehicle: what every path judges a loop by.

``quadctl report``, every sweep sample, every tune evaluation and the ROA estimate ask the same
question (is this law, flown on this vehicle, stable, and with what margins?), so they all get the
answer from :func:`loop_summary`: the closed loop of the designed law on the *flown* vehicle
(linearised at its own hover), its verdict — the worst of the loop's own, the continuous law as the
simulator applies it at the physics rate, and a cascade's outer loops at their own rates — its least
modal damping and its margins at every plant input.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from quadctl.analysis.cascade import CascadeLaw, CascadeLoop, MultiRateLoop, cascade_loops, multirate_loop
from quadctl.analysis.closed_loop import ClosedLoop, axis_loop, closed_loop
from quadctl.analysis.margins import ChannelMargins, all_channel_margins, closed_eigen
from quadctl.analysis.modes import min_damping, verdict
from quadctl.analysis.setup import Setup
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Quadrotor
from quadctl.sim.disturbances import Disturbance

__all__ = ["FlownLoop", "LoopSummary", "loop_summary", "flown_linear_model", "world_bias", "SEVERITY"]

#: Order of the verdicts: the worse one stands when two checks of one loop disagree.
SEVERITY = {"stable": 0, "marginal": 1, "unstable": 2}


@dataclasses.dataclass(frozen=True)
class FlownLoop:
    """A continuous-time design as the simulator flies it: sampled at the physics rate with a ZOH.

    Attributes
    ----------
    rate_hz : float
        The physics rate the controller is applied at [Hz].
    verdict : str
    decay_rate_1_s : float
    spectral_radius : float
        max |z| at that rate.
    """

    rate_hz: float
    verdict: str
    decay_rate_1_s: float
    spectral_radius: float


@dataclasses.dataclass(frozen=True, eq=False)
class LoopSummary:
    """The linear verdict on one law flown on one vehicle.

    Attributes
    ----------
    thrust_model : LinearModel
        The vehicle's continuous hover linearisation (thrust inputs).
    loop : ClosedLoop
        The designed law closed around it (motor lag, computation delay).
    eigenvalues : ndarray, shape (N,)
        Sorted by real part, then imaginary (:meth:`ClosedLoop.eigen`).
    vectors : ndarray, shape (N, N)
        Right eigenvectors (columns).
    loop_verdict : str
        The loop's own verdict (continuous or at the controller's rate).
    verdict : str
        The worst of ``loop_verdict``, ``flown.verdict`` and ``multirate.verdict``.
    decay_rate_1_s : float
        The loop's own decay rate [1/s].
    flown : FlownLoop or None
        For a continuous law: the loop at the physics rate the simulator applies it at.
    multirate : MultiRateLoop or None
        For a cascade whose outer loops run slower: the exact periodic loop.
    min_damping : float or None
        Least modal damping of ``loop`` [-].
    margins : tuple of ChannelMargins
        At every plant input channel (None with the reason when ``verdict`` is not stable).
    axis_margins : tuple of ChannelMargins
        For a rotor-thrust law: at the axis channels u1, Mx, My, Mz as well
        (:func:`~quadctl.analysis.closed_loop.axis_loop`); empty otherwise. The requirements judge the worse
        of the two (:attr:`judged_margins`).
    cascade : tuple of CascadeLoop
        For a cascade: each of its loops with its outer loops open, and its margins per axis (empty
        when not asked for, or the law is not a cascade).
    """

    thrust_model: LinearModel
    loop: ClosedLoop
    eigenvalues: np.ndarray
    vectors: np.ndarray
    loop_verdict: str
    verdict: str
    decay_rate_1_s: float
    flown: FlownLoop | None
    multirate: MultiRateLoop | None
    min_damping: float | None
    margins: tuple[ChannelMargins, ...]
    axis_margins: tuple[ChannelMargins, ...] = ()
    cascade: tuple[CascadeLoop, ...] = ()

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    @property
    def judged_margins(self) -> tuple[ChannelMargins, ...]:
        """What the margin requirements judge: every plant-input channel and, for a rotor-thrust law, every
        axis channel (the worse of the two binds)."""
        return (*self.margins, *self.axis_margins)

    def steady_state(self, bias: np.ndarray) -> np.ndarray | None:
        """Where the loop comes to rest under a constant plant-state derivative ``bias`` (12,) [SI/s]:
        the 12 plant states relative to the set-point (None when the loop has no unique rest point).

        At rest the motor lag and the computation delay pass the command through unchanged and the
        plant is still, so the rest point solves ``A x + B T (Cc xi + Dc x) + bias = 0`` with the
        controller at its own rest (``Ac xi + Bc x = 0``, or ``xi = Ac xi + Bc x`` when sampled),
        whatever the lag, delay or sample rate. Zero bias gives zero: the set-point.
        """
        if not np.asarray(bias).any():
            return np.zeros(12)
        lin, ctrl, T = self.thrust_model, self.loop.ctrl, self.loop.T
        q = ctrl.Ac.shape[0]
        M = np.zeros((12 + q, 12 + q))
        BT = lin.B @ T
        M[:12, :12] = lin.A + BT @ ctrl.Dc
        M[:12, 12:] = BT @ ctrl.Cc
        M[12:, :12] = ctrl.Bc
        M[12:, 12:] = ctrl.Ac - (np.eye(q) if ctrl.dt is not None else 0.0)
        rhs = np.concatenate([-np.asarray(bias, dtype=float), np.zeros(q)])
        if np.linalg.cond(M) > 1e12:
            return None
        return np.linalg.solve(M, rhs)[:12]

    def rest_point(self, setup: Setup, plant: Quadrotor, disturbances: Sequence[Disturbance]) -> np.ndarray:
        """:meth:`steady_state` under the world's bias (:func:`world_bias` of ``plant``, the vehicle this
        summary was made on), or the set-point (zeros) where the loop has no unique rest point."""
        rest = self.steady_state(world_bias(setup, plant, disturbances, self.thrust_model))
        return np.zeros(12) if rest is None else rest


def flown_linear_model(setup: Setup, plant: Quadrotor) -> LinearModel:
    """``plant``'s continuous thrust-input linearisation at its own hover (same position and yaw as the
    design's equilibrium); the design model's own when ``plant`` is it."""
    if plant is setup.plant:
        return setup.thrust_model
    eq = setup.equilibrium
    return linearize(plant, plant.hover(eq.position, eq.yaw), inputs="thrusts")


def world_bias(
    setup: Setup, plant: Quadrotor, disturbances: Sequence[Disturbance], lin: LinearModel | None = None
) -> np.ndarray:
    """The constant derivative (12,) the flown world adds at the design's hover: the design's hover
    thrusts on ``plant`` (a heavier vehicle sinks), and what each disturbance settles to (a constant, the
    end of a ramp; a sine averages out, a pulse ends).

    Linear in the loop's coordinates, like everything this module judges: the flown plant's input
    matrix carries the thrust difference, and a force or torque enters as its acceleration at hover.
    """
    eq = setup.equilibrium
    lin = flown_linear_model(setup, plant) if lin is None else lin
    bias = lin.B @ (eq.thrusts - plant.vehicle.hover_thrusts)
    v = plant.vehicle
    c, s_ = math.cos(eq.yaw), math.sin(eq.yaw)
    yaw = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])  # body to world at hover
    for d in disturbances:
        if d.kind == "constant" and d.end is None:
            level = 1.0
        elif d.kind == "ramp":
            level = 1.0
        else:
            continue
        vec = level * np.asarray(d.vector, dtype=float)
        if d.target == "force":
            world = vec if d.frame == "world" else yaw @ vec
            bias[6:9] += world / v.mass
        else:
            body = vec if d.frame == "body" else yaw.T @ vec
            bias[9:12] += np.linalg.solve(v.inertia, body)
    return bias


def loop_summary(
    setup: Setup,
    plant: Quadrotor | None = None,
    *,
    delay_steps: int | None = None,
    physics_rate_hz: float | None = None,
    grid_points: int = 2000,
    cascade: bool = True,
) -> LoopSummary:
    """The designed law of ``setup`` flown on ``plant``: verdict, damping, margins.

    Parameters
    ----------
    setup : Setup
        The resolved study (its design is used as designed, never redesigned).
    plant : Quadrotor, optional
        The vehicle the law is flown on; the study's flown plant (design model plus mismatch) by default.
        Pass ``setup.plant`` for the design model's own figures.
    delay_steps : int, optional
        Computation delay [controller samples]; the study's by default.
    physics_rate_hz : float, optional
        The rate a continuous law is applied at [Hz]; the study's by default.
    grid_points : int
        Frequencies that bracket the margins' crossings (each then refined to round-off).
    cascade : bool
        Whether to analyse a cascade's own loops (:func:`~quadctl.analysis.cascade.cascade_loops`).
    """
    plant = setup.flown_plant if plant is None else plant
    delay = setup.options.delay_steps if delay_steps is None else delay_steps
    rate_hz = setup.options.physics_rate_hz if physics_rate_hz is None else physics_rate_hz
    tau = plant.vehicle.motor_time_constant
    lin = flown_linear_model(setup, plant)
    # The law turns its wrench into thrusts with the design vehicle's mixer inverse, whatever it flies.
    law_map = setup.thrust_model.wrench_map()
    loop = closed_loop(lin, setup.design.linear, motor_time_constant=tau, delay_steps=delay, law_map=law_map)
    ev, V = loop.eigen()
    own, rate = verdict(ev, loop.dt)
    worst = own
    flown = None
    if loop.dt is None:
        # The simulator applies a continuous design at the physics rate (zero-order hold): judge it
        # there too, and let the worse verdict stand (a 7e4 rad/s pole cannot be flown at 1 kHz).
        T = 1.0 / rate_hz
        ev_f = np.linalg.eigvals(
            closed_loop(lin, setup.design.linear.sampled(T), motor_time_constant=tau, law_map=law_map).A
        )
        v_f, rate_f = verdict(ev_f, T)
        flown = FlownLoop(rate_hz, v_f, rate_f, float(np.abs(ev_f).max()))
        worst = max(worst, v_f, key=SEVERITY.__getitem__)
    multirate = None
    law = setup.design.controller
    # A runtime protocol check inspects the law's attributes each time (13 us): once.
    cascade_law = law if isinstance(law, CascadeLaw) else None
    if cascade_law is not None:
        # The outer loops at their own rates, exactly: the periodic loop's verdict stands if it is worse.
        multirate = multirate_loop(
            cascade_law,
            lin,
            float(np.abs(ev).max()),
            motor_time_constant=tau,
            delay_steps=delay,
            single_rate_dt=loop.dt,
        )
        if multirate is not None:
            worst = max(worst, multirate.verdict, key=SEVERITY.__getitem__)
    margins = all_channel_margins(loop, stable=worst == "stable", grid_points=grid_points, eigen=closed_eigen(ev, V))
    at_axes = axis_loop(lin, setup.design.linear, motor_time_constant=tau, delay_steps=delay)
    axis_margins = (
        () if at_axes is None else all_channel_margins(at_axes, stable=worst == "stable", grid_points=grid_points)
    )
    loops: tuple[CascadeLoop, ...] = ()
    if cascade and cascade_law is not None:
        loops = cascade_loops(cascade_law, lin, motor_time_constant=tau, delay_steps=delay)
    return LoopSummary(
        thrust_model=lin,
        loop=loop,
        eigenvalues=ev,
        vectors=V,
        loop_verdict=own,
        verdict=worst,
        decay_rate_1_s=rate,
        flown=flown,
        multirate=multirate,
        min_damping=min_damping(ev, loop.dt),
        margins=margins,
        axis_margins=axis_margins,
        cascade=loops,
    )
