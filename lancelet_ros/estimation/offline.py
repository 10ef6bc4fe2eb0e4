"""The onboard attitude estimator run over a trial's sensor readings (no ROS).

`lancelet trial` uses it so that the trial CSV's roll, pitch and yaw come from the same
estimator, with the same default settings, as estimator_node's `imu/data`; `lancelet bench
estimator` scores it. `aided_attitude` is estimator_node's path sample by sample:
- the static and pitot pressures through DepthFilter and PitotSpeed, each with the attitude
  estimate of its time, once the attitude is initialised (the static port's offset from the
  CB is removed with it);
- the commanded duties through estimation.surge.SurgeModel (signed speed u and u_dot);
- each IMU sample through ComplementaryFilter.update with that speed, the depth rate and the
  surge acceleration (complementary module doc, "aiding"); a depth or speed older than
  `pressure_timeout` is not used, nor a pitot speed not yet `settled` (its first sample's
  noise, ~0.2 m/s at rest, would pass the surge observer's floor and set a false speed: a
  false centripetal r u in a turn in place), as the node does.
Only readings and commands the onboard software has: no truth.
"""
from __future__ import annotations

import math
import time

import numpy as np

from lancelet_ros.estimation.complementary import ComplementaryFilter
from lancelet_ros.estimation.depth import DepthFilter, PitotSpeed
from lancelet_ros.estimation.surge import SurgeModel
from lancelet_ros.model.params import VehicleParams

PRESSURE_TIMEOUT = 0.5     # s: estimator_node's `pressure_timeout` default


def aided_attitude(params: VehicleParams, t: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
                   mag: np.ndarray, dt: float | np.ndarray, t_p: np.ndarray | None = None,
                   p_static: np.ndarray | None = None, p_total: np.ndarray | None = None,
                   cmd: np.ndarray | None = None, pressure_timeout: float = PRESSURE_TIMEOUT,
                   sensors: dict | None = None, **settings) -> tuple[np.ndarray, dict]:
    """Attitude (N, 4) body -> ENU at the IMU samples, and the aiding values used.

    t, gyro, accel, mag (N, 3; NaN rows: no magnetometer sample), dt (s, scalar or (N,)): the
    IMU samples; t_p, p_static, p_total (M,): the ports' samples (Pa, absolute; None: no
    speed or depth aiding); cmd (N, thrusters): the duties in force over the interval that
    ends at each IMU sample, a NaN row where none is (the node's duties not received yet, or
    stale: the surge model's pumps stop, and the sample gets the pitot speed and no surge
    acceleration); None: no surge model, the pitot speed alone. `sensors` (default
    params.sensors) gives the ports' specs; `settings` go to the filter. -> (q, {'speed',
    'depth_rate', 'surge_accel': (N,) each, NaN where not given; 'surge_us': the surge
    model's time per sample, us}).
    """
    spec = params.sensors if sensors is None else sensors
    settings.setdefault('gravity', params.fluid.gravity)
    settings.setdefault('mag_reference', params.environment.magnetic_field)
    f = ComplementaryFilter(**settings)
    n = len(t)
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (n,)).tolist()
    depth = pitot = None
    if t_p is not None and 'static_port' in spec:
        depth = DepthFilter.from_spec(spec['static_port'], params.environment, params.fluid)
        if 'pitot_port' in spec:
            pitot = PitotSpeed(params.fluid.density, params.fluid.gravity,
                               spec['pitot_port']['position'], spec['static_port']['position'])
        t_p, p_s, p_t = np.asarray(t_p).tolist(), np.asarray(p_static).tolist(), \
            np.asarray(p_total).tolist()
    surge = duties = zeros = None
    if cmd is not None:
        surge = SurgeModel(params)
        duties = np.asarray(cmd, dtype=float)[:, :surge.n].tolist()
        zeros = [0.0] * surge.n
    tt = np.asarray(t, dtype=float).tolist()
    g, a, m = (np.asarray(x, dtype=float).tolist() for x in (gyro, accel, mag))
    q_out = np.empty((n, 4))
    aid = {k: np.full(n, np.nan) for k in ('speed', 'depth_rate', 'surge_accel')}
    j, n_p, t_depth, t_pitot, surge_s = 0, (len(t_p) if depth is not None else 0), None, \
        None, 0.0
    isnan, nan = math.isnan, math.nan
    for i in range(n):
        ti = tt[i]
        while j < n_p and t_p[j] <= ti + 1e-9:
            # estimator_node.static_callback / _pair_pressures: both wait for the attitude
            if f.initialised:
                q = f.q
                depth.update(p_s[j], 0.0 if t_depth is None else t_p[j] - t_depth, q)
                t_depth = t_p[j]
                if pitot is not None:
                    pitot.update(p_t[j], p_s[j], 0.0 if t_pitot is None else t_p[j] - t_pitot,
                                 q)
                    t_pitot = t_p[j]
            j += 1
        u = w = ud = nan
        if pitot is not None and t_pitot is not None and ti - t_pitot <= pressure_timeout \
                and pitot.settled:
            u = pitot.u
        if depth is not None and depth.initialised and t_depth is not None and \
                ti - t_depth <= pressure_timeout:
            w = depth.depth_rate
        mi = m[i]
        mag_i = None if isnan(mi[0]) else mi
        if surge is not None and f.initialised:
            t0 = time.perf_counter()
            row = duties[i]
            known = not isnan(row[0])
            surge.set_duty(row if known else zeros)
            u_s, ud_s = surge.update(u, dts[i], f.up_in_body()[0])
            if known:
                u, ud = u_s, ud_s
            surge_s += time.perf_counter() - t0
        if not f.initialised:
            q_out[i] = f.update_floats(g[i], a[i], mag_i, 0.0)
        else:
            aid['speed'][i], aid['depth_rate'][i], aid['surge_accel'][i] = u, w, ud
            # None, not NaN, for what is not known (a NaN counts as a rejected value)
            q_out[i] = f.update_floats(g[i], a[i], mag_i, dts[i], None if isnan(u) else u,
                                       None if isnan(w) else w, None if isnan(ud) else ud)
    aid['surge_us'] = surge_s / max(n, 1) * 1e6
    return q_out, aid


