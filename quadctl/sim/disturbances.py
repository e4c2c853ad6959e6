"""External disturbances as small frozen records, encoded for the compiled integrator.

Each :class:`Disturbance` is a force [N] or torque [N m] vector in the world or
body frame with a time profile:

``constant``  the vector on ``[start, end)``
``ramp``      from 0 at ``start`` growing linearly to the vector at ``end``, then held
``sine``      ``vector * sin(2 pi freq_hz (t - start) + phase)`` on ``[start, end)``
``pulse``     a (1 - cos) gust: ``vector * (1 - cos(2 pi (t - start) / (end - start))) / 2`` on ``[start, end)``

Wind is a world-frame force; a payload offset a body-frame torque.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from quadctl.errors import ConfigError

__all__ = ["Disturbance", "encode", "evaluate"]

KINDS = ("constant", "ramp", "sine", "pulse")
#: Column layout of the encoded table, one row per disturbance.
N_COLS = 10


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """One external force or torque.

    Parameters
    ----------
    kind : {"constant", "ramp", "sine", "pulse"}
    target : {"force", "torque"}
    frame : {"world", "body"}
    vector : 3 floats
        [N] or [N m].
    start, end : float
        [s]; ``end`` may be ``inf`` (not for ``ramp`` and ``pulse``).
    freq_hz, phase : float
        ``sine`` only [Hz, rad].
    """

    kind: Literal["constant", "ramp", "sine", "pulse"]
    target: Literal["force", "torque"]
    vector: tuple[float, float, float]
    frame: Literal["world", "body"] = "world"
    start: float = 0.0
    end: float = math.inf
    freq_hz: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError("disturbance.kind", f"must be one of {', '.join(KINDS)}", self.kind)
        if self.target not in ("force", "torque"):
            raise ConfigError("disturbance.target", "must be 'force' or 'torque'", self.target)
        if self.frame not in ("world", "body"):
            raise ConfigError("disturbance.frame", "must be 'world' or 'body'", self.frame)
        vec = np.asarray(self.vector, dtype=float)
        if vec.shape != (3,) or not np.all(np.isfinite(vec)):
            raise ConfigError("disturbance.vector", "must be 3 finite numbers", self.vector)
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ConfigError("disturbance.start", "must be >= 0 [s]", self.start)
        if not self.end > self.start:
            raise ConfigError("disturbance.end", f"must be > start = {self.start} s", self.end)
        if self.kind in ("ramp", "pulse") and not math.isfinite(self.end):
            raise ConfigError("disturbance.end", f"a {self.kind} needs a finite end time [s]", self.end)
        if self.kind == "sine" and not (math.isfinite(self.freq_hz) and self.freq_hz > 0):
            raise ConfigError("disturbance.freq_hz", "a sine needs freq_hz > 0", self.freq_hz)


def encode(disturbances: Sequence[Disturbance]) -> np.ndarray:
    """Table (d, 10): ``[kind, is_torque, is_body, vx, vy, vz, start, end, freq_hz, phase]``."""
    rows = [
        [KINDS.index(d.kind), d.target == "torque", d.frame == "body", *d.vector, d.start, d.end, d.freq_hz, d.phase]
        for d in disturbances
    ]
    return np.asarray(rows, dtype=float).reshape(-1, N_COLS)


def evaluate(table: np.ndarray, t: float) -> np.ndarray:
    """Profile value of each row at time ``t``, shape (d,): the factor its vector is scaled by."""
    from quadctl.sim.kernel import profile

    return np.array([profile(row, float(t)) for row in table])
