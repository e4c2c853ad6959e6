"""Physics invariants of the Newton-Euler plant (DESIGN.md "Tests that mean something")."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import quadctl
from quadctl.plant import quat_state_to_state, state_to_quat_state
from quadctl.rotations import quat_to_rotmat
from tests.conftest import asymmetric_vehicle

POSITIONS = [(0.0, 0.0, 0.0), (1.0, -2.0, 3.0), (-5.0, 4.0, 0.5)]
YAWS = [0.0, 0.7, -2.5, np.pi]


@pytest.mark.parametrize("position", POSITIONS)
@pytest.mark.parametrize("yaw", YAWS)
def test_hover_is_an_equilibrium(preset: str, position: tuple, yaw: float) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    eq = plant.hover(position, yaw)
    np.testing.assert_allclose(plant.dynamics(eq.x, eq.thrusts), 0.0, atol=1e-12)
    s = state_to_quat_state(eq.x)
    np.testing.assert_allclose(plant.dynamics_quat(s, eq.thrusts), 0.0, atol=1e-12)
    np.testing.assert_allclose(eq.wrench, [plant.vehicle.weight, 0, 0, 0], atol=1e-12)


def test_free_fall_is_exactly_minus_g(preset: str, rng: np.random.Generator) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    g = plant.vehicle.gravity
    x = np.zeros(12)
    x[0:3] = rng.normal(size=3)
    x[3:6] = rng.uniform(-1, 1, 3)
    x[6:9] = rng.normal(size=3)
    xd = plant.dynamics(x, np.zeros(4))
    np.testing.assert_array_equal(xd[6:9], [0.0, 0.0, -g])
    np.testing.assert_array_equal(xd[9:12], 0.0)
    np.testing.assert_array_equal(xd[0:3], x[6:9])
    # Integrated: z(t) = z0 + vz0 t - g t^2 / 2 (a parabola, which RK45 integrates exactly).
    sol = solve_ivp(
        lambda t, s: plant.dynamics_quat(s, np.zeros(4)), (0, 2.0), state_to_quat_state(x), rtol=1e-12, atol=1e-12
    )
    t = sol.t[-1]
    assert sol.y[2, -1] == pytest.approx(x[2] + x[8] * t - 0.5 * g * t**2, abs=1e-9)
    np.testing.assert_allclose(quat_state_to_state(sol.y[:, -1])[3:6], x[3:6], atol=1e-12)


def test_equal_thrusts_give_no_torque(preset: str) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle(preset))
    xd = plant.dynamics(np.zeros(12), np.full(4, 0.2 * plant.vehicle.thrust_max[0]))
    np.testing.assert_allclose(xd[9:12], 0.0, atol=1e-12)


def _torque_free(plant: quadctl.Quadrotor, omega0: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    s0 = np.zeros(13)
    s0[3] = 1.0
    s0[10:13] = omega0
    t = np.linspace(0, T, 201)
    sol = solve_ivp(
        lambda _t, s: plant.dynamics_quat(s, np.zeros(plant.n_inputs)),
        (0, T),
        s0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
        t_eval=t,
    )
    return sol.t, sol.y.T


def test_torque_free_body_conserves_momentum_and_energy() -> None:
    # Seeds 001, "football thrown poorly": w0 about all three axes of an asymmetric body.
    plant = quadctl.Quadrotor(quadctl.load_vehicle(asymmetric_vehicle()))
    I = plant.vehicle.inertia
    _, s = _torque_free(plant, np.array([3.0, -2.0, 5.0]), 10.0)
    R = quat_to_rotmat(s[:, 3:7] / np.linalg.norm(s[:, 3:7], axis=1, keepdims=True))
    w = s[:, 10:13]
    H = np.einsum("nij,jk,nk->ni", R, I, w)  # inertial angular momentum R I w
    E = 0.5 * np.einsum("ni,ij,nj->n", w, I, w)
    assert np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]) < 1e-9
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-9
    # It really tumbles: the body rates change a lot while H and E stay.
    assert np.ptp(w[:, 0]) > 1.0


def test_axisymmetric_body_rates_precess_at_closed_form_rate() -> None:
    # Euler's equations with I1 = I2: (w1 + i w2) rotates at Omega = (I3 - I1) / I1 * w3 (seeds 001).
    I1, I3 = 2.0e-3, 3.5e-3
    plant = quadctl.Quadrotor(quadctl.load_vehicle(asymmetric_vehicle(inertia=[I1, I1, I3])))
    w0 = np.array([0.8, 0.0, 6.0])
    t, s = _torque_free(plant, w0, 5.0)
    Omega = (I3 - I1) / I1 * w0[2]
    np.testing.assert_allclose(s[:, 10], w0[0] * np.cos(Omega * t), atol=1e-9)
    np.testing.assert_allclose(s[:, 11], w0[0] * np.sin(Omega * t), atol=1e-9)
    np.testing.assert_allclose(s[:, 12], w0[2], atol=1e-12)


@pytest.mark.parametrize(("axis", "stable"), [(0, True), (1, False), (2, True)])
def test_spin_about_intermediate_axis_is_unstable(axis: int, stable: bool) -> None:
    # Tennis-racket theorem: I = diag(2, 3, 4.5) e-3, axis 1 (y) is intermediate.
    plant = quadctl.Quadrotor(quadctl.load_vehicle(asymmetric_vehicle()))
    w0 = np.full(3, 1e-3)
    w0[axis] = 5.0
    _, s = _torque_free(plant, w0, 10.0)
    off = np.delete(s[:, 10:13], axis, axis=1)
    grew = np.max(np.abs(off)) / 1e-3
    assert (grew < 10) == stable, grew


def test_yaw_invariance(rng: np.random.Generator) -> None:
    # Rotating the whole scene about a3 by psi0 rotates positions/velocities and shifts yaw.
    plant = quadctl.Quadrotor(quadctl.load_vehicle("hummingbird"))
    x = np.concatenate([rng.normal(size=3), rng.uniform(-0.5, 0.5, 3), rng.normal(size=6)])
    F = plant.vehicle.hover_thrusts * rng.uniform(0.8, 1.2, 4)
    d = 0.9
    Rz = np.array([[np.cos(d), -np.sin(d), 0], [np.sin(d), np.cos(d), 0], [0, 0, 1]])
    x2 = x.copy()
    x2[0:3] = Rz @ x[0:3]
    x2[5] = x[5] + d
    x2[6:9] = Rz @ x[6:9]
    f1, f2 = plant.dynamics(x, F), plant.dynamics(x2, F)
    np.testing.assert_allclose(f2[6:9], Rz @ f1[6:9], atol=1e-12)
    np.testing.assert_allclose(f2[3:6], f1[3:6], atol=1e-12)
    np.testing.assert_allclose(f2[9:12], f1[9:12], atol=1e-12)


def test_euler_and_quaternion_forms_agree(rng: np.random.Generator) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    for _ in range(10):
        x = np.concatenate([rng.normal(size=3), rng.uniform(-1.2, 1.2, 3), rng.normal(size=6)])
        F = rng.uniform(0, 0.14, 4)
        s = state_to_quat_state(x)
        sd = plant.dynamics_quat(s, F)
        xd = plant.dynamics(x, F)
        np.testing.assert_allclose(sd[7:13], xd[6:12], rtol=1e-12, atol=1e-12)
        h = 1e-7  # Euler rates from the quaternion rate, by differencing the angle map.
        a_next = quat_state_to_state(s + h * sd)[3:6]
        a_prev = quat_state_to_state(s - h * sd)[3:6]
        np.testing.assert_allclose((a_next - a_prev) / (2 * h), xd[3:6], rtol=1e-6, atol=1e-6)


def test_batch_axis(rng: np.random.Generator) -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle("px4-quadx"))
    X = np.concatenate([rng.normal(size=(7, 3)), rng.uniform(-1, 1, (7, 3)), rng.normal(size=(7, 6))], axis=1)
    F = rng.uniform(0, 5, (7, 4))
    batch = plant.dynamics(X, F)
    np.testing.assert_allclose(batch, np.stack([plant.dynamics(X[i], F[i]) for i in range(7)]), rtol=1e-14)
    S = state_to_quat_state(X)
    np.testing.assert_allclose(
        plant.dynamics_quat(S, F), np.stack([plant.dynamics_quat(S[i], F[i]) for i in range(7)]), rtol=1e-14
    )


def test_full_inertia_tensor_gyroscopic_term() -> None:
    I = np.array([[2e-3, 2e-4, -1e-4], [2e-4, 3e-3, 5e-5], [-1e-4, 5e-5, 4.5e-3]])
    plant = quadctl.Quadrotor(quadctl.load_vehicle(asymmetric_vehicle(inertia=I.tolist())))
    x = np.zeros(12)
    x[9:12] = [1.0, -2.0, 3.0]
    xd = plant.dynamics_wrench(x, np.array([0.0, 0.0, 0.0, 0.0]))
    w = x[9:12]
    np.testing.assert_allclose(xd[9:12], np.linalg.solve(I, -np.cross(w, I @ w)), rtol=1e-12)


def test_planar_model_is_the_3d_model_in_the_y_z_plane(rng: np.random.Generator) -> None:
    vehicle = quadctl.load_vehicle("crazyflie")
    plant3, plant2 = quadctl.Quadrotor(vehicle), quadctl.PlanarQuadrotor(vehicle)
    for _ in range(10):
        y, z, phi, vy, vz, dphi = rng.normal(size=6)
        u1, u2 = rng.uniform(0, 0.5), rng.normal(scale=1e-3)
        x3 = np.zeros(12)
        x3[[1, 2, 3, 7, 8, 9]] = [y, z, phi, vy, vz, dphi]
        f3 = plant3.dynamics_wrench(x3, np.array([u1, u2, 0.0, 0.0]))
        f2 = plant2.dynamics(np.array([y, z, phi, vy, vz, dphi]), np.array([u1, u2]))
        np.testing.assert_allclose(f2, f3[[1, 2, 3, 7, 8, 9]], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(f3[[0, 4, 5, 6, 10, 11]], 0.0, atol=1e-15)
    np.testing.assert_allclose(plant2.dynamics(plant2.hover((1.0, 2.0)).x, plant2.hover().wrench), 0.0, atol=1e-12)
