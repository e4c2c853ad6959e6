"""Deprecated: moved to :mod:`quadctl.controllers.px4.params` (this name is kept for one release)."""

from __future__ import annotations

import warnings

from quadctl.controllers.px4.params import *  # noqa: F403
from quadctl.controllers.px4.params import __all__  # noqa: F401

warnings.warn(
    "quadctl.controllers.px4_params moved to quadctl.controllers.px4.params; the old name goes in the next release",
    DeprecationWarning,
    stacklevel=2,
)
