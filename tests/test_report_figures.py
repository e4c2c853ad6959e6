"""What a reviewer checks before signing a report: margins proven by eigenvalues, every crossing, honest
start-up, step_info metrics, yaw on the circle, readable and width-fitted output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import quadctl
from quadctl.analysis.closed_loop import broken_loop
from quadctl.analysis.margins import LoopResponse, disk_intervals
from quadctl.cli import app
from quadctl.controllers.info import MPCInfo
from quadctl.study import load_study

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
IDEAL = ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml"
# The MPC and LQI studies as they were on ideal motors, when the figures below were measured (the shipped
# studies now fly the measured vehicle with the motors in their design: configs/README.md).
RIGID_MPC = [
    "vehicle=crazyflie_rotorpy", "controller.design_model=rigid_body", "controller.R=[10, 1.0e+4, 1.0e+4, 1.0e+4]",
    "controller.Q=[10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]",
]  # fmt: skip
RIGID_LQI = [
    "vehicle=crazyflie_rotorpy", "simulation.delay_steps=0",
    "controller={type: lqi, rate_hz: 500, Q: {position: [10, 10, 10], attitude: [1, 1, 1], velocity: [1, 1, 1], "
    "body_rates: [0.1, 0.1, 0.1]}, R: [10, 1.0e+4, 1.0e+4, 1.0e+4], Qi: [5, 5, 20, 1]}",
]  # fmt: skip
PROVEN = [
    (IDEAL, []),
    (ROOT / "configs" / "crazyflie_mpc.yaml", []),
    (ROOT / "configs" / "crazyflie_lqi.yaml", RIGID_LQI),
]


def _unstable(A: np.ndarray, dt: float | None) -> int:
    """How many closed-loop eigenvalues are unstable: a gain crossing moves one (a pair) across the
    boundary, whether or not the loop was stable before (a crossing beyond the binding margin, at the
    Nyquist frequency, adds a second unstable pole to an already unstable loop)."""
    ev = np.linalg.eigvals(A)
    return int(np.sum(ev.real >= 0)) if dt is None else int(np.sum(np.abs(ev) >= 1))


@pytest.fixture(scope="module", params=PROVEN, ids=["ideal_motor_lqr", "lag_aware_mpc", "lqi"])
def proven(request: pytest.FixtureRequest) -> quadctl.StabilityReport:
    path, overrides = request.param
    return load_study(path, overrides=overrides).report()


def test_every_gain_margin_is_proven_by_the_eigenvalues(proven: quadctl.StabilityReport) -> None:
    """Scaling one channel's loop gain by the margin x (1 -/+ 1e-6) must straddle instability."""
    loop = proven.loop
    assert proven.verdict == "stable"
    for i, m in enumerate(proven.margins):
        A, B, C = broken_loop(loop, i)
        # Closing the broken loop with unit gain gives back the nominal closed loop.
        np.testing.assert_allclose(
            np.sort_complex(np.linalg.eigvals(A + B @ C)), np.sort_complex(proven.eigenvalues), atol=1e-8
        )
        assert m.crossings, m.channel
        for c in m.crossings:
            g = 10 ** (c.gain_margin_db / 20)
            below, above = (
                _unstable(A + g * (1 - 1e-6) * B @ C, loop.dt),
                _unstable(A + g * (1 + 1e-6) * B @ C, loop.dt),
            )
            assert below != above, (m.channel, c)
        # The two sides and the binding one.
        assert m.gain_margin_lower_db is None or m.gain_margin_lower_db <= 0
        assert m.gain_margin_upper_db is None or m.gain_margin_upper_db >= 0
        sides = [d for d in (m.gain_margin_lower_db, m.gain_margin_upper_db) if d is not None]
        assert m.gain_margin_db == min(sides, key=abs)
        # Between the two sides the loop stays stable: x0.999 of each side.
        for d in sides:
            k = 10 ** (0.999 * d / 20)
            assert not _unstable(A + k * B @ C, loop.dt)


def test_every_gain_margin_of_the_lag_aware_lqi_is_proven_by_the_eigenvalues() -> None:
    """The shipped LQI (observer and integrators in a 24-state loop, evaluated in its modal form)."""
    test_every_gain_margin_is_proven_by_the_eigenvalues(load_study(ROOT / "configs" / "crazyflie_lqi.yaml").report())


