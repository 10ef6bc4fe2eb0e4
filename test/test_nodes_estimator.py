"""estimator_node: attitude within the benchmark bound on the sensor board's output for the
thesis manoeuvres, depth and speed tracking a known truth, stamps kept, NaN and spike samples
ignored and counted, stale inputs reported, bad parameters refused by name."""
import itertools
import math
import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lancelet_ros.bench.estimator import SETTLE, attitude_errors, synthetic_trajectory
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
from std_msgs.msg import Float64MultiArray
from test_nodes_sensor_board import TruthProbe, run_console_node_until_signal

from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import (
    ns_from_stamp,
    quaternion_from_msg,
    stamp_from_ns,
    vector3_to_msg,
)
from lancelet_ros.nodes.diagnostics import ERROR
from lancelet_ros.nodes.estimator_node import (
    EstimatorNode,
    body_velocity,
    decode_estimate,
    main,
    up_in_body,
)
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.sensor_board_node import SensorBoardNode

VEHICLE = load_vehicle('lancelet_4jet')
RHO, G, P_ATM = VEHICLE.fluid.density, VEHICLE.fluid.gravity, 101325.0
OUT_TOPICS = {'imu/data': Imu, 'estimate/odom': Odometry, 'imu/data_raw': Imu}


def run_stack(truth, duration, period=0.01, seed=0):
    """Probe (plant stand-in) -> sensor_board_node -> estimator_node -> probe."""
    with Graph(fast_clock=True) as g:
        probe = g.add(TruthProbe, truth, topics=OUT_TOPICS)
        g.add(SensorBoardNode, parameter_overrides=[
            Parameter('seed', Parameter.Type.INTEGER, seed)])
        est = g.add(EstimatorNode)
        g.set_driver(probe, probe.step, period=period)
        g.run(duration)
        return probe.got, est


def test_attitude_error_under_benchmark_bound_through_the_nodes():
    # the bench's trajectory, cut after the turn in place and the pitch to vertical and back
    traj = synthetic_trajectory(rate=100.0)
    duration = 56.0

    def truth(t):
        i = round(t * 100.0)
        return traj['eta'][i], traj['nu'][i], traj['nu_dot'][i]

    got, est = run_stack(truth, duration)
    stamps = np.array([ns_from_stamp(m.header.stamp) for _, m in got['imu/data']])
    raw_stamps = {ns_from_stamp(m.header.stamp) for _, m in got['imu/data_raw']}
    # every raw sample gives one estimate with the raw sample's stamp
    # (the first raw sample only waits for its magnetometer sample to start the filter)
    assert set(stamps.tolist()) <= raw_stamps and len(stamps) >= len(raw_stamps) - 1
    q_est = np.array([quaternion_from_msg(m.orientation) for _, m in got['imu/data']])
    idx = np.round(stamps * 1e-7).astype(int)
    keep = stamps * 1e-9 >= SETTLE
    e = np.degrees(attitude_errors(traj['eta'][idx[keep], 3:7], q_est[keep]))
    rms = np.sqrt(np.mean(e * e, axis=0))
    # the bound for the default MEMS noise: 1 degree roll and pitch, 3 degrees yaw
    assert rms[0] < 1.0 and rms[1] < 1.0 and rms[2] < 3.0, rms
    # the gyro bias (vehicle file: 2, -1, 1.5 mrad/s turn-on) is being learnt, not ignored
    b = est.attitude.bias
    assert np.linalg.norm(b - np.array([0.002, -0.001, 0.0015])) < 0.0015, b


def dive(depth0=0.5, rate=0.1, u=0.5):
    """Level, heading north-east, sinking at `rate` m/s while surging at u through still water."""
    q = Q.from_euler(0.0, 0.0, 0.7)

    def truth(t):
        v_enu = Q.rotate(q, [u, 0.0, 0.0]) + np.array([0.0, 0.0, -rate])
        nu = np.concatenate([Q.rotate_inverse(q, v_enu), np.zeros(3)])
        eta = np.concatenate([[0.0, 0.0, -(depth0 + rate * t)], q])
        return eta, nu, np.zeros(6)
    return truth


