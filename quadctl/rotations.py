"""Attitude conventions: Z-X-Y Euler angles, rotation matrices and unit quaternions.

``R = Rot(z, psi) @ Rot(x, phi) @ Rot(y, theta)`` maps body to world (the seeds'
convention). Quaternions are scalar-first ``[w, x, y, z]``. Every function
accepts a leading batch shape ``(...)``.

The Euler-rate map ``[p, q, r] = W(phi, theta) @ [phi_dot, theta_dot, psi_dot]``
has ``det W = cos(phi)``: it is singular at ``phi = +-90 deg``, which is why the
simulator integrates a quaternion instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from quadctl.errors import SingularityError

__all__ = [
    "stack_last",
    "cross3",
    "euler_to_rotmat",
    "rotmat_to_euler",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "euler_to_quat",
    "quat_to_euler",
    "quat_multiply",
    "quat_normalize",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
    "SINGULARITY_TOL",
]

#: |cos(phi)| below which the Euler-rate map is refused as singular.
SINGULARITY_TOL = 1e-6


def stack_last(parts: Sequence[Any]) -> np.ndarray:
    """``np.stack(np.broadcast_arrays(*parts), axis=-1)``, the same values at a fraction of the cost on the
    single states a cascade's law runs on each sample (``np.stack`` and ``np.moveaxis`` were most of the
    PX4 law's time there)."""
    arrs = [np.asarray(p) for p in parts]
    shape = np.broadcast_shapes(*(a.shape for a in arrs))
    out = np.empty((*shape, len(arrs)), dtype=np.result_type(*arrs))
    for i, a in enumerate(arrs):
        out[..., i] = a
    return out


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis (length 3): the same products and differences, without its overhead."""
    a, b = np.asarray(a), np.asarray(b)
    return stack_last(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ]
    )


def _matrix(rows: Sequence[Sequence[Any]]) -> np.ndarray:
    """The (..., 3, 3) matrix of nine broadcastable entries, row by row."""
    flat = stack_last([e for r in rows for e in r])
    return flat.reshape((*flat.shape[:-1], 3, 3))


def euler_to_rotmat(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Rotation matrix of Z-X-Y Euler angles.

    Parameters
    ----------
    phi, theta, psi : array_like, shape (...)
        Roll (about x), pitch (about y), yaw (about z) [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``Rz(psi) Rx(phi) Ry(theta)``, body to world.
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rows = [
        [cp * ct - sf * sp * st, -cf * sp, cp * st + ct * sf * sp],
        [sp * ct + cp * sf * st, cf * cp, sp * st - cp * ct * sf],
        [-cf * st, sf, cf * ct],
    ]
    return _matrix(rows)


def rotmat_to_euler(R: np.ndarray) -> np.ndarray:
    """Z-X-Y Euler angles ``[phi, theta, psi]`` of a rotation matrix.

    ``phi`` is in [-pi/2, pi/2]; ``theta`` and ``psi`` in (-pi, pi]. At the
    singularity (cos phi = 0) the split between theta and psi is arbitrary;
    this returns theta = 0 there.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
        [rad].
    """
    R = np.asarray(R, dtype=float)
    phi = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    theta = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    psi = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    # Gimbal lock: only theta + psi (or psi - theta) is defined; use R[1,0], R[0,0].
    lock = np.hypot(R[..., 2, 0], R[..., 2, 2]) < 1e-12
    if np.any(lock):
        psi = np.where(lock, np.arctan2(R[..., 1, 0], R[..., 0, 0]), psi)
        theta = np.where(lock, 0.0, theta)
    return np.stack([phi, theta, psi], axis=-1)


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with non-negative scalar part, shape (..., 4)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of quaternions, shape (..., 4)."""
    a, b = np.asarray(a), np.asarray(b)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return stack_last(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body to world) of a unit quaternion ``[w, x, y, z]``, shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return _matrix(rows)


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix, shape (..., 4).

    Uses the largest of the four squared components (Shepperd's method), so
    it is accurate for every rotation.
    """
    R = np.asarray(R, dtype=float)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cand = stack_last([1 + tr, 1 + 2 * R[..., 0, 0] - tr, 1 + 2 * R[..., 1, 1] - tr, 1 + 2 * R[..., 2, 2] - tr])
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], axis=-1)[..., 0], 0.0)) * 2.0  # = 4 |q_k|
    d10, d01 = R[..., 1, 0], R[..., 0, 1]
    d20, d02 = R[..., 2, 0], R[..., 0, 2]
    d21, d12 = R[..., 2, 1], R[..., 1, 2]
    q0 = stack_last([s / 4, (d21 - d12) / s, (d02 - d20) / s, (d10 - d01) / s])
    q1 = stack_last([(d21 - d12) / s, s / 4, (d01 + d10) / s, (d02 + d20) / s])
    q2 = stack_last([(d02 - d20) / s, (d01 + d10) / s, s / 4, (d12 + d21) / s])
    q3 = stack_last([(d10 - d01) / s, (d02 + d20) / s, (d12 + d21) / s, s / 4])
    q = np.choose(k[..., None], [q0, q1, q2, q3])
    return quat_normalize(q)


def euler_to_quat(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Unit quaternion of Z-X-Y Euler angles, shape (..., 4): ``qz(psi) * qx(phi) * qy(theta)``."""
    phi, theta, psi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (phi, theta, psi)))
    zero = np.zeros_like(phi)
    qz = np.stack([np.cos(psi / 2), zero, zero, np.sin(psi / 2)], axis=-1)
    qx = np.stack([np.cos(phi / 2), np.sin(phi / 2), zero, zero], axis=-1)
    qy = np.stack([np.cos(theta / 2), zero, np.sin(theta / 2), zero], axis=-1)
    return quat_normalize(quat_multiply(quat_multiply(qz, qx), qy))


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """Z-X-Y Euler angles ``[phi, theta, psi]`` [rad] of a unit quaternion, shape (..., 3)."""
    return rotmat_to_euler(quat_to_rotmat(q))


