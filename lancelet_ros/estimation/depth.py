"""Depth and vertical speed from the static port (filterpy KalmanFilter), speed from the pitot.

x = [depth (m, down), depth_rate (m/s)], constant-velocity model driven by white acceleration
noise of spectral density `accel_psd` ((m/s^2)^2/Hz). The measurement is the CB depth from the
static pressure, the port's offset removed with the attitude when one is given. An innovation
gate (normalised innovation squared above gate^2) rejects outliers, so a single-sample spike
does not pass through; NaN readings are skipped. After `max_rejections` rejections in a row the
filter starts again from the reading, so a real jump (a sensor re-zeroed, a dropped
log) is followed rather than locked out. Counts: `rejected`, `nan_skipped`.
"""
from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from lancelet_ros.sensors.pressure import depth_from_static, speed_from_pitot

INITIAL_RATE_STD = 0.02     # m/s, depth-rate prior at start-up (the vehicle starts at rest)


class DepthFilter:
    """Kalman filter of depth and depth rate from absolute static pressure (Pa)."""

    def __init__(self, p_atm: float, rho: float, gravity: float,
                 r_port: np.ndarray | None = None, sigma_p: float = 25.0,
                 accel_psd: float = 0.05, gate: float = 4.0, max_rejections: int = 25):
        for name, v in (('p_atm', p_atm), ('rho', rho), ('gravity', gravity),
                        ('sigma_p', sigma_p), ('accel_psd', accel_psd), ('gate', gate)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} must be a positive finite number, got {v!r}')
        if int(max_rejections) < 1:
            raise ValueError(f'max_rejections must be >= 1, got {max_rejections!r}')
        self.p_atm, self.rho, self.gravity = float(p_atm), float(rho), float(gravity)
        self.r_port = None if r_port is None else np.asarray(r_port, dtype=float)
        self.accel_psd = float(accel_psd)
        self.gate = float(gate)
        self.max_rejections = int(max_rejections)
        self.kf = KalmanFilter(dim_x=2, dim_z=1)
        self.kf.H = np.array([[1.0, 0.0]])
        self.kf.R = np.array([[(sigma_p / (rho * gravity)) ** 2]])      # m^2
        self.initialised = False
        self.rejected = 0
        self.nan_skipped = 0
        self._in_a_row = 0

    @classmethod
    def from_spec(cls, static_spec: dict, environment: dict, fluid: dict,
                  **kwargs) -> DepthFilter:
        """Measurement noise from the port's datasheet (white + quantisation)."""
        from lancelet_ros.sensors.suite import _section
        env, fl = _section(environment, 'environment'), _section(fluid, 'fluid')
        sigma = float(static_spec['noise_density']) * math.sqrt(float(static_spec['rate']))
        sigma = math.hypot(sigma, float(static_spec.get('resolution', 0.0)) / math.sqrt(12.0))
        return cls(float(env['atmospheric_pressure']), float(fl['density']),
                   float(fl['gravity']), static_spec.get('position'),
                   sigma_p=max(sigma, 1e-3), **kwargs)

    @property
    def depth(self) -> float:
        return float(self.kf.x[0, 0])

    @property
    def depth_rate(self) -> float:
        return float(self.kf.x[1, 0])

    def measured_depth(self, p_static: float, q: np.ndarray | None = None) -> float:
        return float(depth_from_static(p_static, self.p_atm, self.rho, self.gravity, q,
                                       self.r_port if q is not None else None))

    def predict(self, dt: float) -> None:
        if not (dt > 0.0):
            return
        self.kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        self.kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.accel_psd)
        self.kf.predict()

    def update(self, p_static: float, dt: float, q: np.ndarray | None = None
               ) -> tuple[float, float]:
        """Predict over dt (s), correct with one static pressure (Pa) -> (depth, depth_rate)."""
        z = self.measured_depth(p_static, q) if math.isfinite(p_static) else math.nan
        if not self.initialised:
            if math.isnan(z):
                self.nan_skipped += 1
                return self.depth, self.depth_rate
            self._start(z)
            return self.depth, self.depth_rate
        self.predict(dt)
        if math.isnan(z):
            self.nan_skipped += 1
            return self.depth, self.depth_rate
        y = z - self.depth
        S = self.kf.P[0, 0] + self.kf.R[0, 0]
        if y * y > self.gate * self.gate * S:
            self.rejected += 1
            self._in_a_row += 1
            if self._in_a_row < self.max_rejections:
                return self.depth, self.depth_rate
            # persistently far off: the state is wrong, not the sensor; start again from it
            self._in_a_row = 0
            self._start(z)
            return self.depth, self.depth_rate
        self._in_a_row = 0
        self.kf.update(np.array([[z]]))
        return self.depth, self.depth_rate

    def _start(self, z: float) -> None:
        # A filter starts with the vehicle near rest: a wide rate prior would turn a small jump
        # at the next sample (a port offset first removed) into a run-away.
        self.kf.x = np.array([[z], [0.0]])
        self.kf.P = np.diag([self.kf.R[0, 0], INITIAL_RATE_STD ** 2])
        self.initialised = True

    def filter(self, t: np.ndarray, p_static: np.ndarray, q: np.ndarray | None = None
               ) -> np.ndarray:
        """Batch: (N,) times and pressures [(N, 4) attitudes] -> (N, 2) [depth, depth_rate]."""
        t = np.asarray(t, dtype=float)
        p = np.asarray(p_static, dtype=float)
        out = np.empty((t.size, 2))
        prev = t[0] if t.size else 0.0
        for i in range(t.size):
            out[i] = self.update(float(p[i]), float(t[i] - prev),
                                 None if q is None else q[i])
            prev = t[i]
        return out


