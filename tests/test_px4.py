"""The PX4 bridge: PX4's cascade from a parameter set, its loops' margins, export and import round trips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.analysis.verification import design_loop
from quadctl.bridge.px4 import export_px4
from quadctl.cli import app
from quadctl.controllers.px4 import PX4Cascade, allocation_matrix
from quadctl.controllers.px4.params import DEFAULTS, parse_params

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PARAMS = ROOT / "configs" / "px4" / "px4_default.params"
DEFAULT_STUDY = ROOT / "configs" / "px4" / "px4_default.yaml"
runner = CliRunner()


def _params() -> dict[str, float]:
    return dict(parse_params(DEFAULT_PARAMS.read_text()).values)


@pytest.fixture(scope="module")
def default_report() -> quadctl.StabilityReport:
    return quadctl.load_study(DEFAULT_STUDY).report()


def _same_eigenvalues(a: np.ndarray, b: np.ndarray, tol: float) -> float:
    """Largest distance between two eigenvalue multisets of equal size (greedy nearest matching)."""
    assert len(a) == len(b)
    rest = list(b)
    worst = 0.0
    for e in a:
        j = int(np.argmin([abs(e - r) for r in rest]))
        worst = max(worst, abs(e - rest.pop(j)))
    assert worst < tol, worst
    return worst


def test_parameter_file_formats_agree() -> None:
    qgc = "# comment\n1\t1\tMC_ROLL_P\t6.5\t9\n1\t1\tFOO_BAR\t1\t6\n"
    plain = "MC_ROLL_P 6.5\nFOO_BAR 1\n"
    required = {n: 1.0 for n in ("MC_ROLLRATE_P", "MC_PITCHRATE_P", "MC_YAWRATE_P", "MC_PITCH_P", "MC_YAW_P")}
    required.update({n: 1.0 for n in ("MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_Z_VEL_P_ACC")})
    required["MPC_THR_HOVER"] = 0.5
    extra = "".join(f"{k} {v}\n" for k, v in required.items())
    a, b = parse_params(qgc + extra), parse_params(plain + extra)
    assert a.values == b.values and a.values["MC_ROLL_P"] == 6.5
    assert a.unknown == b.unknown == ("FOO_BAR",)
    assert "FOO_BAR" in (a.warning() or "")
    c = parse_params({"MC_ROLL_P": 6.5, **required})
    assert c.values == a.values


def test_quad_x_allocation_is_pxs_normalised_mix() -> None:
    # PX4's quad X: rotors at (+-0.2, +-0.2) m FRD. Normalised as updateControlAllocationMatrixScale does,
    # roll and pitch columns are +-1/sqrt(2) (sqrt(|col|^2 / (4 / 2)) scaling of pinv's +-1/(4 CT 0.2)),
    # yaw +-1 (the column's max) and thrust -1 (the mean |entry|): collective 1 = every motor at full.
    pos = np.array([[0.2, 0.2, 0], [-0.2, -0.2, 0], [0.2, -0.2, 0], [-0.2, 0.2, 0]])
    km = np.array([0.05, 0.05, -0.05, -0.05])
    mix = allocation_matrix(pos, np.full(4, 6.5), km)
    r = 1 / math.sqrt(2)
    expected = np.array([[-r, r, 1, 0, 0, -1], [r, -r, 1, 0, 0, -1], [r, r, -1, 0, 0, -1], [-r, -r, -1, 0, 0, -1]])
    assert np.allclose(mix, expected, atol=1e-12)


def test_default_tune_on_the_px4_quad_is_stable_with_recognisable_margins(default_report) -> None:
    rep = default_report
    # Stable; it fails only the 30 deg phase margin, on the yaw axis (tests/test_axis_margins.py).
    assert rep.verdict == "stable" and [r.name for r in rep.requirements if not r.passed] == ["min_phase_margin_deg"]
    loops = {c.name: c for c in rep.cascade}
    assert set(loops) == {"rate loop", "attitude loop", "velocity loop"}
    roll = {c: loops[c].margins[0] for c in loops}
    # Measured on this code (README): the stock tune's roll rate loop crosses at 18.5 rad/s with 56 deg of
    # phase margin and +22 dB of gain margin on the 50 ms-lag SIH vehicle; attitude 7.2 rad/s, 65 deg.
    assert 50 < roll["rate loop"].phase_margin_deg < 62
    assert 15 < roll["rate loop"].gain_crossover_rad_s < 22
    assert 20 < roll["rate loop"].gain_margin_upper_db < 25
    assert 60 < roll["attitude loop"].phase_margin_deg < 70
    assert roll["attitude loop"].gain_crossover_rad_s < roll["rate loop"].gain_crossover_rad_s
    assert roll["velocity loop"].gain_crossover_rad_s < roll["attitude loop"].gain_crossover_rad_s
    for c in rep.cascade:
        assert c.verdict == "stable"
    assert all(s.status == "ok" for s in rep.steps)
    note = rep.design.note or ""
    assert "400 Hz" in note and "200 Hz" in note and "100 Hz" in note and "approximation" in note


@pytest.mark.parametrize(
    "extra",
    [
        [],
        ["hover.yaw_deg=40"],  # the tilt set-point rotated by the hover yaw
        # Without the hover-thrust estimator the x/y tracking anti-windup acts in the linear range.
        ["controller.params.MPC_USE_HTE=0"],
    ],
)
def test_linearisation_matches_finite_differences_of_the_flown_law(extra: list[str]) -> None:
    params = {**_params()}
    if extra and extra[0].startswith("controller.params."):
        name, value = extra[0].removeprefix("controller.params.").split("=")
        params[name] = float(value)
        extra = []
    data = yaml.safe_load(DEFAULT_STUDY.read_text())
    data["controller"] = {"type": "px4", "params": params, "rate_hz": 400}
    st = quadctl.load_study(data, overrides=extra)
    law = st.setup.design.controller
    assert isinstance(law, PX4Cascade)
    maps = law.linear_maps()
    Ac, Bc, Cc, Dc = maps.Ac, maps.Bc, maps.Cc, maps.Dc
    k = law.live_states()
    z0 = law._trim.copy()
    x0 = st.setup.equilibrium.x.copy()

    def flown(z: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zn, f, _ = law._step(z, x, lin=False, phase=0, loops="all")
        return zn, f

    h = 1e-6
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = h
        (zp, fp), (zm, fm) = flown(z0, x0 + dx), flown(z0, x0 - dx)
        assert np.allclose((fp - fm) / (2 * h), Dc[:, j], rtol=1e-5, atol=1e-6), j
        assert np.allclose(((zp - zm) / (2 * h))[k], Bc[k, j], rtol=1e-5, atol=1e-6), j
    for i in k:
        dz = np.zeros(len(z0))
        dz[i] = h
        (zp, fp), (zm, fm) = flown(z0 + dz, x0), flown(z0 - dz, x0)
        assert np.allclose((fp - fm) / (2 * h), Cc[:, i], rtol=1e-5, atol=1e-6), i
        assert np.allclose(((zp - zm) / (2 * h))[k], Ac[k, i], rtol=1e-5, atol=1e-6), i


def _biquad(fs: float, fc: float) -> tuple[float, float, float, float, float]:
    # LowPassFilter2p (PX4 mathlib): ohm = tan(pi fc / fs), c = 1 + 2 cos(pi/4) ohm + ohm^2.
    ohm = math.tan(math.pi * fc / fs)
    c = 1 + math.sqrt(2) * ohm + ohm**2
    b0 = ohm**2 / c
    return b0, 2 * b0, b0, 2 * (ohm**2 - 1) / c, (1 - math.sqrt(2) * ohm + ohm**2) / c


def test_rate_loop_alone_matches_a_hand_built_roll_model(default_report) -> None:
    """PX4's roll-rate PID on the SIH quad, written here from the parameter definitions alone."""
    p = _params()
    fs = p["IMU_GYRO_RATEMAX"]
    dt = 1 / fs
    kp = p["MC_ROLLRATE_K"] * p["MC_ROLLRATE_P"]
    ki = p["MC_ROLLRATE_K"] * p["MC_ROLLRATE_I"]
    kd = p["MC_ROLLRATE_K"] * p["MC_ROLLRATE_D"]
    g = _biquad(fs, p["IMU_GYRO_CUTOFF"])
    d = _biquad(fs, p["IMU_DGYRO_CUTOFF"])
    # Vehicle px4-quadx: Ixx 0.025 kg m^2, 5 N per rotor, 50 ms motor lag, rotors at y = +-0.2 m.
    ixx, tmax, tau, y = 0.025, 5.0, 0.05, 0.2
    f_hover = 1.0 * 9.81 / 4
    # THR_MDL_FAC = 0: PX4's command is the ESC signal s; thrust Tmax s^2, so dF/du = 2 Tmax s at hover.
    u_h = math.sqrt(f_hover / tmax)
    slope = 2 * tmax * u_h
    # Normalised roll torque 1 -> rotor commands +-1/sqrt(2) (quad X mix) -> Mx = 4 * y * slope / sqrt(2).
    gain = 4 * y * slope / math.sqrt(2)
    # Plant: p' = Mx / Ixx, Mx' = (Mx_cmd - Mx) / tau, zero-order hold at dt.
    Ac = np.array([[0, 1 / ixx], [0, -1 / tau]])
    Bc = np.array([[0], [1 / tau]])
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * dt)
    Ad, Bd = E[:2, :2], E[:2, 2:]

    def step(X: np.ndarray, w: float | None) -> tuple[np.ndarray, float]:
        pr, mx, g1, g2, pp, d1, d2, integ = X
        d0 = pr - g1 * g[3] - g2 * g[4]
        pf = g[0] * d0 + g[1] * g1 + g[2] * g2
        acc = (pr - pp) / dt
        e0 = acc - d1 * d[3] - d2 * d[4]
        accf = d[0] * e0 + d[1] * d1 + d[2] * d2
        err = 0.0 - pf
        torque = kp * err + integ - kd * accf
        applied = torque if w is None else w
        plant = Ad @ np.array([pr, mx]) + Bd[:, 0] * gain * applied
        return np.array([plant[0], plant[1], d0, g1, pr, e0, d1, integ + ki * err * dt]), torque

    n = 8
    A = np.column_stack([step(np.eye(n)[i], None)[0] for i in range(n)])
    ev_hand = np.linalg.eigvals(A)
    rate = default_report.cascade[0]
    assert rate.name == "rate loop"
    for e in ev_hand:
        assert np.min(np.abs(rate.eigenvalues - e)) < 1e-9, e
    # Broken at the torque command: L = -(torque computed) / (torque applied).
    Ab = np.column_stack([step(np.eye(n)[i], 0.0)[0] for i in range(n)])
    Bb = step(np.zeros(n), 1.0)[0][:, None]
    Cb = np.array([[step(np.eye(n)[i], 0.0)[1] for i in range(n)]])
    from scipy.optimize import brentq

    def loop(w: float) -> complex:  # L(e^{j w dt}) = -C (zI - A)^-1 B
        zz = np.exp(1j * w * dt)
        return complex(-(Cb @ np.linalg.solve(zz * np.eye(n) - Ab, Bb))[0, 0])

    grid = np.logspace(-1, math.log10(math.pi / dt), 4000)
    mag = np.array([abs(loop(w)) for w in grid]) - 1
    i = int(np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0][0])
    wgc = brentq(lambda w: abs(loop(w)) - 1, grid[i], grid[i + 1], xtol=1e-14)
    pm = 180 + math.degrees(np.angle(loop(wgc)))
    ours = rate.margins[0]
    assert ours.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert ours.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-5)


