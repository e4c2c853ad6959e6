"""PX4's multicopter cascade from a PX4 parameter set: the parameters (``params``), the tune on a vehicle
(``tune``: gains, rates, allocator, ESC curve), PX4's filters (``filters``) and the law with its
linearisation (``cascade``)."""

from __future__ import annotations

from quadctl.controllers.px4.cascade import Loops, PX4Cascade
from quadctl.controllers.px4.params import MAX_ROTORS, PX4Params, format_qgc, parse_params, read_params
from quadctl.controllers.px4.tune import PX4Tune, allocation_matrix, thrust_curve_at, thrust_signal, vehicle_allocator
from quadctl.controllers.spec import PX4Spec

__all__ = [
    "PX4Spec",
    "PX4Tune",
    "PX4Cascade",
    "Loops",
    "allocation_matrix",
    "thrust_curve_at",
    "thrust_signal",
    "vehicle_allocator",
    "MAX_ROTORS",
    "PX4Params",
    "format_qgc",
    "parse_params",
    "read_params",
]
