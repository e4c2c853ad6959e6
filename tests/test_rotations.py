"""Z-X-Y Euler angles, rotation matrices, quaternions and the Euler-rate map."""

from __future__ import annotations

import numpy as np
import pytest

from quadctl import SingularityError
from quadctl.rotations import (
    euler_rate_matrix,
    euler_rate_matrix_inv,
    euler_to_quat,
    euler_to_rotmat,
    quat_to_euler,
    quat_to_rotmat,
    rotmat_to_euler,
    rotmat_to_quat,
)


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def test_zxy_product_convention(rng: np.random.Generator) -> None:
    # Seeds 000: R = Rot(z, psi) Rot(x, phi) Rot(y, theta).
    for phi, theta, psi in rng.uniform(-3, 3, (20, 3)):
        expected = _rot("z", psi) @ _rot("x", phi) @ _rot("y", theta)
        np.testing.assert_allclose(euler_to_rotmat(phi, theta, psi), expected, atol=1e-15)


def test_round_trips(rng: np.random.Generator) -> None:
    a = np.column_stack([rng.uniform(-1.5, 1.5, 500), rng.uniform(-3.1, 3.1, 500), rng.uniform(-3.1, 3.1, 500)])
    R = euler_to_rotmat(*a.T)
    np.testing.assert_allclose(rotmat_to_euler(R), a, atol=1e-12)
    q = euler_to_quat(*a.T)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(quat_to_rotmat(q), R, atol=1e-14)
    np.testing.assert_allclose(rotmat_to_quat(R), q, atol=1e-14)
    np.testing.assert_allclose(quat_to_euler(q), a, atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)


def test_rotmat_to_quat_near_pi_rotations() -> None:
    for axis in np.eye(3):
        R = 2 * np.outer(axis, axis) - np.eye(3)  # 180 deg about axis: trace = -1
        np.testing.assert_allclose(quat_to_rotmat(rotmat_to_quat(R)), R, atol=1e-15)


def test_euler_rate_matrix_matches_kinematics(rng: np.random.Generator) -> None:
    # [w]x = R^T R_dot for body rates; W maps Euler rates to body rates.
    h = 1e-6
    for _ in range(20):
        a = rng.uniform(-1.2, 1.2, 3)
        ad = rng.normal(size=3)
        R = euler_to_rotmat(*a)
        Rd = (euler_to_rotmat(*(a + h * ad)) - euler_to_rotmat(*(a - h * ad))) / (2 * h)
        Om = R.T @ Rd
        omega = np.array([Om[2, 1], Om[0, 2], Om[1, 0]])
        np.testing.assert_allclose(omega, euler_rate_matrix(a[0], a[1]) @ ad, atol=1e-8)
        np.testing.assert_allclose(np.linalg.det(euler_rate_matrix(a[0], a[1])), np.cos(a[0]), atol=1e-14)
        np.testing.assert_allclose(
            euler_rate_matrix(a[0], a[1]) @ euler_rate_matrix_inv(a[0], a[1]), np.eye(3), atol=1e-13
        )


def test_singularity_is_a_clear_error() -> None:
    with pytest.raises(SingularityError, match="phi = \\+-90 deg"):
        euler_rate_matrix_inv(np.pi / 2, 0.3)
    with pytest.raises(SingularityError):
        euler_rate_matrix_inv(np.array([0.1, -np.pi / 2]), np.zeros(2))
    euler_rate_matrix_inv(np.pi / 2 - 1e-3, 0.0)  # close but defined


def test_gimbal_lock_extraction_is_consistent() -> None:
    R = euler_to_rotmat(np.pi / 2, 0.4, 0.3)
    a = rotmat_to_euler(R)
    np.testing.assert_allclose(euler_to_rotmat(*a), R, atol=1e-12)


def test_euler_rate_inverse_of_one_attitude_is_the_batch_entry(rng: np.random.Generator) -> None:
    """One attitude (what a linearisation asks for) takes a shortcut; it is the batch's entry, bit for bit."""
    phi, theta = rng.uniform(-1.4, 1.4, (2, 50))
    batch = euler_rate_matrix_inv(phi, theta)
    for k in range(50):
        one = euler_rate_matrix_inv(phi[k], theta[k])
        assert one.shape == (3, 3)
        np.testing.assert_array_equal(one, batch[k])
        np.testing.assert_array_equal(euler_rate_matrix_inv(float(phi[k]), float(theta[k])), batch[k])
    with pytest.raises(SingularityError):
        euler_rate_matrix_inv(np.pi / 2, 0.1)
