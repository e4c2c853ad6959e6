"""The public names of quadctl do not move when its rooms do; the old module names warn for one release."""

from __future__ import annotations

import importlib
import sys

import pytest

import quadctl

PUBLIC = [
    "BatchResult", "Bounds", "ConfigError", "DesignError", "Disturbance", "Equilibrium", "LinearModel", "Mismatch",
    "PlanarQuadrotor", "QuadctlError", "Quadrotor", "SimOptions", "SimResult", "SingularityError", "Setup",
    "StabilityReport", "Study", "SweepResult", "TuneResult", "Vehicle", "__version__", "analyze", "build_controller",
    "initial_state", "linearize", "load_study", "load_vehicle", "loops", "preset_names", "region_of_attraction",
    "resolve", "simulate", "simulate_batch", "sweep", "tune", "verify_step",
]  # fmt: skip


def test_the_public_names_are_these_and_each_resolves() -> None:
    assert sorted(dir(quadctl)) == sorted(PUBLIC)
    for name in PUBLIC:
        assert getattr(quadctl, name) is not None, name


@pytest.mark.parametrize(("old", "new", "name"), [
    ("quadctl.montecarlo", "quadctl.explore.sweep", "sweep"),
    ("quadctl.roa", "quadctl.explore.roa", "region_of_attraction"),
    ("quadctl.tuning", "quadctl.explore.tune", "tune"),
    ("quadctl.controllers.px4_params", "quadctl.controllers.px4.params", "parse_params"),
])  # fmt: skip
def test_a_moved_module_still_imports_for_a_release_and_says_where_it_went(old: str, new: str, name: str) -> None:
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new.rsplit(".", 1)[0].replace(".", r"\.")):
        mod = importlib.import_module(old)
    assert getattr(mod, name) is getattr(importlib.import_module(new), name)