def _split_study() -> quadctl.Study:
    # The shipped split cascade without the position integral (PX4 integrates the velocity error instead).
    return quadctl.load_study(ROOT / "configs" / "px4_pd_split.yaml", overrides=["controller.position.ki=[0,0,0]"])


def test_split_cascade_round_trip_through_px4_parameters(tmp_path: Path) -> None:
    st = _split_study()
    out = tmp_path / "tune.params"
    args = ["export", str(st.path), "--to", "px4", "-o", str(out), "--set", "controller.position.ki=[0,0,0]"]
    res = runner.invoke(app, [*args, "--filters", "off"])  # the study has no filters: off for the exact loop
    assert res.exit_code == 0, res.output
    assert "reproduces the study's linear loop exactly" in res.output
    assert "filters are OFF" in res.stderr
    study = tmp_path / "imported.yaml"
    res = runner.invoke(
        app, ["px4", "import", str(out), "--vehicle", "px4-quadx", "-o", str(study), "--rate-hz", "250"]
    )
    assert res.exit_code == 0, res.output
    data = yaml.safe_load(study.read_text())
    data["hover"] = {"position": [0, 0, 5]}
    back = quadctl.load_study({**data, "controller": {**data["controller"], "params": str(out)}})
    ev_a = design_loop(st.setup).eigen()[0]
    ev_b = design_loop(back.setup).eigen()[0]
    _same_eigenvalues(ev_a, ev_b, 1e-9)


