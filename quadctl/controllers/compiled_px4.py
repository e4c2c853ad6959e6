"""PX4's multicopter cascade compiled with numba, for the simulator's hot loop (``LAW_PX4``).

:func:`px4_step` is the flown branch of the Python law's one-sample step (``PX4Cascade._step``: nonlinear,
every loop closed, nothing injected) written in scalars: the same stages in the same order, so a
compiled run and a Python run fly the same trajectory to round-off (``tests/test_flight_stacks_compiled.py``).
The Python step stays the reference and the one the linearisation probes; this one only flies.

The law's registers are :data:`REGISTERS` (the Python law's controller state, in its order), kept in
the simulator's controller-state vector from :data:`BASE` on, followed by the sample counter within
the multi-rate schedule's period and a flag set once the registers are initialised from the first
measured state (as ``_initial_registers``).

Parameter layout (``n`` rotors, ``P`` samples in the schedule's period), offsets ``_P_*`` below:
the header of scalars, the 3-vectors of gains and limits, the trim registers (:data:`SIZE`), then
``fmin, fmax, k_thrust, w_min, w_max`` (n each), the allocator's mix (n x 6, row-major) and per
sample of the period: the attitude loop runs (0/1), the position loop runs (0/1), the position loop's
``dt`` in rate-loop samples, and the velocity-derivative filter's gain (negative: filter off).
"""

from __future__ import annotations

import math

import numpy as np

from quadctl._numba import leaf
from quadctl.controllers.compiled_stack import lowpass2, rotmat_into, tick

__all__ = ["REGISTERS", "SIZE", "BASE", "STATE_NEEDED", "HEADER", "VECTORS", "pack", "px4_step"]

#: The registers by name and size, in order (the Python law's ``_Layout`` is built from this).
REGISTERS = (
    ("vint", 3),
    ("vprev", 3),
    ("vdf", 3),
    ("g1", 3),
    ("g2", 3),
    ("wprev", 3),
    ("d1", 3),
    ("d2", 3),
    ("rint", 3),
    ("ytq", 1),
    ("hold_thr", 3),
    ("hold_rsp", 3),
)
SIZE = sum(s for _, s in REGISTERS)
_AT = {}
_at = 0
for _name, _size in REGISTERS:
    _AT[_name] = _at
    _at += _size
_VINT, _VPREV, _VDF, _G1, _G2, _WPREV = _AT["vint"], _AT["vprev"], _AT["vdf"], _AT["g1"], _AT["g2"], _AT["wprev"]
_D1, _D2, _RINT, _YTQ, _HTHR, _HRSP = _AT["d1"], _AT["d2"], _AT["rint"], _AT["ytq"], _AT["hold_thr"], _AT["hold_rsp"]
_COUNT, _STARTED = SIZE, SIZE + 1

#: Where the registers start in the simulator's controller-state vector: after the anti-windup count
#: (``compiled.HELD`` = 20), which this law leaves alone.
BASE = 21
#: Controller-state floats this law needs.
STATE_NEEDED = BASE + SIZE + 2

