"""The MPC designed with the motors in the model (issue 31, item 2): where no constraint binds it is the
lag-aware DLQR, loop and move; where one binds it flies within it on the measured vehicle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import quadctl
from quadctl.controllers.lag import LagAugmentedLQR
from quadctl.controllers.mpc_lag import LagAugmentedMPC
from tests.test_lag_design import _match

ROOT = Path(__file__).resolve().parents[1]
MPC = ROOT / "configs" / "crazyflie_mpc.yaml"


def _twin_lqr(study: quadctl.Study, delay: int) -> quadctl.Study:
    """The lag-aware LQR with the MPC's weights, rate and delay."""
    c = study.spec.controller
    lqr = {"type": "lqr", "rate_hz": c.rate_hz, "design_model": "lag_augmented", "Q": list(c.Q), "R": list(c.R)}
    return quadctl.load_study(MPC, overrides=[f"controller={lqr}", f"simulation.delay_steps={delay}", "steps=[]"])


@pytest.mark.parametrize("delay", [0, 1])
def test_where_no_constraint_binds_the_lag_aware_mpc_is_the_lag_aware_dlqr(delay: int) -> None:
    study = quadctl.load_study(MPC, overrides=[f"simulation.delay_steps={delay}", "steps=[]"])
    mpc = study.build_controller()
    assert isinstance(mpc, LagAugmentedMPC)
    twin = _twin_lqr(study, delay)
    lqr = twin.build_controller()
    assert isinstance(lqr, LagAugmentedLQR)
    # The terminal cost is the lag-aware DARE's: the unconstrained MPC gain is the DLQR gain.
    np.testing.assert_allclose(mpc.K_full, np.hstack([lqr.design.Kx, lqr.design.Kw, lqr.design.Kq]),
                               rtol=1e-9, atol=1e-9 * np.abs(mpc.K_full).max())  # fmt: skip
    a, b = study.report(), twin.report()
    _match(a.eigenvalues, b.eigenvalues, 1e-9, (lqr.design.pole, 0.0), 1e-4)
    # The same moves over a small flight (no constraint binds), and no QP was solved for any.
    eq = study.equilibrium
    x = eq.x.copy()
    x[[0, 3, 6]] += [0.02, 0.01, 0.05]
    mpc.reset()
    lqr.reset()
    for k in range(30):
        fm, fl = mpc.compute(k / 100, x), lqr.compute(k / 100, x)
        np.testing.assert_allclose(fm, fl, rtol=0, atol=1e-9)
        x = x + 0.002 * np.array([0, 0, 0, -0.5 * x[3], 0, 0, 0, 0, 0, 0, 0, 0])  # a state that moves
    assert mpc.info().unconstrained == 30 and mpc.info().fallbacks == 0


def test_the_shipped_mpc_study_flies_the_measured_vehicle_with_a_constraint_binding() -> None:
    rep = quadctl.load_study(MPC).report()
    assert rep.passed and rep.verdict == "stable"
    assert min(m.phase_margin_deg for m in rep.margins) >= 45
    assert min(m.delay_margin_s for m in rep.margins) >= 0.01
    x = next(s for s in rep.steps if s.axis == "x")
    assert all(s.status == "ok" for s in rep.steps)
    # The 1 m step rides the 15 deg tilt limit (soft), and QPs were solved for it.
    assert x.nonlinear.peak_tilt_deg == pytest.approx(15.0, abs=0.1)
    assert x.sim.controller_info.solves > x.sim.controller_info.unconstrained


def test_the_motor_thrusts_the_mpc_predicts_are_bounded(rng: np.random.Generator) -> None:
    """A rotor reaches its limit after the lag: the QP bounds the predicted motor thrusts as well as the
    commanded ones. Its motor rows, for any start and move sequence, are the motor thrusts the prediction
    model flies (the lagged motor state through the mixer inverse), bounded by the rotors' range."""
    study = quadctl.load_study(MPC)
    mpc = study.build_controller()
    assert isinstance(mpc, LagAugmentedMPC)
    qp, model = mpc.qp, mpc.prediction
    N, m, r = qp.horizon, qp.n_inputs, 4
    tilt_rows = 2 * 2 * N  # two angles per step, upper and lower rows with the soft slack
    assert qp.A.shape[0] == r * N + tilt_rows + r * N + qp.n_slack
    to_thrusts = study.plant.vehicle.mixer_inv
    rows = slice(r * N + tilt_rows, 2 * r * N + tilt_rows)
    for _ in range(3):
        dx0 = 1e-2 * rng.normal(size=model.Ad.shape[0])
        U = 1e-2 * rng.normal(size=N * m)
        x, flown = dx0, []
        for k in range(N):
            x = model.Ad @ x + model.Bd @ U[k * m : (k + 1) * m]
            flown.append(to_thrusts @ x[12 : 12 + m])
        z = np.concatenate([U, np.zeros(qp.n_slack)])
        np.testing.assert_allclose(qp.A[rows] @ z - qp.L[rows] @ dx0, np.concatenate(flown), rtol=1e-9, atol=1e-14)
    v, f_hover = study.plant.vehicle, study.equilibrium.thrusts
    np.testing.assert_allclose(qp.l0[rows], np.tile(v.thrust_min - f_hover, N), atol=1e-15)
    np.testing.assert_allclose(qp.u0[rows], np.tile(v.thrust_max - f_hover, N), atol=1e-15)


def test_the_rigid_body_mpc_fails_on_the_measured_vehicle() -> None:
    """The teaching contrast: designed on ideal motors, judged on the measured Crazyflie. The verdict is the
    linear loop's; no flight is needed for it (notebook 05 flies this design: past 90 deg of tilt at 0.41 s)."""
    overrides = ["controller.design_model=rigid_body", "steps=[]", "simulation.initial_offset={}"]
    rep = quadctl.load_study(MPC, overrides=overrides).report()
    assert rep.recovery is None
    assert not rep.passed and rep.verdict == "unstable"
