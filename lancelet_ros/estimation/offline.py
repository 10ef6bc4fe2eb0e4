"""The onboard attitude estimator run in batch over a trial's sensor readings (no ROS).

`lancelet trial` uses it so that the trial CSV's roll, pitch and yaw come from the same
complementary filter, with the same default settings, as estimator_node's `imu/data`.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.estimation.complementary import complementary_batch
from lancelet_ros.model.params import VehicleParams


def estimate_attitude(readings: dict, params: VehicleParams, **settings
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), q (N, 4) body -> ENU) at the IMU's sample times.

    `readings` is `SensorSuite.sample_batch` output: {'gyro': (t, y), 'accelerometer': (t, y),
    'magnetometer': (t, y), ...}; the gyro and accelerometer share their sample times (one IMU),
    the magnetometer enters at the IMU samples that coincide with its own (NaN elsewhere).
    """
    t, gyro = readings['gyro']
    t_a, accel = readings['accelerometer']
    if len(t_a) != len(t) or not np.allclose(t_a, t, atol=1e-9):
        raise ValueError('gyro and accelerometer must share their sample times (one IMU)')
    mag = np.full((len(t), 3), np.nan)
    if 'magnetometer' in readings:
        t_m, y_m = readings['magnetometer']
        i = np.searchsorted(t, t_m - 1e-9)
        ok = (i < len(t)) & (np.abs(t[np.minimum(i, len(t) - 1)] - t_m) < 1e-9)
        mag[i[ok]] = y_m[ok]
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0] if len(t) > 1 else 0.01))
    q, _bias = complementary_batch(gyro, accel, mag, dt, gravity=params.fluid.gravity,
                                   mag_reference=params.environment.magnetic_field, **settings)
    return t, q
