"""What a flight log must be before it is fitted: one clock that runs forward without gaps, finite samples,
motor commands inside full scale that move, the same flight not counted twice.

Each check raises :class:`~quadctl.identify.logs.LogError` naming the file and the fault (the CLI: one line,
exit 2), so a log that would fit silently into a wrong vehicle is refused before the fit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadctl.identify.logs import FlightLog, LogError, check_clock

__all__ = ["MAX_GAP_S", "check_log", "check_logs"]

#: Longest pause in a log's clock the fit may bridge [s]: filtering and differentiating across a longer
#: dropout would invent motion (a 0.5 s dropout moved the yaw ratio 6-9 %).
MAX_GAP_S = 0.02
#: A motor at or above this fraction of full scale is saturated.
_SATURATED = 0.999
#: Largest share of samples with a motor saturated that still leaves a fit its excitation.
_MAX_SATURATED_SHARE = 0.5


def _clock_order(log: FlightLog) -> None:
    check_clock(log.path, log.t)


def _gaps(log: FlightLog) -> None:
    dt = np.diff(log.t)
    gap = int(np.argmax(dt))
    if dt[gap] > MAX_GAP_S:
        raise LogError(
            log.path,
            f"a {dt[gap]:.3g} s logging dropout at {log.t[gap]:.6g} s (longest bridged: {MAX_GAP_S:g} s): give "
            "--window stretches that avoid it",
        )


def _finite(log: FlightLog) -> None:
    bad = ~(np.isfinite(log.gyro).all(axis=1) & np.isfinite(log.specific_force).all(axis=1))
    bad |= ~np.isfinite(log.commands).all(axis=1)
    if bad.any():
        first = float(log.t[int(np.argmax(bad))])
        raise LogError(
            log.path,
            f"{int(bad.sum())} samples are not finite (NaN or inf), the first at {first:.6g} s: give --window "
            "stretches that avoid them",
        )


def _commands(log: FlightLog) -> None:
    c = log.commands
    if c.shape[1] == 0:
        raise LogError(log.path, "no motor commands in the log")
    lo, hi = float(c.min()), float(c.max())
    if lo < 0 or hi > 1 + 1e-9:
        raise LogError(
            log.path,
            f"motor commands span {lo:.4g} to {hi:.4g} of full scale, outside [0, 1]: the log's command scale is "
            "not the one this reader assumes",
        )
    # Saturation first: a log pinned at full scale also never changes, and saturated is what it is.
    share = float(np.mean((c >= _SATURATED).any(axis=1)))
    if share > _MAX_SATURATED_SHARE:
        raise LogError(
            log.path,
            f"a motor is at full scale in {100 * share:.0f} % of the samples: saturated motors carry no "
            "information about the thrust curve or the inertia",
        )
    if float(np.ptp(c, axis=0).max()) < 1e-6:
        raise LogError(log.path, "the motor commands never change: nothing in the log excites the motors")


def check_log(log: FlightLog, spans: Sequence[tuple[float, float]] | None = None) -> FlightLog:
    """``log`` if it can be fitted: its clock runs forward everywhere; within ``spans`` [s] (the user's
    windows; None: the whole log) it has no dropout and no non-finite sample, and motor commands inside full
    scale that move and are not saturated most of the time.

    Raises
    ------
    LogError
        Naming the file and the fault.
    """
    _clock_order(log)
    parts = [log] if spans is None else [log.window(a, b) for a, b in spans]
    for part in parts:
        if len(part.t) < 2:
            continue
        _gaps(part)
        _finite(part)
        _commands(part)
    _upright(log)
    return log


#: The mean normalised command above which the motors count as running (the fit's airborne selection too).
MOTORS_ON_COMMAND = 0.2


def _upright(log: FlightLog) -> None:
    """With the motors on, the vertical specific force holds the vehicle up: positive in the z-up body frame
    (about g in hover, on the ground or in the air). Negative, the log's z axis points down."""
    on = log.commands.mean(axis=1) > MOTORS_ON_COMMAND
    if on.sum() < 100:
        return
    median = float(np.median(log.specific_force[on, 2]))
    if median < 0:
        raise LogError(
            log.path,
            f"the vertical specific force is {median:.3g} m/s^2 (median) while the motors run: its z axis points "
            "down, where this reader expects the body frame's z up (x forward, y left)",
        )


def check_logs(
    logs: Sequence[FlightLog],
    windows: Sequence[tuple[str, float, float]] | None = None,
    against: Sequence[FlightLog] = (),
) -> Sequence[FlightLog]:
    """Every log checked (:func:`check_log`, within the ``(log, start, end)`` windows when given), none given
    twice, and none the same flight as one of ``against`` (logs checked already: the fitted ones, when these
    validate them).

    Raises
    ------
    LogError
        Naming both files when two are the same flight: counted twice, its data would halve the intervals
        (or validate the fit on its own data).
    """
    for lg in logs:
        check_log(lg, None if windows is None else [(a, b) for name, a, b in windows if name == lg.path])
    for i, a in enumerate(logs):
        for b in [*against, *logs[:i]]:
            same = a.t.shape == b.t.shape and np.array_equal(a.t, b.t) and np.array_equal(a.commands, b.commands)
            if same:
                raise LogError(
                    a.path,
                    f"the same flight as {b.path}: a flight given twice would count as independent data "
                    "and halve the intervals",
                )
    return logs