def test_full_state_law_exports_its_nearest_cascade_with_both_margins() -> None:
    ex = export_px4(quadctl.load_study(ROOT / "configs" / "px4_lqr.yaml"), filters="off")
    assert ex.cascade is not None and ex.original is not None and ex.nearest is not None
    # A hover LQR with diagonal weights at yaw 0 decouples into the four chains: the cascade is the same law.
    assert ex.exact
    for a, b in zip(ex.original.margins, ex.nearest.margins, strict=True):
        assert a.phase_margin_deg == pytest.approx(b.phase_margin_deg, abs=1e-8)
    lqi = export_px4(quadctl.load_study(ROOT / "configs" / "px4_lqi.yaml"))
    assert not lqi.exact and any("not carried over" in n for n in lqi.notes)
    assert lqi.nearest is not None and lqi.nearest.verdict == "stable"


def test_import_without_a_vehicle_needs_sih_parameters(tmp_path: Path) -> None:
    res = runner.invoke(app, ["px4", "import", str(DEFAULT_PARAMS)])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and "SIH_MASS" in res.output
    p = tmp_path / "sih.params"
    sih = "SIH_MASS 1.0\nSIH_IXX 0.025\nSIH_IYY 0.025\nSIH_IZZ 0.030\nSIH_T_MAX 5.0\nSIH_Q_MAX 0.1\nSIH_T_TAU 0.05\n"
    p.write_text(DEFAULT_PARAMS.read_text() + sih)
    res = runner.invoke(app, ["px4", "import", str(p), "-o", str(tmp_path / "s.yaml")])
    assert res.exit_code == 0, res.output
    derived = quadctl.load_study(tmp_path / "s.yaml")
    preset = quadctl.load_vehicle("px4-quadx")
    v = derived.vehicle
    assert v.mass == preset.mass and np.allclose(v.inertia, preset.inertia)
    # Same rotors, in PX4's order: the allocator maps them one to one.
    assert np.allclose(np.sort(v.mixer, axis=1), np.sort(preset.mixer, axis=1))
    assert derived.report().verdict == "stable"
    # Without SIH_T_MAX / SIH_Q_MAX: the thrust from the hover thrust, the moment ratio from the allocator's KM.
    p.write_text(DEFAULT_PARAMS.read_text() + "SIH_MASS 1.0\nSIH_IXX 0.025\nSIH_IYY 0.025\nSIH_IZZ 0.030\n")
    res = runner.invoke(app, ["px4", "import", str(p), "-o", str(tmp_path / "s2.yaml")])
    assert res.exit_code == 0, res.output
    v2 = quadctl.load_study(tmp_path / "s2.yaml").vehicle
    # MPC_THR_HOVER 0.5 with THR_MDL_FAC 0 (thrust ~ signal^2): 4 T_max 0.25 = m g.
    assert v2.thrust_max[0] == pytest.approx(9.81 / (4 * 0.25)) and v2.gamma == pytest.approx(0.05)


