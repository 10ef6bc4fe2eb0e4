"""estimator_node: attitude within the benchmark bound on the sensor board's output for the
thesis manoeuvres, depth and speed tracking a known truth, stamps kept, NaN and spike samples
ignored and counted, stale inputs reported and their outputs withheld (no NaN on the wire),
odometry in REP-105's sense with its /tf, bad parameters refused by name."""
import itertools
import math
import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from lancelet_ros.bench.estimator import SETTLE, attitude_errors, synthetic_trajectory
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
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
from lancelet_ros.nodes.description import TFMessage
from lancelet_ros.nodes.diagnostics import ERROR, OK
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
OUT_TOPICS = {'imu/data': Imu, 'estimate/odom': Odometry, 'imu/data_raw': Imu,
              'estimate/water_velocity': TwistWithCovarianceStamped}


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
    # the speed through the water on a topic of its own, in base_link, stamped as the odometry
    water = [m for _, m in got['estimate/water_velocity']
             if ns_from_stamp(m.header.stamp) >= 3e9]
    assert np.mean([m.twist.twist.linear.x for m in water]) == pytest.approx(0.5, abs=0.03)
    assert water[-1].header.frame_id == 'base_link'
    assert water[-1].header.stamp == got['estimate/odom'][-1][1].header.stamp
    assert 0.0 < water[-1].twist.covariance[0] < 0.1 ** 2         # the pitot's, (m/s)^2
    # level: its vertical is the depth rate's, as in the odometry
    assert np.mean([m.twist.twist.linear.z for m in water]) == pytest.approx(-0.1, abs=0.01)
    odom = got['estimate/odom'][-1][1]
    assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
    assert 0.0 < odom.pose.covariance[14] < 1e-4       # depth variance, m^2
    assert odom.pose.covariance[0] >= 1e6              # x is not estimated
    # REP-105: the twist is over ground, where only the vertical (the depth rate) is known:
    # no surge through the water in it, and every horizontal direction unknown
    q = quaternion_from_msg(odom.pose.pose.orientation)
    lin = odom.twist.twist.linear
    v_enu = Q.rotate(q, [lin.x, lin.y, lin.z])
    np.testing.assert_allclose(v_enu, [0.0, 0.0, -0.1], atol=0.01)
    R = Q.to_rotation_matrix(q)
    P_enu = R @ np.reshape(odom.twist.covariance, (6, 6))[:3, :3] @ R.T
    assert P_enu[0, 0] == pytest.approx(1e6) and P_enu[1, 1] == pytest.approx(1e6)
    assert 0.0 < P_enu[2, 2] < 1e-3                    # the depth rate's variance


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
    # no odometry until the first static sample after the attitude started (no depth yet),
    # and no NaN in any
    depths = np.array([e['depth'] for e in est])
    assert np.all(np.isfinite(depths)) and len(depths) >= n_imu - len(bad_imu) - 3
    # the NaN samples are skipped and the 20 cm spike is rejected: the depth never leaves the
    # true 0.8 m by more than 5 mm
    assert np.max(np.abs(depths - 0.8)) < 0.005
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: depth and speed')
    assert v['depth spike rejections'] == '1'
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: status')
    assert v['imu_nonfinite'] == '3'
    _, v = diag_values(probe.got['/diagnostics'][-1], 'estimator_node: attitude')
    assert 'gyro bias x (rad/s)' in v