def test_depth_depth_rate_and_speed_track_a_known_dive():
    got, _ = run_stack(dive(), duration=8.0)
    est = [decode_estimate(m) for _, m in got['estimate/odom']]
    late = [e for e in est if e['stamp'] >= 3.0]
    depth_err = np.array([e['depth'] - (0.5 + 0.1 * e['stamp']) for e in late])
    # 1 cm: five times the depth noise of one static sample (21 Pa = 2 mm)
    assert np.max(np.abs(depth_err)) < 0.01
    assert np.mean([e['depth_rate'] for e in late]) == pytest.approx(0.1, abs=0.01)
    assert np.mean([e['speed'] for e in late]) == pytest.approx(0.5, abs=0.03)
    odom = got['estimate/odom'][-1][1]
    assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
    assert 0.0 < odom.pose.covariance[14] < 1e-4       # depth variance, m^2
    assert odom.pose.covariance[0] >= 1e6              # x is not estimated


def test_body_velocity_matches_depth_rate_level_and_vertical():
    # level: [u, 0, -depth_rate]; nose up: the depth rate is the surge
    v, _ = body_velocity(0.4, 0.1, Q.IDENTITY, 1e-4, 0.05, 0.3)
    np.testing.assert_allclose(v, [0.4, 0.0, -0.1], atol=1e-12)
    nose_up = Q.from_euler(0.0, -math.pi / 2, 0.0)
    v, P = body_velocity(0.2, -0.3, nose_up, 1e-4, 0.05, 0.3)
    np.testing.assert_allclose(v, [0.3, 0.0, 0.0], atol=1e-9)
    assert P[0, 0] == pytest.approx(1e-4) and P[1, 1] == pytest.approx(0.09)


def test_up_in_body_is_the_third_row_of_R():
    # the fast path the estimate uses against the quaternion module's rotation matrix
    q = Q.normalize(np.random.default_rng(5).normal(size=(50, 4)))
    for qi in q:
        np.testing.assert_allclose(up_in_body(qi), Q.to_rotation_matrix(qi)[2], atol=1e-12)


class RawProbe(Node):
    """Publishes raw sensor messages straight to the estimator: level, at rest, 0.8 m deep,
    noise-free, with chosen samples replaced (NaN, spike) and inputs that stop."""

    def __init__(self, bad_imu=(), bad_static=(), spike_static=(), static_until=math.inf,
                 **kwargs):
        super().__init__('raw_probe', **kwargs)
        self.bad_imu, self.bad_static, self.spike = set(bad_imu), set(bad_static), \
            set(spike_static)
        self.static_until = static_until
        self.k = 0
        self.pubs = {t: self.create_publisher(m, t, qos.SENSOR_PUBLISHER) for t, m in (
            ('imu/data_raw', Imu), ('imu/mag', MagneticField),
            ('pressure/static', FluidPressure), ('pressure/pitot', FluidPressure))}
        self.got = {'imu/data': [], 'estimate/odom': [], '/diagnostics': []}
        for t, m in (('imu/data', Imu), ('estimate/odom', Odometry)):
            self.create_subscription(m, t, lambda msg, t=t: self.got[t].append(msg),
                                     qos.SENSOR_SUBSCRIPTION)
        self.create_subscription(DiagnosticArray, '/diagnostics',
                                 self.got['/diagnostics'].append, qos.DIAGNOSTICS)

    def step(self, t_ns):
        k = self.k
        self.k += 1
        stamp = stamp_from_ns(t_ns)
        imu = Imu()
        imu.header.stamp = stamp
        imu.linear_acceleration = vector3_to_msg([0.0, 0.0, G])
        if k in self.bad_imu:
            imu.angular_velocity.x = math.nan
        self.pubs['imu/data_raw'].publish(imu)
        if k % 2:
            return
        mag = MagneticField(magnetic_field=vector3_to_msg(VEHICLE.environment.magnetic_field))
        mag.header.stamp = stamp
        self.pubs['imu/mag'].publish(mag)
        if t_ns * 1e-9 >= self.static_until:
            return
        p = P_ATM + RHO * G * (0.8 - 0.035)          # static port 3.5 cm above the CB
        if k in self.bad_static:
            p = math.nan
        if k in self.spike:
            p += 2000.0                              # 20 cm of water in one sample
        for topic, value in (('pressure/static', p), ('pressure/pitot', P_ATM + RHO * G * 0.8)):
            m = FluidPressure(fluid_pressure=value, variance=450.0)
            m.header.stamp = stamp
            self.pubs[topic].publish(m)


