"""The report's loops as python-control systems, for the field's own tools (``control.bode``,
``control.feedback``, ``control.nyquist_plot``, ...).

python-control is imported here only, when asked for: the report's own path does not need it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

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
    """

    channel: str
    L: Any
    S: Any
    T: Any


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
    for i, name in enumerate(loop.channel_names):
        A, B, C = broken_loop(loop, i)
        L = control.ss(A, B, -C, 0.0) if dt_arg is None else control.ss(A, B, -C, 0.0, dt_arg)
        out[name] = ChannelLoops(name, L, control.feedback(1, L), control.feedback(L, 1))
    bs, cs = channel_ports(loop)
    closed = control.ss(loop.A, bs.T, cs, 0.0) if dt_arg is None else control.ss(loop.A, bs.T, cs, 0.0, dt_arg)
    return out, closed
