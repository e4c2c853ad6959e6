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
``LAW_CASCADE`` (PD cascade)
    ``[n, integ_mode, rate_hz, split, tilt_comp, gyro, max_tilt, max_acc, m, g, ref (4),
    kp_pos, kd_pos, ki_pos, kp_att, kd_att, rate_p, rate_i (3 each), I (9), Minv (n x 4), fmin (n),
    fmax (n)]``.

Integrator modes follow :class:`~quadctl.controllers.base.Integrator`: 1 = discrete (add ``e / rate``
after each sample), 2 = continuous (integrate the previous sample's error over the elapsed time).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from quadctl._numba import njit

__all__ = ["CompiledLaw", "LAW_FEEDBACK", "LAW_CASCADE", "LAW_WORK", "law_step", "STATE_LEN", "integrator_mode"]

LAW_FEEDBACK, LAW_CASCADE = 1, 2
#: Controller-state vector: two integrator blocks of 10 (values 4, pending errors 4, previous
#: time, has-previous flag) at 0 and 10, then the count of samples anti-windup held, at 20.
STATE_LEN = 21
_HELD = 20
#: Scratch floats a law needs besides ``n`` for its rotor thrusts (see :func:`law_step`).
LAW_WORK = 32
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
        ``LAW_FEEDBACK`` or ``LAW_CASCADE``.
    params : ndarray, shape (p,)
        The flat parameter vector of that kind (module docstring).
    counts_held : bool
        The law has integrators with anti-windup and reports how many samples it held them.
    """

    kind: int
    params: np.ndarray
    counts_held: bool = False


@njit(cache=True, error_model="numpy")
def _clip_into(f: np.ndarray, lo: np.ndarray, hi: np.ndarray, out: np.ndarray) -> bool:
    """out = clip(f, lo, hi); True when nothing was clipped."""
    active = True
    for i in range(f.shape[0]):
        v = min(max(f[i], lo[i]), hi[i])
        if v != f[i]:
            active = False
        out[i] = v
    return active


@njit(cache=True, error_model="numpy")
def _before(st: np.ndarray, off: int, k: int, mode: int, t: float) -> None:
    """Integrator ``before`` on the block at ``off``: the continuous form adds the pending error."""
    if mode == 2 and st[off + 9] != 0.0:
        for i in range(k):
            st[off + i] = st[off + i] + (t - st[off + 8]) * st[off + 4 + i]


@njit(cache=True, error_model="numpy")
def _after(st: np.ndarray, off: int, k: int, mode: int, rate: float, t: float, e: np.ndarray, active: bool) -> None:
    """Integrator ``after``: record this sample's error (masked by ``active``)."""
    a = 1.0 if active else 0.0
    for i in range(k):
        de = e[i] * a
        if mode == 1:
            st[off + i] = st[off + i] + de / rate
        else:
            st[off + 4 + i] = de
    if mode == 2:
        st[off + 8] = t
        st[off + 9] = 1.0


@njit(cache=True, error_model="numpy")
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
    e = work[0:12]
    for q in range(12):
        e[q] = x[q] - p[o_x + q]
    e[5] = (e[5] + math.pi) % _TWO_PI - math.pi
    ei = work[12:16]
    ei[0], ei[1], ei[2], ei[3] = e[0], e[1], e[2], e[5]
    if n_int:
        _before(st, 0, 4, mode, t)
    f = work[LAW_WORK : LAW_WORK + n]
    for i in range(n):
        acc = 0.0
        for q in range(12):
            acc += e[q] * p[o_k + i * 12 + q]
        v = p[o_f + i] - acc
        if n_int:
            acc = 0.0
            for q in range(4):
                acc += st[q] * p[o_ki + i * 4 + q]
            v = v - acc
        f[i] = v
    active = _clip_into(f, p[o_lo : o_lo + n], p[o_hi : o_hi + n], out)
    if n_int:
        clipped = aw and not active
        if clipped:
            st[_HELD] += 1.0
        _after(st, 0, 4, mode, rate, t, ei, not clipped)


@njit(cache=True, error_model="numpy")
def _cascade(p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    n = int(p[0])
    mode = int(p[1])
    rate = p[2]
    split = p[3] != 0.0
    tilt_comp = p[4] != 0.0
    gyro = p[5] != 0.0
    max_tilt, max_acc, m, g = p[6], p[7], p[8], p[9]
    ref = p[10:14]
    kp_pos, kd_pos, ki_pos = p[14:17], p[17:20], p[20:23]
    kp_att, kd_att, rate_p, rate_i = p[23:26], p[26:29], p[29:32], p[32:35]
    I = p[35:44]
    o_m = 44
    o_lo, o_hi = o_m + 4 * n, o_m + 5 * n
    e_pos = work[0:3]
    for i in range(3):
        e_pos[i] = ref[i] - x[i]
    _before(st, 0, 3, mode, t)
    a = work[3:6]
    for i in range(3):
        a[i] = kp_pos[i] * e_pos[i] - kd_pos[i] * x[6 + i] + ki_pos[i] * st[i]
    if max_acc > 0.0:
        h = math.hypot(a[0], a[1])
        scale = min(1.0, max_acc / max(h, 1e-300))
        a[0] = a[0] * scale
        a[1] = a[1] * scale
    psi = x[5]
    c, s = math.cos(psi), math.sin(psi)
    phi_d = (a[0] * s - a[1] * c) / g
    theta_d = (a[0] * c + a[1] * s) / g
    if max_tilt > 0.0:
        phi_d = min(max(phi_d, -max_tilt), max_tilt)
        theta_d = min(max(theta_d, -max_tilt), max_tilt)
    u1 = m * (g + a[2])
    if tilt_comp:
        u1 = u1 / max(math.cos(x[3]) * math.cos(x[4]), 0.2)
    e_yaw = (ref[3] - psi + math.pi) % _TWO_PI - math.pi
    e_ang = work[6:9]
    e_ang[0], e_ang[1], e_ang[2] = phi_d - x[3], theta_d - x[4], e_yaw
    alpha = work[9:12]
    e_rate = work[12:15]
    if split:
        for i in range(3):
            e_rate[i] = kp_att[i] * e_ang[i] - x[9 + i]
        _before(st, 10, 3, mode, t)
        for i in range(3):
            alpha[i] = rate_p[i] * e_rate[i] + rate_i[i] * st[10 + i]
    else:
        for i in range(3):
            alpha[i] = kp_att[i] * e_ang[i] - kd_att[i] * x[9 + i]
    wr = work[15:19]
    wr[0] = u1
    wx, wy, wz = x[9], x[10], x[11]
    hx = I[0] * wx + I[1] * wy + I[2] * wz
    hy = I[3] * wx + I[4] * wy + I[5] * wz
    hz = I[6] * wx + I[7] * wy + I[8] * wz
    for i in range(3):
        wr[1 + i] = I[3 * i] * alpha[0] + I[3 * i + 1] * alpha[1] + I[3 * i + 2] * alpha[2]
    if gyro:
        wr[1] += wy * hz - wz * hy
        wr[2] += wz * hx - wx * hz
        wr[3] += wx * hy - wy * hx
    f = work[LAW_WORK : LAW_WORK + n]
    for i in range(n):
        acc = 0.0
        for k in range(4):
            acc += wr[k] * p[o_m + i * 4 + k]
        f[i] = acc
    active = _clip_into(f, p[o_lo : o_lo + n], p[o_hi : o_hi + n], out)
    _after(st, 0, 3, mode, rate, t, e_pos, active)
    if split:
        _after(st, 10, 3, mode, rate, t, e_rate, active)


@njit(cache=True, error_model="numpy")
def law_step(
    kind: int, p: np.ndarray, st: np.ndarray, t: float, x: np.ndarray, out: np.ndarray, work: np.ndarray
) -> None:
    """Rotor thrusts [N] into ``out`` (n,) for the measured 12-state ``x`` at time ``t`` [s].

    ``st`` (``STATE_LEN``,) is the law's internal state (integrators), updated in place;
    ``st[20]`` counts samples whose integration anti-windup held. ``work`` is scratch space of
    ``LAW_WORK + n`` floats, allocated once by the caller.
    """
    if kind == LAW_FEEDBACK:
        _feedback(p, st, t, x, out, work)
    else:
        _cascade(p, st, t, x, out, work)
