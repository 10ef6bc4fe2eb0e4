"""Stand-in attitude sensor: the true attitude turned by a small random rotation.

Used for the trial's attitude channels until the estimator runs on the sensor readings. The
perturbation is a body-axes rotation vector with independent white components of std `noise`
(rad), so it is well defined at any attitude, vertical included.
"""
from __future__ import annotations

import numpy as np

from lancelet_ros.model import quaternion as Q
from lancelet_ros.sensors.noise import SensorSpecError, spec_number


class AttitudeSensor:
    """Reads q_meas = q_true (x) exp(delta), delta ~ N(0, noise^2 I3) rad, at `rate` Hz."""

    def __init__(self, name: str, spec: dict, rng: np.random.Generator):
        if not isinstance(spec, dict):
            raise SensorSpecError(f'sensor spec {name}: must be a mapping')
        self.name = name
        self.rate = spec_number(spec, 'rate', name, lo=0.0, lo_open=True)    # Hz
        self.noise_std = spec_number(spec, 'noise', name)                   # rad
        self.rng = rng

    def sample_batch(self, eta: np.ndarray, nu_r=None, nu=None, nu_dot=None) -> np.ndarray:
        """Quaternions (N, 4), scalar first; roll/pitch/yaw via `to_euler`."""
        q = np.atleast_2d(np.asarray(eta, dtype=float))[:, 3:7]
        delta = self.noise_std * self.rng.standard_normal((q.shape[0], 3))
        return Q.normalize(Q.multiply(q, Q.from_rotvec(delta)))

    def sample(self, eta: np.ndarray, nu_r=None, nu=None, nu_dot=None) -> np.ndarray:
        return self.sample_batch(eta)[0]

    @staticmethod
    def to_euler(q: np.ndarray) -> np.ndarray:
        """[roll, pitch, yaw] (rad, ZYX) of measured quaternions."""
        return Q.to_euler(q)