def _study_with(tmp_path: Path, text: str) -> Path:
    (tmp_path / "t.params").write_text(text)
    study = {"vehicle": "px4-quadx", "controller": {"type": "px4", "params": "t.params", "rate_hz": 250}}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study))
    return path


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda t: t.replace("1\t1\tMC_ROLL_P\t6.5\t9\n", ""), "MC_ROLL_P"),
        (lambda t: t.replace("MPC_XY_P\t0.95", "MPC_XY_P\tfast"), "MPC_XY_P"),
        (lambda t: t.replace("CA_ROTOR_COUNT\t4", "CA_ROTOR_COUNT\t6"), "CA_ROTOR_COUNT"),
        (lambda t: t.replace("MPC_THR_HOVER\t0.5", "MPC_THR_HOVER\t1.5"), "MPC_THR_HOVER"),
        (lambda t: t.replace("CA_ROTOR0_PX\t0.2", "CA_ROTOR0_PX\t0.5"), "CA_ROTOR0_PX"),
        (lambda t: t.replace("CA_ROTOR0_KM\t0.05", "CA_ROTOR0_KM\t-0.05"), "CA_ROTOR0_KM"),
        (lambda t: t + "1 1 MC_ROLL_P\n", "MC_ROLL_P"),
    ],
)
def test_bad_parameter_files_exit_2_naming_the_parameter(tmp_path: Path, edit, named: str) -> None:
    path = _study_with(tmp_path, edit(DEFAULT_PARAMS.read_text()))
    res = runner.invoke(app, ["report", str(path), "--format", "json"])
    assert res.exit_code == 2, res.output
    assert res.output.count("\n") == 1 and named in res.output, res.output


