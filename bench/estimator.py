"""Attitude estimators on identical synthetic IMU data from the thesis manoeuvres.

`lancelet bench estimator [--seed N] [--repeats K] [--rate HZ]` runs this project's
complementary filter (`lancelet`), ahrs' Complementary and Madgwick filters and imufusion's Ahrs
on the same readings, made by lancelet_ros.sensors with the default MEMS noise of
lancelet_4jet.yaml from a kinematic trajectory (`synthetic_trajectory`: rest, surge accelerate
and decelerate, turn in place 180 degrees, pitch in place to vertical and back, a dive, with a
small roll and pitch sway throughout). Swap that one function for plant trajectories later.

Frames, so that the comparison is fair: body FLU, earth ENU here. ahrs' filters work in an
earth frame with z up and x along the horizontal magnetic field, i.e. NWU for this field (their
tilt reference is +g on z at rest, which our accelerometer reads; Madgwick's field reference is
[bx, 0, bz]); their quaternions are body -> NWU and are turned into ENU by a +90 degree yaw.
imufusion runs in its ENU convention directly, with gyro in deg/s and accelerometer in g.
Each peer gets its gains tuned on another seed (values below) and, where it accepts one, the same
initial attitude from the first accelerometer and magnetometer sample as ours (TRIAD).

Errors: the error rotation q_true^-1 (x) q_est. Where |pitch| < 60 degrees it is reported as
wrapped ZYX Euler differences; near vertical, where Euler angles are singular, as the error
rotation's components in body axes (x for roll, y for pitch, z for yaw). RMS over every sample
after the first `settle` seconds (all filters initialise there). `us_per_update` is wall time per
sample through each filter's per-sample Python API (ahrs' Complementary has only a batch API).
"""
from __future__ import annotations

import math
import time

import numpy as np
import yaml

from lancelet_ros.estimation.complementary import ComplementaryFilter, initial_attitude
from lancelet_ros.model import quaternion as Q
from lancelet_ros.paths import vehicle_path
from lancelet_ros.sensors import SensorSuite

# NWU -> ENU: a +90 degree rotation about the common z axis
Q_ENU_FROM_NWU = Q.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)

# peers' settings: the lowest sum of roll, pitch and yaw RMS in a grid search on seed 1000
# (the bench's default seeds are 0, 1, 2); lancelet's defaults were chosen the same way
MADGWICK_GAIN = 0.007                  # tried 0.003 .. 0.041 (ahrs' MARG default)
AHRS_COMPLEMENTARY_GAIN = 0.9          # tried 0.9 .. 0.998
IMUFUSION = {'gain': 0.5, 'acceleration_rejection': 5.0,   # gain 0.05 .. 2, rejection 2 .. 20
             'magnetic_rejection': 10.0}
SETTLE = 2.0     # s


def add_arguments(parser) -> None:
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--repeats', type=int, default=3,
                        help='noise realisations averaged (RMS over all), default 3')
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle file for the '
                        'sensor specs (default lancelet_4jet)')


def _smooth(t: np.ndarray, t0: float, t1: float):
    """Minimum-jerk step 0 -> 1 over [t0, t1]: value, first and second derivative."""
    T = t1 - t0
    x = np.clip((t - t0) / T, 0.0, 1.0)
    s = x ** 3 * (10 - 15 * x + 6 * x * x)
    ds = 30 * x * x * (1 - x) ** 2 / T
    dds = 60 * x * (1 - x) * (1 - 2 * x) / T ** 2
    inside = (t > t0) & (t < t1)
    return s, np.where(inside, ds, 0.0), np.where(inside, dds, 0.0)


# (start, end, body axis, angle rad) of the single-axis attitude manoeuvres, and
# (start, end, speed change m/s) of the surge-speed changes
ROTATIONS = [(23.0, 33.0, 2, math.pi),              # turn in place 180 degrees
             (36.0, 42.0, 1, -math.pi / 2),         # pitch in place, nose up to vertical
             (47.0, 53.0, 1, math.pi / 2),          # and back
             (56.0, 59.0, 1, math.radians(30.0)),   # dive: nose down 30 degrees
             (70.0, 73.0, 1, -math.radians(30.0))]  # level off
