"""Attitude estimators on identical synthetic IMU data from the thesis manoeuvres.

`lancelet bench estimator [--seed N] [--repeats K] [--trajectories A,B,..] [--turn-on-bias
file|drawn]` runs this project's complementary filter, ahrs' Complementary and Madgwick filters
and imufusion's Ahrs on the same readings, made by lancelet_ros.sensors with the default MEMS
noise of lancelet_4jet.yaml from several true trajectories (TRAJECTORIES). Two rows are ours:
- `lancelet`: the estimator node's path, sample by sample (`aided_run`): the static and pitot
  pressures through DepthFilter and PitotSpeed with the attitude estimate of their time, the
  commanded duties (plant trajectories) through estimation.surge.SurgeModel, and each IMU
  sample through ComplementaryFilter.update with the speed, depth rate and surge
  acceleration. Only readings and commands the onboard software has: no truth;
- `lancelet_imu`: the same filter on the IMU alone, the peers' inputs.
The trajectories:
- `synthetic`: kinematic (`synthetic_trajectory`): rest, surge accelerate and decelerate, turn
  in place 180 degrees, pitch in place to vertical and back, a dive, with a small roll and
  pitch sway throughout. Smooth, single-axis, starts with 5 s at rest;
- `mission`: the plant (`lancelet_ros.trials.runner.run_trial`) flying the default mission
  (config/missions/default.yaml) through the main control loop (control.main_control), closed
  over the true state: what `lancelet sim` flies, from the surface, moving from the first
  second (sustained pitch while diving, sustained accelerations, long turns, thrust lag);
- `surge`, `turn_in_place`, `pitch_in_place`, `dive`, `zigzag`: the plant on the built-in
  open-loop field-trial manoeuvres (control.maneuvers), each starting at rest at 2 m.
The plant trajectories come from the 100 Hz truth log; their body accelerations nu_dot are
central differences of nu (the thrust lags make nu smooth, so this is exact to ~1e-4 m/s^2).
The headline RMS pools every sample of every trajectory (and repeat), `plant` every sample of
the plant-flown ones; `by_trajectory` breaks it down.

Turn-on biases: `file` (default) gives every repeat the vehicle file's gyro, accelerometer and
magnetometer biases; `drawn` draws them for each repeat (a power cycle), N(0, |file value|)
per axis (`turn_on_biases`). With fixed biases a filter can be lucky: an unlearnt gyro bias
whose drift happens to offset an accelerometer bias's tilt is rewarded on every repeat.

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
after the first `settle` seconds of each trajectory (all filters initialise there).
`us_per_update` is wall time per sample through each filter's per-sample Python API (ahrs'
Complementary has only a batch API); `surge_model_us_per_update` is the aiding's surge model.
"""
from __future__ import annotations

import copy
import math
import time

import numpy as np
import yaml

from lancelet_ros.control.maneuvers import Maneuver
from lancelet_ros.errors import CommandError
from lancelet_ros.estimation.complementary import ComplementaryFilter, initial_attitude
from lancelet_ros.estimation.offline import aided_attitude
from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import vehicle_from_dict
from lancelet_ros.paths import vehicle_path
from lancelet_ros.sensors import SensorSuite
from lancelet_ros.trials.metrics import attitude_errors
from lancelet_ros.trials.trial_csv import CMD_PREFIX

# NWU -> ENU: a +90 degree rotation about the common z axis
Q_ENU_FROM_NWU = Q.from_axis_angle([0.0, 0.0, 1.0], math.pi / 2)

# peers' settings: the lowest sum of roll, pitch and yaw RMS pooled over the plant-flown
# trajectories in a grid search on seeds 1000.. (the bench's default seeds are 0, 1, 2), with
# the file's turn-on biases (seeds 1000-1002) and drawn ones (1000-1007): the same optimum in
# both; lancelet's defaults were chosen the same way
MADGWICK_GAIN = 0.007                  # tried 0.003 .. 0.041 (ahrs' MARG default)
AHRS_COMPLEMENTARY_GAIN = 0.9          # tried 0.9 .. 0.998
IMUFUSION = {'gain': 2.0, 'acceleration_rejection': 2.0,   # gain 0.05 .. 8, rejection 2 .. 20
             'magnetic_rejection': 10.0}
SETTLE = 2.0     # s
_BIAS_STREAM = 0xB1A5          # the turn-on bias draws' own random stream (with the seed)