def test_the_closed_loop_modal_form_is_the_hessenberg_solve(proven: quadctl.StabilityReport) -> None:
    """Each channel is evaluated in the closed loop's partial fractions; against the O(n^2) Hessenberg
    solve on a dense grid, and in the margins it gives."""
    import dataclasses

    from quadctl.analysis.freqresp import frequency_grid as _grid
    from quadctl.analysis.margins import _margins, _response_margins, disk_margin

    loop = proven.loop
    fast_channels = 0
    for i in range(len(proven.margins)):
        A, B, C = broken_loop(loop, i)
        fast = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
        exact = dataclasses.replace(fast, poles=None, residues=None)
        # A channel the check refuses keeps the Hessenberg solve; its report is still checked below. The
        # form is held to its contract (freqresp.reproduces): the accuracy of T, times the condition
        # |1 + L| of L = T / (1 - T), on a grid 800 times the check's (the lag-aware MPC's My loop: L
        # 1.9e-11 off relative to |L| + 1 at |L| near 100, where that condition is 100).
        if fast.poles is not None:
            fast_channels += 1
            w = _grid(loop.dt, 20_000)
            ref, got = exact(w), fast(w)
            band = np.abs(ref) <= 100
            scale = (np.abs(ref[band]) + 1) * np.maximum(1.0, np.abs(1 + ref[band]))
            assert np.max(np.abs(got[band] - ref[band]) / scale) < 1e-11
            a, b = _margins(fast, _grid(loop.dt, 2000)), _margins(exact, _grid(loop.dt, 2000))
            np.testing.assert_allclose(a.all_gain_crossovers, b.all_gain_crossovers, rtol=1e-12)
            np.testing.assert_allclose(a.all_phase_margins, b.all_phase_margins, rtol=1e-10, atol=1e-10)
            np.testing.assert_allclose(a.all_gain_margins, b.all_gain_margins, rtol=1e-10)
            assert disk_margin(fast) == pytest.approx(disk_margin(exact), rel=1e-12)
        # The report's margins (all channels checked at once against a direct solve of the closed loop)
        # are those of the Hessenberg solve.
        ref, got = _response_margins(proven.margins[i].channel, exact, 2000), proven.margins[i]
        for field in ("gain_margin_lower_db", "gain_margin_upper_db", "phase_margin_deg", "delay_margin_s"):
            a, b = getattr(got, field), getattr(ref, field)
            assert (a is None and b is None) or a == pytest.approx(b, rel=1e-9, abs=1e-9), field
        assert got.disk_margin == pytest.approx(ref.disk_margin, rel=1e-12)
        assert len(got.crossings) == len(ref.crossings)
    assert fast_channels >= 3, "the shipped studies' channels take the fast form"
    # A loop with a feedthrough term keeps the Hessenberg solve.
    A, B, C = broken_loop(loop, 0)
    assert LoopResponse.of(A, B, -C, np.full((1, 1), 0.1), loop.dt).poles is None