def test_stale_pressure_is_reported_and_the_estimate_withheld():
    probe, est = run_raw(3.0, static_until=1.0)
    last = probe.got['/diagnostics'][-1]
    status, _ = diag_values(last, 'estimator_node: inputs')
    assert status.level == ERROR and 'pressure/static stale' in status.message
    assert 'pressure/pitot stale' in status.message
    # the odometry stops once the depth is older than pressure_timeout (0.5 s): nothing NaN
    ends = [decode_estimate(m) for m in probe.got['estimate/odom']]
    assert all(math.isfinite(e['depth']) for e in ends)
    assert 0.9 < ends[-1]['stamp'] <= 1.5 + 1e-9
    # and /diagnostics says what is withheld and why
    status, values = diag_values(last, 'estimator_node: outputs')
    assert status.level == ERROR
    assert 'estimate/odom withheld: depth stale' in status.message, status.message
    assert 'pressure_timeout 0.5 s' in status.message
    assert 'estimate/water_velocity withheld: pitot speed stale' in status.message
    assert int(values['estimate/odom withheld']) == est.diag.counters['odom_withheld'] > 100
    # while both were current the outputs were OK
    early = [a for a in probe.got['/diagnostics']
             if 0.5 <= a.header.stamp.sec + a.header.stamp.nanosec * 1e-9 <= 1.0]
    assert early and all(diag_values(a, 'estimator_node: outputs')[0].level == OK
                         for a in early)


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
        self.got = {'imu/data': [], 'estimate/odom': [], 'estimate/water_velocity': [],
                    '/tf': []}
        for t, m in (('imu/data', Imu), ('estimate/odom', Odometry),
                     ('estimate/water_velocity', TwistWithCovarianceStamped)):
            self.create_subscription(m, t, lambda msg, t=t: self.got[t].append(msg),
                                     qos.SENSOR_SUBSCRIPTION)
        if TFMessage is not None:
            self.create_subscription(TFMessage, '/tf', self.got['/tf'].append, qos.TF)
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
        water_cov = np.zeros((6, 6))
        water_cov[3:, 3:] = 1e6 * np.eye(3)
        ok = self.last_p_ns is not None and (t_ns - self.last_p_ns) * 1e-9 <= 0.5
        z = v = u = None
        if ok:
            d, s = est.depth, est.speed
            z, pose_cov[2, 2] = -d.depth, d.P[0, 0]
            # over ground: a zero prior, unknown (1e3 m/s) in every direction, moved onto
            # the depth rate
            v, twist_cov[:3, :3] = body_velocity(0.0, d.depth_rate, q, d.P[1, 1], 1e3, 1e3)
            # through the water: the signed pitot surge moved onto the depth rate
            u_std = math.hypot(p['speed_stddev'], s.stddev(est.sigma_dp))
            u, water_cov[:3, :3] = body_velocity(math.copysign(s.u, est.surge.u),
                                                 d.depth_rate, q, d.P[1, 1], u_std,
                                                 p['lateral_speed_stddev'])
        return {'q_xyzw': [q[1], q[2], q[3], q[0]], 'omega': gyro - b,
                'orientation_cov': [tilt, 0, 0, 0, tilt, 0, 0, 0, yaw],
                'raw': raw, 'z': z, 'v': v, 'u': u, 'ok': ok,
                'pose_cov': pose_cov.ravel(), 'twist_cov': twist_cov.ravel(),
                'water_cov': water_cov.ravel()}


def test_published_estimates_are_the_filter_state_and_each_message_its_own():
    with Graph(fast_clock=True) as g:
        est = g.add(EstimatorNode)
        drv = g.add(DirectDriver, est)
        g.set_driver(drv, drv.step, period=0.01)
        g.run(2.0)
        got, expected = drv.got, drv.expected
    imus = got['imu/data']
    odoms = {ns_from_stamp(m.header.stamp): m for m in got['estimate/odom']}
    waters = {ns_from_stamp(m.header.stamp): m for m in got['estimate/water_velocity']}
    assert len(imus) >= 190
    assert len(odoms) == len(got['estimate/odom']) and len(waters) == len(odoms)
    # every message held by the subscriber keeps its own sample's values after later ones
    # were published from the same objects: consecutive ones differ
    for a, b in itertools.pairwise(imus):
        assert a is not b and a.header.stamp != b.header.stamp
        assert a.orientation != b.orientation
        assert a.angular_velocity_covariance[0] != b.angular_velocity_covariance[0]
    n_ok = n_withheld = 0
    for imu in imus:
        t_ns = ns_from_stamp(imu.header.stamp)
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
        if not e['ok']:
            # stale pressures: no odometry and no water velocity for this sample
            n_withheld += 1
            assert t_ns not in odoms and t_ns not in waters
            continue
        n_ok += 1
        odom, water = odoms[t_ns], waters[t_ns]
        assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
        assert odom.pose.pose.orientation == imu.orientation
        assert odom.twist.twist.angular == imu.angular_velocity
        pos = odom.pose.pose.position
        assert pos.x == 0.0 and pos.y == 0.0 and pos.z == e['z']
        lin = odom.twist.twist.linear
        np.testing.assert_allclose([lin.x, lin.y, lin.z], e['v'], rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(odom.pose.covariance, e['pose_cov'], rtol=1e-12, atol=0)
        # the along-the-vertical part of 1e6 (I - r r^T) cancels to ~1e-10
        np.testing.assert_allclose(odom.twist.covariance, e['twist_cov'], rtol=1e-9,
                                   atol=1e-9)
        assert water.header.frame_id == 'base_link'
        wl = water.twist.twist.linear
        np.testing.assert_allclose([wl.x, wl.y, wl.z], e['u'], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(water.twist.covariance, e['water_cov'], rtol=1e-12,
                                   atol=1e-18)
    # both regimes were seen: current depth and speed (tilted: coupled twist covariance),
    # then stale
    assert n_ok > 80 and n_withheld > 30
    assert np.count_nonzero(np.asarray(got['estimate/odom'][60].twist.covariance)[:15]) > 3
    if TFMessage is not None:
        # /tf odom -> base_link: the odometry's pose, one transform for each odometry
        tfs = {ns_from_stamp(m.transforms[0].header.stamp): m.transforms[0]
               for m in got['/tf']}
        assert set(tfs) == set(odoms)
        for t_ns, tf in tfs.items():
            pose = odoms[t_ns].pose.pose
            assert tf.header.frame_id == 'odom' and tf.child_frame_id == 'base_link'
            assert tf.transform.rotation == pose.orientation
            tr = tf.transform.translation
            assert (tr.x, tr.y, tr.z) == (0.0, 0.0, pose.position.z)