def run_raw(duration=3.0, **probe_kwargs):
    with Graph(fast_clock=True) as g:
        probe = g.add(RawProbe, **probe_kwargs)
        est = g.add(EstimatorNode)
        g.set_driver(probe, probe.step, period=0.01)
        g.run(duration)
        return probe, est


def diag_values(array, name):
    for s in array.status:
        if s.name == name:
            return s, {v.key: v.value for v in s.values}
    raise KeyError(name)


def test_nan_samples_are_ignored_and_counted_spikes_rejected():
    bad_imu = [50, 51, 120]
    probe, est = run_raw(3.0, bad_imu=bad_imu, bad_static=[100, 102], spike_static=[150])
    assert est.diag.counters['imu_nonfinite'] == 3
    assert est.diag.counters['static_nonfinite'] == 2
    n_imu = probe.k
    # one estimate per finite sample, except the first (it waits for its magnetometer sample)
    assert len(probe.got['imu/data']) == n_imu - len(bad_imu) - 1
    for m in probe.got['imu/data']:
        q = quaternion_from_msg(m.orientation)
        assert np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1.0) < 1e-9
    est = [decode_estimate(m) for m in probe.got['estimate/odom']]
    # NaN only until the first static sample after the attitude started (no depth yet)
    depths = np.array([e['depth'] for e in est if e['stamp'] >= 0.05])
    assert np.all(np.isfinite(depths))
    # the NaN samples are skipped and the 20 cm spike is rejected: the depth never leaves the
    # true 0.8 m by more than 5 mm
    assert np.max(np.abs(depths - 0.8)) < 0.005
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: depth and speed')
    assert v['depth spike rejections'] == '1'
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: status')
    assert v['imu_nonfinite'] == '3'
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: attitude')
    assert 'gyro bias x (rad/s)' in v


def test_stale_pressure_is_reported_and_depth_published_as_nan():
    probe, _ = run_raw(3.0, static_until=1.0)
    last = probe.got['/diagnostics'][-1]
    status, _ = diag_values(last, 'estimator_node: inputs')
    assert status.level == ERROR and 'pressure/static stale' in status.message
    assert 'pressure/pitot stale' in status.message
    ends = [decode_estimate(m) for m in probe.got['estimate/odom']]
    assert math.isfinite(ends[50]['depth'])                     # t = 0.5 s: current
    assert all(math.isnan(e['depth']) for e in ends if e['stamp'] > 1.6)


def test_missing_inputs_are_named():
    with Graph(fast_clock=True) as g:
        driver = g.add(Node, 'driver')
        g.add(EstimatorNode)
        got = []
        driver.create_subscription(DiagnosticArray, '/diagnostics', got.append,
                                   qos.DIAGNOSTICS)
        g.set_driver(driver, lambda t: None, period=0.01)
        g.run(1.0)
    status, _ = diag_values(got[-1], 'estimator_node: inputs')
    assert status.level == ERROR
    for topic in ('imu/data_raw', 'imu/mag', 'pressure/static', 'pressure/pitot'):
        assert f'{topic} missing' in status.message