def test_a_modal_form_that_fails_its_acceptance_test_falls_back_to_the_hessenberg_solve(
    proven: quadctl.StabilityReport, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the modal form does not reproduce the Hessenberg solve (here: the check made to refuse
    every loop), the channel is evaluated by the Hessenberg solve, and its margins are the same."""
    from quadctl.analysis import freqresp
    from quadctl.analysis.margins import _response_margins

    loop = proven.loop
    A, B, C = broken_loop(loop, 1)
    accepted = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
    assert accepted.poles is not None
    monkeypatch.setattr(freqresp, "agrees", lambda *args: False)
    refused = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
    assert refused.poles is None and refused.residues is None
    a, b = _response_margins("Mx", accepted, 2000), _response_margins("Mx", refused, 2000)
    assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, rel=1e-9)
    assert a.disk_margin == pytest.approx(b.disk_margin, rel=1e-9)


@pytest.mark.parametrize(
    "path", [None, *sorted((ROOT / "configs").glob("*.yaml"))], ids=lambda p: getattr(p, "stem", "default")
)
def test_the_sweeps_shortcuts_are_the_reports_figures(path: Path | None) -> None:
    """A sweep takes every channel's B and C from :func:`channel_ports` (they are the broken loops') and
    the least damping from :func:`min_damping` (it is the modes')."""
    from quadctl.analysis.closed_loop import channel_ports
    from quadctl.analysis.verification import design_loop

    loop = design_loop(load_study(path).setup)
    # The sweep's least damping without the modes' make-up is the modes' own, bit for bit.
    from quadctl.analysis.modes import min_damping, modes

    ev, V = loop.eigen()
    assert min_damping(ev, loop.dt) == min(m.damping for m in modes(ev, V, loop.state_names, loop.dt))
    B, C = channel_ports(loop)
    for i in range(len(loop.channel_names)):
        _, Bi, Ci = broken_loop(loop, i)
        np.testing.assert_array_equal(B[i], Bi[:, 0])
        np.testing.assert_array_equal(C[i], Ci[0])


def test_all_channels_on_one_grid_are_each_channels_response(proven: quadctl.StabilityReport) -> None:
    """The margins evaluate every channel's L on the grid in one pass; each row is that channel's own
    modal response, bit for bit."""
    from quadctl.analysis.closed_loop import channel_ports
    from quadctl.analysis.freqresp import closed_eigen
    from quadctl.analysis.freqresp import frequency_grid as _grid
    from quadctl.analysis.freqresp import modal_grid as _modal_grid

    loop = proven.loop
    lam, V, Vi = closed_eigen(*loop.eigen())
    B, C = channel_ports(loop)
    residues = (-C @ V) * (Vi @ B.T).T
    poles = np.ascontiguousarray([lam.real, lam.imag])
    by_pole = np.ascontiguousarray(np.stack([residues.real, residues.imag], axis=1).transpose(2, 1, 0))
    w = np.concatenate([_grid(loop.dt, 800), [math.pi / loop.dt]])
    grid = _modal_grid(poles, by_pole, 0.0, w, loop.dt)
    for i in range(len(loop.channel_names)):
        L = LoopResponse(H=np.zeros((0, 0)), b=B[i], c=-C[i], d=0.0, dt=loop.dt, poles=lam, residues=residues[i])
        np.testing.assert_array_equal(grid[i], L(w))


def test_every_phase_crossing_in_range_is_found(proven: quadctl.StabilityReport) -> None:
    """Against a plain search: every sign change of Im L with Re L < 0 on the grid, refined by brentq on
    the Hessenberg solve, and kept where 1e-12 < |L| < 1e12 (the rest is a pole or a zero on the point).
    The margins skip refining brackets far outside that band; they must lose none inside it."""
    import dataclasses

    from scipy.optimize import brentq

    from quadctl.analysis.freqresp import frequency_grid as _grid
    from quadctl.analysis.margins import _margins

    loop = proven.loop
    nyquist = math.inf if loop.dt is None else math.pi / loop.dt
    for i in range(len(proven.margins)):
        A, B, C = broken_loop(loop, i)
        fast = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
        exact = dataclasses.replace(fast, poles=None, residues=None)
        w = _grid(loop.dt, 2000)
        L = exact(w)

        def imag(f: float, exact: LoopResponse = exact) -> float:
            return float(exact(np.array([f]))[0].imag)

        want = []
        for k in np.nonzero((np.sign(L.imag[:-1]) != np.sign(L.imag[1:])) & (L.real[:-1] + L.real[1:] < 0))[0]:
            x = brentq(imag, w[k], w[k + 1], xtol=1e-14, rtol=1e-13)
            z = exact(np.array([x]))[0]
            if z.real < 0 and 1e-12 < abs(z) < 1e12:
                want.append(x)
        got = [x for x in _margins(fast, w).all_phase_crossovers if 0 < x < nyquist * (1 - 1e-12)]
        np.testing.assert_allclose(got, want, rtol=1e-9, err_msg=proven.margins[i].channel)


def test_the_crossings_the_issue_measured() -> None:
    # Numbers measured when the issue was filed (issue: a report a control engineer can sign, items 1-2).
    mpc = {
        m.channel: m for m in load_study(ROOT / "configs" / "crazyflie_mpc.yaml", overrides=RIGID_MPC).report().margins
    }
    assert mpc["u1"].gain_margin_upper_db == pytest.approx(24.0, abs=0.05)  # at the Nyquist frequency
    assert mpc["u1"].crossings[-1].frequency_rad_s == pytest.approx(math.pi * 100)
    assert mpc["Mz"].gain_margin_upper_db == pytest.approx(9.5, abs=0.05)
    assert mpc["Mx"].gain_margin_db == pytest.approx(6.8, abs=0.05)  # binding, not the -23.6 dB side
    assert mpc["Mx"].gain_margin_lower_db == pytest.approx(-23.6, abs=0.05)
    # The LQI study flies a 1.2x heavier vehicle: these are its design model's figures (the report's
    # margins are the flown loop's, its design model's beside them).
    lqi_rep = load_study(ROOT / "configs" / "crazyflie_lqi.yaml", overrides=RIGID_LQI).report()
    assert lqi_rep.design_model is not None
    lqi = {m.channel: m for m in lqi_rep.design_model.margins}
    for ch, up in (("u1", 36.9), ("Mx", 14.6), ("My", 14.6), ("Mz", 19.9)):
        assert lqi[ch].gain_margin_upper_db == pytest.approx(up, abs=0.05)
    default = {m.channel: m for m in load_study(IDEAL).report().margins}
    assert default["Mx"].gain_margin_lower_db == pytest.approx(-14.3, abs=0.05)
    assert default["Mx"].gain_margin_upper_db == pytest.approx(25.9, abs=0.05)
    # The requirement checks both sides: the MPC study cannot pass a 10 dB gain margin.
    res = runner.invoke(
        app,
        ["report", str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--format", "json", "--set",
         "requirements.min_gain_margin_db=10", *(a for o in RIGID_MPC for a in ("--set", o))],
    )  # fmt: skip
    assert res.exit_code == 1
    req = next(r for r in json.loads(res.stdout)["requirements"] if r["name"] == "min_gain_margin_db")
    assert req["passed"] is False and req["value"] == pytest.approx(6.81, abs=0.01)


def test_disk_margin_is_the_supremum_and_its_intervals_follow(proven: quadctl.StabilityReport) -> None:
    loop = proven.loop
    for i, m in enumerate(proven.margins):
        A, B, C = broken_loop(loop, i)
        L = LoopResponse.of(A, B, -C, np.zeros((1, 1)), loop.dt)
        hi = 1e4 if loop.dt is None else math.pi / loop.dt
        w = np.logspace(-3, math.log10(hi), 200_001)
        Lw = L(w)
        # Seiler, Packard and Gahinet 2020, eq. 12 (skew 0), on a 200k-point grid: a lower bound of the sup.
        peak = np.max(np.abs((1 - Lw) / (2 * (1 + Lw))))
        alpha = 1 / peak
        assert m.disk_margin <= alpha * (1 + 1e-12)
        assert m.disk_margin == pytest.approx(alpha, rel=1e-5)
        lo, up = m.disk_gain_margin_db
        a = m.disk_margin
        assert lo == pytest.approx(20 * math.log10((2 - a) / (2 + a)))
        assert up is None or up == pytest.approx(-lo)
        assert m.disk_phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(a / 2)))
    (lo, up), pm = disk_intervals(2.5)
    assert up is None and pm == pytest.approx(math.degrees(2 * math.atan(1.25)))


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "failing").glob("*.yaml")), ids=lambda p: p.stem)
def test_an_unstable_loop_has_no_margins_and_no_linear_metrics(path: Path) -> None:
    rep = load_study(path).report()
    assert rep.verdict != "stable"
    d = rep.to_dict()
    for m in d["margins"].values():
        assert m["gain_margin_db"] is None and m["disk_margin"] is None and m["phase_margin_deg"] is None
        assert "not stable" in m["gain_margin_db_reason"]
    for s in d["steps"]:
        assert s["linear"] == {} and "unstable" in s["linear_reason"]
    text = json.dumps(d)
    assert "e+07" not in text and "e+06" not in text


