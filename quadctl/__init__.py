"""quadctl: a control-design workbench for quadrotor hover stabilisation.

Every public name is loaded on first use (PEP 562): ``import quadctl`` costs the
package's errors alone, and ``quadctl.load_study`` then imports what a study
needs (numpy, scipy, pydantic; numba and python-control for the simulation and
the analysis). Submodules load the same way (``quadctl.sim`` after a bare
``import quadctl``).
"""

from __future__ import annotations

import sys
import types
from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

from quadctl.errors import ConfigError, DesignError, QuadctlError, SingularityError

if TYPE_CHECKING:  # what static tools see; at run time, __getattr__ below
    from quadctl.analysis.setup import Setup
    from quadctl.analysis.stability import StabilityReport, analyze
    from quadctl.analysis.verification import verify_step
    from quadctl.controllers import build_controller
    from quadctl.explore.results import SweepResult
    from quadctl.explore.roa import region_of_attraction
    from quadctl.explore.sweep import sweep
    from quadctl.explore.tune import TuneResult, tune
    from quadctl.explore.uncertainty import judged_report
    from quadctl.linearize import LinearModel, linearize
    from quadctl.plant import Equilibrium, PlanarQuadrotor, Quadrotor
    from quadctl.sim import (
        BatchResult,
        Bounds,
        Disturbance,
        Mismatch,
        SimOptions,
        SimResult,
        initial_state,
        simulate,
        simulate_batch,
    )
    from quadctl.study import Study, load_study, loops, resolve
    from quadctl.vehicle import Vehicle, load_vehicle, preset_names

__version__ = "0.1.0"

# Literal, so linters see the lazy names as exported; a test checks it is the errors, __version__ and _LAZY.
__all__ = [
    "ConfigError",
    "DesignError",
    "QuadctlError",
    "SingularityError",
    "__version__",
    "LinearModel",
    "linearize",
    "Equilibrium",
    "PlanarQuadrotor",
    "Quadrotor",
    "Vehicle",
    "load_vehicle",
    "preset_names",
    "simulate",
    "simulate_batch",
    "initial_state",
    "SimOptions",
    "Disturbance",
    "Mismatch",
    "Bounds",
    "SimResult",
    "BatchResult",
    "build_controller",
    "load_study",
    "resolve",
    "Study",
    "Setup",
    "analyze",
    "verify_step",
    "StabilityReport",
    "sweep",
    "SweepResult",
    "tune",
    "TuneResult",
    "region_of_attraction",
    "judged_report",
    "loops",
]

# Loaded on first use: numpy, scipy and pydantic made ``import quadctl`` 0.31 s (benchmarks/bench_cli.py,
# 2026-12-21), the simulator pulls in numba, the analysis python-control. They are public (in ``__all__``, so
# the API reference and ``from quadctl import *`` see them) without being imported here.
_LAZY: dict[str, str] = {
    "LinearModel": "quadctl.linearize",
    "linearize": "quadctl.linearize",
    "Equilibrium": "quadctl.plant",
    "PlanarQuadrotor": "quadctl.plant",
    "Quadrotor": "quadctl.plant",
    "Vehicle": "quadctl.vehicle",
    "load_vehicle": "quadctl.vehicle",
    "preset_names": "quadctl.vehicle",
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


def __dir__() -> list[str]:
    return sorted(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value  # found directly from now on (and by tools that read the namespace: pdoc)
        return value
    if not name.startswith("__") and "." not in name and find_spec(f"{__name__}.{name}") is not None:
        return import_module(f"{__name__}.{name}")  # a submodule: importing it binds it here too
    raise AttributeError(f"module 'quadctl' has no attribute {name!r}")


class _Package(types.ModuleType):
    """The package's module type: the public ``quadctl.linearize`` is the function, though importing the
    submodule of that name (which anything that linearises does) makes the import system bind the module
    here, after it has run."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "linearize" and isinstance(value, types.ModuleType):
            value = value.linearize
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
