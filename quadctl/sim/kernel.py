"""Compiled fixed-step integrator of the quaternion rigid-body model (numba).

This is the simulator's hot loop: RK4 on the 13-state ``[r, q, v, w]`` with
rotor speeds integrated exactly (first-order lag with a held command is an
exponential), external disturbances, status checks and recording, for a batch
of N vehicles with their own parameters. The equations are those of
:meth:`quadctl.plant.Quadrotor.dynamics_quat`, written here as scalar loops so
numba can compile them; ``tests/test_sim.py`` checks the two agree to 1e-12.
"""

from __future__ import annotations

import math
import types
from typing import Any

import numpy as np

from quadctl._numba import compiled, leaf
from quadctl.controllers.compiled import LAW_CRAZYFLIE, LAW_PX4, LAW_SCRATCH, law_step, linear_law_step

__all__ = [
    "PARAM_LEN",
    "pack_params",
    "advance",
    "reduce_sample",
    "new_tallies",
    "TALLY_LEN",
    "fly",
    "fly_stack",
    "flight_kernel",
    "profile",
    "derivative",
    "STATUS_OK",
    "STATUS_DIVERGED",
    "STATUS_CRASHED",
    "STATUS_CONTROLLER",
    "STATUS_SATURATED",
]

STATUS_OK, STATUS_DIVERGED, STATUS_CRASHED, STATUS_CONTROLLER, STATUS_SATURATED = 0, 1, 2, 3, 4
Arr = np.ndarray
_EDGE = 1e-9  # s
# Parameter vector: m, g, kF, w_min, w_max, tau, I (9), I^-1 (9), then the 4 x n mixer row-major.
_HEAD = 24
#: A run's tallies over its recorded samples (:func:`reduce_sample`): saturated samples, smallest tilt
#: cosine, peak thrust [N], samples with a rotor at a thrust limit, position at the last one (3) [m].
TALLY_LEN = 7


def PARAM_LEN(n_rotors: int) -> int:
    """Length of one vehicle's packed parameter vector."""
    return _HEAD + 4 * n_rotors


def pack_params(vehicle: Any) -> np.ndarray:
    """Packed parameter vector (``PARAM_LEN(n)``,) of a :class:`~quadctl.vehicle.Vehicle`."""
    head = [
        vehicle.mass,
        vehicle.gravity,
        vehicle.k_thrust,
        vehicle.rotor_speed_min,
        vehicle.rotor_speed_max,
        vehicle.motor_time_constant,
    ]
    return np.concatenate([head, vehicle.inertia.ravel(), vehicle.inertia_inv.ravel(), vehicle.mixer.ravel()])


@leaf
def profile(D: np.ndarray, k: int, t: float) -> float:
    """Scale factor of row ``k`` of the encoded disturbance table ``D`` at time t (see
    :mod:`quadctl.sim.disturbances`)."""
    kind, start, end = int(D[k, 0]), D[k, 6], D[k, 7]
    # Switching times are matched to 1 ns so an edge that falls on a step boundary is seen by the
    # whole step, whatever the rounding of t0 + k dt.
    if t < start - _EDGE:
        return 0.0
    if kind == 1:
        return min(max((t - start) / (end - start), 0.0), 1.0)
    if t >= end - _EDGE:
        return 0.0
    if kind == 0:
        return 1.0
    if kind == 2:
        return math.sin(2.0 * math.pi * D[k, 8] * (t - start) + D[k, 9])
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - start) / (end - start)))


