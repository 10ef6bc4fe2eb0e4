"""Unit quaternions, scalar-first [w, x, y, z], for attitude body (FLU) -> earth (ENU).

One place for the helpers the plant, the sensors and the estimator share. Every function takes
arrays of shape (4,) or (..., 4) (vectors (3,) or (..., 3)) and broadcasts over leading axes.
Euler angles are ZYX (yaw about z, then pitch about the new y, then roll about x), for reporting
only: they are singular at pitch = +-90 degrees, where the Lancelet goes when it surfaces.
ROS messages order the quaternion x, y, z, w: convert with `to_ros` / `from_ros`.
"""
from __future__ import annotations

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p (x) q; with body->earth quaternions, p (x) q applies q first."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(~(n > 0.0)):
        raise ValueError('quaternion must have a non-zero, finite norm')
    q = q / n
    return np.where(q[..., :1] < 0.0, -q, q)


def to_rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R (..., 3, 3) with v_earth = R v_body for a unit q (body -> earth)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return R.reshape(q.shape[:-1] + (3, 3))


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q) v: a body vector expressed in earth axes."""
    return np.einsum('...ij,...j->...i', to_rotation_matrix(q), np.asarray(v, dtype=float))


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R(q)^T v: an earth vector expressed in body axes."""
    return np.einsum('...ji,...j->...i', to_rotation_matrix(q), np.asarray(v, dtype=float))


def from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rotation by `angle` (rad) about the unit `axis` (right hand)."""
    axis = np.asarray(axis, dtype=float)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(~(n > 0.0)):
        raise ValueError('axis must be a non-zero vector')
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis / n], axis=-1)


def from_rotvec(phi: np.ndarray) -> np.ndarray:
    """exp of a rotation vector phi (rad, axis times angle); exact for any size, smooth at 0."""
    phi = np.asarray(phi, dtype=float)
    a = np.linalg.norm(phi, axis=-1, keepdims=True)
    # sin(a/2)/a, by its series below 1e-6 rad where the division loses precision
    s = np.where(a > 1e-6, np.sin(0.5 * a) / np.where(a > 1e-6, a, 1.0), 0.5 - a * a / 48.0)
    return np.concatenate([np.cos(0.5 * a), s * phi], axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """log of a unit quaternion: rotation vector (rad), angle in [0, pi]."""
    q = normalize(q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * v


def from_euler(roll: np.ndarray | float, pitch: np.ndarray | float,
               yaw: np.ndarray | float) -> np.ndarray:
    """q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll), ZYX, rad."""
    cr, sr = np.cos(0.5 * np.asarray(roll)), np.sin(0.5 * np.asarray(roll))
    cp, sp = np.cos(0.5 * np.asarray(pitch)), np.sin(0.5 * np.asarray(pitch))
    cy, sy = np.cos(0.5 * np.asarray(yaw)), np.sin(0.5 * np.asarray(yaw))
    return np.stack([cy * cp * cr + sy * sp * sr,
                     cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr,
                     sy * cp * cr - cy * sp * sr], axis=-1)


def to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX [roll, pitch, yaw] (..., 3), rad; pitch clipped into [-pi/2, pi/2] at the pole."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def to_ros(q: np.ndarray) -> np.ndarray:
    """[w, x, y, z] -> ROS [x, y, z, w]."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def from_ros(q_xyzw: np.ndarray) -> np.ndarray:
    """ROS [x, y, z, w] -> [w, x, y, z]."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def angle_between(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle (rad, [0, pi]) of the rotation taking p to q."""
    d = np.abs(np.sum(np.asarray(p, float) * np.asarray(q, float), axis=-1))
    d = d / (np.linalg.norm(p, axis=-1) * np.linalg.norm(q, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def derivative(q: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """q_dot = 1/2 q (x) [0, omega] with omega the body rate (rad/s)."""
    omega_body = np.asarray(omega_body, dtype=float)
    w0 = np.concatenate([np.zeros(omega_body.shape[:-1] + (1,)), omega_body], axis=-1)
    return 0.5 * multiply(q, w0)
