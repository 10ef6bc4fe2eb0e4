"""Sensor models: noise statistics, physics of the true quantities, reproducibility, bad specs."""
import copy

import numpy as np
import pytest
import yaml

from lancelet_ros.model import quaternion as Q
from lancelet_ros.paths import vehicle_path
from lancelet_ros.sensors import SensorSuite, apply_channel_faults, trial_channels
from lancelet_ros.sensors.imu import specific_force
from lancelet_ros.sensors.noise import NoiseModel
from lancelet_ros.sensors.pressure import depth_from_static, speed_from_pitot

G = 9.81


@pytest.fixture(scope='module')
def vehicle():
    with open(vehicle_path('lancelet_4jet')) as f:
        return yaml.safe_load(f)


def suite_of(vehicle, seed=0, **changes):
    sensors = copy.deepcopy(vehicle['sensors'])
    for key, value in changes.items():
        name, field = key.split('__')
        sensors[name][field] = value
    return SensorSuite.from_spec(sensors, vehicle['environment'], vehicle['fluid'], seed)


def still(n, depth=0.0, q=(1.0, 0.0, 0.0, 0.0), u=0.0):
    eta = np.zeros((n, 7))
    eta[:, 2] = -depth
    eta[:, 3:7] = q
    nu = np.zeros((n, 6))
    nu[:, 0] = u
    return eta, nu, nu.copy(), np.zeros((n, 6))


def test_white_noise_std_is_density_times_sqrt_rate():
    spec = {'rate': 100.0, 'noise_density': 2.0e-3}
    m = NoiseModel(spec, 3, np.random.default_rng(5))
    y = m.sample_batch(np.zeros((200_000, 3)))
    sigma = 2.0e-3 * np.sqrt(100.0)
    # the sample std of N normals has a relative standard error of 1/sqrt(2N) = 0.16 %
    np.testing.assert_allclose(y.std(axis=0), sigma, rtol=0.01)
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=5 * sigma / np.sqrt(200_000))


def test_bias_random_walk_variance_grows_linearly_in_time():
    spec = {'rate': 10.0, 'noise_density': 0.0, 'bias_random_walk': 0.5}
    runs = np.stack([NoiseModel(spec, 1, np.random.default_rng(s)).sample_batch(np.zeros(400))
                     for s in range(2000)])          # 2000 walks of 40 s
    t = np.arange(400) / 10.0
    for k in (50, 200, 399):
        # variance of a random walk: (0.5 units/sqrt(s))^2 * t; 2000 runs: ~3 % standard error
        assert runs[:, k, 0].var() == pytest.approx(0.25 * t[k], rel=0.12)


def test_quantisation_step_is_the_resolution_and_range_clips():
    spec = {'rate': 50.0, 'noise_density': 0.01, 'resolution': 0.25, 'range': 2.0}
    y = NoiseModel(spec, 1, np.random.default_rng(0)).sample_batch(np.linspace(-3, 3, 5000))
    steps = np.unique(np.round(np.diff(np.unique(y)), 12))
    assert steps.tolist() == [0.25]
    assert y.min() == -2.0 and y.max() == 2.0


def test_turn_on_bias_and_scale_error_appear_in_the_mean():
    spec = {'rate': 100.0, 'noise_density': 1e-3, 'bias': [0.1, -0.2, 0.3], 'scale_error': 0.05}
    y = NoiseModel(spec, 3, np.random.default_rng(1)).sample_batch(np.ones((20_000, 3)))
    np.testing.assert_allclose(y.mean(axis=0), [1.15, 0.85, 1.35], atol=1e-3)


def test_accelerometer_level_at_rest_reads_plus_g_up():
    eta, _, nu, nu_dot = still(1)
    np.testing.assert_allclose(specific_force(eta, nu, nu_dot, G)[0], [0, 0, G], atol=1e-12)


def test_accelerometer_nose_up_vertical_reads_plus_g_on_x():
    # nose straight up is pitch -90 degrees in FLU (positive pitch is nose down); the reaction
    # to gravity points up, which is now the body +x axis
    eta, _, nu, nu_dot = still(1, q=Q.from_euler(0.0, -np.pi / 2, 0.0))
    np.testing.assert_allclose(specific_force(eta, nu, nu_dot, G)[0], [G, 0, 0], atol=1e-12)


def test_accelerometer_centripetal_at_an_offset():
    # turning at r = 1 rad/s about z with the IMU 0.1 m ahead of the CB: centripetal -0.1 m/s^2
    eta, _, nu, nu_dot = still(1)
    nu[0, 5] = 1.0
    f = specific_force(eta, nu, nu_dot, G, np.array([0.1, 0.0, 0.0]))[0]
    np.testing.assert_allclose(f, [-0.1, 0.0, G], atol=1e-12)


