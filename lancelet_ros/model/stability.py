"""How fast a vehicle's straight, level motion diverges: the largest real part of the
eigenvalues of its body-velocity and attitude dynamics, linearised at a forward speed.

    rate = divergence_rate(params, speed=1.0)     # 1/s; 0 or less: no mode grows

A finless torpedo hull is unstable in pitch and yaw at speed (the Munk moment of its added
mass turns it broadside); its fins, or a metacentric height, stabilise a finned one. A
replay of such a vehicle from fitted initial states is trusted only over a few of these
divergence times (gap.diagnose's replay segments).
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model import quaternion as quat
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.model.vehicle import Vehicle

DEPTH = 5.0       # m: linearised deep, away from the surface
STEP = 1e-6       # finite-difference step (m/s, rad/s, rad)


def divergence_rate(params: VehicleParams, speed: float) -> float:
    """The largest real part (1/s) of the eigenvalues of d(nu_dot, omega)/d(nu, attitude)
    in straight, level motion at `speed` (m/s, body x) with every actuator at zero."""
    v = Vehicle(params)
    x0 = v.initial_state(position=(0.0, 0.0, -DEPTH), nu=(speed, 0, 0, 0, 0, 0))
    u = np.zeros(len(params.actuators))

    def rates(x: np.ndarray) -> np.ndarray:
        # nu_dot, and the attitude's rate as the body rotation vector's: omega itself
        return np.concatenate([v.derivatives(0.0, x, u)[7:13], x[10:13]])

    r0 = rates(x0)
    A = np.empty((9, 9))
    for i in range(9):
        x = x0.copy()
        if i < 6:
            x[7 + i] += STEP
        else:               # a small body rotation of the attitude
            x[3:7] = quat.multiply(x0[3:7], quat.from_rotvec(np.eye(3)[i - 6] * STEP))
        A[:, i] = (rates(x) - r0) / STEP
    return float(np.max(np.linalg.eigvals(A).real))
