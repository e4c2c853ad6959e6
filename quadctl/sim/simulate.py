"""The simulator's public functions: :func:`simulate`, :func:`simulate_batch`, :func:`initial_state`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from typing_extensions import TypedDict, Unpack

from quadctl.controllers.base import Controller, as_controller
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.sim import kernel
from quadctl.sim.disturbances import Disturbance
from quadctl.sim.loop import RawRun, Recordings, run
from quadctl.sim.options import Bounds, Method, Mismatch, SimOptions, flown_plant
from quadctl.sim.result import STATUSES, BatchFigures, BatchResult, SimResult
from quadctl.vehicle import Vehicle

__all__ = ["simulate", "simulate_batch", "simulate_batch_figures", "initial_state"]


def initial_state(
    equilibrium: Equilibrium | np.ndarray,
    *,
    position: Sequence[float] = (0, 0, 0),
    attitude: Sequence[float] = (0, 0, 0),
    velocity: Sequence[float] = (0, 0, 0),
    rates: Sequence[float] = (0, 0, 0),
) -> np.ndarray:
    """12-state = equilibrium plus offsets [m, rad (phi, theta, psi), m/s, rad/s] (the initial kick)."""
    x = np.array(equilibrium.x if isinstance(equilibrium, Equilibrium) else equilibrium, dtype=float)
    x[0:3] += position
    x[3:6] += attitude
    x[6:9] += velocity
    x[9:12] += rates
    return x


def _x0_array(x0: Any, n_runs: int | None) -> np.ndarray:
    X = np.array(x0.x if isinstance(x0, Equilibrium) else x0, dtype=float)
    if n_runs is None:
        if X.shape != (12,):
            raise ConfigError("x0", "must be a 12-state or an Equilibrium", X.shape)
        X = X[None]
    elif X.ndim != 2 or X.shape[1] != 12:
        raise ConfigError("x0s", "must have shape (runs, 12)", X.shape)
    if not np.all(np.isfinite(X)):
        raise ConfigError("x0", "must be finite")
    return X


def _messages(raw: RawRun, bounds: Bounds) -> list[str]:
    out = []
    for st, te, sat in zip(raw.status, raw.event_t, raw.saturation, strict=True):
        if st == kernel.STATUS_OK:
            out.append(f"completed {raw.duration:g} s")
        elif st == kernel.STATUS_DIVERGED:
            out.append(
                f"diverged at t = {te:.4g} s: state non-finite or beyond bounds (position error grew by more than "
                f"{bounds.position:g} m, |v| > {bounds.velocity:g} m/s or |w| > {bounds.rate:g} rad/s)"
            )
        elif st == kernel.STATUS_CRASHED:
            out.append(f"crashed at t = {te:.4g} s: below the ground plane z = {bounds.ground_z:g} m")
        elif st == kernel.STATUS_SATURATED:
            out.append(
                f"saturated: a rotor sat at a thrust limit in {100 * sat:.0f} % of the samples of {raw.duration:g} s "
                f"(bounds.max_saturation = {100 * bounds.max_saturation:g} %)"
            )
        else:
            what = raw.detail or "controller returned non-finite thrusts"
            out.append(f"{what} at t = {te:.4g} s; run stopped, rotors kept the last valid command")
    return out


class Shortcuts(TypedDict, total=False):
    """Keyword shortcuts of :func:`simulate` / :func:`simulate_batch`: single fields of :class:`SimOptions`."""

    physics_rate_hz: float
    method: Method
    rtol: float
    atol: float
    output_rate_hz: float
    disturbances: Sequence[Disturbance]
    delay_steps: int
    noise_std: float | Sequence[float]
    seed: int
    run_index: int
    bounds: Bounds
    compiled: bool


def _options(options: SimOptions | None, shortcuts: Shortcuts) -> SimOptions:
    """``options`` (or the defaults) with the shortcut fields replaced, validated as one record."""
    given: dict[str, Any] = {k: v for k, v in shortcuts.items() if v is not None}
    if "disturbances" in given:
        given["disturbances"] = tuple(given["disturbances"])
    if "noise_std" in given and not np.isscalar(given["noise_std"]):
        given["noise_std"] = tuple(np.asarray(given["noise_std"], dtype=float).tolist())
    base = SimOptions() if options is None else options
    if not given:
        return base
    return SimOptions(**{**dict(base), **given})


def simulate(
    plant: Quadrotor,
    controller: Controller | np.ndarray,
    x0: np.ndarray | Equilibrium,
    duration: float,
    options: SimOptions | None = None,
    *,
    mismatch: Mismatch | None = None,
    reference: Sequence[float] | np.ndarray | None = None,
    **shortcuts: Unpack[Shortcuts],
) -> SimResult:
    """Fly ``controller`` on ``plant`` from ``x0`` for ``duration`` seconds.

    Parameters
    ----------
    plant : Quadrotor
        The vehicle that flies (``mismatch`` flies a perturbed copy of it).
    controller : Controller or ndarray
        A controller, or a gain matrix K (4 x 12 wrench or n x 12 thrusts) about hover.
    x0 : ndarray, shape (12,), or Equilibrium
        Initial 12-state [m, rad, m/s, rad/s].
    duration : float
        [s].
    options : SimOptions, optional
        Every setting of the run.
    **shortcuts
        Single fields of :class:`SimOptions` (``physics_rate_hz``, ``method``, ``delay_steps``,
        ``noise_std``, ``seed``, ``bounds``, ``compiled``, ...) overriding ``options``.
    mismatch : Mismatch, optional
        Fly the plant's vehicle scaled by these factors.
    reference : 3 floats, optional
        The position the run flies to [m]; the position bound is measured from it (default: the
        start position).

    Returns
    -------
    SimResult
    """
    opts = _options(options, shortcuts)
    flown = flown_plant(plant, mismatch)
    ctrl = as_controller(plant, controller)
    raw = run([flown], ctrl, _x0_array(x0, None), duration, opts, batched=False, reference=reference)
    status, event_t = raw.status, raw.event_t
    k = int(raw.valid_samples()[0])
    t = np.arange(k) * raw.step_t
    if status[0] in (kernel.STATUS_DIVERGED, kernel.STATUS_CRASHED):
        t[-1] = event_t[0]  # the last sample is the state at the moment the run ended
    rec = raw.rec
    thrust = rec["f"][0, :k]
    ended = status[0] in (kernel.STATUS_DIVERGED, kernel.STATUS_CRASHED, kernel.STATUS_CONTROLLER)
    n_info = int(np.searchsorted(raw.info_t, event_t[0], side="right")) if ended else len(raw.info)
    return SimResult(
        t=t,
        x=rec["x"][0, :k],
        quat=rec["q"][0, :k],
        thrust_cmd=rec["cmd"][0, :k],
        thrust=thrust,
        wrench=thrust @ flown.vehicle.mixer.T,
        rotor_speed=rec["w"][0, :k],
        thrust_min=raw.fmin[0],
        thrust_max=raw.fmax[0],
        status=STATUSES[status[0]],
        message=_messages(raw, opts.bounds)[0],
        info=tuple(raw.info[:n_info]),
        info_t=raw.info_t[:n_info],
        controller_info=raw.controller_info[0],
    )


def simulate_batch(
    plant: Quadrotor,
    controller_or_gain: Controller | np.ndarray,
    x0s: np.ndarray,
    duration: float,
    options: SimOptions | None = None,
    *,
    vehicles: Sequence[Vehicle] | None = None,
    reference: Sequence[float] | np.ndarray | None = None,
    run_indices: Sequence[int] | None = None,
    recordings: Recordings | None = None,
    **shortcuts: Unpack[Shortcuts],
) -> BatchResult:
    """Fly N runs in one pass (RK4): N initial conditions and/or N perturbed vehicles.

    The controller must accept a batch of states ``(N, 12)`` on the Python path
    (the linear state-feedback controllers do, and they run compiled anyway),
    or be given as a gain matrix. The result equals N sequential :func:`simulate`
    calls (run i's noise is drawn from ``default_rng([seed, i])`` in both).

    Parameters
    ----------
    plant : Quadrotor
        Nominal vehicle (flown by every run unless ``vehicles`` is given).
    controller_or_gain : Controller or ndarray
    x0s : ndarray, shape (N, 12) or (12,)
        Initial states (one is broadcast to every vehicle).
    options : SimOptions, optional
        As for :func:`simulate` (``method`` must be ``rk4``).
    vehicles : sequence of Vehicle, optional
        One flown vehicle per run (same rotor count as ``plant``).
    reference : 3 floats, optional
        The position every run flies to [m] (for the position bound).
    run_indices : sequence of int, optional
        Each run's noise stream ``[seed, index]`` (default ``run_index + i``): a sweep passes its sample
        indices, so a sample's noise does not depend on the batch it flies in.
    recordings : Recordings, optional
        Buffers to record into, reused across calls (the result is then a view of them, valid until
        their next use); default: new arrays.

    Returns
    -------
    BatchResult
        ``x`` has shape (runs, samples, 12).
    """
    opts = _options(options, shortcuts)
    raw, plants = _batch(plant, controller_or_gain, x0s, duration, opts, vehicles, reference, run_indices, recordings)
    rec, status = raw.rec, raw.status
    n_valid = raw.valid_samples()
    for i in np.nonzero(status)[0]:
        # Hold the last real sample so the arrays never carry zeros or NaN past the end of a run.
        for key in rec:
            rec[key][i, n_valid[i] :] = rec[key][i, n_valid[i] - 1]
    figures = _figures(raw, n_valid, opts)
    return BatchResult(
        t=np.arange(raw.n_samples) * raw.step_t,
        x=rec["x"],
        quat=rec["q"],
        thrust_cmd=rec["cmd"],
        thrust=rec["f"],
        rotor_speed=rec["w"],
        thrust_min=raw.fmin,
        thrust_max=raw.fmax,
        mixer=np.stack([p.vehicle.mixer for p in plants]),
        status=figures.status,
        message=figures.message,
        n_valid=n_valid,
        figures=figures,
    )


def simulate_batch_figures(
    plant: Quadrotor,
    controller_or_gain: Controller | np.ndarray,
    x0s: np.ndarray,
    duration: float,
    options: SimOptions | None = None,
    *,
    vehicles: Sequence[Vehicle] | None = None,
    reference: Sequence[float] | np.ndarray | None = None,
    run_indices: Sequence[int] | None = None,
    **shortcuts: Unpack[Shortcuts],
) -> BatchFigures:
    """:func:`simulate_batch`'s runs, flown the same, with nothing recorded: each run's figures
    (:class:`~quadctl.sim.result.BatchFigures`: how it ended, its peak tilt and thrust, its time at a
    thrust limit, where it ended) reduced as it flies. What a sweep needs of its recovery runs, without
    writing and reading back every sample (``benchmarks/bench_sweep.py``). Arguments as
    :func:`simulate_batch`'s."""
    opts = _options(options, shortcuts)
    raw, _ = _batch(plant, controller_or_gain, x0s, duration, opts, vehicles, reference, run_indices, None, keep=False)
    return _figures(raw, raw.valid_samples(), opts)


def _figures(raw: RawRun, n_valid: np.ndarray, opts: SimOptions) -> BatchFigures:
    status = tuple(STATUSES[s] for s in raw.status)
    return BatchFigures.of(raw.tally, status, tuple(_messages(raw, opts.bounds)), n_valid)


def _batch(
    plant: Quadrotor,
    controller_or_gain: Controller | np.ndarray,
    x0s: np.ndarray,
    duration: float,
    opts: SimOptions,
    vehicles: Sequence[Vehicle] | None,
    reference: Sequence[float] | np.ndarray | None,
    run_indices: Sequence[int] | None,
    recordings: Recordings | None,
    *,
    keep: bool = True,
) -> tuple[RawRun, list[Quadrotor]]:
    """The batch's runs flown (:func:`~quadctl.sim.loop.run`), with the plant each flew."""
    if opts.method != "rk4":
        raise ConfigError("simulation.method", "batch runs integrate with rk4", opts.method)
    ctrl = as_controller(plant, controller_or_gain)
    X0 = np.asarray(x0s, dtype=float)
    if vehicles is not None:
        if X0.ndim == 1:
            X0 = np.broadcast_to(X0, (len(vehicles), 12)).copy()
        if len(vehicles) != len(X0):
            raise ConfigError("vehicles", f"need one vehicle per initial state ({len(X0)})", len(vehicles))
        plants = [Quadrotor(v) for v in vehicles]
        if any(p.n_inputs != plant.n_inputs for p in plants):
            raise ConfigError("vehicles", "every vehicle must have the nominal rotor count", plant.n_inputs)
    else:
        plants = [plant] * len(np.atleast_2d(X0))
    if not plants:
        raise ConfigError("x0s", "a batch needs at least one run", 0)
    X0 = _x0_array(np.atleast_2d(X0), len(plants))
    raw = run(
        plants, ctrl, X0, duration, opts, batched=True, reference=reference, run_indices=run_indices,
        recordings=recordings, keep=keep,
    )  # fmt: skip
    return raw, plants
