"""One analysis on every path: report, sweep samples and the flown loop agree, and the defects a second
copy of the analysis hid (disk margin, unsettled steps, headlines)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.analysis.closed_loop import broken_loop
from quadctl.analysis.summary import loop_summary
from quadctl.cli import app
from quadctl.explore.sweep import sweep
from quadctl.sim.options import Mismatch, flown_plant

ROOT = Path(__file__).resolve().parents[1]
# The rigid-body LQR on ideal motors (the default study before the measured Crazyflie).
IDEAL = str(ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml")
runner = CliRunner()
ZERO = "sweep={samples: 2, seed: 3, vary: {simulation.mismatch.mass_scale: {normal: {mean: 1.0, std: 0.0}}}}"
CONTINUOUS_QR = [
    "controller={type: lqr, Q: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], R: [1, 1, 1, 1]}",
    "simulation.delay_steps=0",
]


@pytest.mark.parametrize(
    ("path", "overrides"),
    [
        (None, []),
        (IDEAL, CONTINUOUS_QR),
        (ROOT / "configs" / "px4" / "px4_default.yaml", []),
        (ROOT / "configs" / "crazyflie_mpc.yaml", []),
    ],
    ids=["default", "continuous-QR-LQR", "px4-multirate", "mpc"],
)
def test_a_zero_spread_sweep_gives_the_reports_verdict_and_margins(path: Path | None, overrides: list[str]) -> None:
    study = quadctl.load_study(path, overrides=[*overrides, ZERO])
    rep = study.report()
    res = sweep(study)
    worst = {
        "phase_margin_deg": min(m.phase_margin_deg for m in rep.margins) if rep.stable else None,
        "delay_margin_s": min(m.delay_margin_s for m in rep.margins) if rep.stable else None,
        "disk_margin": min(m.disk_margin for m in rep.margins) if rep.stable else None,
    }
    for s in res.samples:
        assert s.linear.verdict == rep.verdict
        assert s.linear.decay_rate_1_s == rep.decay_rate_1_s
        for key, ref in worst.items():
            if ref is None:
                assert getattr(s.linear, key) is None
            else:
                assert getattr(s.linear, key) == pytest.approx(ref, rel=1e-9, abs=1e-12), key
        # The sample's verdict is the report's: a sample of an unstable study cannot succeed.
        assert s.success == rep.passed or (not rep.stable and not s.success)
    if overrides == CONTINUOUS_QR:
        # The continuous Q = R = I law cannot be flown at 1 kHz: every path says so.
        assert rep.verdict == "unstable" and rep.flown is not None and rep.flown.spectral_radius > 60
        assert all("closed loop unstable" in s.reason for s in res.samples)


def _dense_disk_margin(loop: object, channel: int) -> float:
    """Independent disk margin: python-control's frequency response of the broken loop on a dense grid,
    the peak of |S - T| / 2 refined by a bounded scalar search around the grid's largest value."""
    control = pytest.importorskip("control")
    from scipy.optimize import minimize_scalar

    A, B, C = broken_loop(loop, channel)  # type: ignore[arg-type]
    dt = loop.dt  # type: ignore[attr-defined]
    sys = control.ss(A, B, -C, np.zeros((1, 1)), dt=dt)

    def half_st(w: float | np.ndarray) -> float | np.ndarray:
        L = np.squeeze(sys(np.exp(1j * np.asarray(w) * dt)))  # python-control evaluates a whole grid at once
        return np.abs((1 - L) / (2 * (1 + L)))

    w = np.logspace(-3, math.log10(math.pi / dt), 6000)
    vals = half_st(w)
    k = int(np.argmax(vals))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    best = minimize_scalar(lambda x: -float(half_st(x)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    return 1.0 / max(float(vals[k]), -best.fun)


@pytest.mark.parametrize(
    ("mass_scale", "tau"),
    # Found by a 1500-sample search over mass 0.8-1.3 x and lag 0-30 ms on the default study: before the
    # fix, My's disk margin was 0.0 on these (the modal form's T = 1 in round-off at 2.3e-4 rad/s gave
    # L = inf and |S - T| / 2 = inf / inf), while the symmetric Mx had its true value.
    [(1.0034739003196531, 9.02070320768722e-06), (1.1155085392134148, 0.00044641472397372706), (1.10375, 0.0147)],
)
def test_the_disk_margin_equals_an_independent_evaluation_on_both_symmetric_channels(
    mass_scale: float, tau: float
) -> None:
    setup = quadctl.load_study(IDEAL).setup
    plant = flown_plant(setup.plant, Mismatch(mass_scale=mass_scale, motor_time_constant=tau))
    independent: dict[int, float] = {}
    first = None
    for grid in (800, 2000):  # the sweep's grid and the report's
        s = loop_summary(setup, plant, grid_points=grid)
        mx, my = s.margins[1].disk_margin, s.margins[2].disk_margin
        assert mx == pytest.approx(my, rel=1e-9)
        # The grid is how the loop is searched, not which loop: the independent value is computed once.
        loops = [broken_loop(s.loop, ch) for ch in (1, 2)]
        first = first or loops
        assert all(np.array_equal(a, b) for x, y in zip(first, loops, strict=True) for a, b in zip(x, y, strict=True))
        for ch in (1, 2):
            if ch not in independent:
                independent[ch] = _dense_disk_margin(s.loop, ch)
            assert s.margins[ch].disk_margin == pytest.approx(independent[ch], abs=1e-6)


def _json(args: list[str]) -> tuple[int, dict]:
    res = runner.invoke(app, ["report", *args, "--format", "json"])
    return res.exit_code, json.loads(res.stdout)


def test_a_step_that_never_settled_fails_with_not_settled() -> None:
    # Issue reproducer 1: the 0.5 m step of the slow LQR cut to 0.5 s moves 0.046 m (measured on the lag-aware
    # LQR on the measured Crazyflie; 0.055 m on the former ideal-motor study).
    code, d = _json([str(ROOT / "configs" / "tuning" / "slow_lqr.yaml"), "--set", "simulation.duration=0.5"])
    assert code == 1
    req = next(r for r in d["requirements"] if r["name"] == "max_settling_time_s")
    assert not req["passed"] and req["value"] is None
    step = d["steps"][0]["nonlinear"]
    assert step["settling_time"] is None and "not settled within the run" in step["settling_time_reason"]
    # Issue reproducer 2: an MPC whose body rate is limited to 1e-6 rad/s hardly moves on a 1 m step
    # (the study sets no settling limit: with one, the unsettled step fails it).
    code, d = _json(
        [str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--set", "controller.max_body_rate=1e-6",
         "--set", "requirements.max_settling_time_s=5"]
    )  # fmt: skip
    assert code == 1
    x = next(s for s in d["steps"] if s["axis"] == "x")["nonlinear"]
    assert x["settling_time"] is None and "not settled" in x["settling_time_reason"]
    assert x["steady_state_error"] > 0.8  # 0.165 m of the 1 m step flown in 5 s
    assert not next(r for r in d["requirements"] if r["name"] == "max_settling_time_s")["passed"]


def test_the_px4_split_z_step_is_measured_against_its_true_final_value() -> None:
    rep = quadctl.load_study(ROOT / "configs" / "px4_pd_split.yaml").report()
    z = next(s for s in rep.steps if s.axis == "z")
    # The z integral brings the loop to its set-point: that is the final value, not the last sample
    # (3.7 % short of it at 10 s): overshoot 6.02 % against it (2.25 % against the last sample, as the
    # issue measured), and not settled within the run.
    for fig in (z.nonlinear, z.linear):
        assert fig.metrics.final_value == z.flown_size
        assert fig.metrics.settling_time is None
    assert z.linear.metrics.overshoot == pytest.approx(6.02, abs=0.01)
    last = z.linear_y[-1]
    assert abs(last / z.flown_size - 1) > 0.02


def test_the_final_value_under_a_bias_is_the_loops_rest_point() -> None:
    # A 1.1x heavier vehicle under an LQR (no integral action) sinks: its z step is measured against
    # the linear loop's rest point under that bias; the nonlinear run ends 0.14 % of the step from it
    # (the linearisation's second-order terms), well inside the 2 % settling band.
    rep = quadctl.load_study(
        ROOT / "configs" / "crazyflie_lqr_robust.yaml",
        overrides=["vehicle=crazyflie_rotorpy", "controller.design_model=rigid_body"],
    ).report()
    z = next(s for s in rep.steps if s.axis == "z")
    final = z.nonlinear.metrics.final_value
    assert abs(final - z.flown_size) > 0.1 * abs(z.flown_size)
    assert abs(z.nonlinear_y[-1] - final) < 0.005 * abs(final)
    assert z.nonlinear.metrics.settling_time is not None


@pytest.mark.parametrize(
    "path",
    ["failing/negative_kd.yaml", "failing/kd_zero.yaml", "teaching/marginal_no_attitude_damping.yaml"],
)
def test_the_headline_says_the_law_itself_is_unstable(path: str) -> None:
    res = runner.invoke(app, ["report", str(ROOT / "configs" / path)])
    assert res.exit_code == 1
    head = " ".join(res.stdout.split("study ")[0].split())
    assert head.startswith("FAIL: unstable in continuous time")
    assert "though stable" not in head and "does not stabilise the model" in head


MISMATCHES = [
    # Issue (the vehicle that flies), item 4, measured there: (study, the flown vehicle's change, the
    # vehicle built with it for the frozen law, flown PM, design model's PM, passes).
    (IDEAL, "simulation.mismatch.motor_time_constant=0.04", "vehicle.motor_time_constant=0.04", 19.4, 63.2, False),
    (str(ROOT / "configs" / "hummingbird_lqr.yaml"), "simulation.mismatch.motor_time_constant=0.03",
     "vehicle.motor_time_constant=0.03", 38.9, 59.5, None),
    (str(ROOT / "configs" / "crazyflie_lqi.yaml"), "simulation.mismatch.mass_scale=1.3",
     "vehicle.mass=0.0351", None, None, None),
]  # fmt: skip


@pytest.mark.parametrize(
    ("path", "mismatch", "built", "pm", "pm_design", "passes"),
    MISMATCHES,
    ids=["ideal-lag", "hummingbird-lag", "lqi-mass"],
)
def test_the_report_judges_the_flown_loop_equal_to_the_frozen_law_on_that_vehicle(
    tmp_path: Path, path: str, mismatch: str, built: str, pm: float | None, pm_design: float | None,
    passes: bool | None,
) -> None:  # fmt: skip
    base = yaml.safe_load(Path(path).read_text())
    study = quadctl.load_study(path, overrides=["simulation.mismatch=null", mismatch])
    rep = study.report()
    gains = tmp_path / "k.yaml"
    assert runner.invoke(app, ["export", path, "--to", "yaml", "-o", str(gains)]).exit_code == 0
    # The frozen law on a vehicle with the mismatch built in (crazyflie_lqi's own mismatch is replaced).
    frozen = quadctl.load_study(
        path,
        overrides=[f"controller={{type: static, gain_file: {gains}}}", "simulation.mismatch=null", built],
    ).report()
    assert rep.verdict == frozen.verdict
    np.testing.assert_allclose(np.sort_complex(rep.eigenvalues), np.sort_complex(frozen.eigenvalues), atol=1e-9)
    for a, b in zip(rep.margins, frozen.margins, strict=True):
        assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, abs=1e-9)
        assert a.disk_margin == pytest.approx(b.disk_margin, abs=1e-9)
    assert [r.passed for r in rep.requirements] == [r.passed for r in frozen.requirements]
    if pm is not None:
        assert min(m.phase_margin_deg for m in rep.margins) == pytest.approx(pm, abs=0.05)
    if passes is not None:
        assert rep.passed is passes
    # The design model's figures are beside them, not instead of them.
    assert rep.design_model is not None and "design_model" in rep.to_dict()
    if pm_design is not None:
        assert min(m.phase_margin_deg for m in rep.design_model.margins) == pytest.approx(pm_design, abs=0.05)
    assert base is not None


def test_the_design_models_figures_stand_beside_the_flown_ones_in_text_and_markdown() -> None:
    over = ["--set", "simulation.mismatch.motor_time_constant=0.04"]
    md = runner.invoke(app, ["report", IDEAL, *over, "--format", "markdown"])
    row = next(line for line in md.stdout.splitlines() if line.startswith("| Mx |"))
    head = next(line for line in md.stdout.splitlines() if line.startswith("| channel |"))
    cells = dict(zip([c.strip() for c in head.split("|")], [c.strip() for c in row.split("|")], strict=True))
    assert cells["PM [deg]"] == "19.4" and cells["design PM [deg]"] == "63.2"
    text = runner.invoke(app, ["report", IDEAL, *over], env={"COLUMNS": "220"})
    assert "the flown vehicle is not the design model" in text.stdout and "design PM" in text.stdout
    plain = runner.invoke(app, ["report", IDEAL, "--format", "markdown"])
    assert "design PM" not in plain.stdout


LIGHTLY_DAMPED = """
name: lightly-damped-z
vehicle: crazyflie_rotorpy
hover: {position: [0, 0, 1]}
controller:
  type: pd_cascade
  position: {wn: [2.0, 2.0, 2.0], zeta: [0.9, 0.9, 0.0415]}
  attitude: {wn: [15.0, 15.0, 8.0], zeta: [0.8, 0.8, 0.8]}
simulation: {duration: 3.94}
steps:
  - {axis: z, size: 0.5}
requirements:
  max_settling_time_s: 10.0
"""


@pytest.mark.parametrize("duration", [3.94, 20.0])
def test_a_run_that_ends_mid_swing_through_the_band_is_not_settled(tmp_path: Path, duration: float) -> None:
    """Issue 30, item 3: z wn 2 rad/s, zeta 0.0415 (87.9 % overshoot, decay 0.083 1/s). At 3.94 s the
    run ends as the swing passes through the 2 % band (before: settling 3.937 s, PASS, exit 0); the
    same study with a 20 s run is outside the band at its end. Both fail, each with its reason."""
    path = tmp_path / "light.yaml"
    path.write_text(LIGHTLY_DAMPED)
    code, d = _json([str(path), "--set", f"simulation.duration={duration}"])
    assert code == 1
    assert d["closed_loop"]["decay_rate_1_s"] == pytest.approx(0.083, abs=1e-3)
    step = d["steps"][0]
    assert step["nonlinear"]["overshoot"] == pytest.approx(87.9, abs=0.1)
    y = np.abs(np.asarray(quadctl.load_study(path, overrides=[f"simulation.duration={duration}"]).report()
                          .steps[0].nonlinear_y)[-1] / 0.5 - 1)  # fmt: skip
    assert bool(y < 0.02) is (duration < 10)  # the short run really ends inside the band
    expected = "only in passing" if duration < 10 else "not settled within the run"
    for fig in (step["nonlinear"], step["linear"]):
        assert fig["settling_time"] is None and expected in fig["settling_time_reason"]
    req = next(r for r in d["requirements"] if r["name"] == "max_settling_time_s")
    assert not req["passed"] and req["value"] is None


def test_a_step_that_reached_45_percent_of_its_size_has_no_overshoot_and_fails_the_limit() -> None:
    """Issue 30, item 3: slow_lqr's z step flown for 0.8 s reaches 42.2 % of its size (44.7 % when the study
    flew ideal motors; before the fix: overshoot 0.0, max_overshoot passed)."""
    code, d = _json(
        [str(ROOT / "configs" / "tuning" / "slow_lqr.yaml"), "--set", "simulation.duration=0.8",
         "--set", "requirements.max_overshoot=10"]
    )  # fmt: skip
    assert code == 1
    z = next(s for s in d["steps"] if s["axis"] == "z")["nonlinear"]
    assert z["overshoot"] is None and "never reached its final value" in z["overshoot_reason"]
    assert "42.2 %" in z["overshoot_reason"]
    req = next(r for r in d["requirements"] if r["name"] == "max_overshoot")
    assert not req["passed"] and req["value"] is None


def test_a_settled_response_keeps_its_overshoot_and_settling_time() -> None:
    """The tail changes nothing for a loop that has settled: the default study's steps still settle."""
    rep = quadctl.load_study().report()
    for s in rep.steps:
        assert s.nonlinear is not None and s.nonlinear.metrics.settling_time is not None
        assert s.nonlinear.metrics.overshoot is not None
    assert rep.passed
