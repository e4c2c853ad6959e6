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
    "initial_state", "judged_report", "linearize", "load_study", "load_vehicle", "loops", "preset_names",
    "region_of_attraction",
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


def test_margins_and_steps_are_looked_up_by_name_as_the_json_keys_them() -> None:
    """Issue 34: ``rep.margins["Mx"]`` raised TypeError (a tuple in Python, a mapping keyed by channel in the
    JSON). Now a name finds the record the JSON keys by it; positions and iteration work as before."""
    import pickle

    import quadctl

    rep = quadctl.load_study().report()
    d = rep.to_dict()
    assert rep.margins["Mx"].to_dict() == d["margins"]["Mx"]
    assert rep.margins["Mx"] is rep.margins[1] and [m.channel for m in rep.margins] == list(d["margins"])
    x = rep.steps["x"]
    assert x.axis == "x" and x is next(s for s in rep.steps if s.axis == "x")
    with pytest.raises(KeyError, match="no channel of that name; there are u1, Mx, My, Mz"):
        rep.margins["Mq"]
    twice = quadctl.load_study(overrides=["steps=[{axis: x, size: 0.1}, {axis: x, size: 0.2}]"]).report()
    with pytest.raises(KeyError, match="names 2 records"):
        twice.steps["x"]
    back = pickle.loads(pickle.dumps(rep.margins))
    assert back["Mz"].phase_margin_deg == rep.margins["Mz"].phase_margin_deg and back.key == "channel"
