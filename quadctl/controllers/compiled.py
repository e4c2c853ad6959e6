"""The linear-feedback laws (LQR, LQI, PD cascade) compiled with numba, for the simulator's hot loop.

Each controller that can run compiled describes itself as a :class:`CompiledLaw`:
a law kind and a flat parameter vector (layouts below). :func:`law_step` is
the same arithmetic as the controller's Python ``compute()``, sample for sample
(integrators, anti-windup, saturation included), so a compiled run and a Python
run give the same trajectory to round-off (``tests/test_sim.py``).

Layouts (``n`` rotors):

``LAW_FEEDBACK`` (LQR, LQI)
    ``[n, n_int, integ_mode, rate_hz, anti_windup, x_ref (12), f_ref (n), fmin (n), fmax (n),
    Kt (n x 12), Ki (n x 4)]``; ``F = f_ref - Kt e - Ki xi`` with ``e = x - x_ref`` (yaw wrapped)
    and ``xi`` the integrals of the x, y, z, yaw errors.
``LAW_OBSERVER`` (lag-augmented LQR and LQI, :mod:`quadctl.controllers.lag`)
    ``[n, m, q, h0, h, x_ref (12), f_ref (n), fmin (n), fmax (n), G^T ((q + 12) x r), E (q x n)]``:
    the law ``du = Cc s + Dc e``, ``F = clip(f_ref + T du)``, ``s <- As s + Bs e + Es M (F - f_ref)`` with
    its products taken ahead (:meth:`~quadctl.controllers.lag.LagAugmentedLQR.compiled_law`):
    ``G = [[T Cc, T Dc], [As + E T Cc, Bs + E T Dc]]`` and ``E = Es M``, so that ``F = clip(f_ref + G_1 z)``
    and ``s <- G_2 z + E (F - f_ref - G_1 z)`` for ``z = [s, e]`` (the same law; round-off apart), G
    stored by columns with ``r = observer_rows(n, q)`` rows, the last ``r - n - q`` zero. The law's q
    states (observer, integrators, commands in flight) sit at the head of the state vector. States
    ``h0 .. h0 + h`` are integrators that hold while a rotor is clipped (anti-windup; ``h = 0``: none),
    the held samples counted at ``HELD``.
``LAW_CASCADE`` (PD cascade)
    ``[n, integ_mode, rate_hz, split, tilt_comp, gyro, max_tilt, max_acc, m, g, ref (4),
    kp_pos, kd_pos, ki_pos, kp_att, kd_att, rate_p, rate_i (3 each), I (9), Minv (n x 4), fmin (n),
    fmax (n), gyro low-pass (on, b0, b1, b2, a1, a2), rate_d (3), decimation]``; the filter's delays and
    the last filtered rate are states ``_RATE_MEMORY .. _RATE_MEMORY + 9``, then the position loop's phase
    and its held acceleration set-point (3): it runs every ``decimation``-th sample.

``LAW_PX4`` (PX4's cascade, :class:`~quadctl.controllers.px4.PX4Cascade`)
    The layout of :mod:`quadctl.controllers.compiled_px4`; its registers from state 21 on.
``LAW_CRAZYFLIE`` (the Crazyflie firmware's cascade, :class:`~quadctl.controllers.crazyflie.CrazyflieCascade`)
    The layout of :mod:`quadctl.controllers.compiled_crazyflie`; its registers from state 21 on.

Integrator modes follow :class:`~quadctl.controllers.base.Integrator`: 1 = discrete (add ``e / rate``
after each sample), 2 = continuous (integrate the previous sample's error over the elapsed time).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadctl._numba import leaf
from quadctl.controllers.compiled_crazyflie import STATE_NEEDED as _CRAZYFLIE_STATE
from quadctl.controllers.compiled_crazyflie import crazyflie_step
from quadctl.controllers.compiled_px4 import STATE_NEEDED as _PX4_STATE
from quadctl.controllers.compiled_px4 import px4_step

__all__ = [
    "CompiledLaw",
    "LAW_FEEDBACK",
    "LAW_CASCADE",
    "LAW_OBSERVER",
    "LAW_PX4",
    "LAW_CRAZYFLIE",
    "LAW_WORK",
    "LAW_SCRATCH",
    "OBSERVER_STATES",
    "observer_rows",
    "law_step",
    "linear_law_step",
    "STATE_LEN",
    "HELD",
    "integrator_mode",
]

LAW_FEEDBACK, LAW_CASCADE, LAW_OBSERVER, LAW_PX4, LAW_CRAZYFLIE = 1, 2, 3, 4, 5
#: Controller-state vector: two integrator blocks of 10 (values 4, pending errors 4, previous
#: time, has-previous flag) at 0 and 10, the count of samples anti-windup held at 20, then the
#: cascade's gyro filter delays (3 + 3) and last filtered rate (3) at 21, its position-loop phase at 30
#: and held acceleration set-point (3) at 31. The flight stacks' cascades keep their registers from 21 on
#: instead (:mod:`quadctl.controllers.compiled_px4`, :mod:`quadctl.controllers.compiled_crazyflie`).
STATE_LEN = max(34, _PX4_STATE, _CRAZYFLIE_STATE)
HELD = 20
_RATE_MEMORY = 21
_PHASE = 30
#: Where a law's rotor thrusts start in its scratch (see :func:`law_step`).
LAW_WORK = 32
#: Most states a ``LAW_OBSERVER`` law may have to run compiled (they share the state vector, before HELD).
OBSERVER_STATES = 20
#: Scratch floats a law needs besides ``n`` (its thrusts, the observer's state and padding rows after them).
LAW_SCRATCH = LAW_WORK + OBSERVER_STATES + 3
_TWO_PI = 2.0 * math.pi


def integrator_mode(rate_hz: float | None) -> int:
    """1 (discrete, at ``rate_hz``) or 2 (continuous, run at the physics rate)."""
    return 2 if rate_hz is None else 1


@dataclasses.dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A controller's law as data for the compiled loop.

    Attributes
    ----------
    kind : int
        ``LAW_FEEDBACK``, ``LAW_OBSERVER``, ``LAW_CASCADE``, ``LAW_PX4`` or ``LAW_CRAZYFLIE``.
    params : ndarray, shape (p,)
        The flat parameter vector of that kind (module docstring).
    counts_held : bool
        The law has integrators with anti-windup and reports how many samples it held them.
    """

    kind: int
    params: np.ndarray
    counts_held: bool = False