def test_unknown_parameters_are_summarised_once_and_the_used_ones_listed_with_their_sources(tmp_path: Path) -> None:
    path = _study_with(tmp_path, DEFAULT_PARAMS.read_text() + "1\t1\tBAT1_N_CELLS\t4\t6\n1\t1\tCOM_RC_IN_MODE\t1\t6\n")
    res = runner.invoke(app, ["report", str(path), "--format", "json"])
    assert res.exit_code in (0, 1), res.output
    ctrl = json.loads(res.stdout)["controller"]
    assert ctrl["params_unmodelled"] == {"count": 2, "families": {"BAT1": 1, "COM": 1}}
    given = parse_params(DEFAULT_PARAMS.read_text()).values
    assert set(DEFAULTS) <= set(ctrl["params"])
    assert all(ctrl["params"][k] == v for k, v in given.items())
    assert all(ctrl["param_sources"][k] == "file" for k in given)
    assert {k for k, s in ctrl["param_sources"].items() if s == "PX4 default"} == set(ctrl["params"]) - set(given)
    text = runner.invoke(app, ["report", str(path)])
    flat = " ".join(text.stdout.split())  # rich wraps the line to the terminal
    assert flat.count("not modelled by quadctl") == 1
    assert "ignored: BAT1_N_CELLS, COM_RC_IN_MODE" in flat
    assert "BAT1_N_CELLS" not in text.stderr


def test_multi_rate_outer_loops_hold_between_their_samples() -> None:
    st = quadctl.load_study(DEFAULT_STUDY)
    law = st.setup.design.with_reference(np.array([1.0, 0.0, 1.0]), 0.0)
    assert isinstance(law, PX4Cascade)
    x = st.setup.equilibrium.x.copy()
    held_thrust, held_rate = [], []
    for _ in range(8):
        law.compute(0.0, x)
        state = law.controller_state()
        held_thrust.append(state["hold_thr"])
        held_rate.append(state["hold_rsp"])
        x[6] += 0.01  # the velocity moves every sample
        x[3] += 0.001
    # Position loop at 100 Hz (every 4th of the 400 Hz samples), attitude at 200 Hz (every 2nd).
    assert np.array_equal(held_thrust[1], held_thrust[0]) and not np.array_equal(held_thrust[4], held_thrust[3])
    assert np.array_equal(held_rate[1], held_rate[0]) and not np.array_equal(held_rate[2], held_rate[1])


@pytest.mark.slow
def test_readme_commands_from_quadctl_to_your_vehicle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import re
    import shlex

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## From quadctl to your vehicle", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```bash\n(.*?)```", section, re.S)[0]
    commands = [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]
    assert len(commands) == 4
    monkeypatch.chdir(tmp_path)
    for cmd in commands:
        args = shlex.split(cmd.replace("configs/", f"{ROOT}/configs/").replace("tests/data/", f"{ROOT}/tests/data/"))
        assert args[0] == "quadctl"
        res = runner.invoke(app, args[1:])
        assert res.exit_code == 0, (cmd, res.output)
    assert quadctl.load_study(tmp_path / "my_px4.yaml").report().verdict == "stable"  # the SITL log's tune
    assert quadctl.load_study(tmp_path / "stock_px4.yaml").report().verdict == "stable"
    assert "MC_ROLLRATE_P" in (tmp_path / "tune.params").read_text()
    assert "static const float QUADCTL_K" in (tmp_path / "gains.h").read_text()


def test_inline_parameters_and_sih_check_against_the_vehicle() -> None:
    params = {**_params(), "SIH_MASS": 1.5}
    st = quadctl.load_study({"vehicle": "px4-quadx", "controller": {"type": "px4", "params": params, "rate_hz": 400}})
    note = st.setup.design.note or ""
    assert "SIH_MASS 1.5 vs 1 kg" in note and "every loop at 400 Hz" in note