class PitotSpeed:
    """Speed through the water (m/s) from pitot and static pressure, low-passed.

    The ports' height difference is removed with the attitude; `tau` (s) is the time constant of
    a first-order smoothing (0: none); NaN readings hold the last value. The speed is UNSIGNED
    (a sqrt: flow from behind reads 0), and `stddev` gives its uncertainty, which grows near
    zero speed.
    """

    def __init__(self, rho: float, gravity: float, r_pitot: np.ndarray, r_static: np.ndarray,
                 tau: float = 0.3):
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f'tau must be >= 0 s, got {tau!r}')
        self.rho, self.gravity, self.tau = float(rho), float(gravity), float(tau)
        self.r_pitot = np.asarray(r_pitot, dtype=float)
        self.r_static = np.asarray(r_static, dtype=float)
        self.u = math.nan

    def stddev(self, sigma_dp: float, u: float | None = None) -> float:
        """Standard deviation (m/s) of the speed for a differential-pressure error sigma_dp (Pa).

        dV = d(dp) / (rho V) far from zero; near zero the sqrt makes any dp error up to
        sigma_dp read as V0 = sqrt(2 sigma_dp / rho), so V is floored at V0: the uncertainty
        is sigma_dp / (rho max(V, V0)), largest (V0 / 2) at rest.
        """
        u = self.u if u is None else u
        if not math.isfinite(u):
            return math.inf
        v0 = math.sqrt(2.0 * sigma_dp / self.rho)
        return sigma_dp / (self.rho * max(abs(u), v0)) if sigma_dp > 0.0 else 0.0

    def update(self, p_total: float, p_static: float, dt: float,
               q: np.ndarray | None = None) -> float:
        if not (math.isfinite(p_total) and math.isfinite(p_static)):
            return self.u
        V = float(speed_from_pitot(p_total, p_static, self.rho, self.gravity, q, self.r_pitot,
                                   self.r_static))
        if math.isnan(self.u) or self.tau == 0.0:
            self.u = V
        else:
            self.u += min(1.0, dt / self.tau) * (V - self.u)
        return self.u
