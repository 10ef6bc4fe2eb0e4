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


# -- aiding: speed, depth rate and surge acceleration (module doc) ---------------------------

def pitch_error_deg(q_true, q_est):
    """Signed pitch error (estimate minus truth), degrees, away from vertical."""
    return np.degrees(Q.to_euler(q_est)[:, 1] - Q.to_euler(q_true)[:, 1])


def test_aided_per_sample_python_and_compiled_batch_agree(vehicle):
    n = 2000
    w = [0.05, -0.1, 0.3]
    q = constant_rate(Q.from_euler(0.1, -0.2, 0.5), w, n)
    rng = np.random.default_rng(11)
    a_cb = np.column_stack([0.2 * np.sin(np.arange(n) * DT), np.full(n, 0.3 * 0.8),
                            np.zeros(n)])
    g, a, m = imu(vehicle, q, np.tile(w, (n, 1)), a_cb, seed=9)
    speed = 0.8 + 0.02 * rng.standard_normal(n)
    depth_rate = 0.05 + 0.01 * rng.standard_normal(n)
    u_dot = 0.2 * np.sin(np.arange(n) * DT)
    speed[::7] = np.nan                        # stale pitot samples
    depth_rate[500:520] = np.inf               # a bad depth filter output
    u_dot[1000:1100] = np.nan                  # no command yet
    ref = ComplementaryFilter(gravity=G, mag_reference=B_ENU, jit=False)
    q_ref = np.array([ref.update(g[i], a[i], m[i], DT, speed[i], depth_rate[i], u_dot[i])
                      for i in range(n)])
    f = new_filter()
    q_batch = f.update_batch(g, a, m, DT, speed, depth_rate, u_dot)
    np.testing.assert_allclose(q_batch, q_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.bias, ref.bias, rtol=0, atol=1e-12)
    assert f.aiding_rejected == ref.aiding_rejected == np.count_nonzero(
        ~np.isfinite(speed)) + 20 + 100


def test_without_aiding_the_step_is_the_unaided_one(vehicle):
    # no speed, or a speed that is never usable, gives exactly today's (unaided) estimate
    n = 1500
    q = constant_rate(Q.from_euler(0.0, 0.1, 1.0), [0.0, 0.05, 0.2], n)
    g, a, m = imu(vehicle, q, np.tile([0.0, 0.05, 0.2], (n, 1)), seed=12)
    plain = new_filter().update_batch(g, a, m, DT)
    f = new_filter()
    nan_aided = f.update_batch(g, a, m, DT, speed=np.full(n, np.nan),
                               surge_accel=np.full(n, np.nan))
    assert np.array_equal(nan_aided, plain)
    assert f.aiding_rejected == 2 * n
    one = new_filter()
    q_one = np.array([one.update(g[i], a[i], m[i], DT, speed=None, depth_rate=None,
                                 surge_accel=None) for i in range(n)])
    np.testing.assert_allclose(q_one, plain, rtol=0, atol=1e-12)
    assert one.aiding_rejected == 0


def test_speed_takes_the_centripetal_acceleration_out_of_a_turn_at_speed(vehicle):
    # 10 s at rest, then a steady turn at u = 1 m/s, r = 0.3 rad/s for 60 s: the hull
    # accelerates by r u = 0.3 m/s^2 toward the turn's centre, which the accelerometer cannot
    # tell from a roll of atan(0.3 / 9.81) = 1.75 degrees. The gate rejects it, but only for
    # recovery_time: then the unaided estimate rolls toward the false vertical.
    rest, n = int(10 * RATE), int(60 * RATE)
    u, r = 1.0, 0.3
    q_turn = constant_rate(Q.from_euler(0.0, 0.0, 0.2), [0.0, 0.0, r], n)
    q_true = np.vstack([np.tile(q_turn[0], (rest, 1)), q_turn])
    omega = np.vstack([np.zeros((rest, 3)), np.tile([0.0, 0.0, r], (n, 1))])
    a_cb = np.vstack([np.zeros((rest, 3)), np.tile([0.0, r * u, 0.0], (n, 1))])
    g, a, m = imu(vehicle, q_true, omega, a_cb, seed=13)
    pitot = np.concatenate([np.zeros(rest), np.full(n, u)])
    pitot += 0.03 * np.random.default_rng(13).standard_normal(rest + n)   # pitot noise
    plain = new_filter().update_batch(g, a, m, DT)
    aided = new_filter().update_batch(g, a, m, DT, speed=np.abs(pitot))
    last = slice(-int(20 * RATE), None)
    e_plain = tilt_error_deg(q_true[last], plain[last])
    e_aided = tilt_error_deg(q_true[last], aided[last])
    assert np.median(e_plain) > 1.0          # most of the 1.75 degrees of false roll
    assert np.max(e_aided) < 0.3             # the accelerometer's own bias is ~0.15 degrees


