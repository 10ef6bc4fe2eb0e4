"""The observation model: trial-CSV channels from simulated states, and back (thesis 4.1).

The channels are those `lancelet trial` writes (lancelet_ros.sensors.channels.trial_channels),
without their noise, through the sensors' own truth functions and the deterministic part of the
vehicle file's error model (turn-on bias and scale error; lancelet_ros.sensors.noise):

    depth       static port: p = (1 + s) (p_atm + rho g d_port) + b, read back as the depth of
                the CB (the port offset removed with the attitude, as trial_channels does) or,
                with depth_at='port', the depth of the port itself
    roll, pitch, yaw   ZYX Euler angles of the attitude
    p, q, r     gyro: (1 + s) omega + b
    u           pitot: the forward water speed at the pitot port, max(0, (v_r + omega x r)_x),
                read through the pressure noise as a pitot reads it (mean_pitot_speed)
    ax, ay, az  accelerometer: (1 + s) f + b, f the specific force at the IMU (needs nu_dot)

`Observer.initial_state` inverts the measured depth, attitude and rates into a plant state for
the multiple-shooting replay.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import VehicleParams
from lancelet_ros.sensors.imu import specific_force
from lancelet_ros.sensors.noise import spec_number, spec_vector
from lancelet_ros.sensors.pressure import port_depth, port_forward_flow

FITTED_CHANNELS = ('depth', 'roll', 'pitch', 'yaw', 'p', 'q', 'r', 'u', 'ax', 'ay', 'az')
WRAPPED = ('roll', 'pitch', 'yaw')       # residuals taken modulo 2 pi
ACCEL = ('ax', 'ay', 'az')
# the per-segment initial state in measurement terms (Observer.initial_state)
STATE_KEYS = ('depth', 'roll', 'pitch', 'yaw', 'u', 'v', 'w', 'p', 'q', 'r')
DEPTH_AT = ('cb', 'port')


def wrap(a: np.ndarray) -> np.ndarray:
    """Angles into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _error_model(sensors: dict, name: str, dim: int) -> tuple[np.ndarray, float]:
    spec = sensors.get(name) or {}
    if not isinstance(spec, dict):
        raise ValueError(f'sensors.{name}: must be a mapping')  # noqa: TRY004 (config)
    bias = spec_vector(spec, 'bias', name, dim, 0.0)
    scale = spec_number(spec, 'scale_error', name, 0.0, lo=-1.0, lo_open=True)
    return bias, scale


def _pitot_noise(sensors: dict) -> float:
    """Pa: the white noise of one sample of p_total - p_static (each port's noise density
    at its rate and its rounding), 0 without both ports."""
    var = 0.0
    for name in ('pitot_port', 'static_port'):
        spec = sensors.get(name)
        if not isinstance(spec, dict) or 'noise_density' not in spec or 'rate' not in spec:
            return 0.0
        sigma = spec_number(spec, 'noise_density', name) * math.sqrt(
            spec_number(spec, 'rate', name, lo=0.0, lo_open=True))
        var += sigma * sigma + spec_number(spec, 'resolution', name, 0.0) ** 2 / 12.0
    return math.sqrt(var)


# probabilists' Gauss-Hermite nodes and weights (sum 1) of the pitot noise's expectation
_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(32)
_GH_W = _GH_W / _GH_W.sum()


def mean_pitot_speed(u_forward: np.ndarray, rho: float, sigma: float) -> np.ndarray:
    """The pitot's expected reading E[sqrt(2 max(0, q + n) / rho)], q = rho max(u, 0)^2 / 2
    the dynamic pressure of the forward flow u, n ~ N(0, sigma^2) the pressure difference's
    noise (sigma 0: max(u, 0)). A pitot reads the rectified noise, not zero, at rest (about
    0.1 m/s for 30 Pa), so a model reading zero there would be wrong by that much whenever
    the vehicle idles or backs up."""
    u = np.maximum(np.asarray(u_forward, dtype=float), 0.0)
    if sigma <= 0.0:
        return u
    q = 0.5 * rho * u * u
    dp = np.maximum(q[..., None] + sigma * _GH_X, 0.0)
    return np.sqrt(2.0 / rho * dp) @ _GH_W


