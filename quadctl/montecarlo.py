"""Deprecated: moved to :mod:`quadctl.explore` (``sweep``, ``samples``, ``executors``, ``results``); this name
is kept for one release."""

from __future__ import annotations

import warnings

from quadctl.explore.results import METRICS, Executor, SampleResult, SweepResult, wilson
from quadctl.explore.samples import evaluate_chunk, evaluate_chunks
from quadctl.explore.sweep import overrides_for, sweep

__all__ = ["SampleResult", "SweepResult", "sweep", "evaluate_chunk", "evaluate_chunks", "wilson", "Executor", "METRICS",
           "overrides_for"]  # fmt: skip

warnings.warn(
    "quadctl.montecarlo moved to quadctl.explore (sweep, samples, executors, results); the old name goes in "
    "the next release",
    DeprecationWarning,
    stacklevel=2,
)