#: The header's scalars, in order.
HEADER = (
    "n", "period", "dt", "g", "thr_hover", "gyro_on", "gb0", "gb1", "gb2", "ga1", "ga2", "dgyro_on", "db0", "db1",
    "db2", "da1", "da2", "ytq_on", "ytq_alpha", "tilt_max", "thr_min", "thr_max", "thr_xy_margin", "yaw_weight",
    "thr_mdl_fac", "vel_max_xy", "vel_up", "vel_down", "ref_x", "ref_y", "ref_z", "ref_yaw",
)  # fmt: skip
#: The 3-vectors, in order after the header.
VECTORS = (
    "pos_p", "vel_p", "vel_i", "vel_d", "att_p", "rate_max", "rate_p", "rate_i", "rate_d", "rate_ff", "int_lim",
)  # fmt: skip
_H = {name: i for i, name in enumerate(HEADER)}
_P_N, _P_PERIOD, _P_DT, _P_G, _P_THR_HOVER = (_H[k] for k in ("n", "period", "dt", "g", "thr_hover"))
_P_GYRO, _P_GB0, _P_GB1, _P_GB2, _P_DGYRO = (_H[k] for k in ("gyro_on", "gb0", "gb1", "gb2", "dgyro_on"))
_P_YTQ, _P_YTQ_A, _P_TILT, _P_THR_MIN = (_H[k] for k in ("ytq_on", "ytq_alpha", "tilt_max", "thr_min"))
_P_THR_MAX, _P_XY_MARGIN, _P_YAW_W = (_H[k] for k in ("thr_max", "thr_xy_margin", "yaw_weight"))
_P_FAC, _P_VXY, _P_VUP, _P_VDOWN = (_H[k] for k in ("thr_mdl_fac", "vel_max_xy", "vel_up", "vel_down"))
_P_REF = _H["ref_x"]
_V = len(HEADER)
_P_POS_P, _P_VEL_P, _P_VEL_I, _P_VEL_D, _P_ATT_P, _P_RATE_MAX = (_V + 3 * i for i in range(6))
_P_RATE_P, _P_RATE_I, _P_RATE_D, _P_RATE_FF, _P_INT_LIM = (_V + 3 * i for i in range(6, 11))
_P_TRIM = _V + 3 * len(VECTORS)
_FIXED = _P_TRIM + SIZE
_RAD_400 = math.radians(400.0)


