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

__all__ = ["Axis", "RoaResult", "region_of_attraction", "parse_axis", "VARIABLES"]

#: Initial-condition variables: name -> (12-state index, factor to SI units, label).
VARIABLES: dict[str, tuple[int, float, str]] = {
    "x_m": (0, 1.0, "x offset [m]"),
    "y_m": (1, 1.0, "y offset [m]"),
    "z_m": (2, 1.0, "z offset [m]"),
    "tilt_deg": (3, math.pi / 180, "roll tilt [deg]"),
    "pitch_deg": (4, math.pi / 180, "pitch tilt [deg]"),
    "yaw_deg": (5, math.pi / 180, "yaw offset [deg]"),
    "vx_m_s": (6, 1.0, "x velocity [m/s]"),
    "vy_m_s": (7, 1.0, "y velocity [m/s]"),
    "vz_m_s": (8, 1.0, "z velocity [m/s]"),
    "rate_deg_s": (9, math.pi / 180, "roll rate [deg/s]"),
    "pitch_rate_deg_s": (10, math.pi / 180, "pitch rate [deg/s]"),
    "yaw_rate_deg_s": (11, math.pi / 180, "yaw rate [deg/s]"),
}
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
    """``name:low:high:n`` (e.g. ``tilt_deg:0:80:41``).

    Raises
    ------
    ConfigError
        Naming ``option`` for an unknown variable, a bad number or an empty grid.
    """
    parts = text.split(":")
    if len(parts) != 4:
        raise ConfigError(option, "expected name:low:high:n, e.g. tilt_deg:0:80:41", text)
    name, lo, hi, n = parts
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
    X0 = np.tile(eq.x, (x.n * y.n, 1))
    gx, gy = np.meshgrid(x.values, y.values)
    X0[:, ix] += gx.ravel() * fx
    X0[:, iy] += gy.ravel() * fy
    ctrl = setup.design.with_reference(np.array(eq.position, dtype=float), eq.yaw)
    batch = simulate_batch(setup.flown_plant, ctrl, X0, setup.duration, setup.options, reference=eq.position)
    status = np.array(batch.status, dtype=object)
    final = batch.x[:, -1]
    err = np.linalg.norm(final[:, 0:3] - np.array(eq.position), axis=1)
    tilt = _final_tilt(batch)
    ok = status == "ok"
    settled = (err < RECOVERED_POSITION) & (tilt < RECOVERED_TILT_DEG)
    status = np.where(ok & ~settled, "not_recovered", status)
    recovered = (status == "ok").reshape(y.n, x.n)
    boundary = []
    for i, xv in enumerate(x.values):
        fails = np.nonzero(~recovered[:, i])[0]
        boundary.append((float(xv), float(y.values[fails[0]]) if fails.size else None))
    P, c, embed = _lyapunov(study)
    d = np.zeros((x.n * y.n, 12))
    d[:, ix] = gx.ravel() * fx
    d[:, iy] = gy.ravel() * fy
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