# The laws index their parameter and scratch vectors at offsets and never take a view (``p[a:b]``):
# each view costs an atomic reference count, which made a 12-state feedback six times slower.


@leaf
def _wrap(angle: float) -> float:
    """``(angle + pi) % 2 pi - pi`` [rad], bit for bit: the float modulo is a library call (4 % of a
    flight's time), and it is the identity on [0, 2 pi), where a yaw error nearly always is."""
    a = angle + math.pi
    if not 0.0 <= a < _TWO_PI:
        a = a % _TWO_PI
    return a - math.pi


@leaf
def _clip_into(f: np.ndarray, o_f: int, p: np.ndarray, o_lo: int, o_hi: int, out: np.ndarray) -> bool:
    """``out = clip(f[o_f:], p[o_lo:], p[o_hi:])`` over ``len(out)`` entries; True when nothing was clipped."""
    active = True
    for i in range(out.shape[0]):
        v = min(max(f[o_f + i], p[o_lo + i]), p[o_hi + i])
        if v != f[o_f + i]:
            active = False
        out[i] = v
    return active


@leaf
def _before(st: np.ndarray, off: int, k: int, mode: int, t: float) -> None:
    """Integrator ``before`` on the block at ``off``: the continuous form adds the pending error."""
    if mode == 2 and st[off + 9] != 0.0:
        for i in range(k):
            st[off + i] = st[off + i] + (t - st[off + 8]) * st[off + 4 + i]


@leaf
def _after(
    st: np.ndarray, off: int, k: int, mode: int, rate: float, t: float, e: np.ndarray, o_e: int, active: bool
) -> None:
    """Integrator ``after``: record this sample's error ``e[o_e : o_e + k]`` (masked by ``active``)."""
    a = 1.0 if active else 0.0
    for i in range(k):
        de = e[o_e + i] * a
        if mode == 1:
            st[off + i] = st[off + i] + de / rate
        else:
            st[off + 4 + i] = de
    if mode == 2:
        st[off + 8] = t
        st[off + 9] = 1.0


