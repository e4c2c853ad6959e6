"""Region of attraction: from which initial conditions the design recovers, simulated and estimated.

A grid over two initial-condition variables (tilt, rates, position or velocity
offsets from hover) is flown in the compiled batch loop with the study's
options; a cell *recovers* when its run ends ``ok`` within ``RECOVERED_POSITION``
of the hover point and ``RECOVERED_TILT_DEG`` of level. The boundary is, for each
x value, the smallest y at which a cell fails.

The linear estimate is the largest level set ``x' P x <= c`` of a quadratic
Lyapunov function of the closed loop (``A' P + P A = -I``, or ``A' P A - P = -I``
sampled) inside the region where no rotor saturates (``|dF_i| <= b_i``, the
room between the hover thrust and the nearer rotor limit):
``c = min_i b_i^2 / (r_i P^-1 r_i')`` with ``dF_i = r_i x`` (Khalil, *Nonlinear
Systems*, 3rd ed., sec. 8.2). Inside it the linear loop provably never
saturates and decays; the simulation shows how conservative that is.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from quadctl.analysis.summary import loop_summary
from quadctl.errors import ConfigError
from quadctl.sim import simulate_batch
from quadctl.study import Study

__all__ = [
    "Axis",
    "RoaResult",
    "RoaBoundary",
    "region_of_attraction",
    "adaptive_boundary",
    "parse_axis",
    "VARIABLES",
    "ALIASES",
]

#: Initial-condition variables: name -> (12-state index, factor to SI units, label).
VARIABLES: dict[str, tuple[int, float, str]] = {
    "x_m": (0, 1.0, "x offset [m]"),
    "y_m": (1, 1.0, "y offset [m]"),
    "z_m": (2, 1.0, "z offset [m]"),
    "roll_deg": (3, math.pi / 180, "roll [deg]"),
    "pitch_deg": (4, math.pi / 180, "pitch [deg]"),
    # A tilt of the thrust axis by this angle about the horizontal axis halfway between x and y
    # (roll and pitch together): its 12-state index is the roll's, the pitch set alongside (_offsets).
    "tilt_xy_deg": (3, math.pi / 180, "tilt about the x = y axis [deg]"),
    "yaw_deg": (5, math.pi / 180, "yaw offset [deg]"),
    "vx_m_s": (6, 1.0, "x velocity [m/s]"),
    "vy_m_s": (7, 1.0, "y velocity [m/s]"),
    "vz_m_s": (8, 1.0, "z velocity [m/s]"),
    "rate_deg_s": (9, math.pi / 180, "roll rate [deg/s]"),
    "pitch_rate_deg_s": (10, math.pi / 180, "pitch rate [deg/s]"),
    "yaw_rate_deg_s": (11, math.pi / 180, "yaw rate [deg/s]"),
}
#: Old names kept as aliases: ``tilt_deg`` was always a roll angle.
ALIASES = {"tilt_deg": "roll_deg"}
RECOVERED_POSITION = 0.1  # m, final distance to the hover point
RECOVERED_TILT_DEG = 5.0  # deg, final tilt
MAX_CELLS = 20_000


@dataclasses.dataclass(frozen=True)
class Axis:
    """One grid axis: a variable of :data:`VARIABLES` from ``low`` to ``high`` in ``n`` points."""

    name: str
    low: float
    high: float
    n: int

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.low, self.high, self.n)


def parse_axis(text: str, option: str) -> Axis:
    """``name:low:high:n`` (e.g. ``roll_deg:0:80:41``; ``tilt_deg`` is kept as roll's old name).

    Raises
    ------
    ConfigError
        Naming ``option`` for an unknown variable, a bad number or an empty grid.
    """
    parts = text.split(":")
    if len(parts) != 4:
        raise ConfigError(option, "expected name:low:high:n, e.g. roll_deg:0:80:41", text)
    name, lo, hi, n = parts
    name = ALIASES.get(name, name)
    if name not in VARIABLES:
        raise ConfigError(option, f"unknown variable; use one of {', '.join(VARIABLES)}", name)
    try:
        low, high, count = float(lo), float(hi), int(n)
    except ValueError:
        raise ConfigError(option, "low and high must be numbers and n an integer", text) from None
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise ConfigError(option, "needs finite low <= high", text)
    if count < 1:
        raise ConfigError(option, "the grid is empty: n must be >= 1", text)
    return Axis(name, low, high, count)


@dataclasses.dataclass(frozen=True, eq=False)
class RoaResult:
    """The simulated map and the linear estimate.

    Attributes
    ----------
    x, y : Axis
    recovered : ndarray of bool, shape (ny, nx)
    status : ndarray of str, shape (ny, nx)
        ``ok``, ``not_recovered``, ``saturated``, ``diverged``, ``crashed``, ``controller_error``.
    boundary : list of (float, float or None)
        Per x value, the smallest y at which a cell fails (None: none fails).
    lyapunov_inside : ndarray of bool, shape (ny, nx)
        Cells inside the linear estimate.
    lyapunov_level : float
        The level c; ``P`` the Lyapunov matrix of the loop.
    """

    study: str
    x: Axis
    y: Axis
    recovered: np.ndarray
    status: np.ndarray
    boundary: list[tuple[float, float | None]]
    lyapunov_inside: np.ndarray
    lyapunov_level: float
    P: np.ndarray
    plane: np.ndarray
    nominal: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        cells = [
            {"x": float(xv), "y": float(yv), "recovered": bool(self.recovered[j, i]), "status": str(self.status[j, i]),
             "lyapunov_estimate": bool(self.lyapunov_inside[j, i])}
            for j, yv in enumerate(self.y.values)
            for i, xv in enumerate(self.x.values)
        ]  # fmt: skip
        return {
            "study": self.study,
            "x": dataclasses.asdict(self.x),
            "y": dataclasses.asdict(self.y),
            "cells": cells,
            "boundary": [{"x": bx, "y": by} for bx, by in self.boundary],
            "recovered_fraction": float(self.recovered.mean()),
            "lyapunov_level": self.lyapunov_level,
            "thresholds": {"position_m": RECOVERED_POSITION, "tilt_deg": RECOVERED_TILT_DEG},
        }


def _lyapunov(study: Study) -> tuple[np.ndarray, float, np.ndarray]:
    """P, the level c and the map from the 12-state offset to the loop state (embedding)."""
    import scipy.linalg

    setup = study.setup
    # The loop that is flown (the study's mismatch included), as every other path judges it.
    loop = loop_summary(setup).loop
    n = loop.A.shape[0]
    I = np.eye(n)
    if loop.dt is None:
        P = scipy.linalg.solve_continuous_lyapunov(loop.A.T, -I)
    else:
        P = scipy.linalg.solve_discrete_lyapunov(loop.A.T, I)
    P = 0.5 * (P + P.T)
    # Rotor-thrust deviations the loop commands: dF = T (command) = R x.
    npl, q = loop.n_plant, loop.ctrl.n_states
    cmd = np.zeros((loop.T.shape[1], n))
    cmd[:, :12] = loop.ctrl.Dc
    cmd[:, npl : npl + q] = loop.ctrl.Cc
    R = loop.T @ cmd
    v = setup.vehicle
    room = np.minimum(v.hover_thrusts - v.thrust_min, v.thrust_max - v.hover_thrusts)
    Pinv = np.linalg.inv(P)
    c = float(min(room[i] ** 2 / (R[i] @ Pinv @ R[i]) for i in range(len(room)) if R[i] @ Pinv @ R[i] > 0))
    embed = np.zeros((n, 12))
    embed[:12, :12] = np.eye(12)
    return P, c, embed


def _offsets(name: str, values: np.ndarray) -> np.ndarray:
    """12-state offsets (k, 12) of ``values`` of variable ``name`` (SI inside)."""
    index, factor, _ = VARIABLES[name]
    d = np.zeros((len(values), 12))
    if name == "tilt_xy_deg":
        from quadctl.rotations import quat_to_euler

        half = 0.5 * np.asarray(values, dtype=float) * factor
        axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
        q = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
        d[:, 3:6] = quat_to_euler(q)
    else:
        d[:, index] = values * factor
    return d


def _recovered(study: Study, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fly hover + each offset of ``D`` (k, 12): ``(recovered, status)``."""
    setup = study.setup
    eq = setup.equilibrium
    ctrl = setup.design.with_reference(np.array(eq.position, dtype=float), eq.yaw)
    batch = simulate_batch(setup.flown_plant, ctrl, eq.x + D, setup.duration, setup.options, reference=eq.position)
    status = np.array(batch.status, dtype=object)
    final = batch.x[:, -1]
    err = np.linalg.norm(final[:, 0:3] - np.array(eq.position), axis=1)
    settled = (err < RECOVERED_POSITION) & (_final_tilt(batch) < RECOVERED_TILT_DEG)
    status = np.where((status == "ok") & ~settled, "not_recovered", status)
    return status == "ok", status


@dataclasses.dataclass(frozen=True)
class RoaBoundary:
    """The boundary found by bisection along ``y`` for each ``x`` value.

    Attributes
    ----------
    boundary : list of (float, float or None)
        Per x value, the first failing y to within ``resolution`` (None: y.high recovers; y.low when
        y.low itself fails).
    resolution : float
        The bracket width each boundary is known to (y's units).
    runs : int
        Simulations flown (the grid flies ``x.n * y.n``).
    """

    study: str
    x: Axis
    y: Axis
    boundary: list[tuple[float, float | None]]
    resolution: float
    runs: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "study": self.study,
            "x": dataclasses.asdict(self.x),
            "y": dataclasses.asdict(self.y),
            "boundary": [{"x": bx, "y": by} for bx, by in self.boundary],
            "resolution": self.resolution,
            "runs": self.runs,
            "thresholds": {"position_m": RECOVERED_POSITION, "tilt_deg": RECOVERED_TILT_DEG},
        }