SPEED = [(5.0, 9.0, 1.0), (17.0, 20.0, -1.0),       # surge: accelerate, decelerate
         (56.0, 60.0, 0.6), (70.0, 74.0, -0.6)]     # dive
SEGMENTS = {'rest': (0.0, 5.0), 'surge': (5.0, 23.0), 'turn_in_place': (23.0, 36.0),
            'pitch_in_place': (36.0, 56.0), 'dive': (56.0, 78.0)}
DURATION = 78.0


def synthetic_trajectory(rate: float = 100.0, yaw0: float = 0.3) -> dict:
    """True motion on a `rate` Hz grid: t, eta (N, 7), nu, nu_r, nu_dot (N, 6).

    Built kinematically: body-axis rotations with minimum-jerk angle profiles, times a sway of
    2 degrees in roll and 1 in pitch; surge speed along body x. Rates and accelerations are
    analytic (angular acceleration by differentiating the rate).
    """
    t = np.arange(0.0, DURATION, 1.0 / rate)
    n = t.size
    q_main = np.tile(Q.from_axis_angle([0, 0, 1.0], yaw0), (n, 1))
    w_main = np.zeros((n, 3))
    for t0, t1, axis, angle in ROTATIONS:
        s, ds, _ = _smooth(t, t0, t1)
        e = np.zeros(3)
        e[axis] = 1.0
        q_main = Q.multiply(q_main, Q.from_axis_angle(e, angle * s))
        w_main[:, axis] += angle * ds
    # sway: q = q_main (x) q_x(phi) (x) q_y(theta)
    phi = math.radians(2.0) * np.sin(2 * np.pi * t / 3.1)
    dphi = math.radians(2.0) * 2 * np.pi / 3.1 * np.cos(2 * np.pi * t / 3.1)
    th = math.radians(1.0) * np.sin(2 * np.pi * t / 4.3 + 1.0)
    dth = math.radians(1.0) * 2 * np.pi / 4.3 * np.cos(2 * np.pi * t / 4.3 + 1.0)
    qx = Q.from_axis_angle([1.0, 0, 0], phi)
    qy = Q.from_axis_angle([0, 1.0, 0], th)
    qb = Q.multiply(qx, qy)
    w_b = Q.rotate_inverse(qy, np.column_stack([dphi, 0 * t, 0 * t])) + np.column_stack(
        [0 * t, dth, 0 * t])
    q = Q.normalize(Q.multiply(q_main, qb))
    omega = Q.rotate_inverse(qb, w_main) + w_b
    u = np.zeros(n)
    du = np.zeros(n)
    for t0, t1, dv in SPEED:
        s, ds, _ = _smooth(t, t0, t1)
        u += dv * s
        du += dv * ds
    v = np.column_stack([u, 0 * t, 0 * t])
    pos = np.zeros((n, 3))
    vel_enu = Q.rotate(q, v)
    pos[1:] = np.cumsum(0.5 * (vel_enu[1:] + vel_enu[:-1]) / rate, axis=0)
    pos[:, 2] -= 1.0                                   # start 1 m deep
    eta = np.column_stack([pos, q])
    nu = np.column_stack([v, omega])
    alpha = np.gradient(omega, t, axis=0)
    nu_dot = np.column_stack([du, 0 * t, 0 * t, alpha])
    return {'t': t, 'eta': eta, 'nu': nu, 'nu_r': nu.copy(), 'nu_dot': nu_dot}


