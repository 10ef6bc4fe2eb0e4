"""The observation model: trial-CSV channels from simulated states, and back (thesis 4.1).

The channels are those `lancelet trial` writes (lancelet_ros.sensors.channels.trial_channels),
without their noise, through the sensors' own truth functions and the deterministic part of the
vehicle file's error model (turn-on bias and scale error; lancelet_ros.sensors.noise):

    depth       static port: p = (1 + s) (p_atm + rho g d_port) + b, read back as the depth of
                the CB (the port offset removed with the attitude, as trial_channels does) or,
                with depth_at='port', the depth of the port itself
    roll, pitch, yaw   ZYX Euler angles of the attitude
    p, q, r     gyro: (1 + s) omega + b
    u           pitot: the forward water speed at the pitot port, max(0, (v_r + omega x r)_x)
    ax, ay, az  accelerometer: (1 + s) f + b, f the specific force at the IMU (needs nu_dot)

`Observer.initial_state` inverts the measured depth, attitude and rates into a plant state for
the multiple-shooting replay.
"""
from __future__ import annotations

from dataclasses import dataclass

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
            out['u'] = np.maximum(port_forward_flow(nu_r, self.r_pitot), 0.0)
        if any(n in names for n in ACCEL):
            if nu_dot is None:
                raise ValueError('the accelerometer channels need nu_dot')
            f = specific_force(eta, nu, nu_dot, self.gravity, self.r_imu)
            for j, n in enumerate(ACCEL):
                if n in names:
                    out[n] = (1.0 + self.accel_scale) * f[..., j] + self.accel_bias[j]
        return {n: out[n] for n in names}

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