def adaptive_boundary(study: Study, x: Axis, y: Axis, resolution: float | None = None) -> RoaBoundary:
    """The recovery boundary along ``y`` for each ``x`` value by bisection, to ``resolution`` (default:
    the grid step of ``y``), flying every column's bracket midpoints in one batch per round.

    It assumes what the grid's boundary reports: along y, recovery up to a first failure. With
    ``k = ceil(log2((y.high - y.low) / resolution))`` rounds it flies ``x.n (2 + k)`` runs instead of
    ``x.n y.n``.
    """
    if x.name == y.name:
        raise ConfigError("--y", "must be another variable than --x", y.name)
    step = resolution if resolution is not None else (y.high - y.low) / max(y.n - 1, 1)
    if not (step > 0 and math.isfinite(step)):
        raise ConfigError("--y", "the adaptive boundary needs a y range and at least 2 points (its resolution)")
    xs = x.values
    dx = _offsets(x.name, xs)

    def fly(yv: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return _recovered(study, dx[cols] + _offsets(y.name, yv))[0]

    cols = np.arange(len(xs))
    runs = 2 * len(xs)
    ok_low = fly(np.full(len(xs), y.low), cols)
    ok_high = fly(np.full(len(xs), y.high), cols)
    lo, hi = np.full(len(xs), y.low), np.full(len(xs), y.high)
    open_ = ok_low & ~ok_high  # a boundary inside the range: bisect it
    while np.any(open_ & (hi - lo > step)):
        sel = np.nonzero(open_ & (hi - lo > step))[0]
        mid = 0.5 * (lo[sel] + hi[sel])
        good = fly(mid, sel)
        runs += len(sel)
        lo[sel] = np.where(good, mid, lo[sel])
        hi[sel] = np.where(good, hi[sel], mid)
    boundary: list[tuple[float, float | None]] = []
    for i, xv in enumerate(xs):
        if not ok_low[i]:
            boundary.append((float(xv), float(y.low)))
        elif ok_high[i]:
            boundary.append((float(xv), None))
        else:
            boundary.append((float(xv), float(hi[i])))
    return RoaBoundary(study.spec.name, x, y, boundary, float(step), runs)


def region_of_attraction(study: Study, x: Axis, y: Axis) -> RoaResult:
    """Fly the grid ``x`` by ``y`` of initial offsets from hover and compare with the linear estimate."""
    if x.n * y.n > MAX_CELLS:
        raise ConfigError("--x/--y", f"{x.n} x {y.n} cells exceed {MAX_CELLS}; use a coarser grid", x.n * y.n)
    if x.name == y.name:
        raise ConfigError("--y", "must be another variable than --x", y.name)
    setup = study.setup
    eq = setup.equilibrium
    ix, fx, _ = VARIABLES[x.name]
    iy, fy, _ = VARIABLES[y.name]
    gx, gy = np.meshgrid(x.values, y.values)
    d = _offsets(x.name, gx.ravel()) + _offsets(y.name, gy.ravel())
    ok, status = _recovered(study, d)
    recovered = ok.reshape(y.n, x.n)
    boundary = []
    for i, xv in enumerate(x.values):
        fails = np.nonzero(~recovered[:, i])[0]
        boundary.append((float(xv), float(y.values[fails[0]]) if fails.size else None))
    P, c, embed = _lyapunov(study)
    Z = d @ embed.T
    inside = (np.einsum("ki,ij,kj->k", Z, P, Z) <= c).reshape(y.n, x.n)
    plane = np.zeros((2, P.shape[0]))
    plane[0, ix], plane[1, iy] = fx, fy
    off = setup.initial_state - eq.x
    return RoaResult(
        study=study.spec.name,
        x=x,
        y=y,
        recovered=recovered,
        status=status.reshape(y.n, x.n),
        boundary=boundary,
        lyapunov_inside=inside,
        lyapunov_level=c,
        P=P,
        plane=plane,
        nominal=(float(off[ix] / fx), float(off[iy] / fy)),
    )


def _final_tilt(batch: Any) -> np.ndarray:
    q = batch.quat[:, -1]
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))