@pytest.mark.parametrize('overrides, words', [
    ([('kp_acc', -1.0)], ['kp_acc', 'range']),
    ([('acc_gate_low', 0.05), ('acc_gate_high', 0.02)], ['acc_gate_high', 'acc_gate_low']),
    ([('vehicle', 'no_such_vehicle')], ['vehicle', 'no_such_vehicle']),
    ([('depth_max_rejections', 0)], ['depth_max_rejections']),
])
def test_bad_parameter_refuses_start_up_naming_it(overrides, words):
    kinds = {float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING,
             int: Parameter.Type.INTEGER}
    params = [Parameter(n, kinds[type(v)], v) for n, v in overrides]
    with Graph() as g, pytest.raises(ValueError) as e:
        g.add(EstimatorNode, parameter_overrides=params)
    for w in words:
        assert w in str(e.value)


def test_gate_change_at_run_time_is_checked():
    with Graph() as g:
        est = g.add(EstimatorNode)
        r = est.set_parameters([Parameter('acc_gate_high', Parameter.Type.DOUBLE, 0.001)])
        assert not r[0].successful and 'acc_gate_high' in r[0].reason
        r = est.set_parameters([Parameter('kp_acc', Parameter.Type.DOUBLE, 0.5)])
        assert r[0].successful and est.attitude.kp_acc == 0.5


def test_console_main_exits_2_naming_the_parameter(capfd):
    assert main(['--ros-args', '-p', 'ki:=-1.0']) == 2
    assert 'ki' in capfd.readouterr().err


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_console_node_runs_and_exits_cleanly_on_a_signal(sig):
    code, out = run_console_node_until_signal('lancelet_ros.nodes.estimator_node',
                                              'estimator_node', sig)
    assert code == 0, out
    assert 'Traceback' not in out, out


def test_float_body_velocity_agrees_with_the_reference():
    # the publish path's plain-float form against the matrix form it replaces
    from lancelet_ros.nodes.estimator_node import _body_velocity_floats
    rng = np.random.default_rng(7)
    for qi in Q.normalize(rng.normal(size=(200, 4))):
        u, dr, var = rng.uniform(0.0, 2.0), rng.normal(0.0, 0.3), rng.uniform(1e-6, 1e-2)
        su, sl = rng.uniform(0.01, 0.2), rng.uniform(0.1, 0.5)
        v_ref, P_ref = body_velocity(u, dr, qi, var, su, sl)
        v, P = _body_velocity_floats(u, dr, *qi, var, su, sl)
        np.testing.assert_allclose(v, v_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.reshape(P, (3, 3)), P_ref, rtol=1e-12, atol=1e-16)