def test_a_px4_tune_sweeps_like_any_study() -> None:
    vary = "sweep={samples: 3, seed: 1, vary: {simulation.mismatch.mass_scale: {uniform: {low: 0.9, high: 1.1}}}}"
    res = quadctl.sweep(quadctl.load_study(DEFAULT_STUDY, overrides=[vary]))
    # Each sample fails as the study does, on its yaw axis's 18 deg (the sweep judges the axes too) ...
    assert res.n_samples == 3 and res.success_rate == 0.0
    assert all(s.reason == "min_phase_margin_deg" and s.status == "ok" for s in res.samples)
    # ... and passes where the requirement is what that axis meets.
    met = quadctl.sweep(quadctl.load_study(DEFAULT_STUDY, overrides=[vary, "requirements.min_phase_margin_deg=15"]))
    assert met.n_samples == 3 and met.success_rate == 1.0


def test_each_cascade_loop_has_a_bode_plot(default_report) -> None:
    import itertools

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from quadctl.plots import bode_figures

    figs = list(itertools.islice(bode_figures(default_report), 5))
    names = [n for n, _ in figs]
    assert names == ["bode_F1", "bode_F2", "bode_F3", "bode_F4", "bode_rate_roll"]
    title = figs[-1][1].axes[0].get_title()
    assert title.startswith("Rate loop, roll") and "PM 56.4 deg" in title
    for _, f in figs:
        plt.close(f)


ULOG = ROOT / "tests" / "data" / "px4-logs" / "sample_px4_events.ulg"


@pytest.mark.parametrize(
    ("source", "phases"),
    [
        ("default", 4),  # 400/200/100 Hz: the outer loops' samples fall on every 2nd and 4th rate-loop sample
        ("ulog", 16),  # 800/250/100 Hz, PX4's stock rates in the SITL log: attitude every 3 or 4 samples
    ],
)
def test_multi_rate_linear_loop_predicts_the_multi_rate_flight(source: str, phases: int) -> None:
    """The exact periodic linear loop against the nonlinear multi-rate flight from a 1 mm offset."""
    from quadctl.analysis.cascade import _ALL, _assemble, _plant
    from quadctl.sim import simulate

    if source == "default":
        st = quadctl.load_study(DEFAULT_STUDY, overrides=["simulation.output_rate_hz=400"])
    else:
        st = quadctl.load_study(
            {
                "vehicle": "iris",
                "controller": {"type": "px4", "params": str(ULOG)},
                "simulation": {"output_rate_hz": 800},
            }
        )
    s = st.setup
    law = s.design.controller
    assert isinstance(law, PX4Cascade) and law.phases == phases
    rep = st.report()
    assert rep.multirate is not None and rep.multirate.verdict == "stable" and rep.multirate.samples == phases
    dt = 1.0 / law.rate_hz
    keep = law.live_states("all", None, "period")
    Ap, Bp = _plant(s.thrust_model, _ALL, s.vehicle.motor_time_constant, dt)
    A = [_assemble(law.linear_maps("all", None, k), keep, np.asarray(_ALL), Ap, Bp, 0, False)[0] for k in range(phases)]
    dx = np.zeros(12)
    dx[0] = 1e-3
    x0 = s.equilibrium.x + dx
    n = round(law.rate_hz)  # 1 s of rate-loop samples
    res = simulate(s.flown_plant, s.design.with_reference(np.array(s.equilibrium.position), 0.0), x0, n * dt, s.options)
    single = _assemble(law.linear_maps(), law.live_states(), np.asarray(_ALL), Ap, Bp, 0, False)[0]
    X = np.zeros(A[0].shape[0])
    X[:12] = dx
    Y = np.zeros(single.shape[0])
    Y[:12] = dx
    pred, pred_single = [], []
    for k in range(n + 1):
        pred.append(X[:12].copy())
        pred_single.append(Y[:12].copy())
        X = A[k % phases] @ X
        Y = single @ Y
    flown = res.x[: n + 1] - s.equilibrium.x
    assert np.allclose(res.t[: n + 1], np.arange(n + 1) * dt)
    cols = [0, 4, 6]  # x, theta, vx
    scale = np.max(np.abs(np.array(pred)[:, cols]), axis=0)
    err = np.max(np.abs(flown[:, cols] - np.array(pred)[:, cols]), axis=0) / scale
    err_single = np.max(np.abs(flown[:, cols] - np.array(pred_single)[:, cols]), axis=0) / scale
    # A 1 mm offset keeps the nonlinear terms at ~1e-6 of the motion: measured 2e-9 .. 1e-8 for the
    # periodic model, against 2e-3 .. 1.5e-2 for the single-rate model the report's modes and margins use.
    assert np.all(err < 1e-6), err
    assert np.all(err_single > 100 * err), (err_single, err)
    # The decay over the last periods is the monodromy matrix's spectral radius (the report's figure).
    M = np.linalg.multi_dot(A[::-1])
    assert math.isclose(float(np.abs(np.linalg.eigvals(M)).max()), rep.multirate.spectral_radius, rel_tol=1e-9)


