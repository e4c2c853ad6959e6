"""Stability report: verdicts, eigenvalues against independent computations, margins, JSON contract."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

import quadctl
from quadctl.analysis.margins import ss_margins
from quadctl.study import load_study

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
FAILING = sorted((ROOT / "configs" / "failing").glob("*.yaml"))
Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]


@pytest.fixture(scope="module")
def default_report() -> quadctl.analysis.stability.StabilityReport:  # type: ignore[name-defined]
    return load_study().report()


def test_default_study_is_stable_and_complete(default_report) -> None:
    d = default_report.to_dict()
    assert d["verdict"] == "stable" and d["stable"] is True and d["passed"] is True
    assert default_report.exit_code == 0
    for key in ("open_loop", "closed_loop", "margins", "steps", "requirements", "study", "quadctl_version"):
        assert key in d
    cl = d["closed_loop"]
    assert cl["domain"] == "discrete" and cl["rate_hz"] == 500.0
    assert set(d["margins"]) == {"u1", "Mx", "My", "Mz"}
    assert {"eigenvalue", "natural_frequency", "damping", "time_constant", "axis"} <= set(cl["modes"][0])
    assert all(len(e) == 2 for e in cl["eigenvalues"])
    # 12 rigid body + 4 motor lags, and the law's 4 motor estimates and its 4 commands in flight (the
    # one-sample delay line, held once) = 24 closed-loop states.
    assert len(cl["eigenvalues"]) == 24
    assert [s["status"] for s in d["steps"]] == ["ok", "ok", "ok"]
    assert {r["name"] for r in d["requirements"]} >= {"min_damping", "min_phase_margin_deg", "max_settling_time_s"}


def test_json_has_no_nan_and_is_deterministic(default_report) -> None:
    from quadctl.report import to_json

    text = to_json(default_report)
    json.loads(text)  # allow_nan=False already refused NaN/inf while writing
    assert "NaN" not in text and "Infinity" not in text
    assert to_json(load_study().report()) == text


def test_lqr_eigenvalues_equal_independent_eig() -> None:
    study = load_study({"vehicle": "crazyflie_rotorpy", "controller": {"type": "lqr", "Q": Q12, "R": R4}})
    rep = study.report()
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    lin = quadctl.linearize(plant, plant.hover((0, 0, 1)), inputs="wrench")
    K, _, _ = control.lqr(lin.A, lin.B, np.diag(Q12), np.diag(R4))
    expected = np.linalg.eigvals(lin.A - lin.B @ K)
    np.testing.assert_allclose(np.sort_complex(rep.eigenvalues), np.sort_complex(expected), rtol=1e-8, atol=1e-8)
    assert rep.domain == "continuous"
    # Sampled design: eig(Ad - Bd K) of the ZOH model.
    drep = load_study(
        {"vehicle": "crazyflie_rotorpy", "controller": {"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 200}}
    ).report()
    d = lin.discretize(200)
    Kd, _, _ = control.dlqr(d.A, d.B, np.diag(Q12), np.diag(R4))
    np.testing.assert_allclose(
        np.sort_complex(drep.eigenvalues), np.sort_complex(np.linalg.eigvals(d.A - d.B @ Kd)), rtol=1e-8, atol=1e-10
    )


def test_pd_cascade_report_equals_characteristic_roots() -> None:
    kp, kd, kpa, kda = [2.0, 3.0, 8.0], [2.5, 3.5, 6.0], [150.0, 180.0, 40.0], [20.0, 22.0, 10.0]
    rep = load_study(
        {
            "vehicle": "crazyflie_rotorpy",
            "controller": {"type": "pd_cascade", "position": {"kp": kp, "kd": kd}, "attitude": {"kp": kpa, "kd": kda}},
        }
    ).report()
    # Derivation: tests/test_controllers.py::test_pd_cascade_poles_equal_characteristic_polynomial_roots.
    expected = np.concatenate(
        [
            np.roots([1, kd[2], kp[2]]),
            np.roots([1, kda[2], kpa[2]]),
            np.roots([1, kda[1], kpa[1], kpa[1] * kd[0], kpa[1] * kp[0]]),
            np.roots([1, kda[0], kpa[0], kpa[0] * kd[1], kpa[0] * kp[1]]),
        ]
    )
    np.testing.assert_allclose(np.sort_complex(rep.eigenvalues), np.sort_complex(expected), rtol=1e-9)
    assert rep.to_dict()["controller"]["bandwidth_ratio"] == pytest.approx(math.sqrt(150 / 3))


def test_z_channel_margins_match_python_control() -> None:
    """Continuous LQR at yaw 0: the u1 loop only sees the z chain, L(s) = (k_vz s + k_z) / (m s^2)."""
    rep = load_study({"vehicle": "crazyflie_rotorpy", "controller": {"type": "lqr", "Q": Q12, "R": R4}}).report()
    K = np.array(rep.controller["gain"])
    m = quadctl.load_vehicle("crazyflie_rotorpy").mass
    L = control.tf([K[0, 8], K[0, 2]], [m, 0, 0])
    gm, pm, _, _wpc, wgc, _ = control.stability_margins(L)
    u1 = rep.margins[0]
    assert u1.channel == "u1"
    assert u1.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert u1.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-6)
    assert u1.gain_margin_db is None and math.isinf(gm)  # the phase never reaches -180 deg
    assert u1.delay_margin_s == pytest.approx(math.radians(pm) / wgc, rel=1e-6)


@pytest.mark.filterwarnings("ignore:stability_margins")
@pytest.mark.parametrize("dt", [None, 0.01])
def test_ss_margins_match_stability_margins_on_siso_loops(dt: float | None) -> None:
    # A lag-lead loop with finite gain and phase margins, continuous and sampled (ZOH).
    L = control.tf([20.0, 40.0], [1.0, 6.0, 11.0, 6.0, 0.0])
    if dt is not None:
        L = control.c2d(L, dt)
    ss = control.ss(L)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    mine = ss_margins(ss.A, ss.B, ss.C, ss.D, dt)
    assert mine.gain_margin == pytest.approx(gm, rel=1e-6)
    assert mine.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert mine.phase_crossover == pytest.approx(wpc, rel=1e-6)
    assert mine.gain_crossover == pytest.approx(wgc, rel=1e-6)


def test_disk_margin_matches_balanced_sensitivity(default_report) -> None:
    from quadctl.analysis.closed_loop import broken_loop
    from quadctl.analysis.margins import frequency_response

    loop = default_report.loop
    A, B, C = broken_loop(loop, 0)
    w = np.logspace(-3, math.log10(0.999 * math.pi / loop.dt), 20000)
    Lw = frequency_response(A, B, -C, np.zeros((1, 1)), loop.dt, w)
    # Balanced disk margin (skew 0): alpha = 1 / max |(1 - L) / (2 (1 + L))| (Seiler et al. 2020, eq. 12).
    alpha = 1.0 / np.max(np.abs((1 - Lw) / (2 * (1 + Lw))))
    assert default_report.margins[0].disk_margin == pytest.approx(alpha, rel=1e-2)


@pytest.mark.parametrize("path", FAILING, ids=lambda p: p.stem)
def test_failing_examples_are_unstable_and_diverge(path: Path) -> None:
    rep = load_study(path).report()
    assert rep.verdict in ("unstable", "marginal")
    assert rep.exit_code == 1
    assert all(s.status == "diverged" for s in rep.steps)


def test_pure_proportional_attitude_is_never_stable() -> None:
    for kd_x in (4.0, 0.0):
        rep = load_study(
            {
                "vehicle": "crazyflie_rotorpy",
                "controller": {
                    "type": "pd_cascade",
                    "position": {"kp": [4, 4, 9], "kd": [kd_x, kd_x, 6]},
                    "attitude": {"kp": [200, 200, 60], "kd": [0, 0, 15]},
                },
            }
        ).report()
        assert rep.verdict in ("marginal", "unstable")


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_shipped_config_reports_and_passes(path: Path) -> None:
    from quadctl.explore.uncertainty import judged_report

    rep = judged_report(load_study(path))
    failed = [r for r in rep.requirements if not r.passed]
    assert rep.verdict == "stable" and not failed, failed


def test_requirement_failure_flips_the_exit_code() -> None:
    rep = load_study(overrides=["requirements.min_phase_margin_deg=89"]).report()
    assert rep.verdict == "stable" and rep.exit_code == 1
    r = next(r for r in rep.requirements if r.name == "min_phase_margin_deg")
    assert r.passed is False and r.value < 89


def test_motor_lag_and_delay_enter_the_sampled_loop() -> None:
    base = {"vehicle": "px4-quadx", "controller": {"type": "lqr", "Q": Q12, "R": [1, 100, 100, 100], "rate_hz": 100}}
    rep = load_study(base).report()
    names = rep.loop.state_names
    assert sum(n.endswith("_lag") for n in names) == 4  # SIH_T_TAU = 0.05 s
    delayed = load_study({**base, "simulation": {"delay_steps": 2}}).report()
    assert len(delayed.eigenvalues) == len(rep.eigenvalues) + 8
    # On the unit circle z^-2 = exp(-2 j w dt): same gain crossover, phase lower by 2 w dt, so every
    # channel's delay margin drops by exactly two samples.
    for m0, m2 in zip(rep.margins, delayed.margins, strict=True):
        assert m0.gain_crossover_rad_s == pytest.approx(m2.gain_crossover_rad_s, rel=1e-9)
        assert m0.delay_margin_s - m2.delay_margin_s == pytest.approx(2 / 100, rel=1e-6)


def test_yaw_step_across_pi_is_measured_continuously() -> None:
    # Hover at 170 deg, step +30 deg: the Euler output wraps at +-180 deg, the metrics must not.
    rep = load_study(
        {
            "vehicle": "crazyflie_rotorpy",
            "hover": {"position": [0, 0, 1], "yaw_deg": 170},
            "controller": {"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 500},
            "steps": [{"axis": "yaw", "size_deg": 30}],
        }
    ).report()
    s = rep.steps[0]
    assert s.status == "ok"
    assert s.nonlinear.metrics.settling_time == pytest.approx(s.linear.metrics.settling_time, rel=0.05)
    assert abs(s.nonlinear.metrics.steady_state_error) < 1e-3
    # The plotted signal (nonlinear_y) is the one measured: it ends at +30 deg, not at -330 deg.
    assert s.nonlinear_y[-1] == pytest.approx(math.radians(30), abs=1e-3)


def test_the_report_comparison_ignores_only_wall_clock_timing(tmp_path: Path) -> None:
    """``scripts/compare_reports.py`` (the check that a move of code changed no report) passes reports
    that differ in an MPC's solve time alone, and names the first other difference."""
    from scripts.compare_reports import compare

    report = {"exit_code": 0, "report": {"steps": [{"settling_time": 1.19, "timing": {"max_solve_time_s": 0.004}}]}}
    for name, settling, solve in (("before", 1.19, 0.004), ("same", 1.19, 0.009), ("moved", 1.2, 0.004)):
        (tmp_path / name).mkdir()
        report["report"]["steps"][0] = {"settling_time": settling, "timing": {"max_solve_time_s": solve}}
        (tmp_path / name / "default.json").write_text(json.dumps(report))
    assert compare(tmp_path / "before", tmp_path / "same") == 0
    assert compare(tmp_path / "before", tmp_path / "moved") == 1


def test_the_observer_modes_and_states_are_named_with_units(default_report) -> None:  # type: ignore[no-untyped-def]
    """The lag-aware default's motor-state observer (50 Hz, four equal poles at ln|z| / dt = -314 rad/s) is
    labelled ``observer``, not ``actuator``, and its estimates and the commands in flight carry their
    channel's unit in the gain table (u1 [N], moments [N m])."""
    from quadctl.report import to_markdown

    obs = [m for m in default_report.modes if abs(m.natural_frequency - 2 * math.pi * 50) < 1.0]
    assert len(obs) == 4 and {m.axis for m in obs} == {"observer"}
    text = to_markdown(default_report)
    for row in ("motor_estimate1 [N]", "motor_estimate2 [N m]", "delay_command1_1 [N]", "delay_command1_4 [N m]"):
        assert row in text, row
