"""Identify a quadrotor from its flight logs: motor lag, thrust curve, inertia, yaw moment, hover command.

Method (after Eschmann, Albani and Loianno, "Data-Driven System Identification of Quadrotors Subject
to Motor Delays", 2024, with the accelerometer's scale in standard g, intervals and held-out data):

- Windows: airborne stretches (mean command above ``AIRBORNE_COMMAND`` for at least 2 s, 0.5 s
  trimmed at each end to drop take-off and landing, and not before lift-off, :func:`_airborne`), cut into
  1 s blocks; every fifth block is held
  out for validation; an axis's torque fit uses the blocks that excite it (rate std above 0.3 rad/s).
- Motor lag: a first-order lag ``T_m`` on the normalised command ``c`` (``c_f' = (c - c_f) / T_m``).
  A sensor logged a sample before or after its command looks like a little more or less lag: the fit is
  repeated with the commands ``LOG_OFFSET_SAMPLES`` either way, and the interval is the union of the
  intervals under each offset.
- Thrust: per motor ``F(c_f) = c0 + c1 c_f + c2 c_f^2`` [N], fitted with ``T_m`` to the total thrust
  ``m a_z`` (the body z specific force times the mass) by least squares; ``T_m`` is the minimiser of
  the residual over a log-spaced grid, refined by a parabola in ``log T_m``. A common curve for the four
  motors: the vertical specific force sees only their sum.
- Inertia: body torque ``r_i x F_i`` of the lagged thrusts against the angular acceleration (the
  gyro's derivative), ``tau = I w' + b`` per axis. Both sides pass the same zero-phase low-pass filter
  (15 Hz), so the lag between them is the model's alone. The slope is fitted by instrumental variables
  (two-stage least squares): the instruments are the modelled torque of the commands 40-120 ms earlier,
  which moves the vehicle now but holds neither the noise in the measured angular acceleration (that
  biases least squares of torque on acceleration low: errors in variables) nor an unmodelled torque now
  (that biases the other direction); both least-squares directions are said in the warnings. On the
  real flights the estimate moves with the shortest instrument lag (structure the model lacks, correlated
  over tens of ms), so the interval is the union of the intervals with it at 30, 40 and 60 ms.
- The lag's state where a stretch starts is unknown: the lag runs from 1 s before it (``LAG_LEAD_S``).
- Yaw: ``Izz w_z' = kappa sum s_i F_i + J_r sum s_i w_i'``: the yaw moment per unit thrust ``kappa`` [m]
  relative to ``Izz``, which is given (``izz``) or taken as ``izz_ratio`` x mean(Ixx, Iyy) (the paper's
  1.832), fitted beside the rotors' reaction to their speed-up (``J_r dw/dc``, the rotor speed taken
  proportional to the lagged command), by the same instrumental variables.
- Hover command: over level, steady samples (|a_z - g| < 0.5 m/s^2, rates below 0.5 rad/s), the command
  whose thrust on the curve is the motors' mean thrust there (not the mean command, which the curve's
  curvature biases low when the commands jitter); it varies by flight with the battery; its replicates are
  the same over the resampled flights' and blocks' samples, so the interval is centred on the point.
- 95 % intervals: a two-level bootstrap (``bootstrap`` replicates, seeded): the flights resampled with
  replacement, then each drawn flight's 1 s fit blocks, so that an interval carries the spread between
  flights (battery, airframe, the day's air) and not only the noise within one; ``T_m`` and the curve
  jointly; each axis's inertia (and ``kappa``) over the flights that excite it, with a replicate's curve at
  the point ``T_m`` (an axis only one flight excites resamples that flight's blocks, and says so). The
  replicates go into the vehicle file's ``uncertainty`` block.
- Inertia and arm: the slope is torque per angular acceleration, the torque from the base vehicle's rotor
  positions, so the inertia is relative to its arm (printed with it).
- Validation on the held-out blocks: NRMSE (RMSE over the signal's std) of the thrust and of each
  axis's angular acceleration, and a replay: the logged commands through the model from each
  held-out block's logged rates over 0.25 s, against the logged rates.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from quadctl.errors import ConfigError
from quadctl.identify.checks import MOTORS_ON_COMMAND, check_logs
from quadctl.identify.logs import G0, FlightLog
from quadctl.identify.result import CRAZYFLIE_GEOMETRY, Diagnostics, Estimate, Geometry, Identification, Window

# The records are result.py's, re-exported where they were first.
__all__ = [
    "Geometry",
    "Estimate",
    "Identification",
    "Diagnostics",
    "identify",
    "CRAZYFLIE_GEOMETRY",
    "lagged",
    "Window",
    "baseline_warnings",
]

AIRBORNE_COMMAND = MOTORS_ON_COMMAND
#: Fewest 1 s blocks a fit resamples for its intervals: with fewer, a bootstrap sees a handful of distinct
#: draws and its 95 % interval is confident about nothing (a 2.5 s window missed T_m by 11 % inside its own).
MIN_FIT_BLOCKS = 8
#: How far above g the vertical specific force must rise to say the vehicle has left the ground [m/s^2].
LIFTOFF_ACC = 0.5
BLOCK_S = 1.0
HOLDOUT_EVERY = 5
EXCITED_RATE_STD = 0.3  # rad/s
FILTER_HZ = 15.0
REPLAY_S = 0.25
_TAU_GRID = np.geomspace(0.005, 0.4, 64)


_PLOT_POINTS = 4000


def _thin(*arrays: np.ndarray) -> list[np.ndarray]:
    """Every k-th sample so that at most ``_PLOT_POINTS`` remain (the same k for all)."""
    k = max(1, len(arrays[0]) // _PLOT_POINTS)
    return [np.ascontiguousarray(a[::k]) for a in arrays]


def lagged(c: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """Commands (k, n) through a first-order lag ``tau`` [s] sampled at ``dt`` [s] (exact for a
    zero-order-held command), starting at rest at the first command."""
    from scipy.signal import lfilter, lfiltic

    a = math.exp(-dt / tau)
    out = np.empty_like(c, dtype=float)
    for i in range(c.shape[1]):
        zi = lfiltic([1 - a], [1, -a], y=[c[0, i]], x=[c[0, i]])
        out[:, i] = lfilter([1 - a], [1, -a], c[:, i], zi=zi)[0]
    return out


@dataclasses.dataclass
class _Segment:
    """One airborne stretch of one log, with its block index per sample."""

    log: FlightLog
    start: int
    end: int
    blocks: np.ndarray  # (k,) global block id per sample

    @property
    def t(self) -> np.ndarray:
        return self.log.t[self.start : self.end]

    @property
    def commands(self) -> np.ndarray:
        return self.log.commands[self.start : self.end]

    @property
    def gyro(self) -> np.ndarray:
        return self.log.gyro[self.start : self.end]

    @property
    def acc(self) -> np.ndarray:
        return self.log.specific_force[self.start : self.end]


def _airborne(log: FlightLog, trim: float = 0.5, min_len: float = 2.0) -> tuple[list[tuple[float, float]], list[str]]:
    """Airborne stretches [s] and what was cut from them, said in a line each.

    The motors are on where the mean command is above ``AIRBORNE_COMMAND`` (gaps under 0.3 s bridged), and
    0.5 s is trimmed at each end. The vehicle is airborne only from lift-off: on the ground its contact force
    holds the accelerometer at g while the motors spin, and the torques the commands make turn nothing (a
    streak in the torque plot). Lift-off is the first sample where the vertical specific force, low-passed at
    ``FILTER_HZ``, exceeds g by ``LIFTOFF_ACC`` (thrust above weight). A stretch that starts with the log is
    taken as already airborne (and trimmed, so that the lag's unknown initial state settles); one that never
    lifts off is dropped.
    """
    on = log.commands.mean(axis=1) > AIRBORNE_COMMAND
    d = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    spans: list[list[float]] = []
    for s, e in zip(starts, ends, strict=True):
        t0, t1 = float(log.t[s]), float(log.t[e - 1])
        if spans and t0 - spans[-1][1] < 0.3:
            spans[-1][1] = t1
        else:
            spans.append([t0, t1])
    lifted = _filter(log.specific_force[:, 2], log.rate_hz) > G0 + LIFTOFF_ACC
    out, notes = [], []
    for a, b in spans:
        inside = (log.t >= a) & (log.t <= b)
        up = np.flatnonzero(inside & lifted)
        if a <= float(log.t[0]):
            # Already airborne when the log starts: the lag's state there is unknown (the fit starts it at
            # rest at the first command), so the trim lets it settle.
            start = a + trim
        elif up.size == 0:
            notes.append(f"windows: {log.path} {a:.2f}-{b:.2f} s cut: the motors run but it never lifts off")
            continue
        else:
            start = max(a + trim, float(log.t[up[0]]))
            if start > a + trim:
                notes.append(
                    f"windows: {log.path} {a + trim:.2f}-{start:.2f} s cut: still on the ground (lift-off at "
                    f"{start:.2f} s, where the vertical specific force first exceeds g + {LIFTOFF_ACC:g} m/s^2)"
                )
        if b - trim - start >= min_len:
            out.append((start, b - trim))
    return out, notes


def _filter(x: np.ndarray, fs: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, FILTER_HZ, fs=fs, output="sos")
    return np.asarray(sosfiltfilt(sos, x, axis=0))


def _bootstrap_weights(flight: np.ndarray, n_rep: int, rng: np.random.Generator) -> np.ndarray:
    """(n_rep, nb) resampling counts of the blocks, in two levels: the flights with replacement, then the
    blocks of each flight drawn, with replacement. ``flight`` (nb,) numbers each block's flight, -1 for a
    block that takes no part. Drawing whole flights carries their spread (the battery, the airframe's state,
    the day's air) into the interval; blocks within one flight alone would not. With one flight there is only
    the inner level."""
    ids = np.unique(flight[flight >= 0])
    members = [np.flatnonzero(flight == f) for f in ids]
    W = np.zeros((n_rep, len(flight)))
    for r in range(n_rep):
        drawn = rng.integers(0, len(ids), len(ids)) if len(ids) > 1 else np.zeros(1, dtype=int)
        for f in drawn:
            np.add.at(W[r], rng.choice(members[f], len(members[f])), 1.0)
    return W


def _ci(values: np.ndarray, point: float) -> tuple[float, float]:
    # A replicate that drew no block exciting an axis has no slope there (0 / 0): it says nothing.
    finite = values[np.isfinite(values)]
    if finite.size < 0.9 * values.size:
        raise ConfigError(
            "LOG",
            f"too little excited data: {values.size - finite.size} of {values.size} bootstrap replicates "
            "have no estimate; add flight or widen the windows",
        )
    lo, hi = np.percentile(finite, [2.5, 97.5])
    return (float(min(lo, point)), float(max(hi, point)))


def _parabola_min(x: np.ndarray, y: np.ndarray) -> float:
    """The minimiser of samples ``y(x)``: the grid's best, refined by the parabola through it and its
    neighbours."""
    k = int(np.argmin(y))
    if k == 0 or k == len(x) - 1:
        return float(x[k])
    x0, x1, x2 = x[k - 1 : k + 2]
    y0, y1, y2 = y[k - 1 : k + 2]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    return float(-b / (2 * a)) if a > 0 else float(x1)


def _check_arguments(logs: Sequence[FlightLog], mass: float, geometry: Geometry, izz: float | None, seed: int) -> None:
    """The fit's arguments, before any work: each bad one a ConfigError naming its option."""
    if not (math.isfinite(mass) and 0 < mass <= 1000):
        raise ConfigError("--mass", "must be in (0, 1000] kg", mass)
    if izz is not None and not (math.isfinite(izz) and 0 < izz < 1.0):
        raise ConfigError("--izz", "must be in (0, 1) kg m^2", izz)
    if seed < 0:
        raise ConfigError("--seed", "must be >= 0", seed)
    if not logs:
        raise ConfigError("LOG", "give at least one flight log")
    n_mot = len(geometry.yaw_signs)
    for lg in logs:
        if lg.n_motors != n_mot:
            raise ConfigError(lg.path, f"logs {lg.n_motors} motors; the geometry has {n_mot}")


def _check_signs(
    logs: Sequence[FlightLog],
    geometry: Geometry,
    option: str | None,
    points: Sequence[float],
    replicates: Sequence[np.ndarray],
) -> None:
    """Refuse a fit whose torques and angular accelerations disagree in sign (a point estimate <= 0) or whose
    interval reaches zero: the geometry does not number its rotors (or sign their drag) as the logs number
    their motors, and the vehicle it would write is wrong by orders of magnitude."""
    for axis, point, boot in zip(("roll", "pitch", "yaw")[: len(points)], points, replicates, strict=True):
        finite = boot[np.isfinite(boot)]  # a replicate without excitation on an axis has no slope there
        lo = float(np.percentile(finite, 2.5)) if finite.size else math.inf
        if point > 0 and lo > 0:
            continue
        what = "of the wrong sign" if point <= 0 else f"whose 95 % interval reaches zero ({lo:.3g})"
        source = (
            "its rotor geometry"
            if option is not None
            else "the default Crazyflie 2.1 geometry (give --vehicle for another)"
        )
        raise ConfigError(
            option or ", ".join(lg.path for lg in logs),
            f"{source} turns the logged commands into {axis} torque {what} against the logged rates: likely a "
            "motor numbering fault; rotor i of the base vehicle must be motor i of the logs, with the logs' body "
            "frame (x forward, y left) and drag-moment signs; rotor positions",
            [list(p) for p in geometry.positions],
        )


def _window_span(lg: FlightLog, w: Window) -> tuple[float, float]:
    """The user's window on ``lg``, if it lies inside the log and is airborne."""
    t0, t1 = float(lg.t[0]), float(lg.t[-1])
    text = f"{w.log}:{w.start:g}:{w.end:g}"
    if w.start < t0 or w.end > t1:
        where = "outside" if w.end <= t0 or w.start >= t1 else "partly outside"
        raise ConfigError("--window", f"{text} lies {where} the log, which runs from {t0:.6g} to {t1:.6g} s")
    off = float(np.mean(lg.window(w.start, w.end).commands.mean(axis=1) <= AIRBORNE_COMMAND))
    if off > 0.1:
        raise ConfigError(
            "--window",
            f"{text}: the motors are off (mean command at most {AIRBORNE_COMMAND:g}) in {100 * off:.0f} % of it; "
            "a window must be airborne",
        )
    return w.start, w.end


def _segments(
    logs: Sequence[FlightLog], windows: Sequence[Window] | None
) -> tuple[list[_Segment], list[Window], int, list[str]]:
    """The stretches the fit uses (the airborne ones, or the user's windows, checked by
    :func:`_check_windows`) with their bootstrap blocks; the number of blocks; what the airborne selection
    cut."""
    segs: list[_Segment] = []
    used: list[Window] = []
    next_block = 0
    notes: list[str] = []
    for lg in logs:
        if windows is None:
            spans, cut = _airborne(lg)
            notes += cut
        else:
            spans = [(w.start, w.end) for w in windows if w.log == lg.path]
        for a, b in spans:
            i0, i1 = int(np.searchsorted(lg.t, a)), int(np.searchsorted(lg.t, b))
            if i1 - i0 < int(2 * lg.rate_hz):
                if windows is not None:
                    raise ConfigError("--window", f"{lg.path}:{a:g}:{b:g} is shorter than the 2 s a window needs")
                continue
            blk = next_block + ((lg.t[i0:i1] - lg.t[i0]) // BLOCK_S).astype(int)
            next_block = int(blk[-1]) + 1
            segs.append(_Segment(lg, i0, i1, blk))
            used.append(Window(lg.path, float(lg.t[i0]), float(lg.t[i1 - 1])))
    if not segs:
        raise ConfigError(
            ", ".join(lg.path for lg in logs),
            f"no airborne stretch of >= 2 s (mean motor command above {AIRBORNE_COMMAND:g}, after lift-off): "
            "nothing to identify",
        )
    return segs, used, next_block, notes


def _check_windows(logs: Sequence[FlightLog], windows: Sequence[Window] | None) -> None:
    """Each user window names a log given and lies inside it, airborne (before the logs' own checks, so that a
    window outside a log is named as such)."""
    by_path = {lg.path: lg for lg in logs}
    for w in windows or ():
        if w.log not in by_path:
            raise ConfigError("--window", f"{w.log} is not one of the logs given", w.log)
        _window_span(by_path[w.log], w)


@dataclasses.dataclass(frozen=True, eq=False)
class _Data:
    """The fit's data: the segments and, per sample of all of them, block id, the thrust target ``m a_z``
    [N], the filtered rates [rad/s] and their derivative [rad/s^2]; per segment its rate [Hz]; per block its
    flight (the log's index), which blocks are held out, and what the airborne selection cut."""

    segs: list[_Segment]
    used: list[Window]
    blk: np.ndarray
    fs: np.ndarray
    y: np.ndarray
    rates: np.ndarray
    wdot: np.ndarray
    flight: np.ndarray
    held: np.ndarray
    cut: list[str]

    @property
    def n_blocks(self) -> int:
        return len(self.flight)

    @property
    def fit_weights(self) -> np.ndarray:
        return (~self.held).astype(float)


def _data(logs: Sequence[FlightLog], windows: Sequence[Window] | None, mass: float, hold_out: bool) -> _Data:
    """The airborne (or given) stretches, their signals and blocks; every ``HOLDOUT_EVERY``-th block held out
    when ``hold_out``."""
    segs, used, n_blocks, cut = _segments(logs, windows)
    flight = np.empty(n_blocks, dtype=int)
    index = {id(lg): i for i, lg in enumerate(logs)}
    for s in segs:
        flight[np.unique(s.blocks)] = index[id(s.log)]
    held = np.arange(n_blocks) % HOLDOUT_EVERY == HOLDOUT_EVERY - 1
    if held.all() or not held.any() or not hold_out:
        held = np.zeros(n_blocks, dtype=bool)
    blk, fs, y, rates, wdot = _signals(segs, mass)
    return _Data(segs, used, blk, fs, y, rates, wdot, flight, held, cut)


@dataclasses.dataclass(frozen=True, eq=False)
class _LagFit:
    """The motor lag and the common thrust curve, at the point and per bootstrap replicate."""

    tau: float
    theta: np.ndarray  # (3,)
    boot_tau: np.ndarray  # (R,)
    boot_theta: np.ndarray  # (R, 3)
    sse: np.ndarray  # (g,) the point fit's squared error over the grid


def _fit_lag(d: _Data, W: np.ndarray) -> _LagFit:
    """``T_m`` and ``[c0, c1, c2]`` for the fit blocks and for each replicate's weights ``W`` (R, nb): the
    normal equations per block and per grid ``T_m``, summed with each set of weights."""
    nb = d.n_blocks
    XtX = np.zeros((len(_TAU_GRID), nb, 3, 3))
    Xty = np.zeros((len(_TAU_GRID), nb, 3))
    yty = np.bincount(d.blk, weights=d.y * d.y, minlength=nb)
    for g, tau in enumerate(_TAU_GRID):
        X = _thrust_basis(d.segs, d.fs, float(tau))
        XtX[g], Xty[g] = _block_normal_equations(X, d.y, d.blk, nb)

    def grid_sse(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A = np.einsum("b,gbjk->gjk", w, XtX)
        r = np.einsum("b,gbj->gj", w, Xty)
        th = np.linalg.solve(A, r[..., None])[..., 0]
        return w @ yty - 2 * np.einsum("gj,gj->g", th, r) + np.einsum("gj,gjk,gk->g", th, A, th), A, r

    def fit(w: np.ndarray) -> tuple[float, np.ndarray]:
        sse, A, r = grid_sse(w)
        tau = math.exp(_parabola_min(np.log(_TAU_GRID), sse))
        # The curve at the refined T_m: the normal equations interpolated between the grid's neighbours.
        x = np.interp(math.log(tau), np.log(_TAU_GRID), np.arange(len(_TAU_GRID)))
        g0 = min(int(x), len(_TAU_GRID) - 2)
        f = x - g0
        return tau, np.linalg.solve((1 - f) * A[g0] + f * A[g0 + 1], (1 - f) * r[g0] + f * r[g0 + 1])

    tau, theta = fit(d.fit_weights)
    boot = [fit(w) for w in W]
    return _LagFit(tau, theta, np.array([b[0] for b in boot]), np.array([b[1] for b in boot]),
                   grid_sse(d.fit_weights)[0])  # fmt: skip


#: How far a sensor sample may be logged from the command it answers [samples]: the firmware logs them in
#: its own order, which the data cannot tell apart from a little more motor lag.
LOG_OFFSET_SAMPLES = 1


def _offset_bounds(d: _Data, tau: float) -> tuple[float, float]:
    """``T_m`` fitted with every sensor sample paired with the command ``LOG_OFFSET_SAMPLES`` before and after
    its own (on a local grid around ``tau``, refined by a parabola): the lag a logging offset would give."""
    grid = np.geomspace(0.9 * tau, 1.1 * tau, 3)  # a one-sample offset moves it by a few per cent
    rows = ~d.held[d.blk]
    out = []
    for shift in (-LOG_OFFSET_SAMPLES, LOG_OFFSET_SAMPLES):
        sse = []
        for t in grid:
            X = _thrust_basis(d.segs, d.fs, float(t), shift)[rows]
            theta = np.linalg.lstsq(X, d.y[rows], rcond=None)[0]
            sse.append(float(np.sum((X @ theta - d.y[rows]) ** 2)))
        out.append(math.exp(_parabola_min(np.log(grid), np.array(sse))))
    return min(out), max(out)


def _check_enough(d: _Data, where: str) -> None:
    """Refuse data too short to bound the estimates (fewer than ``MIN_FIT_BLOCKS`` fit blocks), under ``where``
    (the logs, or ``--window`` when the stretches were given)."""
    fit = int((~d.held).sum())
    if fit < MIN_FIT_BLOCKS:
        seconds = float(np.sum(~d.held[d.blk]) / np.mean(d.fs))
        raise ConfigError(
            where,
            f"{seconds:.3g} s of airborne flight to fit ({fit} blocks of {BLOCK_S:g} s): too little to bound the "
            f"estimates (a 95 % interval resamples at least {MIN_FIT_BLOCKS} blocks); give longer windows or more logs",
        )


def _excited(d: _Data) -> np.ndarray:
    """(3, nb): the blocks whose rate about each axis varies by more than ``EXCITED_RATE_STD``."""
    nb = d.n_blocks
    cnt = np.maximum(np.bincount(d.blk, minlength=nb), 1)
    out = np.zeros((3, nb), dtype=bool)
    for ax in range(3):
        s1 = np.bincount(d.blk, weights=d.rates[:, ax], minlength=nb) / cnt
        s2 = np.bincount(d.blk, weights=d.rates[:, ax] ** 2, minlength=nb) / cnt
        out[ax] = np.sqrt(np.maximum(s2 - s1**2, 0.0)) > EXCITED_RATE_STD
    return out


#: The instruments of the inertia's fit: the modelled torque (the commands through the lag, unfiltered) this long
#: before each sample [s]. Past commands move the vehicle now, but the noise in the measured angular acceleration
#: and an unmodelled torque now are not in them once the lag exceeds the fit filter's reach (about 40 ms at
#: ``FILTER_HZ``) and the disturbance's correlation time.
IV_LAGS_S = tuple(0.04 + 0.01 * k for k in range(9))
#: The shortest instrument lag the fit is also made with [s]: on the real flights the estimate moves with it
#: (structure the model lacks, correlated over tens of ms), so the interval is the union over these.
IV_FIRST_LAG_ALTERNATIVES_S = (0.03, 0.06)


@dataclasses.dataclass(frozen=True, eq=False)
class _AxisFit:
    """``torque = I w' + b`` about one axis: the point ``I`` and ``b`` (instrumental variables), the replicates
    of ``I``, the least-squares slopes of both regression directions, the fit's R^2, the flights that excite the
    axis, and ``I`` with the other shortest instrument lags."""

    inertia: float
    intercept: float
    boot: np.ndarray
    least_squares: float
    other: float
    r2: float
    flights: tuple[int, ...]
    alternatives: tuple[float, ...]
    #: Yaw: the slope on ``sum_i s_i c_f,i'`` (:func:`_reaction`), point and replicates; None about roll and pitch.
    reaction: float | None = None
    reaction_boot: np.ndarray | None = None

    @property
    def bounds(self) -> tuple[float, float]:
        return min(self.alternatives), max(self.alternatives)


def _instrument_sources(d: _Data, lag: _LagFit, maps: np.ndarray, reaction: bool = False
                        ) -> list[tuple[list[np.ndarray], int, float]]:  # fmt: skip
    """Per segment, the unfiltered signals the instruments lag (with the log before the segment): the modelled
    torque about the axis whose torque per rotor thrust is ``maps`` (n,), and with ``reaction`` the rotors'
    reaction (:func:`_reaction`, ``maps`` being then the yaw signs); with the lead [samples] and the rate [Hz]."""
    out = []
    for s, f in zip(d.segs, d.fs, strict=True):
        cf = _lag_from_before(s, f, lag.tau)[1]
        raws = [lag.theta[0] * maps.sum() + lag.theta[1] * (cf @ maps) + lag.theta[2] * ((cf * cf) @ maps)]
        if reaction:
            raws.append(np.gradient(cf, 1.0 / f, axis=0) @ maps)
        out.append((raws, len(cf) - (s.end - s.start), float(f)))
    return out


def _instruments(sources: list[tuple[list[np.ndarray], int, float]], first_lag: float
                 ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(k, 1 + len(IV_LAGS_S) x signals) instruments: a constant and each of :func:`_instrument_sources`'
    signals at each lag (shifted to start at ``first_lag`` [s]); (k,) whether all of a row's lie in the log."""
    Z, ok = [], []
    lags = [first_lag + L - IV_LAGS_S[0] for L in IV_LAGS_S]
    for raws, lead, f in sources:
        k = len(raws[0]) - lead
        cols = [np.ones(k)]
        valid = np.ones(k, dtype=bool)
        for raw in raws:
            for L in lags:
                idx = np.arange(k) + lead - round(L * f)
                valid &= idx >= 0
                cols.append(raw[np.maximum(idx, 0)])
        Z.append(np.column_stack(cols))
        ok.append(valid)
    return np.concatenate(Z), np.concatenate(ok)


def _reaction(d: _Data, tau: float, signs: np.ndarray) -> np.ndarray:
    """(k,) ``sum_i s_i c_f,i'`` [1/s], filtered like the targets: the rotors' speed-up, whose reaction
    ``J_r w_i'`` turns the body about z beside the drag moment (the rotor speed taken proportional to the
    lagged command)."""
    return np.concatenate([_filter(np.gradient(cf, 1.0 / f, axis=0) @ signs, f)
                           for cf, f in zip(_lagged_commands(d, tau), d.fs, strict=True)])  # fmt: skip


def _block_products(U: np.ndarray, V: np.ndarray, blk: np.ndarray, nb: int) -> np.ndarray:
    """(nb, p, q): per block, ``U' V`` of the rows ``U`` (k, p), ``V`` (k, q) in each block ``blk`` (k,),
    non-decreasing, as the blocks are numbered along the samples."""
    out = np.zeros((nb, U.shape[1], V.shape[1]))
    edges = np.flatnonzero(np.diff(blk)) + 1
    for a, b in zip(np.concatenate([[0], edges]), np.concatenate([edges, [len(blk)]]), strict=True):
        out[blk[a]] = U[a:b].T @ V[a:b]
    return out


def _iv_slopes(Zb: np.ndarray, Cb: np.ndarray, Eb: np.ndarray, W: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """(R, q) two-stage least squares ``[b, I, ...]`` of ``torque = b + I w' + ...`` (the regressors ``X`` (k, q)
    of :func:`_fit_axis`) for each set of block weights ``W`` (R, nb) and thrust curve ``thetas`` (R, 3), from
    the per-block ``Z'Z``, ``Z'X`` and ``Z'basis``."""
    A = np.einsum("rb,bij->rij", W, Zb)
    C = np.einsum("rb,bij->rij", W, Cb)
    e = np.einsum("rb,bij,rj->ri", W, Eb, thetas)
    AiC = np.linalg.solve(A, C)
    Aie = np.linalg.solve(A, e[..., None])[..., 0]
    M = np.einsum("rij,rik->rjk", C, AiC)
    return np.linalg.solve(M, np.einsum("rij,ri->rj", C, Aie)[..., None])[..., 0]


def _fit_axis(ax: int, d: _Data, tb: np.ndarray, lag: _LagFit, excited: np.ndarray, rng: np.random.Generator,
              n_rep: int, maps: np.ndarray) -> _AxisFit:  # fmt: skip
    """The slope about axis ``ax`` on its excited fit blocks by instrumental variables (``IV_LAGS_S``), and its
    replicates: the flights that excite the axis (>= 3 excited blocks each) and their blocks resampled
    (:func:`_bootstrap_weights`), each replicate with the thrust curve of a replicate of the lag fit.

    Least squares of the torque on the angular acceleration is biased low by the noise in the latter (errors in
    variables), the other direction high by an unmodelled torque; the instruments, the modelled torque of past
    commands, correlate with the motion and with neither."""
    nb, blk, wd, bas = d.n_blocks, d.blk, d.wdot[:, ax], tb[:, ax, :]
    use = excited[ax] & ~d.held
    counts = np.bincount(d.flight[use], minlength=int(d.flight.max()) + 1)
    flights = tuple(int(f) for f in np.flatnonzero(counts >= 3))
    W = _bootstrap_weights(np.where(use & np.isin(d.flight, flights), d.flight, -1), n_rep, rng)
    reaction = ax == 2
    X = np.column_stack([np.ones_like(wd), wd] + ([_reaction(d, lag.tau, maps[2])] if reaction else []))
    point = use.astype(float)[None, :]

    sources = _instrument_sources(d, lag, maps[ax], reaction)

    def sums(first_lag: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Z, ok = _instruments(sources, first_lag)
        Z = Z * (ok & use[blk])[:, None]  # a row outside contributes nothing
        return _block_products(Z, Z, blk, nb), _block_products(Z, X, blk, nb), _block_products(Z, bas, blk, nb)

    Zb, Cb, Eb = sums(IV_LAGS_S[0])
    beta = _iv_slopes(Zb, Cb, Eb, point, lag.theta[None, :])[0]
    boot_beta = _iv_slopes(Zb, Cb, Eb, W, lag.boot_theta) if len(W) else np.zeros((0, X.shape[1]))
    boot = boot_beta[:, 1]
    alts = [float(_iv_slopes(*sums(L), point, lag.theta[None, :])[0, 1]) for L in IV_FIRST_LAG_ALTERNATIVES_S]
    sel = use[blk]
    tq = bas[sel] @ lag.theta
    ls, other = _both_directions(tq, X[sel])
    return _AxisFit(float(beta[1]), float(beta[0]), boot, ls, other, float(np.corrcoef(tq, wd[sel])[0, 1] ** 2),
                    flights, (float(beta[1]), *alts), float(beta[2]) if reaction else None,
                    boot_beta[:, 2] if reaction else None)  # fmt: skip


def _both_directions(tq: np.ndarray, X: np.ndarray) -> tuple[float, float]:
    """The slope of ``tq`` (k,) on ``X[:, 1]`` by least squares both ways, the other columns of ``X`` (k, q)
    (the constant, a reaction) as regressors beside it: ``tq`` on ``X``, and ``X[:, 1]`` on ``tq`` and the
    rest (its reciprocal)."""
    ls = np.linalg.lstsq(X, tq, rcond=None)[0][1]
    rest = np.column_stack([X[:, :1], tq, X[:, 2:]])
    return float(ls), float(1.0 / np.linalg.lstsq(rest, X[:, 1], rcond=None)[0][1])


def _hover(d: _Data, lag: _LagFit, W_of: Callable[[np.ndarray], np.ndarray], paths: str) -> tuple[float, np.ndarray]:
    """The hover command over level, steady samples, and its replicates, the same over the samples of resampled
    flights and blocks (the battery moves it from flight to flight).

    The command whose thrust on the curve is the mean thrust of the motors there (their commands through the
    lag): the mean command itself is low by the curve's curvature times the commands' spread, which a hover
    that jitters (the commands swinging to their limits) makes large."""
    acc_z = np.concatenate([s.acc[:, 2] for s in d.segs])
    c0, c1, c2 = lag.theta
    thrust = np.concatenate([(c0 + c1 * cf + c2 * cf * cf).mean(axis=1) for cf in _lagged_commands(d, lag.tau)])
    level = (np.abs(acc_z - G0) < 0.5) & (np.linalg.norm(d.rates, axis=1) < 0.5)
    if level.sum() < 100:
        raise ConfigError(paths, "no level, steady hover to measure the hover command")
    blocks = d.blk[level]
    n = np.bincount(blocks, minlength=d.n_blocks).astype(float)
    total = np.bincount(blocks, weights=thrust[level], minlength=d.n_blocks)
    W = W_of(np.where(n > 0, d.flight, -1))

    def command(f: np.ndarray) -> np.ndarray:
        # The root of c2 c^2 + c1 c + c0 = f on the curve's rising branch.
        return (-c1 + np.sqrt(np.maximum(c1 * c1 - 4 * c2 * (c0 - f), 0.0))) / (2 * c2)

    return float(command(np.array(total.sum() / n.sum()))), command((W @ total) / (W @ n))


def _lagged_commands(d: _Data, tau: float) -> list[np.ndarray]:
    """Per segment (k, n), the commands through the lag ``tau`` [s] (:func:`_lag_from_before`)."""
    return [_lag_from_before(s, f, tau)[0] for s, f in zip(d.segs, d.fs, strict=True)]


def _lag_from_before(s: _Segment, fs: float, tau: float, shift: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The segment's commands (k, n) through the lag ``tau`` [s], run from ``LAG_LEAD_S`` before the segment (or
    the log's start) so that its state has settled where the segment starts; with the lead (lead + k, n) too.
    ``shift``: each sample paired with the command ``shift`` samples before its own."""
    lead = min(s.start, int(LAG_LEAD_S * fs))
    cf = lagged(_shifted(s.log.commands[s.start - lead : s.end], shift), tau, 1.0 / fs)
    return cf[lead:], cf


def identify(
    logs: Sequence[FlightLog],
    mass: float,
    geometry: Geometry = CRAZYFLIE_GEOMETRY,
    *,
    izz: float | None = None,
    izz_ratio: float = 1.832,
    windows: Sequence[Window] | None = None,
    bootstrap: int = 200,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    geometry_option: str | None = None,
    validate: Sequence[FlightLog] = (),
) -> Identification:
    """Identify the vehicle flown in ``logs`` (see the module docstring).

    Parameters
    ----------
    logs : sequence of FlightLog
    mass : float
        [kg].
    geometry : Geometry
        Rotor positions and yaw signs in the logs' body frame.
    izz : float, optional
        [kg m^2]; else ``izz_ratio`` x mean(Ixx, Iyy).
    windows : sequence of Window, optional
        Stretches to use instead of the automatic airborne selection.
    bootstrap : int
        Replicates of the two-level bootstrap (flights, then their blocks).
    seed : int
        Seeds the bootstrap.
    progress : callable, optional
        Called with a stage name as each stage starts.
    geometry_option : str, optional
        Where ``geometry`` came from (the CLI's ``--vehicle``), named when it does not fit the logs; None:
        the default Crazyflie geometry.
    validate : sequence of FlightLog
        Flights to validate on instead of held-out blocks (the fit then uses every block of ``logs``);
        named in ``validation["logs"]``.

    Raises
    ------
    ConfigError
        Bad arguments, or logs without enough airborne, excited data (naming what is missing).
    """
    say = progress or (lambda _s: None)
    _check_arguments(logs, mass, geometry, izz, seed)
    _check_windows(logs, windows)
    check_logs(logs, None if windows is None else [(w.log, w.start, w.end) for w in windows])
    check_logs(validate, against=logs)  # a validation flight is checked, and is none of the fitted ones
    paths = ", ".join(lg.path for lg in logs)
    say("windows")
    d = _data(logs, windows, mass, hold_out=not validate)
    _check_enough(d, paths if windows is None else "--window")
    rng = np.random.default_rng(seed)

    def resample(unit: np.ndarray) -> np.ndarray:
        return _bootstrap_weights(unit, bootstrap, rng)

    say("motor lag and thrust curve")
    lag = _fit_lag(d, resample(np.where(d.held, -1, d.flight)))
    warnings: list[str] = list(d.cut)
    if lag.tau <= _TAU_GRID[0] * 1.01 or lag.tau >= _TAU_GRID[-1] * 0.99:
        warnings.append(f"motor time constant at the edge of the searched range ({lag.tau:.3g} s): not identified")
    offset = _offset_bounds(d, lag.tau)
    warnings.append(
        f"motor time constant: a sensor logged {LOG_OFFSET_SAMPLES} sample before or after its command would give "
        f"{offset[0]:.4g} / {offset[1]:.4g} s; the data cannot tell the offset from lag, so the interval is the "
        "union of the intervals under each offset"
    )
    say("inertia and yaw moment")
    B = _basis(d.segs, d.fs, lag.tau)
    tb = _torque_basis(B, geometry)
    excited = _excited(d)
    maps = geometry.torque_maps()
    axes = [_axis_or_refuse(ax, d, tb, lag, excited, rng, bootstrap, paths, maps) for ax in range(2)]
    yaw = _fit_axis(2, d, tb, lag, excited, rng, bootstrap, maps) if (excited[2] & ~d.held).sum() >= 3 else None
    fitted = [*axes, yaw] if yaw is not None else axes
    _check_signs(logs, geometry, geometry_option, [a.inertia for a in fitted], [a.boot for a in fitted])
    ixx, iyy = axes[0].inertia, axes[1].inertia
    if izz is None:
        izz_v, izz_boot = izz_ratio * 0.5 * (ixx + iyy), izz_ratio * 0.5 * (axes[0].boot + axes[1].boot)
        izz_bounds = (izz_ratio * 0.5 * (axes[0].bounds[0] + axes[1].bounds[0]),
                      izz_ratio * 0.5 * (axes[0].bounds[1] + axes[1].bounds[1]))  # fmt: skip
        izz_source = f"{izz_ratio:g} x mean(Ixx, Iyy) (the ratio the published identification takes)"
    else:
        izz_v, izz_boot = izz, np.full(bootstrap, izz)
        izz_bounds = (izz, izz)
        izz_source = "given"
    kappa = reaction = None
    if yaw is not None:
        kappa = _widened(Estimate(izz_v / yaw.inertia, _ci(izz_boot / yaw.boot, izz_v / yaw.inertia)),
                         (izz_v / yaw.bounds[1], izz_v / yaw.bounds[0]))  # fmt: skip
        reaction = _rotor_reaction(yaw, izz_v, izz_boot)
    warnings += _axis_notes(fitted, kappa, izz_v, [lg.path for lg in logs], geometry)
    say("per-motor thrust")
    per_motor = [np.einsum("kjn,j->kn", b, lag.theta) for b in B]
    W_fit = resample(np.where(d.held, -1, d.flight))
    scale_point, scale_boot = _motor_scales(per_motor, d.y, d.wdot, d.blk, d.fit_weights, W_fit, geometry,
                                            (ixx, iyy), excited)  # fmt: skip
    say("hover command")
    hov, hov_boot = _hover(d, lag, resample, paths)
    say("validation")
    # Without a yaw fit the yaw figures are not finite, and the validation reports none for yaw.
    reaction_slope = yaw.reaction if yaw is not None and yaw.reaction is not None else 0.0
    model = (lag.theta, (ixx, iyy, yaw.inertia if yaw else math.nan),
             np.array([a.intercept for a in axes] + [yaw.intercept if yaw else 0.0]),
             float(np.mean(d.y[~d.held[d.blk]])), reaction_slope)  # fmt: skip
    if validate:
        validation, replay = _validate_on(validate, mass, lag.tau, geometry, model)
    else:
        validation, replay = _validate(d.held, d, tb, _reaction(d, lag.tau, maps[2]), model, B)
    warnings += baseline_warnings(validation)

    def est(point: float, boot: np.ndarray) -> Estimate:
        return Estimate(float(point), _ci(boot, float(point)))

    return Identification(
        mass=mass,
        motor_time_constant=_widened(est(lag.tau, lag.boot_tau), offset),
        thrust_curve=tuple(est(lag.theta[j], lag.boot_theta[:, j]) for j in range(3)),  # type: ignore[arg-type]
        inertia=(
            _widened(est(ixx, axes[0].boot), axes[0].bounds),
            _widened(est(iyy, axes[1].boot), axes[1].bounds),
            _widened(est(izz_v, izz_boot), izz_bounds),
        ),
        izz_source=izz_source,
        yaw_moment_per_thrust=kappa,
        hover_command=est(hov, hov_boot),
        validation=validation,
        windows=tuple(d.used),
        warnings=tuple(warnings),
        geometry=geometry,
        logs=tuple(lg.path for lg in logs),
        motor_scale=tuple(est(v, scale_boot[:, i]) for i, v in enumerate(scale_point)),
        rotor_reaction=reaction,
        diagnostics=_diagnostics(d, lag, B, tb, excited, replay),
        replicates={
            "motor_time_constant": lag.boot_tau,
            "inertia_xx": axes[0].boot,
            "inertia_yy": axes[1].boot,
            "inertia_zz": izz_boot,
            **({"yaw_moment_per_thrust": izz_boot / yaw.boot} if yaw else {}),
            "hover_command": hov_boot,
        },
    )


def _rotor_reaction(yaw: _AxisFit, izz: float, izz_boot: np.ndarray) -> Estimate:
    """``J_r dw/dc`` [N m s]: the body's yaw torque per unit rate of the lagged command, from the yaw fit's
    slope on the rotors' speed-up. That slope is per unit yaw moment per thrust (the regressand is
    ``sum_i s_i F_i``), hence the factor ``kappa = Izz / I``; it is negative where the reaction turns the body
    the way the drag moment does, since it then explains motion the thrusts' torque need not."""
    assert yaw.reaction is not None and yaw.reaction_boot is not None
    point = -yaw.reaction * izz / yaw.inertia
    return Estimate(point, _ci(-yaw.reaction_boot * izz_boot / yaw.boot, point))


def _widened(e: Estimate, bounds: tuple[float, float]) -> Estimate:
    """The union of the intervals under each logging offset: ``e``'s interval, and the same interval moved to
    the lag each offset gives (the spread of the data is the same under each)."""
    lo, hi = e.ci95
    return Estimate(e.value, (min(lo, lo + bounds[0] - e.value), max(hi, hi + bounds[1] - e.value)))


_AXES = ("roll", "pitch", "yaw")


def _axis_or_refuse(ax: int, d: _Data, tb: np.ndarray, lag: _LagFit, excited: np.ndarray,
                    rng: np.random.Generator, n_rep: int, paths: str, maps: np.ndarray) -> _AxisFit:  # fmt: skip
    if (excited[ax] & ~d.held).sum() < 3:
        raise ConfigError(
            paths,
            f"fewer than 3 s of airborne flight excite {_AXES[ax]} (rate std above {EXCITED_RATE_STD} rad/s):"
            f" {_AXES[ax]} cannot be identified; add a log that excites it",
        )
    return _fit_axis(ax, d, tb, lag, excited, rng, n_rep, maps)


def _axis_notes(
    axes: list[_AxisFit], kappa: Estimate | None, izz: float, paths: list[str], geometry: Geometry
) -> list[str]:
    """What each axis's fit says of itself: the other regression direction, a flight-to-flight spread the
    interval cannot carry when one flight alone excites the axis, and a yaw the flights do not excite."""
    arm = [max(abs(p[1]) for p in geometry.positions), max(abs(p[0]) for p in geometry.positions)]
    out = []
    for ax, a in enumerate(axes):
        if ax < 2:
            out.append(
                f"{'I' + 'xy'[ax] * 2}: {a.inertia:.4g} kg m^2 by instrumental variables (for rotors "
                f"{arm[ax]:.4g} m from the {'xy'[ax]} axis, the base vehicle's); least squares of the torque on the "
                f"angular acceleration gives {a.least_squares:.4g} and the other direction {a.other:.4g} "
                f"(R^2 = {a.r2:.2f}, biased by noise in the rates and in the torques respectively); "
                f"{_alternatives(a)}"
            )
        elif kappa is not None:
            out.append(
                f"yaw moment per thrust: {kappa.value:.4g} m by instrumental variables, beside the rotors' reaction "
                "to their speed-up; least squares gives "
                f"{izz / a.least_squares:.4g} m and the other direction {izz / a.other:.4g} m (R^2 = {a.r2:.2f}); "
                f"{_alternatives(a, izz)}"
            )
        if len(a.flights) == 1:
            out.append(
                f"{_AXES[ax]}: only {paths[a.flights[0]]} excites it; its interval resamples that flight's blocks "
                "and carries no flight-to-flight spread"
            )
    if kappa is None:
        out.append(
            f"yaw: fewer than 3 s of these flights excite it (rate std above {EXCITED_RATE_STD} rad/s): the yaw "
            "moment per thrust is not identified from them; add a log that excites yaw"
        )
    return out


def _alternatives(a: _AxisFit, izz: float | None = None) -> str:
    """The fit with the other shortest instrument lags, said (as ``izz / I`` for yaw)."""
    vals = [v if izz is None else izz / v for v in a.alternatives[1:]]
    lags = " / ".join(f"{1e3 * L:g}" for L in IV_FIRST_LAG_ALTERNATIVES_S)
    return (
        f"instruments from {lags} ms back instead of {1e3 * IV_LAGS_S[0]:g} give "
        + " / ".join(f"{v:.4g}" for v in vals)
        + ", and the interval is the union of the intervals under each"
    )


def _diagnostics(d: _Data, lag: _LagFit, B: list[np.ndarray], tb: np.ndarray, excited: np.ndarray,
                 replay: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Diagnostics:  # fmt: skip
    fit_rows = ~d.held[d.blk]
    thrust_all = np.concatenate([b.sum(axis=2) for b in B]) @ lag.theta
    torque, accel = [], []
    for ax in range(3):
        sel = fit_rows & excited[ax][d.blk]
        tq, dd = _thin(tb[sel, ax, :] @ lag.theta, d.wdot[sel, ax])
        torque.append(tq)
        accel.append(dd)
    meas, fitted = _thin(d.y[fit_rows], thrust_all[fit_rows])
    return Diagnostics(
        lag_grid=_TAU_GRID.copy(),
        lag_sse=lag.sse,
        thrust_measured=meas,
        thrust_fitted=fitted,
        torque=(torque[0], torque[1], torque[2]),
        angular_acceleration=(accel[0], accel[1], accel[2]),
        replay_t=replay[0],
        replay_logged=replay[1],
        replay_model=replay[2],
    )


def _block_normal_equations(X: np.ndarray, y: np.ndarray, blk: np.ndarray, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """Per block, ``X' X`` (nb, p, p) and ``X' y`` (nb, p) of the rows ``X`` (k, p), ``y`` (k,) in each block
    ``blk`` (k,): a weighted least-squares fit over blocks is then two weighted sums (the bootstrap's)."""
    p = X.shape[1]
    XtX = np.zeros((nb, p, p))
    Xty = np.zeros((nb, p))
    for a in range(p):
        Xty[:, a] = np.bincount(blk, weights=X[:, a] * y, minlength=nb)
        for b in range(a, p):
            XtX[:, a, b] = XtX[:, b, a] = np.bincount(blk, weights=X[:, a] * X[:, b], minlength=nb)
    return XtX, Xty


def _motor_scales(
    per_motor: list[np.ndarray],
    y: np.ndarray,
    wdot: np.ndarray,
    blk: np.ndarray,
    w_fit: np.ndarray,
    W: np.ndarray,
    geometry: Geometry,
    inertia: tuple[float, float],
    excited: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Each motor's thrust scale ``s_i`` in ``F_i(c) = s_i F(c)``, with its bootstrap replicates.

    The vertical force sees only the sum of the motors; their differences show in the roll and pitch
    torques. One least-squares problem over the fit data: ``m a_z = sum_i s_i F(c_i)``,
    ``Ixx p' = sum_i y_i s_i F(c_i) + b_x`` and ``Iyy q' = -sum_i x_i s_i F(c_i) + b_y`` (the latter
    two on the samples that excite their axis), each equation scaled by its target's spread. The
    constant torques ``b`` take up a centre of mass off the rotors' centre, which in steady hover is
    indistinguishable from unequal motors: the thrust-varying flight is what separates them. Yaw is
    left out (its torque is relative to the drag ratio being estimated). The replicates use the block
    weights ``W`` on the point common curve: the scales are relative to it.

    Returns
    -------
    (ndarray (n,), ndarray (R, n))
    """
    Fm = np.concatenate(per_motor)  # (k, n): each motor's thrust on the common curve [N]
    n = Fm.shape[1]
    pos = np.asarray(geometry.positions, dtype=float)
    k = len(y)
    sets: list[tuple[np.ndarray, np.ndarray, np.ndarray, int | None]] = [(np.ones(k, dtype=bool), Fm, y, None)]
    for axis, arm, inertia_ax in ((0, pos[:, 1], inertia[0]), (1, -pos[:, 0], inertia[1])):
        sel = excited[axis][blk]
        sets.append((sel, Fm * arm, inertia_ax * wdot[:, axis], axis))
    nb = len(w_fit)
    p = n + 2
    XtX = np.zeros((nb, p, p))
    Xty = np.zeros((nb, p))
    for sel, X, target, ax in sets:
        scale = 1.0 / max(float(np.std(target[sel])), 1e-300)
        Xf = np.zeros((k, p))
        Xf[:, :n] = X * scale
        if ax is not None:
            Xf[:, n + ax] = scale
        Xf[~sel] = 0.0
        A, r = _block_normal_equations(Xf, np.where(sel, target * scale, 0.0), blk, nb)
        XtX += A
        Xty += r

    def solve(w: np.ndarray) -> np.ndarray:
        A = np.einsum("b,bjk->jk", w, XtX)
        r = np.einsum("b,bj->j", w, Xty)
        with np.errstate(invalid="ignore", divide="ignore"):
            try:
                return np.linalg.solve(A, r)[:n]
            except np.linalg.LinAlgError:
                return np.full(n, np.nan)

    return solve(w_fit), np.array([solve(w) for w in W])


def _nrmse(pred: np.ndarray, meas: np.ndarray) -> float | None:
    """RMSE over the measurement's spread; None where there is none (no data, no spread, no prediction)."""
    sd = float(np.std(meas)) if meas.size else 0.0
    e = float(np.sqrt(np.mean((pred - meas) ** 2))) if meas.size else math.nan
    return None if sd == 0 or not math.isfinite(e) else e / sd


#: What the validation replays: the thrust curve, (Ixx, Iyy, Izz / kappa), the torque intercepts, the mean
#: thrust over the fitted data (the baseline's prediction), and the yaw fit's slope on the rotors' reaction.
Model = tuple[np.ndarray, tuple[float, float, float], np.ndarray, float, float]


def _signals(segs: list[_Segment], mass: float) -> tuple[np.ndarray, ...]:
    """Per sample of all segments: block id, each segment's rate [Hz], the thrust target ``m a_z`` [N], the
    filtered rates [rad/s] and their derivative [rad/s^2]."""
    blk = np.concatenate([s.blocks for s in segs])
    fs = np.array([s.log.rate_hz for s in segs])
    y = np.concatenate([_filter(mass * s.acc[:, 2], f) for s, f in zip(segs, fs, strict=True)])
    gyro_f = [_filter(s.gyro, f) for s, f in zip(segs, fs, strict=True)]
    wdot = np.concatenate([np.gradient(g, s.t, axis=0) for g, s in zip(gyro_f, segs, strict=True)])
    return blk, fs, y, np.concatenate(gyro_f), wdot


#: How much of the log before a stretch runs through the lag first [s]: the motors' state where a stretch starts
#: is unknown, and a lag started at rest there is wrong for its first few time constants (a bias in T_m).
LAG_LEAD_S = 1.0


def _basis(segs: list[_Segment], fs: np.ndarray, tau: float, shift: int = 0) -> list[np.ndarray]:
    """Per segment (k, 3, n): [1, c_f, c_f^2] per motor with the commands through the lag ``tau`` [s],
    filtered like the targets. ``shift``: each sensor sample paired with the command ``shift`` samples before
    its own (a logging offset between them).

    The lag runs from ``LAG_LEAD_S`` before the segment (or the log's start), so that its state has settled
    where the segment starts; the filter is linear, so the filtered model is the model of the filtered target.
    """
    out = []
    for s, f in zip(segs, fs, strict=True):
        cf = _lag_from_before(s, f, tau, shift)[0]
        n = cf.shape[1]
        both = _filter(np.concatenate([cf, cf * cf], axis=1), f)
        out.append(np.stack([np.ones_like(cf), both[:, :n], both[:, n:]], axis=1))
    return out


def _thrust_basis(segs: list[_Segment], fs: np.ndarray, tau: float, shift: int = 0) -> np.ndarray:
    """(k, 3): :func:`_basis` summed over the motors, ``[n, sum c_f, sum c_f^2]``, for the total thrust: the
    filter is linear, so the sums are filtered (two columns) instead of each motor's terms."""
    out = []
    for s, f in zip(segs, fs, strict=True):
        cf = _lag_from_before(s, f, tau, shift)[0]
        sums = _filter(np.column_stack([cf.sum(axis=1), (cf * cf).sum(axis=1)]), f)
        out.append(np.column_stack([np.full(len(cf), float(cf.shape[1])), sums]))
    return np.concatenate(out)


def _shifted(c: np.ndarray, shift: int) -> np.ndarray:
    """``c[k - shift]`` for each ``k`` (the first held back to the start)."""
    if shift == 0:
        return c
    if shift > 0:
        return np.concatenate([np.repeat(c[:1], shift, axis=0), c[:-shift]])
    return np.concatenate([c[-shift:], np.repeat(c[-1:], -shift, axis=0)])


def _torque_basis(B: list[np.ndarray], geometry: Geometry) -> np.ndarray:
    """(k, 3 axes, 3 coefficients): body torque = basis @ thrust-curve coefficients."""
    maps = geometry.torque_maps()
    return np.concatenate([np.einsum("kjn,an->kaj", b, maps) for b in B])


def _validate_on(
    flights: Sequence[FlightLog], mass: float, tau: float, geometry: Geometry, model: Model
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The validation of :func:`_validate` on whole flights the fit never saw (their airborne stretches)."""
    d = _data(flights, None, mass, hold_out=False)
    B = _basis(d.segs, d.fs, tau)
    out, example = _validate(np.ones(d.n_blocks, dtype=bool), d, _torque_basis(B, geometry),
                             _reaction(d, tau, geometry.torque_maps()[2]), model, B)  # fmt: skip
    out["logs"] = [lg.path for lg in flights]
    return out, example


def _validate(
    held: np.ndarray, d: _Data, tb: np.ndarray, reaction: np.ndarray, model: Model, B: list[np.ndarray]
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """NRMSE on the held-out blocks: thrust, angular acceleration per axis, and a short replay of rates;
    with the replay of the held-out stretch whose rates vary most ``(t, logged, replayed)``, for plots.

    ``baseline`` holds the same figures for a model that knows nothing of the commands: the thrust at its
    mean over the fitted blocks, zero angular acceleration, the rate held at its value where the replay
    starts. A model worth its parameters beats it (:func:`baseline_warnings`)."""
    blk, y, wdot, rates, segs, fs = d.blk, d.y, d.wdot, d.rates, d.segs, d.fs
    sel = held[blk]
    none = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
    if not sel.any():
        return {"held_out_s": 0.0, "reason": "too little data to hold any out"}, none
    theta, inertia, intercepts, thrust_mean, reaction_slope = model
    thrust_pred = np.concatenate([b.sum(axis=2) for b in B]) @ theta
    I = np.asarray(inertia)
    wdot_pred = (tb @ theta - intercepts) / I  # (k, 3)
    wdot_pred[:, 2] -= reaction_slope * reaction / I[2]
    # Replay: from each held-out block's start, integrate the model's angular acceleration and compare
    # with the logged rates over REPLAY_S.
    errs: list[np.ndarray] = []
    held_errs: list[np.ndarray] = []
    example, spread = none, -1.0
    off = 0
    for s, f in zip(segs, fs, strict=True):
        k = len(s.t)
        idx = np.arange(off, off + k)
        for b in np.unique(blk[idx][held[blk[idx]]]):
            loc = np.flatnonzero(blk[idx] == b)
            n = min(len(loc), int(REPLAY_S * f))
            if n < 10:
                continue
            ii = idx[loc[:n]]
            acc = wdot_pred[ii]
            w = rates[ii[0]] + np.concatenate([np.zeros((1, 3)), np.cumsum(acc[:-1], axis=0) / f])
            errs.append(w - rates[ii])
            held_errs.append(rates[ii[0]] - rates[ii])
            if float(np.std(rates[ii])) > spread:
                spread = float(np.std(rates[ii]))
                example = (np.arange(n) / f, rates[ii].copy(), w)
        off += k
    out: dict[str, Any] = {
        "held_out_s": float(sel.sum() / np.mean(fs)),
        "thrust_nrmse": _nrmse(thrust_pred[sel], y[sel]),
        "angular_acceleration_nrmse": [_nrmse(wdot_pred[sel, a], wdot[sel, a]) for a in range(3)],
    }
    base: dict[str, Any] = {
        "thrust_nrmse": _nrmse(np.full(int(sel.sum()), thrust_mean), y[sel]),
        "angular_acceleration_nrmse": [_nrmse(np.zeros(int(sel.sum())), wdot[sel, a]) for a in range(3)],
    }
    if errs:
        # Normalised by the rates' spread over all held-out data (a 0.25 s stretch of hover has almost none).
        sd = np.std(rates[sel], axis=0)

        def replay_nrmse(e: np.ndarray) -> list[float | None]:
            rms = np.sqrt(np.mean(e**2, axis=0))
            return [float(rms[a] / max(sd[a], 1e-12)) if math.isfinite(rms[a]) else None for a in range(3)]

        out["replay_rate_nrmse"] = replay_nrmse(np.concatenate(errs))
        out["replay_horizon_s"] = REPLAY_S
        base["replay_rate_nrmse"] = replay_nrmse(np.concatenate(held_errs))
    out["baseline"] = base
    return out, example


_FIGURES = {
    "thrust_nrmse": ("thrust", "its mean"),
    "angular_acceleration_nrmse": ("angular acceleration", "zero"),
    "replay_rate_nrmse": ("replayed rate", "holding the rate where the replay starts"),
}


def baseline_warnings(validation: dict[str, Any]) -> list[str]:
    """One line per held-out figure the model does not beat its baseline on (``validation["baseline"]``)."""
    base = validation.get("baseline", {})
    out = []
    for key, (what, naive) in _FIGURES.items():
        model, ref = validation.get(key), base.get(key)
        if model is None or ref is None:
            continue
        axes = ("roll ", "pitch ", "yaw ")
        pairs = [("", model, ref)] if not isinstance(model, list) else list(zip(axes, model, ref, strict=True))
        for axis, m, r in pairs:
            if m is not None and r is not None and m >= r:
                out.append(
                    f"validation: the held-out {axis}{what} (NRMSE {m:.3g}) is no better than {naive} ({r:.3g}): "
                    "the model does not beat a baseline that knows nothing of the commands there"
                )
    return out