def pitot_speed_from_reading(reading: np.ndarray, rho: float, sigma: float) -> np.ndarray:
    """The forward water speed whose expected pitot reading (mean_pitot_speed) is `reading`:
    its inverse, 0 for readings at or below the rectified noise's."""
    r = np.asarray(reading, dtype=float)
    if sigma <= 0.0:
        return np.maximum(r, 0.0)
    top = max(float(np.nanmax(r, initial=0.0)), 1.0) + 1.0
    grid = np.linspace(0.0, top, 2001)
    return np.interp(r, mean_pitot_speed(grid, rho, sigma), grid)


@dataclass(frozen=True)
class Observer:
    """Channels of one vehicle's sensors; build with `Observer.from_params`."""
    gravity: float
    rho: float
    p_atm: float
    current: np.ndarray          # (3,) ENU, m/s
    r_static: np.ndarray         # (3,) body, m (the CB when the file has no static port)
    r_pitot: np.ndarray          # (3,)
    r_imu: np.ndarray            # (3,)
    gyro_bias: np.ndarray
    gyro_scale: float
    accel_bias: np.ndarray
    accel_scale: float
    static_bias: float           # Pa
    static_scale: float
    depth_at: str = 'cb'
    # Pa, white noise of one sample of p_total - p_static (both ports' noise and rounding):
    # at low speed it, not the flow, sets the pitot's reading (see mean_pitot_speed)
    pitot_noise: float = 0.0

    @classmethod
    def from_params(cls, params: VehicleParams, depth_at: str = 'cb') -> Observer:
        if depth_at not in DEPTH_AT:
            raise ValueError(f"depth_at must be 'cb' or 'port', got {depth_at!r}")
        s = params.sensors or {}

        def position(name: str) -> np.ndarray:
            spec = s.get(name) or {}
            return spec_vector(spec, 'position', name, 3, 0.0)
        gb, gs = _error_model(s, 'gyro', 3)
        ab, as_ = _error_model(s, 'accelerometer', 3)
        sb, ss = _error_model(s, 'static_port', 1)
        return cls(gravity=params.fluid.gravity, rho=params.fluid.density,
                   pitot_noise=_pitot_noise(s),
                   p_atm=params.environment.atmospheric_pressure,
                   current=np.asarray(params.environment.current, dtype=float),
                   r_static=position('static_port'), r_pitot=position('pitot_port'),
                   r_imu=position('accelerometer'), gyro_bias=gb, gyro_scale=gs,
                   accel_bias=ab, accel_scale=as_, static_bias=float(sb[0]),
                   static_scale=ss, depth_at=depth_at)

    # ---- forward: states -> channels --------------------------------------------------------

    def channels(self, X: np.ndarray, nu_dot: np.ndarray | None, names) -> dict:
        """{channel: (...,)} for states X (..., n_state) and body accelerations (..., 6)."""
        eta, nu = X[..., 0:7], X[..., 7:13]
        out = {}
        names = list(names)
        if any(n in names for n in ('roll', 'pitch', 'yaw')):
            e = Q.to_euler(eta[..., 3:7])
            for j, n in enumerate(('roll', 'pitch', 'yaw')):
                if n in names:
                    out[n] = e[..., j]
        for j, n in enumerate(('p', 'q', 'r')):
            if n in names:
                out[n] = (1.0 + self.gyro_scale) * nu[..., 3 + j] + self.gyro_bias[j]
        if 'depth' in names:
            out['depth'] = self.depth(eta)
        if 'u' in names:
            nu_r = nu
            if np.any(self.current != 0.0):
                v_c = Q.rotate_inverse(eta[..., 3:7], self.current)
                nu_r = np.concatenate([nu[..., :3] - v_c, nu[..., 3:]], axis=-1)
            out['u'] = mean_pitot_speed(port_forward_flow(nu_r, self.r_pitot), self.rho,
                                        self.pitot_noise)
        if any(n in names for n in ACCEL):
            if nu_dot is None:
                raise ValueError('the accelerometer channels need nu_dot')
            f = specific_force(eta, nu, nu_dot, self.gravity, self.r_imu)
            for j, n in enumerate(ACCEL):
                if n in names:
                    out[n] = (1.0 + self.accel_scale) * f[..., j] + self.accel_bias[j]
        return {n: out[n] for n in names}

    def packed(self) -> np.ndarray:
        """The constants of `channels_at_nb` (OBS_* below), one flat array."""
        c = np.zeros(OBS_N)
        c[OBS_G], c[OBS_RHO], c[OBS_PATM] = self.gravity, self.rho, self.p_atm
        c[OBS_CUR:OBS_CUR + 3] = self.current
        c[OBS_STATIC:OBS_STATIC + 3] = self.r_static
        c[OBS_PITOT:OBS_PITOT + 3] = self.r_pitot
        c[OBS_IMU:OBS_IMU + 3] = self.r_imu
        c[OBS_GB:OBS_GB + 3] = self.gyro_bias
        c[OBS_GS] = self.gyro_scale
        c[OBS_AB:OBS_AB + 3] = self.accel_bias
        c[OBS_AS], c[OBS_SB], c[OBS_SS] = self.accel_scale, self.static_bias, self.static_scale
        c[OBS_CB] = self.depth_at == 'cb'
        c[OBS_HAS_CUR] = bool(np.any(self.current != 0.0))
        c[OBS_HAS_IMU] = bool(np.any(self.r_imu))
        c[OBS_PITOT_NOISE] = self.pitot_noise
        return c

    def depth(self, eta: np.ndarray) -> np.ndarray:
        """The depth channel (m, down) of states eta (..., 7)."""
        d_port = port_depth(eta, self.r_static)
        rg = self.rho * self.gravity
        p = (1.0 + self.static_scale) * (self.p_atm + rg * np.maximum(d_port, 0.0)) \
            + self.static_bias
        d = (p - self.p_atm) / rg
        if self.depth_at == 'cb':
            d = d - (d_port + eta[..., 2])          # + (R r_p)_z: d_port = -(z + (R r_p)_z)
        return d

    # ---- inverse: measured values -> initial state ------------------------------------------

    def initial_state(self, values: np.ndarray, levels: np.ndarray) -> np.ndarray:
        """Plant states (n, 13 + n_thr) from rows of STATE_KEYS values in measurement terms
        (depth as the depth channel reads it, attitude, the gyro's rates as read, true u,
        v, w) and thruster levels (n, n_thr). Position x, y = 0."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        n = values.shape[0]
        x = np.zeros((n, 13 + levels.shape[1]))
        k = {name: j for j, name in enumerate(STATE_KEYS)}
        q = Q.from_euler(values[:, k['roll']], values[:, k['pitch']], values[:, k['yaw']])
        x[:, 3:7] = q
        rg = self.rho * self.gravity
        up = Q.rotate(q, self.r_static)[:, 2]
        d = values[:, k['depth']] - (up if self.depth_at == 'cb' else 0.0)
        # invert p = (1 + s)(p_atm + rho g d_port) + b read as (p - p_atm) / (rho g)
        d_port = ((d * rg + self.p_atm - self.static_bias) / (1.0 + self.static_scale)
                  - self.p_atm) / rg
        x[:, 2] = -(d_port + up)
        x[:, 7] = values[:, k['u']]
        x[:, 8] = values[:, k['v']]
        x[:, 9] = values[:, k['w']]
        for j, name in enumerate(('p', 'q', 'r')):
            x[:, 10 + j] = (values[:, k[name]] - self.gyro_bias[j]) / (1.0 + self.gyro_scale)
        x[:, 13:] = levels
        return x


# ---- the same channels compiled, at given samples of replayed segments ---------------------------

OBS_G, OBS_RHO, OBS_PATM, OBS_CUR, OBS_STATIC, OBS_PITOT, OBS_IMU = 0, 1, 2, 3, 6, 9, 12
OBS_GB, OBS_GS, OBS_AB, OBS_AS, OBS_SB, OBS_SS = 15, 18, 19, 22, 23, 24
OBS_CB, OBS_HAS_CUR, OBS_HAS_IMU, OBS_PITOT_NOISE = 25, 26, 27, 28
OBS_N = 29


@nb.njit(cache=True, error_model='numpy')
def _nu_dot_at(X, changed, dt, g, k, j):
    """Body acceleration j at sample k of segment g (Replay._nu_dot: second-order central
    differences, one-sided at the ends and forward where the command changes at the sample)."""
    last = X.shape[1] - 1
    c = 7 + j
    if k == 0 or (k <= last - 2 and changed[g, k]):
        return (-3.0 * X[g, k, c] + 4.0 * X[g, k + 1, c] - X[g, k + 2, c]) / (2.0 * dt)
    if k == last:
        return (3.0 * X[g, k, c] - 4.0 * X[g, k - 1, c] + X[g, k - 2, c]) / (2.0 * dt)
    return (X[g, k + 1, c] - X[g, k - 1, c]) / (2.0 * dt)


@nb.njit(cache=True, error_model='numpy')
def channels_at_nb(X, changed, dt, obs, codes, bounds, gi, ki, pos, out):
    """Observer.channels at samples (gi[n], ki[n]) of replayed segments X (n_seg, steps + 1,
    n_state) into out[pos[n]]: channel FITTED_CHANNELS[codes[i]] for n in bounds[i, 0] ..
    bounds[i, 1] - 1; obs: Observer.packed(); nu_dot as Replay._nu_dot (changed: (n_seg,
    steps + 1), where the command changes at the sample)."""
    rg = obs[OBS_RHO] * obs[OBS_G]
    for i in range(codes.shape[0]):
        code = codes[i]
        for n in range(bounds[i, 0], bounds[i, 1]):
            g, k, m = gi[n], ki[n], pos[n]
            x = X[g, k]
            qw, qx, qy, qz = x[3], x[4], x[5], x[6]
            if code <= 3:
                # depth, or the ZYX Euler angles of the normalised quaternion (to_euler)
                if code == 0:
                    R20 = 2 * (qx * qz - qw * qy)
                    R21 = 2 * (qy * qz + qw * qx)
                    R22 = 1 - 2 * (qx * qx + qy * qy)
                    rz = (R20 * obs[OBS_STATIC] + R21 * obs[OBS_STATIC + 1]
                          + R22 * obs[OBS_STATIC + 2])
                    d_port = -(x[2] + rz)
                    p = (1.0 + obs[OBS_SS]) * (obs[OBS_PATM] + rg * max(d_port, 0.0)) \
                        + obs[OBS_SB]
                    d = (p - obs[OBS_PATM]) / rg
                    if obs[OBS_CB] != 0.0:
                        d = d - (d_port + x[2])
                    out[m] = d
                    continue
                qn = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
                w, a, b, c = qw / qn, qx / qn, qy / qn, qz / qn
                if code == 1:
                    out[m] = np.arctan2(2 * (w * a + b * c), 1 - 2 * (a * a + b * b))
                elif code == 2:
                    out[m] = np.arcsin(min(max(2 * (w * b - a * c), -1.0), 1.0))
                else:
                    out[m] = np.arctan2(2 * (w * c + a * b), 1 - 2 * (b * b + c * c))
            elif code <= 6:
                j = code - 4
                out[m] = (1.0 + obs[OBS_GS]) * x[10 + j] + obs[OBS_GB + j]
            elif code == 7:
                # pitot: forward flow (v_r + omega x r_p)_x, v_r = v - R^T v_c
                ur = x[7]
                if obs[OBS_HAS_CUR] != 0.0:
                    R00 = 1 - 2 * (qy * qy + qz * qz)
                    R10 = 2 * (qx * qy + qw * qz)
                    R20 = 2 * (qx * qz - qw * qy)
                    ur = x[7] - (R00 * obs[OBS_CUR] + R10 * obs[OBS_CUR + 1]
                                 + R20 * obs[OBS_CUR + 2])
                rp1, rp2 = obs[OBS_PITOT + 1], obs[OBS_PITOT + 2]
                uf = max(ur + (x[11] * rp2 - x[12] * rp1), 0.0)
                sigma = obs[OBS_PITOT_NOISE]
                if sigma <= 0.0:
                    out[m] = uf
                else:
                    # read through the pressure noise (mean_pitot_speed, Gauss-Hermite)
                    rho = obs[OBS_RHO]
                    qd = 0.5 * rho * uf * uf
                    acc = 0.0
                    for j in range(_GH_X.shape[0]):
                        acc += np.sqrt(2.0 / rho * max(qd + sigma * _GH_X[j], 0.0)) * _GH_W[j]
                    out[m] = acc
            else:
                # accelerometer: f = v_dot + omega x v (+ alpha x r + omega x (omega x r))
                # + g R^T e_z, then its scale and bias
                j = code - 8
                p, q, r = x[10], x[11], x[12]
                u, v, ww = x[7], x[8], x[9]
                if j == 0:
                    a = _nu_dot_at(X, changed, dt, g, k, 0) + (q * ww - r * v)
                    up = 2 * (qx * qz - qw * qy)
                elif j == 1:
                    a = _nu_dot_at(X, changed, dt, g, k, 1) + (r * u - p * ww)
                    up = 2 * (qy * qz + qw * qx)
                else:
                    a = _nu_dot_at(X, changed, dt, g, k, 2) + (p * v - q * u)
                    up = 1 - 2 * (qx * qx + qy * qy)
                if obs[OBS_HAS_IMU] != 0.0:
                    r0, r1, r2 = obs[OBS_IMU], obs[OBS_IMU + 1], obs[OBS_IMU + 2]
                    al0 = _nu_dot_at(X, changed, dt, g, k, 3)
                    al1 = _nu_dot_at(X, changed, dt, g, k, 4)
                    al2 = _nu_dot_at(X, changed, dt, g, k, 5)
                    wr0, wr1, wr2 = q * r2 - r * r1, r * r0 - p * r2, p * r1 - q * r0
                    if j == 0:
                        a = a + (al1 * r2 - al2 * r1) + (q * wr2 - r * wr1)
                    elif j == 1:
                        a = a + (al2 * r0 - al0 * r2) + (r * wr0 - p * wr2)
                    else:
                        a = a + (al0 * r1 - al1 * r0) + (p * wr1 - q * wr0)
                f = a + obs[OBS_G] * up
                out[m] = (1.0 + obs[OBS_AS]) * f + obs[OBS_AB + j]


@nb.njit(cache=True, parallel=True, error_model='numpy')
def channels_rows_nb(X, changed, dt, obs, codes, bounds, gi, ki, pos, out):
    """channels_at_nb of many replays at once, in parallel: X[i] (n_seg, steps + 1,
    n_state) observed with obs[i] into out[i] (the same layout for every row)."""
    for i in nb.prange(X.shape[0]):
        channels_at_nb(X[i], changed, dt, obs[i], codes, bounds, gi, ki, pos, out[i])


@nb.njit(cache=True, error_model='numpy')
def initial_state_nb(values, levels, obs, out):
    """Observer.initial_state compiled: plant states out (n, 13 + n_thr) from rows of
    STATE_KEYS values in measurement terms and thruster levels (n, n_thr); obs:
    Observer.packed()."""
    rg = obs[OBS_RHO] * obs[OBS_G]
    for i in range(values.shape[0]):
        v = values[i]
        x = out[i]
        x[:] = 0.0
        # q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll) (quaternion.from_euler)
        cr, sr = np.cos(0.5 * v[1]), np.sin(0.5 * v[1])
        cp, sp = np.cos(0.5 * v[2]), np.sin(0.5 * v[2])
        cy, sy = np.cos(0.5 * v[3]), np.sin(0.5 * v[3])
        qw = cy * cp * cr + sy * sp * sr
        qx = cy * cp * sr - sy * sp * cr
        qy = cy * sp * cr + sy * cp * sr
        qz = sy * cp * cr - cy * sp * sr
        x[3], x[4], x[5], x[6] = qw, qx, qy, qz
        # the static port's height above the CB, (R r_p)_z
        up = (2 * (qx * qz - qw * qy) * obs[OBS_STATIC]
              + 2 * (qy * qz + qw * qx) * obs[OBS_STATIC + 1]
              + (1 - 2 * (qx * qx + qy * qy)) * obs[OBS_STATIC + 2])
        d = v[0] - up if obs[OBS_CB] != 0.0 else v[0] - 0.0
        d_port = ((d * rg + obs[OBS_PATM] - obs[OBS_SB]) / (1.0 + obs[OBS_SS])
                  - obs[OBS_PATM]) / rg
        x[2] = -(d_port + up)
        x[7], x[8], x[9] = v[4], v[5], v[6]
        for j in range(3):
            x[10 + j] = (v[7 + j] - obs[OBS_GB + j]) / (1.0 + obs[OBS_GS])
        for j in range(levels.shape[1]):
            x[13 + j] = levels[i, j]
