"""The fixed-step simulation loop shared by :func:`~quadctl.simulate` and :func:`~quadctl.simulate_batch`.

Per controller sample: measure (state plus seeded noise), command (the
controller's compiled law inside :func:`quadctl.sim.kernel.fly`, or its Python
``compute()``), pass the command through the computation-delay FIFO, integrate
the physics steps of the sample.

Start-up convention: at t = 0 the motors spin in steady state at the *trim*
thrusts and the delay FIFO holds the trim command, where the trim is the flown
vehicle's hover thrusts (what held it at hover before the run) or
``SimOptions.initial_rotor_thrusts``. The linear prediction starts its lag and
delay states at hover too, so a set-point step from hover starts the nonlinear
and the linear run from the same state.
Noise is drawn in chunks of samples from one generator per run,
``default_rng([seed, run])``, so a run's noise does not depend on the batch it
flies in or on the path (compiled or Python).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import cast

import numpy as np

from quadctl.controllers.base import Controller
from quadctl.controllers.compiled import HELD, STATE_LEN
from quadctl.controllers.info import ControllerInfo, IntegratorInfo
from quadctl.errors import ConfigError
from quadctl.metrics import saturated_fraction
from quadctl.plant import Quadrotor, state_to_quat_state
from quadctl.sim import kernel
from quadctl.sim.adaptive import advance_adaptive
from quadctl.sim.disturbances import encode
from quadctl.sim.options import SimOptions, substeps

__all__ = ["RawRun", "Recordings", "run", "last_sample_time"]

#: Controller samples per noise chunk (bounds the noise buffer to CHUNK x 12 floats per run).
CHUNK = 4096
#: Default recording rate ceiling [Hz]: a run at a higher physics rate records every k-th step.
MAX_RECORD_RATE_HZ = 1000.0
#: Memory the recordings of one call may take [bytes] (2 GiB); beyond it the run is refused up front.
MAX_RECORD_BYTES = 2 * 2**30
#: Physics steps one call may integrate (runs x steps): about two minutes on a 2-core machine.
MAX_TOTAL_STEPS = 200_000_000


def record_stride(physics_rate_hz: float, output_rate_hz: float | None) -> int:
    """Physics steps per recorded sample: ``output_rate_hz`` when given (it must divide the physics
    rate), else the smallest stride that records at most :data:`MAX_RECORD_RATE_HZ`."""
    if output_rate_hz is not None:
        return substeps(physics_rate_hz, output_rate_hz, "simulation.output_rate_hz")
    return max(1, math.ceil(physics_rate_hz / MAX_RECORD_RATE_HZ - 1e-9))


def check_budget(n_runs: int, total_steps: int, samples: int, n_rotors: int, physics_rate_hz: float) -> None:
    """Refuse, before anything is allocated, a call that would exceed the time or memory budget.

    Raises
    ------
    ConfigError
        Naming ``simulation.duration`` with the estimate and what to change.
    """
    steps = n_runs * total_steps
    if steps > MAX_TOTAL_STEPS:
        raise ConfigError(
            "simulation.duration",
            f"{n_runs} run(s) x {total_steps:,} physics steps = {steps:.3g} steps exceed the budget of "
            f"{MAX_TOTAL_STEPS:.0e} (about 2 minutes here); shorten the run or lower "
            f"simulation.physics_rate_hz (now {physics_rate_hz:g} Hz)",
        )
    need = n_runs * samples * (16 + 3 * n_rotors) * 8
    if need > MAX_RECORD_BYTES:
        raise ConfigError(
            "simulation.duration",
            f"recording {n_runs} run(s) x {samples:,} samples needs {need / 2**30:.1f} GiB, over the "
            f"{MAX_RECORD_BYTES / 2**30:.0f} GiB budget; lower simulation.output_rate_hz, the duration, or "
            "the number of runs kept together (the report's steps, a sweep's --chunk-size)",
        )


def budget_runs(
    n_runs: int, duration: float, options: SimOptions, n_rotors: int, *, recorded: bool = True
) -> tuple[int, int]:
    """``(physics steps, recorded samples)`` of one run of ``duration`` [s], after checking that
    ``n_runs`` such runs fit the budgets together (:func:`check_budget`): a report checks all its steps
    at once, since it keeps every step's recording. ``recorded=False``: runs that keep no recording
    (:func:`run`'s ``keep``), held to the time budget alone.
    """
    total, samples = _run_length(duration, options)
    check_budget(n_runs, total, samples if recorded else 1, n_rotors, options.physics_rate_hz)
    return total, samples


def _run_length(duration: float, options: SimOptions) -> tuple[int, int]:
    """``(physics steps, recorded samples)`` of one run of ``duration`` [s]."""
    total = math.ceil(duration * options.physics_rate_hz - 1e-9)
    return total, total // record_stride(options.physics_rate_hz, options.output_rate_hz) + 1


def last_sample_time(duration: float, options: SimOptions) -> float:
    """When a run of ``duration`` [s] that flies to its end records its last sample [s]: its result's
    ``t[-1]``, bit for bit, known before it flies."""
    samples = _run_length(duration, options)[1]
    step_t = record_stride(options.physics_rate_hz, options.output_rate_hz) * (1.0 / options.physics_rate_hz)
    return (samples - 1) * step_t


#: What is recorded per sample: state, quaternion, and per rotor speed, thrust and command.
_RECORDED = (("x", 12), ("q", 4), ("w", 0), ("f", 0), ("cmd", 0))


@dataclasses.dataclass(eq=False)
class Recordings:
    """Recording buffers that successive batch runs reuse, for callers that fly many batches.

    A fresh buffer costs about as much again as writing it (its pages are faulted in and zeroed), so a
    sweep that flies thousands of batches of one size gives them all the same buffers
    (``benchmarks/bench_sweep.py`` measures the sweep).

    A :class:`~quadctl.sim.result.BatchResult` flown into these buffers is a view of them: it is valid
    until the next run that uses the same ``Recordings``. Every sample a run reaches is written, and
    :func:`~quadctl.sim.simulate.simulate_batch` holds the last one past its end, so nothing is read
    from an earlier batch.
    """

    _arrays: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def take(self, runs: int, samples: int, rotors: int) -> dict[str, np.ndarray]:
        """Buffers ``x`` (runs, samples, 12), ``q`` (.., 4), ``w``, ``f``, ``cmd`` (.., rotors), unzeroed;
        grown when a call needs more runs, reallocated when the samples or the rotor count change."""
        have = self._arrays.get("x")
        fits = have is not None and have.shape[0] >= runs and have.shape[1] == samples
        if not fits or self._arrays["w"].shape[2] != rotors:
            cap = runs if have is None else max(runs, have.shape[0])
            self._arrays = {k: np.empty((cap, samples, d or rotors)) for k, d in _RECORDED}
        return {k: a[:runs] for k, a in self._arrays.items()}


@dataclasses.dataclass(frozen=True, eq=False)
class RawRun:
    """Recordings and end states of N runs, before they become SimResult / BatchResult.

    Attributes
    ----------
    rec : dict of ndarray
        ``x`` (N, K, 12), ``q`` (N, K, 4), ``w``, ``f``, ``cmd`` (N, K, n).
    status : ndarray of int, shape (N,)
    event_t : ndarray, shape (N,)
        [s], NaN for runs that completed.
    step_t : float
        Recording interval [s].
    fmin, fmax : ndarray, shape (N, n)
        Rotor limits of each flown vehicle [N].
    info : list of ControllerInfo
        ``controller.info()`` after each sample (Python path only).
    info_t : ndarray
        Times of those samples [s].
    controller_info : list of ControllerInfo or None
        Per run: what the controller reports at the end (``info()``; the compiled path's counts).
    samples : int
        Samples each run records (``rec`` keeps them all, or only the first: :func:`run`'s ``keep``).
    tally : ndarray, shape (N, TALLY_LEN)
        The RK4 paths' tallies of every recorded sample of each run
        (:func:`~quadctl.sim.kernel.reduce_sample`).
    """

    rec: dict[str, np.ndarray]
    status: np.ndarray
    event_t: np.ndarray
    step_t: float
    fmin: np.ndarray
    fmax: np.ndarray
    info: list[ControllerInfo]
    info_t: np.ndarray
    controller_info: list[ControllerInfo | None]
    duration: float = 0.0
    detail: str = ""
    saturation: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    samples: int = 0
    tally: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, kernel.TALLY_LEN)))

    def __post_init__(self) -> None:
        if self.saturation.size == 0:
            object.__setattr__(self, "saturation", np.zeros(len(self.status)))
        if self.samples == 0:
            object.__setattr__(self, "samples", self.rec["x"].shape[1])

    @property
    def n_samples(self) -> int:
        return self.samples

    def valid_samples(self) -> np.ndarray:
        """Recorded samples that are real, per run: up to the end event (divergence or crash is
        recorded at the step it happened; a controller error stops the run before the sample that
        asked for it; a saturated run flew to the end)."""
        K = self.n_samples
        n = np.full(len(self.status), K)
        for i in np.nonzero(self.status)[0]:
            if self.status[i] == kernel.STATUS_SATURATED:
                continue
            if self.status[i] == kernel.STATUS_CONTROLLER:
                n[i] = math.floor(self.event_t[i] / self.step_t + 1e-9) + 1
            else:
                n[i] = math.ceil(self.event_t[i] / self.step_t - 1e-9) + 1
        return np.clip(n, 1, K)


def _trim(plants: Sequence[Quadrotor], options: SimOptions) -> np.ndarray:
    """Thrusts the motors and the delay FIFO start from, (N, n) [N]: each flown vehicle's hover thrusts
    (what holds it at hover before the run starts), or ``options.initial_rotor_thrusts``."""
    n = plants[0].n_inputs
    if options.initial_rotor_thrusts is not None:
        given = np.asarray(options.initial_rotor_thrusts, dtype=float)
        if given.shape != (n,):
            raise ConfigError("simulation.initial_rotor_thrusts", f"needs {n} thrusts (one per rotor) [N]", len(given))
        return np.tile(given, (len(plants), 1))
    return np.stack([p.vehicle.hover_thrusts for p in plants])


def _noise_chunk(rngs: list[np.random.Generator], std: np.ndarray, count: int) -> np.ndarray:
    if not rngs:
        return np.zeros((0, 0, 12))
    return np.stack([g.standard_normal((count, 12)) * std for g in rngs])


def run(
    plants: Sequence[Quadrotor],
    controller: Controller,
    X0: np.ndarray,
    duration: float,
    options: SimOptions,
    *,
    batched: bool,
    reference: Sequence[float] | np.ndarray | None = None,
    run_indices: Sequence[int] | None = None,
    recordings: Recordings | None = None,
    keep: bool = True,
) -> RawRun:
    """Fly ``len(plants)`` runs from the initial 12-states ``X0`` (N, 12) for ``duration`` [s].

    ``reference`` (3,) or (N, 3) is the position each run flies to [m] (default: its start); the
    position bound is measured from it (see :class:`~quadctl.sim.options.Bounds`). ``run_indices``
    gives each run its noise stream ``[seed, index]`` (default: ``run_index + i``); ``recordings``
    gives the buffers to record into (default: new ones). The run lasts
    ``ceil(duration * physics_rate_hz)`` physics steps; the last controller sample may be cut short.
    ``keep=False`` (the RK4 paths): record only the first sample and reduce the rest as they are
    recorded (:attr:`RawRun.tally`), for a caller that needs the runs' figures alone.
    """
    N = X0.shape[0]
    n = plants[0].n_inputs
    if not keep and options.method != "rk4":
        raise ValueError("only the RK4 paths reduce their samples as they record them (keep=False)")
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError("simulation.duration", "must be > 0 [s]", duration)
    options.check()
    sub = substeps(options.physics_rate_hz, controller.rate_hz)
    dt = 1.0 / options.physics_rate_hz
    total, K = budget_runs(N, duration, options, n, recorded=keep)
    n_ctrl = math.ceil(total / sub)
    stride = record_stride(options.physics_rate_hz, options.output_rate_hz)
    std = options.noise_vector
    # check() has made sure a noisy run has a seed.
    seed, first = cast(int, options.seed), options.run_index
    streams = [first + i for i in range(N)] if run_indices is None else list(run_indices)
    if len(streams) != N:
        raise ConfigError("run_indices", f"needs one noise stream per run ({N})", len(streams))
    rngs = [np.random.default_rng([seed, k]) for k in streams] if options.noisy else []

    P = np.stack([kernel.pack_params(p.vehicle) for p in plants])
    D = encode(options.disturbances)
    bounds = options.bounds
    ground = bounds.ground_z
    S = state_to_quat_state(X0)
    Q0 = S[:, 3:7].copy()
    if ground is not None and np.any(S[:, 2] < ground):
        raise ConfigError("x0", f"starts below the ground plane z = {ground} m")
    # One row per run: the position error may grow by bounds.position beyond its start.
    ref = X0[:, 0:3].copy() if reference is None else np.broadcast_to(np.asarray(reference, dtype=float), (N, 3))
    head = [
        bounds.position,
        bounds.velocity,
        bounds.rate,
        -np.inf if ground is None else ground,
        float(ground is not None),
    ]
    # The last column: the samples a run records, of which the buffers may keep fewer (keep=False).
    limits = np.column_stack([np.tile(head, (N, 1)), ref, np.full(N, float(K))])
    limits[:, 0] += np.linalg.norm(X0[:, 0:3] - ref, axis=1)
    fmin = np.stack([p.vehicle.thrust_min for p in plants])
    fmax = np.stack([p.vehicle.thrust_max for p in plants])
    status = np.zeros(N, dtype=np.int64)
    event_t = np.full(N, np.nan)
    X = X0.copy()
    W = np.zeros((N, n))
    if recordings is None or not keep:
        # A run that keeps no recording keeps its first sample (the start, written below).
        rec = {k: np.zeros((N, K if keep else 1, d or n)) for k, d in _RECORDED}
    else:
        rec = recordings.take(N, K, n)
    delay = options.delay_steps
    queue = np.zeros((N, max(delay, 1), n))
    trim = _trim(plants, options)
    controller.reset()
    law = controller.compiled_law() if options.compiled and options.method == "rk4" else None
    info: list[ControllerInfo] = []
    info_t: list[float] = []
    shape_error: list[str] = []
    controller_info: list[ControllerInfo | None]
    # Each run's tallies of its recorded samples (saturated, peaks, last position) as the RK4 paths record them.
    tally = kernel.new_tallies(N)
    if law is not None:
        cstate = np.zeros((N, STATE_LEN))
        fly = kernel.flight_kernel(law.kind)
        for c0 in range(0, n_ctrl, CHUNK):
            c1 = min(n_ctrl, c0 + CHUNK)
            noise = _noise_chunk(rngs, std, c1 - c0)
            fly(
                S, W, X, P, D, limits, status, event_t, rec["x"], rec["q"], rec["w"], rec["f"], rec["cmd"], tally,
                law.kind, law.params, cstate, queue, delay, c0, c1, sub, dt, stride, noise.reshape(N, -1, 12),
                trim, total,
            )  # fmt: skip
        held = cstate[:, HELD]
        controller_info = [IntegratorInfo(int(h)) if law.counts_held else None for h in held]
    else:
        _python_loop(
            controller, S, W, X, P, D, limits, status, event_t, rec, tally, queue, delay, n_ctrl, sub, dt, stride,
            rngs, std, options, batched, info, info_t, trim, total, shape_error,
        )  # fmt: skip
        controller_info = [controller.info()] * N
    rec["x"][:, 0] = X0
    rec["q"][:, 0] = Q0
    raw = RawRun(
        rec=rec,
        status=status,
        event_t=event_t,
        step_t=stride * dt,
        fmin=fmin,
        fmax=fmax,
        info=info,
        info_t=np.asarray(info_t),
        controller_info=controller_info,
        duration=total * dt,
        detail=shape_error[0] if shape_error else "",
        samples=K,
        tally=tally,
    )
    # The adaptive integrators record without counting: their fraction comes from the recordings.
    _mark_saturated(raw, bounds.max_saturation, tally[:, 0] / K if options.method == "rk4" else None)
    return raw


def _mark_saturated(raw: RawRun, limit: float, fraction: np.ndarray | None) -> None:
    """End ``saturated`` every completed run whose rotors sat at a thrust limit in more than ``limit`` of
    its samples (commanded to or beyond the limits, or applied at them): ``fraction`` (N,) as counted while
    recording, or computed here from the recordings when None."""
    ok = raw.status == kernel.STATUS_OK
    if not ok.any():
        return
    if fraction is None:
        fraction = saturated_fraction(raw.rec["f"], raw.rec["cmd"], raw.fmin[:, None, :], raw.fmax[:, None, :])
    hit = ok & (fraction > limit)
    raw.status[hit] = kernel.STATUS_SATURATED
    raw.saturation[hit] = fraction[hit]


def _python_loop(
    controller: Controller,
    S: np.ndarray,
    W: np.ndarray,
    X: np.ndarray,
    P: np.ndarray,
    D: np.ndarray,
    limits: np.ndarray,
    status: np.ndarray,
    event_t: np.ndarray,
    rec: dict[str, np.ndarray],
    tally: np.ndarray,
    queue: np.ndarray,
    delay: int,
    n_ctrl: int,
    sub: int,
    dt: float,
    stride: int,
    rngs: list[np.random.Generator],
    std: np.ndarray,
    options: SimOptions,
    batched: bool,
    info: list[ControllerInfo],
    info_t: list[float],
    trim: np.ndarray,
    total: int,
    shape_error: list[str],
) -> None:
    N, n = W.shape
    noise = np.zeros((0, 0, 12))
    for c in range(n_ctrl):
        if rngs and c % CHUNK == 0:
            noise = _noise_chunk(rngs, std, min(CHUNK, n_ctrl - c))
        t = c * sub * dt
        meas = X + noise[:, c % CHUNK] if rngs else X
        raw = controller.compute(t, meas if batched else meas[0])
        cmd = np.asarray(raw, dtype=float)
        if cmd.shape != ((N, n) if batched else (n,)):
            # A malformed command never reaches the rotors: every run still flying ends here.
            live = status == 0
            event_t[live] = t
            status[live] = kernel.STATUS_CONTROLLER
            shape_error.append(f"compute() returned shape {cmd.shape}, expected {(N, n) if batched else (n,)}")
            if c == 0:
                for j in range(N):
                    kernel.start_motors(
                        j, S[j], W[j], trim[j], trim[j], P[j], rec["w"], rec["f"], rec["cmd"], tally, np.empty(n)
                    )
            break
        cmd = cmd.reshape(N, n)
        step_info = controller.info()
        if step_info is not None:
            info.append(step_info)
            info_t.append(t)
        if not np.isfinite(cmd).all():
            # The rotors never see a non-finite command: that run ends here with its own status.
            bad = ~np.isfinite(cmd).all(axis=1) & (status == 0)
            event_t[bad] = t
            status[bad] = kernel.STATUS_CONTROLLER
            cmd = np.where(np.isfinite(cmd), cmd, 0.0)
        if c == 0:
            for j in range(N):
                kernel.start_motors(
                    j, S[j], W[j], trim[j], cmd[j], P[j], rec["w"], rec["f"], rec["cmd"], tally, np.empty(n)
                )
            queue[:, :delay] = trim[:, None, :]
        if delay:
            slot = c % delay
            applied = queue[:, slot].copy()
            queue[:, slot] = cmd
        else:
            applied = cmd
        steps = min(sub, total - c * sub)
        if options.method == "rk4":
            kernel.advance(
                S, W, applied, t, dt, steps, P, D, limits, status, event_t, X, rec["x"], rec["q"], rec["w"], rec["f"],
                rec["cmd"], tally, c * sub, stride,
            )  # fmt: skip
        else:
            advance_adaptive(
                S, W, applied, t, dt, steps, P, D, limits, status, event_t, X, rec, c * sub, stride, options.method,
                options.rtol, options.atol,
            )  # fmt: skip
        if status.all():
            break