def test_px4_step_from_trim_settles_with_the_linear_prediction() -> None:
    rep = load_study(ROOT / "configs" / "px4_pd_split.yaml").report()
    s = next(s for s in rep.steps if s.axis == "x")
    v = rep.study["vehicle"]
    hover = quadctl.load_vehicle(v).hover_thrusts
    # The motors start at the trim (hover) thrust, then lag toward the first command (tau = 50 ms).
    assert s.sim.thrust[0, 0] == pytest.approx(hover[0], rel=1e-12)
    assert s.sim.thrust[1, 0] == pytest.approx(2.442, abs=2e-3)
    assert s.nonlinear.metrics.settling_time == pytest.approx(s.linear.metrics.settling_time, rel=0.01)


def test_step_metrics_follow_control_step_info() -> None:
    control = pytest.importorskip("control")
    rep = load_study(ROOT / "configs" / "crazyflie_lqr_robust.yaml").report()  # mass +10 %, no integrator
    for s in rep.steps:
        y, t = s.nonlinear_y, s.sim.t
        m = s.nonlinear.metrics
        # Measured against the flown loop's true steady state (step_info's yfinal), not the last sample.
        info = control.step_info(y - y[0], t, yfinal=m.final_value)
        assert m.rise_time == pytest.approx(info["RiseTime"], abs=1e-12)
        assert m.settling_time == pytest.approx(info["SettlingTime"], abs=1e-12)
        assert m.overshoot == pytest.approx(info["Overshoot"], abs=1e-9)
        assert m.steady_state_error == pytest.approx(s.flown_size - y[-1])
    z = next(s for s in rep.steps if s.axis == "z")
    assert z.nonlinear.metrics.overshoot < 2 and z.nonlinear.metrics.settling_time < 1.0


def test_a_yaw_step_larger_than_pi_is_flown_and_measured_the_short_way() -> None:
    rep = load_study(
        ROOT / "configs" / "teaching" / "ideal_motor_cascade.yaml", overrides=["steps=[{axis: yaw, size: 4}]"]
    ).report()
    s = rep.steps[0]
    assert s.flown_size == pytest.approx(4 - 2 * math.pi)
    assert s.status == "ok"
    m = s.nonlinear.metrics
    assert abs(m.steady_state_error) < 1e-3 and m.rise_time is not None and m.settling_time is not None
    assert m.settling_time == pytest.approx(s.linear.metrics.settling_time, rel=0.05)
    assert s.nonlinear_y[-1] == pytest.approx(4 - 2 * math.pi, abs=1e-3)