def estimate_attitude(readings: dict, params: VehicleParams, cmd: tuple | None = None,
                      **settings) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), q (N, 4) body -> ENU) at the IMU's sample times, by `aided_attitude`.

    `readings` is `SensorSuite.sample_batch` output: {'gyro': (t, y), 'accelerometer': (t, y),
    'magnetometer': (t, y), 'static_port': (t, p), 'pitot_port': (t, p), ...}; the gyro and
    accelerometer share their sample times (one IMU), the latest magnetometer sample is held
    (estimator_node's `mag_timeout`, 0.5 s). `cmd` = (t_cmd (K,), duty (K, thrusters)): the
    duties commanded from each t_cmd on (None: no surge model).
    """
    t, gyro = readings['gyro']
    t_a, accel = readings['accelerometer']
    if len(t_a) != len(t) or not np.allclose(t_a, t, atol=1e-9):
        raise ValueError('gyro and accelerometer must share their sample times (one IMU)')
    mag = np.full((len(t), 3), np.nan)
    if 'magnetometer' in readings:
        t_m, y_m = readings['magnetometer']
        i = np.searchsorted(t_m, t + 1e-9, side='right') - 1
        ok = (i >= 0) & (t - t_m[np.maximum(i, 0)] <= 0.5)
        mag[ok] = y_m[i[ok]]
    dt = np.diff(t, prepend=t[0] - (t[1] - t[0] if len(t) > 1 else 0.01))
    t_p = p_s = p_t = None
    if 'static_port' in readings and 'pitot_port' in readings:
        t_p, p_s = readings['static_port']
        t_t, p_t = readings['pitot_port']
        if len(t_t) != len(t_p) or not np.allclose(t_t, t_p, atol=1e-9):
            raise ValueError('the static and pitot ports must share their sample times')
    duty = None
    if cmd is not None:
        t_c, u_c = cmd
        # the duties in force over the interval that ends at each IMU sample
        k = np.clip(np.searchsorted(t_c, t - dt + 1e-9, side='right') - 1, 0, len(t_c) - 1)
        duty = np.asarray(u_c, dtype=float)[k]
    q, _ = aided_attitude(params, t, gyro, accel, mag, dt, t_p, p_s, p_t, duty, **settings)
    return t, q
