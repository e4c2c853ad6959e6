"""The public names of quadctl do not move when its rooms do; the old module names warn for one release."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

import quadctl

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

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


def test_import_quadctl_loads_nothing_until_a_name_is_used() -> None:
    """Issue 34: ``import quadctl`` took 0.31 s (numpy, scipy, pydantic for the plant and the vehicle). Now
    every public name loads on first use, the static list is the lazy table, and ``quadctl.linearize`` stays
    the function when the submodule of that name is imported."""
    import subprocess

    code = (
        "import sys, quadctl\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'pydantic', 'numba', 'control') if m in sys.modules))\n"
        "import quadctl.analysis.setup\n"
        "print(callable(quadctl.linearize), quadctl.sim.__name__, quadctl.Quadrotor.__module__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[:2] == ["[]", "True quadctl.sim quadctl.plant"]
    assert quadctl.__all__ == ["ConfigError", "DesignError", "QuadctlError", "SingularityError", "__version__",
                               *quadctl._LAZY]  # fmt: skip
    with pytest.raises(AttributeError, match="no attribute 'nowhere'"):
        quadctl.nowhere  # noqa: B018
    assert not hasattr(quadctl, "nowhere.sub")  # a dotted name is no submodule lookup (and no ImportError)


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


def _bryson(max_state: Sequence[float], max_input: Sequence[float], n: int, integrals: Sequence[float] = ()):
    """Bryson's rule ``Q = diag(1 / max^2)`` over the 12 states, zero on the motor states and the commands in
    flight the design adds, the integrals last; ``R = diag(1 / max_input^2)``."""
    q = np.zeros(n)
    q[:12] = 1.0 / np.square(max_state)
    if integrals:
        q[n - len(integrals) :] = 1.0 / np.square(integrals)
    return np.diag(q), np.diag(1.0 / np.square(max_input))


_DEG15 = np.radians(15.0)
_CRAZYFLIE_MAX = [0.2, 0.2, 0.2, _DEG15, _DEG15, _DEG15, 1, 1, 1, 3, 3, 3]  # configs/crazyflie_lqi.yaml's bryson
_CRAZYFLIE_INPUT = [0.15, 5e-4, 5e-4, 5e-4]


@pytest.mark.parametrize(
    ("study", "integrals"),
    [(None, ()), (CONFIGS / "crazyflie_lqi.yaml", (0.2, 0.2, 0.1, 1.0))],
    ids=["default-lag-aware-lqr", "lag-aware-lqi"],
)
def test_control_dlqr_on_the_study_s_design_model_gives_the_study_s_gain(study, integrals) -> None:
    """Issue 34: ``setup.linear_model`` had rotor-thrust inputs on a ``wrench`` study, and ``control.dlqr`` on
    it gave a false 136 % mismatch. ``design_model`` is the model the gain was solved on (wrench inputs, ZOH
    at 500 Hz, the motor states and the command in flight), named by its states and inputs."""
    import control

    st = quadctl.load_study(study, overrides=["steps=[]"])
    s = st.setup
    dm = s.design_model
    assert dm.input_names == ("u1", "Mx", "My", "Mz") and dm.dt == pytest.approx(0.002)
    assert dm.state_names[12:16] == ("lagged_u1", "lagged_Mx", "lagged_My", "lagged_Mz")
    Q, R = _bryson(_CRAZYFLIE_MAX, _CRAZYFLIE_INPUT, dm.n_states, integrals)
    K, _, _ = control.dlqr(dm.A, dm.B, Q, R)
    d = s.design.controller.design
    ours = np.hstack([d.Kx, d.Kw, d.Kq] + ([d.Ki] if integrals else []))
    assert np.max(np.abs(K - ours)) <= 1e-9 * np.max(np.abs(ours))
    assert s.input_model.input_names == dm.input_names and s.input_model.dt is None
    assert s.thrust_model.input_names == ("F1", "F2", "F3", "F4")
    with pytest.warns(DeprecationWarning, match="thrust_model"):
        assert s.linear_model is s.thrust_model


def test_the_rigid_body_lqr_s_design_model_is_its_input_model_discretised() -> None:
    import control

    st = quadctl.load_study(overrides=["steps=[]", "controller.design_model=rigid_body"])
    s = st.setup
    dm = s.design_model
    assert dm.state_names == s.input_model.state_names and dm.n_states == 12
    np.testing.assert_allclose(dm.A, s.input_model.discretize(500.0).A, rtol=0, atol=1e-15)
    Q, R = _bryson(_CRAZYFLIE_MAX, _CRAZYFLIE_INPUT, 12)
    K, _, _ = control.dlqr(dm.A, dm.B, Q, R)
    assert np.max(np.abs(K - s.design.gain)) <= 1e-9 * np.max(np.abs(K))