def test_decay_rate_is_one_definition_in_both_domains() -> None:
    cont = load_study(ROOT / "configs" / "teaching" / "ideal_motor_cascade.yaml").report()
    assert cont.decay_rate_1_s == pytest.approx(-cont.eigenvalues.real.max())
    assert cont.spectral_abscissa == pytest.approx(-cont.decay_rate_1_s) and cont.spectral_radius is None
    disc = load_study().report()
    assert disc.decay_rate_1_s == pytest.approx(-math.log(np.abs(disc.eigenvalues).max()) * 500)
    assert disc.spectral_radius == pytest.approx(0.99437, abs=1e-5) and disc.spectral_abscissa is None
    assert disc.decay_rate_1_s > 0 and cont.decay_rate_1_s > 0
    bad = load_study(ROOT / "configs" / "failing" / "slow_discrete_lqr.yaml").report()
    assert bad.decay_rate_1_s < 0
    d = disc.to_dict()["closed_loop"]
    assert d["marginal_band_1_s"] > 0 and "stability_margin" not in d


def test_mode_labels_come_from_participation() -> None:
    rep = load_study(IDEAL).report()
    slow = [m for m in rep.modes if abs(m.natural_frequency - 3.631) < 0.01]
    assert len(slow) == 2 and all(m.axis == "x/y" for m in slow)
    fast = [m for m in rep.modes if m.natural_frequency > 1000]
    assert fast and all(m.axis == "delay" for m in fast)
    for m in rep.modes:
        assert 0.99 <= sum(f for _, f in m.participation) + 1e-9 or len(m.participation) == 2
        assert m.participation[0][1] >= m.participation[-1][1]
    mpc = load_study(ROOT / "configs" / "crazyflie_mpc.yaml").report()
    pairs = {}
    for m in mpc.modes:
        pairs.setdefault(round(m.natural_frequency, 6), []).append(m.axis)
    assert all(labels.count("pitch") < 2 for labels in pairs.values())


def test_text_report_fits_100_columns_and_shows_the_gain() -> None:
    res = runner.invoke(app, ["report"], env={"COLUMNS": "100"})
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert max(len(line) for line in lines) <= 100
    assert "…" not in res.stdout
    assert "Gain K" in res.stdout and "phi [rad]" in res.stdout
    assert "ωn [rad/s]" in res.stdout and "GM [dB]" in res.stdout and "x 0.5 m" in res.stdout
    assert "yaw 30 deg" in res.stdout and "failed_nonlinear_runs" in res.stdout
    narrow = runner.invoke(app, ["report"], env={"COLUMNS": "80"})
    assert max(len(line) for line in narrow.stdout.splitlines()) <= 80 and "…" not in narrow.stdout
    md = runner.invoke(app, ["report", "--format", "markdown"])
    assert "| GM− [dB] |" in md.stdout and "### Gain K" in md.stdout


def test_headline_says_what_failed() -> None:
    res = runner.invoke(app, ["report", "--set", "requirements.max_tilt_deg=5"], env={"COLUMNS": "200"})
    assert res.exit_code == 1
    first = res.stdout.splitlines()[0]
    assert first.startswith("FAIL: stable (") and first.endswith("but max_tilt_deg failed")
    pd = runner.invoke(app, ["report", str(ROOT / "configs" / "crazyflie_pd_cascade.yaml")], env={"COLUMNS": "200"})
    assert pd.stdout.count("bandwidth ratio") == 1


def test_cli_help_version_and_output_paths(tmp_path: Path) -> None:
    assert runner.invoke(app, ["--version"]).stdout.strip() == f"quadctl {quadctl.__version__}"
    helptext = runner.invoke(app, ["step", "--help"]).stdout
    assert "[m]" in helptext and "[rad]" in helptext
    existing = tmp_path / "file.png"
    existing.write_text("x")
    res = runner.invoke(app, ["report", "--plots", str(existing)])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1 and "--plots" in res.stderr


def test_the_gain_margin_requirement_shows_both_sides_as_distances_and_json_keeps_the_sign() -> None:
    import json

    from quadctl import report as render

    rep = quadctl.load_study(None).report()
    req = next(r for r in rep.requirements if r.name == "min_gain_margin_db")
    lo = min(abs(m.gain_margin_lower_db) for m in rep.margins if m.gain_margin_lower_db is not None)
    hi = min(m.gain_margin_upper_db for m in rep.margins if m.gain_margin_upper_db is not None)
    assert req.shown == f"-{lo:.3g} / +{hi:.3g} dB (both beyond 6 dB)"  # measured: -13.3 / +23.6 dB
    assert req.shown in render.to_markdown(rep)
    row = next(r for r in json.loads(render.to_json(rep))["requirements"] if r["name"] == "min_gain_margin_db")
    assert row["value"] == req.value < 0  # the binding side, signed
    tight = quadctl.load_study(None, overrides=["requirements.min_gain_margin_db=20"]).report()
    r20 = next(r for r in tight.requirements if r.name == "min_gain_margin_db")
    assert not r20.passed and r20.shown.endswith("(reduction within 20 dB)")


