"""Loop shaping of the PD cascade on the vehicle that flies: each loop placed for a crossover and a phase margin
with the motor lag, the computation delay, the zero-order hold and the gyro filter in the loop.

At hover the linearisation decouples per axis (DESIGN.md: diagonal inertia, every rotor's thrust and drag
moment lag alike), and the law multiplies its angular acceleration by the design inertia, so each rotational
axis is ``alpha -> motor lag tau -> w -> angle``, each horizontal axis adds ``angle -> (g) -> v -> x`` (the law's
``angle_des = a / g`` cancels g), and the vertical axis is ``a -> motor lag -> v -> z``. The law runs at
``rate_hz`` with ``d`` samples of computation delay; the plant is the exact zero-order-hold discretisation,
so every response below is exact for the linearisation (it is checked against the report's own cascade
analysis, a 12-state construction, in ``tests/test_cascade_design.py``).

Loops, inner first, each broken at the signal it hands on, with its inner loops closed and outer ones open:

* rate (roll, pitch, yaw): ``alpha = rate_p (w_des - y) + rate_i int(...) - rate_d dy/dt``, ``y`` the filtered gyro;
* attitude: ``w_des = kp_att (angle_des - angle)``, a P loop;
* position (x, y, z): ``a_des = kp e - kd v + ki int(e)``, D on the measured velocity.

The loop gain is linear in the loop's own gains. With the integral corner fixed at ``integral x crossover``,
``L(exp(j wc dt)) = -exp(j PM)`` is two real equations, linear in ``(kp, kd)``: one solve places the crossover
and the phase margin (a P loop places the crossover; its phase margin must then reach the target). If the
solve needs a negative D, the D is dropped and the P loop's larger margin stands. A placement counts only if
its gains are positive, the stage's sampled closed loop is stable, the loop crosses 1 once and its gain
margins reach ``min_gain_margin_db`` on both sides; when the target crossover fails, the highest crossover
that passes (searched downward) is named in the error.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
import types
from collections.abc import Callable, Mapping
from typing import Literal

import numpy as np

from quadctl.controllers.filters import lowpass2_coefficients
from quadctl.controllers.spec import AttitudeGains, CascadeDesign, LoopGains, LoopTarget, PDCascadeSpec
from quadctl.errors import ConfigError
from quadctl.linearize import zoh
from quadctl.plant import Quadrotor
from quadctl.resolvent import direct_responses

__all__ = ["AxisGains", "CascadePlacement", "LoopFigures", "axis_loop", "place_cascade"]

Stage = Literal["rate", "attitude", "position"]
_AXES = {"rate": ("roll", "pitch", "yaw"), "attitude": ("roll", "pitch", "yaw"), "position": ("x", "y", "z")}
# Where each stage is broken: the signal the loop hands to the next one in.
_BREAK = {"rate": "torque", "attitude": "rate_sp", "position": "acc_sp"}


@dataclasses.dataclass(frozen=True)
class AxisGains:
    """The gains of one axis of the cascade (zero where a loop is absent or open).

    ``rate_p`` [1/s], ``rate_i`` [1/s^2], ``rate_d`` [-] (on the filtered rate), ``kp_att`` [1/s] and the
    position loop's ``kp`` [1/s^2], ``kd`` [1/s], ``ki`` [1/s^3].
    """

    rate_p: float = 0.0
    rate_i: float = 0.0
    rate_d: float = 0.0
    kp_att: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    ki: float = 0.0


@dataclasses.dataclass(frozen=True)
class AxisModel:
    """One axis of the hover model, sampled: ``vertical`` (z) or rotational (with its horizontal axis).

    ``tau`` the motor time constant [s], ``dt`` the law's period [s], ``delay`` in samples, ``lowpass`` the
    gyro filter's (b0, b1, b2, a1, a2) or None.
    """

    vertical: bool
    tau: float
    dt: float
    delay: int
    lowpass: tuple[float, float, float, float, float] | None


@dataclasses.dataclass(frozen=True)
class LoopFigures:
    """One placed loop on one axis: what it was asked for and what its loop gain has.

    ``crossover`` [rad/s], ``phase_margin_deg``, ``gain_margin_lower_db`` (<= 0, None: no lower crossing),
    ``gain_margin_upper_db`` (>= 0, None: none), ``delay_margin_s``, ``stable`` (its stage closed, outer loops
    open), ``crossings`` (how many times |L| crosses 1).
    """

    loop: str
    axis: str
    target_crossover: float
    target_phase_margin_deg: float
    crossover: float
    phase_margin_deg: float
    gain_margin_lower_db: float | None
    gain_margin_upper_db: float | None
    delay_margin_s: float
    stable: bool
    crossings: int

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CascadePlacement:
    """The designed cascade: the spec with its gains, and each loop's figures.

    ``motor_time_constant`` [s] and ``delay_steps`` are what the loops were placed with.
    """

    spec: PDCascadeSpec
    loops: tuple[LoopFigures, ...]
    motor_time_constant: float
    delay_steps: int

    def to_dict(self) -> dict[str, object]:
        return {
            "motor_time_constant_s": self.motor_time_constant,
            "delay_steps": self.delay_steps,
            "loops": [f.to_dict() for f in self.loops],
        }

    def line(self) -> str:
        """One line per loop family for the report."""
        parts = []
        for stage in ("rate", "attitude", "position"):
            figs = [f for f in self.loops if f.loop == stage]
            parts.append(
                f"{stage} "
                + ", ".join(f"{f.axis} {f.crossover:.3g} rad/s PM {f.phase_margin_deg:.1f} deg" for f in figs)
            )
        return (
            f"cascade placed with the {1e3 * self.motor_time_constant:.0f} ms motor lag and {self.delay_steps} "
            f"sample(s) of delay: {'; '.join(parts)}"
        )


# --- the sampled axis: plant x law, with one loop broken -------------------------------------------------


@functools.lru_cache(maxsize=64)
def _plant(model: AxisModel) -> tuple[np.ndarray, np.ndarray, Mapping[str, int]]:
    """ZOH plant of the axis and its state indices (``m`` the lagged input, absent for ideal motors).

    Cached (read-only arrays): a placement evaluates hundreds of gains on the same few axis models, and the
    matrix exponential was a third of its time."""
    names = ["p", "v"] + ([] if model.vertical else ["th", "w"]) + (["m"] if model.tau > 0 else [])
    idx = {k: i for i, k in enumerate(names)}
    n = len(names)
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    chain = ["p", "v"] if model.vertical else ["p", "v", "th", "w"]
    for a, b in itertools.pairwise(chain):
        A[idx[a], idx[b]] = 1.0
    last = idx[chain[-1]]
    if model.tau > 0:
        A[last, idx["m"]] = 1.0
        A[idx["m"], idx["m"]] = -1.0 / model.tau
        B[idx["m"], 0] = 1.0 / model.tau
    else:
        B[last, 0] = 1.0
    Ad, Bd = zoh(A, B, model.dt)
    Ad.setflags(write=False)
    Bd.setflags(write=False)
    return Ad, Bd, types.MappingProxyType(idx)


def axis_loop(
    model: AxisModel, g: AxisGains, broken: Stage | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, int]]:
    """The sampled axis with the loop ``broken`` opened at its signal: ``x+ = A x + B w``, the loop's terms
    ``T x`` (rows: the signal's parts per gain, see below), and the state indices.

    Terms: rate ``[e_rate, int e_rate, -(y - y_last) / dt]`` (for rate_p, rate_i, rate_d), attitude
    ``[angle error]``, position ``[-p, -v, int(-p)]`` (kp, kd, ki); the broken signal is their gain-weighted
    sum. With ``broken=None``, ``A`` is the closed loop and ``B``, ``T`` are empty.
    """
    Ad, Bd, idx = _plant(model)
    names = list(idx)
    for j in range(model.delay):
        names.append(f"c{j}")
    if model.lowpass is not None and not model.vertical:
        names += ["f1", "f2"]
    if not model.vertical:
        names += ["last", "xr"]
    names.append("xp")
    ix = {k: i for i, k in enumerate(names)}
    N = len(names)

    def row() -> np.ndarray:
        return np.zeros(N + 1)  # the last column multiplies the injected w

    def unit(name: str) -> np.ndarray:
        r = row()
        r[ix[name]] = 1.0
        return r

    terms: list[np.ndarray] = []
    pos_terms = [-unit("p"), -unit("v"), unit("xp")]
    a_des = g.kp * pos_terms[0] + g.kd * pos_terms[1] + g.ki * pos_terms[2]
    if broken == "position":
        terms, a_des = pos_terms, _w(N)
    if model.vertical:
        u = a_des
        nxt_extra: dict[str, np.ndarray] = {}
    else:
        u, nxt_extra, terms = _rotational(model, g, broken, ix, unit, a_des, terms)
    return _assemble(model, Ad, Bd, ix, N, u, nxt_extra, terms, broken)


def _w(N: int) -> np.ndarray:
    r = np.zeros(N + 1)
    r[N] = 1.0
    return r


def _rotational(
    model: AxisModel,
    g: AxisGains,
    broken: Stage | None,
    ix: dict[str, int],
    unit: Callable[[str], np.ndarray],
    a_des: np.ndarray,
    terms: list[np.ndarray],
) -> tuple[np.ndarray, dict[str, np.ndarray], list[np.ndarray]]:
    """The attitude and rate loops of a rotational axis: its command and its filter and integrator updates."""
    e_ang = a_des - unit("th")
    w_des = g.kp_att * e_ang
    if broken == "attitude":
        terms, w_des = [e_ang], _w(len(ix))
    y = unit("w")
    nxt: dict[str, np.ndarray] = {}
    if model.lowpass is not None:
        b0, b1, b2, a1, a2 = model.lowpass
        y = b0 * unit("w") + (b1 - b0 * a1) * unit("f1") + (b2 - b0 * a2) * unit("f2")
        nxt["f1"] = unit("w") - a1 * unit("f1") - a2 * unit("f2")
        nxt["f2"] = unit("f1")
    e_rate = w_des - y
    rate_terms = [e_rate, unit("xr"), -(y - unit("last")) / model.dt]
    alpha = g.rate_p * rate_terms[0] + g.rate_i * rate_terms[1] + g.rate_d * rate_terms[2]
    if broken == "rate":
        terms, alpha = rate_terms, _w(len(ix))
    nxt["last"] = y
    nxt["xr"] = unit("xr") + model.dt * e_rate
    return alpha, nxt, terms


def _assemble(
    model: AxisModel,
    Ad: np.ndarray,
    Bd: np.ndarray,
    ix: dict[str, int],
    N: int,
    u: np.ndarray,
    nxt_extra: dict[str, np.ndarray],
    terms: list[np.ndarray],
    broken: Stage | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, int]]:
    """``(A, B, T)`` of one sample from the command ``u`` and the law's state updates (rows over x and w)."""
    M = np.zeros((N, N + 1))
    n = Ad.shape[0]
    applied = u if model.delay == 0 else np.eye(N + 1)[ix[f"c{model.delay - 1}"]]
    M[:n, :n] = Ad
    M[:n] += np.outer(Bd[:, 0], applied)
    if model.delay:
        M[ix["c0"]] = u
        for j in range(1, model.delay):
            M[ix[f"c{j}"], ix[f"c{j - 1}"]] = 1.0
    for name, r in nxt_extra.items():
        M[ix[name]] = r
    M[ix["xp"]] = np.eye(N + 1)[ix["xp"]] - model.dt * np.eye(N + 1)[ix["p"]]
    A, B = M[:, :N], M[:, N:]
    T = np.array(terms)[:, :N] if terms else np.zeros((0, N))
    if broken is None:
        B, T = np.zeros((N, 0)), np.zeros((0, N))
    return A, B, T, ix


# --- the stage's states, its response and its figures ------------------------------------------------------


def _stage_states(ix: dict[str, int], stage: Stage, vertical: bool) -> np.ndarray:
    """The states a stage moves with its outer loops open (the rest never feed back into them)."""
    drop = {"rate": ("p", "v", "th", "xp"), "attitude": ("p", "v", "xp"), "position": ()}[stage]
    return np.array([i for k, i in ix.items() if k not in drop])


def _responses(model: AxisModel, g: AxisGains, stage: Stage, w: np.ndarray) -> np.ndarray:
    """Each term's loop response ``-T (zI - A)^-1 B`` at ``w`` [rad/s]: shape (terms, len(w))."""
    A, B, T, ix = axis_loop(model, g, stage)
    k = _stage_states(ix, stage, model.vertical)
    return direct_responses(A[np.ix_(k, k)], B[k], T[:, k], model.dt, w)


def _stable(model: AxisModel, g: AxisGains, stage: Stage) -> bool:
    A, _, _, ix = axis_loop(model, g, None)
    k = _stage_states(ix, stage, model.vertical)
    # An integrator with no gain feeds nothing back: its mode at z = 1 is not the loop's.
    unused = {ix[n] for n, gain in (("xr", g.rate_i), ("xp", g.ki)) if n in ix and gain == 0}
    k = np.array([i for i in k if i not in unused])
    return bool(np.abs(np.linalg.eigvals(A[np.ix_(k, k)])).max() < 1.0 - 1e-9)


def _crossings(w: np.ndarray, L: np.ndarray) -> tuple[list[float], list[float]]:
    """Gain crossovers [rad/s] and gain-margin factors ``1 / |L|`` where L crosses the negative real axis."""
    mag = np.log(np.abs(L))
    wc = [
        float(w[i] - mag[i] * (w[i + 1] - w[i]) / (mag[i + 1] - mag[i]))
        for i in range(len(w) - 1)
        if mag[i] == 0 or mag[i] * mag[i + 1] < 0
    ]
    im = L.imag
    gms = []
    for i in range(len(w) - 1):
        if im[i] * im[i + 1] < 0 and L[i].real < 0:
            f = im[i] / (im[i] - im[i + 1])
            gms.append(1.0 / abs(L[i] + f * (L[i + 1] - L[i])))
    return wc, gms


def _figures(
    model: AxisModel, g: AxisGains, stage: Stage, axis: str, target: LoopTarget, wc_target: float
) -> LoopFigures:
    """The loop's crossover, margins and stability on a dense grid up to the Nyquist frequency."""
    nyq = math.pi / model.dt
    w = np.geomspace(wc_target * 1e-3, nyq * (1 - 1e-6), 2000)
    L = _loop(model, g, stage, w)
    wcs, gms = _crossings(w, L)
    at = int(np.argmin([abs(math.log(c / wc_target)) for c in wcs])) if wcs else -1
    wc = wcs[at] if wcs else math.nan
    if wcs:  # the crossover itself, to round-off: a root of log|L| inside its grid bracket
        from scipy.optimize import brentq  # only for a design (import time: tests/test_pipeline.py)

        lo, hi = w[w <= wc].max(initial=w[0]), w[w >= wc].min(initial=w[-1])

        def log_gain(x: float) -> float:
            return math.log(abs(_loop(model, g, stage, np.array([x]))[0]))

        if lo < hi and log_gain(lo) * log_gain(hi) < 0:
            wc = float(brentq(log_gain, lo, hi, xtol=1e-13 * wc, rtol=1e-14))
        Lc = _loop(model, g, stage, np.array([wc]))[0]
        pm = math.degrees(math.pi + math.atan2(Lc.imag, Lc.real)) % 360.0
        pm = pm - 360.0 if pm > 180.0 else pm
    else:
        pm = math.inf
    db = [20 * math.log10(x) for x in gms]
    lower = max((d for d in db if d < 0), default=None)
    upper = min((d for d in db if d > 0), default=None)
    return LoopFigures(
        stage,
        axis,
        wc_target,
        target.phase_margin_deg,
        wc,
        pm,
        lower,
        upper,
        math.radians(pm) / wc if wcs else math.inf,
        _stable(model, g, stage),
        len(wcs),
    )


def _loop(model: AxisModel, g: AxisGains, stage: Stage, w: np.ndarray) -> np.ndarray:
    """The loop gain of ``stage`` with ``g``'s gains of that stage."""
    weights = {
        "rate": (g.rate_p, g.rate_i, g.rate_d),
        "attitude": (g.kp_att,),
        "position": (g.kp, g.kd, g.ki),
    }[stage]
    return np.asarray(weights) @ _responses(model, g, stage, w)


# --- placement --------------------------------------------------------------------------------------------


def _with(g: AxisGains, stage: Stage, p: float, d: float, i: float) -> AxisGains:
    if stage == "rate":
        return dataclasses.replace(g, rate_p=p, rate_i=i, rate_d=d)
    if stage == "attitude":
        return dataclasses.replace(g, kp_att=p)
    return dataclasses.replace(g, kp=p, kd=d, ki=i)


def _solve(model: AxisModel, g: AxisGains, stage: Stage, wc: float, target: LoopTarget) -> AxisGains | None:
    """The stage's gains that put the crossover at ``wc`` with the target phase margin (None: no positive P)."""
    R = _responses(model, g, stage, np.array([wc]))[:, 0]
    goal = -complex(math.cos(math.radians(target.phase_margin_deg)), math.sin(math.radians(target.phase_margin_deg)))
    wi = target.integral * wc
    if stage == "attitude":
        return _with(g, stage, 1.0 / abs(R[0]), 0.0, 0.0)
    a = R[0] + wi * R[2 if stage == "position" else 1]  # the P term with its integral (ki = kp wi)
    b = R[1 if stage == "position" else 2]  # the D term
    M = np.array([[a.real, b.real], [a.imag, b.imag]])
    try:
        kp, kd = np.linalg.solve(M, [goal.real, goal.imag])
    except np.linalg.LinAlgError:
        return None
    if kd < 0:  # less phase needed than P gives: P alone, with more margin
        kp, kd = 1.0 / abs(a), 0.0
    if kp <= 0:
        return None
    return _with(g, stage, kp, kd, kp * wi)


def _passes(f: LoopFigures, target: LoopTarget, min_gm: float) -> bool:
    return (
        f.stable
        and f.crossings == 1
        and f.phase_margin_deg >= target.phase_margin_deg - 1e-6
        and (f.gain_margin_lower_db is None or f.gain_margin_lower_db <= -min_gm)
        and (f.gain_margin_upper_db is None or f.gain_margin_upper_db >= min_gm)
    )


def _place_loop(
    model: AxisModel, g: AxisGains, stage: Stage, i: int, design: CascadeDesign, path: str
) -> tuple[AxisGains, LoopFigures]:
    """Place loop ``stage`` of axis ``i`` at its target crossover, or raise naming the highest that meets it."""
    target: LoopTarget = getattr(design, stage)
    wc, min_gm, axis = target.crossover[i], design.min_gain_margin_db, _AXES[stage][i]
    placed = _solve(model, g, stage, wc, target)
    if placed is not None:
        fig = _figures(model, placed, stage, axis, target, wc)
        if _passes(fig, target, min_gm):
            return placed, fig
    best = None
    for w in np.geomspace(wc, wc / 100, 120)[1:]:
        cand = _solve(model, g, stage, float(w), target)
        if cand is not None and _passes(_figures(model, cand, stage, axis, target, float(w)), target, min_gm):
            best = float(w)
            break
    lag = f"the {1e3 * model.tau:.0f} ms motor lag, {model.delay} sample(s) of delay at {1 / model.dt:g} Hz"
    reach = (
        f"the highest crossover that meets them is {best:.3g} rad/s"
        if best is not None
        else f"no crossover down to {wc / 100:.3g} rad/s meets them"
    )
    raise ConfigError(
        path,
        f"the {stage} loop ({axis}) cannot cross over at {wc:g} rad/s with PM {target.phase_margin_deg:g} deg and "
        f"{min_gm:g} dB of gain margin with {lag}: {reach}",
        wc,
    )


def place_cascade(plant: Quadrotor, spec: PDCascadeSpec, delay_steps: int, *, path: str) -> CascadePlacement:
    """Place the cascade's loops for ``spec.design`` on ``plant`` (its motor lag) with ``delay_steps``.

    Raises
    ------
    ConfigError
        A target no gains meet (naming the loop's crossover field and the best crossover reached).
    """
    d = spec.design
    assert d is not None and spec.rate_hz is not None  # the spec's validator
    lp = None if spec.gyro_cutoff_hz is None else lowpass2_coefficients(spec.rate_hz, spec.gyro_cutoff_hz)
    tau = plant.vehicle.motor_time_constant
    base = {"dt": 1.0 / spec.rate_hz, "delay": int(delay_steps), "tau": tau}
    rot = AxisModel(vertical=False, lowpass=lp, **base)  # type: ignore[arg-type]
    vert = AxisModel(vertical=True, lowpass=None, **base)  # type: ignore[arg-type]
    gains, figures = [AxisGains(), AxisGains(), AxisGains()], []
    inner: tuple[Stage, ...] = ("rate", "attitude")
    for stage in inner:  # roll, pitch, yaw
        for i in range(3):
            gains[i], fig = _place_loop(rot, gains[i], stage, i, d, f"{path}.{stage}.crossover")
            figures.append(fig)
    # x is flown by pitch and y by roll (DESIGN.md's frames); z by the collective thrust.
    for i, model, on in ((0, rot, gains[1]), (1, rot, gains[0]), (2, vert, AxisGains())):
        placed, fig = _place_loop(model, on, "position", i, d, f"{path}.position.crossover")
        gains[i] = dataclasses.replace(gains[i], kp=placed.kp, kd=placed.kd, ki=placed.ki)
        figures.append(fig)
    return CascadePlacement(_resolved(spec, gains), tuple(figures), tau, int(delay_steps))


def _resolved(spec: PDCascadeSpec, axes: list[AxisGains]) -> PDCascadeSpec:
    """The spec with the placed gains (split mode) in place of the design.

    The vertical axis's position gains were placed on the vertical model; x and y's on their rotational axes.
    """

    def three(name: str) -> tuple[float, float, float]:
        return (float(getattr(axes[0], name)), float(getattr(axes[1], name)), float(getattr(axes[2], name)))

    position = LoopGains(kp=three("kp"), kd=three("kd"), ki=three("ki"))
    attitude = AttitudeGains(
        mode="split", kp=three("kp_att"), rate_p=three("rate_p"), rate_i=three("rate_i"), rate_d=three("rate_d")
    )
    return spec.model_copy(update={"position": position, "attitude": attitude, "design": None})
