"""Complementary attitude filter: convergence, turning, bias, surge rejection, vertical, API."""
import copy

import numpy as np
import pytest
import yaml

from lancelet_ros.estimation.complementary import ComplementaryFilter, complementary_batch
from lancelet_ros.model import quaternion as Q
from lancelet_ros.paths import vehicle_path
from lancelet_ros.sensors import SensorSuite

RATE = 100.0
DT = 1.0 / RATE
G = 9.81
B_ENU = np.array([0.0, 2.0e-5, -4.0e-5])


@pytest.fixture(scope='module')
def vehicle():
    with open(vehicle_path('lancelet_4jet')) as f:
        return yaml.safe_load(f)


def imu(vehicle, q, omega, a_body=None, seed=0, gyro_bias=None):
    """Readings of the lancelet_4jet IMU (its datasheet noise) for attitudes q (N, 4), body
    rates omega (N, 3) and CB accelerations a_body (N, 3); magnetometer held at 100 Hz."""
    sensors = copy.deepcopy(vehicle['sensors'])
    if gyro_bias is not None:
        sensors['gyro']['bias'] = list(gyro_bias)
    for name in ('gyro', 'accelerometer', 'magnetometer'):
        sensors[name]['rate'] = RATE           # one sample of each per filter step
    sensors = {k: sensors[k] for k in ('gyro', 'accelerometer', 'magnetometer')}
    suite = SensorSuite.from_spec(sensors, vehicle['environment'], vehicle['fluid'], seed)
    n = len(q)
    eta = np.column_stack([np.zeros((n, 3)), q])
    nu = np.column_stack([np.zeros((n, 3)), omega])
    nu_dot = np.zeros((n, 6))
    if a_body is not None:
        nu_dot[:, :3] = a_body
    r = suite.sample_batch(np.arange(n) * DT, eta, nu, nu, nu_dot)
    return r['gyro'][1], r['accelerometer'][1], r['magnetometer'][1]


def constant_rate(q0, omega, n):
    """Attitudes under a constant body rate: q_k = q0 (x) exp(omega k dt)."""
    k = np.arange(n)[:, None]
    return Q.multiply(np.tile(q0, (n, 1)), Q.from_rotvec(k * DT * np.asarray(omega)))


def error_deg(q_true, q_est):
    return np.degrees(Q.angle_between(q_true, q_est))


def tilt_error_deg(q_true, q_est):
    """Angle between the true and the estimated vertical: roll and pitch, not heading."""
    up_t = Q.rotate_inverse(q_true, [0.0, 0.0, 1.0])
    up_e = Q.rotate_inverse(q_est, [0.0, 0.0, 1.0])
    return np.degrees(np.arccos(np.clip(np.sum(up_t * up_e, axis=-1), -1.0, 1.0)))


def new_filter(**kw):
    return ComplementaryFilter(gravity=G, mag_reference=B_ENU, **kw)


def test_per_sample_python_and_compiled_batch_agree(vehicle):
    n = 3000
    q = constant_rate(Q.from_euler(0.2, -0.3, 1.0), [0.1, -0.2, 0.4], n)
    g, a, m = imu(vehicle, q, np.tile([0.1, -0.2, 0.4], (n, 1)), seed=3)
    m[::2] = np.nan                             # magnetometer at half rate
    a[700] = np.nan                             # a dropped sample
    ref = ComplementaryFilter(gravity=G, mag_reference=B_ENU, jit=False)
    q_ref = np.array([ref.update(g[i], a[i], None if np.isnan(m[i, 0]) else m[i], DT)
                      for i in range(n)])
    q_batch, b_batch = complementary_batch(g, a, m, DT, gravity=G, mag_reference=B_ENU)
    np.testing.assert_allclose(q_batch, q_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b_batch[-1], ref.bias, rtol=0, atol=1e-12)


def test_converges_from_a_wrong_initial_attitude(vehicle):
    n = int(30 * RATE)
    q_true = np.tile(Q.from_euler(0.1, 0.05, 2.0), (n, 1))
    g, a, m = imu(vehicle, q_true, np.zeros((n, 3)), seed=1)
    wrong = Q.multiply(q_true[0], Q.from_rotvec([0.5, -0.4, 0.6]))      # 50 degrees off
    f = new_filter(q0=wrong)
    q = f.update_batch(g, a, m, DT)
    assert error_deg(q_true[0], q[0]) > 45.0
    # the datasheet's accelerometer bias alone tilts by ~0.2 degrees; 1 degree is a clear pass
    assert np.max(error_deg(q_true[-500:], q[-500:])) < 1.0