def pack(
    header: dict[str, float],
    vectors: dict[str, np.ndarray],
    trim: np.ndarray,
    rotors: dict[str, np.ndarray],
    mix: np.ndarray,
    schedule: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """The flat parameter vector (module docstring) from its parts by name.

    Parameters
    ----------
    header : dict of str to float
        Every name of :data:`HEADER`.
    vectors : dict of str to ndarray, shape (3,)
        Every name of :data:`VECTORS`.
    trim : ndarray, shape (SIZE,)
        The registers at trim.
    rotors : dict of str to ndarray, shape (n,)
        ``fmin``, ``fmax`` [N], ``k_thrust`` [N s^2], ``w_min``, ``w_max`` [rad/s].
    mix : ndarray, shape (n, 6)
    schedule : 4 ndarrays, shape (P,)
        Attitude runs, position runs, position ``dt`` [samples], velocity-derivative gain (< 0: off).
    """
    parts = [
        np.array([float(header[k]) for k in HEADER]),
        *(np.broadcast_to(np.asarray(vectors[k], dtype=float), (3,)) for k in VECTORS),
        np.asarray(trim, dtype=float).reshape(SIZE),
        *(np.asarray(rotors[k], dtype=float) for k in ("fmin", "fmax", "k_thrust", "w_min", "w_max")),
        np.asarray(mix, dtype=float).reshape(-1),
        *(np.asarray(s, dtype=float) for s in schedule),
    ]
    return np.concatenate(parts)


@leaf
def _start(p: np.ndarray, st: np.ndarray, x: np.ndarray) -> None:
    """The registers at the first sample: the trim, the previous samples and the gyro filter at ``x``."""
    for i in range(SIZE):
        st[BASE + i] = p[_P_TRIM + i]
    for i in range(3):
        st[BASE + _VPREV + i] = x[6 + i]
        st[BASE + _WPREV + i] = x[9 + i]
    if p[_P_GYRO] != 0.0:  # LowPassFilter2p::reset to the first sample
        gain = p[_P_GB0] + p[_P_GB1] + p[_P_GB2]
        for i in range(3):
            st[BASE + _G1 + i] = x[9 + i] / gain
            st[BASE + _G2 + i] = x[9 + i] / gain
    st[BASE + _COUNT] = 0.0
    st[BASE + _STARTED] = 1.0


@leaf
def _velocity_loop(p: np.ndarray, st: np.ndarray, x: np.ndarray, o_sched: int, phase: int, work: np.ndarray) -> None:
    """``_positionControl``, ``_velocityControl`` and ``_accelerationControl``: the normalised thrust
    vector into the held register; work: velocity set-point at 0, velocity error at 3, acceleration at 6."""
    period = int(p[_P_PERIOD])
    b = BASE
    dt_p = p[_P_DT] * p[o_sched + 2 * period + phase]
    alpha = p[o_sched + 3 * period + phase]
    for i in range(3):
        work[i] = p[_P_POS_P + i] * (p[_P_REF + i] - x[i])
    h = math.hypot(work[0], work[1])
    s = min(1.0, p[_P_VXY] / max(h, 1e-300))
    work[0] = work[0] * s
    work[1] = work[1] * s
    work[2] = min(max(work[2], -p[_P_VDOWN]), p[_P_VUP])
    for i in range(3):
        v = x[6 + i]
        raw = (v - st[b + _VPREV + i]) / dt_p
        vdf = st[b + _VDF + i] + alpha * (raw - st[b + _VDF + i]) if alpha >= 0.0 else raw
        st[b + _VPREV + i] = v
        st[b + _VDF + i] = vdf
        work[3 + i] = work[i] - v
        work[6 + i] = p[_P_VEL_P + i] * work[3 + i] + st[b + _VINT + i] - p[_P_VEL_D + i] * vdf
    _thrust_vector(p, st, work)
    g = p[_P_G]
    for i in range(3):
        st[b + _VINT + i] = st[b + _VINT + i] + p[_P_VEL_I + i] * work[3 + i] * dt_p
    st[b + _VINT + 2] = min(max(st[b + _VINT + 2], -g), g)


@leaf
def _thrust_vector(p: np.ndarray, st: np.ndarray, work: np.ndarray) -> None:
    """``PX4Cascade._thrust_vector`` on ``work`` (acceleration at 6, velocity error at 3, anti-windup
    applied in place): the thrust vector into the held register."""
    g, thr_hover = p[_P_G], p[_P_THR_HOVER]
    thr_min, thr_max, tilt = p[_P_THR_MIN], p[_P_THR_MAX], p[_P_TILT]
    ax, ay, az = work[6], work[7], work[8]
    norm = math.sqrt(ax * ax + ay * ay + g * g)
    b0, b1, b2 = ax / norm, ay / norm, g / norm
    if b2 < math.cos(tilt):  # ControlMath::limitTilt
        h = max(math.sqrt(b0 * b0 + b1 * b1), 1e-300)
        b0, b1, b2 = b0 / h * math.sin(tilt), b1 / h * math.sin(tilt), math.cos(tilt)
    collective = max(thr_hover * (1.0 + az / g) / b2, thr_min)
    t0, t1, t2 = b0 * collective, b1 * collective, b2 * collective
    if (t2 <= thr_min and work[5] <= 0.0) or (t2 >= thr_max and work[5] >= 0.0):
        work[5] = 0.0
    xy = math.sqrt(t0 * t0 + t1 * t1)
    m = min(xy, p[_P_XY_MARGIN])
    tz = min(t2, math.sqrt(thr_max * thr_max - m * m))
    xy_max = math.sqrt(max(thr_max * thr_max - tz * tz, 0.0))
    s = xy_max / max(xy, 1e-300) if xy > xy_max else 1.0
    t0, t1 = t0 * s, t1 * s
    b = BASE + _HTHR
    st[b], st[b + 1], st[b + 2] = t0, t1, tz
    k = 2.0 / p[_P_VEL_P]
    work[3] = work[3] - k * (ax - t0 * (g / thr_hover))
    work[4] = work[4] - k * (ay - t1 * (g / thr_hover))


@leaf
def _quat_of(work: np.ndarray, o_r: int, o_q: int) -> None:
    """``rotmat_to_quat`` (Shepperd's method, normalised, w >= 0) of the row-major matrix ``work[o_r:]``
    into ``work[o_q : o_q + 4]``."""
    r00, r01, r02 = work[o_r], work[o_r + 1], work[o_r + 2]
    r10, r11, r12 = work[o_r + 3], work[o_r + 4], work[o_r + 5]
    r20, r21, r22 = work[o_r + 6], work[o_r + 7], work[o_r + 8]
    tr = r00 + r11 + r22
    cand = (1.0 + tr, 1.0 + 2.0 * r00 - tr, 1.0 + 2.0 * r11 - tr, 1.0 + 2.0 * r22 - tr)
    k = 0
    for i in range(1, 4):
        if cand[i] > cand[k]:
            k = i
    s = math.sqrt(max(cand[k], 0.0)) * 2.0
    if k == 0:
        q = (s / 4, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif k == 1:
        q = ((r21 - r12) / s, s / 4, (r01 + r10) / s, (r02 + r20) / s)
    elif k == 2:
        q = ((r02 - r20) / s, (r01 + r10) / s, s / 4, (r12 + r21) / s)
    else:
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, s / 4)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] / norm < 0 else 1.0
    for i in range(4):
        work[o_q + i] = sign * q[i] / norm


