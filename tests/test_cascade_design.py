"""The PD cascade placed for the motors: each loop's crossover and phase margin as asked, checked against the
report's own cascade analysis (a 12-state construction), the procedure's stated best, and the law's rate D
and gyro filter against its linearisation."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.controllers import build_controller
from quadctl.controllers.pd_cascade import RateLoopCascade
from quadctl.sim import initial_state

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "configs" / "crazyflie_pd_cascade.yaml"
IDEAL = ROOT / "configs" / "teaching" / "ideal_motor_cascade.yaml"
_LOOP = {"rate": "rate loop", "attitude": "attitude loop", "position": "velocity loop"}


@pytest.fixture(scope="module")
def placed() -> quadctl.StabilityReport:
    return quadctl.load_study(STUDY, overrides=["steps=[]"]).report()


def test_each_placed_loop_crosses_over_where_asked_with_the_asked_phase_margin(
    placed: quadctl.StabilityReport,
) -> None:
    """On the measured vehicle (72 ms lag, one sample of delay, the 80 Hz gyro filter): every loop whose
    phase margin the solve placed has it to 1e-6 deg at its target crossover; the attitude P loops (one gain:
    the crossover only) reach more than asked. The report's cascade table, built from the 12-state hover
    model and the law's own linearisation, gives the same figures."""
    law = placed.design.controller
    assert isinstance(law, RateLoopCascade) and law.design is not None
    spec = quadctl.load_study(STUDY).spec.controller.design
    report = {c.name: {m.channel: m for m in c.margins} for c in placed.cascade}
    assert len(law.design.loops) == 9
    for f in law.design.loops:
        target = getattr(spec, f.loop)
        i = ("roll", "pitch", "yaw", "x", "y", "z").index(f.axis) % 3
        assert f.crossover == pytest.approx(target.crossover[i], rel=1e-9)
        assert f.stable and f.crossings == 1
        if f.loop == "attitude":
            assert f.phase_margin_deg > target.phase_margin_deg
        else:
            assert f.phase_margin_deg == pytest.approx(target.phase_margin_deg, abs=1e-6)
        m = report[_LOOP[f.loop]][f.axis]
        assert m.phase_margin_deg == pytest.approx(f.phase_margin_deg, abs=1e-5)
        assert m.gain_crossover_rad_s == pytest.approx(f.crossover, rel=1e-6)
        assert m.gain_margin_upper_db == pytest.approx(f.gain_margin_upper_db, abs=1e-3)
        assert (m.gain_margin_lower_db is None) == (f.gain_margin_lower_db is None)
        assert f.gain_margin_upper_db >= 6 and (f.gain_margin_lower_db is None or f.gain_margin_lower_db <= -6)


def test_the_placed_cascade_meets_the_reviewers_margins_at_every_input_channel(
    placed: quadctl.StabilityReport,
) -> None:
    assert placed.verdict == "stable"
    for m in placed.margins:
        assert m.phase_margin_deg >= 45 and m.delay_margin_s >= 0.01, m
        assert m.gain_margin_upper_db >= 6 and (m.gain_margin_lower_db is None or m.gain_margin_lower_db <= -6)
    margins = ("min_phase_margin_deg", "min_gain_margin_db", "min_delay_margin_s", "min_damping")
    assert all(r.passed for r in placed.requirements if r.name in margins)
    assert {r.name for r in placed.requirements} >= set(margins)


