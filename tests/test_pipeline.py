"""The study pipeline: one validation pass, one design, typed records, compiled == Python, lean imports."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import quadctl
from quadctl import validation
from quadctl.analysis.refine import bracketed_max, bracketed_root
from quadctl.controllers import build_controller
from quadctl.controllers.mpc import reference_solution
from quadctl.sim import SimOptions, initial_state, simulate
from quadctl.study import load_study, resolve
from quadctl.vehicle import VehicleSpec

ROOT = Path(__file__).resolve().parents[1]
Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]


def test_a_study_and_its_vehicle_file_are_validated_once(monkeypatch: pytest.MonkeyPatch) -> None:
    reads: list[Path] = []
    validations: list[str] = []
    real_load, real_validate = validation.load_yaml, validation.validate

    def counting_load(path: str | Path) -> object:
        reads.append(Path(path))
        return real_load(path)

    def counting_validate(model: type, data: object, **kw: object) -> object:
        validations.append(model.__name__)
        return real_validate(model, data, **kw)

    for mod in ("quadctl.validation", "quadctl.vehicle", "quadctl.study"):
        monkeypatch.setattr(f"{mod}.load_yaml", counting_load, raising=False)
        monkeypatch.setattr(f"{mod}.validate", counting_validate, raising=False)
    study = load_study(ROOT / "configs" / "hexa_lqr.yaml")
    study.report()
    study.simulate()
    vehicle_file = (ROOT / "configs" / "vehicles" / "hexa.yaml").resolve()
    assert [p.resolve() for p in reads].count(vehicle_file) == 1
    assert validations.count("StudySpec") == 1
    assert validations.count("VehicleSpec") == 1
    assert len(reads) == 2  # the study and its vehicle, nothing else


def test_a_report_designs_the_controller_once(monkeypatch: pytest.MonkeyPatch) -> None:
    import quadctl.study as study_mod

    calls = []
    real = study_mod.build_controller

    def counting(*args: object, **kw: object) -> object:
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(study_mod, "build_controller", counting)
    rep = load_study().report()  # three steps, each flown with its own set-point
    assert len(rep.steps) == 3 and len(calls) == 1


def test_setup_is_typed_and_frozen() -> None:
    setup = load_study(ROOT / "configs" / "crazyflie_lqr_robust.yaml").setup
    assert isinstance(setup, quadctl.Setup)
    assert isinstance(setup.options, SimOptions) and isinstance(setup.options.bounds, quadctl.Bounds)
    scale = study_scale = load_study(ROOT / "configs" / "crazyflie_lqr_robust.yaml").spec.simulation.mismatch
    assert scale is not None and study_scale.mass_scale != 1.0
    assert setup.flown_plant.vehicle.mass == pytest.approx(scale.mass_scale * setup.vehicle.mass)
    with pytest.raises(AttributeError):
        setup.name = "other"  # type: ignore[misc]
    with pytest.raises(ValueError):  # pydantic's frozen records
        setup.options.bounds.position = 1.0  # type: ignore[misc]
    # The analysis takes the record alone: resolve a spec by hand and analyse it.
    rep = quadctl.analyze(resolve(load_study().spec))
    assert rep.passed
    step = rep.steps[0]
    assert isinstance(step.nonlinear, quadctl.analysis.verification.StepFigures)
    assert isinstance(step.nonlinear.metrics, quadctl.metrics.StepMetrics)


def test_schema_sections_are_the_simulators_records() -> None:
    study = load_study(ROOT / "configs" / "crazyflie_lqr_robust.yaml")
    sim = study.spec.simulation
    assert type(sim.mismatch) is quadctl.Mismatch
    assert type(sim.bounds) is quadctl.Bounds
    assert all(type(d) is quadctl.Disturbance for d in sim.disturbances)
    # The same record built directly validates the same way, naming its field.
    with pytest.raises(quadctl.ConfigError) as info:
        quadctl.Mismatch(inertia_scale=-1)
    assert info.value.path == "simulation.mismatch.inertia_scale"
    with pytest.raises(quadctl.ConfigError) as info:
        quadctl.Bounds(position=math.nan)
    assert info.value.path == "simulation.bounds.position"


@pytest.mark.parametrize(
    "spec",
    [
        {"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 500},
        {"type": "lqr", "Q": Q12, "R": R4},
        {"type": "lqi", "Q": Q12, "R": R4, "Qi": [5, 5, 20, 1], "rate_hz": 250},
        {"type": "lqi", "Q": Q12, "R": R4, "Qi": [5, 5, 20, 1]},
        {
            "type": "pd_cascade",
            "position": {"wn": [2, 2, 3], "zeta": [1, 1, 1]},
            "attitude": {"wn": [15, 15, 8], "zeta": [0.8, 0.8, 0.8]},
        },
        {
            "type": "pd_cascade",
            "rate_hz": 250,
            "position": {"wn": [2, 2, 3], "zeta": [1, 1, 1], "ki": [0.5, 0.5, 1.0]},
            "attitude": {"mode": "split", "kp": [6, 6, 3], "rate_p": [20, 20, 10], "rate_i": [5, 5, 1]},
            "max_tilt_deg": 20,
            "max_acceleration": 3.0,
            "tilt_compensation": True,
            "gyroscopic_compensation": True,
        },
        {
            "type": "pd_cascade",
            "rate_hz": 500,
            "gyro_cutoff_hz": 80,
            "position_hz": 100,
            "position": {"wn": [2, 2, 3], "zeta": [1, 1, 1], "ki": [0.5, 0.5, 1.0]},
            "attitude": {
                "mode": "split",
                "kp": [6, 6, 3],
                "rate_p": [30, 30, 15],
                "rate_i": [5, 5, 1],
                "rate_d": [0.8, 0.8, 0.2],
            },
            "max_tilt_deg": 20,
            "tilt_compensation": True,
        },
    ],
    ids=[
        "lqr-500Hz",
        "lqr-cont",
        "lqi-250Hz",
        "lqi-cont",
        "pd",
        "pd-split-limits",
        "pd-rate-d-gyro-filter-100Hz-position",
    ],
)
def test_compiled_and_python_controller_paths_fly_the_same_trajectory(spec: dict) -> None:
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    eq = cf.hover((0, 0, 1))
    ctrl = build_controller(spec, cf, eq)
    assert ctrl.compiled_law() is not None
    # A large kick that saturates the rotors (anti-windup and clipping in play), noise, a delay.
    x0 = initial_state(eq, position=(-1.0, 0.5, -0.8), attitude=(0.3, 0.0, 0.0), rates=(8.0, 0, 0))
    opts = SimOptions(
        noise_std=tuple([1e-3] * 6 + [1e-2] * 6),
        seed=11,
        delay_steps=2 if spec.get("rate_hz") else 0,
        disturbances=(quadctl.Disturbance("pulse", "force", (0.05, 0, 0), start=0.5, end=1.5),),
    )
    fast = simulate(cf, ctrl, x0, 4.0, opts)
    slow = simulate(cf, ctrl, x0, 4.0, opts, compiled=False)
    assert fast.status == slow.status == "ok"
    assert fast.saturation_fraction > 0
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.thrust, slow.thrust, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.thrust_cmd, slow.thrust_cmd, rtol=0, atol=1e-12)
    assert fast.controller_info == slow.controller_info


def test_import_and_report_leave_control_and_matplotlib_out() -> None:
    code = (
        "import sys, quadctl\n"
        "mods = [m for m in ('control', 'matplotlib') if m in sys.modules]\n"
        "rep = quadctl.load_study().report()\n"
        "mods += [m for m in ('control', 'matplotlib', 'scipy.optimize') if m in sys.modules]\n"
        "print(mods, rep.passed)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[] True", out.stdout + out.stderr


def test_scipy_riccati_gains_equal_python_control() -> None:
    control = pytest.importorskip("control")
    from quadctl.controllers.lqr import design_lqr

    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    lin = quadctl.linearize(cf, cf.hover((0, 0, 1), yaw=0.4), inputs="wrench")
    Q, R = np.diag(Q12), np.diag(R4)
    N = np.zeros((12, 4))
    N[2, 0] = 0.1  # a cross weight exercises the ``s`` term of both solvers
    K, _, _ = control.lqr(lin.A, lin.B, Q, R, N)
    np.testing.assert_allclose(design_lqr(lin.A, lin.B, Q, R, N), K, rtol=1e-9, atol=1e-12)
    d = lin.discretize(200.0)
    Kd, _, _ = control.dlqr(d.A, d.B, Q, R, N)
    np.testing.assert_allclose(design_lqr(d.A, d.B, Q, R, N, d.dt), Kd, rtol=1e-9, atol=1e-12)


def test_refiners_match_scipy() -> None:
    from scipy.optimize import brentq, minimize_scalar

    for f, a, b in ((lambda x: math.cos(x) - x, 0.0, 1.0), (lambda x: x**3 - 2 * x - 5, 2.0, 3.0)):
        # Both stop at a bracket of 1e-14 + 1e-13 |x|.
        assert bracketed_root(f, a, b) == pytest.approx(brentq(f, a, b, xtol=1e-14, rtol=1e-13), abs=5e-13)
    with pytest.raises(ValueError):
        bracketed_root(lambda x: x * x + 1, -1.0, 1.0)
    g = lambda x: -((x - 0.3) ** 2) + math.sin(3 * x) * 0.01  # noqa: E731
    x, fx = bracketed_max(g, 0.0, 1.0, xtol=1e-12)
    ref = minimize_scalar(lambda x: -g(x), bounds=(0, 1), method="bounded", options={"xatol": 1e-12})
    assert x == pytest.approx(ref.x, abs=1e-7) and fx == pytest.approx(-ref.fun, abs=1e-14)


def test_mpc_first_move_is_accurate_at_the_shipped_tolerance() -> None:
    """crazyflie_mpc.yaml (eps 1e-4): every wrench channel of the first move within 0.5 % of the exact QP
    solution, from offsets of 1e-3 to 1 (m, rad). Reference: the input-space QP solved from scratch by OSQP
    to 1e-12 (independent of the closed-loop form and the polish the MPC solves with)."""
    spec = yaml.safe_load((ROOT / "configs" / "crazyflie_mpc.yaml").read_text())["controller"]
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    eq = cf.hover((0, 0, 1))
    mpc = build_controller(spec, cf, eq)
    assert mpc.spec.eps_abs == 1e-4 and mpc.spec.design_model == "lag_augmented"
    v = cf.vehicle
    span = np.abs(v.mixer) @ (v.thrust_max - v.thrust_min)  # each wrench channel's authority
    qp = mpc.qp
    worst = 0.0
    for off in (1e-3, 1e-2, 0.1, 0.3, 1.0):
        for d in ((1, 0, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0), (0, 0, 0, 1, 0, 0), (1, -1, 1, 0.5, -0.5, 1)):
            x = eq.x.copy()
            x[:6] += off * np.asarray(d)
            mpc.reset()
            dx = mpc._prediction_state(mpc.error(x))  # the 12-state, the motor estimate, the commands in flight
            z, _ = mpc.solve(dx)
            assert z is not None
            exact = reference_solution(qp, dx)
            assert exact is not None
            err = np.abs(z[:4] - exact[:4]) / np.maximum(np.abs(exact[:4]), 1e-3 * span)
            worst = max(worst, float(err.max()))
    assert worst < 5e-3, worst
    # Near hover no constraint is active: the move is the dlqr move to round-off.
    x = initial_state(eq, position=(1e-3, 0, 0))
    mpc.reset()
    dx = mpc._prediction_state(mpc.error(x))
    z, _ = mpc.solve(dx)
    np.testing.assert_allclose(z[:4], -mpc.K_lqr @ dx, rtol=1e-9, atol=1e-15)


def test_string_modes_fail_loudly() -> None:
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    eq = cf.hover()
    with pytest.raises(quadctl.ConfigError, match="'thrusts' or 'wrench'"):
        eq.inputs("thrust")  # type: ignore[arg-type]
    with pytest.raises(quadctl.ConfigError):
        cf.jacobian(eq.x, eq.wrench, "wrenchh")  # type: ignore[arg-type]
    with pytest.raises(quadctl.ConfigError):
        quadctl.linearize(cf, eq, inputs="wrenchh")  # type: ignore[arg-type]
    with pytest.raises(quadctl.ConfigError):
        SimOptions(method="euler")  # type: ignore[arg-type]


def test_errors_carry_data() -> None:
    from quadctl.controllers.lqr import design_lqr
    from quadctl.rotations import euler_rate_matrix_inv

    with pytest.raises(quadctl.DesignError) as info:
        design_lqr(np.eye(2), np.array([[1.0], [0.0]]), np.eye(2), np.eye(1))
    assert info.value.stage == "riccati" and info.value.reason
    with pytest.raises(quadctl.SingularityError) as sing:
        euler_rate_matrix_inv(np.array([0.1, math.pi / 2]), np.array([0.0, 0.0]))
    assert sing.value.phi == pytest.approx(math.pi / 2)


def test_a_bug_inside_a_validator_is_not_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from quadctl.config import StudySpec

    def broken(cls: type, v: object) -> object:
        raise TypeError("bug in a validator")

    monkeypatch.setattr(VehicleSpec, "model_validate", classmethod(lambda cls, data: broken(cls, data)))
    with pytest.raises(TypeError, match="bug in a validator"):
        validation.validate(VehicleSpec, {"name": "x"})
    # A real user error still is one, with its path.
    with pytest.raises(quadctl.ConfigError) as info:
        validation.validate(
            StudySpec, {"vehicle": "crazyflie_rotorpy", "controller": {"type": "lqr", "Q": Q12, "R": "x"}}
        )
    assert info.value.path.startswith("controller.R")


def test_json_contract_is_unchanged_by_the_pipeline() -> None:
    from quadctl.report import to_json

    d = json.loads(to_json(load_study().report()))
    assert set(d["steps"][0]) == {"axis", "size", "flown_size", "status", "message", "nonlinear", "linear"}
    assert set(d["steps"][0]["nonlinear"]) == {
        "rise_time",
        "settling_time",
        "overshoot",
        "peak",
        "peak_time",
        "steady_state_error",
        "final_value",
        "peak_tilt_deg",
        "peak_thrust",
        "saturation",
    }
    assert set(d["controller"]) >= {"type", "input", "rate_hz", "gain"}