def test_static_port_reads_hydrostatics_and_gives_the_cb_depth_back(vehicle):
    s = suite_of(vehicle, static_port__noise_density=0.0, static_port__resolution=0.0,
                 static_port__bias_random_walk=0.0)
    q = Q.from_euler(0.2, -0.4, 1.0)
    eta, nu_r, nu, nu_dot = still(5, depth=2.0, q=q)
    _, p = s.sample_batch(np.arange(5) * 0.02, eta, nu_r, nu, nu_dot)['static_port']
    r_p = np.array(vehicle['sensors']['static_port']['position'])
    port_depth = 2.0 - Q.rotate(q, r_p)[2]
    np.testing.assert_allclose(p, 101325.0 + 1000.0 * G * port_depth, rtol=1e-12)
    np.testing.assert_allclose(depth_from_static(p, 101325.0, 1000.0, G, q, r_p), 2.0,
                               atol=1e-9)


def test_pitot_gives_the_speed_back_with_the_port_height_difference_removed(vehicle):
    quiet = {'noise_density': 0.0, 'resolution': 0.0, 'bias_random_walk': 0.0}
    changes = {f'{p}__{k}': v for p in ('static_port', 'pitot_port') for k, v in quiet.items()}
    s = suite_of(vehicle, **changes)
    q = Q.from_euler(0.0, 0.3, 0.0)
    eta, nu_r, nu, nu_dot = still(3, depth=1.0, q=q, u=0.7)
    r = s.sample_batch(np.arange(3) * 0.02, eta, nu_r, nu, nu_dot)
    ps, pt = r['static_port'][1], r['pitot_port'][1]
    rp, rs = s['pitot_port'].position, s['static_port'].position
    np.testing.assert_allclose(speed_from_pitot(pt, ps, 1000.0, G, q, rp, rs), 0.7, rtol=1e-9)
    # ignoring the 3.5 cm port height difference would be badly wrong at this speed
    assert abs(speed_from_pitot(pt, ps, 1000.0)[0] - 0.7) > 0.1
    # no flow, or flow from behind: zero, never imaginary
    assert speed_from_pitot(100.0, 200.0, 1000.0) == 0.0


def test_same_seed_same_readings_other_seed_differs(vehicle):
    eta, nu_r, nu, nu_dot = still(300, depth=1.0, u=0.3)
    t = np.arange(300) * 0.01
    a = suite_of(vehicle, 7).sample_batch(t, eta, nu_r, nu, nu_dot)
    b = suite_of(vehicle, 7).sample_batch(t, eta, nu_r, nu, nu_dot)
    c = suite_of(vehicle, 8).sample_batch(t, eta, nu_r, nu, nu_dot)
    for name in a:
        np.testing.assert_array_equal(a[name][1], b[name][1])
        assert not np.array_equal(a[name][1], c[name][1]), name


def test_per_sample_and_batch_give_identical_readings_at_their_own_rates(vehicle):
    n, dt = 400, 0.005                    # 200 Hz plant: gyro every 2nd step, pressure every 4th
    t = np.arange(n) * dt
    eta, nu_r, nu, nu_dot = still(n, depth=0.5, u=0.4)
    nu[:, 5] = 0.3
    batch = suite_of(vehicle, 3).sample_batch(t, eta, nu_r, nu, nu_dot)
    s = suite_of(vehicle, 3)
    got = {name: [] for name in batch}
    for i in range(n):
        for name, y in s.sample(t[i], eta[i], nu_r[i], nu[i], nu_dot[i]).items():
            got[name].append((t[i], y))
    for name, (tk, yk) in batch.items():
        np.testing.assert_array_equal([x[0] for x in got[name]], tk)
        np.testing.assert_array_equal(np.array([x[1] for x in got[name]]), yk)
    assert len(batch['gyro'][0]) == 200 and len(batch['static_port'][0]) == 100


@pytest.mark.parametrize('sensor,key,value,match', [
    ('gyro', 'rate', None, 'gyro.rate: missing'),
    ('gyro', 'noise_density', -1.0, 'gyro.noise_density'),
    ('accelerometer', 'rate', -100.0, 'accelerometer.rate'),
    ('accelerometer', 'bias', [0.1, 0.2], 'accelerometer.bias: must have 3'),
    ('magnetometer', 'resolution', 'fine', 'magnetometer.resolution: must be a number'),
    ('static_port', 'position', None, 'static_port.position: missing'),
    ('attitude', 'noise', -0.1, 'attitude.noise'),
])
def test_bad_specs_raise_naming_the_key(vehicle, sensor, key, value, match):
    sensors = copy.deepcopy(vehicle['sensors'])
    if value is None:
        del sensors[sensor][key]
    else:
        sensors[sensor][key] = value
    with pytest.raises(ValueError, match=match):
        SensorSuite.from_spec(sensors, vehicle['environment'], vehicle['fluid'], 0)


def test_unknown_sensor_and_missing_environment_raise(vehicle):
    with pytest.raises(ValueError, match='sensors.sonar'):
        SensorSuite.from_spec({**vehicle['sensors'], 'sonar': {}}, vehicle['environment'],
                              vehicle['fluid'], 0)
    env = {k: v for k, v in vehicle['environment'].items() if k != 'magnetic_field'}
    with pytest.raises(ValueError, match='environment.magnetic_field'):
        SensorSuite.from_spec(vehicle['sensors'], env, vehicle['fluid'], 0)


