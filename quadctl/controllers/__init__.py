"""Controllers: the :class:`~quadctl.controllers.base.Controller` protocol and its implementations."""

from __future__ import annotations

from quadctl.controllers.base import ConstantThrusts, Controller, HoverFeedforward, StateFeedback

__all__ = ["ConstantThrusts", "Controller", "HoverFeedforward", "StateFeedback"]
