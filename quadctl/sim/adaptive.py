"""Reference integration with scipy's adaptive RK45 / DOP853 (one run; same model and motor law as RK4)."""

from __future__ import annotations

from typing import Any

import numpy as np

from quadctl.plant import quat_state_to_state
from quadctl.sim import kernel

__all__ = ["advance_adaptive"]


def advance_adaptive(
    S: np.ndarray,
    W: np.ndarray,
    cmd: np.ndarray,
    t0: float,
    dt: float,
    sub: int,
    P: np.ndarray,
    D: np.ndarray,
    limits: np.ndarray,
    status: np.ndarray,
    event_t: np.ndarray,
    X: np.ndarray,
    rec: dict[str, np.ndarray],
    k0: int,
    stride: int,
    method: str,
    rtol: float,
    atol: float,
) -> None:
    """Integrate run 0 over one controller interval of ``sub`` physics steps, in place.

    Arguments are those of :func:`quadctl.sim.kernel.advance`; ``rec`` holds the recordings
    ``x, q, w, f, cmd``. The state is sampled (and the bounds checked) at every physics step.
    """
    from scipy.integrate import solve_ivp

    p = P[0]
    kF, wmin, wmax, tau = p[2], p[3], p[4], p[5]
    wc = np.sqrt(np.clip(cmd[0], kF * wmin**2, kF * wmax**2) / kF)
    w0 = W[0].copy()
    out = np.empty(13)

    def speed(t: float) -> Any:
        return wc if tau <= 0 else wc + (w0 - wc) * np.exp(-(t - t0) / tau)

    def f(t: float, s: np.ndarray) -> np.ndarray:
        kernel.derivative(s, kF * speed(t) ** 2, t, p, D, out)
        return out.copy()

    t_end = t0 + sub * dt
    t_eval = t0 + np.arange(1, sub + 1) * dt
    sol = solve_ivp(f, (t0, t_end), S[0], method=method.upper(), rtol=rtol, atol=atol, t_eval=t_eval)
    s, w = S[0], W[0]
    lim = limits[0]
    for k in range(sub):
        s = sol.y[:, k].copy()
        s[3:7] /= np.linalg.norm(s[3:7])
        w = speed(t_eval[k])
        g = k0 + k + 1
        if g % stride == 0:
            r = g // stride
            rec["x"][0, r] = quat_state_to_state(s)
            rec["q"][0, r] = s[3:7]
            rec["w"][0, r] = w
            rec["f"][0, r] = kF * w**2
            rec["cmd"][0, r] = cmd[0]
        if (
            not np.all(np.isfinite(s))
            or np.linalg.norm(s[0:3] - lim[5:8]) > lim[0]
            or np.linalg.norm(s[7:10]) > lim[1]
            or np.linalg.norm(s[10:13]) > lim[2]
        ):
            status[0], event_t[0] = kernel.STATUS_DIVERGED, t_eval[k]
            break
        if lim[4] != 0.0 and s[2] < lim[3]:
            status[0], event_t[0] = kernel.STATUS_CRASHED, t_eval[k]
            break
    S[0] = s
    W[0] = w
    X[0] = quat_state_to_state(s)