def add_arguments(parser) -> None:
    parser.add_argument('--seed', type=int, default=0, help='sensor noise seed (default 0)')
    parser.add_argument('--repeats', type=int, default=3,
                        help='noise realisations averaged (RMS over all), default 3')
    parser.add_argument('--vehicle', default='lancelet_4jet', help='vehicle file for the '
                        'sensor specs and the plant (default lancelet_4jet)')
    parser.add_argument('--trajectories', default=','.join(TRAJECTORIES),
                        help=f'comma-separated subset of {", ".join(TRAJECTORIES)} '
                        '(default: all)')
    parser.add_argument('--turn-on-bias', choices=('file', 'drawn'), default='file',
                        help="IMU turn-on biases: the vehicle file's values in every repeat "
                        "(default), or drawn for each repeat (power cycle) with the file's "
                        'values as their spread')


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


class _MissionManeuver(Maneuver):
    """The main control loop flying a mission, as a run_trial manoeuvre (closed over the true
    state, which run_trial hands it as the estimate)."""

    name = 'mission'
    initial_depth = 0.0            # lancelet sim starts at the surface

    def __init__(self, params, mission: str = 'default', duration: float = 400.0):
        from lancelet_ros.control.main_control import MainControl
        from lancelet_ros.control.mission import load_mission
        self.control = MainControl(params, load_mission(mission, params=params))
        super().__init__(params, duration)

    def __call__(self, t: float, est) -> np.ndarray:
        duty, _, status = self.control.update(t, est)
        self._enter(t, status.segment or status.mode)
        self.done = status.mode in ('done', 'aborted', 'failsafe')
        return duty


def plant_trajectory(name: str, vehicle: str = 'lancelet_4jet', seed: int = 0) -> dict:
    """True motion of the plant (run_trial, 100 Hz) on a built-in manoeuvre or 'mission' (the
    default mission through the main control loop): the keys of synthetic_trajectory and
    `cmd` (N, actuators), the commanded duties."""
    from lancelet_ros.model.params import load_vehicle
    from lancelet_ros.trials.runner import run_trial
    params = load_vehicle(vehicle)
    man = _MissionManeuver(params) if name == 'mission' else name
    result = run_trial(params, man, seed=seed, rate=100.0)
    tr = result.truth
    t = tr['t']
    q = Q.normalize(np.column_stack([tr['qw'], tr['qx'], tr['qy'], tr['qz']]))
    eta = np.column_stack([tr['x'], tr['y'], tr['z'], q])
    nu = np.column_stack([tr[c] for c in ('u', 'v', 'w', 'p', 'q', 'r')])
    nu_dot = np.gradient(nu, t, axis=0)
    # the duties applied from each truth sample on (the trial log shares the truth's grid)
    cmd = np.column_stack([result.trial[CMD_PREFIX + a] for a in params.actuators])
    return {'t': t, 'eta': eta, 'nu': nu, 'nu_r': nu.copy(), 'nu_dot': nu_dot, 'cmd': cmd}


PLANT_TRAJECTORIES = ('mission', 'surge', 'turn_in_place', 'pitch_in_place', 'dive', 'zigzag')
TRAJECTORIES = ('synthetic',) + PLANT_TRAJECTORIES


def trajectory(name: str, vehicle: str = 'lancelet_4jet') -> dict:
    """One of TRAJECTORIES by name."""
    if name == 'synthetic':
        return synthetic_trajectory()
    if name in PLANT_TRAJECTORIES:
        return plant_trajectory(name, vehicle)
    raise CommandError(f'--trajectories: unknown trajectory {name!r}; known: '
                       f'{", ".join(TRAJECTORIES)}')


def turn_on_biases(vehicle: dict, seed: int) -> dict:
    """A copy of the vehicle file whose gyro, accelerometer and magnetometer turn-on biases are
    drawn for one power cycle: each axis N(0, |file value|) (the file's value taken as the
    datasheet's 1-sigma spread), from a stream of its own (the noise streams are unchanged)."""
    v = copy.deepcopy(vehicle)
    rng = np.random.default_rng([int(seed), _BIAS_STREAM])
    for name in ('gyro', 'accelerometer', 'magnetometer'):
        spec = v['sensors'][name]
        b = np.abs(np.broadcast_to(np.asarray(spec.get('bias', 0.0), dtype=float), (3,)))
        spec['bias'] = (rng.standard_normal(3) * b).tolist()
    return v


