"""sensor_board_node on sim time: each topic at its vehicle-file rate, stamped with the
measurement time and delivered after the link latency; physical readings at rest (+g on z,
hydrostatic pressure at the ports' depths, dynamic pressure of the surge); seeded; refused
parameters named. The probe node plays the plant: it drives /clock and publishes the truth."""
import dataclasses
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, Imu, MagneticField

from lancelet_ros.model import quaternion as Q
from lancelet_ros.model.params import load_vehicle
from lancelet_ros.nodes import qos
from lancelet_ros.nodes.conversions import (
    ns_from_stamp,
    point_to_msg,
    quaternion_to_msg,
    stamp_from_ns,
    vector3_to_msg,
)
from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.sensor_board_node import SensorBoardNode, main

RAW_TOPICS = {'imu/data_raw': Imu, 'imu/mag': MagneticField,
              'pressure/static': FluidPressure, 'pressure/pitot': FluidPressure}
VEHICLE = load_vehicle('lancelet_4jet')
S = VEHICLE.sensors
RHO, G, P_ATM = VEHICLE.fluid.density, VEHICLE.fluid.gravity, 101325.0


def at_rest(depth=1.0, q=Q.IDENTITY, u=0.0):
    """A truth function: fixed pose at `depth`, surging at constant u (no acceleration)."""
    eta = np.concatenate([[0.0, 0.0, -depth], q])
    nu = np.array([u, 0, 0, 0, 0, 0], dtype=float)
    return lambda t: (eta, nu, np.zeros(6))


class TruthProbe(Node):
    """The plant's stand-in (plant_node's truth topics): publishes truth/odom, truth/accel and
    truth/water_velocity at each driver step, and records what arrives on `topics` with the
    probe's clock at reception. `truth(t)` -> (eta, nu, nu_dot[, nu_r]); nu_r = nu if absent
    (still water)."""

    def __init__(self, truth, topics=RAW_TOPICS, **kwargs):
        super().__init__('probe', **kwargs)
        self.truth = truth
        self.pub_odom = self.create_publisher(Odometry, 'truth/odom', qos.SENSOR_PUBLISHER)
        self.pub_accel = self.create_publisher(AccelStamped, 'truth/accel', qos.SENSOR_PUBLISHER)
        self.pub_water = self.create_publisher(TwistStamped, 'truth/water_velocity',
                                               qos.SENSOR_PUBLISHER)
        self.got = {t: [] for t in topics}
        for topic, mtype in topics.items():
            self.create_subscription(mtype, topic, lambda m, t=topic: self.got[t].append(
                (self.get_clock().now().nanoseconds, m)), qos.SENSOR_SUBSCRIPTION)

    def step(self, t_ns):
        eta, nu, nu_dot, *rest = self.truth(t_ns * 1e-9)
        nu_r = rest[0] if rest else nu
        o = Odometry()
        o.header.stamp, o.header.frame_id, o.child_frame_id = stamp_from_ns(t_ns), 'odom', \
            'base_link'
        o.pose.pose.position = point_to_msg(eta[:3])
        o.pose.pose.orientation = quaternion_to_msg(eta[3:7])
        o.twist.twist.linear, o.twist.twist.angular = vector3_to_msg(nu[:3]), \
            vector3_to_msg(nu[3:])
        a = AccelStamped()
        a.header.stamp, a.header.frame_id = o.header.stamp, 'base_link'
        a.accel.linear, a.accel.angular = vector3_to_msg(nu_dot[:3]), vector3_to_msg(nu_dot[3:])
        w = TwistStamped()
        w.header = a.header
        w.twist.linear, w.twist.angular = vector3_to_msg(nu_r[:3]), vector3_to_msg(nu_r[3:])
        # not the plant's order: the board must pair the parts whatever their order
        self.pub_water.publish(w)
        self.pub_accel.publish(a)
        self.pub_odom.publish(o)


def run_board(truth, duration=2.0, period=0.005, seed=0, extra=(), **board_kwargs):
    with Graph() as g:
        probe = g.add(TruthProbe, truth)
        board = g.add(SensorBoardNode, parameter_overrides=[
            Parameter('seed', Parameter.Type.INTEGER, seed), *extra], **board_kwargs)
        g.set_driver(probe, probe.step, period=period)
        g.run(duration)
        return probe.got, board


def values(got, topic, field):
    return np.array([[getattr(getattr(m, field), c) for c in 'xyz'] for _, m in got[topic]])