@leaf
def _feedback(p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    n = int(p[0])
    n_int = int(p[1])
    mode = int(p[2])
    rate = p[3]
    aw = p[4] != 0.0
    o_x, o_f = 5, 17
    o_lo, o_hi = o_f + n, o_f + 2 * n
    o_k = o_f + 3 * n
    o_ki = o_k + 12 * n
    # work: the error e (12) at 0, the integrated errors (x, y, z, yaw) at 12, the thrusts at LAW_WORK.
    for q in range(12):
        work[q] = x[q] - p[o_x + q]
    work[5] = _wrap(work[5])
    work[12], work[13], work[14], work[15] = work[0], work[1], work[2], work[5]
    if n_int:
        _before(st, 0, 4, mode, t)
    for i in range(n):
        acc = 0.0
        for q in range(12):
            acc += work[q] * p[o_k + i * 12 + q]
        v = p[o_f + i] - acc
        if n_int:
            acc = 0.0
            for q in range(4):
                acc += st[q] * p[o_ki + i * 4 + q]
            v = v - acc
        work[LAW_WORK + i] = v
    active = _clip_into(work, LAW_WORK, p, o_lo, o_hi, out)
    if n_int:
        clipped = aw and not active
        if clipped:
            st[HELD] += 1.0
        _after(st, 0, 4, mode, rate, t, work, 12, not clipped)


@leaf
def _measured_rate(p: np.ndarray, o_lp: int, st: np.ndarray, x: np.ndarray, rate: float, work: np.ndarray) -> None:
    """The cascade's filtered rate into ``work[19:22]`` and ``(y - y_last) rate`` into ``work[22:25]``, as
    :meth:`~quadctl.controllers.pd_cascade.PDCascade._measured_rate` (direct form II, one sample)."""
    on = p[o_lp] != 0.0
    b0, b1, b2, a1, a2 = p[o_lp + 1], p[o_lp + 2], p[o_lp + 3], p[o_lp + 4], p[o_lp + 5]
    r = _RATE_MEMORY
    for i in range(3):
        y = x[9 + i]
        if on:
            z1, z2 = st[r + i], st[r + 3 + i]
            d0 = y - z1 * a1 - z2 * a2
            st[r + 3 + i] = z1
            st[r + i] = d0
            y = d0 * b0 + z1 * b1 + z2 * b2
        work[19 + i] = y
        work[22 + i] = (y - st[r + 6 + i]) * rate
        st[r + 6 + i] = y


@leaf
def _cascade(p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    n = int(p[0])
    mode = int(p[1])
    rate = p[2]
    split = p[3] != 0.0
    tilt_comp = p[4] != 0.0
    gyro = p[5] != 0.0
    max_tilt, max_acc, m, g = p[6], p[7], p[8], p[9]
    # Parameter offsets: ref (4), then kp_pos, kd_pos, ki_pos, kp_att, kd_att, rate_p, rate_i (3 each), I (9).
    o_ref, o_kp, o_kd, o_ki, o_kpa, o_kda, o_rp, o_ri, o_I = 10, 14, 17, 20, 23, 26, 29, 32, 35
    o_m = 44
    o_lo, o_hi = o_m + 4 * n, o_m + 5 * n
    # work: e_pos at 0, a at 3, e_ang at 6, alpha at 9, e_rate at 12, the wrench at 15, the filtered rate
    # at 19 and its scaled difference at 22, thrusts at LAW_WORK.
    dec = int(p[o_m + 6 * n + 9])
    fresh = st[_PHASE] == 0.0
    if fresh:
        for i in range(3):
            work[i] = p[o_ref + i] - x[i]
        _before(st, 0, 3, mode, t)
        for i in range(3):
            work[3 + i] = p[o_kp + i] * work[i] - p[o_kd + i] * x[6 + i] + p[o_ki + i] * st[i]
        if max_acc > 0.0:
            h = math.hypot(work[3], work[4])
            scale = min(1.0, max_acc / max(h, 1e-300))
            work[3] = work[3] * scale
            work[4] = work[4] * scale
        for i in range(3):
            st[_PHASE + 1 + i] = work[3 + i]
    else:
        for i in range(3):
            work[3 + i] = st[_PHASE + 1 + i]
    psi = x[5]
    c, s = math.cos(psi), math.sin(psi)
    phi_d = (work[3] * s - work[4] * c) / g
    theta_d = (work[3] * c + work[4] * s) / g
    if max_tilt > 0.0:
        phi_d = min(max(phi_d, -max_tilt), max_tilt)
        theta_d = min(max(theta_d, -max_tilt), max_tilt)
    u1 = m * (g + work[5])
    if tilt_comp:
        u1 = u1 / max(math.cos(x[3]) * math.cos(x[4]), 0.2)
    e_yaw = _wrap(p[o_ref + 3] - psi)
    work[6], work[7], work[8] = phi_d - x[3], theta_d - x[4], e_yaw
    if split:
        o_rd = o_m + 6 * n + 6
        _measured_rate(p, o_m + 6 * n, st, x, rate, work)
        for i in range(3):
            work[12 + i] = p[o_kpa + i] * work[6 + i] - work[19 + i]
        _before(st, 10, 3, mode, t)
        for i in range(3):
            work[9 + i] = p[o_rp + i] * work[12 + i] + p[o_ri + i] * st[10 + i] - p[o_rd + i] * work[22 + i]
    else:
        for i in range(3):
            work[9 + i] = p[o_kpa + i] * work[6 + i] - p[o_kda + i] * x[9 + i]
    work[15] = u1
    wx, wy, wz = x[9], x[10], x[11]
    hx = p[o_I] * wx + p[o_I + 1] * wy + p[o_I + 2] * wz
    hy = p[o_I + 3] * wx + p[o_I + 4] * wy + p[o_I + 5] * wz
    hz = p[o_I + 6] * wx + p[o_I + 7] * wy + p[o_I + 8] * wz
    for i in range(3):
        r = 3 * i
        work[16 + i] = p[o_I + r] * work[9] + p[o_I + r + 1] * work[10] + p[o_I + r + 2] * work[11]
    if gyro:
        work[16] += wy * hz - wz * hy
        work[17] += wz * hx - wx * hz
        work[18] += wx * hy - wy * hx
    for i in range(n):
        acc = 0.0
        for k in range(4):
            acc += work[15 + k] * p[o_m + i * 4 + k]
        work[LAW_WORK + i] = acc
    active = _clip_into(work, LAW_WORK, p, o_lo, o_hi, out)
    if fresh:
        _after(st, 0, 3, mode, rate / dec, t, work, 0, active)
    st[_PHASE] = float((int(st[_PHASE]) + 1) % dec)
    if split:
        _after(st, 10, 3, mode, rate, t, work, 12, active)


@leaf
def _observer(p: np.ndarray, st: np.ndarray, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    n, q, h0, h = int(p[0]), int(p[2]), int(p[3]), int(p[4])
    o_x = 5
    o_f = o_x + 12
    o_lo, o_hi = o_f + n, o_f + 2 * n
    o_g = o_f + 3 * n
    z = q + 12
    rows = observer_rows(n, q)
    o_e = o_g + rows * z
    # work: z = [s (q), e (12)] at 0; G z at LAW_WORK: the thrusts (n) less f_ref, then the new state (q).
    for k in range(q):
        work[k] = st[k]
    for k in range(12):
        work[q + k] = x[k] - p[o_x + k]
    work[q + 5] = _wrap(work[q + 5])
    # G z four rows at a time from G's columns: four independent sums, each row summed in the order of a
    # plain dot product. In the default's flight the law took 306-324 ns a sample as four ordered products
    # and 192-236 ns this way (against a constant command, 2026-12-21).
    for i in range(0, rows, 4):
        a0, a1, a2, a3 = 0.0, 0.0, 0.0, 0.0
        for k in range(z):
            zk = work[k]
            c = o_g + k * rows + i
            a0 += p[c] * zk
            a1 += p[c + 1] * zk
            a2 += p[c + 2] * zk
            a3 += p[c + 3] * zk
        o = LAW_WORK + i
        work[o], work[o + 1], work[o + 2], work[o + 3] = a0, a1, a2, a3
    for i in range(n):
        work[LAW_WORK + i] += p[o_f + i]
    free = _clip_into(work, LAW_WORK, p, o_lo, o_hi, out)
    hold = h > 0 and not free
    o_new = LAW_WORK + n
    for i in range(q):
        v = work[o_new + i]
        if not free:  # the rotors were given the clipped thrusts: E (out - F) on top of the free update
            for k in range(n):
                v += p[o_e + i * n + k] * (out[k] - work[LAW_WORK + k])
        if not (hold and h0 <= i < h0 + h):
            st[i] = v
    if hold:
        st[HELD] += 1.0


@leaf
def observer_rows(n: int, q: int) -> int:
    """Rows of a ``LAW_OBSERVER`` law's product ``G`` for n rotors and q states: ``n + q``, padded with
    zero rows to a multiple of four (:func:`_observer` sums four rows at a time)."""
    return (n + q + 3) // 4 * 4


@leaf
def law_step(
    kind: int, p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray
) -> None:
    """Rotor thrusts [N] into ``out`` (n,) for the measured 12-state ``x`` at time ``t`` [s].

    ``st`` (``STATE_LEN``,) is the law's internal state (integrators), updated in place;
    ``st[20]`` counts samples whose integration anti-windup held. ``work`` is scratch space of
    ``LAW_SCRATCH + n`` floats, allocated once by the caller.
    """
    if kind == LAW_PX4:
        px4_step(p, st, x, out, work)
    elif kind == LAW_CRAZYFLIE:
        crazyflie_step(p, st, x, out, work)
    else:
        linear_law_step(kind, p, st, t, x, out, work)


@leaf
def linear_law_step(
    kind: int, p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray
) -> None:
    """:func:`law_step` for the linear laws only (``LAW_FEEDBACK``, ``LAW_OBSERVER``, ``LAW_CASCADE``): the
    simulator's flight without the flight stacks' cascades in it, about half of its compile
    (:func:`quadctl.sim.kernel.flight_kernel`)."""
    if kind == LAW_FEEDBACK:
        _feedback(p, st, t, x, out, work)
    elif kind == LAW_OBSERVER:
        _observer(p, st, x, out, work)
    else:
        _cascade(p, st, t, x, out, work)