@leaf
def _mul(work: np.ndarray, o_a: int, conj_a: bool, o_b: int, o_out: int) -> None:
    """Hamilton product ``a * b`` (``a`` conjugated when ``conj_a``) of ``work[o_a:]``, ``work[o_b:]`` into
    ``work[o_out:]`` (which may be either operand)."""
    c = -1.0 if conj_a else 1.0
    aw, ax, ay, az = work[o_a], c * work[o_a + 1], c * work[o_a + 2], c * work[o_a + 3]
    bw, bx, by, bz = work[o_b], work[o_b + 1], work[o_b + 2], work[o_b + 3]
    work[o_out] = aw * bw - ax * bx - ay * by - az * bz
    work[o_out + 1] = aw * bx + ax * bw + ay * bz - az * by
    work[o_out + 2] = aw * by - ax * bz + ay * bw + az * bx
    work[o_out + 3] = aw * bz + ax * by - ay * bx + az * bw


@leaf
def _canonical(work: np.ndarray, o: int) -> None:
    if work[o] < 0:
        for i in range(4):
            work[o + i] = -work[o + i]


@leaf
def _attitude(p: np.ndarray, st: np.ndarray, x: np.ndarray, work: np.ndarray) -> None:
    """``PX4Cascade._attitude``: the rate set-point [rad/s] into the held register. Work: R at 0, qd's matrix
    at 9, q at 18, qd at 22, the arc at 26, qd_red at 30, q_mix / yaw_q / qd_w / qe at 34 .. 50."""
    rotmat_into(x[3], x[4], x[5], work, 0)
    _quat_of(work, 0, 18)
    h = BASE + _HTHR
    t0, t1, t2 = st[h], st[h + 1], st[h + 2]
    tn = max(math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), 1e-300)
    b3 = (t0 / tn, t1 / tn, t2 / tn)
    psi = p[_P_REF + 3]
    yc = (-math.sin(psi), math.cos(psi), 0.0)
    c1 = (yc[1] * b3[2] - yc[2] * b3[1], yc[2] * b3[0] - yc[0] * b3[2], yc[0] * b3[1] - yc[1] * b3[0])
    n1 = math.sqrt(c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2])
    b1 = (c1[0] / n1, c1[1] / n1, c1[2] / n1)
    b2 = (b3[1] * b1[2] - b3[2] * b1[1], b3[2] * b1[0] - b3[0] * b1[2], b3[0] * b1[1] - b3[1] * b1[0])
    for i in range(3):  # columns b1, b2, b3
        work[9 + 3 * i] = b1[i]
        work[10 + 3 * i] = b2[i]
        work[11 + 3 * i] = b3[i]
    _quat_of(work, 9, 22)
    # The shortest arc from the body's z axis (R's third column) to b3.
    ez = (work[2], work[5], work[8])
    cr = (ez[1] * b3[2] - ez[2] * b3[1], ez[2] * b3[0] - ez[0] * b3[2], ez[0] * b3[1] - ez[1] * b3[0])
    w = ez[0] * b3[0] + ez[1] * b3[1] + ez[2] * b3[2] + 1.0
    na = math.sqrt(w * w + cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2])
    work[26], work[27], work[28], work[29] = w / na, cr[0] / na, cr[1] / na, cr[2] / na
    _mul(work, 26, False, 18, 30)
    if abs(work[31]) > 1 - 1e-5 or abs(work[32]) > 1 - 1e-5:
        for i in range(4):
            work[30 + i] = work[22 + i]
    _mul(work, 30, True, 22, 34)
    _canonical(work, 34)
    yw = p[_P_YAW_W]
    c0 = min(max(work[34], -1.0), 1.0)
    c3 = min(max(work[37], -1.0), 1.0)
    work[38], work[39], work[40], work[41] = math.cos(yw * math.acos(c0)), 0.0, 0.0, math.sin(yw * math.asin(c3))
    _mul(work, 30, False, 38, 42)
    _mul(work, 18, True, 42, 46)
    _canonical(work, 46)
    r = BASE + _HRSP
    for i in range(3):
        gain = p[_P_ATT_P + i]
        if i == 2 and yw > 1e-4:
            gain = gain / yw
        lim = p[_P_RATE_MAX + i]
        st[r + i] = min(max(2.0 * work[47 + i] * gain, -lim), lim)