def imu_readings(traj: dict, vehicle: dict, seed: int) -> dict:
    """Gyro, accelerometer and magnetometer on the IMU's grid (the magnetometer held between
    its own samples), as the sensor board would deliver them; the static and pitot pressures
    at their own times (`t_p`, `p_static`, `p_total`) and, for a plant trajectory, the duties
    in force over the interval that ends at each IMU sample (`cmd`, what the estimator knows
    when the sample arrives: the control loop answers each sample after it)."""
    suite = SensorSuite.from_spec(vehicle['sensors'], vehicle['environment'], vehicle['fluid'],
                                  seed)
    names = ('gyro', 'accelerometer', 'magnetometer', 'static_port', 'pitot_port')
    board = SensorSuite({k: suite.sensors[k] for k in names if k in suite.sensors})
    r = board.sample_batch(traj['t'], traj['eta'], traj['nu_r'], traj['nu'], traj['nu_dot'])
    tg, gyro = r['gyro']
    ta, accel = r['accelerometer']
    if not np.array_equal(tg, ta):
        raise ValueError('bench: gyro and accelerometer must share a rate')
    tm, mag = r['magnetometer']
    i = np.clip(np.searchsorted(tm, tg + 1e-9, side='right') - 1, 0, len(tm) - 1)
    idx = np.searchsorted(traj['t'], tg)
    out = {'t': tg, 'gyro': gyro, 'accel': accel, 'mag': mag[i],
           'q_true': traj['eta'][idx, 3:7], 'dt': 1.0 / suite['gyro'].rate,
           'g': float(vehicle['fluid']['gravity']),
           'B': np.asarray(vehicle['environment']['magnetic_field'], dtype=float),
           'vehicle': vehicle}
    if 'static_port' in r and 'pitot_port' in r:
        t_s, p_s = r['static_port']
        t_t, p_t = r['pitot_port']
        if not np.array_equal(t_s, t_t):
            raise ValueError('bench: the static and pitot ports must share a rate')
        out.update(t_p=t_s, p_static=p_s, p_total=p_t)
    if 'cmd' in traj:
        prev = np.searchsorted(traj['t'], tg - out['dt'] - 1e-9)
        out['cmd'] = traj['cmd'][np.clip(prev, 0, len(traj['t']) - 1)]
    return out


def _initial_q(data: dict) -> np.ndarray:
    return initial_attitude(data['accel'][0], data['mag'][0], data['B'])


def _timed_updates(data: dict, aid: dict | None, **settings) -> float:
    """us per update through the per-sample API (the node's path), compiled step, on the
    first 2000 samples (with the aiding values the run used)."""
    f = ComplementaryFilter(gravity=data['g'], mag_reference=data['B'], **settings)
    g, a, m, dt = data['gyro'], data['accel'], data['mag'], data['dt']
    n = min(2000, len(g))
    if aid is None:
        t0 = time.perf_counter()
        for i in range(n):
            f.update(g[i], a[i], m[i], dt)
        return (time.perf_counter() - t0) / n * 1e6
    u, w, ud = (aid[k].tolist() for k in ('speed', 'depth_rate', 'surge_accel'))
    t0 = time.perf_counter()
    for i in range(n):
        f.update(g[i], a[i], m[i], dt, u[i], w[i], ud[i])
    return (time.perf_counter() - t0) / n * 1e6


def run_lancelet_imu(data: dict, **settings) -> tuple[np.ndarray, float]:
    """This project's filter on the IMU alone (no aiding): what a generic AHRS gets."""
    f = ComplementaryFilter(gravity=data['g'], mag_reference=data['B'], **settings)
    q = f.update_batch(data['gyro'], data['accel'], data['mag'], data['dt'])
    return q, _timed_updates(data, None, **settings)


def aided_run(data: dict, **settings) -> tuple[np.ndarray, dict]:
    """The estimator node's path, sample by sample (estimation.offline.aided_attitude): the
    pressures through DepthFilter and PitotSpeed, the duties through SurgeModel, each IMU
    sample through ComplementaryFilter.update with speed, depth rate and surge acceleration
    -> (q (N, 4), the aiding values used (N,) each, with the surge model's time per sample
    `surge_us`). `settings` go to the filter."""
    params = data.get('params') or vehicle_from_dict(copy.deepcopy(data['vehicle']))
    return aided_attitude(params, data['t'], data['gyro'], data['accel'], data['mag'],
                          data['dt'], data['t_p'], data['p_static'], data['p_total'],
                          data.get('cmd'), sensors=data['vehicle']['sensors'],
                          gravity=data['g'], mag_reference=data['B'], **settings)