def euler_rate_matrix(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``W(phi, theta)`` with body rates ``[p, q, r] = W @ [phi_dot, theta_dot, psi_dot]``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        ``[[c_theta, 0, -c_phi s_theta], [0, 1, s_phi], [s_theta, 0, c_phi c_theta]]``.
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    zero, one = np.zeros_like(cf * ct), np.ones_like(cf * ct)
    rows = [[ct, zero, -cf * st], [zero, one, sf], [st, zero, cf * ct]]
    return np.stack([np.stack(np.broadcast_arrays(*r), axis=-1) for r in rows], axis=-2)


def euler_rate_matrix_inv(phi: np.ndarray, theta: np.ndarray, *, check: bool = True) -> np.ndarray:
    """``W(phi, theta)^-1``: Euler-angle rates from body rates.

    Parameters
    ----------
    phi, theta : array_like, shape (...)
        [rad].
    check : bool
        Raise :class:`~quadctl.errors.SingularityError` when ``|cos phi| <
        SINGULARITY_TOL`` (the map does not exist there).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    if check and (np.abs(cf) < SINGULARITY_TOL).any():
        bad = np.asarray(phi, dtype=float).ravel()[int(np.argmin(np.abs(np.ravel(cf))))]
        raise SingularityError(float(bad), SINGULARITY_TOL)
    tf = sf / cf
    if np.ndim(cf) == 0 and np.ndim(ct) == 0:
        # One attitude (a linearisation): the same entries without the stacking, which costs more than them.
        return np.array([[ct, 0.0, st], [st * tf, 1.0, -ct * tf], [-st / cf, 0.0, ct / cf]], dtype=float)
    zero, one = np.zeros_like(cf * ct), np.ones_like(cf * ct)
    rows = [[ct, zero, st], [st * tf, one, -ct * tf], [-st / cf, zero, ct / cf]]
    return np.stack([np.stack(np.broadcast_arrays(*r), axis=-1) for r in rows], axis=-2)