class DirectDriver(Node):
    """Feeds the estimator's callbacks directly, tilted and turning, with per-sample gyro
    covariances, pressures that stop at 1 s, and records after each IMU sample the state the
    published estimate must come from; subscribes to the estimator's outputs."""

    def __init__(self, est, **kwargs):
        super().__init__('direct_driver', **kwargs)
        self.est, self.k, self.expected = est, 0, {}
        self.got = {'imu/data': [], 'estimate/odom': []}
        for t, m in (('imu/data', Imu), ('estimate/odom', Odometry)):
            self.create_subscription(m, t, lambda msg, t=t: self.got[t].append(msg),
                                     qos.SENSOR_SUBSCRIPTION)
        self.q0 = Q.from_euler(0.2, 0.3, 0.7)
        self.last_p_ns = None

    def step(self, t_ns):
        est, k = self.est, self.k
        self.k += 1
        stamp = stamp_from_ns(t_ns)
        if k % 2 == 0:
            mag = MagneticField(magnetic_field=vector3_to_msg(
                Q.rotate_inverse(self.q0, VEHICLE.environment.magnetic_field)))
            mag.header.stamp = stamp
            est.mag_callback(mag)
        if t_ns * 1e-9 <= 1.0:
            depth = 0.6 + 0.05 * t_ns * 1e-9
            p_static = P_ATM + RHO * G * depth
            for cb, p in ((est.static_callback, p_static),
                          (est.pitot_callback, p_static + 0.5 * RHO * 0.4 ** 2)):
                m = FluidPressure(fluid_pressure=p, variance=450.0)
                m.header.stamp = stamp
                cb(m)
            if est.attitude.initialised:
                self.last_p_ns = t_ns
        imu = Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = 'imu_link'
        imu.angular_velocity = vector3_to_msg([0.01, -0.005, 0.02])
        imu.linear_acceleration = vector3_to_msg(Q.rotate_inverse(self.q0, [0.0, 0.0, G]))
        imu.angular_velocity_covariance = np.diag([1e-6 * (1 + k), 2e-6, 3e-6]).ravel()
        imu.linear_acceleration_covariance = np.diag([1e-4, 2e-4, 3e-4 + 1e-6 * k]).ravel()
        est.imu_callback(imu)
        self.expected[t_ns] = self.old_outputs(imu, t_ns)

    def old_outputs(self, raw, t_ns):
        """What the estimator published before message reuse, from the filter's state."""
        est, p = self.est, self.est.p
        q, b = est.attitude.q, est.attitude.bias
        tilt, yaw = p['tilt_stddev'] ** 2, p['yaw_stddev'] ** 2
        gyro = np.array([raw.angular_velocity.x, raw.angular_velocity.y,
                         raw.angular_velocity.z])
        pose_cov, twist_cov = np.zeros((6, 6)), np.zeros((6, 6))
        pose_cov[0, 0] = pose_cov[1, 1] = 1e6
        pose_cov[3:, 3:] = np.diag([tilt, tilt, yaw])
        twist_cov[3:, 3:] = np.diag(np.asarray(raw.angular_velocity_covariance)[[0, 4, 8]])
        ok = self.last_p_ns is not None and (t_ns - self.last_p_ns) * 1e-9 <= 0.5
        if ok:
            d, s = est.depth, est.speed
            z, pose_cov[2, 2] = -d.depth, d.P[0, 0]
            u_std = math.hypot(p['speed_stddev'], s.stddev(est.sigma_dp))
            v, twist_cov[:3, :3] = body_velocity(s.u, d.depth_rate, q, d.P[1, 1], u_std,
                                                 p['lateral_speed_stddev'])
        else:
            z, pose_cov[2, 2] = math.nan, 1e6
            v, twist_cov[:3, :3] = np.full(3, math.nan), 1e6 * np.eye(3)
        return {'q_xyzw': [q[1], q[2], q[3], q[0]], 'omega': gyro - b,
                'orientation_cov': [tilt, 0, 0, 0, tilt, 0, 0, 0, yaw],
                'raw': raw, 'z': z, 'v': v, 'ok': ok,
                'pose_cov': pose_cov.ravel(), 'twist_cov': twist_cov.ravel()}


def test_published_estimates_are_the_filter_state_and_each_message_its_own():
    with Graph(fast_clock=True) as g:
        est = g.add(EstimatorNode)
        drv = g.add(DirectDriver, est)
        g.set_driver(drv, drv.step, period=0.01)
        g.run(2.0)
        got, expected = drv.got, drv.expected
    imus, odoms = got['imu/data'], got['estimate/odom']
    assert len(imus) == len(odoms) >= 190
    # every message held by the subscriber keeps its own sample's values after later ones
    # were published from the same objects: consecutive ones differ
    for a, b in itertools.pairwise(imus):
        assert a is not b and a.header.stamp != b.header.stamp
        assert a.orientation != b.orientation
        assert a.angular_velocity_covariance[0] != b.angular_velocity_covariance[0]
    n_ok = n_nan = 0
    for imu, odom in zip(imus, odoms):
        t_ns = ns_from_stamp(imu.header.stamp)
        assert ns_from_stamp(odom.header.stamp) == t_ns
        if 1.45 < t_ns * 1e-9 < 1.55:
            continue                  # the pressure timeout falls here: either is right
        e = expected[t_ns]
        raw = e['raw']
        # copies of the filter state and the raw sample: exactly equal
        o = imu.orientation
        assert [o.x, o.y, o.z, o.w] == e['q_xyzw']
        w = imu.angular_velocity
        assert [w.x, w.y, w.z] == e['omega'].tolist()
        assert imu.orientation_covariance.tolist() == e['orientation_cov']
        assert imu.header.frame_id == 'imu_link'
        assert imu.angular_velocity_covariance.tolist() == \
            raw.angular_velocity_covariance.tolist()
        assert imu.linear_acceleration == raw.linear_acceleration
        assert imu.linear_acceleration_covariance.tolist() == \
            raw.linear_acceleration_covariance.tolist()
        assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
        assert odom.pose.pose.orientation == imu.orientation
        assert odom.twist.twist.angular == imu.angular_velocity
        pos = odom.pose.pose.position
        assert pos.x == 0.0 and pos.y == 0.0
        lin = odom.twist.twist.linear
        if e['ok']:
            n_ok += 1
            assert pos.z == e['z']
            np.testing.assert_allclose([lin.x, lin.y, lin.z], e['v'], rtol=1e-12, atol=1e-14)
        else:
            n_nan += 1
            assert math.isnan(pos.z) and all(math.isnan(c) for c in (lin.x, lin.y, lin.z))
        np.testing.assert_allclose(odom.pose.covariance, e['pose_cov'], rtol=1e-12, atol=0)
        np.testing.assert_allclose(odom.twist.covariance, e['twist_cov'], rtol=1e-12,
                                   atol=1e-18)
    # both regimes were seen: current depth and speed (tilted: coupled twist covariance),
    # then stale, after which the covariance entries set before are cleared again
    assert n_ok > 80 and n_nan > 30
    assert np.count_nonzero(np.asarray(odoms[60].twist.covariance)[:15]) > 3