def test_each_topic_at_its_rate_stamped_at_measurement_delivered_after_latency():
    got, _ = run_board(at_rest(), duration=2.0, period=0.005)
    latency_ns = round(S['link_latency'] * 1e9)
    rates = {'imu/data_raw': S['gyro']['rate'], 'imu/mag': S['magnetometer']['rate'],
             'pressure/static': S['static_port']['rate'],
             'pressure/pitot': S['pitot_port']['rate']}
    for topic, rate in rates.items():
        stamps = np.array([ns_from_stamp(m.header.stamp) for _, m in got[topic]])
        rx = np.array([t for t, _ in got[topic]])
        # 2 s of sim time; the last reading may still be in the link at the end
        assert 2.0 * rate - 1 <= len(stamps) <= 2.0 * rate, topic
        assert np.all(np.diff(stamps) == round(1e9 / rate)), topic
        # delivered no earlier than the link latency, and within one 5 ms tick of it
        assert np.all(rx - stamps >= latency_ns), topic
        assert np.all(rx - stamps <= latency_ns + 5_000_000), topic
    frames = {m.header.frame_id for _, m in got['imu/data_raw'] + got['imu/mag']}
    assert frames == {'imu_link'}


def test_level_at_rest_reads_plus_g_and_hydrostatic_pressure():
    got, _ = run_board(at_rest(depth=1.0), duration=2.0)
    f = values(got, 'imu/data_raw', 'linear_acceleration')
    w = values(got, 'imu/data_raw', 'angular_velocity')
    # specific force of a body at rest, level: +g up; turn-on bias (<= 0.03 m/s^2) and scale
    # error (0.3 %, 0.03 m/s^2) are the datasheet's, far below the 0.1 m/s^2 asserted
    assert np.mean(f[:, 2]) == pytest.approx(G, abs=0.1)
    assert np.all(np.abs(np.mean(f[:, :2], axis=0)) < 0.05)
    assert np.all(np.abs(np.mean(w, axis=0)) < 0.005)       # rad/s: only the gyro bias
    imu = got['imu/data_raw'][0][1]
    assert imu.orientation_covariance[0] == -1.0
    # covariance: white noise per sample (density^2 rate) + quantisation (LSB^2 / 12)
    acc = S['accelerometer']
    var = acc['noise_density'] ** 2 * acc['rate'] + acc['resolution'] ** 2 / 12
    assert imu.linear_acceleration_covariance[0] == pytest.approx(var)
    assert imu.linear_acceleration_covariance[4] == pytest.approx(var)
    # the field of the vehicle file in body axes (level, yaw 0: body = ENU), tesla
    B = np.mean(values(got, 'imu/mag', 'magnetic_field'), axis=0)
    np.testing.assert_allclose(B, VEHICLE.environment.magnetic_field, atol=1e-6)
    # static port 3.5 cm above the CB: 0.965 m deep (343 Pa less than the CB); pitot on the
    # axis: 1 m. 10 Pa is 5 standard deviations of a 100-sample mean (21 Pa per sample)
    p_s = np.mean([m.fluid_pressure for _, m in got['pressure/static']])
    p_t = np.mean([m.fluid_pressure for _, m in got['pressure/pitot']])
    assert p_s == pytest.approx(P_ATM + RHO * G * (1.0 - 0.035), abs=10.0)
    assert p_t == pytest.approx(P_ATM + RHO * G * 1.0, abs=10.0)


def test_surge_adds_dynamic_pressure_and_pitch_up_turns_g_to_x():
    nose_up = Q.from_euler(0.0, -math.pi / 2, 0.0)     # FLU: negative pitch raises the nose
    got, _ = run_board(at_rest(depth=1.0, u=1.0, q=Q.IDENTITY), duration=1.0)
    p_t = np.mean([m.fluid_pressure for _, m in got['pressure/pitot']])
    # 1/2 rho V^2 = 500 Pa at 1 m/s; 15 Pa is 5 standard deviations of the 50-sample mean
    assert p_t == pytest.approx(P_ATM + RHO * G + 0.5 * RHO * 1.0 ** 2, abs=15.0)
    got, _ = run_board(at_rest(depth=1.0, q=nose_up), duration=1.0)
    f = np.mean(values(got, 'imu/data_raw', 'linear_acceleration'), axis=0)
    assert f[0] == pytest.approx(G, abs=0.1) and abs(f[2]) < 0.1


