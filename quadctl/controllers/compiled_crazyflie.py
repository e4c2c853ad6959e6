"""The Crazyflie firmware's PID cascade compiled with numba, for the simulator's hot loop (``LAW_CRAZYFLIE``).

:func:`crazyflie_step` is the flown branch of the Python law's one-tick step (``CrazyflieCascade._step``:
(nonlinear, the firmware's ticks, every loop closed, nothing injected) in scalars, stage for stage, so a
compiled run and a Python run fly the same trajectory to round-off (``tests/test_flight_stacks_compiled.py``).

The registers are :data:`GROUPS` of three (the Python law's controller state, in its order), kept in the
simulator's controller-state vector from :data:`BASE` on, then the tick counter and the started flag.

Parameter layout (``n`` rotors, ``P`` ticks in the schedule's period): :data:`HEADER`, then the four PIDs
of :data:`PIDS` (``_PID_LEN`` each: ``kp, ki, kd, kff, i_limit, out_limit`` (3 each), ``dt``, the yaw
wrap flag, and per axis the D-term low-pass ``on, b0, b1, b2, a1, a2``), the trim registers, the mixer
(n x 4, row-major), ``fmin``, ``fmax`` (n each) and per tick of the period: attitude runs, position runs.
"""

from __future__ import annotations

import math

import numpy as np

from quadctl._numba import leaf
from quadctl.controllers.compiled_stack import lowpass2, rotmat_into, tick

__all__ = ["GROUPS", "SIZE", "BASE", "STATE_NEEDED", "HEADER", "PIDS", "PID_FIELDS", "pack", "crazyflie_step"]

#: Register groups (three each: per axis), in order (the Python law's registers are laid out from this).
GROUPS: tuple[str, ...] = ("g1", "g2", "rint", "rprev", "rd1", "rd2", "aint", "aprev", "ad1", "ad2")
GROUPS += ("vint", "vprev", "vd1", "vd2", "pint", "pprev", "pd1", "pd2", "hold_sp", "hold_out")
SIZE = 3 * len(GROUPS)
# Each group's offset, as numba reads module constants (not a dict).
(
    _G1, _G2, _RINT, _RPREV, _RD1, _RD2, _AINT, _APREV, _AD1, _AD2,
    _VINT, _VPREV, _VD1, _VD2, _PINT, _PPREV, _PD1, _PD2, _HOLD_SP, _HOLD_OUT,
) = (3 * i for i in range(len(GROUPS)))  # fmt: skip
_COUNT, _STARTED = SIZE, SIZE + 1
#: Where the registers start in the simulator's controller-state vector (after ``compiled.HELD``).
BASE = 21
STATE_NEEDED = BASE + SIZE + 2

HEADER = (
    "n", "period", "gyro_on", "gb0", "gb1", "gb2", "ga1", "ga2", "ref_x", "ref_y", "ref_z", "ref_yaw",
    "r_limit", "p_limit", "thrust_base", "thrust_min", "thrust_scale", "cmd_max", "pwm", "c0", "c1", "c2",
    "cmd_thrust_min", "cmd_thrust_max",
)  # fmt: skip
_H = {name: i for i, name in enumerate(HEADER)}
_P_N, _P_PERIOD, _P_GYRO, _P_GB0, _P_GB1, _P_GB2 = (_H[k] for k in ("n", "period", "gyro_on", "gb0", "gb1", "gb2"))
_P_REF, _P_RLIM, _P_PLIM, _P_BASE = (_H[k] for k in ("ref_x", "r_limit", "p_limit", "thrust_base"))
_P_TMIN, _P_SCALE, _P_CMD_MAX, _P_PWM = (_H[k] for k in ("thrust_min", "thrust_scale", "cmd_max", "pwm"))
_P_C0, _P_C1, _P_C2, _P_CMD_FMIN, _P_CMD_FMAX = (_H[k] for k in ("c0", "c1", "c2", "cmd_thrust_min", "cmd_thrust_max"))
#: The PIDs in parameter order, and the fields of each.
PIDS = ("rate", "attitude", "velocity", "position")
PID_FIELDS = ("kp", "ki", "kd", "kff", "i_limit", "out_limit")
_PID_LEN = 3 * len(PID_FIELDS) + 2 + 3 * 6
_O_RATE, _O_ATT, _O_VEL, _O_POS = (len(HEADER) + _PID_LEN * i for i in range(4))
_P_TRIM = len(HEADER) + 4 * _PID_LEN
_FIXED = _P_TRIM + SIZE
_DEG = 180.0 / math.pi


