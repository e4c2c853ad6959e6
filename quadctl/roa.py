"""Deprecated: moved to :mod:`quadctl.explore.roa` (this name is kept for one release)."""

from __future__ import annotations

import warnings

from quadctl.explore.roa import *  # noqa: F403
from quadctl.explore.roa import __all__  # noqa: F401

warnings.warn(
    "quadctl.roa moved to quadctl.explore.roa; the old name goes in the next release",
    DeprecationWarning,
    stacklevel=2,
)
