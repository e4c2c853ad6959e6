"""Moved to :mod:`quadctl.controllers.schedule` (the Crazyflie's cascade shares it); kept as a name."""

from __future__ import annotations

from quadctl.controllers.schedule import MAX_PERIOD, Schedule

__all__ = ["MAX_PERIOD", "Schedule"]