def test_results_print_short_in_a_notebook() -> None:
    # A report used to print 34 KB of arrays.
    st = quadctl.load_study(None)
    rep = st.report()
    assert len(repr(rep)) < 200 and repr(rep).startswith("<StabilityReport 'crazyflie-lqr-500hz': PASS, stable")
    html_view = rep._repr_html_()
    assert len(html_view) < 5000 and all(r.name in html_view for r in rep.requirements)
    run = st.simulate(duration=0.2)
    assert repr(run) == "<SimResult 201 samples over 0.2 s, 4 rotors, ok>"
    sweep = "sweep={samples: 2, seed: 1, vary: {simulation.mismatch.mass_scale: {uniform: {low: 0.99, high: 1.01}}}}"
    res = quadctl.sweep(quadctl.load_study(None, overrides=[sweep, "steps=[]"]))
    assert repr(res).startswith("<SweepResult 'crazyflie-lqr-500hz': ") and len(repr(res)) < 200
    assert res._repr_html_().startswith("<p><b>SweepResult")


def test_the_report_flies_the_initial_offset_back_to_hover_and_gates_it() -> None:
    # An MPC under a 5 deg hard tilt from a 20 deg start: steps from hover solve every QP; the recovery
    # does not (measured: 7 of 500 solves infeasible, LQR fallback), as simulate() shows.
    cfg = ROOT / "configs" / "crazyflie_mpc.yaml"
    over = ["controller.max_tilt_deg=5", "controller.soft=null", "simulation.initial_offset={attitude_deg: [20, 0, 0]}"]
    st = quadctl.load_study(cfg, overrides=over)
    rep = st.report()
    flown = st.simulate().controller_info
    assert isinstance(flown, MPCInfo)
    assert rep.recovery is not None and rep.recovery.status == "ok"
    assert rep.recovery.mpc is not None and rep.recovery.mpc["fallbacks"] == flown.fallbacks > 0
    gate = next(r for r in rep.requirements if r.name == "max_mpc_fallback_fraction")
    assert not gate.passed and gate.reason.startswith("recovery:")
    assert rep.to_dict()["recovery"]["mpc"]["fallbacks"] == flown.fallbacks
    # No offset: no recovery run (the steps start at hover).
    assert quadctl.load_study(None).report().recovery is None


def _mz_loop() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    from quadctl.analysis.closed_loop import broken_loop
    from quadctl.analysis.summary import loop_summary

    loop = loop_summary(quadctl.load_study(overrides=["steps=[]"]).setup).loop
    A, B, C = broken_loop(loop, 3)
    assert loop.dt is not None
    return A, B, C, loop.dt


def test_the_default_studys_yaw_loop_has_no_lower_gain_margin_on_the_design_or_the_flown_vehicle() -> None:
    """Issue 30, item 2: a machine's round-off gave Mz ``gain_margin_lower_db`` -177.6 dB at 3.47e-4 rad/s,
    where in 50-digit arithmetic the phase is -180 deg + 2.96e-3 deg and Im L < 0 over 1e-5..1 rad/s."""
    rep = quadctl.load_study(overrides=["steps=[]", "simulation.mismatch.mass_scale=0.8"]).report()
    assert rep.design_model is not None
    for m in (rep.margins[3], rep.design_model.margins[3]):
        assert m.gain_margin_lower_db is None
        assert "no crossing below 0 dB" in m.reasons["gain_margin_lower_db"]
    doc = json.loads(runner.invoke(app, ["report", "--format", "json"]).stdout)
    assert doc["margins"]["Mz"]["gain_margin_lower_db"] is None
    # The direct evaluation decides the sign the issue's 50-digit solve gives, across the band.
    from quadctl.analysis.freqresp import direct_response

    A, B, C, dt = _mz_loop()
    L = direct_response(A, B, C, dt, np.geomspace(1e-5, 1.0, 400))
    assert np.all(L.imag < 0) and np.all(L.real < 0)