def test_pitot_reads_the_water_velocity_in_a_current():
    # holding station (nu = 0) in a 0.5 m/s head current: the pitot sees 1/2 rho 0.5^2 = 125 Pa
    def truth(t):
        eta, nu, nu_dot = at_rest(depth=1.0)(t)
        return eta, nu, nu_dot, np.array([0.5, 0, 0, 0, 0, 0])

    got, _ = run_board(truth, duration=1.0)
    p_t = np.mean([m.fluid_pressure for _, m in got['pressure/pitot']])
    assert p_t == pytest.approx(P_ATM + RHO * G + 125.0, abs=15.0)
    # without truth/water_velocity, nu_r from the vehicle file's current (ENU; heading east,
    # so a current towards the west is a head current); the probe's nu_r is then ignored
    env = dataclasses.replace(VEHICLE.environment, current=np.array([-0.5, 0.0, 0.0]))
    got, _ = run_board(truth, duration=1.0, vehicle=VEHICLE.replace(environment=env),
                       extra=[Parameter('water_velocity_from_truth', Parameter.Type.BOOL,
                                        False)])
    p_t = np.mean([m.fluid_pressure for _, m in got['pressure/pitot']])
    assert p_t == pytest.approx(P_ATM + RHO * G + 125.0, abs=15.0)


def test_same_seed_same_readings_other_seed_other_noise():
    a, _ = run_board(at_rest(), duration=0.5, seed=3)
    b, _ = run_board(at_rest(), duration=0.5, seed=3)
    c, _ = run_board(at_rest(), duration=0.5, seed=4)
    fa, fb, fc = (values(x, 'imu/data_raw', 'linear_acceleration') for x in (a, b, c))
    np.testing.assert_array_equal(fa, fb)
    assert not np.array_equal(fa, fc)


def tumbling(t):
    """A truth function that rolls, pitches past 60 degrees, spins in yaw, accelerates and
    moves through a current: every term of the sensor models is non-zero."""
    rpy = [0.7 * math.sin(0.9 * t), 1.3 * math.sin(2.0 * t), 2.0 * t]
    eta = np.concatenate([[0.1 * t, -0.05 * t, -1.0 - 0.5 * math.sin(0.2 * t)],
                          Q.from_euler(*rpy)])
    nu = np.array([0.4 + 0.2 * math.sin(t), 0.05, -0.03 * t, 0.6 * math.cos(0.9 * t),
                   0.6 * math.cos(0.5 * t), 2.0])
    nu_dot = np.array([0.2 * math.cos(t), 0.0, -0.03, -0.54 * math.sin(0.9 * t),
                       -0.3 * math.sin(0.5 * t), 0.0])
    nu_r = nu - np.array([0.1, -0.2, 0.0, 0.0, 0.0, 0.0])
    return eta, nu, nu_dot, nu_r


def test_readings_are_the_batch_sensor_models_of_the_same_truth_bit_for_bit():
    # the node's per-sample path (sensors.suite, floats) against the vectorised models on the
    # truth the probe sent, with the same seed: identical numbers, not merely close
    from lancelet_ros.sensors import SensorSuite
    got, _ = run_board(tumbling, duration=1.0, seed=11)
    t = np.arange(1, 201) * 0.005                      # the driver's ticks, 5 ms .. 1 s
    eta, nu, nu_dot, nu_r = (np.array(a) for a in zip(*(tumbling(x) for x in t)))
    batch = SensorSuite.from_vehicle(VEHICLE, 11).sample_batch(t, eta, nu_r, nu, nu_dot)
    fields = {'imu/data_raw': [('gyro', 'angular_velocity'),
                               ('accelerometer', 'linear_acceleration')],
              'imu/mag': [('magnetometer', 'magnetic_field')]}
    for topic, pairs in fields.items():
        assert len(got[topic]) >= 45, topic
        for sensor, field in pairs:
            tk, yk = batch[sensor]
            n = len(got[topic])
            assert [ns_from_stamp(m.header.stamp) for _, m in got[topic]] == \
                [round(x * 1e9) for x in tk[:n]]
            np.testing.assert_array_equal(values(got, topic, field), yk[:n])
    for topic, sensor in (('pressure/static', 'static_port'), ('pressure/pitot', 'pitot_port')):
        p = [m.fluid_pressure for _, m in got[topic]]
        assert len(p) >= 45
        np.testing.assert_array_equal(p, batch[sensor][1][:len(p)])
    # and the trajectory exercises the models: pitch past 60 degrees, a real dynamic pressure
    assert np.max(np.abs(Q.to_euler(eta[:, 3:7])[:, 1])) > math.radians(60)
    assert np.max(np.subtract(batch['pitot_port'][1], batch['static_port'][1])) > 50.0


