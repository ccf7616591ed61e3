"""Attitude kinematics, vectorised over vehicles.

All quaternions are ``(x, y, z, w)`` (see :mod:`formation_core.conventions`), arrays of
shape ``(..., 4)``; Euler angles are ZYX ``(φ, θ, ψ)`` [rad], shape ``(..., 3)``;
angular velocities are body-frame ``ω = (P, Q, R)`` [rad/s], shape ``(..., 3)``.
"""

from __future__ import annotations

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of ``(x, y, z, w)`` quaternions, shape ``(..., 4)``."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack((
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ), axis=-1)


def quat_derivative(q: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """``q̇ = ½ q ⊗ (ω, 0)`` for body-frame ω; shapes ``(..., 4)``, ``(..., 3)``."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    p, r_q, r = np.moveaxis(omega_body, -1, 0)
    return 0.5 * np.stack((
        w * p + y * r - z * r_q,
        w * r_q + z * p - x * r,
        w * r + x * r_q - y * p,
        -x * p - y * r_q - z * r,
    ), axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix body→world of unit quaternions, shape ``(..., 3, 3)``."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (yy + zz)
    out[..., 0, 1] = 2 * (xy - wz)
    out[..., 0, 2] = 2 * (xz + wy)
    out[..., 1, 0] = 2 * (xy + wz)
    out[..., 1, 1] = 1 - 2 * (xx + zz)
    out[..., 1, 2] = 2 * (yz - wx)
    out[..., 2, 0] = 2 * (xz - wy)
    out[..., 2, 1] = 2 * (yz + wx)
    out[..., 2, 2] = 1 - 2 * (xx + yy)
    return out


def quat_body_z(q: np.ndarray) -> np.ndarray:
    """Third column of the rotation matrix (body z axis in world), shape ``(..., 3)``."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=-1)


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(φ, θ, ψ)`` [rad] of unit quaternions."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0], out[..., 1] = quat_to_roll_pitch(q)
    out[..., 2] = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return out


def quat_to_roll_pitch(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The roll φ and pitch θ [rad] of :func:`quat_to_euler` alone (the tilt checks need no yaw)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return (np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))


def euler_to_quat(euler: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of ZYX Euler angles ``(φ, θ, ψ)``."""
    euler = np.asarray(euler, dtype=float)
    half = 0.5 * euler
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack((
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ), axis=-1)


def euler_rate_matrix(euler: np.ndarray) -> np.ndarray:
    """``H(Φ)`` of eq. (7): ``Φ̇ = H(Φ) ω``, shape ``(..., 3, 3)``."""
    roll, pitch = euler[..., 0], euler[..., 1]
    sr, cr = np.sin(roll), np.cos(roll)
    tp, cp = np.tan(pitch), np.cos(pitch)
    out = np.zeros(euler.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 0, 1] = sr * tp
    out[..., 0, 2] = cr * tp
    out[..., 1, 1] = cr
    out[..., 1, 2] = -sr
    out[..., 2, 1] = sr / cp
    out[..., 2, 2] = cr / cp
    return out


def euler_rate_matrix_inverse(euler: np.ndarray) -> np.ndarray:
    """``H(Φ)⁻¹``: ``ω = H⁻¹ Φ̇``, shape ``(..., 3, 3)``."""
    roll, pitch = euler[..., 0], euler[..., 1]
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    out = np.zeros(euler.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 0, 2] = -sp
    out[..., 1, 1] = cr
    out[..., 1, 2] = sr * cp
    out[..., 2, 1] = -sr
    out[..., 2, 2] = cr * cp
    return out


def euler_rate_matrix_derivative(euler: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """``Ḣ(Φ, Φ̇)``, the time derivative of (7), shape ``(..., 3, 3)``."""
    roll, pitch = euler[..., 0], euler[..., 1]
    droll, dpitch = euler_rate[..., 0], euler_rate[..., 1]
    sr, cr = np.sin(roll), np.cos(roll)
    tp, cp = np.tan(pitch), np.cos(pitch)
    sec2 = 1.0 / (cp * cp)
    out = np.zeros(euler.shape[:-1] + (3, 3))
    out[..., 0, 1] = cr * tp * droll + sr * sec2 * dpitch
    out[..., 0, 2] = -sr * tp * droll + cr * sec2 * dpitch
    out[..., 1, 1] = -sr * droll
    out[..., 1, 2] = -cr * droll
    out[..., 2, 1] = (cr * droll + sr * tp * dpitch) / cp
    out[..., 2, 2] = (-sr * droll + cr * tp * dpitch) / cp
    return out


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-π, π)`` [rad]."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def world_to_body(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Rᵀ(q) v``: a world vector in the body frame, shapes ``(..., 4)``, ``(..., 3)``.

    Written out element by element (no BLAS), so that one row gives the same bits
    alone as in a batch: odometry carries the body-frame velocity, and the agents
    (one row) and the engine (all rows) must read back the same numbers."""
    return rotate_back(quat_to_matrix(q), v)


def body_to_world(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v``: a body vector in the world frame (element by element, as above)."""
    return rotate(quat_to_matrix(q), v)


def rotate(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R v`` for rotation matrices ``(..., 3, 3)`` and vectors ``(..., 3)``, element by
    element (:func:`body_to_world` given the matrix: compute it once for both directions)."""
    out = np.empty(np.broadcast_shapes(r.shape[:-2], v.shape[:-1]) + (3,))
    for i in range(3):
        out[..., i] = r[..., i, 0] * v[..., 0] + r[..., i, 1] * v[..., 1] + r[..., i, 2] * v[..., 2]
    return out


def rotate_back(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Rᵀ v`` (:func:`world_to_body` given the matrix), element by element."""
    out = np.empty(np.broadcast_shapes(r.shape[:-2], v.shape[:-1]) + (3,))
    for i in range(3):
        out[..., i] = r[..., 0, i] * v[..., 0] + r[..., 1, i] * v[..., 1] + r[..., 2, i] * v[..., 2]
    return out


def body_to_world_row(q: tuple[float, float, float, float],
                      v: tuple[float, float, float]) -> tuple[float, float, float]:
    """:func:`body_to_world` of one vehicle in plain floats: the same operations in the same
    order, so the same bits (a test holds them equal), at a tenth of numpy's cost for a
    single row (every agent decodes its odometry with it each tick)."""
    x, y, z, w = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r00, r01, r02 = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
    r10, r11, r12 = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
    r20, r21, r22 = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)
    a, b, c = v
    return (r00 * a + r01 * b + r02 * c, r10 * a + r11 * b + r12 * c, r20 * a + r21 * b + r22 * c)