def test_the_multi_rate_check_fails_a_loop_the_single_rate_model_passes(tmp_path: Path) -> None:
    # A stiff vertical velocity loop (MPC_Z_VEL_P_ACC 12 m/s^2 per m/s) run, as PX4 would, at the estimator's
    # 8 Hz (EKF2_PREDICT_US 125 ms) on a vehicle with 50 ms motor lag: unstable. The single-rate model
    # (every loop at 400 Hz) calls it stable; the exact periodic loop does not, and the verdict follows it.
    from quadctl.analysis.modes import verdict

    params = {**_params(), "EKF2_PREDICT_US": 125000, "MPC_Z_VEL_P_ACC": 12.0}
    rep = quadctl.load_study({"vehicle": "px4-quadx", "controller": {"type": "px4", "params": params}}).report()
    single, _ = verdict(rep.eigenvalues, rep.loop.dt)
    assert single == "stable"
    assert rep.multirate is not None and rep.multirate.verdict == "unstable" and rep.multirate.samples == 50
    assert rep.verdict == "unstable" and rep.exit_code == 1
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"vehicle": "px4-quadx", "controller": {"type": "px4", "params": params}}))
    res = runner.invoke(app, ["report", str(path)])
    assert res.exit_code == 1 and "FAIL: unstable with the outer loops at their own rates" in res.output