@leaf(inline=True)
def derivative(s: np.ndarray, F: np.ndarray, t: float, p: np.ndarray, D: np.ndarray, out: np.ndarray) -> None:
    """13-state derivative into ``out`` for applied rotor thrusts F [N] at time t [s]."""
    n = F.shape[0]
    m, g = p[0], p[1]
    qw, qx, qy, qz = s[3], s[4], s[5], s[6]
    # The rotation of the normalised quaternion, its 1 / |q|^2 folded into one factor: no square root and
    # one division (an RK4 stage's quaternion is off the unit sphere): a batch flight's physics took 19 % less.
    k = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    r00 = 1 - k * (qy * qy + qz * qz)
    r01 = k * (qx * qy - qw * qz)
    r02 = k * (qx * qz + qw * qy)
    r10 = k * (qx * qy + qw * qz)
    r11 = 1 - k * (qx * qx + qz * qz)
    r12 = k * (qy * qz - qw * qx)
    r20 = k * (qx * qz - qw * qy)
    r21 = k * (qy * qz + qw * qx)
    r22 = 1 - k * (qx * qx + qy * qy)
    u0 = 0.0
    u1 = 0.0
    u2 = 0.0
    u3 = 0.0
    for i in range(n):
        u0 += p[_HEAD + i] * F[i]
        u1 += p[_HEAD + n + i] * F[i]
        u2 += p[_HEAD + 2 * n + i] * F[i]
        u3 += p[_HEAD + 3 * n + i] * F[i]
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for j in range(D.shape[0]):
        sc = profile(D, j, t)
        if sc == 0.0:
            continue
        vx, vy, vz = D[j, 3] * sc, D[j, 4] * sc, D[j, 5] * sc
        is_torque = D[j, 1] != 0.0
        is_body = D[j, 2] != 0.0
        if is_torque:
            if is_body:
                tx += vx
                ty += vy
                tz += vz
            else:  # world torque into the body frame: R^T v
                tx += r00 * vx + r10 * vy + r20 * vz
                ty += r01 * vx + r11 * vy + r21 * vz
                tz += r02 * vx + r12 * vy + r22 * vz
        else:
            if is_body:  # body force into the world frame: R v
                fx += r00 * vx + r01 * vy + r02 * vz
                fy += r10 * vx + r11 * vy + r12 * vz
                fz += r20 * vx + r21 * vy + r22 * vz
            else:
                fx += vx
                fy += vy
                fz += vz
    out[0] = s[7]
    out[1] = s[8]
    out[2] = s[9]
    wx, wy, wz = s[10], s[11], s[12]
    out[3] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[4] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[5] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[6] = 0.5 * (qw * wz + qx * wy - qy * wx)
    im = 1.0 / m
    out[7] = (r02 * u0 + fx) * im
    out[8] = (r12 * u0 + fy) * im
    out[9] = (r22 * u0 + fz) * im - g
    # I w and the gyroscopic moment w x I w.
    hx = p[6] * wx + p[7] * wy + p[8] * wz
    hy = p[9] * wx + p[10] * wy + p[11] * wz
    hz = p[12] * wx + p[13] * wy + p[14] * wz
    mx = u1 - (wy * hz - wz * hy) + tx
    my = u2 - (wz * hx - wx * hz) + ty
    mz = u3 - (wx * hy - wy * hx) + tz
    out[10] = p[15] * mx + p[16] * my + p[17] * mz
    out[11] = p[18] * mx + p[19] * my + p[20] * mz
    out[12] = p[21] * mx + p[22] * my + p[23] * mz


@leaf
def _decay(tau: float, dt: float) -> float:
    """``exp(-dt / tau)``, the part of a first-order motor's distance to its command left after dt [s];
    -1 flags ideal motors (``tau <= 0``: at the command at once)."""
    return math.exp(-dt / tau) if tau > 0.0 else -1.0


@leaf
def _toward(w0: float, wc: float, decay: float) -> float:
    """The speed from w0 toward the held command wc with ``decay`` (:func:`_decay`) of the gap left."""
    if decay < 0.0:
        return wc
    return wc + (w0 - wc) * decay


@leaf
def decays(tau: float, dt: float, dec: Arr) -> None:
    """The motor's decays (:func:`_decay`) over an RK4 step's stages, 0, dt / 2 and dt [s], into ``dec``
    (3,): once per vehicle rather than three exponentials per rotor per step (14 % of the default's
    batch flight) or per controller sample (a further 2-4 %, 2026-12-21)."""
    dec[0], dec[1], dec[2] = _decay(tau, 0.0), _decay(tau, 0.5 * dt), _decay(tau, dt)


@leaf
def _euler(s: np.ndarray, x: np.ndarray) -> None:
    """12-state (Z-X-Y angles) of a 13-state into x."""
    qw, qx, qy, qz = s[3], s[4], s[5], s[6]
    r01 = 2 * (qx * qy - qw * qz)
    r11 = 1 - 2 * (qx * qx + qz * qz)
    r20 = 2 * (qx * qz - qw * qy)
    r21 = 2 * (qy * qz + qw * qx)
    r22 = 1 - 2 * (qx * qx + qy * qy)
    x[0] = s[0]
    x[1] = s[1]
    x[2] = s[2]
    x[3] = math.asin(min(1.0, max(-1.0, r21)))
    if r20 * r20 + r22 * r22 < 1e-24:  # gimbal lock (hypot < 1e-12): keep psi from R[1,0], R[0,0]
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r10 = 2 * (qx * qy + qw * qz)
        x[4] = 0.0
        x[5] = math.atan2(r10, r00)
    else:
        x[4] = math.atan2(-r20, r22)
        x[5] = math.atan2(-r01, r11)
    for k in range(6):
        x[6 + k] = s[7 + k]