class AidingDriver(Node):
    """Feeds the estimator's callbacks directly as the sensor board and main control would: a
    tilted vehicle surging on commanded duties, IMU at 100 Hz, magnetometer and pressures at
    50 Hz before the IMU sample of their stamp, a duty after every second IMU sample (none
    after `duty_until`); keeps the same inputs as arrays for estimation.offline."""

    def __init__(self, est, duty_until=math.inf, **kwargs):
        super().__init__('aiding_driver', **kwargs)
        self.est, self.k, self.duty_until = est, 0, duty_until
        self.got = {}                # IMU stamp -> the filter's attitude after the sample
        self.q0 = Q.from_euler(0.05, -0.1, 0.7)
        self.rec = {'t_ns': [], 'gyro': [], 'accel': [], 'mag': [], 't_p': [], 'p_static': [],
                    'p_total': [], 'cmd': []}
        self.duty, self.duty_ns = None, None      # the last duty sent, and its IMU stamp

    def step(self, t_ns):
        est, k, rec = self.est, self.k, self.rec
        self.k += 1
        t = t_ns * 1e-9
        stamp = stamp_from_ns(t_ns)
        mag_v = [math.nan] * 3
        if k % 2 == 0:
            mag_v = Q.rotate_inverse(self.q0, VEHICLE.environment.magnetic_field).tolist()
            mag = MagneticField(magnetic_field=vector3_to_msg(mag_v))
            mag.header.stamp = stamp
            est.mag_callback(mag)
            u = 0.6 * min(1.0, t / 4.0)
            p_static = P_ATM + RHO * G * (1.0 + 0.02 * t)
            p_total = p_static + 0.5 * RHO * u * u
            for cb, p in ((est.static_callback, p_static), (est.pitot_callback, p_total)):
                m = FluidPressure(fluid_pressure=p, variance=450.0)
                m.header.stamp = stamp
                cb(m)
            rec['t_p'].append(t), rec['p_static'].append(p_static)
            rec['p_total'].append(p_total)
        # a surge of 0.15 m/s^2 while turning slowly, and the noise-free gravity
        gyro = [0.002, -0.001, 0.05]
        accel = (Q.rotate_inverse(self.q0, [0.0, 0.0, G]) + np.array(
            [0.15 if t < 4.0 else 0.0, 0.03, 0.0])).tolist()
        imu = Imu()
        imu.header.stamp = stamp
        imu.angular_velocity = vector3_to_msg(gyro)
        imu.linear_acceleration = vector3_to_msg(accel)
        est.imu_callback(imu)
        if est.attitude.initialised:
            self.got[t_ns] = est.attitude.q
        # the sample was estimated with the duty in force since the last one
        rec['t_ns'].append(t_ns), rec['gyro'].append(gyro), rec['accel'].append(accel)
        # (older than duty_timeout, counted in IMU stamps: none in force)
        stale = self.duty_ns is None or (t_ns - self.duty_ns) * 1e-9 > 0.5
        rec['mag'].append(mag_v), rec['cmd'].append([math.nan] * 4 if stale else self.duty)
        if k % 2 == 1 and t < self.duty_until:
            self.duty = [0.6, 0.6, 0.3 + 0.01 * (k % 7), 0.3]
            self.duty_ns = t_ns
            est.duty_callback(Float64MultiArray(data=self.duty))


