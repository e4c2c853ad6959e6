"""Exploring a design's world: Monte Carlo sweeps, the region of attraction, and tuning.

``sweep`` (orchestration) evaluates samples (``samples``) through the one analysis on an executor
(``executors``: in-process, a process pool or Dask) into results (``results``); ``roa`` and ``tune``
build on the same analysis.
"""

from __future__ import annotations

from quadctl.explore.results import SampleResult, SweepResult, wilson
from quadctl.explore.sweep import overrides_for, sweep

__all__ = ["SampleResult", "SweepResult", "sweep", "overrides_for", "wilson"]
