"""MEMS IMU: gyro, accelerometer (specific force) and magnetometer, body FLU axes.

The sensor axes are the body axes (a mounting rotation, when a board has one, is applied by
whoever reads the board). Truth functions are vectorised: eta (N, 7) = [x, y, z, qw, qx, qy, qz]
ENU / body->ENU, nu and nu_dot (N, 6) = [u, v, w, p, q, r] body FLU and their body derivative.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model import quaternion as Q
from lancelet_ros.sensors.noise import Sensor, spec_vector


def body_rate(nu: np.ndarray) -> np.ndarray:
    """omega = [p, q, r] (N, 3), rad/s."""
    return np.asarray(nu, dtype=float)[..., 3:6]


def specific_force(eta: np.ndarray, nu: np.ndarray, nu_dot: np.ndarray, gravity: float,
                   r_imu: np.ndarray | None = None) -> np.ndarray:
    """Specific force at r_imu (body, m from the CB), body axes, m/s^2.

    f = a_CB + alpha x r + omega x (omega x r) - R^T g_ENU, a_CB = v_dot + omega x v,
    g_ENU = [0, 0, -g]: level and at rest it reads [0, 0, +g]; nose straight up, [+g, 0, 0].
    `nu` is the inertial velocity (not the velocity relative to the water).
    """
    nu = np.asarray(nu, dtype=float)
    nu_dot = np.asarray(nu_dot, dtype=float)
    v, omega = nu[..., :3], nu[..., 3:6]
    a = nu_dot[..., :3] + np.cross(omega, v)
    if r_imu is not None and np.any(r_imu):
        alpha = nu_dot[..., 3:6]
        a = a + np.cross(alpha, r_imu) + np.cross(omega, np.cross(omega, r_imu))
    up_body = Q.rotate_inverse(np.asarray(eta, dtype=float)[..., 3:7], [0.0, 0.0, 1.0])
    return a + gravity * up_body


def magnetic_field_body(eta: np.ndarray, B_enu: np.ndarray) -> np.ndarray:
    """R^T B_ENU (N, 3), T."""
    return Q.rotate_inverse(np.asarray(eta, dtype=float)[..., 3:7], B_enu)


class Gyro(Sensor):
    """Body angular rate, rad/s."""

    unit = 'rad/s'

    def truth(self, eta, nu_r, nu, nu_dot):
        return body_rate(nu)


class Accelerometer(Sensor):
    """Specific force at the IMU's `position` (spec key, body m; default the CB), m/s^2."""

    unit = 'm/s^2'

    def __init__(self, name: str, spec: dict, rng: np.random.Generator, gravity: float):
        super().__init__(name, spec, rng)
        self.gravity = float(gravity)
        self.position = spec_vector(spec, 'position', name, 3, 0.0)

    def truth(self, eta, nu_r, nu, nu_dot):
        return specific_force(eta, nu, nu_dot, self.gravity, self.position)


class Magnetometer(Sensor):
    """Earth's field in body axes, T (hard-iron residual is the spec's bias)."""

    unit = 'T'

    def __init__(self, name: str, spec: dict, rng: np.random.Generator, B_enu: np.ndarray):
        super().__init__(name, spec, rng)
        self.B_enu = np.asarray(B_enu, dtype=float)

    def truth(self, eta, nu_r, nu, nu_dot):
        return magnetic_field_body(eta, self.B_enu)