def test_aided_node_is_the_offline_aided_path():
    # the node's aiding (surge model on motor/duty, pitot speed, depth rate; duties that stop
    # at 3 s) and estimation.offline.aided_attitude on the same inputs: the same attitude
    from lancelet_ros.estimation.offline import aided_attitude
    with Graph(fast_clock=True) as g:
        est = g.add(EstimatorNode)
        drv = g.add(AidingDriver, est, duty_until=3.0)
        g.set_driver(drv, drv.step, period=0.01)
        g.run(6.0)
        got, rec = drv.got, drv.rec
    assert est.p['attitude_aiding'] and est.attitude.aiding_rejected == 0
    t_ns = np.array(rec['t_ns'])
    dt = np.diff(t_ns, prepend=t_ns[0]) * 1e-9
    q, aid = aided_attitude(VEHICLE, t_ns * 1e-9, np.array(rec['gyro']), np.array(rec['accel']),
                            _held(np.array(rec['mag'])), dt, np.array(rec['t_p']),
                            np.array(rec['p_static']), np.array(rec['p_total']),
                            np.array(rec['cmd']), **_filter_settings(est))
    assert len(got) >= len(t_ns) - 1
    i = np.searchsorted(t_ns, sorted(got))
    q_node = np.array([got[k] for k in sorted(got)])
    np.testing.assert_allclose(q_node, q[i], rtol=0, atol=1e-12)
    # the aiding was in use: a signed speed and a surge acceleration were taken out while
    # the duties were current (to 3 s, and duty_timeout after), the pitot speed alone after
    t = t_ns * 1e-9
    assert np.all(np.isfinite(aid['surge_accel'][(t > 0.1) & (t < 3.4)]))
    assert np.all(np.isnan(aid['surge_accel'][t > 3.6])) and np.nanmax(aid['speed']) > 0.3
    assert est.diag.counters['duty_timeouts'] == 1


def _held(mag):
    """Each IMU sample with the latest magnetometer sample (the node holds it)."""
    out = mag.copy()
    for i in range(1, len(out)):
        if np.isnan(out[i, 0]):
            out[i] = out[i - 1]
    return out


def _filter_settings(est):
    p = est.p
    return {k: p[k] for k in ('kp_acc', 'kp_mag', 'ki', 'recovery_time', 'startup_time',
                              'startup_gain', 'rest_rate', 'bias_limit')} | {
        'acc_gate': (p['acc_gate_low'], p['acc_gate_high'])}


def test_stale_duties_stop_the_surge_acceleration_aiding():
    # duties stop at 1 s: after duty_timeout (0.5 s) the surge model's pumps stop with the
    # watchdog's, and the filter gets the pitot speed and no surge acceleration
    with Graph(fast_clock=True) as g:
        est = g.add(EstimatorNode)
        drv = g.add(AidingDriver, est, duty_until=1.0)
        g.set_driver(drv, drv.step, period=0.01)
        g.run(1.3)
        assert est.diag.counters.get('duty_timeouts', 0) == 0
        assert est._aiding(est.last_ns['imu/data_raw'] + 10_000_000, 0.01)[2] == \
            pytest.approx(est.surge.u_dot)
        g.run(0.5)
        assert est.diag.counters['duty_timeouts'] == 1
        assert est.surge.duty == [0.0] * 4
        u, _, u_dot = est._aiding(est.last_ns['imu/data_raw'] + 10_000_000, 0.01)
        assert u_dot is None and u == est.speed.u
