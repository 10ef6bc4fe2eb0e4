"""Sensor readings -> the measured channels of the trial CSV, and sensor-fault injection.

Channels (SI, DESIGN.md section 6): depth (m, down), roll, pitch, yaw (rad, ZYX), p, q, r
(rad/s), u (m/s through the water, >= 0), ax, ay, az (m/s^2, specific force), mx, my, mz (T),
p_static, p_pitot (Pa). `--inject sensor_bias:CHANNEL=V`, `sensor_gain:CHANNEL=K` and
`sensor_latency:CHANNEL=S` act on these names through `apply_channel_faults`.
"""
from __future__ import annotations

import math

import numpy as np

from lancelet_ros.model import quaternion as Q
from lancelet_ros.sensors.pressure import depth_from_static, speed_from_pitot

CHANNELS = ('depth', 'roll', 'pitch', 'yaw', 'p', 'q', 'r', 'u', 'ax', 'ay', 'az',
            'mx', 'my', 'mz', 'p_static', 'p_pitot')
ANGLE_CHANNELS = ('roll', 'yaw')       # wrapped into (-pi, pi]; pitch lives in [-pi/2, pi/2]


def hold(t: np.ndarray, t_k: np.ndarray, y_k: np.ndarray) -> np.ndarray:
    """Zero-order hold of readings (t_k, y_k) onto times t: the latest reading at or before t
    (the first reading before it arrives)."""
    i = np.searchsorted(t_k, np.asarray(t, dtype=float) + 1e-9, side='right') - 1
    return np.asarray(y_k)[np.clip(i, 0, len(t_k) - 1)]


def trial_channels(t: np.ndarray, readings: dict, suite, q_attitude: np.ndarray | None = None
                   ) -> dict[str, np.ndarray]:
    """Trial channels on the grid t from `SensorSuite.sample_batch` readings.

    The attitude channels come from `q_attitude` (N, 4) on the grid t (the estimator's output)
    when given, else from the stand-in attitude sensor. Depth and u use that attitude to remove
    the ports' offsets from the CB.
    """
    t = np.asarray(t, dtype=float)
    ch: dict[str, np.ndarray] = {}
    if q_attitude is None and 'attitude' in readings:
        q_attitude = hold(t, *readings['attitude'])
    if q_attitude is not None:
        q_attitude = np.asarray(q_attitude, dtype=float)
        e = Q.to_euler(q_attitude)
        ch['roll'], ch['pitch'], ch['yaw'] = e[:, 0], e[:, 1], e[:, 2]
    for name, keys in (('gyro', ('p', 'q', 'r')), ('accelerometer', ('ax', 'ay', 'az')),
                       ('magnetometer', ('mx', 'my', 'mz'))):
        if name in readings:
            y = hold(t, *readings[name])
            for j, k in enumerate(keys):
                ch[k] = y[:, j]
    if 'static_port' in readings:
        ps = hold(t, *readings['static_port'])
        sp = suite['static_port']
        ch['p_static'] = ps
        ch['depth'] = depth_from_static(ps, sp.p_atm, sp.rho, sp.gravity, q_attitude,
                                        sp.position if q_attitude is not None else None)
        if 'pitot_port' in readings:
            pt = hold(t, *readings['pitot_port'])
            pp = suite['pitot_port']
            ch['p_pitot'] = pt
            ch['u'] = speed_from_pitot(pt, ps, pp.rho, pp.gravity, q_attitude, pp.position,
                                       sp.position)
    return ch


def _check(kind: str, values: dict | None, channels: dict) -> dict:
    values = dict(values or {})
    for name, v in values.items():
        if name not in channels:
            raise ValueError(f'{kind}:{name}: no such channel '
                             f'(have: {", ".join(sorted(channels))})')
        if not math.isfinite(float(v)):
            raise ValueError(f'{kind}:{name}: must be finite, got {v!r}')
        if kind == 'sensor_latency' and float(v) < 0.0:
            raise ValueError(f'{kind}:{name}: must be >= 0 s, got {v!r}')
    return values


def apply_channel_faults(t: np.ndarray, channels: dict[str, np.ndarray],
                         bias: dict[str, float] | None = None,
                         gain: dict[str, float] | None = None,
                         latency: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    """Channels with sensor faults: y(t) = gain x(t - latency) + bias (new dict, inputs kept).

    Units are the channel's (bias), a factor (gain) and seconds (latency). Latency delays by
    linear interpolation, holding the first value until t0 + latency; roll and yaw are unwrapped
    before interpolating and wrapped after.
    """
    t = np.asarray(t, dtype=float)
    bias = _check('sensor_bias', bias, channels)
    gain = _check('sensor_gain', gain, channels)
    latency = _check('sensor_latency', latency, channels)
    out = {}
    for name, x in channels.items():
        y = np.asarray(x, dtype=float)
        if name in latency and latency[name] > 0.0:
            angle = name in ANGLE_CHANNELS
            yy = np.unwrap(y) if angle else y
            yy = np.interp(t - float(latency[name]), t, yy)
            y = (yy + np.pi) % (2 * np.pi) - np.pi if angle else yy
        y = float(gain.get(name, 1.0)) * y + float(bias.get(name, 0.0))
        if name in ANGLE_CHANNELS and (name in gain or name in bias):
            y = (y + np.pi) % (2 * np.pi) - np.pi
        out[name] = y
    return out