def test_surge_acceleration_below_the_gate_is_taken_out(vehicle):
    # a gentle sustained surge, u_dot = 0.06 m/s^2 for 30 s (0 -> 1.8 m/s): 0.006 g, under the
    # gate's lower bound, so the unaided filter takes it for a nose-up pitch of 0.35 degrees
    rest, n = int(10 * RATE), int(30 * RATE)
    u_dot = 0.06
    q_true = np.tile(Q.IDENTITY, (rest + n, 1))
    a_cb = np.zeros((rest + n, 3))
    a_cb[rest:, 0] = u_dot
    g, a, m = imu(vehicle, q_true, np.zeros((rest + n, 3)), a_cb, seed=14)
    speed = np.concatenate([np.zeros(rest), u_dot * DT * np.arange(n)])
    commanded = np.concatenate([np.zeros(rest), np.full(n, u_dot)])
    plain = new_filter().update_batch(g, a, m, DT)
    aided = new_filter().update_batch(g, a, m, DT, speed=speed, surge_accel=commanded)
    # a 20 % error in the thrust model still removes most of it
    rough = new_filter().update_batch(g, a, m, DT, speed=speed, surge_accel=0.8 * commanded)
    last = slice(-int(10 * RATE), None)
    at_rest = slice(rest - int(2 * RATE), rest)
    # against the estimate at rest, which carries the accelerometer bias's 0.12 degrees
    shift = [np.mean(pitch_error_deg(q_true[last], x[last]))
             - np.mean(pitch_error_deg(q_true[at_rest], x[at_rest]))
             for x in (plain, aided, rough)]
    false_pitch = np.degrees(np.arctan(u_dot / G))
    assert abs(abs(shift[0]) - false_pitch) < 0.1, shift
    assert abs(shift[1]) < 0.2 * false_pitch, shift
    assert abs(shift[2]) < 0.3 * false_pitch, shift


def test_speed_aided_estimator_beats_the_unaided_one_on_the_plant_surge():
    # the onboard chain end to end (bench.estimator.aided_run): pressures through the depth
    # filter and pitot speed, the commanded duties through the surge model; the surge field
    # trial pitches the hull by 20 degrees and accelerates it at up to 0.3 m/s^2
    from lancelet_ros.bench.estimator import (
        SETTLE,
        aided_run,
        attitude_errors,
        imu_readings,
        load_vehicle_dict,
        plant_trajectory,
    )

    from lancelet_ros.model.params import load_vehicle

    doc = load_vehicle_dict('lancelet_4jet')
    d = imu_readings(plant_trajectory('surge'), doc, 0)
    d['params'] = load_vehicle('lancelet_4jet')
    q_aided, aid = aided_run(d)
    q_plain = ComplementaryFilter(gravity=d['g'], mag_reference=d['B']).update_batch(
        d['gyro'], d['accel'], d['mag'], d['dt'])
    keep = d['t'] >= SETTLE
    rms = [np.degrees(np.sqrt(np.mean(attitude_errors(d['q_true'][keep], x[keep]) ** 2,
                                      axis=0))) for x in (q_aided, q_plain)]
    assert rms[0][1] < 0.5 * rms[1][1], rms          # pitch: the surge's axis
    assert rms[0][1] < 0.3, rms
    assert np.all(rms[0] < 1.0), rms
    assert np.all(np.isfinite(aid['surge_accel'][1:]))


def test_pitot_noise_at_rest_puts_no_centripetal_into_a_turn_in_place():
    # the plant turns in place (r up to 0.9 rad/s, u under 0.01 m/s) from rest; with the
    # turn-on biases zeroed the roll error is the filter's own. A pitot speed taken before its
    # smoothing settles is its first sample's noise (~0.2 m/s): the surge observer signed it
    # backwards and held it, and r u tilted the roll by ~0.2 degrees during the turn
    from lancelet_ros.bench.estimator import (
        SETTLE,
        aided_run,
        attitude_errors,
        imu_readings,
        load_vehicle_dict,
        plant_trajectory,
    )

    from lancelet_ros.model.params import load_vehicle

    doc = load_vehicle_dict('lancelet_4jet')
    for name in ('gyro', 'accelerometer', 'magnetometer'):
        doc['sensors'][name]['bias'] = [0.0, 0.0, 0.0]
    traj = plant_trajectory('turn_in_place')
    for seed in (1, 2):         # 0.087 and 0.068 degrees of roll before
        d = imu_readings(traj, doc, seed)
        d['params'] = load_vehicle('lancelet_4jet')
        q, aid = aided_run(d)
        keep = d['t'] >= SETTLE
        rms = np.degrees(np.sqrt(np.mean(attitude_errors(d['q_true'][keep], q[keep]) ** 2,
                                         axis=0)))
        assert rms[0] < 0.04, (seed, rms)
        assert np.nanmax(np.abs(aid['speed'][keep])) < 0.08, seed