@leaf
def px4_step(p: np.ndarray, st: np.ndarray, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    """One rate-loop sample of PX4's cascade: the rotor thrusts [N] into ``out`` (n,) for the measured
    12-state ``x``; ``work`` holds at least 50 floats (module docstring for the layouts)."""
    n, period = int(p[_P_N]), int(p[_P_PERIOD])
    o_rot = _FIXED
    o_mix = o_rot + 5 * n
    o_sched = o_mix + 6 * n
    b = BASE
    if st[b + _STARTED] == 0.0:
        _start(p, st, x)
    phase = tick(st, b + _COUNT, period)
    if p[o_sched + period + phase] != 0.0:
        _velocity_loop(p, st, x, o_sched, phase, work)
    if p[o_sched + phase] != 0.0:
        _attitude(p, st, x, work)
    # ---- rate loop (rate_control.cpp, vehicle_angular_velocity) ----
    dt = p[_P_DT]
    for i in range(3):
        w_raw = x[9 + i]
        w_f = lowpass2(p, _P_GYRO, st, b + _G1 + i, b + _G2 + i, w_raw)
        acc_raw = (w_raw - st[b + _WPREV + i]) / dt
        st[b + _WPREV + i] = w_raw
        acc_f = lowpass2(p, _P_DGYRO, st, b + _D1 + i, b + _D2 + i, acc_raw)
        rsp = st[b + _HRSP + i]
        e = rsp - w_f
        work[i] = e
        work[3 + i] = p[_P_RATE_P + i] * e + st[b + _RINT + i] - p[_P_RATE_D + i] * acc_f + p[_P_RATE_FF + i] * rsp
    if p[_P_YTQ] != 0.0:
        y = st[b + _YTQ] + p[_P_YTQ_A] * (work[5] - st[b + _YTQ])
        st[b + _YTQ] = y
        work[5] = y
    tau = (work[3], -work[4], -work[5])
    e_r = (work[0], work[1], work[2])
    # ---- allocation (ControlAllocationPseudoInverse, thrust curve) ----
    h = b + _HTHR
    tn = math.sqrt(st[h] * st[h] + st[h + 1] * st[h + 1] + st[h + 2] * st[h + 2])
    fac = p[_P_FAC]
    free = True
    for i in range(n):
        r = o_mix + 6 * i
        u = p[r] * tau[0] + p[r + 1] * tau[1] + p[r + 2] * tau[2] - p[r + 5] * tn
        u_c = min(max(u, 0.0), 1.0)
        if u_c != u:
            free = False
        sig = u_c if fac < 1e-9 else (-(1 - fac) + math.sqrt((1 - fac) ** 2 + 4 * fac * u_c)) / (2 * fac)
        w_min, w_max = p[o_rot + 3 * n + i], p[o_rot + 4 * n + i]
        wr = w_min + sig * (w_max - w_min)
        out[i] = min(max(p[o_rot + 2 * n + i] * wr * wr, p[o_rot + i]), p[o_rot + n + i])
    if free:  # the rate integrators hold while the allocator clips
        for i in range(3):
            e = e_r[i]
            i_factor = max(0.0, 1.0 - (e / _RAD_400) ** 2)
            lim = p[_P_INT_LIM + i]
            st[b + _RINT + i] = min(max(st[b + _RINT + i] + i_factor * p[_P_RATE_I + i] * e * dt, -lim), lim)