def test_a_crossing_the_fast_form_found_in_round_off_next_to_minus_180_deg_is_not_confirmed() -> None:
    """The other machine's fast form reported a phase crossing of the default study's Mz loop at
    3.47e-4 rad/s (|L| = 7.6e8: -177.6 dB); the direct evaluation refuses it and keeps the genuine
    crossing at 280 rad/s (+28.3 dB)."""
    from quadctl.analysis.freqresp import LoopResponse, direct_response, frequency_grid
    from quadctl.analysis.margins import Margins, _analyse, _confirmed, _nyquist, _real_points

    A, B, C, dt = _mz_loop()
    L = LoopResponse.of(A, B, -C, np.zeros((1, 1)), dt)
    w = frequency_grid(dt, 2000)
    found = _analyse(L, w, _nyquist(dt)).margins
    assert len(found.all_phase_crossovers) == 1
    x, g = float(found.all_phase_crossovers[0]), float(found.all_gain_margins[0])
    assert x == pytest.approx(280.00, abs=0.01)
    spurious = 3.47e-4
    g_spurious = 1.0 / abs(direct_response(A, B, C, dt, np.array([spurious]))[0])
    assert 20 * math.log10(g_spurious) == pytest.approx(-176.9, abs=0.2)  # on the crazyflie of 2026-12-21
    fooled = Margins(g, 61.1, x, 1.0, 0.07, np.zeros(0), np.zeros(0), np.array([g_spurious, g]),
                     np.array([spurious, x]))  # fmt: skip
    direct = lambda f: direct_response(A, B, C, dt, f)  # noqa: E731
    assert _confirmed(fooled, w, _real_points(L), direct) == [(x, g)]
    assert _confirmed(fooled, w, _real_points(L), None) == [(spurious, g_spurious), (x, g)]


def test_a_crossing_the_checked_modal_form_is_sure_of_stands_without_a_direct_solve() -> None:
    """On a checked modal form's L, the genuine crossing at 280 rad/s (|L| = 0.02 to 0.06, Im L / |L| about
    1e-2 at its grid points: far beyond the form's round-off) is certain and not solved again; the
    round-off one at 3.47e-4 rad/s (|L| = 7.6e8, beyond the checked band) still is, and is refused. A
    form that leaves Im L within its error bound at either point, or is not checked, is not certain."""
    from quadctl.analysis.freqresp import FAST_RTOL, LoopResponse, direct_response, frequency_grid
    from quadctl.analysis.margins import _SURE, Margins, _analyse, _confirmed, _nyquist, _real_points, _sure

    A, B, C, dt = _mz_loop()
    L = LoopResponse.of(A, B, -C, np.zeros((1, 1)), dt)
    assert L.poles is not None  # the closed loop's partial fractions, checked against the Hessenberg solve
    w = frequency_grid(dt, 2000)
    found = _analyse(L, w, _nyquist(dt), checked=True)
    (x,) = found.sure
    assert x == pytest.approx(280.00, abs=0.01) and not _analyse(L, w, _nyquist(dt)).sure
    g = float(found.margins.all_gain_margins[list(found.margins.all_phase_crossovers).index(x)])
    spurious = 3.47e-4
    g_spurious = 1.0 / abs(direct_response(A, B, C, dt, np.array([spurious]))[0])
    fooled = Margins(g, 61.1, x, 1.0, 0.07, np.zeros(0), np.zeros(0), np.array([g_spurious, g]),
                     np.array([spurious, x]))  # fmt: skip
    asked: list[np.ndarray] = []

    def direct(f: np.ndarray) -> np.ndarray:
        asked.append(f)
        return direct_response(A, B, C, dt, f)

    assert _confirmed(fooled, w, _real_points(L), direct, found.sure) == [(x, g)]
    assert len(asked) == 1 and len(asked[0]) == 4 and asked[0].max() < 1e-3  # only the spurious one's probes
    # Im L within a thousand times the form's error bound: not sure, whatever its sign.
    z = complex(-0.5, 0.9 * _SURE * FAST_RTOL * 1.5 * 1.0)
    assert not _sure(z, complex(-0.5, -0.01)) and not _sure(complex(-0.5, -0.01), z)
    assert _sure(complex(-0.5, 2 * z.imag), complex(-0.5, -0.01))
    assert not _sure(complex(-200.0, 5.0), complex(-200.0, -5.0))  # beyond the checked band |L| <= 100


def test_the_bode_plot_marks_every_phase_crossing() -> None:
    """The LQI study's My loop crosses -180 deg twice (a gain reduction of 12.1 dB and an increase of 23.8 dB
    destabilise it): both are marked with their gain margins, the binding one named."""
    from quadctl.plots import bode_figures

    rep = quadctl.load_study(ROOT / "configs" / "crazyflie_lqi.yaml", overrides=["steps=[]"]).report()
    m = rep.margins["My"]
    assert len(m.crossings) == 2
    figs = dict(bode_figures(rep))
    fig = next(f for name, f in figs.items() if name.endswith("My"))
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    marked = [t for t in labels if t.startswith("phase crossing")]
    assert len(marked) == 2 and sum("(binding)" in t for t in marked) == 1
    for c in m.crossings:
        assert any(f"GM {c.gain_margin_db:+.1f} dB" in t for t in marked)
    import matplotlib.pyplot as plt

    for f in figs.values():
        plt.close(f)


