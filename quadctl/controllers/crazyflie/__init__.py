"""The Crazyflie firmware's PID cascade: its parameters (``params``), the mixer and motor-command model
(``motors``) and the law with its linearisation (``cascade``)."""

from __future__ import annotations

from quadctl.controllers.crazyflie.cascade import CrazyflieCascade
from quadctl.controllers.crazyflie.motors import CommandModel, legacy_mixer
from quadctl.controllers.crazyflie.params import BUILD, DEFAULTS, CrazyflieParams, parse_params
from quadctl.controllers.spec import CrazyflieSpec

__all__ = [
    "BUILD",
    "DEFAULTS",
    "CommandModel",
    "CrazyflieCascade",
    "CrazyflieParams",
    "CrazyflieSpec",
    "legacy_mixer",
    "parse_params",
]
