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

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from quadctl.validation import Record

__all__ = ["Disturbance", "encode", "evaluate"]

KINDS = ("constant", "ramp", "sine", "pulse")
#: Column layout of the encoded table, one row per disturbance.
N_COLS = 10

Vec3 = tuple[float, float, float]


class Disturbance(Record):
    """One external force or torque (also the ``simulation.disturbances[i]`` section of a study).

    Parameters
    ----------
    kind : {"constant", "ramp", "sine", "pulse"}
    target : {"force", "torque"}
    vector : 3 floats
        [N] or [N m].
    frame : {"world", "body"}
    start : float
        [s], >= 0.
    end : float or None
        [s], > start; None = until the end of the run (not for ``ramp`` and ``pulse``).
    freq_hz, phase : float
        ``sine`` only [Hz, rad].
    """

    _path = "disturbance"

    kind: Literal["constant", "ramp", "sine", "pulse"]
    target: Literal["force", "torque"] = "force"
    vector: Vec3
    frame: Literal["world", "body"] = "world"
    start: float = Field(default=0.0, ge=0, description="[s]")
    end: float | None = Field(default=None, gt=0, validate_default=True, description="[s]; omit for 'until the end'")
    freq_hz: float = Field(default=0.0, ge=0, validate_default=True, description="[Hz], sine only")
    phase: float = Field(default=0.0, description="[rad], sine only")

    @field_validator("end")
    @classmethod
    def _after_start(cls, end: float | None, info: ValidationInfo) -> float | None:
        start, kind = info.data.get("start"), info.data.get("kind")
        if end is None:
            if kind in ("ramp", "pulse"):
                raise ValueError(f"a {kind} needs a finite end time [s]")
            return None
        if start is not None and not end > start:
            raise ValueError(f"must be > start = {start:g} s, got {end:g}")
        return end

    @field_validator("freq_hz")
    @classmethod
    def _sine_frequency(cls, freq: float, info: ValidationInfo) -> float:
        if info.data.get("kind") == "sine" and not freq > 0:
            raise ValueError(f"a sine needs freq_hz > 0, got {freq:g}")
        return freq

    @property
    def end_time(self) -> float:
        """``end`` with None as infinity [s]."""
        return math.inf if self.end is None else self.end


def encode(disturbances: Sequence[Disturbance]) -> np.ndarray:
    """Table (d, 10): ``[kind, is_torque, is_body, vx, vy, vz, start, end, freq_hz, phase]``."""
    rows = [
        [
            KINDS.index(d.kind),
            d.target == "torque",
            d.frame == "body",
            *d.vector,
            d.start,
            d.end_time,
            d.freq_hz,
            d.phase,
        ]
        for d in disturbances
    ]
    return np.asarray(rows, dtype=float).reshape(-1, N_COLS)


def evaluate(table: np.ndarray, t: float) -> np.ndarray:
    """Profile value of each row at time ``t``, shape (d,): the factor its vector is scaled by."""
    from quadctl.sim.kernel import profile

    return np.array([profile(table, k, float(t)) for k in range(len(table))])
