"""Deprecated: moved to :mod:`quadctl.explore.tune` (this name is kept for one release)."""

from __future__ import annotations

import warnings

from quadctl.explore.tune import *  # noqa: F403
from quadctl.explore.tune import __all__  # noqa: F401

warnings.warn(
    "quadctl.tuning moved to quadctl.explore.tune; the old name goes in the next release",
    DeprecationWarning,
    stacklevel=2,
)