def pack(
    header: dict[str, float],
    pids: dict[str, dict[str, np.ndarray | float]],
    trim: np.ndarray,
    mixer: np.ndarray,
    fmin: np.ndarray,
    fmax: np.ndarray,
    schedule: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """The flat parameter vector (module docstring) from its parts.

    Parameters
    ----------
    header : dict of str to float
        Every name of :data:`HEADER`.
    pids : dict of str to dict
        Per name of :data:`PIDS`: each of :data:`PID_FIELDS` (3,), ``dt`` [s], ``wrap`` (0/1) and ``filter``
        (3, 6): per axis ``on, b0, b1, b2, a1, a2``.
    trim : ndarray, shape (SIZE,)
    mixer : ndarray, shape (n, 4)
    fmin, fmax : ndarray, shape (n,)
        [N].
    schedule : 2 ndarrays, shape (P,)
        Attitude runs, position runs at each tick.
    """
    parts = [np.array([float(header[k]) for k in HEADER])]
    for name in PIDS:
        pid = pids[name]
        parts += [np.asarray(pid[k], dtype=float).reshape(3) for k in PID_FIELDS]
        parts += [np.array([pid["dt"], pid["wrap"]], dtype=float), np.asarray(pid["filter"], dtype=float).reshape(18)]
    parts += [np.asarray(trim, dtype=float).reshape(SIZE), np.asarray(mixer, dtype=float).reshape(-1)]
    parts += [np.asarray(fmin, dtype=float), np.asarray(fmax, dtype=float), *(np.asarray(s, float) for s in schedule)]
    return np.concatenate(parts)


@leaf
def _wrap180(a: float) -> float:
    if a > 180.0:
        return a - 360.0
    if a < -180.0:
        return a + 360.0
    return a


@leaf
def _pid(p: np.ndarray, o: int, st: np.ndarray, regs: int, axis: int, desired: float, measured: float) -> float:
    """``pidUpdate`` on one axis of the PID at ``p[o:]``; its registers ``integ, prev, d1, d2`` are the four
    groups from ``st[regs]`` on."""
    r_int, r_prev, r_d1, r_d2 = regs + axis, regs + 3 + axis, regs + 6 + axis, regs + 9 + axis
    dt = p[o + 18]
    err = desired - measured
    delta = st[r_prev] - measured
    if axis == 2 and p[o + 19] != 0.0:
        err = _wrap180(err)
        delta = _wrap180(delta)
    deriv = lowpass2(p, o + 20 + 6 * axis, st, r_d1, r_d2, delta / dt)
    integ = st[r_int] + err * dt
    lim = p[o + 12 + axis]
    if lim > 0:
        integ = min(max(integ, -lim), lim)
    out = p[o + axis] * err + p[o + 6 + axis] * deriv + p[o + 3 + axis] * integ + p[o + 9 + axis] * desired
    lim = p[o + 15 + axis]
    if lim > 0:
        out = min(max(out, -lim), lim)
    st[r_int] = integ
    st[r_prev] = measured
    return out


@leaf
def _attitude_deg(x: np.ndarray, work: np.ndarray) -> tuple[float, float, float]:
    """The firmware's Euler angles (yaw-pitch-roll) [deg] of quadctl's Z-X-Y state (R into ``work[0:9]``)."""
    rotmat_into(x[3], x[4], x[5], work, 0)
    roll = math.atan2(work[7], work[8]) * _DEG
    pitch = -math.asin(min(max(work[6], -1.0), 1.0)) * _DEG
    return roll, pitch, math.atan2(work[3], work[0]) * _DEG


@leaf
def _start(p: np.ndarray, st: np.ndarray, x: np.ndarray, work: np.ndarray) -> None:
    """The registers at the first sample: the trim, the PIDs' previous measurements, the gyro filter at ``x``."""
    b = BASE
    for i in range(SIZE):
        st[b + i] = p[_P_TRIM + i]
    att = _attitude_deg(x, work)
    gain = p[_P_GB0] + p[_P_GB1] + p[_P_GB2]
    c, s = math.cos(att[2] / _DEG), math.sin(att[2] / _DEG)
    for i in range(3):
        w = x[9 + i] * _DEG
        st[b + _G1 + i] = w / gain
        st[b + _G2 + i] = w / gain
        st[b + _RPREV + i] = w
        st[b + _APREV + i] = att[i]
    for r, at in ((b + _VPREV, 6), (b + _PPREV, 0)):
        st[r], st[r + 1], st[r + 2] = x[at] * c + x[at + 1] * s, -x[at] * s + x[at + 1] * c, x[at + 2]
    st[b + _COUNT] = 0.0
    st[b + _STARTED] = 1.0


@leaf
def _position(p: np.ndarray, st: np.ndarray, x: np.ndarray, yaw_deg: float, work: np.ndarray) -> None:
    """``positionController`` + ``velocityController`` in the yaw-aligned frame: ``[roll_d, pitch_d]`` [deg]
    and the thrust command into the held set-point (work: velocity set-point at 9, outputs at 12)."""
    b = BASE
    yaw = yaw_deg / _DEG
    c, s = math.cos(yaw), math.sin(yaw)
    rx, ry, rz = p[_P_REF], p[_P_REF + 1], p[_P_REF + 2]
    sp = (rx * c + ry * s, -rx * s + ry * c, rz)
    pos = (x[0] * c + x[1] * s, -x[0] * s + x[1] * c, x[2])
    vel = (x[6] * c + x[7] * s, -x[6] * s + x[7] * c, x[8])
    for i in range(3):
        work[9 + i] = _pid(p, _O_POS, st, b + _PINT, i, sp[i], pos[i])
    for i in range(3):
        work[12 + i] = _pid(p, _O_VEL, st, b + _VINT, i, work[9 + i], vel[i])
    # attitude.pitch = -out_vx (nose up) is +out_vx nose down; attitude.roll = -out_vy.
    r = b + _HOLD_SP
    st[r] = min(max(-work[13], -p[_P_RLIM]), p[_P_RLIM])
    st[r + 1] = min(max(work[12], -p[_P_PLIM]), p[_P_PLIM])
    thrust = max(work[14] * p[_P_SCALE] + p[_P_BASE], p[_P_TMIN])
    st[r + 2] = min(max(thrust, 0.0), p[_P_CMD_MAX])


@leaf
def _duty(p: np.ndarray, cmd: float) -> float:
    """``CommandModel.duty``: the PWM duty (uncapped) of one motor command."""
    if p[_P_PWM] != 0.0:
        return max(cmd, 0.0) / p[_P_CMD_MAX]
    f = cmd / p[_P_CMD_MAX] * p[_P_CMD_FMAX]
    if f < p[_P_CMD_FMIN]:
        return 0.0
    c0, c1, c2 = p[_P_C0], p[_P_C1], p[_P_C2]
    f = max(f, c0)
    if c2 == 0:
        return (f - c0) / c1
    return (-c1 + math.sqrt(max(c1 * c1 + 4 * c2 * (f - c0), 0.0))) / (2 * c2)


@leaf
def crazyflie_step(p: np.ndarray, st: np.ndarray, x: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    """One 1 kHz tick of the firmware's cascade: the rotor thrusts [N] into ``out`` (n,) for the measured
    12-state ``x``; ``work`` holds at least ``15 + n`` floats."""
    n, period = int(p[_P_N]), int(p[_P_PERIOD])
    o_mix = _FIXED
    o_lim = o_mix + 4 * n
    o_sched = o_lim + 2 * n
    b = BASE
    if st[b + _STARTED] == 0.0:
        _start(p, st, x, work)
    phase = tick(st, b + _COUNT, period)
    att = _attitude_deg(x, work)
    gyro = (
        lowpass2(p, _P_GYRO, st, b + _G1, b + _G2, x[9] * _DEG),
        lowpass2(p, _P_GYRO, st, b + _G1 + 1, b + _G2 + 1, x[10] * _DEG),
        lowpass2(p, _P_GYRO, st, b + _G1 + 2, b + _G2 + 2, x[11] * _DEG),
    )
    if p[o_sched + period + phase] != 0.0:
        _position(p, st, x, att[2], work)
    sp = b + _HOLD_SP
    held = b + _HOLD_OUT
    if p[o_sched + phase] != 0.0:
        desired = (st[sp], st[sp + 1], p[_P_REF + 3] * _DEG)
        for i in range(3):
            rate_sp = _pid(p, _O_ATT, st, b + _AINT, i, desired[i], att[i])
            u = _pid(p, _O_RATE, st, b + _RINT, i, rate_sp, gyro[i])
            st[held + i] = min(max(u, -32767.0), 32767.0)  # saturateSignedInt16
    # The mixer, then thrust-priority capping on the duties and the vehicle's curve (motors.CommandModel).
    top = -math.inf
    for i in range(n):
        r = o_mix + 4 * i
        cmd = p[r] * st[sp + 2] + p[r + 1] * st[held] + p[r + 2] * st[held + 1] + p[r + 3] * st[held + 2]
        work[15 + i] = _duty(p, cmd)
        top = max(top, work[15 + i])
    excess = max(top - 1.0, 0.0)
    c0, c1, c2 = p[_P_C0], p[_P_C1], p[_P_C2]
    for i in range(n):
        d = min(max(work[15 + i] - excess, 0.0), 1.0)
        out[i] = min(max(c0 + c1 * d + c2 * d * d, p[o_lim + i]), p[o_lim + n + i])
