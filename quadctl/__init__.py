"""quadctl: a control-design workbench for quadrotor hover stabilisation.

The plant, linearisation and vehicle API import eagerly (numpy, scipy,
pydantic); simulation, controllers and analysis are loaded on first use so that
``import quadctl`` and the CLI start quickly.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from quadctl.errors import ConfigError, DesignError, QuadctlError, SingularityError
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Equilibrium, PlanarQuadrotor, Quadrotor
from quadctl.vehicle import Vehicle, load_vehicle, preset_names

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DesignError",
    "QuadctlError",
    "SingularityError",
    "LinearModel",
    "linearize",
    "Equilibrium",
    "PlanarQuadrotor",
    "Quadrotor",
    "Vehicle",
    "load_vehicle",
    "preset_names",
    "__version__",
]

# Loaded on first use: the simulator pulls in numba, the analysis python-control. They are public
# (in ``__all__``, so the API reference and ``from quadctl import *`` see them) without being imported here.
_LAZY: dict[str, str] = {
    "simulate": "quadctl.sim",
    "simulate_batch": "quadctl.sim",
    "initial_state": "quadctl.sim",
    "SimOptions": "quadctl.sim",
    "Disturbance": "quadctl.sim",
    "Mismatch": "quadctl.sim",
    "Bounds": "quadctl.sim",
    "SimResult": "quadctl.sim",
    "BatchResult": "quadctl.sim",
    "build_controller": "quadctl.controllers",
    "load_study": "quadctl.study",
    "resolve": "quadctl.study",
    "Study": "quadctl.study",
    "Setup": "quadctl.analysis.setup",
    "analyze": "quadctl.analysis.stability",
    "verify_step": "quadctl.analysis.verification",
    "StabilityReport": "quadctl.analysis.stability",
    "sweep": "quadctl.explore.sweep",
    "SweepResult": "quadctl.explore.results",
    "tune": "quadctl.explore.tune",
    "TuneResult": "quadctl.explore.tune",
    "region_of_attraction": "quadctl.explore.roa",
    "judged_report": "quadctl.explore.uncertainty",
    "loops": "quadctl.study",
}

__all__ += list(_LAZY)


def __dir__() -> list[str]:
    return sorted(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value  # found directly from now on (and by tools that read the namespace: pdoc)
        return value
    raise AttributeError(f"module 'quadctl' has no attribute {name!r}")
