"""Hover linearisation: hand-derived A and B, numeric Jacobians, decoupling, O(eps^2) agreement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import quadctl
from quadctl.linearize import numeric_jacobian


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("yaw", [0.0, 0.8, -2.0])
@pytest.mark.parametrize("inputs", ["thrusts", "wrench"])
def test_analytic_equals_numeric_at_hover(preset: str, yaw: float, inputs: str) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    eq = plant.hover((0.3, -1.0, 2.0), yaw)
    a = quadctl.linearize(plant, eq, inputs=inputs)
    n = quadctl.linearize(plant, eq, inputs=inputs, method="numeric")
    assert _rel(a.A, n.A) < 1e-7
    assert _rel(a.B, n.B) < 1e-7


def test_full_nonlinear_jacobian_away_from_hover(preset: str, rng: np.random.Generator) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    for _ in range(5):
        x = np.concatenate(
            [rng.normal(size=3), rng.uniform(-1.0, 1.0, 3), rng.normal(size=3), rng.normal(scale=3.0, size=3)]
        )
        F = plant.vehicle.thrust_max * rng.uniform(0.1, 0.9, 4)
        for inputs, u in (("thrusts", F), ("wrench", plant.wrench(F))):
            A, B = plant.jacobian(x, u, inputs)
            An, Bn = numeric_jacobian(lambda xx, uu, k=inputs: plant.f(xx, uu, k), x, u)
            assert _rel(A, An) < 1e-7
            assert _rel(B, Bn) < 1e-7


def test_full_inertia_jacobian(rng: np.random.Generator) -> None:
    from tests.conftest import asymmetric_vehicle

    I = [[2e-3, 2e-4, -1e-4], [2e-4, 3e-3, 5e-5], [-1e-4, 5e-5, 4.5e-3]]
    plant = quadctl.Quadrotor(quadctl.load_vehicle(asymmetric_vehicle(inertia=I)))
    x = np.concatenate([rng.normal(size=3), rng.uniform(-1, 1, 3), rng.normal(size=6)])
    F = rng.uniform(0.5, 2.0, 4)
    A, B = plant.jacobian(x, F)
    An, Bn = numeric_jacobian(plant.f, x, F)
    assert _rel(A, An) < 1e-7 and _rel(B, Bn) < 1e-7


def test_hand_derived_hover_matrices() -> None:
    # DESIGN.md / seeds: x_dd = g(theta c psi0 + phi s psi0), y_dd = g(theta s psi0 - phi c psi0),
    # z_dd = du1 / m, I w_dot = u2, Euler rates = body rates.
    plant = quadctl.Quadrotor(quadctl.load_vehicle("hummingbird"))
    v = plant.vehicle
    g, m = v.gravity, v.mass
    for psi0 in (0.0, 0.6):
        lin = quadctl.linearize(plant, plant.hover((0, 0, 1), psi0), inputs="wrench")
        A = np.zeros((12, 12))
        A[0:3, 6:9] = np.eye(3)
        A[3:6, 9:12] = np.eye(3)
        A[6, 3], A[6, 4] = g * np.sin(psi0), g * np.cos(psi0)
        A[7, 3], A[7, 4] = -g * np.cos(psi0), g * np.sin(psi0)
        B = np.zeros((12, 4))
        B[8, 0] = 1 / m
        B[9:12, 1:4] = np.linalg.inv(v.inertia)
        np.testing.assert_allclose(lin.A, A, atol=1e-12)
        np.testing.assert_allclose(lin.B, B, rtol=1e-12, atol=1e-12)


def test_hover_eigenvalues_zero_and_controllable(preset: str) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    for inputs in ("thrusts", "wrench"):
        lin = quadctl.linearize(plant, plant.hover(yaw=0.3), inputs=inputs)
        np.testing.assert_allclose(lin.eigenvalues(), 0.0, atol=1e-6)  # 12 integrators (nilpotent A)
        assert np.allclose(np.linalg.matrix_power(lin.A, 4), 0.0)
        assert lin.controllability_rank == 12
    planar = quadctl.PlanarQuadrotor(quadctl.load_vehicle(preset))
    lin2 = quadctl.linearize(planar)
    assert lin2.controllability_rank == 6
    np.testing.assert_allclose(lin2.eigenvalues(), 0.0, atol=1e-6)


def test_planar_linearisation_is_the_3d_restriction() -> None:
    v = quadctl.load_vehicle("crazyflie")
    l3 = quadctl.linearize(quadctl.Quadrotor(v), inputs="wrench")
    l2 = quadctl.linearize(quadctl.PlanarQuadrotor(v))
    idx = [1, 2, 3, 7, 8, 9]
    np.testing.assert_allclose(l2.A, l3.A[np.ix_(idx, idx)], atol=1e-15)
    np.testing.assert_allclose(l2.B, l3.B[np.ix_(idx, [0, 1])], rtol=1e-12)


def test_decoupled_subsystems() -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    subs = {s.name: s for s in quadctl.linearize(plant, inputs="wrench").subsystems()}
    assert set(subs) == {"x-theta", "y-phi", "z", "psi"}
    assert subs["x-theta"].states == ("x", "theta", "vx", "q") and subs["x-theta"].inputs == ("My",)
    assert subs["y-phi"].inputs == ("Mx",) and subs["z"].inputs == ("u1",) and subs["psi"].inputs == ("Mz",)
    # Same split from the thrust-input model (through the mixer inverse).
    assert {s.name for s in quadctl.linearize(plant, inputs="thrusts").subsystems()} == set(subs)
    # At yaw != 0 both x and y respond to phi and theta: one lateral block.
    coupled = {s.name for s in quadctl.linearize(plant, plant.hover(yaw=0.5), inputs="wrench").subsystems()}
    assert coupled == {"x-y-phi-theta", "z", "psi"}


def test_discretize_matches_expm_and_statespace() -> None:
    import control

    lin = quadctl.linearize(quadctl.Quadrotor(quadctl.load_vehicle("crazyflie")))
    d = lin.discretize(500.0)
    ref = control.c2d(control.ss(lin.A, lin.B, np.eye(12), 0), 1 / 500, method="zoh")
    np.testing.assert_allclose(d.A, ref.A, atol=1e-12)
    np.testing.assert_allclose(d.B, ref.B, rtol=1e-9, atol=1e-15)
    sys = lin.to_statespace()
    assert list(sys.state_labels) == list(lin.state_names) and list(sys.input_labels) == ["F1", "F2", "F3", "F4"]


def test_nonlinear_step_agrees_with_linear_to_second_order() -> None:
    """A small thrust-difference step eps: nonlinear minus linear response is O(eps^2).

    Halving eps must quarter the error (ratio ~4), while the response itself only halves.
    """
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    eq = plant.hover()
    lin = quadctl.linearize(plant, eq, inputs="wrench")
    T = 0.4
    direction = np.array([0.02, 1e-5, -2e-5, 1e-6]) * plant.vehicle.weight * np.array([1, 0.03, 0.03, 0.03])

    def err(eps: float) -> float:
        du = eps * direction
        sol = solve_ivp(
            lambda _t, x: plant.dynamics_wrench(x, eq.wrench + du),
            (0, T),
            eq.x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        )
        lsol = solve_ivp(
            lambda _t, dx: lin.A @ dx + lin.B @ du, (0, T), np.zeros(12), method="DOP853", rtol=1e-12, atol=1e-14
        )
        return float(np.max(np.abs((sol.y[:, -1] - eq.x) - lsol.y[:, -1])))

    errs = [err(e) for e in (1.0, 0.5, 0.25, 0.125)]
    ratios = [errs[i] / errs[i + 1] for i in range(3)]
    for r in ratios:
        assert 3.6 < r < 4.4, (errs, ratios)