def test_holds_attitude_in_a_constant_rate_turn(vehicle):
    # switched on at rest (start-up learns the bias there), then a minute turning in place
    rest, n = int(10 * RATE), int(60 * RATE)
    r = 0.5                                                   # rad/s
    q_turn = constant_rate(Q.from_euler(0.0, 0.0, 0.3), [0.0, 0.0, r], n)
    q_true = np.vstack([np.tile(q_turn[0], (rest, 1)), q_turn])
    omega = np.vstack([np.zeros((rest, 3)), np.tile([0.0, 0.0, r], (n, 1))])
    g, a, m = imu(vehicle, q_true, omega, seed=2)
    q = new_filter().update_batch(g, a, m, DT)
    err = error_deg(q_true[rest:], q[rest:])
    assert np.sqrt(np.mean(err ** 2)) < 1.0
    assert np.max(err) < 2.0


def test_estimates_the_gyro_bias(vehicle):
    n = int(120 * RATE)
    b_true = np.array([0.01, -0.02, 0.005])                  # rad/s, 0.6 to 1.1 deg/s
    q_true = np.tile(Q.from_euler(0.05, -0.1, -1.0), (n, 1))
    g, a, m = imu(vehicle, q_true, np.zeros((n, 3)), seed=4, gyro_bias=b_true)
    f = new_filter()
    f.update_batch(g, a, m, DT)
    # 1e-3 rad/s is 10 % of the smallest component and far below the gyro's 0.15 deg/s noise
    np.testing.assert_allclose(f.bias, b_true, atol=1e-3)


def test_surge_acceleration_does_not_drag_the_tilt(vehicle):
    rest, surge = int(20 * RATE), int(6 * RATE)
    n = rest + surge
    q_true = np.tile(Q.IDENTITY, (n, 1))
    acc = np.zeros((n, 3))
    acc[rest:, 0] = 1.0                     # 1 m/s^2 forward: a false tilt of 5.8 degrees
    g, a, m = imu(vehicle, q_true, np.zeros((n, 3)), acc, seed=5)
    gated = new_filter().update_batch(g, a, m, DT)
    # the same filter with a gate that never closes
    ungated = new_filter(acc_gate=(10.0, 20.0)).update_batch(g, a, m, DT)
    e_gated = tilt_error_deg(q_true[rest:], gated[rest:]).max()
    e_ungated = tilt_error_deg(q_true[rest:], ungated[rest:]).max()
    assert e_gated < 0.5
    assert e_ungated > 2.0


def test_passes_through_vertical_and_back(vehicle):
    # pitch in place nose up at 0.3 rad/s for 7 s (past vertical, to 120 degrees), then back
    w = 0.3
    seg = int(7 * RATE)
    q_up = constant_rate(Q.from_euler(0.0, 0.0, 1.0), [0.0, -w, 0.0], seg)
    q_down = constant_rate(q_up[-1], [0.0, w, 0.0], seg)
    q_true = np.vstack([np.tile(q_up[0], (int(5 * RATE), 1)), q_up, q_down])
    omega = np.vstack([np.zeros((int(5 * RATE), 3)), np.tile([0, -w, 0], (seg, 1)),
                       np.tile([0, w, 0], (seg, 1))])
    assert np.max(-Q.to_euler(q_true)[:, 1]) > np.radians(89.0)
    g, a, m = imu(vehicle, q_true, omega, seed=6)
    q = new_filter().update_batch(g, a, m, DT)
    assert np.all(np.isfinite(q))
    assert np.max(error_deg(q_true[200:], q[200:])) < 1.5


@pytest.mark.parametrize('call,match', [
    (lambda f: f.set_gains(-0.1, 0.1, 0.01), 'kp_acc'),
    (lambda f: f.set_gains(0.1, float('nan'), 0.01), 'kp_mag'),
    (lambda f: f.set_gains(0.1, 0.1, -1.0), 'ki'),
    (lambda f: f.set_acc_gate(0.05, 0.01), 'acc_gate upper'),
    (lambda f: f.set_startup(3.0, 0.5), 'startup_gain'),
    (lambda f: setattr(f, 'recovery_time', -1.0), 'recovery_time'),
    (lambda f: setattr(f, 'gravity', 0.0), 'gravity'),
    (lambda f: f.set_mag_reference([0.0, 0.0, -4e-5]), 'mag_reference'),
    (lambda f: f.reset(q0=[1.0, 1.0, 0.0, 0.0]), 'q0'),
    (lambda f: f.update([0, 0], [0, 0, 9.8], None, DT), 'gyro'),
])
def test_bad_settings_and_inputs_raise_naming_them(call, match):
    f = new_filter()
    with pytest.raises(ValueError, match=match):
        call(f)


