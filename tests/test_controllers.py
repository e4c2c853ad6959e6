"""Controllers: LQR/LQI against Riccati and closed forms, PD cascade poles, MPC against dlqr and a QP."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import minimize

import quadctl
from quadctl import ConfigError, DesignError
from quadctl.controllers import build_controller
from quadctl.controllers.info import IntegratorInfo
from quadctl.controllers.mpc import reference_solution
from quadctl.sim import Mismatch, initial_state, simulate

Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]


@pytest.fixture(scope="module")
def cf() -> quadctl.Quadrotor:
    return quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))


def test_lqr_gain_equals_scipy_riccati(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1), 0.4)
    lin = quadctl.linearize(cf, eq, inputs="wrench")
    Q, R = np.diag(Q12), np.diag(R4)
    c = build_controller({"type": "lqr", "Q": Q12, "R": R4}, cf, eq)
    P = scipy.linalg.solve_continuous_are(lin.A, lin.B, Q, R)
    np.testing.assert_allclose(c.linear_gain(), np.linalg.solve(R, lin.B.T @ P), rtol=1e-8, atol=1e-10)
    d = build_controller({"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 200}, cf, eq)
    dl = lin.discretize(200)
    Pd = scipy.linalg.solve_discrete_are(dl.A, dl.B, Q, R)
    Kd = np.linalg.solve(R + dl.B.T @ Pd @ dl.B, dl.B.T @ Pd @ dl.A)
    np.testing.assert_allclose(d.linear_gain(), Kd, rtol=1e-8, atol=1e-10)


def test_double_integrator_closed_form(cf: quadctl.Quadrotor) -> None:
    """The z chain is z'' = b du1 with b = 1/m. For x = [z, vz], Q = diag(q1, q2), R = r the CARE gives
    K = [sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r) / b)] (scale u by b: the unit double integrator's
    K = [sqrt(q1/r'), sqrt(q2/r' + 2 sqrt(q1/r'))] with r' = r/b^2; Anderson & Moore, Optimal Control, ex. 3.3)."""
    q1, q2, r = 7.0, 0.3, 2.5
    Q = [1.0] * 12
    Q[2], Q[8] = q1, q2
    c = build_controller({"type": "lqr", "Q": Q, "R": [r, 1.0, 1.0, 1.0]}, cf)
    K = c.linear_gain()
    b = 1.0 / cf.vehicle.mass
    assert K[0, 2] == pytest.approx(math.sqrt(q1 / r), rel=1e-9)
    assert K[0, 8] == pytest.approx(math.sqrt(q2 / r + 2 * math.sqrt(q1 / r) / b), rel=1e-9)
    np.testing.assert_allclose(np.delete(K[0], [2, 8]), 0.0, atol=1e-9)


def test_weight_forms_agree(cf: quadctl.Quadrotor) -> None:
    groups = {"position": [10, 10, 10], "attitude": [1, 1, 1], "velocity": [1, 1, 1], "body_rates": [0.1, 0.1, 0.1]}
    a = build_controller({"type": "lqr", "Q": Q12, "R": R4}, cf).linear_gain()
    b = build_controller({"type": "lqr", "Q": groups, "R": R4}, cf).linear_gain()
    full = build_controller({"type": "lqr", "Q": np.diag(Q12).tolist(), "R": np.diag(R4).tolist()}, cf).linear_gain()
    np.testing.assert_allclose(a, b, rtol=1e-12)
    np.testing.assert_allclose(a, full, rtol=1e-12)
    bry = {
        "max_state": {
            "position": [1 / math.sqrt(10)] * 3,
            "attitude": [1.0] * 3,
            "velocity": [1.0] * 3,
            "body_rates_deg": [math.degrees(1 / math.sqrt(0.1))] * 3,
        },
        "max_input": [1 / math.sqrt(r) for r in R4],
    }
    c = build_controller({"type": "lqr", "bryson": bry}, cf).linear_gain()
    np.testing.assert_allclose(a, c, rtol=1e-9, atol=1e-9 * np.abs(a).max())


def test_pd_cascade_poles_equal_characteristic_polynomial_roots(cf: quadctl.Quadrotor) -> None:
    """Closed-loop poles of the cascade's exact linearisation at hover, yaw 0.

    z:   z'' = du1/m = kp_z (-z) - kd_z vz            ->  s^2 + kd_z s + kp_z
    psi: psi'' = kp_psi (-psi) - kd_psi r             ->  s^2 + kd_psi s + kp_psi
    x-theta: x'' = g theta, theta_des = a_x / g with a_x = -kp_x x - kd_x vx, and
         theta'' = kp_th (theta_des - theta) - kd_th q. Differentiating x'' twice:
         x'''' = g theta'' = kp_th a_x - kp_th g theta - kd_th g theta'
               = -kp_th kp_x x - kp_th kd_x x' - kp_th x'' - kd_th x'''
         ->  s^4 + kd_th s^3 + kp_th s^2 + kp_th kd_x s + kp_th kp_x
    y-phi: y'' = -g phi, phi_des = -a_y / g: the same polynomial with the y and phi gains.
    """
    kp, kd = [2.0, 3.0, 8.0], [2.5, 3.5, 6.0]
    kpa, kda = [150.0, 180.0, 40.0], [20.0, 22.0, 10.0]
    c = build_controller(
        {"type": "pd_cascade", "position": {"kp": kp, "kd": kd}, "attitude": {"kp": kpa, "kd": kda}}, cf
    )
    lin = quadctl.linearize(cf, inputs="wrench")
    ev = np.linalg.eigvals(lin.A + lin.B @ c.linear_controller().Dc)
    expected = np.concatenate(
        [
            np.roots([1, kd[2], kp[2]]),
            np.roots([1, kda[2], kpa[2]]),
            np.roots([1, kda[1], kpa[1], kpa[1] * kd[0], kpa[1] * kp[0]]),
            np.roots([1, kda[0], kpa[0], kpa[0] * kd[1], kpa[0] * kp[1]]),
        ]
    )
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(expected), rtol=1e-9)
    assert c.bandwidth_ratio == pytest.approx(math.sqrt(150.0) / math.sqrt(3.0))


def test_pd_cascade_modal_gains(cf: quadctl.Quadrotor) -> None:
    c = build_controller(
        {
            "type": "pd_cascade",
            "position": {"wn": [1, 1, 2], "zeta": [1, 1, 0.7]},
            "attitude": {"wn": [12, 12, 6], "zeta": [0.7, 0.7, 1]},
        },
        cf,
    )
    np.testing.assert_allclose(c.kp_pos, [1, 1, 4])
    np.testing.assert_allclose(c.kd_pos, [2, 2, 2.8])
    np.testing.assert_allclose(c.kd_att, [16.8, 16.8, 12])


def test_pd_cascade_linearisation_matches_numeric(cf: quadctl.Quadrotor) -> None:
    """linear_controller() is the exact Jacobian of compute() at hover (static part), also at yaw != 0."""
    eq = cf.hover((0, 0, 1), 0.7)
    c = build_controller(
        {
            "type": "pd_cascade",
            "position": {"kp": [2, 3, 9], "kd": [2.5, 3.5, 6]},
            "attitude": {"kp": [150, 180, 40], "kd": [20, 22, 10]},
        },
        cf,
        eq,
    )
    h = 1e-6
    J = np.zeros((4, 12))
    for j in range(12):
        dx = np.zeros(12)
        dx[j] = h
        fp = cf.wrench(c.compute(0.0, eq.x + dx))
        fm = cf.wrench(c.compute(0.0, eq.x - dx))
        J[:, j] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(J, c.linear_controller().Dc, rtol=1e-6, atol=1e-9)


def _mpc(cf: quadctl.Quadrotor, **over: object) -> object:
    spec = {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": 100, "horizon": 20, **over}
    return build_controller(spec, cf, cf.hover((0, 0, 1)))


def test_mpc_unconstrained_equals_dlqr(cf: quadctl.Quadrotor) -> None:
    mpc = _mpc(cf, eps_abs=1e-10, eps_rel=1e-10, polishing=True)
    lqr = build_controller({"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 100}, cf, cf.hover((0, 0, 1)))
    np.testing.assert_allclose(mpc.linear_gain(), lqr.linear_gain(), rtol=1e-6, atol=1e-9)
    eq = cf.hover((0, 0, 1))
    x = initial_state(eq, position=(0.01, -0.02, 0.01), attitude=(0.01, 0.0, 0.02))
    f_mpc, f_lqr = mpc.compute(0.0, x), lqr.compute(0.0, x)
    # Near hover no constraint binds: the unconstrained optimum is checked feasible and taken, no QP solved.
    assert mpc.info().unconstrained == 1 and mpc.info().iterations == 0
    np.testing.assert_allclose(f_mpc - eq.thrusts, f_lqr - eq.thrusts, rtol=1e-9)
    # It is the QP's own solution: OSQP from scratch to 1e-12 gives the same first move.
    z = reference_solution(mpc.qp, mpc.error(x))
    assert z is not None
    np.testing.assert_allclose(mpc._plan[0], z[:4], rtol=1e-6, atol=1e-12)


def _rollout_cost_qp(Ad, Bd, Q, R, P, N, x0, Minv, lo, hi, tilt):
    """Independent QP: the *sparse* formulation (states and inputs as variables, dynamics as equalities),
    built here from the model alone and solved by scipy's trust-constr interior point at tight tolerance."""
    from scipy.optimize import LinearConstraint

    n, m = Bd.shape
    nx, nu = N * n, N * m
    # z = [x_1..x_N, u_0..u_{N-1}], scaled so that every variable is O(1) for the solver.
    sx = np.full(nx, 1.0)
    su = np.full(nu, 1e-3)
    su[0::m] = 0.1
    S = np.concatenate([sx, su])
    Hq = scipy.linalg.block_diag(*([Q] * (N - 1) + [P]), *([R] * N))
    Hs = S[:, None] * Hq * S[None, :]
    Aeq = np.zeros((nx, nx + nu))
    beq = np.zeros(nx)
    for k in range(N):
        Aeq[k * n : (k + 1) * n, k * n : (k + 1) * n] = -np.eye(n)
        if k > 0:
            Aeq[k * n : (k + 1) * n, (k - 1) * n : k * n] = Ad
        else:
            beq[:n] = -Ad @ x0
        Aeq[k * n : (k + 1) * n, nx + k * m : nx + (k + 1) * m] = Bd
    Ain, lin_lo, lin_hi = [], [], []
    for k in range(N):
        row = np.zeros((Minv.shape[0], nx + nu))
        row[:, nx + k * m : nx + (k + 1) * m] = Minv
        Ain.append(row)
        lin_lo.append(lo)
        lin_hi.append(hi)
        row = np.zeros((2, nx + nu))
        row[0, k * n + 3] = row[1, k * n + 4] = 1.0
        Ain.append(row)
        lin_lo.append(-np.full(2, tilt))
        lin_hi.append(np.full(2, tilt))
    Ain = np.vstack(Ain) * S[None, :]
    cons = [
        LinearConstraint(Aeq * S[None, :], beq, beq),
        LinearConstraint(Ain, np.concatenate(lin_lo), np.concatenate(lin_hi)),
    ]
    res = minimize(
        lambda z: z @ Hs @ z,
        np.zeros(nx + nu),
        jac=lambda z: 2 * Hs @ z,
        hess=lambda z: 2 * Hs,
        method="trust-constr",
        constraints=cons,
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 20000},
    )
    z = res.x * S
    return z[nx : nx + m], res


def test_mpc_with_active_constraints_matches_independent_qp(cf: quadctl.Quadrotor) -> None:
    N = 8
    mpc = _mpc(cf, horizon=N, max_tilt_deg=8.0, eps_abs=1e-8, eps_rel=1e-8, polishing=True)
    eq = cf.hover((0, 0, 1))
    x = initial_state(eq, position=(1.0, 0.0, 0.3))
    dx = mpc.error(x)
    z, _res = mpc.solve(dx)
    assert z is not None
    l, u = mpc.qp.bounds(dx)
    Az = mpc.qp.A @ z
    assert np.all(Az >= l - 1e-6) and np.all(Az <= u + 1e-6)
    active = np.isclose(Az, u, atol=1e-7) | np.isclose(Az, l, atol=1e-7)
    assert active.any()
    v = cf.vehicle
    du_ref, res = _rollout_cost_qp(
        mpc.model.A,
        mpc.model.B,
        mpc.Q,
        mpc.R,
        mpc.P,
        N,
        dx,
        v.mixer_inv,
        v.thrust_min - eq.thrusts,
        v.thrust_max - eq.thrusts,
        math.radians(8.0),
    )
    assert res.success, res.message
    np.testing.assert_allclose(z[:4], du_ref, rtol=1e-4, atol=1e-4 * np.abs(du_ref).max())


def test_mpc_respects_limits_where_saturated_lqr_does_not(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    x0 = initial_state(eq, position=(-1.0, 0.0, 0.0))
    tilt = 10.0
    mpc = _mpc(cf, max_tilt_deg=tilt)
    lqr = build_controller({"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 100}, cf, eq)
    rm = simulate(cf, mpc, x0, 5.0)
    rl = simulate(cf, lqr, x0, 5.0)
    assert rm.ok and rl.ok
    v = cf.vehicle
    assert np.all(rm.thrust_cmd <= v.thrust_max + 1e-12) and np.all(rm.thrust_cmd >= v.thrust_min - 1e-12)
    assert math.degrees(rm.max_tilt) <= tilt + 0.1
    assert math.degrees(rl.max_tilt) > tilt + 2.0
    assert abs(rm.x[-1, 0]) < 0.05
    assert rm.info and all(i.fallback == "none" for i in rm.info)


def test_mpc_infeasible_step_falls_back_and_reports(cf: quadctl.Quadrotor) -> None:
    mpc = _mpc(cf, max_tilt_deg=5.0)
    eq = cf.hover((0, 0, 1))
    x = initial_state(eq, attitude=(0.6, 0.0, 0.0), rates=(8.0, 0, 0))  # far outside the hard tilt bound
    f = mpc.compute(0.0, x)
    info = mpc.info()
    assert info.fallback == "lqr" and info.fallbacks == 1 and info.status != "solved"
    assert np.all(np.isfinite(f))
    soft = _mpc(cf, max_tilt_deg=5.0, soft={"weight": 1e3})
    soft.compute(0.0, x)
    assert soft.info().fallback == "none"


def test_mpc_fallback_uses_shifted_plan(cf: quadctl.Quadrotor) -> None:
    mpc = _mpc(cf, max_tilt_deg=10.0)
    eq = cf.hover((0, 0, 1))
    mpc.compute(0.0, initial_state(eq, position=(0.3, 0, 0)))
    plan = mpc._plan.copy()
    mpc.compute(0.01, initial_state(eq, attitude=(0.9, 0, 0), rates=(10, 0, 0)))
    assert mpc.info().fallback == "shifted_plan"
    assert mpc.fallbacks == 1 and plan.shape == (20, 4)


def test_lqi_removes_mass_mismatch_error(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    lqi = build_controller({"type": "lqi", "Q": Q12, "R": R4, "Qi": [5, 5, 20, 1], "rate_hz": 500}, cf, eq)
    lqr = build_controller({"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 500}, cf, eq)
    mm = Mismatch(mass_scale=1.2)
    ri = simulate(cf, lqi, eq, 15.0, mismatch=mm)
    rl = simulate(cf, lqr, eq, 15.0, mismatch=mm)
    assert ri.ok and rl.ok
    assert abs(ri.x[-1, 2] - 1.0) < 1e-3
    assert abs(rl.x[-1, 2] - 1.0) > 0.02  # proportional action alone leaves a droop


def test_lqi_continuous_and_anti_windup(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    lqi = build_controller({"type": "lqi", "Q": Q12, "R": R4, "Qi": [5, 5, 20, 1]}, cf, eq)
    assert lqi.linear_gain().shape == (4, 16) and lqi.rate_hz is None
    r = simulate(cf, lqi, eq, 10.0, mismatch=Mismatch(mass_scale=1.2))
    assert abs(r.x[-1, 2] - 1.0) < 1e-3
    # Anti-windup: from a 1 m, -0.5 m offset the rotors saturate; holding the integrators cuts the overshoot.
    x0 = initial_state(eq, position=(-1.0, 0, -0.5))
    overshoot = {}
    for aw in (True, False):
        c = build_controller(
            {"type": "lqi", "Q": Q12, "R": R4, "Qi": [5, 5, 20, 1], "rate_hz": 500, "anti_windup": aw}, cf, eq
        )
        run = simulate(cf, c, x0, 8.0)
        assert run.ok and run.saturation_fraction > 0
        assert isinstance(run.controller_info, IntegratorInfo)
        assert (run.controller_info.integrator_held > 0) == aw
        overshoot[aw] = run.step_metrics("x", 0.0).overshoot
    assert overshoot[True] < 0.8 * overshoot[False]


def test_set_point_change_at_run_time(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    for spec in (
        {"type": "lqr", "Q": Q12, "R": R4, "rate_hz": 500},
        {
            "type": "pd_cascade",
            "position": {"wn": [2, 2, 3], "zeta": [1, 1, 1]},
            "attitude": {"wn": [15, 15, 8], "zeta": [0.8, 0.8, 0.8]},
        },
    ):
        c = build_controller(spec, cf, eq)
        c.set_reference(position=(0.5, -0.5, 1.5), yaw=0.5)
        r = simulate(cf, c, eq, 10.0)
        np.testing.assert_allclose(r.x[-1, [0, 1, 2, 5]], [0.5, -0.5, 1.5, 0.5], atol=2e-3)


def _vehicle_specs(plant: quadctl.Quadrotor) -> list[dict]:
    v = plant.vehicle
    arm = v.arm_length
    f = v.hover_thrusts[0]
    bry = {
        "max_state": {
            "position": [0.3, 0.3, 0.3],
            "attitude_deg": [15, 15, 30],
            "velocity": [1, 1, 1],
            "body_rates": [3, 3, 3],
        },
        "max_input": [0.5 * v.weight, 0.5 * arm * f, 0.5 * arm * f, 0.5 * v.gamma * f],
    }
    return [
        {"type": "lqr", "bryson": bry},
        {"type": "lqr", "bryson": bry, "rate_hz": 250},
        {"type": "lqi", "bryson": {**bry, "max_integral": [0.5, 0.5, 0.5, 1.0]}, "rate_hz": 250},
        {
            "type": "pd_cascade",
            "position": {"wn": [1.5, 1.5, 2.5], "zeta": [0.9, 0.9, 0.9]},
            "attitude": {"wn": [8, 8, 4], "zeta": [0.8, 0.8, 0.8]},
        },
        {
            "type": "pd_cascade",
            "rate_hz": 250,
            "position": {"wn": [1.5, 1.5, 2.5], "zeta": [0.9, 0.9, 0.9]},
            "attitude": {"mode": "split", "kp": [4, 4, 2], "rate_p": [16, 16, 8]},
        },
        {"type": "mpc", "bryson": bry, "rate_hz": 50, "horizon": 15, "max_tilt_deg": 25},
        {"type": "lqr", "bryson": bry, "rate_hz": 250, "design_model": "lag_augmented"},
    ]


# Designs that leave the measured Crazyflie's 72 ms motor lag out of their model: they do not hover it
# (asserted: should one start to, the lesson of configs/README.md has changed and must be re-read).
IGNORES_LAG = {("crazyflie", 0), ("crazyflie", 1), ("crazyflie", 2), ("crazyflie", 5)}


@pytest.mark.parametrize("idx", range(7))
def test_every_controller_stabilises_every_preset(preset: str, idx: int) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    if idx == 6 and plant.vehicle.motor_time_constant == 0:
        pytest.skip("an ideal-motor vehicle has no lag to design for (the schema refuses it)")
    eq = plant.hover((0, 0, 2))
    c = build_controller(_vehicle_specs(plant)[idx], plant, eq)
    x0 = initial_state(eq, position=(0.5, -0.3, 0.2), attitude=(math.radians(10), math.radians(-10), 0.2))
    r = simulate(plant, c, x0, 12.0)
    hovers = r.ok and np.linalg.norm(r.x[-1, 0:3] - eq.x[0:3]) < 0.02 and abs(r.x[-1, 5]) < 0.02
    assert hovers == ((preset, idx) not in IGNORES_LAG), (preset, idx, r.message, r.x[-1, :3])


BAD_SPECS = [
    ({"type": "lqr", "Q": Q12[:11], "R": R4}, "controller.Q", "12 diagonal"),
    ({"type": "lqr", "Q": Q12, "R": [1, 1, 1]}, "controller.R", "4 diagonal"),
    ({"type": "lqr", "Q": Q12, "R": [1, 0, 1, 1]}, "controller.R[1]", "> 0"),
    ({"type": "lqr", "Q": [*Q12[:11], -1], "R": R4}, "controller.Q[11]", ">= 0"),
    ({"type": "lqr", "Q": {"position": [1, 1, -1]}, "R": R4}, "controller.Q.position[2]", ">= 0"),
    ({"type": "lqr", "Q": (np.eye(12) + np.triu(np.ones((12, 12)), 1)).tolist(), "R": R4}, "controller.Q", "symmetric"),
    (
        {"type": "lqr", "Q": Q12, "R": [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
        "controller.R",
        "positive definite",
    ),
    ({"type": "lqr", "Q": Q12}, "controller", "weights missing"),
    ({"type": "lqr", "Q": Q12, "R": R4, "rate_hz": -5}, "controller.rate_hz", "> 0"),
    ({"type": "lqr", "Q": Q12, "R": R4, "input": "torque"}, "controller.input", "wrench"),
    ({"type": "lqq", "Q": Q12, "R": R4}, "controller.type", "did you mean 'lqr'"),
    ({"type": "lqr", "Q": Q12, "R": R4, "gain": 1}, "controller.gain", "unknown key"),
    ({"type": "mpc", "Q": Q12, "R": R4, "rate_hz": 100, "horizon": 0}, "controller.horizon", ">= 1"),
    (
        {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": 100, "horizon": 10, "max_tilt_deg": 0},
        "controller.max_tilt_deg",
        "> 0",
    ),
    (
        {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": 100, "horizon": 10, "thrust_limits": [0.08, 0.1]},
        "controller.thrust_limits",
        "hover",
    ),
    (
        {
            "type": "pd_cascade",
            "position": {"kp": [1, 0, 1], "kd": [1, 1, 1]},
            "attitude": {"kp": [1, 1, 1], "kd": [1, 1, 1]},
        },
        "controller.position.kp[1]",
        "> 0",
    ),
    (
        {
            "type": "pd_cascade",
            "position": {"kp": [1, 1, 1], "kd": [1, 1, 1], "ki": [0, -1, 0]},
            "attitude": {"kp": [1, 1, 1], "kd": [1, 1, 1]},
        },
        "controller.position.ki[1]",
        ">= 0",
    ),
    (
        {"type": "pd_cascade", "position": {"kp": [1, 1, 1]}, "attitude": {"kp": [1, 1, 1], "kd": [1, 1, 1]}},
        "controller.position",
        "kp and kd",
    ),
    ({"type": "lqi", "Q": Q12, "R": R4}, "controller", "Qi"),
]


@pytest.mark.parametrize(("spec", "path", "words"), BAD_SPECS)
def test_bad_controller_settings(cf: quadctl.Quadrotor, spec: dict, path: str, words: str) -> None:
    with pytest.raises(ConfigError) as info:
        build_controller(spec, cf)
    assert info.value.path == path, str(info.value)
    assert words in str(info.value)


def test_design_error_when_a_mode_is_unweighted(cf: quadctl.Quadrotor) -> None:
    Q = list(Q12)
    Q[0] = 0.0  # x unweighted: a closed-loop mode would sit at s = 0
    with pytest.raises(DesignError, match="not asymptotically stable"):
        build_controller({"type": "lqr", "Q": Q, "R": R4}, cf)
    # A Riccati failure proper (R singular in an explicit matrix is caught earlier) chains its cause.
    A = np.array([[1.0, 0.0], [0.0, 1.0]])
    B = np.array([[1.0], [0.0]])
    from quadctl.controllers.lqr import design_lqr

    with pytest.raises(DesignError) as info:  # the second mode is unstable and uncontrollable
        design_lqr(A, B, np.eye(2), np.eye(1))
    assert info.value.__cause__ is not None


def test_compiled_yaw_wrap_is_the_float_modulo_bit_for_bit(rng: np.random.Generator) -> None:
    """The compiled laws wrap the yaw error without the float modulo where it is the identity; the
    result is ``(e + pi) % 2 pi - pi`` exactly, signed zeros and the edges of the range included."""
    from quadctl.controllers.compiled import _wrap

    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, 1e-300, -1e-300]
    edges += [math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, -4.0), math.nextafter(math.pi, 4.0)]
    for e in [*edges, *rng.uniform(-20.0, 20.0, 20000).tolist()]:
        want = (e + math.pi) % (2 * math.pi) - math.pi
        got = _wrap(e)
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), e
    assert math.isnan(_wrap(math.inf)) and math.isnan(_wrap(math.nan))
