"""The report's loops as python-control systems, for the field's own tools (``control.bode``,
``control.feedback``, ``control.nyquist_plot``, ...).

python-control is imported here only, when asked for: the report's own path does not need it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from quadctl.analysis.closed_loop import broken_loop, channel_ports
from quadctl.analysis.stability import StabilityReport

__all__ = ["ChannelLoops", "loops"]


@dataclasses.dataclass(frozen=True, eq=False)
class ChannelLoops:
    """One plant input's loops (``control.StateSpace``, discrete with the loop's ``dt`` when sampled).

    Attributes
    ----------
    channel : str
    L : control.StateSpace
        The loop broken at this input, the other inputs closed: ``L = -C (sI - A)^-1 B`` (negative
        feedback, as ``control.stability_margins`` takes it).
    S, T : control.StateSpace
        Sensitivity ``1 / (1 + L)`` and complementary sensitivity ``L / (1 + L)``.
    L_frd : control.FRD
        ``L`` evaluated on 4000 log-spaced frequencies up to Nyquist, with the report's gain and phase
        crossover frequencies of this channel among them. Give this one to ``control.margin`` /
        ``control.stability_margins``: on a state space they convert to polynomials, which for the 16-24
        state sampled ``L`` (poles clustered near z = 1) gives PM ~ 0 deg and GM ~ 0 dB on every channel;
        on ``L_frd`` they give the report's margins (``tests/test_interop.py``).
    """

    channel: str
    L: Any
    S: Any
    T: Any
    L_frd: Any = None


def loops(source: Any) -> tuple[dict[str, ChannelLoops], Any]:
    """Per plant input channel, the broken loop and its sensitivities, and the closed loop.

    Parameters
    ----------
    source : StabilityReport or Study
        A report, or a study (analysed first).

    Returns
    -------
    channels : dict of str to ChannelLoops
    closed : control.StateSpace
        The closed loop from an injection at every plant input to the commands arriving there.
    """
    import control

    report = source if isinstance(source, StabilityReport) else source.report()
    loop = report.loop
    dt_arg = loop.dt
    out: dict[str, ChannelLoops] = {}
    margins = {m.channel: m for m in report.margins}
    for i, name in enumerate(loop.channel_names):
        A, B, C = broken_loop(loop, i)
        L = control.ss(A, B, -C, 0.0) if dt_arg is None else control.ss(A, B, -C, 0.0, dt_arg)
        w = _grid(dt_arg, margins.get(name))
        frd = control.frd(control.frequency_response(L, w).complex.reshape(-1), w, dt_arg or 0)
        out[name] = ChannelLoops(name, L, control.feedback(1, L), control.feedback(L, 1), frd)
    bs, cs = channel_ports(loop)
    closed = control.ss(loop.A, bs.T, cs, 0.0) if dt_arg is None else control.ss(loop.A, bs.T, cs, 0.0, dt_arg)
    return out, closed


def _grid(dt: float | None, m: Any) -> np.ndarray:
    """4000 log-spaced frequencies [rad/s] from 1e-3 to just below Nyquist (1e4 rad/s when continuous), with
    the channel's gain and phase crossovers added: an FRD's margins are read at its own points."""
    hi = 1e4 if dt is None else 0.999 * np.pi / dt
    w = np.geomspace(1e-3, hi, 4000)
    if m is None:
        return w
    extra = [m.gain_crossover_rad_s, m.phase_crossover_rad_s, *(c.frequency_rad_s for c in m.crossings)]
    return np.unique(np.concatenate([w, [x for x in extra if x and 0 < x < hi]]))