class GridProbe(TruthProbe):
    """TruthProbe whose stamps are an exact grid from its first call, as the plant's steps
    are (the wall timer that drives it may be late; the stamps are not)."""

    period_ns = 10_000_000

    def step(self, t_ns):
        self.k = getattr(self, 'k', -1) + 1
        self.t0 = getattr(self, 't0', t_ns)
        super().step(self.t0 + self.k * self.period_ns)


def test_on_the_wall_clock_truth_at_the_imu_rate_gives_every_imu_sample():
    # wall-clock stamps are ~1.8e9 s: with a float time of day some samples fell a hair
    # before their period boundary and, with truth at the IMU's own rate, were lost
    assert S['gyro']['rate'] == 1e9 / GridProbe.period_ns
    with Graph(sim_time=False) as g:
        probe = g.add(GridProbe, at_rest())
        g.add(SensorBoardNode)
        g.set_driver(probe, probe.step, period=GridProbe.period_ns * 1e-9)
        g.run(2.0)
    stamps = np.array([ns_from_stamp(m.header.stamp) for _, m in probe.got['imu/data_raw']])
    assert stamps[0] > 1e18                               # really the wall clock
    # one reading per truth sample (the last one or two may still be in the link)
    assert len(stamps) >= probe.k - 2
    assert np.all(np.diff(stamps) == GridProbe.period_ns)


def test_nonfinite_truth_is_skipped_and_counted():
    rest = at_rest()

    def truth(t):
        eta, nu, nu_dot = rest(t)
        if 0.5 <= t < 0.6:
            nu = nu.copy()
            nu[0] = math.nan
        return eta, nu, nu_dot

    got, board = run_board(truth, duration=1.0)
    assert board.diag.counters['truth_nonfinite'] == 20       # 0.5 .. 0.595 s at 200 Hz
    for topic in RAW_TOPICS:
        for _, m in got[topic]:
            if topic.startswith('imu'):
                field = 'angular_velocity' if topic == 'imu/data_raw' else 'magnetic_field'
                assert all(math.isfinite(getattr(getattr(m, field), c)) for c in 'xyz')
            else:
                assert math.isfinite(m.fluid_pressure)
    stamps = [ns_from_stamp(m.header.stamp) for _, m in got['imu/data_raw']]
    assert not any(500_000_000 <= s < 600_000_000 for s in stamps)


@pytest.mark.parametrize('name, value, words', [
    ('seed', -1, ['seed', '-1']),
    ('vehicle', 'no_such_vehicle', ['vehicle', 'no_such_vehicle']),
    ('truth_timeout', 0.0, ['truth_timeout', 'range']),
    ('truth_timeout', math.nan, ['truth_timeout', 'nan']),
])
def test_bad_parameter_refuses_start_up_naming_it(name, value, words):
    kind = {int: Parameter.Type.INTEGER, str: Parameter.Type.STRING,
            float: Parameter.Type.DOUBLE}[type(value)]
    with Graph() as g, pytest.raises(ValueError) as e:
        g.add(SensorBoardNode, parameter_overrides=[Parameter(name, kind, value)])
    for w in words:
        assert w in str(e.value)


def test_console_main_exits_2_naming_the_parameter(capfd):
    assert main(['--ros-args', '-p', 'seed:=-5']) == 2
    assert 'seed' in capfd.readouterr().err


def run_console_node_until_signal(module, node_name, sig):
    """Start `python -m module` as its own process, wait for its /diagnostics, signal it;
    returns (exit code, output)."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # alone, nothing publishes /clock: the wall clock instead of the file's use_sim_time
    proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', '-p',
                             'use_sim_time:=false'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = Node('signal_probe', context=ctx)
    ex.add_node(node)
    seen = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: seen.extend(
        s.name for s in m.status if s.name.startswith(node_name)), qos.DIAGNOSTICS)
    try:
        deadline = time.monotonic() + 30.0
        while not seen and time.monotonic() < deadline and proc.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert seen, f'{node_name} published no /diagnostics within 30 s'
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=15)
        return proc.returncode, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        node.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_console_node_runs_and_exits_cleanly_on_a_signal(sig):
    code, out = run_console_node_until_signal('lancelet_ros.nodes.sensor_board_node',
                                              'sensor_board_node', sig)
    assert code == 0, out
    assert 'Traceback' not in out, out
