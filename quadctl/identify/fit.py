"""Identify a quadrotor from its flight logs: motor lag, thrust curve, inertia, yaw moment, hover command.

Method (after Eschmann, Albani and Loianno, "Data-Driven System Identification of Quadrotors Subject
to Motor Delays", 2024, with the accelerometer's scale in standard g, intervals and held-out data):

- Windows: airborne stretches (mean command above ``AIRBORNE_COMMAND`` for at least 2 s, 0.5 s
  trimmed at each end to drop take-off and landing), cut into 1 s blocks; every fifth block is held
  out for validation; an axis's torque fit uses the blocks that excite it (rate std above 0.3 rad/s).
- Motor lag: a first-order lag ``T_m`` on the normalised command ``c`` (``c_f' = (c - c_f) / T_m``).
- Thrust: per motor ``F(c_f) = c0 + c1 c_f + c2 c_f^2`` [N], fitted with ``T_m`` to the total thrust
  ``m a_z`` (the body z specific force times the mass) by least squares; ``T_m`` is the minimiser of
  the residual over a log-spaced grid, refined by a parabola in ``log T_m``. A common curve for the four
  motors: the vertical specific force sees only their sum.
- Inertia: body torque ``r_i x F_i`` of the lagged thrusts against the angular acceleration (the
  gyro's derivative), ``tau = I w' + b`` per axis. Both sides pass the same zero-phase low-pass filter
  (15 Hz), so the lag between them is the model's alone. Torque is the regressand: its errors (each
  motor's own curve, unmodelled aerodynamics) are the larger, and a regressor's error would bias the
  slope towards zero; the other direction's value is given as a bracket in the warnings.
- Yaw: ``Izz w_z' = kappa sum s_i F_i``: the yaw moment per unit thrust ``kappa`` [m] relative to
  ``Izz``, which is given (``izz``) or taken as ``izz_ratio`` x mean(Ixx, Iyy) (the paper's 1.832).
- Hover command: the median mean command over level, steady samples (|a_z - g| < 0.5 m/s^2, rates
  below 0.5 rad/s); it varies by flight with the battery.
- 95 % intervals: a block bootstrap over the 1 s fit blocks (``bootstrap`` replicates, seeded):
  ``T_m`` and the curve jointly; the inertias and ``kappa`` with each replicate's curve, at the point
  ``T_m``.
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
from quadctl.identify.checks import check_logs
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

AIRBORNE_COMMAND = 0.2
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


def _airborne(log: FlightLog, trim: float = 0.5, min_len: float = 2.0) -> list[tuple[float, float]]:
    """Airborne stretches [s]: mean command above AIRBORNE_COMMAND, gaps under 0.3 s bridged."""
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
    return [(a + trim, b - trim) for a, b in spans if b - a - 2 * trim >= min_len]


def _filter(x: np.ndarray, fs: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, FILTER_HZ, fs=fs, output="sos")
    return np.asarray(sosfiltfilt(sos, x, axis=0))


def _bootstrap_weights(blocks: np.ndarray, n_rep: int, rng: np.random.Generator) -> np.ndarray:
    """(n_rep, n_blocks) resampling counts of the fit blocks (a block bootstrap)."""
    nb = blocks.shape[0]
    draws = rng.integers(0, nb, size=(n_rep, nb))
    W = np.zeros((n_rep, nb))
    np.add.at(W, (np.repeat(np.arange(n_rep), nb), draws.ravel()), 1.0)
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
    for axis, point, boot in zip(("roll", "pitch", "yaw"), points, replicates, strict=True):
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


def _segments(logs: Sequence[FlightLog], windows: Sequence[Window] | None) -> tuple[list[_Segment], list[Window], int]:
    """The stretches the fit uses (the airborne ones, or the user's windows, each checked) with their
    bootstrap blocks; and the number of blocks."""
    segs: list[_Segment] = []
    used: list[Window] = []
    next_block = 0
    for lg in logs:
        spans = _airborne(lg) if windows is None else [_window_span(lg, w) for w in windows if w.log == lg.path]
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
            f"no airborne stretch of >= 2 s (mean motor command above {AIRBORNE_COMMAND:g}): nothing to identify",
        )
    return segs, used, next_block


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
        Replicates of the block bootstrap.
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
    for w in windows or ():
        _window_span(next(lg for lg in logs if lg.path == w.log), w)
    check_logs(logs, None if windows is None else [(w.log, w.start, w.end) for w in windows])
    check_logs(validate, against=logs)  # a validation flight is checked, and is none of the fitted ones
    say("windows")
    segs, used, next_block = _segments(logs, windows)
    n_blocks = next_block
    held = np.arange(n_blocks) % HOLDOUT_EVERY == HOLDOUT_EVERY - 1
    if held.all() or not held.any() or validate:  # flights the fit never saw validate it instead
        held = np.zeros(n_blocks, dtype=bool)
    blk, fs, y, rates, wdot = _signals(segs, mass)
    say("motor lag and thrust curve")

    def basis(tau: float) -> list[np.ndarray]:
        return _basis(segs, fs, tau)

    # Normal equations of the thrust fit per block and per grid T_m: X = sum over motors of the basis.
    nb = n_blocks
    XtX = np.zeros((len(_TAU_GRID), nb, 3, 3))
    Xty = np.zeros((len(_TAU_GRID), nb, 3))
    yty = np.bincount(blk, weights=y * y, minlength=nb)
    for g, tau in enumerate(_TAU_GRID):
        XtX[g], Xty[g] = _block_normal_equations(np.concatenate([b.sum(axis=2) for b in basis(float(tau))]), y, blk, nb)
    fit_blocks = np.flatnonzero(~held)

    def grid_sse(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The thrust fit at every grid T_m for block weights ``w``: ``(sse (g,), A, r)``."""
        A = np.einsum("b,gbjk->gjk", w, XtX)
        r = np.einsum("b,gbj->gj", w, Xty)
        th = np.linalg.solve(A, r[..., None])[..., 0]
        return w @ yty - 2 * np.einsum("gj,gj->g", th, r) + np.einsum("gj,gjk,gk->g", th, A, th), A, r

    def thrust_fit(w: np.ndarray) -> tuple[float, np.ndarray]:
        """(T_m, [c0, c1, c2]) for block weights ``w`` (nb,)."""
        sse, A, r = grid_sse(w)
        tau = math.exp(_parabola_min(np.log(_TAU_GRID), sse))
        # The curve at the refined T_m: interpolate the normal equations between the grid's neighbours.
        x = np.interp(math.log(tau), np.log(_TAU_GRID), np.arange(len(_TAU_GRID)))
        g0 = min(int(x), len(_TAU_GRID) - 2)
        f = x - g0
        Ai, ri = (1 - f) * A[g0] + f * A[g0 + 1], (1 - f) * r[g0] + f * r[g0 + 1]
        return tau, np.linalg.solve(Ai, ri)

    w_fit = np.zeros(nb)
    w_fit[fit_blocks] = 1.0
    tau, theta = thrust_fit(w_fit)
    rng = np.random.default_rng(seed)
    W = np.zeros((bootstrap, nb))
    W[:, fit_blocks] = _bootstrap_weights(fit_blocks, bootstrap, rng)
    boot = [thrust_fit(w) for w in W]
    boot_tau = np.array([b[0] for b in boot])
    boot_theta = np.array([b[1] for b in boot])
    warnings: list[str] = []
    if tau <= _TAU_GRID[0] * 1.01 or tau >= _TAU_GRID[-1] * 0.99:
        warnings.append(f"motor time constant at the edge of the searched range ({tau:.3g} s): not identified")
    say("inertia and yaw moment")
    # Torque basis at the point T_m: per axis (k, 3) so that torque = basis @ theta.
    B = basis(tau)
    tb = _torque_basis(B, geometry)
    excited = np.zeros((3, nb), dtype=bool)
    for ax in range(3):
        ss = np.bincount(blk, weights=rates[:, ax] ** 2, minlength=nb)
        s1 = np.bincount(blk, weights=rates[:, ax], minlength=nb)
        cnt = np.maximum(np.bincount(blk, minlength=nb), 1)
        excited[ax] = np.sqrt(np.maximum(ss / cnt - (s1 / cnt) ** 2, 0.0)) > EXCITED_RATE_STD

    def axis_sums(ax: int) -> dict[str, np.ndarray]:
        d, bas = wdot[:, ax], tb[:, ax, :]
        return {
            "n": np.bincount(blk, minlength=nb).astype(float),
            "d": np.bincount(blk, weights=d, minlength=nb),
            "dd": np.bincount(blk, weights=d * d, minlength=nb),
            "b": np.stack([np.bincount(blk, weights=bas[:, j], minlength=nb) for j in range(3)], 1),
            "bd": np.stack([np.bincount(blk, weights=bas[:, j] * d, minlength=nb) for j in range(3)], 1),
        }

    def slope(sums: dict[str, np.ndarray], w: np.ndarray, th: np.ndarray) -> tuple[float, float]:
        """Least-squares ``torque = I w' + b`` on the weighted blocks: ``(I, b)``."""
        n, sd, sdd = w @ sums["n"], w @ sums["d"], w @ sums["dd"]
        st, std_ = (w @ sums["b"]) @ th, (w @ sums["bd"]) @ th
        with np.errstate(invalid="ignore", divide="ignore"):
            i_ = (std_ - st * sd / n) / (sdd - sd * sd / n)
            return float(i_), float((st - i_ * sd) / n)

    names = ("roll", "pitch", "yaw")
    inertia_point: list[float] = []
    inertia_boot: list[np.ndarray] = []
    bracket: list[tuple[float, float]] = []
    intercepts: list[float] = []
    for ax in range(3):
        wa = w_fit * excited[ax]
        if wa.sum() < 3:
            raise ConfigError(
                ", ".join(lg.path for lg in logs),
                f"fewer than 3 s of airborne flight excite {names[ax]} (rate std above {EXCITED_RATE_STD} rad/s):"
                f" {names[ax]} cannot be identified; add a log that excites it",
            )
        sums = axis_sums(ax)
        i_ax, b_ax = slope(sums, wa, theta)
        inertia_point.append(i_ax)
        intercepts.append(b_ax)
        inertia_boot.append(
            np.array([slope(sums, w * excited[ax], th)[0] for w, th in zip(W, boot_theta, strict=True)])
        )
        # The other regression direction (angular acceleration on torque), for the bracket.
        sel = wa[blk] > 0
        tq = tb[sel, ax, :] @ theta
        d = wdot[sel, ax]
        tq_c, d_c = tq - tq.mean(), d - d.mean()
        bracket.append((float((tq_c @ tq_c) / (tq_c @ d_c)), float(np.corrcoef(tq, d)[0, 1] ** 2)))
    ixx, iyy, yaw_slope = inertia_point  # yaw: Izz / kappa
    _check_signs(logs, geometry, geometry_option, inertia_point, inertia_boot)
    if izz is None:
        izz_v = izz_ratio * 0.5 * (ixx + iyy)
        izz_boot = izz_ratio * 0.5 * (inertia_boot[0] + inertia_boot[1])
        izz_source = f"{izz_ratio:g} x mean(Ixx, Iyy) (the ratio the published identification takes)"
    else:
        izz_v, izz_boot = izz, np.full(bootstrap, izz)
        izz_source = "given"
    kappa = izz_v / yaw_slope
    kappa_boot = izz_boot / inertia_boot[2]
    for ax, (other, r2) in enumerate(bracket):
        if ax < 2:
            warnings.append(
                f"{'I' + 'xy'[ax] * 2}: torque on angular acceleration {inertia_point[ax]:.4g} kg m^2; the other "
                f"regression direction gives {other:.4g} (R^2 = {r2:.2f})"
            )
        else:
            warnings.append(
                f"yaw moment per thrust: {kappa:.4g} m; the other regression direction gives {izz_v / other:.4g} m "
                f"(R^2 = {r2:.2f}): with a poor fit the two bracket the value"
            )
    say("per-motor thrust")
    per_motor = [np.einsum("kjn,j->kn", b, theta) for b in B]
    scale_point, scale_boot = _motor_scales(per_motor, y, wdot, blk, w_fit, W, geometry, (ixx, iyy), excited)
    say("hover command")
    acc_z = np.concatenate([s.acc[:, 2] for s in segs])
    cmd_mean = np.concatenate([s.commands.mean(axis=1) for s in segs])
    level = (np.abs(acc_z - G0) < 0.5) & (np.linalg.norm(rates, axis=1) < 0.5)
    if level.sum() < 100:
        raise ConfigError(", ".join(lg.path for lg in logs), "no level, steady hover to measure the hover command")
    hov = float(np.median(cmd_mean[level]))
    hov_blocks = np.unique(blk[level])
    med = np.array([np.median(cmd_mean[level & (blk == b)]) for b in hov_blocks])
    hov_boot = np.array([np.median(rng.choice(med, size=len(med))) for _ in range(bootstrap)])
    say("validation")
    model = (theta, (ixx, iyy, izz_v / kappa), np.asarray(intercepts), float(np.mean(y[~held[blk]])))
    if validate:
        validation, replay = _validate_on(validate, mass, tau, geometry, model)
    else:
        validation, replay = _validate(held, blk, y, tb, wdot, rates, model, segs, B, fs)
    warnings += baseline_warnings(validation)
    fit_rows = ~held[blk]
    thrust_all = np.concatenate([b.sum(axis=2) for b in B]) @ theta
    torque, accel = [], []
    for ax in range(3):
        sel = fit_rows & excited[ax][blk]
        tq, d = _thin(tb[sel, ax, :] @ theta, wdot[sel, ax])
        torque.append(tq)
        accel.append(d)
    meas, fitted = _thin(y[fit_rows], thrust_all[fit_rows])
    diagnostics = Diagnostics(
        lag_grid=_TAU_GRID.copy(),
        lag_sse=grid_sse(w_fit)[0],
        thrust_measured=meas,
        thrust_fitted=fitted,
        torque=(torque[0], torque[1], torque[2]),
        angular_acceleration=(accel[0], accel[1], accel[2]),
        replay_t=replay[0],
        replay_logged=replay[1],
        replay_model=replay[2],
    )
    return Identification(
        mass=mass,
        motor_time_constant=Estimate(tau, _ci(boot_tau, tau)),
        thrust_curve=tuple(Estimate(float(theta[j]), _ci(boot_theta[:, j], float(theta[j]))) for j in range(3)),  # type: ignore[arg-type]
        inertia=(
            Estimate(ixx, _ci(inertia_boot[0], ixx)),
            Estimate(iyy, _ci(inertia_boot[1], iyy)),
            Estimate(izz_v, _ci(izz_boot, izz_v)),
        ),
        izz_source=izz_source,
        yaw_moment_per_thrust=Estimate(kappa, _ci(kappa_boot, kappa)),
        hover_command=Estimate(hov, _ci(hov_boot, hov)),
        validation=validation,
        windows=tuple(used),
        warnings=tuple(warnings),
        geometry=geometry,
        logs=tuple(lg.path for lg in logs),
        motor_scale=tuple(Estimate(float(v), _ci(scale_boot[:, i], float(v))) for i, v in enumerate(scale_point)),
        diagnostics=diagnostics,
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
    sd = float(np.std(meas))
    return None if sd == 0 or meas.size == 0 else float(np.sqrt(np.mean((pred - meas) ** 2)) / sd)


#: What the validation replays: the thrust curve, (Ixx, Iyy, Izz / kappa), the torque intercepts, and the mean
#: thrust over the fitted data (the baseline's prediction).
Model = tuple[np.ndarray, tuple[float, float, float], np.ndarray, float]


def _signals(segs: list[_Segment], mass: float) -> tuple[np.ndarray, ...]:
    """Per sample of all segments: block id, each segment's rate [Hz], the thrust target ``m a_z`` [N], the
    filtered rates [rad/s] and their derivative [rad/s^2]."""
    blk = np.concatenate([s.blocks for s in segs])
    fs = np.array([s.log.rate_hz for s in segs])
    y = np.concatenate([_filter(mass * s.acc[:, 2], f) for s, f in zip(segs, fs, strict=True)])
    gyro_f = [_filter(s.gyro, f) for s, f in zip(segs, fs, strict=True)]
    wdot = np.concatenate([np.gradient(g, s.t, axis=0) for g, s in zip(gyro_f, segs, strict=True)])
    return blk, fs, y, np.concatenate(gyro_f), wdot


def _basis(segs: list[_Segment], fs: np.ndarray, tau: float) -> list[np.ndarray]:
    """Per segment (k, 3, n): [1, c_f, c_f^2] per motor with the commands through the lag ``tau`` [s],
    filtered like the targets."""
    out = []
    for s, f in zip(segs, fs, strict=True):
        cf = lagged(s.commands, tau, 1.0 / f)
        stack = np.stack([np.ones_like(cf), cf, cf * cf], axis=1)  # (k, 3, n)
        out.append(_filter(stack.reshape(len(cf), -1), f).reshape(stack.shape))
    return out


def _torque_basis(B: list[np.ndarray], geometry: Geometry) -> np.ndarray:
    """(k, 3 axes, 3 coefficients): body torque = basis @ thrust-curve coefficients."""
    maps = geometry.torque_maps()
    return np.concatenate([np.einsum("kjn,an->kaj", b, maps) for b in B])


def _validate_on(
    flights: Sequence[FlightLog], mass: float, tau: float, geometry: Geometry, model: Model
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The validation of :func:`_validate` on whole flights the fit never saw (their airborne stretches)."""
    segs, _, n_blocks = _segments(flights, None)
    blk, fs, y, rates, wdot = _signals(segs, mass)
    B = _basis(segs, fs, tau)
    out, example = _validate(np.ones(n_blocks, dtype=bool), blk, y, _torque_basis(B, geometry), wdot, rates, model,
                             segs, B, fs)  # fmt: skip
    out["logs"] = [lg.path for lg in flights]
    return out, example


def _validate(
    held: np.ndarray,
    blk: np.ndarray,
    y: np.ndarray,
    tb: np.ndarray,
    wdot: np.ndarray,
    rates: np.ndarray,
    model: Model,
    segs: list[_Segment],
    B: list[np.ndarray],
    fs: np.ndarray,
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """NRMSE on the held-out blocks: thrust, angular acceleration per axis, and a short replay of rates;
    with the replay of the held-out stretch whose rates vary most ``(t, logged, replayed)``, for plots.

    ``baseline`` holds the same figures for a model that knows nothing of the commands: the thrust at its
    mean over the fitted blocks, zero angular acceleration, the rate held at its value where the replay
    starts. A model worth its parameters beats it (:func:`baseline_warnings`)."""
    sel = held[blk]
    none = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
    if not sel.any():
        return {"held_out_s": 0.0, "reason": "too little data to hold any out"}, none
    theta, inertia, intercepts, thrust_mean = model
    thrust_pred = np.concatenate([b.sum(axis=2) for b in B]) @ theta
    I = np.asarray(inertia)
    wdot_pred = (tb @ theta - intercepts) / I  # (k, 3)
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

        def replay_nrmse(e: np.ndarray) -> list[float]:
            return [float(np.sqrt(np.mean(e[:, a] ** 2)) / max(sd[a], 1e-12)) for a in range(3)]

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