@compiled
def scratch(n: int) -> tuple[Arr, Arr, Arr, Arr, Arr, Arr, Arr, Arr, Arr]:
    """Scratch arrays of one vehicle's interval: the four RK4 stages and the stage state (13,), the
    thrusts, held speed commands and applied thrusts (n,), and an Euler 12-state."""
    return (
        np.empty(13), np.empty(13), np.empty(13), np.empty(13), np.empty(13), np.empty(n), np.empty(n),
        np.empty(n), np.empty(12),
    )  # fmt: skip


@leaf
def _interval(
    j: int, s: Arr, w: Arr, cmd: Arr, t0: float, dt: float, nsteps: int, p: Arr, D: Arr, lim: Arr, status: Arr,
    event_t: Arr, rec_x: Arr, rec_q: Arr, rec_w: Arr, rec_f: Arr, rec_cmd: Arr, tally: Arr, k0: int, stride: int,
    k1: Arr, k2: Arr, k3: Arr, k4: Arr, tmp: Arr, F: Arr, wc: Arr, fap: Arr, xe: Arr, dec: Arr,
) -> None:  # fmt: skip
    """Advance vehicle j (state ``s`` (13,), rotor speeds ``w`` (n,), parameters ``p``, bounds ``lim``, all
    its own rows, updated in place) by ``nsteps`` RK4 steps of ``dt`` from ``t0`` with the held thrust
    command ``cmd`` (n,); its status, event time, recordings and tallies (:func:`reduce_sample`) are row
    ``j`` of those arrays. It records ``lim[8]`` samples a run, of which the ``rec_*`` buffers keep the
    first ``rec_x.shape[1]`` (all, or only the first for a caller that keeps none): every one is tallied.

    The rows come in as arrays of their own (copied once per vehicle by :func:`fly`, where a row view
    taken per sample would be reference counted) and the scratch (``k1`` .. ``xe``, from
    :func:`scratch`) is allocated once by the caller: this runs once per controller sample. ``dec``
    holds the motor's decays over 0, dt / 2 and dt (:func:`decays`, once per vehicle). On return ``xe``
    holds the Euler 12-state of the final state.
    """
    n = w.shape[0]
    kF, wmin, wmax = p[2], p[3], p[4]
    fmin, fmax = kF * (wmin * wmin), kF * (wmax * wmax)
    for i in range(n):
        c = min(max(cmd[i], fmin), fmax)
        wc[i] = math.sqrt(c / kF)
    e0, e_half, e_full = dec[0], dec[1], dec[2]
    fresh = False
    for k in range(nsteps):
        t = t0 + k * dt
        for i in range(n):
            F[i] = kF * _toward(w[i], wc[i], e0) ** 2
        derivative(s, F, t, p, D, k1)
        for i in range(n):
            F[i] = kF * _toward(w[i], wc[i], e_half) ** 2
        for q in range(13):
            tmp[q] = s[q] + 0.5 * dt * k1[q]
        derivative(tmp, F, t + 0.5 * dt, p, D, k2)
        for q in range(13):
            tmp[q] = s[q] + 0.5 * dt * k2[q]
        derivative(tmp, F, t + 0.5 * dt, p, D, k3)
        for i in range(n):
            w[i] = _toward(w[i], wc[i], e_full)
            F[i] = kF * w[i] ** 2
            fap[i] = F[i]
        for q in range(13):
            tmp[q] = s[q] + dt * k3[q]
        # Last stage just inside the step: an edge exactly at t + dt belongs to the next step.
        derivative(tmp, F, t + dt - 2.0 * _EDGE, p, D, k4)
        for q in range(13):
            s[q] = s[q] + dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        nq = math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5] + s[6] * s[6])
        for q in range(3, 7):
            s[q] = s[q] / nq
        # Status: non-finite or out of bounds is divergence; below the ground plane a crash.
        finite = True
        for q in range(13):
            if not math.isfinite(s[q]):
                finite = False
        dpos = math.sqrt((s[0] - lim[5]) ** 2 + (s[1] - lim[6]) ** 2 + (s[2] - lim[7]) ** 2)
        vel = math.sqrt(s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
        rate = math.sqrt(s[10] ** 2 + s[11] ** 2 + s[12] ** 2)
        tnext = t0 + (k + 1) * dt
        if not finite or dpos > lim[0] or vel > lim[1] or rate > lim[2]:
            status[j] = STATUS_DIVERGED
            event_t[j] = tnext
        elif lim[4] != 0.0 and s[2] < lim[3]:
            status[j] = STATUS_CRASHED
            event_t[j] = tnext
        g = k0 + k + 1
        fresh = False
        if g % stride == 0 or status[j] != 0:
            r = g // stride if g % stride == 0 else g // stride + 1
            if r < lim[8]:
                if r < rec_x.shape[1]:
                    _euler(s, xe)
                    fresh = True
                    for q in range(12):
                        rec_x[j, r, q] = xe[q]
                    for q in range(4):
                        rec_q[j, r, q] = s[3 + q]
                    for i in range(n):
                        rec_w[j, r, i] = w[i]
                        rec_f[j, r, i] = fap[i]
                        rec_cmd[j, r, i] = cmd[i]
                reduce_sample(j, s, fap, cmd, fmin, fmax, tally)
        if status[j] != 0:
            break
    # On return xe holds the Euler 12-state of where the interval ended (the next measurement).
    if not fresh:
        _euler(s, xe)


@leaf
def reduce_sample(j: int, s: Arr, thrust: Arr, cmd: Arr, fmin: float, fmax: float, tally: Arr) -> None:
    """Tally one recorded sample of run j (state ``s`` (13,), applied and commanded thrusts ``thrust``,
    ``cmd`` (n,) [N], rotor limits ``fmin``, ``fmax`` [N]) into ``tally[j]`` (:data:`TALLY_LEN`): a
    saturated sample (a rotor at, or commanded to or beyond, a thrust limit, within 1e-9 of it: the test of
    :func:`quadctl.metrics.saturated_fraction`), the tilt's cosine (``tilt_angle``'s clipped ``R[2, 2]``), the
    thrust's peak, a rotor at a limit (:func:`~quadctl.metrics.limit_fraction`'s test) and the position:
    the figures a sweep reads off a run's recording, without keeping it (:func:`new_tallies`)."""
    tally[j, 1] = min(tally[j, 1], min(max(1.0 - 2.0 * (s[4] ** 2 + s[5] ** 2), -1.0), 1.0))
    # One pass over the rotors for both tests: at a limit, and (the rotor or its command) saturated.
    tol = 1e-9 * fmax
    top, hi, lo = tally[j, 2], fmax - tol, fmin + tol
    at_limit = False
    saturated = False
    for i in range(thrust.shape[0]):
        top = max(top, thrust[i])
        if thrust[i] >= hi or thrust[i] <= lo:
            at_limit = True
        elif cmd[i] >= hi or cmd[i] <= lo:
            saturated = True
    tally[j, 2] = top
    if at_limit or saturated:
        tally[j, 0] += 1.0
    if at_limit:
        tally[j, 3] += 1.0
    for q in range(3):
        tally[j, 4 + q] = s[q]


def new_tallies(runs: int) -> np.ndarray:
    """Tallies (runs, :data:`TALLY_LEN`) before a run's first sample: none saturated, no tilt, no thrust."""
    tally = np.zeros((runs, TALLY_LEN))
    tally[:, 1] = np.inf
    tally[:, 2] = -np.inf
    return tally


@leaf
def start_motors(
    j: int, s: Arr, w: Arr, trim: Arr, cmd: Arr, p: Arr, rec_w: Arr, rec_f: Arr, rec_cmd: Arr, tally: Arr, F: Arr
) -> None:
    """Motor speeds ``w`` (n,) of vehicle j (parameters ``p``, state ``s`` (13,)) at t = 0: steady state at
    the trim thrusts ``trim`` (n,) (saturated); recorded at 0 with the first command ``cmd`` (n,), and
    tallied (:func:`reduce_sample`; ``F`` (n,): scratch)."""
    kF, wmin, wmax = p[2], p[3], p[4]
    fmin, fmax = kF * (wmin * wmin), kF * (wmax * wmax)
    for i in range(w.shape[0]):
        c = min(max(trim[i], fmin), fmax)
        w[i] = math.sqrt(c / kF)
        F[i] = kF * w[i] ** 2
        rec_w[j, 0, i] = w[i]
        rec_f[j, 0, i] = F[i]
        rec_cmd[j, 0, i] = cmd[i]
    reduce_sample(j, s, F, cmd, fmin, fmax, tally)


@compiled
def advance(
    S: Arr, W: Arr, cmd: Arr, t0: float, dt: float, nsteps: int, P: Arr, D: Arr, limits: Arr, status: Arr,
    event_t: Arr, X: Arr, rec_x: Arr, rec_q: Arr, rec_w: Arr, rec_f: Arr, rec_cmd: Arr, tally: Arr, k0: int,
    stride: int,
) -> None:  # fmt: skip
    """Advance N vehicles by ``nsteps`` RK4 steps of ``dt`` from time ``t0`` with held thrust commands.

    Parameters
    ----------
    S : (N, 13) state, updated in place.          W : (N, n) rotor speeds [rad/s], in place.
    cmd : (N, n) commanded thrusts [N] (clipped to the rotor limits here).
    P : (N, PARAM_LEN) parameters.                 D : (d, 10) disturbance table.
    limits : (N, 9) per run: [pos_bound, vel_bound, rate_bound, ground_z, ground_on, x_ref, y_ref, z_ref,
        recorded samples (the ``rec_*`` buffers keep the first ``rec_x.shape[1]`` of them)].
    status : (N,) int, 0 ok / 1 diverged / 2 crashed; runs already ended are skipped.
    event_t : (N,) time of the status change [s].   X : (N, 12) latest Euler state, written.
    rec_* : recordings (N, K, .) written at global steps k0+k+1 that are multiples of ``stride``.
    tally : (N, TALLY_LEN) each run's recorded samples tallied (:func:`reduce_sample`), folded on.
    """
    n = W.shape[1]
    k1, k2, k3, k4, tmp, F, wc, fap, xe = scratch(n)
    s, w, u, dec = np.empty(13), np.empty(n), np.empty(n), np.empty(3)
    p, lim = np.empty(P.shape[1]), np.empty(limits.shape[1])
    for j in range(S.shape[0]):
        if status[j] != 0:
            continue
        _load(j, S, W, P, limits, s, w, p, lim)
        decays(p[5], dt, dec)
        for i in range(n):
            u[i] = cmd[j, i]
        _interval(
            j, s, w, u, t0, dt, nsteps, p, D, lim, status, event_t, rec_x, rec_q, rec_w, rec_f, rec_cmd, tally, k0,
            stride, k1, k2, k3, k4, tmp, F, wc, fap, xe, dec,
        )  # fmt: skip
        _store(j, s, w, S, W, X, xe)


@leaf
def _load(j: int, S: Arr, W: Arr, P: Arr, limits: Arr, s: Arr, w: Arr, p: Arr, lim: Arr) -> None:
    """Copy vehicle j's rows into the arrays its intervals work on."""
    for q in range(13):
        s[q] = S[j, q]
    for i in range(w.shape[0]):
        w[i] = W[j, i]
    for q in range(p.shape[0]):
        p[q] = P[j, q]
    for q in range(lim.shape[0]):
        lim[q] = limits[j, q]


@leaf
def _store(j: int, s: Arr, w: Arr, S: Arr, W: Arr, X: Arr, xe: Arr) -> None:
    """Write vehicle j's state and rotor speeds back, with its Euler 12-state into ``X``."""
    for q in range(13):
        S[j, q] = s[q]
    for i in range(w.shape[0]):
        W[j, i] = w[i]
    _euler(s, xe)
    for q in range(12):
        X[j, q] = xe[q]


def _fly(
    S: Arr, W: Arr, X: Arr, P: Arr, D: Arr, limits: Arr, status: Arr, event_t: Arr, rec_x: Arr, rec_q: Arr,
    rec_w: Arr, rec_f: Arr, rec_cmd: Arr, tally: Arr, kind: int, params: Arr, cstate: Arr, queue: Arr, delay: int,
    c0: int, c1: int, sub: int, dt: float, stride: int, noise: Arr, trim: Arr, total: int,
) -> None:  # fmt: skip
    """Fly N vehicles through controller samples ``c0 .. c1 - 1`` with a compiled law in the loop
    (compiled as :data:`fly` and :data:`fly_stack`, see :func:`flight_kernel`).

    The same sequence as the Python path, sample for sample: measure (state plus ``noise[j, c - c0]``),
    the law's command, the ``delay``-sample FIFO ``queue`` (N, delay, n), then ``sub`` physics steps.
    Motors and the FIFO start at the trim thrusts ``trim`` (N, n); the run ends after ``total``
    physics steps (the last sample's interval may be shorter). ``cstate`` (N, STATE_LEN) holds each
    run's law state; ``tally`` is :func:`advance`'s.
    """
    n = W.shape[1]
    meas = np.empty(12)
    cmd = np.empty(n)
    applied = np.empty(n)
    tr = np.empty(n)
    law_work = np.empty(LAW_SCRATCH + n)
    k1, k2, k3, k4, tmp, F, wc, fap, xe = scratch(n)
    s, w, dec = np.empty(13), np.empty(n), np.empty(3)
    p, lim, cst = np.empty(P.shape[1]), np.empty(limits.shape[1]), np.empty(cstate.shape[1])
    noisy = noise.shape[1] > 0
    for j in range(S.shape[0]):
        if status[j] != 0:
            continue
        _load(j, S, W, P, limits, s, w, p, lim)
        decays(p[5], dt, dec)
        for q in range(cst.shape[0]):
            cst[q] = cstate[j, q]
        for q in range(12):
            xe[q] = X[j, q]
        for c in range(c0, c1):
            t = c * sub * dt
            for q in range(12):
                meas[q] = xe[q] + noise[j, c - c0, q] if noisy else xe[q]
            law_step(kind, params, cst, t, meas, cmd, law_work)
            finite = True
            for i in range(n):
                if not math.isfinite(cmd[i]):
                    finite = False
                    cmd[i] = 0.0
            if c == 0:
                for i in range(n):
                    tr[i] = trim[j, i]
                start_motors(j, s, w, tr, cmd, p, rec_w, rec_f, rec_cmd, tally, F)
                for k in range(delay):
                    for i in range(n):
                        queue[j, k, i] = tr[i]
            if not finite:
                status[j] = STATUS_CONTROLLER
                event_t[j] = t
                break
            if delay > 0:
                slot = c % delay
                for i in range(n):
                    applied[i] = queue[j, slot, i]
                    queue[j, slot, i] = cmd[i]
            else:
                for i in range(n):
                    applied[i] = cmd[i]
            _interval(
                j, s, w, applied, t, dt, min(sub, total - c * sub), p, D, lim, status, event_t, rec_x, rec_q,
                rec_w, rec_f, rec_cmd, tally, c * sub, stride, k1, k2, k3, k4, tmp, F, wc, fap, xe, dec,
            )  # fmt: skip
            # xe is now the measured state of the next sample: where this interval ended.
            if status[j] != 0:
                break
        _store(j, s, w, S, W, X, xe)
        for q in range(cst.shape[0]):
            cstate[j, q] = cst[q]


def _with_law(fn: Any, name: str, law: Any) -> Any:
    """``fn`` as its own function ``name`` whose ``law_step`` is ``law``: one source, two kernels (numba
    binds a kernel's globals when it compiles, and caches each function under its own name)."""
    out = types.FunctionType(fn.__code__, {**fn.__globals__, "law_step": law}, name, fn.__defaults__)
    out.__qualname__, out.__doc__, out.__annotations__ = name, fn.__doc__, fn.__annotations__
    return out


# Both kernels release the GIL: a sweep flies a chunk in a thread while the main thread analyses it.
#: :func:`_fly` with the linear laws (LQR, LQI, the observer laws, the PD cascade): the default study's.
fly = compiled(_with_law(_fly, "fly", linear_law_step), nogil=True)
#: :func:`_fly` with every law, the flight stacks' cascades included, which double its compile (numba's
#: compile events from an empty cache here, 2026-12-21: 50.2 s for this kernel, 26.8 s for ``fly``).
fly_stack = compiled(_with_law(_fly, "fly_stack", law_step), nogil=True)


def flight_kernel(kind: int) -> Any:
    """The compiled flight for a law of ``kind``: a study that flies no flight stack never compiles one."""
    return fly_stack if kind in (LAW_PX4, LAW_CRAZYFLIE) else fly