def test_a_crossover_the_lag_does_not_allow_is_refused_with_the_best_it_reaches() -> None:
    """Attitude crossover 12 rad/s with PM 60 deg cannot be met behind the 40 rad/s rate loop and the 72 ms
    lag: exit 2, one line, naming the field and the highest crossover that does (measured: 10.3 rad/s).
    That best is itself placed, and 5 % above it is refused."""
    res = runner.invoke(app, ["report", str(STUDY), "--set", "controller.design.attitude.crossover=[12, 12, 4]"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "controller.design.attitude.crossover" in res.stderr and "72 ms motor lag" in res.stderr
    best = float(re.search(r"highest crossover that meets them is ([0-9.]+) rad/s", res.stderr).group(1))
    assert best == pytest.approx(10.3, abs=0.05)
    fine = quadctl.load_study(STUDY, overrides=[f"controller.design.attitude.crossover=[{best}, {best}, 4]"])
    roll = next(f for f in fine.controller.design.loops if f.loop == "attitude" and f.axis == "roll")
    assert roll.phase_margin_deg >= 60 and roll.crossover == pytest.approx(best)
    above = best * 1.05
    study = quadctl.load_study(STUDY, overrides=[f"controller.design.attitude.crossover=[{above}, {above}, 4]"])
    with pytest.raises(quadctl.ConfigError, match="attitude loop"):
        _ = study.controller


def test_the_cascade_placed_on_ideal_motors_fails_on_the_measured_vehicle() -> None:
    """The teaching contrast: the seeds' pole-placed cascade passes on crazyflie_rotorpy and fails on the
    measured crazyflie (PM 7.6 deg, damping 0.08, as its header says)."""
    ok = runner.invoke(app, ["report", str(IDEAL), "--format", "json"])
    assert ok.exit_code == 0
    res = runner.invoke(app, ["report", str(IDEAL), "--set", "vehicle=crazyflie", "--format", "json"])
    assert res.exit_code == 1
    req = {r["name"]: r for r in json.loads(res.stdout)["requirements"]}
    assert not req["min_phase_margin_deg"]["passed"] and req["min_phase_margin_deg"]["value"] == pytest.approx(
        7.64, abs=0.05
    )
    assert not req["min_damping"]["passed"] and req["min_damping"]["value"] == pytest.approx(0.08, abs=0.005)


def _sampled_cascade(cf: quadctl.Quadrotor, **extra: object) -> RateLoopCascade:
    spec = {
        **extra,
        "type": "pd_cascade",
        "rate_hz": 500,
        "gyro_cutoff_hz": 60,
        "position": {"kp": [4, 5, 9], "kd": [3, 3.5, 5], "ki": [0.3, 0.2, 0.5]},
        "attitude": {
            "mode": "split",
            "kp": [8, 7, 3],
            "rate_p": [50, 45, 20],
            "rate_i": [20, 15, 5],
            "rate_d": [1.5, 1.2, 0],
        },
    }
    law = build_controller(spec, cf, cf.hover((0, 0, 1), 0.4))
    assert isinstance(law, RateLoopCascade)
    return law


def test_the_rate_d_and_gyro_filter_law_is_its_linearisation_sample_for_sample(rng: np.random.Generator) -> None:
    """compute() stepped on small deviations (yaw 0.4) equals the LinearController run on them: the filter's
    delays, the last filtered rate and the integrators are its states, and D acts on the filtered rate."""
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    law = _sampled_cascade(cf)
    lc = law.linear_controller()
    pqr = ("p", "q", "r")
    assert lc.state_names == (
        *(f"int_{a}" for a in "xyz"),
        *(f"int_{a}" for a in pqr),
        *(f"gyro_lp{j}_{a}" for j in (1, 2) for a in pqr),
        *(f"rate_last_{a}" for a in pqr),
    )
    eq = law.equilibrium
    s = np.zeros(lc.Ac.shape[0])
    for k in range(60):
        dx = 1e-6 * rng.normal(size=12)
        f = law.compute(k / 500, eq.x + dx)
        du = lc.Cc @ s + lc.Dc @ dx
        np.testing.assert_allclose(cf.wrench(f) - cf.wrench(eq.thrusts), du, rtol=1e-6, atol=1e-12)
        s = lc.Ac @ s + lc.Bc @ dx


def test_a_set_point_step_does_not_kick_the_motors_through_the_rate_d() -> None:
    """D on the measured rate: moving the set-point changes the first command only through P and the
    attitude path, never through the derivative (the same command with rate_d zeroed)."""
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    law = _sampled_cascade(cf)
    x = initial_state(law.equilibrium)
    law.compute(0.0, x)
    law.set_reference(yaw=0.9)
    f = law.compute(0.002, x)
    assert law.spec.attitude is not None
    spec = law.spec.model_copy(update={"attitude": law.spec.attitude.model_copy(update={"rate_d": (0.0, 0.0, 0.0)})})
    plain = build_controller(spec, cf, law.equilibrium)
    plain.compute(0.0, x)
    plain.set_reference(yaw=0.9)
    np.testing.assert_allclose(f, plain.compute(0.002, x), rtol=1e-12)


def test_a_slower_position_loop_is_flown_as_its_per_sample_maps_and_judged_over_its_period(
    rng: np.random.Generator,
) -> None:
    """position_hz 100 at a 500 Hz rate loop: the set-point is computed every fifth sample and held between.
    compute() equals the law's per-sample linear maps (thrust channel) stepped over the period, and the
    report judges the periodic loop (its monodromy) beside the single-rate model."""
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    law = _sampled_cascade(cf, position_hz=100)
    assert law.phases == 5
    keep = law.live_states("all", None, "period")
    maps = [law.linear_maps("all", None, k) for k in range(5)]
    eq = law.equilibrium
    s = np.zeros(len(keep))
    for k in range(40):
        dx = 1e-7 * rng.normal(size=12)  # second-order terms ~1e-14, under atol
        m = maps[k % 5]
        df = m.Cc[:, keep] @ s + m.Dc @ dx
        np.testing.assert_allclose(law.compute(k / 500, eq.x + dx) - eq.thrusts, df, rtol=1e-6, atol=1e-14)
        s = m.Ac[np.ix_(keep, keep)] @ s + m.Bc[keep] @ dx
    rep = quadctl.load_study(STUDY, overrides=["controller.position_hz=100", "steps=[]"]).report()
    assert rep.multirate is not None and rep.multirate.samples == 5 and rep.multirate.verdict == "stable"
    one = quadctl.load_study(STUDY, overrides=["controller.position_hz=500", "steps=[]"]).report()
    assert one.multirate is None
    np.testing.assert_allclose(np.sort_complex(one.eigenvalues), np.sort_complex(rep.eigenvalues), atol=1e-12)


@pytest.mark.parametrize("vertical", [False, True], ids=["rotational", "vertical"])
def test_each_loop_term_is_the_resolvent_of_its_sampled_axis(vertical: bool) -> None:
    """The placement reads each term of a broken loop, ``-T (zI - A)^-1 B``, from the direct solve the margins
    confirm their crossings with (:mod:`quadctl.resolvent`). On every stage of an axis with the measured
    Crazyflie's 71.5 ms lag, one sample of delay and (rotational) the 80 Hz gyro filter at 500 Hz, it is one
    LAPACK solve of ``(z - 1) I + (I - A)`` per frequency (``z - 1`` as expm1) to the forward error two
    backward-stable solves can differ by, ``cond eps |T| max |x|`` (measured: under 0.4 % of it; 1.5e-11 of the
    rate loop's integral term at 0.014 rad/s, where the integrators make the solve's condition 3.8e6)."""
    from quadctl.controllers import cascade_design as cd
    from quadctl.controllers.filters import lowpass2_coefficients

    lowpass = None if vertical else lowpass2_coefficients(500.0, 80.0)
    model = cd.AxisModel(vertical=vertical, tau=0.0715, dt=1 / 500, delay=1, lowpass=lowpass)
    g = cd.AxisGains(rate_p=120.0, rate_i=40.0, rate_d=0.4, kp_att=8.0, kp=4.0, kd=3.0, ki=0.5)
    w = np.geomspace(1e-2, 0.999 * np.pi * 500, 300)
    zm1 = np.expm1(1j * w * model.dt)
    for stage in ("position",) if vertical else ("rate", "attitude", "position"):
        A, B, T, ix = cd.axis_loop(model, g, stage)  # type: ignore[arg-type]
        k = cd._stage_states(ix, stage, model.vertical)  # type: ignore[arg-type]
        A, B, T = A[np.ix_(k, k)], B[k], T[:, k]
        eye = np.eye(len(k))
        M = zm1[:, None, None] * eye + (eye - A)
        X = np.linalg.solve(M, np.broadcast_to(B, (len(w), *B.shape)))[:, :, 0]
        lapack = -(T @ X.T)
        got = cd._responses(model, g, stage, w)  # type: ignore[arg-type]
        assert got.shape == lapack.shape == (len(T), len(w))
        bound = np.linalg.cond(M)[None, :] * np.finfo(float).eps * np.abs(T).sum(axis=1)[:, None]
        assert np.all(np.abs(got - lapack) <= bound * np.abs(X).max(axis=1)[None, :]), stage