def imu_readings(traj: dict, vehicle: dict, seed: int) -> dict:
    """Gyro, accelerometer and magnetometer on the IMU's grid (the magnetometer held between
    its own samples), as the sensor board would deliver them."""
    suite = SensorSuite.from_spec(vehicle['sensors'], vehicle['environment'], vehicle['fluid'],
                                  seed)
    sub = {k: suite.sensors[k] for k in ('gyro', 'accelerometer', 'magnetometer')}
    board = SensorSuite(sub)
    r = board.sample_batch(traj['t'], traj['eta'], traj['nu_r'], traj['nu'], traj['nu_dot'])
    tg, gyro = r['gyro']
    ta, accel = r['accelerometer']
    if not np.array_equal(tg, ta):
        raise ValueError('bench: gyro and accelerometer must share a rate')
    tm, mag = r['magnetometer']
    i = np.clip(np.searchsorted(tm, tg + 1e-9, side='right') - 1, 0, len(tm) - 1)
    idx = np.searchsorted(traj['t'], tg)
    return {'t': tg, 'gyro': gyro, 'accel': accel, 'mag': mag[i],
            'q_true': traj['eta'][idx, 3:7], 'dt': 1.0 / suite['gyro'].rate,
            'g': float(vehicle['fluid']['gravity']),
            'B': np.asarray(vehicle['environment']['magnetic_field'], dtype=float)}