@pytest.mark.parametrize("dt", [None, 0.002], ids=["continuous", "sampled"])
def test_a_long_delay_s_sparse_direct_solve_is_the_dense_one(dt: float | None, monkeypatch: pytest.MonkeyPatch) -> None:
    """From ``SPARSE_FROM`` states a sparse ``A`` (a delay line's shift register) is solved by SuperLU: the
    same L as the dense solve, on a loop of a 12-state body with a 100-sample delay line."""
    import quadctl.analysis.freqresp as fr
    import quadctl.resolvent as rs

    rng = np.random.default_rng(7)
    n0, d = 12, 100
    n = n0 + d
    A = np.zeros((n, n))
    A[:n0, :n0] = rng.normal(size=(n0, n0)) - 3.0 * np.eye(n0)
    A[:n0, n0] = rng.normal(size=n0)  # the oldest command drives the body
    A[n0 : n - 1, n0 + 1 :] = np.eye(d - 1)  # the shift register
    A[n - 1, :n0] = rng.normal(size=n0)  # the law's new command
    B = np.zeros((n, 1))
    B[n - 1, 0] = 1.0
    C = rng.normal(size=(1, n))
    w = np.geomspace(1e-3, 1e3, 25)
    assert n >= rs.SPARSE_FROM and np.count_nonzero(A) <= 0.1 * n * n
    sparse = fr.direct_response(A, B, C, dt, w)
    monkeypatch.setattr(rs, "SPARSE_FROM", n + 1)
    dense = fr.direct_response(A, B, C, dt, w)
    assert np.max(np.abs(sparse - dense) / np.abs(dense)) < 1e-11
    assert not np.array_equal(sparse, dense)  # two different solves, not one twice


def test_the_compiled_dense_direct_solve_is_lapack_s_solve_at_each_frequency() -> None:
    """``direct_response`` factors ``(z - 1) I + (I - A)`` by a compiled LU with partial pivoting: the L of
    one ``np.linalg.solve`` per frequency to 1e-13 (the default study's Mz loop, |L| from 7e-5 to 8e9;
    4e-14 measured, 2026-12-21), and the sign of Im L that the crossings' confirmation reads."""
    from quadctl.analysis.freqresp import direct_response

    A, B, C, dt = _mz_loop()
    w = np.geomspace(1e-4, 0.99 * math.pi / dt, 40)
    n = A.shape[0]
    b = B[:, 0].astype(complex)
    one_by_one = np.array(
        [-(C[0] @ np.linalg.solve(complex(np.expm1(1j * x * dt)) * np.eye(n) + (np.eye(n) - A), b)) for x in w]
    )
    got = direct_response(A, B, C, dt, w)
    assert np.max(np.abs(got - one_by_one) / np.abs(one_by_one)) < 1e-13
    assert np.array_equal(np.sign(got.imag), np.sign(one_by_one.imag))
    np.testing.assert_array_equal(direct_response(A, B, C, dt, w[3:4]), got[3:4])


@pytest.mark.parametrize("states", [24, 112], ids=["dense", "sparse"])
def test_the_resolvent_of_several_outputs_is_each_output_s_to_the_last_bit(states: int) -> None:
    """``quadctl.resolvent.direct_responses`` of p output rows is p one-output solves, bit for bit: what a
    cascade's placement reads (its loop terms) and what the margins confirm a crossing with (one output)."""
    from quadctl.analysis.freqresp import direct_response
    from quadctl.resolvent import SPARSE_FROM, direct_responses

    rng = np.random.default_rng(11)
    A = np.zeros((states, states))
    A[:12, :12] = rng.normal(size=(12, 12)) - 3.0 * np.eye(12)
    A[12:, 12:] = np.diag(rng.uniform(0.1, 0.9, states - 12))
    A[12:, :12] = rng.normal(size=(states - 12, 12)) * (rng.random((states - 12, 12)) < 0.05)
    B = rng.normal(size=(states, 2))
    C = rng.normal(size=(3, states))
    w = np.geomspace(1e-3, 1e3, 30)
    assert (states >= SPARSE_FROM and np.count_nonzero(A) <= 0.1 * states**2) == (states == 112)  # the sparse path
    for dt in (None, 0.002):
        many = direct_responses(A, B, C, dt, w)
        assert many.shape == (3, len(w))
        for r in range(3):
            np.testing.assert_array_equal(many[r], direct_response(A, B, C[r : r + 1], dt, w))