def test_trial_channels_hold_depth_speed_and_attitude(vehicle):
    n = 1000
    t = np.arange(n) * 0.01
    q = Q.from_euler(0.0, 0.1, 0.5)
    eta, nu_r, nu, nu_dot = still(n, depth=1.5, q=q, u=0.6)
    s = suite_of(vehicle, 4)
    ch = trial_channels(t, s.sample_batch(t, eta, nu_r, nu, nu_dot), s)
    assert ch['depth'].mean() == pytest.approx(1.5, abs=0.005)      # 1 cm is 100 Pa
    assert ch['u'].mean() == pytest.approx(0.6, abs=0.03)
    assert ch['yaw'].mean() == pytest.approx(0.5, abs=0.003)
    # the datasheet's scale error (0.3 %) and turn-on bias (0.03 m/s^2) stay in the raw channel
    assert ch['az'].mean() == pytest.approx(G * np.cos(0.1) * 1.003 + 0.03, abs=0.005)


def test_channel_faults_bias_gain_latency():
    t = np.arange(0.0, 2.0, 0.01)
    ch = {'depth': t.copy(), 'yaw': np.full(t.size, 3.1), 'u': np.ones(t.size)}
    out = apply_channel_faults(t, ch, bias={'depth': 0.5, 'yaw': 0.1}, gain={'u': 2.0},
                               latency={'depth': 0.25})
    np.testing.assert_allclose(out['depth'][t >= 0.25], t[t >= 0.25] - 0.25 + 0.5, atol=1e-12)
    np.testing.assert_allclose(out['depth'][t < 0.25], 0.5)        # first value held
    np.testing.assert_allclose(out['yaw'], 3.2 - 2 * np.pi)         # wrapped
    np.testing.assert_allclose(out['u'], 2.0)
    np.testing.assert_array_equal(ch['depth'], t)                   # input untouched
    with pytest.raises(ValueError, match='sensor_bias:depht'):
        apply_channel_faults(t, ch, bias={'depht': 1.0})
    with pytest.raises(ValueError, match='sensor_latency:u'):
        apply_channel_faults(t, ch, latency={'u': -0.1})


@pytest.mark.parametrize('spec', [
    {'rate': 100, 'noise_density': 0.01, 'resolution': 0.001, 'range': 5.0,
     'bias_random_walk': 0.001, 'scale_error': 0.01},
    {'rate': 50, 'noise_density': 2.0, 'resolution': 1.0},     # ties round half to even
    {'rate': 50, 'noise_density': 0.0, 'resolution': 0.5, 'range': 2.0},
    {'rate': 100, 'noise_density': 0.001}])
@pytest.mark.parametrize('dim', [1, 3])
def test_noise_sample_in_floats_is_the_array_sample_bit_for_bit(spec, dim):
    spec = dict(spec, bias=[0.01, -0.02, 0.03][:dim])
    arrays = NoiseModel(spec, dim, np.random.default_rng(7))
    floats = NoiseModel(spec, dim, np.random.default_rng(7))
    rng = np.random.default_rng(0)
    for k in range(3000):
        x = rng.normal(0.0, 3.0, dim)
        if k % 11 == 0:           # exact ties, signed zeros, NaN
            x[:] = rng.choice([0.0, -0.0, 0.25, -0.25, 1.5, 2.5, -2.5, 7.0, np.nan], dim)
        want = arrays.sample(x)
        got = floats.sample_floats(x.tolist())
        assert np.asarray(got, float).tobytes() == np.asarray(want, float).tobytes(), k
    assert floats.bias_walk.tobytes() == arrays.bias_walk.tobytes()


@pytest.mark.parametrize('dim', [1, 3])
def test_any_mix_of_the_sample_apis_reads_the_stream_in_order(dim):
    # the normals come from the Generator in blocks: whatever mix of sample_floats, sample and
    # sample_batch reads the model, the readings are one sample_batch's over all the values
    spec = {'rate': 100, 'noise_density': 0.01, 'resolution': 0.001, 'bias_random_walk': 0.001,
            'bias': [0.01, -0.02, 0.03][:dim]}
    mixed = NoiseModel(spec, dim, np.random.default_rng(4))
    rng = np.random.default_rng(1)
    xs, got = [], []
    for k in range(400):
        if k % 37 == 5:
            x = rng.normal(0.0, 1.0, (int(rng.integers(0, 200)), dim))
            got.extend(mixed.sample_batch(x))
        else:
            x = rng.normal(0.0, 1.0, (1, dim))
            got.append(mixed.sample_floats(x[0].tolist()) if k % 3 else mixed.sample(x[0]))
        xs.append(x)
    whole = NoiseModel(spec, dim, np.random.default_rng(4)).sample_batch(np.vstack(xs))
    assert np.asarray(got, float).reshape(whole.shape).tobytes() == whole.tobytes()