def test_bad_aiding_values_are_ignored_and_counted():
    f, ref = new_filter(), new_filter()
    for filt in (f, ref):
        filt.update([0, 0, 0], [0, 0, G], [0, 2e-5, -4e-5], DT)
    q = f.update([0.01, 0, 0], [0.1, 0, G], [0, 2e-5, -4e-5], DT, speed=np.nan,
                 depth_rate=np.inf, surge_accel=1e6)
    q_ref = ref.update([0.01, 0, 0], [0.1, 0, G], [0, 2e-5, -4e-5], DT)
    assert np.array_equal(q, q_ref)
    assert f.aiding_rejected == 3
    f.update([0, 0, 0], [0, 0, G], None, DT, speed=-1e3)            # |speed| > 10 m/s
    assert f.aiding_rejected == 4
    with pytest.raises(ValueError, match='speed'):
        f.update_batch(np.zeros((3, 3)), np.tile([0, 0, G], (3, 1)), None, DT,
                       speed=np.zeros(2))
    with pytest.raises(ValueError, match='surge_accel'):
        f.update_batch(np.zeros((3, 3)), np.tile([0, 0, G], (3, 1)), None, DT,
                       surge_accel=np.zeros((3, 1)))


@pytest.mark.parametrize('setting,value', [('speed_floor', -0.1),
                                           ('lateral_speed_ratio', 0.0),
                                           ('bias_max_rate', 0.0),
                                           ('bias_max_rate', float('nan'))])
def test_bad_aiding_settings_raise_naming_them(setting, value):
    with pytest.raises(ValueError, match=setting):
        new_filter(**{setting: value})
    f = new_filter()
    with pytest.raises(ValueError, match=setting):
        setattr(f, setting, value)


def test_no_bias_is_learnt_from_a_fast_spin(vehicle):
    # spinning at 3 rad/s, the gyro's 0.2 % scale error reads as 6 mrad/s of bias about the
    # spin axis; above bias_max_rate nothing is learnt, so the bias learnt at rest stays
    rest, n = int(10 * RATE), int(20 * RATE)
    w = [3.0, 0.0, 0.0]
    q_spin = constant_rate(Q.from_euler(0.0, 0.0, 0.4), w, n)
    q_true = np.vstack([np.tile(q_spin[0], (rest, 1)), q_spin])
    omega = np.vstack([np.zeros((rest, 3)), np.tile(w, (n, 1))])
    g, a, m = imu(vehicle, q_true, omega, seed=15)
    drift = []
    for max_rate in (0.5, 100.0):
        f = new_filter(bias_max_rate=max_rate)
        f.update_batch(g, a, m, DT)
        drift.append(np.max(np.abs(f.bias_history[-1] - f.bias_history[rest - 1])))
    assert drift[0] < 1e-4, drift
    assert drift[1] > 2e-3, drift               # learning on through the spin stores the scale


def test_float_update_is_update_bit_for_bit():
    # update_floats (the node's path: tuples in, floats out) and update (arrays) on the same
    # samples, aided and not, with and without a magnetometer sample: the same state
    rng = np.random.default_rng(11)
    a, b = ComplementaryFilter(), ComplementaryFilter()
    for k in range(600):
        g = rng.normal(0.0, 0.05, 3)
        acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.05, 3)
        mag = None if k % 3 else np.array([0.0, 2e-5, -4e-5]) + rng.normal(0.0, 1e-7, 3)
        aid = (0.4, 0.01, 0.05) if k % 2 else (None, None, None)
        dt = 0.0 if k == 0 else 0.01
        qa = a.update(g, acc, mag, dt, *aid)
        qb = b.update_floats(tuple(g.tolist()), tuple(acc.tolist()),
                             None if mag is None else tuple(mag.tolist()), dt, *aid)
        assert qa.tolist() == list(qb) and a.bias.tolist() == list(b.bias_floats)
    with pytest.raises(ValueError, match='3 values'):
        b.update_floats((0.0, 0.0), (0.0, 0.0, 9.81), None, 0.01)