@pytest.mark.slow
def test_tune_px4_gains_inline_and_export_the_result(tmp_path: Path) -> None:
    # PX4's stock x/y gains settle a 1 m x step in 4.6 s on this vehicle; ask for 3 s and let tune find the
    # velocity gain (measured: MPC_XY_VEL_P_ACC 1.8 -> 2.9, settling 2.1 s), then leave as a parameter file.
    study = {
        "name": "px4-inline",
        "vehicle": "px4-quadx",
        "controller": {"type": "px4", "params": _params()},
        "simulation": {"physics_rate_hz": 2000, "duration": 6.0},
        "steps": [{"axis": "x", "size": 1.0}],
        "requirements": {"max_settling_time_s": 3.0},
    }
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    assert quadctl.load_study(path).report().exit_code == 1
    tuned = tmp_path / "tuned.yaml"
    args = ["tune", str(path), "--tune", "controller.params.MPC_XY_VEL_P_ACC:1.2:5", "--budget", "10"]
    args += ["--out", str(tuned)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    after = quadctl.load_study(tuned)
    assert after.report().passed
    out = tmp_path / "tuned.params"
    res = runner.invoke(app, ["export", str(tuned), "--to", "px4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    written = parse_params(out.read_text()).values
    assert written["MPC_XY_VEL_P_ACC"] == pytest.approx(after.spec.controller.params["MPC_XY_VEL_P_ACC"], rel=1e-8)


def test_px4_import_of_a_bad_file_exits_2_naming_the_parameter(tmp_path: Path) -> None:
    bad = tmp_path / "bad.params"
    bad.write_text(DEFAULT_PARAMS.read_text().replace("1\t1\tMPC_Z_P\t1\t9\n", ""))
    res = runner.invoke(app, ["px4", "import", str(bad), "--vehicle", "px4-quadx"])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "MPC_Z_P" in res.output, res.output
    res = runner.invoke(app, ["px4", "import", str(DEFAULT_PARAMS), "--vehicle", "crazyflie", "--rate-hz", "-5"])
    assert res.exit_code == 2 and "--rate-hz" in res.output


_SIH = {"SIH_MASS": 1.0, "SIH_IXX": 0.025, "SIH_IYY": 0.025, "SIH_IZZ": 0.03, "SIH_L_ROLL": 0.2, "SIH_L_PITCH": 0.2}


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"MPC_THR_HOVER": 0}, "MPC_THR_HOVER: must be a normalised hover thrust in (0, 1)"),
        ({"MPC_THR_HOVER": 1e300}, "MPC_THR_HOVER: must be a normalised hover thrust in (0, 1)"),
        ({"MPC_THR_HOVER": 1e-300}, "MPC_THR_HOVER: must be a normalised hover thrust in (0, 1)"),
        ({"CA_ROTOR_COUNT": 0}, "CA_ROTOR_COUNT: must be a whole number of rotors in [1, 12]"),
        ({"SIH_T_MAX": 0}, "SIH_T_MAX: must be > 0"),
        ({"CA_ROTOR_COUNT": 2e9}, "CA_ROTOR_COUNT: must be a whole number of rotors in [1, 12]"),
        ({"SIH_MASS": -1}, "SIH_MASS: must be > 0"),
        # Before: accepted, and the report crashed (LinAlgError, exit 3) on the overflowing loop.
        ({"SIH_T_MAX": 1e300}, "SIH_T_MAX: gives a vehicle that is not one: vehicle.k_thrust: must be <= 1.0"),
        ({"SIH_IXX": 1e-300}, "SIH_IXX, SIH_IYY, SIH_IZZ: gives a vehicle that is not one"),
        ({"SIH_MASS": 1e300}, "SIH_MASS: gives a vehicle that is not one: vehicle.mass: must be <= 10000.0"),
        # Before: blamed vehicle.k_thrust, a field the user never wrote.
        ({"MPC_THR_HOVER": 1e-9}, "MPC_THR_HOVER: gives a vehicle that is not one"),
    ],
    ids=[
        "thr-hover-0",
        "thr-hover-1e300",
        "thr-hover-1e-300",
        "rotor-count-0",
        "sih-t-max-0",
        "rotor-count-2e9",
        "negative-mass",
        "sih-t-max-1e300",
        "sih-ixx-1e-300",
        "sih-mass-1e300",
        "thr-hover-1e-9",
    ],
)
def test_an_sih_tune_that_describes_no_vehicle_is_refused_by_name(
    tmp_path: Path, changes: dict[str, float], named: str
) -> None:
    """Issue 30, item 5: these were ZeroDivisionError (exit 3), and a count of 2e9 ran on past 1 GB."""
    lines = [ln for ln in (ROOT / "configs" / "px4" / "px4_default.params").read_text().splitlines()]
    values = {**_SIH, **changes}
    kept = [ln for ln in lines if ln.startswith("#") or ln.split("\t")[2] not in values]
    params = tmp_path / "sih.params"
    params.write_text("\n".join([*kept, *(f"1\t1\t{k}\t{v:g}\t9" for k, v in values.items())]) + "\n")
    res = CliRunner().invoke(app, ["px4", "import", str(params)])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert named in err and "\n" not in err and "Traceback" not in err


def test_a_boolean_in_inline_px4_parameters_is_not_a_gain(tmp_path: Path) -> None:
    """Issue 30, item 5: ``MC_ROLLRATE_P: true`` was read as 1.0 (and analysed, exit 1)."""
    lines = [ln.split("\t") for ln in (ROOT / "configs" / "px4" / "px4_default.params").read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]  # fmt: skip
    params: dict[str, object] = {ln[2]: float(ln[3]) for ln in lines}
    params["MC_ROLLRATE_P"] = True
    study = tmp_path / "bool.yaml"
    study.write_text(yaml.safe_dump({"vehicle": "px4-quadx", "controller": {"type": "px4", "params": params}}))
    res = CliRunner().invoke(app, ["report", str(study)])
    assert res.exit_code == 2, res.output
    assert "controller.params: MC_ROLLRATE_P: must be a number, not a boolean" in res.stderr


def test_a_vehicle_set_under_a_px4_tune_is_said_in_the_report_header() -> None:
    """Issue 30, item 5: ``--set vehicle=...`` on a ``type: px4`` study silently changed the physical gains."""
    study = str(ROOT / "configs" / "px4" / "px4_default.yaml")
    res = CliRunner().invoke(app, ["report", study, "--set", "vehicle=iris"], env={"COLUMNS": "400"})
    text = " ".join(res.stdout.split())
    assert "--set vehicle changes the vehicle under PX4 gains that are normalised by its thrust and torque" in text
    assert "'iris'" in text
    plain = CliRunner().invoke(app, ["report", study], env={"COLUMNS": "400"})
    assert "changes the vehicle under PX4 gains" not in plain.stdout
