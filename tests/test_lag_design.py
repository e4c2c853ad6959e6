"""The lag-augmented LQR: the design model with the motors in it, its motor-state observer, and the loop flown."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import quadctl
from quadctl.analysis.modes import min_damping
from quadctl.cli import app
from quadctl.controllers.lag import PREDICTOR_DELAY, LagAugmentedLQR, _augmented_weights, integral_weights

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


def _match(found: np.ndarray, expected: np.ndarray, tol: float, repeated: tuple[float, ...], rtol: float) -> None:
    """Every expected eigenvalue is found, each used once (greedy nearest match); those in ``repeated``
    within ``rtol`` (a defective eigenvalue of multiplicity k splits at eps^(1/k) in round-off)."""
    left = list(found)
    for e in expected:
        i = int(np.argmin([abs(f - e) for f in left]))
        t = rtol if any(abs(e - r) < 1e-6 for r in repeated) else tol
        assert abs(left[i] - e) < t * max(1.0, abs(e)), (e, left[i])
        left.pop(i)
    assert not left


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_flown_loop_is_the_designed_loop_and_the_observer_separation_principle(delay: int) -> None:
    """On the vehicle it was designed for, the report's closed loop has exactly the eigenvalues of the
    design (the lag- and delay-augmented model under its LQR gain) and the observer's error pole p four
    times: the law's own commands in flight are the loop's delay line, held once."""
    study = quadctl.load_study(overrides=[f"simulation.delay_steps={delay}", "steps=[]"])
    law = study.controller
    assert isinstance(law, LagAugmentedLQR)
    D = law.design
    m, n = 4, 12 + 4 + 4 * delay
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    A[:12, :12], A[:12, 12:16] = D.Ad, D.Aw
    A[12:16, 12:16] = D.a * np.eye(4)
    first = np.vstack([D.Bx, (1 - D.a) * np.eye(4)])
    if delay == 0:
        B[:16] = first
    else:
        A[:16, 16:20] = first
        for j in range(delay - 1):
            A[16 + 4 * j : 20 + 4 * j, 20 + 4 * j : 24 + 4 * j] = np.eye(4)
        B[16 + 4 * (delay - 1) :] = np.eye(4)
    K = np.hstack([D.Kx, D.Kw, D.Kq])
    expected = np.concatenate([np.linalg.eigvals(A - B @ K), np.full(4, D.pole)])
    rep = study.report()
    assert len(rep.eigenvalues) == len(expected)
    # p four times, and the deadbeat modes at 0 of the delayed design, are repeated: they split in round-off.
    _match(rep.eigenvalues, expected, 1e-9, (D.pole, 0.0), 1e-4)


def test_the_observer_error_decays_at_its_pole_whatever_the_motors_do() -> None:
    """Drive the discrete design model with random commands and a motor state the observer does not know:
    the estimation error obeys e[k+1] = p e[k] exactly (to round-off), p = exp(-2 pi f_o dt)."""
    law = quadctl.load_study(overrides=["simulation.delay_steps=0", "controller.observer_bandwidth_hz=30"]).controller
    D = law.design
    assert D.pole == pytest.approx(np.exp(-2 * np.pi * 30 / 500), rel=1e-15)
    rng = np.random.default_rng(3)
    x, w = np.zeros(12), rng.normal(0, 1e-3, 4)
    w_hat = np.zeros(4)
    errors = []
    for _ in range(20):
        u = rng.normal(0, 1e-3, 4)
        x_next = D.Ad @ x + D.Aw @ w + D.Bx @ u
        w_next = D.a * w + (1 - D.a) * u
        w_hat = D.a * w_hat + (1 - D.a) * u + D.L @ (x_next - D.Ad @ x - D.Aw @ w_hat - D.Bx @ u)
        x, w = x_next, w_next
        errors.append(w - w_hat)
    e = np.array(errors)
    np.testing.assert_allclose(e[1:], D.pole * e[:-1], rtol=1e-9, atol=1e-18)
    # Position and yaw are not read: a moved set-point cannot enter the estimate.
    assert np.all(D.L[:, [0, 1, 2, 5]] == 0.0)


def test_the_main_job_passes_on_the_measured_crazyflie_with_a_reviewers_margins() -> None:
    """`quadctl report` on the bundled study: the measured vehicle (72 ms lag), PM >= 45 deg, GM >= 6 dB
    (both sides), delay margin >= 10 ms, damping >= 0.5, and the original speed requirements."""
    res = runner.invoke(app, ["report"])
    assert res.exit_code == 0, res.output[-400:]
    study = quadctl.load_study()
    assert study.vehicle.name == "crazyflie" and study.vehicle.motor_time_constant == pytest.approx(0.0715, abs=5e-4)
    rep = study.report()
    assert rep.passed and rep.design_model is None  # no mismatch: the design model is the flown vehicle
    assert min(m.phase_margin_deg for m in rep.margins) >= 45
    assert min(abs(m.gain_margin_db) for m in rep.margins) >= 6
    assert min(m.delay_margin_s for m in rep.margins) >= 0.01
    assert min_damping(rep.eigenvalues, rep.loop.dt) >= 0.5
    limits = {r.name: r.limit for r in rep.requirements}
    assert limits["max_settling_time_s"] == 2.0 and limits["max_overshoot"] == 10 and limits["max_tilt_deg"] == 25


def test_the_rigid_body_design_of_the_same_weights_does_not_fly_the_measured_vehicle() -> None:
    rep = quadctl.load_study(overrides=["controller.design_model=rigid_body"]).report()
    assert not rep.passed
    # PM 1.03 deg on the crazyflie of 2026-12-21 (0.26 deg on the paper's vehicle, the issue).
    assert min(m.phase_margin_deg for m in rep.margins) == pytest.approx(1.03, abs=0.02)


def test_a_faster_observer_recovers_more_of_the_full_information_margin() -> None:
    """Loop-transfer recovery: the input phase margin rises with the observer bandwidth."""
    pm = [
        min(m.phase_margin_deg for m in quadctl.load_study(overrides=[f"controller.observer_bandwidth_hz={f}",
                                                                      "steps=[]"]).report().margins)
        for f in (10, 25, 50, 100, 200)
    ]  # fmt: skip
    assert all(np.diff(pm) > 0), pm
    # Measured on the crazyflie of 2026-12-21: 45.07 deg at 10 Hz, just over the reviewer's 45; 54.65 at 50 Hz.
    assert pm[0] == pytest.approx(45.07, abs=0.02) and pm[2] == pytest.approx(54.65, abs=0.02)


def test_the_lag_design_flies_a_batch_as_it_flies_one() -> None:
    """The law on a batch of states gives each row what it gives that state alone, bit for bit."""
    study = quadctl.load_study()
    eq = study.equilibrium
    rng = np.random.default_rng(0)
    X = eq.x + rng.normal(0, 0.01, (5, 30, 12))
    batch = study.setup.design.with_reference(np.array(eq.position), eq.yaw)
    for k in range(30):
        fb = batch.compute(k / 500, X[:, k])
        if k == 0:
            rows = [study.setup.design.with_reference(np.array(eq.position), eq.yaw) for _ in range(5)]
        fr = np.array([rows[i].compute(k / 500, X[i, k]) for i in range(5)])
        assert np.array_equal(fb, fr)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_compiled_and_python_paths_fly_the_lag_law_alike(delay: int) -> None:
    """The compiled LAW_OBSERVER and the Python compute() on a saturating kick with noise and a gust."""
    from quadctl.sim import SimOptions, initial_state, simulate

    study = quadctl.load_study(overrides=[f"simulation.delay_steps={delay}"])
    law = study.setup.design.with_reference(np.array(study.equilibrium.position), study.equilibrium.yaw)
    assert law.compiled_law() is not None
    eq = study.equilibrium
    x0 = initial_state(eq, position=(-0.5, 0.3, -0.3), attitude=(0.3, 0.0, 0.0), rates=(4.0, 0, 0))
    opts = SimOptions(
        noise_std=tuple([1e-3] * 6 + [1e-2] * 6),
        seed=11,
        delay_steps=delay,
        disturbances=(quadctl.Disturbance("pulse", "force", (0.005, 0, 0), start=0.5, end=1.5),),
    )
    fast = simulate(study.plant, law, x0, 3.0, opts)
    slow = simulate(study.plant, law, x0, 3.0, opts, compiled=False)
    assert fast.status == slow.status == "ok"
    assert fast.saturation_fraction > 0
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.thrust_cmd, slow.thrust_cmd, rtol=0, atol=1e-12)


def test_a_law_with_more_states_than_the_compiled_loop_holds_runs_from_python() -> None:
    law = quadctl.load_study(overrides=["simulation.delay_steps=5", "steps=[]"]).controller
    assert law.compiled_law() is None  # 4 + 5 x 4 = 24 states > OBSERVER_STATES
    rep = quadctl.load_study(overrides=["simulation.delay_steps=5"]).report()
    assert all(s.status == "ok" for s in rep.steps)


LAG_LQI = [
    "vehicle=crazyflie",
    "controller.design_model=lag_augmented",
    "simulation.mismatch=null",
    "steps=[]",
]


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_the_lag_aware_lqi_loop_is_its_design_plus_the_observer_pole_separation(delay: int) -> None:
    """The lag-aware LQI flown on the vehicle it was designed for: the report's loop has the eigenvalues of
    the lag-, delay- and integrator-augmented design model under its gain, and the observer pole four
    times (the separation principle, as for the LQR)."""
    from quadctl.controllers.lag import _augmented_model

    study = quadctl.load_study(
        ROOT / "configs" / "crazyflie_lqi.yaml", overrides=[*LAG_LQI, f"simulation.delay_steps={delay}"]
    )
    law = study.controller
    assert isinstance(law, LagAugmentedLQR) and law.design.Ki is not None
    D = law.design
    lin = quadctl.linearize(study.plant, study.equilibrium, inputs="wrench")
    A, B, _, _ = _augmented_model(lin.A, lin.B, study.vehicle.motor_time_constant, D.dt, delay, 4)
    K = np.hstack([D.Kx, D.Kw, D.Kq, D.Ki])
    expected = np.concatenate([np.linalg.eigvals(A - B @ K), np.full(4, D.pole)])
    rep = study.report()
    assert len(rep.eigenvalues) == len(expected)
    _match(rep.eigenvalues, expected, 1e-9, (D.pole, 0.0), 1e-4)


def test_the_lag_aware_lqi_holds_its_integrators_while_a_rotor_saturates_compiled_and_in_python() -> None:
    """Anti-windup in the compiled loop and in the Python law: the same flight, the same held count."""
    study = quadctl.load_study(
        ROOT / "configs" / "crazyflie_lqi.yaml",
        overrides=[*LAG_LQI[:3], "simulation.delay_steps=1", "simulation.initial_offset={position: [0, 0, -0.8]}"],
    )
    law = study.controller
    assert law.compiled_law() is not None
    compiled = study.simulate()
    slow = study.build_controller()
    slow.compiled_law = lambda: None  # type: ignore[method-assign]
    from quadctl.sim.simulate import simulate

    python = simulate(study.flown_plant, slow, study.initial_state(), study.setup.duration, study.setup.options)
    held_c, held_p = compiled.controller_info, python.controller_info
    assert held_c is not None and held_p is not None and held_c.integrator_held == held_p.integrator_held > 0
    np.testing.assert_allclose(compiled.x, python.x, rtol=0, atol=1e-9)


def test_the_rigid_body_lqi_does_not_fly_the_measured_vehicle() -> None:
    """The teaching contrast the LQI study's header states: its weights designed on the rigid body (ideal
    motors) are unstable on the measured Crazyflie; the lag-aware design of the same weights passes."""
    study = ROOT / "configs" / "crazyflie_lqi.yaml"
    rigid = quadctl.load_study(study, overrides=["controller.design_model=rigid_body", "steps=[]"]).report()
    assert rigid.verdict == "unstable" and not rigid.passed
    res = runner.invoke(app, ["report", str(study), "--set", "controller.design_model=rigid_body", "--format", "json"])
    assert res.exit_code == 1


@pytest.mark.parametrize("config", [None, ROOT / "configs" / "crazyflie_lqi.yaml"], ids=["lqr", "lqi"])
def test_past_its_threshold_the_predictor_gain_is_the_delay_augmented_riccati_gain(config: Path | None) -> None:
    """A long delay's gain comes from the delay-free Riccati equation and the prediction over the commands
    in flight (``_delayed_lqr``). It must be the gain ``control.dlqr`` finds on the delay-augmented design
    model: measured 2.8e-9 (LQR) and 6.6e-9 (LQI) of the gain apart at 20 samples on 2026-12-21."""
    import control

    d = PREDICTOR_DELAY + 12
    st = quadctl.load_study(config, overrides=[f"simulation.delay_steps={d}", "steps=[]"])
    law = st.controller
    D = law.design
    ours = np.hstack([D.Kx, D.Kw, D.Kq] + ([] if D.Ki is None else [D.Ki]))
    dm = D.model
    assert dm.n_states == 12 + 4 + 4 * d + (0 if D.Ki is None else 4)
    spec = law.spec
    qi = None if D.Ki is None else integral_weights(spec, "controller")
    Q, R, _ = _augmented_weights(spec, 4, dm.n_states, qi, "controller")
    K, _, _ = control.dlqr(dm.A, dm.B, Q, R)
    assert np.max(np.abs(K - ours)) <= 1e-7 * np.max(np.abs(K))