def run_lancelet(data: dict, **settings) -> tuple[np.ndarray, float]:
    """This project's filter aided by the speed, depth rate and commanded thrust."""
    q, aid = aided_run(data, **settings)
    data['surge_us'] = aid['surge_us']
    return q, _timed_updates(data, aid, **settings)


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


FILTERS = {'lancelet': run_lancelet, 'lancelet_imu': run_lancelet_imu,
           'ahrs_complementary': run_ahrs_complementary, 'ahrs_madgwick': run_madgwick,
           'imufusion': run_imufusion}


def load_vehicle_dict(name: str) -> dict:
    with open(vehicle_path(name)) as f:
        return yaml.safe_load(f)


def _rms(e: np.ndarray) -> list[float]:
    return [float(x) for x in np.sqrt(np.mean(e * e, axis=0))]


def _rms_dict(e_deg: np.ndarray) -> dict:
    r = _rms(e_deg)
    return {'rms_roll_deg': round(r[0], 4), 'rms_pitch_deg': round(r[1], 4),
            'rms_yaw_deg': round(r[2], 4)}


def run(args) -> dict:
    from lancelet_ros.model.params import load_vehicle
    vname = getattr(args, 'vehicle', 'lancelet_4jet')
    vehicle = load_vehicle_dict(vname)
    params = load_vehicle(vname)
    repeats = int(getattr(args, 'repeats', 3))
    if repeats < 1:
        raise CommandError(f'--repeats must be >= 1, got {repeats}')
    names = [n.strip() for n in str(getattr(args, 'trajectories', 'synthetic')).split(',')
             if n.strip()]
    if not names:
        raise CommandError('--trajectories: give at least one trajectory')
    biases = getattr(args, 'turn_on_bias', 'file')
    if biases not in ('file', 'drawn'):
        raise CommandError(f'--turn-on-bias must be file or drawn, got {biases!r}')
    trajs = {n: trajectory(n, vname) for n in names}
    errs: dict[str, dict[str, list]] = {k: {n: [] for n in names} for k in FILTERS}
    us: dict[str, list] = {k: [] for k in FILTERS}
    surge_us: list = []
    seg_t = None
    for tname, traj in trajs.items():
        for k in range(repeats):
            seed = int(args.seed) + k
            v = turn_on_biases(vehicle, seed) if biases == 'drawn' else vehicle
            data = imu_readings(traj, v, seed)
            data['params'] = params
            keep = data['t'] - data['t'][0] >= SETTLE
            for name, fn in FILTERS.items():
                q, t_us = fn(data)
                errs[name][tname].append(attitude_errors(data['q_true'][keep], q[keep]))
                us[name].append(t_us)
            if 'surge_us' in data:
                surge_us.append(data['surge_us'])
            if tname == 'synthetic':
                seg_t = data['t'][keep]
    plant = [n for n in names if n in PLANT_TRAJECTORIES]
    out = {}
    for name in FILTERS:
        e_all = np.degrees(np.concatenate([x for n in names for x in errs[name][n]]))
        out[name] = {**_rms_dict(e_all),
                     'max_abs_error_deg': round(float(np.abs(e_all).max()), 3),
                     'by_trajectory': {n: _rms_dict(np.degrees(np.concatenate(errs[name][n])))
                                       for n in names},
                     'us_per_update': round(float(np.median(us[name])), 2)}
        if plant:
            out[name]['plant'] = _rms_dict(np.degrees(np.concatenate(
                [x for n in plant for x in errs[name][n]])))
        if seg_t is not None:
            # the synthetic trajectory's manoeuvres, one by one
            e = np.degrees(np.concatenate(errs[name]['synthetic']))
            tt = np.tile(seg_t, repeats)
            per = {}
            for seg, (a, b) in SEGMENTS.items():
                sel = (tt >= a) & (tt < b)
                if np.any(sel):
                    per[seg] = [round(x, 3) for x in _rms(e[sel])]
            out[name]['rms_by_manoeuvre_deg'] = per
    if surge_us and 'lancelet' in out:
        out['lancelet']['surge_model_us_per_update'] = round(float(np.median(surge_us)), 2)
    return {'filters': out,
            'data': {'trajectories': {n: round(float(tr['t'][-1] - tr['t'][0]), 2)
                                      for n, tr in trajs.items()},
                     'plant_trajectories': plant,
                     'imu_rate_hz': 1.0 / data['dt'], 'repeats': repeats,
                     'seed': int(args.seed), 'settle_s': SETTLE, 'turn_on_bias': biases,
                     'vehicle': vehicle.get('name', '?')}}