def test_a_rejected_setting_changes_nothing():
    f = new_filter()
    before = (f.kp_acc, f.kp_mag, f.ki, f.acc_gate)
    with pytest.raises(ValueError):
        f.set_gains(0.5, 0.5, -1.0)
    with pytest.raises(ValueError):
        f.set_acc_gate(0.2, 0.1)
    assert (f.kp_acc, f.kp_mag, f.ki, f.acc_gate) == before


def test_nan_samples_are_skipped_not_propagated():
    f = new_filter()
    f.update([0, 0, 0], [0, 0, G], [0, 2e-5, -4e-5], DT)
    q = f.update([np.nan, 0, 0], [np.nan, 0, 0], [np.nan] * 3, DT)
    assert np.all(np.isfinite(q))
    assert error_deg(Q.IDENTITY, q) < 0.1


def test_initial_attitude_from_one_sample_at_any_attitude():
    from lancelet_ros.estimation.complementary import initial_attitude
    for q_true in (Q.from_euler(0.3, -0.2, 2.5), Q.from_euler(0.0, -np.pi / 2, 0.7),
                   Q.from_euler(np.pi, 0.1, -1.0)):
        a = Q.rotate_inverse(q_true, [0.0, 0.0, G])
        m = Q.rotate_inverse(q_true, B_ENU)
        assert error_deg(q_true, initial_attitude(a, m, B_ENU)) < 1e-6
    with pytest.raises(ValueError, match='accel'):
        initial_attitude([0.0, 0.0, 0.0], None)


@pytest.fixture(scope='module')
def mission_trajectory():
    # the default mission as `lancelet sim` flies it (main control loop on the offline plant,
    # from the surface, moving from the first second)
    from lancelet_ros.bench.estimator import plant_trajectory
    return plant_trajectory('mission')


@pytest.mark.parametrize('seed', [0, 1])
def test_closed_loop_mission_learns_the_true_bias_and_meets_the_bounds(vehicle,
                                                                       mission_trajectory,
                                                                       seed):
    from lancelet_ros.bench.estimator import SETTLE, attitude_errors, imu_readings
    d = imu_readings(mission_trajectory, vehicle, seed)
    q, b = complementary_batch(d['gyro'], d['accel'], d['mag'], d['dt'], gravity=d['g'],
                               mag_reference=d['B'])
    keep = d['t'] >= SETTLE
    rms = np.degrees(np.sqrt(np.mean(attitude_errors(d['q_true'][keep], q[keep]) ** 2,
                                     axis=0)))
    # the bounds: 1 degree RMS roll and pitch, 3 degrees yaw
    assert rms[0] < 1.0 and rms[1] < 1.0 and rms[2] < 3.0, rms
    # vehicle file turn-on bias 2, -1, 1.5 mrad/s (its random walk adds ~0.2 mrad/s in 90 s);
    # a start-up that stores the dive as a bias ends 5 to 10 mrad/s off
    b_true = np.array(vehicle['sensors']['gyro']['bias'])
    assert np.all(np.abs(b[-1] - b_true) < 1.0e-3), b[-1]


def test_start_up_boost_ends_when_the_vehicle_moves(vehicle):
    # at rest the boost runs for startup_time; a hull that pitches from the first sample
    # gets none (the boosted integral would store the motion as a bias)
    n = int(5 * RATE)
    q_rest = np.tile(Q.from_euler(0.0, 0.0, 0.5), (n, 1))
    g, a, m = imu(vehicle, q_rest, np.zeros((n, 3)), seed=7)
    f = new_filter()
    f.update_batch(g[:100], a[:100], m[:100], DT)
    assert f.startup_active
    f.update_batch(g[100:], a[100:], m[100:], DT)
    assert not f.startup_active                    # startup_time (3 s) is over
    w = np.tile([0.0, 0.3, 0.0], (n, 1))
    q_pitch = constant_rate(q_rest[0], [0.0, 0.3, 0.0], n)
    g, a, m = imu(vehicle, q_pitch, w, seed=8)
    f = new_filter()
    f.update_batch(g[:50], a[:50], m[:50], DT)
    assert not f.startup_active
