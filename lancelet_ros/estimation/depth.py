"""Depth and vertical speed from the static port (a 2-state Kalman filter), speed from the pitot.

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

INITIAL_RATE_STD = 0.02     # m/s, depth-rate prior at start-up (the vehicle starts at rest)


class DepthFilter:
    """Kalman filter of depth and depth rate from absolute static pressure (Pa).

    The 2-state predict and update are written out in floats (`x`, `P` give the state and its
    covariance as arrays): filterpy's `KalmanFilter` with F = [[1, dt], [0, 1]], Q =
    `Q_discrete_white_noise(2, dt, accel_psd)`, H = [1, 0] and its Joseph-form update
    computes the same numbers (tested to 1e-12 over long runs) with a hundred numpy calls a
    sample.
    """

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
        self._r_port = None if r_port is None else tuple(float(c) for c in self.r_port)
        self.accel_psd = float(accel_psd)
        self.gate = float(gate)
        self.max_rejections = int(max_rejections)
        self.R = (sigma_p / (rho * gravity)) ** 2                      # m^2
        self._x0 = self._x1 = 0.0                                      # depth, depth rate
        self._P = (1.0, 0.0, 0.0, 1.0)                                 # P00, P01, P10, P11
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
        return self._x0

    @property
    def depth_rate(self) -> float:
        return self._x1

    @property
    def x(self) -> np.ndarray:
        """(2, 1) state [depth, depth_rate] (filterpy's layout)."""
        return np.array([[self._x0], [self._x1]])

    @property
    def P(self) -> np.ndarray:
        """(2, 2) state covariance (m^2, m^2/s, (m/s)^2)."""
        return np.array(self._P).reshape(2, 2)

    @property
    def depth_variance(self) -> float:
        """P[0, 0] (m^2)."""
        return self._P[0]

    @property
    def depth_rate_variance(self) -> float:
        """P[1, 1] ((m/s)^2)."""
        return self._P[3]

    def measured_depth(self, p_static: float, q: np.ndarray | None = None) -> float:
        """CB depth (m) of one static pressure: `depth_from_static` in floats (the port's
        height (R r_port)_z added with the attitude q = [w, x, y, z])."""
        d = (float(p_static) - self.p_atm) / (self.rho * self.gravity)
        if q is not None and self._r_port is not None:
            w, x, y, z = (float(c) for c in q)
            r0, r1, r2 = self._r_port
            # (R r)_z summed in numpy einsum's order (0 + 2) + 1: the same float
            d = d + ((2 * (x * z - w * y) * r0 + (1 - 2 * (x * x + y * y)) * r2)
                     + 2 * (y * z + w * x) * r1)
        return d

    def predict(self, dt: float) -> None:
        """x <- F x, P <- F P F' + Q over dt (s); nothing for dt <= 0."""
        if not (dt > 0.0):
            return
        var = self.accel_psd
        x0, x1 = self._x0, self._x1
        P00, P01, P10, P11 = self._P
        # F P, then (F P) F'
        A00, A01 = P00 + dt * P10, P01 + dt * P11
        self._x0 = x0 + dt * x1
        self._P = (A00 + A01 * dt + .25 * dt ** 4 * var, A01 + .5 * dt ** 3 * var,
                   P10 + P11 * dt + .5 * dt ** 3 * var, P11 + dt ** 2 * var)

    def _correct(self, z: float) -> None:
        # y = z - H x, S = H P H' + R, K = P H' / S, x += K y,
        # P = (I - K H) P (I - K H)' + K R K'  (Joseph form, as filterpy)
        P00, P01, P10, P11 = self._P
        R = self.R
        y = z - self._x0
        S = P00 + R
        SI = 1.0 / S
        K0, K1 = P00 * SI, P10 * SI
        self._x0 += K0 * y
        self._x1 += K1 * y
        a, c = 1.0 - K0, -K1                  # I - K H = [[a, 0], [c, 1]]
        B00, B01 = a * P00, a * P01           # (I - K H) P
        B10, B11 = c * P00 + P10, c * P01 + P11
        self._P = (B00 * a + K0 * R * K0, B00 * c + B01 + K0 * R * K1,
                   B10 * a + K1 * R * K0, B10 * c + B11 + K1 * R * K1)

    def update(self, p_static: float, dt: float, q: np.ndarray | None = None
               ) -> tuple[float, float]:
        """Predict over dt (s), correct with one static pressure (Pa) -> (depth, depth_rate)."""
        z = self.measured_depth(p_static, q) if math.isfinite(p_static) else math.nan
        if not self.initialised:
            if math.isnan(z):
                self.nan_skipped += 1
                return self._x0, self._x1
            self._start(z)
            return self._x0, self._x1
        self.predict(dt)
        if math.isnan(z):
            self.nan_skipped += 1
            return self._x0, self._x1
        y = z - self._x0
        S = self._P[0] + self.R
        if y * y > self.gate * self.gate * S:
            self.rejected += 1
            self._in_a_row += 1
            if self._in_a_row < self.max_rejections:
                return self._x0, self._x1
            # persistently far off: the state is wrong, not the sensor; start again from it
            self._in_a_row = 0
            self._start(z)
            return self._x0, self._x1
        self._in_a_row = 0
        self._correct(z)
        return self._x0, self._x1

    def _start(self, z: float) -> None:
        # A filter starts with the vehicle near rest: a wide rate prior would turn a small jump
        # at the next sample (a port offset first removed) into a run-away.
        self._x0, self._x1 = float(z), 0.0
        self._P = (self.R, 0.0, 0.0, INITIAL_RATE_STD ** 2)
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
    zero speed. `settled`: the smoothing has run for `tau` s; before that the speed is mostly
    the first sample's, whose noise alone reads ~0.2 m/s at rest on lancelet_4jet (30 Pa of
    differential noise a sample).
    """

    def __init__(self, rho: float, gravity: float, r_pitot: np.ndarray, r_static: np.ndarray,
                 tau: float = 0.3):
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f'tau must be >= 0 s, got {tau!r}')
        self.rho, self.gravity, self.tau = float(rho), float(gravity), float(tau)
        self.r_pitot = np.asarray(r_pitot, dtype=float)
        self.r_static = np.asarray(r_static, dtype=float)
        self._dr = tuple(float(c) for c in self.r_pitot - self.r_static)
        self.u = math.nan
        self.smoothed_for = 0.0      # s of samples smoothed after the first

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

    def measured_speed(self, p_total: float, p_static: float,
                       q: np.ndarray | None = None) -> float:
        """`speed_from_pitot` of one sample pair in floats: V (m/s, >= 0), the ports' height
        difference (R (r_pitot - r_static))_z removed with the attitude q = [w, x, y, z]."""
        dp = float(p_total) - float(p_static)
        if q is not None:
            w, x, y, z = (float(c) for c in q)
            d0, d1, d2 = self._dr
            dz = (2 * (x * z - w * y) * d0 + (1 - 2 * (x * x + y * y)) * d2) \
                + 2 * (y * z + w * x) * d1
            dp = dp - self.rho * self.gravity * (-dz)  # the pitot port is -dz below the static
        return math.sqrt(2.0 * max(dp, 0.0) / self.rho)

    def update(self, p_total: float, p_static: float, dt: float,
               q: np.ndarray | None = None) -> float:
        """Smoothed speed (m/s) after one pitot / static sample pair of the same stamp."""
        if not (math.isfinite(p_total) and math.isfinite(p_static)):
            return self.u
        V = self.measured_speed(p_total, p_static, q)
        if math.isnan(self.u) or self.tau == 0.0:
            self.u = V
        else:
            self.u += min(1.0, dt / self.tau) * (V - self.u)
            self.smoothed_for += dt
        return self.u

    @property
    def settled(self) -> bool:
        """True once the smoothing has run for `tau` s (at once without smoothing)."""
        return not math.isnan(self.u) and self.smoothed_for >= self.tau