def attitude_errors(q_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw errors (rad): wrapped Euler differences where |pitch| < 60 deg,
    the body-axes error rotation components near vertical."""
    e_true, e_est = Q.to_euler(q_true), Q.to_euler(q_est)
    d = (e_est - e_true + np.pi) % (2 * np.pi) - np.pi
    body = Q.to_rotvec(Q.multiply(Q.conjugate(q_true), q_est))
    vertical = np.abs(e_true[:, 1]) >= math.radians(60.0)
    return np.where(vertical[:, None], body, d)


def _initial_q(data: dict) -> np.ndarray:
    return initial_attitude(data['accel'][0], data['mag'][0], data['B'])


def run_lancelet(data: dict) -> tuple[np.ndarray, float]:
    f = ComplementaryFilter(gravity=data['g'], mag_reference=data['B'])
    q = f.update_batch(data['gyro'], data['accel'], data['mag'], data['dt'])
    # per-sample API timing (the node's path), compiled step
    f2 = ComplementaryFilter(gravity=data['g'], mag_reference=data['B'])
    g, a, m, dt = data['gyro'], data['accel'], data['mag'], data['dt']
    n = min(2000, len(g))
    t0 = time.perf_counter()
    for i in range(n):
        f2.update(g[i], a[i], m[i], dt)
    return q, (time.perf_counter() - t0) / n * 1e6


def run_madgwick(data: dict, gain: float = MADGWICK_GAIN) -> tuple[np.ndarray, float]:
    from ahrs.filters import Madgwick
    f = Madgwick(frequency=1.0 / data['dt'], gain=gain)
    q_nwu = Q.multiply(Q.conjugate(Q_ENU_FROM_NWU), _initial_q(data))
    g, a, m = data['gyro'], data['accel'], data['mag']
    out = np.empty((len(g), 4))
    out[0] = q_nwu
    t0 = time.perf_counter()
    for i in range(1, len(g)):
        out[i] = f.updateMARG(out[i - 1], gyr=g[i], acc=a[i], mag=m[i])
    us = (time.perf_counter() - t0) / (len(g) - 1) * 1e6
    return Q.multiply(Q_ENU_FROM_NWU, out), us


def run_ahrs_complementary(data: dict, gain: float = AHRS_COMPLEMENTARY_GAIN
                           ) -> tuple[np.ndarray, float]:
    from ahrs.filters import Complementary
    w0 = Q.to_euler(Q.multiply(Q.conjugate(Q_ENU_FROM_NWU), _initial_q(data)))
    t0 = time.perf_counter()
    f = Complementary(gyr=data['gyro'], acc=data['accel'], mag=data['mag'],
                      frequency=1.0 / data['dt'], gain=gain, w0=w0)
    us = (time.perf_counter() - t0) / len(data['gyro']) * 1e6
    return Q.multiply(Q_ENU_FROM_NWU, f.Q), us


def run_imufusion(data: dict, gain: float = IMUFUSION['gain'],
                  acceleration_rejection: float = IMUFUSION['acceleration_rejection'],
                  magnetic_rejection: float = IMUFUSION['magnetic_rejection']
                  ) -> tuple[np.ndarray, float]:
    import imufusion
    rate = 1.0 / data['dt']
    ahrs = imufusion.Ahrs()
    settings = imufusion.AhrsSettings(
        sample_rate=rate, gain=gain, gyroscope_range=2000.0,
        acceleration_rejection=acceleration_rejection, magnetic_rejection=magnetic_rejection,
        rejection_timeout=5.0 * rate)           # samples
    # imufusion 1.3.3's constructor ignores `convention=`: set it through the property
    settings.convention = imufusion.CONVENTION_ENU
    if settings.convention != imufusion.CONVENTION_ENU:
        raise RuntimeError('bench: could not put imufusion in its ENU convention')
    ahrs.set_settings(settings)
    bias = imufusion.Bias()
    bias.set_settings(imufusion.BiasSettings(sample_rate=rate))
    g = np.rad2deg(data['gyro'])
    a = data['accel'] / data['g']
    m = data['mag'] * 1e6                     # uT, any unit works
    out = np.empty((len(g), 4))
    t0 = time.perf_counter()
    for i in range(len(g)):
        gi = bias.update(g[i])
        ahrs.update(gi, a[i], m[i])
        out[i] = ahrs.get_quaternion()
    us = (time.perf_counter() - t0) / len(g) * 1e6
    return Q.normalize(out), us


FILTERS = {'lancelet': run_lancelet, 'ahrs_complementary': run_ahrs_complementary,
           'ahrs_madgwick': run_madgwick, 'imufusion': run_imufusion}


def load_vehicle_dict(name: str) -> dict:
    with open(vehicle_path(name)) as f:
        return yaml.safe_load(f)


def run(args) -> dict:
    vehicle = load_vehicle_dict(getattr(args, 'vehicle', 'lancelet_4jet'))
    repeats = int(getattr(args, 'repeats', 3))
    if repeats < 1:
        raise ValueError(f'--repeats must be >= 1, got {repeats}')
    traj = synthetic_trajectory()
    errs: dict[str, list] = {k: [] for k in FILTERS}
    us: dict[str, list] = {k: [] for k in FILTERS}
    for k in range(repeats):
        data = imu_readings(traj, vehicle, int(args.seed) + k)
        keep = data['t'] >= SETTLE
        for name, fn in FILTERS.items():
            q, t_us = fn(data)
            errs[name].append(attitude_errors(data['q_true'][keep], q[keep]))
            us[name].append(t_us)
        seg_t = data['t'][keep]
    out = {}
    for name in FILTERS:
        e = np.degrees(np.concatenate(errs[name]))
        rms = np.sqrt(np.mean(e * e, axis=0))
        tt = np.tile(seg_t, repeats)
        per = {}
        for seg, (a, b) in SEGMENTS.items():
            sel = (tt >= a) & (tt < b)
            if np.any(sel):
                per[seg] = [round(float(x), 3) for x in np.sqrt(np.mean(e[sel] ** 2, axis=0))]
        out[name] = {'rms_roll_deg': round(float(rms[0]), 4),
                     'rms_pitch_deg': round(float(rms[1]), 4),
                     'rms_yaw_deg': round(float(rms[2]), 4),
                     'max_abs_error_deg': round(float(np.abs(e).max()), 3),
                     'rms_by_manoeuvre_deg': per,
                     'us_per_update': round(float(np.median(us[name])), 2)}
    return {'filters': out,
            'data': {'duration_s': DURATION, 'imu_rate_hz': 1.0 / data['dt'],
                     'repeats': repeats, 'seed': int(args.seed), 'settle_s': SETTLE,
                     'vehicle': vehicle.get('name', '?')}}
